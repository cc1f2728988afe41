"""Acceptance of the foundation over real HTTP: uvicorn on a loopback port, not TestClient.

Every bad input of the issue's "Must show" list must answer a 4xx `application/problem+json`
naming the offending field by JSON pointer and leave the store byte-for-byte as it was — also
for `?replace=true` re-uploads (the old version survives) and for the multipart/.npz path.
Upload -> export -> re-upload -> export must be identical after key sort on many memories.
"""

from __future__ import annotations

import copy
import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

import httpx
import jsonschema
import numpy as np
import pytest

from tests.conftest import MongoServer, fresh_database_name
from tests.factories import memory_doc, npz_upload, pose_entry
from tests.processes import free_port, stop_process

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[1]
SAMPLES = sorted((ROOT / "memories" / "samples").glob("*.json"))
LIMIT = 4 * 1024 * 1024
PROBLEM = "application/problem+json"


# ---------------------------------------------------------------------------- the server
@dataclass
class Live:
    """A `robomemory serve` process on a loopback port with its SQLite store directory."""

    base: str
    store: Path
    proc: subprocess.Popen

    def client(self, timeout: float = 120.0) -> httpx.Client:
        return httpx.Client(base_url=self.base, timeout=timeout)


def wait_for_health(base: str, proc: subprocess.Popen, seconds: float = 180.0) -> dict[str, Any]:
    """Poll /health until it answers; fail early with the server's output if it died."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited with {proc.returncode}")
        try:
            return httpx.get(f"{base}/health", timeout=1).json()
        except httpx.HTTPError:
            time.sleep(0.1)
    raise TimeoutError(f"no /health answer from {base} in {seconds} s")


@contextmanager
def serve(store: Path, max_body: int = LIMIT, *args: str) -> Iterator[Live]:
    port = free_port()
    env = {**os.environ, "ROBOMEMORY_MAX_BODY": str(max_body), "LOG_LEVEL": "warning"}
    env.pop("ROBOMEMORY_STORE", None)
    cmd = [str(BIN / "robomemory"), "serve", "--store", str(store), "--port", str(port), *args]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for_health(base, proc)
        yield Live(base, store, proc)
    finally:
        stop_process(proc)


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Live]:
    with serve(tmp_path_factory.mktemp("live") / "store") as server:
        yield server


def dump(store: Path) -> list[str]:
    """Every row of the SQLite store, read through a separate read-only connection."""
    conn = sqlite3.connect(f"file:{store / 'robomemory.sqlite3'}?mode=ro", uri=True)
    try:
        return list(conn.iterdump())
    finally:
        conn.close()


def canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True)


def ensure_kept(client: httpx.Client) -> dict[str, Any]:
    """The memory every bad upload must leave alone; returns its export."""
    if client.get("/memories/kept").status_code == 404:
        assert client.post("/memories", json=memory_doc("kept")).status_code == 201
    return client.get("/memories/kept/export").json()


# ------------------------------------------------------------------------- bad inputs
def mutated(change: Callable[[dict[str, Any]], Any]) -> Callable[[str], bytes]:
    def body(memory_id: str) -> bytes:
        doc = memory_doc(memory_id)
        change(doc)
        return json.dumps(doc).encode()  # json.dumps writes NaN as the literal NaN

    return body


def raw(data: bytes) -> Callable[[str], bytes]:
    return lambda _memory_id: data


def nested(depth: int) -> Callable[[dict[str, Any]], None]:
    def change(doc: dict[str, Any]) -> None:
        value: Any = 1
        for _ in range(depth):
            value = [value]
        doc["memory"]["meta"]["deep"] = value

    return change


def _pop(path: list[Any]) -> Callable[[dict[str, Any]], None]:
    def change(doc: dict[str, Any]) -> None:
        node = doc
        for key in path:
            node = node[key]
        node.pop()

    return change


def _put(path: list[Any], value: Any) -> Callable[[dict[str, Any]], None]:
    def change(doc: dict[str, Any]) -> None:
        node = doc
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return change


DEEP_JSON = b'{"format": "robomemory/1", "memory": {"meta": ' + b"[" * 100_000 + b"]" * 100_000 + b"}}"

#: name -> (body for a memory id, expected status, a pointer the problem must list)
BAD_BODIES: dict[str, tuple[Callable[[str], bytes], int, str]] = {
    "invalid JSON": (raw(b'{"format": "robomemory/1",'), 400, ""),
    "empty body": (raw(b""), 400, ""),
    "wrong format": (mutated(_put(["format"], "robomemory/2")), 422, "/format"),
    "unknown event type": (mutated(_put(["events", 1, "type"], "PushEvent")), 422, "/events/1/type"),
    "action ends before start": (mutated(_put(["actions", 2, "end"], 6.0)), 422, "/actions/2/end"),
    "participant not an object": (
        mutated(_put(["actions", 0, "participants", 1, "object"], "ghost")),
        422,
        "/actions/0/participants/1/object",
    ),
    "participant not a dict": (
        mutated(_put(["actions", 0, "participants", 1], "cup")),
        422,
        "/actions/0/participants/1",
    ),
    "pose position shorter": (mutated(_pop(["poses", 1, "position"])), 422, "/poses/1/position"),
    "pose orientation shorter": (mutated(_pop(["poses", 0, "orientation"])), 422, "/poses/0/orientation"),
    "NaN time": (mutated(_put(["events", 0, "time"], float("nan"))), 422, "/events/0/time"),
    "NaN position": (mutated(_put(["poses", 0, "position", 4], [0.0, float("nan"), 0.0])), 422, "/poses/0/position/4"),
    "NaN in meta": (mutated(_put(["memory", "meta", "x"], float("nan"))), 422, "/memory/meta/x"),
    "infinite geometry": (
        mutated(_put(["geometry", 0, "aabb_max", 1], [1.0, float("inf"), 1.0])),
        422,
        "/geometry/0/aabb_max/1",
    ),
    "quaternion norm 1+2e-6": (
        mutated(_put(["poses", 0, "orientation", 3], [0.0, 0.0, 0.0, 1.0 + 2e-6])),
        422,
        "/poses/0/orientation/3",
    ),
    "duplicate object id": (
        mutated(lambda d: d["objects"].append({"id": "cup", "type": "Bowl"})),
        422,
        "/objects/4/id",
    ),
    "duplicate id across kinds": (mutated(_put(["motions", 0, "id"], "a1")), 422, "/motions/0/id"),
    # found by this review: each was a 500 text/plain, or stored something unreachable
    "nested too deep for the decoder": (raw(DEEP_JSON), 400, ""),
    "nested too deep for pydantic": (mutated(nested(500)), 422, "/memory/meta/deep"),
    "integer wider than 64 bits": (mutated(_put(["memory", "meta", "big"], 10**30)), 422, "/memory/meta/big"),
    "memory id with a slash": (mutated(_put(["memory", "id"], "a/b")), 422, "/memory/id"),
}


def assert_problem(r: httpx.Response, status: int, where: str) -> None:
    assert r.status_code == status, r.text[:500]
    assert r.headers["content-type"].startswith(PROBLEM)
    problem = r.json()
    assert problem["status"] == status and problem["title"]
    pointers = [e["pointer"] for e in problem["errors"]]
    assert any(p == where or p.startswith(where + "/") for p in pointers), pointers


@pytest.mark.parametrize("replace", [False, True], ids=["new", "replace"])
@pytest.mark.parametrize("case", sorted(BAD_BODIES))
def test_bad_json_upload_changes_nothing(live: Live, case: str, replace: bool) -> None:
    """A new id, or `?replace=true` of a stored memory: the old version must survive."""
    make, status, where = BAD_BODIES[case]
    with live.client() as client:
        kept = ensure_kept(client)
        before = dump(live.store)
        target = "kept" if replace else "fresh"
        if case == "memory id with a slash":
            target = "a/b"
        r = client.post(
            f"/memories?replace={str(replace).lower()}",
            content=make(target),
            headers={"content-type": "application/json"},
        )
        assert_problem(r, status, where)
        assert dump(live.store) == before
        assert client.get("/memories/kept/export").json() == kept


def npz_doc(memory_id: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The factory memory with its pose arrays moved into `.npz` parts."""
    doc = memory_doc(memory_id)
    arrays = {}
    for i, entry in enumerate(doc["poses"]):
        for key in ("t", "position", "orientation"):
            arrays[f"p{i}/{key}"] = np.asarray(entry.pop(key), dtype=np.float64)
        entry["npz"] = f"p{i}"
    return doc, arrays


