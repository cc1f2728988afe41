"""Acceptance of the dashboards on *other* CRAM-like logs, as the independent check would run it.

The store holds the shared CRAM pick-and-place log, a CRAM-like log made from it with rdflib
(a failure class renamed, one dropped, a new one added on base movements, the whole tree
copied three times one after another: thousands of actions), the RoboSherlock log (no failures,
no reasoning) and the samples with reasoning tasks and ESEC. Every expected count is taken from
the raw OWL graph with rdflib, never from the importer. Pages run offline (`tests.browser`).
"""

from __future__ import annotations

import json
import re
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from tests.browser import (
    DESKTOP,
    PHONE,
    READY,
    LiveApp,
    check_rarest_column_cell,
    column_totals,
    contrasts,
    drop_file,
    live_fixture,
    opened,
    overflow,
    owl_failure_counts,
    rendered_matrix,
    require_chromium,
    row_labels,
    settle,
    shot,
    tree_dom_rows,
    tree_rows,
)

pytestmark = pytest.mark.browser
import playwright.sync_api  # noqa: E402,F401 - a dev dependency: missing means a broken install
import rdflib  # noqa: E402

from tests.knowrob import performed_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT.parent / "shared/data/knowrob_data/logs/robots"
CRAM_LOG = LOGS / "cram/pick-and-place/cram_log.owl"
SHERLOCK_LOG = LOGS / "robosherlock/table-top-scene/cram_log.owl"
SAMPLES = ROOT / "memories" / "samples"
KNOWROB = rdflib.Namespace("http://knowrob.org/kb/knowrob.owl#")
TIMEPOINT = re.compile(r"timepoint_(-?\d+(?:\.\d+)?)$")
NO_TASK = "(no task)"
AA = 4.5  # WCAG AA contrast for normal text

require_chromium()
if not CRAM_LOG.exists() or not SHERLOCK_LOG.exists():
    pytest.skip(f"shared KnowRob logs missing under {LOGS}", allow_module_level=True)


# ----------------------------------------------------------------------------- a CRAM-like log
def knowrob_type(g: Any, node: Any) -> str:
    (t,) = [t for t in g.objects(node, rdflib.RDF.type) if str(t).startswith(str(KNOWROB))]
    return str(t).removeprefix(str(KNOWROB))


def retype_failures(g: Any, rename: dict[str, str], drop: set[str]) -> None:
    for f in set(g.objects(None, KNOWROB.eventFailure)):
        name = knowrob_type(g, f)
        if name in drop:
            g.remove((None, None, f))
            g.remove((f, None, None))
        elif name in rename:
            g.remove((f, rdflib.RDF.type, KNOWROB[name]))
            g.add((f, rdflib.RDF.type, KNOWROB[rename[name]]))


def add_failures(g: Any, action_class: str, failure_class: str, every: int) -> None:
    for i, action in enumerate(sorted(g.subjects(rdflib.RDF.type, KNOWROB[action_class]))[::every]):
        failure = rdflib.URIRef(f"{action}_added_failure_{i}")
        g.add((failure, rdflib.RDF.type, KNOWROB[failure_class]))
        g.add((action, KNOWROB.eventFailure, failure))


def log_namespace(g: Any) -> str:
    action = next(iter(g.subjects(KNOWROB.eventFailure, None)))
    return str(action).rsplit("#", 1)[0] + "#"


def copied(node: Any, ns: str, k: int, shift: float) -> Any:
    """The node in copy k: log individuals renamed, time points moved `shift` seconds later."""
    if not isinstance(node, rdflib.URIRef) or not str(node).startswith(ns):
        return node
    m = TIMEPOINT.search(str(node))
    if m:
        stamp = f"{float(m.group(1)) + shift:.3f}".rstrip("0").rstrip(".")
        return rdflib.URIRef(f"{ns}timepoint_{stamp}")
    return rdflib.URIRef(f"{node}_copy{k}")


