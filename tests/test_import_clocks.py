"""Clocks must meet: a narrative and its poses, or a log's events and its declared start/end,
that never overlap in time are refused (422 naming both spans and the gap, nothing stored) unless
`time_offset` makes them meet or `allow_disjoint` stores them with a warning; episode-second
events under a unix `timeStart` keep their own clock. Same through the pipeline, REST (raw and
multipart) and the CLI (`load`, `validate`)."""

from __future__ import annotations

import json
import re
from datetime import UTC, datetime, timedelta
from pathlib import Path

import bson
import numpy as np
import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from memories.importers import clocks
from memories.store.sqlite import SQLiteStore
from memories.validation import InvalidMemory
from service.app import create_app
from service.cli import app as cli
from service.config import Settings
from tests.knowrob import LOGS, need, owl_log

IMPORT = "/memories/import"
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CRAM = LOGS / "robots" / "cram" / "pick-and-place" / "cram_log.owl"
NEEM_TF = DATA / "knowrob_tf" / "NEEM_1" / "tf" / "roslog" / "tf.bson"
PANCAKE = LOGS / "simulation" / "pancakemaking_full" / "pf_1.owl"

#: the CRAM log's own times (2014-04-03 08:06:57 / 08:21:27 UTC) and a tf dump ten years later
LOG_START, LOG_END = 1396512417.0, 1396513287.0
TF_START = datetime(2024, 1, 24, 10, 22, 0, tzinfo=UTC)


def unix(dt: datetime) -> float:
    return dt.timestamp()


def log_2014(start: float = LOG_START, declared: tuple[float, float] | None = None) -> bytes:
    """A tiny CRAM-style log: one pick-up of a mug over the first minutes after `start`."""
    s = int(start)
    individuals: dict = {
        "Act_1": {
            "type": "PickingUpAnObject",
            "startTime": f"timepoint_{s + 10}",
            "endTime": f"timepoint_{s + 70}",
            "objectActedOn": "Mug_1",
        },
        "Mug_1": {"type": "Mug"},
    }
    if declared is not None:
        individuals["Exp_1"] = {
            "type": "RobotExperiment",
            "timeStart": str(declared[0]),
            "timeEnd": str(declared[1]),
        }
    return owl_log(individuals)


def tf_dump(start: datetime = TF_START, seconds: int = 3600, step: int = 60) -> bytes:
    """A `tf.bson` of one frame moving along x over `seconds` from `start` (x = elapsed minutes)."""
    docs = [
        {
            "header": {"seq": i, "stamp": (start + timedelta(seconds=t)).replace(tzinfo=None), "frame_id": "map"},
            "child_frame_id": "base_link",
            "transform": {
                "translation": {"x": t / 60.0, "y": 0.0, "z": 0.0},
                "rotation": {"x": 0, "y": 0, "z": 0, "w": 1},
            },
        }
        for i, t in enumerate(range(0, seconds + 1, step))
    ]
    return b"".join(bson.encode(d) for d in docs)


@pytest.fixture()
def client(tmp_path):
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path / "store"))) as c:
        yield c


def problem(r) -> dict:
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    return r.json()


# --------------------------------------------------------------------------- the sentence


def test_the_sentence_names_both_spans_and_the_gap():
    narrative = clocks.Span(LOG_START, LOG_END)
    poses = clocks.Span(unix(TF_START), unix(TF_START) + 3600)
    said = clocks.sentence("narrative", narrative, "poses", poses)
    assert said == "narrative 2014-04-03 08:06–08:21 UTC, poses 2024-01-24 10:22–11:22 UTC: 9.8 years apart"
    assert clocks.apart(90.0) == "1.5 minutes apart" and clocks.apart(3 * 86400) == "3.0 days apart"
    episode = clocks.sentence("events", clocks.Span(11.6, 33.5), "declared start/end", poses)
    assert episode.startswith("events 11.6–33.5 s (episode seconds), declared start/end 2024-01-24")
    assert episode.endswith("one clock is episode seconds, the other unix time")


