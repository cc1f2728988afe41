"""The fast paths of the ESEC similarity against the plain definitions they replace (hypothesis):
row alignment in plain Python against numpy's sliding windows, columns as integer symbols
against the 0/1 match-matrix LCS, and cached block results against a cold computation."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from parsers.spatial import similarity as sim

codes = st.integers(0, 11)


def windows_reference(short: np.ndarray, long: np.ndarray) -> int:
    windows = np.lib.stride_tricks.sliding_window_view(long, short.shape[0])
    return int((windows == short).sum(1).max())


@settings(deadline=None)
@given(st.integers(1, 12).flatmap(lambda m: st.tuples(arrays(np.int16, m, elements=codes), st.integers(0, 12))))
def test_row_alignment_equals_the_sliding_windows(case):
    short, extra = case
    long = np.concatenate([short[::-1], np.arange(extra, dtype=np.int16) % 5])[: short.shape[0] + extra]
    assert sim.best_alignment(short, long) == windows_reference(short, long)


def match_lcs(ka: np.ndarray, kb: np.ndarray) -> float:
    return sim.lcs_length((ka[:, :, None, :] == kb[:, None, :, :]).all(axis=(0, 3)).astype(float))


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 16), st.integers(1, 8), st.integers(1, 8), st.integers(1, 3), st.data())
def test_column_symbols_equal_the_match_matrix_lcs(rows, cols_a, cols_b, blocks, data):
    """Up to 12 cells a column the integer symbols are used, beyond them the symbol table."""
    cell = st.integers(0, 2)  # few values, so columns often agree
    ka = data.draw(arrays(np.int16, (rows, cols_a, blocks), elements=cell))
    kb = data.draw(arrays(np.int16, (rows, cols_b, blocks), elements=cell))
    assert sim.lcs_symbols(ka, kb) == match_lcs(ka, kb)


def chain(data, n_rows: int) -> sim.Encoded:
    rows = tuple((f"r{k}", "x") for k in range(n_rows))
    cols = data.draw(st.integers(1, 6))
    cells = data.draw(arrays(np.int16, (n_rows, cols, 3), elements=st.integers(0, 2)))
    return sim.Encoded(rows, sim._dedupe_columns(cells))


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 4), st.integers(1, 4), st.data())
def test_cached_similarity_equals_a_cold_one(rows_a, rows_b, data):
    a, b = chain(data, rows_a), chain(data, rows_b)
    sim.clear_caches()
    cold = sim.lcs(a, b)
    warm = sim.lcs(sim.Encoded(a.rows, a.cells.copy()), sim.Encoded(b.rows, b.cells.copy()))
    assert cold == warm == sim.lcs(b, a)
    ra, rb, _ = sim.correspondence(*sim._canonical(a, b))
    for k in range(3):
        x, y = sim._canonical(a, b)
        kx, ky = sim._dedupe_columns(sim.block(x, k).cells[ra]), sim._dedupe_columns(sim.block(y, k).cells[rb])
        coverage = len(ra) / max(x.cells.shape[0], y.cells.shape[0])
        expected = 100.0 * match_lcs(kx, ky) / max(kx.shape[1], ky.shape[1]) * coverage
        assert sim.temporal(sim.block(x, k), sim.block(y, k), ra, rb, False) == expected
