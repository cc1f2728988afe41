"""Touching (T), non-touching (N) and absent (A) per ordered pair and frame.

Three sources, strongest last: the AABB gap (a lower bound of the true surface distance), the
minimal point-cloud distance (scipy's KD-tree) for pairs whose boxes are close enough to touch,
and contact intervals detected upstream, which override geometry for the pairs they name.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from parsers.spatial.pairs import Boxes, Pairs, frames_last
from parsers.spatial.timeline import EPS, Scene
from parsers.spatial.tolerances import Tolerances

A, N, T = 0, 1, 2


def box_separation(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """Per axis, how far apart boxes a and b are: positive a gap, negative an overlap depth.
    Symmetric in a and b; the boxes overlap on an axis exactly where it is <= 0."""
    sep: np.ndarray = np.maximum(lo_b - hi_a, lo_a - hi_b)
    return sep


def aabb_gap(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Euclidean gap between boxes, (F, N, 3) x 2 -> (F, N, N); 0 when they overlap."""
    sep = box_separation(lo[:, :, None, :], hi[:, :, None, :], lo[:, None, :, :], hi[:, None, :, :])
    gap: np.ndarray = np.sqrt(np.square(np.maximum(sep, 0.0)).sum(-1))
    return gap


def gap_rows(sep: np.ndarray) -> np.ndarray:
    """The Euclidean gap from a per-axis `box_separation` of pair rows, (3, ...) -> (...)."""
    out = np.square(np.maximum(sep, 0.0))
    gap: np.ndarray = np.sqrt(out[0] + out[1] + out[2])
    return gap


