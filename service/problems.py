"""RFC 9457 problem details: the one error vocabulary of the service.

A `Problem` is raised anywhere in a route (or sent by middleware) and answered as
`application/problem+json`: `type`, `title`, `status`, `detail`, `errors` (one `{pointer,
detail}` per offending field, RFC 6901 pointers) and the request id. `Problem.at` is the usual
one-field refusal, `Problem.from_pydantic` a model's validation errors, `Problem.from_invalid`
a rejected memory. `install(app)` maps the exceptions of the layers below onto problems.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import Send

from memories.query.narrative import UnknownName
from memories.store.base import ConcurrentWrite, MemoryExists, MemoryNotFound, StoreUnavailable, VersionGone
from memories.store.scoped import Forbidden
from memories.validation import InvalidMemory, TooLarge, pointer
from service.logs import current_request_id

MEDIA_TYPE = "application/problem+json"
#: titles of rejected bodies that are not JSON at all (400, not 422)
UNREADABLE = ("Invalid JSON", "Empty body")


def _message(error: Mapping[str, Any]) -> str:
    return str(error["msg"]).removeprefix("Value error, ")


def joined(errors: Iterable[Mapping[str, Any]]) -> str:
    """The `detail` of several pointed errors: `pointer: detail; …` (`/` for the root)."""
    return "; ".join(f"{e['pointer'] or '/'}: {e['detail']}" for e in errors)


class Problem(Exception):
    """Raise anywhere in a route to answer with problem+json."""

    def __init__(
        self,
        status: int,
        title: str,
        detail: str | None = None,
        errors: list[dict[str, Any]] | None = None,
        *,
        headers: dict[str, str] | None = None,
        **extra: Any,
    ):
        super().__init__(detail or title)
        self.headers = headers or {}
        if errors is None:  # every problem names what it refuses; the request as a whole by default
            errors = [{"pointer": "", "detail": detail or title}]
        self.status, self.title, self.detail, self.errors, self.extra = status, title, detail, errors, extra

    @classmethod
    def at(
        cls,
        status: int,
        title: str,
        pointer: str,
        detail: str,
        *,
        summary: str | None = None,
        headers: dict[str, str] | None = None,
        **extra: Any,
    ) -> Problem:
        """One offending field: `errors` names it; `detail` is `summary`, else `pointer: detail`."""
        return cls(
            status,
            title,
            summary or joined([{"pointer": pointer, "detail": detail}]),
            errors=[{"pointer": pointer, "detail": detail}],
            headers=headers,
            **extra,
        )

    @classmethod
    def from_pydantic(
        cls, errors: Iterable[Mapping[str, Any]], title: str = "Invalid request", status: int = 422
    ) -> Problem:
        """Pydantic (or FastAPI) validation errors, one pointer each. A location starting with
        `body` points into the body itself (`/examples/2/memory`, not `/body/examples/…`);
        query and path parameters keep their prefix (`/query/limit`)."""
        pointed = [
            {"pointer": pointer(*(e["loc"][1:] if e["loc"][:1] == ("body",) else e["loc"])), "detail": _message(e)}
            for e in errors
        ]
        return cls(status, title, joined(pointed), errors=pointed)

    @classmethod
    def from_invalid(cls, exc: InvalidMemory) -> Problem:
        """A rejected memory or upload: every problem validation found, the first five in `detail`."""
        return cls(
            413 if isinstance(exc, TooLarge) else 400 if exc.title in UNREADABLE else 422,
            exc.title,
            "; ".join(f"{p.pointer or '/'}: {p.message}" for p in exc.problems[:5]),
            errors=[p.as_dict() for p in exc.problems],
        )

    def body(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": "about:blank", "title": self.title, "status": self.status}
        if self.detail:
            out["detail"] = self.detail
        out["errors"] = self.errors
        out.update(self.extra)
        rid = current_request_id()
        if rid is not None:
            out["request_id"] = rid
        return out

    def response(self) -> JSONResponse:
        return JSONResponse(self.body(), status_code=self.status, media_type=MEDIA_TYPE, headers=self.headers)

    async def send(self, send: Send) -> None:
        """Answer from plain ASGI middleware (no response object there)."""
        data = json.dumps(self.body()).encode()
        headers = [(b"content-type", MEDIA_TYPE.encode()), (b"content-length", str(len(data)).encode())]
        headers += [(k.lower().encode(), v.encode()) for k, v in self.headers.items()]
        await send({"type": "http.response.start", "status": self.status, "headers": headers})
        await send({"type": "http.response.body", "body": data})


class InvalidBody(RequestValidationError):
    """A JSON body that fails its model (`service.deps.json_body`), with the route's title."""

    def __init__(self, errors: Iterable[Any], title: str):
        super().__init__(list(errors))
        self.title = title


