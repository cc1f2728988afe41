"""Run Python work with a time limit that actually stops it.

A thread cannot be killed, but Python can raise an exception in another thread at its next
bytecode (`PyThreadState_SetAsyncExc`). `run_with_timeout` runs the work in a thread of its own
and, when the limit passes, raises `Interrupted` inside it: pure-Python work (the JSON query
language walking memories, rows and poses) stops within microseconds, native calls (one
SQLite statement, one numpy operation) when they return. The work must be read-only or keep
its state consistent under an exception (`with` blocks, no half-updated shared structures):
the query language only reads the store.

Fail closed: `PyThreadState_SetAsyncExc` is CPython's C API, reached through `ctypes.pythonapi`.
An interpreter without it (not CPython) makes `require_async_exc` raise `InterruptUnsupported`,
which `service.app.create_app` calls, so the service refuses to start rather than run queries
it cannot stop; a call that reaches no thread (the API changed under us) raises it too.
"""

from __future__ import annotations

import ctypes
import threading
from collections.abc import Callable
from contextvars import copy_context
from typing import TypeVar

T = TypeVar("T")


class Interrupted(Exception):
    """The work ran past its time limit and was stopped."""

    def __init__(self, seconds: float):
        super().__init__(f"stopped after {seconds:g} s")
        self.seconds = seconds


class InterruptUnsupported(RuntimeError):
    """This interpreter cannot raise an exception in another thread: no query time limit."""


#: the C function (`ctypes.pythonapi`'s attribute) that raises in another thread
ASYNC_EXC = "PyThreadState_SetAsyncExc"


def require_async_exc() -> Callable[..., int]:
    """CPython's `PyThreadState_SetAsyncExc`, or `InterruptUnsupported`."""
    api = getattr(ctypes, "pythonapi", None)
    call = getattr(api, ASYNC_EXC, None) if api is not None else None
    if call is None:
        raise InterruptUnsupported(
            f"this interpreter has no {ASYNC_EXC} (CPython's C API): queries could not be stopped at "
            "ROBOMEMORY_QUERY_TIMEOUT; run the service on CPython"
        )
    call.argtypes = [ctypes.c_ulong, ctypes.py_object]
    call.restype = ctypes.c_int
    return call  # type: ignore[no-any-return]


def _raise_in(thread: threading.Thread, exc: type[BaseException]) -> None:
    assert thread.ident is not None
    call = require_async_exc()
    changed = call(thread.ident, exc)
    if changed != 1:
        if changed > 1:  # as CPython's documentation says: undo, it reached more than one thread
            call(thread.ident, None)
        raise InterruptUnsupported(f"{ASYNC_EXC} reached {changed} threads, not the one running the work")


def run_with_timeout(work: Callable[[], T], seconds: float) -> T:
    """`work()` in a thread of its own; `Interrupted` once `seconds` have passed (the work is
    stopped, not abandoned). Call it from a worker thread: it blocks while the work runs."""
    result: list[T] = []
    error: list[BaseException] = []
    done = threading.Event()
    state = threading.Lock()  # held while `done` is decided, so the interruption cannot land late
    context = copy_context()  # the request id and log context go along

    def target() -> None:
        try:
            try:
                out = context.run(work)
            finally:
                with state:
                    done.set()
            result.append(out)
        except BaseException as exc:  # noqa: BLE001 - handed to the caller below
            error.append(exc)

    thread = threading.Thread(target=target, name="interruptible", daemon=True)
    thread.start()
    if not done.wait(seconds):
        with state:
            if not done.is_set():
                _raise_in(thread, _Stop)
    thread.join()
    if error:
        if isinstance(error[0], _Stop):
            raise Interrupted(seconds) from None
        raise error[0]
    return result[0]


class _Stop(BaseException):
    """Raised inside the worker thread; a BaseException so that `except Exception` in the work
    does not swallow it."""
