"""REST: upload, export round trip, listing, deletion, and bad input that leaves the store as it was."""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.config import Settings
from tests.factories import memory_doc, npz_upload

LIMIT = 2 * 1024 * 1024


@pytest.fixture()
def store(tmp_path) -> SQLiteStore:
    return SQLiteStore(tmp_path / "store")


@pytest.fixture()
def client(store) -> TestClient:
    app = create_app(Settings(max_body=LIMIT), store)
    with TestClient(app) as c:
        yield c


def snapshot(store: SQLiteStore) -> list[str]:
    """Every row of the database, for exact before/after comparison."""
    return list(store._conn().iterdump())


def sorted_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True)


def test_upload_export_reupload_is_identical(client: TestClient):
    r = client.post("/memories", json=memory_doc())
    assert r.status_code == 201, r.text
    assert r.json() == {"id": "mem-1"}
    first = client.get("/memories/mem-1/export").json()
    r = client.post("/memories?replace=true", json=first)
    assert r.status_code == 201, r.text
    second = client.get("/memories/mem-1/export").json()
    assert sorted_json(first) == sorted_json(second)
    assert first["poses"][0]["t"] == memory_doc()["poses"][0]["t"]


def test_id_assigned_when_absent(client: TestClient):
    doc = memory_doc()
    del doc["memory"]["id"]
    r = client.post("/memories", json=doc)
    assert r.status_code == 201
    assigned = r.json()["id"]
    assert client.get(f"/memories/{assigned}").json()["name"] == "test put-down"


def test_reupload_conflicts_without_replace(client: TestClient, store):
    assert client.post("/memories", json=memory_doc()).status_code == 201
    before = snapshot(store)
    r = client.post("/memories", json=memory_doc())
    assert r.status_code == 409
    assert r.headers["content-type"].startswith("application/problem+json")
    assert snapshot(store) == before


def test_metadata_counts_list_and_delete(client: TestClient):
    client.post("/memories", json=memory_doc("a"))
    other = memory_doc("b")
    other["memory"]["agent"] = "Boxy"
    other["memory"]["start"], other["memory"]["end"] = 100.0, 120.0
    client.post("/memories", json=other)
    meta = client.get("/memories/a").json()
    assert meta["counts"]["events"] == 4
    assert meta["counts"]["failures"] == 1
    assert meta["counts"]["pose_samples"] == 400
    assert meta["frames"] == ["base_link", "r_gripper"]
    listing = client.get("/memories").json()
    assert [m["id"] for m in listing["items"]] == ["a", "b"] and listing["total"] == 2
    assert [m["id"] for m in client.get("/memories?agent=Boxy").json()["items"]] == ["b"]
    assert [m["id"] for m in client.get("/memories?start_after=50").json()["items"]] == ["b"]
    assert [m["id"] for m in client.get("/memories?end_before=50").json()["items"]] == ["a"]
    assert client.get("/memories?limit=1&offset=1").json()["items"][0]["id"] == "b"
    assert client.delete("/memories/a").status_code == 204
    assert client.get("/memories/a").status_code == 404
    assert client.delete("/memories/a").status_code == 404


def test_health_and_schema(client: TestClient):
    h = client.get("/health").json()
    assert h["status"] == "ok" and h["store"] == "sqlite" and h["version"]
    schema = client.get("/schema/memory-v1.json").json()
    assert "memory" in schema["properties"] and "events" in schema["properties"]


def _set(path: list[Any], value: Any) -> Callable[[dict], dict]:
    def apply(doc: dict) -> dict:
        node = doc
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
        return doc

    return apply


def _append(path: list[Any], value: Any) -> Callable[[dict], dict]:
    def apply(doc: dict) -> dict:
        node = doc
        for key in path:
            node = node[key]
        node.append(value)
        return doc

    return apply


def _unit_fail(doc: dict) -> dict:
    doc["poses"][0]["orientation"][3] = [0.0, 0.0, 0.0, 1.001]
    return doc


def _short_position(doc: dict) -> dict:
    doc["poses"][1]["position"].pop()
    return doc


