"""CRAM actions whose object is a designator name the object it designates, resolved through the
log's designator chain (`knowrob:successorDesignator`, either way; `knowrob:designator` on the
object); when the chain names no object, or several at once, the object is left out and the action
says why. Small hand-written logs, then the real pick-and-place log (expected answers read from
the raw OWL with rdflib, not from the importer)."""

from __future__ import annotations

from collections import deque
from typing import Any

import pytest
import rdflib
from fastapi.testclient import TestClient

from memories.importers.designators import Chains
from memories.importers.knowrob_owl import import_knowrob_owl
from memories.store.sqlite import SQLiteStore
from memories.validation import parse_memory
from service.app import create_app
from service.config import Settings
from tests.knowrob import KR, LOGS, ln, need, owl_log

CRAM = LOGS / "robots" / "cram" / "pick-and-place" / "cram_log.owl"
TIMES = {"startTime": "timepoint_10", "endTime": "timepoint_20"}


def log_with(designators: dict[str, dict[str, Any]], put: dict[str, Any] | None = None) -> bytes:
    """A put-down whose objectActedOn is designator D0, a location designator L, and `designators`."""
    return owl_log(
        {
            "Put": {"type": "CRAMAction", "taskContext": "PUTDOWN", **TIMES, "objectActedOn": "D0"}
            | {"putdownLocation": "L"}
            | (put or {}),
            "L": {"type": "CRAMDesignator"},
            **{
                name: {"type": "CRAMDesignator", **props} for name, props in designators.items() if name.startswith("D")
            },
            **{name: props for name, props in designators.items() if not name.startswith("D")},
        }
    )


def the_put(log: bytes) -> dict[str, Any]:
    doc = import_knowrob_owl(log, "log")
    parse_memory(doc)  # still a valid memory
    (put,) = [a for a in doc["actions"] if a["id"] == "Put"]
    return put


def import_owl(client: TestClient, log: bytes) -> str:
    """Upload `log` as a KnowRob OWL file; the new memory's id."""
    return client.post(
        "/memories/import?format=knowrob-owl&filename=log.owl",
        content=log,
        headers={"Content-Type": "application/octet-stream"},
    ).json()["id"]


def test_a_designator_an_object_names_is_that_object():
    put = the_put(log_with({"D0": {}, "Cup_1": {"type": "Cup", "designator": "D0"}}))
    assert put["object_acted_on"] == "Cup_1"
    assert put["participants"] == [
        {"object": "Cup_1", "role": "ObjectActedOn", "property": "objectActedOn", "designator": "D0"}
    ]
    assert "unresolved" not in put


@pytest.mark.parametrize(
    ("designators", "through"),
    [
        # the put-down's designator was equated from the perceived one (a predecessor)
        ({"D1": {"successorDesignator": "D0"}, "Cup_1": {"type": "Cup", "designator": "D1"}, "D0": {}}, ["D1"]),
        # ... or later equated with one an object names (a successor), two steps on
        ({"D0": {"successorDesignator": "D1"}, "D1": {"successorDesignator": "D2"}, "D2": {}}, ["D1", "D2"]),
    ],
    ids=["predecessor", "two-successors-on"],
)
def test_the_chain_reaches_the_object(designators, through):
    designators.setdefault("Cup_1", {"type": "Cup", "designator": through[-1]})
    put = the_put(log_with(designators))
    assert put["object_acted_on"] == "Cup_1"
    (part,) = put["participants"]
    assert (part["object"], part["designator"], part["through"]) == ("Cup_1", "D0", through)


def test_the_nearest_object_of_a_long_chain_is_the_answer():
    # D0 -> D1 (Cup_1) -> D2 (Cup_2, a later perception of the same thing): the nearest is named
    chain = {
        "D0": {"successorDesignator": "D1"},
        "D1": {"successorDesignator": "D2"},
        "D2": {},
        "Cup_1": {"type": "Cup", "designator": "D1"},
        "Cup_2": {"type": "Cup", "designator": "D2"},
    }
    assert the_put(log_with(chain))["object_acted_on"] == "Cup_1"


def test_a_chain_without_an_object_is_left_out_and_says_why(tmp_path):
    log = log_with({"D0": {"successorDesignator": "D1"}, "D1": {}, "Cup_1": {"type": "Cup"}})
    put = the_put(log)
    assert put["participants"] == [] and "object_acted_on" not in put
    assert put["params"]["objectActedOn"] == "D0"  # the designator itself is kept
    (why,) = put["unresolved"]  # the location designator is not an object: no entry for it
    assert {k: why[k] for k in ("property", "role", "designator", "chain")} == {
        "property": "objectActedOn",
        "role": "ObjectActedOn",
        "designator": "D0",
        "chain": ["D0", "D1"],
    }
    assert "no object" in why["reason"]
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path))) as client:
        mid = import_owl(client, log)
        rows = client.post("/query", json={"memory": mid, "find": {"actions": {"type": "PuttingDown"}}}).json()["rows"]
        (row,) = rows
        assert row["objects"] == [] and row["unresolved"][0]["reason"] == why["reason"]
        assert (
            client.post("/query", json={"memory": mid, "find": {"actions": {"object": "Cup_1"}}}).json()["rows"] == []
        )


