"""Pose lookups through a real store: KnowRob's tf test cases, linear mode, re-parenting,
staleness, bucket boundaries, one bucket per chain level in one store round trip."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from memories.poses import NotConnected, PoseService, PoseUnknown, UnknownFrame
from memories.store.sqlite import SQLiteStore
from memories.validation import parse_memory

T0 = 1_600_000_000.0
IDENT = [0.0, 0.0, 0.0, 1.0]


def entry(frame: str, parent: str, t: Sequence[float], pos: Sequence[Sequence[float]], quat=None) -> dict[str, Any]:
    quat = quat if quat is not None else [IDENT] * len(t)
    return {
        "frame": frame,
        "parent": parent,
        "t": list(t),
        "position": [list(p) for p in pos],
        "orientation": [list(q) for q in quat],
    }


def service(tmp_path: Path, poses: list[dict[str, Any]], memory_id: str = "m") -> PoseService:
    times = [x for p in poses for x in p["t"]]
    doc = {
        "format": "robomemory/1",
        "memory": {"id": memory_id, "name": "poses", "start": min(times), "end": max(times)},
        "poses": poses,
    }
    store = SQLiteStore(tmp_path / "store")
    store.put_memory(parse_memory(doc), {})
    return PoseService(store, memory_id)


class CountingReads:
    """Wraps a service's version reader and records every call (one call = one store read)."""

    def __init__(self, ps: PoseService):
        self._read = ps.snapshot.read
        self.calls: list[list[tuple[str, int, int]]] = []
        ps.snapshot = dataclasses.replace(ps.snapshot, read=self.read)

    def read(self, refs):
        self.calls.append(list(refs))
        return self._read(refs)


# ----------------------------------------------------------------- KnowRob's own tf cases (step)


def test_pose_set_at_t0_holds_from_t0_and_is_unknown_before(tmp_path):
    ps = service(tmp_path, [entry("A", "world", [T0], [[1.0, 2.0, 3.0]])])
    for t in (T0, T0 + 1):
        ans = ps.pose("A", t, "world", "step")
        assert ans.position == (1.0, 2.0, 3.0) and ans.orientation == tuple(IDENT)
    with pytest.raises(PoseUnknown) as err:
        ps.pose("A", T0 - 1, "world", "step")
    assert err.value.frame == "A" and err.value.first_time == T0


def test_step_between_samples_is_the_earlier_sample(tmp_path):
    t = [T0, T0 + 2.0, T0 + 4.0]
    ps = service(tmp_path, [entry("A", "world", t, [[0, 0, 0], [1, 0, 0], [2, 0, 0]])])
    assert ps.pose("A", (t[0] + t[1]) / 2, "world", "step").position == (0.0, 0.0, 0.0)
    assert ps.pose("A", t[1], "world", "step").position == (1.0, 0.0, 0.0)
    assert ps.pose("A", (t[1] + t[2]) / 2, "world", "step").position == (1.0, 0.0, 0.0)


def test_child_along_y_and_pose_in_the_child_frame(tmp_path):
    ps = service(tmp_path, [entry("A", "world", [T0], [[2.0, 0.4, 2.32]]), entry("B", "A", [T0], [[0.0, 1.0, 0.0]])])
    assert np.allclose(ps.pose("B", T0, "world", "step").position, [2.0, 1.4, 2.32])
    assert np.allclose(ps.pose("A", T0, "B", "step").position, [0.0, -1.0, 0.0])
    assert np.allclose(ps.pose("world", T0, "B", "step").position, [-2.0, -1.4, -2.32])
    assert ps.pose("B", T0, None, "step").relative_to == "world"


def test_rotated_chain_matches_scipy(tmp_path):
    ra, rb = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]), Rotation.from_euler("xyz", [-0.7, 0.4, 0.1])
    ps = service(
        tmp_path,
        [
            entry("A", "world", [T0], [[1, 2, 3]], [ra.as_quat()]),
            entry("B", "A", [T0], [[0.5, -1, 0.2]], [rb.as_quat()]),
            entry("C", "world", [T0], [[-1, 0, 0]], [rb.as_quat()]),
        ],
    )
    ans = ps.pose("B", T0, "C", "step")
    rc = rb
    world_b_p = np.array([1, 2, 3]) + ra.apply([0.5, -1, 0.2])
    assert np.allclose(ans.position, rc.inv().apply(world_b_p - np.array([-1, 0, 0])))
    expected = (rc.inv() * ra * rb).as_quat()
    assert np.allclose(ans.orientation, expected) or np.allclose(ans.orientation, -expected)


