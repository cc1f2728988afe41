"""One memory's affordance answer under a fitted model of either kind, abstentions included.

Every object gets `class` (one of `CLASSES`, or None), `probability` (the calibrated
probability of the most probable class; None when the model was not asked because the memory
is outside its domain), `probabilities`, `reason` (why `class` is None, else None) and
`expected` (the class its kind settles, `classes.kind_class`). `ANSWERS` maps a model kind to
the function that answers with it (`abstain` says when not to).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from core.model import Memory
from parsers.spatial.affordance import abstain
from parsers.spatial.affordance.classes import CLASSES, kind_class
from parsers.spatial.affordance.model import AffordanceModel, scene_curves
from parsers.spatial.affordance.role_model import RoleModel
from parsers.spatial.affordance.roles import scene_roles


def _null(oid: str, type_name: str | None, reason: str) -> dict[str, Any]:
    return {
        "id": oid,
        "type": type_name,
        "class": None,
        "probability": None,
        "probabilities": {},
        "reason": reason,
        "expected": kind_class(type_name),
    }


def role_answer(model: RoleModel, memory: Memory, trained_on: str | None = None) -> dict[str, Any]:
    scene = scene_roles(memory)
    verdicts = model.verdicts(scene.features) if scene.objects else []
    answerable = [k for k, o in enumerate(scene.objects) if scene.interactions.get(o, 0) > 0]
    seen = {
        "contacts": scene.contacts,
        "agents": bool(scene.agents),
        "positions": scene.positions,
        "needs_positions": model.positions,
        "unlike": model.unlike(scene.descriptors),
        "novel": sum(verdicts[k].novelty > model.novelty_threshold_ for k in answerable),
        "answerable": len(answerable),
    }
    domain = abstain.domain_reason("roles", memory, seen)
    objects = []
    for k, o in enumerate(scene.objects):
        t = scene.types.get(o)
        if domain:
            objects.append(_null(o, t, domain))
            continue
        if scene.interactions.get(o, 0) == 0:
            objects.append(_null(o, t, abstain.NO_INTERACTION))
            continue
        v = verdicts[k]
        objects.append(
            {
                "id": o,
                "type": t,
                "class": v.cls,
                "probability": v.probability,
                "probabilities": v.probabilities,
                "reason": v.reason,
                "expected": kind_class(t),
                "novelty": v.novelty,
            }
        )
    return {
        "memory": memory.id,
        "method": "role features, calibrated random forest",
        "sampling": abstain.sampling(memory),
        "domain": {"in_domain": domain is None, "reason": domain},
        "threshold": model.threshold_,
        "objects": objects,
        "hands": scene.hands,
        "pairs": [],
    }


def curve_answer(model: AffordanceModel, memory: Memory, trained_on: str | None = None) -> dict[str, Any]:
    """`trained_on`: the sampling of the model's training memories (default continuous)."""
    scene = scene_curves(memory)
    seen = {"curves": bool(scene.objects) and bool(scene.object_pairs()), "trained_on": trained_on}
    domain = abstain.domain_reason("curves", memory, seen)
    base: dict[str, Any] = {
        "memory": memory.id,
        "sampling": abstain.sampling(memory),
        "domain": {"in_domain": domain is None, "reason": domain},
        "threshold": abstain.CURVE_THRESHOLD,
        "hands": scene.hands,
    }
    if domain:
        objects = [_null(o, scene.types.get(o), domain) for o in scene.objects]
        return {**base, "method": "none", "objects": objects, "pairs": []}
    out = model.predict_scene(scene)
    touched = _touched(memory)
    for o in out["objects"]:
        best = max(CLASSES, key=lambda c: o["probabilities"][c])
        o["probability"] = o["probabilities"][best]
        o["expected"] = kind_class(o["type"])
        o["reason"] = abstain.NO_INTERACTION if touched is not None and o["id"] not in touched else None
        o["reason"] = o["reason"] or abstain.curve_reason(o["probability"])
        o["class"] = None if o["reason"] else best
    return {**out, **base}


def _touched(memory: Memory) -> set[str] | None:
    """Objects in some contact (parts as their objects), or None when none is recorded."""
    from parsers.spatial.contact_scene import memory_contacts
    from parsers.spatial.timeline import part_aliases
    from parsers.spatial.touching import alias_contacts

    contacts = alias_contacts(memory_contacts(memory), part_aliases(memory.items("objects")))
    return {o for c in contacts for o in c["objects"]} if contacts else None


ANSWERS: dict[str, Callable[[Any, Memory, str | None], dict[str, Any]]] = {"roles": role_answer, "curves": curve_answer}
