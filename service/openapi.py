"""The OpenAPI spec: bodies routes read themselves, and every response an operation can give.

Routes that parse their own body (so that problem pointers name the body's fields, not
`/body/...`) still document it: a `service.deps.json_body` parameter documents its model
(`document_bodies`), any other body `documented(Model)` in the route's `openapi_extra`. `install(app)`
completes the generated spec: every operation declares its problem responses (4xx/503 as
`application/problem+json`, with `errors`), its bearer security and the role it needs, so a
client (or schemathesis) can rely on the spec for every answer.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

from fastapi import FastAPI
from fastapi.dependencies.models import Dependant
from fastapi.routing import APIRoute
from pydantic import BaseModel
from starlette.routing import BaseRoute


def _inline(node: Any, defs: dict[str, Any]) -> Any:
    if isinstance(node, dict):
        ref = node.get("$ref", "")
        if ref.startswith("#/$defs/"):
            return _inline(defs[ref.removeprefix("#/$defs/")], defs)
        return {k: _inline(v, defs) for k, v in node.items() if k != "$defs"}
    if isinstance(node, list):
        return [_inline(v, defs) for v in node]
    return node


def documented(cls: type[BaseModel]) -> dict[str, Any]:
    """`openapi_extra` describing a JSON body the route reads itself (for its own pointers)."""
    schema = cls.model_json_schema()
    body = _inline(schema, schema.get("$defs", {}))
    return {"requestBody": {"required": True, "content": {"application/json": {"schema": body}}}}


def _calls(dependant: Dependant) -> Iterator[Any]:
    for dep in dependant.dependencies:
        yield dep.call
        yield from _calls(dep)


def document_bodies(routes: Iterable[BaseRoute]) -> None:
    """A route with a `json_body` parameter declares that body (its model) in its `openapi_extra`,
    unless it declares a body itself: the spec and the media-type check then know it. For a
    router's routes, before it is included (the app's effective routes copy them)."""
    from service.deps import BODY_MODELS

    for route in routes:
        if not isinstance(route, APIRoute):
            continue
        models = [BODY_MODELS[call] for call in _calls(route.dependant) if call in BODY_MODELS]
        if models and "requestBody" not in (route.openapi_extra or {}):
            route.openapi_extra = {**documented(models[0]), **(route.openapi_extra or {})}


# ------------------------------------------------------------------------------ the whole spec
PROBLEM = "Problem"
PROBLEM_SCHEMA: dict[str, Any] = {
    "type": "object",
    "description": "RFC 9457 problem details; `errors` points (RFC 6901) at what was refused",
    "required": ["type", "title", "status", "errors"],
    "properties": {
        "type": {"type": "string"},
        "title": {"type": "string"},
        "status": {"type": "integer"},
        "detail": {"type": "string"},
        "errors": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["pointer", "detail"],
                "properties": {"pointer": {"type": "string"}, "detail": {"type": "string"}},
            },
        },
        "request_id": {"type": "string"},
    },
}
REASONS = {
    400: "Unreadable request (not JSON, empty body, bad SPARQL)",
    401: "No valid bearer token",
    403: "The token's role or memories do not allow this (or a foreign browser origin)",
    404: "No such memory (or other named thing)",
    408: "The client was too slow sending its request",
    409: "Conflicts with the stored state (exists already, or a concurrent write won)",
    413: "Larger than a configured bound",
    415: "A body of a media type this operation does not take",
    422: "Invalid request: `errors` points at each offending field",
    429: "Too many requests for this token this minute",
    503: "The store is unreachable for now",
}
RETRY_AFTER = {"Retry-After": {"description": "seconds to wait", "schema": {"type": "string"}}}
WRITES = ("post", "put", "patch", "delete")


def problem_codes(method: str, role: str, has_body: bool) -> list[int]:
    """The problem statuses an operation can answer with."""
    codes = [400, 404, 422, 429, 503]
    if role != "public":
        codes += [401, 403]
    if has_body:
        codes += [408, 413, 415]
    if method in WRITES:
        codes += [409]
    return sorted(codes)


def problem_response(code: int) -> dict[str, Any]:
    out: dict[str, Any] = {
        "description": REASONS[code],
        "content": {"application/problem+json": {"schema": {"$ref": f"#/components/schemas/{PROBLEM}"}}},
    }
    if code in (429, 503):
        out["headers"] = RETRY_AFTER
    if code == 401:
        out["headers"] = {"WWW-Authenticate": {"schema": {"type": "string"}}}
    return out


def complete(spec: dict[str, Any], roles: dict[tuple[str, str], str]) -> dict[str, Any]:
    """Declare on every operation its problem responses (application/problem+json), its bearer
    security (every role but `public`) and the role it needs (`x-role`)."""
    components = spec.setdefault("components", {})
    components.setdefault("schemas", {})[PROBLEM] = PROBLEM_SCHEMA
    components.setdefault("securitySchemes", {})["bearer"] = {
        "type": "http",
        "scheme": "bearer",
        "description": "`robomemory token create`; required once the store holds a token",
    }
    for path, ops in spec.get("paths", {}).items():
        for method, op in ops.items():
            role = roles.get((path, method), "reader")
            op["x-role"] = role
            op["security"] = [] if role == "public" else [{"bearer": []}]
            responses = op.setdefault("responses", {})
            responses.pop("422", None)  # FastAPI's HTTPValidationError: this service answers problems
            for code in problem_codes(method, role, "requestBody" in op):
                responses.setdefault(str(code), problem_response(code))
    return spec


# ------------------------------------------------------------------------------ configured bounds
#: `{"x-settings": {"maximum": "max_rate"}}` in a schema: the bound the server checks against its
#: settings, declared as configured (`configured`), so a value the server refuses for it is
#: schema-invalid in the spec it serves
SETTINGS_KEY = "x-settings"


def from_settings(**bounds: str) -> dict[str, Any]:
    """`json_schema_extra` of a field bounded by settings: keyword -> setting name, e.g.
    `from_settings(maximum="max_rate")`."""
    return {SETTINGS_KEY: bounds}


def configured(node: Any, settings: Any) -> Any:
    """A copy of `node` with every `x-settings` marker replaced by its bounds (the tighter of a
    declared one and the setting's value, a default above a maximum lowered to it, as the routes
    do); a copy, since generated specs share `openapi_extra`."""
    if isinstance(node, list):
        return [configured(v, settings) for v in node]
    if not isinstance(node, dict):
        return node
    out = {k: configured(v, settings) for k, v in node.items() if k != SETTINGS_KEY}
    for keyword, name in (node.get(SETTINGS_KEY) or {}).items():
        value = getattr(settings, name)
        out[keyword] = value if keyword not in out else min(out[keyword], value)
        if keyword == "maximum" and isinstance(out.get("default"), int | float):  # a default the bound allows
            out["default"] = min(out["default"], value)
    return out


def install(app: FastAPI) -> None:
    """`app.openapi()` answers the completed spec (built once), its configured bounds those of
    `app.state.settings`."""
    from fastapi.openapi.utils import get_openapi

    from service.auth import api_routes, role_of

    def build() -> dict[str, Any]:
        if app.openapi_schema is None:
            spec = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
            roles = {(r.path_format, m.lower()): role_of(r) for r in api_routes(app) for m in r.methods}
            app.openapi_schema = configured(complete(spec, roles), app.state.settings)
        return app.openapi_schema

    app.openapi = build  # type: ignore[method-assign]
