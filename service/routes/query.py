"""`POST /query` (the JSON query language), `GET /query/examples`, `POST /sparql`.

The query body is a pydantic model (`service.deps.json_body`), so a bad query is a 422
problem+json whose `errors` point into the body (`/find/actions/during`);
`memories.query.language` then runs on a plain dict. The models are in `service.query_schema`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated, Any

import anyio
from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from pydantic import (
    Field,
    ValidationError,
)

from memories.poses import PoseService
from memories.query import examples as query_examples
from memories.query import language, sparql
from memories.store.base import Store, VersionGone
from memories.validation import loads
from service import encodings
from service.auth import reads
from service.config import Settings
from service.deps import store_for
from service.interrupt import Interrupted, run_with_timeout
from service.openapi import documented
from service.problems import Problem
from service.query_schema import QueryBody, StrictModel, as_query, parse_query
from service.state import app_state, memory_key, pose_service, query_context, sparql_pool
from service.tables import answers_tables

SPARQL_RESULTS = "application/sparql-results+json"
SPARQL_QUERY = "application/sparql-query"

__all__ = ["parse_query", "router"]

router = APIRouter(tags=["query"])


def bounded(query: dict[str, Any], settings: Settings) -> dict[str, Any]:
    """The query with repeated ids removed, refused (422) beyond the configured bounds."""

    def ids_at(value: Any, where: str) -> Any:
        if not isinstance(value, list):
            return value
        unique = list(dict.fromkeys(value))
        if len(unique) > settings.max_query_ids:
            detail = f"names {len(unique)} ids, more than {settings.max_query_ids} (ROBOMEMORY_MAX_QUERY_IDS)"
            raise Problem.at(422, "Too many ids", where, detail)
        return unique

    query = {**query}
    if "memory" in query:
        query["memory"] = ids_at(query["memory"], "/memory")
    query["find"] = {
        what: {**flt, "id": ids_at(flt["id"], f"/find/{what}/id")} if isinstance(flt, dict) and "id" in flt else flt
        for what, flt in query["find"].items()
    }
    if query.get("limit", language.DEFAULT_LIMIT) > settings.max_rows:
        detail = f"must be at most {settings.max_rows} (ROBOMEMORY_MAX_ROWS)"
        raise Problem.at(422, "Invalid query", "/limit", detail)
    rate = (query.get("trajectory") or {}).get("rate")
    if rate is not None and rate > settings.max_rate:
        detail = f"{rate} Hz is above the limit of {settings.max_rate:g} Hz (ROBOMEMORY_MAX_RATE)"
        raise Problem.at(422, "Invalid query", "/trajectory/rate", detail)
    return query


def timed_out(kind: str, seconds: float, setting: str) -> Problem:
    detail = f"the {kind} ran longer than {seconds:g} s and was stopped; narrow it ({setting})"
    return Problem.at(422, "Query timed out", "", detail, summary=detail, timeout=seconds)


# ------------------------------------------------------------------------------ routes
@router.post(
    "/query",
    summary="Run a JSON query (see memories/QUERY.md)",
    openapi_extra=reads(),
    response_class=encodings.Json,
    responses=answers_tables(encodings.JSON_OBJECT),
)
async def post_query(request: Request, body: QueryBody) -> encodings.Json:
    """The answer is plain data encoded once, by orjson (no response-model pass over its rows)."""
    settings = request.app.state.settings
    query = as_query(body)
    if "limit" not in body.model_fields_set:  # the default, as the spec declares it: at most the configured rows
        query["limit"] = min(query["limit"], settings.max_rows)
    query = bounded(query, settings)
    app, store = request.app, store_for(request)

    def poses(memory_id: str) -> PoseService:
        return pose_service(app, store, memory_id)

    def contexts(store: Store, memory_id: str, poses: Callable[[str], PoseService]) -> language.MemoryContext:
        return query_context(app, store, memory_id, poses)

    def answer() -> dict[str, Any]:
        try:
            try:
                return language.run(store, query, poses, contexts)
            except VersionGone:  # a write replaced a memory mid-query: once more, on its new version
                return language.run(store, query, poses, contexts)
        except language.QueryError as exc:
            raise Problem.at(422, "Invalid query", exc.pointer, exc.detail, summary=str(exc), **exc.extra) from None

    try:
        return encodings.Json(await run_in_threadpool(run_with_timeout, answer, settings.query_timeout))
    except Interrupted:
        raise timed_out("query", settings.query_timeout, "ROBOMEMORY_QUERY_TIMEOUT") from None


@router.get("/query/examples", summary="The example queries of QUERY.md", responses=answers_tables())
def get_examples() -> list[dict[str, Any]]:
    return [{k: e[k] for k in ("title", "question", "language", "query")} for e in query_examples.load()]


# ------------------------------------------------------------------------------ SPARQL
class SparqlBody(StrictModel):
    memory: str = Field(min_length=1)
    query: str = Field(min_length=1, description="a SPARQL 1.1 SELECT or ASK query")


def sparql_body() -> dict[str, Any]:
    """The two bodies `/sparql` reads: JSON `{memory, query}`, or the query text itself."""
    extra = documented(SparqlBody)
    extra["requestBody"]["content"][SPARQL_QUERY] = {"schema": {"type": "string", "minLength": 1}}
    return extra


async def sparql_request(request: Request, memory: str | None) -> tuple[str, str]:
    """(memory id, query text) from a JSON body or an `application/sparql-query` body + `?memory=`."""
    media = request.headers.get("content-type", "").split(";")[0].strip().lower()
    raw = await request.body()
    if media == SPARQL_QUERY:
        if not memory:
            raise Problem.at(
                422, "Invalid request", "/query/memory", "required", summary="name the memory with ?memory="
            )
        text = raw.decode("utf-8", errors="replace")
        if not text.strip():
            raise Problem.at(400, "Empty body", "", "the request body is empty", summary="send the query text")
        return memory, text
    try:
        body = SparqlBody.model_validate(loads(raw))
    except ValidationError as exc:
        raise Problem.from_pydantic(exc.errors()) from None
    return body.memory, body.query


def sparql_problem(exc: sparql.SparqlError) -> Problem:
    if isinstance(exc, sparql.SparqlBusy):
        wait = str(max(1, math.ceil(exc.retry_after)))
        detail = f"{exc.detail}; retry in {wait} s"
        return Problem.at(429, "SPARQL busy", "", detail, summary=detail, headers={"Retry-After": wait})
    if isinstance(exc, sparql.SparqlTimeout):
        return Problem.at(
            422,
            "SPARQL query timed out",
            "/query",
            "too slow; narrow the query (ROBOMEMORY_SPARQL_TIMEOUT)",
            summary=exc.detail,
            timeout=exc.seconds,
        )
    if isinstance(exc, sparql.SparqlTooLarge):
        return Problem.at(422, "Too many solutions", "/query", exc.detail, summary=exc.detail)
    if isinstance(exc, sparql.SparqlRefused | sparql.SparqlSyntaxError):
        title = "Query refused" if isinstance(exc, sparql.SparqlRefused) else "Invalid SPARQL"
        return Problem.at(400, title, "/query", exc.detail, summary=exc.detail)
    return Problem(503, "SPARQL unavailable", exc.detail)


@router.post(
    "/sparql",
    summary="SPARQL 1.1 SELECT/ASK over one memory's knowledge graph (read-only, time-limited)",
    response_class=JSONResponse,
    openapi_extra=reads(sparql_body()),
)
async def post_sparql(
    request: Request,
    memory: Annotated[
        str | None, Query(description="the memory, with an application/sparql-query body", min_length=1)
    ] = None,
) -> JSONResponse:
    memory_id, text = await sparql_request(request, memory)
    store, app = store_for(request), request.app
    settings = request.app.state.settings

    pool = sparql_pool(app)

    def answer() -> dict[str, Any]:
        key = memory_key(store, memory_id)
        try:
            return sparql.run(pool, store, memory_id, key, text, settings.sparql_timeout, settings.max_rows)
        except sparql.SparqlError as exc:
            raise sparql_problem(exc) from None

    try:
        with pool.admitted(settings.sparql_timeout):  # on the event loop: a full queue costs no thread
            result = await anyio.to_thread.run_sync(answer, limiter=sparql_threads(app, pool.capacity))
    except sparql.SparqlBusy as exc:
        raise sparql_problem(exc) from None
    return JSONResponse(result, media_type=SPARQL_RESULTS)


def sparql_threads(app: Any, capacity: int) -> anyio.CapacityLimiter:
    """The threads SPARQL queries wait and run on: as many as the pool admits, none of them
    taken from the pool that serves every other route."""
    return app_state(app, "sparql_threads", lambda: anyio.CapacityLimiter(capacity))
