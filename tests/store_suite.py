"""The one store test suite every backend runs (`tests/test_store.py` binds it to backends).

`StoreSuite` needs a `backend` fixture (a `Backend`) and a `store` fixture opened on it. Only
behaviour promised by `memories.store.base.Store` is asserted; raw snapshots compare a backend's
persisted state with itself, before and after, so no test depends on a backend's layout.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from core.model import DERIVED_KINDS, FORMAT, ITEM_KINDS, GeometryTrack, Memory, PoseSegment
from memories import series
from memories.store.base import (
    Access,
    ConcurrentWrite,
    MemoryExists,
    MemoryFilter,
    MemoryNotFound,
    Store,
    VersionGone,
)

REPO = Path(__file__).resolve().parents[1]
INF = float("inf")


@dataclass
class Backend:
    """How the suite reaches one backend: its URL, a start-up path, and its raw state."""

    name: str
    url: str
    open: Callable[[], Store]  # a store on the same data, through the normal start-up path
    recover: Callable[[], Store]  # a store that settles everything a killed writer left behind
    raw: Callable[[], Any]  # every persisted record, comparable with ==


# ---------------------------------------------------------------------- test data
def _times(rng: np.random.Generator, start: float, duration: float) -> np.ndarray:
    """Strictly increasing, irregular sample times (5-15 Hz) inside [start, start+duration)."""
    t = start + np.cumsum(rng.uniform(0.066, 0.2, int(duration * 10) + 10))
    return t[t < start + duration]


def _quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def pose_segment(rng: np.random.Generator, frame: str, parent: str, start: float, duration: float) -> PoseSegment:
    t = _times(rng, start, duration)
    return PoseSegment(frame, parent, t, rng.normal(size=(t.size, 3)), _quaternions(rng, t.size))


def geometry_tracks(rng: np.random.Generator, start: float, duration: float) -> list[GeometryTrack]:
    t1, t2 = _times(rng, start, duration), _times(rng, start, duration / 2)
    lo = rng.normal(size=(t1.size, 3))
    return [
        GeometryTrack("cup", t1, lo, lo + rng.uniform(0.05, 0.2, (t1.size, 3)), None, {"frame": "camera"}),
        GeometryTrack("table", t2, centroid=rng.normal(size=(t2.size, 3))),
    ]


def narrative(start: float, end: float, failures: bool) -> dict[str, list[dict[str, Any]]]:
    """Items of every asserted kind, with instants, intervals and interval-less objects."""
    mid = (start + end) / 2
    grasp_failures = [{"id": "f1", "type": "ManipulationPoseUnreachable", "time": start + 1.5}] if failures else []
    return {
        "objects": [
            {"id": "pr2", "type": "PR2", "parts": ["gripper"]},
            {"id": "gripper", "type": "Hand"},
            {"id": "cup", "type": "Cup", "container": True, "aabb": {"min": [0, 0, 0], "max": [0.1, 0.1, 0.12]}},
            {"id": "table", "type": "KitchenTable", "supporting_surface": True},
        ],
        "events": [
            {"id": "e1", "type": "ContactEvent", "time": start + 2.0, "objects": ["gripper", "cup"]},
            {"id": "e2", "type": "LeavingContactEvent", "time": start + 3.0, "objects": ["cup", "table"]},
            {"id": "e3", "type": "ContactEvent", "time": mid, "objects": ["cup", "table"]},
        ],
        "actions": [
            {
                "id": "a1",
                "type": "Transporting",
                "start": start + 0.5,
                "end": end - 1.0,
                "status": "succeeded",
                "participants": [{"object": "pr2", "role": "AgentRole"}, {"object": "cup"}],
                "failures": [],
                "params": {"speed": 0.5, "nested": {"k": [1, 2.5, None, True]}},
            },
            {
                "id": "a2",
                "type": "Grasping",
                "start": start + 1.0,
                "end": start + 2.5,
                "parent": "a1",
                "status": "failed" if failures else "succeeded",
                "participants": [{"object": "cup"}],
                "failures": grasp_failures,
            },
        ],
        "motions": [{"id": "m1", "type": "ArmMotion", "part_moved": "gripper", "start": start + 1.8, "end": mid}],
        "reasoning": [{"id": "r1", "type": "LocationQuery", "start": start + 0.2, "end": start + 0.4, "action": "a1"}],
        "contacts": [{"objects": ["cup", "table"], "intervals": [[start, start + 3.0], [mid, end]]}],
        "annotations": [{"id": "n1", "type": "Label", "start": start, "end": end, "objects": ["cup"], "source": "h"}],
    }


def make_memory(
    memory_id: str,
    seed: int = 0,
    *,
    agent: str = "PR2",
    environment: str = "kitchen",
    start: float = 0.0,
    duration: float = 35.0,
    failures: bool = True,
    tracks: bool = True,
) -> Memory:
    """A memory built directly as `Memory`: every item kind, re-parented frames, two geometry kinds."""
    rng = np.random.default_rng(seed)
    end = start + duration
    doc: dict[str, Any] = {
        "format": FORMAT,
        "memory": {
            "id": memory_id,
            "name": f"episode {memory_id}",
            "agent": agent,
            "environment": environment,
            "start": start,
            "end": end,
            "time_origin": "episode",
            "meta": {"seed": seed, "tags": ["t"]},
        },
        **narrative(start, end, failures),
        "x_extra": {"kept": True},
    }
    if not tracks:
        return Memory(doc)
    half = duration / 2
    poses = [
        pose_segment(rng, "base", "map", start, duration),
        pose_segment(rng, "gripper", "base", start, half),
        pose_segment(rng, "gripper", "cup", start + half, half),
    ]
    return Memory(doc, poses, geometry_tracks(rng, start, duration))


def make_derived(start: float = 0.0, end: float = 35.0, tag: str = "v1") -> dict[str, list[dict[str, Any]]]:
    """Derived items of three kinds, including a situation open at the memory's end."""

    def item(i: int, typ: str, s: float, e: float | None) -> dict[str, Any]:
        return {
            "id": f"{tag}-{typ}-{i}",
            "type": typ,
            "start": s,
            "end": e,
            "objects": ["cup"],
            "rule": f"rule-{tag}",
            "evidence": ["e1"],
        }

    return {
        "situations": [item(0, "Holding", start + 2.0, start + 9.0), item(1, "Supported", start + 20.0, None)],
        "relations": [item(0, "On", start, start + 3.0), item(1, "Inside", start + 5.0, start + 6.0)],
        "esec": [item(0, "EsecRow", start, end)],
    }


