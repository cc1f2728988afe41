"""MongoDB multi-document transactions against the generation protocol (`memories.store.mongo`),
on the test server (SecantusDB) in replica-set mode: round trips and time per upload, and what a
writer killed mid-write leaves behind.

Both write the same documents (`base.split_memory`: header, item rows, buckets). The generation
protocol is `MongoStore.put_memory` (journal record, staged inserts, one guarded header write,
settle). The transactional writer does, in one transaction: delete the memory's items and
buckets, insert the new ones, replace the header (what a store built on transactions would do).
Round trips are counted with pymongo's command monitoring (`commitTransaction` included). The
crash check kills (os._exit) a writer in the middle of its write, then measures whether readers
see any of it and how long until the next write of the same memory commits (a transaction left
open holds its documents until the server aborts it). Last line: `key=value`.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pymongo
from pymongo import monitoring

# the repository in place of bench/ on the path: bench/http.py would shadow the standard library's http
sys.path[0] = str(Path(__file__).resolve().parents[1])
REPO = Path(sys.path[0])

from core.model import ITEM_KINDS, PoseSegment  # noqa: E402
from memories.store.base import split_memory  # noqa: E402
from memories.store.mongo import MongoStore  # noqa: E402
from tests.conftest import fresh_database_name, secantus  # noqa: E402
from tests.store_suite import make_derived, make_memory  # noqa: E402


class Count(monitoring.CommandListener):
    def __init__(self) -> None:
        self.n = 0

    def started(self, event: monitoring.CommandStartedEvent) -> None:
        self.n += 1

    def succeeded(self, event: monitoring.CommandSucceededEvent) -> None:
        pass

    def failed(self, event: monitoring.CommandFailedEvent) -> None:
        pass


def dense(memory_id: str, samples: int) -> Any:
    m = make_memory(memory_id, 3)
    t = np.arange(samples) * (10.0 / samples)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (samples, 1))
    m.poses.append(PoseSegment("wrist", "base", t, np.zeros((samples, 3)), q))
    return m


def tx_put(client: pymongo.MongoClient, memory: Any, derived: Any) -> None:
    """One memory written in one multi-document transaction (same documents as MongoStore)."""
    db = client.get_default_database()
    head, rows, buckets = split_memory(memory, derived)
    with client.start_session() as session, session.start_transaction():
        for kind in {r.kind for r in rows} | set(ITEM_KINDS):
            db[f"tx_items_{kind}"].delete_many({"memory": memory.id}, session=session)
        db["tx_buckets"].delete_many({"memory": memory.id}, session=session)
        by_kind: dict[str, list[dict[str, Any]]] = {}
        for r in rows:
            doc = {"memory": memory.id, "seq": r.seq, "id": r.id, "type": r.type, "start": r.start, "end": r.end}
            by_kind.setdefault(r.kind, []).append({**doc, "doc": r.doc})
        for kind, docs in by_kind.items():
            db[f"tx_items_{kind}"].insert_many(docs, session=session)
        records = [{"memory": memory.id, **b.to_record()} for b in buckets]
        if records:
            db["tx_buckets"].insert_many(records, session=session)
        header = {"_id": memory.id, "head": head}
        db["tx_memories"].replace_one({"_id": memory.id}, header, upsert=True, session=session)


def prepare(url: str) -> None:
    """Transactions cannot create collections on every server: make them first."""
    client: pymongo.MongoClient = pymongo.MongoClient(url)
    db = client.get_default_database()
    names = set(db.list_collection_names())
    for name in ["tx_memories", "tx_buckets", *(f"tx_items_{k}" for k in ITEM_KINDS), "tx_items_situations"]:
        if name not in names:
            db.create_collection(name)
    for kind in ("relations", "esec", "derived_motions", "activities"):
        if f"tx_items_{kind}" not in names:
            db.create_collection(f"tx_items_{kind}")
    client.close()


def best(fn: Any, repeat: int) -> float:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


KILL = """
import os, sys
sys.path.insert(0, sys.argv[3])
import pymongo
from memories import series
from tests.store_suite import make_memory, make_derived
mode, url = sys.argv[1], sys.argv[2]
real = series.Bucket.to_record
calls = [0]
def dying(self):
    calls[0] += 1
    if calls[0] > 3:
        os._exit(17)
    return real(self)
