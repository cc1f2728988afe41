"""Read timeouts: a client must send its headers, and keep its body coming, within bounds.

uvicorn closes idle keep-alive connections, but a client that sends a byte now and then (or
nothing at all after connecting) holds its connection and a slot of the server forever. Two
guards close that:

* `header_timeout_protocol(seconds)`: uvicorn's httptools protocol with a timer from the first
  byte of a request (or from the connection itself) to the end of its headers; when it fires
  the client gets a 408 and the connection is closed.
* `timed(receive, seconds)` (applied by `service.body`): each chunk of a request body must
  arrive within `seconds` of the previous one (and the first within `seconds` of the headers),
  else 408.

Fail closed: the protocol subclasses uvicorn's `HttpToolsProtocol`, an internal class, and
relies on four of its methods being the ones uvicorn and httptools call (`connection_made`,
`connection_lost`, `on_message_begin`, `on_headers_complete`: asyncio's and httptools' callback
names). Its loop and transport are its own (`asyncio.get_running_loop()`, the transport handed
to `connection_made`). An uvicorn without the class or those methods makes
`header_timeout_protocol` raise `ProtocolUnsupported`, so `serve` refuses to start rather than
serve without the header timeout.
"""

from __future__ import annotations

import asyncio
import json
from typing import Any

from starlette.types import Message, Receive

from service.problems import MEDIA_TYPE, Problem

#: where uvicorn keeps its httptools protocol, and the methods the subclass overrides
UVICORN_PROTOCOL = ("uvicorn.protocols.http.httptools_impl", "HttpToolsProtocol")
OVERRIDDEN = ("connection_made", "connection_lost", "on_message_begin", "on_headers_complete")


class ProtocolUnsupported(RuntimeError):
    """The installed uvicorn lacks what the header timeout relies on: `serve` refuses to start."""


def uvicorn_protocol() -> type:
    """uvicorn's httptools protocol class, checked to have the methods the subclass overrides."""
    import importlib

    import uvicorn

    module, name = UVICORN_PROTOCOL
    try:
        base = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise ProtocolUnsupported(
            f"uvicorn {uvicorn.__version__} has no {module}.{name} ({exc}): the header timeout "
            "(ROBOMEMORY_HEADER_TIMEOUT) cannot be applied; install a uvicorn (with httptools) within the "
            "range pyproject.toml declares"
        ) from None
    missing = [m for m in OVERRIDDEN if not callable(getattr(base, m, None))]
    if not isinstance(base, type) or missing:
        raise ProtocolUnsupported(
            f"uvicorn {uvicorn.__version__}: {module}.{name} no longer has {', '.join(missing) or 'a class'}: "
            "the header timeout cannot be applied; install a uvicorn within the range pyproject.toml declares"
        )
    return base


class BodyTimedOut(Exception):
    pass


def body_timeout_problem(seconds: float) -> Problem:
    detail = f"the request body stalled for more than {seconds:g} s (ROBOMEMORY_BODY_TIMEOUT)"
    return Problem.at(408, "Request timeout", "", detail, summary=detail)


def timed(receive: Receive, seconds: float) -> Receive:
    """`receive` raising `BodyTimedOut` when a chunk of the body takes over `seconds` to come
    (after the body, only a disconnect comes, whenever it comes)."""
    body_done = False

    async def timed_receive() -> Message:
        nonlocal body_done
        if body_done:
            return await receive()
        try:
            message = await asyncio.wait_for(receive(), seconds)
        except TimeoutError:
            raise BodyTimedOut from None
        if message["type"] != "http.request" or not message.get("more_body", False):
            body_done = True
        return message

    return timed_receive


def header_timeout_protocol(seconds: float) -> type:
    """uvicorn's `http=` protocol class closing connections whose headers take over `seconds`
    (`ProtocolUnsupported` if the installed uvicorn lacks what it relies on)."""
    base: Any = uvicorn_protocol()

    class HeaderTimeoutProtocol(base):  # type: ignore[misc]
        header_timeout = seconds

        def connection_made(self, transport: asyncio.Transport) -> None:
            self._header_timer: asyncio.TimerHandle | None = None
            self._header_transport = transport
            self._header_loop = asyncio.get_running_loop()
            super().connection_made(transport)
            self._arm_header_timer()

        def _arm_header_timer(self) -> None:
            if self._header_timer is None:
                self._header_timer = self._header_loop.call_later(self.header_timeout, self._headers_too_slow)

        def _disarm_header_timer(self) -> None:
            if self._header_timer is not None:
                self._header_timer.cancel()
                self._header_timer = None

        def on_message_begin(self) -> None:
            super().on_message_begin()
            self._arm_header_timer()

        def on_headers_complete(self) -> None:
            self._disarm_header_timer()
            super().on_headers_complete()

        def connection_lost(self, exc: Exception | None) -> None:
            self._disarm_header_timer()
            super().connection_lost(exc)

        def _headers_too_slow(self) -> None:
            self._header_timer = None
            transport = self._header_transport
            if transport.is_closing():
                return
            detail = f"the request headers took longer than {self.header_timeout:g} s (ROBOMEMORY_HEADER_TIMEOUT)"
            body = json.dumps(Problem.at(408, "Request timeout", "", detail, summary=detail).body()).encode()
            head = (
                f"HTTP/1.1 408 Request Timeout\r\ncontent-type: {MEDIA_TYPE}\r\n"
                f"content-length: {len(body)}\r\nconnection: close\r\n\r\n"
            ).encode()
            transport.write(head + body)
            transport.close()

    return HeaderTimeoutProtocol


def __getattr__(name: str) -> Any:
    """`WorkerProtocol`: the header-timeout protocol of the settings, which uvicorn imports by
    name in each worker process of `serve --workers N` (a class made in the parent would not
    pickle across to them)."""
    if name == "WorkerProtocol":
        from service.config import Settings

        return header_timeout_protocol(Settings().header_timeout)
    raise AttributeError(name)
