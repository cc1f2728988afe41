"""The legal-transition grammar of every block (it holds for every row of a chain) and the
denoising it allows, measured on sequences with injected flicker."""

from __future__ import annotations

import numpy as np

from parsers.spatial.esec import BLOCK_NAMES
from parsers.spatial.flicker import denoising, inject_flicker
from parsers.spatial.grammar import ILLEGAL, clean, legal, merge_flicker
from parsers.spatial.vocab import BLOCKS, DYNAMIC, STATIC


def codes(block: str, symbols: str) -> np.ndarray:
    return np.array([BLOCKS[block].index(s) for s in symbols.split()])


def test_every_block_has_a_grammar_over_its_own_symbols():
    assert set(ILLEGAL) == set(BLOCK_NAMES)
    for block, pairs in ILLEGAL.items():
        for a, b in pairs:
            assert a in BLOCKS[block] and b in BLOCKS[block] and a != b
            assert "A" not in (a, b)  # appearing and vanishing are always legal


def test_physical_transitions():
    assert not legal("static", "Ab", "Be") and not legal("static", "To", "Bo")
    assert not legal("static", "In", "Bo") and not legal("static", "Sa", "To")
    assert legal("static", "In", "To") and legal("static", "Ab", "Ar")
    assert not legal("dynamic", "MT", "GC") and not legal("dynamic", "MA", "HT")
    assert legal("dynamic", "GC", "MT") and legal("dynamic", "MT", "MA") and legal("dynamic", "HT", "MT")
    assert all(legal("touching", a, b) for a in BLOCKS["touching"] for b in BLOCKS["touching"])
    assert {s for pair in ILLEGAL["static"] for s in pair} <= set(STATIC)
    assert {s for pair in ILLEGAL["dynamic"] for s in pair} <= set(DYNAMIC)


def test_grammar_removes_an_illegal_run_that_flicker_merging_keeps():
    # moving together, then five frames of "getting close" (illegal from contact), then apart
    seq = codes("dynamic", " ".join(["MT"] * 10 + ["GC"] * 5 + ["MT"] * 10 + ["MA"] * 10))
    assert (merge_flicker(seq, 3) == seq).all()  # five frames are no flicker
    assert clean(seq, "dynamic", 3).tolist() == codes("dynamic", " ".join(["MT"] * 25 + ["MA"] * 10)).tolist()


def test_injected_flicker_and_what_each_cleaner_restores():
    rng = np.random.default_rng(0)
    base = codes("static", " ".join(["Ar"] * 40 + ["Ab"] * 40 + ["To"] * 40 + ["Ab"] * 40))
    noisy = inject_flicker(base, "static", 0.05, 6, rng)
    assert (noisy != base).any() and (noisy[base == 0] == 0).all()
    figures = denoising([("static", base)] * 30, k=3, rate=0.02, max_run=6)
    assert figures["none"]["exact_runs"] < figures["flicker"]["exact_runs"] <= figures["grammar"]["exact_runs"]
    assert figures["none"]["frame_accuracy"] < figures["flicker"]["frame_accuracy"]
