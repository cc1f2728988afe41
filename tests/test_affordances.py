"""Object affordances: the path kernel (DP, PSD Gram matrices), distance curves, the CRF (exact,
averaged spanning trees), the model's state, and the REST resource."""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import given, settings
from hypothesis import strategies as st

from memories.store.sqlite import SQLiteStore
from memories.validation import parse_memory
from parsers.spatial.affordance import crf, kitchen
from parsers.spatial.affordance.classes import CLASSES, PAIR_CLASSES, expected_class, pair_class
from parsers.spatial.affordance.curves import distance_curves
from parsers.spatial.affordance.model import AffordanceModel, scene_curves
from parsers.spatial.affordance.pairs import LAMBDA_GRID, MOVES_GRID, PairClassifier
from parsers.spatial.affordance.path_kernel import dp_kernel, path_kernel, raw_kernel, structure_matrix
from service.app import create_app
from service.config import Settings
from tests.test_api_esec import pointers, upload

#: curves of different lengths, values on the kernel's 1 mm grid
curve_lists = st.lists(
    st.lists(st.integers(0, 1000), min_size=1, max_size=25).map(lambda v: np.array(v) / 1000.0),
    min_size=2,
    max_size=12,
)


# ------------------------------------------------------------------------------ path kernel
@settings(max_examples=40, deadline=None)
@given(curve_lists, st.sampled_from([0.02, 0.05, 0.2]), st.sampled_from(MOVES_GRID))
def test_path_kernel_gram_matrices_are_psd(curves, sigma, moves):
    gram = path_kernel(curves, sigma=sigma, beta=moves[0], gamma=moves[1])
    assert np.allclose(gram, gram.T) and np.allclose(np.diag(gram), 1.0)
    assert np.linalg.eigvalsh(gram).min() > -1e-8
    for lam in LAMBDA_GRID:  # the Gaussian on the path kernel's feature-space distance
        assert np.linalg.eigvalsh(PairClassifier._gaussian(gram, lam)).min() > -1e-8