def _short(a: dict[str, np.ndarray]) -> None:
    a["p1/position"] = a["p1/position"][:-1]


def _nan(a: dict[str, np.ndarray]) -> None:
    a["p0/position"][3, 1] = np.nan


def _non_unit(a: dict[str, np.ndarray]) -> None:
    a["p0/orientation"][2] = [0.0, 0.0, 0.0, 1.0 + 2e-6]


def _complex(a: dict[str, np.ndarray]) -> None:
    a["p0/position"] = a["p0/position"].astype(np.complex128)


NPZ_CASES: dict[str, tuple[Callable[[dict[str, np.ndarray]], None], str]] = {
    "unequal lengths": (_short, "/poses/1/position"),
    "NaN": (_nan, "/poses/0/position/3"),
    "non-unit quaternion": (_non_unit, "/poses/0/orientation/2"),
    "complex dtype": (_complex, "/poses/0/position"),  # was silently cast to real
    "missing array": (lambda a: a.pop("p0/t"), "/poses/0/t"),
}


@pytest.mark.parametrize("replace", [False, True], ids=["new", "replace"])
@pytest.mark.parametrize("case", sorted(NPZ_CASES))
def test_bad_npz_upload_changes_nothing(live: Live, case: str, replace: bool) -> None:
    change, where = NPZ_CASES[case]
    with live.client() as client:
        kept = ensure_kept(client)
        before = dump(live.store)
        doc, arrays = npz_doc("kept" if replace else "fresh-npz")
        change(arrays)
        r = client.post(f"/memories?replace={str(replace).lower()}", files=npz_upload(doc, arrays))
        assert_problem(r, 422, where)
        assert dump(live.store) == before
        assert client.get("/memories/kept/export").json() == kept


