"""Activity parsing: matching the rule table (`rules.RULES`) against motions, situations, events.

Everything here is a small interpreter for the table: candidate generation (bisect ranges
on per-object event lists, derived from the constraints, so matching stays near-linear),
Allen-relation checks, backtracking over parts, and the registries of named checks and
extras the table refers to.
"""

from __future__ import annotations

import heapq
import math
from bisect import bisect_right
from collections import defaultdict
from collections.abc import Callable, Iterable
from typing import Any

from ontology.loader import is_a
from parsers import allen
from parsers.force.events import Event, EventIndex
from parsers.force.kinds import Kinds
from parsers.force.rules import RULES, Part, Rule

Item = dict[str, Any]
Binding = dict[str, Item]

INF = math.inf


class Context:
    """Everything rules can look at, indexed once per memory."""

    def __init__(
        self,
        events: list[Event],
        situations: list[Item],
        motions: list[Item],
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
        self.citing: dict[str, list[Item]] = defaultdict(list)
        for m in motions:
            for ev in m["evidence"]:
                self.citing[ev].append(m)
        self.activities: list[Item] = []

    def items_of(self, kind: str, types: tuple[str, ...]) -> list[Item]:
        """Anchor candidates of a kind whose type is one of `types` or below, by start."""
        pool = {"motion": self.motions, "situation": self.situations, "event": self.events}[kind]
        out = [it for it in pool if any(is_a(it["type"], t) for t in types)]
        return sorted(out, key=start_of)

    # expected-ness, for collisions: filled once the non-collision rules have run
    def expected_events(self) -> set[str]:
        exp: set[str] = set()
        for a in self.activities:
            exp.update(a["evidence"])
        for m in self.motions:
            exp.update(m["evidence"])
            sit = self.by_id.get(m["situation"] or "")
            if sit:
                exp.update((sit["starter"], sit["stopper"] or ""))
            exp.update(m.get(k) or "" for k in ("starter", "stopper"))
        return exp


def start_of(it: Item) -> float:
    return it["time"] if "time" in it and "start" not in it else it["start"]


def interval(it: Item) -> tuple[float, float]:
    """An item's closed interval; events are points, an open end is +infinity."""
    if "time" in it and "start" not in it:
        return it["time"], it["time"]
    return it["start"], INF if it["end"] is None else it["end"]


def anchor_object(it: Item) -> str | None:
    """The object a pattern is about: the carried object, a flow's fluid, an event's first object."""
    for key in ("carried", "fluid"):
        if it.get(key):
            return it[key]
    objs = it.get("objects") or ()
    return objs[0] if objs else None


def resolve(ref: str, b: Binding, ctx: Context) -> tuple[float, float] | None:
    """A constraint reference -> interval; None if it refers to nothing bound."""
    var, _, attr = ref.partition(".")
    it = b.get(var)
    if it is None:
        return None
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
        return (e for e in merged if _partner_ok(e, obj, part.partner_class, ctx.kinds))
    if part.cites_anchor:
        pool = ctx.citing.get(b["s"]["id"], [])
    else:
        pool = ctx.motions if part.kind == "motion" else ctx.situations
    out = [
        it
        for it in pool
        if any(is_a(it["type"], t) for t in part.types)
        and (obj is None or obj in it.get("objects", ()))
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


def activity_item(rule: Rule, b: Binding, ctx: Context, n: int) -> Item:
    """The derived activity for a complete binding."""
    ivs = [resolve(ref, b, ctx) for ref in rule.span]
    ivs = [iv for iv in ivs if iv is not None]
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
    target = extra.get("target")
    if target and target not in objs:
        objs.append(target)
    kinds_of = {k: it for k, it in b.items() if not k.startswith("_")}
    return {
        "id": f"act-{n}",
        "type": rule.produces,
        "start": start,
        "end": None if end == INF else end,
        "objects": objs,
        "rule": rule.name,
        "evidence": evidence,
        "object_acted_on": main,
        "subevents": [it["id"] for it in kinds_of.values() if "time" in it],
        "submotions": [it["id"] for it in kinds_of.values() if it["id"] in _motion_ids(ctx)],
        **extra,
    }


def _motion_ids(ctx: Context) -> set[str]:
    cached = getattr(ctx, "_motion_id_set", None)
    if cached is None:
        cached = {m["id"] for m in ctx.motions}
        ctx._motion_id_set = cached  # type: ignore[attr-defined]
    return cached


def parse(ctx: Context, rules: tuple[Rule, ...] = RULES) -> list[Item]:
    """All activities, rule by rule in table order (later rules see earlier results)."""
    for rule in rules:
        for anchor in ctx.items_of(rule.anchor_kind, rule.anchor_types):
            b = match(rule, anchor, ctx)
            if b is not None:
                ctx.activities.append(activity_item(rule, b, ctx, len(ctx.activities) + 1))
    return ctx.activities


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


def pour_target(b: Binding, ctx: Context) -> dict[str, Any]:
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
    return contacts[0][1] == target


def _during_activity(b: Binding, ctx: Context) -> bool:
    spans = getattr(ctx, "_activity_spans", None)
    if spans is None:
        spans = sorted(
            (a["start"], INF if a["end"] is None else a["end"])
            for a in ctx.activities
            if a["type"] != "Collision"
        )
        ctx._activity_spans = spans  # type: ignore[attr-defined]
        ctx._activity_starts = [s for s, _ in spans]  # type: ignore[attr-defined]
        ctx._activity_reach = _running_max(spans)  # type: ignore[attr-defined]
    t = b["s"]["time"]
    i = bisect_right(ctx._activity_starts, t)  # type: ignore[attr-defined]
    return i > 0 and ctx._activity_reach[i - 1] >= t  # type: ignore[attr-defined]


def _running_max(spans: list[tuple[float, float]]) -> list[float]:
    out, best = [], -INF
    for _, e in spans:
        best = max(best, e)
        out.append(best)
    return out


def _unexpected(b: Binding, ctx: Context) -> bool:
    exp = getattr(ctx, "_expected", None)
    if exp is None:
        exp = ctx.expected_events()
        ctx._expected = exp  # type: ignore[attr-defined]
    return b["s"]["id"] not in exp


CHECKS: dict[str, Callable[[Binding, Context], bool]] = {
    "fluid_reaches_target": _reaches,
    "fluid_misses_target": lambda b, ctx: not _reaches(b, ctx),
    "during_activity": _during_activity,
    "unexpected": _unexpected,
}

EXTRAS: dict[str, Callable[[Binding, Context], dict[str, Any] | None]] = {
    "pour_target": pour_target,
}
