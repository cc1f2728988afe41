"""Affordance models against the store: training from labelled memories, stored model state,
the shipped default model, and per-memory answers (what `routes/affordances.py` serves).

A stored model is a named document (`affordance_models`) with the estimator's plain-JSON state
(`AffordanceModel.to_state()`: chosen parameters and the training curves) plus what callers
see. Fitted estimators are rebuilt from that state once per process and stored version
(`KeyedCache`), so answering a memory costs its own curves and the CRF only. A document's `kind`
says which estimator it holds (`ESTIMATORS`): `curves` (the path-kernel SVM + CRF, the default
for documents without one) or `roles` (the role model). Without `model`, the shipped `maniac`
role model answers (trained on the real MANIAC training split by
`python -m service.affordance_training`); the shipped `kitchen` curve model (generated kitchen
scenes, `python -m parsers.spatial.affordance.train`) answers by name. Either abstains where
its evidence ends (`parsers.spatial.affordance.abstain`): `class: null` with a `reason`.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from memories.store.base import Store
from parsers.spatial.affordance.abstain import sampling
from parsers.spatial.affordance.answer import ANSWERS
from parsers.spatial.affordance.classes import CLASSES, HAND
from parsers.spatial.affordance.model import AffordanceModel, default_labels, scene_curves
from parsers.spatial.affordance.role_model import RoleModel, memory_rows, training_rows
from parsers.spatial.affordance.roles import scene_roles
from service import model_owners
from service.problems import Problem
from service.state import KeyedCache

MODELS = "affordance_models"
DEFAULT_MODEL = "maniac"
MODEL_DIR = Path(__file__).resolve().parents[1] / "parsers" / "spatial" / "models"
#: shipped models by name: the default trained on real demonstrations, the generated-scene one
SHIPPED = {"maniac": MODEL_DIR / "affordance_maniac.json", "kitchen": MODEL_DIR / "affordance_kitchen.json"}
ESTIMATORS: dict[str, Callable[[dict[str, Any]], Any]] = {
    "curves": AffordanceModel.from_state,
    "roles": RoleModel.from_state,
}
_estimators = KeyedCache(8)


def named_memories(doc: dict[str, Any]) -> list[str]:
    """Every memory a stored model names: those it was trained on and those it skipped."""
    return [*doc.get("memories", []), *(s["memory"] for s in doc.get("skipped", []))]


model_owners.register(MODELS, named_memories)


def kind(doc: dict[str, Any]) -> str:
    return str(doc.get("kind") or "curves")


def summary(doc: dict[str, Any]) -> dict[str, Any]:
    keys = (
        "name",
        "kernel",
        "hand_node",
        "pair_classes",
        "counts",
        "cv_score",
        "memories",
        "skipped",
        "trained_at",
        "sampling",
        "threshold",
        "novelty_threshold",
        "cross_validated",
        "data",
    )
    extra = ("sampling", "threshold", "novelty_threshold", "cross_validated", "data")
    return {
        "kind": kind(doc),
        **{k: doc.get(k) for k in keys if k not in extra or k in doc},
        "visibility": model_owners.visibility_of(doc.get("owner")),
    }


def shipped_doc(name: str = DEFAULT_MODEL) -> dict[str, Any] | None:
    path = SHIPPED.get(name)
    return json.loads(path.read_text()) if path is not None and path.is_file() else None


def load(store: Store, name: str | None, where: str = "/query/model") -> dict[str, Any]:
    """The named model: a stored one the caller may see (a 403 for one it may not), else the
    shipped one of that name (`maniac` for None); a 404 without either."""
    name = DEFAULT_MODEL if name is None else name
    stored = model_owners.readable(store, MODELS, name, store.get_doc(MODELS, name), where)
    if stored is None and name in SHIPPED:
        doc = shipped_doc(name)
        if doc is None:
            raise Problem.at(404, "Model not found", where, f"the shipped model {name!r} is not installed")
        return doc
    doc = stored
    if doc is None:
        detail = f"no affordance model {name!r} (train one with POST /affordances/models)"
        raise Problem.at(404, "Model not found", where, detail)
    return doc


def estimator(doc: dict[str, Any]) -> Any:
    return _estimators.get_or_build((doc["name"], doc["trained_at"]), lambda: ESTIMATORS[kind(doc)](doc["state"]))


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
    if kernel == "roles":
        return train_roles(store, name, used, [dict(labels.get(m, {})) for m in used], skipped)
    try:
        model = AffordanceModel(kernel=kernel, hand_node=hand_node).fit(scenes, labs)
    except ValueError as exc:
        raise Problem.at(422, "Nothing to train on", "/memories", str(exc)) from None
    kinds = {sampling(store.load_memory(mid)) for mid in used}
    return {**model.document(name, used, skipped), "sampling": kinds.pop() if len(kinds) == 1 else "mixed"}


def train_roles(
    store: Store, name: str, memory_ids: list[str], labels: list[dict[str, str | None]], skipped: list[dict[str, Any]]
) -> dict[str, Any]:
    """A role model (`kernel: "roles"`) on the memories' role features, folds by memory."""
    scenes = [scene_roles(store.load_memory(mid)) for mid in memory_ids]
    x, y, groups, _ = training_rows(scenes, labels)
    try:
        rows = np.array(list(memory_rows(scenes).values()))
        model = RoleModel(positions=all(s.positions for s in scenes)).fit(x, y, groups, rows)
    except ValueError as exc:
        raise Problem.at(422, "Nothing to train on", "/memories", str(exc)) from None
    from datetime import UTC, datetime

    return {
        "name": name,
        "kind": "roles",
        **model.describe(),
        "memories": sorted(set(groups)),
        "skipped": skipped,
        "trained_at": datetime.now(UTC).isoformat(timespec="microseconds"),
        "state": model.to_state(),
    }


def answer(store: Store, memory_id: str, doc: dict[str, Any]) -> dict[str, Any]:
    """Every object's class (or None with a reason) and probabilities under the model."""
    memory = store.load_memory(memory_id)
    out = ANSWERS[kind(doc)](estimator(doc), memory, doc.get("sampling"))
    expected = [o for o in out["objects"] if o["expected"] in CLASSES]
    hits = Counter(o["class"] == o["expected"] for o in expected)
    return {
        **out,
        "model": doc["name"],
        "kind": kind(doc),
        "kernel": doc["kernel"],
        "classes": list(CLASSES),
        "hand_class": HAND,
        "abstained": sum(o["class"] is None for o in out["objects"]),
        "agreement": {
            "with_expected": hits[True],
            "scored": len(expected),
            "abstained": sum(o["class"] is None for o in expected),
        },
    }
