"""Object geometry of a stored memory: add (or replace) tracks and contacts, re-derive."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from service import pipeline
from service.deps import StoreDep, require_memory
from service.openapi import documented
from service.problems import Problem
from service.uploads import read_json_upload

router = APIRouter(tags=["esec"])


class GeometryBody(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    geometry: list[Any] = Field(default_factory=list)
    contacts: list[Any] | None = None


def geometry_body() -> dict[str, Any]:
    """JSON `{geometry, contacts}`, or multipart with that JSON and `.npz` array parts."""
    extra = documented(GeometryBody)
    extra["requestBody"]["content"]["multipart/form-data"] = {
        "schema": {
            "type": "object",
            "properties": {"geometry": {"type": "string", "format": "binary", "description": "the JSON body"}},
            "additionalProperties": {"type": "string", "format": "binary", "description": "`.npz` array parts"},
        }
    }
    return extra


@router.post(
    "/memories/{memory_id}/geometry",
    openapi_extra=geometry_body(),
    summary="Add (or replace) geometry tracks and contacts; re-derive",
)
async def upload_geometry(memory_id: str, request: Request, store: StoreDep, replace: bool = False) -> dict[str, Any]:
    """JSON `{geometry, contacts}`, or multipart with that JSON (part `geometry` or any `.json`
    file) and `.npz` parts whose arrays `npz`-prefixed entries name. Tracks are appended to the
    memory's geometry; `?replace=true` replaces it (and the contacts when the body has
    `contacts`). The memory is re-stored with relations and ESEC re-derived in one atomic write;
    on any problem nothing changes."""
    require_memory(store, memory_id)
    async with read_json_upload(request, "geometry", "multipart upload needs a `geometry` JSON part") as (raw, arrays):
        try:
            body = GeometryBody.model_validate(raw)
        except ValidationError as exc:
            raise Problem.from_pydantic(exc.errors(), "Invalid geometry upload") from None
        if not replace and not body.geometry and not body.contacts:
            raise Problem.at(422, "Nothing to upload", "/geometry", "no geometry tracks or contacts given")

        def store_it() -> dict[str, Any]:
            memory = pipeline.ingest_geometry(store, memory_id, body.geometry, body.contacts, arrays, replace=replace)
            # A delete may win the race right after our write: the memory is gone, say so (404).
            counts = require_memory(store, memory_id)["counts"]
            return {
                "id": memory_id,
                "geometry": len(memory.geometry),
                "contacts": len(memory.items("contacts")),
                "counts": {k: counts.get(k, 0) for k in ("geometry_samples", "relations", "esec")},
            }

        return await run_in_threadpool(store_it)
