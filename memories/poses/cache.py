"""A bounded LRU (`core.lru`) of decoded buckets, so repeated lookups in-process skip the store.

Buckets are immutable once stored (a memory is replaced as a whole, and a replaced memory gets
a new `PoseService`, whose reads are pinned to its revision), so entries never need
invalidating; the LRU only bounds memory.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from core.lru import Lru
from memories.series import Bucket
from memories.store.base import VersionGone

Ref = tuple[str, int, int]  # (kind, segment, index), as `Store.read_buckets` takes them
#: (t, flat values, row width, samples, next_t, next row or None): a bucket as zero-copy
#: memoryviews, whose indexing and `bisect` cost a fraction of numpy's per-call overhead
View = tuple[memoryview, memoryview, int, int, float | None, list[float] | None]


def view(b: Bucket) -> View:
    """The `View` of a bucket (no copy unless its arrays are not contiguous float64)."""
    t = np.ascontiguousarray(b.t, dtype=np.float64)
    values = np.ascontiguousarray(b.values, dtype=np.float64)
    nxt = None if b.next_values is None else np.asarray(b.next_values, dtype=np.float64).tolist()
    width = values.shape[1] if values.ndim == 2 else 1
    flat = values.reshape(-1)
    return memoryview(t.data), memoryview(flat.data), width, int(t.shape[0]), b.next_t, nxt


class BucketCache:
    """Decoded buckets with their `View`s, at most `capacity` of them (least recently used out)."""

    def __init__(self, capacity: int = 1024):
        self.capacity = capacity
        self._items: Lru[Ref, tuple[Bucket, View]] = Lru(capacity)
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._items)

    def peek(self, ref: Ref) -> View | None:
        """A cached bucket's `View` or None, without locking or touching recency: the single-lookup
        hot path (`Lru.peek`; recency is refreshed by `get_many` only, so hot buckets may be
        evicted and re-read, which costs time, never correctness)."""
        kept = self._items.peek(ref)
        return None if kept is None else kept[1]

    def views(self, refs: Sequence[Ref], fetch: Callable[[list[Ref]], list[Bucket]]) -> list[View]:
        """`View`s of the requested buckets, fetching the missing ones with ONE call of `fetch`."""
        found = self.get_many(refs, fetch)
        return [self.peek(r) or view(found[r]) for r in refs]

    def get_many(self, refs: Sequence[Ref], fetch: Callable[[list[Ref]], list[Bucket]]) -> dict[Ref, Bucket]:
        """All requested buckets; the missing ones come from ONE call of `fetch`."""
        found: dict[Ref, Bucket] = {}
        missing: list[Ref] = []
        for ref in refs:
            kept = self._items.get(ref)
            if kept is None:
                if ref not in found:
                    missing.append(ref)
            else:
                found[ref] = kept[0]
        self.hits += len(found)
        if not missing:
            return found
        missing = list(dict.fromkeys(missing))
        fetched = {(b.kind, b.segment, b.index): b for b in fetch(missing)}
        absent = [r for r in missing if r not in fetched]
        if absent:
            raise VersionGone(f"the store has no bucket {absent[0]} (was the memory replaced or deleted?)")
        self.misses += len(missing)
        for ref, b in fetched.items():
            self._items.put(ref, (b, view(b)))
        found.update(fetched)
        return found
