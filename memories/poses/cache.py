"""A small thread-safe LRU of decoded buckets, so repeated lookups in-process skip the store.

Buckets are immutable once stored (a memory is replaced as a whole, and a replaced memory gets
a new `PoseService`), so entries never need invalidating; the LRU only bounds memory.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence

from memories.series import Bucket

Ref = tuple[str, int, int]  # (kind, segment, index), as `Store.read_buckets` takes them


class BucketCache:
    def __init__(self, capacity: int = 1024):
        self.capacity = capacity
        self._items: OrderedDict[Ref, Bucket] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._items)

    def get_many(self, refs: Sequence[Ref], fetch: Callable[[list[Ref]], list[Bucket]]) -> dict[Ref, Bucket]:
        """All requested buckets; the missing ones come from ONE call of `fetch`."""
        found: dict[Ref, Bucket] = {}
        missing: list[Ref] = []
        with self._lock:
            for ref in refs:
                b = self._items.get(ref)
                if b is None:
                    if ref not in found:
                        missing.append(ref)
                else:
                    self._items.move_to_end(ref)
                    found[ref] = b
            self.hits += len(found)
        if not missing:
            return found
        missing = list(dict.fromkeys(missing))
        fetched = {(b.kind, b.segment, b.index): b for b in fetch(missing)}
        absent = [r for r in missing if r not in fetched]
        if absent:
            raise LookupError(f"the store has no bucket {absent[0]} (was the memory replaced or deleted?)")
        with self._lock:
            self.misses += len(missing)
            for ref, b in fetched.items():
                self._items[ref] = b
                self._items.move_to_end(ref)
            while len(self._items) > self.capacity:
                self._items.popitem(last=False)
        found.update(fetched)
        return found
