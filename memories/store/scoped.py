"""One caller's view of a store: the memories it may read and write, nothing else.

`ScopedStore` wraps a `Store` for one `Grant` (what a token allows) and enforces it on every
primitive, so every reader of memories - listings, queries, analytics, SPARQL, ESEC, poses, and
any route added later that takes the store - sees only what the caller may see, without a check
of its own. A memory the caller may not read is a `Forbidden` (403 upstream), a listing leaves
it out. A memory the caller makes is private to the caller's group unless it says otherwise.

Access is read from the memory's header and kept per (memory, revision), so the check costs one
indexed revision read when the memory has not changed.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable, Collection, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any, TypeVar

from core.lru import Lru
from core.model import Derived, Memory
from memories import series
from memories.store.base import Access, MemoryFilter, MemoryNotFound, Readable, SeriesSnapshot, Store, StoreError

ACCESS_CACHE = 4096
T = TypeVar("T")


class Forbidden(StoreError):
    """The caller may not read (or write) this memory."""

    def __init__(self, memory_id: str, reason: str):
        super().__init__(f"memory {memory_id!r}: {reason}")
        self.memory_id = memory_id
        self.reason = reason


@dataclass(frozen=True)
class Grant:
    """What one caller may do: read its group's and public memories (`admin`: all), write its
    group's (and unowned) ones if `write`, touch only `ids` if given.

    A memory stored while authentication was off belongs to no group: any writer may add to
    it, but only admins change its visibility (else one group's writer could make it private
    and take it from every other group); made private, it is for admins only. A memory's group
    is the one it was made in: changing its visibility never moves it to another group."""

    group: str | None
    ids: frozenset[str] | None = None
    write: bool = False
    admin: bool = False

    def readable(self) -> Readable | None:
        if self.admin:
            return None if self.ids is None else Readable(None, self.ids, every=True)
        return Readable(self.group, self.ids)

    def read_refusal(self, memory_id: str, access: Access) -> str | None:
        if self.ids is not None and memory_id not in self.ids:
            return "outside the memories this token may use"
        if self.admin or access.public or (access.group is not None and access.group == self.group):
            return None
        return "private to another group" if access.group is not None else "private to admins (it belongs to no group)"

    def write_refusal(self, memory_id: str, access: Access | None) -> str | None:
        if not self.write:
            return "this token may only read"
        if self.ids is not None and memory_id not in self.ids:
            return "outside the memories this token may use"
        if access is None or self.admin or access.group is None or access.group == self.group:
            return None
        return "owned by another group"

    def visibility_refusal(self, memory_id: str, stored: Access, public: bool) -> str | None:
        """Why this caller may not make a memory it may write `public` or private (None: it may)."""
        if public == stored.public or self.admin or stored.group is not None:
            return None
        return "it was stored while authentication was off and belongs to no group: only admins change its visibility"


#: (memory id, revision) -> Access, one bounded LRU per store, shared by the scoped views of that
#: store and gone with it (weakly keyed: no table of every store ever opened)
_CACHES: weakref.WeakKeyDictionary[Store, Lru[tuple[str, str], Access]] = weakref.WeakKeyDictionary()
_CACHES_LOCK = threading.Lock()


def _cache_for(store: Store) -> Lru[tuple[str, str], Access]:
    with _CACHES_LOCK:
        cache = _CACHES.get(store)
        if cache is None:
            cache = _CACHES[store] = Lru(ACCESS_CACHE)
        return cache


class ScopedStore(Store):
    """`inner` as `grant` allows it (see the module docstring)."""

    def __init__(self, inner: Store, grant: Grant):
        self.inner = inner
        self.grant = grant
        self.name = inner.name
        self.local_reads = inner.local_reads
        self._access = _cache_for(inner)

    # ------------------------------------------------------------------ checks
    def _stored(self, memory_id: str) -> tuple[str, Access] | None:
        """The memory's revision and access (None: no such memory), the access from the cache
        while that revision holds."""
        revision = self.inner.revision(memory_id)
        if revision is None:
            return None
        cached = self._access.get((memory_id, revision))
        if cached is not None:
            return revision, cached
        head = self.inner.header(memory_id)
        if head is None:
            return None
        access = Access.of(head)
        revision = head.get("revision") or revision
        self._access.put((memory_id, revision), access)
        return revision, access

    def _stored_access(self, memory_id: str) -> Access | None:
        stored = self._stored(memory_id)
        return None if stored is None else stored[1]

    def _read_revision(self, memory_id: str) -> str | None:
        """The memory's revision when the caller may read it, None when there is none; else
        Forbidden (outside the token's memories whether it exists or not: a scope does not
        reveal ids)."""
        if self.grant.ids is not None and memory_id not in self.grant.ids:
            raise Forbidden(memory_id, "outside the memories this token may use")
        stored = self._stored(memory_id)
        if stored is None:
            return None
        why = self.grant.read_refusal(memory_id, stored[1])
        if why:
            raise Forbidden(memory_id, why)
        return stored[0]

    def _readable(self, memory_id: str) -> bool:
        """True when the caller may read the memory, False when there is none; else Forbidden."""
        return self._read_revision(memory_id) is not None

    def _writable(self, memory_id: str) -> Access | None:
        """The stored access of a memory the caller may write (None: a new one); else Forbidden."""
        access = self._stored_access(memory_id)
        if access is not None:
            why = self.grant.read_refusal(memory_id, access)
            if why:
                raise Forbidden(memory_id, why)
        why = self.grant.write_refusal(memory_id, access)
        if why:
            raise Forbidden(memory_id, why)
        return access

    # ------------------------------------------------------------------ reads
    def revision(self, memory_id: str) -> str | None:
        return self._read_revision(memory_id)

    def header(self, memory_id: str) -> dict[str, Any] | None:
        return self.inner.header(memory_id) if self._readable(memory_id) else None

    def list_headers(self, flt: MemoryFilter, offset: int = 0, limit: int = 50) -> tuple[list[dict[str, Any]], int]:
        readable = self.grant.readable()
        return self.inner.list_headers(replace(flt, readable=readable) if readable else flt, offset, limit)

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
        if not self._readable(memory_id):
            raise MemoryNotFound(memory_id)
        return self.inner.items(memory_id, kind, types=types, t_min=t_min, t_max=t_max, ids=ids)

    def read_buckets(self, memory_id: str, refs: Sequence[tuple[str, int, int]]) -> list[series.Bucket]:
        if not self._readable(memory_id):
            raise MemoryNotFound(memory_id)
        return self.inner.read_buckets(memory_id, refs)

    def load_memory(self, memory_id: str) -> Memory:
        if not self._readable(memory_id):
            raise MemoryNotFound(memory_id)
        return self.inner.load_memory(memory_id)

    def memory_and_derived(self, memory_id: str) -> tuple[Memory, dict[str, list[dict[str, Any]]]]:
        if not self._readable(memory_id):
            raise MemoryNotFound(memory_id)
        return self.inner.memory_and_derived(memory_id)

    def consistent(self, memory_id: str, read: Callable[[], T]) -> T:
        """The backend's own consistent read (MongoDB pins the memory's generations once for all
        its parts); every read inside still goes through this view's checks. A memory outside
        the token's ones is refused first, whether it exists or not (no 404 reveals an id)."""
        if self.grant.ids is not None and memory_id not in self.grant.ids:
            raise Forbidden(memory_id, "outside the memories this token may use")
        return self.inner.consistent(memory_id, read)

    def series_index(self, memory_id: str, kind: str | None = None) -> list[series.SeriesInfo]:
        if not self._readable(memory_id):
            raise MemoryNotFound(memory_id)
        return self.inner.series_index(memory_id, kind)

    def series_snapshot(self, memory_id: str, kind: str | None = None) -> SeriesSnapshot:
        """The backend's own pinned reader (one round trip on MongoDB), once access is checked."""
        if not self._readable(memory_id):
            raise MemoryNotFound(memory_id)
        return self.inner.series_snapshot(memory_id, kind)

    # ------------------------------------------------------------------ writes
    def put_memory(
        self,
        memory: Memory,
        derived: Derived,
        *,
        replace: bool = False,
        expected_revision: str | None = None,
        access: Access | None = None,
    ) -> None:
        stored = self._writable(memory.id)
        if access is None and stored is None:
            access = Access(self.grant.group, public=False)  # new memories are private to the group
        if access is not None and stored is not None:  # a replace naming a visibility
            access = self._new_access(memory.id, stored, access.public)
        self.inner.put_memory(memory, derived, replace=replace, expected_revision=expected_revision, access=access)

    def replace_derived(self, memory_id: str, derived: Derived, *, expected_revision: str | None = None) -> None:
        if self._stored_access(memory_id) is None:
            raise MemoryNotFound(memory_id)
        self._writable(memory_id)
        self.inner.replace_derived(memory_id, derived, expected_revision=expected_revision)

    def delete_memory(self, memory_id: str) -> bool:
        if self._stored_access(memory_id) is None:
            return False
        self._writable(memory_id)
        return self.inner.delete_memory(memory_id)

    def set_access(self, memory_id: str, access: Access) -> None:
        """Only `access.public` is the caller's to choose: the memory stays in its group."""
        if self._stored_access(memory_id) is None:
            raise MemoryNotFound(memory_id)
        stored = self._writable(memory_id)
        assert stored is not None
        self.inner.set_access(memory_id, self._new_access(memory_id, stored, access.public))

    def _new_access(self, memory_id: str, stored: Access, public: bool) -> Access:
        why = self.grant.visibility_refusal(memory_id, stored, public)
        if why:
            raise Forbidden(memory_id, why)
        return Access(stored.group, public)

    # ------------------------------------------------------------------ side documents, plumbing
    def put_doc(
        self,
        collection: str,
        name: str,
        doc: dict[str, Any],
        *,
        replace: bool = True,
        expected: Mapping[str, Any] | None = None,
    ) -> bool:
        return self.inner.put_doc(collection, name, doc, replace=replace, expected=expected)

    def get_doc(self, collection: str, name: str) -> dict[str, Any] | None:
        return self.inner.get_doc(collection, name)

    def list_docs(self, collection: str) -> list[str]:
        return self.inner.list_docs(collection)

    def delete_doc(self, collection: str, name: str) -> bool:
        return self.inner.delete_doc(collection, name)

    def lock_scope(self) -> str:
        return self.inner.lock_scope()

    @contextmanager
    def exclusive(self, memory_id: str) -> Iterator[None]:
        with self.inner.exclusive(memory_id):
            yield

    @contextmanager
    def snapshot(self) -> Iterator[None]:
        with self.inner.snapshot():
            yield

    def close(self) -> None:
        """The view owns nothing; the inner store is closed by whoever opened it."""