@settings(max_examples=40, deadline=None)
@given(curve_lists, st.sampled_from(MOVES_GRID))
def test_the_dynamic_programme_and_the_path_count_form_agree(curves, moves):
    a, b = curves[: len(curves) // 2], curves[len(curves) // 2 :]
    dp = dp_kernel(a, b, 0.05, *moves)
    assert np.allclose(raw_kernel(a, b, 0.05, *moves), dp, rtol=1e-5)


def test_path_kernel_by_its_recursion_on_tiny_sequences():
    s, t = np.array([0.1, 0.2]), np.array([0.1])
    k = lambda x, y: np.exp(-((x - y) ** 2) / (2 * 0.05**2))  # noqa: E731
    beta, gamma = MOVES_GRID[0]
    # k(s, t) = κ(s1, t1) + β k(s2, t) + β k(s, ∅) + γ k(s2, ∅) = κ(s1, t1) + β κ(s2, t1)
    expected = k(0.1, 0.1) + beta * k(0.2, 0.1)
    assert dp_kernel([s], [t], 0.05, beta, gamma)[0, 0] == pytest.approx(expected)
    for b, g in MOVES_GRID:
        assert np.linalg.eigvalsh(structure_matrix(60, b, g)).min() > -1e-10


# ------------------------------------------------------------------------------ curves, classes
def test_distance_curves_are_smoothed_and_subsampled():
    doc = kitchen.generate(3)
    curves = {(c.a, c.b): c for c in distance_curves(parse_memory(doc))}
    n_frames = len(doc["geometry"][0]["t"])
    board_food = curves.get(("board", "food")) or curves[("food", "board")]
    assert abs(len(board_food) - n_frames / 8) <= 3  # the paper's subsampling by 8 (absences drop frames)
    assert np.all(np.abs(np.diff(board_food.d)) < 0.05)  # low-passed: no frame-to-frame jumps of occlusions


def test_paper_variety_holds_what_the_papers_data_set_holds():
    for seed in range(12):
        doc = kitchen.generate(seed, variety="paper")
        types = {o["id"]: o["type"] for o in doc["objects"]}
        assert (
            {"board", "knife", "bowl", "food", "hand"}
            <= set(types)
            <= {"board", "knife", "bowl", "food", "food2", "hand"}
        )
        assert doc["memory"]["meta"]["activity"] in ("cut", "place_cut")
        food = {g["object"]: np.array(g["centroid"]) for g in doc["geometry"]}["food"]
        bowl = {g["object"]: np.array(g["centroid"]) for g in doc["geometry"]}["bowl"]
        assert np.linalg.norm(food[-1] - bowl[-1]) < 0.1  # the cut food ends in the bowl
    assert kitchen.generate(3)["memory"]["id"] == "kitchen-3" != kitchen.generate(3, variety="paper")["memory"]["id"]
    with pytest.raises(ValueError):
        kitchen.generate(3, variety="toy")


def test_pair_classes_and_expected_types():
    assert len(PAIR_CLASSES) == 10 and pair_class("support", "tool") == "tool-support"
    assert pair_class("hand", "ingredient") == "hand-ingredient"
    assert [expected_class(t) for t in ("Knife", "CuttingBoard", "Cucumber", "Bowl", "Ball", "Hand")] == [
        "tool",
        "support",
        "ingredient",
        "container",
        None,
        "hand",
    ]


# ------------------------------------------------------------------------------ CRF
def random_potentials(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    p = rng.dirichlet(np.ones(16), (n, n)).reshape(n, n, 4, 4)
    p = (p + np.swapaxes(p, 2, 3)) / 2
    p = (p + np.swapaxes(np.swapaxes(p, 0, 1), 2, 3)) / 2  # P[i, j, a, b] = P[j, i, b, a]
    return p, rng.dirichlet(np.ones(4), n)


def test_exact_map_is_the_brute_force_minimum():
    rng = np.random.default_rng(4)
    pair, unary = random_potentials(rng, 4)
    post = crf.exact(pair, unary)
    best = min(itertools.product(range(4), repeat=4), key=lambda lab: crf.energies(pair, unary, np.array([lab]))[0])
    assert tuple(post.labels) == best
    assert np.allclose(post.marginals.sum(1), 1.0)


def test_tree_marginals_are_exact_on_a_tree():
    rng = np.random.default_rng(5)
    n = 5
    pair, unary = random_potentials(rng, n)
    tree = crf.prufer_tree([1, 1, 3], n)
    flat = np.ones_like(pair) / 16
    for i, j in tree:
        flat[i, j], flat[j, i] = pair[i, j], pair[j, i]
    assert np.allclose(crf.tree_marginals(flat, unary, tree), crf.exact(flat, unary).marginals)


def test_spanning_trees_all_or_sampled():
    for n in (3, 4, 5, 6):
        trees = crf.spanning_trees(n)
        assert len(trees) == n ** (n - 2)  # Cayley
        assert len({frozenset(frozenset(e) for e in t) for t in trees}) == len(trees)
    big = crf.spanning_trees(9, n_trees=50, seed=1)
    assert len(big) == 50 and all(len(t) == 8 for t in big)
    rng = np.random.default_rng(6)
    pair, unary = random_potentials(rng, 10)
    post = crf.infer(pair, unary)
    assert post.method.startswith("tree-average") and np.allclose(post.marginals.sum(1), 1.0)


# ------------------------------------------------------------------------------ the model
@pytest.fixture(scope="module")
def trained() -> AffordanceModel:
    scenes = [scene_curves(parse_memory(kitchen.generate(100 + k))) for k in range(8)]
    return AffordanceModel(kernel="path").fit(scenes)


def test_model_predicts_and_round_trips_its_state(trained):
    test = scene_curves(parse_memory(kitchen.generate(5000)))
    out = trained.predict_scene(test)
    assert {o["id"] for o in out["objects"]} == set(test.objects) and out["hands"] == ["hand"]
    for o in out["objects"]:
        assert o["class"] in CLASSES and sum(o["probabilities"].values()) == pytest.approx(1.0)
    again = AffordanceModel.from_state(trained.to_state()).predict_scene(test)
    assert [o["class"] for o in again["objects"]] == [o["class"] for o in out["objects"]]
    assert trained.score([test]) == pytest.approx(
        np.mean([o["class"] == o["expected"] for o in out["objects"] if o["expected"] in CLASSES])
    )


# ------------------------------------------------------------------------------ REST
@pytest.fixture(scope="module")
def client(tmp_path_factory) -> Iterator[TestClient]:
    store = SQLiteStore(tmp_path_factory.mktemp("affordances") / "store")
    with TestClient(create_app(Settings(), store)) as c:
        for k in range(6):
            upload(c, kitchen.generate(200 + k))
        upload(c, kitchen.generate(9000))
        yield c


def test_train_a_model_and_ask_a_memory(client):
    ids = [f"kitchen-{200 + k}" for k in range(6)]
    r = client.post("/affordances/models", json={"name": "k6", "memories": ids})
    assert r.status_code == 201, r.text
    model = r.json()
    assert model["kernel"] == "path" and "tool-ingredient" in model["pair_classes"] and model["skipped"] == []
    assert client.post("/affordances/models", json={"name": "k6", "memories": ids}).status_code == 409
    out = client.get("/memories/kitchen-9000/affordances", params={"model": "k6"}).json()
    assert out["model"] == "k6" and out["classes"] == list(CLASSES)
    assert {o["id"] for o in out["objects"]} >= {"board", "food"} and "hand" not in {o["id"] for o in out["objects"]}
    assert out["agreement"]["scored"] == len(out["objects"])
    listed = client.get("/affordances/models").json()
    assert [m["name"] for m in listed["items"]] == ["k6"]


def test_a_model_created_meanwhile_is_not_overwritten(client, monkeypatch):
    """Another creator of the name finishes while this one trains: it keeps its model, this one
    is told (409), never acknowledged and then lost."""
    from service import affordances

    store = client.app.state.store
    trained = affordances.train

    def train_while_another_creates(*args, **kwargs):
        out = trained(*args, **kwargs)
        store.put_doc(affordances.MODELS, "racy", {**out, "kernel": "linear"})  # the other creator commits
        return out

    monkeypatch.setattr(affordances, "train", train_while_another_creates)
    r = client.post("/affordances/models", json={"name": "racy", "memories": ["kitchen-200", "kitchen-201"]})
    assert r.status_code == 409 and pointers(r) == ["/name"], r.text
    assert client.get("/affordances/models/racy").json()["kernel"] == "linear"
    assert store.delete_doc(affordances.MODELS, "racy")


def test_the_shipped_kitchen_model_answers_by_name(client):
    out = client.get("/memories/kitchen-9000/affordances", params={"model": "kitchen"}).json()
    assert out["model"] == "kitchen" and out["objects"] and out["domain"]["in_domain"]
    assert any(o["class"] in CLASSES for o in out["objects"])
    assert client.get("/affordances/models").json()["default"]["name"] == "maniac"


def test_affordance_problems_are_pointed(client):
    r = client.post("/affordances/models", json={"name": "x", "memories": ["kitchen-200", "nope"]})
    assert r.status_code == 404 and pointers(r) == ["/memories/1"]
    body = {"name": "x", "memories": ["kitchen-200"], "labels": {"kitchen-200": {"board": "table"}}}
    r = client.post("/affordances/models", json=body)
    assert r.status_code == 422 and pointers(r) == ["/labels/kitchen-200/board"]
    r = client.post("/affordances/models", json={"name": "x", "memories": ["kitchen-200"], "kernel": "poly"})
    assert r.status_code == 422 and pointers(r) == ["/kernel"]
    r = client.get("/memories/kitchen-200/affordances", params={"model": "nope"})
    assert r.status_code == 404 and pointers(r) == ["/query/model"]
