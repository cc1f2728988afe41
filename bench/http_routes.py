"""HTTP benchmark: robomemory's routes against a bare FastAPI route with the identical answer.

    .venv/bin/python bench/http_routes.py [--quick] [--seconds S] [--connections C] [--profile DIR]

In one run, on one machine, under the same uvicorn (one process, loopback, no access log):

* **the service** (`service.app:create_app` on a temporary SQLite store holding one synthetic
  memory: a 5-level frame chain at 100 Hz, 2,000 force events, 400 actions of which 100 are
  put-downs), and
* **a bare app** (`bench/http_routes.py` itself, `bare_app`), twice: one FastAPI route per
  measured request, sending the very bytes the service sent (fetched from it first, with its
  media type), encoded once when the app starts as the service's answer cache keeps them, so the
  bare route does no validation or encoding the service skips; once as coroutines (`bare`: the framework's floor,
  nothing but routing, parameters and encoding, the baseline that counts) and once as plain
  functions (`bare_sync`: FastAPI runs them on its thread pool, the form of a route doing
  blocking work).

Measured by `wrk` (Debian's package; a C load generator, so the client costs the server little
CPU) with C keep-alive connections for S seconds per route, service and bare alternating, best of
two rounds each (one with --quick; the machine is shared):

* `pose`: `GET /memories/{id}/pose?frame=f04&at=T&relative_to=map` (T varies per request over
  the whole memory, so bucket lookups are real, and the bare route takes the same query string);
* `events`: `GET /memories/{id}/events?limit=100`;
* `query`: the headline `POST /query` ("where was the base at the end of each put-down?").

Each reports `<route>_per_s`, `<route>_bare_per_s` and `<route>_ratio_vs_bare` against the
async form, the honest baseline (target for the pose: >= 0.8), the same against the thread-pool
form (`<route>_bare_sync_per_s`, `<route>_ratio_vs_bare_sync`) and p50/p99 latency in ms.
`--profile DIR` also samples the service with py-spy while the pose route is under load and
prints the top entries (inclusive and self share of the samples holding the GIL) to stderr,
the collapsed stacks kept in DIR. The last line is `key=value` figures.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
# run as a script, this file's folder is first on sys.path: the repository root instead, so
# `tests.processes` imports (no bench file is named like a standard-library module)
if sys.path and Path(sys.path[0] or ".").resolve() == ROOT / "bench":
    sys.path[0] = str(ROOT)

import httpx  # noqa: E402
import numpy as np  # noqa: E402
import orjson  # noqa: E402

from tests.processes import free_port, stop_process  # noqa: E402

MEMORY = "httpbench"
T0 = 1_700_000_000.0
DEPTH = 5
TARGET_POSE_VS_BARE = 0.8
BARE_FORMS = ("sync", "async")
HEADLINE = {
    "memory": MEMORY,
    "find": {"actions": {"type": "PuttingDown", "status": "succeeded"}},
    "at": "end",
    "pose": {"frame": "f04", "relative_to": "map", "interpolation": "linear"},
}


# --------------------------------------------------------------------------- the memory
def build_memory(seconds: float, hz: float = 100.0) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A memory with a 5-deep chain f00..f04 below map, force events and a task of actions."""
    t = T0 + np.arange(int(round(hz * seconds))) / hz
    rng = np.random.default_rng(0)
    arrays: dict[str, np.ndarray] = {}
    poses = []
    for k in range(DEPTH):
        s = t - T0
        position = rng.uniform(-1, 1, 3) + 0.2 * np.sin(np.outer(s, rng.uniform(0.01, 0.5, 3)))
        angle = 0.8 * np.sin(s * rng.uniform(0.02, 0.3))
        orientation = np.column_stack([np.zeros_like(s), np.zeros_like(s), np.sin(angle / 2), np.cos(angle / 2)])
        arrays.update({f"f{k}/t": t, f"f{k}/position": position, f"f{k}/orientation": orientation})
        poses.append({"frame": f"f{k:02d}", "parent": "map" if k == 0 else f"f{k - 1:02d}", "npz": f"f{k}"})
    span = float(t[-1] - t[0])
    objects = [{"id": "hand", "type": "Hand"}, {"id": "table", "type": "KitchenTable", "supporting_surface": True}]
    objects += [{"id": f"cup{i}", "type": "Cup"} for i in range(20)]
    events = [
        {
            "id": f"e{i}",
            "type": "ContactEvent" if i % 2 == 0 else "LeavingContactEvent",
            "time": T0 + span * i / 2000,
            "objects": ["hand", f"cup{(i // 2) % 20}"],
        }
        for i in range(2000)
    ]
    kinds = ("PickingUp", "Transporting", "PuttingDown", "Navigating")
    actions = []
    for i in range(400):
        start = T0 + span * i / 400
        action = {"id": f"a{i}", "type": kinds[i % 4], "start": start, "end": start + span / 500}
        action["status"] = "failed" if i % 40 == 2 else "succeeded"
        action["participants"] = [{"object": f"cup{i % 20}", "role": "ObjectActedOn"}]
        actions.append(action)
    doc = {
        "format": "robomemory/1",
        "memory": {"id": MEMORY, "name": "http bench", "start": float(t[0]), "end": float(t[-1])},
        "objects": objects,
        "events": events,
        "actions": actions,
        "poses": poses,
    }
    return doc, arrays