def test_meet_leaves_overlapping_clocks_alone_and_does_not_modify_its_input():
    doc = {
        "memory": {"name": "m", "start": 0.0, "end": 10.0, "meta": {}},
        "events": [{"time": 6.0}],
        "poses": [{"frame": "a", "parent": "map", "npz": "p"}],
    }
    arrays = {"p/t": np.array([5.0, 20.0])}
    out, out_arrays = clocks.meet(doc, arrays)
    assert out == doc and np.array_equal(out_arrays["p/t"], arrays["p/t"])
    ((shifted, shifted_arrays),) = clocks.offset({"dump": (doc, arrays)}, -3.0).values()
    assert shifted_arrays["p/t"].tolist() == [2.0, 17.0] and arrays["p/t"].tolist() == [5.0, 20.0]
    assert shifted["memory"]["meta"]["time_offset"] == -3.0 and doc["memory"]["meta"] == {}
    assert (shifted["memory"]["start"], shifted["memory"]["end"]) == (2.0, 17.0)
    with pytest.raises(InvalidMemory):  # a point of the narrative 1 s before the poses: apart
        clocks.meet({**doc, "events": [{"time": 4.0}]}, arrays)


def test_a_time_offset_without_poses_is_refused():
    doc = {"memory": {"name": "m", "start": 0.0, "end": 1.0, "meta": {}}, "events": [{"time": 0.5}]}
    with pytest.raises(InvalidMemory) as exc:
        clocks.offset({"log": (doc, {})}, 5.0)
    assert exc.value.problems[0].pointer == "/time_offset"


def test_poses_inline_shift_too_and_a_shared_array_shifts_once():
    doc = {
        "memory": {"name": "m", "start": 100.0, "end": 110.0, "meta": {}},
        "actions": [{"start": 100.0, "end": 110.0}],
        "poses": [
            {"frame": "a", "parent": "map", "t": [1000.0, 1010.0]},
            {"frame": "b", "parent": "map", "npz": "p"},
            {"frame": "c", "parent": "map", "npz": "p"},
        ],
    }
    with pytest.raises(InvalidMemory) as exc:
        clocks.meet(doc, {"p/t": np.array([1000.0, 1005.0])})
    assert exc.value.problems[0].pointer == "/poses" and "time_offset=-900.000" in exc.value.problems[0].message
    ((shifted, shifted_arrays),) = clocks.offset({"x": (doc, {"p/t": np.array([1000.0, 1005.0])})}, -900.0).values()
    out, arrays = clocks.meet(shifted, shifted_arrays)
    assert out["poses"][0]["t"] == [100.0, 110.0] and arrays["p/t"].tolist() == [100.0, 105.0]


# --------------------------------------------------------------------------- REST, multipart and raw


def test_a_2014_log_with_a_2024_tf_dump_is_refused_naming_both_spans(client):
    files = [("log", ("cram_log.owl", log_2014())), ("tf", ("tf.bson", tf_dump()))]
    body = problem(client.post(IMPORT, files=files))
    (error,) = body["errors"]
    assert error["pointer"] == "/poses" and body["title"] == "Clocks do not meet"
    assert re.match(
        r"narrative 2014-04-03 08:07–08:08 UTC, poses 2024-01-24 10:22–11:22 UTC: 9\.8 years apart", error["detail"]
    )
    assert "time_offset" in error["detail"] and "allow_disjoint" in error["detail"]
    assert client.get("/memories").json()["total"] == 0  # nothing stored


def test_with_a_time_offset_the_poses_answer_at_the_logs_times(client):
    offset = (LOG_START + 10) - unix(TF_START)  # the dump's first sample at the pick-up's start
    files = [("log", ("cram_log.owl", log_2014())), ("tf", ("tf.bson", tf_dump()))]
    r = client.post(IMPORT, params={"time_offset": offset}, files=files)
    assert r.status_code == 201, r.text
    head = client.get(f"/memories/{r.json()['id']}").json()
    assert head["meta"]["time_offset"] == offset and "clock_warnings" not in head["meta"]
    assert head["start"] == LOG_START + 10 and head["end"] == LOG_START + 10 + 3600
    pose = client.get(f"/memories/{head['id']}/pose", params={"frame": "base_link", "at": LOG_START + 10 + 120})
    assert pose.status_code == 200, pose.text
    assert pose.json()["position"][0] == pytest.approx(2.0)  # two minutes into the dump: x = 2


