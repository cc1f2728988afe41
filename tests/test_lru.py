"""One bounded cache: `core.lru.Lru` keeps at most its capacity, least recently used out, under
concurrent use too, and is the only LRU in the code (no hand-written OrderedDict caches, no
table keyed by `id()` of every store ever opened)."""

from __future__ import annotations

import gc
import re
import threading
import weakref
from pathlib import Path

import pytest

from core.lru import Lru
from memories.store import scoped
from memories.store.sqlite import SQLiteStore

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("core", "ontology", "parsers", "memories", "service")


def test_least_recently_used_goes_first() -> None:
    lru: Lru[str, int] = Lru(2)
    lru.put("a", 1)
    lru.put("b", 2)
    assert lru.get("a") == 1  # a is now the most recent
    lru.put("c", 3)
    assert "b" not in lru and lru.peek("a") == 1 and lru.peek("c") == 3 and len(lru) == 2
    assert lru.peek("a") == 1 and lru.get("b") is None
    lru.put("d", 4)  # peek left recency alone: a (used by get before c) is the oldest now
    assert "a" not in lru and set(lru._items) == {"c", "d"}
    lru.discard("c")
    lru.discard("never")
    assert len(lru) == 1


def test_get_or_build_builds_once_per_missing_key() -> None:
    lru: Lru[int, str] = Lru(4)
    built: list[int] = []

    def build(k: int) -> str:
        built.append(k)
        return f"v{k}"

    assert [lru.get_or_build(k % 3, lambda k=k: build(k % 3)) for k in range(6)] == ["v0", "v1", "v2"] * 2
    assert built == [0, 1, 2]


def test_capacity_must_hold_an_entry() -> None:
    with pytest.raises(ValueError):
        Lru(0)


def test_concurrent_use_never_exceeds_the_capacity() -> None:
    lru: Lru[tuple[int, int], int] = Lru(50)
    sizes: list[int] = []

    def work(t: int) -> None:
        for i in range(2000):
            lru.put((t, i), i)
            lru.get((t, i // 2))
            sizes.append(len(lru))

    threads = [threading.Thread(target=work, args=(t,)) for t in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert max(sizes) <= 50 and len(lru) == 50


def test_no_other_hand_written_lru_is_left() -> None:
    hand_written = re.compile(r"OrderedDict|popitem\(last=False\)|move_to_end")
    found = [
        str(p.relative_to(ROOT))
        for pkg in PACKAGES
        for p in sorted((ROOT / pkg).rglob("*.py"))
        if p != ROOT / "core" / "lru.py" and hand_written.search(p.read_text())
    ]
    assert found == []


def test_the_access_cache_goes_with_its_store(tmp_path: Path) -> None:
    """Scoped views share one bounded access cache per store, kept no longer than the store."""
    gc.collect()
    before = len(scoped._CACHES)
    store = SQLiteStore(tmp_path / "store")
    a = scoped._cache_for(store)
    assert scoped._cache_for(store) is a and a.capacity == scoped.ACCESS_CACHE
    assert len(scoped._CACHES) == before + 1
    gone = weakref.ref(store)
    store.close()
    del store, a
    gc.collect()
    assert gone() is None and len(scoped._CACHES) <= before
