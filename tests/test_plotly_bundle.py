"""The Plotly bundle the pages load: built by `make install` from plotly.js's npm release with the
trace types in `service/plotly_bundle/traces.json`, and the only thing served as Plotly.

A page drawing a trace type the bundle lacks would fail only in the browser, and only on the page
that draws it, so the trace types named in the static scripts are checked against the list here,
and the list against what the built bundle registers (in Chromium, `tests/test_ui_browser.py`).
"""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.config import Settings
from service.routes import ui

ROOT = Path(__file__).resolve().parents[1]
BUNDLE_DIR = ROOT / "service" / "plotly_bundle"
TRACES = json.loads((BUNDLE_DIR / "traces.json").read_text())
#: every `type: "<trace>"` of a Plotly trace in the pages' scripts; other `type:` keys (an input's,
#: an axis's, a performance observer's) are told apart by their values
NOT_TRACES = {"button", "checkbox", "submit", "category", "resource", "date", "linear", "log", "text", "file"}


def trace_types_in_scripts() -> set[str]:
    found: set[str] = set()
    for script in (ROOT / "service" / "static").glob("*.js"):
        found |= set(re.findall(r'type:\s*"([a-z0-9]+)"', script.read_text())) - NOT_TRACES
        found |= set(re.findall(r'"(scatter(?:gl|3d)?)"', script.read_text()))
    return found


def test_the_bundle_is_built_and_is_what_the_pages_get(tmp_path: Path):
    assert ui.PLOTLY_BUILT.is_file(), f"{ui.PLOTLY_BUILT} missing: `make install` builds it (npm ci, node build.js)"
    assert ui.plotly_bundle() == ui.PLOTLY_BUILT
    head = ui.PLOTLY_BUILT.read_text()[:300]
    assert f"traces: {', '.join(TRACES)};" in head, head
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path))) as client:
        served = client.get("/ui/static/vendor/plotly.min.js", headers={"Accept-Encoding": "identity"})
        assert served.status_code == 200 and served.content == ui.PLOTLY_BUILT.read_bytes()


def test_every_trace_type_the_pages_draw_is_in_the_bundle():
    used = trace_types_in_scripts()
    assert {"bar", "pie", "scatter", "scattergl", "scatter3d"} <= used  # the scan sees the pages' charts
    assert used <= set(TRACES), f"drawn but not bundled: {sorted(used - set(TRACES))}"


def test_the_build_pins_plotly_and_its_tools():
    package = json.loads((BUNDLE_DIR / "package.json").read_text())
    lock = json.loads((BUNDLE_DIR / "package-lock.json").read_text())
    for name, version in package["devDependencies"].items():
        assert re.fullmatch(r"\d+\.\d+\.\d+", version), f"{name} {version}: pin an exact version"
        assert lock["packages"][f"node_modules/{name}"]["version"] == version


def test_without_the_build_the_python_packages_full_bundle_is_served(monkeypatch, caplog):
    monkeypatch.setattr(ui, "PLOTLY_BUILT", Path("/nonexistent/plotly.min.js"))
    ui.plotly_bundle.cache_clear()
    try:
        with caplog.at_level(logging.WARNING, logger=ui.__name__):
            path = ui.plotly_bundle()
        assert path.name == "plotly.min.js" and path.parent.name == "package_data" and path.is_file()
        assert "was not built" in caplog.text
    finally:
        ui.plotly_bundle.cache_clear()


@pytest.fixture(autouse=True)
def _fresh_bundle_choice():
    ui.plotly_bundle.cache_clear()
    yield
    ui.plotly_bundle.cache_clear()
