"""Pose lookups of one stored memory: `pose` (one time), `poses` (many), `trajectory`, `frames`.

A lookup resolves the chain of series in force at t from the frame tree (index only), picks for
each level the one bucket holding the latest sample at or before t, fetches all of them that the
LRU does not hold in ONE read of its version (`Store.series_snapshot`: one round trip on MongoDB,
the version check included), samples each level and composes the chain. Chains are memoised per
tree epoch, so a warm single lookup is a few bisects, one dict lookup per level and float
arithmetic.
"""

from __future__ import annotations

import math
import sys
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from memories.poses import scalar, transforms
from memories.poses.cache import BucketCache, Ref
from memories.poses.errors import PoseError, PoseUnknown, TooManySamples
from memories.poses.interpolation import bucket_track, check_mode, latest_index, sample, sample_view
from memories.poses.tf_tree import Chain, FrameTree
from memories.series import Bucket, SeriesInfo
from memories.store.base import Replaced, Store, VersionGone

CHAIN_MEMO_LIMIT = 4096


@dataclass(frozen=True)
class PoseAnswer:
    """Pose of `frame` in `relative_to` at `time`; `stale_for` > 0 when some level of the chain had
    no sample at or after `time` (seconds since that level's last sample, max over the chain)."""

    frame: str
    relative_to: str
    time: float
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    stale_for: float
    interpolation: str = "linear"

    def as_dict(self) -> dict[str, Any]:
        return {
            "frame": self.frame,
            "relative_to": self.relative_to,
            "time": self.time,
            "position": list(self.position),
            "orientation": list(self.orientation),
            "stale_for": self.stale_for,
            "interpolation": self.interpolation,
        }


@dataclass(frozen=True)
class Trajectory:
    """Poses of `frame` in `relative_to` at times `t` (n,), with per-time `stale_for` (n,)."""

    frame: str
    relative_to: str
    interpolation: str
    t: np.ndarray
    position: np.ndarray  # (n, 3)
    orientation: np.ndarray  # (n, 4)
    stale_for: np.ndarray  # (n,)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def answers(self, times: list[float] | None = None) -> list[PoseAnswer]:
        """Each time as the single lookup answers it (`times`: the times as asked, else `t`)."""
        ts = self.t.tolist() if times is None else times
        rows = zip(ts, self.position.tolist(), self.orientation.tolist(), self.stale_for.tolist(), strict=True)
        return [PoseAnswer(self.frame, self.relative_to, t, p, q, s, self.interpolation) for t, p, q, s in rows]

    def as_dict(self) -> dict[str, Any]:
        return {
            "frame": self.frame,
            "relative_to": self.relative_to,
            "interpolation": self.interpolation,
            "t": self.t.tolist(),
            "position": self.position.tolist(),
            "orientation": self.orientation.tolist(),
            "stale_for": self.stale_for.tolist(),
        }


@dataclass(frozen=True)
class Plan:
    """A chain precomputed for the single-lookup hot path, valid for t in [lo, hi) (one epoch).

    `levels` are `(segment, bucket_t_first)` of the up levels top first, then the down levels top
    first; `n_up` of them are up. Precomputing this once per epoch keeps the per-lookup work to
    one bisect per level, one dict read per level and the arithmetic.
    """

    chain: Chain
    lo: float
    hi: float
    levels: tuple[tuple[int, list[float]], ...]
    n_up: int
    t_last: float  # the earliest last sample over the levels: stale_for = max(0, t - t_last)

    @classmethod
    def of(cls, chain: Chain, lo: float, hi: float) -> Plan:
        up = [(i.segment, i.bucket_t_first) for i in reversed(chain.up)]
        down = [(i.segment, i.bucket_t_first) for i in reversed(chain.down)]
        t_last = min((i.t_last for i in chain.levels), default=float("inf"))
        return cls(chain, lo, hi, tuple(up + down), len(up), t_last)


