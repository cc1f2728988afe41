"""A process-wide budget of decoded bytes in flight, so concurrent uploads cannot add up.

One upload's arrays are bounded (`memories.inflate.Budget`: a multiple of its size plus a
constant, at most `ROBOMEMORY_MAX_NPZ_BYTES`), but eight at once are eight times that. Each
upload reserves the bytes its `.npz` parts declare before any is decompressed and holds them
until its request is answered; when the reservation would pass `ROBOMEMORY_MAX_INFLIGHT_BYTES`
the upload is answered 503 with `Retry-After` (others are being decoded: try again soon), and
when it alone is larger it is a 413 (it never fits). A bag import holds what it reads as it
reads it (`hold`: charged per step of samples, `memories.importers.rosbag.HELD_PER_SAMPLE`),
with the same answers.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from memories.inflate import Busy
from memories.validation import TooLarge, Violation
from service.problems import Problem

RETRY_AFTER = 2


class InFlight:
    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.used = 0
        self._lock = threading.Lock()

    @contextmanager
    def reserve(self, n: int, what: str) -> Iterator[None]:
        """Hold `n` bytes for the duration of the block (503 when others hold too many)."""
        if n > self.limit:
            detail = (
                f"{what} declare {n} bytes of arrays, more than the {self.limit} all uploads together may "
                "decode at once (ROBOMEMORY_MAX_INFLIGHT_BYTES)"
            )
            raise TooLarge([Violation("", detail)], "Arrays too large")
        with self._lock:
            busy = self.used + n > self.limit
            if not busy:
                self.used += n
        if busy:
            detail = f"other uploads are decoding {self.used} bytes of arrays; {what} need {n} more"
            raise Problem.at(
                503,
                "Busy decoding arrays",
                "",
                detail,
                summary=f"{detail}; retry in {RETRY_AFTER} s",
                headers={"Retry-After": str(RETRY_AFTER)},
            )
        try:
            yield
        finally:
            with self._lock:
                self.used -= n

    @contextmanager
    def hold(self, what: str) -> Iterator[Callable[[int], None]]:
        """A `take(n)` for work that learns its size as it goes (a bag import): each call holds
        `n` more bytes until the block ends; `Busy` when others hold too many, a TooLarge when
        this work alone would pass the budget."""
        held = 0

        def take(n: int) -> None:
            nonlocal held
            if held + n > self.limit:
                detail = (
                    f"{what} would hold more than the {self.limit} bytes all uploads together may hold at once "
                    "(ROBOMEMORY_MAX_INFLIGHT_BYTES)"
                )
                raise TooLarge([Violation("", detail)], "Upload too large")
            with self._lock:
                if self.used + n > self.limit:
                    raise Busy(f"other uploads hold {self.used} bytes; {what} needs {n} more", RETRY_AFTER)
                self.used += n
            held += n

        try:
            yield take
        finally:
            with self._lock:
                self.used -= held