# ---------------------------------------------------------------------- comparisons
def records(buckets: list[series.Bucket]) -> list[dict[str, Any]]:
    """Buckets as comparable records, in (kind, segment, index) order."""
    return sorted((b.to_record() for b in buckets), key=lambda r: (r["kind"], r["segment"], r["index"]))


def expected_records(memory: Memory) -> list[dict[str, Any]]:
    _, pose = series.pose_buckets(memory.poses)
    _, geo = series.geometry_buckets(memory.geometry)
    return records(pose + geo)


def assert_arrays_identical(a: np.ndarray | None, b: np.ndarray | None) -> None:
    if a is None or b is None:
        assert a is None and b is None
        return
    assert a.dtype == b.dtype == np.float64 and a.shape == b.shape
    assert a.tobytes() == b.tobytes()  # bit-exact, not approximately equal


def assert_same_memory(got: Memory, want: Memory) -> None:
    assert json.dumps(got.doc, sort_keys=True) == json.dumps(want.doc, sort_keys=True)
    assert [(p.frame, p.parent) for p in got.poses] == [(p.frame, p.parent) for p in want.poses]
    for g, w in zip(got.poses, want.poses, strict=True):
        for name in ("t", "position", "orientation"):
            assert_arrays_identical(getattr(g, name), getattr(w, name))
    assert [(g.object, g.extra) for g in got.geometry] == [(g.object, g.extra) for g in want.geometry]
    for g, w in zip(got.geometry, want.geometry, strict=True):
        for name in ("t", "aabb_min", "aabb_max", "centroid"):
            assert_arrays_identical(getattr(g, name), getattr(w, name))


def logical_snapshot(store: Store) -> dict[str, Any]:
    """Everything readable through the interface: headers (minus nothing), items, buckets."""
    out: dict[str, Any] = {}
    for memory_id in store.memory_ids():
        infos = store.series_index(memory_id)
        refs = [(i.kind, i.segment, b) for i in infos for b in range(len(i.bucket_t_first))]
        out[memory_id] = {
            "header": store.header(memory_id),
            "items": {k: store.items(memory_id, k) for k in (*ITEM_KINDS, *DERIVED_KINDS)},
            "buckets": records(store.read_buckets(memory_id, refs)),
        }
    return out


def reference_filter(items: list[dict[str, Any]], kind: str, t_min: float | None, t_max: float | None) -> list[str]:
    """Brute-force closed-interval intersection; an open end is +inf, no start never matches."""
    from core.model import item_interval

    out = []
    for it in items:
        s, e = item_interval(kind, it)
        if s is None:
            continue
        e = INF if e is None else e
        if (t_max is None or s <= t_max) and (t_min is None or e >= t_min):
            out.append(it["id"])
    return out


KILL_SCRIPT = """
import os, sys
from memories import series
from memories.store import open_store
from tests.store_suite import make_memory, make_derived
url, memory_id, seed, replace, after = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4] == "1", int(sys.argv[5])
store = open_store(url)
real = series.Bucket.to_record
calls = [0]
def dying(self):
    calls[0] += 1
    if calls[0] > after:
        os._exit(17)  # no cleanup, no finally: as if the process were killed
    return real(self)
series.Bucket.to_record = dying
store.put_memory(make_memory(memory_id, seed), make_derived(), replace=replace)
sys.exit(3)  # the writer was supposed to die first
"""


