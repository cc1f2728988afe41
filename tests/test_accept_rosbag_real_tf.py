"""The real KnowRob tf recording converted into ROS 1 and ROS 2 bags, the ways a bridge would
(tf2 or ROS 1 `tf/tfMessage` types, one transform a message or one stamp a message, recorded at
the stamp or when the logger stored it): imported over REST and the CLI, its poses equal an
independent scipy computation from the raw bson documents at random times (its ms stamps, the
clock-offset snapshot an hour later and its re-parenting included), and a second import of the
same bytes answers 409 on either way in (raw body, CLI).

The general check runs on every tf recording it is given: each `tf.bson` of the shared data, and
the mongodump tf files named in `ROBOMEMORY_TF_RECORDINGS` (paths separated by `os.pathsep`),
recordings this repository has never seen. Random frames at random times, in their root and
in another frame of their tree, against `tests.tf_reference` from the raw documents."""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import bson
import numpy as np
import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from memories.importers.knowrob_mongodump import frame_name
from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.cli import app as cli
from service.config import Settings
from tests.bags import tf_dump_bag, tf_dump_rows
from tests.test_poses_real_tf import DATA, HANDS_HEAD_CUP_BOWL, TF, motion_span, raw_samples, snapshot_time
from tests.tf_reference import reference_in_root, reference_pose, same_rotation, tf_conventions

RECORDINGS = sorted(DATA.glob("**/tf.bson")) + [
    Path(p) for p in os.environ.get("ROBOMEMORY_TF_RECORDINGS", "").split(os.pathsep) if p.strip()
]
need_shared = pytest.mark.skipif(not TF.exists(), reason=f"shared data not found at {TF} (../shared/data is absent)")

#: (flavour, record clock, one TFMessage per stamp, ROS 1 tf/tfMessage)
CONVERSIONS = {
    "ros1-legacy-recorded": ("ros1", "recorded", False, True),
    "ros1-grouped": ("ros1", "stamp", True, False),
    "ros2-db3-grouped": ("ros2-db3", "stamp", True, False),
    "ros2-mcap-recorded": ("ros2-mcap", "recorded", False, False),
    "mcap": ("mcap", "stamp", False, False),
}


@pytest.fixture(scope="module")
def raw():
    return raw_samples()


@pytest.fixture(scope="module")
def docs():
    return bson.decode_all(TF.read_bytes())


def expected_samples(docs, record: str):
    """What the import keeps per frame, computed from the documents as the bag replays them."""
    rows = tf_dump_rows(docs, record)
    stamps = [tf.t for _, topic, tf in rows if topic != "/tf_static" and tf.t > 0]
    start = min([rows[0][0] / 1e9, *stamps])
    arrivals: dict[str, list] = {}
    for ns, topic, tf in rows:
        static = topic == "/tf_static"
        t = tf.t if tf.t > 0 else (0.0 if static else ns / 1e9)
        arrivals.setdefault(frame_name(tf.child), []).append((t, frame_name(tf.parent), tf.xyz, tf.q, static))
    return tf_conventions(arrivals, start), start, max(ns / 1e9 for ns, _, _ in rows)


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("store")


@pytest.fixture(scope="module")
def client(store_dir):
    with TestClient(create_app(Settings(), SQLiteStore(store_dir))) as c:
        yield c


def check(client, mid, raw, frame, target, t, mode):
    r = client.get(
        f"/memories/{mid}/pose", params={"frame": frame, "at": t, "relative_to": target, "interpolation": mode}
    )
    assert r.status_code == 200, r.text
    p, rot = reference_pose(raw, frame, target, t, mode)
    assert np.allclose(r.json()["position"], p, atol=1e-6), (frame, target, t, mode)
    assert same_rotation(np.array(r.json()["orientation"]), rot, atol=1e-6), (frame, target, t, mode)


def raw_body(bag):
    """The bag as one request body: the file itself, or a zip of the ROS 2 folder."""
    if bag.is_file():
        return bag.read_bytes()
    zipped = io.BytesIO()
    with zipfile.ZipFile(zipped, "w") as z:
        for p in sorted(bag.iterdir()):
            z.write(p, f"{bag.name}/{p.name}")
    return zipped.getvalue()


