"""MongoDB backend (pymongo), selected by `ROBOMEMORY_STORE=mongodb://host:port/db`.

Layout (database from the URL path, default `robomemory`):

* `memories`: one header document per memory, `{_id: memory id, rev, gens: {kind: gen}, head}`.
  `head` is `base.memory_header(...)`; `gens` names, per item kind and for `series`, the upload
  generation whose documents are the current ones; `rev` changes with every commit.
* `items_<kind>` (one collection per item kind, so every index holds one kind only):
  `{memory, gen, seq, id, type, start, end, doc}`; indexes (memory, gen, seq) unique,
  (memory, gen, type), (memory, gen, start), (memory, gen, id).
* `buckets`: `series.Bucket.to_record()` plus `memory`, `gen` (bytes become BSON binary);
  unique index (memory, gen, kind, segment, index).
* `docs`: named side documents `{collection, name, doc, digest}`, unique index (collection, name);
  `digest` (of `doc`) guards a compare-and-set replace.
* `staging`: the write journal (below), `{_id: gen, memory, owner, process, touched, targets}`.
* `owners`: one document per open store object (a writer process), `{_id, host, pid, started,
  alive_at}`, renewed by a heartbeat thread every `heartbeat` seconds.

Atomicity without transactions. Every item and bucket document carries its memory id and the
`gen` (a fresh random id) of the write that made it, and readers only read documents whose gen is
the one the header names for that kind. A write (1) inserts a journal record listing every
(kind, gen) it may leave behind, (2) stages all its documents under the new gen with unordered
bulk inserts, (3) commits with ONE single-document write of the header (insert, or replace /
`$set` guarded by the previous `rev` and revision, so a concurrent writer loses instead of
interleaving; a visibility change moves both too, so no write commits the access it read before),
then (4) deletes the documents of every listed (kind, gen) the header does not name - the old
generation after a commit, its own staging after a failure - and drops the journal record. A
read-modify-write names the revision it read (`expected_revision`) and its commit is guarded by
it too, so a write based on a state that has since changed or been deleted never commits.

Crash recovery by owner liveness. A journal record names its writer (`process`, the `owners`
document of the store object that wrote it). `recover()` - at start-up and then on every
heartbeat of every open store - settles the records whose writer is gone: its owners document
is missing (closed), its heartbeat is older than `owner_timeout` seconds (a dead host), or it
ran on this host and its process no longer exists (pid and start time checked, so a killed
writer is cleaned up by the next heartbeat, not minutes later). Records whose lease (`touched`,
renewed between staged batches every tenth of `stale_after`, and just before the commit) is
older than `stale_after` seconds are settled as well. A write whose lease was taken over aborts
before its commit. `recover(full=True)` additionally sweeps documents no journal record names
(gen not current, or no header at all).

Readers pin a generation and check afterwards that the header still names it, re-reading when a
commit moved it meanwhile; so a reader never sees a mixture of two generations, nor the empty
or partial remains of an old one being deleted. A consistent read of several parts of one memory
(`consistent`) pins every generation at once: one header read before it, one after (its commit
id and revision unchanged: no commit came between), and none around each part.

Outages. Every call runs through `_guarded`: connection failures become `StoreUnavailable`
(a 503 upstream) after at most `serverSelectionTimeoutMS` (2 s by default, not pymongo's 30 s),
and for `down_for` seconds afterwards calls fail at once instead of each waiting again; the
heartbeat pings meanwhile and the store is back as soon as the server answers. Indexes and the
start-up recovery run on first contact, so a service started while MongoDB is down comes up
and serves 503s until it is there.

Query shapes. Bucket reads are one `find` per call: an `$or` whose branches pin memory, gen,
kind, segment and a contiguous run of bucket indexes, hinted to the bucket index (mongod then
scans exactly those bounds). Items queries are plain conjunctions on (memory, gen) and the
filters, unhinted: SecantusDB 0.7, the test server, plans them as bounded index scans, while a
hinted query there walks the whole index and decodes every document (measured: 84 ms against
1.7 ms for a 10-item memory among 3,000 items), and any `$or` is a collection scan.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import pymongo
from pymongo import ReadPreference
from pymongo.collection import Collection as MongoCollection
from pymongo.errors import ConnectionFailure, DuplicateKeyError, PyMongoError

from core.model import DERIVED_KINDS, Derived, Memory
from memories import series
from memories.store.base import (
    KINDS,
    READ_ATTEMPTS,
    Access,
    ConcurrentWrite,
    ItemRow,
    MemoryExists,
    MemoryFilter,
    MemoryNotFound,
    SeriesSnapshot,
    Store,
    StoreUnavailable,
    VersionGone,
    item_rows,
    new_revision,
    series_infos,
    split_memory,
)

log = logging.getLogger(__name__)
T = TypeVar("T")

SERIES = "series"
GEN_KINDS: tuple[str, ...] = (*KINDS, SERIES)
STALE_AFTER = 300.0  # seconds without lease renewal before a staging record counts as dead
RENEW_FRACTION = 0.1  # a staging write renews its lease after this part of `stale_after`
HEARTBEAT = 5.0  # seconds between an open store's liveness renewals (and recovery passes)
OWNER_TIMEOUT = 20.0  # seconds without a heartbeat before a writer on another host counts as gone
DOWN_FOR = 1.0  # seconds calls fail at once after the server was found unreachable
SERVER_TIMEOUT_MS = 2000  # pymongo's server selection / connect timeout unless given
BATCH_BYTES = 16 * 1024 * 1024  # staged per insert_many; the lease is renewed between batches
BATCH_DOCS = 10_000
REFS_PER_QUERY = 20_000  # keeps one bucket query document far below the 16 MiB BSON limit

ITEM_INDEXES: dict[str, list[tuple[str, int]]] = {
    "seq": [("memory", 1), ("gen", 1), ("seq", 1)],
    "type": [("memory", 1), ("gen", 1), ("type", 1)],
    "start": [("memory", 1), ("gen", 1), ("start", 1)],
    "id": [("memory", 1), ("gen", 1), ("id", 1)],
}
BUCKET_INDEX = [("memory", 1), ("gen", 1), ("kind", 1), ("segment", 1), ("index", 1)]


__all__ = ["ConcurrentWrite", "MongoStore"]


def _new_gen() -> str:
    return uuid.uuid4().hex


def _index_name(keys: list[tuple[str, int]]) -> str:
    return "_".join(f"{k}_{d}" for k, d in keys)


def _host_id() -> str:
    """This machine (hostname + boot id): pids are only comparable on the same one."""
    boot = Path("/proc/sys/kernel/random/boot_id")
    return f"{socket.gethostname()}/{boot.read_text().strip() if boot.exists() else ''}"


def _process_started(pid: int) -> float | None:
    """When process `pid` started (None: there is no such process)."""
    try:
        import psutil

        return float(psutil.Process(pid).create_time())
    except ImportError:  # without psutil: alive or not, start time unknown
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return None
        except PermissionError:
            pass
        return 0.0
    except Exception:  # noqa: BLE001 - psutil.NoSuchProcess, ZombieProcess, AccessDenied
        return None


def _guarded(method: Callable[..., T]) -> Callable[..., T]:
    """Run a store call, turning an unreachable server into `StoreUnavailable` (fast while down)."""

    @functools.wraps(method)
    def call(self: MongoStore, *args: Any, **kwargs: Any) -> T:
        self._check_up()
        try:
            self._ensure_ready()
            return method(self, *args, **kwargs)
        except ConnectionFailure as exc:
            raise self._went_down(exc) from exc

    return call


@dataclass
class _Lease:
    """One journal record this process owns: what to clean up if the write does not finish."""

    gen: str
    memory: str
    owner: str
    targets: list[tuple[str, str]]  # (kind, gen) pairs that must not survive unless current
    renewed: float = 0.0  # time.monotonic() of the last renewal


class MongoStore(Store):
    """Episodic memories in MongoDB; see the module docstring for the commit protocol."""

    name = "mongodb"

    def __init__(
        self,
        url: str,
        *,
        stale_after: float = STALE_AFTER,
        full_recovery: bool = False,
        heartbeat: float = HEARTBEAT,
        owner_timeout: float = OWNER_TIMEOUT,
        down_for: float = DOWN_FOR,
        **client_options: Any,
    ) -> None:
        """Connect, create indexes, register as a writer, settle dead writes (on first contact:
        a server down now is waited for, not fatal); `client_options` go to `MongoClient`."""
        options = {"serverSelectionTimeoutMS": SERVER_TIMEOUT_MS, "connectTimeoutMS": SERVER_TIMEOUT_MS}
        self._client: pymongo.MongoClient[dict[str, Any]] = pymongo.MongoClient(url, **{**options, **client_options})
        self._url = url
        self._db = self._client.get_default_database("robomemory")
        self._headers = self._db["memories"]
        self._buckets = self._db["buckets"]
        self._docs = self._db["docs"]
        # the write protocol's own reads (the header a commit is guarded by and a settle keeps,
        # the journal, the owners, the sweep) go to the primary whatever the URL's read
        # preference: read from a lagging secondary, a settle would delete the generation just
        # committed, or a recovery take over a live write
        primary = self._db.with_options(read_preference=ReadPreference.PRIMARY)
        self._commits = primary["memories"]
        self._staging = primary["staging"]
        self._owners = primary["owners"]
        self._stale_after, self._full_recovery = stale_after, full_recovery
        self._owner_timeout, self._down_for = owner_timeout, down_for
        self._process = _new_gen()
        self._host = _host_id()
        self._ready = False
        self._ready_lock = threading.Lock()
        self._down_until = 0.0
        self._stop = threading.Event()
        self._local = threading.local()  # per thread: the header documents `consistent` pinned
        try:
            self._check_up()
            self._ensure_ready()
        except ConnectionFailure as exc:
            self._went_down(exc)
            log.warning("MongoDB at %s is unreachable (%s); calls answer StoreUnavailable until it is back", url, exc)
        self._heart = threading.Thread(target=self._beat, args=(heartbeat,), name="mongo-heartbeat", daemon=True)
        self._heart.start()

    def lock_scope(self) -> str:
        return f"mongodb:{self._url}"

    # ------------------------------------------------------------------ liveness, outages
    def _ensure_ready(self) -> None:
        """Indexes, this writer's registration and the start-up recovery, once, on first contact."""
        if self._ready:
            return
        with self._ready_lock:
            if self._ready:
                return
            self._ensure_indexes()
            self._register()
            self.recover(self._stale_after, full=self._full_recovery)
            self._ready = True

    def _register(self) -> None:
        started = _process_started(os.getpid()) or time.time()
        doc = {"host": self._host, "pid": os.getpid(), "started": started, "alive_at": time.time()}
        self._owners.replace_one({"_id": self._process}, doc, upsert=True)

    def _check_up(self) -> None:
        if time.monotonic() < self._down_until:
            wait = self._down_until - time.monotonic()
            raise StoreUnavailable("MongoDB is unreachable", retry_after=max(wait, 0.5))

    def _went_down(self, exc: Exception) -> StoreUnavailable:
        self._down_until = time.monotonic() + self._down_for
        return StoreUnavailable(f"MongoDB is unreachable ({type(exc).__name__})", retry_after=self._down_for)

    def _beat(self, period: float) -> None:
        """Heartbeat: renew this writer's liveness and settle the journal records of dead ones;
        while the server is down, ping every `down_for` seconds so the store is back at once."""
        while not self._stop.wait(period if time.monotonic() >= self._down_until else self._down_for):
            try:
                self._client.admin.command("ping")
                self._down_until = 0.0
                self._ensure_ready()
                self._owners.update_one({"_id": self._process}, {"$set": {"alive_at": time.time()}}, upsert=True)
                self.recover(STALE_AFTER)  # a store opened with a short `stale_after` used it at start-up
            except ConnectionFailure as exc:
                self._went_down(exc)
            except Exception:  # noqa: BLE001 - the heartbeat must outlive any one failure
                log.warning("MongoDB heartbeat failed", exc_info=True)

    def _writer_gone(self, process: str | None, owners: Mapping[str, Mapping[str, Any]], now: float) -> bool:
        """Whether the writer of a journal record no longer runs (see the module docstring)."""
        if process is None or process == self._process:
            return False  # a record of an older version (lease rule only), or one of ours in flight
        owner = owners.get(process)
        if owner is None or owner.get("alive_at", 0.0) < now - self._owner_timeout:
            return True
        if owner.get("host") == self._host:
            started = _process_started(int(owner.get("pid", -1)))
            return started is None or (started > 0 and abs(started - owner.get("started", started)) > 1.0)
        return False

    # ------------------------------------------------------------------ set-up
    def _coll(self, kind: str) -> MongoCollection[dict[str, Any]]:
        """The collection holding documents of `kind` (an item kind, or `series`)."""
        if kind == SERIES:
            return self._buckets
        if kind not in KINDS:
            raise ValueError(f"unknown item kind {kind!r}")
        return self._db[f"items_{kind}"]

    def _ensure_indexes(self) -> None:
        """Idempotent: existing indexes with the same keys are left as they are."""
        for kind in KINDS:
            coll = self._coll(kind)
            for what, keys in ITEM_INDEXES.items():
                coll.create_index(keys, name=_index_name(keys), unique=what == "seq")
        self._buckets.create_index(BUCKET_INDEX, name=_index_name(BUCKET_INDEX), unique=True)
        for field in ("agent", "environment"):
            self._headers.create_index([(f"head.{field}", 1), ("head.start", 1), ("_id", 1)])
        self._headers.create_index([("head.start", 1), ("_id", 1)])
        self._docs.create_index([("collection", 1), ("name", 1)], unique=True)
        self._staging.create_index([("touched", 1)])

    # ------------------------------------------------------------- staging journal
    def _open_lease(self, memory_id: str, gen: str, targets: list[tuple[str, str]]) -> _Lease:
        lease = _Lease(gen, memory_id, _new_gen(), targets, time.monotonic())
        self._staging.insert_one(
            {
                "_id": gen,
                "memory": memory_id,
                "owner": lease.owner,
                "process": self._process,
                "touched": time.time(),
                "targets": [{"kind": k, "gen": g} for k, g in targets],
            }
        )
        return lease

    def _renew(self, lease: _Lease) -> None:
        """Extend the lease; fails when a recovering process has taken the write over."""
        res = self._staging.update_one({"_id": lease.gen, "owner": lease.owner}, {"$set": {"touched": time.time()}})
        if res.matched_count == 0:
            raise ConcurrentWrite(f"staging of {lease.memory!r} was taken over by recovery")
        lease.renewed = time.monotonic()

    def _renew_if_due(self, lease: _Lease) -> None:
        """Renew between staged batches once a part of the lease time has passed (not after every
        batch: a small upload stages a batch per item kind, a round trip each); the renewal just
        before the commit is unconditional, and checks the lease was not taken over."""
        if time.monotonic() - lease.renewed >= self._stale_after * RENEW_FRACTION:
            self._renew(lease)

    def _settle(self, lease: _Lease) -> None:
        """Delete every target generation the header does not name, then drop the journal record."""
        head = self._commits.find_one({"_id": lease.memory}, {"gens": 1})
        current = (head or {}).get("gens") or {}
        for kind, gen in lease.targets:
            if current.get(kind) != gen:
                self._coll(kind).delete_many({"memory": lease.memory, "gen": gen})
        self._staging.delete_one({"_id": lease.gen, "owner": lease.owner})

    def _write(self, lease: _Lease, stage: Callable[[_Lease], None], commit: Callable[[], None]) -> None:
        """Stage, renew, commit, settle; on failure settle what was staged and re-raise."""
        try:
            stage(lease)
            self._renew(lease)
            commit()
        except Exception:
            with contextlib.suppress(PyMongoError):  # else the journal record is left for recover()
                self._settle(lease)
            raise
        self._settle(lease)

    def recover(self, stale_after: float = STALE_AFTER, *, full: bool = False) -> int:
        """Settle journal records whose writer is gone or whose lease is older than `stale_after`
        s (and with `full`, unjournaled strays). Returns the number of journal records settled."""
        settled = 0
        now = time.time()
        records = list(self._staging.find())
        processes = {rec.get("process") for rec in records} - {None}
        owners = {o["_id"]: o for o in self._owners.find({"_id": {"$in": sorted(processes)}})} if processes else {}
        for rec in records:
            if rec["touched"] > now - stale_after and not self._writer_gone(rec.get("process"), owners, now):
                continue
            owner = _new_gen()
            claim = self._staging.update_one(
                {"_id": rec["_id"], "owner": rec["owner"], "touched": rec["touched"]},
                {"$set": {"owner": owner, "touched": time.time()}},
            )
            if claim.modified_count:
                targets = [(t["kind"], t["gen"]) for t in rec["targets"]]
                self._settle(_Lease(rec["_id"], rec["memory"], owner, targets))
                settled += 1
        if full:
            self._sweep()
        self._owners.delete_many({"alive_at": {"$lt": now - 10 * self._owner_timeout}})  # long-gone writers
        return settled

    def _sweep(self) -> None:
        """Delete (memory, gen) groups that no header names and no journal record covers.

        Order matters: documents are listed before the journal is read, so any staging document
        seen belongs to a journal record that still exists or to a write that has settled."""
        groups = {
            kind: self._gen_groups(self._coll(kind).with_options(read_preference=ReadPreference.PRIMARY))
            for kind in GEN_KINDS
        }
        journaled = {(t["kind"], t["gen"]) for rec in self._staging.find() for t in rec["targets"]}
        current = {h["_id"]: h.get("gens") or {} for h in self._commits.find({}, {"gens": 1})}
        for kind, pairs in groups.items():
            for memory_id, gen in pairs:
                if (kind, gen) not in journaled and current.get(memory_id, {}).get(kind) != gen:
                    self._coll(kind).delete_many({"memory": memory_id, "gen": gen})

    @staticmethod
    def _gen_groups(coll: MongoCollection[dict[str, Any]]) -> list[tuple[str, str]]:
        rows = coll.aggregate([{"$group": {"_id": {"memory": "$memory", "gen": "$gen"}}}])
        return [(r["_id"]["memory"], r["_id"]["gen"]) for r in rows]

    # ----------------------------------------------------------------- staging
    def _insert_batched(
        self, lease: _Lease, coll: MongoCollection[dict[str, Any]], docs: Iterable[dict[str, Any]]
    ) -> None:
        for batch in _batches(docs):
            coll.insert_many(batch, ordered=False)
            self._renew_if_due(lease)

    def _stage_items(self, lease: _Lease, rows: Sequence[ItemRow]) -> None:
        by_kind: dict[str, list[ItemRow]] = {}
        for row in rows:
            by_kind.setdefault(row.kind, []).append(row)
        for kind, kind_rows in by_kind.items():
            docs = (
                {
                    "memory": lease.memory,
                    "gen": lease.gen,
                    "seq": r.seq,
                    "id": r.id,
                    "type": r.type,
                    "start": r.start,
                    "end": r.end,
                    "doc": r.doc,
                }
                for r in kind_rows
            )
            self._insert_batched(lease, self._coll(kind), docs)

    def _stage_buckets(self, lease: _Lease, buckets: Sequence[series.Bucket]) -> None:
        docs = ({"memory": lease.memory, "gen": lease.gen, **b.to_record()} for b in buckets)
        self._insert_batched(lease, self._buckets, docs)

    # -------------------------------------------------------------- primitives
    @_guarded
    def put_memory(
        self,
        memory: Memory,
        derived: Derived,
        *,
        replace: bool = False,
        expected_revision: str | None = None,
        access: Access | None = None,
    ) -> None:
        _check_kinds(derived, DERIVED_KINDS)
        old = self._commits.find_one({"_id": memory.id}, {"rev": 1, "gens": 1, "head.revision": 1, "head.access": 1})
        _check_revision(memory.id, old, expected_revision)
        if old is not None and not replace:
            raise MemoryExists(memory.id)
        if access is None and old is not None:
            access = Access.of(old["head"])
        head, rows, buckets = split_memory(memory, derived, access=access)
        gen = _new_gen()
        old_gens = list((old or {}).get("gens", {}).items())
        lease = self._open_lease(memory.id, gen, [(k, gen) for k in GEN_KINDS] + old_gens)
        header = {"_id": memory.id, "rev": gen, "gens": dict.fromkeys(GEN_KINDS, gen), "head": head}

        def stage(lease: _Lease) -> None:
            self._stage_items(lease, rows)
            self._stage_buckets(lease, buckets)

        def commit() -> None:
            if old is None:
                try:
                    self._commits.insert_one(header)
                except DuplicateKeyError as e:
                    raise MemoryExists(memory.id) from e
            elif self._commits.replace_one(_guard(old), header).matched_count == 0:
                raise ConcurrentWrite(f"memory {memory.id!r} changed during the upload")

        self._write(lease, stage, commit)

    @_guarded
    def replace_derived(self, memory_id: str, derived: Derived, *, expected_revision: str | None = None) -> None:
        _check_kinds(derived, DERIVED_KINDS)
        old = self._commits.find_one({"_id": memory_id}, {"rev": 1, "gens": 1, "head.revision": 1})
        _check_revision(memory_id, old, expected_revision)
        if old is None:
            raise MemoryNotFound(memory_id)
        gen = _new_gen()
        kinds = list(derived)
        old_gens = [(k, old["gens"][k]) for k in kinds if k in old["gens"]]
        lease = self._open_lease(memory_id, gen, [(k, gen) for k in kinds] + old_gens)
        rows = [r for k in kinds for r in item_rows(k, derived[k])]
        update: dict[str, Any] = {"rev": gen}
        for k in kinds:
            update[f"gens.{k}"] = gen
            update[f"head.counts.{k}"] = len(derived[k])
        update["head.revision"] = new_revision()

        def commit() -> None:
            res = self._commits.update_one(_guard(old), {"$set": update})
            if res.matched_count == 0:
                raise ConcurrentWrite(f"memory {memory_id!r} changed while its derived items were replaced")

        self._write(lease, lambda lease: self._stage_items(lease, rows), commit)

    @_guarded
    def delete_memory(self, memory_id: str) -> bool:
        old = self._commits.find_one({"_id": memory_id}, {"rev": 1, "gens": 1, "head.revision": 1})
        if old is None:
            return False
        lease = self._open_lease(memory_id, _new_gen(), list(old["gens"].items()))

        def commit() -> None:
            if self._commits.delete_one(_guard(old)).deleted_count == 0:
                raise ConcurrentWrite(f"memory {memory_id!r} changed while it was deleted")

        self._write(lease, lambda lease: None, commit)
        return True

    @_guarded
    def migrate(self) -> list[str]:
        """Headers from before access existed get theirs written out (they read as public either
        way); indexes are made at every start-up."""
        done = []
        missing = {"head.access": {"$exists": False}}
        n = self._commits.update_many(missing, {"$set": {"head.access": Access().as_dict()}}).modified_count
        if n:
            done.append(f"access written into {n} memory headers")
        return done

    @_guarded
    def set_access(self, memory_id: str, access: Access) -> None:
        """A commit like any other: `rev` moves too, so a replace or append staged from the header
        read before this change fails its guarded commit (and is retried on the new access)
        instead of committing the access it read."""
        update = {"$set": {"rev": _new_gen(), "head.access": access.as_dict(), "head.revision": new_revision()}}
        if self._commits.update_one({"_id": memory_id}, update).matched_count == 0:
            raise MemoryNotFound(memory_id)

    @_guarded
    def revision(self, memory_id: str) -> str | None:
        pin = self._pin(memory_id)
        if pin is not None:
            return str(pin["head"]["revision"])
        doc = self._headers.find_one({"_id": memory_id}, {"head.revision": 1})
        return None if doc is None else doc["head"].get("revision")

    @_guarded
    def header(self, memory_id: str) -> dict[str, Any] | None:
        pin = self._pin(memory_id)
        if pin is not None:
            return dict(pin["head"])
        doc = self._headers.find_one({"_id": memory_id}, {"head": 1})
        return None if doc is None else doc["head"]

    @_guarded
    def consistent(self, memory_id: str, read: Callable[[], T]) -> T:
        """`read()` of one version with two header reads in all: the one before pins the
        generations every read of this memory inside uses (on this thread), the one after proves
        that no commit came between (commit id and revision unchanged); else read again."""
        pins = self._pins()
        if memory_id in pins:
            return read()  # inside an outer consistent read of the memory: it checks
        for _ in range(READ_ATTEMPTS):
            doc = self._headers.find_one({"_id": memory_id}, {"rev": 1, "gens": 1, "head": 1})
            if doc is None:
                raise MemoryNotFound(memory_id)
            pins[memory_id] = doc
            try:
                out = read()
            except Exception:
                # a generation deleted under the read leaves parts missing, which a reader may
                # trip over before the check: if the header moved, that is the cause
                if self._unchanged(memory_id, doc):
                    raise
                continue
            finally:
                del pins[memory_id]
            if self._unchanged(memory_id, doc):
                return out
        raise ConcurrentWrite(f"memory {memory_id!r} kept changing while it was read")

    def _unchanged(self, memory_id: str, doc: Mapping[str, Any]) -> bool:
        """Whether the header is still the pinned one (no commit since); `MemoryNotFound` if gone."""
        now = self._headers.find_one({"_id": memory_id}, {"rev": 1, "head.revision": 1})
        if now is None:
            raise MemoryNotFound(memory_id)
        return bool((now["rev"], now["head"].get("revision")) == (doc["rev"], doc["head"].get("revision")))

    def _pins(self) -> dict[str, dict[str, Any]]:
        pins: dict[str, dict[str, Any]] | None = getattr(self._local, "pins", None)
        if pins is None:
            pins = self._local.pins = {}
        return pins

    def _pin(self, memory_id: str) -> dict[str, Any] | None:
        """The header document this thread's consistent read of the memory pinned, if any."""
        return self._pins().get(memory_id)

    @_guarded
    def list_headers(self, flt: MemoryFilter, offset: int = 0, limit: int = 50) -> tuple[list[dict[str, Any]], int]:
        query = _header_query(flt)
        total = self._headers.count_documents(query)
        if limit <= 0:
            return [], total
        cur = self._headers.find(query, {"head": 1}).sort([("head.start", 1), ("_id", 1)]).skip(offset).limit(limit)
        return [d["head"] for d in cur], total

    @_guarded
    def items(
        self,
        memory_id: str,
        kind: str,
        *,
        types: Collection[str] | None = None,
        t_min: float | None = None,
        t_max: float | None = None,
        ids: Collection[str] | None = None,
    ) -> list[dict[str, Any]]:
        coll = self._coll(kind)

        def read(gen: str) -> list[dict[str, Any]]:
            query = _items_query(memory_id, gen, types, t_min, t_max, ids)
            docs = list(coll.find(query, {"seq": 1, "doc": 1}))
            docs.sort(key=lambda d: d["seq"])
            return [d["doc"] for d in docs]

        return self._pinned(memory_id, kind, read, [])

    @_guarded
    def read_buckets(self, memory_id: str, refs: Sequence[tuple[str, int, int]]) -> list[series.Bucket]:
        if not refs:
            self._current_gen(memory_id, SERIES)  # MemoryNotFound without the memory
            return []
        wanted = list(dict.fromkeys((k, int(s), int(i)) for k, s, i in refs))

        def read(gen: str) -> list[series.Bucket]:
            found = self._find_buckets(memory_id, gen, wanted)
            return [found[r] for r in wanted if r in found]

        return self._pinned(memory_id, SERIES, read, [])

    @_guarded
    def series_snapshot(self, memory_id: str, kind: str | None = None) -> SeriesSnapshot:
        """One round trip for the index (header and generations), one per bucket read after it:
        the reader is pinned to the series generation the header named, whose documents never
        change; if a later commit has deleted them, missing buckets raise VersionGone (so no
        second look at the header is needed, unlike `read_buckets`)."""
        doc = self._pin(memory_id) or self._headers.find_one({"_id": memory_id}, {"head": 1, f"gens.{SERIES}": 1})
        if doc is None:
            raise MemoryNotFound(memory_id)
        gen = (doc.get("gens") or {}).get(SERIES)

        @_guarded
        def read(self: MongoStore, refs: Sequence[tuple[str, int, int]]) -> list[series.Bucket]:
            wanted = list(dict.fromkeys((k, int(sg), int(i)) for k, sg, i in refs))
            found = self._find_buckets(memory_id, gen, wanted) if gen is not None and wanted else {}
            if len(found) < len(wanted):
                raise VersionGone(memory_id)
            return [found[r] for r in wanted]

        return SeriesSnapshot(
            memory_id, doc["head"]["revision"], series_infos(doc["head"], kind), functools.partial(read, self)
        )

    def _find_buckets(
        self, memory_id: str, gen: str, wanted: list[tuple[str, int, int]]
    ) -> dict[tuple[str, int, int], series.Bucket]:
        """The buckets of one generation by (kind, segment, index): one `find` per chunk of refs."""
        found: dict[tuple[str, int, int], series.Bucket] = {}
        for chunk in _chunks(wanted, REFS_PER_QUERY):
            query = {"$or": _bucket_branches(memory_id, gen, chunk)}
            projection = {"_id": 0, "memory": 0, "gen": 0}
            for rec in self._buckets.find(query, projection).hint(_index_name(BUCKET_INDEX)):
                b = series.Bucket.from_record(rec)
                found[(b.kind, b.segment, b.index)] = b
        return found

    def _pinned(self, memory_id: str, kind: str, read: Callable[[str], T], missing: T) -> T:
        """`read(gen)` of the generation the header names, repeated while commits move it: an
        answer is only returned if its generation was still current after it was read. A header
        gone before or after the read is `MemoryNotFound` (the remains of a deleted memory are
        never an answer); `missing` when the header names no generation of `kind`."""
        pin = self._pin(memory_id)
        if pin is not None:  # a consistent read's: it checks the header once, after all its parts
            gen = (pin.get("gens") or {}).get(kind)
            return missing if gen is None else read(gen)
        gen = self._current_gen(memory_id, kind)
        for _ in range(READ_ATTEMPTS):
            if gen is None:
                return missing
            out = read(gen)
            now = self._current_gen(memory_id, kind)
            if now == gen:
                return out
            gen = now
        raise ConcurrentWrite(f"memory {memory_id!r} kept changing while it was read")

    @_guarded
    def put_doc(
        self,
        collection: str,
        name: str,
        doc: dict[str, Any],
        *,
        replace: bool = True,
        expected: Mapping[str, Any] | None = None,
    ) -> bool:
        """Every write also stores the document's digest, so a compare-and-set (`expected`) is one
        guarded replace of a small filter, whatever the size of the document."""
        key = {"collection": collection, "name": name}
        record = {**key, "doc": doc, "digest": _digest(doc)}
        if expected is not None:
            return self._docs.replace_one(self._expected(key, expected), record).matched_count == 1
        if not replace:
            try:
                self._docs.insert_one(record)
            except DuplicateKeyError:  # the unique (collection, name) index: it exists
                return False
            return True
        try:
            self._docs.replace_one(key, record, upsert=True)
        except DuplicateKeyError:  # a concurrent upsert inserted first; now it is a plain replace
            self._docs.replace_one(key, record, upsert=True)
        return True

    def _expected(self, key: dict[str, Any], expected: Mapping[str, Any]) -> dict[str, Any]:
        """The filter matching the stored document only while it is `expected`: by digest; one
        written before digests is compared whole, then matched while it still has none (every
        write since would have added one)."""
        current = self._docs.find_one(key, {"digest": 1})
        if current is None or "digest" in current:
            return {**key, "digest": _digest(expected)}
        full = self._docs.find_one(key)
        if full is None or full.get("doc") != expected:
            return {**key, "digest": "(changed)"}
        return {**key, "digest": {"$exists": False}}

    @_guarded
    def get_doc(self, collection: str, name: str) -> dict[str, Any] | None:
        d = self._docs.find_one({"collection": collection, "name": name})
        return None if d is None else d["doc"]

    @_guarded
    def list_docs(self, collection: str) -> list[str]:
        return sorted(d["name"] for d in self._docs.find({"collection": collection}, {"name": 1}))

    @_guarded
    def delete_doc(self, collection: str, name: str) -> bool:
        return self._docs.delete_one({"collection": collection, "name": name}).deleted_count > 0

    def close(self) -> None:
        """Stop the heartbeat and deregister: journal records left by this object are now
        settled by the next recovery pass of any store."""
        self._stop.set()
        if self._heart.is_alive() and self._heart is not threading.current_thread():
            self._heart.join(5.0)
        with contextlib.suppress(PyMongoError):
            if time.monotonic() >= self._down_until:
                self._owners.delete_one({"_id": self._process})
        self._client.close()

    # ----------------------------------------------------------------- helpers
    def _current_gen(self, memory_id: str, kind: str) -> str | None:
        """The generation of `kind` the header names (None: none); `MemoryNotFound` without a header."""
        head = self._pin(memory_id) or self._headers.find_one({"_id": memory_id}, {f"gens.{kind}": 1})
        if head is None:
            raise MemoryNotFound(memory_id)
        gen: str | None = (head.get("gens") or {}).get(kind)
        return gen


