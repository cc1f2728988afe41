"""Neural-logic relations over REST: stored fundamental and inferred relations, relations seen
from another frame of the memory (the robot's head, through its poses), the learned grounding on
request, and the query language asking the same."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from scipy.spatial.transform import Rotation

from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.config import Settings
from tests.test_api_esec import pointers, upload

TURN = 5.0  # the head turns round (yaw 0 -> π) at this time


def box(obj: str, centre, size, t) -> dict[str, Any]:
    c = np.array([centre] * len(t), float)
    half = np.asarray(size, float) / 2
    return {
        "object": obj,
        "frame": "map",
        "t": list(t),
        "aabb_min": (c - half).tolist(),
        "aabb_max": (c + half).tolist(),
    }


def head_memory() -> dict[str, Any]:
    """A table with a cup on it and a plate beside it, left of the cup as seen from the robot
    (which looks along +x of map); the robot's head faces +x, then turns round."""
    t = [float(x) for x in np.arange(0.0, 10.01, 0.5)]
    yaw = np.where(np.array(t) < TURN, 0.0, np.pi)
    quat = Rotation.from_euler("z", yaw[:, None]).as_quat().tolist()
    return {
        "format": "robomemory/1",
        "memory": {
            "id": "head-view",
            "name": "a head turning round over a table",
            "start": 0.0,
            "end": 10.0,
            "time_origin": "episode",
            "meta": {"up": "+z", "forward": "+x", "geometry_frame": "map"},
        },
        "objects": [
            {"id": "table", "type": "KitchenTable"},
            {"id": "cup", "type": "Cup"},
            {"id": "plate", "type": "Plate"},
        ],
        "poses": [
            {
                "frame": "base_link",
                "parent": "map",
                "t": t,
                "position": [[0.0, 0.0, 0.0]] * len(t),
                "orientation": [[0.0, 0.0, 0.0, 1.0]] * len(t),
            },
            {
                "frame": "head",
                "parent": "base_link",
                "t": t,
                "position": [[0.0, 0.0, 1.2]] * len(t),
                "orientation": quat,
            },
        ],
        "geometry": [
            box("table", [1.5, 0.0, 0.375], [0.8, 1.2, 0.75], t),
            box("cup", [1.4, -0.2, 0.8], [0.08, 0.08, 0.1], t),
            box("plate", [1.4, 0.3, 0.76], [0.2, 0.2, 0.02], t),
        ],
    }


@pytest.fixture(scope="module")
def client(tmp_path_factory) -> Iterator[TestClient]:
    store = SQLiteStore(tmp_path_factory.mktemp("views") / "store")
    with TestClient(create_app(Settings(), store)) as c:
        upload(c, head_memory())
        yield c


def intervals(client: TestClient, **params: Any) -> set[tuple[str, str, float, float]]:
    r = client.get("/memories/head-view/relations", params={"limit": 10000, **params})
    assert r.status_code == 200, r.text
    return {(i["subject"], i["object"], i["start"], i["end"]) for i in r.json()["items"]}


def test_stored_fundamental_and_inferred_relations(client):
    assert ("plate", "cup", 0.0, 10.0) in intervals(client, relation="fundamental.Left")
    assert ("cup", "table", 0.0, 10.0) in intervals(client, relation="inference.On")
    assert ("table", "cup", 0.0, 10.0) in intervals(client, relation="inference.Beneath")
    # the plate lies on the table too; the cup and the plate do not touch
    assert ("plate", "table", 0.0, 10.0) in intervals(client, relation="On")
    assert not {r for r in intervals(client, relation="fundamental.Contact") if set(r[:2]) == {"cup", "plate"}}


def test_relations_from_the_robots_head(client):
    left = intervals(client, relation="fundamental.Left", viewpoint="head")
    before = {(s, o) for s, o, a, b in left if b < TURN}
    after = {(s, o) for s, o, a, b in left if a >= TURN}
    assert ("plate", "cup") in before and ("cup", "plate") in after  # the head turned round
    assert ("cup", "plate") not in before and ("plate", "cup") not in after
    on = intervals(client, relation="inference.On", viewpoint="head")
    assert any(s == "cup" and o == "table" and a == 0.0 and b == 10.0 for s, o, a, b in on)  # up stays up
    items = client.get("/memories/head-view/relations", params={"viewpoint": "head", "limit": 1}).json()["items"]
    assert items[0]["viewpoint"] == "head"


def test_unknown_viewpoint_is_a_pointed_422(client):
    r = client.get("/memories/head-view/relations", params={"viewpoint": "nose"})
    assert r.status_code == 422 and pointers(r) == ["/query/viewpoint"] and "nose" in r.json()["detail"]


def test_query_language_asks_from_a_viewpoint(client):
    body = {
        "memory": "head-view",
        "find": {"relations": {"relation": "fundamental.Left", "subject": "cup", "viewpoint": "head"}},
    }
    rows = client.post("/query", json=body).json()["rows"]
    assert [(r["object"], r["start"]) for r in rows] == [("plate", pytest.approx(TURN))]
    body["find"]["relations"]["viewpoint"] = "nose"
    r = client.post("/query", json=body)
    assert r.status_code == 422 and pointers(r) == ["/find/relations/viewpoint"]


def test_learned_grounding_on_request(client):
    contact = {tuple(sorted(r[:2])) for r in intervals(client, relation="learned.Contact")}
    assert contact == {("cup", "table"), ("plate", "table")}  # the network, computed on request
    assert intervals(client, relation="learned.Left") >= {("plate", "cup", 0.0, 10.0)}
    summary = client.get("/memories/head-view/relations/summary").json()
    row = next(c for c in summary["calculi"] if c["name"] == "learned")
    assert row["derive"] is False and all(r["intervals"] is None for r in row["relations"])  # not stored


def test_learned_grounding_feeds_inference_on_request(client):
    """grounding=learned: the inference block over the network's fundamental relations,
    computed on request. Its On is the network's Above with its Contact (here the network,
    unlike the rule, does not call the cup resting on the table above it, so the two paths
    differ: bench/relations.py scores them against each other)."""
    pairs = {}
    for rel in ("learned_inference.Left", "learned.Left", "learned_inference.On", "learned.Above", "learned.Contact"):
        pairs[rel] = {r[:2] for r in intervals(client, relation=rel)}
    assert pairs["learned_inference.Left"] == pairs["learned.Left"] == {("plate", "cup")}
    contact = pairs["learned.Contact"] | {(b, a) for a, b in pairs["learned.Contact"]}
    assert pairs["learned_inference.On"] == pairs["learned.Above"] & contact
    assert ("cup", "table") in {r[:2] for r in intervals(client, relation="inference.On")}
    summary = client.get("/memories/head-view/relations/summary").json()
    row = next(c for c in summary["calculi"] if c["name"] == "learned_inference")
    assert row["derive"] is False and all(r["intervals"] is None for r in row["relations"])  # not stored
