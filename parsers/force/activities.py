"""Activity parsing: matching the rule table (`rules.RULES`) against motions, situations, events.

Everything here is a small interpreter for the table: candidate generation (bisect ranges
on per-object event lists, derived from the constraints, so matching stays near-linear),
Allen-relation checks, backtracking over parts, the registries of named checks, extras and
object sets the table refers to, and the index of expected contacts (`Expectations`) that
the collision rule consults.
"""

from __future__ import annotations

import heapq
import math
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, cast

from core.model import Activity, ActivityExtras
from ontology.loader import is_a
from parsers import allen
from parsers.force.events import Event, EventIndex
from parsers.force.intervals import IntervalIndex
from parsers.force.kinds import Kinds
from parsers.force.rules import MOTION_EXPECTS, RULES, Expects, Part, Rule
from parsers.force.tooluse import flip, not_flipped, tool_work

#: what a rule binds and reads: an event, a situation, a motion, an activity, an extra's keys
Item = Mapping[str, Any]
Binding = dict[str, Item]

INF = math.inf


class Context:
    """Everything rules can look at, indexed once per memory."""

    def __init__(
        self,
        events: list[Event],
        situations: Sequence[Item],
        motions: Sequence[Item],
        kinds: Kinds,
        index: EventIndex | None = None,
    ):
        self.kinds = kinds
        self.events = events
        self.index = index or EventIndex(events)
        self.situations = situations
        self.motions = motions
        self.by_id: dict[str, Item] = {**self.index.by_id}
        for it in (*situations, *motions):
            self.by_id[it["id"]] = it
        self.situation_of_starter = {s["starter"]: s for s in situations}
        #: starters and stoppers of touches while held: no support events (`support.py`)
        self.touch_events = {e for s in situations if s.get("while_held") for e in (s["starter"], s["stopper"]) if e}
        self.citing: dict[str, list[Item]] = defaultdict(list)
        for m in motions:
            for ev in m["evidence"]:
                self.citing[ev].append(m)
        self.activities: list[Activity] = []
        #: (rule, binding, activity) of every derived activity, for what each one expects.
        self.bound: list[tuple[Rule, Binding, Activity]] = []
        self._by_type: dict[tuple[str, tuple[str, ...]], list[Item]] = {}
        self._by_object: dict[str, dict[str, list[Item]]] = {}
        self._contacts_of: dict[str, list[Item]] | None = None
        self._activity_spans: IntervalIndex[None] | None = None
        self._expected: Expectations | None = None
        self._motion_ids = {m["id"] for m in motions}
        self._contact_index: dict[str, IntervalIndex[Item]] = {}
        self._carrying_index: dict[str, IntervalIndex[Item]] = {}

    def items_of(self, kind: str, types: tuple[str, ...]) -> list[Item]:
        """Items of a kind whose type is one of `types` or below, by start (cached: every
        rule over the same classes shares one filtered, sorted list)."""
        key = (kind, types)
        hit = self._by_type.get(key)
        if hit is None:
            pool = {"motion": self.motions, "situation": self.situations, "event": self.events}[kind]
            hit = sorted((it for it in pool if any(is_a(it["type"], t) for t in types)), key=start_of)
            self._by_type[key] = hit
        return hit

    def involving(self, kind: str, obj: str) -> list[Item]:
        """Motions or situations listing `obj` among their objects (indexed once per kind)."""
        index = self._by_object.get(kind)
        if index is None:
            index = defaultdict(list)
            for it in self.motions if kind == "motion" else self.situations:
                for o in it.get("objects", ()):
                    index[o].append(it)
            self._by_object[kind] = index
        return index.get(obj, [])

    def contacts_of(self, obj: str) -> list[Item]:
        """Contact situations involving `obj` (indexed on first use)."""
        if self._contacts_of is None:
            index: dict[str, list[Item]] = defaultdict(list)
            for s in self.situations:
                if s["type"] == "ContactSituation":
                    for o in s["objects"]:
                        index[o].append(s)
            self._contacts_of = index
        return self._contacts_of.get(obj, [])

    def contacts_at(self, obj: str, t: float) -> list[Item]:
        """Contact situations of `obj` holding at instant `t` (a stabbing query on an interval
        index per object, built on first use: a table touches thousands of things)."""
        index = self._contact_index.get(obj)
        if index is None:
            index = self._contact_index[obj] = IntervalIndex((s["start"], s["end"], s) for s in self.contacts_of(obj))
        return index.overlapping(t, t)

    def carrying_at(self, obj: str, t: float) -> list[Item]:
        """Plain `CarryingMotion`s carrying `obj` going on at instant `t` (indexed per object)."""
        index = self._carrying_index.get(obj)
        if index is None:
            rows = (
                (m["start"], m["end"], m)
                for m in self.involving("motion", obj)
                if m["type"] == "CarryingMotion" and m.get("carried") == obj
            )
            index = self._carrying_index[obj] = IntervalIndex(rows)
        return index.overlapping(t, t)

    def activity_spans(self) -> IntervalIndex[None]:
        """Intervals of the non-collision activities derived so far (built once, on first use:
        the collision rule runs last, so that is after every other rule)."""
        if self._activity_spans is None:
            self._activity_spans = IntervalIndex(
                (a["start"], a["end"], None) for a in self.activities if a["type"] != "Collision"
            )
        return self._activity_spans

    def expected(self) -> Expectations:
        """What the activities and motions derived so far expect (built once, on first use)."""
        if self._expected is None:
            self._expected = Expectations.of(self)
        return self._expected


