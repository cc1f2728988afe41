"""A plain-Python reference of the ESEC calculi, one frame and one object pair at a time: what the
vectorised calculi (`parsers.spatial.esec_calculi`) must agree with, and the per-pair loop
`bench/esec.py` measures them against (`ratio_vs_loop`).

`loop_relations` and `pair_relations` are the benchmark's baseline, kept as they were measured:
boxes of objects present in every frame, default tolerances, no contacts or point clouds. The
tests add what the baseline leaves out (Inside / Surround, the relations that hold besides the
main one) on top of it, so the baseline itself does not get slower.
"""

from __future__ import annotations

import math

import numpy as np

from parsers.spatial.timeline import Scene
from parsers.spatial.tolerances import DEFAULT, Tolerances

#: axis -> ("+" relation, "-" relation), as `parsers.spatial.static.AXIS_RELATIONS`
AXES = {0: ("R", "L"), 1: ("Be", "Ab"), 2: ("F", "Ba")}


def loop_relations(scene: Scene, frames: range) -> list[tuple[str, str, str]]:
    """The per-pair Python loop baseline: same rules, one frame and one pair at a time."""
    tol = DEFAULT
    theta = tol.frames_for(tol.theta_frames, scene.fps)
    n = len(scene.ids)
    out = []
    for f in frames:
        for i in range(n):
            for j in range(n):
                if i == j:
                    continue
                out.append(pair_relations(scene, f, i, j, theta, tol))
    return out


def pair_relations(scene, f, i, j, theta, tol):
    """(touching, static, dynamic) symbols of subject i and object j in frame f."""
    lo, hi = scene.lo, scene.hi

    def gap(g):
        s = 0.0
        for a in range(3):
            d = max(lo[g, j, a] - hi[g, i, a], lo[g, i, a] - hi[g, j, a], 0.0)
            s += d * d
        return math.sqrt(s)

    touch = gap(f) <= tol.contact
    ci = [(lo[f, i, a] + hi[f, i, a]) / 2 for a in range(3)]
    cj = [(lo[f, j, a] + hi[f, j, a]) / 2 for a in range(3)]
    if math.dist(ci, cj) > tol.neighbour and not touch:
        return ("N", "A", "A")
    best, rel = -1.0, "A"
    axes = {0: ("R", "L"), 1: ("Be", "Ab"), 2: ("F", "Ba")}
    for a, (plus, minus) in axes.items():
        b, c = [x for x in range(3) if x != a]
        ok = all(lo[f, i, k] <= hi[f, j, k] and lo[f, j, k] <= hi[f, i, k] for k in (b, c))
        if not ok:
            continue
        ln = [max(min(hi[f, i, k], hi[f, j, k]) - max(lo[f, i, k], lo[f, j, k]), 0.0) for k in (b, c)]
        shadow = ln[0] * ln[1] + 1.0
        p, m = hi[f, i, a] > hi[f, j, a], lo[f, i, a] < lo[f, j, a]
        if (p or m) and shadow > best:
            best = shadow
            rel = plus if p and (not m or ci[a] > cj[a]) else minus
    if rel == "A":
        seps = [max(lo[f, j, a] - hi[f, i, a], lo[f, i, a] - hi[f, j, a]) for a in range(3)]
        a = int(np.argmax(seps))
        rel = axes[a][0] if ci[a] > cj[a] else axes[a][1]
    rel = {"Ab": "To", "Be": "Bo"}.get(rel, rel) if touch else rel
    rel = "Ar" if rel in ("R", "L", "F", "Ba") else rel
    g0 = max(f - theta, 0) if f > 0 else 1
    e, late = min(g0, f), max(g0, f)
    cie = [(lo[e, i, a] + hi[e, i, a]) / 2 for a in range(3)]
    cje = [(lo[e, j, a] + hi[e, j, a]) / 2 for a in range(3)]
    cil = [(lo[late, i, a] + hi[late, i, a]) / 2 for a in range(3)]
    cjl = [(lo[late, j, a] + hi[late, j, a]) / 2 for a in range(3)]
    span = scene.t[late] - scene.t[e]
    delta = math.dist(cil, cjl) - math.dist(cie, cje)
    tau, mv = tol.dynamic_per_second * span, tol.moving_per_second * span
    if gap(e) <= tol.contact and gap(late) <= tol.contact:
        dyn = "MT" if math.dist(cie, cil) > mv and math.dist(cje, cjl) > mv else "HT"
    else:
        dyn = "GC" if delta < -tau else "MA" if delta > tau else "S"
    return ("T" if touch else "N", rel, dyn)


def inside_pair(scene: Scene, f: int, i: int, j: int, tol: Tolerances = DEFAULT) -> bool:
    """In(i, j): i's footprint (x, z) within j's, i's bottom below j's top by > contact."""
    lo, hi = scene.lo[f], scene.hi[f]
    foot = all(lo[i, a] >= lo[j, a] and hi[i, a] <= hi[j, a] for a in (0, 2))
    return foot and hi[i, 1] > lo[j, 1] + tol.contact and hi[i, 1] <= hi[j, 1] + tol.contact


def frame_codes(scene: Scene, f: int, tol: Tolerances = DEFAULT) -> dict[tuple[int, int], tuple[str, str, str]]:
    """Every ordered pair's symbols in frame f, Inside / Surround taking precedence over the
    main relation of an evaluated pair (Surround last, as the calculus writes it)."""
    theta = tol.frames_for(tol.theta_frames, scene.fps)
    out = {}
    for i in range(len(scene.ids)):
        for j in range(len(scene.ids)):
            if i == j:
                continue
            touch, rel, dyn = pair_relations(scene, f, i, j, theta, tol)
            if rel != "A" and inside_pair(scene, f, j, i, tol):
                rel = "Sa"
            elif rel != "A" and inside_pair(scene, f, i, j, tol):
                rel = "In"
            out[i, j] = (touch, rel, dyn)
    return out


def holding(scene: Scene, f: int, i: int, j: int, tol: Tolerances = DEFAULT) -> set[str]:
    """Every static relation that holds for an evaluated pair, not only the main one: each axis'
    inequality with overlap on the two other axes, To / Bo when touching, Ar for any lateral one."""
    lo, hi = scene.lo[f], scene.hi[f]
    touch = gap(lo, hi, i, j) <= tol.contact
    held = set()
    for a, (plus, minus) in AXES.items():
        if all(lo[i, k] <= hi[j, k] and lo[j, k] <= hi[i, k] for k in range(3) if k != a):
            if hi[i, a] > hi[j, a]:
                held.add(plus)
            if lo[i, a] < lo[j, a]:
                held.add(minus)
    if touch:
        held |= {"To"} if "Ab" in held else set()
        held |= {"Bo"} if "Be" in held else set()
    if held & {"R", "L", "F", "Ba"}:
        held.add("Ar")
    if inside_pair(scene, f, i, j, tol):
        held.add("In")
    if inside_pair(scene, f, j, i, tol):
        held.add("Sa")
    return held


def gap(lo: np.ndarray, hi: np.ndarray, i: int, j: int) -> float:
    """Euclidean gap between two boxes of one frame, 0 when they overlap."""
    return math.sqrt(sum(max(lo[j, a] - hi[i, a], lo[i, a] - hi[j, a], 0.0) ** 2 for a in range(3)))
