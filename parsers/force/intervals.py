"""A static index of closed intervals: "which intersect [a, b]?" without scanning them all.

Several questions the parsers ask are interval stabbing queries (which streamed motions occur
during a contact situation; is this instant inside some activity; inside some window in which
a contact is expected). Asked naively per item they cost a scan of every interval, which makes
the whole parse quadratic. Here the intervals are sorted by start once: bisect on the starts
bounds the right side, and bisect on the running maximum of the ends (monotone) finds the
first interval that can still reach `a`. Between the two only intervals that overlap the
query's neighbourhood are visited, which for intervals that rarely nest (the motions of one
body part, the expectation windows of one object pair) is proportional to the answer.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Iterable
from typing import Generic, TypeVar

T = TypeVar("T")

INF = float("inf")


class IntervalIndex(Generic[T]):
    """Closed intervals `(start, end, payload)`; `end=None` is open (+infinity)."""

    def __init__(self, rows: Iterable[tuple[float, float | None, T]]):
        ordered = sorted(
            ((s, INF if e is None else e, n, x) for n, (s, e, x) in enumerate(rows)),
            key=lambda r: (r[0], r[2]),
        )
        self._rows = ordered
        self._starts = [r[0] for r in ordered]
        reach, best = [], -INF
        for r in ordered:
            best = max(best, r[1])
            reach.append(best)
        self._reach = reach

    def __len__(self) -> int:
        return len(self._rows)

    def _window(self, a: float, b: float) -> range:
        """Row positions that may intersect [a, b]: start <= b and running max end >= a."""
        return range(bisect_left(self._reach, a), bisect_right(self._starts, b))

    def overlapping(self, a: float, b: float | None) -> list[T]:
        """Payloads of intervals intersecting [a, b] (endpoints included), in insertion order."""
        hi = INF if b is None else b
        rows = self._rows
        hits = [rows[k] for k in self._window(a, hi) if rows[k][1] >= a]
        hits.sort(key=lambda r: r[2])
        return [r[3] for r in hits]

    def stabbed(self, t: float) -> bool:
        """Whether some interval contains the instant `t`."""
        i = bisect_right(self._starts, t)
        return i > 0 and self._reach[i - 1] >= t
