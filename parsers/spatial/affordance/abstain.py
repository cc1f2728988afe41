"""When an affordance model must not answer: its domain, checked before and after it is asked.

An answer says only what the recording supports. Each model kind has the memory-level checks
of what it needs (`MEMORY_CHECKS`, a registry: the first failing check's reason makes every
object `class: null`), then per object the model's own verdict (probability under its
threshold, features unlike its training data) and `no interaction`:

* `curves` (the path-kernel SVM + CRF; the shipped one trained on continuous 30 fps distance
  curves; a model trained over REST records its memories' sampling and is held to it): a
  key-frame memory (`meta.sampling = "key-frames"`, or samples further apart than
  `MAX_CURVE_STEP` s) has no curves of the kind it learned; a memory without a pair of objects
  with geometry has none at all. Objects whose CRF marginal is under `CURVE_THRESHOLD` are
  null: the kitchen model stores no threshold of its own, and for a calibrated probability
  0.5 is Chow's rule at an abstention costing half a wrong answer (`role_model.ABSTAIN_COST`),
  a cost chosen before any result, not a value tuned on one.
* `roles` (the role model): it reads roles from contacts and hands, so a memory that records no
  contact, or declares no hand (nor arm), is outside it; so is a memory without object positions
  for a model trained with them, a memory outside the training memories' range of `DESCRIPTORS`
  (share of pairs in contact, objects held at once, number of objects), and a memory most of
  whose objects (`NOVEL_SHARE`) are each unlike the training data.
* both: an object that touches nothing and is touched by nothing while the memory records
  contacts has no interaction to read a function from (`no interaction`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from core.model import Memory
from parsers.spatial.affordance.role_model import ABSTAIN_COST

MAX_CURVE_STEP = 0.2  # s: coarser than 5 Hz is not a curve of the 30 fps kind
CURVE_THRESHOLD = 1.0 - ABSTAIN_COST
NOVEL_SHARE = 0.5
NO_INTERACTION = "no interaction: the object touches nothing and nothing touches it"

Check = Callable[[Memory, Mapping[str, Any]], str | None]


def sampling(memory: Memory) -> str:
    """`key-frames` when declared or when the median sample step exceeds `MAX_CURVE_STEP`."""
    meta = memory.header.get("meta") or {}
    if meta.get("sampling") == "key-frames":
        return "key-frames"
    steps = [np.diff(np.asarray(g.t, float)) for g in memory.geometry if len(g.t) > 1]
    steps = [s for s in steps if s.size]
    if steps and float(np.median(np.concatenate(steps))) > MAX_CURVE_STEP:
        return "key-frames"
    return "continuous"


def _key_frames(memory: Memory, seen: Mapping[str, Any]) -> str | None:
    """A curve model reads curves sampled as its training memories were (`trained_on`:
    continuous, key-frames or mixed; the shipped kitchen model: continuous 30 fps)."""
    trained_on, here = str(seen.get("trained_on") or "continuous"), sampling(memory)
    if trained_on == "mixed" or here == trained_on:
        return None
    if here == "key-frames":
        return (
            "key-frame sampling: this model reads continuous distance curves (trained at 30 fps); "
            "a key-frame memory has no such curves — ask a role model (the default) instead"
        )
    return "continuous sampling: this model was trained on key-frame curves, which these are not"


def _no_curves(memory: Memory, seen: Mapping[str, Any]) -> str | None:
    return None if seen.get("curves") else "no pair of objects with geometry: no distance curve to read"


def _no_contacts(memory: Memory, seen: Mapping[str, Any]) -> str | None:
    if not seen.get("contacts"):
        return "the memory records no contacts: the role model reads what touches what"
    return None


def _no_hand(memory: Memory, seen: Mapping[str, Any]) -> str | None:
    return None if seen.get("agents") else "no hand (or arm) declared: who holds what cannot be read"


def _no_positions(memory: Memory, seen: Mapping[str, Any]) -> str | None:
    if seen.get("needs_positions") and not seen.get("positions"):
        return (
            "no object positions: the model was trained on contacts with positions (travel, hand distance, "
            "height); without them its features are not the ones it learned"
        )
    return None


def _unlike(memory: Memory, seen: Mapping[str, Any]) -> str | None:
    return seen.get("unlike")


def _novel(memory: Memory, seen: Mapping[str, Any]) -> str | None:
    novel, total = int(seen.get("novel", 0)), int(seen.get("answerable", 0))
    if total and novel / total > NOVEL_SHARE:
        return f"the memory is unlike the training data: {novel} of {total} objects have features unlike any trained on"
    return None


MEMORY_CHECKS: dict[str, tuple[Check, ...]] = {
    "curves": (_key_frames, _no_curves),
    "roles": (_no_contacts, _no_hand, _no_positions, _unlike, _novel),
}


def domain_reason(kind: str, memory: Memory, seen: Mapping[str, Any]) -> str | None:
    """The first reason the memory is outside a model kind's domain, or None."""
    for check in MEMORY_CHECKS[kind]:
        reason = check(memory, seen)
        if reason:
            return reason
    return None


def curve_reason(probability: float, threshold: float = CURVE_THRESHOLD) -> str | None:
    if probability < threshold:
        return f"probability {probability:.2f} below the threshold {threshold:.2f}"
    return None
