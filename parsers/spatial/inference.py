"""The inference block of the neural-logic paper: complex relations from fundamental ones.

Pure numpy on (F, N, N) boolean masks of the fundamental relations (`directional.CODES`):

* **Converse and exclusion** (rules 4, 5): per axis one strict order is formed from both
  directions, order = λ ∪ λ̄ᵀ (left(a, b) and right(b, a) are the same fact); a pair related
  both ways is a contradiction and is dropped (no evidence either way), so λ(a, b) and its
  converse never both hold. For the symmetric Contact / Non-contact the paper's literal rules
  (4)-(5) would say contact(a, b) → non-contact(b, a), which cannot hold for a symmetric
  relation; we use symmetry (T(a, b) ↔ T(b, a)) and exclusion (T ⊕ NT, Contact wins).
* **Transitivity** (rule 6) of each directional order: its transitive closure (Warshall by
  repeated squaring, batched matrix products over frames). A cycle a < b < … < a (only possible
  from an inconsistent learned grounding) relates its members both ways; those pairs are dropped,
  which keeps the result transitive.
* **Directional complex relations** (rule 7): conjunctions over different axes, two at a time
  (FrontLeft, RightBelow, …) and all three (FrontLeftAbove, …); contrasting parts cannot occur
  together because each axis is one order.
* **Coincidental complex relations** (rule 8): LeftTouching, RightTouching, FrontTouching,
  BehindTouching, On = Above ∧ Contact, Beneath = Below ∧ Contact.
* **Between** (rule 9, multi-object): Between(k; i, j) ⇔ λ(i, k) ∧ λ(k, j) for some directional
  λ — symmetric in i and j through the converse. The paper's other multi-object example,
  L(1,2) ∧ L(2,3) ∧ F(2,3) → LF(1,3), does not follow (F(2,3) says nothing about F(1,3)); front-left
  of 1 w.r.t. 3 is derived from the closed relations instead.
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import product

import numpy as np

from parsers.spatial.calculus import Calculus, Context, Holds, Symbol
from parsers.spatial.directional import AXIS_PAIRS, NAMES, SYMBOLS
from parsers.spatial.threads import one_blas_thread

#: fundamental code -> long name
LONG = dict(zip(("L", "R", "A", "B", "F", "Bh", "T", "NT"), NAMES, strict=True))
#: directional parts in name order: depth first, then lateral, then vertical ("FrontLeftAbove")
NAME_ORDER = (("F", "Bh"), ("L", "R"), ("A", "B"))
COINCIDENTAL = {
    "LT": ("L", "LeftTouching"),
    "RT": ("R", "RightTouching"),
    "FT": ("F", "FrontTouching"),
    "BT": ("Bh", "BehindTouching"),
    "O": ("A", "On"),
    "Bn": ("B", "Beneath"),
}


def _complex_symbols() -> dict[str, tuple[str, ...]]:
    """code -> its fundamental parts, for every conjunction over two or three axes."""
    out: dict[str, tuple[str, ...]] = {}
    for axes in ((0, 1), (1, 2), (0, 2), (0, 1, 2)):
        for parts in product(*[NAME_ORDER[a] for a in axes]):
            out["".join(parts)] = parts
    return out


DIRECTIONAL_COMPLEX = _complex_symbols()


def transpose(m: np.ndarray) -> np.ndarray:
    return np.swapaxes(m, -1, -2)


@one_blas_thread
def closure(order: np.ndarray) -> np.ndarray:
    """Transitive closure of (F, N, N) relations (batched Warshall by squaring)."""
    reach = order.copy()
    n = order.shape[-1]
    steps = max(1, int(np.ceil(np.log2(max(n, 2)))))
    for _ in range(steps):
        r = reach.astype(np.float32)
        nxt = reach | (np.matmul(r, r) > 0)
        if np.array_equal(nxt, reach):
            break
        reach = nxt
    return reach


def strict_order(pos: np.ndarray, neg: np.ndarray) -> tuple[np.ndarray, int]:
    """One axis' order from λ and its converse, closed and without contradictions; also the
    number of contradictory (frame, pair) entries dropped."""
    order = closure(pos | transpose(neg))
    both = order & transpose(order)
    n = order.shape[-1]
    both |= np.eye(n, dtype=bool)[None] & order
    return order & ~both, int(np.count_nonzero(both & ~np.eye(n, dtype=bool)[None]) // 2)


def infer(fund: Holds) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """All pairwise inferred relations from fundamental masks; plus contradiction counts."""
    out: dict[str, np.ndarray] = {}
    dropped: dict[str, int] = {}
    for pos, neg in AXIS_PAIRS:
        order, n_bad = strict_order(fund[pos], fund[neg])
        out[pos], out[neg] = order, transpose(order)
        dropped[pos] = n_bad
    contact = fund["T"] | transpose(fund["T"])
    out["T"] = contact
    out["NT"] = (fund["NT"] | transpose(fund["NT"])) & ~contact
    for code, parts in DIRECTIONAL_COMPLEX.items():
        m = out[parts[0]]
        for p in parts[1:]:
            m = m & out[p]
        out[code] = m
    for code, (part, _) in COINCIDENTAL.items():
        out[code] = out[part] & contact
    return out, dropped


def consistency(fund: Holds) -> dict[str, int]:
    """What the inference block has to drop from a grounding, counted over (frame, unordered
    pair): `direct` pairs related both ways on an axis by the grounding itself (λ(a, b) and
    λ(b, a), or λ(a, b) and λ̄(a, b)); `cycle` pairs related both ways only after the
    transitive closure (a < b < … < a); `contact` pairs given both Contact and Non-contact (or
    neither); `pairs` the evaluated pairs per axis, the denominator. The rule grounding is an
    interval order, so its counts are zero; a learned grounding's need not be."""
    evaluated = fund["T"] | fund["NT"] | transpose(fund["T"] | fund["NT"])
    n = evaluated.shape[-1]
    upper = np.triu(np.ones((n, n), bool), 1)[None]
    direct = cycle = 0
    for pos, neg in AXIS_PAIRS:
        order = fund[pos] | transpose(fund[neg])
        both_direct = order & transpose(order)
        closed = closure(order)
        both_closed = closed & transpose(closed)
        direct += int(np.count_nonzero(both_direct & upper))
        cycle += int(np.count_nonzero(both_closed & ~both_direct & upper))
    contact = np.count_nonzero((fund["T"] == fund["NT"]) & evaluated & ~np.eye(n, dtype=bool)[None])
    return {
        "direct": direct,
        "cycle": cycle,
        "contact": int(contact),
        "pairs": int(np.count_nonzero(evaluated & upper)),
    }


