"""A NEEM's `annotations` collection: labels and comments of entities, not annotations of the episode.

KnowRob 2 keeps annotation triples apart from the other triples (their values are long and need no
index): one document `{s, p, v}` per `rdfs:label`, `rdfs:comment`, `SOMA:symbol`,
`owl:versionInfo`, … of the ontology's classes and properties and of the NEEM's individuals. They
say what an entity is, nothing about when anything happened, so none becomes an episodic
annotation (a memory page would otherwise report "0 of 3147 annotations matched"). Each is read
as a key of what it names:

* an object or action of the memory whose `iri` is the subject (or, without an `iri`, whose id is
  the subject's local name) gets `label` / `comment` / `symbol` (`PROPERTIES`; the first value of
  each, others kept under `other_labels`);
* a class the memory's objects or actions are typed with gets the same keys in
  `memory.meta.type_labels[<class>]`;
* the rest (the ontology's other classes and properties) is counted, not stored:
  `memory.meta.entity_annotations` says how many documents named what.

Episodic annotations come only from documents that carry their own time (`start` or `time`, a
`type`): an annotation of the episode written as such.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from core.iri import local_name

#: annotation property local name -> the key it becomes on the entity
PROPERTIES: dict[str, str] = {
    "label": "label",
    "prefLabel": "label",
    "comment": "comment",
    "description": "comment",
    "definition": "comment",
    "symbol": "symbol",
}
#: (subject IRI, property local name, text)
Triple = tuple[str, str, str]


def is_triple(doc: Mapping[str, Any]) -> bool:
    """An annotation triple `{s, p, v | o}` with no time of its own."""
    has_value = "v" in doc or "o" in doc
    timed = any(k in doc for k in ("start", "time", "end"))
    return isinstance(doc.get("s"), str) and isinstance(doc.get("p"), str) and has_value and not timed


def is_episodic(doc: Mapping[str, Any]) -> bool:
    """An annotation of the episode: a document with its own time."""
    return not is_triple(doc) and any(k in doc for k in ("start", "time"))


def _text(value: Any) -> str | None:
    """A literal's text: a string, or `{value|@value: …}` as some exporters write it."""
    if isinstance(value, Mapping):
        value = value.get("value", value.get("@value"))
    if value is None:
        return None
    text = str(value).strip()
    return text or None


def triples(docs: Iterable[Mapping[str, Any]]) -> list[Triple]:
    """(subject IRI, property local name, text) of every annotation triple with a value."""
    out = []
    for d in docs:
        text = _text(d.get("v", d.get("o")))
        if text is not None:
            out.append((str(d["s"]), local_name(str(d["p"])), text))
    return out


def _keys(found: list[tuple[str, str]]) -> dict[str, Any]:
    """Property values of one entity as its keys: the first of each, any other under `other_labels`."""
    keys: dict[str, Any] = {}
    extra: dict[str, list[str]] = {}
    for prop, text in found:
        key = PROPERTIES.get(prop)
        if key is not None and key not in keys:
            keys[key] = text
        else:
            extra.setdefault(key or prop, []).append(text)
    if extra:
        keys["other_labels"] = extra
    return keys


def apply(doc: dict[str, Any], docs: list[Mapping[str, Any]]) -> None:
    """Labels and comments of an `annotations` collection's triples onto the items and types of
    a v1 document they name (in place), and what was read in `meta.entity_annotations`. Episodic
    documents (`is_episodic`) are the caller's; documents of neither kind are counted as `unread`."""
    found = triples(d for d in docs if is_triple(d))
    by_subject: dict[str, list[tuple[str, str]]] = {}
    for s, prop, text in found:
        by_subject.setdefault(s, []).append((prop, text))
    by_name: dict[str, list[str]] = {}
    for s in by_subject:
        by_name.setdefault(local_name(s), []).append(s)
    items = [it for kind in ("objects", "actions") for it in doc.get(kind) or []]
    named: set[str] = set()
    for item in items:
        subjects = [item["iri"]] if item.get("iri") in by_subject else []
        if not subjects and not item.get("iri"):
            subjects = by_name.get(str(item.get("id")), [])[:1]
        for s in subjects:
            for key, value in _keys(by_subject[s]).items():
                item.setdefault(key, value)
            named.add(s)
    used = {str(it.get("type")) for it in items}
    types: dict[str, dict[str, Any]] = {}
    for name in sorted(used & set(by_name)):
        subject = by_name[name][0]
        types[name] = _keys(by_subject[subject])
        named.add(subject)
    meta = doc["memory"].setdefault("meta", {})
    if types:
        meta["type_labels"] = types
    episodic = sum(1 for d in docs if is_episodic(d))
    meta["entity_annotations"] = {
        "documents": len(docs),
        "episodic": episodic,
        "unread": len(docs) - episodic - sum(1 for d in docs if is_triple(d)),
        "triples": len(found),
        "entities": len(by_subject),
        "on_items": len(named - {by_name[n][0] for n in types}),
        "on_types": len(types),
        "not_in_memory": len(set(by_subject) - named),
    }
