"""Poses of one memory over REST: the frame tree, a pose at a time, a trajectory, a batch, the
3-D scene.

Lookups go through the memory's warm `PoseService` (`service.state.with_poses`); a refused
lookup is a 404 problem pointing at the parameter (or the body member) to change. The batch
route answers columns (`service.encodings`): JSON, `.npz` or Arrow, as the client asks.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Query, Request, Response
from pydantic import Field, model_validator

from memories import scene as scenes
from memories.poses import NotConnected, PoseError, PoseService, PoseUnknown, TooManySamples, Trajectory, UnknownFrame
from memories.query import language
from memories.store.base import Store
from service import encodings
from service.auth import reads
from service.deps import SettingsDep, StoreDep, json_body, require_memory, store_for
from service.lean import LeanRoute
from service.offload import reading
from service.openapi import documented, from_settings
from service.params import Time
from service.problems import Problem
from service.query_schema import AtT, Find, StrictModel
from service.state import with_poses

router = APIRouter(tags=["poses"], route_class=LeanRoute)

Interpolation = Literal["linear", "step"]


def pose_problem(
    exc: PoseError, time_pointer: str, relative_to: str | None = None, members: str = "/query/"
) -> Problem:
    """A 404 problem+json for a refused lookup, pointing at the parameter to change (`members`:
    where the parameters are, `/query/` for the query string, `/` for a JSON body)."""
    if isinstance(exc, PoseUnknown):
        known = f"{exc.frame!r} is known from {exc.first_time!r} on"
        return Problem.at(
            404, "Pose unknown", time_pointer, known, summary=str(exc), frame=exc.frame, first_time=exc.first_time
        )
    if isinstance(exc, UnknownFrame):
        param = "relative_to" if relative_to is not None and exc.frame == relative_to else "frame"
        return Problem.at(
            404, "Unknown frame", f"{members}{param}", f"no frame {exc.frame!r}", summary=str(exc), frame=exc.frame
        )
    if isinstance(exc, TooManySamples):
        return Problem.at(
            422,
            "Too many samples",
            time_pointer,
            str(exc),
            summary=f"{exc} (ROBOMEMORY_MAX_TRAJECTORY_SAMPLES)",
            limit=exc.limit,
        )
    if isinstance(exc, NotConnected):
        return Problem.at(
            404,
            "Frames not connected",
            f"{members}relative_to",
            exc.reason,
            summary=f"{exc}; ask relative to a frame of the same tree at that time (see /frames)",
            frame=exc.frame,
            relative_to=exc.relative_to,
            time=exc.time,
        )
    return Problem(404, "Pose unavailable", str(exc))


def canonical(service: PoseService, frame: str | None) -> str | None:
    return None if frame is None else service.tree.canonical(frame)


def invalid(detail: str, pointer: str) -> Problem:
    return Problem.at(422, "Invalid request", pointer, detail, summary=detail)


@router.get("/memories/{memory_id}/frames", summary="The frame tree over time")
def frames(memory_id: str, request: Request, store: StoreDep) -> dict[str, Any]:
    roots, listing = with_poses(request.app, store, memory_id, lambda s: (sorted(s.tree.roots), s.frames()))
    return {"memory": memory_id, "roots": roots, "frames": listing}


@router.get(
    "/memories/{memory_id}/pose",
    summary="Pose of a frame at a time",
    response_class=encodings.Json,
    responses=encodings.JSON_OBJECT,
)
async def pose(
    memory_id: str,
    request: Request,
    frame: str,
    at: Annotated[Time, Query(description="the time: seconds in the memory's clock, or ISO 8601")],
    relative_to: Annotated[str | None, Query(description="target frame; default: the frame's root")] = None,
    interpolation: Interpolation = "linear",
) -> Response:
    """The hot path: a warm lookup is a revision read and a few array reads, so it runs in place
    on an embedded store (`service.offload`) and its answer is encoded once, by orjson."""
    store = store_for(request)

    def look() -> dict[str, Any]:
        wanted: list[str | None] = [relative_to]

        def lookup(s: PoseService) -> Any:
            wanted[0] = canonical(s, relative_to)
            return s.pose(canonical(s, frame) or frame, at, wanted[0], interpolation)

        try:
            answer = with_poses(request.app, store, memory_id, lookup)
        except PoseError as exc:
            raise pose_problem(exc, "/query/at", wanted[0]) from None
        return answer.as_dict()

    return encodings.Json(await reading(store, look))


@router.get("/memories/{memory_id}/trajectory", summary="Poses of a frame between two times")
def trajectory(
    memory_id: str,
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    frame: str,
    relative_to: str | None = None,
    start: Time | None = None,
    end: Time | None = None,
    rate: Annotated[
        float | None,
        Query(
            gt=0,
            allow_inf_nan=False,
            description="resample at this many Hz (at most ROBOMEMORY_MAX_RATE)",
            json_schema_extra=from_settings(maximum="max_rate"),
        ),
    ] = None,
    interpolation: Interpolation = "linear",
) -> dict[str, Any]:
    if start is not None and end is not None and end < start:
        raise invalid(f"end ({end}) is before start ({start})", "/query/end")
    if rate is not None and rate > settings.max_rate:
        raise invalid(
            f"rate {rate} Hz is above the limit of {settings.max_rate:g} Hz (ROBOMEMORY_MAX_RATE)", "/query/rate"
        )
    wanted: list[str | None] = [relative_to]

    def lookup(s: PoseService) -> Trajectory:
        wanted[0] = canonical(s, relative_to)
        return s.trajectory(canonical(s, frame) or frame, wanted[0], start, end, rate, interpolation)

    try:
        path = with_poses(request.app, store, memory_id, lookup)
    except PoseError as exc:
        raise pose_problem(
            exc, "/query/rate" if rate is not None and isinstance(exc, TooManySamples) else "/query/start", wanted[0]
        ) from None
    except ValueError as exc:
        raise invalid(str(exc), "/query/start") from None
    return path.as_dict()


# ------------------------------------------------------------------------------ batch
def _given(name: str, kind: dict[str, Any]) -> dict[str, Any]:
    return {"required": [name], "properties": {name: kind}}


def _absent(name: str) -> dict[str, Any]:
    return {"not": _given(name, {"not": {"type": "null"}})}


#: the cross-field rules of `BatchPoses._one_source`, declared in the spec as well
BATCH_RULES: dict[str, Any] = {
    "oneOf": [
        _given("times", {"type": "array"}),
        _given("every", {"type": "number"}),
        _given("at", {"not": {"type": "null"}}),
    ],
    "allOf": [
        {"anyOf": [_absent("find"), _given("at", {"not": {"type": "null"}})]},
        {"anyOf": [{"allOf": [_absent("start"), _absent("end")]}, _given("every", {"type": "number"})]},
    ],
}


class BatchPoses(StrictModel):
    """One frame at many times: `times`, `every` seconds over a window, or `at` the start or end
    of each item `find` selects (query-language filters; default: every action)."""

    model_config = {**StrictModel.model_config, "json_schema_extra": BATCH_RULES}

    frame: str = Field(min_length=1, description="frame name (with `at`: or an object id, its frame)")
    relative_to: str | None = Field(None, description="target frame; default: the frame's root")
    interpolation: Interpolation = "linear"
    times: list[float] | None = Field(None, min_length=1, description="times in the memory's clock, any order")
    every: float | None = Field(None, gt=0, description="one pose every this many seconds over [start, end]")
    start: float | None = Field(None, description="with `every`: window start (default: the frame's first sample)")
    end: float | None = Field(None, description="with `every`: window end (default: the frame's last sample)")
    at: AtT | None = Field(None, description='"start", "end", seconds or {"offset", "from"} on each selected item')
    find: Find | None = Field(
        None, description='with `at`: what to select, as in POST /query (default: {"actions": {}})'
    )
    format: Literal[tuple(encodings.FORMATS)] | None = Field(  # type: ignore[valid-type]
        None, description="answer as json, npz or arrow (default: by the Accept header, else json)"
    )

    @model_validator(mode="after")
    def _one_source(self) -> BatchPoses:
        given = [name for name in ("times", "every", "at") if getattr(self, name) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of `times`, `every` and `at`")
        if self.find is not None and self.at is None:
            raise ValueError("`find` goes with `at`")
        if (self.start is not None or self.end is not None) and self.every is None:
            raise ValueError("`start` and `end` go with `every`")
        if any(not math.isfinite(t) for t in self.times or ()):
            raise ValueError("times must be finite numbers")
        return self


BatchBody = json_body(BatchPoses)


def _first_index(times: np.ndarray, t: float | None) -> int:
    hits = np.flatnonzero(times == t) if t is not None else []
    return int(hits[0]) if len(hits) else 0


def _refusal(exc: PoseError, body: BatchPoses, times: np.ndarray, entities: list[str] | None) -> Problem:
    """The typed refusal, pointing at the time (or naming the selected item) that has no answer."""
    t = getattr(exc, "time", None)
    if body.times is not None:
        pointer = f"/times/{_first_index(times, t)}"
    else:
        pointer = "/start" if body.every is not None else "/at"
    problem = pose_problem(exc, pointer, body.relative_to, members="/")
    if entities is not None and t is not None:
        problem.extra["entity"] = entities[_first_index(times, t)]
    return problem


def _too_many(n: float, limit: int, pointer: str) -> Problem:
    detail = f"asks for {n:.0f} poses, more than {limit} (ROBOMEMORY_MAX_BATCH_POSES); split the request"
    return Problem.at(422, "Too many poses", pointer, detail, summary=detail, limit=limit)


def _every(service: PoseService, body: BatchPoses, limit: int) -> Trajectory:
    """Every `every` s over the window; times before the chain is known are left out (as in
    `trajectory`)."""
    every = float(body.every or 0.0)
    first, last = service.span(body.frame)
    start = first if body.start is None else body.start
    end = last if body.end is None else body.end
    if end < start:
        raise invalid(f"end ({end}) is before start ({start})", "/end")
    count = math.floor((end - start) / every + 1e-9) + 1
    if count > limit:
        raise _too_many(count, limit, "/every")
    # bounded by the batch limit (checked above), not by the trajectory route's
    return service.trajectory(body.frame, body.relative_to, start, end, 1.0 / every, body.interpolation, limit)


def _at_selected(
    store: Store, memory_id: str, service: PoseService, body: BatchPoses, limit: int
) -> tuple[Trajectory, list[str], list[str]]:
    """The poses at `at` on each item `find` selects, with the items' ids and kinds."""
    find = body.find.model_dump(exclude_none=True) if body.find is not None else {"actions": {}}
    try:
        ctx, rows = language.timed_rows(store, memory_id, find, body.at, lambda _: service)
    except language.QueryError as exc:
        raise Problem.at(422, "Invalid request", exc.pointer, exc.detail, summary=str(exc)) from None
    if not rows:
        raise Problem.at(404, "Nothing selected", "/find", "selects no item with a time", summary="no item to pose")
    if len(rows) > limit:
        raise _too_many(len(rows), limit, "/find")
    times = np.array([r["time"] for r in rows], dtype=np.float64)
    entities = [str(r["entity"]) for r in rows]
    kinds = [str(r["kind"]) for r in rows]
    frame = language.frame_name(ctx, body.frame) or body.frame
    relative_to = language.frame_name(ctx, body.relative_to)
    try:
        path = service.poses(frame, times, relative_to, body.interpolation)
    except PoseError as exc:
        raise _refusal(exc, body, times, entities) from None
    return path, entities, kinds