@pytest.mark.parametrize(
    "name, body, headers",
    [
        ("no memory part", b"--b\r\nContent-Disposition: form-data; name=x\r\n\r\n1\r\n--b--\r\n", "boundary=b"),
        ("no boundary", b"", ""),
        ("not an npz", None, "npz"),
    ],
)
def test_broken_multipart_is_a_problem(live: Live, name: str, body: bytes | None, headers: str) -> None:
    with live.client() as client:
        ensure_kept(client)
        before = dump(live.store)
        if headers == "npz":
            files = {"memory": ("m.json", json.dumps(memory_doc("x")), "application/json"), "arrays": ("a.npz", b"zz")}
            r = client.post("/memories", files=files)
        else:
            ctype = "multipart/form-data" + (f"; {headers}" if headers else "")
            r = client.post("/memories", content=body, headers={"content-type": ctype})
        assert 400 <= r.status_code < 500, name
        assert r.headers["content-type"].startswith(PROBLEM)
        assert [e["pointer"] for e in r.json()["errors"]] == [""], r.json()
        assert dump(live.store) == before


def _chunks(data: bytes) -> Iterator[bytes]:
    for i in range(0, len(data), 64 * 1024):
        yield data[i : i + 64 * 1024]


@pytest.mark.parametrize("how", ["content-length", "chunked", "multipart"])
def test_body_over_the_limit(live: Live, how: str) -> None:
    """ROBOMEMORY_MAX_BODY (4 MiB here) is enforced whether or not the client declares a length."""
    with live.client() as client:
        kept = ensure_kept(client)
        before = dump(live.store)
        doc = memory_doc("kept")
        doc["memory"]["meta"]["padding"] = "x" * (LIMIT + 1)
        data = json.dumps(doc).encode()
        if how == "multipart":
            r = client.post("/memories?replace=true", files={"memory": ("m.json", data, "application/json")})
        else:
            content = data if how == "content-length" else _chunks(data)
            r = client.post("/memories?replace=true", content=content, headers={"content-type": "application/json"})
        assert_problem(r, 413, "")
        assert dump(live.store) == before
        assert client.get("/memories/kept/export").json() == kept


