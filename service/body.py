"""The request body's guards, size (`service.limits`) and pace (`service.timeouts`), as one plain
ASGI layer: a request without a body (most GETs) passes after one look at its headers.

The bound is chosen on the body's one `Content-Type` header (`service.limits.content_type`:
none or several are refused before reading), never on a header that may be missing or repeated.
The body is read through both: each chunk must come within the body timeout of the previous one
(408), and the bytes passed on must stay within the limit (413, at once when `content-length`
declares more). Either problem is the answer unless the response has started already.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Receive, Scope, Send

from service.limits import BodyTooLarge, HeaderProblem, body_limit, bodyless, content_type, counting, guarded, too_large
from service.timeouts import BodyTimedOut, body_timeout_problem, timed


class BodyGuard:
    def __init__(self, app: ASGIApp, limit: int, json_limit: int | None = None, seconds: float = 30.0):
        self.app, self.limit, self.seconds = app, limit, seconds
        self.json_limit = limit if json_limit is None else min(limit, json_limit)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or bodyless(scope.get("headers") or ()):
            await self.app(scope, receive, send)
            return
        raw = scope["headers"]
        try:
            limit, setting = body_limit(content_type(raw), self.limit, self.json_limit)
        except HeaderProblem as exc:
            await exc.problem.send(send)
            return
        lengths = [value for key, value in raw if key == b"content-length"]
        if any(v.isdigit() and int(v) > limit for v in lengths):
            await too_large(limit, setting).send(send)
            return
        problems = {
            BodyTooLarge: lambda: too_large(limit, setting),
            BodyTimedOut: lambda: body_timeout_problem(self.seconds),
        }
        await guarded(self.app, scope, counting(timed(receive, self.seconds), limit), send, problems)