if mode == "gen":
    from memories.store.mongo import MongoStore
    store = MongoStore(url)
    series.Bucket.to_record = dying
    store.put_memory(make_memory("killed", 5), make_derived(), replace=True)
else:
    sys.path.insert(0, sys.argv[3] + "/bench")
    from mongo_transactions import tx_put
    client = pymongo.MongoClient(url)
    memory, derived = make_memory("killed", 5), make_derived()
    series.Bucket.to_record = dying  # called once the items are written inside the transaction
    tx_put(client, memory, derived)
sys.exit(3)
"""


def killed(mode: str, url: str) -> int:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-c", KILL, mode, url, str(REPO)], env=env, timeout=120).returncode


def after_kill(mode: str, url: str, wait_cap: float) -> tuple[int, float, bool]:
    """(documents of the killed write readers see, seconds until the next write commits, whether
    it committed within `wait_cap`)."""
    client: pymongo.MongoClient = pymongo.MongoClient(url)
    db = client.get_default_database()
    memory, derived = make_memory("killed", 6), make_derived(tag="v2")
    if mode == "gen":
        with MongoStore(url) as s:
            s.put_memory(make_memory("killed", 4), make_derived(), replace=True)
    else:
        tx_put(client, make_memory("killed", 4), make_derived())
    before = db["memories" if mode == "gen" else "tx_memories"].find_one({"_id": "killed"})["head"]["revision"]
    assert killed(mode, url) == 17
    head = db["memories" if mode == "gen" else "tx_memories"].find_one({"_id": "killed"})["head"]
    torn = int(head["revision"] != before)
    t0 = time.perf_counter()
    done = False
    while time.perf_counter() - t0 < wait_cap:
        try:
            if mode == "gen":
                with MongoStore(url) as s:
                    s.put_memory(memory, derived, replace=True)
            else:
                tx_put(client, memory, derived)
            done = True
            break
        except pymongo.errors.PyMongoError as exc:
            if time.perf_counter() - t0 < 1.0:
                print(f"{mode}: next write refused: {type(exc).__name__}: {str(exc)[:160]}", file=sys.stderr)
            time.sleep(0.2)
    waited = time.perf_counter() - t0
    client.close()
    return torn, waited, done


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    repeat = 2 if args.quick else 5
    samples = 60_000 if args.quick else 270_000
    wait_cap = 15.0 if args.quick else 90.0
    with secantus(Path(tempfile.mkdtemp(prefix="rm-tx-")), standalone=False) as server:
        url = server.url(fresh_database_name())
        prepare(url)
        figures: dict[str, Any] = {}
        for label, memory in (("small", make_memory("m", 1)), ("dense", dense("d", samples))):
            derived = make_derived()
            count = Count()
            store = MongoStore(url, event_listeners=[count])
            store.put_memory(memory, derived, replace=True)  # warm: indexes, first contact
            count.n = 0
            store.put_memory(memory, derived, replace=True)
            gen_trips = count.n
            gen_s = best(lambda m=memory, d=derived, s=store: s.put_memory(m, d, replace=True), repeat)
            store.close()
            tcount = Count()
            client: pymongo.MongoClient = pymongo.MongoClient(url, event_listeners=[tcount])
            tx_put(client, memory, derived)
            tcount.n = 0
            tx_put(client, memory, derived)
            tx_trips = tcount.n
            tx_s = best(lambda m=memory, d=derived, c=client: tx_put(c, m, d), repeat)
            client.close()
            figures.update(
                {
                    f"{label}_gen_round_trips": gen_trips,
                    f"{label}_tx_round_trips": tx_trips,
                    f"{label}_gen_s": round(gen_s, 4),
                    f"{label}_tx_s": round(tx_s, 4),
                    f"{label}_tx_over_gen": round(tx_s / gen_s, 3),
                }
            )
            print(label, figures, file=sys.stderr)
        for mode in ("gen", "tx"):
            torn, waited, done = after_kill(mode, url, wait_cap)
            figures[f"{mode}_killed_torn"] = torn
            figures[f"{mode}_killed_next_write_s"] = round(waited, 2)
            figures[f"{mode}_killed_next_write_ok"] = int(done)
    print(" ".join(f"{k}={v}" for k, v in figures.items()))


if __name__ == "__main__":
    main()
