"""ESEC over REST: geometry upload, stored chains, similarity, trained models, clustering,
classification and prediction.

Bodies are pydantic models (`service.deps.json_body`); every error is a problem+json whose
`errors` point into the body (`/examples/2/memory`). How chains are named and models kept is
`service.esec`; the arithmetic is `parsers.spatial`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query
from fastapi.responses import PlainTextResponse
from pydantic import BaseModel, ConfigDict, Field, PlainValidator, WithJsonSchema, field_validator

from parsers.spatial.epsilon import PENALTY
from parsers.spatial.esec import BLOCK_NAMES, to_text
from parsers.spatial.prediction import predict as predict_columns
from parsers.spatial.similarity import SIMILARITIES, similarity_matrix
from parsers.spatial.similarity import similarity as chain_similarity
from parsers.spatial.vocab import BLOCKS
from service import model_owners
from service.auth import reads
from service.deps import SettingsDep, StoreDep, json_body, require_memory
from service.esec import (
    MODELS,
    check_columns,
    check_count,
    cluster_labels,
    echo,
    estimator,
    known_label,
    load_model,
    model_summary,
    online_clusters,
    resolve,
    resolve_all,
    stored_chain,
    train,
)
from service.openapi import from_settings
from service.params import ModelVisibility
from service.problems import Problem

router = APIRouter(tags=["esec"])


# ------------------------------------------------------------------------------ bodies
def chain_ref(value: Any) -> str | dict[str, Any]:
    """A memory id, `{memory, action?}`, or an inline ESEC object (checked later, with pointers)."""
    if isinstance(value, str) and value:
        return value
    if isinstance(value, dict) and "memory" in value:
        extra = set(value) - {"memory", "action"}
        if extra:
            raise ValueError(f"a chain reference has only `memory` and `action`, not {sorted(extra)}")
        if not isinstance(value["memory"], str) or not value["memory"]:
            raise ValueError("`memory` must be a memory id")
        if value.get("action") is not None and not isinstance(value["action"], str):
            raise ValueError("`action` must be an action id")
        return {"memory": value["memory"], "action": value.get("action")}
    if isinstance(value, dict):
        return value
    raise ValueError("expected a memory id, {memory, action} or an ESEC object")


def memory_ref(value: Any) -> str | dict[str, Any]:
    """Like `chain_ref` but only stored chains: a memory id or `{memory, action?}`."""
    ref = chain_ref(value)
    if isinstance(ref, dict) and "memory" not in ref:
        raise ValueError("expected a memory id or {memory, action}")
    return ref


_REF_SCHEMA = {"type": "string", "minLength": 1, "description": "memory id"}
_PAIR_SCHEMA = {
    "type": "object",
    "required": ["memory"],
    "additionalProperties": False,
    "properties": {"memory": {"type": "string", "minLength": 1}, "action": {"type": ["string", "null"]}},
}
#: what `check_esec` and `check_columns` refuse that a schema can state (the rows' and columns'
#: counts matching across blocks it cannot)
_INLINE_SCHEMA = {
    "type": "object",
    "not": {"required": ["memory"]},
    "description": "ESEC JSON: role pairs `rows`, column `times` and at least one block, each one row "
    "per role pair of one symbol per column",
    "required": ["rows", "times"],
    "anyOf": [{"required": [name]} for name in BLOCK_NAMES],
    "properties": {
        "rows": {"type": "array", "items": {"type": "array", "minItems": 2, "maxItems": 2}},
        "times": {"type": "array", "items": {"type": "number"}, **from_settings(maxItems="max_esec_columns")},
        **{
            name: {"type": "array", "items": {"type": "array", "items": {"enum": list(BLOCKS[name])}}}
            for name in BLOCK_NAMES
        },
    },
}
ChainRef = Annotated[
    str | dict[str, Any],
    PlainValidator(chain_ref),
    WithJsonSchema({"oneOf": [_REF_SCHEMA, _PAIR_SCHEMA, _INLINE_SCHEMA]}),
]
MemoryRef = Annotated[
    str | dict[str, Any], PlainValidator(memory_ref), WithJsonSchema({"oneOf": [_REF_SCHEMA, _PAIR_SCHEMA]})
]
Block = Literal["touching", "static", "dynamic"]
Blocks = Annotated[list[Block], Field(min_length=1)]
ModelName = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,100}$")]
SimilarityName = Annotated[str, WithJsonSchema({"type": "string", "enum": sorted(SIMILARITIES)})]


#: `check_count`'s bound on the chains one request names
COUNTED = from_settings(maxItems="max_query_ids")


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


def _similarity_name(value: str | None) -> str | None:
    if value is not None and value not in SIMILARITIES:
        raise ValueError(f"must be one of {sorted(SIMILARITIES)}")
    return value


class SimilarityBody(_Body):
    a: ChainRef
    b: ChainRef
    method: SimilarityName = "lcs"
    blocks: Blocks = list(BLOCK_NAMES)
    _method = field_validator("method")(_similarity_name)


class Example(_Body):
    memory: str = Field(min_length=1)
    action: str | None = None
    label: str = Field(min_length=1)


class ModelBody(_Body):
    name: ModelName
    examples: Annotated[list[Example], Field(min_length=1)]
    similarity: SimilarityName = "lcs"
    blocks: Blocks = list(BLOCK_NAMES)
    epsilon_rule: Literal["cv", "min", "percentile"] = Field(
        "cv", description="cv: cross-validated clustering purity with a cluster-count penalty; min: the paper's rule"
    )
    percentile: Annotated[float, Field(ge=0, le=100)] = 5.0
    cluster_penalty: Annotated[float, Field(ge=0, le=10)] = PENALTY
    epsilon: Annotated[float | None, Field(ge=0, le=100)] = None
    _method = field_validator("similarity")(_similarity_name)


class ClusterBody(_Body):
    model_config = ConfigDict(
        extra="forbid",
        allow_inf_nan=False,
        json_schema_extra={  # what the route checks: an `epsilon` or a trained `model`
            "anyOf": [
                {"required": ["epsilon"], "properties": {"epsilon": {"type": "number"}}},
                {"required": ["model"], "properties": {"model": {"type": "string"}}},
            ]
        },
    )
    memories: Annotated[list[MemoryRef], Field(min_length=1, json_schema_extra=COUNTED)]
    model: ModelName | None = None
    epsilon: Annotated[float | None, Field(ge=0, le=100)] = None
    similarity: SimilarityName | None = None
    blocks: Blocks | None = None
    _method = field_validator("similarity")(_similarity_name)


class ClassifyBody(_Body):
    model: ModelName
    memories: Annotated[list[MemoryRef], Field(min_length=1, json_schema_extra=COUNTED)]


class PredictBody(_Body):
    model: ModelName
    memory: MemoryRef
    label: str | None = Field(None, min_length=1, description="the true class, for the prediction time")


SimilarityIn = json_body(SimilarityBody)
ModelIn = json_body(ModelBody)
ClusterIn = json_body(ClusterBody)
ClassifyIn = json_body(ClassifyBody)
PredictIn = json_body(PredictBody)


# ------------------------------------------------------------------------------ stored chains
def esec_text(items: Sequence[dict[str, Any]]) -> str:
    """Each chain in the paper's layout under a header line naming it and its roles."""
    parts = []
    for item in items:
        chain = item["esec"]
        roles = " ".join(f"{r}={o}" for r, o in chain["roles"].items())
        scope = f"action {item['action']}" if item.get("action") else "memory"
        head = f"# {item['id']} ({scope}, {chain['start']:g}-{chain['end']:g} s) {roles}"
        parts.append(head + "\n" + to_text(chain))
    return "\n\n".join(parts) + ("\n" if parts else "")


