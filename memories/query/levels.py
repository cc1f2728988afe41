"""One physical task described at several levels of the action tree, answered once.

A CRAM log describes one task at several levels: a KnowRob `PuttingDownAnObject` holding the
CRAM `PUTDOWN` task, a `CRAMPerceive` (GOAL-PERCEIVE-OBJECT) holding the `UIMAPerception` it
ran through a PERFORM-ACTION-DESIGNATOR, the plan function `SEE-OBJECT` holding its
`REPLACEABLE-FUNCTION-SEE-OBJECT`. Every level is classified alike, so a query by class would
count the task once per level. The rule (the same for every source of actions):

* An action is a *level* of the task it is nested in when both are tasks (their `type` a task
  class of the TBox) of the **same class** and it is what that task directly consists of: its
  sub-action, or reached from it through plan constructs only (`PLAN_CONSTRUCTS`: failure
  handling, designator binding, goal achievement, performing through a process module; the
  structure that carries a task out, never a task). A level of a level is a level: the levels of
  one task form a chain (or, for a task whose construct retried it, a small tree) under one
  outermost level.
* The **outermost level answers**: its id, its `start`/`end` and its status are the task's. It
  is the only level the others all lie inside, so "during the put-down" and "at the end of the
  put-down" mean the whole task (retries included), it is unique even when a construct retried
  the inner task, and it is the individual KnowRob names for the task (`PuttingDownAnObject`;
  openEASE's queries ask for it). CRAM's own name for the task is kept: a filter matches the task
  when it matches any of its levels (`task=PUTDOWN`, `type=UIMAPerception`, the object acted on),
  and the answer carries every level in `levels` (outermost first: id, type, original_type,
  task, start, end, status), so the CRAM task's own times are in the row.
* The answer gathers what its levels say: participants of every level, the nested levels'
  failures (each failure still once, its `raised_by` kept, else naming the level that listed
  it), `task`/`goal`/`object_acted_on` from the nearest level stating one when the outermost
  states none. Its status is the outermost level's, except that an outermost level recorded as
  succeeded whose last nested level to end (at equal ends the deepest) failed is `failed`: the
  log recorded the outcome on the inner level only (a CRAMPerceive whose every UIMA attempt
  failed with ObjectNotFound did not perceive).
* `nested=all` lists every level as its own item, as recorded: each nested level marked with
  `nested_in` (the answering level's id), the answering level with its `levels`.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from functools import cache, cached_property
from typing import Any

from memories.importers.action_classes import PLAN_CONSTRUCTS, is_task_class

Action = dict[str, Any]

#: the members of each level an answer lists in `levels`
LEVEL_KEYS = ("id", "type", "original_type", "task", "start", "end", "status")
#: the value of the `nested` filter that lists every level
ALL = "all"


@cache
def _task_class(name: str) -> bool:
    return is_task_class(name)


def is_task(action: Action) -> bool:
    """An action whose class is a task class of the TBox (not a plan construct, not unclassified)."""
    return _task_class(str(action.get("type") or ""))


def is_structure(action: Action) -> bool:
    """A plan construct: structure carrying out a task, seen through when looking for levels."""
    if is_task(action):
        return False
    return (
        action.get("type") in PLAN_CONSTRUCTS
        or action.get("original_type") in PLAN_CONSTRUCTS
        or (action.get("task") in PLAN_CONSTRUCTS)
    )


def _children(actions: Iterable[Action]) -> dict[str, list[Action]]:
    out: dict[str, list[Action]] = defaultdict(list)
    for a in actions:
        if a.get("parent"):
            out[a["parent"]].append(a)
    return out


def nested_in(actions: Sequence[Action]) -> dict[str, str]:
    """Nested level id -> the id of the level it is directly nested in (module docstring)."""
    kids = _children(actions)
    out: dict[str, str] = {}
    for a in actions:
        if not is_task(a):
            continue
        todo, seen = list(kids.get(a["id"], ())), {a["id"]}
        while todo:
            child = todo.pop()
            if child["id"] in seen:
                continue
            seen.add(child["id"])
            if is_structure(child):
                todo += kids.get(child["id"], ())
            elif child.get("type") == a.get("type") and child["id"] not in out:
                out[child["id"]] = a["id"]
    return out


def groups(actions: Sequence[Action]) -> dict[str, list[str]]:
    """Answering (outermost) level id -> the ids of every level of its task, outermost first
    (then by start and id); only tasks with more than one level."""
    up = nested_in(actions)
    by_id = {a["id"]: a for a in actions}

    def root_and_depth(aid: str) -> tuple[str, int]:
        depth, seen = 0, {aid}
        while aid in up and up[aid] not in seen:
            aid = up[aid]
            seen.add(aid)
            depth += 1
        return aid, depth

    members: dict[str, list[tuple[int, float, str]]] = defaultdict(list)
    for aid in up:
        root, depth = root_and_depth(aid)
        members[root].append((depth, float(by_id[aid].get("start") or 0.0), aid))
    return {root: [root] + [m for _, _, m in sorted(ms)] for root, ms in members.items()}


def _summary(level: Action) -> dict[str, Any]:
    return {k: level.get(k) for k in LEVEL_KEYS}


def _status(outer: Action, inner: Sequence[Action]) -> Any:
    """The outermost level's status, unless it says succeeded and the last inner level to end failed."""
    status = outer.get("status")
    if status != "succeeded" or not inner:
        return status
    ranked = enumerate(inner)  # outermost first: at equal ends the deeper (more concrete) level wins
    _, last = max(ranked, key=lambda ia: (ia[1].get("end") is None, ia[1].get("end") or 0.0, ia[0]))
    return "failed" if last.get("status") == "failed" else status


