"""The one bounded cache of the project: a thread-safe least-recently-used map.

Every in-process cache (warm pose services, kept listings and query contexts, decoded pose
buckets, access of memory versions, computed relation views, a SPARQL worker's loaded graphs)
is an `Lru`, so each is bounded by its capacity and none is a dict that grows with what it has
seen. Entries are never invalidated in place: callers key them by what identifies a version
(a memory id with its revision), so a changed memory gets a new key and the old entry ages out.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class Lru(Generic[K, V]):
    """At most `capacity` entries; putting one more drops the least recently used.

    `get`, `put`, `get_or_build` and `discard` hold a lock; `peek` does not (one dict read,
    atomic under the GIL) and leaves recency as it is, for hot paths where a hit must cost
    nothing but the lookup (a hot entry may then be dropped and built again: time, never a
    wrong answer)."""

    def __init__(self, capacity: int):
        if capacity < 1:
            raise ValueError(f"an Lru holds at least one entry, not {capacity}")
        self.capacity = capacity
        self._items: OrderedDict[K, V] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key: object) -> bool:
        return key in self._items

    def peek(self, key: K) -> V | None:
        """The entry of `key` or None, without locking or touching recency."""
        return self._items.get(key)

    def get(self, key: K) -> V | None:
        """The entry of `key` (now the most recently used) or None."""
        with self._lock:
            value = self._items.get(key)
            if value is not None:
                self._items.move_to_end(key)
            return value

    def put(self, key: K, value: V) -> None:
        """Keep `value` under `key` as the most recently used; drop the oldest beyond capacity."""
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.capacity:
                self._items.popitem(last=False)

    def get_or_build(self, key: K, build: Callable[[], V]) -> V:
        """The entry of `key`, built by `build()` (outside the lock) and kept when missing. Two
        threads missing the same key at once may both build; the later one is kept."""
        value = self.get(key)
        if value is None:
            value = build()
            self.put(key, value)
        return value

    def discard(self, key: K) -> None:
        with self._lock:
            self._items.pop(key, None)
