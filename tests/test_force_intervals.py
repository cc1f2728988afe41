"""`parsers.force.intervals.IntervalIndex` agrees with brute force on random intervals."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from parsers.force.intervals import IntervalIndex

times = st.integers(min_value=0, max_value=30).map(float)
rows = st.lists(
    st.tuples(times, st.one_of(st.none(), st.integers(min_value=0, max_value=10).map(float))).map(
        lambda r: (r[0], None if r[1] is None else r[0] + r[1])
    ),
    max_size=25,
)


def _hit(s: float, e: float | None, a: float, b: float | None) -> bool:
    """Closed intersection, open ends +infinity."""
    return s <= (float("inf") if b is None else b) and a <= (float("inf") if e is None else e)


@given(rows, times, st.one_of(st.none(), times))
def test_overlapping_is_brute_force_in_insertion_order(ivs, a, b):
    if b is not None and b < a:
        a, b = b, a
    index = IntervalIndex((s, e, n) for n, (s, e) in enumerate(ivs))
    assert index.overlapping(a, b) == [n for n, (s, e) in enumerate(ivs) if _hit(s, e, a, b)]


@given(rows, times)
def test_stabbed_is_brute_force(ivs, t):
    index = IntervalIndex((s, e, None) for s, e in ivs)
    assert index.stabbed(t) == any(_hit(s, e, t, t) for s, e in ivs)
    assert len(index) == len(ivs)