# ----------------------------------------------------------------------------- linear mode


def test_linear_midpoint_is_lerp_and_slerp(tmp_path):
    q = Rotation.from_euler("zyx", [[0.1, 0.2, 0.3], [1.4, -0.5, 0.9]])
    ps = service(tmp_path, [entry("A", "world", [T0, T0 + 1], [[0, 0, 0], [2, 4, 6]], q.as_quat())])
    ans = ps.pose("A", T0 + 0.5, "world")  # linear is the default
    assert ans.interpolation == "linear"
    assert np.allclose(ans.position, [1, 2, 3])
    ref = Slerp([T0, T0 + 1], q)([T0 + 0.5]).as_quat()[0]
    assert np.allclose(ans.orientation, ref) or np.allclose(ans.orientation, -ref)
    assert ans.stale_for == 0.0


def test_linear_across_a_bucket_boundary_reads_one_bucket(tmp_path):
    t = np.concatenate([T0 + np.arange(0, 10.0, 0.5), [T0 + 10.5, T0 + 11.0]])  # buckets cut at 10 s
    pos = np.column_stack([t - T0, np.zeros_like(t), np.zeros_like(t)])
    ps = service(tmp_path, [entry("A", "world", t, pos)])
    assert len(ps.tree.series("A")[0].bucket_t_first) == 2
    counting = CountingReads(ps)
    ans = ps.pose("A", T0 + 10.0, "world")
    assert np.isclose(ans.position[0], 10.0)
    assert counting.calls == [[("pose", 0, 0)]]
    assert np.isclose(ps.pose("A", T0 + 10.0, "world", "step").position[0], 9.5)


def test_one_bucket_per_level_in_one_round_trip_and_cached(tmp_path):
    t = T0 + np.arange(0.0, 60.0, 0.1)
    chain = [
        entry(f"L{k}", "world" if k == 0 else f"L{k - 1}", t, np.tile([[0.0, 1.0, 0.0]], (t.size, 1))) for k in range(5)
    ]
    ps = service(tmp_path, chain)
    counting = CountingReads(ps)
    ans = ps.pose("L4", T0 + 33.33, "world")
    assert np.allclose(ans.position, [0, 5, 0])
    assert len(counting.calls) == 1 and len(counting.calls[0]) == 5
    assert {ref[2] for ref in counting.calls[0]} == {3}
    ps.pose("L4", T0 + 33.34, "world", "step")
    assert len(counting.calls) == 1  # decoded buckets come from the LRU
    ps.pose("L4", T0 + 33.3, "L1")  # common ancestor L1: only L2..L4 are levels
    assert len(counting.calls) == 1


# ------------------------------------------------------------------- re-parenting, staleness


def reparented(tmp_path: Path) -> PoseService:
    """A cup on the table until T0+10, then carried in the gripper (re-parented)."""
    return service(
        tmp_path,
        [
            entry("table", "map", [T0], [[5.0, 0.0, 0.0]]),
            entry("gripper", "map", [T0, T0 + 20], [[0.0, 0.0, 1.0], [2.0, 0.0, 1.0]]),
            entry("cup", "table", [T0, T0 + 5], [[0.0, 0.0, 0.8], [0.1, 0.0, 0.8]]),
            entry("cup", "gripper", [T0 + 10, T0 + 20], [[0.0, 0.0, -0.1], [0.0, 0.0, -0.1]]),
        ],
    )


def test_reparenting_uses_the_tree_as_it_was(tmp_path):
    ps = reparented(tmp_path)
    assert np.allclose(ps.pose("cup", T0 + 2, "map", "step").position, [5.0, 0.0, 0.8])
    late = ps.pose("cup", T0 + 7, "map")  # on the table, its last sample is stale
    assert np.allclose(late.position, [5.1, 0.0, 0.8]) and np.isclose(late.stale_for, 7.0)
    assert np.allclose(ps.pose("cup", T0 + 15, "map").position, [1.5, 0.0, 0.9])
    assert np.allclose(ps.pose("cup", T0 + 15, "table", "step").position, [-5.0, 0.0, 0.9])
    assert ps.chain("cup", "map", T0 + 15).ancestor == "map"
    assert ps.chain("cup", "gripper", T0 + 15).up[0].attrs["parent"] == "gripper"
    listing = {f["frame"]: f for f in ps.frames()}
    assert [p["parent"] for p in listing["cup"]["parents"]] == ["table", "gripper"]
    assert listing["cup"]["samples"] == 4 and listing["map"]["root"]
    assert listing["table"]["static"] and (listing["cup"]["start"], listing["cup"]["end"]) == (T0, T0 + 20)