def duplicate(g: Any, copies: int) -> None:
    """Append `copies - 1` copies of every log individual, each episode after the previous one."""
    ns = log_namespace(g)
    times = [float(m.group(1)) for n in set(g.all_nodes()) if (m := TIMEPOINT.search(str(n)))]
    span = max(times) - min(times) + 10.0
    original = [(s, p, o) for s, p, o in g if str(s).startswith(ns)]
    for k in range(1, copies):
        for s, p, o in original:
            g.add((copied(s, ns, k, k * span), p, copied(o, ns, k, k * span)))


def cram_like(copies: int = 3) -> Any:
    g = rdflib.Graph()
    g.parse(CRAM_LOG, format="xml")
    retype_failures(g, {"ManipulationPoseUnreachable": "ArmPoseUnreachable"}, {"TFCacheError"})
    add_failures(g, "BaseMovement", "NavigationGoalInCollision", every=3)
    duplicate(g, copies)
    return g


def owl_task_counts(g: Any, answered_by: dict[str, str]) -> Counter[tuple[str, str]]:
    """(task context, failure type) per failure from the raw graph: the goalContext of the nearest
    action (the failing one or an ancestor by knowrob:subAction) that has one, else its taskContext.
    A failure of a task recorded at several levels counts for the level that answers for the task
    (`answered_by`: nested level id -> answering level id, as `?nested=all` lists them)."""
    parent = {o: s for s, o in g.subject_objects(KNOWROB.subAction)}
    by_name = {str(s).rsplit("#", 1)[-1]: s for s in g.subjects(KNOWROB.startTime, None)}
    counts: Counter[tuple[str, str]] = Counter()
    for raiser, failure in g.subject_objects(KNOWROB.eventFailure):
        action = performed_task(g, raiser) or raiser  # a perform construct's failure is its task's
        name = str(action).rsplit("#", 1)[-1]
        action = by_name.get(answered_by.get(name, name), action)
        node, context = action, None
        while node is not None and context is None:
            goal = g.value(node, KNOWROB.goalContext)
            context = str(goal) if goal is not None else None
            node = parent.get(node)
        own = g.value(action, KNOWROB.taskContext)
        counts[(context or (str(own) if own is not None else NO_TASK), knowrob_type(g, failure))] += 1
    return counts


def owl_action_count(g: Any) -> int:
    return len({s for s in g.subjects(KNOWROB.startTime, None)} & {s for s in g.subjects(KNOWROB.taskContext, None)})


# ----------------------------------------------------------------------------- the live app
@dataclass
class Live(LiveApp):
    ids: dict[str, str] = field(default_factory=dict)
    graphs: dict[str, Any] = field(default_factory=dict)


def import_owl(live: Live, name: str, data: bytes) -> None:
    r = live.http.post(
        "/memories/import?format=knowrob-owl",
        headers={"Content-Type": "application/octet-stream"},
        content=data,
        timeout=300,
    )
    assert r.status_code == 201, r.text
    live.ids[name] = r.json()["id"]


def load(live: Live) -> None:
    big = cram_like()
    data = big.serialize(format="xml")
    live.graphs["cram_like"] = big
    import_owl(live, "cram_like", data.encode() if isinstance(data, str) else data)
    cram = rdflib.Graph()
    cram.parse(CRAM_LOG, format="xml")
    live.graphs["cram"] = cram
    import_owl(live, "cram", CRAM_LOG.read_bytes())
    import_owl(live, "sherlock", SHERLOCK_LOG.read_bytes())
    for name in ("pr2_pick_and_place", "pouring"):
        live.ids[name] = live.post_memory(json.loads((SAMPLES / f"{name}.json").read_text()))
    warm_sparql(live, live.ids["cram"])


def warm_sparql(live: Live, memory: str, workers: int = 4) -> None:
    """Build the memory's graph in every SPARQL worker (the pool hands them out in turn) before the
    console is driven: the pages are under test, not how long a loaded machine takes to parse a
    log's graph the first time (seconds; the console's first answer waited on it)."""
    for _ in range(workers):
        r = live.http.post("/sparql", json={"memory": memory, "query": "ASK { ?s ?p ?o }"}, timeout=300)
        assert r.status_code == 200, r.text


live = live_fixture("accept-ui-store", Live, load)


