"""Reads and writes losing a race with a delete, on both backends: a read of a memory deleted
while it was being answered is the whole memory as it was, or a 404, never an empty or partial
200; a write followed by a delete answers the write or a 404, never a 500, and the memory stays
deleted.

The race is made deterministic: the app's store is instrumented so that the memory is deleted
(by another store object on the same data, as another server process would) right after the
request's first read of it, i.e. between a route's existence check and its item reads, or
right after its write. Every GET route with a `{memory_id}` is enumerated from the app (a route
added later is covered; one with required parameters needs an entry in `PARAMS`), plus the
reads that name a memory in the query string or the body; every write route with a
`{memory_id}` must be listed in `WRITE_ROUTES`.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from memories import tokens
from memories.store import open_store
from memories.store.base import Store
from parsers.spatial.scenes import generate
from service import pipeline
from service.app import create_app
from service.auth import api_routes
from service.config import Settings
from tests.conftest import store_url
from tests.factories import memory_doc, pose_entry
from tests.test_api_esec import demo_doc

#: required query parameters of memory routes (GET path template -> query string)
PARAMS = {
    "/memories/{memory_id}/agreement": "annotation=GraspingSomething&derived=Grasping",
    "/memories/{memory_id}/pose": "frame=r_gripper&at=5",
    "/memories/{memory_id}/trajectory": "frame=r_gripper",
}
#: reads that name the memory elsewhere than in the path: (method, url, JSON body)
NAMED = [
    ("POST", "/query", {"memory": "{m}", "find": {"events": {}}}),
    ("POST", "/query", {"memory": "{m}", "find": {"actions": {}}, "at": "end", "pose": {"frame": "r_gripper"}}),
    ("POST", "/query", {"memory": "{m}", "find": {"actions": {}}, "trajectory": {"frame": "r_gripper"}}),
    ("POST", "/sparql", {"memory": "{m}", "query": "SELECT ?s WHERE { ?s ?p ?o } LIMIT 5"}),
    ("GET", "/analytics/errors?memory={m}", None),
    ("GET", "/analytics/reasoning?memory={m}", None),
    ("GET", "/analytics/summary?memory={m}", None),
    ("GET", "/agreement?memories={m}&annotation=GraspingSomething&derived=Grasping", None),
]


def route_ids(routes: list[tuple[str, str, Any]]) -> list[str]:
    return [f"{method}-" + re.sub(r"\W+", "-", url).strip("-") for method, url, _ in routes]


READS = ("header", "revision", "items", "read_buckets", "list_headers")
WRITES = ("put_memory", "replace_derived", "set_access")


@dataclass
class DeleteAfter:
    """Instruments a store object: after the `after`-th call of one of `on` (reads, or writes)
    concerning `armed` returns, that memory is deleted through `other` (another store object
    on the same data, as another server process would)."""

    store: Store
    other: Store
    armed: str | None = None
    after: int = 1  # fire after this many calls concerning `armed`
    on: tuple[str, ...] = READS
    fired: list[str] = field(default_factory=list)
    #: what strikes instead of the delete (e.g. a replace upload through `other`)
    strike: Callable[[Store, str], Any] | None = None

    def arm(
        self,
        memory_id: str,
        after: int = 1,
        on: tuple[str, ...] = READS,
        strike: Callable[[Store, str], Any] | None = None,
    ) -> None:
        self.armed, self.after, self.on, self.strike = memory_id, after, on, strike

    def __post_init__(self) -> None:
        for name in READS + WRITES:
            setattr(self.store, name, self._hooked(name, getattr(self.store, name)))

    def _hooked(self, name: str, call_through: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(call_through)
        def call(*args: Any, **kwargs: Any) -> Any:
            out = call_through(*args, **kwargs)
            target = self.armed
            concerns = not args or args[0] == target or getattr(args[0], "id", None) == target
            if target is not None and name in self.on and (concerns or not isinstance(args[0], str)):
                self.after -= 1
            if target is not None and self.after == 0:
                self.armed = None
                if self.strike is None:
                    assert self.other.delete_memory(target)
                else:
                    self.strike(self.other, target)
                self.fired.append(target)
            return out

        return call


@dataclass(frozen=True)
class Race:
    """Where the delete strikes: the backend, whether a token's scoped view reads (`tokens`),
    and after which read of the memory (1: right after the route's existence check; 2: after
    the first item read, or with a token after the view's access check)."""

    backend: str
    auth: str
    after: int


RACES = [
    Race("sqlite", "open", 1),
    Race("sqlite", "open", 2),
    Race("sqlite", "tokens", 2),  # the scoped view is the same over every backend
    pytest.param(Race("mongodb", "open", 1), marks=pytest.mark.mongo),
    pytest.param(Race("mongodb", "open", 2), marks=pytest.mark.mongo),
]


@dataclass
class Racing:
    c: TestClient
    race: DeleteAfter
    after: int


#: a delete after a write does not count reads: one race per backend and auth mode
WRITE_RACES = [RACES[0], RACES[2], RACES[3]]


def race_id(race: Race) -> str:
    return f"{race.backend}-{race.auth}-after{race.after}"


@pytest.fixture(params=RACES, ids=race_id)
def racing(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Racing]:
    yield from instrumented_client(request, tmp_path)


@pytest.fixture(params=WRITE_RACES, ids=race_id)
def writing(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Racing]:
    yield from instrumented_client(request, tmp_path)


def instrumented_client(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Racing]:
    """A client on an instrumented store; with `tokens`, a writer token of the memory's group
    (so reads go through the caller's scoped view)."""
    spec: Race = request.param
    url = store_url(request, spec.backend, tmp_path)
    store, other = open_store(url), open_store(url)
    race = DeleteAfter(store, other)
    headers = {}
    if spec.auth == "tokens":
        _, secret = tokens.create(other, "writer", group="lab")
        headers = {"Authorization": f"Bearer {secret}"}
    try:
        with TestClient(create_app(Settings(), store), headers=headers) as c:
            yield Racing(c, race, spec.after)
    finally:
        store.close()
        other.close()


def memory_reads(app: Any) -> list[str]:
    """Every GET route template with a `{memory_id}` (the UI page shell included)."""
    return sorted({r.path_format for r in api_routes(app) if "GET" in r.methods and "{memory_id}" in r.path_format})


def read_url(template: str, memory_id: str) -> str:
    path = template.replace("{memory_id}", memory_id)
    query = PARAMS.get(template)
    return f"{path}?{query}" if query else path


def raced(
    c: TestClient,
    race: DeleteAfter,
    mid: str,
    method: str,
    url: str,
    body: Any,
    after: int = 1,
    doc: dict[str, Any] | None = None,
) -> Any:
    """Upload `mid` (`doc`, else the factory's), read once (the baseline), then read while it
    is deleted after the request's `after`-th read of it (1: right after the existence check;
    2: after the caller's access check or the first item read)."""
    assert c.post("/memories", json=doc or memory_doc(mid)).status_code == 201
    baseline = c.request(method, url, json=body)
    assert baseline.status_code == 200, f"{method} {url}: {baseline.status_code} {baseline.text[:300]} (add to PARAMS?)"
    race.arm(mid, after)
    r = c.request(method, url, json=body)
    if not race.fired:  # read fewer times than `after` (or, a page shell with auth on, not at all)
        assert after > 1 or url.startswith("/ui/"), f"{method} {url} never read memory {mid}"
        assert r.status_code == 200 and r.content == baseline.content, (method, url, r.status_code, r.text[:300])
        race.armed = None
        assert race.other.delete_memory(mid)
        return r
    assert race.fired == [mid]
    race.fired.clear()
    if r.status_code == 404:
        assert r.json()["errors"], r.text
    else:  # the read came first: the memory as it was, whole
        assert r.status_code == 200 and r.content == baseline.content, (method, url, r.status_code, r.text[:300])
    return r


def fill(value: Any, mid: str) -> Any:
    if isinstance(value, str):
        return value.replace("{m}", mid)
    if isinstance(value, dict):
        return {k: fill(v, mid) for k, v in value.items()}
    return value


def test_every_memory_read_is_whole_or_404(racing: Racing) -> None:
    templates = memory_reads(racing.c.app)
    assert len(templates) >= 20 and "/memories/{memory_id}/events" in templates
    for i, template in enumerate(templates):
        mid = f"r{i}"
        raced(racing.c, racing.race, mid, "GET", read_url(template, mid), None, racing.after)


@pytest.mark.parametrize("method,url,body", NAMED, ids=route_ids(NAMED))
def test_reads_naming_a_memory_are_whole_or_404(racing: Racing, method: str, url: str, body: Any) -> None:
    raced(racing.c, racing.race, "named", method, fill(url, "named"), fill(body, "named"), racing.after)


@pytest.mark.parametrize("body", [{"a": "{m}", "b": "{m}"}, {"a": {"memory": "{m}", "action": None}, "b": "{m}"}])
def test_esec_of_a_memory_deleted_meanwhile_is_404_at_its_pointer(racing: Racing, body: dict[str, Any]) -> None:
    """A stored chain read between the existence check and the delete: the chain whole, or a
    404 pointing at the reference read after the delete (never "no ESEC")."""
    doc = demo_doc(generate("put", 3), "esec")
    r = raced(racing.c, racing.race, "esec", "POST", "/esec/similarity", fill(body, "esec"), racing.after, doc)
    if r.status_code == 404:
        assert r.json()["errors"][0]["pointer"] in ("/a", "/a/memory", "/b"), r.text


def test_listing_of_a_memory_deleted_after_the_check_is_404(racing: Racing) -> None:
    """The reported case: the events listing checked the memory, the delete came, the item read
    found nothing - that was a 200 with no items."""
    c, race = racing.c, racing.race
    assert c.post("/memories", json=memory_doc("ev")).status_code == 201
    race.arm("ev", after=2 if c.headers.get("authorization") else 1)  # with a token: after its access check
    r = c.get("/memories/ev/events")
    assert race.fired == ["ev"]
    assert r.status_code == 404 and r.json()["errors"], r.text


#: reads over every memory: one deleted while being read is left out whole, never a 404
EVERY = [
    ("POST", "/query", {"find": {"events": {}}}),
    ("POST", "/query", {"find": {"actions": {}}, "at": "end", "pose": {"frame": "r_gripper"}}),
    ("GET", "/analytics/errors", None),
    ("GET", "/analytics/reasoning", None),
    ("GET", "/analytics/summary", None),
    ("GET", "/agreement?annotation=GraspingSomething&derived=Grasping", None),
]


@pytest.mark.parametrize("method,url,body", EVERY, ids=route_ids(EVERY))
def test_reads_of_every_memory_leave_out_one_deleted_meanwhile(
    racing: Racing, method: str, url: str, body: Any
) -> None:
    c, race = racing.c, racing.race
    for mid in ("a", "b"):
        assert c.post("/memories", json=memory_doc(mid)).status_code == 201
    both = c.request(method, url, json=body)
    assert both.status_code == 200, both.text[:300]
    race.arm("b", racing.after)
    r = c.request(method, url, json=body)
    assert race.fired == ["b"], f"{method} {url} never read memory b"
    assert r.status_code == 200, r.text[:300]
    only_a = c.request(method, url, json=body)
    assert r.content in (both.content, only_a.content), r.text[:300]  # b whole, or b not at all


# ------------------------------------------------------------------ a delete right after a write
#: writes of one memory that answer from the store after writing: (method, URL, JSON body)
WRITE_ROUTES = [
    (
        "POST",
        "/memories/{m}/geometry",
        {"geometry": [{"object": "cup", "t": [1.0, 2.0], "centroid": [[0, 0, 0], [0.1, 0, 0]]}]},
    ),
    (
        "POST",
        "/memories/{m}/geometry?replace=true",
        {"geometry": [{"object": "cup", "t": [1.0, 2.0], "centroid": [[0, 0, 0], [0.1, 0, 0]]}]},
    ),
    ("PATCH", "/memories/{m}", {"visibility": "public"}),
    ("POST", "/memories/{m}/derive", None),
    ("POST", "/memories?replace=true", "doc"),
]


#: POST routes under a memory that only read (a body because the question is large)
READ_POSTS = {("POST", "/memories/{memory_id}/poses")}


def test_every_memory_write_route_is_raced(writing: Racing) -> None:
    """A write route added later must join `WRITE_ROUTES` (DELETE races in tests/test_races.py)."""
    covered = {(m, u.split("?")[0].replace("{m}", "{memory_id}")) for m, u, _ in WRITE_ROUTES} | READ_POSTS
    writes = {
        (method, r.path_format)
        for r in api_routes(writing.c.app)
        for method in r.methods - {"GET", "HEAD", "DELETE"}
        if "{memory_id}" in r.path_format
    }
    assert writes <= covered, writes - covered


@pytest.mark.parametrize("method,url,body", WRITE_ROUTES, ids=route_ids(WRITE_ROUTES))
def test_a_write_then_a_delete_is_the_write_or_404_and_stays_deleted(
    writing: Racing, method: str, url: str, body: Any
) -> None:
    """The delete commits right after the route's write, before it answers (the route reads the
    memory again for its answer): the write's answer or a 404 with `errors`, never a 500, and
    the memory stays deleted."""
    c, race = writing.c, writing.race
    mid = "w"
    assert c.post("/memories", json=memory_doc(mid)).status_code == 201
    race.arm(mid, 1, on=WRITES)
    r = c.request(method, fill(url, mid), json=memory_doc(mid) if body == "doc" else fill(body, mid))
    assert race.fired == [mid], f"{method} {url} never wrote memory {mid}"
    assert r.status_code < 300 or r.status_code == 404, (r.status_code, r.text[:300])
    if r.status_code == 404:
        assert r.json()["errors"], r.text
    assert race.other.header(mid) is None and c.get(f"/memories/{mid}").status_code == 404


@pytest.mark.parametrize("method,url,body", WRITE_ROUTES[:-1], ids=route_ids(WRITE_ROUTES[:-1]))
def test_a_delete_before_the_write_is_404_and_stays_deleted(racing: Racing, method: str, url: str, body: Any) -> None:
    """The delete commits after the route's first read (its existence check), or its second
    (with a token: the access check; open: the answer's read after the write): the write must
    not bring the memory back. Right after the check it is a 404; later, the write's answer
    or a 404."""
    c, race = racing.c, racing.race
    mid = "w"
    assert c.post("/memories", json=memory_doc(mid)).status_code == 201
    race.arm(mid, racing.after)
    r = c.request(method, fill(url, mid), json=fill(body, mid))
    assert race.fired == [mid], f"{method} {url} read memory {mid} fewer than {racing.after} times"
    if racing.after == 1 or r.status_code >= 300:
        assert r.status_code == 404 and r.json()["errors"], (r.status_code, r.text[:300])
    assert race.other.header(mid) is None and c.get(f"/memories/{mid}").status_code == 404


# ------------------------------------------------------------------ a replace between the reads
def other_poses_doc(memory_id: str) -> dict[str, Any]:
    """The memory re-uploaded with another frame tree and fewer samples (other buckets)."""
    doc = memory_doc(memory_id)
    doc["poses"] = [pose_entry("r_gripper", "map", 0.0, 6.0, hz=25.0, seed=7)]
    return doc


def replace_upload(other: Store, memory_id: str) -> None:
    pipeline.ingest_document(other, other_poses_doc(memory_id), replace=True)


#: reads of poses, which a replace changes under them: (method, URL, JSON body)
POSE_READS = [
    ("GET", "/memories/{m}/frames", None),
    ("GET", "/memories/{m}/pose?frame=r_gripper&at=5", None),
    ("GET", "/memories/{m}/trajectory?frame=r_gripper", None),
    ("GET", "/memories/{m}/trajectory?frame=r_gripper&relative_to=map&rate=5", None),
    ("POST", "/query", {"memory": "{m}", "find": {"actions": {}}, "at": "end", "pose": {"frame": "r_gripper"}}),
    ("POST", "/query", {"memory": "{m}", "find": {"actions": {}}, "trajectory": {"frame": "r_gripper"}}),
]


@pytest.mark.parametrize("method,url,body", POSE_READS, ids=route_ids(POSE_READS))
def test_a_replace_between_a_pose_reads_checks_and_its_buckets_answers_one_upload(
    racing: Racing, method: str, url: str, body: Any
) -> None:
    """The replace commits after the request's first reads (its revision check and the frame
    tree of the version it saw): the answer is the old memory's or the new one's, never a mix
    and never a 500 for buckets the new upload does not have."""
    c, race = racing.c, racing.race
    mid = "p"
    url, body = fill(url, mid), fill(body, mid)
    # the expected answers from another app (another process: the racing app's caches stay cold)
    with TestClient(create_app(Settings(), race.other), headers=c.headers) as baseline:
        assert baseline.post("/memories", json=other_poses_doc(mid)).status_code == 201
        after = baseline.request(method, url, json=body)
        assert baseline.post("/memories?replace=true", json=memory_doc(mid)).status_code == 201
        before = baseline.request(method, url, json=body)
    assert before.status_code == 200 and after.status_code == 200, (before.text[:300], after.text[:300])
    assert before.content != after.content
    race.arm(mid, racing.after, strike=replace_upload)
    r = c.request(method, url, json=body)
    if not race.fired:  # answered from what it had cached for the version it saw: that version
        assert racing.after > 1, f"{method} {url} never read memory {mid}"
        race.armed = None
        assert r.status_code == 200 and r.content == before.content, (r.status_code, r.text[:300])
        return
    assert r.status_code == 200, (r.status_code, r.text[:300])
    assert r.content in (before.content, after.content), r.text[:300]
