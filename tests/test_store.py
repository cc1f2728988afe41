"""The shared store suite on every backend, plus what only the MongoDB commit protocol needs.

Backends: SQLite in a temp directory; MongoStore on SecantusDB (a separate process, see
`conftest.secantus_server`); MongoStore on a real MongoDB when `MONGODB_TEST_URI` is set.
Every MongoDB test gets a fresh database, dropped afterwards.
"""

from __future__ import annotations

import os
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pymongo
import pytest
from bson import json_util
from pymongo import monitoring

from core.model import DERIVED_KINDS, ITEM_KINDS
from memories.store import open_store
from memories.store.base import MemoryNotFound, Store, StoreUnavailable
from memories.store.mongo import BUCKET_INDEX, ConcurrentWrite, MongoStore
from service.config import Settings
from tests.conftest import MongoServer, fresh_database_name, split_mongo_uri
from tests.store_suite import (
    Backend,
    StoreSuite,
    expected_records,
    logical_snapshot,
    make_derived,
    make_memory,
    records,
    run_killed_writer,
)

MONGO_URI_ENV = "MONGODB_TEST_URI"


# ------------------------------------------------------------------------ backends
def sqlite_raw(directory: Path) -> list[str]:
    """Every row of every database file, read through a separate read-only connection."""
    out: list[str] = []
    for path in sorted(directory.glob("*.sqlite3")):
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            out += list(conn.iterdump())
        finally:
            conn.close()
    return out


#: collections that are not data: the registry of open writers (one document per live store)
LIVENESS = ("owners",)


def mongo_raw(url: str) -> dict[str, list[str]]:
    """Every document of every non-empty data collection, as sorted canonical extended JSON."""
    client: pymongo.MongoClient = pymongo.MongoClient(url)
    try:
        db = client.get_default_database()
        out = {}
        for name in sorted(set(db.list_collection_names()) - set(LIVENESS)):
            docs = sorted(json_util.dumps(d, sort_keys=True) for d in db[name].find())
            if docs:
                out[name] = docs
        return out
    finally:
        client.close()


def sqlite_backend(directory: Path) -> Backend:
    url = f"sqlite://{directory}"
    return Backend("sqlite", url, lambda: open_store(url), lambda: open_store(url), lambda: sqlite_raw(directory))


def mongo_backend(server: MongoServer) -> Backend:
    url = server.url(fresh_database_name())
    return Backend(
        "mongodb", url, lambda: open_store(url), lambda: MongoStore(url, stale_after=0), lambda: mongo_raw(url)
    )


def drop_database(url: str) -> None:
    client: pymongo.MongoClient = pymongo.MongoClient(url)
    try:
        client.drop_database(client.get_default_database().name)
    finally:
        client.close()


def real_mongo() -> MongoServer:
    uri = os.environ.get(MONGO_URI_ENV)
    if not uri:
        pytest.skip(f"real MongoDB not configured: set {MONGO_URI_ENV}=mongodb://host:port to run the suite on it")
    return split_mongo_uri(uri)


MONGO_PARAMS = [pytest.param(p, marks=pytest.mark.mongo) for p in ("secantus", "mongodb")]


@pytest.fixture(params=["sqlite", *MONGO_PARAMS])
def backend(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Backend]:
    if request.param == "sqlite":
        yield sqlite_backend(tmp_path / "store")
        return
    server = request.getfixturevalue("secantus_server") if request.param == "secantus" else real_mongo()
    b = mongo_backend(server)
    try:
        yield b
    finally:
        drop_database(b.url)


@pytest.fixture(params=MONGO_PARAMS)
def mongo(request: pytest.FixtureRequest) -> Iterator[Backend]:
    """MongoDB-protocol backends only, for the commit protocol's own tests."""
    server = request.getfixturevalue("secantus_server") if request.param == "secantus" else real_mongo()
    b = mongo_backend(server)
    try:
        yield b
    finally:
        drop_database(b.url)


@pytest.fixture()
def store(backend: Backend) -> Iterator[Store]:
    s = backend.open()
    try:
        yield s
    finally:
        s.close()


class TestStore(StoreSuite):
    """The shared suite, once per backend."""


