"""Load: 8 writers and 32 readers against the service on 1 and on 2 workers, SQLite and MongoDB.

The service runs as `robomemory serve` in its own process (on SecantusDB for MongoDB, the server
the tests use), with tokens on: writers use a writer token, readers a reader token of the same
group. Writers upload new memories (each one's id and content known), replace some of their own
with a new version, append geometry tracks to some, delete some; readers list memories, read
headers, events and actions, run JSON queries.

Every read is checked: a memory is seen whole or not at all (its events all carry one version
tag, and as many as that version has), never half-ingested. At the end every acknowledged write
is checked against the store: each memory acknowledged and not deleted is there exactly once,
with the last acknowledged version and every acknowledged geometry track; each deleted one is
gone. Latencies are per request, over HTTP.

How the scaling figure is made trustworthy on a small shared machine:

* **Same conditions for both.** `serve --workers 1` (the baseline) and `serve --workers 2` run
  side by side, each on its own fresh store, and are loaded in alternating slices (1, 2, 2, 1,
  ...), so a change of the machine's background load during the run hits both alike.
* **At saturation.** 40 closed-loop clients keep every worker busy; each slice reports the CPU the
  server processes got (`server_cores`, from their CPU times): about 1.0 for one worker means the
  baseline is saturated, and a two-worker figure below 2.0 says how many cores were free for it.
* **A lean load generator.** The clients are threads of this process on keep-alive
  `http.client` connections (a fraction of httpx's CPU per request); the process runs at a lower
  priority (nice +10) than the servers, and its CPU share is reported (`client_cores`).
* **Cost per request.** `<backend>_cpu_per_request_ratio` is the servers' CPU per request on
  2 workers over that on 1: near 1.0 means a second process adds no contention (no lock
  serialises them), so whatever scaling is missing is cores the machine did not have free.

`<backend>_scaling_2_workers` is the request rate on 2 workers over the rate on 1;
`scaling_2_workers` is the lowest over the backends run (target >= 1.6 on 2 free cores).

    python bench/load.py              # both backends, 60 s per backend and worker count
    python bench/load.py --quick      # SQLite only, 10 s per worker count (<= 60 s in all)

Ends with one line of key=value figures per deployment (stderr), then one with all of them (stdout).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

ROOT = Path(__file__).resolve().parents[1]
# the repository in place of bench/ on the path: bench/http.py would shadow the standard library's http
sys.path[0] = str(ROOT)

import http.client  # noqa: E402  (after the path fix: bench/http.py shadowed the package)

import numpy as np  # noqa: E402
import psutil  # noqa: E402

from tests.processes import free_port, stop_process  # noqa: E402

WRITERS, READERS = 8, 32
EVENTS_BASE = 3  # version v of a memory has EVENTS_BASE + v events, each tagged with v
CLIENT_NICE = 10  # client threads run this much nicer than the servers
PROBLEMS = ("errors", "torn_reads", "lost", "duplicated", "resurrected")


def yield_to_servers() -> None:
    """Lower this client thread's priority (Linux schedules threads apart, so a thread's nice
    value is its own): the servers, started from the main thread, keep theirs."""
    with contextlib.suppress(OSError, AttributeError):
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), os.getpriority(os.PRIO_PROCESS, 0) + CLIENT_NICE)


def memory(memory_id: str, version: int) -> dict[str, Any]:
    """A small memory whose content says its version: EVENTS_BASE + version tagged events."""
    n = EVENTS_BASE + version
    return {
        "format": "robomemory/1",
        "memory": {
            "id": memory_id,
            "name": f"load {memory_id} v{version}",
            "agent": "PR2",
            "environment": "lab",
            "start": 0.0,
            "end": 30.0,
            "time_origin": "episode",
            "meta": {"version": version},
        },
        "objects": [
            {"id": "hand", "type": "Hand"},
            {"id": "cup", "type": "Cup"},
            {"id": "table", "type": "KitchenTable", "supporting_surface": True},
        ]
        + [{"id": f"box{i}", "type": "Box"} for i in range(8)],
        "events": [
            {
                "id": f"e{i}",
                "type": "ContactEvent" if i % 2 == 0 else "LeavingContactEvent",
                "time": 1.0 + i,
                "objects": ["hand", "cup"],
                "version": version,
            }
            for i in range(n)
        ],
        "actions": [
            {
                "id": "a1",
                "type": "PickingUp",
                "start": 0.5,
                "end": 20.0,
                "status": "succeeded",
                "participants": [{"object": "cup", "role": "ObjectActedOn"}],
            }
        ],
        "poses": [
            {
                "frame": "base_link",
                "parent": "map",
                "t": [0.0, 10.0, 20.0, 30.0],
                "position": [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]],
                "orientation": [[0, 0, 0, 1]] * 4,
            }
        ],
    }


class Response:
    """What a client needs of an answer: status, body, JSON."""

    def __init__(self, status: int, body: bytes):
        self.status_code, self.content = status, body

    @property
    def text(self) -> str:
        return self.content.decode("utf-8", "replace")

    def json(self) -> Any:
        return json.loads(self.content)


class Client:
    """One keep-alive HTTP/1.1 connection (the standard library's `http.client`: a fraction of
    httpx's CPU per request, which matters when the clients share the servers' cores)."""

    def __init__(self, base: str, token: str):
        url = urlsplit(base)
        self._address = (url.hostname or "127.0.0.1", url.port or 80)
        self._headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._conn: http.client.HTTPConnection | None = None

    def request(self, method: str, path: str, body: Any = None, token: str | None = None) -> Response:
        headers = dict(self._headers)
        if token is not None:
            headers["Authorization"] = f"Bearer {token}"
        payload = None
        if body is not None:
            payload = json.dumps(body).encode()
            headers["Content-Type"] = "application/json"
        for attempt in (0, 1):  # a keep-alive connection the server closed meanwhile: once more, anew
            if self._conn is None:
                self._conn = http.client.HTTPConnection(*self._address, timeout=120)
            try:
                self._conn.request(method, path, body=payload, headers=headers)
                answer = self._conn.getresponse()
                return Response(answer.status, answer.read())
            except (ConnectionError, http.client.HTTPException):
                self.close()
                if attempt:
                    raise
        raise AssertionError("unreachable")

    def get(self, path: str) -> Response:
        return self.request("GET", path)

    def post(self, path: str, json: Any) -> Response:
        return self.request("POST", path, json)

    def delete(self, path: str, token: str) -> Response:
        return self.request("DELETE", path, token=token)

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None


@contextlib.contextmanager
def client(base: str, token: str) -> Iterator[Client]:
    c = Client(base, token)
    try:
        yield c
    finally:
        c.close()


@dataclass
class Ledger:
    """What the service acknowledged, by memory id: the last version, the tracks, deletion."""

    version: dict[str, int] = field(default_factory=dict)
    tracks: dict[str, set[str]] = field(default_factory=lambda: defaultdict(set))
    deleted: set[str] = field(default_factory=set)
    lock: threading.Lock = field(default_factory=threading.Lock)


@dataclass
class Stats:
    latencies: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    errors: list[str] = field(default_factory=list)
    torn: list[str] = field(default_factory=list)  # reads that saw a half-ingested memory
    lock: threading.Lock = field(default_factory=threading.Lock)

    def record(self, kind: str, seconds: float) -> None:
        with self.lock:
            self.latencies[kind].append(seconds)

    def error(self, what: str) -> None:
        with self.lock:
            self.errors.append(what)


def timed(stats: Stats, kind: str, call: Any) -> Response:
    started = time.perf_counter()
    response = call()
    stats.record(kind, time.perf_counter() - started)
    if response.status_code >= 500:
        stats.error(f"{kind}: {response.status_code} {response.text[:200]}")
    return response


def writer(base: str, token: str, admin: str, n: str, stop: float, ledger: Ledger, stats: Stats) -> None:
    """Uploads, replaces and geometry appends with the writer token; deletes need the admin one."""
    yield_to_servers()
    rng = random.Random(n)
    mine: list[str] = []
    counter = 0
    with client(base, token) as http:
        while time.monotonic() < stop:
            op = rng.random()
            if op < 0.5 or not mine:
                mid = f"w{n}-{counter}"
                counter += 1
                r = timed(stats, "upload", lambda mid=mid: http.post("/memories", json=memory(mid, 0)))
                if r.status_code == 201:
                    with ledger.lock:
                        ledger.version[mid] = 0
                    mine.append(mid)
                else:
                    stats.error(f"upload {mid}: {r.status_code} {r.text[:200]}")
            elif op < 0.7:
                mid = rng.choice(mine)
                version = ledger.version[mid] + 1
                r = timed(
                    stats,
                    "replace",
                    lambda mid=mid, version=version: http.post("/memories?replace=true", json=memory(mid, version)),
                )
                if r.status_code == 201:
                    with ledger.lock:
                        ledger.version[mid] = version
                        ledger.tracks[mid] = set()  # a replace brings its own geometry: none
                else:
                    stats.error(f"replace {mid}: {r.status_code} {r.text[:200]}")
            elif op < 0.9:
                mid = rng.choice(mine)
                box = f"box{len(ledger.tracks[mid]) % 8}"
                if box in ledger.tracks[mid]:
                    continue
                t0 = float(len(ledger.tracks[mid]))
                body = {
                    "geometry": [{"object": box, "t": [t0, t0 + 1.0], "centroid": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]}]
                }
                r = timed(
                    stats, "geometry", lambda mid=mid, body=body: http.post(f"/memories/{mid}/geometry", json=body)
                )
                if r.status_code == 200:
                    with ledger.lock:
                        ledger.tracks[mid].add(box)
                else:
                    stats.error(f"geometry {mid}: {r.status_code} {r.text[:200]}")
            else:
                mid = mine.pop(rng.randrange(len(mine)))
                r = timed(stats, "delete", lambda mid=mid: http.delete(f"/memories/{mid}", token=admin))
                if r.status_code == 204:
                    with ledger.lock:
                        ledger.deleted.add(mid)
                else:
                    stats.error(f"delete {mid}: {r.status_code} {r.text[:200]}")


def check_events(mid: str, events: list[dict[str, Any]], stats: Stats) -> None:
    """A whole version: all events carry one version v, and there are EVENTS_BASE + v of them."""
    versions = {e.get("version") for e in events}
    if len(versions) != 1 or len(events) != EVENTS_BASE + next(iter(versions)):
        with stats.lock:
            stats.torn.append(f"{mid}: {len(events)} events of versions {sorted(map(str, versions))}")


def reader(base: str, token: str, n: str, stop: float, ledger: Ledger, stats: Stats) -> None:
    yield_to_servers()
    rng = random.Random(f"reader {n}")
    with client(base, token) as http:
        while time.monotonic() < stop:
            with ledger.lock:
                known = list(ledger.version)
            op = rng.random()
            if op < 0.25 or not known:
                r = timed(stats, "list", lambda: http.get("/memories?limit=50"))
                if r.status_code != 200:
                    stats.error(f"list: {r.status_code}")
                continue
            mid = rng.choice(known)
            if op < 0.65:
                r = timed(stats, "events", lambda mid=mid: http.get(f"/memories/{mid}/events?limit=1000"))
                if r.status_code == 200:
                    items = r.json()["items"]
                    with ledger.lock:
                        gone = mid in ledger.deleted
                    if items or not gone:  # nothing of a memory deleted meanwhile: the delete won the race
                        check_events(mid, items, stats)
                elif r.status_code != 404:
                    stats.error(f"events {mid}: {r.status_code}")
            elif op < 0.8:
                r = timed(stats, "header", lambda mid=mid: http.get(f"/memories/{mid}"))
                if r.status_code == 200:
                    head = r.json()
                    version = head["meta"]["version"]
                    if head["counts"]["events"] != EVENTS_BASE + version:
                        with stats.lock:
                            stats.torn.append(f"{mid}: header of v{version} counts {head['counts']['events']}")
                elif r.status_code != 404:
                    stats.error(f"header {mid}: {r.status_code}")
            else:
                query = {"memory": mid, "find": {"events": {}}, "limit": 1000}
                r = timed(stats, "query", lambda query=query: http.post("/query", json=query))
                if r.status_code == 200:
                    rows = r.json()["rows"]
                    if rows:
                        ids = [row["entity"] for row in rows]
                        if len(ids) != len(set(ids)):
                            with stats.lock:
                                stats.torn.append(f"{mid}: duplicated query rows")
                elif r.status_code != 404:
                    stats.error(f"query {mid}: {r.status_code}")


def verify(base: str, token: str, ledger: Ledger) -> tuple[int, int, int]:
    """(lost, duplicated, resurrected) after the run, against what was acknowledged."""
    lost = duplicated = resurrected = 0
    with client(base, token) as http:
        listed: list[str] = []
        offset = 0
        while True:
            page = http.get(f"/memories?limit=1000&offset={offset}").json()
            listed += [m["id"] for m in page["items"]]
            offset += 1000
            if offset >= page["total"]:
                break
        counts: dict[str, int] = defaultdict(int)
        for mid in listed:
            counts[mid] += 1
        duplicated = sum(1 for n in counts.values() if n > 1)
        for mid, version in ledger.version.items():
            if mid in ledger.deleted:
                resurrected += mid in counts
                continue
            if mid not in counts:
                lost += 1
                continue
            doc = http.get(f"/memories/{mid}/export").json()
            tracks = {g["object"] for g in doc.get("geometry", [])}
            if doc["memory"]["meta"]["version"] != version or not ledger.tracks[mid] <= tracks:
                lost += 1
    return lost, duplicated, resurrected


def start_mongo(root: Path) -> tuple[subprocess.Popen, str]:
    from tests.conftest import secantus_command, wait_for_ping

    port = free_port()
    config = root / "secantusd.toml"
    config.write_text("")
    log = (root / "secantus.log").open("wb")
    proc = subprocess.Popen(secantus_command(port, root / "mongo", config), stdout=log, stderr=subprocess.STDOUT)
    wait_for_ping(f"mongodb://127.0.0.1:{port}/admin", proc, 30.0)
    return proc, f"mongodb://127.0.0.1:{port}/load"


def make_tokens(store: str) -> tuple[str, str, str]:
    """Writer, admin and reader tokens of the group `load` (made in place: no CLI start-up)."""
    from memories import tokens
    from memories.store import open_store

    with open_store(store) as st:
        return tuple(tokens.create(st, role, group="load")[1] for role in ("writer", "admin", "reader"))  # type: ignore[return-value]


def serve(store: str, root: Path, workers: int) -> tuple[subprocess.Popen, str]:
    """`robomemory serve --workers N` on `store`, once it answers: (process, base URL)."""
    exe = Path(sys.executable).with_name("robomemory")
    env = {**os.environ, "ROBOMEMORY_RATE_LIMIT": "10000000", "LOG_LEVEL": "warning"}
    port = free_port()
    log = (root / "serve.log").open("wb")
    proc = subprocess.Popen(
        [str(exe), "serve", "--port", str(port), "--store", store, "--workers", str(workers)],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the service exited with {proc.returncode}; see {root / 'serve.log'}")
        with contextlib.suppress(OSError, http.client.HTTPException), client(base, "") as c:
            if c.get("/health").status_code == 200:
                return proc, base
        time.sleep(0.3)
    raise RuntimeError("the service did not come up")


def tree(procs: list[psutil.Process]) -> list[psutil.Process]:
    """The processes and all their children (the uvicorn supervisor and its workers)."""
    out = []
    for p in procs:
        with contextlib.suppress(psutil.Error):
            out += [p, *p.children(recursive=True)]
    return out


def cpu_seconds(procs: list[psutil.Process]) -> float:
    """User + system CPU seconds of the processes and all their children so far."""
    total = 0.0
    for q in tree(procs):
        with contextlib.suppress(psutil.Error):
            t = q.cpu_times()
            total += t.user + t.system
    return total


def runnable_seconds(procs: list[psutil.Process]) -> float:
    """Seconds the processes' threads spent on a CPU or waiting for one (Linux schedstat): the
    CPU they asked for. On-CPU time well below it means the machine was busy with others."""
    total = 0
    for q in tree(procs):
        for stat in Path(f"/proc/{q.pid}/task").glob("*/schedstat"):
            with contextlib.suppress(OSError, ValueError):
                on_cpu, waiting, _ = stat.read_text().split()
                total += int(on_cpu) + int(waiting)
    return total / 1e9


@dataclass
class Deployment:
    """One service (`workers` processes) on its own store, and what its load slices measured."""

    backend: str
    workers: int
    root: Path
    store: str = ""
    procs: list[subprocess.Popen] = field(default_factory=list)
    base: str = ""
    tokens: tuple[str, str, str] = ("", "", "")
    ledger: Ledger = field(default_factory=Ledger)
    stats: Stats = field(default_factory=Stats)
    elapsed: float = 0.0
    server_cpu: float = 0.0
    server_runnable: float = 0.0
    db_cpu: float = 0.0
    client_cpu: float = 0.0
    slices: int = 0

    def start(self) -> None:
        db = None
        if self.backend == "mongodb":
            db, self.store = start_mongo(self.root)
            self.procs.append(db)
        else:
            self.store = str(self.root / "sqlite")
        self.tokens = make_tokens(self.store)
        server, self.base = serve(self.store, self.root, self.workers)
        self.procs.insert(0, server)

    def stop(self) -> None:
        for proc in self.procs:
            stop_process(proc)

    def load(self, seconds: float) -> None:
        """One slice: WRITERS + READERS clients for `seconds`, CPU of servers and clients taken."""
        writer_token, admin_token, reader_token = self.tokens
        stop = time.monotonic() + seconds
        tag = f"{self.slices}"
        threads = [
            threading.Thread(
                target=writer, args=(self.base, writer_token, admin_token, f"{tag}.{i}", stop, self.ledger, self.stats)
            )
            for i in range(WRITERS)
        ]
        threads += [
            threading.Thread(target=reader, args=(self.base, reader_token, f"{tag}.{i}", stop, self.ledger, self.stats))
            for i in range(READERS)
        ]
        server, db = psutil.Process(self.procs[0].pid), [psutil.Process(p.pid) for p in self.procs[1:]]
        cpu0, db0, client0 = cpu_seconds([server]), cpu_seconds(db), time.process_time()
        runnable0, started = runnable_seconds([server]), time.monotonic()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.elapsed += time.monotonic() - started
        self.server_cpu += cpu_seconds([server]) - cpu0
        self.server_runnable += runnable_seconds([server]) - runnable0
        self.db_cpu += cpu_seconds(db) - db0
        self.client_cpu += time.process_time() - client0
        self.slices += 1

    def figures(self) -> dict[str, Any]:
        lost, duplicated, resurrected = verify(self.base, self.tokens[2], self.ledger)
        stats, elapsed = self.stats, self.elapsed
        write_kinds, read_kinds = ("upload", "replace", "geometry", "delete"), ("list", "events", "header", "query")
        all_writes = [x for k in write_kinds for x in stats.latencies[k]]
        all_reads = [x for k in read_kinds for x in stats.latencies[k]]
        requests = len(all_writes) + len(all_reads)
        for e in stats.errors[:10] + stats.torn[:10]:
            print(f"  {self.backend} x{self.workers}: {e}", file=sys.stderr)
        return {
            "seconds": round(elapsed, 1),
            "requests_per_s": round(requests / elapsed, 1),
            "writes_per_s": round(len(all_writes) / elapsed, 1),
            "reads_per_s": round(len(all_reads) / elapsed, 1),
            "write_p50_ms": round(percentile(all_writes, 50), 1),
            "write_p99_ms": round(percentile(all_writes, 99), 1),
            "read_p50_ms": round(percentile(all_reads, 50), 1),
            "read_p99_ms": round(percentile(all_reads, 99), 1),
            "server_cores": round(self.server_cpu / elapsed, 2),
            "server_wanted_cores": round(self.server_runnable / elapsed, 2),
            "db_cores": round(self.db_cpu / elapsed, 2),
            "client_cores": round(self.client_cpu / elapsed, 2),
            "server_cpu_ms_per_request": round(1000 * self.server_cpu / max(requests, 1), 2),
            "db_cpu_ms_per_request": round(1000 * self.db_cpu / max(requests, 1), 2),
            "memories": len(self.ledger.version),
            "errors": len(stats.errors),
            "torn_reads": len(stats.torn),
            "lost": lost,
            "duplicated": duplicated,
            "resurrected": resurrected,
        }


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) * 1000 if values else 0.0


def run_backend(name: str, seconds: float, rounds: int) -> tuple[dict[str, Any], int]:
    """Workers 1 and 2 side by side, loaded in alternating slices (1 2 2 1 ...) of
    `seconds / rounds` each: their figures, keyed by backend and workers, and the number of
    problems (errors, torn reads, lost, duplicated or resurrected memories)."""
    with tempfile.TemporaryDirectory(prefix=f"rm-load-{name}-") as tmp:
        deployments = {w: Deployment(name, w, Path(tmp) / f"w{w}") for w in (1, 2)}
        try:
            for d in deployments.values():
                d.root.mkdir()
                d.start()
            order = [w for r in range(rounds) for w in ((1, 2) if r % 2 == 0 else (2, 1))]
            for w in order:
                deployments[w].load(seconds / rounds)
            results = {w: d.figures() for w, d in deployments.items()}
        finally:
            for d in deployments.values():
                d.stop()
    figures: dict[str, Any] = {}
    for w, result in results.items():
        print(f"backend={name} workers={w} " + " ".join(f"{k}={v}" for k, v in result.items()), file=sys.stderr)
        figures.update({f"{name}_w{w}_{k}": v for k, v in result.items()})
    one, two = results[1], results[2]
    figures[f"{name}_scaling_2_workers"] = round(two["requests_per_s"] / one["requests_per_s"], 3)
    figures[f"{name}_cores_ratio"] = round(two["server_cores"] / max(one["server_cores"], 1e-9), 3)
    figures[f"{name}_cpu_per_request_ratio"] = round(
        two["server_cpu_ms_per_request"] / max(one["server_cpu_ms_per_request"], 1e-9), 3
    )
    problems = sum(r[k] for r in results.values() for k in PROBLEMS)
    return figures, problems


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="load time per backend and worker count")
    parser.add_argument("--rounds", type=int, default=6, help="alternating slices per worker count")
    parser.add_argument("--quick", action="store_true", help="SQLite only, 10 s per worker count")
    parser.add_argument("--backend", choices=("sqlite", "mongodb", "both"), default="both")
    args = parser.parse_args()
    seconds, rounds = (10.0, 2) if args.quick else (args.seconds, args.rounds)
    backend = "sqlite" if args.quick and args.backend == "both" else args.backend
    backends = ("sqlite", "mongodb") if backend == "both" else (backend,)
    figures: dict[str, Any] = {"load_before": round(os.getloadavg()[0], 2)}
    problems = 0
    for name in backends:
        print(
            f"{name}: workers 1 and 2, {WRITERS} writers + {READERS} readers, {seconds:g} s each in {rounds} slices",
            file=sys.stderr,
        )
        backend_figures, backend_problems = run_backend(name, seconds, rounds)
        figures.update(backend_figures)
        problems += backend_problems
    figures["scaling_2_workers"] = min(figures[f"{n}_scaling_2_workers"] for n in backends)
    figures["errors"] = sum(figures[f"{n}_w{w}_errors"] for n in backends for w in (1, 2))
    figures["problems"] = problems
    figures["load_after"] = round(os.getloadavg()[0], 2)
    print(" ".join(f"{k}={v}" for k, v in figures.items()))
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
