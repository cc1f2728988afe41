"""Static spatial relations from AABBs (ESEC paper, Sec. III-C), vectorised over frames and pairs
(in the pair-row layout of `parsers.spatial.pairs`).

Axes are canonical: x right (+), y down (+, so Above is -y), z front (+). For subject i and
object j each directional relation needs its inequality on its own axis and box overlap on the
two other axes (the paper's exception conditions). The main relation is the holding relation
with the largest "shadow" (overlap area of the facing rectangles). Inside / Surround (from the
2018 ESEC prediction paper's relation set) take precedence: a box whose footprint lies in
another's and whose bottom is below the other's top is inside it.
"""

from __future__ import annotations

import numpy as np

from parsers.spatial.pairs import Boxes, both_orders, first_max_axis
from parsers.spatial.tolerances import Tolerances
from parsers.spatial.vocab import STATIC

CODE = {s: k for k, s in enumerate(STATIC)}
#: axis -> (relation when subject extends further to +, relation when it extends to -)
AXIS_RELATIONS = {0: ("R", "L"), 1: ("Be", "Ab"), 2: ("F", "Ba")}
LATERAL = ("R", "L", "F", "Ba")


def _others(per_axis: np.ndarray) -> np.ndarray:
    """For each axis a, the product (or AND) of the two other axes' values, (3, ...)."""
    out = np.empty_like(per_axis)
    for a, (b, c) in enumerate(((1, 2), (0, 2), (0, 1))):
        np.multiply(per_axis[b], per_axis[c], out=out[a])
    return out


def overlap_length(a: Boxes, b: Boxes) -> np.ndarray:
    """Per axis, the length of the overlap of the two boxes' extents (0 when apart)."""
    arr: np.ndarray = np.maximum(np.minimum(a.hi, b.hi) - np.maximum(a.lo, b.lo), 0.0)
    return arr


