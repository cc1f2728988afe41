"""Memories: upload, list, read, delete, export, import, re-derive, visibility.

Uploads and imports take `?visibility=private|public`: with authentication on, a new memory is
private to the uploading token's group unless it says `public`; a replaced one keeps its
visibility unless the upload names one. `PATCH /memories/{id}` changes it afterwards.
"""

from __future__ import annotations

import dataclasses
import json
from functools import partial
from typing import Annotated, Any, Literal
from urllib.parse import quote

from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict
from starlette.concurrency import run_in_threadpool

from memories.export import to_v1
from memories.importers import IMPORTERS, UnknownFormat
from memories.inflate import Busy
from memories.schema import MemoryDocument
from memories.store.base import Access, MemoryFilter
from service import pipeline
from service.deps import CallerDep, StoreDep, json_body, require_memory
from service.openapi import documented
from service.params import Offset, Time, comma_list
from service.problems import Problem
from service.state import with_poses
from service.tables import answers_tables
from service.uploads import busy, inflight, limits, read_memory_upload, spooled_parts

router = APIRouter(tags=["memories"])

SUMMARY_KEYS = ("id", "name", "agent", "environment", "start", "end", "time_origin", "meta", "counts", "stored_at")
Visibility = Annotated[
    Literal["private", "public"] | None,
    Query(description="private: only the uploading token's group may read it; public: every token"),
]
MULTIPART_MEMORY = {
    "type": "object",
    "properties": {"memory": {"type": "string", "format": "binary", "description": "the v1 JSON document"}},
    "additionalProperties": {"type": "string", "format": "binary", "description": "`.npz` array parts"},
    "required": ["memory"],
}


def upload_body() -> dict[str, Any]:
    """`POST /memories` reads a v1 document (JSON), or multipart with `.npz` parts."""
    extra = documented(MemoryDocument)
    extra["requestBody"]["content"]["multipart/form-data"] = {"schema": MULTIPART_MEMORY}
    return extra


def import_body() -> dict[str, Any]:
    """Imports take the log or bag itself (any of the media types below) or multipart files."""
    raw = {"schema": {"type": "string", "format": "binary"}}
    media = (
        "application/octet-stream",
        "application/rdf+xml",
        "application/xml",
        "text/xml",
        "text/turtle",
        "application/bson",
        "application/zip",
        "application/x-tar",
        "application/gzip",
    )
    content = {m: raw for m in media}
    content["multipart/form-data"] = {
        "schema": {"type": "object", "additionalProperties": {"type": "string", "format": "binary"}}
    }
    return {"requestBody": {"required": True, "content": content}}


def summary(head: dict[str, Any]) -> dict[str, Any]:
    return {**{k: head.get(k) for k in SUMMARY_KEYS}, "visibility": visibility_of(head)}


def visibility_of(head: dict[str, Any]) -> str:
    return "public" if Access.of(head).public else "private"


def created(memory_id: str) -> JSONResponse:
    """201 with a Location header; ids may be any unicode, but header values must be ASCII."""
    location = f"/memories/{quote(memory_id, safe='')}"
    return JSONResponse({"id": memory_id}, status_code=201, headers={"Location": location})


@router.post(
    "/memories",
    status_code=201,
    summary="Upload a v1 memory (JSON, or multipart with .npz parts)",
    openapi_extra=upload_body(),
)
async def upload(
    request: Request, store: StoreDep, caller: CallerDep, replace: bool = False, visibility: Visibility = None
) -> JSONResponse:
    async with read_memory_upload(request) as (doc, arrays):
        # validation, derivation and the store write take seconds for big uploads: off the event
        # loop, so /health and readers keep answering meanwhile (the arrays stay reserved till then)
        memory_id = await run_in_threadpool(
            lambda: pipeline.ingest_document(
                store, doc, arrays, replace=replace, access=caller.access(visibility), limits=limits(request)
            )
        )
    return created(memory_id)