def make_store(path: Path, seconds: float) -> None:
    from memories.store.sqlite import SQLiteStore
    from memories.validation import parse_memory

    doc, arrays = build_memory(seconds)
    store = SQLiteStore(path)
    try:
        store.put_memory(parse_memory(doc, arrays), {}, replace=True)
    finally:
        store.close()


# --------------------------------------------------------------------------- the bare app
def bare_app() -> Any:
    """One plain FastAPI route per measured request, sending the bytes the service sent
    (`BARE_BODIES`: a JSON file of {name: {"media_type", "body"}}, the body as the service's
    text), encoded once here, as the service's cache holds its answers encoded; the pose route
    reads its query string as the service's does, so both parse the same parameters. `BARE_FORM=async`: the routes are
    coroutines, FastAPI's fastest form (the framework's floor); `sync`: plain functions, which
    FastAPI runs on its thread pool (the form most routes, and this service's once, take)."""
    from fastapi import FastAPI, Response

    sent = orjson.loads(Path(os.environ["BARE_BODIES"]).read_bytes())
    raw = {name: (answer["body"].encode(), answer["media_type"]) for name, answer in sent.items()}
    app = FastAPI()

    def answer(name: str) -> Response:
        body, media_type = raw[name]
        return Response(content=body, media_type=media_type)

    def pose(memory_id: str, frame: str, at: float, relative_to: str | None = None) -> Response:
        return answer("pose")

    def events(memory_id: str, limit: int = 100) -> Response:
        return answer("events")

    def query(body: dict[str, Any]) -> Response:
        return answer("query")

    for path, method, handler in (
        ("/memories/{memory_id}/pose", "GET", pose),
        ("/memories/{memory_id}/events", "GET", events),
        ("/query", "POST", query),
    ):
        app.add_api_route(path, coroutine(handler) if os.environ["BARE_FORM"] == "async" else handler, methods=[method])
    return app


def coroutine(handler: Any) -> Any:
    """`handler` as an `async def` with the same signature (so FastAPI reads the same parameters)."""
    import functools

    @functools.wraps(handler)
    async def run(*args: Any, **kwargs: Any) -> Any:
        return handler(*args, **kwargs)

    return run


# --------------------------------------------------------------------------- servers
def start(target: list[str], env: dict[str, str], log: Path) -> tuple[subprocess.Popen, str]:
    port = free_port()
    cmd = [sys.executable, "-m", "uvicorn", *target, "--host", "127.0.0.1", "--port", str(port)]
    cmd += ["--log-level", "warning", "--no-access-log"]
    proc = subprocess.Popen(cmd, env={**os.environ, **env, "PYTHONPATH": str(ROOT)}, cwd=ROOT, stdout=log.open("wb"))
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"{target} exited with {proc.returncode}; see {log}")
        try:
            httpx.get(f"{base}/docs", timeout=2)
            return proc, base
        except httpx.TransportError:
            time.sleep(0.2)
    stop_process(proc)
    raise RuntimeError(f"{target} did not come up")


# --------------------------------------------------------------------------- wrk
#: a Lua script for wrk: varies `at` over the memory per request (pose), or posts a body
POSE_LUA = """
math.randomseed(7)
request = function()
  local t = {t0} + math.random() * {span}
  return wrk.format("GET", "{path}&at=" .. string.format("%.4f", t))
end
"""
POST_LUA = """
wrk.method = "POST"
wrk.body = [==[{body}]==]
wrk.headers["Content-Type"] = "application/json"
"""
_LATENCY = re.compile(r"^\s+(50|99)(?:\.000)?%\s+([\d.]+)(us|ms|s)\s*$", re.M)
_RATE = re.compile(r"^Requests/sec:\s+([\d.]+)", re.M)
_NON_2XX = re.compile(r"Non-2xx or 3xx responses:\s+(\d+)")
_UNIT = {"us": 1e-3, "ms": 1.0, "s": 1e3}


