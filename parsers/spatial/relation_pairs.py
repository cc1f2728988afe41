"""Generated object pairs for learning and judging the fundamental relations (seeded).

The paper trains on random points "in the range between 0 to 2", 150 pairs per relation group;
that task is separable by construction. Ours is meant to measure something: objects of 2–40 cm
(75 %, log-uniform per axis), large ones of 0.4–1.5 m (20 %: tables, counters) and points (5 %:
centroid-only tracks), whose offset on each viewer axis is drawn around the boundary of the
relation — separated by a gap, resting against each other, or overlapping — with the gap
spread N(0, `spread`) around zero, so many pairs sit within sensor noise of a decision
boundary, and contact (gap ≤ 1 cm) is a minority class. The network and the rule-based answer
see the same *observation*: `cloud_points` = 300 points sampled on each box's surface with Gaussian
noise (σ = `noise`), of which the eight boundary points are taken (`boundary.cloud_boundary`).
Ground truth is the rule applied to the clean boxes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from parsers.spatial.boundary import cloud_boundary, extents
from parsers.spatial.directional import AXIS_PAIRS, CODES, precedes
from parsers.spatial.grounding_net import pair_features
from parsers.spatial.touching import aabb_gap

CONTACT = 0.01  # m, as `Tolerances.contact`
CHUNK = 5000  # pairs per cloud batch


@dataclass(frozen=True)
class PairSet:
    """Observed boundary points, features, and the labels of clean and observed geometry."""

    points_a: np.ndarray  # (n, 8, 3) observed boundary points
    points_b: np.ndarray
    truth: np.ndarray  # (n, 8) bool, `CODES` order, from the clean boxes
    rule: np.ndarray  # (n, 8) bool, the rule applied to the observed boundary points

    @property
    def features(self) -> np.ndarray:
        return pair_features(self.points_a, self.points_b)

    def __len__(self) -> int:
        return int(self.truth.shape[0])


def labels(
    lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray, contact: float = CONTACT
) -> np.ndarray:
    """The rule-based fundamental relations of box pairs (n, 3) x 4 -> (n, 8)."""
    lo = np.stack([lo_a, lo_b], 1)[:, None]  # (n, 1, 2, 3): one frame of two objects
    hi = np.stack([hi_a, hi_b], 1)[:, None]
    order = precedes(lo, hi, contact)[:, :, 0]  # (3, n, 2, 2)
    out = np.zeros((lo_a.shape[0], len(CODES)), bool)
    for axis, (pos, neg) in enumerate(AXIS_PAIRS):
        out[:, CODES.index(pos)] = order[axis, :, 0, 1]
        out[:, CODES.index(neg)] = order[axis, :, 1, 0]
    touch = aabb_gap(lo[:, 0], hi[:, 0])[:, 0, 1] <= contact
    out[:, CODES.index("T")] = touch
    out[:, CODES.index("NT")] = ~touch
    return out


def surface_clouds(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, k: int, noise: float) -> np.ndarray:
    """(n, 3) boxes -> (n, k, 3) points on their surfaces (a random face per point), plus noise."""
    n = lo.shape[0]
    p = rng.uniform(0.0, 1.0, (n, k, 3)) * (hi - lo)[:, None] + lo[:, None]
    axis = rng.integers(0, 3, (n, k))
    side = rng.integers(0, 2, (n, k)).astype(bool)
    face = np.where(side, np.take_along_axis(hi, axis, 1), np.take_along_axis(lo, axis, 1))
    np.put_along_axis(p, axis[..., None], face[..., None], axis=2)
    arr: np.ndarray = p + rng.normal(0.0, noise, p.shape)
    return arr


def object_sizes(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) box sizes: small objects, large supports, or points."""
    kind = rng.choice(3, n, p=[0.75, 0.2, 0.05])
    small = np.exp(rng.uniform(np.log(0.02), np.log(0.4), (n, 3)))
    large = np.exp(rng.uniform(np.log(0.4), np.log(1.5), (n, 3)))
    return np.where((kind == 0)[:, None], small, np.where((kind == 1)[:, None], large, 0.0))