IMPORT_DOC = """Import foreign recordings as one memory. The body is the file itself (raw, name it with
`?filename=`) or multipart parts: a ROS bag (ROS 1 `.bag`, a ROS 2 folder's `metadata.yaml` and
`.db3`/`.mcap` files, a single `.mcap`, or a zip/tar of the folder), a KnowRob/CRAM OWL log (with
the `metadata.xml` beside it), a KnowRob 2 mongodump's `tf.bson`/`triples.bson`/`annotations.bson`,
or an OWL log **with** its tf dump or bag (openEASE's pairing). Every part is used, or the answer is
a 422 naming the part not understood. A narrative and poses whose times never overlap (a 2014 log with
a 2024 tf dump) are a 422 naming both spans and the gap, unless `time_offset` (seconds added to the
poses) makes them meet or `allow_disjoint=true` stores them apart with a warning. The id is the
content's sha256 (16 hex digits): the same bytes import twice as a 409."""


@router.post(
    "/memories/import",
    status_code=201,
    summary="Import a ROS bag or a KnowRob/openEASE log",
    description=IMPORT_DOC,
    openapi_extra=import_body(),
)
async def import_memory(
    request: Request,
    store: StoreDep,
    caller: CallerDep,
    format: Annotated[
        str | None,
        Query(description="default: from the parts", json_schema_extra={"enum": sorted(IMPORTERS)}),
    ] = None,
    replace: bool = False,
    filename: Annotated[str | None, Query(description="name of a raw-body upload (names the memory)")] = None,
    topics: Annotated[
        list[str] | None,
        Query(
            description="ROS bags: extra pose topics (PoseStamped, Odometry, …) as TOPIC or TOPIC=FRAME; "
            "repeat or separate with commas"
        ),
    ] = None,
    visibility: Visibility = None,
    time_offset: Annotated[
        float | None,
        Query(
            description="seconds added to every pose time of the tf dump or bag, so that a narrative and "
            "poses recorded on different clocks meet (without it, spans that do not overlap are a 422)",
            allow_inf_nan=False,
        ),
    ] = None,
    allow_disjoint: Annotated[
        bool,
        Query(
            description="store a narrative and poses (or events and declared times) that never overlap, "
            "with a warning in memory.meta.clock_warnings"
        ),
    ] = False,
) -> JSONResponse:
    if format is not None and format not in IMPORTERS:
        raise _unknown_format(format)
    options: dict[str, Any] = {"topics": comma_list(topics)} if topics else {}
    options.update(time_offset=time_offset, allow_disjoint=allow_disjoint)
    async with spooled_parts(request, filename) as files:
        if not files:
            nothing = "nothing to import: send the file as the body or as multipart parts"
            raise Problem.at(400, "Empty body", "", "empty body", summary=nothing)
        with inflight(request).hold("the import") as take:  # what the bag reader holds, as it reads
            try:
                memory_id = await run_in_threadpool(
                    partial(
                        pipeline.ingest_import,
                        store,
                        format,
                        files,
                        replace=replace,
                        access=caller.access(visibility),
                        limits=dataclasses.replace(limits(request), reserve=take),
                        **options,
                    )
                )
            except UnknownFormat:
                raise _unknown_format(format) from None
            except Busy as exc:
                raise busy(exc) from None
    return created(memory_id)


def _unknown_format(fmt: str | None) -> Problem:
    return Problem.at(
        400,
        "Unknown import format",
        "/query/format",
        f"unknown format {fmt!r}",
        summary=f"format must be one of {sorted(IMPORTERS)}",
    )


@router.get("/memories", summary="List memories (paged, filterable)", responses=answers_tables())
def list_memories(
    store: StoreDep,
    agent: str | None = None,
    environment: str | None = None,
    start_after: Time | None = None,
    end_before: Time | None = None,
    has_failures: bool | None = None,
    offset: Offset = 0,
    limit: Annotated[int, Query(ge=1, le=1000)] = 50,
) -> dict[str, Any]:
    flt = MemoryFilter(agent, environment, start_after, end_before, has_failures)
    heads, total = store.list_headers(flt, offset, limit)
    return {"items": [summary(h) for h in heads], "total": total, "offset": offset, "limit": limit}


