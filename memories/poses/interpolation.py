"""Pose at a time from a frame's samples: `step` (KnowRob's) or `linear` (lerp + slerp).

`step` answers with the latest sample at or before t. `linear` interpolates between that sample
and the next one: positions linearly, rotations by shortest-path slerp (as scipy's `Slerp`).
After the last sample both hold the last pose (the caller reports how stale it is); before the
first sample there is no answer, and callers check that before coming here. Samples are rows
`x, y, z, qx, qy, qz, qw` (`memories.series.POSE_COLUMNS`). A bucket carries a copy of the next
bucket's first sample, so interpolating across a bucket boundary reads one bucket only.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Sequence
from typing import cast

import numpy as np

from memories.poses import scalar
from memories.poses.cache import View
from memories.poses.transforms import slerp
from memories.series import Bucket

MODES = ("linear", "step")


def check_mode(mode: str) -> str:
    if mode not in MODES:
        raise ValueError(f"interpolation must be one of {', '.join(MODES)}, not {mode!r}")
    return mode


def latest_index(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Index of the latest sample at or before each time (0 for times before the first)."""
    return np.maximum(np.searchsorted(t, times, side="right") - 1, 0)


def step(t: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    rows: np.ndarray = values[latest_index(t, times)]
    return rows


def linear(t: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    i = latest_index(t, times)
    j = np.minimum(i + 1, t.shape[0] - 1)
    dt = t[j] - t[i]
    alpha = np.clip(np.divide(times - t[i], dt, out=np.zeros_like(dt), where=dt > 0), 0.0, 1.0)
    a, b = values[i], values[j]
    position = a[:, :3] + (b[:, :3] - a[:, :3]) * alpha[:, None]
    return np.hstack([position, slerp(a[:, 3:], b[:, 3:], alpha)])


def sample(mode: str, t: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Rows (m, 7) at `times` (all at or after t[0]) by the given mode."""
    return step(t, values, times) if mode == "step" else linear(t, values, times)


def bucket_track(buckets: Sequence[Bucket]) -> tuple[np.ndarray, np.ndarray]:
    """Samples of some buckets of one series (any subset, any order), each followed by its copy
    of the next bucket's first sample, as one (t, values) pair for `sample`.

    A copied sample may repeat the first sample of the following bucket; `latest_index` then
    picks the later copy, and no query time falls between a bucket's next sample and a bucket
    that was left out (such a time would have selected that bucket), so the pairs are right.
    """
    ts, vs = [], []
    for b in sorted(buckets, key=lambda b: b.index):
        ts.append(b.t)
        vs.append(b.values)
        if b.next_t is not None:
            ts.append(np.array([b.next_t]))
            assert b.next_values is not None, "a bucket with a next time has its next sample"
            vs.append(b.next_values[None, :])
    return np.concatenate(ts), np.concatenate(vs)  # rows (n, 7) each: no per-array reshaping of vstack


def sample_view(mode: str, v: View, time: float) -> list[float]:
    """One pose row `[x, y, z, qx, qy, qz, qw]` from a bucket `View` (the bucket holding the latest
    sample at or before `time`); what `scalar.compose_rows` takes. Same formulas as `sample`."""
    t, values, w, n, next_t, next_row = v
    i = bisect_right(t, time) - 1
    if i < 0:
        i = 0
    k = w * i
    row = cast("list[float]", values[k : k + w].tolist())
    if mode == "step":
        return row
    t1: float
    nxt: list[float]
    if i + 1 < n:
        t1, nxt = t[i + 1], cast("list[float]", values[k + w : k + 2 * w].tolist())
    elif next_t is not None and next_row is not None:
        t1, nxt = next_t, next_row
    else:
        return row
    t0 = t[i]
    alpha = min(max((time - t0) / (t1 - t0), 0.0), 1.0) if t1 > t0 else 0.0
    p = scalar.lerp((row[0], row[1], row[2]), (nxt[0], nxt[1], nxt[2]), alpha)
    q = scalar.slerp((row[3], row[4], row[5], row[6]), (nxt[3], nxt[4], nxt[5], nxt[6]), alpha)
    return [p[0], p[1], p[2], q[0], q[1], q[2], q[3]]
