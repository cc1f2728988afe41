"""Lean routes: the hot read paths (a pose, a listing page) without FastAPI's per-request
dependency solving.

Per request FastAPI re-derives, for every parameter, what kind of annotation it has and where
its value comes from, and walks every dependency through the same machinery: for a pose lookup
that was half of the route's time, five times the lookup. A `LeanRoute` is an
`APIRoute` (the same declaration, OpenAPI document, strict query check and error answers) whose
handler does that work once, when the route is built:

* the dependencies the route is reached with (the app-wide guards: caller, origin, rate,
  unknown query parameters) are awaited in order, each with the request;
* each path and query parameter is read by name and validated by FastAPI's own field (the same
  pydantic validation, the same `RequestValidationError`, so the same problem+json pointers);
* the endpoint, a coroutine declared to answer a `Response`, is awaited with them.

Only routes of that shape can be lean: path and scalar query parameters (str, int, float,
bool, an Enum or a Literal, optional or not), the `Request`, an answer the endpoint encodes
itself, guards that take nothing but the request. Any other shape (a body, a sequence
parameter, a query-parameter model, a parameter with a validation alias, a guard with
parameters of its own, a plain function) gets FastAPI's standard handler.

What differs from FastAPI, exactly:

* `app.dependency_overrides`: while the app holds any override, lean routes answer through
  FastAPI's standard handler (so overrides behave as in FastAPI; only the speed differs);
* a repeated scalar query parameter: the last value is read, as FastAPI reads it;
* a route included with `include_router` (not declared on the app's router, as
  `service.routing` declares ours) is served by FastAPI's standard handler: only the handler
  FastAPI builds while the route is declared is lean, from the route's own dependant.

Fail closed: no private name of FastAPI is read. What is read of FastAPI's public-but-internal
structures (`Dependant` and its fields, listed in `DEPENDANT_FIELDS` / `FIELD_ATTRIBUTES`) is
checked when the route is built; a FastAPI that lacks any of it makes the route refuse to
build (`LeanUnsupported`, at start-up), never a handler that skips a guard.
"""

from __future__ import annotations

import enum
import inspect
import types
import typing
from collections.abc import Awaitable, Callable, Coroutine, Mapping
from copy import deepcopy
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Union, get_args, get_origin, get_type_hints

from fastapi.dependencies.models import Dependant
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute, request_response
from starlette.requests import Request
from starlette.responses import Response
from starlette.types import ASGIApp, Receive, Scope, Send

Handler = Callable[[Request], Coroutine[Any, Any, Response]]
Guard = Callable[[Request], Awaitable[Any]]


#: what the lean handler reads of a `Dependant` (checked when a route is built)
DEPENDANT_FIELDS = (
    "path_params",
    "query_params",
    "header_params",
    "cookie_params",
    "body_params",
    "dependencies",
    "call",
    "request_param_name",
    "websocket_param_name",
    "http_connection_param_name",
    "response_param_name",
    "background_tasks_param_name",
    "security_scopes_param_name",
)
#: what it reads of each parameter's field
FIELD_ATTRIBUTES = ("name", "alias", "field_info", "validate")
#: annotations read as one string and validated as FastAPI validates them
SCALARS = (str, int, float, bool)


class LeanUnsupported(RuntimeError):
    """The installed FastAPI lacks what a lean route reads: the route refuses to build."""


def check_fastapi(dependant: Any) -> None:
    """Raise `LeanUnsupported` unless `dependant` (and its parameters' fields) have every
    attribute the lean handler reads."""
    missing = [name for name in DEPENDANT_FIELDS if not hasattr(dependant, name)]
    fields = [*getattr(dependant, "path_params", ()), *getattr(dependant, "query_params", ())]
    missing += sorted({f"field.{a}" for f in fields for a in FIELD_ATTRIBUTES if not hasattr(f, a)})
    if missing:
        import fastapi

        raise LeanUnsupported(
            f"FastAPI {fastapi.__version__}: a route's Dependant no longer has {', '.join(missing)} "
            "(service.lean reads them); install a FastAPI within the range pyproject.toml declares"
        )