def install(app: FastAPI) -> None:
    """Register the handlers that turn exceptions into problem+json."""

    @app.exception_handler(Problem)
    async def _problem(_: Request, exc: Problem) -> JSONResponse:
        return exc.response()

    @app.exception_handler(InvalidMemory)
    async def _invalid(_: Request, exc: InvalidMemory) -> JSONResponse:
        return Problem.from_invalid(exc).response()

    @app.exception_handler(MemoryExists)
    async def _exists(_: Request, exc: MemoryExists) -> JSONResponse:
        detail = f"memory {exc.args[0]!r} is stored already; use ?replace=true"
        return Problem.at(409, "Memory exists", "/memory/id", "already stored", summary=detail).response()

    @app.exception_handler(UnknownName)
    async def _unknown_name(_: Request, exc: UnknownName) -> JSONResponse:
        return Problem.at(
            422, f"Unknown {exc.what}", f"/query/{exc.what}", str(exc), summary=str(exc), suggestions=exc.suggestions
        ).response()

    @app.exception_handler(MemoryNotFound)
    async def _missing(_: Request, exc: MemoryNotFound) -> JSONResponse:
        detail = f"no memory {exc.args[0]!r}"
        return Problem.at(404, "Memory not found", "", detail, summary=detail).response()

    @app.exception_handler(Forbidden)
    async def _forbidden(_: Request, exc: Forbidden) -> JSONResponse:
        detail = f"memory {exc.memory_id!r} is not for this token: {exc.reason}"
        return Problem.at(403, "Forbidden", "", detail, summary=detail).response()

    @app.exception_handler(ConcurrentWrite)
    async def _conflict(_: Request, exc: ConcurrentWrite) -> JSONResponse:
        detail = f"{exc}; the other write won, send yours again"
        return Problem.at(409, "Concurrent write", "", str(exc), summary=detail).response()

    @app.exception_handler(StoreUnavailable)
    async def _unavailable(_: Request, exc: StoreUnavailable) -> JSONResponse:
        retry = str(max(1, math.ceil(exc.retry_after)))
        summary = f"{exc}; retry in {retry} s"
        headers = {"Retry-After": retry}
        return Problem.at(503, "Store unavailable", "", str(exc), summary=summary, headers=headers).response()

    @app.exception_handler(VersionGone)
    async def _gone(_: Request, exc: VersionGone) -> JSONResponse:
        detail = "the memory was replaced or deleted while it was read; ask again"
        headers = {"Retry-After": "1"}
        return Problem.at(503, "Memory changed while read", "", detail, summary=detail, headers=headers).response()

    @app.exception_handler(RequestValidationError)
    async def _request(_: Request, exc: RequestValidationError) -> JSONResponse:
        return Problem.from_pydantic(exc.errors(), getattr(exc, "title", "Invalid request")).response()

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        title = detail = str(exc.detail)  # e.g. a multipart body without a boundary: the body as a whole
        headers = dict(exc.headers or {})
        if exc.status_code == 405:  # every method of the path, not only the first route's
            from service.routing import allowed_methods

            allow = allowed_methods(request.app.router.routes, request.scope)
            headers["Allow"] = ", ".join(allow)
            detail = f"{request.method} is not answered here; use {', '.join(allow)}"
        errors = [{"pointer": "", "detail": detail}]
        return Problem(exc.status_code, title, None if detail == title else detail, errors, headers=headers).response()
