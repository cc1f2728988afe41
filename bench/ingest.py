"""Ingest benchmark: pose samples/s into the embedded store, against one row per sample; ROS bag
messages/s, against reading the same bag with `rosbags` alone.

Builds a memory of N pose samples (frames × rate × duration), uploads it through the real
pipeline (validation + derivation + one atomic SQLite write of time-bucketed blobs), optionally
over HTTP as multipart `.npz`, and compares with the naive layout — one SQLite row per sample —
written in the same process. Then writes a ROS 2 MCAP bag of `/tf` messages (several transforms
each) and imports it through the pipeline (read, sort, validate, derive, store), against the
library alone iterating and deserialising every message of the same bag. Last line: `key=value`.
"""

from __future__ import annotations

import argparse
import io
import sqlite3
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import Progress

# the repository in place of bench/ on the path: bench/http.py would shadow the standard library's http
sys.path[0] = str(Path(__file__).resolve().parents[1])

from memories.store.sqlite import SQLiteStore  # noqa: E402
from memories.validation import parse_memory  # noqa: E402
from service import pipeline  # noqa: E402

console = Console(stderr=True)


def make_arrays(frames: int, hz: float, seconds: float, seed: int = 0) -> tuple[dict, dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / hz)
    poses, arrays = [], {}
    for f in range(frames):
        q = rng.normal(size=(len(t), 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        arrays[f"f{f}/t"] = t
        arrays[f"f{f}/position"] = rng.normal(size=(len(t), 3))
        arrays[f"f{f}/orientation"] = q
        poses.append({"frame": f"frame_{f}", "parent": "map" if f == 0 else f"frame_{f - 1}", "npz": f"f{f}"})
    doc = {
        "format": "robomemory/1",
        "memory": {"id": "bench", "name": "ingest bench", "start": 0.0, "end": float(seconds)},
        "objects": [{"id": "robot", "type": "Robot"}],
        "poses": poses,
    }
    return doc, arrays


def bucketed(doc: dict, arrays: dict, directory: Path) -> float:
    store = SQLiteStore(directory)
    t0 = time.perf_counter()
    pipeline.ingest(store, parse_memory(doc, arrays), replace=True)
    elapsed = time.perf_counter() - t0
    store.close()
    return elapsed


def one_row_per_sample(doc: dict, arrays: dict, directory: Path) -> float:
    """The KnowRob-style layout: a row per sample, indexed on (frame, time)."""
    conn = sqlite3.connect(directory / "rows.sqlite3", isolation_level=None)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("PRAGMA synchronous=NORMAL")
    conn.execute(
        "CREATE TABLE tf (frame TEXT, parent TEXT, t REAL, x REAL, y REAL, z REAL, qx REAL, qy REAL, qz REAL, qw REAL)"
    )
    conn.execute("CREATE INDEX tf_frame_t ON tf(frame, t)")
    t0 = time.perf_counter()
    conn.execute("BEGIN")
    for entry in doc["poses"]:
        p = entry["npz"]
        t, pos, q = arrays[f"{p}/t"], arrays[f"{p}/position"], arrays[f"{p}/orientation"]
        rows = np.column_stack([t, pos, q]).tolist()
        conn.executemany(
            "INSERT INTO tf VALUES (?,?,?,?,?,?,?,?,?,?)", ((entry["frame"], entry["parent"], *r) for r in rows)
        )
    conn.execute("COMMIT")
    elapsed = time.perf_counter() - t0
    conn.close()
    return elapsed


def over_http(doc: dict, arrays: dict, directory: Path) -> float:
    import json

    from fastapi.testclient import TestClient

    from service.app import create_app
    from service.config import Settings

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    body = buf.getvalue()
    client = TestClient(create_app(Settings(max_body=4 * len(body)), SQLiteStore(directory)))
    t0 = time.perf_counter()
    r = client.post(
        "/memories?replace=true",
        files={
            "memory": ("memory.json", json.dumps(doc), "application/json"),
            "arrays": ("poses.npz", body, "application/octet-stream"),
        },
    )
    elapsed = time.perf_counter() - t0
    assert r.status_code == 201, r.text
    return elapsed


def write_tf_bag(directory: Path, messages: int, per_message: int = 4) -> Path:
    """A ROS 2 MCAP bag: `messages` TFMessages at 100 Hz, a chain of `per_message` frames each."""
    from tests.bags import Messages, Tf, write_bag

    m = Messages(ros1=False)
    t0 = 1_700_000_000.0
    rng = np.random.default_rng(1)
    q = rng.normal(size=(messages, per_message, 4))
    q /= np.linalg.norm(q, axis=2, keepdims=True)
    xyz = rng.normal(size=(messages, per_message, 3))

    def gen():
        for k in range(messages):
            t = t0 + k * 0.01
            parents = ["map", *(f"link_{f}" for f in range(per_message - 1))]
            tfs = [Tf(t, parents[f], f"link_{f}", xyz[k, f], q[k, f]) for f in range(per_message)]
            yield "/tf", round(t * 1e9), m.tf_message(tfs)

    return write_bag(directory / "bench_tf", "ros2-mcap", gen())


#: rounds of the bag import and of its library-only baseline (--quick: 2)
ROUNDS = 3


def read_with_library(bag: Path) -> float:
    """The baseline: `rosbags` alone, every message read and deserialised."""
    from rosbags.highlevel import AnyReader

    t0 = time.perf_counter()
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
    return time.perf_counter() - t0


def import_bag(bag: Path, directory: Path) -> float:
    store = SQLiteStore(directory)
    files = {f"{bag.name}/{p.name}": p for p in bag.iterdir()}
    t0 = time.perf_counter()
    pipeline.ingest_import(store, "rosbag", files, replace=True)
    elapsed = time.perf_counter() - t0
    store.close()
    return elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="1M samples instead of 10M (≤ 60 s)")
    args = ap.parse_args()
    frames, hz = 10, 100.0
    samples = 1_000_000 if args.quick else 10_000_000
    bag_messages = 20_000 if args.quick else 300_000
    seconds = samples / (frames * hz)
    doc, arrays = make_arrays(frames, hz, seconds)
    n = sum(len(arrays[f"{e['npz']}/t"]) for e in doc["poses"])
    results = {}
    with tempfile.TemporaryDirectory() as tmp, Progress(console=console) as progress:
        task = progress.add_task(f"ingest {n:,} samples; import a bag of {bag_messages:,} messages", total=6)
        # warm-up: the first ingest imports the parsers (scipy, the ontology); time the store, not imports
        bucketed(*make_arrays(1, hz, 1.0), Path(tmp) / "warm")
        results["bucketed"] = bucketed(doc, arrays, Path(tmp) / "b")
        progress.advance(task)
        results["http"] = over_http(doc, arrays, Path(tmp) / "h")
        progress.advance(task)
        results["rows"] = one_row_per_sample(doc, arrays, Path(tmp))
        progress.advance(task)
        bag = write_tf_bag(Path(tmp), bag_messages)
        progress.advance(task)
        # interleaved rounds, the best of each: a busy machine slows single runs unevenly
        library, imports = [], []
        for k in range(2 if args.quick else ROUNDS):
            library.append(read_with_library(bag))
            imports.append(import_bag(bag, Path(tmp) / f"bag{k}"))
        results["library"], results["bag"] = min(library), min(imports)
        progress.advance(task, 2)
    rate = n / results["bucketed"]
    console.print(f"bucketed store: {rate:,.0f} samples/s ({results['bucketed']:.2f} s)")
    console.print(f"over HTTP (multipart .npz): {n / results['http']:,.0f} samples/s ({results['http']:.2f} s)")
    console.print(f"one row per sample: {n / results['rows']:,.0f} samples/s ({results['rows']:.2f} s)")
    bag_rate, lib_rate = bag_messages / results["bag"], bag_messages / results["library"]
    console.print(f"ROS bag import: {bag_rate:,.0f} messages/s; rosbags alone reading it: {lib_rate:,.0f} messages/s")
    print(
        f"samples={n} samples_per_s={rate:.0f} http_samples_per_s={n / results['http']:.0f} "
        f"row_per_sample_per_s={n / results['rows']:.0f} "
        f"ratio_vs_row_per_sample={results['rows'] / results['bucketed']:.1f} "
        f"rosbag_msgs={bag_messages} rosbag_msgs_per_s={bag_rate:.0f} rosbags_read_msgs_per_s={lib_rate:.0f} "
        f"rosbag_ratio_vs_library={bag_rate / lib_rate:.2f}"
    )


if __name__ == "__main__":
    main()