# -------------------------------------------------------------------------- round trips
def special_memories() -> dict[str, dict[str, Any]]:
    """Memories whose round trip the issue lists, beyond the samples and imports."""
    docs: dict[str, dict[str, Any]] = {}
    d = memory_doc("extra-top")
    d["custom"] = {"nested": [1, 2.5, {"x": None}]}
    d["annotator_note"] = None  # a null user key must survive (was dropped by exclude_none)
    docs["extra top-level keys"] = d
    d = memory_doc("extra-items")
    d["objects"][0]["iri"] = "http://knowrob.org/kb/PR2.owl#pr2"
    d["events"][0]["confidence"] = 0.75
    d["events"][1]["note"] = None
    d["actions"][0]["participants"][0]["weight"] = 2
    d["actions"][1]["failures"][0]["label"] = "unreachable"
    d["actions"][1]["failures"][0]["detail"] = {"pose": [1, 2, 3]}
    d["contacts"][0]["source"] = "physics"
    d["geometry"][0]["frame"] = "camera"
    d["geometry"][0]["sensor"] = None
    docs["extra item keys"] = d
    d = memory_doc("unicode-ü-🥞")
    d["memory"]["name"] = "Pfannkuchen backen — ü, 日本語, 🥞"
    d["objects"][2]["label"] = "カップ"
    d["memory"]["meta"] = {"ключ": "значение", "a/b": 1, "t~": 2}
    docs["unicode names"] = d
    d = memory_doc("centroids")
    centroids = [[0, 0, 0], [0.1, 0.2, 0.3], [1e-9, -3, 1e10]]
    d["geometry"] = [{"object": "cup", "t": [0.0, 0.5, 2.25], "centroid": centroids}]
    docs["geometry with centroids only"] = d
    d = memory_doc("reparented")
    d["poses"] += [
        pose_entry("cup", "table", 0.0, 5.0, seed=2),
        pose_entry("cup", "r_gripper", 5.05, 10.0, seed=3),
        pose_entry("cup", "table", 10.05, 20.0, seed=4),
    ]
    docs["re-parented frames"] = d
    d = memory_doc("active")
    d["actions"][0]["status"] = "active"
    del d["actions"][0]["end"]
    d["actions"][2]["status"] = "active"
    d["actions"][2]["end"] = None
    docs["active actions without end"] = d
    docs["minimal"] = {"format": "robomemory/1", "memory": {"name": "m", "id": "minimal", "start": 0, "end": 1}}
    return docs


def round_trip(client: httpx.Client, memory_id: str) -> dict[str, Any]:
    """Export, re-upload with replace, export again: both exports must be identical."""
    first = client.get(f"/memories/{quote(memory_id, safe='')}/export")
    assert first.status_code == 200, first.text[:300]
    r = client.post("/memories?replace=true", json=first.json())
    assert r.status_code == 201, r.text[:500]
    second = client.get(f"/memories/{quote(memory_id, safe='')}/export").json()
    assert canonical(first.json()) == canonical(second)
    return second


