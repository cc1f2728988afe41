"""Time-bucketed binary arrays: how pose and geometry series are laid out in every store.

A series (one pose segment of a frame, or one object's geometry track) is cut into buckets of
`BUCKET_SECONDS`, and a window denser than `BUCKET_BYTES` of samples into several buckets (so a
bucket stays far below MongoDB's 16 MiB document limit whatever the rate: 270,000 poses in 10 s
are 17 MB). Each bucket holds its samples as little-endian float64 blobs and, so that
interpolation across a bucket boundary needs no second read, a copy of the next bucket's first
sample. The per-memory *series index* (the first time of every bucket) is small and lets a
lookup pick the single bucket that can hold the answer before touching the store.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.model import GeometryTrack, PoseSegment

BUCKET_SECONDS = 10.0
#: most bytes of samples (times and values) one bucket holds: a quarter of MongoDB's 16 MiB
#: document limit, the rest is margin for the next-sample copy, field names and BSON framing
BUCKET_BYTES = 4 * 1024 * 1024
POSE_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw")


@dataclass
class Bucket:
    kind: str  # "pose" | "geometry"
    key: str  # frame (pose) or object id (geometry)
    segment: int  # position of the series among the memory's series of this kind
    index: int  # bucket number within the series
    t: np.ndarray  # (n,)
    values: np.ndarray  # (n, k)
    next_t: float | None = None
    next_values: np.ndarray | None = None  # (k,)

    def to_record(self) -> dict[str, Any]:
        """Plain fields + bytes, the shape both backends persist."""
        return {
            "kind": self.kind,
            "key": self.key,
            "segment": self.segment,
            "index": self.index,
            "t_first": float(self.t[0]),
            "t_last": float(self.t[-1]),
            "n": int(self.t.shape[0]),
            "width": int(self.values.shape[1]),
            "t": self.t.astype("<f8").tobytes(),
            "v": self.values.astype("<f8").tobytes(),
            "next": None
            if self.next_t is None
            else np.concatenate([[self.next_t], self.next_values]).astype("<f8").tobytes(),
        }

    @classmethod
    def from_record(cls, r: dict[str, Any]) -> Bucket:
        t = np.frombuffer(r["t"], dtype="<f8")
        values = np.frombuffer(r["v"], dtype="<f8").reshape(int(r["n"]), int(r["width"]))
        nxt = None if r.get("next") is None else np.frombuffer(r["next"], dtype="<f8")
        return cls(
            r["kind"],
            r["key"],
            int(r["segment"]),
            int(r["index"]),
            t,
            values,
            None if nxt is None else float(nxt[0]),
            None if nxt is None else nxt[1:],
        )


@dataclass
class SeriesInfo:
    """Index entry of one series: enough to choose buckets without reading them."""

    kind: str
    key: str
    segment: int
    columns: list[str]
    n: int
    t_first: float
    t_last: float
    bucket_t_first: list[float]
    attrs: dict[str, Any] = field(default_factory=dict)  # pose: {"parent": …}; geometry: extras

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SeriesInfo:
        return cls(**d)

    def bucket_for(self, t: float) -> int | None:
        """The bucket whose samples include the latest one at or before `t` (None: before start)."""
        if t < self.t_first:
            return None
        return int(np.searchsorted(self.bucket_t_first, t, side="right")) - 1


def samples_per_bucket(columns: int, max_bytes: int = BUCKET_BYTES) -> int:
    """Most samples of `columns` float64 values (plus the time) one bucket may hold."""
    return max(1, max_bytes // (8 * (1 + columns)))


def _cut(t: np.ndarray, width: float, max_samples: int | None = None) -> list[tuple[int, int]]:
    """Index ranges [a, b) of samples falling into consecutive windows of `width` seconds, a
    window of more than `max_samples` cut into runs of that many. Times are strictly increasing
    (validation), so every bucket starts at a time of its own and lookups by `bucket_t_first`
    find the one bucket holding a time whichever way the series was cut."""
    if t.size == 0:
        return []
    window = np.floor((t - t[0]) / width).astype(np.int64)
    edges = np.flatnonzero(np.diff(window)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [t.size]])
    ranges = list(zip(starts.tolist(), ends.tolist(), strict=True))
    if max_samples is None:
        return ranges
    return [(i, min(i + max_samples, b)) for a, b in ranges for i in range(a, b, max_samples)]


def _bucketize(
    kind: str,
    key: str,
    segment: int,
    t: np.ndarray,
    values: np.ndarray,
    columns: list[str],
    attrs: dict[str, Any],
    width: float,
) -> tuple[SeriesInfo, list[Bucket]]:
    ranges = _cut(t, width, samples_per_bucket(values.shape[1]))
    buckets = []
    for i, (a, b) in enumerate(ranges):
        nxt = b if b < t.size else None
        buckets.append(
            Bucket(
                kind,
                key,
                segment,
                i,
                t[a:b],
                values[a:b],
                None if nxt is None else float(t[nxt]),
                None if nxt is None else values[nxt],
            )
        )
    info = SeriesInfo(
        kind,
        key,
        segment,
        columns,
        int(t.size),
        float(t[0]),
        float(t[-1]),
        [float(t[a]) for a, _ in ranges],
        attrs,
    )
    return info, buckets


def pose_buckets(segments: list[PoseSegment], width: float = BUCKET_SECONDS) -> tuple[list[SeriesInfo], list[Bucket]]:
    infos, buckets = [], []
    for i, s in enumerate(segments):
        values = np.hstack([s.position, s.orientation])
        info, bs = _bucketize("pose", s.frame, i, s.t, values, list(POSE_COLUMNS), {"parent": s.parent}, width)
        infos.append(info)
        buckets.extend(bs)
    return infos, buckets


def _geometry_columns(g: GeometryTrack) -> tuple[list[str], np.ndarray]:
    names, blocks = [], []
    for name in ("aabb_min", "aabb_max", "centroid"):
        arr = getattr(g, name)
        if arr is not None:
            names += [f"{name}.{c}" for c in "xyz"]
            blocks.append(arr)
    return names, np.hstack(blocks)


def geometry_buckets(
    tracks: list[GeometryTrack], width: float = BUCKET_SECONDS
) -> tuple[list[SeriesInfo], list[Bucket]]:
    infos, buckets = [], []
    for i, g in enumerate(tracks):
        columns, values = _geometry_columns(g)
        info, bs = _bucketize("geometry", g.object, i, g.t, values, columns, dict(g.extra), width)
        infos.append(info)
        buckets.extend(bs)
    return infos, buckets


def join(buckets: list[Bucket]) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate one series' buckets (in index order) back into (t, values)."""
    ordered = sorted(buckets, key=lambda b: b.index)
    return np.concatenate([b.t for b in ordered]), np.vstack([b.values for b in ordered])


def pose_segment(info: SeriesInfo, buckets: list[Bucket]) -> PoseSegment:
    t, v = join(buckets)
    return PoseSegment(info.key, info.attrs["parent"], t, v[:, :3].copy(), v[:, 3:7].copy())


def geometry_track(info: SeriesInfo, buckets: list[Bucket]) -> GeometryTrack:
    t, v = join(buckets)
    cols: dict[str, np.ndarray] = {}
    for j, name in enumerate(info.columns[::3]):
        cols[name.split(".")[0]] = v[:, 3 * j : 3 * j + 3].copy()
    return GeometryTrack(
        info.key, t, cols.get("aabb_min"), cols.get("aabb_max"), cols.get("centroid"), dict(info.attrs)
    )
