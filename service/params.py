"""Query parameters shared by several routes: paging, finite numbers, times, `a,b` windows, comma lists.

Every number a route takes from the query string is one of these types (`tests/test_route_params.py`
enforces it on every route, those added later included):
`Finite` refuses `nan` and `inf`, `Offset` and `Limit` stay inside what every backend can page.
Every time a route accepts is a `Time`: unix seconds (`1717234567.25`), seconds of an episode
clock (`12.5`) or ISO 8601 (`2024-06-01T10:16:07.25Z`; no zone means UTC), parsed by
`memories.times.parse_time` (finite only) and kept as float64 seconds.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from typing import Annotated, Any, Literal

from fastapi import Query
from pydantic import BeforeValidator, WithJsonSchema

from memories.times import parse_time
from service.problems import Problem

#: largest offset into a listing (SQLite and BSON page with signed 64-bit integers)
MAX_OFFSET = 2**53
Offset = Annotated[int, Query(ge=0, le=MAX_OFFSET)]
Limit = Annotated[int, Query(ge=1, le=10000)]
#: a finite float query parameter (no `nan`, no `inf`)
Finite = Annotated[float, Query(allow_inf_nan=False)]
#: how a time is documented wherever one is accepted
TIME_SCHEMA = {
    "anyOf": [{"type": "number"}, {"type": "string", "format": "date-time"}],
    "description": "seconds (unix or the memory's episode clock) or ISO 8601, e.g. 2024-06-01T10:16:07.25Z",
}
Time = Annotated[float, BeforeValidator(parse_time), WithJsonSchema(TIME_SCHEMA)]
#: how an `a,b` window parameter is documented
WINDOW = "a,b (seconds or ISO 8601)"
_NUMBER = r"[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]{1,2})?"  # finite: at most e99
_CLOCK = r"[T ](?:[01][0-9]|2[0-3]):[0-5][0-9](?::[0-5][0-9](?:\.[0-9]+)?)?(?:[Zz]|[-+][01][0-9](?::?[0-5][0-9])?)?"
_ISO = rf"[0-9]{{4}}-(?:0[1-9]|1[0-2])-(?:0[1-9]|[12][0-9]|3[01])(?:{_CLOCK})?"
_TIME = f"(?:{_NUMBER}|{_ISO})"
#: the spelling of an `a,b` window, declared in the spec and checked first by `parse_window`, so
#: the spec and the server refuse the same strings (the empty one included)
WINDOW_PATTERN = f"^ *{_TIME} *, *{_TIME} *$"
_WINDOW_RE = re.compile(WINDOW_PATTERN)


def window_query(description: str) -> Any:
    """The `Query` of an `a,b` window parameter: its pattern in the spec, `parse_window` checks it."""
    return Query(description=f"{WINDOW}: {description}", json_schema_extra={"pattern": WINDOW_PATTERN})


def comma_list(values: str | Iterable[str] | None) -> list[str]:
    """`?memory=a,b&memory=c` -> [a, b, c]: repeated and comma-separated values, stripped, each
    once, in order of first mention."""
    if values is None:
        return []
    if isinstance(values, str):
        values = [values]
    return list(dict.fromkeys(v.strip() for value in values for v in value.split(",") if v.strip()))


def parse_window(value: str | None, name: str) -> tuple[float, float] | None:
    """`a,b` (two `Time`s) -> (a, b), or a 422 problem pointing at the parameter."""
    if value is None:
        return None
    try:
        if not _WINDOW_RE.match(value):
            raise ValueError(value)
        a, b = (parse_time(x) for x in value.split(","))
    except ValueError:  # TimeFormatError too: not a number nor ISO 8601, or not finite
        raise Problem.at(
            422,
            "Invalid interval",
            f"/query/{name}",
            "expected two times a,b (seconds or ISO 8601)",
            summary=f"{name} must be `start,end` in seconds or ISO 8601 (2024-06-01T10:16:07Z)",
        ) from None
    if b < a:
        raise Problem.at(
            422, "Invalid interval", f"/query/{name}", "end before start", summary=f"{name} ends before it starts"
        )
    return a, b


#: who may read a trained model (`service.model_owners`); None: private to the group when new, kept when replaced
ModelVisibility = Annotated[
    Literal["private", "public"] | None,
    Query(description="private: only the training token's group may read the model; public: every token"),
]