BAD_DOCUMENTS = {
    "wrong format": (_set(["format"], "robomemory/0"), 422, "/format"),
    "unknown event type": (_set(["events", 1, "type"], "PushEvent"), 422, "/events/1/type"),
    "action ends before start": (_set(["actions", 2, "end"], 6.0), 422, "/actions/2/end"),
    "participant not an object": (
        _set(["actions", 0, "participants", 1, "object"], "ghost"),
        422,
        "/actions/0/participants/1/object",
    ),
    "unequal pose arrays": (_short_position, 422, "/poses/1/position"),
    "NaN time": (_set(["events", 0, "time"], float("nan")), 422, "/events/0/time"),
    "NaN pose": (_set(["poses", 0, "position", 5], [0.0, float("nan"), 0.0]), 422, "/poses/0/position/5"),
    "non-unit quaternion": (_unit_fail, 422, "/poses/0/orientation/3"),
    "duplicate ids": (_append(["objects"], {"id": "cup", "type": "Bowl"}), 422, "/objects/4/id"),
    "duplicate failure id": (_set(["actions", 1, "failures", 0, "id"], "ev1"), 422, "/actions/1/failures/0/id"),
}


@pytest.mark.parametrize("case", sorted(BAD_DOCUMENTS))
def test_bad_documents_are_rejected_and_store_unchanged(client: TestClient, store, case: str):
    client.post("/memories", json=memory_doc("kept"))
    before = snapshot(store)
    mutate, status, where = BAD_DOCUMENTS[case]
    body = json.dumps(mutate(memory_doc("new")))  # json.dumps writes NaN literals as Python does
    r = client.post("/memories", content=body, headers={"content-type": "application/json"})
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    problem = r.json()
    assert problem["status"] == status
    assert where in [e["pointer"] for e in problem["errors"]], problem
    assert snapshot(store) == before


@pytest.mark.parametrize(
    "body, title",
    [(b"{not json", "Invalid JSON"), (b"", "Empty body"), (b"   ", "Empty body"), (b"[1, 2]", None)],
)
def test_unparseable_bodies(client: TestClient, store, body: bytes, title: str | None):
    before = snapshot(store)
    r = client.post("/memories", content=body, headers={"content-type": "application/json"})
    assert 400 <= r.status_code < 500
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["errors"][0]["pointer"] == ""
    if title:
        assert r.json()["title"] == title
    assert snapshot(store) == before


def test_body_over_limit(client: TestClient, store):
    client.post("/memories", json=memory_doc("kept"))
    before = snapshot(store)
    doc = memory_doc("huge")
    doc["memory"]["meta"]["padding"] = "x" * (LIMIT + 10)
    r = client.post("/memories", content=json.dumps(doc), headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert r.headers["content-type"].startswith("application/problem+json")
    assert snapshot(store) == before


def test_multipart_with_npz_arrays(client: TestClient):
    doc = memory_doc("npz")
    arrays = {}
    for i, entry in enumerate(doc["poses"]):
        prefix = f"p{i}"
        for key in ("t", "position", "orientation"):
            arrays[f"{prefix}/{key}"] = np.asarray(entry.pop(key))
        entry["npz"] = prefix
    r = client.post("/memories", files=npz_upload(doc, arrays))
    assert r.status_code == 201, r.text
    exported = client.get("/memories/npz/export").json()
    assert exported["poses"][0]["t"] == memory_doc()["poses"][0]["t"]


def test_multipart_missing_array_names_the_field(client: TestClient, store):
    doc = memory_doc("npz")
    doc["poses"][0] = {"frame": "base_link", "parent": "map", "npz": "nothere"}
    buf = io.BytesIO()
    np.savez(buf, other=np.zeros(3))
    files = {"memory": ("memory.json", json.dumps(doc)), "arrays": ("a.npz", buf.getvalue())}
    before = snapshot(store)
    r = client.post("/memories", files=files)
    assert r.status_code == 422
    assert "/poses/0/t" in [e["pointer"] for e in r.json()["errors"]]
    assert snapshot(store) == before
