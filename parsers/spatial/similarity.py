"""ESEC similarity, 0-100 %, selectable by name.

`lcs` is the SEC papers' measure (Aksoy et al. 2011, which the ESEC paper uses) applied to the
three ESEC relation matrices. Rows are compressed (consecutive repeats removed) and compared by
the best sub-string alignment of the shorter row on the longer one; every relation row of the
stacked matrix counts once, so the touching, static and dynamic blocks weigh the same (as in the
public ESEC code, where each cell's distance averages the three blocks). Rows are put in
correspondence by the assignment maximising total row similarity (scipy's Hungarian solver).
Then, per block, the columns of that block's own chain (the touching block alone is the SEC)
are compared by their longest common subsequence: 100 * LCS / max(columns), scaled by matched
rows / max(rows) so a missing row costs similarity; the result is the mean over the blocks.
Requiring every cell of every block to agree in one joint column (`lcs_joint`) lets the noisiest
block (dynamic) decide every match, so a chop chain, which repeats the cut's contact columns,
scores as high as a second cut. `lcs_soft` is `lcs_joint` scoring column pairs by the fraction
of agreeing cells. `padded` is the column-wise dissimilarity of the public ESEC code: rows
aligned by role pair, the shorter chain padded with its last column, similarity = 100 * (1 -
fraction of differing cells).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Any

import numpy as np
from rapidfuzz.distance import LCSseq
from scipy.optimize import linear_sum_assignment

from parsers.spatial.esec import BLOCK_NAMES
from parsers.spatial.vocab import BLOCKS

#: bits per cell when a column of cells becomes one integer symbol (codes are < 32)
SYMBOL_BITS = 5
assert max(len(symbols) for symbols in BLOCKS.values()) <= 1 << SYMBOL_BITS
#: entries of each per-block cache: a matrix of 1,000 chains asks for 1.5 million block pairs,
#: and a cache much smaller than the block pairs that recur evicts them before they come back
#: (at most some 100 MB for the two together when full)
BLOCK_CACHE = 1 << 18


@dataclass(frozen=True, eq=False)
class Encoded:
    """Integer view of an ESEC: cells (rows, columns, blocks), equal columns merged. Equal (and
    hashed) by content, so results on one block of two chains can be cached."""

    rows: tuple[tuple[str, str], ...]
    cells: np.ndarray

    @cached_property
    def key(self) -> tuple[tuple[int, ...], tuple[tuple[str, str], ...], bytes]:
        return (self.cells.shape, self.rows, self.cells.tobytes())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Encoded) and self.key == other.key

    def __hash__(self) -> int:
        return hash(self.key)

    @cached_property
    def compressed(self) -> tuple[tuple[bytes, ...], ...]:
        """Per block, each row compressed (repeats removed) as int16 bytes: what
        `_row_similarity` compares, made once per chain instead of once per pair of chains."""
        return tuple(
            tuple(_compress(r).astype(np.int16).tobytes() for r in self.cells[:, :, k])
            for k in range(self.cells.shape[2])
        )

    @cached_property
    def per_block(self) -> tuple[Encoded, ...]:
        """Each block alone with its own columns (see `block`), computed once per chain."""
        return tuple(
            Encoded(self.rows, _dedupe_columns(self.cells[:, :, k : k + 1])) for k in range(self.cells.shape[2])
        )


def _dedupe_columns(cells: np.ndarray) -> np.ndarray:
    if cells.shape[1] < 2:
        return cells
    change = np.any(cells[:, 1:] != cells[:, :-1], axis=(0, 2))
    return cells[:, np.concatenate([[True], change])]


def encode(esec: dict[str, Any], blocks: Sequence[str] = BLOCK_NAMES) -> Encoded:
    blocks = [b for b in blocks if b in esec]
    rows = tuple(tuple(r) for r in esec["rows"])
    n_c = len(esec["times"])
    cells = np.zeros((len(rows), n_c, len(blocks)), np.int16)
    for k, b in enumerate(blocks):
        table = {s: i for i, s in enumerate(BLOCKS[b])}
        if rows:
            cells[:, :, k] = np.array([[table[s] for s in row] for row in esec[b]]).reshape(len(rows), n_c)
    return Encoded(rows, _dedupe_columns(cells))


def _combined(cells: np.ndarray) -> np.ndarray:
    """One integer per cell so equality means all blocks agree."""
    base = 32
    weights = base ** np.arange(cells.shape[-1])
    arr: np.ndarray = (cells.astype(np.int64) * weights).sum(-1)
    return arr


def _compress(seq: np.ndarray) -> np.ndarray:
    if seq.shape[0] < 2:
        return seq
    arr: np.ndarray = seq[np.concatenate([[True], seq[1:] != seq[:-1]])]
    return arr


def row_similarity(a: np.ndarray, b: np.ndarray) -> float:
    """Best sub-string match of compressed rows, 100 * matches / longer length."""
    return _row_similarity(_compress(a).astype(np.int16).tobytes(), _compress(b).astype(np.int16).tobytes())


@lru_cache(maxsize=1 << 18)
def _row_similarity(a_bytes: bytes, b_bytes: bytes) -> float:
    """`row_similarity` of two compressed rows given as int16 bytes: chains share few distinct
    rows, so the cache answers most of the pairs of a similarity matrix."""
    a, b = np.frombuffer(a_bytes, np.int16), np.frombuffer(b_bytes, np.int16)
    if a.shape[0] == 0 or b.shape[0] == 0:
        return 0.0
    short, long = (a, b) if a.shape[0] <= b.shape[0] else (b, a)
    return 100.0 * best_alignment(short, long) / int(long.shape[0])


def best_alignment(short: np.ndarray, long: np.ndarray) -> int:
    """The most equal positions of `short` laid on `long` at any offset. Compressed rows are
    short, and for them plain Python on lists beats numpy's per-call cost several times."""
    m, n = short.shape[0], long.shape[0]
    if m * n > 4096:
        windows = np.lib.stride_tricks.sliding_window_view(long, m)
        return int((windows == short).sum(1).max())
    xs: list[int] = short.tolist()
    ys: list[int] = long.tolist()
    return max(sum(x == y for x, y in zip(xs, ys[o : o + m], strict=True)) for o in range(n - m + 1))