def start_of(it: Item) -> float:
    t: float = it["time"] if "time" in it and "start" not in it else it["start"]
    return t


def interval(it: Item) -> tuple[float, float]:
    """An item's closed interval; events are points, an open end is +infinity."""
    if "time" in it and "start" not in it:
        return it["time"], it["time"]
    return it["start"], INF if it["end"] is None else it["end"]


def anchor_object(it: Item) -> str | None:
    """The object a pattern is about: the carried object, a flow's fluid, an event's first object."""
    for key in ("carried", "fluid"):
        if it.get(key):
            return str(it[key])
    objs = it.get("objects") or ()
    return str(objs[0]) if objs else None


def resolve(ref: str, b: Binding, ctx: Context) -> tuple[float, float] | None:
    """A constraint reference -> interval; None if it refers to nothing bound."""
    var, _, attr = ref.partition(".")
    it = b.get(var)
    if it is None:
        return None
    if attr and attr not in ("start", "end", "situation") and isinstance(it.get(attr), (int, float)):
        return it[attr], it[attr]  # an instant an extra computed (`_flip.landed`)
    lo, hi = interval(it)
    if attr == "start":
        return lo, lo
    if attr == "end":
        return hi, hi
    if attr == "situation":
        sit = ctx.situation_of_starter.get(it.get("id", ""))
        return interval(sit) if sit else (lo, hi)
    return lo, hi


