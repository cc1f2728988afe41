"""Touching (T), non-touching (N) and absent (A) per ordered pair and frame.

Three sources, strongest last: the AABB gap (a lower bound of the true surface distance), the
minimal point-cloud distance (open3d KD-tree) for pairs whose boxes are close enough to touch,
and contact intervals detected upstream, which override geometry for the pairs they name.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from parsers.spatial.timeline import Scene
from parsers.spatial.tolerances import Tolerances

A, N, T = 0, 1, 2


def aabb_gap(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Euclidean gap between boxes, (F, N, 3) x 2 -> (F, N, N); 0 when they overlap."""
    sep = np.maximum(lo[:, None, :, :] - hi[:, :, None, :], lo[:, :, None, :] - hi[:, None, :, :])
    return np.sqrt(np.square(np.maximum(sep, 0.0)).sum(-1))


def _cloud_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Minimal distance between two point sets through open3d's KD-tree."""
    import open3d as o3d

    pa = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(a))
    pb = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(b))
    return float(np.min(np.asarray(pa.compute_point_cloud_distance(pb))))


def refine_with_clouds(scene: Scene, gap: np.ndarray, tol: Tolerances) -> np.ndarray:
    """Replace the box gap by the cloud distance where both clouds exist and boxes are close.

    The box gap never exceeds the cloud distance, so pairs whose boxes are already farther
    than the contact threshold need no KD-tree query at all.
    """
    if not scene.clouds:
        return gap
    gap = gap.copy()
    objs = sorted(scene.clouds)
    for a_pos, i in enumerate(objs):
        for j in objs[a_pos + 1 :]:
            frames = np.flatnonzero(gap[:, i, j] <= tol.contact)
            ci, cj = scene.clouds[i], scene.clouds[j]
            for f in frames:
                if ci[f] is not None and cj[f] is not None and len(ci[f]) and len(cj[f]):
                    gap[f, i, j] = gap[f, j, i] = _cloud_distance(ci[f], cj[f])
    return gap


def contact_mask(
    t: np.ndarray, intervals: Iterable[Iterable[float]]
) -> np.ndarray:
    """Frames inside any [t0, t1]; an interval between two frames still marks its nearest one."""
    mask = np.zeros(t.shape[0], bool)
    if t.shape[0] == 0:
        return mask
    for t0, t1 in intervals:
        mask |= (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
        for edge in (t0, t1):
            mask[int(np.argmin(np.abs(t - edge)))] = True
    return mask


def touching(
    scene: Scene,
    tol: Tolerances,
    contacts: Iterable[Mapping] = (),
    gap: np.ndarray | None = None,
) -> np.ndarray:
    """Codes A/N/T, (F, N, N), symmetric; the diagonal is A."""
    gap = aabb_gap(scene.lo, scene.hi) if gap is None else gap
    gap = refine_with_clouds(scene, gap, tol)
    boxed = scene.has_box[:, :, None] & scene.has_box[:, None, :]
    touch = boxed & (gap <= tol.contact)
    index = {oid: n for n, oid in enumerate(scene.ids)}
    for c in contacts:
        a, b = c["objects"]
        if a in index and b in index:
            m = contact_mask(scene.t, c.get("intervals") or [])
            i, j = index[a], index[b]
            touch[:, i, j] = touch[:, j, i] = m
    present = scene.present
    both = present[:, :, None] & present[:, None, :]
    codes = np.where(both, np.where(touch, T, N), A).astype(np.int8)
    idx = np.arange(len(scene.ids))
    codes[:, idx, idx] = A
    return codes