def column_ids(cells: np.ndarray) -> np.ndarray | None:
    """(rows, columns[, blocks]) -> one integer per column whose digits are its cells, so two
    columns are equal exactly when their integers are; None when a column has too many cells."""
    flat = cells.reshape(cells.shape[0], cells.shape[1], -1).transpose(1, 0, 2).reshape(cells.shape[1], -1)
    if flat.shape[1] * SYMBOL_BITS > 62:
        return None
    weights = np.int64(1 << SYMBOL_BITS) ** np.arange(flat.shape[1], dtype=np.int64)
    ids: np.ndarray = flat.astype(np.int64) @ weights
    return ids


def lcs_symbols(ka: np.ndarray, kb: np.ndarray) -> int:
    """LCS of the column sequences of two (rows, columns[, blocks]) arrays where two columns match
    when every cell agrees: each distinct column becomes one symbol and rapidfuzz's LCSseq does
    the dynamic programme (equal to `lcs_length` of the 0/1 match matrix, in C++)."""
    ids_a, ids_b = column_ids(ka), column_ids(kb)
    if ids_a is not None and ids_b is not None:
        return int(LCSseq.similarity(ids_a.tolist(), ids_b.tolist()))
    flat_a = ka.reshape(ka.shape[0], ka.shape[1], -1).transpose(1, 0, 2).reshape(ka.shape[1], -1)
    flat_b = kb.reshape(kb.shape[0], kb.shape[1], -1).transpose(1, 0, 2).reshape(kb.shape[1], -1)
    symbols: dict[bytes, int] = {}
    sa = [symbols.setdefault(c.tobytes(), len(symbols)) for c in np.ascontiguousarray(flat_a)]
    sb = [symbols.setdefault(c.tobytes(), len(symbols)) for c in np.ascontiguousarray(flat_b)]
    return int(LCSseq.similarity(sa, sb))


def merge_repeats(ids: np.ndarray) -> np.ndarray:
    """A sequence with runs of one value merged (`_dedupe_columns` on column integers)."""
    keep = np.ones(ids.shape[0], bool)
    np.not_equal(ids[1:], ids[:-1], out=keep[1:])
    arr: np.ndarray = ids[keep]
    return arr


def lcs_length(match: np.ndarray) -> float:
    """(Weighted) LCS by the row-wise DP dp[i][j] = max(dp[i-1][j], dp[i][j-1], dp[i-1][j-1]+m)."""
    prev = np.zeros(match.shape[1] + 1)
    for i in range(match.shape[0]):
        cand = np.maximum(prev[1:], prev[:-1] + match[i])
        prev = np.concatenate([[0.0], np.maximum.accumulate(cand)])
    return float(prev[-1])


def block(e: Encoded, k: int) -> Encoded:
    """Block k alone with its own columns: the touching block alone is exactly the SEC, and
    the ESEC paper prints each relation matrix with the columns where it changes."""
    return e.per_block[k]


