"""Object affordances over REST: train a model from labelled memories, list models, and each
memory's objects with their functional class and probabilities (`service/affordances.py`)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict, Field

from service import affordances, model_owners
from service.deps import StoreDep, json_body, require_memory
from service.params import ModelVisibility

router = APIRouter(tags=["affordances"])

ModelName = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,100}$")]


class AffordanceModelBody(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: ModelName
    memories: Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1)]
    labels: dict[str, dict[str, str]] = Field(
        default_factory=dict,
        description="per memory, object -> tool|ingredient|support|container; default: by object type",
    )
    kernel: Literal["path", "linear", "rbf", "roles"] = Field(
        "path", description="path/linear/rbf: distance-curve SVM + CRF; roles: the role model (contacts, key frames)"
    )
    hand_node: bool = Field(True, description="declared hands as observed CRF nodes")


ModelIn = json_body(AffordanceModelBody)


@router.post(
    "/affordances/models",
    status_code=201,
    summary="Train and store an affordance model (path-kernel SVM + CRF) from labelled memories",
)
async def post_model(
    body: ModelIn, store: StoreDep, replace: bool = False, visibility: ModelVisibility = None
) -> dict[str, Any]:
    model_owners.check_writable(store, affordances.MODELS, body.name, replace=replace, visibility=visibility)

    def run() -> dict[str, Any]:
        doc = affordances.train(store, body.name, list(body.memories), body.labels, body.kernel, body.hand_node)
        # the check above spares the training; this one decides a race of two creators (409, not lost)
        stored = model_owners.save(store, affordances.MODELS, body.name, doc, replace=replace, visibility=visibility)
        return affordances.summary(stored)

    return await run_in_threadpool(run)


@router.get("/affordances/models", summary="Stored affordance models (and the shipped default)")
def list_models(store: StoreDep) -> dict[str, Any]:
    items = [affordances.summary(affordances.load(store, n)) for n in model_owners.names(store, affordances.MODELS)]
    shipped = affordances.shipped_doc()
    names = [n for n in affordances.SHIPPED if affordances.shipped_doc(n) is not None]
    return {
        "items": items,
        "total": len(items),
        "default": None if shipped is None else affordances.summary(shipped),
        "shipped": names,
    }


@router.get("/affordances/models/{name}", summary="One affordance model")
def get_model(name: str, store: StoreDep) -> dict[str, Any]:
    return affordances.summary(affordances.load(store, name, "/path/name"))


@router.get("/memories/{memory_id}/affordances", summary="Each object's functional class and probabilities")
async def memory_affordances(
    memory_id: str,
    store: StoreDep,
    model: Annotated[
        str | None,
        Query(description="a stored or shipped model (maniac, kitchen); default: the shipped maniac role model"),
    ] = None,
) -> dict[str, Any]:
    require_memory(store, memory_id)
    doc = affordances.load(store, model)
    return await run_in_threadpool(affordances.answer, store, memory_id, doc)
