"""Several server processes on one store, for each backend (SQLite in WAL mode; MongoDB through
SecantusDB): a write through one process is seen by the next read through the other, reads racing
writes see one whole version (never a mixture), and a delete racing reads yields 404s, never 5xx.

Version k of the test memory puts `base_link` at x = k in `map` and `torso` at x = 100 k in
`base_link`, and has k + 1 events: a pose of `torso` in `map` is 101 k for one version, and any
mixture of two versions' buckets would give a value that no single version gives.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.conftest import MongoServer, fresh_database_name
from tests.processes import free_port, stop_process

pytestmark = pytest.mark.slow
MEMORY = "twoproc"
START_SECONDS = 90.0


def version_doc(k: int) -> dict[str, Any]:
    t = [i * 0.1 for i in range(101)]
    still = [[0.0, 0.0, 0.0, 1.0]] * len(t)
    return {
        "format": "robomemory/1",
        "memory": {"id": MEMORY, "name": f"version {k}", "start": 0.0, "end": 10.0},
        "objects": [{"id": "a", "type": "Cup"}, {"id": "b", "type": "KitchenTable"}],
        "events": [
            {"id": f"e{i}", "type": "ContactEvent", "time": 0.5 + i * 0.01, "objects": ["a", "b"]} for i in range(k + 1)
        ],
        "poses": [
            {
                "frame": "base_link",
                "parent": "map",
                "t": t,
                "position": [[float(k), 0, 0]] * len(t),
                "orientation": still,
            },
            {
                "frame": "torso",
                "parent": "base_link",
                "t": t,
                "position": [[100.0 * k, 0, 0]] * len(t),
                "orientation": still,
            },
        ],
    }


class Server:
    """One `robomemory serve` process on the store URL, on a free port."""

    def __init__(self, store_url: str, log: Path, workers: int = 1):
        self.port = free_port()
        exe = Path(sys.executable).with_name("robomemory")
        cmd = [str(exe), "serve", "--store", store_url, "--port", str(self.port), "--workers", str(workers)]
        env = {**os.environ, "ROBOMEMORY_LOG_LEVEL": "warning"}
        self.log = log.open("wb")
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT, env=env)
        self.client = httpx.Client(base_url=f"http://127.0.0.1:{self.port}", timeout=60)

    def wait(self) -> Server:
        deadline = time.monotonic() + START_SECONDS
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}")
            try:
                if self.client.get("/health").status_code == 200:
                    return self
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("server did not start")
            time.sleep(0.2)

    def stop(self) -> None:
        self.client.close()
        stop_process(self.proc)
        self.log.close()

    def put(self, k: int) -> None:
        r = self.client.post("/memories", params={"replace": "true"}, json=version_doc(k))
        assert r.status_code == 201, r.text

    def torso_x(self) -> httpx.Response:
        return self.client.get(f"/memories/{MEMORY}/pose", params={"frame": "torso", "at": 5.0, "relative_to": "map"})


@pytest.fixture(scope="module", params=["sqlite", "secantus"])
def two(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Server, Server]]:
    """Two server processes on one store, shared by the tests of a backend (each test starts
    by writing the memory again)."""
    tmp = tmp_path_factory.mktemp(f"two-{request.param}")
    if request.param == "sqlite":
        store_url = f"sqlite://{tmp / 'store'}"
    else:
        server: MongoServer = request.getfixturevalue("secantus_server")
        store_url = server.url(fresh_database_name())
    a, b = Server(store_url, tmp / "a.log"), Server(store_url, tmp / "b.log")
    try:
        yield a.wait(), b.wait()
    finally:
        a.stop()
        b.stop()


def version_of(r: httpx.Response) -> int:
    assert r.status_code == 200, r.text
    x = r.json()["position"][0]
    k = round(x / 101.0)
    assert abs(x - 101.0 * k) < 1e-9, f"x = {x}: a mixture of versions"
    return k


def queried_torso_x(server: Server) -> list[float]:
    """x of the torso at each event, by the query language (its memory contexts are kept too)."""
    query = {"memory": MEMORY, "find": {"events": {}}, "at": "start", "pose": {"frame": "torso", "relative_to": "map"}}
    r = server.client.post("/query", json=query)
    assert r.status_code == 200, r.text
    return [row["pose"]["position"][0] for row in r.json()["rows"]]


def test_a_write_through_one_process_is_read_through_the_other(two):
    a, b = two
    a.put(1)
    assert version_of(b.torso_x()) == 1  # b builds and caches its pose service for version 1
    assert b.client.get(f"/memories/{MEMORY}/events").json()["total"] == 2
    assert queried_torso_x(b) == [101.0, 101.0]
    a.put(2)
    assert version_of(b.torso_x()) == 2  # b's cached service is of an old revision: not used
    assert b.client.get(f"/memories/{MEMORY}/events").json()["total"] == 3
    assert queried_torso_x(b) == [202.0, 202.0, 202.0]
    assert b.client.get(f"/memories/{MEMORY}").json()["name"] == "version 2"
    body = {"frame": "torso", "relative_to": "map", "times": [1.0, 5.0]}
    assert b.client.post(f"/memories/{MEMORY}/poses", json=body).json()["position"][1][0] == 202.0
    b.put(3)
    assert version_of(a.torso_x()) == 3


def test_reads_racing_writes_see_one_whole_version(two):
    a, b = two
    a.put(0)
    versions = 8
    errors: list[str] = []
    seen: list[int] = []
    done = threading.Event()

    def read() -> None:
        while not done.is_set():
            r = b.torso_x()
            if r.status_code == 503:  # writes kept replacing the version mid-read: asked to retry
                continue
            try:
                seen.append(version_of(r))
            except AssertionError as exc:
                errors.append(str(exc))
            events = b.client.get(f"/memories/{MEMORY}/events")
            if events.status_code != 200:
                errors.append(f"events -> {events.status_code}: {events.text[:200]}")

    reader = threading.Thread(target=read)
    reader.start()
    try:
        for k in range(1, versions + 1):
            a.put(k)
    finally:
        done.set()
        reader.join(60)
    assert not errors, errors[:5]
    assert seen and set(seen) <= set(range(versions + 1))
    assert seen == sorted(seen), "a read never goes back to an older version"
    assert version_of(b.torso_x()) == versions


def test_a_delete_racing_reads_gives_404_never_an_error(two):
    a, b = two
    a.put(5)
    statuses: list[int] = []
    bad: list[str] = []
    done = threading.Event()

    def read() -> None:
        while not done.is_set():
            for r in (
                b.torso_x(),
                b.client.get(f"/memories/{MEMORY}/events"),
                b.client.get(f"/memories/{MEMORY}/trajectory", params={"frame": "torso", "relative_to": "map"}),
            ):
                statuses.append(r.status_code)
                if r.status_code == 200 and "position" in r.json() and r.json().get("time") == 5.0:
                    version_of(r)
                elif r.status_code not in (200, 404, 503):
                    bad.append(f"{r.url} -> {r.status_code}: {r.text[:200]}")

    reader = threading.Thread(target=read)
    reader.start()
    deadline = time.monotonic() + 60
    while statuses.count(200) < 6 and time.monotonic() < deadline:  # reading while it is there
        time.sleep(0.05)
    assert a.client.delete(f"/memories/{MEMORY}").status_code == 204
    after = len(statuses)
    while len(statuses) < after + 6 and time.monotonic() < deadline:  # and on after it is gone
        time.sleep(0.05)
    done.set()
    reader.join(60)
    assert not bad, bad[:5]
    assert 200 in statuses and statuses[-1] == 404
    assert b.torso_x().status_code == 404
    assert b.client.get(f"/memories/{MEMORY}").status_code == 404


def worker_pids(pid: int) -> set[int]:
    """The processes uvicorn spawned to serve (Linux: /proc lists each task's children)."""
    out = set()
    for children in Path(f"/proc/{pid}/task").glob("*/children"):
        for child in children.read_text().split():
            if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes():
                out.add(int(child))
    return out


def test_serve_with_workers_runs_several_processes_on_one_store(tmp_path: Path):
    server = Server(f"sqlite://{tmp_path / 'store'}", tmp_path / "w.log", workers=2).wait()
    try:
        workers = worker_pids(server.proc.pid)
        assert len(workers) == 2
        answered: set[int] = set()
        for k in range(1, 5):
            server.put(k)
            for _ in range(4):  # fresh connections: the kernel hands them to either worker
                with httpx.Client(base_url=f"http://127.0.0.1:{server.port}", timeout=60) as c:
                    r = c.get(f"/memories/{MEMORY}/pose", params={"frame": "torso", "at": 5.0, "relative_to": "map"})
                    assert version_of(r) == k
                    answered.add(c.get("/health").json()["worker"])
        assert answered <= workers
    finally:
        server.stop()
