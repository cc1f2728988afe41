"""Narrative listings of one memory: events, situations, motions, activities, actions, failures."""

from __future__ import annotations

import inspect
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request
from starlette.concurrency import run_in_threadpool

from memories.query import glob
from memories.query.narrative import Selection, failures, page
from service import encodings
from service.deps import StoreDep, require_memory, store_for
from service.lean import LeanRoute
from service.offload import reading
from service.params import Limit, Offset, parse_window, window_query
from service.state import listing
from service.tables import answers_tables

router = APIRouter(tags=["narrative"], route_class=LeanRoute)
TASK_GLOB = "task context: exact (any case) or a glob, e.g. PICK*"
GOAL_GLOB = "goal: exact (any case) or a glob"

NESTED = (
    "actions only; all: every level of a task as its own item (a KnowRob PuttingDownAnObject and the CRAM "
    "PUTDOWN it holds); omitted: each task once, answered by its outermost level, the others in `levels`"
)


def _listing(what: str):
    async def handler(
        memory_id: str,
        request: Request,
        type: Annotated[str | None, Query(description="ontology class (any case); subclasses match too")] = None,
        object: Annotated[str | None, Query(description="object id or type")] = None,
        status: str | None = None,
        task: Annotated[str | None, Query(description=TASK_GLOB, max_length=glob.MAX_PATTERN)] = None,
        goal: Annotated[str | None, Query(description=GOAL_GLOB, max_length=glob.MAX_PATTERN)] = None,
        during: Annotated[str | None, window_query("holds during (the item covers [a,b])")] = None,
        occurs: Annotated[str | None, window_query("occurs during (closed intersection)")] = None,
        nested: Annotated[Literal["all"] | None, Query(description=NESTED)] = None,
        offset: Offset = 0,
        limit: Limit = 100,
    ) -> encodings.Json:
        sel = Selection(
            type, status, object, parse_window(during, "during"), parse_window(occurs, "occurs"), task, goal, nested
        )
        store = store_for(request)
        # kept already: a revision read and a slice, in place; else decoded on a worker thread
        got = await reading(store, lambda: listing(request.app, store, memory_id, what, sel, build=False))
        if got is None:
            got = await run_in_threadpool(listing, request.app, store, memory_id, what, sel)
        return encodings.Json(got.page(offset, limit))

    handler.__name__ = f"list_{what}"
    if what != "actions":  # only actions have levels: elsewhere `nested` is undeclared, so refused as unknown
        signature = inspect.signature(handler)
        kept = [p for name, p in signature.parameters.items() if name != "nested"]
        handler.__signature__ = signature.replace(parameters=kept)  # type: ignore[attr-defined]
    return handler


for _what in ("events", "situations", "motions", "activities", "actions", "reasoning", "annotations"):
    router.add_api_route(
        f"/memories/{{memory_id}}/{_what}",
        _listing(_what),
        methods=["GET"],
        response_class=encodings.Json,
        responses=answers_tables(encodings.JSON_OBJECT),
        summary=f"The memory's {_what}, filtered and paged",
    )


@router.get("/memories/{memory_id}/failures", summary="Failures of the memory's actions", responses=answers_tables())
def list_failures(
    memory_id: str, store: StoreDep, type: str | None = None, offset: Offset = 0, limit: Limit = 100
) -> dict[str, Any]:
    require_memory(store, memory_id)
    return page(failures(store, memory_id, type), offset, limit)