def run_killed_writer(url: str, memory_id: str, seed: int, *, replace: bool, after: int = 2) -> int:
    """Upload in a separate process that is killed (os._exit) mid-way through writing buckets."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    args = [sys.executable, "-c", KILL_SCRIPT, url, memory_id, str(seed), "1" if replace else "0", str(after)]
    return subprocess.run(args, env=env, cwd=REPO, timeout=60, capture_output=True).returncode


class MidWrite:
    """Runs `action` in another thread in the middle of the next write of this process: once the
    writer has read the stored header and encodes its first bucket, before it commits. The
    writer waits up to `wait` seconds for the action (a backend holding its write lock makes the
    action wait for the commit instead: then it lands after). `landed`: it finished mid-write."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, action: Callable[[], None], wait: float) -> None:
        self.action, self.wait = action, wait
        self.worker: threading.Thread | None = None
        self.landed = False
        real = series.Bucket.to_record

        def hooked(bucket: series.Bucket) -> dict[str, Any]:
            if self.worker is None:
                self.worker = threading.Thread(target=self.action)
                self.worker.start()
                self.worker.join(self.wait)
                self.landed = not self.worker.is_alive()
            return real(bucket)

        monkeypatch.setattr(series.Bucket, "to_record", hooked)

    def join(self) -> None:
        assert self.worker is not None, "the write never reached its buckets"
        self.worker.join()


def fail_after(real: Callable[..., Any], n: int) -> Callable[..., Any]:
    """`real`, except that calls after the first `n` raise: a failure mid-way through a write.

    A plain function, so it also works when patched in as a method."""
    calls = [0]

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        calls[0] += 1
        if calls[0] > n:
            raise OSError("injected failure")
        return real(*args, **kwargs)

    return wrapper


def unserializable() -> dict[str, Any]:
    """An item no backend can persist (neither JSON nor BSON encode an arbitrary object)."""
    return {"id": "bad", "type": "Label", "start": 1.0, "end": 2.0, "objects": [], "source": object()}