def row_similarities(a: Encoded, b: Encoded) -> np.ndarray:
    """ψ (rows of a, rows of b): row similarity averaged over the blocks, i.e. every relation
    row of the stacked ESEC matrix counts once, so each block weighs the same."""
    n_b = a.cells.shape[2]
    psi = np.zeros((len(a.rows), len(b.rows)))
    for ca, cb in zip(a.compressed, b.compressed, strict=True):
        psi = psi + _block_psi(ca, cb)
    arr: np.ndarray = psi / max(n_b, 1)
    return arr


@lru_cache(maxsize=BLOCK_CACHE)
def _block_psi(a_rows: tuple[bytes, ...], b_rows: tuple[bytes, ...]) -> np.ndarray:
    """Row similarities of one block of two chains (compressed rows): chains of one action
    often share a whole block (the touching block of two demonstrations is the same SEC)."""
    arr = np.array([[_row_similarity(x, y) for y in b_rows] for x in a_rows], float)
    arr = arr.reshape(len(a_rows), len(b_rows))
    arr.flags.writeable = False
    return arr


@lru_cache(maxsize=1 << 12)
def same_roles(a_rows: tuple[tuple[str, str], ...], b_rows: tuple[tuple[str, str], ...]) -> np.ndarray:
    """1 where row x of a and row y of b are the same role pair (chains share few layouts)."""
    arr = np.array([[x == y for y in b_rows] for x in a_rows], float).reshape(len(a_rows), len(b_rows))
    arr.flags.writeable = False
    return arr


def correspondence(a: Encoded, b: Encoded) -> tuple[np.ndarray, np.ndarray, float]:
    """Row assignment maximising row similarity; returns rows of a, rows of b, spatial %."""
    psi = row_similarities(a, b)
    same_role = same_roles(a.rows, b.rows)
    # ties in row similarity are broken in favour of rows with the same role pair
    ra, rb = linear_sum_assignment(psi + 1e-3 * same_role, maximize=True)
    spatial = float(psi[ra, rb].sum()) / max(len(a.rows), len(b.rows), 1)
    return ra, rb, spatial


def role_correspondence(a: Encoded, b: Encoded) -> tuple[np.ndarray, np.ndarray]:
    """Rows with the same role pair (ESEC rows are labelled, SEC rows in [8] were not)."""
    common = [r for r in a.rows if r in b.rows]
    return (
        np.array([a.rows.index(r) for r in common], int),
        np.array([b.rows.index(r) for r in common], int),
    )


def temporal(a: Encoded, b: Encoded, ra: np.ndarray, rb: np.ndarray, soft: bool) -> float:
    """100 * LCS of the column sequences of corresponding rows / longer length * coverage."""
    if len(ra) == 0:
        return 0.0
    coverage = len(ra) / max(a.cells.shape[0], b.cells.shape[0])
    ids_a, ids_b = (None, None) if soft else (column_ids(a.cells[ra]), column_ids(b.cells[rb]))
    if ids_a is not None and ids_b is not None:  # the usual case, with columns as integers
        ids_a, ids_b = merge_repeats(ids_a), merge_repeats(ids_b)
        length = float(LCSseq.similarity(ids_a.tolist(), ids_b.tolist()))
        share: float = 100.0 * length / max(int(ids_a.shape[0]), int(ids_b.shape[0])) * coverage
        return share
    ka, kb = _dedupe_columns(a.cells[ra]), _dedupe_columns(b.cells[rb])
    if soft:  # partial credit per column pair: the weighted dynamic programme
        length = lcs_length((ka[:, :, None, :] == kb[:, None, :, :]).mean(axis=(0, 3)))
    else:
        length = float(lcs_symbols(ka, kb))
    value: float = 100.0 * length / max(ka.shape[1], kb.shape[1]) * coverage
    return value


def per_block_temporal(a: Encoded, b: Encoded, ra: np.ndarray, rb: np.ndarray) -> float:
    """Mean over blocks of the temporal similarity of each block's own chain."""
    n_b = int(a.cells.shape[2])
    rows_a, rows_b = tuple(ra.tolist()), tuple(rb.tolist())
    return sum(_block_temporal(block(a, k), block(b, k), rows_a, rows_b) for k in range(n_b)) / n_b


@lru_cache(maxsize=BLOCK_CACHE)
def _block_temporal(a: Encoded, b: Encoded, ra: tuple[int, ...], rb: tuple[int, ...]) -> float:
    """`temporal` of one block's chains under a row correspondence, cached like `_block_psi`."""
    return temporal(a, b, np.array(ra, int), np.array(rb, int), False)