def status_text(page: Any) -> str:
    return page.locator("#status").inner_text()


def matrix_contrast_ok(page: Any) -> None:
    low = [c for c in contrasts(page, "#matrix button.cell:not(.zero), #matrix button.hdr .lbl") if c[1] < AA]
    assert low == [], f"matrix text below {AA}:1 contrast: {low[:5]}"


# ----------------------------------------------------------------------------- error matrix
def test_the_cram_like_log_really_differs(live: Live):
    counts = owl_failure_counts(live.graphs["cram_like"])
    assert set(counts) == {"ArmPoseUnreachable", "ObjectNotFound", "NavigationGoalInCollision"}
    assert owl_action_count(live.graphs["cram_like"]) > 4000
    assert live.get(f"/memories/{live.ids['cram_like']}")["counts"]["actions"] == owl_action_count(
        live.graphs["cram_like"]
    )


@pytest.mark.parametrize("name", ["cram", "cram_like"])
def test_error_matrix_column_totals_equal_raw_owl_counts(live: Live, browser: Any, name: str):
    expected = owl_failure_counts(live.graphs[name])
    with opened(browser, f"{live.base}/ui/errors?memory={live.ids[name]}") as (page, _):
        assert column_totals(page) == dict(expected)
        grand = page.locator("#matrix tfoot td[data-grand-total]").inner_text()
        assert int(grand.replace(",", "")) == sum(expected.values())
        assert f"{sum(expected.values()):,} failures" in status_text(page)
        shown = page.locator("#matrix thead button.hdr[data-axis='col'] .lbl").all_inner_texts()
        assert {s.replace("\u200b", "").replace("\n", "") for s in shown} >= set(expected), shown
        matrix_contrast_ok(page)
        check_rarest_column_cell(page, expected)
        shot(page, f"accept-errors-{name}")


def test_error_matrix_rows_by_task_match_raw_owl_goals(live: Live, browser: Any):
    g = live.graphs["cram_like"]
    listed = live.get(f"/memories/{live.ids['cram_like']}/actions?nested=all&limit=10000")["items"]
    answered_by = {a["id"]: a["nested_in"] for a in listed if a.get("nested_in")}
    assert answered_by, "the log records perceptions at two levels"
    expected = owl_task_counts(g, answered_by)
    with opened(browser, f"{live.base}/ui/errors?memory={live.ids['cram_like']}") as (page, _):
        by_type = column_totals(page)
        page.locator("[data-rows='task']").click()
        page.wait_for_selector(f"{READY} #matrix:not([hidden])")
        page.wait_for_function("new URLSearchParams(location.search).get('rows') === 'task'")
        cells = rendered_matrix(page)
        assert Counter({(r, c): n for r, cols in cells.items() for c, n in cols.items()}) == expected
        assert column_totals(page) == by_type == dict(owl_failure_counts(g))
        assert "(OBJECT-PICKED ?OBJ)" in row_labels(page)
        assert "task \\ failure type" in page.locator("#matrix thead th").first.inner_text()
        row = "(OBJECT-PUT ?OBJ ?LOC)"
        page.locator(f"#matrix tbody tr[data-row='{row}'] td.total button.cell").click()
        page.wait_for_selector("#cell-table tbody tr")
        n = sum(v for (r, _), v in expected.items() if r == row)
        assert page.locator("#cell-table tbody tr").count() == n
        assert f"{n} failures" in page.locator("#cell-title").inner_text()
        assert set(page.locator("#cell-table tbody td:nth-child(4)").all_inner_texts()) == {row}
        matrix_contrast_ok(page)
        shot(page, "accept-errors-cram-like-by-task")
    with opened(browser, f"{live.base}/ui/errors?memory={live.ids['cram_like']}&rows=task", PHONE) as (page, _):
        assert "(OBJECT-PICKED ?OBJ)" in row_labels(page)
        assert overflow(page) <= 1
        shot(page, "accept-errors-cram-like-by-task-390")