def merged(outer: Action, inner: Sequence[Action]) -> Action:
    """The answer for one task: the outermost level with what its nested levels say (docstring)."""
    item = dict(outer)
    item["levels"] = [_summary(a) for a in (outer, *inner)]
    for key in ("task", "goal", "object_acted_on"):
        if not item.get(key):
            item[key] = next((a[key] for a in inner if a.get(key)), None)
    if item.get("object_acted_on") is None:
        item.pop("object_acted_on", None)
    parts: list[dict[str, Any]] = []
    for a in (outer, *inner):
        for p in a.get("participants") or ():
            if not any(q["object"] == p["object"] and q.get("role") == p.get("role") for q in parts):
                parts.append(p)
    item["participants"] = parts
    raised = [dict(f, raised_by=f.get("raised_by") or a["id"]) for a in inner for f in a.get("failures") or ()]
    failures = list(outer.get("failures") or ()) + raised
    item["failures"] = sorted(failures, key=lambda f: (f.get("time") is None, f.get("time") or 0.0, f.get("id") or ""))
    item["status"] = _status(outer, inner)
    unresolved = [u for a in (outer, *inner) for u in a.get("unresolved") or ()]
    resolved_roles = {p.get("role") for p in parts}
    unresolved = [u for u in unresolved if u.get("role") not in resolved_roles]
    if unresolved:
        item["unresolved"] = unresolved
    else:
        item.pop("unresolved", None)
    return item


def answering(actions: Sequence[Action]) -> list[Action]:
    """The actions as queries answer them: each task once, its nested levels folded into its
    outermost level (`merged`); the order of `actions` is kept."""
    grouped = groups(actions)
    if not grouped:
        return list(actions)
    nested = {m for ms in grouped.values() for m in ms[1:]}
    by_id = {a["id"]: a for a in actions}
    out = []
    for a in actions:
        if a["id"] in nested:
            continue
        ms = grouped.get(a["id"])
        out.append(merged(a, [by_id[m] for m in ms[1:]]) if ms else a)
    return out


def annotated(actions: Sequence[Action]) -> list[Action]:
    """Every level as recorded (`nested=all`): nested levels marked `nested_in`, answering ones
    with their `levels`."""
    grouped = groups(actions)
    if not grouped:
        return list(actions)
    by_id = {a["id"]: a for a in actions}
    root_of = {m: root for root, ms in grouped.items() for m in ms[1:]}
    out = []
    for a in actions:
        if a["id"] in root_of:
            a = {**a, "nested_in": root_of[a["id"]]}
        elif a["id"] in grouped:
            a = {**a, "levels": [_summary(by_id[m]) for m in grouped[a["id"]]]}
        out.append(a)
    return out


def answering_level(actions: Sequence[Action]) -> dict[str, str]:
    """Action id -> the id of the level that answers for it (only nested levels are listed)."""
    return {m: root for root, ms in groups(actions).items() for m in ms[1:]}


class View:
    """A memory's actions as recorded, as answered (each task once) and with every level marked,
    each computed once: a query context keeps one per memory revision."""

    def __init__(self, recorded: Iterable[Action]):
        self.recorded = list(recorded)

    @cached_property
    def answered(self) -> list[Action]:
        return answering(self.recorded)

    @cached_property
    def every_level(self) -> list[Action]:
        return annotated(self.recorded)

    @cached_property
    def by_id(self) -> dict[str, Action]:
        return {a["id"]: a for a in self.recorded}

    @cached_property
    def levels_of(self) -> dict[str, list[str]]:
        """Answering level id -> every level of its task (`groups`)."""
        return groups(self.recorded)
