"""Dashboards in a real browser: the app under uvicorn, Debian's Chromium driven by Playwright.

Every page is loaded at desktop and phone width and must finish without a console error, an
uncaught exception, a failed request or an unexpected HTTP error; matrices are compared with the
API and, for the shared CRAM log, with failure counts taken straight from the OWL file with rdflib.
Screenshots go to tests/artifacts/ (git-ignored). Pages run offline: any request not addressed to
the loopback app is aborted and fails the test (`tests.browser.opened`).
"""

from __future__ import annotations

import importlib.util
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from tests.browser import (
    DESKTOP,
    PHONE,
    READY,
    LiveApp,
    api_matrix,
    check_rarest_column_cell,
    column_totals,
    drop_file,
    live_fixture,
    opened,
    owl_failure_counts,
    rendered_matrix,
    require_chromium,
    row_labels,
    shot,
    tree_in_view,
    tree_rows,
)
from tests.factories import memory_doc

pytestmark = pytest.mark.browser
import playwright.sync_api  # noqa: E402,F401 - a dev dependency: missing means a broken install

ROOT = Path(__file__).resolve().parents[1]
CRAM_LOG = ROOT.parent / "shared/data/knowrob_data/logs/robots/cram/pick-and-place/cram_log.owl"
SAMPLES = ROOT / "memories" / "samples"

# `make test` installs Debian's chromium, so in CI a missing browser is a failed install step.
require_chromium()


# ----------------------------------------------------------------------------- the live app
@dataclass
class Live(LiveApp):
    cram: str | None = None
    cram_skip: str = ""
    samples: list[str] = field(default_factory=list)


def second_memory() -> dict[str, Any]:
    """mem-2: another agent, an extra failure type and an unlinked reasoning task during the grasp."""
    doc = memory_doc("mem-2")
    doc["memory"]["agent"] = "Boxy"
    doc["actions"][2]["status"] = "failed"
    doc["actions"][2]["failures"] = [{"id": "f2", "type": "ObjectNotFound", "time": 8.0, "handler": "replan"}]
    doc["reasoning"].append({"id": "r2", "type": "PerceptionQuery", "start": 1.2, "end": 1.4})
    return doc


def load_cram(live: Live) -> None:
    if importlib.util.find_spec("memories.importers.knowrob_owl") is None:
        live.cram_skip = "memories.importers.knowrob_owl is not importable"
    elif not CRAM_LOG.exists():
        live.cram_skip = f"shared CRAM log missing: {CRAM_LOG}"
    else:
        r = live.http.post(
            "/memories/import?format=knowrob-owl",
            headers={"Content-Type": "application/octet-stream"},
            content=CRAM_LOG.read_bytes(),
            timeout=120,
        )
        assert r.status_code == 201, r.text
        live.cram = r.json()["id"]


def load_data(live: Live) -> None:
    for doc in (memory_doc("mem-1"), second_memory()):
        live.post_memory(doc)
    for name in ("pr2_pick_and_place", "pouring"):
        path = SAMPLES / f"{name}.json"
        if path.exists():
            live.samples.append(live.post_memory(json.loads(path.read_text())))
    load_cram(live)


live = live_fixture("ui-store", Live, load_data)


def require_cram(live: Live) -> str:
    if live.cram is None:
        pytest.skip(f"CRAM log tests skipped: {live.cram_skip}")
    return live.cram


def require_sample(live: Live, memory_id: str) -> str:
    assert memory_id in live.samples, f"bundled sample memory {memory_id} was not loaded"
    return memory_id


# ----------------------------------------------------------------------------- every page, both widths
PAGES = {
    "memories": "/ui/memories",
    "errors": "/ui/errors",
    "reasoning": "/ui/reasoning",
    "summary": "/ui/summary",
    "query": "/ui/query",
    "memory": "/ui/memories/mem-1",
}
#: the memory view asks for the ESEC of nothing and the trajectory of a known frame: no 4xx expected


