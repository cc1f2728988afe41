"""Object pairs as rows of frame-last arrays: the layout the ESEC calculi compute in.

The calculi answer in (F, N, N) arrays, but computing in that layout is slow: numpy's innermost
loop would run over a handful of objects instead of thousands of frames, and symmetric
quantities (box gaps, centroid distances, overlaps) would be computed twice per pair, plus a
wasted diagonal. Here every unordered pair i < j is one row and frames run along the last axis.
A pair-row array is (..., K, Q, F): K = 1 for a symmetric quantity, K = 2 for an ordered one,
row 0 holding (i, j) and row 1 (j, i). The two broadcast against each other, and `full` turns
either back into the calculi's (F, N, N) layout.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Pairs:
    """The unordered pairs i < j of `n` objects, in `np.triu_indices` order."""

    n: int
    i: np.ndarray  # (Q,) first object of each pair
    j: np.ndarray  # (Q,) second object, j > i

    @classmethod
    def of(cls, n: int) -> Pairs:
        i, j = np.triu_indices(n, 1)
        return cls(n, i, j)

    @property
    def size(self) -> int:
        return int(self.i.shape[0])

    def row(self, a: int, b: int) -> int:
        """The row of the unordered pair {a, b} (a != b)."""
        lo, hi = min(a, b), max(a, b)
        return int(lo * self.n - lo * (lo + 1) // 2 + hi - lo - 1)

    def first(self, per_object: np.ndarray) -> np.ndarray:
        """(..., N, F) per-object rows -> (..., 1, Q, F), the pairs' first objects."""
        arr: np.ndarray = per_object[..., self.i[None], :]
        return arr

    def second(self, per_object: np.ndarray) -> np.ndarray:
        """(..., N, F) per-object rows -> (..., 1, Q, F), the pairs' second objects."""
        arr: np.ndarray = per_object[..., self.j[None], :]
        return arr

    def full(self, rows: np.ndarray, diagonal: Any) -> np.ndarray:
        """(K, Q, F) pair rows -> (F, N, N), with `diagonal` (a scalar, or (N, F) per object
        and frame) on the diagonal, the "pairs" of an object with itself."""
        n_f = rows.shape[-1]
        out = np.empty((self.n, self.n, n_f), rows.dtype)
        out[self.i, self.j] = rows[0]
        out[self.j, self.i] = rows[-1]
        d = np.arange(self.n)
        out[d, d] = diagonal
        return np.ascontiguousarray(out.transpose(2, 0, 1))


@dataclass(frozen=True)
class Boxes:
    """Axis-aligned boxes of one side of every pair, per axis: `lo`, `hi` are (3, 1, Q, F)."""

    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def of_pairs(cls, lo: np.ndarray, hi: np.ndarray, pairs: Pairs) -> tuple[Boxes, Boxes]:
        """The boxes of the pairs' first and second objects, from (F, N, 3) corners."""
        lo_t, hi_t = frames_last(lo), frames_last(hi)
        return cls(pairs.first(lo_t), pairs.first(hi_t)), cls(pairs.second(lo_t), pairs.second(hi_t))


def frames_last(per_frame: np.ndarray) -> np.ndarray:
    """(F, N) -> (N, F) and (F, N, 3) -> (3, N, F), contiguous: frames along the last axis."""
    return np.ascontiguousarray(per_frame.T)


def both_orders(rel: Callable[[Any, Any], np.ndarray], a: Any, b: Any) -> np.ndarray:
    """An ordered relation rel(subject, object) of every pair, for (i, j) then (j, i): given
    (…, 1, Q, F) inputs it returns (…, 2, Q, F)."""
    return np.concatenate([rel(a, b), rel(b, a)], axis=-3)


def first_max_axis(per_axis: np.ndarray) -> np.ndarray:
    """Index (int8) of the first maximum over axis 0 of a (3, ...) array, as `argmax(axis=0)`
    gives it, without the copy numpy's argmax makes to bring a leading axis last."""
    axis = np.zeros(per_axis.shape[1:], np.int8)
    best = per_axis[0]
    for k in range(1, per_axis.shape[0]):
        axis = np.where(per_axis[k] > best, np.int8(k), axis)
        if k + 1 < per_axis.shape[0]:
            best = np.maximum(best, per_axis[k])
    return axis


def pick_axis(axis: np.ndarray, per_axis: np.ndarray) -> np.ndarray:
    """per_axis[axis[...], ...]: each entry's value on its own axis."""
    arr: np.ndarray = np.take_along_axis(per_axis, axis[None].astype(np.intp), 0)[0]
    return arr