@router.post(
    "/memories/{memory_id}/poses",
    summary="Poses of one frame at many times, as columns (JSON, .npz or Arrow)",
    openapi_extra=reads(documented(BatchPoses)),
    response_class=Response,
    responses={
        200: {
            "description": "columns `t`, `position[n][3]`, `orientation[n][4]`, `stale_for` (and `entity`, `kind` "
            "with `at`) beside `frame`, `relative_to`, `interpolation`",
            "content": {media: {} for media in encodings.ENCODERS},
        }
    },
)
def batch_poses(memory_id: str, request: Request, store: StoreDep, settings: SettingsDep, body: BatchBody) -> Response:
    limit = settings.max_batch_poses
    media = encodings.negotiate(request.headers.get("accept"), body.format)
    times = np.asarray(body.times or [], dtype=np.float64)
    if times.size > limit:
        raise _too_many(times.size, limit, "/times")

    def lookup(service: PoseService) -> tuple[Trajectory, list[str] | None, list[str] | None]:
        try:
            if body.times is not None:
                return service.poses(body.frame, times, body.relative_to, body.interpolation), None, None
            if body.every is not None:
                return _every(service, body, limit), None, None
            return _at_selected(store, memory_id, service, body, limit)
        except PoseError as exc:
            raise _refusal(exc, body, times, None) from None
        except ValueError as exc:
            raise invalid(str(exc), "/start") from None

    path, entities, kinds = with_poses(request.app, store, memory_id, lookup)
    columns: dict[str, np.ndarray] = {
        "t": path.t,
        "position": path.position,
        "orientation": path.orientation,
        "stale_for": path.stale_for,
    }
    if entities is not None and kinds is not None:
        columns["entity"] = np.array(entities, dtype=object)
        columns["kind"] = np.array(kinds, dtype=object)
    scalars = {
        "memory": memory_id,
        "frame": path.frame,
        "relative_to": path.relative_to,
        "interpolation": path.interpolation,
        "count": len(path),
    }
    return Response(encodings.encode(media, columns, scalars), media_type=media)


@router.get("/memories/{memory_id}/scene", summary="Frames and object boxes at evenly spaced times (3-D view)")
def scene(
    memory_id: str,
    request: Request,
    store: StoreDep,
    samples: Annotated[int, Query(ge=1, le=5000, description="how many evenly spaced times, start to end")] = 300,
) -> dict[str, Any]:
    """Every frame's pose in its root (null where unknown) and every object's box and centroid,
    at the same times: what a time slider steps through (conventions: `memories/scene.py`)."""
    head = require_memory(store, memory_id)
    return with_poses(request.app, store, memory_id, lambda s: scenes.scene(store, memory_id, s, head, samples))