def _guard(old: Mapping[str, Any]) -> dict[str, Any]:
    """The filter a commit is guarded by: the header exactly as read, commit id and revision
    both (every write of a header, `set_access` included, moves both), so a write never commits
    over a change it did not see - the access of a visibility change included."""
    return {"_id": old["_id"], "rev": old["rev"], "head.revision": (old.get("head") or {}).get("revision")}


def _digest(doc: Mapping[str, Any]) -> str:
    """A side document's content digest (canonical JSON; what BSON holds beyond JSON by repr)."""
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()


def _check_revision(memory_id: str, old: Mapping[str, Any] | None, expected: str | None) -> None:
    """Refuse a read-modify-write whose base was deleted or changed since it was read."""
    if expected is None:
        return
    if old is None:
        raise MemoryNotFound(memory_id)
    if old["head"].get("revision") != expected:
        raise ConcurrentWrite(f"memory {memory_id!r} changed since it was read")


def _check_kinds(derived: Mapping[str, Any], allowed: Collection[str]) -> None:
    bad = [k for k in derived if k not in allowed]
    if bad:
        raise ValueError(f"not derived kinds: {bad}")


def _header_query(flt: MemoryFilter) -> dict[str, Any]:
    q: dict[str, Any] = {}
    if flt.agent is not None:
        q["head.agent"] = flt.agent
    if flt.environment is not None:
        q["head.environment"] = flt.environment
    if flt.start_after is not None:
        q["head.start"] = {"$gte": flt.start_after}
    if flt.end_before is not None:
        q["head.end"] = {"$lte": flt.end_before}
    if flt.has_failures is not None:
        q["head.counts.failures"] = {"$gt": 0} if flt.has_failures else {"$lte": 0}
    if flt.readable is not None and not flt.readable.every:
        group = flt.readable.group  # a memory of no group made private is for admins only
        q["$or"] = [{"head.access.public": {"$ne": False}}, *([{"head.access.group": group}] if group else [])]
    if flt.readable is not None:
        if flt.readable.ids is not None:
            q["_id"] = {"$in": sorted(flt.readable.ids)}
    return q


