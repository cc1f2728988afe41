"""Spatial relations over REST: the calculus registry, a memory's relation intervals, and
their per-relation summary (what the memory view draws).

Every listing enumerates the registry (`parsers.spatial.registry`): a newly registered calculus
shows up here, in `POST /query` (`find: {relations: …}`), in the SPARQL graph and in the
dashboards without any change to this module.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Annotated, Any

from fastapi import APIRouter, Query

from memories.poses.errors import PoseError
from memories.query.narrative import page
from memories.query.relations import RelationSelection, UnknownRelation, record_key, relation_names, unknown_detail
from memories.query.relations import select_relations as _select_relations
from parsers.spatial import registry
from service.deps import StoreDep, require_memory
from service.params import Limit, Offset, comma_list, parse_window, window_query
from service.problems import Problem
from service.tables import answers_tables

router = APIRouter(tags=["relations"])


def _relation_words(relation: str | None) -> tuple[str, ...]:
    try:
        return relation_names(comma_list(relation))
    except UnknownRelation as exc:
        detail = unknown_detail(exc.args[0])
        raise Problem.at(422, "Unknown relation", "/query/relation", detail) from None


@router.get("/relations/calculi", summary="The registered relation calculi: arity, dependencies, symbols")
def list_calculi() -> dict[str, Any]:
    items = registry.contract()
    return {"items": items, "total": len(items)}


@router.get(
    "/memories/{memory_id}/relations",
    summary="Spatial relation intervals, filtered and paged",
    responses=answers_tables(),
)
def list_relations(
    memory_id: str,
    store: StoreDep,
    subject: Annotated[str | None, Query(description="object id or type")] = None,
    object: Annotated[str | None, Query(description="object id or type")] = None,
    relation: Annotated[
        str | None,
        Query(description="name, symbol or calculus.Name (Above, Ab, inference.On) or a calculus; comma list"),
    ] = None,
    during: Annotated[str | None, window_query("holds during (the interval covers [a,b])")] = None,
    occurs: Annotated[str | None, window_query("occurs during (closed intersection)")] = None,
    viewpoint: Annotated[
        str | None, Query(description="a frame of the memory (e.g. the robot's head): relations as seen from it")
    ] = None,
    offset: Offset = 0,
    limit: Limit = 100,
) -> dict[str, Any]:
    """Stored intervals; with `viewpoint`, or for a calculus ingestion does not run (`learned`),
    the intervals are computed on request (and cached per stored revision)."""
    require_memory(store, memory_id)
    names = _relation_words(relation)
    windows = parse_window(during, "during"), parse_window(occurs, "occurs")
    sel = RelationSelection(subject, object, names, *windows, viewpoint=viewpoint or None)
    try:
        rows = _select_relations(store, memory_id, sel)
    except PoseError as exc:
        raise Problem.at(422, "Viewpoint not available", "/query/viewpoint", str(exc)) from None
    return page(rows, offset, limit)


@router.get("/memories/{memory_id}/relations/summary", summary="Per calculus and relation: intervals, time held")
def relations_summary(memory_id: str, store: StoreDep) -> dict[str, Any]:
    """Counts for every registered relation (zero when none holds; null for a calculus that
    ingestion does not run, e.g. `learned`: its intervals are computed when asked for), plus any
    stored relation of a calculus no longer registered, so the view can say what exists and what
    was found."""
    require_memory(store, memory_id)
    count: dict[str, int] = defaultdict(int)
    held: dict[str, float] = defaultdict(float)
    for rec in store.items(memory_id, "relations"):
        key = record_key(rec)
        count[key] += 1
        held[key] += rec["end"] - rec["start"]
    calculi = []
    for desc in registry.contract():
        stored = desc["derive"]
        rels = [
            {
                **s,
                "intervals": count.pop(s["key"], 0) if stored else None,
                "seconds": held.pop(s["key"], 0.0) if stored else None,
            }
            for s in desc["symbols"]
        ]
        calculi.append({k: desc[k] for k in ("name", "arity", "derive", "doc")} | {"relations": rels})
    unregistered = [{"key": k, "intervals": n, "seconds": held[k]} for k, n in sorted(count.items())]
    return {"memory": memory_id, "calculi": calculi, "unregistered": unregistered}