def wrk(base: str, path: str, script: str, seconds: float, connections: int, work: Path) -> dict[str, float]:
    """Requests/s and p50/p99 (ms) of one wrk run; any non-2xx answer is an error."""
    lua = work / "wrk.lua"
    lua.write_text(script)
    cmd = ["wrk", f"-t{min(2, connections)}", f"-c{connections}", f"-d{seconds:g}s", "--latency", "-s", str(lua)]
    out = subprocess.run([*cmd, base + path], capture_output=True, text=True, timeout=seconds + 60).stdout
    rate = _RATE.search(out)
    if rate is None:
        raise RuntimeError(f"wrk printed no rate:\n{out}")
    bad = _NON_2XX.search(out)
    if bad:
        raise RuntimeError(f"{bad.group(1)} non-2xx answers from {base}{path}")
    lat = {q: float(v) * _UNIT[u] for q, v, u in _LATENCY.findall(out)}
    return {"per_s": float(rate.group(1)), "p50_ms": lat.get("50", 0.0), "p99_ms": lat.get("99", 0.0)}


def routes(seconds: float) -> dict[str, tuple[str, str]]:
    """(path, wrk script) per measured route."""
    span = seconds - 0.02
    pose_path = f"/memories/{MEMORY}/pose?frame=f04&relative_to=map"
    return {
        "pose": (pose_path, POSE_LUA.format(t0=T0, span=span, path=pose_path)),
        "events": (f"/memories/{MEMORY}/events?limit=100", ""),
        "query": ("/query", POST_LUA.format(body=orjson.dumps(HEADLINE).decode())),
    }


def answers(base: str) -> dict[str, Any]:
    """The service's answers, checked: the bytes it sent (as text) and their media type, for
    the bare app to send unchanged."""
    with httpx.Client(base_url=base, timeout=60) as http:
        pose = http.get(f"/memories/{MEMORY}/pose", params={"frame": "f04", "at": T0 + 1.234, "relative_to": "map"})
        events = http.get(f"/memories/{MEMORY}/events", params={"limit": 100})
        query = http.post("/query", json=HEADLINE)
    for name, r in (("pose", pose), ("events", events), ("query", query)):
        if r.status_code != 200:
            raise RuntimeError(f"{name}: {r.status_code} {r.text[:300]}")
    if len(events.json()["items"]) != 100 or len(query.json()["rows"]) < 50:
        raise RuntimeError("the memory lacks events or put-downs")
    return {
        name: {"body": r.content.decode(), "media_type": r.headers.get("content-type", "application/json")}
        for name, r in (("pose", pose), ("events", events), ("query", query))
    }