def test_a_lone_designator_says_it_is_equated_with_nothing():
    (why,) = the_put(log_with({"D0": {}}))["unresolved"]
    assert why["chain"] == ["D0"] and "equated with no other designator" in why["reason"]


def test_two_objects_at_the_same_distance_are_no_answer():
    chain = {
        "D0": {"successorDesignator": ["D1", "D2"]},
        "D1": {},
        "D2": {},
        "Cup_1": {"type": "Cup", "designator": "D1"},
        "Bowl_1": {"type": "Bowl", "designator": "D2"},
    }
    put = the_put(log_with(chain))
    assert put["participants"] == [] and "object_acted_on" not in put
    (why,) = put["unresolved"]
    assert "Bowl_1" in why["reason"] and "Cup_1" in why["reason"]


def test_a_chain_with_a_cycle_ends():
    chain = {"D0": {"successorDesignator": "D1"}, "D1": {"successorDesignator": "D0"}}
    (why,) = the_put(log_with(chain))["unresolved"]
    assert why["chain"] == ["D0", "D1"]


def test_resolved_objects_answer_queries_by_object_and_role(tmp_path):
    log = log_with({"D0": {"successorDesignator": "D1"}, "D1": {}, "Cup_1": {"type": "Cup", "designator": "D1"}})
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path))) as client:
        mid = import_owl(client, log)
        for find in ({"object": "Cup_1"}, {"object": "Cup"}, {"role": "ObjectActedOn", "object": "Cup_1"}):
            r = client.post("/query", json={"memory": mid, "find": {"actions": {"type": "PuttingDown", **find}}})
            (row,) = r.json()["rows"]
            assert (row["entity"], row["object_acted_on"]) == ("Put", "Cup_1"), find
            assert {"id": "Cup_1", "type": "Cup", "role": "ObjectActedOn"} in row["objects"]
        listed = client.get(f"/memories/{mid}/actions?object=Cup_1").json()["items"]
        assert [a["id"] for a in listed] == ["Put"]


def test_chains_resolve_as_a_pure_function():
    chains = Chains.of([("a", "b"), ("b", "c"), ("x", "y")], [("cup", "c")])
    assert chains.resolve("a").target == "cup" and chains.resolve("a").path == ("a", "b", "c")
    assert chains.resolve("c").path == ("c",)
    found = chains.resolve("x")
    assert found.target is None and found.chain == ("x", "y") and found.reason


# ----------------------------------------------------------------------------- the real log
def oracle(g: rdflib.Graph, designator) -> tuple[set[str], list]:
    """Objects naming a designator of `designator`'s chain (breadth first, nearest first) and the chain."""
    owners = {d: o for o, d in g.subject_objects(KR.designator) if (o, rdflib.RDF.type, KR.HumanScaleObject) in g}
    seen, todo, nearest = {designator}, deque([(designator, 0)]), None
    found: set[str] = set()
    while todo:
        d, depth = todo.popleft()
        if nearest is not None and depth > nearest:
            break
        if d in owners:
            nearest = depth
            found.add(ln(owners[d]))
        for e in [*g.objects(d, KR.successorDesignator), *g.subjects(KR.successorDesignator, d)]:
            if e not in seen:
                seen.add(e)
                todo.append((e, depth + 1))
    return found, sorted(ln(s) for s in seen)


def test_the_real_logs_put_downs_and_grasps_by_designator():
    g = rdflib.Graph().parse(need(CRAM), format="xml")
    doc = import_knowrob_owl(CRAM.read_bytes(), "cram_log")
    acts = {a["id"]: a for a in doc["actions"]}
    checked = 0
    for action, designator in g.subject_objects(KR.objectActedOn):
        if (designator, rdflib.RDF.type, KR.CRAMDesignator) not in g:
            continue
        checked += 1
        found, chain = oracle(g, designator)
        got = acts[ln(action)]
        if len(found) == 1:
            assert got["object_acted_on"] == found.pop()
        else:
            assert "object_acted_on" not in got
            (why,) = [u for u in got["unresolved"] if u["property"] == "objectActedOn"]
            assert sorted(why["chain"]) == chain and why["reason"]
    assert checked == 7
    # in this log CRAM built each put-down's object designator anew, never equated with a perceived one
    put_downs = [a for a in acts.values() if a.get("task") == "PUTDOWN"]
    assert len(put_downs) == 4 and all("object_acted_on" not in a and a["unresolved"] for a in put_downs)
    grasps = [a for a in acts.values() if a.get("task") == "GRASP"]
    assert len(grasps) == 3 and all(a["object_acted_on"] for a in grasps)
