"""The memory view in a real browser: annotations get their own timeline lane, and the
"Annotations vs derived" panel shows what `GET /memories/{id}/agreement` answers.

On a shared pancake episode (skipped without the shared data) and on a small v1 memory whose one
annotation no derived grasp matches. Pages run offline and must load without any error
(`tests.browser.opened`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.browser import DESKTOP, PHONE, LiveApp, live_fixture, opened, require_chromium, shot
from tests.factories import memory_doc

pytestmark = pytest.mark.browser
import playwright.sync_api  # noqa: E402,F401 - a dev dependency: missing means a broken install

PANCAKE = Path(__file__).resolve().parents[1].parent / "shared/data/knowrob_data/logs/simulation/pancakemaking_full"

require_chromium()


def load(live: LiveApp) -> None:
    live.post_memory(memory_doc("mem-1"))
    bare = memory_doc("bare")
    bare["annotations"] = []
    live.post_memory(bare)
    path = PANCAKE / "pf_1.owl"
    if path.exists():
        r = live.http.post(
            "/memories/import?format=knowrob-owl&filename=pf_1.owl",
            headers={"Content-Type": "application/octet-stream"},
            content=path.read_bytes(),
        )
        assert r.status_code == 201, r.text
        live.pancake = r.json()["id"]  # type: ignore[attr-defined]


live = live_fixture("agreement-store", LiveApp, load)


def gantt(page: Any) -> dict[str, Any]:
    """Lanes (y categories) and, per lane, how many bars the timeline drew."""
    return page.evaluate(
        """() => {
          const div = document.getElementById('gantt');
          const bars = {};
          for (const t of div.data) if (t.type === 'bar') t.y.forEach((y) => { bars[y] = (bars[y] || 0) + 1; });
          return {lanes: div.layout.yaxis.categoryarray, bars};
        }"""
    )


def shown_figures(page: Any) -> tuple[str, str, int]:
    page.wait_for_function("document.querySelector('#agreement-status').innerText.includes('precision')")
    box = page.locator("#agreement")
    return (
        box.get_attribute("data-precision"),
        box.get_attribute("data-recall"),
        page.locator("#agreement-pairs tbody tr").count(),
    )


@pytest.mark.parametrize("viewport", [DESKTOP, PHONE], ids=["desktop", "phone"])
def test_pancake_annotations_lane_and_agreement(live: LiveApp, browser: Any, viewport: dict[str, int]):
    memory = getattr(live, "pancake", None)
    if memory is None:
        pytest.skip(f"shared pancake episode not found in {PANCAKE}")
    api = live.get(f"/memories/{memory}/agreement?annotation=GraspingSomething&derived=Grasping")
    assert (api["precision"], api["recall"], api["matched"]) == (1.0, 1.0, 2)
    with opened(browser, f"{live.base}/ui/memories/{memory}", viewport) as (page, _):
        page.wait_for_selector("#gantt .main-svg")
        drawn = gantt(page)
        lane = [name for name in drawn["lanes"] if "GraspingSomething" in name]
        assert len(lane) == 1 and drawn["bars"][lane[0]] == 2  # the two annotated holds, one lane
        derived = [i for i, n in enumerate(drawn["lanes"]) if "Grasping" in n and n != lane[0]]
        assert drawn["lanes"].index(lane[0]) < min(derived)  # labels above what was derived
        assert page.locator("#agreement-section").is_visible()
        precision, recall, rows = shown_figures(page)
        assert (float(precision), float(recall), rows) == (1.0, 1.0, 2)
        text = page.locator("#agreement-pairs").inner_text()
        assert "Spatula" in text and "Cup" in text and "no match" not in text
        shot(page, f"memory-pancake-agreement-{viewport['width']}")


def test_unmatched_annotation_and_threshold(live: LiveApp, browser: Any):
    """mem-1 labels a 0.5 s grasp the derivation sees as a 7 s hold: no match at IoU 0.5, a
    match once the threshold is low enough — the page follows the API either way."""
    with opened(browser, f"{live.base}/ui/memories/mem-1") as (page, _):
        page.wait_for_selector("#gantt .main-svg")
        assert any("GraspingSomething" in n for n in gantt(page)["lanes"])
        precision, recall, rows = shown_figures(page)
        api = live.get("/memories/mem-1/agreement?annotation=GraspingSomething&derived=Grasping")
        assert (float(precision), float(recall)) == (api["precision"], api["recall"]) == (0.0, 0.0)
        assert rows == 2 and page.locator("#agreement-pairs").inner_text().count("no match") == 2
        page.fill("#agreement-form input[name=min_iou]", "0.05")
        page.locator("#agreement-form button[type=submit]").click()
        page.wait_for_function("document.querySelector('#agreement').dataset.recall === '1'")
        assert page.locator("#agreement-pairs tbody tr").count() == 1


def test_memory_without_annotations_has_no_panel(live: LiveApp, browser: Any):
    with opened(browser, f"{live.base}/ui/memories/bare") as (page, _):
        page.wait_for_selector("#gantt .main-svg")
        assert not page.locator("#agreement-section").is_visible()
        assert not any(n.startswith(("annotation", "Ann ")) for n in gantt(page)["lanes"])
