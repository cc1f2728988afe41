"""Request-body size limits, so oversized uploads never reach parsing (`service.body` applies them).

A JSON body has its own, smaller bound (`max_json`: decoded JSON costs many times its size in
memory); every other body, multipart uploads of `.npz` parts included, may be `max_body`.

Which bound holds is decided on the body's one `Content-Type` header, never trusting it to be
absent or repeated: a body must have exactly one (`content_type`; none is a 415, two a 400, both
before a byte is read), and only the upload types in `UPLOAD_MEDIA` get `max_body`. JSON, an
`application/sparql-query` text and any other type are held to `max_json`, so no header makes a
route read a bigger document than `max_json` (the routes' own type check refuses what they do
not declare).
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


#: body types that may be as large as `max_body` (uploads: files and archives, multipart with
#: `.npz` parts); every other body is held to `max_json`
UPLOAD_MEDIA = frozenset(
    {
        b"multipart/form-data",
        b"application/octet-stream",
        b"application/rdf+xml",
        b"application/xml",
        b"text/xml",
        b"text/turtle",
        b"application/bson",
        b"application/zip",
        b"application/x-tar",
        b"application/gzip",
    }
)


class HeaderProblem(Exception):
    """A body's headers that no bound can be chosen on: the problem to answer."""

    def __init__(self, problem: Problem):
        super().__init__("a body without one content type")
        self.problem = problem


def media_of(content_type: bytes | None) -> bytes:
    """The media type of a `Content-Type` value (parameters dropped, lower case)."""
    return (content_type or b"").split(b";")[0].strip().lower()


def is_json(content_type: bytes | None) -> bool:
    media = media_of(content_type)
    return media == b"application/json" or media.endswith(b"+json")


def content_type(headers: Iterable[tuple[bytes, bytes]]) -> bytes:
    """The one `Content-Type` of a request with a body; a `HeaderProblem` for none or several
    (a reader taking the first and a guard taking the last must never see two types)."""
    found = [value for key, value in headers if key == b"content-type"]
    if len(found) == 1 and not media_of(found[0]):  # `Content-Type:` with nothing in it
        found = []
    if len(found) == 1:
        return found[0]
    pointer = "/header/content-type"
    if not found:
        detail = "a request body needs a Content-Type header"
        raise HeaderProblem(Problem.at(415, "Unsupported media type", pointer, detail, summary=detail))
    detail = f"{len(found)} Content-Type headers; send exactly one"
    raise HeaderProblem(Problem.at(400, "Ambiguous content type", pointer, detail, summary=detail))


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


def body_limit(content_type: bytes, limit: int, json_limit: int) -> tuple[int, str]:
    """(the byte limit of a request's body, the setting that sets it): uploads (`UPLOAD_MEDIA`)
    may be `limit`; every other body, JSON above all, `json_limit` (at most `limit`)."""
    if media_of(content_type) in UPLOAD_MEDIA:
        return limit, "ROBOMEMORY_MAX_BODY"
    return json_limit, "ROBOMEMORY_MAX_JSON"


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
