"""The request body's guards, size (`service.limits`) and pace (`service.timeouts`), as one plain
ASGI layer: a request without a body (most GETs) passes after one look at its headers.

The body is read through both: each chunk must come within the body timeout of the previous one
(408), and the bytes passed on must stay within the limit (413, at once when `content-length`
declares more). Either problem is the answer unless the response has started already.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Receive, Scope, Send

from service.limits import BodyTooLarge, body_limit, bodyless, counting, guarded, too_large
from service.timeouts import BodyTimedOut, body_timeout_problem, timed


class BodyGuard:
    def __init__(self, app: ASGIApp, limit: int, json_limit: int | None = None, seconds: float = 30.0):
        self.app, self.limit, self.seconds = app, limit, seconds
        self.json_limit = limit if json_limit is None else min(limit, json_limit)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or bodyless(scope.get("headers") or ()):
            await self.app(scope, receive, send)
            return
        headers = dict(scope["headers"])
        limit, setting = body_limit(headers, self.limit, self.json_limit)
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await too_large(limit, setting).send(send)
            return
        problems = {
            BodyTooLarge: lambda: too_large(limit, setting),
            BodyTimedOut: lambda: body_timeout_problem(self.seconds),
        }
        await guarded(self.app, scope, counting(timed(receive, self.seconds), limit), send, problems)
