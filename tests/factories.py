"""Small valid v1 documents for tests, built in code so each test can break one field; and the
few helpers many test modules share to send them (a SQLite `store` fixture, `client`, `problem`,
multipart uploads, an inflating `.npz`)."""

from __future__ import annotations

import copy
import io
import json
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from scipy.spatial.transform import Rotation

from core.model import Memory
from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.config import Settings


def pose_entry(frame: str, parent: str, t0: float, t1: float, hz: float = 10.0, seed: int = 0) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    t = np.arange(t0, t1, 1.0 / hz)
    pos = np.cumsum(rng.normal(0, 0.01, (len(t), 3)), axis=0)
    yaw = np.linspace(0, 1.5, len(t))
    quat = Rotation.from_rotvec(np.c_[np.zeros_like(yaw), np.zeros_like(yaw), yaw]).as_quat()
    return {"frame": frame, "parent": parent, "t": t.tolist(), "position": pos.tolist(), "orientation": quat.tolist()}


def memory_doc(memory_id: str = "mem-1") -> dict[str, Any]:
    """A PR2-like put-down with a failure, force events, poses and a geometry track."""
    return copy.deepcopy(
        {
            "format": "robomemory/1",
            "memory": {
                "id": memory_id,
                "name": "test put-down",
                "agent": "PR2",
                "environment": "kitchen",
                "start": 0.0,
                "end": 20.0,
                "time_origin": "episode",
                "meta": {"note": "factory"},
            },
            "objects": [
                {"id": "pr2", "type": "PR2", "parts": ["r_gripper"]},
                {"id": "r_gripper", "type": "Hand"},
                {"id": "cup", "type": "Cup", "container": True},
                {"id": "table", "type": "KitchenTable", "supporting_surface": True},
            ],
            "events": [
                {"id": "ev1", "type": "ContactEvent", "time": 2.0, "objects": ["r_gripper", "cup"]},
                {"id": "ev2", "type": "LeavingContactEvent", "time": 3.0, "objects": ["cup", "table"]},
                {"id": "ev3", "type": "ContactEvent", "time": 8.0, "objects": ["cup", "table"]},
                {"id": "ev4", "type": "LeavingContactEvent", "time": 9.0, "objects": ["r_gripper", "cup"]},
            ],
            "actions": [
                {
                    "id": "a1",
                    "type": "Transporting",
                    "start": 0.5,
                    "end": 12.0,
                    "status": "succeeded",
                    "participants": [
                        {"object": "pr2", "role": "AgentRole"},
                        {"object": "cup", "role": "ObjectActedOn"},
                    ],
                },
                {
                    "id": "a2",
                    "type": "Grasping",
                    "start": 1.0,
                    "end": 2.5,
                    "parent": "a1",
                    "status": "failed",
                    "participants": [{"object": "cup"}],
                    "failures": [{"id": "f1", "type": "ManipulationPoseUnreachable", "time": 1.5, "handler": "retry"}],
                },
                {
                    "id": "a3",
                    "type": "PuttingDown",
                    "start": 7.0,
                    "end": 9.5,
                    "parent": "a1",
                    "status": "succeeded",
                    "participants": [{"object": "cup"}],
                },
            ],
            "motions": [{"id": "m1", "type": "ArmMotion", "part_moved": "r_gripper", "start": 1.8, "end": 9.2}],
            "reasoning": [{"id": "r1", "type": "LocationQuery", "start": 0.6, "end": 0.9, "action": "a1"}],
            "poses": [
                pose_entry("base_link", "map", 0.0, 20.0),
                pose_entry("r_gripper", "base_link", 0.0, 20.0, seed=1),
            ],
            "geometry": [
                {"object": "cup", "t": [0.0, 1.0, 2.0], "aabb_min": [[0, 0, 0]] * 3, "aabb_max": [[0.1, 0.1, 0.1]] * 3}
            ],
            "contacts": [{"objects": ["cup", "table"], "intervals": [[0.0, 3.0], [8.0, 20.0]]}],
            "annotations": [
                {
                    "id": "an1",
                    "type": "GraspingSomething",
                    "start": 1.9,
                    "end": 2.4,
                    "objects": ["cup"],
                    "source": "human",
                }
            ],
        }
    )


def ev(i: str, t: float, typ: str, *objs: str, **kw: Any) -> dict[str, Any]:
    """A v1 event `i` of type `typ` at `t` between `objs`."""
    return {"id": i, "time": t, "type": typ, "objects": list(objs), **kw}


def force_memory(objects: list[dict[str, Any]], events: list[dict[str, Any]], motions=()) -> Memory:
    """A hand-made memory of `objects`, `events` and `motions` for the force-dynamics parsers."""
    return Memory(
        {
            "format": "robomemory/1",
            "memory": {"id": "m", "name": "m", "start": 0.0, "end": 100.0},
            "objects": objects,
            "events": events,
            "motions": list(motions),
        }
    )


# ----------------------------------------------------------------------------- a memory to replay in 3-D
#: base_link drives along x in map at 1 m/s, turned 30° about z; a tool sits on it (static, turned
#: 90°); a cup stands in map, then is held by the tool from 5.5 s (re-parented); a crate rides in
#: base_link (geometry in that frame). Every motion is linear, so a linear interpolation is exact.
BASE_YAW = Rotation.from_euler("z", 30, degrees=True)
TOOL_OFFSET = np.array([0.5, 0.0, 0.2])
TOOL_TURN = Rotation.from_euler("z", 90, degrees=True)
CUP_IN_MAP = np.array([3.0, 1.0, 0.8])
CUP_IN_TOOL = np.array([0.0, 0.0, 0.05])
CUP_TAKEN = 5.5
CRATE_MIN, CRATE_MAX = np.array([0.2, -0.1, 0.0]), np.array([0.4, 0.1, 0.3])