class PoseService:
    """Pose queries over one version (revision) of a memory of a store. Buckets are only taken
    from that version: once the memory is replaced, a lookup raises `Replaced` (and `replaced`
    is set), and the caller builds a new service and asks again (`memories.store.base.reread`)."""

    def __init__(self, store: Store, memory_id: str, cache_buckets: int = 1024, max_samples: int | None = None):
        self.store = store
        self.memory_id = memory_id
        #: most samples one trajectory may hold (None: unbounded)
        self.max_samples = max_samples
        #: the version served: its revision, pose series index and a reader of its buckets only
        self.snapshot = store.series_snapshot(memory_id, "pose")
        self.revision = self.snapshot.revision
        self.replaced = False
        self.tree = FrameTree(self.snapshot.infos)
        self.cache = BucketCache(cache_buckets)
        self._chains: dict[tuple[str, str | None, int], Chain] = {}
        self._plans: dict[tuple[str, str | None], Plan] = {}

    # ------------------------------------------------------------------ plumbing
    def _fetch(self, refs: list[Ref]) -> list[Bucket]:
        """The buckets of this service's version, or `Replaced` (their refs may name nothing, or
        other samples, in the version stored now). The snapshot's reader proves the version in
        the same read (one round trip on MongoDB: a `find` of the buckets of its generation)."""
        try:
            return self.snapshot.read(refs)
        except VersionGone as gone:
            self.replaced = True
            raise Replaced(f"memory {self.memory_id!r} was replaced while its poses were read") from gone

    def chain(self, frame: str, relative_to: str | None, t: float) -> Chain:
        """The chain in force at t, memoised per tree epoch (refusals are not memoised)."""
        key = (frame, relative_to, self.tree.epoch(t))
        chain = self._chains.get(key)
        if chain is None:
            chain = self.tree.chain(frame, relative_to, t)
            if len(self._chains) >= CHAIN_MEMO_LIMIT:
                self._chains.clear()
            self._chains[key] = chain
        return chain

    def plan(self, frame: str, relative_to: str | None, t: float) -> Plan:
        """The `Plan` of the chain in force at t; the last one per frame pair is kept, so a run of
        lookups within one epoch (the common case: most memories have few epochs) skips even the
        epoch bisect."""
        pair = (frame, relative_to)
        plan = self._plans.get(pair)
        if plan is not None and plan.lo <= t < plan.hi:
            return plan
        chain = self.chain(frame, relative_to, t)
        e = self.tree.epoch(t)
        changes = self.tree.change_times
        lo = changes[e] if e >= 0 else -math.inf
        hi = changes[e + 1] if e + 1 < len(changes) else math.inf
        plan = Plan.of(chain, lo, hi)
        if len(self._plans) >= CHAIN_MEMO_LIMIT:
            self._plans.clear()
        self._plans[pair] = plan
        return plan

    # ------------------------------------------------------------------ queries
    def frames(self) -> list[dict[str, Any]]:
        return self.tree.listing()

    def pose(self, frame: str, t: float, relative_to: str | None = None, interpolation: str = "linear") -> PoseAnswer:
        """Pose of `frame` in `relative_to` (default: its root at t) at t; raises a `PoseError`."""
        mode = check_mode(interpolation)
        t = float(t)
        plan = self.plan(frame, relative_to, t)
        refs = [("pose", seg, bisect_right(starts, t) - 1) for seg, starts in plan.levels]
        peek = self.cache.peek
        peeked = [peek(r) for r in refs]
        views = [v for v in peeked if v is not None]
        if len(views) < len(peeked):
            views = self.cache.views(refs, self._fetch)
        rows = [sample_view(mode, v, t) for v in views]
        n_up = plan.n_up
        up = scalar.compose_rows(rows[:n_up]) if n_up else [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        if n_up < len(rows):
            p, q = scalar.between_rows(scalar.compose_rows(rows[n_up:]), up)
        else:
            p, q = (up[0], up[1], up[2]), (up[3], up[4], up[5], up[6])
        stale = t - plan.t_last
        return PoseAnswer(frame, plan.chain.relative_to, t, p, q, stale if stale > 0.0 else 0.0, mode)

    def poses(
        self,
        frame: str,
        times: np.ndarray | Sequence[float],
        relative_to: str | None = None,
        interpolation: str = "linear",
    ) -> Trajectory:
        """Vectorised `pose` at many times (any order); raises if any time has no answer."""
        mode = check_mode(interpolation)
        times = np.asarray(times, dtype=np.float64).ravel()
        if times.size == 0:
            raise ValueError("no times given")
        # times in order (a window `every` dt, a trajectory) need no sort and no scatter back
        order = None if bool(np.all(times[1:] >= times[:-1])) else np.argsort(times, kind="stable")
        ts = times if order is None else times[order]
        if relative_to is None:
            relative_to = self.chain(frame, None, float(ts[0])).relative_to
        groups = self._epoch_groups(frame, relative_to, ts)
        refs = [r for chain, sl in groups for info in chain.levels for r in _level_refs(info, ts[sl])]
        buckets = self.cache.get_many(refs, self._fetch)
        if len(groups) == 1:  # one tree all along: the arrays as computed
            p, q, stale = _evaluate(groups[0][0], ts, mode, buckets)
            position, orientation = np.ascontiguousarray(p), np.ascontiguousarray(q)
        else:
            position, orientation, stale = np.empty((ts.size, 3)), np.empty((ts.size, 4)), np.zeros(ts.size)
            for chain, sl in groups:
                position[sl], orientation[sl], stale[sl] = _evaluate(chain, ts[sl], mode, buckets)
        if order is None:
            return Trajectory(frame, relative_to, mode, times, position, orientation, stale)
        out_p, out_q, out_s = (np.empty_like(a) for a in (position, orientation, stale))
        out_p[order], out_q[order], out_s[order] = position, orientation, stale
        return Trajectory(frame, relative_to, mode, times, out_p, out_q, out_s)

    def trajectory(
        self,
        frame: str,
        relative_to: str | None = None,
        start: float | None = None,
        end: float | None = None,
        rate: float | None = None,
        interpolation: str = "linear",
        limit: int | None = None,
    ) -> Trajectory:
        """Poses between `start` and `end` (closed; default: the frame's whole span) at every
        sample time of any level of the chain, or every 1/`rate` s from `start`. Times at which
        the chain is not yet known are left out; PoseUnknown if that leaves none. At most
        `limit` samples (default: the service's `max_samples`), else TooManySamples."""
        cap = limit if limit is not None else self.max_samples
        window = self.span(frame) if start is None or end is None else (start, end)
        start = window[0] if start is None else start
        end = window[1] if end is None else end
        if end < start:
            raise ValueError(f"end ({end}) is before start ({start})")
        if rate is not None:
            if not rate > 0 or not math.isfinite(rate):
                raise ValueError("rate must be a positive finite number")
            span = (end - start) * rate
            count = math.floor(span + 1e-9) + 1 if math.isfinite(span) else math.inf
            if count > (cap if cap is not None else sys.maxsize):
                raise TooManySamples(count, cap or sys.maxsize)
            times = start + np.arange(int(count)) / rate
        else:
            times = self._sample_times(frame, relative_to, start, end)
            if cap is not None and times.size > cap:
                raise TooManySamples(times.size, cap)
        known = self.known(frame, relative_to, times)
        if not known.any():
            if times.size:
                self.chain(frame, relative_to, float(times[0]))  # raises the reason
            known_from = self.tree.first_time(frame)
            raise PoseUnknown(frame, known_from if known_from is not None else start, start)
        return self.poses(frame, times[known], relative_to, interpolation)

    def span(self, frame: str) -> tuple[float, float]:
        """First and last sample time of `frame` (a root: of the whole memory), the default
        window of `trajectory`; UnknownFrame for a name the tree lacks."""
        series = self.tree.series(frame)
        if series:
            return series[0].t_first, max(i.t_last for i in series)
        return self._span()

    # ------------------------------------------------------------------ helpers
    def _span(self) -> tuple[float, float]:
        infos = [i for f in self.tree.names for i in self.tree.series(f)]
        if not infos:
            raise PoseError("the memory has no pose samples")
        return min(i.t_first for i in infos), max(i.t_last for i in infos)

    def _epoch_groups(self, frame: str, relative_to: str, ts: np.ndarray) -> list[tuple[Chain, slice]]:
        """Sorted times cut where the tree may change, with the chain in force in each piece (the
        few change times are looked up among the times, not every time among them)."""
        cuts = np.searchsorted(ts, np.asarray(self.tree.change_times, dtype=np.float64), side="left")
        bounds = sorted({0, ts.size, *cuts.tolist()})
        return [
            (self.chain(frame, relative_to, float(ts[a])), slice(a, b))
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)
        ]

    def known(self, frame: str, relative_to: str | None, times: np.ndarray) -> np.ndarray:
        """Mask of the times at which the chain from `frame` to `relative_to` can be resolved."""
        mask = np.zeros(times.size, dtype=bool)
        if times.size == 0:
            return mask
        epochs = np.searchsorted(self.tree.change_times, times, side="right")
        for e in np.flatnonzero(np.bincount(epochs)):  # the epochs present (a hash `unique` costs 10x)
            sel = epochs == e
            try:
                self.chain(frame, relative_to, float(times[sel][0]))
            except PoseError:
                continue
            mask |= sel
        return mask

    def _sample_times(self, frame: str, relative_to: str | None, start: float, end: float) -> np.ndarray:
        """Union of the sample times in [start, end] of every series of every chain in force."""
        probes = [start, *(c for c in self.tree.change_times if start < c <= end)]
        pieces: list[tuple[Chain, float, float]] = []
        bounds = [*probes[1:], np.nextafter(end, np.inf)]
        for a, b in zip(probes, bounds, strict=True):
            try:
                pieces.append((self.chain(frame, relative_to, a), a, b))
            except PoseError:
                continue
        refs = [
            ("pose", info.segment, k)
            for chain, a, b in pieces
            for info in chain.levels
            for k in range(max(bisect_right(info.bucket_t_first, a) - 1, 0), bisect_right(info.bucket_t_first, b))
        ]
        buckets = self.cache.get_many(refs, self._fetch)
        out = [np.array([start])] if not pieces else []
        for chain, a, b in pieces:
            for info in chain.levels:
                ks = range(max(bisect_right(info.bucket_t_first, a) - 1, 0), bisect_right(info.bucket_t_first, b))
                for k in ks:
                    t = buckets[("pose", info.segment, k)].t
                    out.append(t[(t >= a) & (t < b)])
        return np.unique(np.concatenate(out)) if out else np.array([start])


