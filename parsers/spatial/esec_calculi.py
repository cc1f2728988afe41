"""The four calculi of the ESEC work as registry entries: touching, static, dynamic, between.

Each wraps the vectorised functions of its module and declares the symbols it reports; the ESEC
builder reads the code arrays they leave in the context (`ctx["touching"]`, `ctx["static"]`,
`ctx["dynamic"]`). Record rules keep the prefix `esec.`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from parsers.spatial import dynamic as _dynamic
from parsers.spatial import static as _static
from parsers.spatial import touching as _touching
from parsers.spatial.calculus import Calculus, Context, Holds, Symbol
from parsers.spatial.pairs import Boxes, Pairs, frames_last
from parsers.spatial.vocab import DYNAMIC, NAMES


def _symbols(codes: tuple[str, ...], symmetric: bool = False) -> tuple[Symbol, ...]:
    return tuple(Symbol(c, NAMES[c], symmetric) for c in codes)


@dataclass(frozen=True)
class PairRows:
    """What the ESEC calculi share, in the pair-row layout (`parsers.spatial.pairs`): the
    boxes of both sides of every pair, their per-axis separation (3, 1, Q, F), and the pairs'
    touching codes, centroid distances and neighbourhood (1, Q, F)."""

    pairs: Pairs
    a: Boxes
    b: Boxes
    separation: np.ndarray
    touching: np.ndarray
    distance: np.ndarray
    neighbours: np.ndarray


def touching_relations(ctx: Context) -> Holds:
    scene, tol = ctx["scene"], ctx["tol"]
    pairs = Pairs.of(len(scene.ids))
    a, b = Boxes.of_pairs(scene.lo, scene.hi, pairs)
    sep = _touching.box_separation(a.lo, a.hi, b.lo, b.hi)
    touch = _touching.touching_rows(scene, tol, ctx.get("contacts", ()), pairs, _touching.gap_rows(sep))
    centre = frames_last(scene.centre)
    dist = _dynamic.pair_distance(pairs.first(centre) - pairs.second(centre))
    near = (dist <= tol.neighbour) | (touch == _touching.T)
    ctx["pair_rows"] = PairRows(pairs, a, b, sep, touch, dist, near)
    ctx["touching"] = pairs.full(touch, _touching.A)
    present = frames_last(scene.present)  # an object is its own neighbour at distance 0 while present
    ctx["distance"] = pairs.full(dist, np.where(present, 0.0, np.nan))
    ctx["neighbours"] = pairs.full(near, present)
    return {"T": ctx["touching"] == _touching.T}


def static_relations(ctx: Context) -> Holds:
    rows: PairRows = ctx["pair_rows"]
    codes, holds = _static.main_relation(rows.a, rows.b, rows.separation, rows.touching, rows.neighbours, ctx["tol"])
    ctx["static"] = rows.pairs.full(codes, _static.CODE["A"])
    full = {name: rows.pairs.full(mask, False) for name, mask in holds.items()}
    ctx["static_holds"] = full
    return full


def between_relations(ctx: Context) -> Holds:
    scene = ctx["scene"]
    valid = ctx["touching"] > 0
    bw = _static.between(scene.lo, scene.hi)
    ctx["between"] = bw & valid[:, :, :, None] & valid[:, :, None, :]
    return {"Bw": ctx["between"]}


def dynamic_relations(ctx: Context) -> Holds:
    scene, rows = ctx["scene"], ctx["pair_rows"]
    codes = _dynamic.dynamic(
        scene.centre, scene.t, rows.touching, rows.neighbours, rows.distance, rows.pairs, ctx["tol"], scene.fps
    )
    ctx["dynamic"] = rows.pairs.full(codes, _dynamic.CODE["A"])
    return {sym: ctx["dynamic"] == k for k, sym in enumerate(DYNAMIC) if k}


TOUCHING = Calculus(
    "touching",
    2,
    _symbols(("T",), symmetric=True),
    touching_relations,
    doc="ESEC touching: AABB gap or point-cloud distance ≤ contact, or an upstream contact interval",
    rule="esec",
)
STATIC = Calculus(
    "static",
    2,
    _symbols(("Ab", "Be", "R", "L", "F", "Ba", "Ar", "To", "Bo", "In", "Sa")),
    static_relations,
    needs=("touching",),
    doc="ESEC static relations from AABBs (with exception conditions), for neighbour pairs",
    rule="esec",
)
BETWEEN = Calculus(
    "between",
    3,
    (Symbol("Bw", NAMES["Bw"], True, "k lies in the between space of i and j"),),
    between_relations,
    needs=("touching",),
    doc="ESEC between space of two separated AABBs (triadic)",
    rule="esec",
)
DYNAMIC_CALCULUS = Calculus(
    "dynamic",
    2,
    _symbols(DYNAMIC[1:], symmetric=True),
    dynamic_relations,
    needs=("touching",),
    doc="ESEC dynamic relations over a causal window of Θ frames",
    rule="esec",
)
