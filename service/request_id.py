"""Request ids as plain ASGI middleware: one id per request, in the logs, headers and problems.

The outermost middleware takes the caller's `X-Request-ID` (when it is a short token: it ends
up in logs and JSON bodies) or makes one, and keeps it in `service.logs.REQUEST_ID` while the
request is answered. It echoes the id in the response header, writes the one access line (with
the id, which uvicorn's own access line cannot have), and is the last word on an unexpected
exception: its traceback goes to the log, the client gets a 500 problem naming the request id.
"""

from __future__ import annotations

import logging
import random
import re
import time

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.logs import REQUEST_ID
from service.problems import Problem

log = logging.getLogger("robomemory.errors")
access = logging.getLogger("robomemory.access")

HEADER = b"x-request-id"
_ACCEPTED_ID = re.compile(r"^[A-Za-z0-9._:-]{1,128}$")


def incoming_id(scope: Scope) -> str:
    """The caller's id when it is acceptable, else a fresh one."""
    for key, value in scope.get("headers") or ():
        if key == HEADER:
            text = value.decode("latin-1")
            if _ACCEPTED_ID.match(text):
                return text
    # 128 random bits like uuid4().hex, from the process's generator (seeded from the OS, reseeded
    # in a forked worker): an id names a request, it guards nothing, so no system call per request
    return random.randbytes(16).hex()


class RequestId:
    def __init__(self, app: ASGIApp):
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        rid = incoming_id(scope)
        token = REQUEST_ID.set(rid)
        started = time.perf_counter()
        status = 500
        response_started = False

        async def send_with_id(message: Message) -> None:
            nonlocal status, response_started
            if message["type"] == "http.response.start":
                status, response_started = message["status"], True
                message = {**message, "headers": [*message.get("headers", ()), (HEADER, rid.encode())]}
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        except Exception:
            log.exception("unexpected error answering %s %s", scope.get("method"), scope.get("path"))
            if not response_started:
                problem = Problem(
                    500, "Internal server error", f"an unexpected error; the service log has it under {rid}"
                )
                await problem.send(send_with_id)
        finally:
            elapsed_ms = (time.perf_counter() - started) * 1000
            access.info("%s %s %s %.1f ms", scope.get("method"), scope.get("path"), status, elapsed_ms)
            REQUEST_ID.reset(token)