def _level_refs(info: SeriesInfo, ts: np.ndarray) -> list[Ref]:
    """The buckets of one level that sorted times `ts` fall into (distinct, ascending).

    Bucket k holds the times in [first[k], first[k+1]) (k = -1: before the first bucket). The
    bucket starts are looked up among the times rather than each time among the starts: a few
    dozen binary searches, not a million."""
    starts = np.searchsorted(ts, np.asarray(info.bucket_t_first, dtype=np.float64), side="left")
    counts = np.diff(np.concatenate(([0], starts, [ts.size])))  # times in bucket -1, 0, 1, ...
    return [("pose", info.segment, int(k)) for k in (np.flatnonzero(counts) - 1).tolist()]


def _sample_level(info: SeriesInfo, ts: np.ndarray, mode: str, buckets: dict[Ref, Bucket]) -> np.ndarray:
    """One level of the chain at sorted times `ts` as a `(7, n)` column block."""
    t, values = bucket_track([buckets[r] for r in _level_refs(info, ts)])
    if mode == "step":  # gather straight into the column layout
        columns: np.ndarray = np.take(np.ascontiguousarray(values.T), latest_index(t, ts), axis=1)
        return columns
    return np.ascontiguousarray(sample(mode, t, values, ts).T)


def _compose_levels(
    infos: Sequence[SeriesInfo], ts: np.ndarray, mode: str, buckets: dict[Ref, Bucket]
) -> transforms.Pose:
    if not infos:
        return transforms.identity(ts.size)
    block = transforms.compose_columns([_sample_level(info, ts, mode, buckets) for info in reversed(infos)])
    return block[:3].T, block[3:].T


