"""Analytics: action × error and action × reasoning matrices, summaries, timelines.

`memory` selects memories: repeat it (`?memory=a&memory=b`) or give a comma list
(`?memory=a,b`); omitted means every stored memory. Definitions are in `memories.analytics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request
from pydantic import StringConstraints
from starlette.responses import Response

from memories import analytics
from memories.store.base import Store
from service import compression, encodings
from service.deps import StoreDep, require_memory
from service.params import comma_list
from service.state import KeyedCache, app_state, memory_key
from service.tables import answers_tables

router = APIRouter(prefix="/analytics", tags=["analytics"])

MemoryParam = Annotated[
    list[Annotated[str, StringConstraints(min_length=1)]] | None,
    Query(description="memory id; repeat it or give a comma list; omitted = all memories (an empty one is refused)"),
]


RowsParam = Annotated[
    Literal["type", "task"],
    Query(description="rows by action type, or by task context (nearest stated goal, else the action's task)"),
]


def selected(store: Store, memory: list[str] | None, kinds: Sequence[str]) -> analytics.Loaded:
    """The memories a request names (404 problem for an unknown one), or all of them (less any
    deleted while being read), with their items of `kinds`."""
    ids = comma_list(memory)
    for mid in ids:
        require_memory(store, mid)
    return analytics.load(store, ids or store.memory_ids(), kinds, named=bool(ids))


def matrix_extras(actions: dict[str, list[dict]], ids: list[str], rows: str) -> dict[str, Any]:
    """What a page needs beside the counts: the selection, the row mode, and how much data there was."""
    return {
        "memories": ids,
        "rows_by": rows,
        "has_task_context": analytics.has_task_context(actions),
        "n_actions": sum(len(v) for v in actions.values()),
    }


@router.get("/errors", summary="Action type (or task) × failure type co-occurrence counts", responses=answers_tables())
def errors(store: StoreDep, memory: MemoryParam = None, rows: RowsParam = "type") -> dict[str, Any]:
    data = selected(store, memory, ("actions",))
    return {**analytics.error_matrix(data["actions"], rows).as_dict(), **matrix_extras(data["actions"], data.ids, rows)}


@router.get(
    "/errors/cell",
    summary="The failures behind one cell (or row/column) of the error matrix",
    responses=answers_tables(),
)
def error_cell(
    store: StoreDep,
    memory: MemoryParam = None,
    action_type: str | None = None,
    failure_type: str | None = None,
    task_context: str | None = None,
) -> dict[str, Any]:
    data = selected(store, memory, ("actions",))
    rows = analytics.failures_in_cell(data["actions"], action_type, failure_type, task_context)
    return {
        "action_type": action_type,
        "failure_type": failure_type,
        "task_context": task_context,
        "items": rows,
        "total": len(rows),
    }


@router.get("/reasoning", summary="Action type (or task) × reasoning-task type counts", responses=answers_tables())
def reasoning(store: StoreDep, memory: MemoryParam = None, rows: RowsParam = "type") -> dict[str, Any]:
    data = selected(store, memory, ("actions", "reasoning"))
    out = analytics.reasoning_matrix(data["actions"], data["reasoning"], data.spans, rows)
    return {**out, **matrix_extras(data["actions"], data.ids, rows)}


@router.get(
    "/reasoning/cell",
    summary="The reasoning tasks behind one cell (or row/column) of the matrix",
    responses=answers_tables(),
)
def reasoning_cell(
    store: StoreDep,
    memory: MemoryParam = None,
    action_type: str | None = None,
    task_type: str | None = None,
    task_context: str | None = None,
) -> dict[str, Any]:
    data = selected(store, memory, ("actions", "reasoning"))
    rows = analytics.tasks_in_cell(
        data["actions"],
        data["reasoning"],
        data.spans,
        action_type,
        task_type,
        task_context,
    )
    return {
        "action_type": action_type,
        "task_type": task_type,
        "task_context": task_context,
        "items": rows,
        "total": len(rows),
    }


@router.get("/summary", summary="Reasoning tasks vs actions: counts and time", responses=answers_tables())
def summary(store: StoreDep, memory: MemoryParam = None) -> dict[str, Any]:
    data = selected(store, memory, ("actions", "reasoning"))
    return analytics.summary(data["actions"], data["reasoning"], data.spans)


#: how many memory versions' timelines an app keeps encoded
TIMELINES_KEPT = 16


@router.get(
    "/memories/{memory_id}/timeline",
    summary="One memory's intervals by kind, trimmed for drawing",
    response_class=encodings.Json,
    responses=encodings.JSON_OBJECT,
)
def timeline(memory_id: str, store: StoreDep, request: Request) -> Response:
    """Encoded once per memory version (kept by id and revision, as `service.state.listing`
    keeps listings) and gzipped when the client accepts it: a memory of thousands of actions
    is a megabyte of JSON, a tenth of that compressed, and its page waits for all of it."""

    def read() -> dict[str, Any]:  # header and every kind of one revision
        head = require_memory(store, memory_id)
        return {
            "memory": {k: head.get(k) for k in ("id", "name", "agent", "environment", "start", "end", "time_origin")},
            **analytics.timeline(store, memory_id),
        }

    cache = app_state(request.app, "timelines", lambda: KeyedCache(TIMELINES_KEPT))
    with store.snapshot():
        body = cache.get_or_build(
            memory_key(store, memory_id), lambda: encodings.json_bytes(store.consistent(memory_id, read))
        )
    return compression.gzipped(request, body, encodings.JSON)


@router.get("/memories/{memory_id}/esec", summary="Stored ESEC chains of one action (or of the whole memory)")
def esec(memory_id: str, store: StoreDep, action: str | None = None) -> dict[str, Any]:
    require_memory(store, memory_id)
    items = analytics.esec_chains(store, memory_id, action)
    return {"memory": memory_id, "action": action, "items": items, "total": len(items)}
