"""The one narrow storage interface every backend implements (cf. rdflib's `Store`).

A backend implements the primitives marked abstract; everything else has a default built on
them. Writes of a memory are atomic: after a crash a reader sees either the previous state or
the complete new one, never a mixture (each backend says how in its module docstring).
"""

from __future__ import annotations

import threading
import uuid
import zlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, TypeVar

from core.model import DERIVED_KINDS, ITEM_KINDS, Derived, Memory, item_interval
from memories import series

KINDS = ITEM_KINDS + DERIVED_KINDS
READ_ATTEMPTS = 5  # re-reads when commits keep moving a memory's revision under a reader
T = TypeVar("T")
#: header keys the store adds; they are not part of the uploaded v1 `memory` header.
STORE_ONLY_KEYS = ("format", "counts", "series", "extra", "stored_at", "revision", "access")


class StoreError(RuntimeError):
    pass


class MemoryExists(StoreError):
    """A memory with this id is stored already (re-upload with replace=True to overwrite)."""


class MemoryNotFound(StoreError, KeyError):
    pass


class VersionGone(StoreError, LookupError):
    """The stored version of a memory a reader was pinned to has been replaced or deleted since:
    read it again (its new revision, or a 404)."""


@dataclass(frozen=True)
class SeriesSnapshot:
    """A memory's series index at one revision and a reader of exactly those buckets.

    `read(refs)` answers buckets of that stored version only, or raises `VersionGone`, so a
    lookup that built its frame tree from `infos` never mixes it with the buckets of a later
    write, whichever process made that write."""

    memory_id: str
    revision: str
    infos: tuple[series.SeriesInfo, ...]
    read: Callable[[Sequence[tuple[str, int, int]]], list[series.Bucket]]


class ConcurrentWrite(StoreError):
    """Another write of this memory committed first (or took this write over): the caller's view
    of the memory is out of date. Nothing of the refused write is left behind."""


class Replaced(ConcurrentWrite):
    """A reader went on with what it had read of one version of a memory (an index, a frame
    tree) after a write replaced it: read again from the start (`reread`)."""


def reread(read: Callable[[], T], attempts: int = READ_ATTEMPTS) -> T:
    """`read()`, started again while it finds the memory `Replaced` under it (a burst of
    replaces longer than `attempts` passes `Replaced` on: a 409)."""
    for _ in range(attempts - 1):
        try:
            return read()
        except Replaced:
            continue
    return read()


class StoreUnavailable(StoreError):
    """The backend cannot be reached now; try again in `retry_after` seconds."""

    def __init__(self, detail: str, retry_after: float = 1.0):
        super().__init__(detail)
        self.retry_after = retry_after


#: striped re-entrant locks serialising the writes of one memory inside a process
_LOCK_STRIPES = [threading.RLock() for _ in range(256)]


@dataclass(frozen=True)
class Access:
    """Who may read a memory: everyone (`public`), or the tokens of its owner `group`.

    A memory stored while authentication was off has no group and is public; made private, it
    is for admins only (`scoped.Grant`)."""

    group: str | None = None
    public: bool = True

    def as_dict(self) -> dict[str, Any]:
        return {"group": self.group, "public": self.public}

    @classmethod
    def of(cls, head: Mapping[str, Any]) -> Access:
        """The access of a stored header (headers written before access existed: public)."""
        raw = head.get("access") or {}
        return cls(raw.get("group"), bool(raw.get("public", True)))


@dataclass(frozen=True)
class Readable:
    """The memories one caller may read: public ones and those of `group` (`every`: all of
    them), only `ids` if given."""

    group: str | None
    ids: frozenset[str] | None = None
    every: bool = False

    def admits(self, memory_id: str, access: Access) -> bool:
        if self.ids is not None and memory_id not in self.ids:
            return False
        return self.every or access.public or (access.group is not None and access.group == self.group)


@dataclass(frozen=True)
class MemoryFilter:
    agent: str | None = None
    environment: str | None = None
    start_after: float | None = None  # memory.start >= start_after
    end_before: float | None = None  # memory.end <= end_before
    has_failures: bool | None = None
    readable: Readable | None = None  # None: every memory


