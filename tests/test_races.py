"""Concurrent writes of one memory on both backends, over real HTTP: serialised, none lost,
no deleted memory coming back, conflicts answered 409 and never 500; and the store's guards
under them, across two store objects (processes): revision checks, reads of a deleted memory."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import pytest

from memories.store import open_store
from memories.store.base import ConcurrentWrite, MemoryNotFound, Store
from service.app import create_app
from service.config import Settings
from tests.browser import serving
from tests.conftest import store_url
from tests.factories import memory_doc
from tests.store_suite import make_derived, make_memory

RUNS = 6


@pytest.fixture(params=["sqlite", pytest.param("mongodb", marks=pytest.mark.mongo)])
def url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    return store_url(request, request.param, tmp_path)


@pytest.fixture()
def http(url: str) -> Iterator[httpx.Client]:
    store = open_store(url)
    try:
        with serving(create_app(Settings(), store)) as base, httpx.Client(base_url=base, timeout=120) as client:
            yield client
    finally:
        store.close()


def together(*calls: Callable[[], httpx.Response]) -> list[httpx.Response]:
    """Run the calls at the same moment (a barrier releases them), their responses in order."""
    barrier = threading.Barrier(len(calls))

    def run(call: Callable[[], httpx.Response]) -> httpx.Response:
        barrier.wait()
        return call()

    with ThreadPoolExecutor(len(calls)) as pool:
        return list(pool.map(run, calls))


def track(name: str, t0: float) -> dict[str, Any]:
    return {"object": name, "t": [t0, t0 + 1.0], "centroid": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]}


def objects_doc(memory_id: str) -> dict[str, Any]:
    doc = memory_doc(memory_id)
    doc["objects"] += [{"id": f"box{i}", "type": "Box"} for i in range(4)]
    return doc


def test_append_racing_delete_never_brings_the_memory_back(http: httpx.Client) -> None:
    for run in range(RUNS):
        mid = f"race-{run}"
        assert http.post("/memories", json=objects_doc(mid)).status_code == 201
        append, delete = together(
            lambda mid=mid: http.post(f"/memories/{mid}/geometry", json={"geometry": [track("box0", 1.0)]}),
            lambda mid=mid: http.delete(f"/memories/{mid}"),
        )
        assert append.status_code in (200, 404, 409), append.text
        assert delete.status_code in (204, 404, 409), delete.text
        if delete.status_code == 204:
            assert http.get(f"/memories/{mid}").status_code == 404, (run, append.status_code)


def test_concurrent_appends_both_survive(http: httpx.Client) -> None:
    for run in range(RUNS):
        mid = f"twice-{run}"
        assert http.post("/memories", json=objects_doc(mid)).status_code == 201
        before = len(http.get(f"/memories/{mid}/export").json()["geometry"])
        first, second = together(
            lambda mid=mid: http.post(f"/memories/{mid}/geometry", json={"geometry": [track("box1", 2.0)]}),
            lambda mid=mid: http.post(f"/memories/{mid}/geometry", json={"geometry": [track("box2", 3.0)]}),
        )
        assert first.status_code == 200 and second.status_code == 200, (first.text, second.text)
        tracks = http.get(f"/memories/{mid}/export").json()["geometry"]
        assert len(tracks) == before + 2 and {"box1", "box2"} <= {g["object"] for g in tracks}


def test_replace_racing_replace_and_delete_is_never_500(http: httpx.Client) -> None:
    for run in range(RUNS):
        mid = f"rep-{run}"
        assert http.post("/memories", json=memory_doc(mid)).status_code == 201
        doc_a, doc_b = memory_doc(mid), memory_doc(mid)
        doc_a["memory"]["name"], doc_b["memory"]["name"] = "A", "B"
        a, b = together(
            lambda doc_a=doc_a: http.post("/memories?replace=true", json=doc_a),
            lambda doc_b=doc_b: http.post("/memories?replace=true", json=doc_b),
        )
        assert a.status_code in (201, 409) and b.status_code in (201, 409), (a.text, b.text)
        assert http.get(f"/memories/{mid}").json()["name"] in ("A", "B")
        r, d = together(
            lambda doc_a=doc_a: http.post("/memories?replace=true", json=doc_a),
            lambda mid=mid: http.delete(f"/memories/{mid}"),
        )
        assert r.status_code in (201, 409) and d.status_code in (204, 404, 409), (r.text, d.text)
        state = http.get(f"/memories/{mid}").status_code
        assert state in (200, 404)
        if r.status_code == 201 and d.status_code == 204:
            assert state in (200, 404)  # whichever committed last decides; both were acknowledged in order


# ------------------------------------------------------------------ the store's guard across processes
@pytest.fixture()
def two(url: str) -> Iterator[tuple[Store, Store]]:
    a, b = open_store(url), open_store(url)
    try:
        yield a, b
    finally:
        a.close()
        b.close()


def test_read_modify_write_loses_to_a_commit_in_between(two: tuple[Store, Store]) -> None:
    mine, other = two
    mine.put_memory(make_memory("m1", 1), make_derived())
    seen = mine.revision("m1")
    other.put_memory(make_memory("m1", 2), {}, replace=True)  # another process writes meanwhile
    with pytest.raises(ConcurrentWrite):
        mine.put_memory(make_memory("m1", 3), make_derived(), replace=True, expected_revision=seen)
    with pytest.raises(ConcurrentWrite):
        mine.replace_derived("m1", make_derived(tag="v2"), expected_revision=seen)
    assert mine.header("m1")["revision"] == other.revision("m1")
    now = mine.revision("m1")
    other.delete_memory("m1")
    with pytest.raises(MemoryNotFound):  # based on a state that was deleted: it stays deleted
        mine.put_memory(make_memory("m1", 4), {}, replace=True, expected_revision=now)
    assert mine.header("m1") is None


def test_item_and_bucket_reads_of_a_deleted_memory_are_not_found(two: tuple[Store, Store]) -> None:
    mine, other = two
    mine.put_memory(make_memory("m1", 1), make_derived())
    assert mine.header("m1") is not None  # a reader checked it exists ...
    refs = [(i.kind, i.segment, 0) for i in mine.series_index("m1")]
    other.delete_memory("m1")  # ... another process deletes it ...
    for kind in ("events", "objects", "situations"):  # ... the reads say so, not `[]`
        with pytest.raises(MemoryNotFound):
            mine.items("m1", kind)
        with pytest.raises(MemoryNotFound):
            mine.items("m1", kind, types=["Nothing"], t_min=0.0, t_max=1.0)
    with pytest.raises(MemoryNotFound):
        mine.read_buckets("m1", refs)
    with pytest.raises(MemoryNotFound):
        mine.read_buckets("m1", [])
    mine.put_memory(make_memory("m2", 2), make_derived())
    assert mine.items("m2", "events", types=["Nothing"]) == []  # existing memory, nothing matching
    assert mine.read_buckets("m2", [("pose", 99, 0)]) == []


def test_a_consistent_read_is_of_one_revision_when_a_replace_strikes_between_its_reads(
    two: tuple[Store, Store],
) -> None:
    """A header and the derived items read while another process replaces the memory: all of
    the old upload or all of the new one, never the old header with the new derivations."""
    mine, other = two
    mine.put_memory(make_memory("m1", 1), make_derived(tag="v1"))
    old = (mine.header("m1"), mine.derived("m1"))
    calls = 0

    def read() -> tuple[Any, Any]:
        nonlocal calls
        head = mine.header("m1")
        if calls == 0:  # between the two reads: a replace commits
            other.put_memory(make_memory("m1", 2), make_derived(tag="v2"), replace=True)
        calls += 1
        return head, mine.derived("m1")

    got = mine.consistent("m1", read)
    new = (mine.header("m1"), mine.derived("m1"))
    assert old[0]["revision"] != new[0]["revision"] and old[1] != new[1]
    assert got in (old, new)
    memory, derived = mine.memory_and_derived("m1")
    assert derived == new[1] and memory.poses[0].t.tolist() == make_memory("m1", 2).poses[0].t.tolist()