@router.get("/memories/{memory_id}", summary="A memory's metadata and counts per kind")
def get_memory(memory_id: str, store: StoreDep) -> dict[str, Any]:
    head = require_memory(store, memory_id)
    frames = sorted({s["key"] for s in head["series"] if s["kind"] == "pose"})
    return {**summary(head), "format": head["format"], "frames": frames}


class AccessBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    visibility: Literal["private", "public"]


AccessIn = json_body(AccessBody)


@router.patch("/memories/{memory_id}", summary="Change a memory's visibility")
def patch_memory(memory_id: str, store: StoreDep, body: AccessIn) -> dict[str, Any]:
    head = require_memory(store, memory_id)  # the memory stays in its group (none: admins alone change it)
    store.set_access(memory_id, Access(Access.of(head).group, public=body.visibility == "public"))
    return summary(require_memory(store, memory_id))


@router.delete("/memories/{memory_id}", status_code=204, summary="Delete a memory")
def delete_memory(memory_id: str, store: StoreDep) -> Response:
    require_memory(store, memory_id)
    if not pipeline.delete(store, memory_id):
        require_memory(store, memory_id)  # deleted meanwhile by another request: 404
    return Response(status_code=204)


RDF_FORMATS = {"turtle": ("turtle", "text/turtle"), "rdfxml": ("xml", "application/rdf+xml")}


EXPORT_DOC = """`json`: v1 JSON that re-uploads to an identical memory; `turtle`, `rdfxml`: the memory's
individuals as RDF; `rerun`: a Rerun recording (`.rrd`, open it with `rerun FILE.rrd`) with the
frames as transforms over time, trajectories, object boxes and centroids, and actions, failures,
events and contacts as text entries on the same timeline (conventions: `memories/rerun_export.py`)."""


@router.get(
    "/memories/{memory_id}/export",
    summary="Export as v1 JSON, Turtle, RDF/XML or a Rerun recording",
    description=EXPORT_DOC,
    responses={
        200: {
            "description": "the memory in the asked format",
            "content": {
                "application/json": {},
                **{media: {"schema": {"type": "string"}} for _, media in RDF_FORMATS.values()},
                # memories.rerun_export.MEDIA_TYPE (not imported here: rerun loads lazily)
                "application/x-rerun": {"schema": {"type": "string", "format": "binary"}},
            },
        }
    },
)
def export(
    memory_id: str, request: Request, store: StoreDep, format: Literal["json", "turtle", "rdfxml", "rerun"] = "json"
) -> Response:
    head = require_memory(store, memory_id)
    if format == "rerun":
        require_rerun()
        from memories import rerun_export

        data = with_poses(request.app, store, memory_id, lambda s: rerun_export.recording(store, memory_id, s, head))
        disposition = f"attachment; filename*=UTF-8''{quote(memory_id, safe='')}.rrd"
        return Response(data, media_type=rerun_export.MEDIA_TYPE, headers={"Content-Disposition": disposition})
    if format == "json":
        return Response(json.dumps(to_v1(store.load_memory(memory_id))), media_type="application/json")
    from memories.abox.rdf import memory_graph

    rdf_format, media = RDF_FORMATS[format]
    graph = memory_graph(*store.memory_and_derived(memory_id))
    return Response(graph.serialize(format=rdf_format), media_type=media)


def require_rerun() -> None:
    """The Rerun export needs rerun-sdk, an optional extra: a 406 naming it when it is not installed."""
    try:
        import rerun  # noqa: F401 - only whether it imports
    except ImportError:
        detail = (
            "the Rerun export needs the optional extra `rerun` (pip install 'robomemory[rerun]'): "
            "rerun-sdk is not installed"
        )
        raise Problem.at(406, "Export format not installed", "/query/format", detail, summary=detail) from None


@router.post("/memories/{memory_id}/derive", summary="Run the parsers again over a stored memory")
def derive(memory_id: str, store: StoreDep) -> dict[str, Any]:
    require_memory(store, memory_id)
    return {"id": memory_id, "counts": pipeline.rederive(store, memory_id)}
