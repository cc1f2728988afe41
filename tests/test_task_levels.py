"""Each physical task once: a KnowRob `PuttingDownAnObject` holding the CRAM `PUTDOWN` task (directly
or through the perform constructs) is one put-down in queries, listings, failures and the error
matrix; `nested=all` lists every level. Small hand-written logs with deeper nesting and retries,
then a v1 memory with poses for the headline question ("where was the base at the end of each
put-down?")."""

from __future__ import annotations

import copy
from typing import Any

import pytest
from fastapi.testclient import TestClient

from memories.analytics import reasoning_rows
from memories.importers.knowrob_owl import import_knowrob_owl
from memories.query import levels
from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.config import Settings
from tests.factories import pose_entry
from tests.knowrob import owl_log


def tp(t: float) -> str:
    return f"timepoint_{t:g}"


def span(a: float, b: float) -> dict[str, str]:
    return {"startTime": tp(a), "endTime": tp(b)}


def put_down(name: str, a: float, b: float, inner: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """A KnowRob PuttingDownAnObject [a, b] holding the CRAM PUTDOWN [a+1, b-1] it ran."""
    return {
        f"{name}_kr": {"type": "PuttingDownAnObject", **span(a, b), "subAction": f"{name}_cram"},
        f"{name}_cram": {"type": "CRAMAction", "taskContext": "PUTDOWN", **span(a + 1, b - 1), **(inner or {})},
    }


def demo(*parts: dict[str, dict[str, Any]], children: list[str]) -> bytes:
    individuals: dict[str, dict[str, Any]] = {
        "Demo": {"type": "CRAMAction", "taskContext": "DEMO", **span(0, 100), "subAction": children},
        "Cup_1": {"type": "Cup"},
    }
    for p in parts:
        individuals.update(p)
    return owl_log(individuals)


TWO_PUT_DOWNS = demo(put_down("P1", 10, 20), put_down("P2", 40, 50), children=["P1_kr", "P2_kr"])


def actions_of(log: bytes) -> list[dict[str, Any]]:
    return import_knowrob_owl(log, "log")["actions"]


# ----------------------------------------------------------------------------- the rule, in memory
def test_a_put_down_holding_its_cram_task_is_one_put_down():
    acts = actions_of(TWO_PUT_DOWNS)
    assert sum(a["type"] == "PuttingDown" for a in acts) == 4  # both levels are classified PuttingDown
    assert levels.groups(acts) == {"P1_kr": ["P1_kr", "P1_cram"], "P2_kr": ["P2_kr", "P2_cram"]}
    answered = [a for a in levels.answering(acts) if a["type"] == "PuttingDown"]
    assert [a["id"] for a in answered] == ["P1_kr", "P2_kr"]
    first = answered[0]
    # the outermost level's times answer; the CRAM task and its times stay in `levels`
    assert (first["start"], first["end"], first["task"]) == (10.0, 20.0, "PUTDOWN")
    assert [(lv["id"], lv["original_type"], lv["task"], lv["start"], lv["end"]) for lv in first["levels"]] == [
        ("P1_kr", "PuttingDownAnObject", None, 10.0, 20.0),
        ("P1_cram", "CRAMAction", "PUTDOWN", 11.0, 19.0),
    ]


def perform_chain(name: str, a: float, b: float, failure: str | None = None) -> dict[str, dict[str, Any]]:
    """PuttingDownAnObject > GOAL-PERFORM > PERFORM-ACTION-DESIGNATOR > GOAL-PERFORM-ON-PROCESS-MODULE
    > WITH-FAILURE-HANDLING > PUTDOWN: the KnowRob task reaches the CRAM task through constructs."""
    steps = [
        ("CRAMPerform", "GOAL-PERFORM"),
        ("PerformActionDesignator", "PERFORM-ACTION-DESIGNATOR"),
        ("PerformOnProcessModule", "GOAL-PERFORM-ON-PROCESS-MODULE"),
        ("WithFailureHandling", "WITH-FAILURE-HANDLING"),
    ]
    out: dict[str, dict[str, Any]] = {f"{name}_kr": {"type": "PuttingDownAnObject", **span(a, b)}}
    above = f"{name}_kr"
    for i, (cls, task) in enumerate(steps):
        here = f"{name}_c{i}"
        out[above]["subAction"] = here
        out[here] = {"type": cls, "taskContext": task, **span(a + 0.1 * (i + 1), b - 0.1 * (i + 1))}
        above = here
    out[above]["subAction"] = f"{name}_cram"
    out[f"{name}_cram"] = {"type": "CRAMAction", "taskContext": "PUTDOWN", **span(a + 1, b - 1)}
    if failure:
        out[f"{name}_c0"]["eventFailure"] = failure
        out[failure] = {"type": "ManipulationPoseUnreachable", **span(b - 1, b - 1)}
    return out


def test_levels_are_found_through_plan_constructs_and_failures_keep_their_raiser():
    acts = actions_of(demo(perform_chain("P", 10, 20, failure="F1"), children=["P_kr"]))
    assert levels.groups(acts) == {"P_kr": ["P_kr", "P_cram"]}
    (put,) = [a for a in levels.answering(acts) if a["type"] == "PuttingDown"]
    assert put["id"] == "P_kr" and put["status"] == "failed"
    # listed once, on the answering level; the construct that raised it is kept
    assert [(f["id"], f["raised_by"]) for f in put["failures"]] == [("F1", "P_c0")]
    assert sum(len(a.get("failures") or ()) for a in levels.answering(acts)) == 1


def test_a_chain_of_same_class_levels_folds_into_the_outermost():
    log = demo(
        {
            "Outer": {"type": "PuttingDownAnObject", **span(10, 30), "subAction": "Middle"},
            "Middle": {"type": "CRAMAction", "taskContext": "PUT-DOWN", **span(11, 29), "subAction": "Wrap"},
            "Wrap": {"type": "WithFailureHandling", "taskContext": "WITH-FAILURE-HANDLING", **span(11, 29)}
            | {"subAction": "Inner"},
            "Inner": {"type": "CRAMAction", "taskContext": "PUTDOWN", **span(12, 28), "eventFailure": "F"},
            "F": {"type": "CRAMFailure", **span(20, 20)},
        },
        children=["Outer"],
    )
    acts = actions_of(log)
    assert levels.nested_in(acts) == {"Middle": "Outer", "Inner": "Middle"}
    assert levels.groups(acts) == {"Outer": ["Outer", "Middle", "Inner"]}
    (put,) = [a for a in levels.answering(acts) if a["type"] == "PuttingDown"]
    assert [lv["id"] for lv in put["levels"]] == ["Outer", "Middle", "Inner"]
    assert put["task"] == "PUT-DOWN"  # the nearest level that states one
    assert put["failures"][0]["raised_by"] == "Inner"  # the level that listed it
    every = levels.annotated(acts)
    marks = {a["id"]: a.get("nested_in") for a in every if a["type"] == "PuttingDown"}
    assert marks == {"Outer": None, "Middle": "Outer", "Inner": "Outer"}


def test_a_retried_task_is_one_task_with_its_attempts():
    log = demo(
        {
            "Put": {"type": "PuttingDownAnObject", **span(10, 40), "subAction": "Retry"},
            "Retry": {"type": "WithFailureHandling", "taskContext": "WITH-FAILURE-HANDLING", **span(10, 40)}
            | {"subAction": ["Try1", "Try2"]},
            "Try1": {"type": "CRAMAction", "taskContext": "PUTDOWN", **span(11, 20), "eventFailure": "F"},
            "Try2": {"type": "CRAMAction", "taskContext": "PUTDOWN", **span(25, 39)},
            "F": {"type": "ManipulationPoseUnreachable", **span(20, 20)},
        },
        children=["Put"],
    )
    acts = actions_of(log)
    (put,) = [a for a in levels.answering(acts) if a["type"] == "PuttingDown"]
    assert [lv["id"] for lv in put["levels"]] == ["Put", "Try1", "Try2"]
    assert put["status"] == "succeeded"  # the last attempt succeeded
    assert [(f["id"], f["raised_by"]) for f in put["failures"]] == [("F", "Try1")]
    # had the last attempt failed, so would the task
    failed_last = [dict(a, status="failed") if a["id"] == "Try2" else a for a in acts]
    (put,) = [a for a in levels.answering(failed_last) if a["type"] == "PuttingDown"]
    assert put["status"] == "failed"


def test_different_classes_and_unclassified_names_are_not_levels():
    log = demo(
        {
            "PnP": {
                "type": "CRAMAction",
                "taskContext": "PICK-AND-PLACE",
                **span(5, 60),
                "subAction": ["Put", "Grasp"],
            },
            "Put": {"type": "CRAMAction", "taskContext": "PUTDOWN", **span(30, 40)},
            "Grasp": {"type": "CRAMAction", "taskContext": "GRASP", **span(10, 20), "subAction": "Frob"},
            "Frob": {"type": "CRAMAction", "taskContext": "FROBNICATE", **span(11, 19), "subAction": "Grasp2"},
            "Grasp2": {"type": "CRAMAction", "taskContext": "GRASP", **span(12, 18)},
            "Sub": {"type": "CRAMAction", "taskContext": "REPLACEABLE-FUNCTION-DEMO", **span(0, 100)},
        },
        children=["PnP", "Sub"],
    )
    acts = actions_of(log)
    # PickAndPlace holds a put-down (another class); DEMO holds an unclassified CRAMAction; a
    # grasp reaches a grasp only through a task that is not a plan construct
    assert levels.groups(acts) == {}
    assert levels.answering(acts) == acts


# ----------------------------------------------------------------------------- over REST
@pytest.fixture()
def client(tmp_path) -> Any:
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path))) as c:
        yield c