def clear_caches() -> None:
    """Forget every cached row and block result (benchmarks time the first computation)."""
    for cached in (_row_similarity, _block_psi, _block_temporal, same_roles):
        cached.cache_clear()


def _canonical(a: Encoded, b: Encoded) -> tuple[Encoded, Encoded]:
    """Arguments in a fixed order, so every measure is exactly symmetric."""
    return (b, a) if a.key > b.key else (a, b)


def lcs_details(a: Encoded, b: Encoded) -> dict[str, float]:
    """The ESEC paper's measure ([8] applied to the ESEC): spatial (row) similarity from the
    stacked relation rows, then the temporal similarity of each block's chain under that row
    correspondence, the three blocks weighted equally."""
    a, b = _canonical(a, b)
    if a.cells.size == 0 or b.cells.size == 0:
        return {"spatial": 0.0, "temporal": 0.0, "similarity": 0.0}
    ra, rb, spatial = correspondence(a, b)
    best = per_block_temporal(a, b, ra, rb)
    return {"spatial": spatial, "temporal": best, "similarity": best}


def _joint_details(a: Encoded, b: Encoded, soft: bool) -> dict[str, float]:
    """One symbol per cell (all blocks must agree); the better of the assignment and the
    role-pair correspondence (the measure before `lcs` became per block, kept for comparison)."""
    a, b = _canonical(a, b)
    if a.cells.size == 0 or b.cells.size == 0:
        return {"spatial": 0.0, "temporal": 0.0, "similarity": 0.0}
    ra, rb, spatial = correspondence(a, b)
    best = max(temporal(a, b, ra, rb, soft), temporal(a, b, *role_correspondence(a, b), soft))
    return {"spatial": spatial, "temporal": best, "similarity": best}


def lcs(a: Encoded, b: Encoded) -> float:
    return lcs_details(a, b)["similarity"]


def lcs_joint(a: Encoded, b: Encoded) -> float:
    return _joint_details(a, b, soft=False)["similarity"]


def lcs_soft(a: Encoded, b: Encoded) -> float:
    return _joint_details(a, b, soft=True)["similarity"]


def padded(a: Encoded, b: Encoded) -> float:
    """100 * (1 - mean cell mismatch) over the union of role rows, shorter chain padded."""
    labels = sorted(set(a.rows) | set(b.rows))
    n_c = max(a.cells.shape[1], b.cells.shape[1])
    if not labels or n_c == 0:
        return 0.0

    def grid(e: Encoded) -> np.ndarray:
        out = np.full((len(labels), n_c, e.cells.shape[2]), -1, np.int16)
        if e.cells.shape[1]:
            pad = np.concatenate([e.cells, np.repeat(e.cells[:, -1:], n_c - e.cells.shape[1], axis=1)], axis=1)
            for r, lab in enumerate(e.rows):
                out[labels.index(lab)] = pad[r]
        return out

    ga, gb = grid(a), grid(b)
    return 100.0 * (1.0 - float(np.mean(ga != gb)))


SIMILARITIES: dict[str, Callable[[Encoded, Encoded], float]] = {
    "lcs": lcs,
    "lcs_joint": lcs_joint,
    "lcs_soft": lcs_soft,
    "padded": padded,
}


def similarity(
    a: dict[str, Any],
    b: dict[str, Any],
    method: str = "lcs",
    blocks: Sequence[str] = BLOCK_NAMES,
) -> float:
    """Similarity of two ESEC dicts in percent."""
    return SIMILARITIES[method](encode(a, blocks), encode(b, blocks))


def similarity_matrix(
    esecs: Sequence[dict[str, Any]],
    method: str = "lcs",
    blocks: Sequence[str] = BLOCK_NAMES,
    others: Sequence[dict[str, Any]] | None = None,
) -> np.ndarray:
    """All pairwise similarities (square and symmetric when `others` is None)."""
    enc = [encode(e, blocks) for e in esecs]
    return encoded_matrix(enc, method, None if others is None else [encode(e, blocks) for e in others])


def encoded_matrix(enc: Sequence[Encoded], method: str = "lcs", others: Sequence[Encoded] | None = None) -> np.ndarray:
    """`similarity_matrix` of chains encoded already (a model encodes its exemplars once)."""
    fn = SIMILARITIES[method]
    if others is not None:
        return np.array([[fn(x, y) for y in others] for x in enc]).reshape(len(enc), len(others))
    n = len(enc)
    out = np.eye(n) * 100.0
    for i in range(n):
        for j in range(i + 1, n):
            out[i, j] = out[j, i] = fn(enc[i], enc[j])
    for i in range(n):
        out[i, i] = fn(enc[i], enc[i])
    return out
