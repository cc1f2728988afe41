"""Unknown query parameters are a 422 that names them, never silently ignored.

`/analytics/summary?memories=ID` used to answer for every memory, the misspelt filter unread.
An app-wide dependency compares the request's query parameters with those the matched route
declares (its own and its dependencies'), and refuses the rest with the closest known names.
"""

from __future__ import annotations

from difflib import get_close_matches
from typing import Any

from fastapi import Request
from fastapi.dependencies.models import Dependant

from service.problems import Problem
from service.routing import per_route

#: parameters a route reads from `request.query_params` itself, by route path
READ_BY_HAND = {"/sparql": {"memory"}}
#: pages whose query string is read by their scripts (dashboards), not by the server
UNCHECKED_PREFIXES = ("/ui", "/static")


def declared(dependant: Dependant) -> set[str]:
    names = {p.alias for p in dependant.query_params}
    for sub in dependant.dependencies:
        names |= declared(sub)
    return names


def accepted_params(route: Any) -> frozenset[str] | None:
    """The query parameters a route accepts (None: it is not checked); worked out once per route,
    not once per request."""
    return per_route(route, "_accepted_params", _accepted)


def _accepted(route: Any) -> frozenset[str] | None:
    dependant = getattr(route, "dependant", None)
    path = getattr(route, "path", "")
    if dependant is None or path.startswith(UNCHECKED_PREFIXES):
        return None
    return frozenset(declared(dependant) | READ_BY_HAND.get(path, set()))


async def reject_unknown_params(request: Request) -> None:
    if not request.scope.get("query_string"):
        return
    known = accepted_params(request.scope.get("route"))
    if known is None:
        return
    unknown = [k for k in dict.fromkeys(request.query_params.keys()) if k not in known]
    if not unknown:
        return
    errors = []
    for name in unknown:
        close = get_close_matches(name, sorted(known), n=2, cutoff=0.6)
        hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        accepted = f" (accepted: {', '.join(sorted(known))})" if known else " (this endpoint takes none)"
        errors.append({"pointer": f"/query/{name}", "detail": f"unknown query parameter {name!r}{hint}{accepted}"})
    raise Problem(422, "Unknown query parameter", "; ".join(e["detail"] for e in errors), errors=errors)
