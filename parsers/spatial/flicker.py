"""Denoising measured: relation sequences with injected flicker, cleaned three ways.

A clean per-frame relation sequence of one row and block (from a generated demonstration,
where the geometry is known) gets noise the way segmentation and tracking make it: at random
frames a run of another symbol, one to `max_run` frames long. Short runs (< k frames) are what
flicker merging removes; longer ones survive it, and of those the grammar (`grammar.ILLEGAL`)
removes the ones reached by an illegal transition. Scored against the clean sequence: the share
of frames restored, and the share of sequences whose run structure (the changes an ESEC column
is made of) comes back exactly — with no cleaning, with flicker merging only, and with merging
and the grammar (`grammar.clean`, what chains are built with).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from parsers.spatial.grammar import ILLEGAL, clean, merge_flicker, rle
from parsers.spatial.vocab import BLOCKS

CLEANERS = ("none", "flicker", "grammar")


def inject_flicker(
    seq: np.ndarray, block: str, rate: float, max_run: int, rng: np.random.Generator, illegal_share: float = 0.5
) -> np.ndarray:
    """`seq` with noise runs started at a `rate` share of frames; a run takes a symbol reached
    from the current one by an illegal transition with probability `illegal_share` (when the
    block has one), else any other present symbol (never absence: absence is not noise)."""
    out = np.asarray(seq).copy()
    table = BLOCKS[block]
    illegal = [(table.index(a), table.index(b)) for a, b in ILLEGAL[block]]
    for start in np.flatnonzero(rng.random(out.shape[0]) < rate):
        here = int(seq[start])
        if here == 0:
            continue
        bad = [b for a, b in illegal if a == here]
        if bad and rng.random() < illegal_share:
            symbol = int(rng.choice(bad))
        else:
            symbol = int(rng.choice([c for c in range(1, len(table)) if c != here]))
        out[start : start + int(rng.integers(1, max_run + 1))] = symbol
    return out


def cleaned(seq: np.ndarray, block: str, k: int, how: str) -> np.ndarray:
    if how == "none":
        return np.asarray(seq).copy()
    if how == "flicker":
        return merge_flicker(seq, k)
    return clean(seq, block, k)


def denoising(
    sequences: Sequence[tuple[str, np.ndarray]], k: int, rate: float, max_run: int, seed: int = 0
) -> dict[str, dict[str, float]]:
    """Per cleaner: frame accuracy and exact-run share over (block, clean sequence) pairs, each
    sequence first cleaned as chains are (so the truth is what a noise-free recording gives)."""
    rng = np.random.default_rng(seed)
    frames = {h: 0 for h in CLEANERS}
    exact = {h: 0 for h in CLEANERS}
    total = 0
    for block, raw in sequences:
        truth = clean(np.asarray(raw), block, k)
        noisy = inject_flicker(truth, block, rate, max_run, rng)
        runs = rle(truth)[0]
        total += truth.shape[0]
        for how in CLEANERS:
            got = cleaned(noisy, block, k, how)
            frames[how] += int(np.count_nonzero(got == truth))
            exact[how] += int(np.array_equal(rle(got)[0], runs))
    n = max(len(sequences), 1)
    return {h: {"frame_accuracy": frames[h] / max(total, 1), "exact_runs": exact[h] / n} for h in CLEANERS}
