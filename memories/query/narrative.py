"""Selecting narrative items (events, actions, situations, motions, activities) of a memory.

One function serves the REST listings and the JSON query language, so both filter the same
way: `type` is an ontology class (any case; its subclasses match too; a type the TBox does not
know matches exactly, on the item's `type` or the log's own `original_type`), `object` an
object id or type, `task` / `goal` the log's task context and goal (exact, any case, or a glob
`PICK*`), `during` the *holds during* semantics (containment: the item covers the window) and
`occurs` the *occurs during* semantics (closed intersection), both from `parsers.allen`.
Actions are answered one per physical task (`memories.query.levels`: a task and the same-class
task it consists of are one, answered by the outermost level, found through any level);
`nested="all"` lists every level.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

from memories.query import glob, levels
from memories.store.base import Store
from ontology.loader import canonical_class, is_a, known_class, subclasses, superclasses
from parsers.allen import holds_during, occurs_during

#: what a user asks for -> the store kinds that hold it (asserted first, then derived).
SOURCES: dict[str, tuple[str, ...]] = {
    "events": ("events",),
    "actions": ("actions",),
    "situations": ("situations",),
    "motions": ("motions", "derived_motions"),
    "activities": ("activities",),
    "reasoning": ("reasoning",),
    "annotations": ("annotations",),
}


@dataclass(frozen=True)
class Selection:
    type: str | None = None
    status: str | None = None
    object: str | None = None
    during: tuple[float, float] | None = None  # holds during: item covers the window
    occurs: tuple[float, float] | None = None  # occurs during: closed intersection
    task: str | None = None  # task context: exact (any case) or a glob
    goal: str | None = None
    nested: str | None = None  # "all": every level of a task, not each task once (`levels`)


def type_closure(type_name: str) -> set[str]:
    """The class (spelled as the TBox spells it, whatever the case asked) and all its subclasses."""
    canonical = canonical_class(type_name)
    return {type_name, canonical, *subclasses(canonical)}


def role_closure(role: str) -> set[str]:
    """Role names (case-folded) that play `role`: the role class and its subclasses, any case,
    so KnowRob's `objectActedOn` answers to the documented `ObjectActedOn`."""
    return {r.casefold() for r in type_closure(role)}


def plays(participant: dict[str, Any], roles: set[str]) -> bool:
    """Whether a participant's role is one of `roles` (from `role_closure`)."""
    return str(participant.get("role") or "").casefold() in roles


def text_matches(value: Any, pattern: str) -> bool:
    """A task or goal against a filter: equal ignoring case, or a glob (`*`, `?`, `[…]`, matched
    in linear time by `memories.query.glob`)."""
    if value is None:
        return False
    text, pattern = str(value).casefold(), pattern.casefold()
    return glob.matches(text, pattern) if any(c in pattern for c in "*?[") else text == pattern


#: members that name objects; an annotation's `source` is its annotator, an agent (`AGENTS`).
OBJECT_MEMBERS = ("part_moved", "fluid", "source", "target")
AGENTS: dict[str, tuple[str, ...]] = {"annotations": ("source",)}


def object_ids(item: dict[str, Any], kind: str | None = None) -> list[str]:
    """Ids of the objects an item of `kind` involves."""
    ids: list[str] = list(item.get("objects") or [])
    ids += [p["object"] for p in item.get("participants") or []]
    ids += [item[k] for k in OBJECT_MEMBERS if item.get(k) and k not in AGENTS.get(kind or "", ())]
    return list(dict.fromkeys(ids))


def interval(item: dict[str, Any]) -> tuple[float, float | None]:
    if "time" in item and "start" not in item:
        return item["time"], item["time"]
    return item["start"], item.get("end")


def matches_object(
    item: dict[str, Any], wanted: str, objects: dict[str, dict[str, Any]], kind: str | None = None
) -> bool:
    """`wanted` is one of the item's object ids, or a class one of its objects is an instance of.

    Class tests go through `ontology.loader.is_a`, so an object typed with a name the TBox
    does not define is judged by its head noun (`DrinkingMug` matches `object=Cup`) and the
    v1 flags count (`supporting_surface` matches `object=SupportingSurface`).
    """
    ids = object_ids(item, kind)
    if wanted in ids:
        return True
    return any(_object_is_a(objects.get(i, {}), wanted) for i in ids)


#: v1 object flags and the class each asserts (as in `parsers.force.kinds`).
FLAG_CLASSES: dict[str, str] = {"supporting_surface": "SupportingSurface", "container": "Container"}