@pytest.mark.parametrize("viewport", [DESKTOP, PHONE], ids=["desktop", "phone"])
@pytest.mark.parametrize("name", sorted(PAGES))
def test_page_loads_clean_and_fits(live: Live, browser: Any, name: str, viewport: dict[str, int]):
    with opened(browser, live.base + PAGES[name], viewport) as (page, _):
        page.wait_for_load_state("networkidle")
        overflow = page.evaluate("document.documentElement.scrollWidth - window.innerWidth")
        assert overflow <= 1, f"{name} is {overflow}px wider than the {viewport['width']}px viewport"
        assert page.locator("h1").inner_text()
        assert page.locator(".status.error").count() == 0
        shot(page, f"page-{name}-{viewport['width']}")


# ----------------------------------------------------------------------------- error matrix
def test_error_matrix_matches_api_sorts_and_lists_a_cell(live: Live, browser: Any):
    api = live.get("/analytics/errors?memory=mem-1,mem-2")
    with opened(browser, f"{live.base}/ui/errors?memory=mem-1,mem-2") as (page, _):
        assert rendered_matrix(page) == api_matrix(api)
        assert column_totals(page) == dict(zip(api["cols"], api["col_totals"], strict=True))
        assert row_labels(page) == api["rows"]  # by frequency on load

        header = page.locator("#matrix thead button.hdr[data-label='ObjectNotFound']")
        header.click()
        assert header.get_attribute("data-dir") == "desc"
        assert row_labels(page)[0] == "PuttingDown"
        page.locator("#matrix thead button.hdr[data-label='ObjectNotFound']").click()
        assert page.locator("#matrix thead button.hdr[data-label='ObjectNotFound']").get_attribute("data-dir") == "asc"
        assert row_labels(page)[-1] == "PuttingDown"

        page.locator("#matrix button.cell[data-row='Grasping'][data-col='ManipulationPoseUnreachable']").click()
        page.wait_for_selector("#cell-table tbody tr")
        rows = page.locator("#cell-table tbody tr")
        assert rows.count() == 2
        assert "2 failures" in page.locator("#cell-title").inner_text()
        link = page.locator("#cell-table a[href='/ui/memories/mem-1#action-a2']")
        assert link.count() == 1
        shot(page, "errors-factory-cell")
        link.click()
        page.wait_for_selector("#selected table[data-action='a2']")
        page.wait_for_selector(READY, state="attached")
        assert page.locator("li#action-a2 .node.selected").count() == 1
        assert "ManipulationPoseUnreachable" in page.locator("#selected").inner_text()
        shot(page, "errors-link-to-action")


def test_cram_error_matrix_column_totals_equal_owl_failure_counts(live: Live, browser: Any):
    cram = require_cram(live)
    expected = owl_failure_counts(CRAM_LOG)
    assert sum(expected.values()) > 0
    with opened(browser, f"{live.base}/ui/errors?memory={cram}") as (page, _):
        assert column_totals(page) == dict(expected)
        grand = int(page.locator("#matrix tfoot td[data-grand-total]").inner_text().replace(",", ""))
        assert grand == sum(expected.values())
        assert f"{sum(expected.values())} failures" in page.locator("#status").inner_text()
        assert rendered_matrix(page) == api_matrix(live.get(f"/analytics/errors?memory={cram}"))

        check_rarest_column_cell(page, expected)
        shot(page, "errors-cram")


def test_cram_memory_view_tree_and_no_poses(live: Live, browser: Any):
    cram = require_cram(live)
    timeline = live.get(f"/analytics/memories/{cram}/timeline")
    failed = [a["id"] for a in timeline["actions"] if a.get("status") == "failed"]
    with opened(browser, f"{live.base}/ui/memories/{cram}") as (page, _):
        # collapsed subtrees are not in the tree's rows until opened: every action is there once all are open
        assert len(tree_rows(page)) <= len(timeline["actions"])
        page.locator("#expand-all").click()
        rows = tree_rows(page)
        assert sorted(r.id for r in rows) == sorted(a["id"] for a in timeline["actions"])
        assert sorted(r.id for r in rows if r.status == "failed") == sorted(failed)
        assert "No pose data" in page.locator("#traj-status").inner_text()
        page.locator("#expand-failed").click()
        assert any("✗" in text for text in tree_in_view(page).values()), "the tree scrolls to the first failure"
        assert set(failed) <= {r.id for r in tree_rows(page)}
        page.wait_for_selector("#gantt .main-svg")
        shot(page, "memory-cram")