def test_allow_disjoint_stores_with_a_warning_on_the_memory(client):
    files = [("log", ("cram_log.owl", log_2014())), ("tf", ("tf.bson", tf_dump()))]
    r = client.post(IMPORT, params={"allow_disjoint": "true"}, files=files)
    assert r.status_code == 201, r.text
    (warning,) = client.get(f"/memories/{r.json()['id']}").json()["meta"]["clock_warnings"]
    assert warning.startswith("narrative 2014-04-03 08:07–08:08 UTC, poses 2024-01-24 10:22–11:22 UTC: 9.8 years")


def test_a_shifted_dump_that_still_misses_is_refused(client):
    files = [("log", ("cram_log.owl", log_2014())), ("tf", ("tf.bson", tf_dump()))]
    body = problem(client.post(IMPORT, params={"time_offset": -86400.0}, files=files))
    assert body["errors"][0]["pointer"] == "/poses" and "2024-01-23" in body["errors"][0]["detail"]
    assert client.get("/memories").json()["total"] == 0


def test_a_raw_log_whose_events_miss_its_declared_times_on_the_same_clock(client):
    """Events in 2014, `timeStart`/`timeEnd` a year later: one of the two is wrong."""
    declared = (LOG_START + 365 * 86400, LOG_END + 365 * 86400)
    owl = log_2014(declared=declared)
    body = problem(
        client.post(
            IMPORT, params={"filename": "log.owl"}, content=owl, headers={"Content-Type": "application/octet-stream"}
        )
    )
    (error,) = body["errors"]
    assert error["pointer"] == "/memory/start"
    assert error["detail"].startswith(
        "events 2014-04-03 08:07–08:08 UTC, declared start/end 2015-04-03 08:06–08:21 UTC"
    )
    assert client.get("/memories").json()["total"] == 0
    r = client.post(
        IMPORT,
        params={"filename": "log.owl", "allow_disjoint": True},
        content=owl,
        headers={"Content-Type": "application/octet-stream"},
    )
    assert r.status_code == 201, r.text
    assert client.get(f"/memories/{r.json()['id']}").json()["meta"]["clock_warnings"]


def episode_log(time_start: float, time_end: float) -> bytes:
    """A simulated log (KnowRob `pancakemaking_full` style): a cup resting on the table from
    11.6 s, lifted at 14.4 s, set down at 20.5 s (episode seconds) — under a unix timeStart."""
    return owl_log(
        {
            "Exp_1": {"type": "RobotExperiment", "timeStart": str(time_start), "timeEnd": str(time_end)},
            "T_1": {
                "type": "TouchingSituation",
                "inContact": ["Cup_1", "Table_1"],
                "startTime": "timepoint_11.6",
                "endTime": "timepoint_14.4",
            },
            "T_2": {
                "type": "TouchingSituation",
                "inContact": ["Cup_1", "Table_1"],
                "startTime": "timepoint_20.5",
                "endTime": "timepoint_33.5",
            },
            "Cup_1": {"type": "Cup"},
            "Table_1": {"type": "KitchenTable"},
        }
    )