@pytest.fixture(scope="module")
def schema_validator(live: Live) -> jsonschema.Draft202012Validator:
    schema = httpx.get(f"{live.base}/schema/memory-v1.json").json()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("path", SAMPLES, ids=[p.stem for p in SAMPLES])
def test_samples_round_trip(live: Live, path: Path, schema_validator: jsonschema.Draft202012Validator) -> None:
    doc = json.loads(path.read_text())
    schema_validator.validate(doc)
    with live.client() as client:
        r = client.post("/memories?replace=true", json=doc)
        assert r.status_code == 201, r.text[:300]
        exported = round_trip(client, r.json()["id"])
    schema_validator.validate(exported)


@pytest.mark.parametrize("name", sorted(special_memories()))
def test_special_memories_round_trip(live: Live, name: str, schema_validator: jsonschema.Draft202012Validator) -> None:
    doc = special_memories()[name]
    with live.client() as client:
        r = client.post("/memories?replace=true", json=doc)
        assert r.status_code == 201, r.text[:300]
        memory_id = r.json()["id"]
        assert r.headers["location"] == f"/memories/{quote(memory_id, safe='')}"  # ASCII, even for unicode ids
        exported = round_trip(client, memory_id)
    schema_validator.validate(exported)
    assert_contains(exported, {k: v for k, v in doc.items() if k not in ("poses", "geometry")})
    for entry, sent in zip(exported["geometry"], doc.get("geometry", []), strict=True):
        assert {k: v for k, v in entry.items() if k not in ("t", "aabb_min", "aabb_max", "centroid")} == {
            k: v for k, v in sent.items() if k not in ("t", "aabb_min", "aabb_max", "centroid")
        }


V1_OPTIONAL = {"end", "frame", "agent", "environment", "parent", "role", "handler", "label", "fluid", "source"}


def assert_contains(got: Any, sent: Any, where: str = "") -> None:
    """Everything the user sent comes back (defaults may be added; a null optional v1 field may
    come back absent, but a null user key must come back null)."""
    if isinstance(sent, dict):
        assert isinstance(got, dict), where
        for key, value in sent.items():
            if value is None and key in V1_OPTIONAL:
                assert got.get(key) is None, f"{where}/{key}"
                continue
            assert key in got, f"{where}/{key} lost"
            assert_contains(got[key], value, f"{where}/{key}")
    elif isinstance(sent, list):
        assert isinstance(got, list) and len(got) == len(sent), where
        for i, (g, v) in enumerate(zip(got, sent, strict=True)):
            assert_contains(g, v, f"{where}/{i}")
    else:
        assert got == sent, where


def knowrob_inputs(shared: Path) -> list[tuple[str, Path]]:
    owl = sorted((shared / "knowrob_data" / "logs").rglob("*.owl"))
    dumps = sorted(p.parent for p in (shared / "knowrob_tf").rglob("tf.bson"))
    return [("knowrob-owl", p) for p in owl] + [("knowrob-mongodump", p) for p in dumps]


def test_knowrob_imports_round_trip(live: Live, shared_data: Path, schema_validator) -> None:
    inputs = knowrob_inputs(shared_data)
    if not inputs:
        pytest.skip("no KnowRob logs in ../shared/data")
    with live.client(timeout=600) as client:
        for fmt, path in inputs:
            if path.is_dir():
                files = {p.name: (p.name, p.read_bytes()) for p in sorted(path.iterdir()) if p.is_file()}
                r = client.post(f"/memories/import?format={fmt}&replace=true", files=files)
            else:
                r = client.post(
                    f"/memories/import?format={fmt}&replace=true",
                    headers={"Content-Type": "application/octet-stream"},
                    content=path.read_bytes(),
                )
            assert r.status_code == 201, (path, r.text[:300])
            schema_validator.validate(round_trip(client, r.json()["id"]))