def test_rows_by_task_is_disabled_when_no_action_states_a_task(live: Live, browser: Any):
    with opened(browser, f"{live.base}/ui/errors?memory={live.ids['pr2_pick_and_place']}") as (page, _):
        has = live.get(f"/analytics/errors?memory={live.ids['pr2_pick_and_place']}")["has_task_context"]
        assert page.locator("[data-rows='task']").is_disabled() == (not has)
        assert page.locator("[data-rows='type']").get_attribute("aria-pressed") == "true"


def test_memory_without_failures_says_so(live: Live, browser: Any):
    sherlock = live.ids["sherlock"]
    n_actions = owl_action_count(rdflib.Graph().parse(SHERLOCK_LOG, format="xml"))
    for viewport in (DESKTOP, PHONE):
        with opened(browser, f"{live.base}/ui/errors?memory={sherlock}", viewport) as (page, _):
            text = status_text(page)
            assert "No failures recorded" in text and f"{n_actions} actions" in text, text
            assert page.locator("#matrix").is_hidden() and page.locator("#order").is_hidden()
            assert page.locator("#rows-by").is_hidden()
            assert overflow(page) <= 1
            shot(page, f"accept-errors-no-failures-{viewport['width']}")


# ----------------------------------------------------------------------------- reasoning, summary
@pytest.mark.parametrize("name", ["cram", "sherlock"])
def test_no_reasoning_tasks_recorded_is_said_clearly(live: Live, browser: Any, name: str):
    memory = live.ids[name]
    with opened(browser, f"{live.base}/ui/reasoning?memory={memory}") as (page, _):
        assert "No reasoning tasks recorded" in status_text(page)
        assert page.locator("#matrix").is_hidden()
    with opened(browser, f"{live.base}/ui/summary?memory={memory}") as (page, _):
        assert "No reasoning tasks recorded" in status_text(page)
        assert "reasoning tasks: none recorded" in page.locator("#pie-counts").inner_text()
        assert page.locator("#pie-counts g.slice, #pie-time g.slice").count() == 0  # no one-slice donuts
        recorded = live.get(f"/memories/{memory}")["counts"]["actions"]
        summary = live.get(f"/analytics/summary?memory={memory}")
        # each task once on the page; every recorded level still counted apart
        assert summary["n_recorded_actions"] == recorded and summary["n_actions"] < recorded
        assert page.locator("#figures").get_attribute("data-n-actions") == str(summary["n_actions"])
        shot(page, f"accept-summary-{name}")


def test_reasoning_matrix_and_donuts_with_reasoning_tasks(live: Live, browser: Any):
    memory = live.ids["pr2_pick_and_place"]
    api = live.get(f"/analytics/reasoning?memory={memory}")
    assert api["total"] > 0
    with opened(browser, f"{live.base}/ui/reasoning?memory={memory}") as (page, _):
        assert sum(column_totals(page).values()) == api["total"]
        page.locator("#matrix thead button.hdr[data-index='total']").click()
        assert page.locator("#matrix thead button.hdr[data-index='total']").get_attribute("data-dir") == "asc"
        first = row_labels(page)[0]
        page.locator(f"#matrix tbody tr[data-row='{first}'] td.total button.cell").click()
        page.wait_for_selector("#cell-table tbody tr")
        assert page.locator("#cell-table tbody tr").count() == api["row_totals"][api["rows"].index(first)]
        matrix_contrast_ok(page)
    summary = live.get(f"/analytics/summary?memory={memory}")
    with opened(browser, f"{live.base}/ui/summary?memory={memory}", PHONE) as (page, _):
        page.wait_for_selector("#pie-time .main-svg")
        assert page.locator("#pie-counts g.slice").count() == 2 and page.locator("#pie-time g.slice").count() == 2
        assert f"{summary['n_reasoning']} reasoning tasks" in page.locator("#cap-counts").inner_text()
        assert overflow(page) <= 1
        shot(page, "accept-summary-pr2-390")