@router.get(
    "/memories/{memory_id}/esec",
    summary="Stored ESEC chains: the whole memory's and each action's",
    responses={
        200: {
            "description": "the chains: JSON, or with `format=text` the text form of `parsers.esec`",
            "content": {
                "application/json": {"schema": {"type": "object"}},
                "text/plain": {"schema": {"type": "string"}},
            },
        }
    },
)
def get_esec(
    memory_id: str,
    store: StoreDep,
    action: Annotated[str | None, Query(description="only this action's chain")] = None,
    format: Literal["json", "text"] = "json",
) -> Any:
    require_memory(store, memory_id)
    actions, chains = store.consistent(
        memory_id, lambda: (store.items(memory_id, "actions"), store.items(memory_id, "esec"))
    )
    if action is not None and action not in {a["id"] for a in actions}:
        raise Problem.at(404, "Action not found", "/query/action", f"memory {memory_id!r} has no action {action!r}")
    items = [e for e in chains if action is None or e.get("action") == action]
    items.sort(key=lambda e: (e.get("action") is not None, e["start"]))
    if format == "text":
        return PlainTextResponse(esec_text(items))
    return {"memory": memory_id, "action": action, "items": items, "total": len(items)}


# ------------------------------------------------------------------------------ similarity, models
@router.post(
    "/esec/similarity",
    openapi_extra=reads(),
    summary="Similarity (0-100) of two ESECs, given inline or by memory",
)
def post_similarity(body: SimilarityIn, store: StoreDep, settings: SettingsDep) -> dict[str, Any]:
    limit = settings.max_esec_columns
    a, b = resolve(store, body.a, "/a", limit), resolve(store, body.b, "/b", limit)
    return {
        "similarity": chain_similarity(a, b, body.method, tuple(body.blocks)),
        "method": body.method,
        "blocks": list(body.blocks),
    }


