"""The memory view in a real browser: the spatial relations panel lists every registered calculus
(a calculus registered while the service runs shows up too) and draws a chosen relation; the
affordances panel shows each object's class and probabilities as the API answers them."""

from __future__ import annotations

from typing import Any

import pytest

from parsers.spatial import registry
from parsers.spatial.affordance import kitchen
from tests.browser import DESKTOP, PHONE, LiveApp, live_fixture, opened, overflow, require_chromium, shot
from tests.test_relation_registry import NEAR

pytestmark = pytest.mark.browser
import playwright.sync_api  # noqa: E402,F401 - a dev dependency: missing means a broken install

require_chromium()

SCENE = "kitchen-9100"


def load(live: LiveApp) -> None:
    live.post_memory(kitchen.generate(9100))


live = live_fixture("relations-ui-store", LiveApp, load)


def summary_keys(page: Any) -> dict[str, str]:
    page.wait_for_selector("#relations[data-ready]", state="attached")
    return dict(
        page.eval_on_selector_all(
            "#relations-summary tbody tr", "rows => rows.map(r => [r.dataset.key, r.querySelector('td.num').innerText])"
        )
    )


def test_relations_panel_enumerates_the_registry(browser, live):
    with registry.registered(NEAR), opened(browser, f"{live.base}/ui/memories/{SCENE}") as (page, _):
        keys = summary_keys(page)
        api = live.get(f"/memories/{SCENE}/relations/summary")
        expected = {r["key"]: r["intervals"] for c in api["calculi"] for r in c["relations"]}
        assert {k: None if v == "–" else int(v.replace(",", "")) for k, v in keys.items()} == expected
        assert {"near.Near", "inference.On", "multiobject.Between", "learned.Left"} <= set(keys)
        page.select_option("#relation-select", "inference.Above")
        page.click("#relations-form button[type=submit]")
        page.wait_for_function(
            "document.querySelector('#relations-status').innerText.includes('intervals of inference.Above')"
        )
        drawn = int(page.locator("#relations-chart").get_attribute("data-intervals"))
        assert drawn == live.get(f"/memories/{SCENE}/relations?relation=inference.Above&limit=10000")["total"] > 0
        page.select_option("#relation-select", "learned.Left")  # computed on request, not counted
        page.click("#relations-form button[type=submit]")
        page.wait_for_function(
            "/intervals of learned.Left|never holds/.test(document.querySelector('#relations-status').innerText)"
        )
        drawn = int(page.locator("#relations-chart").get_attribute("data-intervals"))
        assert drawn == live.get(f"/memories/{SCENE}/relations?relation=learned.Left&limit=10000")["total"]
        shot(page, "relations-panel")


@pytest.mark.parametrize("viewport", [DESKTOP, PHONE], ids=["desktop", "phone"])
def test_affordances_panel_shows_the_api_answer(browser, live, viewport):
    with opened(browser, f"{live.base}/ui/memories/{SCENE}?model=kitchen", viewport) as (page, _):
        page.wait_for_selector("#affordances[data-ready]", state="attached")
        api = live.get(f"/memories/{SCENE}/affordances?model=kitchen")
        rows = page.eval_on_selector_all(
            "#affordance-table tbody tr", "rs => rs.map(r => [r.dataset.object, r.dataset.class])"
        )
        assert dict(rows) == {o["id"]: o["class"] or "" for o in api["objects"]}
        assert "hand" not in dict(rows)  # an observed node, not classified
        status = page.locator("#affordances-status").inner_text()
        assert f"{api['agreement']['with_expected']} of {api['agreement']['scored']} objects" in status
        assert overflow(page) == 0
        shot(page, f"affordances-{viewport['width']}")


def test_affordances_panel_shows_why_the_default_model_abstains(browser, live):
    """The default model reads contacts; a generated scene has none: every object without a
    class, the reason on the page."""
    with opened(browser, f"{live.base}/ui/memories/{SCENE}", DESKTOP) as (page, _):
        page.wait_for_selector("#affordances[data-ready]", state="attached")
        api = live.get(f"/memories/{SCENE}/affordances")
        assert not api["domain"]["in_domain"] and api["objects"]
        flags = page.eval_on_selector_all("#affordance-table tbody tr", "rs => rs.map(r => r.dataset.abstained)")
        assert flags == ["true"] * len(api["objects"])
        assert api["domain"]["reason"] in page.locator("#affordances-status").inner_text()
        assert api["domain"]["reason"] in page.locator("#affordance-table").inner_text()