# ---------------------------------------------------------------------- the suite
class StoreSuite:
    """Behaviour every `Store` backend must show. Needs fixtures `backend` and `store`."""

    # -------------------------------------------------------------- put / header / list
    def test_put_and_header(self, store: Store) -> None:
        m = make_memory("m1", 1)
        store.put_memory(m, make_derived())
        head = store.header("m1")
        assert head is not None
        for k, v in m.header.items():
            assert head[k] == v
        assert head["format"] == FORMAT and head["extra"] == {"x_extra": {"kept": True}}
        counts = head["counts"]
        assert {k: counts[k] for k in ITEM_KINDS} == {k: len(m.items(k)) for k in ITEM_KINDS}
        assert counts["situations"] == 2 and counts["relations"] == 2 and counts["esec"] == 1
        assert counts["failures"] == 1
        assert counts["pose_samples"] == sum(len(p) for p in m.poses)
        assert counts["geometry_samples"] == sum(len(g) for g in m.geometry)
        assert store.has_memory("m1") and not store.has_memory("nope")
        assert store.header("nope") is None
        assert store.memory_ids() == ["m1"]

    def test_series_index(self, store: Store) -> None:
        m = make_memory("m1", 2)
        store.put_memory(m, {})
        infos = store.series_index("m1")
        assert [(i.kind, i.key, i.segment) for i in infos] == [
            ("pose", "base", 0),
            ("pose", "gripper", 1),
            ("pose", "gripper", 2),
            ("geometry", "cup", 0),
            ("geometry", "table", 1),
        ]
        assert [i.attrs for i in store.series_index("m1", "pose")] == [
            {"parent": "map"},
            {"parent": "base"},
            {"parent": "cup"},
        ]
        assert store.series_index("m1", "geometry")[0].attrs == {"frame": "camera"}
        with pytest.raises(MemoryNotFound):
            store.series_index("nope")

    def test_list_filters_and_paging(self, store: Store) -> None:
        specs = [  # id, agent, environment, start, duration, failures
            ("e", "PR2", "kitchen", 30.0, 10.0, True),
            ("b", "PR2", "lab", 0.0, 50.0, False),
            ("a", "Boxy", "kitchen", 0.0, 20.0, False),
            ("d", "Boxy", "lab", 100.0, 5.0, True),
            ("c", "PR2", "kitchen", 10.0, 10.0, False),
        ]
        for mid, agent, env, start, dur, fail in specs:
            store.put_memory(
                make_memory(mid, agent=agent, environment=env, start=start, duration=dur, failures=fail, tracks=False),
                {},
            )

        def ids(flt: MemoryFilter = MemoryFilter(), offset: int = 0, limit: int = 50) -> tuple[list[str], int]:
            headers, total = store.list_headers(flt, offset, limit)
            return [h["id"] for h in headers], total

        assert ids() == (["a", "b", "c", "e", "d"], 5)  # by start, then id
        assert ids(MemoryFilter(agent="PR2")) == (["b", "c", "e"], 3)
        assert ids(MemoryFilter(environment="lab")) == (["b", "d"], 2)
        assert ids(MemoryFilter(agent="Boxy", environment="kitchen")) == (["a"], 1)
        assert ids(MemoryFilter(start_after=10.0)) == (["c", "e", "d"], 3)
        assert ids(MemoryFilter(end_before=40.0)) == (["a", "c", "e"], 3)
        assert ids(MemoryFilter(start_after=5.0, end_before=40.0)) == (["c", "e"], 2)
        assert ids(MemoryFilter(has_failures=True)) == (["e", "d"], 2)
        assert ids(MemoryFilter(has_failures=False)) == (["a", "b", "c"], 3)
        assert ids(MemoryFilter(agent="nobody")) == ([], 0)
        assert ids(offset=1, limit=2) == (["b", "c"], 5)
        assert ids(offset=4, limit=2) == (["d"], 5)
        assert ids(offset=10) == ([], 5)
        assert ids(MemoryFilter(agent="PR2"), offset=2, limit=1) == (["e"], 3)
        assert ids(limit=0) == ([], 5)
        assert sorted(store.memory_ids()) == ["a", "b", "c", "d", "e"]

    # ----------------------------------------------------------------------- items
    def test_items_in_upload_order(self, store: Store) -> None:
        m = make_memory("m1", 3)
        derived = make_derived()
        store.put_memory(m, derived)
        for kind in ITEM_KINDS:
            assert store.items("m1", kind) == m.items(kind), kind
        assert store.derived("m1") == {k: derived.get(k, []) for k in DERIVED_KINDS}

    def test_items_order_is_upload_order_not_time(self, store: Store) -> None:
        m = make_memory("m1", tracks=False)
        m.doc["events"] = [
            {"id": f"e{i}", "type": "ContactEvent", "time": float(t), "objects": []}
            for i, t in enumerate([9.0, 1.0, 5.0, 1.0, 3.0])
        ]
        store.put_memory(m, {})
        assert [e["id"] for e in store.items("m1", "events")] == ["e0", "e1", "e2", "e3", "e4"]
        assert [e["id"] for e in store.items("m1", "events", t_min=1.0, t_max=3.0)] == ["e1", "e3", "e4"]

    def test_items_type_and_id_filters(self, store: Store) -> None:
        store.put_memory(make_memory("m1", 4), make_derived())
        assert [o["id"] for o in store.items("m1", "objects", types={"Cup", "Hand"})] == ["gripper", "cup"]
        assert [o["id"] for o in store.items("m1", "objects", ids=["table", "pr2", "zzz"])] == ["pr2", "table"]
        assert store.items("m1", "objects", types=["Cup"], ids=["pr2"]) == []
        assert [e["id"] for e in store.items("m1", "events", types=["ContactEvent"])] == ["e1", "e3"]
        assert [s["id"] for s in store.items("m1", "situations", types=["Supported"])] == ["v1-Supported-1"]
        assert store.items("m1", "events", types=["Nothing"]) == []
        with pytest.raises(MemoryNotFound):  # no such memory is not an empty list
            store.items("other", "events")

    @pytest.mark.parametrize(
        "t_min,t_max",
        [
            (None, None),
            (2.0, 2.0),
            (0.0, 1.0),
            (2.5, 9.0),
            (3.0, None),
            (None, 1.5),
            (9.0, 20.0),
            (17.5, 17.5),
            (34.0, 1000.0),
            (1000.0, None),
            (None, -1.0),
            (1.7, 1.79),
        ],
    )
    def test_items_time_filter(self, store: Store, t_min: float | None, t_max: float | None) -> None:
        """Closed-interval intersection against a brute-force reference, for every kind."""
        m = make_memory("m1", 5, tracks=False)
        derived = make_derived()
        store.put_memory(m, derived)
        all_items = {**{k: m.items(k) for k in ITEM_KINDS if k not in ("objects", "contacts")}, **derived}
        for kind, items in all_items.items():
            got = [it["id"] for it in store.items("m1", kind, t_min=t_min, t_max=t_max)]
            assert got == reference_filter(items, kind, t_min, t_max), (kind, t_min, t_max)

    def test_time_filter_edges(self, store: Store) -> None:
        derived = make_derived()  # Supported: [20, open); Holding: [2, 9]
        store.put_memory(make_memory("m1", tracks=False), derived)
        ids = lambda **kw: [s["id"] for s in store.items("m1", "situations", **kw)]  # noqa: E731
        assert ids(t_min=9.0, t_max=9.0) == ["v1-Holding-0"]  # closed at the end
        assert ids(t_min=2.0, t_max=2.0) == ["v1-Holding-0"]  # closed at the start
        assert ids(t_min=1e9) == ["v1-Supported-1"]  # open end = +inf
        assert ids(t_max=19.999) == ["v1-Holding-0"]
        assert ids(t_min=9.5, t_max=19.5) == []
        contacts = store.items("m1", "contacts", t_min=34.0)  # indexed by its first..last interval
        assert len(contacts) == 1
        assert store.items("m1", "contacts", t_max=-0.1) == []

    def test_time_filter_skips_items_without_interval(self, store: Store) -> None:
        store.put_memory(make_memory("m1", tracks=False), {})
        assert store.items("m1", "objects", t_max=100.0) == []
        assert store.items("m1", "objects", t_min=0.0) == []
        assert store.items("m1", "objects", t_min=0.0, t_max=100.0) == []

    # ----------------------------------------------------------------------- series
    def test_read_buckets_round_trip(self, store: Store) -> None:
        m = make_memory("m1", 6)
        store.put_memory(m, {})
        want = expected_records(m)
        assert len(want) > 10
        infos = store.series_index("m1")
        refs = [(i.kind, i.segment, b) for i in infos for b in range(len(i.bucket_t_first))]
        assert records(store.read_buckets("m1", refs)) == want

    def test_read_buckets_subset(self, store: Store) -> None:
        m = make_memory("m1", 7)
        store.put_memory(m, {})
        want = {(r["kind"], r["segment"], r["index"]): r for r in expected_records(m)}
        rng = np.random.default_rng(0)
        keys = list(want)
        pick = [keys[i] for i in sorted(rng.choice(len(keys), size=len(keys) // 2, replace=False))]
        got = records(store.read_buckets("m1", pick))
        assert got == [want[k] for k in sorted(pick)]
        assert store.read_buckets("m1", []) == []
        assert store.read_buckets("m1", [("pose", 99, 0), ("geometry", 0, 999)]) == []

    def test_bucket_lookup_answers_pose_at_time(self, store: Store) -> None:
        """The series index picks the one bucket holding the latest sample at or before t."""
        m = make_memory("m1", 8)
        store.put_memory(m, {})
        seg = m.poses[0]
        info = store.series_index("m1", "pose")[0]
        for t in (seg.t[0], seg.t[5] + 1e-9, seg.t[-1], float(seg.t[len(seg) // 2]), seg.t[-1] + 50):
            b = info.bucket_for(float(t))
            (bucket,) = store.read_buckets("m1", [("pose", info.segment, b)])
            j = int(np.searchsorted(seg.t, t, side="right")) - 1
            k = int(np.searchsorted(bucket.t, t, side="right")) - 1
            assert bucket.t[k] == seg.t[j]
            assert bucket.values[k].tobytes() == np.hstack([seg.position[j], seg.orientation[j]]).tobytes()
        assert info.bucket_for(float(seg.t[0]) - 1.0) is None

    def test_dense_series_are_cut_by_bytes_and_read_back_identically(self, store: Store) -> None:
        """270,000 poses within 10 s (17 MB of samples, more than one MongoDB document may hold)
        and a dense geometry track store like any memory: buckets of at most `BUCKET_BYTES`
        of samples, the memory and every lookup through the index as uploaded."""
        rng = np.random.default_rng(40)
        n = 270_000
        t = np.sort(rng.uniform(0.0, 10.0, n))
        t = t[np.concatenate([[True], np.diff(t) > 0])]  # strictly increasing
        dense = PoseSegment("wrist", "base", t, rng.normal(size=(t.size, 3)), _quaternions(rng, t.size))
        tg = np.linspace(0.0, 9.99, 120_000)
        lo = rng.normal(size=(tg.size, 3))
        m = make_memory("m1", 41)
        m.poses.append(dense)
        m.geometry.append(GeometryTrack("knife", tg, lo, lo + 0.1, lo + 0.05))
        store.put_memory(m, {})
        assert_same_memory(store.load_memory("m1"), m)
        infos = store.series_index("m1")
        refs = [(i.kind, i.segment, b) for i in infos for b in range(len(i.bucket_t_first))]
        got = store.read_buckets("m1", refs)
        assert records(got) == expected_records(m)
        assert max(len(r["t"]) + len(r["v"]) for r in records(got)) <= series.BUCKET_BYTES
        info = next(i for i in infos if i.key == "wrist")
        assert info.n == t.size and len(info.bucket_t_first) >= 5  # one 10 s window, cut by bytes
        for probe in (t[0], t[65_535], t[65_536] - 1e-9, t[65_536], t[n // 2] + 1e-9, t[-1], t[-1] + 3.0):
            b = info.bucket_for(float(probe))
            (bucket,) = store.read_buckets("m1", [("pose", info.segment, b)])
            j = int(np.searchsorted(t, probe, side="right")) - 1
            k = int(np.searchsorted(bucket.t, probe, side="right")) - 1
            assert k >= 0 and bucket.t[k] == t[j]
            assert bucket.values[k].tobytes() == np.hstack([dense.position[j], dense.orientation[j]]).tobytes()

    def test_series_snapshot_reads_its_own_version_only(self, backend: Backend, store: Store) -> None:
        """A snapshot's reader answers the buckets of the revision it was taken at; after a
        replace or a delete, through this store object or another one on the same data (another
        process), it refuses with VersionGone instead of answering buckets of another version."""
        m = make_memory("m1", 30)
        store.put_memory(m, {})
        snap = store.series_snapshot("m1", "pose")
        assert snap.revision == store.revision("m1")
        assert [i.as_dict() for i in snap.infos] == [i.as_dict() for i in store.series_index("m1", "pose")]
        refs = [(i.kind, i.segment, b) for i in snap.infos for b in range(len(i.bucket_t_first))]
        assert records(snap.read(refs)) == [r for r in expected_records(m) if r["kind"] == "pose"]
        with backend.open() as other:
            other.put_memory(make_memory("m1", 31), {}, replace=True)
        with pytest.raises(VersionGone):
            snap.read(refs[:1])
        fresh = store.series_snapshot("m1", "pose")
        assert fresh.revision != snap.revision and fresh.read(refs[:1])
        store.delete_memory("m1")
        with pytest.raises(VersionGone):
            fresh.read(refs[:1])
        with pytest.raises(MemoryNotFound):
            store.series_snapshot("m1")

    def test_load_memory_reproduces_memory(self, store: Store) -> None:
        m = make_memory("m1", 9)
        store.put_memory(m, make_derived())
        assert_same_memory(store.load_memory("m1"), m)
        bare = make_memory("bare", 9, tracks=False)
        store.put_memory(bare, {})
        assert_same_memory(store.load_memory("bare"), bare)
        with pytest.raises(MemoryNotFound):
            store.load_memory("nope")

    def test_reopen_sees_the_same_data(self, backend: Backend, store: Store) -> None:
        m = make_memory("m1", 10)
        store.put_memory(m, make_derived())
        before = logical_snapshot(store)
        with backend.open() as again:
            assert logical_snapshot(again) == before
            assert_same_memory(again.load_memory("m1"), m)

    # ------------------------------------------------------------ exists / replace / delete
    def test_memory_exists_leaves_store_unchanged(self, backend: Backend, store: Store) -> None:
        store.put_memory(make_memory("m1", 11), make_derived())
        raw = backend.raw()
        with pytest.raises(MemoryExists):
            store.put_memory(make_memory("m1", 12), {})
        assert backend.raw() == raw

    def test_replace_overwrites_everything(self, store: Store) -> None:
        store.put_memory(make_memory("m1", 13, duration=45.0), make_derived())
        store.put_memory(make_memory("other", 14), make_derived(tag="o"))
        other = logical_snapshot(store)["other"]
        new = make_memory("m1", 15, agent="Boxy", duration=12.0, failures=False)
        new.doc["events"] = new.doc["events"][:1]
        new.poses = new.poses[:1]
        store.put_memory(new, {"relations": make_derived(tag="v2")["relations"]}, replace=True)
        assert_same_memory(store.load_memory("m1"), new)
        assert store.header("m1")["agent"] == "Boxy"
        assert store.items("m1", "situations") == [] and store.items("m1", "esec") == []
        assert [r["id"] for r in store.items("m1", "relations")] == ["v2-On-0", "v2-Inside-1"]
        infos = store.series_index("m1")
        refs = [(i.kind, i.segment, b) for i in infos for b in range(len(i.bucket_t_first))]
        assert records(store.read_buckets("m1", refs)) == expected_records(new)
        stale = [("pose", 1, 0), ("pose", 0, 4), ("geometry", 0, 4)]  # existed only in the old upload
        assert store.read_buckets("m1", stale) == []
        assert logical_snapshot(store)["other"] == other

    def test_delete(self, backend: Backend, store: Store) -> None:
        store.put_memory(make_memory("keep", 16), make_derived())
        raw = backend.raw()
        store.put_memory(make_memory("gone", 17), make_derived())
        assert store.delete_memory("gone") is True
        assert store.delete_memory("gone") is False
        assert store.header("gone") is None
        with pytest.raises(MemoryNotFound):
            store.items("gone", "events")
        with pytest.raises(MemoryNotFound):
            store.read_buckets("gone", [("pose", 0, 0)])
        assert backend.raw() == raw  # nothing of it left anywhere
        assert store.memory_ids() == ["keep"]
        store.put_memory(make_memory("gone", 18), {})  # the id is free again
        assert store.has_memory("gone")

    def test_replace_derived_leaves_other_kinds(self, store: Store) -> None:
        m = make_memory("m1", 19)
        store.put_memory(m, make_derived())
        store.put_memory(make_memory("other", 20), make_derived(tag="o"))
        before = logical_snapshot(store)
        new = make_derived(tag="v2")["situations"][:1]
        store.replace_derived("m1", {"situations": new})
        after = logical_snapshot(store)
        assert after["other"] == before["other"]
        assert after["m1"]["items"]["situations"] == new
        for kind in (*ITEM_KINDS, "relations", "esec"):
            assert after["m1"]["items"][kind] == before["m1"]["items"][kind], kind
        assert after["m1"]["buckets"] == before["m1"]["buckets"]
        assert after["m1"]["header"]["counts"] == {**before["m1"]["header"]["counts"], "situations": 1}
        store.replace_derived("m1", {"activities": [make_derived()["esec"][0]], "esec": []})
        assert store.header("m1")["counts"]["activities"] == 1 and store.header("m1")["counts"]["esec"] == 0
        assert store.items("m1", "esec") == [] and len(store.items("m1", "activities")) == 1
        assert_same_memory(store.load_memory("m1"), m)
        with pytest.raises(MemoryNotFound):
            store.replace_derived("nope", {"situations": []})

    # ------------------------------------------------------------------------- docs
    def test_docs(self, store: Store) -> None:
        assert store.get_doc("models", "esec") is None and store.list_docs("models") == []
        store.put_doc("models", "esec", {"weights": [0.5, 1.0], "meta": {"n": 3}})
        store.put_doc("models", "alpha", {"x": 1})
        store.put_doc("other", "esec", {"y": 2})
        assert store.get_doc("models", "esec") == {"weights": [0.5, 1.0], "meta": {"n": 3}}
        store.put_doc("models", "esec", {"weights": []})
        assert store.get_doc("models", "esec") == {"weights": []}
        assert store.list_docs("models") == ["alpha", "esec"]
        assert store.list_docs("other") == ["esec"] and store.get_doc("other", "esec") == {"y": 2}

    def test_creating_a_doc_keeps_an_existing_one_and_one_creator_wins(self, store: Store) -> None:
        assert store.put_doc("models", "m", {"v": 0}, replace=False) is True
        assert store.put_doc("models", "m", {"v": 1}, replace=False) is False
        assert store.get_doc("models", "m") == {"v": 0}
        assert store.put_doc("models", "m", {"v": 2}) is True and store.get_doc("models", "m") == {"v": 2}
        barrier = threading.Barrier(6)

        def create(i: int) -> bool:
            barrier.wait()
            return store.put_doc("models", "raced", {"v": i}, replace=False)

        with ThreadPoolExecutor(6) as pool:
            won = list(pool.map(create, range(6)))
        assert won.count(True) == 1  # the others were told, none acknowledged and then lost
        assert store.get_doc("models", "raced") == {"v": won.index(True)}

    # ------------------------------------------------------- visibility under writes
    @pytest.mark.parametrize("based_on_revision", [False, True])
    def test_a_write_never_commits_the_access_it_read_before_a_visibility_change(
        self, backend: Backend, store: Store, monkeypatch: pytest.MonkeyPatch, based_on_revision: bool
    ) -> None:
        """A replace (or an append: a write based on the revision it read) whose header read came
        before another process made the memory private must not leave it public: the change
        lands after the commit, or the write loses (`ConcurrentWrite`) and its retry keeps it."""
        store.put_memory(make_memory("m1", 30), make_derived(), access=Access("lab", public=True))
        revision = store.revision("m1") if based_on_revision else None
        with backend.open() as other:  # another process
            # SQLite holds its write lock while it writes: the change waits for the commit
            racer = MidWrite(monkeypatch, lambda: other.set_access("m1", Access("lab", public=False)), 0.5)
            if backend.name != "sqlite":
                racer.wait = 60.0  # no lock: the change lands mid-write, always
            try:
                new = make_memory("m1", 31)
                store.put_memory(new, make_derived(tag="v2"), replace=True, expected_revision=revision)
                lost = False
            except ConcurrentWrite:
                lost = True
            racer.join()
            monkeypatch.undo()
            assert racer.landed == (backend.name != "sqlite")
            assert lost == racer.landed  # a write that saw an older header never commits over it
            assert Access.of(store.header("m1")) == Access("lab", public=False)
            assert Access.of(other.header("m1")) == Access("lab", public=False)
            if lost:  # the retry reads the new access and keeps it
                store.put_memory(make_memory("m1", 31), make_derived(tag="v2"), replace=True)
            assert_same_memory(store.load_memory("m1"), make_memory("m1", 31))
            assert Access.of(store.header("m1")) == Access("lab", public=False)

    def test_a_visibility_change_is_a_new_revision_for_every_guard(self, store: Store) -> None:
        store.put_memory(make_memory("m1", 32), make_derived(), access=Access("lab", public=True))
        before = store.revision("m1")
        store.set_access("m1", Access("lab", public=False))
        assert store.revision("m1") != before
        with pytest.raises(ConcurrentWrite):
            store.put_memory(make_memory("m1", 33), make_derived(), replace=True, expected_revision=before)
        with pytest.raises(ConcurrentWrite):
            store.replace_derived("m1", make_derived(tag="v2"), expected_revision=before)
        assert Access.of(store.header("m1")) == Access("lab", public=False)
        with pytest.raises(MemoryNotFound):
            store.set_access("nope", Access("lab", public=False))

    def test_a_doc_replaced_only_while_it_is_the_one_read(self, backend: Backend, store: Store) -> None:
        """Compare-and-set of side documents, across store objects (processes): a replace based
        on a document another write has changed since is refused and changes nothing."""
        assert store.put_doc("models", "m", {"v": 0, "owner": {"public": False}}) is True
        read = store.get_doc("models", "m")
        assert read is not None
        with backend.open() as other:
            assert other.put_doc("models", "m", {"v": 1, "owner": {"public": False}}, expected=read) is True
            assert store.put_doc("models", "m", {"v": 2, "owner": {"public": True}}, expected=read) is False
            assert other.get_doc("models", "m") == {"v": 1, "owner": {"public": False}}
            now = store.get_doc("models", "m")
            assert store.put_doc("models", "m", {"v": 3}, expected=now) is True
        assert store.get_doc("models", "m") == {"v": 3}
        assert store.put_doc("models", "gone", {"v": 0}, expected={"v": 0}) is False
        assert store.get_doc("models", "gone") is None
        barrier = threading.Barrier(4)
        base = store.get_doc("models", "m")

        def swap(i: int) -> bool:
            barrier.wait()
            return store.put_doc("models", "m", {"v": 10 + i}, expected=base)

        with ThreadPoolExecutor(4) as pool:
            won = list(pool.map(swap, range(4)))
        assert won.count(True) == 1 and store.get_doc("models", "m") == {"v": 10 + won.index(True)}

    # -------------------------------------------------------------------- atomicity
    @pytest.mark.parametrize("replace", [False, True])
    def test_failure_while_writing_buckets_changes_nothing(
        self, backend: Backend, store: Store, monkeypatch: pytest.MonkeyPatch, replace: bool
    ) -> None:
        store.put_memory(make_memory("other", 21), make_derived())
        if replace:
            store.put_memory(make_memory("m1", 22), make_derived())
        raw, logical = backend.raw(), logical_snapshot(store)
        monkeypatch.setattr(series.Bucket, "to_record", fail_after(series.Bucket.to_record, 3))
        with pytest.raises(OSError, match="injected"):
            store.put_memory(make_memory("m1", 23), make_derived(tag="v2"), replace=replace)
        monkeypatch.undo()
        assert backend.raw() == raw and logical_snapshot(store) == logical
        store.put_memory(make_memory("m1", 23), {}, replace=True)  # and the store still works
        assert_same_memory(store.load_memory("m1"), make_memory("m1", 23))

    @pytest.mark.parametrize("replace", [False, True])
    def test_unstorable_item_changes_nothing(self, backend: Backend, store: Store, replace: bool) -> None:
        """The last asserted kind fails to encode after the earlier kinds were written."""
        if replace:
            store.put_memory(make_memory("m1", 24), make_derived())
        raw = backend.raw()
        bad = make_memory("m1", 25)
        bad.doc["annotations"].append(unserializable())
        with pytest.raises(Exception):  # noqa: B017 - JSON and BSON raise different types
            store.put_memory(bad, make_derived(), replace=replace)
        assert backend.raw() == raw

    def test_failed_replace_derived_changes_nothing(self, backend: Backend, store: Store) -> None:
        store.put_memory(make_memory("m1", 26), make_derived())
        raw = backend.raw()
        derived = make_derived(tag="v2")
        derived["esec"].append(unserializable())  # situations and relations come first
        with pytest.raises(Exception):  # noqa: B017
            store.replace_derived("m1", derived)
        assert backend.raw() == raw

    @pytest.mark.parametrize("replace", [False, True])
    def test_killed_writer_leaves_previous_state(self, backend: Backend, store: Store, replace: bool) -> None:
        store.put_memory(make_memory("other", 27), make_derived())
        if replace:
            store.put_memory(make_memory("m1", 28), make_derived())
        raw, logical = backend.raw(), logical_snapshot(store)
        assert run_killed_writer(backend.url, "m1", 29, replace=replace) == 17
        with backend.open() as fresh:  # readers never see the half-written upload
            assert logical_snapshot(fresh) == logical
        with backend.recover():
            pass
        assert backend.raw() == raw
