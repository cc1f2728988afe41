"""The JSON query language: find entities, pick a time on each, look up poses, aggregate.

A query (validated at the REST edge by `service.routes.query`; here a plain dict) is

    {"memory": ID | [ID, ...] (omitted: every memory),
     "find": {WHAT: {FILTER: VALUE, ...}, ...},      # several WHATs: their union
     "at": "start" | "end" | SECONDS | {"offset": -5, "from": "start" | "end"},
     "pose": {"frame": F | "participants": ROLE | "*", "relative_to": R, "interpolation": "linear" | "step"},
     "trajectory": {"frame": F, "relative_to": R, "rate": HZ, "interpolation": ...},
     "aggregate": NAME, "group_by": KEY, "offset": 0, "limit": 1000}

and answers `{"rows": [...], "total": n}` (rows `{memory, entity, kind, type, start, end, time,
pose, ...}`) or, with an aggregate, `{"aggregate", "value", "count"}` / `{"aggregate",
"group_by", "groups": [{"key", "value", "count"}]}`. Narrative filtering is the one
`memories.query.narrative.select` the REST listings use, so both agree on types (ontology
subclasses match), objects and the holds/occurs-during semantics. A row whose pose cannot be
answered keeps `pose: null` and says why in `pose_error`; it is never dropped.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from memories.poses import PoseError, PoseService
from memories.query import levels
from memories.query.narrative import (
    SOURCES,
    Selection,
    UnknownName,
    check_name,
    failures,
    interval,
    matches_object,
    plays,
    role_closure,
    roles_in,
    select,
    text_matches,
    type_closure,
)
from memories.query.relations import RelationSelection, relation_names, select_relations
from memories.store.base import MemoryNotFound, Replaced, Store, read_each, reread
from parsers.allen import holds_during, occurs_during

Row = dict[str, Any]
Window = tuple[float, float]

#: what `find` can ask for: the narrative kinds of `select`, plus objects, failures and relations
NARRATIVE = tuple(SOURCES)
WHATS = (*NARRATIVE, "objects", "failures", "relations")
#: filters `select` applies itself; the others are applied here
SELECTION_FILTERS = ("type", "status", "object", "during", "occurs", "task", "goal", "nested")
DEFAULT_LIMIT = 1000
#: row members kept from the item when present
PASSTHROUGH = (
    "status",
    "parent",
    "action",
    "part_moved",
    "task",
    "goal",
    "original_type",
    "handler",
    "label",
    "frame",
    "source",
    "agents",
    "raised_by",
    "object_acted_on",
    "unresolved",
    "levels",
    "nested_in",
    "calculus",
    "relation",
    "subject",
    "object",
)
#: roles of a relation record's arguments, in `objects` order (a triadic one has two references)
RELATION_ROLES = ("subject", "object", "object")


class QueryError(ValueError):
    """A query that is well-formed but cannot be answered as asked; `pointer` names the member,
    `extra` adds members to the problem (the `suggestions` for an unknown name)."""

    def __init__(self, pointer: str, detail: str, **extra: Any):
        super().__init__(f"{pointer}: {detail}")
        self.pointer = pointer
        self.detail = detail
        self.extra = extra


def _known(what: str, member: str, name: str, present: set[str], kind: str | None = None) -> None:
    """A type or role of a query the TBox and the memory both lack: a 422 at the member with the
    closest known names, not 0 rows (only empty answers pay for this check)."""
    try:
        check_name(member, name, present, kind)
    except UnknownName as exc:
        raise QueryError(f"/find/{what}/{member}", str(exc), suggestions=exc.suggestions) from None


# ------------------------------------------------------------------------------ context
@dataclass
class MemoryContext:
    """What the filters and projections of one memory need, read once per memory."""

    store: Store
    memory_id: str
    head: dict[str, Any]
    poses: Callable[[str], PoseService]
    objects: dict[str, dict[str, Any]] = field(default_factory=dict)
    actions: dict[str, dict[str, Any]] = field(default_factory=dict)
    view: levels.View | None = None
    _service: PoseService | None = None

    def action_view(self) -> levels.View:
        """The actions as recorded and as answered (`memories.query.levels`), made once."""
        if self.view is None:
            self.view = levels.View(self.actions.values())
        return self.view

    @classmethod
    def load(cls, store: Store, memory_id: str, poses: Callable[[str], PoseService]) -> MemoryContext:
        """Header, objects and actions of one revision (`Store.consistent`)."""

        def read() -> MemoryContext:
            head = store.header(memory_id)
            if head is None:
                raise MemoryNotFound(memory_id)
            ctx = cls(store, memory_id, head, poses)
            ctx.objects = {o["id"]: o for o in store.items(memory_id, "objects")}
            ctx.actions = {a["id"]: a for a in store.items(memory_id, "actions")}
            return ctx

        return store.consistent(memory_id, read)

    def pose_service(self) -> PoseService:
        """Asked of `poses` once per memory and query (it may read the header to pick a cached one);
        `Replaced` when it serves another version than the items read (`run` reads again)."""
        if self._service is None:
            service = self.poses(self.memory_id)
            if service.revision != self.head.get("revision"):
                raise Replaced(f"memory {self.memory_id!r} was replaced while it was read")
            self._service = service
        return self._service

    def entity_interval(self, entity_id: str) -> Window | None:
        """[start, end] of any narrative item with this id (an open end: the memory's end)."""
        for kinds in SOURCES.values():
            for kind in kinds:
                found = self.store.items(self.memory_id, kind, ids=[entity_id])
                if found:
                    start, end = interval(found[0])
                    return start, self.head["end"] if end is None else end
        return None


# ------------------------------------------------------------------------------ filters
def parent_of(item: Mapping[str, Any]) -> str | None:
    """The enclosing action: `parent` of actions, `action` of reasoning tasks and failures."""
    return item.get("parent") or item.get("action")


def ancestors(ctx: MemoryContext, item: Mapping[str, Any]) -> Iterable[str]:
    """Enclosing actions from the nearest up (a cycle in the data stops the walk)."""
    seen: set[str] = set()
    node = parent_of(item)
    while node is not None and node not in seen:
        yield node
        seen.add(node)
        node = parent_of(ctx.actions.get(node, {}))


def role_players(item: Mapping[str, Any], role: str, obj: str | None, ctx: MemoryContext) -> list[str]:
    """Objects playing `role` (or a subclass of it, any case) in the item, optionally only `obj` (id or type)."""
    roles = role_closure(role)
    classes = type_closure(obj) if obj else set()
    return [
        p["object"]
        for p in item.get("participants") or []
        if plays(p, roles)
        and (obj is None or p["object"] == obj or ctx.objects.get(p["object"], {}).get("type") in classes)
    ]


def within(item: Mapping[str, Any], window: Window) -> bool:
    """The item lies inside the window, endpoints included (an open end never does)."""
    start, end = interval(item)
    return end is not None and window[0] <= start and end <= window[1]


def part_of(ctx: MemoryContext, obj: Mapping[str, Any], whole: str) -> bool:
    """Whether `obj` is (transitively) one of `whole`'s parts."""
    todo, seen = list(ctx.objects.get(whole, {}).get("parts") or []), set()
    while todo:
        part = todo.pop()
        if part == obj["id"]:
            return True
        if part not in seen:
            seen.add(part)
            todo += ctx.objects.get(part, {}).get("parts") or []
    return False


def sub_of_level(ctx: MemoryContext, item: Mapping[str, Any], task: str, flt: Mapping[str, Any]) -> bool:
    """Whether the item is a sub-item of an inner level of `task` (one task at several levels:
    its answer stands for them all), unless every level is asked for (`nested: "all"`)."""
    if flt.get("nested") == levels.ALL:
        return False
    inner = ctx.action_view().levels_of.get(task, ())[1:]
    return parent_of(item) in inner


def level_ids(item: Mapping[str, Any]) -> list[str]:
    """Ids of the levels a task's answer folds in (`memories.query.levels`): asked by any, found."""
    return [lv["id"] for lv in item.get("levels") or ()]


def _ids(value: str | list[str]) -> set[str]:
    return {value} if isinstance(value, str) else set(value)


Predicate = Callable[[MemoryContext, Mapping[str, Any], Any, Mapping[str, Any]], bool]

#: filter name -> predicate(ctx, item, value, all filters); the SELECTION_FILTERS go to `select`
FILTERS: dict[str, Predicate] = {
    "id": lambda ctx, it, v, f: bool({it.get("id"), *level_ids(it)} & _ids(v)),
    "parent": lambda ctx, it, v, f: parent_of(it) == v or sub_of_level(ctx, it, v, f),
    "descendant_of": lambda ctx, it, v, f: v in ancestors(ctx, it),
    "top_level": lambda ctx, it, v, f: (parent_of(it) is None) == v,
    "role": lambda ctx, it, v, f: bool(role_players(it, v, f.get("object"), ctx)),
    "within": lambda ctx, it, v, f: within(it, v),
    "part_of": lambda ctx, it, v, f: part_of(ctx, it, v),
}


def resolve_window(ctx: MemoryContext, value: Any, pointer: str) -> Window | None:
    """`[a, b]` as is, or an entity id -> that entity's interval."""
    if value is None or not isinstance(value, str):
        return None if value is None else (float(value[0]), float(value[1]))
    found = ctx.entity_interval(value)
    if found is None:
        raise QueryError(pointer, f"memory {ctx.memory_id!r} has no entity {value!r} to take an interval from")
    return found


def resolved_filters(ctx: MemoryContext, what: str, filters: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in filters.items() if v is not None}
    for key in ("during", "occurs", "within"):
        if key in out:
            out[key] = resolve_window(ctx, out[key], f"/find/{what}/{key}")
    return out


# ------------------------------------------------------------------------------ finders
def find_narrative(ctx: MemoryContext, what: str, flt: Mapping[str, Any]) -> list[dict[str, Any]]:
    sel = Selection(*(flt.get(k) for k in SELECTION_FILTERS))
    try:
        items = select(ctx.store, ctx.memory_id, what, sel, ctx.action_view())
    except UnknownName as exc:
        raise QueryError(f"/find/{what}/type", str(exc), suggestions=exc.suggestions) from None
    rows = [it for it in items if _rest(ctx, it, flt)]
    if not rows and flt.get("role"):
        _known(what, "role", flt["role"], roles_in(select(ctx.store, ctx.memory_id, what)), "Role")
    return rows


def find_objects(ctx: MemoryContext, what: str, flt: Mapping[str, Any]) -> list[dict[str, Any]]:
    types = type_closure(flt["type"]) if flt.get("type") else None
    objs = [dict(o, kind="objects") for o in ctx.objects.values() if types is None or o.get("type") in types]
    rows = [o for o in objs if _rest(ctx, o, flt)]
    if not rows and flt.get("type"):
        _known(what, "type", flt["type"], {str(o.get("type")) for o in ctx.objects.values()})
    return rows


def find_failures(ctx: MemoryContext, what: str, flt: Mapping[str, Any]) -> list[dict[str, Any]]:
    rows = [dict(f, kind="failures") for f in failures(ctx.store, ctx.memory_id, flt.get("type"))]
    for key, test in (("during", holds_during), ("occurs", occurs_during)):
        if key in flt:
            rows = [f for f in rows if test((f["time"], f["time"]), flt[key])]
    if "object" in flt:
        rows = [f for f in rows if matches_object(ctx.actions.get(f["action"], {}), flt["object"], ctx.objects)]
    if "action_type" in flt:
        classes = type_closure(flt["action_type"])
        rows = [f for f in rows if f["action_type"] in classes]
    if "task" in flt:  # the failed task's, as its answer states it (any level's)
        rows = [f for f in rows if text_matches(f.get("task"), flt["task"])]
    if "goal" in flt:
        rows = [f for f in rows if text_matches(ctx.actions.get(f["action"], {}).get("goal"), flt["goal"])]
    rows = [f for f in rows if _rest(ctx, f, flt)]
    # failure types come from the logs (CRAM's own classes), not the TBox: only the action's is checked
    if not rows and flt.get("action_type"):
        _known(what, "action_type", flt["action_type"], {str(a.get("type")) for a in ctx.actions.values()})
    return rows


def _rest(ctx: MemoryContext, item: Mapping[str, Any], flt: Mapping[str, Any]) -> bool:
    return all(FILTERS[k](ctx, item, v, flt) for k, v in flt.items() if k in FILTERS)


def find_relations(ctx: MemoryContext, what: str, flt: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Relation intervals of the registry's calculi (`relation` names, symbols or calculi)."""
    wanted = flt.get("relation")
    names = relation_names([wanted] if isinstance(wanted, str) else wanted or [])
    sel = RelationSelection(
        flt.get("subject"), flt.get("object"), names, flt.get("during"), flt.get("occurs"), flt.get("viewpoint")
    )
    try:
        rows = select_relations(ctx.store, ctx.memory_id, sel)
    except PoseError as exc:
        raise QueryError(f"/find/{what}/viewpoint", str(exc)) from None
    return [dict(r, type=f"{r.get('calculus')}.{r['relation']}") for r in rows if _rest(ctx, r, flt)]


FINDERS: dict[str, Callable[[MemoryContext, str, Mapping[str, Any]], list[dict[str, Any]]]] = {
    **{w: find_narrative for w in NARRATIVE},
    "objects": find_objects,
    "failures": find_failures,
    "relations": find_relations,
}


# ------------------------------------------------------------------------------ rows
def entity_row(ctx: MemoryContext, what: str, item: Mapping[str, Any], flt: Mapping[str, Any]) -> Row:
    """The answer shape of one found item, whatever its kind."""
    if what == "objects":
        start = end = None
        objects: list[dict[str, Any]] = []
    else:
        start, end = interval(item)
        objects = _row_objects(ctx, item, flt)
    row: Row = {
        "memory": ctx.memory_id,
        "entity": item.get("id"),
        "kind": what,
        "type": item.get("type"),
        "start": start,
        "end": end,
        "duration": None if start is None or end is None else end - start,
        "objects": objects,
    }
    row.update({k: item[k] for k in PASSTHROUGH if item.get(k) is not None})
    if what == "objects":
        row["parts"] = [{"id": p, "type": ctx.objects.get(p, {}).get("type")} for p in item.get("parts") or []]
    if what == "actions":
        row["failures"] = [
            {k: f[k] for k in ("id", "type", "time", "raised_by") if k in f} for f in item.get("failures") or []
        ]
    enclosing = ctx.actions.get(parent_of(item) or "")
    if enclosing is not None and what != "actions":
        row["action_type"] = enclosing.get("type")
    if what == "failures":
        row["action_type"] = item.get("action_type")
    return row


def _row_objects(ctx: MemoryContext, item: Mapping[str, Any], flt: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Objects with their roles; with a `role` filter only the objects playing it."""
    roles = {p["object"]: p.get("role") for p in item.get("participants") or []}
    if item.get("type") == "SpatialRelation" or "relation" in item:
        objs = list(item.get("objects") or [])
        roles_of = zip(objs, RELATION_ROLES, strict=False)
        return [{"id": i, "type": ctx.objects.get(i, {}).get("type"), "role": r} for i, r in roles_of]
    ids = [o["id"] for o in item.get("objects") or []]
    if flt.get("role"):
        ids = role_players(item, flt["role"], flt.get("object"), ctx)
    return [{"id": i, "type": ctx.objects.get(i, {}).get("type"), "role": roles.get(i)} for i in ids]


# ------------------------------------------------------------------------------ time
def _anchor(row: Row, name: str, ctx: MemoryContext) -> float | None:
    """A row's start or end; an open end is the memory's end; objects have neither."""
    if row["start"] is None:
        return None
    if name == "start":
        return row["start"]
    return row["end"] if row["end"] is not None else ctx.head["end"]


def resolve_time(at: Any, row: Row, ctx: MemoryContext) -> float | None:
    """The time `at` names on this row: its start/end, an absolute time, or an offset from one."""
    if at is None:
        return None
    if isinstance(at, str):
        return _anchor(row, at, ctx)
    if isinstance(at, Mapping):
        base = _anchor(row, at.get("from", "start"), ctx)
        return None if base is None else base + float(at.get("offset", 0.0))
    return float(at)


# ------------------------------------------------------------------------------ poses
def frame_name(ctx: MemoryContext, name: str | None) -> str | None:
    """A frame name as stored (tf1's `/map` is tf2's `map`), or the `frame` of the object with that id."""
    if name is None:
        return None
    tree = ctx.pose_service().tree
    stored = tree.canonical(name)
    if tree.has(stored):
        return stored
    return ctx.objects.get(name, {}).get("frame") or name


def lookup_pose(ctx: MemoryContext, frame: str, t: float | None, spec: Mapping[str, Any]) -> tuple[Any, str | None]:
    """(pose dict, None) or (None, why) — refusals are answers, not errors."""
    if t is None:
        return None, "the row has no time to look the pose up at"
    try:
        service = ctx.pose_service()
        answer = service.pose(
            frame_name(ctx, frame), t, frame_name(ctx, spec.get("relative_to")), spec.get("interpolation", "linear")
        )
    except PoseError as exc:
        return None, str(exc)
    return answer.as_dict(), None


Looked = tuple[Any, str | None]  # (pose dict, None) or (None, why)


def _batch_of_frame(ctx: MemoryContext, frame: str, times: list[float], spec: Mapping[str, Any]) -> list[Any] | None:
    """The pose dicts of one frame at many times from ONE vectorised lookup (`PoseService.poses`),
    each as `lookup_pose` answers it; None when some time has no answer (or, without
    `relative_to`, the times fall in trees of different roots): the caller then asks time by
    time, so each refusal keeps its own reason."""
    try:
        service = ctx.pose_service()
        name = frame_name(ctx, frame) or frame
        relative_to = frame_name(ctx, spec.get("relative_to"))
        if relative_to is None:
            roots = {service.chain(name, None, t).relative_to for t in times}
            if len(roots) != 1:
                return None
            relative_to = roots.pop()
        path = service.poses(name, times, relative_to, spec.get("interpolation", "linear"))
    except PoseError:
        return None
    return [answer.as_dict() for answer in path.answers(times)]


def lookup_poses(ctx: MemoryContext, asks: list[tuple[str, float | None]], spec: Mapping[str, Any]) -> list[Looked]:
    """`lookup_pose` of each (frame, time), with one vectorised lookup per frame rather than one
    lookup per row: the rows of a query share a frame (the base at the end of each put-down)."""
    looked: list[Looked] = [(None, "the row has no time to look the pose up at")] * len(asks)
    by_frame: dict[str, list[int]] = {}
    for i, (frame, t) in enumerate(asks):
        if t is not None:
            by_frame.setdefault(frame, []).append(i)
    for frame, where in by_frame.items():
        times = [float(asks[i][1]) for i in where]  # type: ignore[arg-type]  # not None: grouped above
        batch = _batch_of_frame(ctx, frame, times, spec)
        for k, i in enumerate(where):
            looked[i] = (batch[k], None) if batch is not None else lookup_pose(ctx, frame, times[k], spec)
    return looked


def with_pose(ctx: MemoryContext, rows: list[Row], spec: Mapping[str, Any]) -> list[Row]:
    """Each row with `pose` (+ `pose_error`); `participants` makes one row per matching object."""
    targets = [(row, obj, frame) for row in rows for obj, frame in _pose_targets(ctx, row, spec)]
    framed = [(frame, row.get("time")) for row, _, frame in targets if frame is not None]
    looked = iter(lookup_poses(ctx, framed, spec))
    out: list[Row] = []
    for row, obj, frame in targets:
        pose, error = next(looked) if frame is not None else (None, f"object {obj!r} has no frame in this memory")
        extra = {"object": obj} if "participants" in spec else {}
        out.append({**row, **extra, "pose": pose, **({"pose_error": error} if error else {})})
    return out


def _pose_targets(ctx: MemoryContext, row: Row, spec: Mapping[str, Any]) -> list[tuple[str | None, str | None]]:
    if "participants" not in spec:
        return [(None, spec["frame"])]
    role = spec["participants"]
    roles = role_closure(role) if role != "*" else set()
    objs = [o for o in row["objects"] if role == "*" or plays(o, roles)]
    if not objs and role != "*":
        try:
            check_name("role", role, roles_in(ctx.actions.values()), "Role")
        except UnknownName as exc:
            raise QueryError("/pose/participants", str(exc), suggestions=exc.suggestions) from None
    return [(o["id"], ctx.objects.get(o["id"], {}).get("frame") or _own_frame(ctx, o["id"])) for o in objs]


def _own_frame(ctx: MemoryContext, obj: str) -> str | None:
    """An object without a `frame` member may still have a frame of its own id."""
    try:
        return obj if ctx.pose_service().tree.has(obj) else None
    except PoseError:
        return None


def with_trajectory(ctx: MemoryContext, rows: list[Row], spec: Mapping[str, Any]) -> list[Row]:
    """Each row with the path of a frame between the row's start and end (or why there is none)."""
    out = []
    for row in rows:
        path, error = None, None
        if row["start"] is None:
            error = "the row has no interval"
        else:
            end = row["end"] if row["end"] is not None else ctx.head["end"]
            try:
                path = (
                    ctx.pose_service()
                    .trajectory(
                        frame_name(ctx, spec["frame"]),
                        frame_name(ctx, spec.get("relative_to")),
                        row["start"],
                        end,
                        spec.get("rate"),
                        spec.get("interpolation", "linear"),
                    )
                    .as_dict()
                )
            except PoseError as exc:
                error = str(exc)
        out.append({**row, "trajectory": path, **({"trajectory_error": error} if error else {})})
    return out


# ------------------------------------------------------------------------------ aggregates
def durations(rows: list[Row]) -> list[float]:
    return [r["duration"] for r in rows if r.get("duration") is not None]


def mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def covered(rows: list[Row]) -> float:
    """Length of the union of the rows' intervals (nested actions count once)."""
    spans = sorted((r["start"], r["end"]) for r in rows if r.get("duration") is not None)
    total, reach = 0.0, -math.inf
    for s, e in spans:
        if e > reach:
            total += e - max(s, reach)
            reach = e
    return total


def failure_types(rows: list[Row]) -> dict[str, int]:
    """How often each failure class occurs: failures rows count themselves, actions their failures."""
    counts: Counter[str] = Counter()
    for r in rows:
        if r["kind"] == "failures":
            counts[r["type"]] += 1
        else:
            counts.update(f["type"] for f in r.get("failures") or [])
    return dict(counts.most_common())


def participants(rows: list[Row]) -> list[dict[str, Any]]:
    """Distinct (object, role) pairs over the rows, with how many rows each occurs in."""
    counts: Counter[tuple[str, str | None, str | None]] = Counter()
    for r in rows:
        counts.update({(o["id"], o.get("type"), o.get("role")) for o in r["objects"]})
    return [{"id": i, "type": t, "role": role, "count": n} for (i, t, role), n in sorted(counts.items(), key=_by_id)]


def _by_id(item: tuple[tuple[str, str | None, str | None], int]) -> tuple[str, str]:
    (i, _, role), _n = item
    return i, role or ""


def extreme(key: Callable[[Row], float | None], largest: bool) -> Callable[[list[Row]], Row | None]:
    """The row with the largest/smallest key (ties: the earliest row)."""

    def pick(rows: list[Row]) -> Row | None:
        scored = [r for r in rows if key(r) is not None]
        if not scored:
            return None
        return (max if largest else min)(scored, key=key)

    return pick


def _start(r: Row) -> float | None:
    return r.get("start") if r.get("start") is not None else r.get("time")


#: aggregate name -> function of the rows (of one group)
AGGREGATES: dict[str, Callable[[list[Row]], Any]] = {
    "count": len,
    "mean_duration": lambda rows: mean(durations(rows)),
    "total_duration": lambda rows: sum(durations(rows)),
    "max_duration": lambda rows: max(durations(rows), default=None),
    "min_duration": lambda rows: min(durations(rows), default=None),
    "time_covered": covered,
    "status_counts": lambda rows: dict(Counter(r.get("status") for r in rows if r.get("status")).most_common()),
    "failure_types": failure_types,
    "participants": participants,
    "longest": extreme(lambda r: r.get("duration"), largest=True),
    "shortest": extreme(lambda r: r.get("duration"), largest=False),
    "first": extreme(_start, largest=False),
    "last": extreme(_start, largest=True),
}

#: group_by key -> the row member grouped on
GROUP_KEYS: dict[str, Callable[[Row], Any]] = {
    "type": lambda r: r.get("type"),
    "status": lambda r: r.get("status"),
    "kind": lambda r: r.get("kind"),
    "memory": lambda r: r.get("memory"),
    "entity": lambda r: r.get("entity"),
    "parent": lambda r: r.get("parent") or r.get("action"),
    "action_type": lambda r: r.get("action_type"),
}


def aggregate(rows: list[Row], name: str, group_by: str | None) -> dict[str, Any]:
    fn = AGGREGATES[name]
    if group_by is None:
        return {"aggregate": name, "value": fn(rows), "count": len(rows)}
    groups: dict[Any, list[Row]] = {}
    for r in rows:
        groups.setdefault(GROUP_KEYS[group_by](r), []).append(r)
    ordered = sorted(groups.items(), key=lambda kv: (kv[0] is None, str(kv[0])))
    return {
        "aggregate": name,
        "group_by": group_by,
        "groups": [{"key": k, "value": fn(g), "count": len(g)} for k, g in ordered],
    }


# ------------------------------------------------------------------------------ running
def memory_ids(store: Store, memory: str | list[str] | None) -> list[str]:
    if memory is None:
        return store.memory_ids()
    return [memory] if isinstance(memory, str) else list(memory)


def memory_rows(ctx: MemoryContext, query: Mapping[str, Any]) -> list[Row]:
    """Rows of one memory: found, timed, posed."""
    rows: list[Row] = []
    for what, filters in query["find"].items():
        flt = resolved_filters(ctx, what, filters or {})
        rows += [entity_row(ctx, what, it, flt) for it in FINDERS[what](ctx, what, flt)]
    rows.sort(key=lambda r: (r["start"] is None, r["start"] or 0.0, r["kind"], r["entity"] or ""))
    if query.get("at") is not None:
        rows = [{**r, "time": resolve_time(query["at"], r, ctx)} for r in rows]
    if query.get("pose"):
        rows = with_pose(ctx, rows, query["pose"])
    if query.get("trajectory"):
        rows = with_trajectory(ctx, rows, query["trajectory"])
    return rows


def timed_rows(
    store: Store, memory_id: str, find: Mapping[str, Any], at: Any, poses: Callable[[str], PoseService]
) -> tuple[MemoryContext, list[Row]]:
    """The rows `find` selects in one memory, each with the `time` that `at` names on it, in
    start order; rows without a time (objects) are left out. For batch pose lookups."""
    ctx = MemoryContext.load(store, memory_id, poses)
    rows = memory_rows(ctx, {"find": find, "at": at})
    return ctx, [r for r in rows if r.get("time") is not None]


def pose_services(store: Store) -> Callable[[str], PoseService]:
    """One PoseService per memory for the length of a query (the service keeps its own per app)."""
    made: dict[str, PoseService] = {}

    def get(memory_id: str) -> PoseService:
        if memory_id not in made or made[memory_id].replaced:
            made[memory_id] = PoseService(store, memory_id)
        return made[memory_id]

    return get


#: what `run` takes to read one memory's context: (store, memory id, PoseService supplier) ->
#: context; `MemoryContext.load` reads it from the store, a server may keep it per version
ContextLoader = Callable[[Store, str, Callable[[str], PoseService]], MemoryContext]


def run(
    store: Store,
    query: Mapping[str, Any],
    poses: Callable[[str], PoseService] | None = None,
    contexts: ContextLoader = MemoryContext.load,
) -> dict[str, Any]:
    """Answer a (validated) query over the store; `poses(memory_id)` supplies PoseServices and
    `contexts` each memory's header, objects and actions."""
    supply = poses or pose_services(store)
    named = query.get("memory") is not None
    per_memory = read_each(  # a memory replaced while its poses were read is read again whole
        memory_ids(store, query.get("memory")),
        lambda memory_id: reread(lambda: memory_rows(contexts(store, memory_id, supply), query)),
        named=named,
    )
    rows: list[Row] = [row for found in per_memory.values() for row in found]
    if query.get("aggregate"):
        return aggregate(rows, query["aggregate"], query.get("group_by"))
    offset, limit = query.get("offset", 0), query.get("limit", DEFAULT_LIMIT)
    return {"rows": rows[offset : offset + limit], "total": len(rows), "offset": offset, "limit": limit}
