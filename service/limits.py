"""Request-body size limits, so oversized uploads never reach parsing (`service.body` applies them).

A JSON body has its own, smaller bound (`max_json`: decoded JSON costs many times its size in
memory); every other body, multipart uploads of `.npz` parts included, may be `max_body`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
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


def counting(receive: Receive, limit: int) -> Receive:
    """`receive` raising `BodyTooLarge` once the body it has passed on exceeds `limit` bytes."""
    seen = 0

    async def counting_receive() -> Message:
        nonlocal seen
        message = await receive()
        if message["type"] == "http.request":
            seen += len(message.get("body", b""))
            if seen > limit:
                raise BodyTooLarge
        return message

    return counting_receive


def body_limit(headers: Mapping[bytes, bytes], limit: int, json_limit: int) -> tuple[int, str]:
    """(the byte limit of a request's body, the setting that sets it): JSON has its own
    (`json_limit`, at most `limit`)."""
    if is_json(headers.get(b"content-type")):
        return json_limit, "ROBOMEMORY_MAX_JSON"
    return limit, "ROBOMEMORY_MAX_BODY"


async def guarded(
    app: ASGIApp,
    scope: Scope,
    receive: Receive,
    send: Send,
    problems: Mapping[type[BaseException], Callable[[], Problem]],
) -> None:
    """Run `app` on a guarded `receive` that raises one of the `problems`' errors to abort the
    request: the client then gets its problem, unless the response has started already (the
    connection just ends)."""
    started = False

    async def tracking_send(message: dict[str, Any]) -> None:
        nonlocal started
        if message["type"] == "http.response.start":
            started = True
        await send(message)

    try:
        await app(scope, receive, tracking_send)
    except Exception as exc:
        problem = next((p for error, p in problems.items() if raised(exc, error)), None)
        if problem is None:
            raise
        if not started:
            await problem().send(send)