@dataclass(frozen=True)
class ItemRow:
    """What a backend persists for one narrative or derived item."""

    kind: str
    seq: int  # position in the uploaded list, so exports round-trip
    id: str | None
    type: str | None
    start: float | None
    end: float | None
    doc: dict[str, Any]


def item_rows(kind: str, items: Sequence[Mapping[str, Any]]) -> list[ItemRow]:
    rows = []
    for seq, item in enumerate(items):
        start, end = item_interval(kind, item)
        rows.append(ItemRow(kind, seq, item.get("id"), item.get("type"), start, end, dict(item)))
    return rows


def memory_header(
    memory: Memory, derived: Derived, infos: list[series.SeriesInfo], access: Access | None = None
) -> dict[str, Any]:
    """The memory's stored header: v1 `memory` fields + counts + series index + extra top-level
    keys + who may read it."""
    doc = memory.doc
    extra = {k: v for k, v in doc.items() if k not in (*ITEM_KINDS, "memory", "format")}
    counts = {k: len(doc.get(k) or []) for k in ITEM_KINDS}
    counts.update({k: len(v) for k, v in derived.items()})
    counts["failures"] = sum(len(a.get("failures") or []) for a in doc.get("actions") or [])
    counts["pose_samples"] = sum(len(p) for p in memory.poses)
    counts["geometry_samples"] = sum(len(g) for g in memory.geometry)
    return {
        **doc["memory"],
        "format": doc["format"],
        "counts": counts,
        "series": [i.as_dict() for i in infos],
        "extra": extra,
        "stored_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "revision": new_revision(),
        "access": (access or Access()).as_dict(),
    }


def read_each(memory_ids: Iterable[str], read: Callable[[str], T], *, named: bool) -> dict[str, T]:
    """`read(id)` of each memory, in order. A `named` memory (the caller asked for it) must
    exist: `MemoryNotFound`. Of an implicit selection ("every memory", listed a moment ago) one
    deleted before or while it was read is left out whole, never half-read."""
    out: dict[str, T] = {}
    for memory_id in memory_ids:
        try:
            out[memory_id] = read(memory_id)
        except MemoryNotFound:
            if named:
                raise
    return out


def new_revision() -> str:
    """Changes with every write of a memory (upload or re-derivation), for cache keys."""
    return uuid.uuid4().hex


def split_memory(
    memory: Memory,
    derived: Derived,
    bucket_seconds: float = series.BUCKET_SECONDS,
    access: Access | None = None,
) -> tuple[dict[str, Any], list[ItemRow], list[series.Bucket]]:
    """Everything a backend writes for one memory: header, item rows, series buckets."""
    pose_infos, pose_b = series.pose_buckets(memory.poses, bucket_seconds)
    geo_infos, geo_b = series.geometry_buckets(memory.geometry, bucket_seconds)
    rows = [r for kind in ITEM_KINDS for r in item_rows(kind, memory.doc.get(kind) or [])]
    rows += [r for kind, items in derived.items() for r in item_rows(kind, items)]
    return memory_header(memory, derived, pose_infos + geo_infos, access), rows, pose_b + geo_b


def series_infos(head: Mapping[str, Any], kind: str | None) -> tuple[series.SeriesInfo, ...]:
    infos = (series.SeriesInfo.from_dict(d) for d in head["series"])
    return tuple(i for i in infos if kind is None or i.kind == kind)


