"""With `CI=true`, missing shared data fails the run instead of skipping (tests/ci_shared.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SKIPPING = """
import pytest

def test_needs_the_recordings():
    pytest.skip("shared data not found at ../shared/data/recordings")

def test_skips_for_another_reason():
    pytest.skip("no GPU here")

def test_runs():
    assert 1 + 1 == 2
"""


def run(tmp_path: Path, ci: str | None, shared: Path) -> subprocess.CompletedProcess[str]:
    (tmp_path / "test_skipping.py").write_text(SKIPPING)
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env.update({"ROBOMEMORY_SHARED_DIR": str(shared), "PYTHONPATH": str(ROOT)})
    if ci is not None:
        env["CI"] = ci
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "tests.ci_shared", "-p", "no:cacheprovider", "-rs", "."],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_outside_ci_missing_shared_data_skips(tmp_path: Path) -> None:
    out = run(tmp_path, None, tmp_path / "nowhere")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "1 passed, 2 skipped" in out.stdout


def test_in_ci_a_missing_shared_directory_fails_the_run(tmp_path: Path) -> None:
    out = run(tmp_path, "true", tmp_path / "nowhere")
    assert out.returncode == 3, out.stdout + out.stderr
    assert "shared data is missing" in out.stdout + out.stderr and "passed" not in out.stdout


def test_in_ci_a_skip_for_want_of_shared_data_fails(tmp_path: Path) -> None:
    shared = tmp_path / "shared"
    (shared / "data").mkdir(parents=True)  # present, but without what the test needs
    out = run(tmp_path, "true", shared)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "1 failed, 1 passed, 1 skipped" in out.stdout  # the GPU skip stays a skip
    assert "test_needs_the_recordings" in out.stdout
