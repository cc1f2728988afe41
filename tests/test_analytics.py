"""Analytics: the pure matrix/summary functions on hand-made items, and the /analytics endpoints."""

from __future__ import annotations

import gzip
import hashlib
import re
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from memories import analytics
from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.config import Settings
from service.routes.ui import VENDOR
from tests.factories import memory_doc


def act(aid: str, type_: str, start: float, end: float | None, parent: str | None = None, failures=()) -> dict:
    return {
        "id": aid,
        "type": type_,
        "start": start,
        "end": end,
        "parent": parent,
        "status": "failed" if failures else "succeeded",
        "failures": [
            {"id": f"{aid}-f{i}", "type": t, "time": start, "handler": "retry"} for i, t in enumerate(failures)
        ],
    }


ACTIONS = {
    "m": [
        act("root", "Transporting", 0.0, 10.0),
        act("nav", "Navigating", 0.0, 4.0, "root", failures=("Collision", "Collision")),
        act("grasp", "Grasping", 5.0, 7.0, "root", failures=("PoseUnreachable",)),
        act("put", "PuttingDown", 8.0, None, "root"),
    ],
    "n": [act("nav2", "Navigating", 0.0, 2.0, failures=("Collision", "PoseUnreachable"))],
}
SPANS = {"m": (0.0, 12.0), "n": (0.0, 3.0)}


def test_error_matrix_counts_and_frequency_order():
    m = analytics.error_matrix(ACTIONS).as_dict()
    assert m["rows"] == ["Navigating", "Grasping"]
    assert m["cols"] == ["Collision", "PoseUnreachable"]
    assert m["counts"] == [[3, 1], [0, 1]]
    assert m["row_totals"] == [4, 1] and m["col_totals"] == [3, 2] and m["total"] == 5


def test_error_matrix_of_one_memory_and_empty():
    assert analytics.error_matrix({"n": ACTIONS["n"]}).as_dict()["counts"] == [[1, 1]]
    empty = analytics.error_matrix({"x": [act("a", "Grasping", 0, 1)]}).as_dict()
    assert empty["rows"] == [] and empty["cols"] == [] and empty["total"] == 0


def test_failures_in_cell_row_and_column():
    cell = analytics.failures_in_cell(ACTIONS, "Navigating", "Collision")
    assert [(r["memory"], r["action"], r["failure"]) for r in cell] == [
        ("m", "nav", "nav-f0"),
        ("m", "nav", "nav-f1"),
        ("n", "nav2", "nav2-f0"),
    ]
    assert {r["handler"] for r in cell} == {"retry"}
    assert len(analytics.failures_in_cell(ACTIONS, None, "PoseUnreachable")) == 2
    assert len(analytics.failures_in_cell(ACTIONS, "Grasping", None)) == 1


def test_reasoning_attribution_rules():
    tasks = {
        "m": [
            {"id": "r1", "type": "LocationQuery", "start": 1.0, "end": 1.5, "action": "grasp"},  # linked
            {"id": "r2", "type": "LocationQuery", "start": 5.5, "end": 6.0},  # innermost running: grasp
            {"id": "r3", "type": "PerceptionQuery", "start": 9.0, "end": 9.1},  # put (open end) beats root
            {"id": "r4", "type": "PerceptionQuery", "start": 11.0, "end": 11.5, "action": "ghost"},  # put (open)
        ],
        "n": [{"id": "r5", "type": "LocationQuery", "start": 2.5, "end": 2.9}],  # after every action
    }
    rows = {r["task"]: r for r in analytics.reasoning_rows(ACTIONS, tasks, SPANS)}
    assert (rows["r1"]["action"], rows["r1"]["rule"]) == ("grasp", "linked")
    assert (rows["r2"]["action"], rows["r2"]["rule"]) == ("grasp", "running")
    assert rows["r3"]["action"] == "put" and rows["r4"]["action"] == "put"
    assert rows["r5"]["action"] is None
    m = analytics.reasoning_matrix(ACTIONS, tasks, SPANS)
    assert m["rows"] == ["Grasping", "PuttingDown"] and m["cols"] == ["LocationQuery", "PerceptionQuery"]
    assert m["counts"] == [[2, 0], [0, 2]]
    assert m["unattributed"] == {"LocationQuery": 1}
    assert [r["task"] for r in analytics.tasks_in_cell(ACTIONS, tasks, SPANS, "Grasping", None)] == ["r1", "r2"]