# ----------------------------------------------------------------------------- reasoning, summary
def test_reasoning_matrix_matches_api_and_lists_tasks(live: Live, browser: Any):
    api = live.get("/analytics/reasoning?memory=mem-1,mem-2")
    with opened(browser, f"{live.base}/ui/reasoning?memory=mem-1,mem-2") as (page, _):
        assert (
            rendered_matrix(page)
            == api_matrix(api)
            == {
                "Transporting": {"LocationQuery": 2},
                "Grasping": {"PerceptionQuery": 1},
            }
        )
        total = page.locator("#matrix thead button.hdr[data-index='total']")
        assert total.get_attribute("data-dir") == "desc" and row_labels(page) == ["Transporting", "Grasping"]
        total.click()  # already the sort key: reverses
        assert total.get_attribute("data-dir") == "asc" and row_labels(page) == ["Grasping", "Transporting"]
        page.locator("#matrix thead button.hdr[data-label='PerceptionQuery']").click()
        assert row_labels(page)[0] == "Grasping"
        page.locator("#matrix button.cell[data-row='Transporting'][data-col='LocationQuery']").click()
        page.wait_for_selector("#cell-table tbody tr")
        assert page.locator("#cell-table tbody tr").count() == 2
        shot(page, "reasoning-factory")


def test_summary_donuts_show_the_api_figures(live: Live, browser: Any):
    memory = require_sample(live, "pr2_pick_and_place")
    api = live.get(f"/analytics/summary?memory={memory}")
    with opened(browser, f"{live.base}/ui/summary?memory={memory}") as (page, _):
        page.wait_for_selector("#pie-time .main-svg")
        assert page.locator("#pie-counts g.slice").count() == 2
        assert page.locator("#pie-time g.slice").count() == 2
        figures = page.locator("#figures")
        assert figures.get_attribute("data-n-actions") == str(api["n_actions"])
        assert figures.get_attribute("data-n-reasoning") == str(api["n_reasoning"])
        assert (
            f"{api['n_reasoning']} reasoning tasks, {api['n_actions']} actions"
            in page.locator("#cap-counts").inner_text()
        )
        shot(page, "summary-pr2")


def test_the_pages_plotly_has_every_trace_type_they_draw_and_no_other(live: Live, browser: Any):
    """The modules `make install` builds (service/plotly_bundle): the 2-D traces when a page first
    draws, the 3-D ones registered into the same Plotly by `RM.plotly3d()`."""
    memory = require_sample(live, "pr2_pick_and_place")
    bundles = json.loads((ROOT / "service" / "plotly_bundle" / "traces.json").read_text())
    package = json.loads((ROOT / "service" / "plotly_bundle" / "package.json").read_text())
    traces = "Object.keys(Plotly.PlotSchema.get().traces).sort()"
    with opened(browser, f"{live.base}/ui/summary?memory={memory}") as (page, _):
        page.wait_for_selector("#pie-time .main-svg")
        assert page.evaluate(traces) == sorted(bundles["plotly"])
        assert page.evaluate("Plotly.version") == package["devDependencies"]["plotly.js"]
        same = page.evaluate(
            "(async () => { const before = Plotly; const p = await RM.plotly3d();"
            " return p === before && p === window.Plotly; })()"
        )
        assert same  # one Plotly: the 3-D traces are registered into it
        assert page.evaluate(traces) == sorted(bundles["plotly"] + bundles["plotly-3d"])


# ----------------------------------------------------------------------------- memory view
def test_memory_view_trajectory_marks_action_boundaries(live: Live, browser: Any):
    memory = require_sample(live, "pr2_pick_and_place")
    has_traj = "/memories/{memory_id}/trajectory" in live.get("/openapi.json")["paths"]
    with opened(browser, f"{live.base}/ui/memories/{memory}") as (page, _):
        page.wait_for_selector("#gantt .main-svg")
        assert page.locator("#tree .node.failed").count() == 3
        status = page.locator("#traj-status").inner_text()
        if not has_traj:
            assert "no trajectory endpoint" in status
            return
        assert int(page.locator("#trajectory").get_attribute("data-samples")) > 0
        assert re.search(r"[1-9]\d* action boundaries marked", status), status
        leaf = page.locator("#tree .leaf").first
        leaf.click()
        page.locator("#traj-action").click()
        page.wait_for_function("document.querySelector('#traj-status').innerText.includes('poses;')")
        shot(page, "memory-pr2-trajectory")


