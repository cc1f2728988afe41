"""ESEC over the store: chains named by reference, models trained, kept and restored.

A chain is named by a memory id (its whole-memory ESEC), by `{memory, action}` (the chain of one
action) or given inline as ESEC JSON (checked by `parsers.spatial.esec.check_esec`). Models are
stored as named documents (`esec_models`): the estimator's own state (`ESECModel.to_state`, which
holds the exemplar chains, so re-uploading or deleting a training memory never changes a trained
model) plus what callers see of the training (examples, counts, time). Every refusal is a problem
pointing into the request body (`where`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from datetime import UTC, datetime
from types import ModuleType
from typing import TYPE_CHECKING, Any

from memories.store.base import MemoryNotFound, Store
from parsers.spatial.esec import InvalidChain, check_esec
from service import model_owners
from service.problems import Problem

if TYPE_CHECKING:
    from parsers.spatial.recognition import ESECModel

MODELS = "esec_models"
Ref = str | dict[str, Any]
#: what callers see of a stored model (not its exemplar chains)
SUMMARY_KEYS = (
    "name",
    "epsilon",
    "epsilon_min",
    "epsilon_robust",
    "rule",
    "percentile",
    "epsilon_figures",
    "similarity",
    "blocks",
    "classes",
    "counts",
    "skipped",
    "trained_at",
)


def named_memories(doc: dict[str, Any]) -> list[str]:
    """Every memory a stored model names: its examples and the examples it skipped."""
    return [e["memory"] for e in [*doc.get("examples", []), *doc.get("skipped", [])]]


model_owners.register(MODELS, named_memories)


def recognition() -> ModuleType:
    """`parsers.spatial.recognition`, imported on first use: scikit-learn (about a second) then
    loads when a model is trained or used, not when the service starts."""
    from parsers.spatial import recognition as module

    return module


def ref_parts(ref: Ref) -> tuple[str, str | None, str]:
    """(memory id, action, pointer suffix of the memory id) of a stored-chain reference."""
    if isinstance(ref, str):
        return ref, None, ""
    return ref["memory"], ref.get("action"), "/memory"


def echo(ref: Ref) -> dict[str, Any]:
    memory_id, action, _ = ref_parts(ref)
    return {"memory": memory_id, "action": action}


def find_chain(store: Store, ref: Ref, where: str) -> tuple[dict[str, Any] | None, str]:
    """(the stored ESEC a reference names, "") or (None, why it has none); a 404/422 problem
    for a reference to a memory or action that does not exist."""
    memory_id, action, suffix = ref_parts(ref)
    try:  # of one revision; a delete between the two reads is a 404, not a "no ESEC"
        head, chains = store.consistent(memory_id, lambda: (store.header(memory_id), store.items(memory_id, "esec")))
    except MemoryNotFound:
        raise Problem.at(404, "Memory not found", where + suffix, f"no memory {memory_id!r}") from None
    for item in chains:
        if item.get("action") == action:
            return item["esec"], ""
    if action is not None and action not in {a["id"] for a in store.items(memory_id, "actions")}:
        raise Problem.at(422, "Action not found", f"{where}/action", f"memory {memory_id!r} has no action {action!r}")
    if not any(head["counts"].get(k) for k in ("geometry_samples", "contacts", "events")):
        return None, f"memory {memory_id!r} has no geometry (upload it with POST /memories/{memory_id}/geometry)"
    scope = f"action {action!r} of memory {memory_id!r}" if action else f"memory {memory_id!r}"
    return None, f"no hand and main object found in {scope}"


def stored_chain(store: Store, ref: Ref, where: str) -> dict[str, Any]:
    """The stored ESEC a reference names, or a 404/422 problem naming the memory."""
    chain, reason = find_chain(store, ref, where)
    if chain is None:
        title = "Memory has no geometry" if "no geometry" in reason else "No ESEC"
        raise Problem.at(422, title, where + ref_parts(ref)[2], reason)
    return chain


#: columns of one chain compared unless the caller says (the routes pass `Settings.max_esec_columns`)
MAX_COLUMNS = 2000


def check_columns(chain: dict[str, Any], where: str, limit: int) -> dict[str, Any]:
    """Similarity is quadratic in the columns of the chains compared: refuse (422) beyond `limit`."""
    times = chain.get("times")
    if isinstance(times, list) and len(times) > limit:
        detail = f"has {len(times)} columns, more than {limit} (ROBOMEMORY_MAX_ESEC_COLUMNS)"
        raise Problem.at(422, "ESEC too long", where + ("/times" if "rows" in chain else ""), detail)
    return chain


def check_count(refs: Sequence[Any], limit: int, where: str = "/memories") -> None:
    if len(refs) > limit:
        detail = f"names {len(refs)} chains, more than {limit} (ROBOMEMORY_MAX_QUERY_IDS)"
        raise Problem.at(422, "Too many ids", where, detail)


def resolve(store: Store, ref: Ref, where: str, max_columns: int = MAX_COLUMNS) -> dict[str, Any]:
    """Inline ESEC objects as given (checked), stored ones looked up; at most `max_columns`."""
    if isinstance(ref, dict) and "memory" not in ref:
        check_columns(ref, where, max_columns)
        try:
            return check_esec(ref)
        except InvalidChain as exc:
            raise Problem.at(422, "Invalid ESEC", where + exc.pointer, exc.detail) from None
    return check_columns(stored_chain(store, ref, where), where, max_columns)


def resolve_all(store: Store, refs: Sequence[Ref], where: str, max_columns: int = MAX_COLUMNS) -> list[dict[str, Any]]:
    return [resolve(store, r, f"{where}/{i}", max_columns) for i, r in enumerate(refs)]


def model_summary(doc: dict[str, Any]) -> dict[str, Any]:
    return {**{k: doc.get(k) for k in SUMMARY_KEYS}, "visibility": model_owners.visibility_of(doc.get("owner"))}


def training_chains(
    store: Store, examples: list[dict[str, Any]]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[dict[str, Any]]]:
    """(usable examples, their chains, skipped examples with the reason); a 422 pointing at
    `/examples` when no example yields a chain."""
    used, chains, skipped = [], [], []
    for i, example in enumerate(examples):
        chain, reason = find_chain(store, example, f"/examples/{i}")
        if chain is None:
            skipped.append({"index": i, "memory": example["memory"], "action": example.get("action"), "reason": reason})
        else:
            used.append(example)
            chains.append(chain)
    if not chains:
        details = "; ".join(f"{s['memory']}: {s['reason']}" for s in skipped)
        raise Problem.at(422, "No ESEC", "/examples", f"no example yields a chain ({details})")
    return used, chains, skipped


def train(store: Store, name: str, examples: list[dict[str, Any]], **params: Any) -> dict[str, Any]:
    """Fit an `ESECModel(**params)` on the examples' stored chains (`{memory, action, label}`),
    skipping the examples that yield none (listed under `skipped`); the document to store."""
    model = recognition().ESECModel(**params)
    used, chains, skipped = training_chains(store, examples)
    labels = [e["label"] for e in used]
    model.fit(chains, labels)
    return {
        **model.to_state(),
        "name": name,
        "rule": model.epsilon_rule if model.epsilon is None else "given",
        "counts": dict(sorted(Counter(labels).items())),
        "skipped": skipped,
        "trained_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "examples": used,
    }


def load_model(store: Store, name: str, where: str = "/model") -> dict[str, Any]:
    """The stored model, a 404 without one, a 403 for one the caller may not see."""
    doc = model_owners.readable(store, MODELS, name, store.get_doc(MODELS, name), where)
    if doc is None:
        raise Problem.at(404, "Model not found", where, f"no ESEC model {name!r} (train one with POST /esec/models)")
    return doc


def estimator(doc: dict[str, Any]) -> ESECModel:
    """The fitted model a stored document describes, without refitting. Documents stored before
    the estimator kept its labels in its state carry them in their examples."""
    labels = doc.get("labels") or [e["label"] for e in doc["examples"]]
    model: ESECModel = recognition().ESECModel.from_state({**doc, "labels": labels})
    return model


def online_clusters(sim: Any, epsilon: float) -> list[list[int]]:
    clusters: list[list[int]] = recognition().online_clusters(sim, epsilon)
    return clusters


def cluster_labels(model: ESECModel, chains: list[dict[str, Any]], clusters: list[list[int]]) -> list[str]:
    """Each cluster named by the majority of its members' nearest classes."""
    predicted = [str(c) for c in model.predict(chains)]
    return [Counter(predicted[i] for i in c).most_common(1)[0][0] for c in clusters]


def known_label(store: Store, doc: dict[str, Any], ref: Ref) -> tuple[str | None, str | None]:
    """(label, where it came from): a training example's label, else an action type (or, for a
    whole memory, an annotation type) that names a class (case-insensitively: action `Put` ->
    class `put`)."""
    memory_id, action, _ = ref_parts(ref)
    for e in doc["examples"]:
        if e["memory"] == memory_id and e.get("action") == action:
            return e["label"], "model"
    actions = store.items(memory_id, "actions")
    chosen = [a for a in actions if a["id"] == action] if action else actions
    if action is None:  # a whole memory's label may be an annotation (MANIAC: its folder)
        chosen = [*chosen, *store.items(memory_id, "annotations")]
    classes = {c.lower(): c for c in doc["classes"]}
    types = {str(a.get("type", "")).lower() for a in chosen}
    named = [classes[t] for t in types if t in classes]
    return (named[0], "action") if len(named) == 1 else (None, None)
