"""Affordance models against the store: training from labelled memories, stored model state,
the shipped default model, and per-memory answers (what `routes/affordances.py` serves).

A stored model is a named document (`affordance_models`) with the estimator's plain-JSON state
(`AffordanceModel.to_state()`: chosen parameters and the training curves) plus what callers
see. Fitted estimators are rebuilt from that state once per process and stored version
(`KeyedCache`), so answering a memory costs its own curves and the CRF only. Without `model`,
the shipped `kitchen` model answers (trained on generated kitchen scenes by
`python -m parsers.spatial.affordance.train`).
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

from memories.store.base import Store
from parsers.spatial.affordance.classes import CLASSES, HAND
from parsers.spatial.affordance.model import AffordanceModel, default_labels, scene_curves
from service.problems import Problem
from service.state import KeyedCache

MODELS = "affordance_models"
DEFAULT_MODEL = "kitchen"
SHIPPED = Path(__file__).resolve().parents[1] / "parsers" / "spatial" / "models" / "affordance_kitchen.json"
_estimators = KeyedCache(8)


def summary(doc: dict[str, Any]) -> dict[str, Any]:
    keys = ("name", "kernel", "hand_node", "pair_classes", "counts", "cv_score", "memories", "skipped", "trained_at")
    return {k: doc.get(k) for k in keys}


def shipped_doc() -> dict[str, Any] | None:
    return json.loads(SHIPPED.read_text()) if SHIPPED.is_file() else None


def load(store: Store, name: str | None, where: str = "/query/model") -> dict[str, Any]:
    if name is None or (name == DEFAULT_MODEL and store.get_doc(MODELS, name) is None):
        doc = shipped_doc()
        if doc is None:
            raise Problem.at(404, "Model not found", where, "no affordance model given and none shipped")
        return doc
    doc = store.get_doc(MODELS, name)
    if doc is None:
        detail = f"no affordance model {name!r} (train one with POST /affordances/models)"
        raise Problem.at(404, "Model not found", where, detail)
    return doc


def estimator(doc: dict[str, Any]) -> AffordanceModel:
    return _estimators.get_or_build((doc["name"], doc["trained_at"]), lambda: AffordanceModel.from_state(doc["state"]))


def train(
    store: Store,
    name: str,
    memory_ids: list[str],
    labels: dict[str, dict[str, str]],
    kernel: str,
    hand_node: bool,
) -> dict[str, Any]:
    """Fit on the stored memories; labels default to each object's expected class by type."""
    scenes, labs, used, skipped = [], [], [], []
    for i, mid in enumerate(memory_ids):
        if store.header(mid) is None:
            raise Problem.at(404, "Memory not found", f"/memories/{i}", f"no memory {mid!r}")
    for mid, given in labels.items():
        if mid not in memory_ids:
            raise Problem.at(422, "Invalid labels", f"/labels/{mid}", "labels for a memory not in `memories`")
        for obj, cls in given.items():
            if cls not in CLASSES:
                detail = f"{cls!r} is not one of {list(CLASSES)}"
                raise Problem.at(422, "Invalid labels", f"/labels/{mid}/{obj}", detail)
    for mid in memory_ids:
        scene = scene_curves(store.load_memory(mid))
        lab = {**default_labels(scene), **labels.get(mid, {})}
        unknown = sorted(set(labels.get(mid, {})) - set(scene.objects))
        if unknown:
            raise Problem.at(
                422,
                "Invalid labels",
                f"/labels/{mid}/{unknown[0]}",
                f"memory {mid!r} has no object {unknown[0]!r} with geometry (hands are observed)",
            )
        if sum(1 for o in scene.objects if lab.get(o) in CLASSES) < 2:
            skipped.append({"memory": mid, "reason": "fewer than two labelled objects with geometry"})
            continue
        scenes.append(scene)
        labs.append(lab)
        used.append(mid)
    if not scenes:
        raise Problem.at(422, "Nothing to train on", "/memories", "no memory has two labelled objects with geometry")
    try:
        model = AffordanceModel(kernel=kernel, hand_node=hand_node).fit(scenes, labs)
    except ValueError as exc:
        raise Problem.at(422, "Nothing to train on", "/memories", str(exc)) from None
    return model.document(name, used, skipped)


def answer(store: Store, memory_id: str, doc: dict[str, Any]) -> dict[str, Any]:
    """Every object's class and probabilities under the model, with the pair evidence."""
    memory = store.load_memory(memory_id)
    scene = scene_curves(memory)
    if not scene.objects:
        out: dict[str, Any] = {"memory": memory_id, "method": "none", "objects": [], "hands": scene.hands, "pairs": []}
    else:
        out = estimator(doc).predict_scene(scene)
    expected = [o for o in out["objects"] if o["expected"] in CLASSES]
    hits = Counter(o["class"] == o["expected"] for o in expected)
    return {
        **out,
        "model": doc["name"],
        "kernel": doc["kernel"],
        "classes": list(CLASSES),
        "hand_class": HAND,
        "agreement": {"with_expected": hits[True], "scored": len(expected)},
    }
