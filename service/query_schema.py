"""The JSON query language's body as pydantic models (the REST edge of `memories.query.language`).

Shared by the routes that take a query or part of one (`POST /query`, the batch pose route's
`find`), so no route imports another. Window, time and memory members use plain validators so
that pydantic's union-member tags never leak into the problem pointers.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainValidator,
    ValidationError,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
    model_validator,
)

from memories.query import language, relations
from memories.query.glob import MAX_PATTERN
from memories.times import TimeFormatError, parse_time
from service.deps import json_body
from service.openapi import from_settings
from service.params import TIME_SCHEMA
from service.problems import Problem


# ------------------------------------------------------------------------------ value types
def _number(x: Any) -> bool:
    """A JSON number that is finite (`true` is not 1, NaN and infinities are not numbers)."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _time(x: Any) -> float | None:
    """Seconds from a finite number or an ISO 8601 string (None: neither)."""
    if _number(x):  # finite
        return float(x)
    if isinstance(x, str):
        try:
            return parse_time(x)
        except TimeFormatError:
            return None
    return None


def window(value: Any) -> list[float] | str:
    """`[start, end]` times (seconds or ISO 8601; end not before start), or the id of an entity
    whose interval to use."""
    if isinstance(value, str) and value:
        return value
    if isinstance(value, list | tuple) and len(value) == 2:
        a, b = _time(value[0]), _time(value[1])
        if a is not None and b is not None:
            if b < a:
                raise ValueError("the window ends before it starts")
            return [a, b]
    raise ValueError("expected [start, end] in seconds or ISO 8601, or an entity id")


def at_value(value: Any) -> str | float | dict[str, Any]:
    """`start`, `end`, a time (seconds or ISO 8601), or `{"offset": s, "from": "start"|"end"}`."""
    if value in ("start", "end"):
        return value
    t = _time(value)
    if t is not None:
        return t
    if isinstance(value, dict) and set(value) <= {"offset", "from"} and _number(value.get("offset", 0.0)):
        anchor = value.get("from", "start")
        if anchor in ("start", "end"):
            return {"offset": float(value.get("offset", 0.0)), "from": anchor}
    raise ValueError(
        'expected "start", "end", a time (seconds or ISO 8601), or {"offset": seconds, "from": "start"|"end"}'
    )


def memory_value(value: Any) -> str | list[str]:
    if isinstance(value, str) and value:
        return value
    if isinstance(value, list) and value and all(isinstance(x, str) and x for x in value):
        return value
    raise ValueError("expected a memory id or a non-empty list of ids")