def _items_query(
    memory_id: str,
    gen: str,
    types: Collection[str] | None,
    t_min: float | None,
    t_max: float | None,
    ids: Collection[str] | None,
) -> dict[str, Any]:
    """The filter, with no `$or` (an `$or` makes SecantusDB scan the collection): every index
    of an items collection begins with (memory, gen), so whichever the planner takes is bounded
    by the memory's own items."""
    q: dict[str, Any] = {"memory": memory_id, "gen": gen}
    if t_min is not None or t_max is not None:
        start: dict[str, Any] = {"$ne": None}  # items without an interval never match a time filter
        if t_max is not None:
            start["$lte"] = t_max
        q["start"] = start
        if t_min is not None:
            q["end"] = {"$not": {"$lt": t_min}}  # end >= t_min, or open (null: +inf)
    if types is not None:
        q["type"] = {"$in": list(types)}
    if ids is not None:
        q["id"] = {"$in": list(ids)}
    return q


def _bucket_branches(memory_id: str, gen: str, refs: Sequence[tuple[str, int, int]]) -> list[dict[str, Any]]:
    """One `$or` branch per contiguous run of bucket indexes of one series: exact, bounded keys."""
    by_series: dict[tuple[str, int], list[int]] = {}
    for kind, segment, index in refs:
        by_series.setdefault((kind, segment), []).append(index)
    branches = []
    for (kind, segment), indexes in by_series.items():
        for lo, hi in _runs(sorted(indexes)):
            bound: Any = lo if lo == hi else {"$gte": lo, "$lte": hi}
            branches.append({"memory": memory_id, "gen": gen, "kind": kind, "segment": segment, "index": bound})
    return branches


def _runs(values: list[int]) -> Iterator[tuple[int, int]]:
    """Sorted distinct ints -> inclusive (first, last) of each consecutive run."""
    lo = prev = values[0]
    for v in values[1:]:
        if v != prev + 1:
            yield lo, prev
            lo = v
        prev = v
    yield lo, prev


def _chunks(values: list[Any], n: int) -> Iterator[list[Any]]:
    for i in range(0, len(values), n):
        yield values[i : i + n]


def _doc_size(doc: dict[str, Any]) -> int:
    """Rough BSON size: the binary payload dominates bucket documents."""
    return 256 + sum(len(v) for v in doc.values() if isinstance(v, bytes))


def _batches(docs: Iterable[dict[str, Any]]) -> Iterator[list[dict[str, Any]]]:
    batch: list[dict[str, Any]] = []
    size = 0
    for doc in docs:
        batch.append(doc)
        size += _doc_size(doc)
        if size >= BATCH_BYTES or len(batch) >= BATCH_DOCS:
            yield batch
            batch, size = [], 0
    if batch:
        yield batch