# --------------------------------------------------------------- open_store registry
def test_open_store_registry(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from memories.store.sqlite import SQLiteStore

    for url in (str(tmp_path / "a"), f"sqlite://{tmp_path / 'b'}"):
        with open_store(url) as s:
            assert isinstance(s, SQLiteStore) and s.name == "sqlite"
    assert (tmp_path / "a").is_dir() and (tmp_path / "b").is_dir()
    monkeypatch.delenv("ROBOMEMORY_STORE", raising=False)
    monkeypatch.setenv("ROBOMEMORY_DATA", str(tmp_path / "data"))
    with open_store(Settings().store_url()) as s:
        assert isinstance(s, SQLiteStore) and (tmp_path / "data").is_dir()
    monkeypatch.setenv("ROBOMEMORY_STORE", str(tmp_path / "env"))
    with open_store(Settings().store_url()) as s:
        assert (tmp_path / "env").is_dir()
    with pytest.raises(ValueError, match="unknown store URL scheme"):
        open_store("redis://localhost")


def test_open_store_mongodb(mongo: Backend) -> None:
    with open_store(mongo.url) as s:
        assert isinstance(s, MongoStore) and s.name == "mongodb"


# ------------------------------------------------------------ MongoDB commit protocol
def store_docs(url: str) -> dict[str, int]:
    """Document count per collection (non-empty ones)."""
    return {k: len(v) for k, v in mongo_raw(url).items()}


class Abort(BaseException):
    """Escapes `except Exception`, like a kill: the writer gets no chance to clean up."""


def test_indexes_created_at_start_up(mongo: Backend) -> None:
    with mongo.open() as s:
        assert isinstance(s, MongoStore)
    client: pymongo.MongoClient = pymongo.MongoClient(mongo.url)
    try:
        db = client.get_default_database()
        for kind in (*ITEM_KINDS, *DERIVED_KINDS):
            keys = {tuple(k for k, _ in ix["key"]) for ix in db[f"items_{kind}"].index_information().values()}
            for last in ("seq", "type", "start", "id"):
                assert ("memory", "gen", last) in keys
        bucket_keys = [tuple(ix["key"]) for ix in db["buckets"].index_information().values()]
        assert tuple(BUCKET_INDEX) in bucket_keys
    finally:
        client.close()


class CommandLog(monitoring.CommandListener):
    """Records every command a client sends."""

    def __init__(self) -> None:
        self.events: list[monitoring.CommandStartedEvent] = []

    def started(self, event: monitoring.CommandStartedEvent) -> None:
        self.events.append(event)

    def succeeded(self, event: monitoring.CommandSucceededEvent) -> None:
        pass

    def failed(self, event: monitoring.CommandFailedEvent) -> None:
        pass


def test_read_buckets_is_one_bounded_query(mongo: Backend) -> None:
    with mongo.open() as s:
        m = make_memory("m1", 1)
        s.put_memory(m, {})
        infos = s.series_index("m1")
        refs = [(i.kind, i.segment, b) for i in infos for b in range(len(i.bucket_t_first))]
    log = CommandLog()
    with MongoStore(mongo.url, event_listeners=[log]) as s:
        log.events.clear()
        got = s.read_buckets("m1", refs)
    finds = [e.command for e in log.events if e.command_name == "find" and e.command["find"] == "buckets"]
    assert len(finds) == 1
    assert records(got) == expected_records(m)
    for branch in finds[0]["filter"]["$or"]:  # every branch pins memory, gen and one series
        assert {"memory", "gen", "kind", "segment", "index"} <= set(branch)
        assert branch["memory"] == "m1"


def test_bulk_write_failing_mid_way_changes_nothing(mongo: Backend, monkeypatch: pytest.MonkeyPatch) -> None:
    with mongo.open() as s:
        s.put_memory(make_memory("m1", 2), make_derived())
        raw = mongo.raw()
        real = pymongo.collection.Collection.insert_many
        calls = [0]

        def flaky(self: Any, *args: Any, **kwargs: Any) -> Any:
            calls[0] += 1
            if calls[0] > 4:
                raise pymongo.errors.AutoReconnect("injected")
            return real(self, *args, **kwargs)

        monkeypatch.setattr(pymongo.collection.Collection, "insert_many", flaky)
        with pytest.raises(StoreUnavailable):
            s.put_memory(make_memory("m1", 3), make_derived(tag="v2"), replace=True)
        assert calls[0] == 5  # four batches were staged before the failure
        assert mongo.raw() == raw


def test_killed_before_header_write_is_cleaned_at_start_up(mongo: Backend, monkeypatch: pytest.MonkeyPatch) -> None:
    with mongo.open() as s:
        s.put_memory(make_memory("keep", 4), make_derived())
    raw = mongo.raw()
    real = pymongo.collection.Collection.insert_one

    def die_on_header(self: Any, doc: Any, *args: Any, **kwargs: Any) -> Any:
        if self.name == "memories":
            raise Abort
        return real(self, doc, *args, **kwargs)

    writer = mongo.open()
    monkeypatch.setattr(pymongo.collection.Collection, "insert_one", die_on_header)
    with pytest.raises(Abort):
        writer.put_memory(make_memory("new", 5), make_derived())
    monkeypatch.undo()
    staged = store_docs(mongo.url)
    assert staged["staging"] == 1 and staged["buckets"] > raw_count(raw, "buckets")  # staging left behind
    with mongo.open() as s:  # a start-up leaves the write of a writer that still runs alone ...
        assert s.header("new") is None and s.memory_ids() == ["keep"]
    assert store_docs(mongo.url) == staged
    writer.close()  # ... and once that writer is gone, the next start-up settles it at once
    with mongo.open():
        pass
    assert mongo.raw() == raw


def raw_count(raw: dict[str, list[str]], collection: str) -> int:
    return len(raw.get(collection, []))


def test_killed_after_commit_old_generation_is_cleaned(mongo: Backend, monkeypatch: pytest.MonkeyPatch) -> None:
    with mongo.open() as s:
        s.put_memory(make_memory("m1", 6, duration=45.0), make_derived())
        new = make_memory("m1", 7)
        real_settle = MongoStore._settle

        def die_after_commit(self: MongoStore, lease: Any) -> None:
            if self._headers.find_one({"_id": "m1", "rev": lease.gen}):
                raise Abort  # the header names the new gen: killed between commit and cleanup
            real_settle(self, lease)

        monkeypatch.setattr(MongoStore, "_settle", die_after_commit)
        with pytest.raises(Abort):
            s.put_memory(new, make_derived(tag="v2"), replace=True)
        monkeypatch.undo()
        committed = logical_snapshot(s)
    assert committed["m1"]["items"]["situations"] == make_derived(tag="v2")["situations"]
    with mongo.recover() as s:
        assert logical_snapshot(s) == committed
    with mongo.open() as s:
        s.delete_memory("m1")
    assert store_docs(mongo.url) == {}  # the old generation was gone already, nothing is left


def test_writer_whose_lease_was_taken_over_aborts(mongo: Backend, monkeypatch: pytest.MonkeyPatch) -> None:
    with mongo.open() as s:
        s.put_memory(make_memory("m1", 8), make_derived())
        raw = mongo.raw()
        real_stage = MongoStore._stage_buckets

        def stalled(self: MongoStore, lease: Any, buckets: Any) -> None:
            with MongoStore(mongo.url, stale_after=0):  # another process starts and recovers meanwhile
                pass
            real_stage(self, lease, buckets)

        monkeypatch.setattr(MongoStore, "_stage_buckets", stalled)
        with pytest.raises(ConcurrentWrite, match="taken over"):
            s.put_memory(make_memory("m1", 9), make_derived(tag="v2"), replace=True)
    assert mongo.raw() == raw


def test_concurrent_commit_loses_instead_of_interleaving(mongo: Backend, monkeypatch: pytest.MonkeyPatch) -> None:
    with mongo.open() as s, mongo.open() as other:
        s.put_memory(make_memory("m1", 10), make_derived())
        real_stage = MongoStore._stage_buckets

        def racing(self: MongoStore, lease: Any, buckets: Any) -> None:
            if self is s:
                other.replace_derived("m1", {"situations": []})
            real_stage(self, lease, buckets)

        monkeypatch.setattr(MongoStore, "_stage_buckets", racing)
        with pytest.raises(ConcurrentWrite):
            s.put_memory(make_memory("m1", 11), {}, replace=True)
        monkeypatch.undo()
        after = logical_snapshot(s)
        assert after["m1"]["items"]["situations"] == [] and after["m1"]["items"]["relations"]
        assert_only_current_generations(mongo.url)


def assert_only_current_generations(url: str) -> None:
    """No item or bucket document outside the generation its header names; no journal left."""
    client: pymongo.MongoClient = pymongo.MongoClient(url)
    try:
        db = client.get_default_database()
        gens = {h["_id"]: h["gens"] for h in db["memories"].find()}
        for kind in (*ITEM_KINDS, *DERIVED_KINDS, "series"):
            coll = db["buckets" if kind == "series" else f"items_{kind}"]
            for d in coll.find({}, {"memory": 1, "gen": 1}):
                assert gens[d["memory"]][kind] == d["gen"], (kind, d)
        assert db["staging"].count_documents({}) == 0
    finally:
        client.close()


def test_full_recovery_sweeps_unjournaled_strays(mongo: Backend) -> None:
    with mongo.open() as s:
        s.put_memory(make_memory("m1", 12), make_derived())
        raw = mongo.raw()
    client: pymongo.MongoClient = pymongo.MongoClient(mongo.url)
    try:
        db = client.get_default_database()
        stray = {"seq": 0, "id": "x", "type": "T", "start": 0.0, "end": 1.0, "doc": {}}
        strays = [{"memory": "ghost", "gen": "g0", **stray}, {"memory": "m1", "gen": "g1", **stray}]
        db["items_events"].insert_many(strays)
        db["buckets"].insert_one({"memory": "ghost", "gen": "g0", "kind": "pose", "segment": 0, "index": 0})
    finally:
        client.close()
    with mongo.open() as s:
        assert s.items("m1", "events") == make_memory("m1", 12).items("events")  # strays are never read
    assert mongo.raw() != raw
    with MongoStore(mongo.url, full_recovery=True):
        pass
    assert mongo.raw() == raw


def test_killed_delete_is_finished_by_recovery(mongo: Backend, monkeypatch: pytest.MonkeyPatch) -> None:
    with mongo.open() as s:
        s.put_memory(make_memory("keep", 13), {})
        raw = mongo.raw()
        s.put_memory(make_memory("gone", 14), make_derived())

        def killed(self: MongoStore, lease: Any) -> None:
            raise Abort

        monkeypatch.setattr(MongoStore, "_settle", killed)
        with pytest.raises(Abort):
            s.delete_memory("gone")
        monkeypatch.undo()
        assert s.header("gone") is None
        with pytest.raises(MemoryNotFound):  # the remains of a half-deleted memory are no answer
            s.items("gone", "events")
    with mongo.recover():
        pass
    assert mongo.raw() == raw


def test_dead_writer_process_is_settled_by_the_next_start_up(mongo: Backend) -> None:
    """Owner liveness, not a fixed wait: the pid of the killed writer is gone, so its journal
    record is settled by a store opened right afterwards with the default lease."""
    with mongo.open() as s:
        s.put_memory(make_memory("m1", 30), make_derived())
        raw = mongo.raw()
    assert run_killed_writer(mongo.url, "m1", 31, replace=True, after=0) == 17
    assert store_docs(mongo.url)["staging"] == 1
    with mongo.open():
        pass
    assert mongo.raw() == raw


def test_running_store_settles_a_dead_writer_on_its_heartbeat(mongo: Backend) -> None:
    with MongoStore(mongo.url, heartbeat=0.1) as s:
        s.put_memory(make_memory("m1", 32), make_derived())
        raw = mongo.raw()
        assert run_killed_writer(mongo.url, "m1", 33, replace=True, after=0) == 17
        deadline = time.monotonic() + 30
        while "staging" in store_docs(mongo.url) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert mongo.raw() == raw  # no restart needed
        assert logical_snapshot(s)["m1"]["items"]["situations"] == make_derived()["situations"]


def test_killed_process_leaves_journal_for_recovery(mongo: Backend) -> None:
    """A real os._exit right after the items were staged: the journal record outlives the process."""
    with mongo.open() as s:
        s.put_memory(make_memory("m1", 15), make_derived())
        raw = mongo.raw()
    assert run_killed_writer(mongo.url, "m1", 16, replace=True, after=0) == 17
    assert store_docs(mongo.url)["staging"] == 1
    with mongo.recover():
        pass
    assert mongo.raw() == raw


def test_dense_buckets_stay_far_below_the_document_limit(mongo: Backend) -> None:
    """270,000 poses in one 10 s window: every stored bucket document (BSON, as the server
    holds it) is under half of MongoDB's 16 MiB limit."""
    import bson
    import numpy as np

    from core.model import PoseSegment

    m = make_memory("dense", 42)
    t = np.arange(270_000) * (10.0 / 270_000)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (t.size, 1))
    m.poses.append(PoseSegment("wrist", "base", t, np.zeros((t.size, 3)), q))
    with mongo.open() as s:
        s.put_memory(m, {})
    client: pymongo.MongoClient = pymongo.MongoClient(mongo.url)
    try:
        sizes = [len(bson.encode(d)) for d in client.get_default_database()["buckets"].find({"memory": "dense"})]
    finally:
        client.close()
    assert len(sizes) >= 5 and max(sizes) < 8 * 1024 * 1024


def test_a_doc_written_before_digests_is_compared_whole(mongo: Backend) -> None:
    client: pymongo.MongoClient = pymongo.MongoClient(mongo.url)
    try:
        with mongo.open() as s:
            client.get_default_database()["docs"].insert_one({"collection": "models", "name": "old", "doc": {"v": 0}})
            assert s.put_doc("models", "old", {"v": 9}, expected={"v": 1}) is False
            assert s.get_doc("models", "old") == {"v": 0}
            assert s.put_doc("models", "old", {"v": 2}, expected={"v": 0}) is True
            assert s.put_doc("models", "old", {"v": 3}, expected={"v": 0}) is False  # now it has a digest
            assert s.get_doc("models", "old") == {"v": 2}
    finally:
        client.close()
