"""The vectorised ESEC calculi against the per-pair reference (`tests/esec_reference.py`), as
hypothesis properties: touching, the main static relation, every static relation that holds,
and the dynamic relation, for every ordered pair and frame of random box scenes.

Coordinates lie on a grid of 1/16 m, so ties the rules must break the same way (equal
extents, boxes exactly in contact, equal shadows, equal centres) come up often."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from parsers.spatial.pairs import Pairs
from parsers.spatial.streams import relation_arrays
from parsers.spatial.timeline import Scene
from parsers.spatial.tolerances import DEFAULT
from parsers.spatial.vocab import DYNAMIC, STATIC, TOUCHING
from tests.esec_reference import frame_codes, holding, loop_relations

GRID = 16.0


@st.composite
def box_scenes(draw, max_objects: int = 5, max_frames: int = 24) -> Scene:
    """Boxes present in every frame: centres on a grid within 1.5 m (so some pairs are farther
    apart than the 1 m neighbourhood), half sizes of 0-0.25 m, moving by whole grid steps."""
    n = draw(st.integers(2, max_objects))
    n_f = draw(st.integers(2, max_frames))
    start = draw(arrays(np.int64, (1, n, 3), elements=st.integers(0, 24)))
    steps = draw(arrays(np.int64, (n_f - 1, n, 3), elements=st.integers(-1, 1)))
    half = draw(arrays(np.int64, (1, n, 3), elements=st.integers(0, 4)))
    centre = np.concatenate([start, start + np.cumsum(steps, 0)]) / GRID
    lo, hi = centre - half / GRID, centre + half / GRID
    t = np.arange(n_f) / 30.0
    return Scene([f"o{k}" for k in range(n)], t, lo, hi, np.ones((n_f, n), bool))


@settings(max_examples=120, deadline=None)
@given(box_scenes())
def test_vectorised_calculi_equal_the_per_pair_reference(scene):
    ctx = relation_arrays(scene, DEFAULT)
    for f in range(scene.t.shape[0]):
        for (i, j), (touch, rel, dyn) in frame_codes(scene, f).items():
            got = (TOUCHING[ctx["touching"][f, i, j]], STATIC[ctx["static"][f, i, j]], DYNAMIC[ctx["dynamic"][f, i, j]])
            assert got == (touch, rel, dyn), (f, i, j)


@settings(max_examples=80, deadline=None)
@given(box_scenes(max_frames=4))
def test_every_static_relation_that_holds_equals_the_reference(scene):
    ctx = relation_arrays(scene, DEFAULT, calculi=("touching", "static"))
    holds = ctx["holds"]["static"]
    for f in range(scene.t.shape[0]):
        for (i, j), (_, rel, _) in frame_codes(scene, f).items():
            expected = holding(scene, f, i, j) if rel != "A" else set()
            got = {code for code, mask in holds.items() if mask[f, i, j]}
            assert got == expected, (f, i, j)


@settings(max_examples=40, deadline=None)
@given(box_scenes(max_objects=4))
def test_the_benchmark_loop_is_the_reference(scene):
    """`bench/esec.py`'s baseline is the same per-pair rules (without Inside / Surround)."""
    frames = range(1, scene.t.shape[0])
    loop = loop_relations(scene, frames)
    n = len(scene.ids)
    ref = [frame_codes(scene, f)[i, j] for f in frames for i in range(n) for j in range(n) if i != j]
    assert [r for r, lp in zip(ref, loop, strict=True) if r[1] not in ("In", "Sa")] == [
        lp for r, lp in zip(ref, loop, strict=True) if r[1] not in ("In", "Sa")
    ]


@given(st.integers(2, 9))
def test_pair_rows_go_back_to_the_pairwise_layout(n):
    """`Pairs.full` puts row (i, j) at [f, i, j] and (j, i) at [f, j, i], the diagonal apart."""
    pairs = Pairs.of(n)
    rows = np.stack([pairs.i * 10 + pairs.j, pairs.j * 10 + pairs.i])[:, :, None].repeat(3, -1)
    full = pairs.full(rows, -1)
    expect = np.where(np.eye(n, dtype=bool), -1, np.arange(n)[:, None] * 10 + np.arange(n)[None])
    assert (full == expect[None]).all()
    assert all(
        pairs.row(int(a), int(b)) == q == pairs.row(int(b), int(a))
        for q, (a, b) in enumerate(zip(pairs.i, pairs.j, strict=True))
    )
