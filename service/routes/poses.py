"""Poses of one memory over REST: the frame tree, a pose at a time, a trajectory.

A `PoseService` holds the frame tree and an LRU of decoded buckets, so it is built once per
memory and kept on the app (`pose_service`). The cache key is the memory id with its store revision
(changed by every write): a re-uploaded memory gets a new key and so a fresh service; entries of
deleted or replaced memories age out of the bounded LRU.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Annotated, Any, Literal, TypeVar

from fastapi import APIRouter, FastAPI, Query, Request

from memories.poses import NotConnected, PoseError, PoseService, PoseUnknown, UnknownFrame
from memories.store.base import MemoryNotFound, Store
from service.deps import StoreDep
from service.problems import Problem

router = APIRouter(tags=["poses"])

Interpolation = Literal["linear", "step"]
V = TypeVar("V")

#: memories whose PoseService stays warm in one app
POSE_SERVICES_KEPT = 32


class KeyedCache:
    """A small thread-safe LRU of per-memory objects, built on first use of a key."""

    def __init__(self, capacity: int):
        self.capacity = capacity
        self._items: OrderedDict[Hashable, Any] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Hashable, build: Callable[[], V]) -> V:
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        value = build()
        with self._lock:
            self._items[key] = value
            while len(self._items) > self.capacity:
                self._items.popitem(last=False)
        return value

    def __len__(self) -> int:
        return len(self._items)


def memory_key(store: Store, memory_id: str) -> tuple[str, str]:
    """What identifies one stored version of a memory: its id and its revision, which every
    write (re-upload, re-derivation) changes; a 404 problem for an unknown memory."""
    revision = store.revision(memory_id)
    if revision is None:
        raise MemoryNotFound(memory_id)
    return memory_id, revision


_CREATE_LOCK = threading.Lock()


def app_cache(app: FastAPI, name: str, capacity: int) -> KeyedCache:
    """The app's cache called `name`, created on first use (no edit of `create_app` needed)."""
    with _CREATE_LOCK:
        cache = getattr(app.state, name, None)
        if cache is None:
            cache = KeyedCache(capacity)
            setattr(app.state, name, cache)
    return cache


def pose_service(app: FastAPI, store: Store, memory_id: str) -> PoseService:
    """The memory's PoseService, kept per stored version; 404 problem for an unknown memory."""
    cache = app_cache(app, "pose_services", POSE_SERVICES_KEPT)
    return cache.get(memory_key(store, memory_id), lambda: PoseService(store, memory_id))


def pose_problem(exc: PoseError, time_pointer: str, relative_to: str | None = None) -> Problem:
    """A 404 problem+json for a refused lookup, pointing at the query parameter to change."""
    if isinstance(exc, PoseUnknown):
        return Problem(
            404,
            "Pose unknown",
            str(exc),
            errors=[{"pointer": time_pointer, "detail": f"{exc.frame!r} is known from {exc.first_time!r} on"}],
            frame=exc.frame,
            first_time=exc.first_time,
        )
    if isinstance(exc, UnknownFrame):
        param = "relative_to" if relative_to is not None and exc.frame == relative_to else "frame"
        return Problem(
            404,
            "Unknown frame",
            str(exc),
            errors=[{"pointer": f"/query/{param}", "detail": f"no frame {exc.frame!r}"}],
            frame=exc.frame,
        )
    if isinstance(exc, NotConnected):
        return Problem(
            404,
            "Frames not connected",
            f"{exc}; ask relative to a frame of the same tree at that time (see /frames)",
            errors=[{"pointer": "/query/relative_to", "detail": exc.reason}],
            frame=exc.frame,
            relative_to=exc.relative_to,
            time=exc.time,
        )
    return Problem(404, "Pose unavailable", str(exc))


def invalid(detail: str, pointer: str) -> Problem:
    return Problem(422, "Invalid request", detail, errors=[{"pointer": pointer, "detail": detail}])


@router.get("/memories/{memory_id}/frames", summary="The frame tree over time")
def frames(memory_id: str, request: Request, store: StoreDep) -> dict[str, Any]:
    service = pose_service(request.app, store, memory_id)
    listing = service.frames()
    return {"memory": memory_id, "roots": sorted(service.tree.roots), "frames": listing}


@router.get("/memories/{memory_id}/pose", summary="Pose of a frame at a time")
def pose(
    memory_id: str,
    request: Request,
    store: StoreDep,
    frame: str,
    at: Annotated[float, Query(description="time in the memory's clock, seconds")],
    relative_to: Annotated[str | None, Query(description="target frame; default: the frame's root")] = None,
    interpolation: Interpolation = "linear",
) -> dict[str, Any]:
    service = pose_service(request.app, store, memory_id)
    try:
        answer = service.pose(frame, at, relative_to, interpolation)
    except PoseError as exc:
        raise pose_problem(exc, "/query/at", relative_to) from None
    return answer.as_dict()


@router.get("/memories/{memory_id}/trajectory", summary="Poses of a frame between two times")
def trajectory(
    memory_id: str,
    request: Request,
    store: StoreDep,
    frame: str,
    relative_to: str | None = None,
    start: float | None = None,
    end: float | None = None,
    rate: Annotated[float | None, Query(gt=0, description="resample at this many Hz")] = None,
    interpolation: Interpolation = "linear",
) -> dict[str, Any]:
    if start is not None and end is not None and end < start:
        raise invalid(f"end ({end}) is before start ({start})", "/query/end")
    service = pose_service(request.app, store, memory_id)
    try:
        path = service.trajectory(frame, relative_to, start, end, rate, interpolation)
    except PoseError as exc:
        raise pose_problem(exc, "/query/start", relative_to) from None
    except ValueError as exc:
        raise invalid(str(exc), "/query/start") from None
    return path.as_dict()
