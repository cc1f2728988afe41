"""The memory page of a big plan log in Chromium: a virtualised action tree whose collapsed
subtrees are built when opened, keyboard and hash navigation to a deep action, and a WebGL
timeline with every action on it.

The log is made here (no shared data needed): a CRAM-like hierarchy of a few thousand actions,
five levels deep, some failed. Pages run offline (`tests.browser`).
"""

from __future__ import annotations

from typing import Any

import pytest

from tests.browser import (
    LiveApp,
    live_fixture,
    opened,
    require_chromium,
    tree_dom_rows,
    tree_in_view,
    tree_rows,
)

pytestmark = pytest.mark.browser
import playwright.sync_api  # noqa: E402,F401 - a dev dependency: missing means a broken install

require_chromium()

MEMORY = "plan-log"
TASKS, FANOUT, DEPTH = 12, 4, 5  # 12 × (1 + 4 + 16 + 64 + 256) = 4,092 actions


def plan_log() -> dict[str, Any]:
    """Tasks with FANOUT sub-actions per level down to DEPTH levels; every 37th action failed."""
    actions: list[dict[str, Any]] = []

    def add(parent: str | None, level: int, start: float, span: float) -> None:
        aid = f"act{len(actions)}"
        action: dict[str, Any] = {"id": aid, "type": f"Level{level}", "start": start, "end": start + span}
        action["status"] = "failed" if len(actions) % 37 == 5 else "succeeded"
        if action["status"] == "failed":
            action["failures"] = [{"id": f"f{aid}", "type": "GraspFailed", "time": start + span / 2}]
        if parent:
            action["parent"] = parent
        actions.append(action)
        if level + 1 < DEPTH:
            for k in range(FANOUT):
                add(aid, level + 1, start + k * span / FANOUT, span / FANOUT)

    for task in range(TASKS):
        add(None, 0, task * 1024.0, 1000.0)
    end = TASKS * 1024.0
    return {
        "format": "robomemory/1",
        "memory": {"id": MEMORY, "name": "a long plan log", "agent": "PR2", "start": 0.0, "end": end},
        "actions": actions,
    }


def load(live: LiveApp) -> None:
    live.post_memory(plan_log())


live = live_fixture("big-memory-store", LiveApp, load)


def row(page: Any, action_id: str) -> Any:
    return page.locator(f"#tree li[id='action-{action_id}']")


def test_a_collapsed_subtree_is_built_when_opened_and_dropped_when_closed(live: LiveApp, browser: Any):
    actions = plan_log()["actions"]
    # opened two levels deep: a level-2 action is shown collapsed, its children are no rows yet
    collapsed = next(a for a in actions if a["type"] == "Level2")
    kids = [a["id"] for a in actions if a.get("parent") == collapsed["id"]]
    with opened(browser, f"{live.base}/ui/memories/{MEMORY}") as (page, _):
        before = tree_rows(page)
        assert len(before) == TASKS * (1 + FANOUT + FANOUT**2)
        assert row(page, collapsed["id"]).get_attribute("aria-expanded") == "false"
        assert not set(kids) & {r.id for r in before}
        row(page, collapsed["id"]).locator(".toggle").click()
        assert row(page, collapsed["id"]).get_attribute("aria-expanded") == "true"
        after = tree_rows(page)
        at = [r.id for r in after].index(collapsed["id"])
        assert [r.id for r in after[at + 1 : at + 1 + FANOUT]] == kids  # right below it, by start time
        assert {r.depth for r in after[at + 1 : at + 1 + FANOUT]} == {3}
        assert page.locator(f"#tree li[id='action-{kids[0]}']").get_attribute("aria-level") == "4"
        # the keyboard closes it again (← on an open row) and opens it (→)
        row(page, collapsed["id"]).focus()
        page.keyboard.press("ArrowLeft")
        assert row(page, collapsed["id"]).get_attribute("aria-expanded") == "false"
        assert len(tree_rows(page)) == len(before)
        row(page, collapsed["id"]).focus()
        page.keyboard.press("ArrowRight")
        assert row(page, collapsed["id"]).get_attribute("aria-expanded") == "true"


def test_expand_all_keeps_a_window_of_rows_and_reaches_the_last_action(live: LiveApp, browser: Any):
    actions = plan_log()["actions"]
    with opened(browser, f"{live.base}/ui/memories/{MEMORY}") as (page, _):
        page.locator("#expand-all").click()
        assert tree_dom_rows(page) < 300, "one element per action would not be virtualised"
        rows = tree_rows(page)
        assert [r.id for r in rows] == [a["id"] for a in actions]  # depth first, siblings by start
        assert sum(r.status == "failed" for r in rows) == sum(a["status"] == "failed" for a in actions)
        # End moves the focus to the last row: the tree scrolls its box there and draws it
        row(page, rows[0].id).focus()
        page.keyboard.press("End")
        last = actions[-1]["id"]
        page.wait_for_function(f"document.activeElement && document.activeElement.id === 'action-{last}'")
        assert last in tree_in_view(page)
        assert row(page, last).get_attribute("data-row") == str(len(actions) - 1)
        page.keyboard.press("ArrowUp")
        assert page.evaluate("document.activeElement.dataset.id") == rows[-2].id


def test_a_link_to_a_deep_action_opens_its_ancestors_and_scrolls_to_it(live: LiveApp, browser: Any):
    actions = plan_log()["actions"]
    deep = [a for a in actions if a["type"] == f"Level{DEPTH - 1}"][-7]  # near the end, four levels down
    with opened(browser, f"{live.base}/ui/memories/{MEMORY}#action-{deep['id']}") as (page, _):
        page.wait_for_selector(f"#selected table[data-action='{deep['id']}']")
        selected = row(page, deep["id"])
        assert selected.locator(".node.selected").count() == 1
        assert selected.get_attribute("aria-selected") == "true"
        assert deep["id"] in tree_in_view(page)
        shown = {r.id: r for r in tree_rows(page)}
        chain, parent = [], deep.get("parent")
        by_id = {a["id"]: a for a in actions}
        while parent:
            chain.append(parent)
            parent = by_id[parent].get("parent")
        assert all(shown[p].depth == DEPTH - 2 - i for i, p in enumerate(chain))  # every ancestor opened
        assert tree_dom_rows(page) < 300


def test_the_timeline_of_a_big_memory_is_one_webgl_layer_with_every_action(live: LiveApp, browser: Any):
    actions = plan_log()["actions"]
    with opened(browser, f"{live.base}/ui/memories/{MEMORY}") as (page, _):
        traces = page.evaluate(
            "document.getElementById('gantt')._fullData"
            ".map((t) => [t.type, t.name, t.x.filter((x) => x !== null).length])"
        )
        gl = [t for t in traces if t[1].startswith("action")]
        assert gl and {t[0] for t in gl} == {"scattergl"}, traces
        assert sum(n for _, _, n in gl) == 2 * len(actions)  # each action a segment [start, end]
        assert page.locator("#gantt canvas").count() >= 1
        assert page.evaluate("!!document.querySelector('#gantt canvas').getContext('webgl')")