@need_shared
@pytest.mark.parametrize("conversion", list(CONVERSIONS))
def test_real_tf_bag_poses_equal_scipy_and_twice_is_409(client, store_dir, raw, docs, tmp_path, conversion):
    flavour, record, group, legacy = CONVERSIONS[conversion]
    bag = tf_dump_bag(docs, tmp_path / "neem", flavour, record=record, group=group, legacy_tf=legacy)
    if bag.is_file():
        r = client.post(
            "/memories/import", headers={"Content-Type": "application/octet-stream"}, content=bag.read_bytes()
        )
    else:
        parts = [("parts", (p.name, p.read_bytes())) for p in sorted(bag.iterdir())]
        r = client.post("/memories/import?format=rosbag", files=parts)
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    head = client.get(f"/memories/{mid}").json()
    types = {t["type"] for t in head["meta"]["bag"]["topics"]}
    assert types == {"tf/msg/tfMessage" if legacy else "tf2_msgs/msg/TFMessage"}
    stored = client.get("/memories").json()["total"]
    assert head["meta"]["tf"]["transforms"] == len(docs) == sum(len(v) for v in raw.values())
    assert head["meta"]["tf"]["dropped_duplicate_stamps"] == 0
    assert head["start"] <= min(s[0] for v in raw.values() for s in v)
    tree = {f["frame"]: f for f in client.get(f"/memories/{mid}/frames").json()["frames"]}
    assert [p["parent"] for p in tree["Head"]["parents"]] == ["map", "NaturalPerson"]
    a, b = motion_span(raw)
    snap = snapshot_time(raw)
    rng = np.random.default_rng(sum(map(ord, conversion)))
    times = [*rng.uniform(a, b, 8), *rng.uniform(b, snap, 2), *rng.uniform(snap, snap + 30, 3)]
    for mode in ("linear", "step"):
        for t in times:
            for frame in HANDS_HEAD_CUP_BOWL:
                check(client, mid, raw, frame, "map", float(t), mode)
            check(client, mid, raw, "SK_GenesisRightHand", "Head", float(t), mode)
    # twice: the raw body (a folder zipped) and the CLI both answer "already stored"
    again = client.post("/memories/import", headers={"Content-Type": "application/octet-stream"}, content=raw_body(bag))
    assert again.status_code == 409, again.text
    assert mid in again.json()["detail"]
    out = CliRunner().invoke(cli, ["load", str(bag), "--store", str(store_dir), "--json"])
    assert out.exit_code == 1, out.output
    (result,) = json.loads(out.stdout)
    assert result["status"] == "exists" and result["id"] == mid
    assert f"already stored as {mid}; use --replace" in result["errors"][0]["detail"]
    assert client.get("/memories").json()["total"] == stored  # no copy, neither way


GENERAL = {k: CONVERSIONS[k] for k in ("ros1-legacy-recorded", "ros2-db3-grouped", "mcap")}


@pytest.mark.skipif(not RECORDINGS, reason="no tf recording: ../shared/data absent, ROBOMEMORY_TF_RECORDINGS unset")
@pytest.mark.parametrize("recording", RECORDINGS, ids=lambda p: "/".join(p.parts[-4:]))
@pytest.mark.parametrize("conversion", list(GENERAL))
def test_any_tf_recording_as_a_bag_equals_scipy_and_twice_is_409(tmp_path, recording, conversion):
    store_dir = tmp_path / "store"
    with TestClient(create_app(Settings(), SQLiteStore(store_dir))) as client:
        check_recording(client, store_dir, tmp_path, recording, conversion)


def check_recording(client, store_dir, tmp_path, recording, conversion):
    flavour, record, group, legacy = GENERAL[conversion]
    docs = bson.decode_all(recording.read_bytes())
    raw, start, end = expected_samples(docs, record)
    bag = tf_dump_bag(docs, tmp_path / "recording", flavour, record=record, group=group, legacy_tf=legacy)
    r = client.post("/memories/import", headers={"Content-Type": "application/octet-stream"}, content=raw_body(bag))
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    head = client.get(f"/memories/{mid}").json()
    assert head["start"] == pytest.approx(start, abs=1e-6)
    assert head["meta"]["tf"]["transforms"] == len(docs)
    frames = sorted(raw)
    rng = np.random.default_rng(len(docs) + sum(map(ord, conversion)))
    checked = 0
    for t in rng.uniform(start, end, 12):
        for frame in rng.choice(frames, size=min(8, len(frames)), replace=False):
            try:
                root, _, _ = reference_in_root(raw, str(frame), float(t), "linear")
            except LookupError:  # some frame of its chain has no sample yet: refused, as tf2 refuses
                r = client.get(f"/memories/{mid}/pose", params={"frame": str(frame), "at": float(t)})
                assert r.status_code == 404 and r.json()["title"] == "Pose unknown", r.text
                continue
            peers = [f for f in frames if f != frame and _root_or_none(raw, f, float(t)) == root]
            targets = [root, *([str(rng.choice(peers))] if peers else [])]
            for target in targets:
                for mode in ("linear", "step"):
                    check(client, mid, raw, str(frame), target, float(t), mode)
                    checked += 1
    assert checked >= 12, "too few poses checked: the recording's frames are unknown at most times"
    assert (
        client.post(
            "/memories/import", headers={"Content-Type": "application/octet-stream"}, content=raw_body(bag)
        ).status_code
        == 409
    )
    out = CliRunner().invoke(cli, ["load", str(bag), "--store", str(store_dir), "--json"])
    assert out.exit_code == 1, out.output
    (result,) = json.loads(out.stdout)
    assert result["status"] == "exists" and result["id"] == mid


def _root_or_none(raw, frame: str, t: float) -> str | None:
    try:
        return reference_in_root(raw, frame, t, "linear")[0]
    except LookupError:
        return None
