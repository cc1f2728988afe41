"""Shared data cannot vanish in CI: with `CI=true` a missing `../shared` fails the run, and a
test that skips because shared data is missing fails instead (hooks that `tests/conftest.py`
imports; `-p tests.ci_shared` loads them into any run).

Outside CI nothing changes: such tests skip with their message, as the brief asks.
`ROBOMEMORY_SHARED_DIR` says where the shared data is (default: `shared/` beside the repository).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

DEFAULT = Path(__file__).resolve().parents[1].parent / "shared"
#: how the tests say they skip for want of shared data
SHARED_SKIP = re.compile(r"shared data|\.\./shared|shared/data|shared (KnowRob|CRAM|pancake)", re.IGNORECASE)


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def shared_dir() -> Path:
    return Path(os.environ.get("ROBOMEMORY_SHARED_DIR") or DEFAULT)


def pytest_sessionstart(session: pytest.Session) -> None:
    where = shared_dir()
    if in_ci() and not (where / "data").is_dir():
        pytest.exit(f"CI=true and the shared data is missing ({where}/data): the real-data tests would skip", 3)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[Any]) -> Iterator[None]:
    outcome = yield
    report = outcome.get_result()
    if in_ci() and report.skipped and SHARED_SKIP.search(str(report.longrepr)):
        report.outcome = "failed"
        report.longrepr = f"CI=true: skipped for want of shared data, which CI must have: {report.longrepr}"