# ------------------------------------------------------------- listing, counts, health
def test_listing_filters_counts_delete_health(tmp_path: Path) -> None:
    with serve(tmp_path / "store") as server, server.client() as client:
        a = memory_doc("a")
        b = memory_doc("b")
        b["memory"].update(agent="Boxy", environment="lab", start=100.0, end=120.0)
        for action in b["actions"]:
            action["failures"] = []
        c = memory_doc("c")
        c["memory"].update(start=50.0, end=60.0)
        for doc in (a, b, c):
            assert client.post("/memories", json=doc).status_code == 201

        def ids(query: str) -> list[str]:
            return [m["id"] for m in client.get(f"/memories?{query}").json()["items"]]

        assert ids("") == ["a", "c", "b"]
        assert client.get("/memories").json()["total"] == 3
        assert ids("limit=2") == ["a", "c"] and ids("limit=2&offset=2") == ["b"]
        assert ids("agent=Boxy") == ["b"] and ids("environment=kitchen") == ["a", "c"]
        assert ids("start_after=50") == ["c", "b"] and ids("end_before=60") == ["a", "c"]
        assert ids("start_after=10&end_before=100") == ["c"]
        assert ids("has_failures=true") == ["a", "c"] and ids("has_failures=false") == ["b"]
        bad = client.get("/memories?limit=0")
        assert bad.status_code == 422 and bad.headers["content-type"].startswith(PROBLEM)
        meta = client.get("/memories/a").json()
        counts = meta["counts"]
        assert {k: counts[k] for k in ("objects", "events", "actions", "motions", "reasoning")} == {
            "objects": 4,
            "events": 4,
            "actions": 3,
            "motions": 1,
            "reasoning": 1,
        }
        assert counts["contacts"] == 1 and counts["annotations"] == 1 and counts["failures"] == 1
        assert counts["pose_samples"] == 400 and counts["geometry_samples"] == 3
        assert client.delete("/memories/a").status_code == 204
        missing = client.get("/memories/a")
        assert missing.status_code == 404 and missing.headers["content-type"].startswith(PROBLEM)
        assert client.delete("/memories/a").status_code == 404
        assert ids("") == ["c", "b"]
        health = client.get("/health").json()
        assert set(health) >= {"status", "store", "version"}
        assert health["status"] == "ok" and health["store"] == "sqlite" and health["version"]


def test_part_size_follows_the_body_limit() -> None:
    """A raised ROBOMEMORY_MAX_BODY must admit one .npz part bigger than 256 MiB (36M samples)."""
    from fastapi import FastAPI
    from starlette.requests import Request

    from service.config import Settings
    from service.uploads import _max_part_size

    app = FastAPI()
    app.state.settings = Settings(max_body=3 * 1024**3)
    request = Request({"type": "http", "app": app, "headers": []})
    assert _max_part_size(request) == 3 * 1024**3