WindowT = Annotated[
    list[float] | str,
    PlainValidator(window),
    WithJsonSchema(
        {
            "oneOf": [
                {"type": "array", "items": TIME_SCHEMA, "minItems": 2, "maxItems": 2},
                {"type": "string", "description": "an entity id: its interval"},
            ]
        }
    ),
]
AtT = Annotated[
    str | float | dict[str, Any],
    PlainValidator(at_value),
    WithJsonSchema(
        {
            "anyOf": [  # not oneOf: "start" is a string too
                {"enum": ["start", "end"]},
                TIME_SCHEMA,
                {"type": "object", "properties": {"offset": {"type": "number"}, "from": {"enum": ["start", "end"]}}},
            ]
        }
    ),
]
MemoryT = Annotated[
    str | list[str],
    PlainValidator(memory_value),
    WithJsonSchema({"oneOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}}]}),
]
Ids = str | list[str]
Interpolation = Literal["linear", "step"]


# ------------------------------------------------------------------------------ the query
class StrictModel(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


TASK = "task context (CRAM `taskContext`): exact, any case, or a glob such as `PICK*`"
GOAL = "goal (CRAM `goalContext`): exact, any case, or a glob such as `(OBJECT-PUT*`"


class NarrativeFilter(StrictModel):
    type: str | None = Field(None, description="ontology class (any case); subclasses match too")
    status: Literal["succeeded", "failed", "active", "cancelled"] | None = None
    task: str | None = Field(None, description=TASK, max_length=MAX_PATTERN)
    goal: str | None = Field(None, description=GOAL, max_length=MAX_PATTERN)
    object: str | None = Field(None, description="object id or type involved")
    role: str | None = Field(
        None, description="a participant plays this role class, any case (with `object`: that object)"
    )
    during: WindowT | None = Field(None, description="holds during: the item covers the window")
    occurs: WindowT | None = Field(None, description="occurs during: the item intersects the window")
    within: WindowT | None = Field(None, description="the item lies inside the window")
    parent: str | None = Field(None, description="direct sub-items of this action")
    descendant_of: str | None = Field(None, description="sub-items at any depth of this action")
    top_level: bool | None = Field(None, description="true: only items without a parent action")
    id: Ids | None = None


class ActionFilter(NarrativeFilter):
    nested: Literal["all"] | None = Field(
        None,
        description='"all": every level of a task (a KnowRob PuttingDownAnObject and the CRAM PUTDOWN it holds) '
        "as its own row; omitted: each task once, answered by its outermost level, the others in `levels`",
    )


class ObjectFilter(StrictModel):
    type: str | None = None
    part_of: str | None = Field(None, description="parts (at any depth) of this object")
    id: Ids | None = None


class FailureFilter(StrictModel):
    type: str | None = Field(None, description="failure class; subclasses match too")
    object: str | None = Field(None, description="the failed action involves this object id or type")
    action_type: str | None = Field(None, description="the failed action's class (any case); subclasses match too")
    task: str | None = Field(None, description="the failed action's " + TASK, max_length=MAX_PATTERN)
    goal: str | None = Field(None, description="the failed action's " + GOAL, max_length=MAX_PATTERN)
    during: WindowT | None = None
    occurs: WindowT | None = None
    within: WindowT | None = None
    parent: str | None = Field(None, description="failures of this action")
    descendant_of: str | None = Field(None, description="failures of this action or its sub-actions")
    id: Ids | None = None


def relation_words(value: Any) -> str | list[str]:
    """Relation names, symbols, `calculus.Name` keys or calculi, each known to the registry."""
    words = [value] if isinstance(value, str) else value
    if not isinstance(words, list) or not words or not all(isinstance(w, str) and w for w in words):
        raise ValueError("expected a relation name or a non-empty list of names")
    try:
        relations.relation_names(words)
    except relations.UnknownRelation as exc:
        raise ValueError(relations.unknown_detail(exc.args[0])) from None
    return value


RelationsT = Annotated[
    str | list[str],
    PlainValidator(relation_words),
    WithJsonSchema({"oneOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}}]}),
]


class RelationFilter(StrictModel):
    relation: RelationsT | None = Field(
        None, description="name, symbol, calculus.Name or calculus of the registry (GET /relations/calculi)"
    )
    subject: str | None = Field(None, description="object id or type")
    object: str | None = Field(None, description="object id or type (a triadic relation: either reference)")
    during: WindowT | None = Field(None, description="holds during: the relation covers the window")
    occurs: WindowT | None = Field(None, description="occurs during: the relation intersects the window")
    within: WindowT | None = Field(None, description="the relation lies inside the window")
    viewpoint: str | None = Field(None, description="a frame of the memory: relations as seen from it (computed)")
    id: Ids | None = None


class Find(StrictModel):
    model_config = ConfigDict(json_schema_extra={"minProperties": 1})  # what `_one` checks

    actions: ActionFilter | None = None
    activities: NarrativeFilter | None = None
    events: NarrativeFilter | None = None
    situations: NarrativeFilter | None = None
    motions: NarrativeFilter | None = None
    reasoning: NarrativeFilter | None = None
    annotations: NarrativeFilter | None = None
    objects: ObjectFilter | None = None
    failures: FailureFilter | None = None
    relations: RelationFilter | None = None

    @model_validator(mode="after")
    def _one(self) -> Find:
        if not self.model_fields_set:
            raise ValueError(f"name at least one of {', '.join(language.WHATS)}")
        return self


class PoseSpec(StrictModel):
    frame: str | None = Field(None, description="frame name or object id (its `frame`)")
    participants: str | None = Field(None, description='"*" or a role: one row per such participant, posed')
    relative_to: str | None = Field(None, description="frame name or object id; default: the frame's root")
    interpolation: Interpolation = "linear"

    # what `_exactly_one` checks, stated in the spec too
    model_config = ConfigDict(
        json_schema_extra={
            "oneOf": [
                {"required": [name], "properties": {name: {"type": "string"}}} for name in ("frame", "participants")
            ]
        }
    )

    @model_validator(mode="after")
    def _exactly_one(self) -> PoseSpec:
        if (self.frame is None) == (self.participants is None):
            raise ValueError("give exactly one of `frame` and `participants`")
        return self


class TrajectorySpec(StrictModel):
    frame: str
    relative_to: str | None = None
    rate: float | None = Field(
        None,
        gt=0,
        description="resample at this many Hz (at most ROBOMEMORY_MAX_RATE)",
        json_schema_extra=from_settings(maximum="max_rate"),
    )
    interpolation: Interpolation = "linear"


class QueryModel(StrictModel):
    memory: MemoryT | None = Field(None, description="memory id or ids; omitted: every memory")
    find: Find
    at: AtT | None = None
    pose: PoseSpec | None = None
    trajectory: TrajectorySpec | None = None
    aggregate: Literal[tuple(language.AGGREGATES)] | None = None  # type: ignore[valid-type]
    group_by: Literal[tuple(language.GROUP_KEYS)] | None = None  # type: ignore[valid-type]
    offset: int = Field(0, ge=0)
    limit: int = Field(
        language.DEFAULT_LIMIT,
        ge=1,
        le=100_000,
        description="at most ROBOMEMORY_MAX_ROWS",
        json_schema_extra=from_settings(maximum="max_rows"),
    )

    # what `_pose_needs_at` and `_group_needs_aggregate` check, stated in the spec too
    model_config = ConfigDict(
        json_schema_extra={
            "allOf": [
                {"anyOf": [{"not": {"required": [name]}}, {"properties": {name: {"type": "null"}}}, needs]}
                for name, needs in (
                    ("pose", {"required": ["at"], "properties": {"at": {"not": {"type": "null"}}}}),
                    ("group_by", {"required": ["aggregate"], "properties": {"aggregate": {"not": {"type": "null"}}}}),
                )
            ]
        }
    )

    @field_validator("pose")
    @classmethod
    def _pose_needs_at(cls, pose: PoseSpec | None, info: ValidationInfo) -> PoseSpec | None:
        if pose is not None and info.data.get("at") is None:
            raise ValueError("`pose` needs `at`: the time on each row to look the pose up at")
        return pose

    @field_validator("group_by")
    @classmethod
    def _group_needs_aggregate(cls, group_by: str | None, info: ValidationInfo) -> str | None:
        if group_by is not None and info.data.get("aggregate") is None:
            raise ValueError("`group_by` needs `aggregate`")
        return group_by


def parse_query(body: Any) -> dict[str, Any]:
    """The validated query as a plain dict, or a 422 problem with one pointer per error."""
    try:
        model = QueryModel.model_validate(body)
    except ValidationError as exc:
        raise Problem.from_pydantic(exc.errors(), "Invalid query") from None
    return as_query(model)


def as_query(model: QueryModel) -> dict[str, Any]:
    return model.model_dump(exclude_none=True, by_alias=True)


QueryBody = json_body(QueryModel, "Invalid query")