def test_episode_seconds_under_a_unix_time_start_keep_their_own_clock(client):
    """The documented rule: the events' clock wins, the declared span stays in the meta with a
    warning; nothing is shifted (which unix instant episode second 0 was is not in the log)."""
    owl = episode_log(1421856241.0, 1421856263.0)  # 2015-01-21 16:04:01 UTC
    r = client.post(
        IMPORT, params={"filename": "pf.owl"}, content=owl, headers={"Content-Type": "application/octet-stream"}
    )
    assert r.status_code == 201, r.text
    head = client.get(f"/memories/{r.json()['id']}").json()
    assert (head["start"], head["end"], head["time_origin"]) == (11.6, 33.5, "episode")  # not 392,579 hours
    assert head["meta"]["declared_span"] == {"start": 1421856241.0, "end": 1421856263.0}
    (warning,) = head["meta"]["clock_warnings"]
    assert warning.startswith(
        "events 11.6–20.5 s (episode seconds), declared start/end 2015-01-21 16:04:01–16:04:23 UTC"
    )
    assert "one clock is episode seconds, the other unix time" in warning
    grasps = client.get(f"/memories/{head['id']}/activities", params={"type": "Grasping"}).json()
    assert [(a["start"], a["end"]) for a in grasps["items"]] == [(14.4, 20.5)]


def test_an_episode_log_with_a_unix_tf_dump_is_refused(client):
    files = [("log", ("pf.owl", episode_log(11.6, 33.5))), ("tf", ("tf.bson", tf_dump()))]
    (error,) = problem(client.post(IMPORT, files=files))["errors"]
    assert error["pointer"] == "/poses"
    assert error["detail"].startswith("narrative 11.6–33.5 s (episode seconds), poses 2024-01-24 10:22–11:22 UTC")
    assert "one clock is episode seconds, the other unix time" in error["detail"]


# --------------------------------------------------------------------------- the CLI


def test_cli_load_and_validate_print_the_same_message(tmp_path):
    (tmp_path / "cram_log.owl").write_bytes(log_2014())
    dump = tmp_path / "dump"
    dump.mkdir()
    (dump / "tf.bson").write_bytes(tf_dump())
    store = tmp_path / "store"
    runner = CliRunner()
    paths = [str(tmp_path / "cram_log.owl"), str(dump / "tf.bson")]
    out = runner.invoke(cli, ["validate", *paths])
    assert out.exit_code == 1
    assert (
        "/poses: narrative 2014-04-03 08:07–08:08 UTC, poses 2024-01-24 10:22–11:22 UTC: 9.8 years apart" in out.output
    )
    out = runner.invoke(cli, ["load", "--store", str(store), "--json", *paths])
    assert out.exit_code == 1
    (result,) = json.loads(out.stdout)
    assert result["status"] == "rejected" and result["title"] == "Clocks do not meet"
    assert result["errors"][0]["pointer"] == "/poses" and "9.8 years apart" in result["errors"][0]["detail"]
    assert json.loads(runner.invoke(cli, ["list", "--store", str(store), "--json"]).stdout)["total"] == 0
    offset = str((LOG_START + 10) - unix(TF_START))
    out = runner.invoke(cli, ["validate", "--time-offset", offset, *paths])
    assert out.exit_code == 0, out.output
    out = runner.invoke(cli, ["load", "--store", str(store), "--json", "--time-offset", offset, *paths])
    assert out.exit_code == 0, out.output
    assert json.loads(out.stdout)[0]["status"] == "stored"
    out = runner.invoke(cli, ["load", "--store", str(tmp_path / "other"), "--allow-disjoint", *paths])
    assert out.exit_code == 0, out.output
    assert "warning" in out.output and "9.8 years apart" in out.output


# --------------------------------------------------------------------------- the shared recordings


def test_the_shared_cram_log_with_the_shared_tf_dump(client):
    """The exact pairing: the 2014 CRAM log and the 2024-ish NEEM tf dump."""
    owl, tf = need(CRAM).read_bytes(), need(NEEM_TF).read_bytes()
    files = [("log", ("cram_log.owl", owl)), ("tf", ("tf.bson", tf))]
    (error,) = problem(client.post(IMPORT, files=files))["errors"]
    assert error["pointer"] == "/poses"
    assert re.match(
        r"narrative 2014-04-03 08:\d\d–08:\d\d UTC, poses 2024-01-24 1\d:\d\d–1\d:\d\d UTC: 9\.8 years apart",
        error["detail"],
    )
    assert client.get("/memories").json()["total"] == 0
    hint = float(re.search(r"time_offset=(-?\d+\.\d+)", error["detail"]).group(1))
    r = client.post(IMPORT, params={"time_offset": hint}, files=files)
    assert r.status_code == 201, r.text
    head = client.get(f"/memories/{r.json()['id']}").json()
    assert head["end"] - head["start"] < 2 * 3600  # not 85,995 hours
    hand = client.get(f"/memories/{head['id']}/pose", params={"frame": "SK_GenesisRightHand", "at": head["start"] + 5})
    assert hand.status_code == 200, hand.text


