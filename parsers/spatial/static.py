"""Static spatial relations from AABBs (ESEC paper, Sec. III-C), vectorised over frames and pairs.

Axes are canonical: x right (+), y down (+, so Above is -y), z front (+). For subject i and
object j each directional relation needs its inequality on its own axis and box overlap on the
two other axes (the paper's exception conditions). The main relation is the holding relation
with the largest "shadow" (overlap area of the facing rectangles). Inside / Surround (from the
2018 ESEC prediction paper's relation set) take precedence: a box whose footprint lies in
another's and whose bottom is below the other's top is inside it.
"""

from __future__ import annotations

import numpy as np

from parsers.spatial.tolerances import Tolerances
from parsers.spatial.vocab import STATIC

CODE = {s: k for k, s in enumerate(STATIC)}
#: axis -> (relation when subject extends further to +, relation when it extends to -)
AXIS_RELATIONS = {0: ("R", "L"), 1: ("Be", "Ab"), 2: ("F", "Ba")}
LATERAL = ("R", "L", "F", "Ba")


def _pairwise(lo: np.ndarray, hi: np.ndarray):
    """Subject arrays broadcast on axis 1, object arrays on axis 2: (F, N, 1, 3), (F, 1, N, 3)."""
    return lo[:, :, None, :], hi[:, :, None, :], lo[:, None, :, :], hi[:, None, :, :]


def directional(lo: np.ndarray, hi: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Each of R, L, Ab, Be, F, Ba as (F, N, N) booleans, plus per-axis shadows (F, N, N, 3)."""
    li, hi_, lj, hj = _pairwise(lo, hi)
    overlap = (li <= hj) & (lj <= hi_)  # no exception condition on that axis
    length = np.maximum(np.minimum(hi_, hj) - np.maximum(li, lj), 0.0)
    holds: dict[str, np.ndarray] = {}
    shadow = np.empty(length.shape)
    for axis, (plus, minus) in AXIS_RELATIONS.items():
        b, c = [a for a in range(3) if a != axis]
        others = overlap[..., b] & overlap[..., c]
        holds[plus] = (hi_[..., axis] > hj[..., axis]) & others
        holds[minus] = (li[..., axis] < lj[..., axis]) & others
        shadow[..., axis] = length[..., b] * length[..., c]
    return holds, shadow


def inside(lo: np.ndarray, hi: np.ndarray, tol: Tolerances) -> np.ndarray:
    """In(i, j): i's footprint (x, z) within j's and i's bottom below j's top by > contact."""
    li, hi_, lj, hj = _pairwise(lo, hi)
    foot = np.all((li[..., [0, 2]] >= lj[..., [0, 2]]) & (hi_[..., [0, 2]] <= hj[..., [0, 2]]), -1)
    sunk = (hi_[..., 1] > lj[..., 1] + tol.contact) & (hi_[..., 1] <= hj[..., 1] + tol.contact)
    return foot & sunk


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


def main_relation(
    lo: np.ndarray, hi: np.ndarray, touching: np.ndarray, neighbours: np.ndarray, tol: Tolerances
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """ESEC static code per (F, N, N) plus every relation that holds (for interval streams)."""
    holds, shadow = directional(lo, hi)
    li, hi_, lj, hj = _pairwise(lo, hi)
    offset = (li + hi_) - (lj + hj)  # 2 x centre difference, subject minus object
    score = np.where(
        np.stack([holds[p] | holds[m] for p, m in AXIS_RELATIONS.values()], -1), shadow + 1.0, 0.0
    )
    if tol.fallback_static:
        # No AABB rule holds (e.g. diagonal neighbours, centroid-only tracks): the axis along
        # which the boxes are most separated decides, so every neighbour pair has a relation.
        sep = np.maximum(lj - hi_, li - hj)
        none = score.max(-1) == 0.0
        score = np.where(none[..., None], 1.0 + (sep == sep.max(-1, keepdims=True)), score)
    axis = score.argmax(-1)
    positive = np.take_along_axis(offset, axis[..., None], -1)[..., 0] > 0
    codes = np.zeros(axis.shape, np.int8)
    for ax, (plus, minus) in AXIS_RELATIONS.items():
        sel = axis == ax
        only_plus = holds[plus] & ~holds[minus]
        only_minus = holds[minus] & ~holds[plus]
        pick_plus = only_plus | (~only_minus & positive)
        codes[sel & pick_plus] = CODE[plus]
        codes[sel & ~pick_plus] = CODE[minus]
    touch = touching == 2
    holds["To"] = holds["Ab"] & touch
    holds["Bo"] = holds["Be"] & touch
    holds["In"] = inside(lo, hi, tol)
    holds["Sa"] = np.swapaxes(holds["In"], 1, 2)
    holds["Ar"] = holds["R"] | holds["L"] | holds["F"] | holds["Ba"]
    codes[(codes == CODE["Ab"]) & touch] = CODE["To"]
    codes[(codes == CODE["Be"]) & touch] = CODE["Bo"]
    codes[holds["In"]] = CODE["In"]
    codes[holds["Sa"]] = CODE["Sa"]
    if tol.merge_around:
        codes[np.isin(codes, [CODE[s] for s in LATERAL])] = CODE["Ar"]
    valid = neighbours & (touching > 0)
    codes[~valid] = CODE["A"]
    for name in holds:
        holds[name] &= valid
    return codes, holds