def imported(client: TestClient, log: bytes, name: str = "log.owl") -> str:
    r = client.post(
        f"/memories/import?format=knowrob-owl&filename={name}",
        content=log,
        headers={"Content-Type": "application/octet-stream"},
    )
    assert r.status_code == 201, r.text
    return r.json()["id"]


def rows(client: TestClient, mid: str, find: dict[str, Any], **extra: Any) -> list[dict[str, Any]]:
    r = client.post("/query", json={"memory": mid, "find": find, **extra})
    assert r.status_code == 200, r.text
    return r.json()["rows"]


def test_queries_and_listings_answer_each_put_down_once(client):
    mid = imported(client, TWO_PUT_DOWNS)
    for find in (
        {"type": "PuttingDown"},
        {"task": "PUTDOWN"},
        {"type": "PuttingDownAnObject"},
        {"type": "Manipulating"},
    ):
        got = rows(client, mid, {"actions": find})
        assert [r["entity"] for r in got] == ["P1_kr", "P2_kr"], find
        assert [[lv["id"] for lv in r["levels"]] for r in got] == [["P1_kr", "P1_cram"], ["P2_kr", "P2_cram"]]
    every = rows(client, mid, {"actions": {"type": "PuttingDown", "nested": "all"}})
    assert [(r["entity"], r.get("nested_in")) for r in every] == [
        ("P1_kr", None),
        ("P1_cram", "P1_kr"),
        ("P2_kr", None),
        ("P2_cram", "P2_kr"),
    ]
    # the CRAM task's id still finds its put-down
    assert [r["entity"] for r in rows(client, mid, {"actions": {"id": "P2_cram"}})] == ["P2_kr"]
    count = client.post(
        "/query", json={"memory": mid, "find": {"actions": {"type": "PuttingDown"}}, "aggregate": "count"}
    )
    assert count.json()["value"] == 2

    def listed(params: str) -> list[str]:
        r = client.get(f"/memories/{mid}/actions?{params}")
        assert r.status_code == 200, r.text
        return [a["id"] for a in r.json()["items"]]

    assert listed("type=PuttingDown") == listed("task=PUTDOWN") == ["P1_kr", "P2_kr"]
    assert listed("type=PuttingDown&nested=all") == ["P1_kr", "P1_cram", "P2_kr", "P2_cram"]
    assert len(listed("")) == 3 and len(listed("nested=all")) == 5  # the demo, once per put-down
    bad = client.get(f"/memories/{mid}/events?nested=all")
    assert bad.status_code == 422 and bad.json()["errors"][0]["pointer"] == "/query/nested"
    wrong = client.post("/query", json={"memory": mid, "find": {"actions": {"nested": "some"}}})
    assert wrong.status_code == 422 and wrong.json()["errors"][0]["pointer"].startswith("/find/actions/nested")