class Store(ABC):
    """Episodic memories, their items and their time-bucketed series."""

    #: short backend name for /health ("sqlite", "mongodb")
    name: str = "abstract"
    #: reads are local file reads of microseconds (an embedded store), so a caller on an event
    #: loop may make them in place instead of handing them to a worker thread; False where a read
    #: is a network round trip
    local_reads: bool = False

    # ------------------------------------------------------------------ primitives
    @abstractmethod
    def put_memory(
        self,
        memory: Memory,
        derived: Derived,
        *,
        replace: bool = False,
        expected_revision: str | None = None,
        access: Access | None = None,
    ) -> None:
        """Store a memory with its derived items atomically; `MemoryExists` unless replace.
        `access` None keeps a replaced memory's access (a new one is public).

        With `expected_revision` (a read-modify-write: the memory was read at that revision) the
        write commits only if the memory is still at it: `ConcurrentWrite` if another write came
        first, `MemoryNotFound` if it was deleted meanwhile (a deleted memory never comes back)."""

    @abstractmethod
    def replace_derived(self, memory_id: str, derived: Derived, *, expected_revision: str | None = None) -> None:
        """Atomically swap the given derived kinds (others stay); updates the header's counts.
        `expected_revision` as for `put_memory`."""

    @abstractmethod
    def delete_memory(self, memory_id: str) -> bool:
        """Remove a memory and everything of it; False when there was none."""

    @abstractmethod
    def set_access(self, memory_id: str, access: Access) -> None:
        """Change who may read a memory (a new revision); `MemoryNotFound` when there is none."""

    @abstractmethod
    def header(self, memory_id: str) -> dict[str, Any] | None:
        """The stored header (see `memory_header`), or None."""

    @abstractmethod
    def list_headers(self, flt: MemoryFilter, offset: int = 0, limit: int = 50) -> tuple[list[dict[str, Any]], int]:
        """Headers matching the filter ordered by start then id, and the total count."""

    @abstractmethod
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
        """Items of one kind in upload order; the optional bounds keep those whose indexed
        [start, end] intersects [t_min, t_max] (closed; an open end counts as +inf).

        `MemoryNotFound` when there is no such memory, decided in the same committed state
        the items are read from: a memory deleted after a caller checked it exists is a
        `MemoryNotFound` here, never an empty list (so a listing answers 404, not `[]`)."""

    @abstractmethod
    def read_buckets(self, memory_id: str, refs: Sequence[tuple[str, int, int]]) -> list[series.Bucket]:
        """Buckets by (kind, segment, index), in one round trip where the backend allows;
        refs naming no bucket are left out. `MemoryNotFound` as for `items`."""

    @abstractmethod
    def put_doc(
        self,
        collection: str,
        name: str,
        doc: dict[str, Any],
        *,
        replace: bool = True,
        expected: Mapping[str, Any] | None = None,
    ) -> bool:
        """Store a named side document (e.g. a trained ESEC model); True when written. Without
        `replace`, an existing one is kept and the answer is False, decided in the same atomic
        step as the write (two creators of one name: exactly one wins). With `expected` (the
        document as the caller read it) it is replaced only if it is still that one, in the same
        atomic step: False when another write came first or it is gone (compare-and-set)."""

    @abstractmethod
    def get_doc(self, collection: str, name: str) -> dict[str, Any] | None: ...

    @abstractmethod
    def list_docs(self, collection: str) -> list[str]: ...

    @abstractmethod
    def delete_doc(self, collection: str, name: str) -> bool:
        """Remove a named side document; False when there was none."""

    @abstractmethod
    def close(self) -> None: ...

    # ------------------------------------------------------- defaults on primitives
    def lock_scope(self) -> str:
        """What two store objects on the same data share (their writes serialise together)."""
        return str(id(self))

    @contextmanager
    def exclusive(self, memory_id: str) -> Iterator[None]:
        """Serialise read-modify-write sequences on one memory inside this process (re-entrant).
        Across processes the revision checks of `put_memory` / `replace_derived` keep writes safe."""
        key = f"{self.lock_scope()}\0{memory_id}".encode("utf-8", "surrogatepass")
        with _LOCK_STRIPES[zlib.crc32(key) % len(_LOCK_STRIPES)]:
            yield

    def migrate(self) -> list[str]:
        """Bring data written by an older version up to this layout, in place; the steps done."""
        return []

    @contextmanager
    def snapshot(self) -> Iterator[None]:
        """Reads inside see one committed state of the store (backends that can, do)."""
        yield

    def has_memory(self, memory_id: str) -> bool:
        return self.revision(memory_id) is not None

    def revision(self, memory_id: str) -> str | None:
        """The memory's current revision (None: no such memory); backends answer it without
        reading the whole header, so per-request cache checks stay cheap."""
        head = self.header(memory_id)
        return None if head is None else head.get("revision")

    def series_snapshot(self, memory_id: str, kind: str | None = None) -> SeriesSnapshot:
        """The memory's series index (of `kind`) now, with a reader pinned to this revision.

        This default re-reads the revision after every bucket read (two store calls); backends
        answer it in one (SQLite: one read transaction; MongoDB: the generation is pinned)."""
        head = self.header(memory_id)
        if head is None:
            raise MemoryNotFound(memory_id)
        revision = head["revision"]

        def read(refs: Sequence[tuple[str, int, int]]) -> list[series.Bucket]:
            buckets = self.read_buckets(memory_id, refs)
            if self.revision(memory_id) != revision:
                raise VersionGone(memory_id)
            return buckets

        return SeriesSnapshot(memory_id, revision, series_infos(head, kind), read)

    def memory_ids(self) -> list[str]:
        headers, _ = self.list_headers(MemoryFilter(), 0, 10**9)
        return [h["id"] for h in headers]

    def series_index(self, memory_id: str, kind: str | None = None) -> list[series.SeriesInfo]:
        head = self.header(memory_id)
        if head is None:
            raise MemoryNotFound(memory_id)
        infos = [series.SeriesInfo.from_dict(d) for d in head["series"]]
        return [i for i in infos if kind is None or i.kind == kind]

    def consistent(self, memory_id: str, read: Callable[[], T]) -> T:
        """`read()` of one revision of the memory: in one committed state where the backend has
        snapshots, and else read again while commits move the revision (a replace between two
        reads would mix two uploads). `MemoryNotFound` when there is none, before or after."""
        with self.snapshot():
            for _ in range(READ_ATTEMPTS):
                revision = self.revision(memory_id)
                if revision is None:
                    raise MemoryNotFound(memory_id)
                out = read()
                if self.revision(memory_id) == revision:
                    return out
        raise ConcurrentWrite(f"memory {memory_id!r} kept changing while it was read")

    def load_memory(self, memory_id: str) -> Memory:
        """The asserted memory as uploaded (derived items are not part of it), of one revision."""
        return self.consistent(memory_id, lambda: self._load_memory(memory_id))

    def memory_and_derived(self, memory_id: str) -> tuple[Memory, dict[str, list[dict[str, Any]]]]:
        """The asserted memory and its derived items, of one revision (exports, graphs)."""
        return self.consistent(memory_id, lambda: (self._load_memory(memory_id), self.derived(memory_id)))

    def _load_memory(self, memory_id: str) -> Memory:
        head = self.header(memory_id)
        if head is None:
            raise MemoryNotFound(memory_id)
        header = {k: v for k, v in head.items() if k not in STORE_ONLY_KEYS}
        doc: dict[str, Any] = {"format": head["format"], "memory": header}
        for kind in ITEM_KINDS:
            doc[kind] = self.items(memory_id, kind)
        doc.update(head.get("extra") or {})
        infos = self.series_index(memory_id)
        refs = [(i.kind, i.segment, b) for i in infos for b in range(len(i.bucket_t_first))]
        by_series: dict[tuple[str, int], list[series.Bucket]] = {}
        for b in self.read_buckets(memory_id, refs):
            by_series.setdefault((b.kind, b.segment), []).append(b)
        poses = [series.pose_segment(i, by_series[(i.kind, i.segment)]) for i in infos if i.kind == "pose"]
        geometry = [series.geometry_track(i, by_series[(i.kind, i.segment)]) for i in infos if i.kind == "geometry"]
        return Memory(doc=doc, poses=poses, geometry=geometry)

    def derived(self, memory_id: str) -> dict[str, list[dict[str, Any]]]:
        return {k: self.items(memory_id, k) for k in DERIVED_KINDS}

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
