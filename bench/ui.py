"""Benchmark: dashboards with 100 memories and 10,000 actions, and the page of one memory of 4,281
actions, rendered in Debian's Chromium.

    .venv/bin/python bench/ui.py [--quick]

Synthetic memories (100 actions each, a two-level hierarchy, ~10 % failed with one of eight
failure types, a few reasoning tasks) are written straight into a temporary SQLite store — the
parsers are not what is measured — and the real app is served by uvicorn on a loopback port.
Measured: wall time from navigation to the page's "ready" mark (data fetched, table or chart
rendered) for the error matrix over every memory (rows by type and by task), the reasoning
matrix, the summary donuts (Plotly parsed cold, as in a fresh browser profile) and the memories
list showing all of them; and the memory page (timeline, action tree, trajectory) of a CRAM-like
log of 4,281 actions (the shared PR2 CRAM log tripled, as the acceptance tests build it; a
synthetic CRAM-like log of as many actions without the shared data), imported over HTTP
(`memory_page_ready_s`: its tree and its WebGL timeline drawn, target <= 1.5 s;
`memory_page_tree_s`: the action tree alone, which needs no chart library;
`memory_page_complete_s`, not with --quick: the trajectory and relations too;
`memory_page_warm_s`: tree and timeline for a returning visitor, whose browser profile keeps
the content-hashed static files and V8's compiled code of them). The baseline, in the same process
and browser, is the same page over 10 memories (1,000 actions), or a 100-action log.

Every load but the warm one is cold: a fresh browser context, empty caches, Plotly's bundle
fetched, parsed and run. Times run from navigation to the page's mark attribute; navigation
returns on commit, so they are not padded up to the load event. The memory page marks `tree`
and `usable` once the frame that shows them is painted (the task after that frame's animation
frame: in headless Chromium without a GPU that includes SwiftShader compiling the WebGL
shaders and rasterising the canvas, a few hundred ms), and sets a performance mark at that
moment: its time on the page's clock is taken, not the moment Playwright's polling (every
few hundred ms while the page is busy) sees the attribute. One more cold load of the big memory
page prints its phases from the page's `rm:*` marks (data fetched, tree painted, Plotly
evaluated, timeline drawn, usable) and when Playwright saw it. Median of several loads (one
with --quick). The last line is `key=value` figures.
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

# the repository in place of bench/ on the path: bench/http.py would shadow the standard library's http
sys.path[0] = str(Path(__file__).resolve().parents[1])

from playwright.sync_api import sync_playwright  # noqa: E402

from memories.store.sqlite import SQLiteStore  # noqa: E402
from memories.validation import parse_memory  # noqa: E402
from service.app import create_app  # noqa: E402
from service.config import Settings  # noqa: E402
from tests.browser import CHROMIUM, CHROMIUM_ARGS, launch, serving  # noqa: E402

ACTION_TYPES = ("Navigating", "Grasping", "Lifting", "Placing", "Perceiving", "Opening", "Closing", "Pouring")
FAILURE_TYPES = (
    "Collision",
    "ManipulationPoseUnreachable",
    "ObjectNotFound",
    "TFCacheError",
    "GraspFailed",
    "NavigationPoseUnreachable",
    "ObjectLost",
    "Timeout",
)
GOALS = ("PICKED", "PUT", "IN-HAND", "SEEN", "OPENED")
MEMORIES, ACTIONS_PER_MEMORY, BASELINE_MEMORIES = 100, 100, 10
VIEWPORT = {"width": 1280, "height": 800}


def synthetic(memory_id: str, n_actions: int, rng: random.Random) -> dict[str, Any]:
    """One v1 memory: top-level tasks with leaf actions, some failed, a few reasoning tasks."""
    actions: list[dict[str, Any]] = []
    t, parent = 0.0, None
    for i in range(n_actions):
        if i % 10 == 0:
            parent = f"task{i}"
            goal = f"(OBJECT-{GOALS[(i // 10) % len(GOALS)]} ?OBJ)"
            actions.append(
                {"id": parent, "type": "Transporting", "start": t, "end": t + 10.0, "status": "succeeded", "goal": goal}
            )
            continue
        fails = rng.random() < 0.1
        action = {"id": f"a{i}", "type": rng.choice(ACTION_TYPES), "start": t, "end": t + 0.9, "parent": parent}
        action["status"] = "failed" if fails else "succeeded"
        if fails:
            action["failures"] = [
                {"id": f"f{i}", "type": rng.choice(FAILURE_TYPES), "time": t + 0.5, "handler": "retry"}
            ]
        actions.append(action)
        t += 1.0
    reasoning = [{"id": f"r{k}", "type": "LocationQuery", "start": k * 7.0, "end": k * 7.0 + 0.2} for k in range(10)]
    return {
        "format": "robomemory/1",
        "memory": {"id": memory_id, "name": f"synthetic {memory_id}", "agent": "PR2", "start": 0.0, "end": t + 10.0},
        "actions": actions,
        "reasoning": reasoning,
    }


#: the big memory page: a CRAM-like log of this many actions (a plan log of a long run)
BIG_ACTIONS, SMALL_ACTIONS = 4_281, 100


def cram_like(memory_id: str, n_actions: int, rng: random.Random) -> dict[str, Any]:
    """A CRAM-like plan log: top-level tasks, each with sub-tasks of leaf actions (four levels:
    task, sub-task, action, motion), ~8 % failed with a failure and its handler, force events
    at the leaves, and the base's pose at 10 Hz over the whole run."""
    actions: list[dict[str, Any]] = []
    t = 0.0
    stack: list[str] = []
    while len(actions) < n_actions:
        depth = len(actions) % 4 if len(actions) % 40 else 0
        depth = min(depth, len(stack))
        stack = stack[:depth]
        aid = f"a{len(actions)}"
        kind = ("Transporting", "Fetching", rng.choice(ACTION_TYPES), "Reaching")[depth]
        span = (40.0, 12.0, 3.0, 0.8)[depth]
        action: dict[str, Any] = {"id": aid, "type": kind, "start": t, "end": t + span, "status": "succeeded"}
        if stack:
            action["parent"] = stack[-1]
        if depth == 0:
            action["goal"] = f"(OBJECT-{GOALS[len(actions) % len(GOALS)]} ?OBJ)"
        if depth >= 2 and rng.random() < 0.08:
            action["status"] = "failed"
            action["failures"] = [
                {"id": f"f{len(actions)}", "type": rng.choice(FAILURE_TYPES), "time": t + span / 2, "handler": "retry"}
            ]
        actions.append(action)
        stack.append(aid)
        t += 0.5 if depth < 3 else 1.0
    end = t + 40.0
    events = [
        {"id": f"e{k}", "type": "ContactEvent" if k % 2 == 0 else "LeavingContactEvent", "time": 1.0 + 2.0 * k,
         "objects": ["gripper", "cup"]}
        for k in range(int(end // 4))
    ]  # fmt: skip
    n = int(end * 10)
    ts = [0.1 * i for i in range(n)]
    return {
        "format": "robomemory/1",
        "memory": {"id": memory_id, "name": f"CRAM-like {memory_id}", "agent": "PR2", "start": 0.0, "end": end},
        "objects": [{"id": "gripper", "type": "Gripper"}, {"id": "cup", "type": "Cup"}],
        "actions": actions,
        "events": events,
        "poses": [
            {
                "frame": "base_link",
                "parent": "map",
                "t": ts,
                "position": [[0.001 * i, 0.0, 0.0] for i in range(n)],
                "orientation": [[0.0, 0.0, 0.0, 1.0]] * n,
            }
        ],
    }


def import_cram_like(base: str) -> str | None:
    """The 4,281-action CRAM-like log of the acceptance tests (the shared PR2 pick-and-place CRAM
    log, three copies one after the other, failures retyped and added), imported over HTTP as a
    user would: its memory id, or None without the shared data (the synthetic log stands in)."""
    import httpx

    from tests.test_accept_ui import CRAM_LOG, cram_like

    if not CRAM_LOG.exists():
        return None
    data = cram_like().serialize(format="xml")
    r = httpx.post(
        f"{base}/memories/import?format=knowrob-owl",
        content=data.encode() if isinstance(data, str) else data,
        timeout=600,
    )
    r.raise_for_status()
    return r.json()["id"]


def fill(store: SQLiteStore) -> list[str]:
    rng = random.Random(0)
    ids = [f"bench-{k:03d}" for k in range(MEMORIES)]
    for mid in ids:
        store.put_memory(parse_memory(synthetic(mid, ACTIONS_PER_MEMORY, rng)), {})
    for mid, n in (("cram-big", BIG_ACTIONS), ("cram-small", SMALL_ACTIONS)):
        store.put_memory(parse_memory(cram_like(mid, n, rng)), {})
    return ids


#: the page's own clock: when its `rm:<mark>` performance mark was set (ms since the epoch), or null
MARKED_AT = """(name) => {
  const m = performance.getEntriesByName(name)[0];
  return m ? performance.timeOrigin + m.startTime : null;
}"""


def load_page(context: Any, url: str, check: str, mark: str) -> tuple[float, dict[str, float]]:
    """Seconds from navigation to `main[data-<mark>]` in a new page of `context`, and the page's
    own `rm:*` performance marks (seconds from its navigation start; `seen` is when Playwright
    saw the mark attribute). Navigation returns on commit, so the time is to the mark, not to
    the load event. Where the page also sets a performance mark `rm:<mark>` (the memory page,
    after the frame that shows what it marks is painted), that moment on the page's clock is
    the time; otherwise the moment Playwright's polling sees the attribute (later, by up to
    its polling interval)."""
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    t0, wall = time.perf_counter(), time.time()
    page.goto(url, wait_until="commit")
    page.wait_for_selector(f"main[data-{mark}]", state="attached", timeout=60_000)
    seen = time.perf_counter() - t0
    n = page.locator(check).count()
    marks = page.evaluate(
        "Object.fromEntries(performance.getEntriesByType('mark').filter((m) => m.name.startsWith('rm:'))"
        ".map((m) => [m.name.slice(3), m.startTime / 1000]))"
    )
    marked_at = page.evaluate(MARKED_AT, f"rm:{mark}")
    page.close()
    if errors or n == 0:
        raise RuntimeError(f"{url}: {errors or 'nothing rendered'}")
    return (seen if marked_at is None else marked_at / 1000 - wall), {**marks, "seen": seen}


def time_to_ready(browser: Any, url: str, check: str, mark: str = "ready") -> float:
    """Seconds to `main[data-<mark>]` in a fresh context (an empty cache, as a first visit):
    `ready` when everything is drawn, `usable` (the memory page) when its tree and timeline are."""
    return cold_load(browser, url, check, mark)[0]


def cold_load(browser: Any, url: str, check: str, mark: str) -> tuple[float, dict[str, float]]:
    context = browser.new_context(viewport=VIEWPORT)
    try:
        return load_page(context, url, check, mark)
    finally:
        context.close()


def median_time(browser: Any, url: str, check: str, repeats: int, mark: str = "ready") -> float:
    return statistics.median(time_to_ready(browser, url, check, mark) for _ in range(repeats))


def warm_time(playwright: Any, url: str, check: str, repeats: int, mark: str) -> float:
    """Median seconds to the mark for a returning visitor: a browser with a profile on disk (as
    a user's is; a fresh context keeps no compiled code) that loaded the page three times, so
    its HTTP cache holds the static files and its code cache what V8 compiled of them (Chromium
    keeps a script's code from its second run on)."""
    with tempfile.TemporaryDirectory() as profile:
        context = playwright.chromium.launch_persistent_context(
            profile, executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True, viewport=VIEWPORT
        )
        try:
            for _ in range(3):
                load_page(context, url, check, mark)
            return statistics.median(load_page(context, url, check, mark)[0] for _ in range(repeats))
        finally:
            context.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one load per page instead of five")
    args = ap.parse_args()
    repeats = 1 if args.quick else 5
    with tempfile.TemporaryDirectory() as tmp:
        store = SQLiteStore(tmp)
        t0 = time.perf_counter()
        ids = fill(store)
        print(
            f"stored {len(ids)} memories, {len(ids) * ACTIONS_PER_MEMORY} actions in {time.perf_counter() - t0:.1f} s"
        )
        few = ",".join(ids[:BASELINE_MEMORIES])
        try:
            with serving(create_app(Settings(), store)) as base, sync_playwright() as p:
                browser = launch(p)
                big = import_cram_like(base) or "cram-big"
                print(f"big memory: {big}", file=sys.stderr)
                time_to_ready(browser, f"{base}/ui/errors?memory={few}", "#matrix tbody tr")  # warm-up
                figures = {
                    "errors_all_s": median_time(browser, f"{base}/ui/errors", "#matrix tbody tr", repeats),
                    "errors_baseline_s": median_time(
                        browser, f"{base}/ui/errors?memory={few}", "#matrix tbody tr", repeats
                    ),
                    "errors_by_task_all_s": median_time(
                        browser, f"{base}/ui/errors?rows=task", "#matrix tbody tr", repeats
                    ),
                    "reasoning_all_s": median_time(browser, f"{base}/ui/reasoning", "#matrix tbody tr", repeats),
                    "summary_all_s": median_time(browser, f"{base}/ui/summary", "#pie-counts .main-svg", repeats),
                    "list_all_s": median_time(browser, f"{base}/ui/memories?limit=100", "#memories tbody tr", repeats),
                    "list_baseline_s": median_time(
                        browser, f"{base}/ui/memories?limit=10", "#memories tbody tr", repeats
                    ),
                    "memory_page_ready_s": median_time(
                        browser, f"{base}/ui/memories/{big}", "#tree li", repeats, "usable"
                    ),
                    "memory_page_baseline_s": median_time(
                        browser, f"{base}/ui/memories/cram-small", "#tree li", repeats, "usable"
                    ),
                    "memory_page_tree_s": median_time(
                        browser, f"{base}/ui/memories/{big}", "#tree li", repeats, "tree"
                    ),
                    "memory_page_warm_s": warm_time(p, f"{base}/ui/memories/{big}", "#tree li", repeats, "usable"),
                }
                _, phases = cold_load(browser, f"{base}/ui/memories/{big}", "#tree li", "usable")
                if not args.quick:
                    figures["memory_page_complete_s"] = median_time(
                        browser, f"{base}/ui/memories/{big}", "#tree li", repeats
                    )
                browser.close()
        finally:
            store.close()
    print(
        f"error matrix, {MEMORIES} memories / {MEMORIES * ACTIONS_PER_MEMORY} actions: {figures['errors_all_s']:.3f} s"
    )
    print(f"error matrix, {BASELINE_MEMORIES} memories (baseline): {figures['errors_baseline_s']:.3f} s")
    print(f"memories list, 100 rows: {figures['list_all_s']:.3f} s")
    print(f"memories list, 10 rows (baseline): {figures['list_baseline_s']:.3f} s")
    ratio_errors = figures["errors_all_s"] / figures["errors_baseline_s"]
    ratio_list = figures["list_all_s"] / figures["list_baseline_s"]
    print(
        f"error matrix by task, reasoning matrix, summary donuts over all: {figures['errors_by_task_all_s']:.3f} s, "
        f"{figures['reasoning_all_s']:.3f} s, {figures['summary_all_s']:.3f} s"
    )
    print(
        f"memory page, {BIG_ACTIONS:,} actions: {figures['memory_page_ready_s']:.3f} s "
        f"({SMALL_ACTIONS} actions, baseline: {figures['memory_page_baseline_s']:.3f} s)"
    )
    print(
        "memory page, one cold load, seconds from navigation to: "
        + ", ".join(f"{name} {at:.3f}" for name, at in sorted(phases.items(), key=lambda kv: kv[1]))
        + f" (warm, a returning visitor: {figures['memory_page_warm_s']:.3f} s)"
    )
    ratio_memory = figures["memory_page_ready_s"] / figures["memory_page_baseline_s"]
    worst = max(v for k, v in figures.items() if k.endswith("_all_s"))
    print(
        " ".join(f"{k}={v:.3f}" for k, v in figures.items())
        + f" ratio_errors_vs_baseline={ratio_errors:.2f} ratio_list_vs_baseline={ratio_list:.2f}"
        + f" memory_page_ratio_vs_baseline={ratio_memory:.2f} memory_page_actions={BIG_ACTIONS}"
        + f" memory_page_under_1_5s={figures['memory_page_ready_s'] <= 1.5}"
        + f" memories={MEMORIES} actions={MEMORIES * ACTIONS_PER_MEMORY} under_2s={worst < 2.0} repeats={repeats}"
    )


if __name__ == "__main__":
    main()
