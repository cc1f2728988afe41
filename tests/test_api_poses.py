"""Pose routes: the frame tree, a pose at a time (refusals as 404 problems naming what to change),
trajectories, and the per-memory PoseService cache that a re-upload invalidates."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from memories.poses import PoseService
from memories.store.sqlite import SQLiteStore
from memories.validation import loads, parse_memory
from service.app import create_app
from service.config import Settings
from tests.factories import memory_doc, pose_entry

SAMPLE = Path(__file__).resolve().parents[1] / "memories" / "samples" / "pr2_pick_and_place.json"


def two_trees() -> dict[str, Any]:
    """The factory memory plus a camera tree that never joins `map`."""
    doc = memory_doc()
    doc["poses"].append(pose_entry("marker", "camera", 5.0, 20.0, seed=2))
    return doc


@pytest.fixture()
def store(tmp_path: Path) -> SQLiteStore:
    st = SQLiteStore(tmp_path / "store")
    st.put_memory(parse_memory(two_trees()), {})
    st.put_memory(parse_memory(loads(SAMPLE.read_bytes())), {})
    yield st
    st.close()


@pytest.fixture()
def client(store) -> TestClient:
    with TestClient(create_app(Settings(), store)) as c:
        yield c


def ok(r) -> dict[str, Any]:
    assert r.status_code == 200, r.text
    return r.json()


def problem(r, status: int = 404) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    return r.json()


def test_frames_list_parents_over_time(client):
    body = ok(client.get("/memories/pr2_pick_and_place/frames"))
    assert body["roots"] == ["map"]
    frames = {f["frame"]: f for f in body["frames"]}
    cup = frames["cup_1"]
    assert [p["parent"] for p in cup["parents"]] == ["map", "r_gripper_tool_frame", "map"]
    assert cup["samples"] == sum(p["samples"] for p in cup["parents"]) == 287 + 348 + 66
    assert frames["base_link"]["start"] == 1396512420.0


def test_frames_of_an_unknown_memory(client):
    problem(client.get("/memories/nope/frames"))


def test_pose_equals_the_pose_service(client, store):
    body = ok(client.get("/memories/mem-1/pose", params={"frame": "r_gripper", "at": 9.55, "relative_to": "map"}))
    expected = PoseService(store, "mem-1").pose("r_gripper", 9.55, "map")
    assert body["position"] == list(expected.position)
    assert body["orientation"] == list(expected.orientation)
    assert (body["frame"], body["relative_to"], body["time"], body["stale_for"]) == ("r_gripper", "map", 9.55, 0.0)


def test_step_holds_the_latest_sample_linear_interpolates(client):
    def at(t: float, mode: str) -> list[float]:
        params = {"frame": "base_link", "at": t, "interpolation": mode}
        return ok(client.get("/memories/mem-1/pose", params=params))["position"]

    assert at(1.05, "step") == at(1.0, "step")
    mid = np.array(at(1.05, "linear"))
    assert np.allclose(mid, (np.array(at(1.0, "linear")) + np.array(at(1.1, "linear"))) / 2, atol=1e-12)


def test_default_relative_to_is_the_root(client):
    assert ok(client.get("/memories/mem-1/pose", params={"frame": "r_gripper", "at": 3}))["relative_to"] == "map"


def test_stale_after_the_last_sample(client):
    body = ok(client.get("/memories/mem-1/pose", params={"frame": "base_link", "at": 25.0}))
    assert body["stale_for"] == pytest.approx(25.0 - 19.9)


def test_pose_before_the_first_sample_names_frame_and_first_time(client):
    body = problem(client.get("/memories/mem-1/pose", params={"frame": "marker", "at": 1.0, "relative_to": "camera"}))
    assert body["title"] == "Pose unknown"
    assert (body["frame"], body["first_time"]) == ("marker", 5.0)
    assert body["errors"][0]["pointer"] == "/query/at"


def test_unknown_frame_points_at_the_parameter(client):
    body = problem(client.get("/memories/mem-1/pose", params={"frame": "nope", "at": 1.0}))
    assert (body["frame"], body["errors"][0]["pointer"]) == ("nope", "/query/frame")
    body = problem(client.get("/memories/mem-1/pose", params={"frame": "base_link", "at": 1.0, "relative_to": "nope"}))
    assert body["errors"][0]["pointer"] == "/query/relative_to"


def test_frames_in_different_trees(client):
    body = problem(client.get("/memories/mem-1/pose", params={"frame": "marker", "at": 6.0, "relative_to": "map"}))
    assert body["title"] == "Frames not connected"
    assert body["errors"][0]["pointer"] == "/query/relative_to"
    assert "camera" in body["detail"] and "map" in body["detail"]


@pytest.mark.parametrize(
    ("params", "pointer"),
    [
        ({"frame": "base_link", "at": 1, "interpolation": "cubic"}, "/query/interpolation"),
        ({"frame": "base_link"}, "/query/at"),
        ({"frame": "base_link", "at": "soon"}, "/query/at"),
    ],
)
def test_bad_pose_parameters_are_422(client, params, pointer):
    body = problem(client.get("/memories/mem-1/pose", params=params), 422)
    assert pointer in [e["pointer"] for e in body["errors"]]


def test_trajectory_resampled(client):
    params = {"frame": "base_link", "relative_to": "map", "start": 2.0, "end": 4.0, "rate": 5}
    body = ok(client.get("/memories/mem-1/trajectory", params=params))
    assert set(body) >= {"frame", "relative_to", "t", "position", "orientation", "stale_for"}
    assert body["t"] == pytest.approx([2.0 + k / 5 for k in range(11)])
    assert len(body["position"]) == len(body["orientation"]) == len(body["stale_for"]) == 11
    single = ok(client.get("/memories/mem-1/pose", params={"frame": "base_link", "at": 3.0}))
    assert np.allclose(body["position"][5], single["position"], atol=1e-12)


def test_trajectory_at_sample_times_through_the_reparenting(client):
    params = {"frame": "cup_1", "relative_to": "map", "start": 1396512448.0, "end": 1396512449.5}
    body = ok(client.get("/memories/pr2_pick_and_place/trajectory", params=params))
    t = np.array(body["t"])
    assert np.all(np.diff(t) > 0) and t[0] >= 1396512448.0 and t[-1] <= 1396512449.5
    jumps = np.linalg.norm(np.diff(np.array(body["position"]), axis=0), axis=1)
    assert jumps.max() < 0.05  # the hand-over to the gripper is continuous in map


def test_trajectory_refusals(client):
    body = problem(client.get("/memories/mem-1/trajectory", params={"frame": "base_link", "start": 5, "end": 1}), 422)
    assert body["errors"][0]["pointer"] == "/query/end"
    problem(client.get("/memories/mem-1/trajectory", params={"frame": "base_link", "rate": 0}), 422)
    body = problem(client.get("/memories/mem-1/trajectory", params={"frame": "marker", "relative_to": "map"}))
    assert body["title"] == "Frames not connected"
    body = problem(client.get("/memories/mem-1/trajectory", params={"frame": "nope"}))
    assert body["errors"][0]["pointer"] == "/query/frame"


def test_pose_service_is_cached_and_replaced_with_the_memory(client, store):
    params = {"frame": "base_link", "at": 3.0, "relative_to": "map"}
    before = ok(client.get("/memories/mem-1/pose", params=params))
    services = client.app.state.pose_services
    assert len(services) == 1
    ok(client.get("/memories/mem-1/frames"))
    assert len(services) == 1
    moved = two_trees()
    moved["poses"][0]["position"] = [[x + 1.0, y, z] for x, y, z in moved["poses"][0]["position"]]
    moved["memory"]["name"] = "moved"  # the header differs even within the same second
    store.put_memory(parse_memory(moved), {}, replace=True)
    after = ok(client.get("/memories/mem-1/pose", params=params))
    assert after["position"][0] == pytest.approx(before["position"][0] + 1.0)
    assert len(services) == 2
    store.delete_memory("mem-1")
    problem(client.get("/memories/mem-1/pose", params=params))
