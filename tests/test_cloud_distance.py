"""The touching relation's point-cloud distance (scipy's KD-tree) is the exact minimal distance
between two clouds: equal to the brute-force minimum over every pair of points, never above the
box gap's bound from below, and it turns a box-gap T into N only where the clouds are apart."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from parsers.spatial.touching import aabb_gap, cloud_distance


def brute_force(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)).min())


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 80), st.integers(1, 80), st.integers(0, 2**31 - 1), st.floats(0.0, 2.0))
def test_equals_the_brute_force_minimum(n: int, m: int, seed: int, offset: float) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(0, 0.1, (n, 3))
    b = rng.normal(0, 0.1, (m, 3)) + [offset, 0, 0]
    assert np.isclose(cloud_distance(a, b), brute_force(a, b), rtol=0, atol=1e-12)
    assert cloud_distance(a, b) == cloud_distance(b, a)


def test_never_below_the_box_gap() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        a, b = rng.uniform(0, 1, (40, 3)), rng.uniform(0, 1, (30, 3)) + rng.uniform(-1, 1, 3)
        lo = np.stack([a.min(0), b.min(0)])[None]
        hi = np.stack([a.max(0), b.max(0)])[None]
        assert cloud_distance(a, b) >= aabb_gap(lo, hi)[0, 0, 1] - 1e-12


def test_clouds_apart_inside_overlapping_boxes() -> None:
    """Two L-shaped clouds whose boxes overlap (box gap 0) but whose points are 30 cm apart; a
    cloud against itself is at 0."""
    line = np.linspace(0, 1, 21)[:, None]
    a = np.vstack([np.hstack([line, 0 * line, 0 * line]), np.hstack([0 * line, line, 0 * line])])
    b = a + [0.3, 0.3, 0.0]
    lo, hi = np.stack([a.min(0), b.min(0)])[None], np.stack([a.max(0), b.max(0)])[None]
    assert aabb_gap(lo, hi)[0, 0, 1] == 0.0
    assert np.isclose(cloud_distance(a, b), brute_force(a, b)) and np.isclose(cloud_distance(a, b), 0.3)
    assert cloud_distance(a, a[::-1]) == 0.0


def test_touching_reads_the_clouds_where_boxes_touch() -> None:
    """Two L-shaped objects whose boxes overlap: N while their clouds are 30 cm apart, T once one
    is moved onto the other; a third object far away never needs a cloud query to be N."""
    from core.model import GeometryTrack
    from parsers.spatial.timeline import build_scene
    from parsers.spatial.tolerances import DEFAULT
    from parsers.spatial.touching import N, T, touching

    line = np.linspace(0, 1, 21)[:, None]
    shape = np.vstack([np.hstack([line, 0 * line, 0 * line]), np.hstack([0 * line, line, 0 * line])])
    t = np.array([0.0, 1.0])

    def track(name: str, clouds: list[np.ndarray]) -> GeometryTrack:
        lo, hi = np.array([c.min(0) for c in clouds]), np.array([c.max(0) for c in clouds])
        return GeometryTrack(name, t, lo, hi, extra={"points": clouds})

    a = track("a", [shape, shape])
    b = track("b", [shape + [0.3, 0.3, 0.0], shape + [0.3, 0.0, 0.0]])  # apart, then lying on a's arm
    c = track("c", [shape + [5.0, 0, 0], shape + [5.0, 0, 0]])
    scene = build_scene([a, b, c], times=t, tol=DEFAULT)  # rotated to the canonical frame: distances kept
    codes = touching(scene, DEFAULT)
    assert codes[:, 0, 1].tolist() == [N, T] and codes[:, 1, 0].tolist() == [N, T]
    assert codes[:, 0, 2].tolist() == [N, N]
