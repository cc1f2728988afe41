"""The Plotly the pages load: built by `make install` from plotly.js's npm release with the trace
types in `service/plotly_bundle/traces.json`, as ES modules (the 2-D traces first, the 3-D ones
when a scene is drawn), and the only Plotly served.

A page drawing a trace type the build lacks would fail only in the browser, and only on the page
that draws it, so the trace types named in the static scripts are checked against the list here,
and the list against what the built modules register (in Chromium, `tests/test_ui_browser.py`).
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
BUNDLES: dict[str, list[str]] = json.loads((BUNDLE_DIR / "traces.json").read_text())
#: the value of a `type:` key that is not a Plotly trace's (an input's, an axis's, an observer's)
NOT_TRACES = {"button", "checkbox", "submit", "category", "resource", "date", "linear", "log", "text", "file"}
STATIC = ROOT / "service" / "static"


def trace_types_in(script: Path) -> set[str]:
    text = script.read_text()
    return (set(re.findall(r'type:\s*"([a-z0-9]+)"', text)) - NOT_TRACES) | set(
        re.findall(r'"(scatter(?:gl|3d))"', text)
    )


@pytest.fixture
def client(tmp_path: Path):
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path))) as c:
        yield c


def test_the_build_is_there_and_lists_every_bundle():
    assert (ui.VENDOR / "manifest.json").is_file(), f"{ui.VENDOR} missing: {ui.NOT_BUILT}"
    manifest = ui.vendor_manifest()
    assert {name: b["traces"] for name, b in manifest["bundles"].items()} == BUNDLES
    for bundle in manifest["bundles"].values():
        entry = (ui.VENDOR / bundle["file"]).read_text()
        assert entry.startswith(f"/* plotly.js v{manifest['version']} (MIT)")
        assert all(f"./{chunk}" in entry for chunk in bundle["imports"])  # its imports, by these names


def test_every_trace_type_the_pages_draw_is_built():
    used = {t for script in STATIC.glob("*.js") for t in trace_types_in(script)}
    assert {"bar", "pie", "scatter", "scattergl", "scatter3d"} <= used  # the scan sees the pages' charts
    built = {t for traces in BUNDLES.values() for t in traces}
    assert used <= built, f"drawn but not built: {sorted(used - built)}"


def test_3d_traces_are_drawn_only_by_a_script_that_loads_them():
    """`RM.plotly()` brings the first bundle's traces; a 3-D one needs `RM.plotly3d()` first."""
    later = set(BUNDLES["plotly-3d"])
    for script in STATIC.glob("*.js"):
        if trace_types_in(script) & later:
            callers = [s for s in STATIC.glob("*.js") if "RM.plotly3d()" in s.read_text()]
            assert callers, f"{script.name} draws {sorted(trace_types_in(script) & later)}; nothing loads them"


def test_the_build_pins_plotly_and_its_tools():
    package = json.loads((BUNDLE_DIR / "package.json").read_text())
    lock = json.loads((BUNDLE_DIR / "package-lock.json").read_text())
    for name, version in package["devDependencies"].items():
        assert re.fullmatch(r"\d+\.\d+\.\d+", version), f"{name} {version}: pin an exact version"
        assert lock["packages"][f"node_modules/{name}"]["version"] == version


def test_pages_preload_the_modules_they_import(client: TestClient):
    for page in ("/ui/summary", "/ui/query"):
        html = client.get(page).text
        preloads = re.findall(r'<link rel="modulepreload" href="([^"]+)">', html)
        assert preloads == ui.plotly_preloads(), page
        for url in preloads:
            r = client.get(url, headers={"Accept-Encoding": "gzip"})
            assert r.status_code == 200 and r.headers["cache-control"] == ui.IMMUTABLE, url
            assert r.headers["content-type"].startswith("text/javascript")


def test_only_the_builds_files_are_served(client: TestClient):
    for name in ("manifest.json", "..%2F..%2Fapp.py", "chunk-ZZZZZZZZ.js", "plotly.min.js"):
        r = client.get(f"/ui/static/vendor/{name}")
        assert r.status_code == 404, name


def test_without_the_build_pages_still_render_and_plotly_says_how_to_build_it(client, monkeypatch, caplog):
    monkeypatch.setattr(ui, "VENDOR", Path("/nonexistent/dist"))
    with caplog.at_level(logging.ERROR, logger=ui.__name__):
        page = client.get("/ui/summary")
        assert page.status_code == 200 and "modulepreload" not in page.text
        r = client.get("/ui/static/vendor/plotly.js")
    assert r.status_code == 404 and "make install" in r.json()["detail"]
    assert "make install" in caplog.text
