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

Only routes of that shape can be lean: path and scalar query parameters, the `Request`, an
answer the endpoint encodes itself, guards that take nothing but the request. Any other shape
(a body, a sequence parameter, a guard with parameters of its own, a plain function) gets
FastAPI's standard handler, so leanness never changes behaviour. Dependency overrides are not
consulted on lean routes.
"""

from __future__ import annotations

import inspect
from collections.abc import Awaitable, Callable, Coroutine, Mapping
from copy import deepcopy
from dataclasses import dataclass
from typing import Any, get_type_hints

from fastapi import routing
from fastapi.dependencies.models import Dependant
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from starlette.requests import Request
from starlette.responses import Response
from starlette.types import ASGIApp, Receive, Scope, Send

Handler = Callable[[Request], Coroutine[Any, Any, Response]]
Guard = Callable[[Request], Awaitable[Any]]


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


def _scalar(field: Any) -> bool:
    """A parameter read as one string (not a list of repeated ones)."""
    from fastapi._compat import field_annotation_is_sequence

    return not field_annotation_is_sequence(field.field_info.annotation)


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


def lean_handler(dependant: Dependant) -> Handler | None:
    """The lean handler of a route's (effective) dependant, or None when its shape needs FastAPI's."""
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


def lean_app(handler: Handler) -> ASGIApp:
    """The ASGI app of a lean route: the handler's answer, sent. FastAPI's (`request_response`)
    also opens two exit stacks per request, for dependencies with `yield` and uploaded files (a
    lean route has neither), and answers exceptions with the app's handlers, which
    `ExceptionMiddleware` does around the router anyway, with the same handlers."""

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        response = await handler(Request(scope, receive, send))
        await response(scope, receive, send)

    return app


class LeanRoute(APIRoute):
    """An `APIRoute` answered by `lean_handler` when its shape allows (see the module docstring).

    FastAPI builds a route's handler when the route is declared, from the route's dependant, and
    again once per inclusion of its router, from the inclusion's effective dependant (the app-wide
    guards among its dependencies). The lean handler runs exactly the dependencies of the
    dependant it is built from, so each is lean or standard on its own: a route declared on the
    app's router (`service.routing`) is served with its own dependant (and by `lean_app`, unless
    it has a body limit of its own), an included one with the inclusion's.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._own_lean: Handler | None = None
        super().__init__(*args, **kwargs)
        if self._own_lean is not None and self.max_body_size is None:
            self.app = lean_app(self._own_lean)

    def get_route_handler(self) -> Handler:
        standard = super().get_route_handler()
        # FastAPI keeps the inclusion being built in a context variable of its routing module
        context = getattr(routing, "_effective_route_context_var", None)
        effective = context.get() if context is not None else None
        if effective is None:
            dependant = getattr(self, "dependant", None)
        elif getattr(effective, "original_route", None) is self:
            dependant = getattr(effective, "dependant", None)
        else:
            return standard
        handler = lean_handler(dependant) if isinstance(dependant, Dependant) else None
        if handler is None:
            return standard
        self.lean_dependants = [*getattr(self, "lean_dependants", ()), dependant]
        if effective is None:
            self._own_lean = handler
        return handler


def served_lean(route: Any) -> bool:
    """Whether a route as an app serves it (a `RouteContext` of `fastapi.routing.iter_route_contexts`,
    or a route itself) has the lean handler: its effective dependant is one a lean handler was
    built from."""
    original = getattr(route, "original_route", route)
    dependant = getattr(route, "dependant", None)
    return any(d is dependant for d in getattr(original, "lean_dependants", ()))