def test_failures_and_the_error_matrix_count_each_failure_once(client):
    log = demo(perform_chain("P", 10, 20, failure="F1"), put_down("Q", 40, 50), children=["P_kr", "Q_kr"])
    mid = imported(client, log)
    (failed,) = rows(client, mid, {"actions": {"type": "PuttingDown", "status": "failed"}})
    assert failed["entity"] == "P_kr" and failed["failures"] == [
        {"id": "F1", "type": "ManipulationPoseUnreachable", "time": 19.0, "raised_by": "P_c0"}
    ]
    assert [r["entity"] for r in rows(client, mid, {"actions": {"task": "PUTDOWN", "status": "failed"}})] == ["P_kr"]
    # the listings read only the put-downs and the constructs above them: the same answer
    for params in ("type=PuttingDown", "task=PUTDOWN", "type=PuttingDown&status=failed"):
        got = [a["id"] for a in client.get(f"/memories/{mid}/actions?{params}").json()["items"]]
        assert got == (["P_kr"] if "failed" in params else ["P_kr", "Q_kr"]), params
    listed = client.get(f"/memories/{mid}/failures").json()["items"]
    assert [(f["id"], f["action"], f["action_type"], f["task"], f["raised_by"]) for f in listed] == [
        ("F1", "P_kr", "PuttingDown", "PUTDOWN", "P_c0")
    ]
    by_query = rows(client, mid, {"failures": {"task": "PUTDOWN"}})
    assert [(r["entity"], r["action"], r["raised_by"]) for r in by_query] == [("F1", "P_kr", "P_c0")]
    matrix = client.get(f"/analytics/errors?memory={mid}").json()
    assert matrix["rows"] == ["PuttingDown"] and matrix["total"] == 1
    cell = client.get(
        f"/analytics/errors/cell?memory={mid}&action_type=PuttingDown&failure_type=ManipulationPoseUnreachable"
    )
    assert cell.status_code == 200, cell.text
    (row,) = cell.json()["items"]
    assert (row["action"], row["raised_by"]) == ("P_kr", "P_c0")
    # the summary dashboard counts the same tasks and failures; every recorded level stays counted apart
    summary = client.get(f"/analytics/summary?memory={mid}").json()
    answered = len(client.get(f"/memories/{mid}/actions?limit=1000").json()["items"])
    recorded = len(client.get(f"/memories/{mid}/actions?nested=all&limit=1000").json()["items"])
    assert (summary["n_actions"], summary["n_failures"], summary["n_recorded_actions"]) == (answered, 1, recorded)
    assert summary["actions_by_type"]["PuttingDown"] == 2 and recorded > answered