#: defaults shared as they are (FastAPI deep-copies a default per request; these cannot change)
_IMMUTABLE = (type(None), bool, int, float, str, bytes)


@dataclass(frozen=True)
class Param:
    """One path or query parameter, read and validated the way FastAPI reads it."""

    name: str  # the endpoint's argument
    alias: str  # the name in the URL
    where: str  # "path" or "query"
    field: Any  # FastAPI's ModelField: `validate(value, {}, loc=...)`
    required: bool
    #: the default when it is one constant, shared as it is (FastAPI deep-copies the default per
    #: request, which only a mutable default or a factory needs)
    constant: bool
    default: Any

    @classmethod
    def of(cls, field: Any, where: str) -> Param:
        info = field.field_info
        required = info.is_required()
        constant = not required and info.default_factory is None and isinstance(info.default, _IMMUTABLE)
        return cls(field.name, field.alias, where, field, required, constant, info.default if constant else None)

    def read(self, received: Mapping[str, Any], values: dict[str, Any], errors: list[Any]) -> None:
        raw = received.get(self.alias)
        if raw is None:
            if self.required:
                loc = (self.where, self.alias)
                errors.append({"type": "missing", "loc": loc, "msg": "Field required", "input": None})
                return
            default = self.default if self.constant else deepcopy(self.field.default)
            if not self.field.field_info.validate_default:
                values[self.name] = default
                return
            raw = default
        value, problems = self.field.validate(raw, {}, loc=(self.where, self.alias))
        if problems:
            errors.extend(problems)
        else:
            values[self.name] = value


