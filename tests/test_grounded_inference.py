"""The neural-logic paper's claims as measured: inference over a grounding (rule or learned),
the contradiction and cycle counts of a grounding, and the logic loss against plain supervision."""

from __future__ import annotations

import numpy as np

from parsers.spatial.directional import CODES
from parsers.spatial.grounded_inference import (
    f1_score,
    inference_accuracy,
    loss_comparison,
    per_relation_sample,
    rule_grounding,
    scene_groundings,
)
from parsers.spatial.inference import consistency
from parsers.spatial.learned import shipped_model
from parsers.spatial.relation_pairs import generate_scenes


def empty(n: int) -> dict[str, np.ndarray]:
    holds = {c: np.zeros((1, n, n), bool) for c in CODES}
    holds["NT"] = ~np.eye(n, dtype=bool)[None]
    return holds


def test_rule_grounding_has_no_contradiction_or_cycle():
    scenes = generate_scenes(40, 5, 3)
    counts = consistency(rule_grounding(scenes.lo, scenes.hi))
    assert counts["pairs"] == 40 * 10
    assert counts["direct"] == counts["cycle"] == counts["contact"] == 0


def test_consistency_counts_a_cycle_a_direct_contradiction_and_a_contact_conflict():
    holds = empty(4)
    holds["L"][0, 0, 1] = holds["L"][0, 1, 2] = holds["L"][0, 2, 0] = True  # 0 < 1 < 2 < 0
    holds["A"][0, 0, 3] = holds["B"][0, 0, 3] = True  # 0 above and below 3
    holds["T"][0, 1, 3] = True  # contact and non-contact both
    counts = consistency(holds)
    assert counts["cycle"] == 3  # the three pairs of the cycle, none of them direct
    assert counts["direct"] == 1
    assert counts["contact"] == 1
    assert counts["pairs"] == 6


def test_inference_accuracy_of_the_truth_against_itself_and_of_the_observations():
    scenes = generate_scenes(60, 5, 1013)
    groundings = scene_groundings(scenes, shipped_model())
    perfect = inference_accuracy(
        {"truth": groundings["truth"], "rule": groundings["truth"], "learned": groundings["truth"]}
    )
    assert perfect["rule"]["inference_accuracy"] == 1.0 and perfect["rule"]["inference_f1"] == 1.0
    scored = inference_accuracy(groundings)
    for name in ("rule", "learned"):
        assert 0.9 < scored[name]["inference_accuracy"] < 1.0  # noisy observations cost something
    assert scored["rule"]["contradiction_rate"] == scored["rule"]["cycle_rate"] == 0.0


def test_per_relation_sample_holds_each_relation_in_its_group():
    sample = per_relation_sample(30, 5)
    assert len(sample) == 240
    for k in range(len(CODES)):
        assert sample.truth[30 * k : 30 * (k + 1), k].all()


def test_f1_of_positives():
    t = np.array([True, True, False, False])
    assert f1_score(t, t) == 1.0
    assert f1_score(np.array([True, False, True, False]), t) == 0.5
    assert np.isnan(f1_score(np.zeros(4, bool), np.zeros(4, bool)))


def test_logic_and_plain_losses_train_different_networks_on_the_same_data():
    out = loss_comparison(per_group=25, seeds=(0,), held_out=400, epochs=8)
    assert out["pairs"] == 200 and out["rule_weight"] > 0
    for name in ("logic", "plain"):
        assert 0.6 < out[name] <= 1.0
    assert out["logic"] != out["plain"]