# ----------------------------------------------------------------------------- the headline question
def nested_v1() -> dict[str, Any]:
    """A v1 memory as a KnowRob log imports: two PuttingDownAnObject holding their PUTDOWN, base poses."""
    acts: list[dict[str, Any]] = [
        {"id": "demo", "type": "Transporting", "start": 0.0, "end": 60.0, "status": "succeeded"}
    ]
    for i, (a, b) in enumerate([(10.0, 20.0), (30.0, 45.0)]):
        outer, inner = f"put{i}", f"put{i}_task"
        acts.append(
            {"id": outer, "type": "PuttingDown", "original_type": "PuttingDownAnObject", "parent": "demo"}
            | {"start": a, "end": b, "status": "succeeded"}
        )
        acts.append(
            {"id": inner, "type": "PuttingDown", "original_type": "CRAMAction", "task": "PUTDOWN", "parent": outer}
            | {"start": a + 0.5, "end": b - 0.7, "status": "succeeded"}
        )
    return copy.deepcopy(
        {
            "format": "robomemory/1",
            "memory": {"id": "nested", "name": "nested put-downs", "start": 0.0, "end": 60.0, "time_origin": "episode"},
            "objects": [],
            "actions": acts,
            "poses": [pose_entry("base_link", "map", 0.0, 60.0)],
        }
    )


