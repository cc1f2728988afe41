"""Noise reduction: a grammar of legal transitions plus flicker merging, per ESEC row.

The ESEC prediction paper removes columns that no real manipulation can produce (an object
above another cannot become below it without passing through Around or touching) and merges
short-lived relation changes caused by segmentation/tracking noise. We apply both per row and
per block on the frame sequence, before columns are formed, so a removed change never makes a
column at all.
"""

from __future__ import annotations

import numpy as np

from parsers.spatial.vocab import BLOCKS

_VERTICAL_UP = ("Ab", "To")
_VERTICAL_DOWN = ("Be", "Bo")


def _pairs(a: tuple[str, ...], b: tuple[str, ...]) -> set[tuple[str, str]]:
    return {(x, y) for x in a for y in b} | {(y, x) for x in a for y in b}


#: lying inside (In) is left upwards, through the top (To, Ab), or sideways out of an open
#: container (Ar); what contains (Sa) is left the same ways seen from the other object
_INSIDE_EXITS_BLOCKED = {("In", x) for x in ("Be", "Bo", "Sa")} | {(x, "In") for x in ("Be", "Bo", "Sa")}
_SURROUND_EXITS_BLOCKED = {("Sa", x) for x in ("Ab", "To")} | {(x, "Sa") for x in ("Ab", "To")}
#: a contact begins from objects getting close and ends with them moving apart: moving
#: together or halting together (in contact) never turns straight into getting close, and
#: moving apart never straight into contact
_CONTACT_ORDER = {("MT", "GC"), ("HT", "GC"), ("MA", "MT"), ("MA", "HT")}

#: illegal direct transitions per block (symbols); everything else is legal. The grammar is
#: one per block and holds for every row of a chain (hand-main, main-primary, main-secondary,
#: secondary-primary, main-holder): which object plays which role does not change what a
#: relation can turn into between two frames. Touching has none: any of absent, not touching
#: and touching can follow any other (an object appears touching, or is occluded while touching).
ILLEGAL: dict[str, set[tuple[str, str]]] = {
    "touching": set(),
    "static": _pairs(_VERTICAL_UP, _VERTICAL_DOWN) | _INSIDE_EXITS_BLOCKED | _SURROUND_EXITS_BLOCKED,
    "dynamic": _CONTACT_ORDER,
}


def legal(block: str, a: str, b: str) -> bool:
    """Whether relation `a` may be followed directly by `b` in `block` (any row)."""
    return (a, b) not in ILLEGAL[block]


def rle(seq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run values and lengths of a 1-D sequence."""
    if seq.shape[0] == 0:
        return seq[:0], np.zeros(0, int)
    change = np.flatnonzero(np.diff(seq)) + 1
    starts = np.concatenate([[0], change])
    return seq[starts], np.diff(np.concatenate([starts, [seq.shape[0]]]))


def merge_flicker(seq: np.ndarray, k: int, absent: int = 0) -> np.ndarray:
    """Runs shorter than k frames take the preceding run's value (the following one at the
    start, or after an absence); absence at the very start or end is kept, it is real."""
    values, lengths = rle(np.asarray(seq))
    if k <= 1 or values.shape[0] < 2:
        return np.asarray(seq).copy()
    out = values.copy()
    last = values.shape[0] - 1
    for r in range(values.shape[0]):
        if lengths[r] >= k:
            continue
        if values[r] == absent and r in (0, last):
            continue
        prev = out[r - 1] if r > 0 else None
        out[r] = prev if prev is not None and prev != absent else values[min(r + 1, last)]
    return np.repeat(out, lengths)


def remove_illegal(seq: np.ndarray, block: str) -> np.ndarray:
    """A run reached by an illegal transition is treated as noise and keeps the prior value."""
    table = BLOCKS[block]
    illegal = {(table.index(a), table.index(b)) for a, b in ILLEGAL[block]}
    if not illegal:
        return np.asarray(seq).copy()
    values, lengths = rle(np.asarray(seq))
    out = values.copy()
    for r in range(1, values.shape[0]):
        if (int(out[r - 1]), int(out[r])) in illegal:
            out[r] = out[r - 1]
    return np.repeat(out, lengths)


def clean(seq: np.ndarray, block: str, k: int) -> np.ndarray:
    """Flicker merge, grammar, and a second merge for runs the grammar joined."""
    return merge_flicker(remove_illegal(merge_flicker(seq, k), block), k)