def _evaluate(
    chain: Chain, ts: np.ndarray, mode: str, buckets: dict[Ref, Bucket]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses (n, 3), (n, 4) and `stale_for` (n,) of the chain at sorted times `ts`.

    In step mode the pose only changes where some level moves on to its next sample: a dense
    batch (a million times over a few thousand samples) composes each distinct pose once, at
    the first time it holds, and repeats it over the times it holds for."""
    t_last = min((info.t_last for info in chain.levels), default=np.inf)
    stale = np.maximum(ts - t_last, 0.0)  # the latest last sample over the levels: max(t - t_last)
    if mode == "step":
        starts = _step_starts(chain, ts, buckets)
        if 2 * starts.size <= ts.size:
            p, q = _compose_chain(chain, ts[starts], mode, buckets)
            held = np.diff(np.append(starts, ts.size))
            return np.repeat(p, held, axis=0), np.repeat(q, held, axis=0), stale
    p, q = _compose_chain(chain, ts, mode, buckets)
    return p, q, stale


def _compose_chain(chain: Chain, ts: np.ndarray, mode: str, buckets: dict[Ref, Bucket]) -> transforms.Pose:
    up = _compose_levels(chain.up, ts, mode, buckets)
    if chain.down:
        up = transforms.between(_compose_levels(chain.down, ts, mode, buckets), up)
    return up


def _step_starts(chain: Chain, ts: np.ndarray, buckets: dict[Ref, Bucket]) -> np.ndarray:
    """Indices into sorted `ts` where some level's latest sample changes (0 first): in step mode
    the pose is the same from one of them up to the next."""
    cuts = [np.zeros(1, dtype=np.intp)]
    for info in chain.levels:
        level = [buckets[r] for r in _level_refs(info, ts)]
        nexts = [np.array([b.next_t]) for b in level if b.next_t is not None]  # the copied next samples
        sample_times = np.concatenate([b.t for b in level] + nexts)
        cuts.append(np.searchsorted(ts, sample_times, side="left"))
    marks = np.zeros(ts.size + 1, dtype=bool)  # cuts at ts.size (after the last time) fall off
    for c in cuts:
        marks[c] = True
    return np.flatnonzero(marks[:-1])
