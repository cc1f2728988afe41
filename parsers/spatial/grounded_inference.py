"""The neural-logic paper's two claims, measured (seed 003): inference over the learned
fundamental relations gives the complex ones, and the logic rules as a loss let the network
learn from little data.

* `scene_groundings` grounds generated scenes three ways — the rule on the clean boxes (the
  truth), the rule on the observed boundary points, the network on the same points — and
  `inference_accuracy` scores the complex relations the inference block infers from each
  observed grounding against those it infers from the truth, with the contradiction and cycle
  counts the block had to drop (`inference.consistency`).
* `loss_comparison` trains the network on a small labelled set with the logic-rule loss and
  with plain supervision (rule weight 0: rules (2)-(3) alone, the binary cross-entropy), same
  seeds, same data, and scores both on held-out pairs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from parsers.spatial.boundary import extents
from parsers.spatial.calculus import Holds
from parsers.spatial.directional import CODES, fundamental
from parsers.spatial.grounding_net import NeuralGrounding, pair_features
from parsers.spatial.inference import PAIRWISE_SYMBOLS, consistency, infer
from parsers.spatial.relation_pairs import CONTACT, PairSet, SceneSet, accuracy, generate_pairs
from parsers.spatial.touching import aabb_gap

#: the paper's training set: its random pairs "divided into eight groups" by relation, 150
#: pairs selected from each group
GROUPS = len(CODES)


def per_relation_sample(per_group: int, seed: int, pool_factor: int = 8) -> PairSet:
    """`per_group` pairs in which each relation holds, for each of the eight relations, drawn
    without repeats from a larger generated pool (the paper's selection of its training set)."""
    pool = generate_pairs(per_group * GROUPS * pool_factor, seed)
    rng = np.random.default_rng(seed)
    taken = np.zeros(len(pool), bool)
    chosen = []
    for k in range(GROUPS):
        free = np.flatnonzero(pool.truth[:, k] & ~taken)
        pick = rng.choice(free, size=min(per_group, free.size), replace=False)
        taken[pick] = True
        chosen.append(pick)
    idx = np.concatenate(chosen)
    return PairSet(pool.points_a[idx], pool.points_b[idx], pool.truth[idx], pool.rule[idx])


def rule_grounding(lo: np.ndarray, hi: np.ndarray) -> Holds:
    """The rule-based fundamental relations of (F, N, 3) boxes, every pair evaluated."""
    n = lo.shape[1]
    valid = np.broadcast_to(~np.eye(n, dtype=bool), (lo.shape[0], n, n))
    touch = aabb_gap(lo, hi) <= CONTACT
    return fundamental(lo, hi, touch, valid, CONTACT)


def net_grounding(model: NeuralGrounding, points: np.ndarray) -> Holds:
    """The network's fundamental relations of every ordered pair of (F, N, 8, 3) points."""
    f, i, j = np.nonzero(np.broadcast_to(~np.eye(points.shape[1], dtype=bool), points.shape[:2] + points.shape[1:2]))
    predicted = model.predict(pair_features(points[f, i], points[f, j]))
    holds = {}
    for k, code in enumerate(CODES):
        mask = np.zeros(points.shape[:2] + points.shape[1:2], bool)
        mask[f, i, j] = predicted[:, k]
        holds[code] = mask
    return holds


def scene_groundings(scenes: SceneSet, model: NeuralGrounding) -> dict[str, Holds]:
    lo, hi = extents(scenes.points.reshape(-1, 8, 3))
    shape = scenes.lo.shape
    return {
        "truth": rule_grounding(scenes.lo, scenes.hi),
        "rule": rule_grounding(lo.reshape(shape), hi.reshape(shape)),
        "learned": net_grounding(model, scenes.points),
    }


def f1_score(predicted: np.ndarray, truth: np.ndarray) -> float:
    """F1 of the positives (NaN when neither side has any): most complex relations are false
    for most pairs, so accuracy alone is high for an answer that says "no" everywhere."""
    tp = int(np.count_nonzero(predicted & truth))
    denom = int(np.count_nonzero(predicted)) + int(np.count_nonzero(truth))
    return 2.0 * tp / denom if denom else float("nan")


def inference_accuracy(groundings: dict[str, Holds]) -> dict[str, dict[str, float]]:
    """Per observed grounding: mean per-relation accuracy of the inferred pairwise relations
    (closed, coincidental, directional complex) against those inferred from the truth, over
    ordered pairs of distinct objects, and the mean F1 of their positives; the same for the
    fundamental relations alone; and the shares of pairs the inference block found
    contradictory directly, through a cycle, or in Contact / Non-contact."""
    truth, _ = infer(groundings["truth"])
    n = truth["L"].shape[-1]
    off = np.broadcast_to(~np.eye(n, dtype=bool), truth["L"].shape)
    out: dict[str, dict[str, float]] = {}
    for name in ("rule", "learned"):
        fund = groundings[name]
        inferred, _ = infer(fund)
        per = [float(np.mean(inferred[s.code][off] == truth[s.code][off])) for s in PAIRWISE_SYMBOLS]
        f1 = [f1_score(inferred[s.code][off], truth[s.code][off]) for s in PAIRWISE_SYMBOLS]
        f1 = [v for v in f1 if v == v]
        base = [float(np.mean(fund[c][off] == groundings["truth"][c][off])) for c in CODES]
        counts = consistency(fund)
        pairs = max(counts["pairs"], 1)
        out[name] = {
            "inference_accuracy": float(np.mean(per)),
            "inference_min": float(np.min(per)),
            "inference_f1": float(np.mean(f1)) if f1 else float("nan"),
            "fundamental_accuracy": float(np.mean(base)),
            "contact_accuracy": base[CODES.index("T")],
            "contradiction_rate": counts["direct"] / (3 * pairs),
            "cycle_rate": counts["cycle"] / (3 * pairs),
            "contact_conflict_rate": counts["contact"] / (2 * pairs),
        }
    return out


def loss_comparison(
    per_group: int = 150, seeds: tuple[int, ...] = (0, 1, 2), held_out: int = 3000, epochs: int = 150
) -> dict[str, Any]:
    """Held-out mean per-relation accuracy of the network trained on `per_group` labelled pairs
    per relation (`per_relation_sample`, 8 × `per_group` pairs) with the logic-rule loss (the
    shipped rule weight) and with plain supervision, per seed (training pairs and initial
    weights both seeded; the two losses see the same ones)."""
    test = generate_pairs(held_out, 2_000_003)
    rule_weight = NeuralGrounding().rule_weight
    runs: dict[str, list[float]] = {"logic": [], "plain": [], "logic_contact": [], "plain_contact": []}
    for seed in seeds:
        train = per_relation_sample(per_group, 3_000_000 + seed)
        for name, weight in (("logic", rule_weight), ("plain", 0.0)):
            model = NeuralGrounding(epochs=epochs, rule_weight=weight, seed=seed, batch_size=64)
            model.fit(train.features, train.truth)
            acc = accuracy(model.predict(test.features), test.truth)
            runs[name].append(acc["mean"])
            runs[f"{name}_contact"].append(acc["T"])
    return {
        "pairs": len(train),
        "rule_weight": rule_weight,
        **{k: float(np.mean(v)) for k, v in runs.items()},
        **{f"{k}_std": float(np.std(v)) for k, v in runs.items() if not k.endswith("contact")},
    }