def cloud_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Minimal distance between two point sets, (n, 3) and (m, 3): the exact nearest neighbour
    in `b` of every point of `a` through scipy's KD-tree (built on the larger set, queried with
    the smaller), the least of those distances. Only a distance is needed here, so no
    point-cloud library (open3d, some 900 MB with its dependencies) is either."""
    from scipy.spatial import cKDTree

    a, b = np.asarray(a, dtype=np.float64).reshape(-1, 3), np.asarray(b, dtype=np.float64).reshape(-1, 3)
    small, large = (a, b) if len(a) <= len(b) else (b, a)
    distances, _ = cKDTree(large).query(small, k=1)
    return float(np.min(distances))


def refine_with_clouds(scene: Scene, gap: np.ndarray, tol: Tolerances, pairs: Pairs) -> np.ndarray:
    """Replace the box gap (pair rows, (1, Q, F)) by the cloud distance where both clouds
    exist and boxes are close.

    The box gap never exceeds the cloud distance, so pairs whose boxes are already farther
    than the contact threshold need no KD-tree query at all.
    """
    if not scene.clouds:
        return gap
    gap = gap.copy()
    objs = sorted(scene.clouds)
    for a_pos, i in enumerate(objs):
        for j in objs[a_pos + 1 :]:
            row = gap[0, pairs.row(i, j)]
            ci, cj = scene.clouds[i], scene.clouds[j]
            for f in np.flatnonzero(row <= tol.contact):
                pi, pj = ci[f], cj[f]
                if pi is not None and pj is not None and len(pi) and len(pj):
                    row[f] = cloud_distance(pi, pj)
    return gap


def contact_mask(t: np.ndarray, intervals: Iterable[Iterable[float]]) -> np.ndarray:
    """Frames inside any [t0, t1]; an interval with no frame inside (a short contact between
    two frames) still marks the frame nearest to it, so no contact is lost. An interval that
    holds frames marks only those: on a key-frame timeline a contact that ends just before the
    next key frame must not spill onto it."""
    mask = np.zeros(t.shape[0], bool)
    if t.shape[0] == 0:
        return mask
    for t0, t1 in intervals:
        inside = (t >= t0 - EPS) & (t <= t1 + EPS)  # frame times are rounded to EPS
        if inside.any():
            mask |= inside
        else:
            mask[int(np.argmin(np.abs(t - (t0 + t1) / 2.0)))] = True
    return mask


def alias_contacts(contacts: Iterable[Mapping[str, Any]], aliases: Mapping[str, str]) -> list[dict[str, Any]]:
    """Contacts that name segments (an object's `parts`) as contacts of the physical objects.

    A vision pipeline reports contacts between segments (`cup_seg2` touches `hand_seg1`); the
    relations are between objects, so both ids go through the part -> object map. A contact
    between two segments of one object says nothing about other objects and is dropped."""
    out = []
    for c in contacts:
        a, b = (aliases.get(o, o) for o in c["objects"])
        if a != b:
            out.append({**c, "objects": [a, b]})
    return out


def split_intervals(
    intervals: Iterable[Iterable[float]], key_span: float
) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """(key-frame marks, real intervals): intervals no longer than `key_span` are key frames."""
    key: list[tuple[float, float]] = []
    real: list[tuple[float, float]] = []
    for t0, t1 in intervals:
        (key if t1 - t0 <= key_span else real).append((float(t0), float(t1)))
    return key, real


def gap_deviation(rel: np.ndarray, s: int, e: int, h: int = 2) -> np.ndarray:
    """Per axis, for the frames strictly between marks s and e, how far the relative vector is
    from its value at the nearer (in vector terms) of the two marks, (e - s - 1, 3). A mark's
    value is the mean over it and the `h` frames next to it inside the gap (the frames a hold
    would fill), so one noisy centroid at the key frame does not decide the hold."""
    inner = rel[s + 1 : e]
    ref_s, ref_e = rel[s : min(s + h + 1, e)].mean(0), rel[max(e - h, s + 1) : e + 1].mean(0)
    d_s, d_e = np.abs(inner - ref_s), np.abs(inner - ref_e)
    nearer_s = np.linalg.norm(d_s, axis=1) <= np.linalg.norm(d_e, axis=1)
    dev: np.ndarray = np.where(nearer_s[:, None], d_s, d_e)
    return dev


def held(dev: np.ndarray, tol: Tolerances) -> bool:
    """Did a pair stay in contact over a gap, given `gap_deviation`? Vertically (objects in
    contact separate along the up axis) the median must stay within `tol.contact_apart`;
    overall (sliding contact) the mean within `tol.contact_slide`."""
    return bool(np.median(dev[:, 1]) <= tol.contact_apart and np.linalg.norm(dev, axis=1).mean() <= tol.contact_slide)


def hold_between_keys(
    key: np.ndarray, real: np.ndarray, rel: np.ndarray, present: np.ndarray, tol: Tolerances
) -> np.ndarray:
    """Touching per frame of one pair from key-frame marks (`key`) and real intervals (`real`).

    Contacts given only at key frames (instants where a contact starts, ends or is sampled)
    hold in between when both bounding frames are key marks, both objects stay present and
    they do not move apart. Without boxes, "apart" is judged on the relative centroid vector
    `rel` (F, 3) against its values at the two marks (`held`): a chopping knife lifted between
    strikes or a cup lifted off the table (however far the table's centroid is) separates
    vertically; a knife sawing along a cucumber or a spoon stirring slides but keeps touching;
    a bowl lowered over an item moves once and then rests at the later mark's offset. A
    median and a mean, not the maximum, keep centroid noise over a long hold from
    breaking it."""
    mask: np.ndarray = key | real
    marked = np.flatnonzero(mask)
    out = mask.copy()
    if marked.shape[0] < 2:
        return out
    a, b = marked[:-1], marked[1:]
    for s, e in zip(a[b - a > 1].tolist(), b[b - a > 1].tolist(), strict=True):
        if key[s] and key[e] and present[s : e + 1].all() and held(gap_deviation(rel, s, e), tol):
            out[s + 1 : e] = True
    return out


def contact_override(
    scene: Scene, contacts: Iterable[Mapping[str, Any]], tol: Tolerances
) -> dict[tuple[int, int], np.ndarray]:
    """Upstream touching per named pair (i < j), every contact entry of the pair combined."""
    index = {oid: n for n, oid in enumerate(scene.ids)}
    key_span = tol.key_contact_frames / tol.reference_fps
    keys: dict[tuple[int, int], np.ndarray] = {}
    reals: dict[tuple[int, int], np.ndarray] = {}
    for c in contacts:
        a, b = c["objects"]
        if a not in index or b not in index or a == b:
            continue
        lo_i, hi_i = sorted((index[a], index[b]))
        pair = (lo_i, hi_i)
        k, r = split_intervals(c.get("intervals") or [], key_span)
        keys[pair] = keys.get(pair, np.zeros(scene.t.shape[0], bool)) | contact_mask(scene.t, k)
        reals[pair] = reals.get(pair, np.zeros(scene.t.shape[0], bool)) | contact_mask(scene.t, r)
    if tol.key_frames:
        # on a key-frame timeline every contact is key-frame evidence: a break between two
        # contacts of a pair holds while the pair stays together (segmentation lost the contact)
        keys = {p: keys[p] | reals[p] for p in keys}
    present, centre = scene.present, scene.centre
    return {
        (i, j): hold_between_keys(
            keys[i, j], reals[i, j], centre[:, i] - centre[:, j], present[:, i] & present[:, j], tol
        )
        for i, j in keys
    }


def touching_rows(
    scene: Scene, tol: Tolerances, contacts: Iterable[Mapping[str, Any]], pairs: Pairs, gap: np.ndarray
) -> np.ndarray:
    """Codes A/N/T per pair row, (1, Q, F), from the pairs' box gap `gap_rows` (1, Q, F)."""
    gap = refine_with_clouds(scene, gap, tol, pairs)
    has_box = frames_last(scene.has_box)
    touch = pairs.first(has_box) & pairs.second(has_box) & (gap <= tol.contact)
    for (i, j), m in contact_override(scene, contacts, tol).items():
        touch[0, pairs.row(i, j)] = m
    present = frames_last(scene.present)
    both = pairs.first(present) & pairs.second(present)
    codes: np.ndarray = np.where(both, np.where(touch, T, N), A).astype(np.int8)
    return codes


def touching(scene: Scene, tol: Tolerances, contacts: Iterable[Mapping[str, Any]] = ()) -> np.ndarray:
    """Codes A/N/T, (F, N, N), symmetric; the diagonal is A."""
    pairs = Pairs.of(len(scene.ids))
    a, b = Boxes.of_pairs(scene.lo, scene.hi, pairs)
    gap = gap_rows(box_separation(a.lo, a.hi, b.lo, b.hi))
    return pairs.full(touching_rows(scene, tol, contacts, pairs, gap), A)