@router.post(
    "/esec/models",
    status_code=201,
    summary="Train and store an ESEC model from labelled memories",
)
def post_model(
    body: ModelIn, store: StoreDep, replace: bool = False, visibility: ModelVisibility = None
) -> dict[str, Any]:
    model_owners.check_writable(store, MODELS, body.name, replace=replace, visibility=visibility)
    doc = train(
        store,
        body.name,
        [e.model_dump() for e in body.examples],
        similarity=body.similarity,
        blocks=tuple(body.blocks),
        epsilon_rule=body.epsilon_rule,
        percentile=body.percentile,
        epsilon=body.epsilon,
        cluster_penalty=body.cluster_penalty,
    )
    # the check above spares the training; this one decides a race of two creators (409, not lost)
    doc = json.loads(json.dumps(doc))
    return model_summary(model_owners.save(store, MODELS, body.name, doc, replace=replace, visibility=visibility))


@router.get("/esec/models", summary="Stored ESEC models")
def list_models(store: StoreDep) -> dict[str, Any]:
    items = [model_summary(load_model(store, n)) for n in model_owners.names(store, MODELS)]
    return {"items": items, "total": len(items)}


@router.get("/esec/models/{name}", summary="One stored ESEC model and its training examples")
def get_model(name: str, store: StoreDep) -> dict[str, Any]:
    doc = load_model(store, name, "/path/name")
    return {**model_summary(doc), "examples": doc["examples"]}


# ------------------------------------------------------------------------------ recognition
@router.post(
    "/esec/cluster",
    openapi_extra=reads(),
    summary="Online clustering (ESEC paper Fig. 7) in the given order",
)
def post_cluster(body: ClusterIn, store: StoreDep, settings: SettingsDep) -> dict[str, Any]:
    if body.model is None and body.epsilon is None:
        raise Problem.at(422, "Invalid request", "/epsilon", "give `epsilon` or a trained `model`")
    doc = load_model(store, body.model) if body.model else None
    method = body.similarity or (doc["similarity"] if doc else "lcs")
    blocks = tuple(body.blocks or (doc["blocks"] if doc else BLOCK_NAMES))
    epsilon = body.epsilon if body.epsilon is not None else doc["epsilon"]
    check_count(body.memories, settings.max_query_ids)
    chains = resolve_all(store, body.memories, "/memories", settings.max_esec_columns)
    clusters = online_clusters(similarity_matrix(chains, method, blocks), epsilon)
    out: dict[str, Any] = {
        "clusters": [[body.memories[i] for i in c] for c in clusters],
        "epsilon": epsilon,
        "similarity": method,
        "blocks": list(blocks),
    }
    if doc is not None:
        out["labels"] = cluster_labels(estimator(doc), chains, clusters)
    return out


@router.post(
    "/esec/classify",
    openapi_extra=reads(),
    summary="Nearest-class labels of stored chains under a trained model",
)
def post_classify(body: ClassifyIn, store: StoreDep, settings: SettingsDep) -> list[dict[str, Any]]:
    model = estimator(load_model(store, body.model))
    check_count(body.memories, settings.max_query_ids)
    chains = resolve_all(store, body.memories, "/memories", settings.max_esec_columns)
    return [
        {**echo(ref), "label": str(label), "similarity": sim}
        for ref, (label, sim) in zip(body.memories, model.predict_with_similarity(chains), strict=True)
    ]


@router.post(
    "/esec/predict",
    openapi_extra=reads(),
    summary="Column-by-column prediction of one chain, and the prediction time",
)
def post_predict(body: PredictIn, store: StoreDep, settings: SettingsDep) -> dict[str, Any]:
    doc = load_model(store, body.model)
    if body.label is not None and body.label not in doc["classes"]:
        raise Problem.at(422, "Unknown label", "/label", f"{body.label!r} is not one of {doc['classes']}")
    chain = check_columns(stored_chain(store, body.memory, "/memory"), "/memory", settings.max_esec_columns)
    truth, source = (body.label, "given") if body.label is not None else known_label(store, doc, body.memory)
    out = predict_columns(estimator(doc), chain, truth)
    return {
        **echo(body.memory),
        "model": body.model,
        "label": out["label"],
        "truth": truth,
        "truth_source": source,
        "prediction_time": out.get("prediction_time"),
        "start": chain["start"],
        "end": chain["end"],
        "columns": out["columns"],
    }