def test_overlap_rule_when_nothing_runs_at_the_start():
    acts = {"m": [act("a", "Grasping", 2.0, 3.0), act("b", "Placing", 3.5, 6.0)]}
    tasks = {"m": [{"id": "r", "type": "Q", "start": 1.0, "end": 5.0}]}
    (row,) = analytics.reasoning_rows(acts, tasks, {"m": (0.0, 10.0)})
    assert (row["action"], row["rule"]) == ("b", "overlap")


def test_summary_uses_union_of_leaf_actions():
    tasks = {
        "m": [{"id": "r", "type": "Q", "start": 6.0, "end": 9.0}, {"id": "s", "type": "Q", "start": 6.5, "end": 7.0}]
    }
    s = analytics.summary({"m": ACTIONS["m"]}, tasks, {"m": SPANS["m"]})
    # leaves nav [0,4], grasp [5,7], put [8, open -> 12]: 4 + 2 + 4; the root's 10 s is not added
    assert s["action_time"] == pytest.approx(10.0)
    assert s["reasoning_time"] == pytest.approx(3.0)  # union of [6,9] and [6.5,7]
    assert s["overlap_time"] == pytest.approx(2.0)  # [6,7] with grasp, [8,9] with put
    assert (s["n_actions"], s["n_leaf_actions"], s["n_reasoning"], s["n_failures"]) == (4, 3, 2, 3)
    assert s["episode_time"] == 12.0 and s["reasoning_by_type"] == {"Q": 2}


def test_union_and_depths_helpers():
    assert analytics.union_length([(0, 2), (1, 3), (5, 6), (6, 6)]) == 4
    assert analytics.union_length([]) == 0
    assert analytics.depths(ACTIONS["m"]) == {"root": 0, "nav": 1, "grasp": 1, "put": 1}
    cyc = [{"id": "a", "parent": "b"}, {"id": "b", "parent": "a"}]
    assert set(analytics.depths(cyc)) == {"a", "b"}


# ----------------------------------------------------------------------------- endpoints
@pytest.fixture()
def client(tmp_path) -> Iterator[TestClient]:
    store = SQLiteStore(tmp_path / "store")
    with TestClient(create_app(Settings(), store)) as c:
        assert c.post("/memories", json=memory_doc("a")).status_code == 201
        other = memory_doc("b")
        other["actions"][2]["failures"] = [{"id": "f2", "type": "ObjectNotFound", "time": 8.0, "handler": "replan"}]
        other["actions"][2]["status"] = "failed"
        other["reasoning"].append({"id": "r2", "type": "PerceptionQuery", "start": 1.2, "end": 1.4})
        assert c.post("/memories", json=other).status_code == 201
        yield c
    store.close()


def test_errors_endpoint_selection_forms(client: TestClient):
    both = client.get("/analytics/errors").json()
    assert both["rows"] == ["Grasping", "PuttingDown"]
    assert both["cols"] == ["ManipulationPoseUnreachable", "ObjectNotFound"]
    assert both["counts"] == [[2, 0], [0, 1]] and both["col_totals"] == [2, 1]
    assert client.get("/analytics/errors?memory=a,b").json()["counts"] == both["counts"]
    assert client.get("/analytics/errors?memory=a&memory=b").json()["counts"] == both["counts"]
    assert client.get("/analytics/errors?memory=a").json()["counts"] == [[1]]


def test_unknown_memory_is_a_problem(client: TestClient):
    r = client.get("/analytics/errors?memory=a,nope")
    assert r.status_code == 404 and r.headers["content-type"].startswith("application/problem+json")


def test_cell_reasoning_summary_timeline_endpoints(client: TestClient):
    cell = client.get("/analytics/errors/cell?memory=b&action_type=PuttingDown&failure_type=ObjectNotFound").json()
    assert cell["total"] == 1 and cell["items"][0]["action"] == "a3" and cell["items"][0]["handler"] == "replan"
    rm = client.get("/analytics/reasoning").json()
    assert rm["rows"] == ["Transporting", "Grasping"] and rm["counts"] == [[2, 0], [0, 1]]
    rc = client.get("/analytics/reasoning/cell?memory=b&action_type=Grasping").json()
    assert [(r["task"], r["rule"]) for r in rc["items"]] == [("r2", "running")]
    s = client.get("/analytics/summary?memory=a").json()
    assert (s["n_actions"], s["n_reasoning"]) == (3, 1)
    assert s["action_time"] == pytest.approx(1.5 + 2.5) and s["reasoning_time"] == pytest.approx(0.3)
    tl = client.get("/analytics/memories/a/timeline").json()
    assert [a["id"] for a in tl["actions"]] == ["a1", "a2", "a3"] and len(tl["events"]) == 4
    assert client.get("/analytics/memories/nope/timeline").status_code == 404
    assert client.get("/analytics/memories/a/esec?action=a1").json()["total"] == 0


