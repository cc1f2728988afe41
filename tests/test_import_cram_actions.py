"""CRAM and KnowRob actions get the TBox's task classes on import, roles are role classes,
metadata.xml names the agent and the experiment; on the real shared logs, over REST, as a user
asks: put-downs by class and by task, grasps, `?agent=PR2`, which put-downs failed.

Expected answers are counted from the raw OWL with rdflib (task contexts, eventFailure), not
from the importer's output."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import pytest
import rdflib
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from memories.importers.action_classes import PLAN_CONSTRUCTS, action_class, role_of
from memories.importers.knowrob_owl import import_files, import_knowrob_owl
from memories.store.base import MemoryFilter
from memories.store.sqlite import SQLiteStore
from memories.validation import InvalidMemory, parse_memory
from service.app import create_app
from service.cli import app as cli
from service.config import Settings
from tests.knowrob import KR, LOGS, ln, need, owl_log, performed_task

CRAM_DIR = LOGS / "robots" / "cram" / "pick-and-place"
CRAM = CRAM_DIR / "cram_log.owl"
CRAM_NS = "http://knowrob.org/kb/cram_log.owl#"
METADATA = CRAM_DIR / "metadata.xml"
SHERLOCK = LOGS / "robots" / "robosherlock" / "table-top-scene" / "cram_log.owl"
PF1 = LOGS / "simulation" / "pancakemaking_full" / "pf_1.owl"


# ----------------------------------------------------------------------------- the real logs
def raw(path: Path) -> rdflib.Graph:
    return rdflib.Graph().parse(need(path), format="xml")


def with_task(g: rdflib.Graph, task: str) -> set[str]:
    return {ln(s) for s, o in g.subject_objects(KR.taskContext) if str(o) == task}


def raw_failed_put_downs(g: rdflib.Graph) -> set[str]:
    """PUTDOWN tasks with an eventFailure on themselves or on a perform construct performing them."""
    failing = set(g.subjects(KR.eventFailure, None))
    failing |= {t for t in (performed_task(g, s) for s in failing) if t is not None}
    return {ln(s) for s in failing if str(g.value(s, KR.taskContext)) == "PUTDOWN"}


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """One service with the CRAM log (uploaded with its metadata.xml as a multipart part) and
    the RoboSherlock log (no metadata.xml: its own ExperimentMetaData individual)."""
    need(CRAM)
    store = SQLiteStore(tmp_path_factory.mktemp("cram") / "store")
    with TestClient(create_app(Settings(), store)) as client:
        files = {"log": ("cram_log.owl", CRAM.read_bytes()), "metadata": ("metadata.xml", METADATA.read_bytes())}
        r = client.post("/memories/import?format=knowrob-owl", files=files)
        assert r.status_code == 201, r.text
        cram = r.json()["id"]
        body = need(SHERLOCK).read_bytes()
        r = client.post(
            "/memories/import?format=knowrob-owl&filename=cram_log.owl",
            headers={"Content-Type": "application/octet-stream"},
            content=body,
        )
        assert r.status_code == 201, r.text
        client.ids = {"cram": cram, "sherlock": r.json()["id"]}
        yield client


def query(live: Any, find: dict[str, Any], memory: str = "cram") -> list[dict[str, Any]]:
    r = live.post("/query", json={"memory": live.ids[memory], "find": find, "limit": 100000})
    assert r.status_code == 200, r.text
    return r.json()["rows"]


def entities(rows: list[dict[str, Any]]) -> set[str]:
    return {r["entity"] for r in rows}


def test_put_downs_by_class_are_exactly_the_putdown_tasks(live):
    g = raw(CRAM)
    put_downs = with_task(g, "PUTDOWN")
    assert len(put_downs) == 4
    assert entities(query(live, {"actions": {"type": "PuttingDown"}})) == put_downs
    assert entities(query(live, {"actions": {"task": "PUTDOWN"}})) == put_downs
    assert entities(query(live, {"actions": {"task": "putdown"}})) == put_downs
    rows = query(live, {"actions": {"type": "PuttingDown"}})
    assert {(r["type"], r["original_type"], r["task"]) for r in rows} == {("PuttingDown", "CRAMAction", "PUTDOWN")}


def test_grasps_by_class_are_exactly_the_grasp_tasks(live):
    grasps = with_task(raw(CRAM), "GRASP")
    assert len(grasps) == 3
    assert entities(query(live, {"actions": {"type": "Grasping"}})) == grasps
    assert entities(query(live, {"actions": {"type": "grasping"}})) == grasps


def test_the_log_lists_under_its_robot_with_a_readable_name(live):
    listed = live.get("/memories?agent=PR2").json()["items"]
    by_id = {m["id"]: m for m in listed}
    assert set(by_id) == {live.ids["cram"], live.ids["sherlock"]}
    cram = by_id[live.ids["cram"]]
    assert cram["name"] == "RoboHow Review Year 2 Demo Part 1"
    assert (cram["start"], cram["end"]) == (1396512417.0, 1396513287.0)
    assert cram["meta"]["experiment_name"] == "exp-2014-04-03_10-06-57"
    assert cram["meta"]["description"].startswith("Finished the first part very nicely")
    assert by_id[live.ids["sherlock"]]["name"] == "RoboSherlock Experiments"
    assert live.get("/memories?agent=Boxy").json()["total"] == 0


def test_which_put_downs_failed(live):
    g = raw(CRAM)
    failed = raw_failed_put_downs(g)
    assert len(failed) == 1
    rows = query(live, {"actions": {"type": "PuttingDown", "status": "failed"}})
    assert entities(rows) == failed
    (row,) = rows
    assert [f["type"] for f in row["failures"]] == ["ManipulationPoseUnreachable"]
    raiser = row["failures"][0]["raised_by"]
    assert str(g.value(rdflib.URIRef(f"http://knowrob.org/kb/cram_log.owl#{raiser}"), KR.taskContext)) == "GOAL-PERFORM"
    by_failures = query(live, {"failures": {"action_type": "PuttingDown"}})
    assert {r["action"] for r in by_failures} == failed


def test_failure_totals_survive_and_perception_failures_are_perceptions(live):
    g = raw(CRAM)
    raw_counts = Counter(ln(t) for f in set(g.objects(None, KR.eventFailure)) for t in g.objects(f, rdflib.RDF.type))
    raw_counts.pop("namedIndividual", None)
    rows = query(live, {"failures": {}})
    assert Counter(r["type"] for r in rows) == raw_counts
    not_found = [r for r in rows if r["type"] == "ObjectNotFound"]
    assert {r["action_type"] for r in not_found} == {"Perceiving"}


def test_roles_are_role_classes_any_case(live):
    g = raw(CRAM)
    objects = set(g.subjects(rdflib.RDF.type, KR.HumanScaleObject))
    owned = {d for o in objects for d in g.objects(o, KR.designator)}  # a designator stands for its object
    acted_on = {ln(s) for s, o in g.subject_objects(KR.objectActedOn) if o in objects or o in owned}
    assert acted_on
    for spelling in ("ObjectActedOn", "objectActedOn", "OBJECTACTEDON", "Patient"):
        assert entities(query(live, {"actions": {"role": spelling, "nested": "all"}})) >= acted_on, spelling
    assert entities(query(live, {"actions": {"role": "ObjectActedOn", "nested": "all"}})) == acted_on
    # each task once: every acting level is in exactly one answer, as it or as one of its levels
    answers = query(live, {"actions": {"role": "ObjectActedOn"}})
    found = Counter(i for r in answers for i in {r["entity"], *(lv["id"] for lv in r.get("levels", ()))})
    assert set(found) >= acted_on and all(found[i] == 1 for i in acted_on)
    rows = query(live, {"actions": {"type": "Grasping", "role": "objectActedOn"}})
    assert {o["role"] for r in rows for o in r["objects"]} == {"ObjectActedOn"}


def test_listings_filter_by_task_goal_and_class(live):
    mid = live.ids["cram"]
    g = raw(CRAM)

    def listed(params: str) -> set[str]:
        return {a["id"] for a in live.get(f"/memories/{mid}/actions?limit=10000&{params}").json()["items"]}

    assert listed("task=PUTDOWN") == listed("type=PuttingDown") == with_task(g, "PUTDOWN")
    assert listed("task=PUT*") == with_task(g, "PUTDOWN")
    goals = {ln(s) for s, o in g.subject_objects(KR.goalContext) if str(o).startswith("(OBJECT-PUT ")}
    assert goals and listed("goal=(OBJECT-PUT*") == goals
    navigations = {ln(s) for s in g.subjects(rdflib.RDF.type, KR.BaseMovement)}
    assert listed("type=Navigating") == navigations == listed("type=BaseMovement")
    assert listed("task=*NAVIGATE") == navigations
    failures = live.get(f"/memories/{mid}/failures?limit=1000").json()["items"]
    assert {f["task"] for f in failures if f["action_type"] == "PuttingDown"} == {"PUTDOWN"}


def test_perception_log_is_perceiving(live):
    g = raw(SHERLOCK)
    uima = {ln(s) for s in g.subjects(rdflib.RDF.type, KR.UIMAPerception)}
    every_level = entities(query(live, {"actions": {"type": "Perceiving", "nested": "all"}}, "sherlock"))
    assert uima and uima <= every_level
    assert entities(query(live, {"actions": {"task": "UIMA-PERCEIVE", "nested": "all"}}, "sherlock")) == uima
    detected = query(live, {"actions": {"type": "Perceiving", "role": "DetectedObject", "nested": "all"}}, "sherlock")
    assert {r["entity"] for r in detected} == {ln(s) for s in g.subjects(KR.perceptionResult, None)}
    # SEE-OBJECT > REPLACEABLE-FUNCTION-SEE-OBJECT > CRAMPerceive > PerceivingObjects > UIMAPerception:
    # one perception, five levels; by class and by task each perception is one row holding its UIMA call
    for find in ({"type": "Perceiving"}, {"task": "UIMA-PERCEIVE"}, {"type": "UIMAPerception"}):
        rows = query(live, {"actions": find}, "sherlock")
        held = [{lv["id"] for lv in r["levels"]} & uima for r in rows]
        assert len(rows) == len(uima) and all(len(h) == 1 for h in held), find
        assert set().union(*held) == uima
        assert all(r["levels"][0]["id"] == r["entity"] and r["levels"][0]["task"] == "SEE-OBJECT" for r in rows)


@pytest.mark.parametrize("path", [CRAM, SHERLOCK], ids=["pick-and-place", "robosherlock"])
def test_every_task_node_of_a_real_log_is_classified(path):
    """Held out from each other: the phrase table is general vocabulary; on either log every
    action whose type or task is not a plan construct gets a task class."""
    doc = import_knowrob_owl(need(path).read_bytes(), "log")
    unclassified = Counter(
        (a["original_type"], a["task"])
        for a in doc["actions"]
        if "classified_by" not in a and a["original_type"] not in PLAN_CONSTRUCTS and a["task"] not in PLAN_CONSTRUCTS
    )
    # the CRAM demo's entry points name the demo, not a task
    assert set(unclassified) <= {("CRAMAction", "DEMO"), ("CRAMAction", "REPLACEABLE-FUNCTION-DEMO")}, unclassified


def test_cli_load_picks_up_the_metadata_beside_the_log(tmp_path):
    store = str(tmp_path / "store")
    runner = CliRunner()
    result = runner.invoke(cli, ["load", str(need(CRAM)), str(METADATA), "--store", store])
    assert result.exit_code == 0, result.output
    assert "skipped" in result.output
    (head,), total = SQLiteStore(Path(store)).list_headers(MemoryFilter(agent="PR2"), 0, 10)
    assert total == 1 and head["name"] == "RoboHow Review Year 2 Demo Part 1" and head["agent"] == "PR2"
    # the same log is the same memory with or without its metadata: a bare re-import conflicts
    with TestClient(create_app(Settings(), SQLiteStore(Path(store)))) as client:
        assert (
            client.post(
                "/memories/import?format=knowrob-owl",
                headers={"Content-Type": "application/octet-stream"},
                content=CRAM.read_bytes(),
            ).status_code
            == 409
        )
    # a directory holding the log and its metadata loads as that one memory
    again = runner.invoke(cli, ["load", str(CRAM_DIR), "--store", store, "--replace"])
    assert again.exit_code == 0, again.output
    (head,), total = SQLiteStore(Path(store)).list_headers(MemoryFilter(agent="PR2"), 0, 10)
    assert total == 1 and head["meta"]["metadata_file"] == "metadata.xml"


# ----------------------------------------------------------------------------- names and tables
@pytest.mark.parametrize(
    ("knowrob_type", "task", "expected"),
    [
        ("CRAMAction", "PUTDOWN", "PuttingDown"),
        ("CRAMAction", "GRASP", "Grasping"),
        ("CRAMAction", "LIFT", "Lifting"),
        ("CRAMAction", "PICKUP", "PickingUp"),
        ("CRAMAction", "PICKING-UP", "PickingUp"),
        ("CRAMAction", "REPLACEABLE-FUNCTION-NAVIGATE", "Navigating"),
        ("CRAMAction", "GOING", "Navigating"),
        ("CRAMAction", "PERCEIVE", "Perceiving"),
        ("CRAMAction", "DETECTING", "LookingFor"),
        ("CRAMAction", "SEARCHING", "LookingFor"),
        ("CRAMAction", "LOOK-AT", "LookingAt"),
        ("CRAMAction", "REACH", "Reaching"),
        ("CRAMAction", "RETRACT", "Retracting"),
        ("CRAMAction", "MOVE-TORSO", "MovingTorso"),
        ("CRAMAction", "OPEN-GRIPPER", "OpeningGripper"),
        ("CRAMAction", "CLOSE-GRIPPER", "ClosingGripper"),
        ("CRAMAction", "SETTING-GRIPPER", "SettingGripper"),
        ("CRAMAction", "PARK-ARMS", "ParkingArms"),
        ("CRAMAction", "FETCH", "Fetching"),
        ("CRAMAction", "DELIVERING", "Delivering"),
        ("CRAMAction", "TRANSPORT", "Transporting"),
        ("CRAMAction", "REPLACEABLE-FUNCTION-PICK-AND-PLACE", "PickAndPlace"),
        ("CRAMAction", "POURING", "Pouring"),
        ("CRAMAction", "FLIP-PANCAKE", "Flipping"),
        ("CRAMAction", "ACCESSING", "Opening"),
        ("CRAMAction", "SLICING", "Slicing"),
        ("CRAMAction", "WIPING", "Cleaning"),
        ("PickingUpAnObject", None, "PickingUp"),
        ("PuttingDownAnObject", None, "PuttingDown"),
        ("BaseMovement", "REPLACEABLE-FUNCTION-NAVIGATE", "Navigating"),
        ("ArmMovement", "VOLUNTARY-BODY-MOVEMENT-ARMS", "AssumingArmPose"),
        ("HeadMovement", "VOLUNTARY-BODY-MOVEMENT-HEAD", "LookingAt"),
        ("CRAMAction", "VOLUNTARY-BODY-MOVEMENT-TORSO", "MovingTorso"),
        ("VoluntaryBodyMovement", None, "AssumingPose"),
        ("TorsoMovement", None, "MovingTorso"),
        ("ReleasingGraspOfSomething", None, "Releasing"),
        ("OpeningADrawer", None, "Opening"),
        ("UIMAPerception", "UIMA-PERCEIVE", "Perceiving"),
        ("VisualPerception", None, "Perceiving"),
        ("GraspingSomething", None, "Grasping"),
        ("Reaching", None, "Reaching"),
        ("Retracting", None, "Retracting"),
        ("LookingForSomething", None, "LookingFor"),
        ("OpeningAGripper", None, "OpeningGripper"),
        ("ClosingAGripper", None, "ClosingGripper"),
        ("PerceivingObjects", "PERFORM-ACTION-DESIGNATOR", "Perceiving"),
        ("PuttingDown", None, "PuttingDown"),  # a SOMA-typed log: kept
        ("ArmMovement", "REACH", "Reaching"),  # the task names what the arm movement did
        ("UIMAPerception", "DETECT", "LookingFor"),  # the more specific of the two
    ],
)
def test_action_class_table(knowrob_type, task, expected):
    assert action_class(knowrob_type, task).type == expected


@pytest.mark.parametrize(
    ("knowrob_type", "task"),
    [
        ("WithFailureHandling", "WITH-FAILURE-HANDLING"),
        ("CRAMAchieve", "GOAL-ACHIEVE"),
        ("CRAMAction", "DEMO"),
        ("PerformOnProcessModule", "GOAL-PERFORM-ON-PROCESS-MODULE"),
        ("CRAMAction", "FROBNICATE-WIDGET"),
    ],
)
def test_plan_constructs_and_unknown_names_keep_their_type(knowrob_type, task):
    found = action_class(knowrob_type, task)
    assert (found.type, found.rule) == (knowrob_type, None)


def test_role_table():
    assert role_of("objectActedOn") == "ObjectActedOn"
    assert role_of("perceptionResult") == "DetectedObject"
    assert role_of("putdownLocation") == "DestinationLocation"
    assert role_of("patient") == "Patient"  # a TBox role, any case
    assert role_of("somethingElse") == "SomethingElse"


# ----------------------------------------------------------------------------- small logs
TIMES = {"startTime": "timepoint_100", "endTime": "timepoint_110"}


def small_plan(**extra: dict[str, Any]) -> bytes:
    """A CRAM-shaped plan: a demo performing a put-down through the perform constructs."""
    return owl_log(
        {
            "Demo": {"type": "CRAMAction", "taskContext": "DEMO", **TIMES, "subAction": ["Perform", "Grasp"]},
            "Perform": {
                "type": "CRAMPerform",
                "taskContext": "GOAL-PERFORM",
                **TIMES,
                "subAction": "Designator",
                "eventFailure": "F1",
            },
            "Designator": {
                "type": "PerformActionDesignator",
                "taskContext": "PERFORM-ACTION-DESIGNATOR",
                **TIMES,
                "subAction": "OnModule",
            },
            "OnModule": {
                "type": "PerformOnProcessModule",
                "taskContext": "GOAL-PERFORM-ON-PROCESS-MODULE",
                **TIMES,
                "subAction": "Put",
            },
            "Put": {"type": "CRAMAction", "taskContext": "PUT-DOWN-OBJECT", **TIMES, "objectActedOn": "Cup_1"},
            "Grasp": {"type": "GraspingSomething", "taskContext": "GraspCup", **TIMES, "objectActedOn": "Cup_1"},
            "F1": {"type": "ManipulationPoseUnreachable"},
            "Cup_1": {"type": "Cup"},
            **extra,
        }
    )


def test_a_failed_perform_fails_the_task_it_performs():
    doc = import_knowrob_owl(small_plan(), "plan")
    acts = {a["id"]: a for a in doc["actions"]}
    assert acts["Put"]["type"] == "PuttingDown" and acts["Put"]["status"] == "failed"
    assert acts["Put"]["failures"] == [
        {
            "id": "F1",
            "type": "ManipulationPoseUnreachable",
            "types": ["ManipulationPoseUnreachable"],
            "time": 110.0,
            "handler": None,
            "handlers": [],
            "raised_by": "Perform",
        }
    ]
    assert acts["Perform"]["status"] == "failed" and acts["Perform"]["failures"] == []
    assert doc["memory"]["meta"]["failure_counts"] == {"ManipulationPoseUnreachable": 1}
    parse_memory(doc)


def test_a_perform_of_several_tasks_keeps_its_failure():
    doc = import_knowrob_owl(
        small_plan(
            OnModule={
                "type": "PerformOnProcessModule",
                "taskContext": "GOAL-PERFORM-ON-PROCESS-MODULE",
                **TIMES,
                "subAction": ["Put", "Grasp2"],
            },
            Grasp2={"type": "CRAMAction", "taskContext": "GRASP", **TIMES},
        ),
        "plan",
    )
    acts = {a["id"]: a for a in doc["actions"]}
    assert [f["id"] for f in acts["Perform"]["failures"]] == ["F1"]
    assert acts["Put"]["status"] == "succeeded"


def test_a_human_label_class_inside_the_plan_tree_is_an_action():
    doc = import_knowrob_owl(small_plan(), "plan")
    grasp = next(a for a in doc["actions"] if a["id"] == "Grasp")
    assert (grasp["type"], grasp["original_type"], grasp["parent"]) == ("Grasping", "GraspingSomething", "Demo")
    assert doc["annotations"] == []
    assert grasp["participants"] == [{"object": "Cup_1", "role": "ObjectActedOn", "property": "objectActedOn"}]


def test_pancake_grasps_stay_annotations():
    doc = import_knowrob_owl(need(PF1).read_bytes(), "pf_1")
    assert {a["type"] for a in doc["annotations"]} == {"GraspingSomething"}
    assert not any(a["original_type"] == "GraspingSomething" for a in doc["actions"])


def test_unknown_task_names_are_kept_and_filterable(tmp_path):
    owl = owl_log({"A": {"type": "CRAMAction", "taskContext": "FROBNICATE-WIDGET", **TIMES}})
    doc, _ = import_files({"frob.owl": owl})
    (a,) = doc["actions"]
    assert (a["type"], a["task"], a.get("classified_by")) == ("CRAMAction", "FROBNICATE-WIDGET", None)
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path))) as client:
        mid = client.post(
            "/memories/import?format=knowrob-owl&filename=frob.owl",
            headers={"Content-Type": "application/octet-stream"},
            content=owl,
        ).json()["id"]
        rows = client.post("/query", json={"memory": mid, "find": {"actions": {"task": "frob*"}}}).json()["rows"]
        assert [r["entity"] for r in rows] == ["A"]
        assert client.get(f"/memories/{mid}/actions?type=CRAMAction").json()["total"] == 1


# ----------------------------------------------------------------------------- metadata.xml
META = b"""<?xml version="1.0" encoding="utf-8"?>
<meta-data>
  <description>a test run</description>
  <experiment>Kitchen test</experiment>
  <experiment-name>exp-1</experiment-name>
  <robot>Boxy</robot>
  <time-start>90</time-start>
  <time-end>120</time-end>
  <site>lab</site>