def directional_axes(a: Boxes, b: Boxes, sep: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per axis, for both orders of every pair (3, 2, Q, F): the "+" relation holds (R, Be, F),
    the "-" one holds (L, Ab, Ba); and the shadow (overlap area of the facing rectangles, the
    two other axes; symmetric, (3, 1, Q, F)). `sep` is the pairs' `box_separation`."""
    others = _others(sep <= 0.0)  # the exception condition: overlap on the two other axes
    shadow = _others(overlap_length(a, b))
    plus = both_orders(lambda s, o: s.hi > o.hi, a, b) & others
    minus = both_orders(lambda s, o: s.lo < o.lo, a, b) & others
    return plus, minus, shadow


def _inside(s: Boxes, o: Boxes, contact: float) -> np.ndarray:
    """In(s, o): s's footprint (x, z) within o's and s's bottom below o's top by > contact."""
    foot = (s.lo[0] >= o.lo[0]) & (s.hi[0] <= o.hi[0]) & (s.lo[2] >= o.lo[2]) & (s.hi[2] <= o.hi[2])
    sunk = (s.hi[1] > o.lo[1] + contact) & (s.hi[1] <= o.hi[1] + contact)
    held: np.ndarray = foot & sunk
    return held


def inside(a: Boxes, b: Boxes, tol: Tolerances) -> np.ndarray:
    """In for both orders of every pair, (2, Q, F)."""
    return both_orders(lambda s, o: _inside(s, o, tol.contact), a, b)


def between(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Bw[f, k, i, j]: k lies in the between space of i and j (i, j separated on some axis).

    The paper prints the x-axis rule with max/min swapped (it could never hold for separated
    boxes); we use the gap [min(x_max), max(x_min)] on the separating axis and the union of the
    two boxes on the other axes, as its y/z lines state.
    """
    ki, kh = lo[:, :, None, None, :], hi[:, :, None, None, :]
    ai, ah = lo[:, None, :, None, :], hi[:, None, :, None, :]
    bi, bh = lo[:, None, None, :, :], hi[:, None, None, :, :]
    gap_lo, gap_hi = np.minimum(ah, bh), np.maximum(ai, bi)
    union_lo, union_hi = np.minimum(ai, bi), np.maximum(ah, bh)
    separated = gap_lo < gap_hi
    in_gap = separated & (ki > gap_lo) & (kh < gap_hi)
    in_union = (ki > union_lo) & (kh < union_hi)
    out = np.zeros(in_gap.shape[:-1], bool)
    for axis in range(3):
        b, c = [a for a in range(3) if a != axis]
        out |= in_gap[..., axis] & in_union[..., b] & in_union[..., c]
    n = lo.shape[1]
    idx = np.arange(n)
    out[:, idx, idx, :] = False
    out[:, idx, :, idx] = False
    return out


def code_table(merge_around: bool) -> np.ndarray:
    """The code of a main relation by (touching, axis, toward "+"), flattened: the axis' "+"
    or "-" relation; touching turns Above / Below into Top / Bottom; with `merge_around` the
    lateral relations are Around. Looking codes up in it replaces a pass over the arrays per rule."""
    table = np.zeros((2, 3, 2), np.int8)
    for touch in (0, 1):
        for ax, (pn, mn) in AXIS_RELATIONS.items():
            for toward_plus, name in ((0, mn), (1, pn)):
                if touch:
                    name = {"Ab": "To", "Be": "Bo"}.get(name, name)
                if merge_around and name in LATERAL:
                    name = "Ar"
                table[touch, ax, toward_plus] = CODE[name]
    return table.ravel()


def first_max_held(held: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Per entry, the first axis with the largest `value` among the axes where `held`, 0 where
    none is: `argmax(where(held, value, 0), 0)` for positive values, without materialising the
    masked scores (`value` is symmetric, (3, 1, Q, F); `held` ordered, (3, 2, Q, F)).

    An axis beats every earlier held axis when its value is strictly larger, so the answer is
    the last axis that does."""
    axis = np.zeros(held.shape[1:], np.uint8)
    for k in range(1, held.shape[0]):
        wins = held[k].copy()
        for m in range(k):
            wins &= ~held[m] | (value[k] > value[m])
        axis[wins] = k
    return axis


def pick_flag(axis: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """flags[axis[...], ...] as 0/1 for boolean flags of the three axes (3, ...): they are packed
    into the bits of one byte, so picking one is a shift instead of a gather."""
    packed = flags[0].view(np.uint8) | (flags[1].view(np.uint8) << 1) | (flags[2].view(np.uint8) << 2)
    bit: np.ndarray = (packed >> axis) & 1
    return bit


def main_axis(plus: np.ndarray, minus: np.ndarray, shadow: np.ndarray, sep: np.ndarray, fallback: bool) -> np.ndarray:
    """Axis (2, Q, F) of the main relation: the holding relation with the largest shadow; when
    none holds, the axis along which the boxes are most separated (if `fallback`)."""
    holding = plus | minus
    axis = first_max_held(holding, shadow + 1.0)  # + 1 as the per-pair reference scores it
    if fallback:
        # No AABB rule holds (e.g. diagonal neighbours, centroid-only tracks): the axis along
        # which the boxes are most separated decides, so every neighbour pair has a relation.
        axis = np.where(holding.any(0), axis, first_max_axis(sep).view(np.uint8))
    return axis


def main_relation(
    a: Boxes, b: Boxes, sep: np.ndarray, touching: np.ndarray, neighbours: np.ndarray, tol: Tolerances
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """ESEC static code of both orders of every pair, (2, Q, F), plus every relation that holds
    (for interval streams), in the pair-row layout of `parsers.spatial.pairs`.

    `sep` is the pairs' `box_separation`, `touching` and `neighbours` their (1, Q, F) rows.
    Everything is evaluated at once on (3, K, Q, F) arrays; the main axis is then picked per
    pair and frame, so there is no Python loop over pairs, frames or axes."""
    plus, minus, shadow = directional_axes(a, b, sep)
    axis = main_axis(plus, minus, shadow, sep, tol.fallback_static)
    twice_a, twice_b = a.lo + a.hi, b.lo + b.hi  # twice the centres: which is further to "+"
    positive = np.concatenate([twice_a > twice_b, twice_b > twice_a], axis=1)
    # only one of the two holds -> that one; both or neither -> the sign of the centre offset
    toward_plus = pick_flag(axis, np.where(plus ^ minus, plus, positive))
    touch = touching == 2
    codes = code_table(tol.merge_around).take(touch.view(np.uint8) * 6 + axis * 2 + toward_plus)
    holds: dict[str, np.ndarray] = {}
    for ax, (pn, mn) in AXIS_RELATIONS.items():
        holds[pn], holds[mn] = plus[ax], minus[ax]
    holds["To"] = holds["Ab"] & touch
    holds["Bo"] = holds["Be"] & touch
    holds["In"] = inside(a, b, tol)
    holds["Sa"] = holds["In"][::-1]
    holds["Ar"] = holds["R"] | holds["L"] | holds["F"] | holds["Ba"]
    codes = np.where(holds["In"], np.int8(CODE["In"]), codes)
    codes = np.where(holds["Sa"], np.int8(CODE["Sa"]), codes)
    valid = neighbours & (touching > 0)
    codes = np.where(valid, codes, np.int8(CODE["A"]))
    for name in holds:
        holds[name] = holds[name] & valid
    return codes, holds