# ----------------------------------------------------------------------------- dashboard shells
@pytest.mark.parametrize("path", ["/ui/memories", "/ui/errors?memory=a,b", "/ui/reasoning", "/ui/summary", "/ui/query"])
def test_ui_pages_are_html_shells(client: TestClient, path: str):
    r = client.get(path)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "/ui/static/common.js" in r.text and "https://" not in r.text  # nothing from the internet


def test_ui_memory_page_static_files_and_plotly_bundle(client: TestClient):
    assert client.get("/ui/memories/a").status_code == 200
    assert client.get("/ui/memories/nope").status_code == 404
    js = client.get("/ui/static/vendor/plotly.js")
    assert js.status_code == 200 and js.headers["content-type"].startswith("text/javascript")
    assert b"plotly.js v" in js.content[:200] and b"window.Plotly=" in js.content
    assert client.get("/ui/static/vendor/manifest.json").status_code == 404  # the build's files only
    assert client.get("/ui/static/vendor/..%2Fbuild.js").status_code == 404
    assert client.get("/ui/static/app.css").headers["content-type"].startswith("text/css")
    assert client.get("/ui/static/%2E%2E/routes/ui.py").status_code == 404
    assert client.get("/ui/static/nothere.js").status_code == 404
    assert client.get("/ui/", follow_redirects=False).headers["location"] == "/ui/memories"


def test_ui_static_files_are_named_by_content_hash_cached_for_good_and_gzipped(client: TestClient):
    html = client.get("/ui/memories/a").text
    urls = dict(re.findall(r'"/ui/static/([\w./-]+)\?v=([0-9a-f]{16})"', html))
    assert {"app.css", "common.js", "memory.js", "tree.js", "vendor/plotly.js", "vendor/plotly-3d.js"} <= set(urls)
    entry = VENDOR / "plotly.js"
    assert urls["vendor/plotly.js"] == hashlib.sha256(entry.read_bytes()).hexdigest()[:16]
    chunks = re.findall(r'<link rel="modulepreload" href="/ui/static/vendor/(chunk-\w+\.js)">', html)
    assert chunks and all(f"./{c}".encode() in entry.read_bytes() for c in chunks)  # the URLs it imports
    chunk = client.get(f"/ui/static/vendor/{chunks[0]}")  # named by its content: immutable as it is
    assert chunk.status_code == 200 and chunk.headers["cache-control"] == "public, max-age=31536000, immutable"
    # the current hash: immutable for a year; no hash or an old one: revalidate
    current = client.get(f"/ui/static/memory.js?v={urls['memory.js']}")
    assert current.headers["cache-control"] == "public, max-age=31536000, immutable"
    assert client.get("/ui/static/memory.js").headers["cache-control"] == "no-cache"
    assert client.get("/ui/static/memory.js?v=0123456789abcdef").headers["cache-control"] == "no-cache"
    assert current.headers["content-encoding"] == "gzip" and "ActionTree" in client.get("/ui/static/tree.js").text
    # Plotly's bundle: compressed once, the same bytes once decompressed; 304 for its ETag
    raw = client.get("/ui/static/vendor/plotly.js", headers={"Accept-Encoding": "identity"})
    assert "content-encoding" not in raw.headers and raw.content == entry.read_bytes()
    assert raw.headers["cache-control"] == "no-cache"
    packed = client.stream("GET", f"/ui/static/vendor/plotly.js?v={urls['vendor/plotly.js']}",
                           headers={"Accept-Encoding": "gzip"})  # fmt: skip
    with packed as r:
        body = b"".join(r.iter_raw())
        assert r.headers["content-encoding"] == "gzip" and r.headers["vary"] == "Accept-Encoding"
        assert r.headers["cache-control"] == "public, max-age=31536000, immutable"
    assert len(body) < len(raw.content) / 2 and gzip.decompress(body) == raw.content
    again = client.get("/ui/static/vendor/plotly.js", headers={"If-None-Match": raw.headers["etag"]})
    assert again.status_code == 304 and again.content == b""