def relation_holds(rel: str, a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Allen relation (or `within`: closed intersection, i.e. occurs during)."""
    if rel == "within":
        return allen.occurs_during(a, b)
    return allen.holds(rel, a, b)


def _oriented(part: Part) -> list[tuple[str, str]]:
    """Constraints of a part as (relation, other ref) with the part's variable on the left."""
    out = []
    for x, rel, y in part.constraints:
        if x == part.var:
            out.append((rel, y))
        elif y == part.var:
            out.append((rel if rel == "within" else allen.converse(rel), x))
    return out


def _bounds(part: Part, b: Binding, ctx: Context) -> tuple[float | None, float | None]:
    """Time range implied by `before` / `after` / `within` constraints (used for bisect)."""
    lo, hi = None, None
    for rel, ref in _oriented(part):
        iv = resolve(ref, b, ctx)
        if iv is None:
            continue
        if rel in ("before", "within"):
            hi = iv[1] if hi is None else min(hi, iv[1])
        if rel in ("after", "within"):
            lo = iv[0] if lo is None else max(lo, iv[0])
    return lo, (None if hi == INF else hi)


def _partner_ok(ev: Event, obj: str, cls: str | None, kinds: Kinds) -> bool:
    if cls is None:
        return True
    return any(o != obj and kinds.is_(o, cls) for o in ev.get("objects") or ())


def part_candidates(part: Part, b: Binding, ctx: Context) -> Iterable[Item]:
    """Items that could bind `part`, lazily in preference order, before constraint checks."""
    obj = anchor_object(b["s"]) if part.on_anchor_object else None
    if part.kind == "event":
        lo, hi = _bounds(part, b, ctx)
        if obj is None:
            return iter(())
        rev = part.prefer == "latest"
        streams = [ctx.index.iter_between(obj, t, lo, hi, reverse=rev) for t in part.types]
        merged = heapq.merge(*streams, key=lambda e: e["time"], reverse=rev)
        return (
            e
            for e in merged
            if _partner_ok(e, obj, part.partner_class, ctx.kinds) and not (part.support and e["id"] in ctx.touch_events)
        )
    if part.cites_anchor:
        pool = ctx.citing.get(b["s"]["id"], [])
    elif obj is not None:
        pool = ctx.involving(part.kind, obj)
    else:
        pool = ctx.items_of(part.kind, part.types)
    out = [
        it
        for it in pool
        if any(is_a(it["type"], t) for t in part.types) and (obj is None or obj in it.get("objects", ()))
    ]
    out.sort(key=start_of, reverse=part.prefer == "latest")
    return out


def _satisfies(part: Part, cand: Item, b: Binding, ctx: Context) -> bool:
    trial = {**b, part.var: cand}
    for rel, ref in _oriented(part):
        other = resolve(ref, trial, ctx)
        if other is not None and not relation_holds(rel, interval(cand), other):
            return False
    return all(CHECKS[c](trial, ctx) for c in part.checks)


def match(rule: Rule, anchor: Item, ctx: Context) -> Binding | None:
    """The first complete binding of a rule's parts for one anchor (backtracking)."""

    def go(i: int, b: Binding) -> Binding | None:
        if i == len(rule.parts):
            return b if all(CHECKS[c](b, ctx) for c in rule.checks) else None
        part = rule.parts[i]
        ok = (c for c in part_candidates(part, b, ctx) if _satisfies(part, c, b, ctx))
        if part.absent:
            return None if next(ok, None) is not None else go(i + 1, b)
        for cand in ok:
            found = go(i + 1, {**b, part.var: cand})
            if found is not None:
                return found
        return None

    b: Binding = {"s": anchor}
    if not all(CHECKS[c](b, ctx) for c in rule.anchor_checks):
        return None
    for name in rule.extras:
        extra = EXTRAS[name](b, ctx)
        if extra is None:
            return None
        b = {**b, f"_{name}": extra}
    return go(0, b)


def _ids(b: Binding) -> list[str]:
    return [it["id"] for k, it in b.items() if not k.startswith("_")]


def activity_item(rule: Rule, b: Binding, ctx: Context, n: int) -> Activity:
    """The derived activity for a complete binding."""
    ivs = [iv for iv in (resolve(ref, b, ctx) for ref in rule.span) if iv is not None]
    start, end = min(iv[0] for iv in ivs), max(iv[1] for iv in ivs)
    anchor = b["s"]
    objs: list[str] = []
    main = anchor_object(anchor)
    for o in [main, *(anchor.get("objects") or ())]:
        if o and o not in objs:
            objs.append(o)
    extra: dict[str, Any] = {}
    for k, it in b.items():
        if k.startswith("_"):
            extra.update({x: y for x, y in it.items() if x != "evidence"})
            continue
        if "time" in it and k != "s":
            objs += [o for o in it.get("objects", ()) if o not in objs]
    evidence = _ids(b) + [e for k, it in b.items() if k.startswith("_") for e in it.get("evidence", ())]
    for key in ("target", "tool", "surface"):
        obj = extra.get(key)
        if obj and obj not in objs:
            objs.append(obj)
    kinds_of = {k: it for k, it in b.items() if not k.startswith("_")}
    act: Activity = {
        "id": f"act-{n}",
        "type": rule.produces,
        "start": start,
        "end": None if end == INF else end,
        "objects": objs,
        "rule": rule.name,
        "evidence": evidence,
        "object_acted_on": main,
        "subevents": [it["id"] for it in kinds_of.values() if "time" in it],
        "submotions": [it["id"] for it in kinds_of.values() if it["id"] in ctx._motion_ids],
        "open": end == INF,
    }
    # the extras' keys are `ActivityExtras` (what `EXTRAS` return), "evidence" merged above
    return cast(Activity, {**act, **extra})


def parse(ctx: Context, rules: tuple[Rule, ...] = RULES) -> list[Activity]:
    """All activities, rule by rule in table order (later rules see earlier results)."""
    for rule in rules:
        for anchor in ctx.items_of(rule.anchor_kind, rule.anchor_types):
            b = match(rule, anchor, ctx)
            if b is not None:
                act = activity_item(rule, b, ctx, len(ctx.activities) + 1)
                ctx.activities.append(act)
                ctx.bound.append((rule, b, act))
    return ctx.activities


# ---------------------------------------------------------------- expected contacts
class Expectations:
    """Contacts accounted for by the derived activities and motions, indexed for lookup.

    Each declared `Expects` of a derived item becomes windows keyed by (object token, object
    token), a token being an object id, `@Class` or `*`; a contact (x, y) at time t is
    expected when some key made of x's and y's tokens has a window containing t (an interval
    stabbing query), or when an activity or motion cites the contact event as evidence.
    """

    def __init__(self, cited: set[str], windows: dict[tuple[str, str], list[tuple[float, float | None]]]):
        self.cited = cited
        self.windows = {k: IntervalIndex((lo, hi, None) for lo, hi in v) for k, v in windows.items()}
        self.classes = sorted({t[1:] for k in windows for t in k if t.startswith("@")})

    @classmethod
    def of(cls, ctx: Context) -> Expectations:
        """From every non-collision activity (its rule's `expects`) and every motion (the
        `MOTION_EXPECTS` of its class and superclasses)."""
        cited: set[str] = set()
        windows: dict[tuple[str, str], list[tuple[float, float | None]]] = defaultdict(list)
        declared: list[tuple[tuple[Expects, ...], Binding, Item]] = [
            (rule.expects, b, act) for rule, b, act in ctx.bound if act["type"] != "Collision"
        ]
        for m in ctx.motions:
            exp = tuple(e for c, es in MOTION_EXPECTS.items() if is_a(m["type"], c) for e in es)
            declared.append((exp, {"s": m}, m))
        for expects, b, item in declared:
            cited.update(item["evidence"])
            for e in expects:
                lo, hi = item["start"], (None if e.window == "from-start" else item["end"])
                for x in object_tokens(e.a, b, ctx):
                    for y in object_tokens(e.b, b, ctx):
                        windows[x, y].append((lo, hi))
        return cls(cited, windows)

    def tokens(self, obj: str, kinds: Kinds) -> list[str]:
        """The tokens an object matches: itself, `*`, and `@C` for the classes in use."""
        return [obj, "*", *(f"@{c}" for c in self.classes if kinds.is_(obj, c))]

    def covers(self, ev: Event, kinds: Kinds) -> bool:
        """Whether the contact event is cited or falls in a window of its pair."""
        if ev["id"] in self.cited:
            return True
        objs: Sequence[str] = (ev.get("objects") or ())[:2]
        if len(objs) != 2:
            return False
        t = ev["time"]
        tx, ty = self.tokens(objs[0], kinds), self.tokens(objs[1], kinds)
        for a, b in ((tx, ty), (ty, tx)):
            for x in a:
                for y in b:
                    ix = self.windows.get((x, y))
                    if ix is not None and ix.stabbed(t):
                        return True
        return False


def object_tokens(ref: str, b: Binding, ctx: Context) -> set[str]:
    """An `Expects` object reference -> the tokens it stands for (see `rules.Expects`)."""
    if ref == "*" or ref.startswith("@"):
        return {ref}
    named = OBJECT_SETS.get(ref)
    if named is not None:
        return named(b, ctx)
    var, _, key = ref.partition(".")
    value = (b.get(var) or {}).get(key)
    return {value} if isinstance(value, str) and value else set()


def _cut_events(b: Binding, ctx: Context) -> list[Event]:
    return [ctx.by_id[e] for e in b["s"].get("cut_events", ()) if e in ctx.by_id]


def _touching_at(obj: str, t: float, ctx: Context) -> set[str]:
    """Partners of `obj`'s contact situations holding at instant `t`."""
    return {
        o
        for sit in ctx.contacts_of(obj)
        if sit["start"] <= t and (sit["end"] is None or t <= sit["end"])
        for o in sit["objects"]
        if o != obj
    }


def _cut_at(ev: Event, tool: str | None, ctx: Context) -> set[str]:
    """What one cut event cut: the objects it names (destroyed object, created piece) and
    what the tool touches at that instant, other than body parts and supporting surfaces (a
    creation event names the slice, not the loaf it came from)."""
    named = {o for o in ev.get("objects") or () if o != tool}
    touched = _touching_at(tool, ev["time"], ctx) if tool else set()
    kinds = ctx.kinds
    return named | {o for o in touched if not (kinds.is_(o, "BodyPart") or kinds.is_(o, "SupportingSurface"))}


def cut_objects(b: Binding, ctx: Context) -> set[str]:
    """What a cutting motion cut (`_cut_at` over its cut events)."""
    tool = b["s"].get("carried")
    return {o for ev in _cut_events(b, ctx) for o in _cut_at(ev, tool, ctx)}


def cut_supports(b: Binding, ctx: Context) -> set[str]:
    """What the cut objects rest on at the cut: their contact partners at the cut instant,
    other than the tool and body parts (the hand holding the loaf)."""
    tool = b["s"].get("carried")
    out: set[str] = set()
    for ev in _cut_events(b, ctx):
        for obj in _cut_at(ev, tool, ctx):
            out.update(o for o in _touching_at(obj, ev["time"], ctx) if o != tool and not ctx.kinds.is_(o, "BodyPart"))
    return out


def subgoal_fluids(b: Binding, ctx: Context) -> set[str]:
    """The fluids of a pouring motion's flow situations (they were in the carried container)."""
    return {f for sid in b["s"].get("subgoals", ()) if (f := ctx.by_id.get(sid, {}).get("fluid"))}


# ---------------------------------------------------------------- named checks and extras
def _fluid_contacts(b: Binding, ctx: Context) -> list[tuple[Event, str]]:
    """(contact event, partner) of the flow's fluid from the flow's start on, excluding the
    source container and the carrier of the pouring motion."""
    s = b["s"]
    fluid = s.get("fluid")
    if not fluid:
        return []
    exclude = {s.get("source")}
    m = b.get("m")
    if m:
        exclude |= {m.get("carried"), m.get("contact_part")}
    out = []
    for ev in ctx.index.between(fluid, "ContactEvent", s["start"], None):
        for o in ev.get("objects") or ():
            if o != fluid and o not in exclude:
                out.append((ev, o))
    return out


def pour_target(b: Binding, ctx: Context) -> ActivityExtras:
    """Target: an explicit `target` on the flow's events, else where the fluid first lands."""
    s = b["s"]
    for eid in s["events"]:
        ev = ctx.by_id.get(eid, {})
        if ev.get("target") and "target" not in ev.get("inferred", ()):
            return {"target": ev["target"], "target_inferred": False}
    first = _fluid_contacts(b, ctx)
    if first:
        ev, partner = first[0]
        return {"target": partner, "target_inferred": True, "evidence": [ev["id"]]}
    return {"target": None, "target_inferred": True}


def _reaches(b: Binding, ctx: Context) -> bool:
    target = b["_pour_target"]["target"]
    contacts = _fluid_contacts(b, ctx)
    if not contacts:
        return target is None
    return bool(contacts[0][1] == target)


def _during_activity(b: Binding, ctx: Context) -> bool:
    """The contact happens while some (non-collision) activity is going on."""
    t: float = b["s"]["time"]
    return ctx.activity_spans().stabbed(t)


def _unexpected(b: Binding, ctx: Context) -> bool:
    """No derived activity or motion accounts for the contact (`Expectations`)."""
    return not ctx.expected().covers(b["s"], ctx.kinds)


CHECKS: dict[str, Callable[[Binding, Context], bool]] = {
    "not_flipped": not_flipped,
    "fluid_reaches_target": _reaches,
    "fluid_misses_target": lambda b, ctx: not _reaches(b, ctx),
    "during_activity": _during_activity,
    "unexpected": _unexpected,
}

EXTRAS: dict[str, Callable[[Binding, Context], ActivityExtras | None]] = {
    "flip": flip,
    "tool_work": tool_work,
    "pour_target": pour_target,
}

#: named object sets `Expects` may refer to (evaluated on the binding of the expecting item).
OBJECT_SETS: dict[str, Callable[[Binding, Context], set[str]]] = {
    "cut_objects": cut_objects,
    "cut_supports": cut_supports,
    "subgoal_fluids": subgoal_fluids,
}
