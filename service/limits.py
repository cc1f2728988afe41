"""Request-body size limits as plain ASGI middleware, so oversized uploads never reach parsing.

A JSON body has its own, smaller bound (`max_json`: decoded JSON costs many times its size in
memory); every other body, multipart uploads of `.npz` parts included, may be `max_body`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.problems import Problem


class BodyTooLarge(Exception):
    pass


def raised(exc: BaseException, kind: type[BaseException]) -> bool:
    """Whether `exc` is a `kind`, or an exception group (anyio task groups) holding one."""
    if isinstance(exc, kind):
        return True
    if isinstance(exc, BaseExceptionGroup):
        return any(raised(e, kind) for e in exc.exceptions)
    return False


def too_large(limit: int, setting: str = "ROBOMEMORY_MAX_BODY") -> Problem:
    detail = f"the body exceeds the limit of {limit} bytes ({setting})"
    return Problem.at(413, "Request body too large", "", f"more than {limit} bytes", summary=detail)


def bodyless(headers: Iterable[tuple[bytes, bytes]]) -> bool:
    """Whether a request (its ASGI header list) has no body: HTTP/1.1 sends one only with a
    `content-length` (other than 0) or a `transfer-encoding`, so there is nothing to count or
    time (most GETs). One pass over the list, no dict of it: every request asks."""
    for key, value in headers:
        if key == b"transfer-encoding" or (key == b"content-length" and value != b"0"):
            return False
    return True


def is_json(content_type: bytes | None) -> bool:
    media = (content_type or b"").split(b";")[0].strip().lower()
    return media == b"application/json" or media.endswith(b"+json")


class BodyLimit:
    def __init__(self, app: ASGIApp, limit: int, json_limit: int | None = None):
        self.app, self.limit = app, limit
        self.json_limit = limit if json_limit is None else min(limit, json_limit)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        if bodyless(scope.get("headers") or ()):
            await self.app(scope, receive, send)
            return
        headers = dict(scope["headers"])
        json_body = is_json(headers.get(b"content-type"))
        limit = self.json_limit if json_body else self.limit
        setting = "ROBOMEMORY_MAX_JSON" if json_body else "ROBOMEMORY_MAX_BODY"
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await too_large(limit, setting).send(send)
            return
        seen = 0

        async def counting_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise BodyTooLarge
            return message

        await guarded(self.app, scope, counting_receive, send, BodyTooLarge, lambda: too_large(limit, setting))


async def guarded(
    app: ASGIApp,
    scope: Scope,
    receive: Receive,
    send: Send,
    error: type[BaseException],
    problem: Callable[[], Problem],
) -> None:
    """Run `app` on a guarded `receive` that raises `error` to abort the request: the client then
    gets `problem()`, unless the response has started already (the connection just ends)."""
    started = False

    async def tracking_send(message: dict[str, Any]) -> None:
        nonlocal started
        if message["type"] == "http.response.start":
            started = True
        await send(message)

    try:
        await app(scope, receive, tracking_send)
    except Exception as exc:
        if not raised(exc, error):
            raise
        if not started:
            await problem().send(send)