# ----------------------------------------------------------------------------- rows by task context
CRAMISH = {
    "m": [
        {"id": "top", "type": "CRAMAction", "start": 0.0, "end": 10.0, "task": "DEMO"},
        {
            "id": "ach",
            "type": "CRAMAchieve",
            "start": 1.0,
            "end": 9.0,
            "parent": "top",
            "task": "GOAL-ACHIEVE",
            "goal": "(OBJECT-PICKED ?OBJ)",
        },
        {
            "id": "wfh",
            "type": "WithFailureHandling",
            "start": 1.0,
            "end": 5.0,
            "parent": "ach",
            "task": "WITH-FAILURE-HANDLING",
            "failures": [{"id": "f1", "type": "ManipulationPoseUnreachable", "time": 4}],
        },
        {
            "id": "pm",
            "type": "PerformOnProcessModule",
            "start": 2.0,
            "end": 3.0,
            "parent": "wfh",
            "task": "GOAL-PERFORM-ON-PROCESS-MODULE",
            "failures": [{"id": "f2", "type": "ObjectNotFound", "time": 3}],
        },
        {
            "id": "nav",
            "type": "PerformOnProcessModule",
            "start": 9.5,
            "end": 9.8,
            "parent": "top",
            "task": "GOAL-PERFORM-ON-PROCESS-MODULE",
            "failures": [{"id": "f3", "type": "ObjectNotFound", "time": 9.6}],
        },
    ],
    "plain": [act("g", "Grasping", 0.0, 1.0, failures=("Collision",))],
}


def test_task_context_is_the_nearest_goal_else_the_own_task():
    ctx = analytics.task_contexts(CRAMISH["m"])
    assert ctx["pm"] == ctx["wfh"] == ctx["ach"] == "(OBJECT-PICKED ?OBJ)"
    assert ctx["nav"] == "GOAL-PERFORM-ON-PROCESS-MODULE" and ctx["top"] == "DEMO"
    assert analytics.task_contexts(CRAMISH["plain"]) == {"g": analytics.NO_TASK}
    cyc = [{"id": "a", "parent": "b"}, {"id": "b", "parent": "a", "task": "T"}]
    assert analytics.task_contexts(cyc) == {"a": analytics.NO_TASK, "b": "T"}


def test_error_matrix_rows_by_task_keeps_the_column_totals():
    by_type = analytics.error_matrix(CRAMISH).as_dict()
    by_task = analytics.error_matrix(CRAMISH, rows="task").as_dict()
    assert by_task["rows"] == ["(OBJECT-PICKED ?OBJ)", "(no task)", "GOAL-PERFORM-ON-PROCESS-MODULE"]
    assert by_task["cols"] == ["ObjectNotFound", "Collision", "ManipulationPoseUnreachable"]
    assert by_task["counts"][0] == [1, 0, 1]
    assert dict(zip(by_task["cols"], by_task["col_totals"], strict=True)) == dict(
        zip(by_type["cols"], by_type["col_totals"], strict=True)
    )
    cell = analytics.failures_in_cell(CRAMISH, None, "ObjectNotFound", "(OBJECT-PICKED ?OBJ)")
    assert [r["failure"] for r in cell] == ["f2"] and cell[0]["task_context"] == "(OBJECT-PICKED ?OBJ)"
    assert analytics.has_task_context(CRAMISH) and not analytics.has_task_context({"x": CRAMISH["plain"]})
    with pytest.raises(ValueError):
        analytics.error_matrix(CRAMISH, rows="goal")


def test_reasoning_matrix_counts_recorded_tasks_and_rows_by_task():
    tasks = {"m": [{"id": "r", "type": "Q", "start": 2.5, "end": 2.6}], "plain": []}
    m = analytics.reasoning_matrix(CRAMISH, tasks, {"m": (0.0, 10.0), "plain": (0.0, 1.0)}, rows="task")
    assert m["rows"] == ["(OBJECT-PICKED ?OBJ)"] and m["n_tasks"] == 1
    assert analytics.reasoning_matrix(CRAMISH, {"m": []}, {"m": (0.0, 10.0)})["n_tasks"] == 0


def test_rows_parameter_on_the_endpoints(client: TestClient):
    m = client.get("/analytics/errors?rows=task").json()
    assert m["rows_by"] == "task" and m["rows"] == ["(no task)"] and m["has_task_context"] is False
    assert m["n_actions"] == 6 and m["col_totals"] == client.get("/analytics/errors").json()["col_totals"]
    assert client.get("/analytics/errors?rows=goal").status_code == 422
    cell = client.get("/analytics/errors/cell?task_context=(no task)&failure_type=ObjectNotFound").json()
    assert cell["total"] == 1 and cell["items"][0]["task_context"] == "(no task)"
    r = client.get("/analytics/reasoning?rows=task").json()
    assert r["n_tasks"] == 3 and r["rows_by"] == "task"
    assert client.get("/analytics/reasoning/cell?task_context=(no task)").json()["total"] == 3