</meta-data>
"""


def test_metadata_gives_agent_name_times_description():
    doc, _ = import_files({"log.owl": small_plan(), "metadata.xml": META})
    head = doc["memory"]
    assert (head["name"], head["agent"], head["start"], head["end"]) == ("Kitchen test", "Boxy", 90.0, 120.0)
    assert head["meta"]["description"] == "a test run" and head["meta"]["site"] == "lab"
    assert head["meta"]["experiment_name"] == "exp-1"


def test_metadata_recognised_by_its_root_and_times_widened():
    doc, _ = import_files({"x": small_plan(), "y": META.replace(b"<time-end>120", b"<time-end>105")})
    assert doc["memory"]["agent"] == "Boxy" and doc["memory"]["end"] == 110.0  # the actions end later


def test_names_without_metadata():
    assert import_files({"kitchen_run.owl": small_plan()})[0]["memory"]["name"] == "kitchen_run"
    assert import_files({"": small_plan()})[0]["memory"]["name"] not in ("", "knowrob-owl import")


@pytest.mark.parametrize(
    ("meta", "pointer"),
    [
        (b"<meta-data><time-start>soon</time-start></meta-data>", "/metadata.xml/time-start"),
        (b"<meta-data><robot>PR2</robot>", "/metadata.xml"),
        (b'<!DOCTYPE m [<!ENTITY a "aaaa">]><meta-data><robot>&a;</robot></meta-data>', "/metadata.xml"),
    ],
)
def test_bad_metadata_is_a_pointed_problem(tmp_path, meta, pointer):
    with pytest.raises(InvalidMemory) as err:
        import_files({"log.owl": small_plan(), "metadata.xml": meta})
    assert err.value.problems[0].pointer == pointer
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path))) as client:
        files = {"log": ("log.owl", small_plan()), "metadata": ("metadata.xml", meta)}
        r = client.post("/memories/import?format=knowrob-owl", files=files)
        assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == pointer
        assert client.get("/memories").json()["total"] == 0


def test_metadata_alone_is_not_a_log():
    with pytest.raises(InvalidMemory, match="only a metadata.xml"):
        import_files({"metadata.xml": META})


# ----------------------------------------------------------------------------- each task once
def descendants(g: rdflib.Graph, node) -> set:
    out, todo = set(), list(g.objects(node, KR.subAction))
    while todo:
        child = todo.pop()
        if child not in out:
            out.add(child)
            todo += list(g.objects(child, KR.subAction))
    return out


def test_each_perception_once_and_every_level_with_nested_all(live):
    """CRAMPerceive (GOAL-PERCEIVE-OBJECT) holds the UIMAPerception it ran: one perception."""
    g = raw(CRAM)
    levels_in_log = {ln(s) for cls in (KR.CRAMPerceive, KR.UIMAPerception) for s in g.subjects(rdflib.RDF.type, cls)}
    assert entities(query(live, {"actions": {"type": "Perceiving", "nested": "all"}})) == levels_in_log
    rows = query(live, {"actions": {"type": "Perceiving"}})
    held = [[lv["id"] for lv in r.get("levels") or [{"id": r["entity"]}]] for r in rows]
    flat = [i for ids in held for i in ids]
    assert sorted(flat) == sorted(levels_in_log)  # every level in exactly one answer
    assert len(rows) < len(levels_in_log)
    answers = {r["entity"] for r in rows}
    node = {ln(s): s for s in g.subjects(rdflib.RDF.type, None)}
    for r, ids in zip(rows, held, strict=True):
        assert ids[0] == r["entity"]  # the outermost level answers
        assert {ln(d) for d in descendants(g, node[r["entity"]])} >= set(ids[1:])
        assert not answers & {ln(d) for d in descendants(g, node[r["entity"]])}  # never one inside another
    by_task = query(live, {"actions": {"task": "UIMA-PERCEIVE"}})
    assert {r["entity"] for r in by_task} <= answers
    assert sorted(i for r in by_task for i in (lv["id"] for lv in r["levels"]) if i.startswith("UIMA")) == sorted(
        ln(s) for s in g.subjects(rdflib.RDF.type, KR.UIMAPerception)
    )


def test_the_error_matrix_counts_each_failure_once_with_its_raiser(live):
    g = raw(CRAM)
    mid = live.ids["cram"]
    failures = set(g.objects(None, KR.eventFailure))
    matrix = live.get(f"/analytics/errors?memory={mid}").json()
    assert matrix["total"] == len(failures)
    raw_counts = Counter(ln(t) for f in failures for t in g.objects(f, rdflib.RDF.type) if ln(t) != "namedIndividual")
    assert dict(zip(matrix["cols"], matrix["col_totals"], strict=True)) == raw_counts
    cells = live.get(f"/analytics/errors/cell?memory={mid}").json()["items"]
    assert sorted(c["failure"] for c in cells) == sorted(ln(f) for f in failures)
    answering = {r["entity"] for r in query(live, {"actions": {}})}
    for cell in cells:
        naming = {ln(s) for s in g.subjects(KR.eventFailure, rdflib.URIRef(f"{CRAM_NS}{cell['failure']}"))}
        assert cell["action"] in answering
        assert {cell["action"], cell["raised_by"]} & naming, cell  # the action or its raiser recorded it
    not_found = [c for c in cells if c["failure_type"] == "ObjectNotFound"]
    assert {c["action_type"] for c in not_found} == {"Perceiving"}
    # raised on the process-module construct performing a UIMA call, which a CRAMPerceive holds: the
    # failure counts for the CRAMPerceive (the perception), the construct kept as its raiser
    for c in not_found:
        raiser = rdflib.URIRef(f"{CRAM_NS}{c['raised_by']}")
        assert str(g.value(raiser, KR.taskContext)) == "GOAL-PERFORM-ON-PROCESS-MODULE"
        assert str(g.value(rdflib.URIRef(f"{CRAM_NS}{c['action']}"), KR.taskContext)) == "GOAL-PERCEIVE-OBJECT"
        assert raiser in descendants(g, rdflib.URIRef(f"{CRAM_NS}{c['action']}"))
    (put,) = [c for c in cells if c["action_type"] == "PuttingDown"]
    assert str(g.value(rdflib.URIRef(f"{CRAM_NS}{put['raised_by']}"), KR.taskContext)) == "GOAL-PERFORM"


def test_the_base_at_the_end_of_each_put_down_is_one_row_each(live):
    g = raw(CRAM)
    ends = sorted(
        float(ln(g.value(s, KR.endTime)).rsplit("_", 1)[1])
        for s in g.subjects(KR.taskContext, None)
        if str(g.value(s, KR.taskContext)) == "PUTDOWN"
    )
    for find in ({"type": "PuttingDown"}, {"task": "PUTDOWN"}):
        r = live.post(
            "/query",
            json={"memory": live.ids["cram"], "find": {"actions": find}, "at": "end", "pose": {"frame": "base_link"}},
        )
        assert r.status_code == 200, r.text
        rows = r.json()["rows"]
        assert [row["time"] for row in rows] == ends, find
        assert all(row["pose"] is None and row["pose_error"] for row in rows)  # the log has no tf: said, not guessed