# ----------------------------------------------------------------- kill mid-upload
def big_npz(memory_id: str, samples: int) -> dict[str, Any]:
    frames, hz = 4, 100.0
    t = np.arange(samples // frames) / hz
    rng = np.random.default_rng(7)
    arrays: dict[str, np.ndarray] = {}
    poses = []
    for f in range(frames):
        q = rng.normal(size=(t.size, 4))
        arrays[f"f{f}/t"] = t
        arrays[f"f{f}/position"] = rng.normal(size=(t.size, 3))
        arrays[f"f{f}/orientation"] = q / np.linalg.norm(q, axis=1, keepdims=True)
        poses.append({"frame": f"frame_{f}", "parent": "map", "npz": f"f{f}"})
    doc = copy.deepcopy(memory_doc(memory_id))
    doc["memory"]["end"] = float(t[-1])
    doc["poses"] = poses
    return npz_upload(doc, arrays)


def wal_size(store: Path) -> int:
    wal = store / "robomemory.sqlite3-wal"
    return wal.stat().st_size if wal.exists() else 0


@pytest.mark.parametrize("replace", [False, True], ids=["new", "replace"])
def test_sigkill_mid_upload_leaves_sqlite_as_before(tmp_path: Path, replace: bool) -> None:
    """SIGKILL the server while it writes a 3M-sample upload; reopen; the store is as before."""
    store = tmp_path / "store"
    files = big_npz("kept" if replace else "big", 3_000_000)
    with serve(store, 1024**3) as server:
        with server.client() as client:
            kept = ensure_kept(client)
        before = dump(store)
        quiet = wal_size(store)
        errors: list[BaseException] = []

        def upload() -> None:
            try:
                httpx.post(f"{server.base}/memories?replace={str(replace).lower()}", files=files, timeout=300)
            except httpx.HTTPError as exc:  # the server dies under us: expected
                errors.append(exc)

        thread = threading.Thread(target=upload)
        thread.start()
        deadline = time.monotonic() + 240
        while wal_size(store) < quiet + 16 * 1024**2 and time.monotonic() < deadline:
            time.sleep(0.002)  # the WAL grows only while the upload's transaction writes
        assert time.monotonic() < deadline, "the upload never reached the store"
        os.kill(server.proc.pid, signal.SIGKILL)
        server.proc.wait(10)
        thread.join(60)
        assert errors, "the upload finished before the kill; the test proved nothing"
    assert dump(store) == before
    with serve(store) as again, again.client() as client:
        assert client.get("/memories/kept/export").json() == kept
        assert client.get("/memories/big").status_code == 404
        assert client.get("/memories").json()["total"] == 1


# ------------------------------------------------------------------ CLI on MongoDB
def cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(BIN / "robomemory"), *args], capture_output=True, text=True, timeout=300, env=env or dict(os.environ)
    )


def test_cli_against_mongodb(secantus_server: MongoServer, tmp_path: Path) -> None:
    """load (progress bar) / list / export / validate, each with a `mongodb://` --store."""
    url = secantus_server.url(fresh_database_name("cli"))
    good = tmp_path / "good.json"
    good.write_text(json.dumps(memory_doc("cli-mongo")))
    bad_doc = memory_doc("cli-bad")
    bad_doc["actions"][2]["end"] = 1.0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(bad_doc))
    loaded = cli("load", str(good), *map(str, SAMPLES), "--store", url)
    assert loaded.returncode == 0, loaded.stderr
    assert "loading" in loaded.stderr and "100%" in loaded.stderr  # the progress bar
    rejected = cli("load", str(bad), "--store", url)
    assert rejected.returncode == 1 and "/actions/2/end" in rejected.stderr
    listing = cli("list", "--store", url)
    assert listing.returncode == 0
    long_ids = [json.loads(p.read_text())["memory"]["id"] for p in SAMPLES]
    for memory_id in ["cli-mongo", *long_ids]:  # whole, never truncated: `export ID` needs them
        assert memory_id in listing.stdout, listing.stdout
    exported = cli("export", "cli-mongo", "--store", url)
    assert exported.returncode == 0
    assert_contains(json.loads(exported.stdout)["actions"], memory_doc("cli-mongo")["actions"])
    assert cli("export", "nothere", "--store", url).returncode == 1
    valid = cli("validate", str(good), "--store", url)
    assert valid.returncode == 0 and "is stored already" in valid.stdout, valid.stdout + valid.stderr
    invalid = cli("validate", str(bad), "--store", url)
    assert invalid.returncode == 1 and "/actions/2/end" in invalid.stdout


def test_cli_validate_accepts_what_load_accepts(shared_data: Path) -> None:
    owl = next(iter(sorted((shared_data / "knowrob_data" / "logs").rglob("*.owl"))), None)
    if owl is None:
        pytest.skip("no KnowRob logs in ../shared/data")
    result = cli("validate", str(owl))
    assert result.returncode == 0 and "valid" in result.stdout, result.stdout + result.stderr
    assert cli("validate", "/nonexistent/memory.json").returncode == 2