def test_where_was_the_base_at_the_end_of_each_put_down(client):
    r = client.post("/memories", json=nested_v1())
    assert r.status_code == 201, r.text
    query = {"find": {"actions": {"type": "PuttingDown"}}, "at": "end", "pose": {"frame": "base_link"}}
    for find in ({"type": "PuttingDown"}, {"task": "PUTDOWN"}):
        got = rows(client, "nested", {"actions": find}, at="end", pose={"frame": "base_link"})
        # one row per put-down, at the outermost level's end, never a second row a moment earlier
        assert [(g["entity"], g["time"]) for g in got] == [("put0", 20.0), ("put1", 45.0)], find
        assert all(g["pose"] is not None for g in got)
    every_level = {"actions": {"type": "PuttingDown", "nested": "all"}}
    every = rows(client, "nested", every_level, at="end", pose={"frame": "base_link"})
    assert [g["time"] for g in every] == [20.0, 19.3, 45.0, 44.3]
    batch = client.post("/memories/nested/poses", json={"frame": "base_link", "at": "end", "find": query["find"]})
    assert batch.status_code == 200, batch.text
    assert batch.json()["t"] == [20.0, 45.0]


def test_reasoning_during_an_inner_level_counts_for_the_task():
    doc = nested_v1()
    # no `action` link: attributed to the innermost action running at its start, the inner level
    reasoning = [{"id": "r1", "type": "LocationQuery", "start": 12.0, "end": 12.5}]
    (row,) = reasoning_rows({"m": doc["actions"]}, {"m": reasoning}, {"m": (0.0, 60.0)})
    assert (row["action"], row["action_type"], row["rule"]) == ("put0", "PuttingDown", "running")


def test_sub_actions_of_a_task_include_those_of_its_inner_levels(client):
    log = demo(
        {
            "Put": {"type": "PuttingDownAnObject", **span(10, 30), "subAction": ["Look", "Task"]},
            "Look": {"type": "CRAMAction", "taskContext": "LOOK-AT", **span(10, 11)},
            "Task": {"type": "CRAMAction", "taskContext": "PUTDOWN", **span(11, 29), "subAction": "Reach"},
            "Reach": {"type": "CRAMAction", "taskContext": "REACH", **span(12, 20)},
        },
        children=["Put"],
    )
    mid = imported(client, log)
    assert [r["entity"] for r in rows(client, mid, {"actions": {"parent": "Put"}})] == ["Look", "Reach"]
    every = rows(client, mid, {"actions": {"parent": "Put", "nested": "all"}})
    assert [r["entity"] for r in every] == ["Look", "Task"]  # as recorded
    # the inner level is the task itself: not a descendant row of its own answer
    assert [r["entity"] for r in rows(client, mid, {"actions": {"descendant_of": "Put"}})] == ["Look", "Reach"]