def between(inferred: Holds) -> np.ndarray:
    """Between[f, k, i, j]: k lies between i and j along some axis, λ(i, k) ∧ λ(k, j)."""
    shape = inferred["L"].shape
    out = np.zeros(shape[:1] + (shape[1],) * 3, bool)
    for pos, _ in AXIS_PAIRS:
        o = inferred[pos]  # o[f, a, b]: a precedes b
        fwd = o[:, :, :, None] & o[:, None, :, :]  # [f, i, k, j] = o[i, k] & o[k, j]
        out |= np.moveaxis(fwd, 2, 1)  # -> [f, k, i, j]
    return out | np.swapaxes(out, 2, 3)


# ------------------------------------------------------------------------------ calculi
CLOSED = tuple(Symbol(s.code, s.name, False, f"transitive closure of fundamental {s.name}") for s in SYMBOLS[:6])
COMPLEX = tuple(
    Symbol(code, "".join(LONG[p] for p in parts), False, " ∧ ".join(LONG[p] for p in parts))
    for code, parts in DIRECTIONAL_COMPLEX.items()
)
TOUCHING_COMPLEX = tuple(
    Symbol(code, name, False, f"{LONG[part]} ∧ Contact") for code, (part, name) in COINCIDENTAL.items()
)
PAIRWISE_SYMBOLS = CLOSED + TOUCHING_COMPLEX + COMPLEX


#: grounding -> the calculus whose fundamental relations the inference block reads
GROUNDINGS = {"rule": "fundamental", "learned": "learned"}


def grounded_inference(grounding: str) -> Callable[[Context], Holds]:
    """The inference block over one grounding's fundamental relations (`GROUNDINGS`); the
    closed relations and contradiction counts go to `ctx["inferred"]` / `ctx["contradictions"]`
    for the rule grounding, `ctx["inferred_learned"]` / … for the learned one."""
    source = GROUNDINGS[grounding]
    suffix = "" if grounding == "rule" else f"_{grounding}"

    def compute(ctx: Context) -> Holds:
        inferred, dropped = infer(ctx["holds"][source])
        ctx[f"inferred{suffix}"], ctx[f"contradictions{suffix}"] = inferred, dropped
        return {s.code: inferred[s.code] for s in PAIRWISE_SYMBOLS}

    return compute


inference_relations = grounded_inference("rule")


def multiobject_relations(ctx: Context) -> Holds:
    return {"Bet": between(ctx["inferred"])}


INFERENCE = Calculus(
    "inference",
    2,
    PAIRWISE_SYMBOLS,
    inference_relations,
    needs=("fundamental",),
    doc="neural-logic inference block: closed directional relations, coincidental and directional complex relations",
)
LEARNED_INFERENCE = Calculus(
    "learned_inference",
    2,
    PAIRWISE_SYMBOLS,
    grounded_inference("learned"),
    needs=("learned",),
    doc="the inference block over the neural-logic network's fundamental relations (grounding=learned)",
    derive=False,
)
MULTIOBJECT = Calculus(
    "multiobject",
    3,
    (Symbol("Bet", "Between", True, "λ(i, k) ∧ λ(k, j) for a directional λ: k between i and j"),),
    multiobject_relations,
    needs=("inference",),
    doc="neural-logic multi-object complex relation Between (rule 9)",
)