# ----------------------------------------------------------------------------- selection of memories
def test_selecting_memories_on_the_list_opens_their_joint_matrix(live: Live, browser: Any):
    picked = [live.ids["cram"], live.ids["cram_like"], live.ids["sherlock"]]
    expected = sum((owl_failure_counts(live.graphs[n]) for n in ("cram", "cram_like")), Counter())
    with opened(browser, f"{live.base}/ui/memories") as (page, _):
        for mid in picked:
            page.locator(f"#memories tbody tr[data-id='{mid}'] input[type=checkbox]").check()
        assert "3 selected" in page.locator("#selected-count").inner_text()
        page.locator("[data-go=errors]").click()
        page.wait_for_url(re.compile(r"/ui/errors\?memory="))
        page.wait_for_selector(READY, state="attached")
        assert column_totals(page) == dict(expected)
        assert "3 memories" in status_text(page)
        shot(page, "accept-errors-selection")


def test_memories_filter_has_failures(live: Live, browser: Any):
    with opened(browser, f"{live.base}/ui/memories?has_failures=false") as (page, _):
        shown = set(page.eval_on_selector_all("#memories tbody tr", "rs => rs.map(r => r.dataset.id)"))
        assert live.ids["sherlock"] in shown and live.ids["cram"] not in shown and live.ids["cram_like"] not in shown


# ----------------------------------------------------------------------------- memory view
def gantt_range(page: Any) -> list[float]:
    return page.evaluate("document.getElementById('gantt')._fullLayout.xaxis.range.map(Number)")


def zoom_by_drag(page: Any) -> None:
    box = page.locator("#gantt .nsewdrag").first.bounding_box()
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + box["width"] * 0.3, y)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.45, y, steps=5)
    page.mouse.up()


def test_memory_view_of_thousands_of_actions(live: Live, browser: Any):
    memory = live.ids["cram_like"]
    timeline = live.get(f"/analytics/memories/{memory}/timeline")
    failed = [a for a in timeline["actions"] if a.get("status") == "failed"]
    t0 = time.perf_counter()
    with opened(browser, f"{live.base}/ui/memories/{memory}") as (page, _):
        ready_s = time.perf_counter() - t0
        # collapsed subtrees are not among the rows until opened; the DOM holds a window of rows
        assert len(tree_rows(page)) < len(timeline["actions"])
        page.locator("#expand-all").click()
        assert tree_dom_rows(page) < 500, "the tree is virtualised: a window of rows, not one per action"
        rows = tree_rows(page)
        assert sorted(r.id for r in rows) == sorted(a["id"] for a in timeline["actions"]) and len(rows) > 4000
        assert sum(r.status == "failed" for r in rows) == len(failed)
        before = gantt_range(page)
        zoom_by_drag(page)
        page.wait_for_function(f"document.getElementById('gantt')._fullLayout.xaxis.range[1] < {before[1] * 0.9}")
        after = gantt_range(page)
        assert after[1] - after[0] < (before[1] - before[0]) / 2, (before, after)
        page.locator("#expand-failed").click()
        nodes = page.locator("#tree li[data-status='failed'] .node")
        for i in range(min(5, nodes.count())):
            text = nodes.nth(i).inner_text()
            assert "✗" in text and "failed" in text, text  # status is said, not only coloured
        low = [c for c in contrasts(page, "#tree .st, #tree .fail, #tree .t, .legend .st") if c[1] < AA]
        assert low == [], f"tree text below {AA}:1 contrast: {low[:5]}"
        assert overflow(page) <= 1
        shot(page, "accept-memory-cram-like")
    print(f"memory view of {len(timeline['actions'])} actions ready in {ready_s:.2f} s")


SCROLL_PAST_SELECTED = (
    "scrollTo(0, document.querySelector('#selected table').getBoundingClientRect().bottom + scrollY - 30)"
)