def scalar_annotation(annotation: Any) -> bool:
    """A type read from one string: `SCALARS`, an Enum, a Literal of them, optional or not (a
    list, a model or anything else is left to FastAPI)."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return scalar_annotation(get_args(annotation)[0])
    if origin is Union or origin is types.UnionType:
        return all(a is type(None) or scalar_annotation(a) for a in get_args(annotation))
    if origin is Literal:
        return all(isinstance(a, SCALARS) for a in get_args(annotation))
    if origin is not None or annotation is typing.Any:
        return False
    return isinstance(annotation, type) and (annotation in SCALARS or issubclass(annotation, enum.Enum))


def _scalar(field: Any) -> bool:
    """A parameter read as one string by its one alias (not a list, a model, another alias)."""
    info = field.field_info
    return getattr(info, "validation_alias", None) is None and scalar_annotation(info.annotation)


def _guard(dep: Dependant) -> Guard | None:
    """A dependency that takes nothing but the request, as a coroutine of it (None: another shape)."""
    own = (dep.path_params, dep.query_params, dep.header_params, dep.cookie_params, dep.body_params)
    if any(own) or dep.dependencies or not inspect.iscoroutinefunction(dep.call) or dep.request_param_name is None:
        return None
    name, call = dep.request_param_name, dep.call
    params = list(inspect.signature(call).parameters.values())
    positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    if len(params) == 1 and params[0].name == name and params[0].kind in positional:
        return call  # takes the request alone: called with it as it is
    return lambda request: call(**{name: request})


def _answers_response(endpoint: Callable[..., Any]) -> bool:
    """A coroutine declared to answer a `Response` (so nothing is left for FastAPI to encode)."""
    if not inspect.iscoroutinefunction(endpoint):
        return False
    try:
        answer = get_type_hints(endpoint).get("return")
    except (NameError, TypeError):
        return False
    return isinstance(answer, type) and issubclass(answer, Response)


def lean_handler(
    dependant: Dependant, standard: Handler | None = None, overrides: Callable[[], Any] | None = None
) -> Handler | None:
    """The lean handler of a route's dependant, or None when its shape needs FastAPI's. While
    `overrides()` (the app's `dependency_overrides`) holds anything, requests go to `standard`."""
    check_fastapi(dependant)
    for dep in dependant.dependencies:
        check_fastapi(dep)
    guards = [_guard(d) for d in dependant.dependencies]
    endpoint = dependant.call
    lean = (
        endpoint is not None
        and all(g is not None for g in guards)
        and _answers_response(endpoint)
        and not (dependant.header_params or dependant.cookie_params or dependant.body_params)
        and not (dependant.response_param_name or dependant.background_tasks_param_name)
        and not (dependant.websocket_param_name or dependant.http_connection_param_name)
        and not dependant.security_scopes_param_name
        and all(_scalar(f) for f in dependant.query_params)
    )
    if not lean or endpoint is None:
        return None
    path = [Param.of(f, "path") for f in dependant.path_params]
    query = [Param.of(f, "query") for f in dependant.query_params]
    request_name = dependant.request_param_name
    checks = [g for g in guards if g is not None]

    async def handler(request: Request) -> Response:
        if standard is not None and overrides is not None and overrides():
            return await standard(request)
        for check in checks:
            await check(request)
        values: dict[str, Any] = {}
        errors: list[Any] = []
        if path:
            matched = request.path_params
            for p in path:
                p.read(matched, values, errors)
        if query:
            received = dict(request.query_params.items())  # the last of repeated ones, as FastAPI reads
            for p in query:
                p.read(received, values, errors)
        if errors:
            raise RequestValidationError(errors)
        if request_name is not None:
            values[request_name] = request
        answer: Response = await endpoint(**values)
        return answer

    return handler


def lean_app(handler: Handler, standard: ASGIApp | None = None, overrides: Callable[[], Any] | None = None) -> ASGIApp:
    """The ASGI app of a lean route: the handler's answer, sent. FastAPI's (`request_response`)
    also opens two exit stacks per request, for dependencies with `yield` and uploaded files (a
    lean route has neither), and answers exceptions with the app's handlers, which
    `ExceptionMiddleware` does around the router anyway, with the same handlers. While
    `overrides()` holds anything, requests go to `standard` (FastAPI's app of the route)."""

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        if standard is not None and overrides is not None and overrides():
            await standard(scope, receive, send)  # FastAPI's app, which reads the overrides
            return
        response = await handler(Request(scope, receive, send))
        await response(scope, receive, send)

    return app


class LeanRoute(APIRoute):
    """An `APIRoute` answered by `lean_handler` when its shape allows (see the module docstring).

    FastAPI builds a route's handler when the route is declared, from the route's own dependant
    (with the dependencies of the router it is declared on: the app-wide guards for a route
    declared on the app's router, as `service.routing` declares ours), and may build it again
    for each inclusion of its router, with the inclusion's dependencies. Only the first is lean:
    any later build gets FastAPI's standard handler, whatever the installed FastAPI passes to
    it, so a lean handler never runs fewer guards than FastAPI's would.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._own_lean: Handler | None = None
        self._standard: Handler | None = None
        self._declaring = True
        try:
            super().__init__(*args, **kwargs)
        finally:
            self._declaring = False
        if self._own_lean is not None and self._standard is not None and self.max_body_size is None:
            self.app = lean_app(self._own_lean, request_response(self._standard), self._overrides)

    def _overrides(self) -> Any:
        provider = self.dependency_overrides_provider
        return getattr(provider, "dependency_overrides", None) if provider is not None else None

    def get_route_handler(self) -> Handler:
        standard = super().get_route_handler()
        if not self._declaring or self._own_lean is not None:
            return standard  # an inclusion's build (or a build FastAPI asks again): FastAPI's own
        dependant = getattr(self, "dependant", None)
        if not isinstance(dependant, Dependant):
            raise LeanUnsupported(f"{self.path}: FastAPI's route has no Dependant (service.lean reads it)")
        handler = lean_handler(dependant, standard, self._overrides)
        if handler is None:
            return standard
        self.lean_dependants = [dependant]
        self._own_lean, self._standard = handler, standard
        return handler


def served_lean(route: Any) -> bool:
    """Whether a route as an app serves it (a `RouteContext` of `fastapi.routing.iter_route_contexts`,
    or a route itself) has the lean handler: its effective dependant is one a lean handler was
    built from."""
    original = getattr(route, "original_route", route)
    dependant = getattr(route, "dependant", None)
    return any(d is dependant for d in getattr(original, "lean_dependants", ()))