def _object_is_a(obj: dict[str, Any], cls: str) -> bool:
    if not obj:
        return False
    if any(obj.get(flag) and is_a(flagged, cls) for flag, flagged in FLAG_CLASSES.items()):
        return True
    return is_a(obj.get("type"), cls)


def row(kind: str, item: dict[str, Any], objects: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The listing shape: id, type, start/end (time for events), objects with types, rest."""
    out = dict(item)
    out["kind"] = kind
    out["objects"] = [{"id": i, "type": objects.get(i, {}).get("type")} for i in object_ids(item, kind)]
    agents = [item[k] for k in AGENTS.get(kind, ()) if item.get(k)]
    if agents:
        out["agents"] = [{"id": a, "role": "annotator"} for a in agents]
    if "time" not in item:
        out.setdefault("end", None)
    return out


def type_matches(item: dict[str, Any], types: set[str], name: str) -> bool:
    """The item's class is in `types`, or the log's own type is the (non-TBox) name asked for."""
    return item.get("type") in types or item.get("original_type") == name


def _keep(
    item: dict[str, Any], sel: Selection, types: set[str] | None, objects: dict[str, dict[str, Any]], kind: str
) -> bool:
    if types is not None and sel.type is not None and not type_matches(item, types, sel.type):
        return False
    if sel.status is not None and item.get("status") != sel.status:
        return False
    if sel.task is not None and not text_matches(item.get("task"), sel.task):
        return False
    if sel.goal is not None and not text_matches(item.get("goal"), sel.goal):
        return False
    if sel.object is not None and not matches_object(item, sel.object, objects, kind):
        return False
    iv = interval(item)
    if sel.during is not None and not holds_during(iv, sel.during):
        return False
    return not (sel.occurs is not None and not occurs_during(iv, sel.occurs))


class UnknownName(LookupError):
    """A type (or role) neither the ontology nor the memory knows: a typo answers 422 with the
    closest known names (`PutDown` -> `PuttingDown`), not a silent 0 rows."""

    def __init__(self, what: str, name: str, suggestions: list[str]):
        hint = f"; did you mean {' or '.join(suggestions)}?" if suggestions else ""
        super().__init__(f"unknown {what} {name!r}: neither the ontology nor the memory has it{hint}")
        self.what, self.name, self.suggestions = what, name, suggestions


def check_name(what: str, name: str, present: set[str], kind: str | None = None) -> None:
    """Raise UnknownName unless `name` is an ontology class (any case) or one of the names
    `present` (any case). The suggestions come from `present` and the TBox's classes (only
    those below `kind` when given, e.g. `Role` for a role)."""
    if known_class(canonical_class(name)) or name.casefold() in {p.casefold() for p in present}:
        return
    from difflib import get_close_matches

    classes = {c for c in superclasses() if kind is None or is_a(c, kind)}
    pool = sorted(present | classes)
    close = get_close_matches(name, pool, n=3, cutoff=0.6)
    lowered = [c for c in pool if c.lower() == name.lower()]
    raise UnknownName(what, name, list(dict.fromkeys(lowered + close))[:3])


def roles_in(items: Iterable[dict[str, Any]]) -> set[str]:
    """The participant roles the items name."""
    return {str(p["role"]) for it in items for p in it.get("participants") or [] if p.get("role")}


def kept(
    store: Store, memory_id: str, what: str, sel: Selection = Selection(), actions: levels.View | None = None
) -> tuple[list, dict]:
    """((kind, item) of `what` matching `sel` in time order, the memory's objects by id): what
    `select` lists, before the listing rows are built (a page builds only its own), all of one
    version (`Store.consistent`). A type neither the ontology nor the memory knows raises
    `UnknownName`."""
    return store.consistent(memory_id, lambda: _kept(store, memory_id, what, sel, actions))


def _kept(store: Store, memory_id: str, what: str, sel: Selection, actions: levels.View | None) -> tuple[list, dict]:
    objects = {o["id"]: o for o in store.items(memory_id, "objects")}
    types = type_closure(sel.type) if sel.type else None
    # a name the TBox lacks may be a log's own class (`BaseMovement`): matched in Python on
    # `original_type` too, so the store is not asked to filter by type
    stored_types = types if sel.type and known_class(canonical_class(sel.type)) else None
    bounds = sel.occurs or sel.during
    found: list[tuple[str, dict[str, Any]]] = []
    for kind in SOURCES[what]:
        if kind == "actions":
            view = actions if actions is not None else levels.View(_recorded(store, memory_id, stored_types))
            found += [(kind, it) for it in _actions(view, sel, types, objects)]
            continue
        items = store.items(
            memory_id,
            kind,
            types=stored_types,
            t_min=None if bounds is None else bounds[0],
            t_max=None if bounds is None else bounds[1],
        )
        found += [(kind, it) for it in items if _keep(it, sel, types, objects, kind)]
    if sel.type and not found:  # only an empty answer pays for the check
        present = {
            t
            for kind in SOURCES[what]
            for it in store.items(memory_id, kind)
            for t in (it.get("type"), it.get("original_type"))
            if t
        }
        check_name("type", sel.type, present)
    found.sort(key=lambda ki: (interval(ki[1])[0], ki[1].get("id") or ""))
    return found, objects


def _recorded(store: Store, memory_id: str, types: set[str] | None) -> list[dict[str, Any]]:
    """The actions a selection needs to know each task's levels: all of them, or with a type
    the store can filter on, the actions of those types and the plan constructs above each up
    to the nearest task (a level's task is of its own class, reached through constructs only)."""
    if types is None:
        return store.items(memory_id, "actions")
    known = {a["id"]: a for a in store.items(memory_id, "actions", types=types)}
    above = {a.get("parent") for a in known.values()} - known.keys() - {None}
    while above:
        got = store.items(memory_id, "actions", ids=sorted(above))
        known.update((a["id"], a) for a in got)
        above = {a.get("parent") for a in got if levels.is_structure(a)} - known.keys() - {None}
    return list(known.values())


def _actions(
    view: levels.View, sel: Selection, types: set[str] | None, objects: dict[str, dict[str, Any]]
) -> list[dict[str, Any]]:
    """The actions matching `sel`, each task once (`levels.answering`: found when any of its
    levels matches, its status being the answer's own), or every level (`nested="all"`)."""
    if sel.nested == levels.ALL:
        return [it for it in view.every_level if _keep(it, sel, types, objects, "actions")]
    by_id = view.by_id
    loose = replace(sel, status=None)
    out = []
    for it in view.answered:
        if sel.status is not None and it.get("status") != sel.status:
            continue
        candidates = [it, *(by_id[lv["id"]] for lv in it.get("levels", ())[1:])]
        if any(_keep(c, loose, types, objects, "actions") for c in candidates):
            out.append(it)
    return out


def select(
    store: Store, memory_id: str, what: str, sel: Selection = Selection(), actions: levels.View | None = None
) -> list[dict[str, Any]]:
    """Items of `what` in memory `memory_id` matching `sel`, as listing rows in time order;
    `actions`: the memory's actions when the caller has read them all already (this revision's)."""
    found, objects = kept(store, memory_id, what, sel, actions)
    return [row(kind, it, objects) for kind, it in found]


def page_of(found: list, objects: dict[str, dict[str, Any]], offset: int, limit: int) -> dict[str, Any]:
    """One page of `kept` items as listing rows; only the page's rows are built."""
    rows = [row(kind, it, objects) for kind, it in found[offset : offset + limit]]
    return {"items": rows, "total": len(found), "offset": offset, "limit": limit}


def failure_is_a(failure: dict[str, Any], type_name: str) -> bool:
    """Whether a failure is of class `type_name`: its type, or any of the `types` the log
    gave it (a failure typed `ObjectNotFound` and `CRAMFailure` matches both), subclasses
    included when the TBox knows the class."""
    names = [failure["type"], *(failure.get("types") or ())]
    return any(is_a(n, type_name) for n in names)


def failures(store: Store, memory_id: str, type_name: str | None = None) -> list[dict[str, Any]]:
    """Every failure of the memory's actions: {id, type, action, action_type, time, handler}.
    A failure of a nested level of a task is the task's (`levels`): `action` is the answering
    level, `raised_by` the construct or level that recorded it."""
    out = []
    for action in levels.answering(store.items(memory_id, "actions")):
        for f in action.get("failures") or []:
            if type_name is None or failure_is_a(f, type_name):
                out.append(
                    {
                        "id": f["id"],
                        "type": f["type"],
                        "action": action["id"],
                        "action_type": action["type"],
                        "task": action.get("task"),
                        "time": f["time"],
                        "handler": f.get("handler"),
                        "label": f.get("label"),
                        **({"raised_by": f["raised_by"]} if f.get("raised_by") else {}),
                    }
                )
    out.sort(key=lambda f: (f["time"], f["id"]))
    return out


def page(rows: Iterable[dict[str, Any]], offset: int, limit: int) -> dict[str, Any]:
    rows = list(rows)
    return {"items": rows[offset : offset + limit], "total": len(rows), "offset": offset, "limit": limit}
