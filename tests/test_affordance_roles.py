"""Affordances that abstain: role features from contacts, the calibrated role model with its
thresholds chosen on training folds, the domain checks, the shipped MANIAC default and the
kitchen model by name, over REST."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from memories.store.sqlite import SQLiteStore
from memories.validation import parse_memory
from parsers.spatial.affordance import abstain, kitchen
from parsers.spatial.affordance.answer import curve_answer, role_answer
from parsers.spatial.affordance.classes import kind_class
from parsers.spatial.affordance.role_model import THRESHOLDS, RoleModel, cross_validate, memory_rows, training_rows
from parsers.spatial.affordance.roles import FEATURES, scene_roles
from service.affordance_training import ROOT, demo_paths, demo_scene, evaluate
from service.affordances import shipped_doc
from service.app import create_app
from service.config import Settings
from tests.test_api_esec import upload

needs_maniac = pytest.mark.skipif(
    not demo_paths(ROOT), reason=f"MANIAC training split not found at {ROOT} (../shared/data/maniac/training)"
)


def cutting(mid: str = "cut-1", hand: bool = True, contacts: bool = True) -> dict[str, Any]:
    """A hand takes a knife (2–8 s) that cuts a cucumber (4–7 s) lying on a board; a bowl
    stands apart, touching nothing. Positions at 1 Hz, camera-like (z up)."""
    t = [float(k) for k in range(11)]
    at = {"board": [0.0, 0.0, 0.0], "cucumber": [0.0, 0.0, 0.03], "bowl": [0.4, 0.0, 0.05]}
    knife = [[0.2 - 0.02 * min(max(k - 2, 0), 4), 0.0, 0.06] for k in range(11)]
    palm = [[p[0], p[1], p[2] + 0.03] for p in knife]
    geometry = [{"object": o, "frame": "table", "t": t, "centroid": [p] * 11} for o, p in at.items()]
    geometry.append({"object": "knife", "frame": "table", "t": t, "centroid": knife})
    objects = [
        {"id": "board", "type": "CuttingBoard"},
        {"id": "cucumber", "type": "Cucumber"},
        {"id": "bowl", "type": "Bowl"},
        {"id": "knife", "type": "Knife"},
    ]
    if hand:
        geometry.append({"object": "hand", "frame": "table", "t": t, "centroid": palm})
        objects.append({"id": "hand", "type": "Hand", "hand": True})
    found = [
        {"objects": ["hand", "knife"], "intervals": [[2.0, 8.0]]},
        {"objects": ["knife", "cucumber"], "intervals": [[4.0, 7.0]]},
        {"objects": ["cucumber", "board"], "intervals": [[0.0, 10.0]]},
    ]
    doc: dict[str, Any] = {
        "format": "robomemory/1",
        "memory": {"id": mid, "name": mid, "start": 0.0, "end": 10.0, "time_origin": "episode", "meta": {"up": "+z"}},
        "objects": objects,
        "geometry": geometry,
    }
    if contacts:
        doc["contacts"] = found if hand else found[1:]
    return doc


# ------------------------------------------------------------------------------ role features
def test_role_features_read_who_holds_what_touches_what():
    scene = scene_roles(parse_memory(cutting()))
    assert scene.objects == ["board", "cucumber", "bowl", "knife"] and scene.hands == ["hand"]
    knife, cucumber, board, bowl = (scene.row(o) for o in ("knife", "cucumber", "board", "bowl"))
    assert knife["held"] == pytest.approx(7 / 11) and knife["held_touching"] == pytest.approx(4 / 11)
    assert knife["first_held"] == pytest.approx(0.2) and knife["ever_held"] == 1.0
    assert cucumber["held"] == 0.0 and cucumber["acted_on"] == pytest.approx(4 / 11)
    assert board["acted_via"] == pytest.approx(4 / 11) and board["resting"] == 1.0
    assert board["below"] == 1.0 and cucumber["below"] < 1.0  # the board under, the cucumber between
    assert knife["travel"] == 1.0 and board["travel"] == 0.0  # only the knife moves
    assert scene.interactions["bowl"] == 0 and scene.interactions["knife"] > 0
    assert bowl["partners"] == 0.0 and bowl["first_held"] == 1.0


def test_role_features_without_geometry_come_from_contacts_alone():
    doc = cutting()
    doc.pop("geometry")
    doc["objects"] = [o for o in doc["objects"] if o["id"] != "bowl"]
    scene = scene_roles(parse_memory(doc))
    assert set(scene.objects) == {"board", "cucumber", "knife"} and scene.hands == ["hand"]
    assert scene.row("knife")["held"] > 0.5 and scene.row("cucumber")["acted_on"] > 0
    assert scene.row("knife")["hand_distance"] == 1.0  # no positions: the neutral value


# ------------------------------------------------------------------------------ the role model
def clusters(seed: int = 0, groups: int = 12) -> tuple[np.ndarray, list[str], list[str]]:
    """Four classes as noisy clusters in feature space, three objects per group and class."""
    rng = np.random.default_rng(seed)
    centres = {c: rng.uniform(0, 1, len(FEATURES)) for c in ("tool", "ingredient", "support", "container")}
    x, y, g = [], [], []
    for k in range(groups):
        for c, mu in centres.items():
            for _ in range(3):
                x.append(mu + rng.normal(0, 0.12, len(FEATURES)))
                y.append(c)
                g.append(f"demo-{k}")
    return np.array(x), y, g


def test_role_model_is_calibrated_thresholded_and_round_trips():
    x, y, g = clusters()
    model = RoleModel(n_trees=30).fit(x, y, g, np.array([[0.1, 1.0, 1.5], [0.3, 2.0, 2.5]]))
    assert model.threshold_ in THRESHOLDS and np.isfinite(model.novelty_threshold_)
    p = model.predict_proba(x[:10])
    assert np.allclose(p.sum(1), 1.0) and (p >= 0).all()
    far = np.full((1, len(FEATURES)), 25.0)  # unlike anything trained on
    (v,) = model.verdicts(far)
    assert v.cls is None and "unlike the training data" in v.reason and v.novelty > model.novelty_threshold_
    again = RoleModel.from_state(model.to_state())
    assert again.threshold_ == model.threshold_ and again.novelty_threshold_ == model.novelty_threshold_
    assert (
        again.memory_range_ == model.memory_range_
        and model.unlike({"contact_density": 0.2, "held_at_once": 1.5, "objects": 2.0}) is None
    )
    assert "held_at_once 9.00" in model.unlike({"contact_density": 0.2, "held_at_once": 9.0, "objects": 2.0})
    assert np.allclose(again.predict_proba(x[:10]), p)
    answered = [w for w in model.verdicts(x) if w.cls is not None]
    assert answered and all(w.probability >= model.threshold_ for w in answered)


def test_cross_validation_keeps_each_memory_on_one_side():
    x, y, g = clusters(seed=1)
    folds = cross_validate(x, y, g, folds=3, n_trees=20)
    seen = [set(f.test_groups) for f in folds]
    assert set().union(*seen) == set(g) and sum(map(len, seen)) == len(set(g))  # each memory tested once
    ga = np.asarray(g)
    for f in folds:
        assert set(ga[f.index]) == set(f.test_groups)
    right = np.mean([v.cls == y[i] for f in folds for i, v in zip(f.index, f.verdicts, strict=True)])
    assert right > 0.8  # separable clusters are learned


def test_labels_by_kind():
    assert [kind_class(t) for t in ("Knife", "Chopper", "Spoon", "Cucumber", "Slice", "Liquid", "Apple")] == [
        "tool",
        "tool",
        "tool",
        "ingredient",
        "ingredient",
        "ingredient",
        "ingredient",
    ]
    assert [kind_class(t) for t in ("Bowl", "Cup", "Plate", "Box", "Ball", "Unknown", "Hand", None)] == [
        "container",
        "container",
        "support",
        None,
        None,
        None,
        None,
        None,
    ]


# ------------------------------------------------------------------------------ abstention
@pytest.fixture(scope="module")
def role_model() -> RoleModel:
    scenes = [scene_roles(parse_memory(cutting(f"cut-{k}"))) for k in range(4)]
    x, y, g, _ = training_rows(scenes)
    assert sorted(set(y)) == ["ingredient", "support", "tool"] and len(y) == 4 * 3  # the bowl: no interaction
    return RoleModel(n_trees=20).fit(x, y, g, np.array(list(memory_rows(scenes).values())))


def test_the_role_model_abstains_outside_its_domain(role_model):
    out = role_answer(role_model, parse_memory(cutting()))
    by = {o["id"]: o for o in out["objects"]}
    assert out["domain"]["in_domain"] and by["bowl"]["class"] is None and by["bowl"]["reason"] == abstain.NO_INTERACTION
    assert by["knife"]["probability"] is not None and by["knife"]["expected"] == "tool"
    for o in out["objects"]:
        assert (o["class"] is None) == (o["reason"] is not None)
    no_contacts = role_answer(role_model, parse_memory(cutting(contacts=False)))
    assert not no_contacts["domain"]["in_domain"] and "no contacts" in no_contacts["domain"]["reason"]
    assert all(o["class"] is None and o["reason"] for o in no_contacts["objects"])
    no_hand = role_answer(role_model, parse_memory(cutting(hand=False)))
    assert "no hand" in no_hand["domain"]["reason"] and all(o["class"] is None for o in no_hand["objects"])
    blind = cutting()
    blind.pop("geometry")
    no_positions = role_answer(role_model, parse_memory(blind))
    assert "no object positions" in no_positions["domain"]["reason"]
    assert all(o["class"] is None for o in no_positions["objects"])


def test_a_memory_where_everything_touches_everything_is_unlike_the_training_data(role_model):
    doc = cutting()
    ids = [o["id"] for o in doc["objects"]]
    doc["contacts"] = [{"objects": [a, b], "intervals": [[0.0, 10.0]]} for a, b in itertools.combinations(ids, 2)]
    scene = scene_roles(parse_memory(doc))
    assert scene.descriptors["contact_density"] == 1.0 and scene.descriptors["held_at_once"] == 4.0
    out = role_answer(role_model, parse_memory(doc))
    assert not out["domain"]["in_domain"] and "unlike the training data: contact_density" in out["domain"]["reason"]
    assert all(o["class"] is None and o["reason"] == out["domain"]["reason"] for o in out["objects"])


def test_the_curve_model_abstains_on_key_frames():
    from parsers.spatial.affordance.model import AffordanceModel

    model = AffordanceModel.from_state(shipped_doc("kitchen")["state"])
    doc = kitchen.generate(9001)
    assert abstain.sampling(parse_memory(doc)) == "continuous"
    fine = curve_answer(model, parse_memory(doc))
    assert fine["domain"]["in_domain"] and any(o["class"] for o in fine["objects"])
    for o in fine["objects"]:
        assert o["class"] is None or o["probability"] >= abstain.CURVE_THRESHOLD
    doc["memory"]["meta"]["sampling"] = "key-frames"
    keyed = curve_answer(model, parse_memory(doc))
    assert not keyed["domain"]["in_domain"] and "key-frame" in keyed["domain"]["reason"]
    assert all(o["class"] is None and o["probability"] is None for o in keyed["objects"])
    sparse = kitchen.generate(9001)  # every 30th frame: 1 Hz is not a 30 fps curve
    for g in sparse["geometry"]:
        g["t"], g["centroid"] = g["t"][::30], g["centroid"][::30]
    assert abstain.sampling(parse_memory(sparse)) == "key-frames"


# ------------------------------------------------------------------------------ real demonstrations
@needs_maniac
def test_role_model_beats_the_majority_on_real_demonstrations_cross_validated():
    """Grouped by demonstration, thresholds and calibration inside the training folds; a small
    forest and three folds keep the test short (the bench runs the full protocol)."""
    scenes = [demo_scene(p) for p in demo_paths(ROOT)]
    assert len({s.memory_id for s in scenes}) == len(scenes) == 80
    cv = evaluate(scenes, folds=3, n_trees=25)
    assert cv["objects"] > 150 and cv["majority_accuracy"] < 0.5
    assert cv["argmax_accuracy"] > cv["majority_accuracy"] + 0.15
    assert cv["object_accuracy"] > cv["majority_accuracy"] and 0.0 < cv["abstained"] < 0.5
    assert all(t in THRESHOLDS for t in cv["thresholds"])


@needs_maniac
def test_the_shipped_default_is_trained_on_maniac():
    doc = shipped_doc()
    assert doc["name"] == "maniac" and doc["kind"] == "roles" and len(doc["memories"]) == 80
    cv = doc["cross_validated"]
    assert cv["object_accuracy"] > cv["majority_accuracy"] and doc["threshold"] in THRESHOLDS


# ------------------------------------------------------------------------------ REST
@pytest.fixture(scope="module")
def client(tmp_path_factory) -> Iterator[TestClient]:
    store = SQLiteStore(tmp_path_factory.mktemp("affordance-roles") / "store")
    with TestClient(create_app(Settings(), store)) as c:
        upload(c, kitchen.generate(9000))
        for k in range(3):
            upload(c, cutting(f"cut-{k}"))
            keyed = cutting(f"keyed-{k}")
            keyed["memory"]["meta"]["sampling"] = "key-frames"
            upload(c, keyed)
        yield c


def maniac_upload(client: TestClient, path: Path) -> str:
    name = str(path.relative_to(ROOT))
    r = client.post(
        f"/memories/import?format=maniac-graphml&filename={name}",
        content=path.read_bytes(),
        headers={"Content-Type": "application/octet-stream"},
    )
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


@needs_maniac
def test_default_answers_a_real_demo_and_the_kitchen_model_abstains_by_name(client):
    path = ROOT / "CUTTING_SECs" / "Cutting_02" / "GraphML.xml"
    mid = maniac_upload(client, path)
    out = client.get(f"/memories/{mid}/affordances").json()
    assert out["model"] == "maniac" and out["kind"] == "roles" and out["domain"]["in_domain"]
    answered = [o for o in out["objects"] if o["class"] is not None]
    assert answered and all(0.0 <= o["probability"] <= 1.0 for o in answered)
    assert all(sum(o["probabilities"].values()) == pytest.approx(1.0) for o in answered)
    assert all(o["reason"] for o in out["objects"] if o["class"] is None)
    assert out["abstained"] == len(out["objects"]) - len(answered)
    kitchen_out = client.get(f"/memories/{mid}/affordances", params={"model": "kitchen"}).json()
    assert kitchen_out["model"] == "kitchen" and not kitchen_out["domain"]["in_domain"]
    assert all(o["class"] is None and "key-frame" in o["reason"] for o in kitchen_out["objects"])


def test_a_memory_unlike_the_training_data_gets_null_with_a_reason(client):
    out = client.get("/memories/kitchen-9000/affordances").json()  # continuous curves, no contacts
    assert out["model"] == "maniac" and out["objects"]
    assert all(o["class"] is None and "no contacts" in o["reason"] for o in out["objects"])
    by_name = client.get("/memories/kitchen-9000/affordances", params={"model": "kitchen"}).json()
    assert by_name["model"] == "kitchen" and by_name["domain"]["in_domain"]
    listed = client.get("/affordances/models").json()
    assert listed["default"]["name"] == "maniac" and listed["shipped"] == ["maniac", "kitchen"]


def test_train_a_role_model_over_rest(client):
    body = {"name": "cuts", "memories": ["cut-0", "cut-1", "cut-2"], "kernel": "roles"}
    r = client.post("/affordances/models", json=body)
    assert r.status_code == 201, r.text
    assert r.json()["kind"] == "roles" and r.json()["threshold"] in THRESHOLDS
    out = client.get("/memories/cut-0/affordances", params={"model": "cuts"}).json()
    by = {o["id"]: o for o in out["objects"]}
    assert out["kind"] == "roles" and by["bowl"]["reason"] == abstain.NO_INTERACTION
    one = client.post("/affordances/models", json={**body, "name": "one", "memories": ["cut-0"]})
    assert one.status_code == 422 and "two memories" in one.json()["detail"]


def test_a_curve_model_is_held_to_the_sampling_it_was_trained_on(client):
    r = client.post("/affordances/models", json={"name": "keyed", "memories": ["keyed-0", "keyed-1", "keyed-2"]})
    assert r.status_code == 201, r.text
    assert r.json()["kind"] == "curves" and r.json()["sampling"] == "key-frames"
    same = client.get("/memories/keyed-0/affordances", params={"model": "keyed"}).json()
    assert same["domain"]["in_domain"] and any(o["probability"] is not None for o in same["objects"])
    other = client.get("/memories/kitchen-9000/affordances", params={"model": "keyed"}).json()
    assert not other["domain"]["in_domain"] and "continuous sampling" in other["domain"]["reason"]
    assert all(o["class"] is None for o in other["objects"])