def test_memory_view_esec_of_the_pouring_action(live: Live, browser: Any):
    memory = live.ids["pouring"]
    timeline = live.get(f"/analytics/memories/{memory}/timeline")
    parents = {a.get("parent") for a in timeline["actions"]}
    # an action with sub-actions (a <details> node in the tree) that has an ESEC: the pour task
    with_esec = [a for a in timeline["esec_actions"] if a in parents]
    assert with_esec, "the pouring sample should yield an ESEC"
    with opened(browser, f"{live.base}/ui/memories/{memory}", PHONE, allowed=[(r"/esec", 404)]) as (page, _):
        li = f"li[id='action-{with_esec[0]}']"
        page.locator(f"{li} .node").click()
        page.wait_for_selector("#esec table.esec")
        assert page.locator("#esec table.esec th[rowspan]").count() >= 1
        assert page.locator(f"{li}[aria-expanded=true]").count() == 1  # selecting kept it open
        assert page.locator("#traj-action").is_disabled()  # no poses in this memory: nothing to plot
        # scrolled past the top of the selected action's table: its row heads stay beside their values
        page.evaluate(SCROLL_PAST_SELECTED)
        heads = page.eval_on_selector_all("#selected th", "hs => hs.map(h => h.getBoundingClientRect().top)")
        assert len(set(round(t) for t in heads)) == len(heads), heads
        assert overflow(page) <= 1
        shot(page, "accept-memory-pouring-esec-390")


# ----------------------------------------------------------------------------- query console
def test_query_console_sparql_example_on_the_cram_log(live: Live, browser: Any):
    cram = live.ids["cram"]
    with opened(browser, f"{live.base}/ui/query") as (page, _):
        page.locator("#examples button", has_text="Number of actions (SPARQL)").click()
        assert page.locator("select[name=lang]").input_value() == "sparql"
        page.fill("input[name=memory]", cram)
        page.click("#query-form button[type=submit]")
        page.wait_for_selector("#status.ok, #status.error")
        assert "result" in status_text(page), status_text(page)
        cells = page.locator("#results tbody td").all_inner_texts()
        assert cells and int(cells[0].replace(",", "")) == owl_action_count(live.graphs["cram"])
        page.locator("#examples button", has_text="Failures by type").click()
        page.fill("input[name=memory]", cram)
        page.click("#query-form button[type=submit]")
        page.wait_for_selector(f"{READY} #status.ok")
        table = page.locator("#results").inner_text()
        for failure_type in owl_failure_counts(live.graphs["cram"]):
            assert failure_type in table
        shot(page, "accept-query-sparql-cram")


# ----------------------------------------------------------------------------- upload an .owl by drop
def test_dropping_an_owl_log_imports_it_and_shows_problems_inline(live: Live, browser: Any):
    text = SHERLOCK_LOG.read_text()
    allowed = [(r"/memories/import", 409), (r"/memories/import", 422), (r"/memories/import", 400)]
    with opened(browser, f"{live.base}/ui/memories", allowed=allowed) as (page, _):
        drop_file(page, "broken.owl", "<rdf:RDF this is not RDF", "application/rdf+xml")
        page.wait_for_selector("#upload-status.error")
        assert re.search(r"Rejected \(4\d\d\)", page.locator("#upload-status").inner_text())
        drop_file(page, "cram_log.owl", text, "")  # already imported by the fixture: a conflict
        page.wait_for_selector("#upload-status.error:has-text('409')")
        shot(page, "accept-upload-owl-conflict")
        page.check("#replace")
        drop_file(page, "cram_log.owl", text, "")
        page.wait_for_selector("#upload-status.ok")
        assert live.ids["sherlock"] in page.locator("#upload-status").inner_text()
        settle(page)
        page.wait_for_selector(f"#memories tbody tr[data-id='{live.ids['sherlock']}']")


# ----------------------------------------------------------------------------- widths
@pytest.mark.parametrize("viewport", [DESKTOP, PHONE], ids=["desktop", "phone"])
def test_pages_fit_with_the_big_log_selected(live: Live, browser: Any, viewport: dict[str, int]):
    memory = live.ids["cram_like"]
    for name, path in {"errors": "/ui/errors", "reasoning": "/ui/reasoning", "summary": "/ui/summary"}.items():
        with opened(browser, f"{live.base}{path}?memory={memory}", viewport) as (page, _):
            assert overflow(page) <= 1, f"{name} overflows at {viewport['width']} px"
            assert page.locator(".status.error").count() == 0
            shot(page, f"accept-{name}-cram-like-{viewport['width']}")