def test_memory_view_esec_of_an_action(live: Live, browser: Any):
    memory = require_sample(live, "pouring_milk")
    with_esec = live.get(f"/analytics/memories/{memory}/timeline")["esec_actions"]
    assert with_esec, "the spatial parsers produced no ESEC for the pouring sample"
    with opened(browser, f"{live.base}/ui/memories/{memory}#action-{with_esec[0]}", allowed=[(r"/esec", 404)]) as (
        page,
        _,
    ):
        page.wait_for_selector("#esec table.esec")
        assert page.locator("#esec table.esec th[rowspan]").count() >= 1
        shot(page, "memory-pouring-esec")


# ----------------------------------------------------------------------------- memories list, upload
def test_memories_list_filters(live: Live, browser: Any):
    without = [m["id"] for m in live.get("/memories?has_failures=false")["items"]]
    with opened(browser, f"{live.base}/ui/memories") as (page, _):
        total = live.get("/memories")["total"]
        assert page.locator("#memories tbody tr").count() == total
        page.fill("#filters input[name=agent]", "Boxy")
        page.click("#filters button[type=submit]")
        page.wait_for_selector(READY, state="attached")
        assert page.eval_on_selector_all("#memories tbody tr", "rs => rs.map(r => r.dataset.id)") == ["mem-2"]
        page.fill("#filters input[name=agent]", "")
        page.select_option("#filters select[name=has_failures]", "false")
        page.click("#filters button[type=submit]")
        page.wait_for_selector(READY, state="attached")
        assert page.eval_on_selector_all("#memories tbody tr", "rs => rs.map(r => r.dataset.id)") == without
        page.locator("#memories tbody input[type=checkbox]").first.check()
        assert page.locator("[data-go=errors]").is_enabled()


def test_upload_by_drop_shows_problems_inline_then_stores(live: Live, browser: Any):
    bad = memory_doc("dropped")
    bad["events"][1]["type"] = "PushEvent"
    allowed = [(r"/memories$", 422)]
    with opened(browser, f"{live.base}/ui/memories", allowed=allowed) as (page, _):
        drop_file(page, "bad.json", json.dumps(bad))
        item = page.wait_for_selector("#upload-errors li[data-pointer='/events/1/type']")
        assert "PushEvent" in item.inner_text()
        assert "422" in page.locator("#upload-status").inner_text()
        shot(page, "upload-problems")
        drop_file(page, "good.json", json.dumps(memory_doc("dropped")))
        page.wait_for_selector("#upload-status.ok")
        page.wait_for_selector("#memories tbody tr[data-id='dropped']")
        assert page.locator("#upload-errors").is_hidden()
    assert live.http.delete("/memories/dropped").status_code == 204


# ----------------------------------------------------------------------------- query console
def test_query_console_examples_and_pose_rows(live: Live, browser: Any):
    memory = require_sample(live, "pr2_pick_and_place")
    has_query = "/query" in live.get("/openapi.json")["paths"]
    with opened(browser, f"{live.base}/ui/query") as (page, _):
        assert page.locator("#examples button").count() >= 3
        page.locator("#examples button").nth(1).click()
        assert page.locator("textarea[name=q]").input_value().strip()
        query = {
            "find": {"actions": {"type": "PuttingDown"}},
            "at": "end",
            "pose": {"frame": "base_link", "relative_to": "map"},
        }
        page.select_option("select[name=lang]", "json")
        page.fill("textarea[name=q]", json.dumps(query))
        page.fill("input[name=memory]", memory)
        page.click("#query-form button[type=submit]")
        if not has_query:
            page.wait_for_selector("#status.warn")
            return
        page.wait_for_selector("#status.ok")
        assert page.locator("#results tbody tr").count() >= 1
        page.wait_for_selector("#query-plot .main-svg")
        shot(page, "query-put-down")