def observed_boundary(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, k: int, noise: float) -> np.ndarray:
    """(n, 8, 3) boundary points of sampled surface clouds; a sensor sees more points on a larger
    surface, so boxes with a side over 40 cm get ten times `k`."""
    out = np.empty(lo.shape[:1] + (8, 3))
    large = (hi - lo).max(1) > 0.4
    for mask, points in ((~large, k), (large, 10 * k)):
        idx = np.flatnonzero(mask)
        step = max(1, CHUNK * 300 // points)
        for s in range(0, idx.size, step):
            part = idx[s : s + step]
            out[part] = cloud_boundary(surface_clouds(rng, lo[part], hi[part], points, noise))
    return out


def generate_pairs(
    n: int,
    seed: int,
    spread: float = 0.04,
    noise: float = 0.002,
    cloud_points: int = 300,
    contact: float = CONTACT,
) -> PairSet:
    rng = np.random.default_rng(seed)
    size_a, size_b = object_sizes(rng, n), object_sizes(rng, n)
    centre_a = rng.uniform(-0.5, 0.5, (n, 3))
    half = (size_a + size_b) / 2.0
    mode = rng.choice(3, (n, 3), p=[0.35, 0.35, 0.3])  # b after a / before a / overlapping, per axis
    gap = rng.normal(0.0, spread, (n, 3))
    overlap = rng.uniform(-1.0, 1.0, (n, 3)) * np.abs(size_a - size_b) / 2.0
    offset = np.where(mode == 0, half + gap, np.where(mode == 1, -(half + gap), overlap))
    centre_b = centre_a + offset
    lo_a, hi_a = centre_a - size_a / 2, centre_a + size_a / 2
    lo_b, hi_b = centre_b - size_b / 2, centre_b + size_b / 2
    truth = labels(lo_a, hi_a, lo_b, hi_b, contact)
    pa = observed_boundary(rng, lo_a, hi_a, cloud_points, noise)
    pb = observed_boundary(rng, lo_b, hi_b, cloud_points, noise)
    ea, eb = extents(pa), extents(pb)
    rule = labels(ea[0], ea[1], eb[0], eb[1], contact)
    return PairSet(pa, pb, truth, rule)


def accuracy(predicted: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Per-relation accuracy (`CODES` order) and their mean under `mean`."""
    acc = {c: float(np.mean(predicted[:, k] == truth[:, k])) for k, c in enumerate(CODES)}
    acc["mean"] = float(np.mean(list(acc.values())))
    return acc


@dataclass(frozen=True)
class SceneSet:
    """Generated scenes of several objects (one scene a frame) for judging the inference block:
    clean boxes (the truth), and the observed boundary points both groundings see."""

    lo: np.ndarray  # (F, N, 3) clean boxes
    hi: np.ndarray
    points: np.ndarray  # (F, N, 8, 3) observed boundary points


def generate_scenes(frames: int, objects: int, seed: int, noise: float = 0.002, cloud_points: int = 300) -> SceneSet:
    """`frames` scenes of `objects` boxes sized like `generate_pairs`' objects, each placed
    against a random earlier one (gap on each axis drawn around the relation's boundary, as
    for the pairs), so that many pairs sit near a decision boundary and the transitive
    relations between objects that are not neighbours matter."""
    rng = np.random.default_rng(seed)
    size = object_sizes(rng, frames * objects).reshape(frames, objects, 3)
    centre = np.zeros((frames, objects, 3))
    for k in range(1, objects):
        anchor = rng.integers(0, k, frames)
        a_size, a_centre = size[np.arange(frames), anchor], centre[np.arange(frames), anchor]
        half = (a_size + size[:, k]) / 2.0
        mode = rng.choice(3, (frames, 3), p=[0.35, 0.35, 0.3])
        gap = rng.normal(0.0, 0.04, (frames, 3))
        overlap = rng.uniform(-1.0, 1.0, (frames, 3)) * np.abs(a_size - size[:, k]) / 2.0
        centre[:, k] = a_centre + np.where(mode == 0, half + gap, np.where(mode == 1, -(half + gap), overlap))
    lo, hi = centre - size / 2, centre + size / 2
    flat = observed_boundary(rng, lo.reshape(-1, 3), hi.reshape(-1, 3), cloud_points, noise)
    return SceneSet(lo, hi, flat.reshape(frames, objects, 8, 3))