def test_after_the_last_sample_reports_staleness(tmp_path):
    ps = reparented(tmp_path)
    ans = ps.pose("cup", T0 + 50, "map", "step")
    assert np.allclose(ans.position, [2.0, 0.0, 0.9]) and np.isclose(ans.stale_for, 30.0)


def test_unknown_frames_and_disconnected_trees(tmp_path):
    ps = service(
        tmp_path,
        [
            entry("A", "world", [T0 + 1], [[0, 0, 0]]),
            entry("B", "other", [T0], [[0, 0, 0]]),
            entry("C", "A", [T0 + 5], [[0, 0, 0]]),
        ],
    )
    with pytest.raises(UnknownFrame):
        ps.pose("nope", T0 + 1, "world")
    with pytest.raises(NotConnected):
        ps.pose("A", T0 + 2, "B")
    with pytest.raises(PoseUnknown) as err:
        ps.pose("B", T0 + 0.5, "A")  # the target frame is not known yet
    assert err.value.frame == "A" and err.value.first_time == T0 + 1
    with pytest.raises(PoseUnknown) as err:
        ps.pose("C", T0 + 2, "world")
    assert err.value.frame == "C"
    with pytest.raises(ValueError):
        ps.pose("A", T0 + 2, "world", "cubic")


# --------------------------------------------------------------------- batch and trajectory


def test_batch_equals_single_lookups(tmp_path):
    ps = reparented(tmp_path)
    rng = np.random.default_rng(3)
    times = rng.uniform(T0, T0 + 40, 200)
    for mode in ("step", "linear"):
        batch = ps.poses("cup", times, "map", mode)
        for k in range(0, 200, 7):
            one = ps.pose("cup", times[k], "map", mode)
            assert np.allclose(batch.position[k], one.position)
            assert np.allclose(batch.orientation[k], one.orientation)
            assert np.isclose(batch.stale_for[k], one.stale_for)
    with pytest.raises(PoseUnknown):
        ps.poses("cup", [T0 - 1, T0 + 1], "map")


def test_dense_batches_in_order_equal_single_lookups(tmp_path):
    """Times in order (a window `every` dt): step mode composes each distinct pose once and
    repeats it over the times it holds for; times exactly at a change of the tree take the tree
    from then on. Out of order, the same answers come back in the order asked."""
    ps = reparented(tmp_path)
    changes = np.asarray(ps.tree.change_times)
    dense = np.concatenate([np.linspace(T0, T0 + 40, 4001), changes, changes])
    for times in (np.sort(dense), dense[::-1]):
        for mode in ("step", "linear"):
            batch = ps.poses("cup", times, "map", mode)
            assert np.array_equal(batch.t, times)
            for k in [*range(0, times.size, 89), *np.flatnonzero(np.isin(times, changes)).tolist()]:
                one = ps.pose("cup", times[k], "map", mode)
                assert np.allclose(batch.position[k], one.position), (mode, times[k] - T0)
                assert np.allclose(batch.orientation[k], one.orientation)
                assert np.isclose(batch.stale_for[k], one.stale_for)


def test_trajectory_union_of_chain_sample_times_and_resampling(tmp_path):
    ps = reparented(tmp_path)
    traj = ps.trajectory("cup", "map", T0 - 5, T0 + 20, interpolation="step")
    assert traj.t.tolist() == [T0, T0 + 5, T0 + 10, T0 + 20]  # gripper's T0 sample is outside cup's chain then
    assert np.allclose(traj.position[-1], [2.0, 0.0, 0.9])
    res = ps.trajectory("cup", "map", T0 - 1, T0 + 2, rate=2.0)
    assert np.allclose(res.t - T0, [0.0, 0.5, 1.0, 1.5, 2.0])
    assert np.allclose(res.position[1], [5.01, 0.0, 0.8])
    with pytest.raises(PoseUnknown):
        ps.trajectory("cup", "map", T0 - 10, T0 - 5)
    assert len(ps.trajectory("cup", "map")) == 4