def replay_doc(memory_id: str = "replay-1") -> dict[str, Any]:
    t = np.round(np.arange(0.0, 10.0 + 1e-9, 0.1), 6)
    base_q = np.tile(BASE_YAW.as_quat(), (len(t), 1))
    held = t[t >= CUP_TAKEN]
    crate_t = np.arange(0.0, 11.0)
    return {
        "format": "robomemory/1",
        "memory": {
            "id": memory_id,
            "name": "drive with a crate",
            "agent": "PR2",
            "environment": "lab",
            "start": 0.0,
            "end": 10.0,
            "time_origin": "episode",
            "meta": {"up": "+z"},
        },
        "objects": [{"id": "cup_1", "type": "Cup", "name": "blue cup"}, {"id": "crate_1", "type": "Box"}],
        "actions": [
            {"id": "a_drive", "type": "Navigating", "start": 0.0, "end": 10.0, "status": "succeeded"},
            {
                "id": "a_grasp",
                "type": "Grasping",
                "start": 5.0,
                "end": 5.5,
                "status": "failed",
                "failures": [{"id": "f_slip", "type": "ObjectSlipped", "time": 5.2}],
            },
        ],
        "poses": [
            {
                "frame": "base_link",
                "parent": "map",
                "t": t.tolist(),
                "position": np.c_[t, np.full_like(t, 0.5), np.zeros_like(t)].tolist(),
                "orientation": base_q.tolist(),
            },
            {
                "frame": "tool",
                "parent": "base_link",
                "t": [0.0],
                "position": [TOOL_OFFSET.tolist()],
                "orientation": [TOOL_TURN.as_quat().tolist()],
            },
            {
                "frame": "cup_1",
                "parent": "map",
                "t": [0.0, 5.4],
                "position": [CUP_IN_MAP.tolist()] * 2,
                "orientation": [[0.0, 0.0, 0.0, 1.0]] * 2,
            },
            {
                "frame": "cup_1",
                "parent": "tool",
                "t": held.tolist(),
                "position": [CUP_IN_TOOL.tolist()] * len(held),
                "orientation": [[0.0, 0.0, 0.0, 1.0]] * len(held),
            },
        ],
        "geometry": [
            {
                "object": "crate_1",
                "frame": "base_link",
                "t": crate_t.tolist(),
                "aabb_min": [CRATE_MIN.tolist()] * len(crate_t),
                "aabb_max": [CRATE_MAX.tolist()] * len(crate_t),
            }
        ],
    }


def replay_expected(frame: str, t: float) -> tuple[np.ndarray, Rotation]:
    """Position and rotation of a frame of `replay_doc` in map at t, composed with scipy."""
    base_p, base_r = np.array([t, 0.5, 0.0]), BASE_YAW
    tool_p, tool_r = base_p + base_r.apply(TOOL_OFFSET), base_r * TOOL_TURN
    if frame == "base_link":
        return base_p, base_r
    if frame == "tool":
        return tool_p, tool_r
    if frame == "cup_1":
        return (CUP_IN_MAP, Rotation.identity()) if t < CUP_TAKEN else (tool_p + tool_r.apply(CUP_IN_TOOL), tool_r)
    if frame == "crate_1":  # the crate's box centre
        return base_p + base_r.apply((CRATE_MIN + CRATE_MAX) / 2), base_r
    raise KeyError(frame)


# ----------------------------------------------------------------------------- a service over a store


@pytest.fixture(name="store")
def sqlite_store(tmp_path: Path) -> Iterator[SQLiteStore]:
    """`store`: a fresh SQLite store per test (import `sqlite_store` into a test module to use it)."""
    s = SQLiteStore(tmp_path / "store")
    yield s
    s.close()


def client(store: SQLiteStore, **settings: object) -> TestClient:
    """The app over `store`, with `settings` overriding the defaults."""
    return TestClient(create_app(Settings(**settings), store))


def problem(r, status: int, *, errors: bool = False) -> dict:  # noqa: ANN001
    """The problem+json body of a refusal with `status`; with `errors`, one that names at least one field."""
    assert r.status_code == status, r.text[:800]
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    if errors:
        assert body["errors"], body
    return body


# ----------------------------------------------------------------------------- archives that inflate


def zeros_npz(n_floats: int) -> bytes:
    """An `.npz` whose one float array of `n_floats` zeros deflates to about a thousandth
    (`8 * n_floats` should be a multiple of 8 MiB: it is written in whole 8 MiB pieces)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z, z.open("p/t.npy", "w", force_zip64=True) as f:
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (n_floats,)})
        f.write(header.getvalue())
        chunk = bytes(8 << 20)
        for _ in range(n_floats * 8 // len(chunk)):
            f.write(chunk)
    return buf.getvalue()


# ----------------------------------------------------------------------------- multipart uploads


def npz_upload(doc: dict[str, Any], arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """The multipart `files` of `POST /memories`: `doc` as JSON and `arrays` as one `np.savez` part."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return {
        "memory": ("memory.json", json.dumps(doc), "application/json"),
        "arrays": ("poses.npz", buf.getvalue(), "application/octet-stream"),
    }


def upload_of(part: bytes) -> dict[str, Any]:
    """The multipart `files` of `POST /memories`: a memory whose one pose track (`p`) is in `part`."""
    doc = memory_doc("arrays")
    doc["poses"] = [{"frame": "base", "parent": "map", "npz": "p"}]
    doc["geometry"] = []
    return {"memory": ("memory.json", json.dumps(doc), "application/json"), "a.npz": ("a.npz", part)}