# --------------------------------------------------------------------------- profile
def profile(pid: int, base: str, path: str, script: str, seconds: float, connections: int, out: Path) -> list[str]:
    """py-spy samples the service while wrk loads `path`: the top entries by inclusive share."""
    spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    raw = out / "pose.collapsed"
    rec = subprocess.Popen(
        [spy, "record", "--pid", str(pid), "--duration", f"{int(seconds)}", "--rate", "250", "--gil"]
        + ["--format", "raw", "--nonblocking", "--output", str(raw)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    time.sleep(0.5)
    wrk(base, path, script, seconds, connections, out)
    rec.wait(seconds + 30)
    return top_entries(raw.read_text() if raw.exists() else "")


def top_entries(collapsed: str, n: int = 15) -> list[str]:
    """Functions by the share of samples they are on the stack of (inclusive), each once per
    sample, and by self share: what a request spends its time in. The samples are of the thread
    holding the GIL (`--gil`): the one process's Python work, which is what bounds its rate."""
    inclusive: Counter[str] = Counter()
    own: Counter[str] = Counter()
    total = 0
    for line in collapsed.splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack or not count.isdigit():
            continue
        frames = [re.sub(r" \((.*?):\d+\)$", r" (\1)", f) for f in stack.split(";")]
        frames = [re.sub(r"^.*?site-packages/", "", f) for f in frames]
        total += int(count)
        for f in set(frames):
            inclusive[f] += int(count)
        own[frames[-1]] += int(count)
    if not total:
        return ["(no samples)"]
    below_root = [(f, c) for f, c in inclusive.most_common() if c < 0.9 * total]  # not the loop's own frames
    lines = [f"{100 * c / total:5.1f}% incl  {f}" for f, c in below_root[:n]]
    lines += [f"{100 * c / total:5.1f}% self  {f}" for f, c in own.most_common(n)]
    return lines


# --------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 s per run (< 60 s in all)")
    parser.add_argument("--seconds", type=float, default=10.0, help="wrk seconds per route and app")
    parser.add_argument("--connections", type=int, default=8)
    parser.add_argument("--memory-seconds", type=float, default=600.0, help="length of the memory")
    parser.add_argument("--profile", type=Path, help="sample the service with py-spy; keep the stacks here")
    parser.add_argument("--routes", default="pose,events,query", help="which routes to measure (comma-separated)")
    parser.add_argument("--rounds", type=int, default=2, help="runs per route and app; the best counts")
    args = parser.parse_args(argv)
    if args.quick:
        args.seconds, args.memory_seconds, args.rounds = 3.0, 120.0, 1
    if shutil.which("wrk") is None:
        sys.exit("bench/http_routes.py needs wrk (Debian's package; `make install` installs it)")
    started = time.perf_counter()
    figures: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="rm-http-") as tmp:
        work = Path(tmp)
        print("building the memory ...", file=sys.stderr)
        make_store(work / "store", args.memory_seconds)
        service, base = start(
            ["service.app:create_app", "--factory"],
            {"ROBOMEMORY_STORE": str(work / "store"), "ROBOMEMORY_RATE_LIMIT": "100000000"},
            work / "service.log",
        )
        bares: dict[str, tuple[subprocess.Popen, str]] = {}
        try:
            (work / "bodies.json").write_bytes(orjson.dumps(answers(base)))
            for form in BARE_FORMS:
                env = {"BARE_BODIES": str(work / "bodies.json"), "BARE_FORM": form}
                bares[form] = start(["bench.http_routes:bare_app", "--factory"], env, work / f"bare-{form}.log")
            apps = {"svc": base, **{form: url for form, (_, url) in bares.items()}}
            table = {k: v for k, v in routes(args.memory_seconds).items() if k in args.routes.split(",")}
            for path, script in table.values():  # warm every app (buckets decoded, code paths hot)
                for url in apps.values():
                    wrk(url, path, script, 1.0, args.connections, work)
            for name, (path, script) in table.items():
                best: dict[str, dict[str, float]] = {}
                for _ in range(args.rounds):
                    for who, url in apps.items():
                        got = wrk(url, path, script, args.seconds, args.connections, work)
                        if got["per_s"] > best.get(who, {"per_s": -1})["per_s"]:
                            best[who] = got
                print(
                    f"{name}: service {best['svc']['per_s']:,.0f}/s, bare async {best['async']['per_s']:,.0f}/s, "
                    f"bare thread-pool {best['sync']['per_s']:,.0f}/s",
                    file=sys.stderr,
                )
                svc = best["svc"]
                figures[f"{name}_per_s"] = svc["per_s"]
                figures[f"{name}_bare_per_s"] = best["async"]["per_s"]
                figures[f"{name}_ratio_vs_bare"] = svc["per_s"] / best["async"]["per_s"]
                figures[f"{name}_bare_sync_per_s"] = best["sync"]["per_s"]
                figures[f"{name}_ratio_vs_bare_sync"] = svc["per_s"] / best["sync"]["per_s"]
                for q in ("p50_ms", "p99_ms"):
                    figures[f"{name}_{q}"] = svc[q]
                    figures[f"{name}_bare_{q}"] = best["async"][q]
            if "pose" in table:
                figures["pose_meets_target"] = figures["pose_ratio_vs_bare"] >= TARGET_POSE_VS_BARE
            if args.profile and "pose" in table:
                args.profile.mkdir(parents=True, exist_ok=True)
                path, script = table["pose"]
                top = profile(service.pid, base, path, script, max(args.seconds, 5.0), args.connections, args.profile)
                print("py-spy, service under the pose route:\n  " + "\n  ".join(top), file=sys.stderr)
        finally:
            stop_process(service)
            for proc, _ in bares.values():
                stop_process(proc)
    figures["connections"] = args.connections
    figures["bench_s"] = time.perf_counter() - started
    print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in figures.items()), flush=True)


if __name__ == "__main__":
    main()
