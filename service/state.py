"""Per-app state built on first use: warm pose services per stored memory, the SPARQL workers.

A `PoseService` holds the frame tree and an LRU of decoded buckets, so it is built once per
memory and kept on the app. The cache key is the memory id with its store revision (changed by
every write): a re-uploaded memory gets a new key and so a fresh service; entries of deleted or
replaced memories age out of the bounded LRU. Nothing here needs an edit of `create_app`.

Several server processes share one store and nothing else, so a write through one must be seen
by the next read through any other: each request reads the memory's revision, and a service's
bucket reads are pinned to its version (`Store.series_snapshot`: on MongoDB one `find` of the
buckets of its generation, which proves the version by finding them all), so a write that lands
between the revision check and a cold bucket read raises `Replaced` instead of mixing versions;
`with_poses` then answers from a fresh service (`reread`).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

from fastapi import FastAPI

from core.lru import Lru
from memories.poses import PoseService
from memories.query import language, sparql
from memories.query.narrative import Selection, kept, page_of
from memories.store.base import MemoryNotFound, Store, reread
from service.encodings import json_bytes

V = TypeVar("V")


#: the project's one bounded cache (`core.lru`), under the name the service's callers use
KeyedCache = Lru


_CREATE_LOCK = threading.Lock()


def app_state(app: FastAPI, name: str, build: Callable[[], V]) -> V:
    """The app's state object called `name`, built on first use (the lock only then)."""
    value = getattr(app.state, name, None)
    if value is not None:
        return value
    with _CREATE_LOCK:
        value = getattr(app.state, name, None)
        if value is None:
            value = build()
            setattr(app.state, name, value)
    return value


def memory_key(store: Store, memory_id: str) -> tuple[str, str]:
    """What identifies one stored version of a memory: its id and its revision, which every
    write (re-upload, re-derivation) changes; a 404 problem for an unknown memory."""
    revision = store.revision(memory_id)
    if revision is None:
        raise MemoryNotFound(memory_id)
    return memory_id, revision


def _pose_services(app: FastAPI) -> KeyedCache:
    return app_state(app, "pose_services", lambda: KeyedCache(app.state.settings.pose_services_kept))


def with_poses(app: FastAPI, store: Store, memory_id: str, use: Callable[[PoseService], V]) -> V:
    """`use(service)` of the memory's current PoseService, again on a fresh one while a replace
    pulls the version out from under it (`Replaced`)."""
    return reread(lambda: use(pose_service(app, store, memory_id)))


def pose_service(app: FastAPI, store: Store, memory_id: str) -> PoseService:
    """The memory's PoseService, kept per stored version; 404 problem for an unknown memory."""
    settings = app.state.settings
    return _pose_services(app).get_or_build(
        memory_key(store, memory_id),
        lambda: PoseService(store, memory_id, max_samples=settings.max_trajectory_samples),
    )


#: how many selections (memory version, kind, filters) an app keeps for paging through listings
LISTINGS_KEPT = 64


#: how many encoded pages a kept listing holds (page rows of 100 items are some 30 kB)
PAGES_KEPT = 16


@dataclass
class Listing:
    """What `narrative.kept` selected in one version of a memory, with the pages asked of it
    encoded once: paging through a listing, or polling one page, builds and encodes each page
    once (the version is in the cache key, so a write is seen at the next request)."""

    found: list
    objects: dict
    pages: Lru[tuple[int, int], bytes] = field(default_factory=lambda: Lru(PAGES_KEPT))

    def page(self, offset: int, limit: int) -> bytes:
        """The JSON of one page (`narrative.page_of`)."""
        return self.pages.get_or_build(
            (offset, limit), lambda: json_bytes(page_of(self.found, self.objects, offset, limit))
        )


def listing(
    app: FastAPI, store: Store, memory_id: str, what: str, sel: Selection, build: bool = True
) -> Listing | None:
    """`narrative.kept(...)` of the memory's current version, kept per (memory, revision, what,
    selection): paging through a listing decodes and sorts its items once, not once a page.
    The revision is read first and the items after it, in one read transaction where the store
    has them, so an entry never holds a version older than its key (at worst a newer one, of a
    write that raced the read: what the next revision check finds anyway). 404 if unknown.
    `build=False`: None unless it is kept already (a caller on the event loop asks this first;
    one revision read, no transaction around it)."""
    cache = app_state(app, "listings", lambda: KeyedCache(LISTINGS_KEPT))
    if not build:
        return cache.get((memory_key(store, memory_id), what, sel))
    with store.snapshot():
        key = (memory_key(store, memory_id), what, sel)
        return cache.get_or_build(key, lambda: Listing(*kept(store, memory_id, what, sel)))


#: how many memory versions' query contexts an app keeps (header, objects, actions decoded)
CONTEXTS_KEPT = 8


def query_context(
    app: FastAPI, store: Store, memory_id: str, poses: Callable[[str], PoseService]
) -> language.MemoryContext:
    """`MemoryContext.load` of the memory's current version, its decoded header, objects and
    actions (and their task levels) kept per (memory, revision): a query reads one revision, not
    every action again. A context is only kept under the revision it was read at (`Store.consistent`), so an entry
    never holds another version than its key; the caller's store and PoseServices are its own."""
    cache = app_state(app, "query_contexts", lambda: KeyedCache(CONTEXTS_KEPT))
    key = memory_key(store, memory_id)
    kept = cache.get(key)
    if kept is None:
        ctx = language.MemoryContext.load(store, memory_id, poses)
        if ctx.head.get("revision") == key[1]:
            cache.put(key, (ctx.head, ctx.objects, ctx.actions, ctx.action_view()))
        return ctx
    head, objects, actions, view = kept
    return language.MemoryContext(store, memory_id, head, poses, objects, actions, view)


def sparql_pool(app: FastAPI) -> sparql.SparqlPool:
    """The app's SPARQL workers, started on first use (`close_sparql` stops them)."""
    settings = app.state.settings
    return app_state(app, "sparql_pool", lambda: sparql.SparqlPool(settings.sparql_workers, settings.sparql_queue))


def close_sparql(app: FastAPI) -> None:
    """Stop the app's SPARQL worker processes (for the app's shutdown)."""
    pool = getattr(app.state, "sparql_pool", None)
    if pool is not None:
        pool.close()
