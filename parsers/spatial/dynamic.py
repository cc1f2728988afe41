"""Dynamic spatial relations over a window of Θ frames (ESEC paper, Sec. III-C).

The window is causal, [f - Θ, f], so a relation is known as soon as its frame arrives (online
prediction needs that). Windows are clipped to the frames where the pair is co-present; on the
first co-present frame the window [f, f+1] is used instead. Thresholds scale with each window's
real duration, so key-frame recordings with uneven steps keep the papers' physical meaning.
Precedence: touching at both ends (P1) gives MT (both moved, P3) or HT; otherwise the centroid
distance change gives GC (< -τ), MA (> τ) or S.
"""

from __future__ import annotations

import numpy as np

from parsers.spatial.pairs import Pairs, frames_last
from parsers.spatial.tolerances import Tolerances
from parsers.spatial.vocab import DYNAMIC

CODE = {s: k for k, s in enumerate(DYNAMIC)}


def run_starts(mask: np.ndarray) -> np.ndarray:
    """For each frame, the first frame of the run of True it belongs to (frames on the last axis)."""
    f = np.arange(mask.shape[-1])
    begin = mask & ~np.concatenate([np.zeros_like(mask[..., :1]), mask[..., :-1]], -1)
    return np.maximum.accumulate(np.where(begin, f, 0), axis=-1)


def reference_frames(copresent: np.ndarray, theta: int) -> np.ndarray:
    """Start frame of each frame's window, (..., F) int."""
    n_f = copresent.shape[-1]
    f = np.arange(n_f)
    ref = np.maximum(f - theta, run_starts(copresent))
    first = (ref == f) & copresent
    nxt = np.minimum(f + 1, n_f - 1)
    arr: np.ndarray = np.where(first & copresent[..., nxt], nxt, ref)
    return arr


def pair_distance(diff: np.ndarray) -> np.ndarray:
    """Centroid distance Ω from per-axis centroid differences, (3, ...) -> (...). The squares
    are summed x + z first, then y: the order of numpy's einsum kernel, which computed these
    distances before, so every threshold decision on them stays bit for bit the same."""
    arr: np.ndarray = np.sqrt((diff[0] * diff[0] + diff[2] * diff[2]) + diff[1] * diff[1])
    return arr


def displacement(
    centre: np.ndarray, early: np.ndarray, late: np.ndarray, theta: int, pairs: Pairs
) -> tuple[np.ndarray, np.ndarray]:
    """How far each pair's first and second object moved over the pair's window, (1, Q, F) each.

    Most windows are the standard [f - Θ, f]; those use per-object displacements (F, N) and
    only the clipped windows (object appearing, first frames) gather per pair.
    """
    n_f = centre.shape[0]
    f = np.arange(n_f)
    std_early = np.maximum(f - theta, 0)
    per_object = frames_last(np.linalg.norm(centre - centre[std_early], axis=-1))  # (N, F)
    moved_a, moved_b = pairs.first(per_object), pairs.second(per_object)
    odd = np.nonzero((early != std_early) | (late != f))
    if odd[0].size:
        ia, ib = pairs.i[odd[1]], pairs.j[odd[1]]
        e, lt = early[odd], late[odd]
        moved_a[odd] = np.linalg.norm(centre[lt, ia] - centre[e, ia], axis=-1)
        moved_b[odd] = np.linalg.norm(centre[lt, ib] - centre[e, ib], axis=-1)
    return moved_a, moved_b


def dynamic(
    centre: np.ndarray,
    t: np.ndarray,
    touching: np.ndarray,
    neighbours: np.ndarray,
    dist: np.ndarray,
    pairs: Pairs,
    tol: Tolerances,
    fps: float,
) -> np.ndarray:
    """Codes A/GC/MA/MT/HT/S per pair row (1, Q, F), from the (1, Q, F) rows of touching,
    neighbours and centroid distance (`parsers.spatial.pairs`); `centre` is (F, N, 3)."""
    theta = tol.frames_for(tol.theta_frames, fps)
    copresent = touching > 0
    ref = reference_frames(copresent, theta)
    f = np.arange(t.shape[0])
    early, late = np.minimum(ref, f), np.maximum(ref, f)
    delta = np.take_along_axis(dist, late, -1) - np.take_along_axis(dist, early, -1)
    if tol.key_frames:
        # one key-frame step is the data's time segment: τ and "moved" keep their lengths
        span = np.full(early.shape, tol.theta_seconds)
    else:
        span = np.abs(t[late] - t[early])
    tau = tol.dynamic_per_second * span
    move_tau = tol.moving_per_second * span
    d_a, d_b = displacement(centre, early, late, theta, pairs)
    moved = (d_a > move_tau) & (d_b > move_tau)
    p1 = (np.take_along_axis(touching, late, -1) == 2) & (np.take_along_axis(touching, early, -1) == 2)
    codes = np.full(ref.shape, CODE["S"], np.int8)
    codes[delta < -tau] = CODE["GC"]
    codes[delta > tau] = CODE["MA"]
    codes[p1 & ~moved] = CODE["HT"]
    codes[p1 & moved] = CODE["MT"]
    codes[~(copresent & neighbours)] = CODE["A"]
    return codes
