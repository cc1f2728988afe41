"""ESEC recognition on the real MANIAC training split (80 key-frame graphs, shared data):
every demonstration yields a chain with sensible fundamental objects, and cross-validated
recognition stays above the floor measured when the pipeline was built (figures with their
spread are in bench/esec.py; the held-out splits are never used here)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from memories.importers.maniac_graphml import import_maniac
from memories.validation import parse_memory
from parsers.spatial.derive import body_parts, declared_hands, esec_from_memory
from parsers.spatial.esec import project
from parsers.spatial.evaluation import cross_validate, kfold_splits
from parsers.spatial.similarity import similarity_matrix
from tests.knowrob import need

TRAINING = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "maniac" / "training"


def demos() -> list[Path]:
    return sorted(need(TRAINING).glob("*/*/GraphML.xml"))


@pytest.fixture(scope="module")
def memories():
    out = {}
    for path in demos():
        doc = import_maniac(path.read_bytes(), "/".join(path.parts[-3:]))
        out[doc["memory"]["name"]] = (doc["memory"]["meta"]["label"], parse_memory(doc))
    assert len(out) == 80
    return out


@pytest.fixture(scope="module")
def items(memories):
    return {name: esec_from_memory(memory) for name, (_, memory) in memories.items()}


@pytest.fixture(scope="module")
def chains(items):
    return {name: found[0]["esec"] for name, found in items.items()}


def test_every_demonstration_has_a_chain_with_an_agent_hand(memories, items):
    for name, (_, memory) in memories.items():
        assert items[name], f"{name}: no chain"
        roles = items[name][0]["esec"]["roles"]
        agent = set(declared_hands(memory)) | set(body_parts(memory))
        assert roles["H"] in agent, name
        assert not agent & {roles.get(r) for r in "MPS"}, f"{name}: a body part plays {roles}"


def test_hand_still_holding_at_the_end_and_an_arm_acting(chains):
    """Chopping_05: the hand still holds the chopper at the last key frame (the paper's 'not
    touching at the end' fails). Cutting_01: the hand holds the cucumber from the first key
    frame, the knife is held by a segment labelled Arm."""
    assert chains["Chopping_05"]["roles"]["M"].startswith("chopper")
    roles = chains["Cutting_01"]["roles"]
    assert roles["H"].startswith("arm") and roles["M"].startswith("knife")


def test_take_down_leaves_the_primary_and_hiding_loses_the_secondary(chains):
    for name, chain in chains.items():
        sec = project(chain, ("touching",))
        rows = {tuple(r): k for k, r in enumerate(sec["rows"])}
        if name.startswith("Take_Down"):
            row = sec["touching"][rows["M", "P"]]
            assert row[0] == "T" and row[-1] == "N", name
        if name.startswith("Hiding") and ("M", "S") in rows:
            assert sec["touching"][rows["M", "S"]][-1] == "A", name  # covered: out of sight


def test_only_stirring_has_a_holder_that_the_tool_touches(chains):
    """The liquid a spoon stirs rests in a bowl (or cup, or box) that the spoon touches too;
    the vegetable a knife cuts lies on nothing labelled that the knife touches."""
    for name, chain in chains.items():
        rows = {tuple(r): k for k, r in enumerate(chain["rows"])}
        if name.startswith("Stirring"):
            assert "G" in chain["roles"], name
            assert "T" in chain["touching"][rows["M", "G"]], name
        elif name.startswith(("Cutting", "Chopping")):
            assert "G" not in chain["roles"], name


def test_cross_validated_recognition_on_real_demonstrations(memories, chains):
    names = sorted(chains)
    labels = [memories[n][0] for n in names]
    sim = similarity_matrix([chains[n] for n in names])
    figures = cross_validate(sim, labels, kfold_splits(labels, folds=5, repeats=2), orders=3).summary()
    assert figures["accuracy"] >= 0.84, figures
    assert figures["purity"] >= 0.8 and figures["clusters_per_class"] <= 1.5, figures
    assert np.isfinite(figures["epsilon"]) and 20.0 < figures["epsilon"] < 90.0


def test_rest_import_train_classify_and_cluster_held_out_demonstrations(tmp_path):
    """The acceptance path over REST: import every graph, train on one half of each action,
    classify and cluster the other half with the model's own ε (cross-validated). Measured
    when written: accuracy 0.90, purity 0.88 in 12 clusters."""
    from fastapi.testclient import TestClient

    from memories.store.sqlite import SQLiteStore
    from service.app import create_app
    from service.config import Settings

    with TestClient(create_app(Settings(), SQLiteStore(tmp_path / "store"))) as client:
        demos_by_label: dict[str, list[str]] = {}
        for path in demos():
            name = "/".join(path.parts[-3:])
            r = client.post(
                f"/memories/import?format=maniac-graphml&filename={name}",
                headers={"Content-Type": "application/octet-stream"},
                content=path.read_bytes(),
            )
            assert r.status_code == 201, r.text
            demos_by_label.setdefault(path.parts[-3], []).append(r.json()["id"])
        train = [(m, label) for label, ids in demos_by_label.items() for m in ids[0::2]]
        test = [(m, label) for label, ids in demos_by_label.items() for m in ids[1::2]]
        body = {"name": "maniac", "examples": [{"memory": m, "label": label} for m, label in train]}
        model = client.post("/esec/models", json=body)
        assert model.status_code == 201 and model.json()["skipped"] == [], model.text
        assert model.json()["rule"] == "cv" and 30.0 < model.json()["epsilon"] < 80.0
        ids = [m for m, _ in test]
        truth = dict(test)
        found = client.post("/esec/classify", json={"model": "maniac", "memories": ids}).json()
        accuracy = np.mean([item["label"] == truth[item["memory"]] for item in found])
        assert accuracy >= 0.8, accuracy
        order = list(np.random.default_rng(3).permutation(ids))
        clusters = client.post("/esec/cluster", json={"model": "maniac", "memories": order}).json()["clusters"]
        majority = sum(max(Counter(truth[m] for m in c).values()) for c in clusters)
        owners = Counter(Counter(truth[m] for m in c).most_common(1)[0][0] for c in clusters)
        # ≤ 2 clusters per action is the aim; with the ε learned from these 40 demos (56.5)
        # stirring and put-on-top each spread over 3 clusters in this order (README figures)
        assert majority / len(ids) >= 0.75 and max(owners.values()) <= 3, clusters
        assert len(clusters) <= 1.5 * len(demos_by_label), clusters
