"""Relation records computed on request: seen from another frame, or by calculi that ingestion
does not run (`Calculus.derive = False`, e.g. the learned grounding).

Stored records answer the common question in the memory's own geometry frame. "Is the cup left
of the bowl *as the robot's head sees it*?" needs the geometry moved into the head frame at every
sample time (`memories.poses.geometry`), then the same pure calculi (`parsers.spatial.views`).
Results are kept in a small LRU keyed by the memory's stored revision, so repeating a question
costs one lookup and re-uploading the memory invalidates it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from core.lru import Lru
from memories.poses import PoseService
from memories.poses.geometry import geometry_in_frame
from memories.store.base import MemoryNotFound, Store
from parsers.spatial import registry

CACHE_SIZE = 32
_cache: Lru[tuple, list[dict[str, Any]]] = Lru(CACHE_SIZE)


def needs_computing(keys: Sequence[str], viewpoint: str | None) -> bool:
    """Whether stored records cannot answer: a viewpoint, or a relation of a non-derived calculus."""
    if viewpoint:
        return True
    return any(not registry.CALCULI[k.split(".", 1)[0]].derive for k in keys if k.split(".", 1)[0] in registry.CALCULI)


def calculi_for(keys: Sequence[str]) -> tuple[str, ...]:
    """The calculi to run for these relation keys (none: every calculus ingestion derives)."""
    named = tuple(dict.fromkeys(k.split(".", 1)[0] for k in keys))
    return named or registry.derived_calculi()


def computed_records(store: Store, memory_id: str, viewpoint: str | None, calculi: Sequence[str]) -> list[dict]:
    """Records of `calculi` for the memory, seen from `viewpoint` (None: the geometry's own
    frame and axes). Raises `PoseError` (e.g. `UnknownFrame`) when the frame cannot be reached."""
    from parsers.spatial.tolerances import tolerances_for
    from parsers.spatial.views import frame_axes, records_for

    head = store.header(memory_id)
    if head is None:
        raise MemoryNotFound(memory_id)
    key = (memory_id, head.get("revision"), viewpoint, tuple(calculi))
    kept = _cache.get(key)
    if kept is not None:
        return kept
    memory = store.load_memory(memory_id)
    tol = tolerances_for(memory)
    tracks = memory.geometry
    meta = memory.header.get("meta") or {}
    own = {tr.extra.get("frame") or meta.get("geometry_frame") for tr in tracks}
    if viewpoint and own != {viewpoint}:  # the geometry's own frame keeps its declared axes
        service = PoseService(store, memory_id)
        tracks = geometry_in_frame(tracks, service, viewpoint, meta.get("geometry_frame"))
        up, forward = frame_axes(viewpoint)
        tol = tol.with_(up=up, forward=forward)
    suffix = f":view:{viewpoint}" if viewpoint else ":computed"
    records = records_for(memory, tracks, calculi, tol, prefix=f"{memory_id}:rel{suffix}")
    for r in records:
        r["viewpoint"] = viewpoint or meta.get("geometry_frame")
    _cache.put(key, records)
    return records
