"""The ESEC paper's recognition protocol (held out, ε from training only, ESEC and SEC on the
same splits and orders), its chance rows, actor-disjoint splits, and the prediction shares taken
apart; the protocol on the real MANIAC training split when the shared data is there."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from parsers.spatial.evaluation import settled_summary
from parsers.spatial.protocol import majority_share, paper_protocol, protocol_splits

LABELS = [c for c in "abcd" for _ in range(6)]


def separable(labels: list[str]) -> np.ndarray:
    """Same class 80-90 % similar, other classes 10-20 %."""
    rng = np.random.default_rng(0)
    y = np.asarray(labels)
    same = y[:, None] == y[None, :]
    sim = np.where(same, rng.uniform(80, 90, same.shape), rng.uniform(10, 20, same.shape))
    sim = (sim + sim.T) / 2
    np.fill_diagonal(sim, 100.0)
    return sim


def test_separable_chains_cluster_purely_and_flat_ones_into_singletons():
    sims = {"good": separable(LABELS), "flat": np.full((24, 24), 50.0)}
    splits = protocol_splits(LABELS, folds=2, repeats=3)
    figures = paper_protocol(sims, LABELS, splits, orders=4).summary()
    # held-out pairs below the training part's least similar pair split a class, never mix two
    assert figures["good"]["purity"] == 1.0 and 1.0 <= figures["good"]["clusters_per_class"] < 1.5
    # ε = the min within-class similarity = 50: nothing exceeds it, every chain its own cluster
    assert figures["flat"]["clusters_per_class"] == 3.0 and figures["flat"]["purity"] == 1.0
    assert figures["good"]["shuffled"] < 0.7  # four clusters of mixed shuffled labels
    assert figures["flat"]["shuffled"] == 1.0  # singletons are pure whatever the labels: the chance row says so
    assert figures["majority"]["purity"] == pytest.approx(0.25)
    assert 80 <= figures["good"]["epsilon"] <= 90


def test_both_kinds_see_the_same_orders():
    sim = separable(LABELS)
    splits = protocol_splits(LABELS, folds=2, repeats=2)
    figures = paper_protocol({"x": sim, "y": sim.copy()}, LABELS, splits, orders=3, epsilon_rule="percentile")
    assert figures.runs["x"].purity == figures.runs["y"].purity
    assert figures.runs["x"].shuffled == figures.runs["y"].shuffled


def test_actor_disjoint_splits():
    actors = [f"p{k % 3}" for k in range(24)]
    splits = protocol_splits(LABELS, groups=actors, folds=3, repeats=2)
    assert len(splits) == 6
    for train, test in splits:
        assert not {actors[i] for i in train} & {actors[i] for i in test}
        assert sorted(np.concatenate([train, test]).tolist()) == list(range(24))
    with pytest.raises(ValueError, match="actors"):
        protocol_splits(LABELS, groups=["p0"] * 24, folds=2)


def test_majority_share():
    assert majority_share(np.array(["a", "a", "b"]), np.array(["a", "b", "b", "b"])) == 0.25


def test_settled_summary_keeps_t0_never_and_settled_apart():
    out = settled_summary([0.0, 0.0, 1.0, 0.5, 0.2], [0, 0, None, 3, 1])
    assert out["t0_share"] == 0.4 and out["never_share"] == 0.2
    assert out["settled_mean_pct"] == pytest.approx(100 * 0.7 / 4)
    assert out["settled_median_pct"] == pytest.approx(10.0)
    assert out["settled_after_t0_mean_pct"] == pytest.approx(35.0)


TRAINING = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "maniac" / "training"


def test_paper_protocol_on_the_real_training_split():
    """Figures, not a verdict: on these 80 key-frame graphs the paper's `min` ε is set by the
    least similar same-class pair, and the protocol's purity is reported in bench/esec.py; here
    it must at least beat its own chance rows for both chain kinds."""
    if not TRAINING.is_dir():
        pytest.skip(f"MANIAC training split not found at {TRAINING} (shared data)")
    from memories.importers.maniac_graphml import import_maniac
    from memories.validation import parse_memory
    from parsers.spatial.derive import esec_from_memory
    from parsers.spatial.similarity import similarity_matrix

    chains, labels = [], []
    for path in sorted(TRAINING.glob("*/*/GraphML.xml")):
        doc = import_maniac(path.read_bytes(), "/".join(path.parts[-3:]))
        chains.append(esec_from_memory(parse_memory(doc))[0]["esec"])
        labels.append(doc["memory"]["meta"]["label"])
    sims = {"esec": similarity_matrix(chains), "sec": similarity_matrix(chains, blocks=("touching",))}
    figures = paper_protocol(sims, labels, protocol_splits(labels, folds=2, repeats=2), orders=3).summary()
    for kind in ("esec", "sec"):
        assert figures[kind]["purity"] > figures["majority"]["purity"], figures
        assert figures[kind]["purity"] > figures[kind]["shuffled"], figures
        assert 0.0 < figures[kind]["epsilon"] < 100.0


def test_prediction_shares_with_their_shuffled_label_chance_row():
    from parsers.spatial.derive import esec_from_memory
    from parsers.spatial.evaluation import kfold_splits, prediction_shares
    from parsers.spatial.recognition import ESECModel
    from parsers.spatial.scenes import generate
    from parsers.spatial.similarity import similarity_matrix

    demos = [generate(a, 400 + k) for a in ("cut", "take", "put", "push") for k in range(3)]
    chains = [esec_from_memory(d.memory())[0]["esec"] for d in demos]
    labels = [d.label for d in demos]
    sim = similarity_matrix(chains)
    splits = kfold_splits(labels, folds=3, repeats=1)
    real = prediction_shares(lambda: ESECModel(epsilon_rule="min"), chains, labels, sim, splits)
    chance = prediction_shares(lambda: ESECModel(epsilon_rule="min"), chains, labels, sim, splits, shuffle_seed=3)
    assert real["chains"] == chance["chains"] == 12
    assert real["final_accuracy"] > chance["final_accuracy"]
    assert real["never_share"] < chance["never_share"]
    assert real["t0_share"] + real["never_share"] <= 1.0
