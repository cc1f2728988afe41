"""`GET /memories/{id}/export?format=rerun`: a Rerun recording read back with rerun's own reader
and compared with poses composed independently with scipy (`tests.factories.replay_expected`)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from fastapi.testclient import TestClient

from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.cli import SAMPLES
from service.config import Settings
from tests.factories import CRATE_MAX, CRATE_MIN, memory_doc, replay_doc, replay_expected


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    store = SQLiteStore(tmp_path_factory.mktemp("rerun"))
    with TestClient(create_app(Settings(), store)) as c:
        for doc in (replay_doc(), memory_doc("forces"), json.loads((SAMPLES / "pr2_pick_and_place.json").read_text())):
            assert c.post("/memories", json=doc).status_code == 201
        yield c
    store.close()


def read(client, memory_id: str, tmp_path: Path) -> dict[str, dict[str, list]]:
    """entity -> column -> values (time as float seconds), over every chunk of the recording."""
    import rerun.chunk as chunk

    r = client.get(f"/memories/{memory_id}/export?format=rerun")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/x-rerun"
    assert f"{memory_id}.rrd" in r.headers["content-disposition"]
    path = tmp_path / f"{memory_id}.rrd"
    path.write_bytes(r.content)
    out: dict[str, dict[str, list]] = {}
    for c in chunk.RrdReader(path).stream().to_chunks():
        batch = c.to_record_batch()
        cols = out.setdefault(c.entity_path, {})
        for name in batch.schema.names:
            col = batch.column(name)
            if name == "time":
                values = (col.cast(pa.int64()).to_numpy() / 1e9).tolist()
            else:
                values = col.to_pylist()
            cols.setdefault(name, []).extend(values)
    return out


def test_frames_are_transforms_over_time_as_scipy_composes_them(client, tmp_path):
    rec = read(client, "replay-1", tmp_path)
    for frame in ("base_link", "tool", "cup_1"):
        cols = rec[f"/world/map/frames/{frame}"]
        assert cols["TransformAxes3D:axis_length"][0][0] > 0
        times = cols["time"]
        assert len(times) >= 40, frame
        for t, (p,), (q,) in zip(times, cols["Transform3D:translation"], cols["Transform3D:quaternion"], strict=True):
            want_p, want_r = replay_expected(frame, t)
            np.testing.assert_allclose(p, want_p, atol=1e-4, err_msg=f"{frame} at {t}")
            got = np.array(q) * np.sign(np.dot(q, want_r.as_quat()))
            np.testing.assert_allclose(got, want_r.as_quat(), atol=1e-5, err_msg=f"{frame} at {t}")
    # the tool is static on the moving base: it moves at the base's sample times (10 Hz over 10 s)
    assert len(rec["/world/map/frames/tool"]["time"]) == 101
    (strip,) = rec["/world/map/trajectories/base_link"]["LineStrips3D:strips"]
    assert len(strip[0]) == 101 and strip[0][-1] == pytest.approx([10.0, 0.5, 0.0])


def test_boxes_ride_in_their_frame_and_text_entries_share_the_timeline(client, tmp_path):
    rec = read(client, "replay-1", tmp_path)
    box = rec["/world/map/frames/base_link/objects/crate_1"]
    assert len(box["time"]) == 11
    np.testing.assert_allclose(np.array(box["Boxes3D:centers"])[:, 0], [(CRATE_MIN + CRATE_MAX) / 2] * 11, atol=1e-6)
    np.testing.assert_allclose(np.array(box["Boxes3D:half_sizes"])[:, 0], [(CRATE_MAX - CRATE_MIN) / 2] * 11, atol=1e-6)
    assert rec["/world/map/frames/base_link/objects/crate_1/centroid"]["Points3D:positions"]
    actions = dict(zip(rec["/actions"]["time"], (t[0] for t in rec["/actions"]["TextLog:text"]), strict=True))
    assert actions[5.0] == "▶ Grasping a_grasp starts (failed)" and actions[5.5] == "■ Grasping a_grasp ends (failed)"
    assert rec["/failures"]["time"] == [pytest.approx(5.2)]
    assert rec["/failures"]["TextLog:level"] == [["ERROR"]]
    assert "ObjectSlipped f_slip in Grasping a_grasp" in rec["/failures"]["TextLog:text"][0][0]


def test_events_are_entries_and_a_unix_memory_has_timestamps(client, tmp_path):
    forces = read(client, "forces", tmp_path)
    entries = dict(zip((t[0] for t in forces["/events"]["TextLog:text"]), forces["/events"]["time"], strict=False))
    assert entries["ContactEvent r_gripper – cup (ev1)"] == pytest.approx(2.0)
    assert "contact cup – table begins" in entries  # the asserted contact intervals too
    pr2 = read(client, "pr2_pick_and_place", tmp_path)
    cols = pr2["/world/map/frames/base_link"]
    for t, (p,) in list(zip(cols["time"], cols["Transform3D:translation"], strict=True))[::25]:
        assert t > 1e9  # unix seconds, not seconds from the start
        answer = client.get(f"/memories/pr2_pick_and_place/pose?frame=base_link&at={t}&relative_to=map").json()
        np.testing.assert_allclose(p, answer["position"], atol=1e-3)  # float32 in the recording; t rounded to ns


def test_unknown_export_format_is_a_422_naming_the_choices(client):
    r = client.get("/memories/replay-1/export?format=mcap")
    assert r.status_code == 422 and "rerun" in r.json()["detail"]


def test_without_rerun_the_service_starts_and_the_export_names_the_extra(monkeypatch, tmp_path):
    """rerun-sdk is an optional extra: hidden, the app still builds and serves, and the Rerun
    export is a 406 naming the extra (the store unchanged, the other formats answering)."""
    for name in [m for m in sys.modules if m == "rerun" or m.startswith("rerun.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rerun", None)  # `import rerun` raises ImportError
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path / "store"))) as c:
        assert c.post("/memories", json=memory_doc("no-rerun")).status_code == 201
        r = c.get("/memories/no-rerun/export?format=rerun")
        assert r.status_code == 406 and r.headers["content-type"].startswith("application/problem+json")
        assert "robomemory[rerun]" in r.json()["detail"] and r.json()["errors"][0]["pointer"] == "/query/format"
        assert c.get("/memories/no-rerun/export?format=json").json()["memory"]["id"] == "no-rerun"