def test_a_shared_pancake_log_under_a_unix_time_start(client):
    """pf_1 with its timeStart/timeEnd rewritten to unix time: the holds derive as before."""
    original = need(PANCAKE).read_bytes()
    variant = re.sub(rb"(<knowrob:timeStart[^>]*>)[^<]*", rb"\g<1>1421856241.0", original)
    variant = re.sub(rb"(<knowrob:timeEnd[^>]*>)[^<]*", rb"\g<1>1421856263.0", variant)
    assert variant != original
    ids = []
    for name, data in (("pf_1.owl", original), ("pf_1_unix.owl", variant)):
        r = client.post(
            IMPORT, params={"filename": name}, content=data, headers={"Content-Type": "application/octet-stream"}
        )
        assert r.status_code == 201, r.text
        ids.append(r.json()["id"])
    heads = [client.get(f"/memories/{i}").json() for i in ids]
    assert [(h["start"], h["end"], h["time_origin"]) for h in heads] == [(11.603, 33.549, "episode")] * 2
    assert "clock_warnings" not in heads[0]["meta"] and len(heads[1]["meta"]["clock_warnings"]) == 1
    grasps = [client.get(f"/memories/{i}/activities", params={"type": "Grasping"}).json()["items"] for i in ids]
    assert [(a["start"], a["end"]) for a in grasps[0]] == [(a["start"], a["end"]) for a in grasps[1]] != []


def test_a_neem_whose_triples_and_tf_never_meet(client):
    """One mongodump: its actions (triples) in 2024, its tf a day later; the same rule."""
    from tests.test_import_mongodump import dump, tf, triples

    late = [tf("cup", "map", 86400.0), tf("cup", "map", 86402.0)]
    files = [("tf", ("neem/tf.bson", dump(late))), ("triples", ("neem/triples.bson", dump(triples())))]
    (error,) = problem(client.post(IMPORT, files=files))["errors"]
    assert error["pointer"] == "/poses" and error["detail"].endswith("or allow_disjoint=true)")
    assert re.match(
        r"narrative 2024-01-24 10:00:00–10:00:01 UTC, poses 2024-01-25 10:00:00–10:00:02 UTC: 24\.0 hours apart",
        error["detail"],
    )
    r = client.post(IMPORT, params={"time_offset": -86400.0}, files=files)
    assert r.status_code == 201, r.text
    head = client.get(f"/memories/{r.json()['id']}").json()
    assert head["end"] - head["start"] == pytest.approx(2.0)  # the tf's two seconds, now over the actions
    pose = client.get(f"/memories/{head['id']}/pose", params={"frame": "cup", "at": head["start"] + 1.0})
    assert pose.status_code == 200, pose.text


def test_malformed_items_are_left_to_validation():
    """The clock check never fails on what validation rejects next (with its own pointer)."""
    doc = {
        "memory": {"name": "m", "start": None, "end": "late", "meta": {"declared_span": {"start": "x"}}},
        "events": ["not an item", {"time": "noon"}],
        "actions": [{"start": 5.0, "failures": "none"}],
        "poses": [{"frame": "a", "parent": "map", "t": ["a", "b"]}, "junk", {"frame": "b", "npz": "missing"}],
        "contacts": [{"intervals": "always"}],
    }
    out, _ = clocks.meet(doc, {})
    assert out["events"] == doc["events"] and out["poses"] == doc["poses"]
    ((shifted, _),) = clocks.offset({"x": ({**doc, "poses": [*doc["poses"], {"t": [1.0]}]}, {})}, 2.0).values()
    assert shifted["poses"][:3] == doc["poses"] and shifted["poses"][3] == {"t": [3.0]}
