"""Legacy KnowRob/openEASE OWL episodic memories (RDF/XML) -> v1 document.

Read with rdflib, so the lowercase `owl:namedIndividual` element of CRAM logs is just one
more typed node (its `rdf:type owl:namedIndividual` is ignored like `owl:NamedIndividual`).
Every individual is sorted into one role by a table of tests (`ROLES`, first match wins):

* time points (`knowrob:TimePoint`, or named `timepoint_<seconds>`): the time is the number
  in the name, else a `knowrob:time`-like literal; > 1e8 means unix seconds.
* the experiment (`knowrob:RobotExperiment` or anything with `experimentName`): header.
* designators (`*Designator` types) and camera images: referenced from actions' `params`;
  a designator an object points to (`knowrob:designator`) stands for that object. In an
  object's role (`Patient` and below) a designator stands for the object its designator chain
  designates (`designators`: `successorDesignator` both ways, nearest object); when it
  designates none or several, the action lists it in `unresolved` with the reason.
* failures (objects of `eventFailure`): `{id, type, time, label, handler, handlers}` on the
  failing action; `handler` is the nearest catching ancestor (`caughtFailure`).
* touching situations (two `inContact` objects): a ContactEvent at the start and a
  LeavingContactEvent at the end; a contact still held when recording stopped (its end is the
  episode's end) gets no leaving event.
* fluid flows (`FluidFlow-Translation`, …): a FluidFlowEvent at start and end; the fluid /
  source / target from the usual KnowRob properties when given, else the fluid is the
  memory's Fluid object whose contact starts nearest in time (marked `inferred`).
* human labels (`GraspingSomething`, …) outside the plan tree (the pancake simulations list
  them as sub-actions of the experiment only): annotations, never parser input. The same
  classes inside a robot's `subAction` tree are that robot's actions.
* everything else with a start time: an action (`subAction` tree, `taskContext` -> task,
  `goalContext` -> goal, `taskSuccess`/failures -> status, object-valued properties ->
  participants or params, literals -> params).
* objects: individuals referenced as participants or typed with a physical-object class;
  type = their rdf:type local name; supporting_surface / container from the ontology.

Actions are classified into the TBox's task taxonomy by `action_classes` (tables of CRAM task
contexts and KnowRob class names): `type` is the class (`PuttingDown`), `original_type` the
log's own class (`CRAMAction`), `task` the task context (`PUTDOWN`). Participants' roles are
TBox role classes (`objectActedOn` -> `ObjectActedOn`), the log's property kept in `property`.
A failure CRAM raised on the constructs that *perform* one task (GOAL-PERFORM ->
PERFORM-ACTION-DESIGNATOR -> GOAL-PERFORM-ON-PROCESS-MODULE -> the task) is a failure of that
task: it is listed on the task (`raised_by` names the construct) and the task is `failed`.

The header comes from `metadata.xml` beside the log (REST: a multipart part named
`metadata` or a file `metadata.xml`), else the log's own experiment individual: `agent` is the
robot, `name` the experiment (else its experiment-name, else the file stem), `start`/`end`
the recorded times (widened to cover every item).
"""

from __future__ import annotations

import re
from collections import Counter, defaultdict
from collections.abc import Callable, Mapping
from pathlib import Path, PurePath
from typing import Any

import rdflib
from rdflib.namespace import OWL, RDF, RDFS

from core.iri import local_name
from core.model import FORMAT
from memories.importers import Imported, Importer, Part, as_bytes, clocks
from memories.importers.action_classes import PERFORM_CONSTRUCTS, action_class, role_of
from memories.importers.designators import Chains, Resolution
from memories.importers.log_metadata import FILE_NAME, header_facts, is_metadata, read_metadata
from memories.importers.statements import Statements, action_status
from memories.validation import InvalidMemory, Violation
from ontology.loader import is_a

SOURCE = "knowrob-owl"
SUFFIXES = (".owl", ".rdf", ".xml", ".ttl")

KNOWROB_PREFIXES = ("http://knowrob.org/kb/",)
IGNORED_TYPES = {OWL.NamedIndividual, OWL.Thing, rdflib.URIRef(str(OWL) + "namedIndividual")}

#: classes whose individuals are human labels kept as annotations.
ANNOTATION_CLASSES = frozenset({"GraspingSomething", "Reaching", "Grasping", "PuttingSomethingSomewhere", "Flipping"})
#: classes whose individuals are fluid-flow situations (-> FluidFlowEvent at start and end).
FLOW_CLASSES = frozenset({"FluidFlow-Translation", "FluidFlowTranslation", "Pouring-Fluid"})
#: classes whose individuals carry the experiment header.
EXPERIMENT_CLASSES = frozenset({"RobotExperiment", "Experiment"})
#: classes whose individuals carry no narrative and are dropped.
SKIPPED_CLASSES = frozenset({"AnnotationInformation", "TimePoint"})

#: property local names with a fixed meaning (not participants / params).
STRUCTURE = frozenset(
    {
        "startTime",
        "endTime",
        "subAction",
        "nextAction",
        "previousAction",
        "eventFailure",
        "caughtFailure",
        "taskContext",
        "goalContext",
        "taskSuccess",
        "inContact",
        "experiment",
        "experimentName",
        "timeStart",
        "timeEnd",
        "label",
        "type",
    }
)
FLUID_PROPS = ("fluid", "stuffTransported", "objectActedOn", "objectOfStateChange")
SOURCE_PROPS = ("fromLocation", "source", "sourceContainer")
TARGET_PROPS = ("toLocation", "target", "targetLocation")
TIME_LITERALS = ("time", "timepoint", "equationTime")

_TIMEPOINT = re.compile(r"timepoint_(-?\d+(?:\.\d+)?)$", re.IGNORECASE)


class _Graph(Statements):
    """An rdflib graph with the per-individual lookups the importer needs, by local name."""

    def __init__(self, g: rdflib.Graph):
        super().__init__()
        self.g = g
        self.types: dict[rdflib.term.Node, list[str]] = defaultdict(list)
        for s, p, o in g:
            if p == RDF.type:
                if o not in IGNORED_TYPES and not str(o).startswith(str(OWL)):
                    self.types[s].append(local_name(o))
                elif str(o).lower() == str(OWL.NamedIndividual).lower():
                    self.types.setdefault(s, [])
                continue
            self.add(s, local_name(p), o)
        self.individuals = [s for s in self.types if isinstance(s, rdflib.URIRef)]
        #: child -> the individuals listing it as `subAction`
        self.parents: dict[rdflib.term.Node, list[rdflib.term.Node]] = defaultdict(list)
        for s, children in self.props.items():
            for child in children.get("subAction", ()):
                self.parents[child].append(s)
        #: the log's own class hierarchy (local names): `ObjectNotFound ⊑ CRAMFailure`.
        self.subclass_of: dict[str, set[str]] = defaultdict(set)
        for sub, sup in g.subject_objects(RDFS.subClassOf):
            if isinstance(sup, rdflib.URIRef):
                self.subclass_of[local_name(sub)].add(local_name(sup))

    def all(self, s: rdflib.term.Node, prop: str) -> list[Any]:
        return list(self.values(s, prop))

    def has_type(self, s, names: frozenset[str]) -> bool:
        return any(t in names for t in self.types.get(s, ()))


def _id(node) -> str:
    return local_name(node)


def _literal(node) -> Any:
    if isinstance(node, rdflib.Literal):
        v = node.toPython()
        return v if isinstance(v, bool | int | float | str) else str(v)
    return _id(node)


# --------------------------------------------------------------------------- roles


def _time_of(G: _Graph, tp) -> float | None:
    m = _TIMEPOINT.search(str(tp))
    if m:
        return float(m.group(1))
    for prop in TIME_LITERALS:
        v = G.one(tp, prop)
        if isinstance(v, rdflib.Literal):
            try:
                return float(v.toPython())
            except (TypeError, ValueError):
                continue
    return None


def _is_timepoint(G: _Graph, s) -> bool:
    return G.has_type(s, frozenset({"TimePoint"})) or bool(_TIMEPOINT.search(str(s)))


def _in_plan_tree(G: _Graph, s) -> bool:
    """Whether `s` is a node of a robot's action tree: it has timed sub-actions, or a timed
    action lists it as one (an experiment header has no `startTime`)."""
    timed = [*G.all(s, "subAction"), *G.parents.get(s, ())]
    return any(G.one(x, "startTime") is not None for x in timed)


def _is_designator(G: _Graph, s) -> bool:
    """A designator individual (`CRAMDesignator`, …); `PerformActionDesignator` with a start
    time is an action, not a designator."""
    return G.one(s, "startTime") is None and any(t.endswith("Designator") for t in G.types.get(s, ()))


ROLES: list[tuple[str, Callable[[_Graph, Any, set], bool]]] = [
    ("timepoint", lambda G, s, f: _is_timepoint(G, s)),
    ("experiment", lambda G, s, f: G.has_type(s, EXPERIMENT_CLASSES) or bool(G.all(s, "experimentName"))),
    ("skipped", lambda G, s, f: G.has_type(s, SKIPPED_CLASSES)),
    ("designator", lambda G, s, f: _is_designator(G, s)),
    ("failure", lambda G, s, f: s in f),
    ("contact", lambda G, s, f: len(G.all(s, "inContact")) >= 2),
    ("flow", lambda G, s, f: G.has_type(s, FLOW_CLASSES)),
    ("annotation", lambda G, s, f: G.has_type(s, ANNOTATION_CLASSES) and not _in_plan_tree(G, s)),
    ("action", lambda G, s, f: G.one(s, "startTime") is not None),
    ("other", lambda G, s, f: True),
]


def classify(G: _Graph) -> dict[str, list]:
    """Individuals by role (first matching test in `ROLES`)."""
    failures = {o for s in G.individuals for o in G.all(s, "eventFailure")}
    out: dict[str, list] = defaultdict(list)
    for s in G.individuals:
        for role, test in ROLES:
            if test(G, s, failures):
                out[role].append(s)
                break
    return out


# --------------------------------------------------------------------------- pieces


class _Ctx:
    def __init__(self, G: _Graph, roles: dict[str, list]):
        self.G = G
        self.roles = roles
        self.time = {tp: _time_of(G, tp) for tp in roles["timepoint"]}
        owners = [(s, d) for s in roles["other"] for d in G.all(s, "designator")]
        successors = [(s, o) for s in G.props for o in G.all(s, "successorDesignator")]
        self.chains = Chains.of(successors, owners)
        self.resolved: dict[Any, Resolution] = {}
        self.action_set = set(roles["action"])
        self.objects: dict[Any, dict[str, Any]] = {}

    def is_designator(self, node) -> bool:
        return _is_designator(self.G, node) or node in self.chains.owner or node in self.chains.equated

    def designated(self, node) -> Resolution:
        """What designator `node` designates, through the log's designator chain (`designators`)."""
        if node not in self.resolved:
            self.resolved[node] = self.chains.resolve(node, _id)
        return self.resolved[node]

    def t(self, s, prop: str) -> float | None:
        tp = self.G.one(s, prop)
        if tp is None:
            return None
        if isinstance(tp, rdflib.Literal):
            return float(tp.toPython())
        return self.time.get(tp, _time_of(self.G, tp))

    def object_id(self, node, chain: bool = False) -> str | None:
        """Object id for a referenced node, else None. A designator stands for the object that
        names it; with `chain`, for the object its designator chain designates (`designators`)."""
        if self.is_designator(node):
            if chain:
                node = self.designated(node).target
            else:
                node = self.chains.owner.get(node)
            if node is None:
                return None
        if node in self.objects:
            return self.objects[node]["id"]
        G = self.G
        if node in self.action_set or _is_timepoint(G, node) or _is_designator(G, node):
            return None
        if node not in G.types or node in G.props and G.one(node, "startTime") is not None:
            return None
        types = G.types.get(node) or []
        if any(t in ("CameraImage",) for t in types):
            return None
        self.objects[node] = _object(node, types)
        return self.objects[node]["id"]


def _main_type(types: list[str]) -> str:
    known = [t for t in types if is_a(t, "PhysicalObject")]
    return (known or types or ["PhysicalObject"])[0]


def _object(node, types: list[str]) -> dict[str, Any]:
    t = _main_type(types)
    obj: dict[str, Any] = {"id": _id(node), "type": t, "iri": str(node)}
    if is_a(t, "SupportingSurface"):
        obj["supporting_surface"] = True
    if is_a(t, "Container"):
        obj["container"] = True
    return obj


def _ancestors(G: _Graph, name: str) -> set[str]:
    """Superclasses of a class local name, from the log's axioms and the TBox (itself excluded)."""
    out: set[str] = set()
    todo = [name]
    while todo:
        for sup in G.subclass_of.get(todo.pop(), ()):
            if sup not in out:
                out.add(sup)
                todo.append(sup)
    return out


def _types_most_specific_first(G: _Graph, s) -> list[str]:
    """An individual's types, most specific first, ties by name (deterministic).

    A failure typed both `ObjectNotFound` and its superclass `CRAMFailure` is an
    ObjectNotFound: a type that is a superclass of another of the individual's types (by the
    log's `rdfs:subClassOf` axioms or the TBox) goes last. rdflib's triple order is not
    stable, so "the first rdf:type" would be arbitrary.
    """
    types = sorted(set(G.types.get(s) or ()))
    general = {t for t in types for u in types if u != t and (t in _ancestors(G, u) or (is_a(u, t) and not is_a(t, u)))}
    return [t for t in types if t not in general] + [t for t in types if t in general]


def _failure_types(G: _Graph, f, ftype: str) -> list[str]:
    """A failure's classes for `type=` filters: its rdf:types (most specific first), then
    the superclasses the log declares for them (`ObjectNotFound ⊑ CRAMFailure`)."""
    own = _types_most_specific_first(G, f) or [ftype]
    inherited = sorted({a for t in own for a in _ancestors(G, t)} - set(own))
    return own + inherited


def _first_type(G: _Graph, s, default: str = "Action") -> str:
    types = _types_most_specific_first(G, s)
    return types[0] if types else default


def _status(G: _Graph, s: rdflib.term.Node, end: float | None) -> str:
    ok = G.one(s, "taskSuccess")
    stated = ("succeeded" if bool(ok.toPython()) else "failed") if isinstance(ok, rdflib.Literal) else None
    return action_status(stated, bool(G.values(s, "eventFailure")), end)


def _participants_and_params(ctx: _Ctx, s) -> tuple[list[dict], dict[str, Any], list[dict[str, Any]]]:
    G = ctx.G
    parts: list[dict] = []
    params: dict[str, list] = defaultdict(list)
    unresolved: list[dict[str, Any]] = []
    for prop, values in G.props.get(s, {}).items():
        if prop in STRUCTURE:
            continue
        for v in values:
            if isinstance(v, rdflib.Literal):
                params[prop].append(_literal(v))
                continue
            role = role_of(prop)
            patient = is_a(role, "Patient")  # the object acted on, sought, moved: worth the chain
            oid = ctx.object_id(v, chain=patient)
            if oid is not None:
                if not any(p["object"] == oid and p.get("role") == role for p in parts):
                    parts.append({"object": oid, "role": role, "property": prop, **_designation(ctx, v)})
            else:
                params[prop].append(_id(v))
                if patient and ctx.is_designator(v):
                    unresolved.append(_unresolved(ctx, v, prop, role))
    return parts, {k: v[0] if len(v) == 1 else v for k, v in params.items()}, unresolved


def _designation(ctx: _Ctx, node) -> dict[str, Any]:
    """How a participant named by a designator was found: the designator, and the equated
    designators walked to the one its object names (`through`, when it is not the same)."""
    if not ctx.is_designator(node):
        return {}
    found = ctx.designated(node)
    out: dict[str, Any] = {"designator": _id(node)}
    if len(found.path) > 1:
        out["through"] = [_id(d) for d in found.path[1:]]
    return out


def _unresolved(ctx: _Ctx, node, prop: str, role: str) -> dict[str, Any]:
    """A designator in an object's role whose object the log does not name: left out, and why."""
    found = ctx.designated(node)
    return {
        "property": prop,
        "role": role,
        "designator": _id(node),
        "chain": [_id(d) for d in found.chain],
        "reason": found.reason,
    }


def object_acted_on(parts: list[dict]) -> str | None:
    """The object the action acts on: its first participant playing ObjectActedOn (or a subclass)."""
    return next((p["object"] for p in parts if is_a(p.get("role"), "ObjectActedOn")), None)


def _actions(ctx: _Ctx) -> tuple[list[dict], Counter]:
    G = ctx.G
    parent: dict[Any, Any] = {}
    for s in ctx.roles["action"] + ctx.roles["experiment"]:
        for child in G.all(s, "subAction"):
            if child in ctx.action_set and s in ctx.action_set:
                parent.setdefault(child, s)
    catchers: dict[Any, list] = defaultdict(list)
    for s in ctx.roles["action"]:
        for f in G.all(s, "caughtFailure"):
            catchers[f].append(s)

    owner = _failure_owners(ctx, parent)
    counts: Counter = Counter(_first_type(G, f, FAILURE_TYPE) for f in owner)
    out = []
    for s in ctx.roles["action"]:
        start, end = ctx.t(s, "startTime"), ctx.t(s, "endTime")
        parts, params, unresolved = _participants_and_params(ctx, s)
        failures = []
        for f in G.all(s, "eventFailure"):
            if owner.get(f) is not s:
                continue
            ftype = _first_type(G, f, FAILURE_TYPE)
            handlers = catchers.get(f, [])
            anc = list(_chain(s, parent))
            nearest = next((a for a in anc if a in handlers), None)
            if nearest is None and handlers:
                nearest = min(handlers, key=lambda h: ctx.t(h, "startTime") or 0.0)
            label = G.one(f, "label")
            failure = {
                "id": _id(f),
                "type": ftype,
                "types": _failure_types(G, f, ftype),
                "time": ctx.t(f, "startTime") if ctx.t(f, "startTime") is not None else end or start,
                "handler": _id(nearest) if nearest is not None else None,
                "handlers": [_id(h) for h in handlers],
            }
            if label is not None:
                failure["label"] = str(label)
            failures.append(failure)
        original, task = _first_type(G, s), _opt_str(G.one(s, "taskContext"))
        cls = action_class(original, task)
        action = {
            "id": _id(s),
            "type": cls.type,
            "original_type": original,
            "start": start,
            "end": end,
            "parent": _id(parent[s]) if s in parent else None,
            "task": task,
            "goal": _opt_str(G.one(s, "goalContext")),
            "status": _status(G, s, end),
            "participants": parts,
            "failures": failures,
            "params": params,
            "iri": str(s),
        }
        if cls.rule:
            action["classified_by"] = cls.rule
        acted_on = object_acted_on(parts)
        if acted_on is not None:
            action["object_acted_on"] = acted_on
        if unresolved:
            action["unresolved"] = unresolved
        out.append(action)
    out.sort(key=lambda a: (a["start"], a["id"]))
    return attribute_performed_failures(out), counts


def _performs(action: dict) -> bool:
    return action["original_type"] in PERFORM_CONSTRUCTS or action.get("task") in PERFORM_CONSTRUCTS


def performed_task(action: dict, children: dict[str, list[dict]]) -> dict | None:
    """The one task a perform construct performs: its only descendant that is not itself a
    perform construct, reached through perform constructs only (None: zero or several)."""
    found, todo, seen = [], list(children.get(action["id"], ())), {action["id"]}
    while todo:
        a = todo.pop()
        if a["id"] in seen:
            continue
        seen.add(a["id"])
        if _performs(a):
            todo += children.get(a["id"], ())
        else:
            found.append(a)
    return found[0] if len(found) == 1 else None


def attribute_performed_failures(actions: list[dict]) -> list[dict]:
    """A failed perform construct fails the task it performs (module docstring): its failures
    move to that task (with `raised_by`), and the task's status becomes `failed`. Only
    classified tasks take them; a construct performing nothing classified keeps its own."""
    children: dict[str, list[dict]] = defaultdict(list)
    for a in actions:
        if a["parent"]:
            children[a["parent"]].append(a)
    for a in actions:
        if a["status"] != "failed" or not _performs(a):
            continue
        task = performed_task(a, children)
        if task is None or "classified_by" not in task:
            continue
        task["status"] = "failed"
        task["failures"] += [dict(f, raised_by=a["id"]) for f in a["failures"]]
        a["failures"] = []
    return actions


#: the type of a failure individual the log gives no rdf:type.
FAILURE_TYPE = "CRAMFailure"


def _chain(a, parent: dict):
    """Ancestors of `a`, nearest first; stops at a repeat (a malformed log's subAction cycle)."""
    seen = {a}
    while a in parent and parent[a] not in seen:
        a = parent[a]
        seen.add(a)
        yield a


def _depth(a, parent: dict) -> int:
    return sum(1 for _ in _chain(a, parent))


def _failure_owners(ctx: _Ctx, parent: dict) -> dict[Any, Any]:
    """Failure individual -> the one action that lists it.

    CRAM may attach one failure to several actions (`eventFailure` on the action that
    failed and on ancestors it propagated to). A failure is one individual, so it is
    listed once — on the innermost (deepest) of those actions, then the earliest, then by
    id — and counted once; every action naming it is still `failed`.
    """
    naming: dict[Any, list] = defaultdict(list)
    for s in ctx.roles["action"]:
        for f in ctx.G.all(s, "eventFailure"):
            naming[f].append(s)

    def rank(a):
        return (-_depth(a, parent), ctx.t(a, "startTime") or 0.0, _id(a))

    return {f: min(acts, key=rank) for f, acts in naming.items()}


def _opt_str(v) -> str | None:
    return None if v is None else str(v)


def experiment_facts(ctx: _Ctx) -> dict[str, Any]:
    """The literals of the log's experiment individuals (`experimentName`, `robot`, `timeStart`, …)."""
    facts: dict[str, Any] = {}
    for e in ctx.roles["experiment"]:
        for prop, values in ctx.G.props.get(e, {}).items():
            literal = next((v for v in values if isinstance(v, rdflib.Literal)), None)
            if literal is not None:
                facts.setdefault(prop, _literal(literal))
    return facts


def _facts(ctx: _Ctx, metadata: tuple[str, bytes] | None) -> dict[str, Any]:
    """Header facts: metadata.xml over the log's own experiment individual."""
    facts = header_facts(experiment_facts(ctx), "log", strict=False)
    if metadata is not None:
        part, data = metadata
        given = header_facts(read_metadata(data, part), part)
        facts = {**facts, **given, "meta": {**facts["meta"], **given["meta"], "metadata_file": part}}
    return facts


def _contact_events(ctx: _Ctx, episode_end: float | None) -> list[dict]:
    G = ctx.G
    out = []
    for s in ctx.roles["contact"]:
        objs = [ctx.object_id(o) for o in G.all(s, "inContact")]
        objs = [o for o in objs if o]
        start, end = ctx.t(s, "startTime"), ctx.t(s, "endTime")
        if len(objs) < 2 or start is None:
            continue
        common = {"objects": objs[:2], "situation": _id(s), "task": _opt_str(G.one(s, "taskContext"))}
        out.append({"id": f"{_id(s)}_contact", "type": "ContactEvent", "time": start, **common})
        still_touching = end is None or (episode_end is not None and end >= episode_end)
        if not still_touching:
            out.append({"id": f"{_id(s)}_leave", "type": "LeavingContactEvent", "time": end, **common})
    return out


def _flow_role(ctx: _Ctx, s, props: tuple[str, ...]) -> str | None:
    for p in props:
        for v in ctx.G.all(s, p):
            oid = ctx.object_id(v)
            if oid:
                return oid
    return None


def _nearest_fluid(fluids: list[str], t: float, contacts: list[dict]) -> str | None:
    def dist(f: str) -> float:
        ts = [c["time"] for c in contacts if c["type"] == "ContactEvent" and f in c["objects"]]
        return min((abs(x - t) for x in ts), default=float("inf"))

    return min(fluids, key=dist) if fluids else None


def _flow_events(ctx: _Ctx, contacts: list[dict]) -> tuple[list[dict], list[dict]]:
    """Flow events, plus flows left as annotations because no fluid could be identified."""
    fluids = [o["id"] for o in ctx.objects.values() if is_a(o["type"], "Fluid")]
    events, leftovers = [], []
    for s in ctx.roles["flow"]:
        start, end = ctx.t(s, "startTime"), ctx.t(s, "endTime")
        if start is None:
            continue
        fluid = _flow_role(ctx, s, FLUID_PROPS)
        inferred = []
        if fluid is None:
            fluid = _nearest_fluid(fluids, start, contacts)
            inferred = ["fluid"] if fluid else []
        if fluid is None:
            leftovers.append(_annotation(ctx, s))
            continue
        source, target = _flow_role(ctx, s, SOURCE_PROPS), _flow_role(ctx, s, TARGET_PROPS)
        base: dict[str, Any] = {
            "type": "FluidFlowEvent",
            "objects": [o for o in (fluid, source, target) if o],
            "fluid": fluid,
            "situation": _id(s),
        }
        base.update({k: v for k, v in (("source", source), ("target", target)) if v})
        if inferred:
            base["inferred"] = inferred
        events.append({"id": f"{_id(s)}_flow_start", "time": start, **base})
        if end is not None and end > start:
            events.append({"id": f"{_id(s)}_flow_end", "time": end, **base})
    return events, leftovers


def _annotation(ctx: _Ctx, s) -> dict[str, Any]:
    objs = []
    for prop in ("objectActedOn", "inContact", "detectedObject"):
        for v in ctx.G.all(s, prop):
            oid = ctx.object_id(v)
            if oid and oid not in objs:
                objs.append(oid)
    start = ctx.t(s, "startTime")
    end = ctx.t(s, "endTime")
    return {
        "id": _id(s),
        "type": _first_type(ctx.G, s),
        "start": start,
        "end": end if end is not None else start,
        "objects": objs,
        "source": SOURCE,
        "task": _opt_str(ctx.G.one(s, "taskContext")),
    }


def _header(ctx: _Ctx, facts: dict[str, Any], name: str | None, start, end) -> dict[str, Any]:
    meta: dict[str, Any] = {"source_format": SOURCE, **facts["meta"]}
    onto = next(iter(ctx.G.g.subjects(RDF.type, OWL.Ontology)), None)
    if onto is not None:
        meta["ontology"] = str(onto)
    readable = meta.get("experiment") or meta.get("experiment_name") or name
    if not readable and onto is not None:
        readable = local_name(onto).rsplit(".", 1)[0]
    return {
        "name": readable or "KnowRob log",
        "agent": facts.get("agent"),
        "environment": None,
        "start": start,
        "end": end,
        "time_origin": "unix" if start is not None and start > 1e8 else "episode",
        "meta": meta,
    }


# --------------------------------------------------------------------------- entry points


#: the base relative IRIs of an uploaded log resolve against (`publicID`): without one rdflib
#: resolves them against the server's working directory (`file:///srv/...` in imported IRIs);
#: a log's own `xml:base` / `@base` still wins
LOG_BASE = "http://import.robomemory.invalid/log/"


def accepts(name: str, head: bytes) -> bool:
    """An OWL/RDF file by its suffix, an XML document declaring RDF by its first bytes, or the
    metadata.xml read with a log."""
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    return (
        name.lower().endswith(SUFFIXES)
        or (text.startswith(b"<") and b"rdf-syntax-ns" in text)
        or is_metadata(name, head)
    )


def _reason(exc: Exception) -> str:
    """A parser error as one readable line: no Python bytes repr of the input."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    text = re.sub(r"b'(?:[^'\\]|\\.)*'", "the input", text)
    text = re.sub(r'b"(?:[^"\\]|\\.)*"', "the input", text)
    return text[:200]


def parse_graph(data: bytes) -> rdflib.Graph:
    """RDF/XML (the legacy logs), falling back to Turtle; InvalidMemory when neither parses."""
    errors = []
    for fmt in ("xml", "turtle"):
        g = rdflib.Graph()
        try:
            g.parse(data=data, format=fmt, publicID=LOG_BASE)
            return g
        except Exception as exc:  # rdflib raises parser-specific exception types
            errors.append(_reason(exc))
    raise InvalidMemory(
        [Violation("", f"not RDF/XML (nor Turtle): {errors[0]}; a KnowRob/CRAM log is an .owl file in RDF/XML")],
        "Invalid KnowRob OWL log",
    )


def import_knowrob_owl(
    data: bytes, name: str | None = None, metadata: tuple[str, bytes] | None = None
) -> dict[str, Any]:
    """A v1 document dict from one legacy KnowRob OWL episodic memory; `name` is the fallback
    memory name (the file stem), `metadata` an optional `(part name, metadata.xml bytes)`."""
    G = _Graph(parse_graph(data))
    if not G.individuals:
        raise InvalidMemory(
            [
                Violation(
                    "",
                    "parsed as RDF but holds no individuals (no actions, events or objects): "
                    "not a KnowRob/CRAM episodic memory log",
                )
            ],
            "Invalid KnowRob OWL log",
        )
    ctx = _Ctx(G, classify(G))
    facts = _facts(ctx, metadata)
    for s in ctx.roles["other"]:
        if any(is_a(t, "PhysicalObject") for t in G.types.get(s, ())) or G.all(s, "designator"):
            ctx.object_id(s)
    actions, failure_counts = _actions(ctx)
    recorded = [t for t in ctx.time.values() if t is not None]
    recorded += [t for s in G.types for p in ("startTime", "endTime") if (t := ctx.t(s, p)) is not None]
    lo, hi = clocks.episode_bounds(facts.get("start"), facts.get("end"), recorded)
    contacts = _contact_events(ctx, hi)
    flows, flow_notes = _flow_events(ctx, contacts)
    annotations = [_annotation(ctx, s) for s in ctx.roles["annotation"]] + flow_notes
    events = sorted(contacts + flows, key=lambda e: (e["time"], e["id"]))
    times = [a["start"] for a in actions] + [a["end"] for a in actions if a["end"] is not None]
    times += [e["time"] for e in events] + [a["start"] for a in annotations]
    times = [t for t in times if t is not None]
    start = lo if lo is not None else min(times, default=0.0)
    end = hi if hi is not None else max(times, default=start)
    start, end = min([start, *times]), max([end, *times])
    header = _header(ctx, facts, name, start, end)
    header["meta"]["failure_counts"] = dict(sorted(failure_counts.items()))
    declared = {k: facts[k] for k in ("start", "end") if facts.get(k) is not None}
    if declared:  # what the log says its times are: `clocks.meet` checks the events against it
        header["meta"]["declared_span"] = declared
    actions = [a for a in actions if a["start"] is not None]
    return {
        "format": FORMAT,
        "memory": header,
        "objects": sorted(ctx.objects.values(), key=lambda o: o["id"]),
        "events": events,
        "actions": actions,
        "motions": [],
        "reasoning": [],
        "contacts": [],
        "annotations": sorted(annotations, key=lambda a: (a["start"], a["id"])),
    }


def split_upload(files: Mapping[str, bytes]) -> tuple[str, bytes, tuple[str, bytes] | None]:
    """(log name, log bytes, (metadata part, bytes) or None) of an upload: the metadata.xml is
    the part named `metadata` / a file `metadata.xml` / an XML document rooted in `<meta-data>`;
    the log is the first other `.owl` (then `.rdf`, …) part, else the first other part."""
    given = {n: d for n, d in files.items() if d}
    meta_parts = [(n, d) for n, d in given.items() if is_metadata(n, d)]
    logs = [(n, d) for n, d in given.items() if not is_metadata(n, d)]
    if not logs:
        detail = "no OWL log in the upload (only a metadata.xml)" if meta_parts else "no file given"
        raise InvalidMemory([Violation("", detail)], "Invalid KnowRob OWL log")
    if len(logs) > 1:  # several logs are several memories: never one kept and the rest dropped
        raise InvalidMemory(
            [Violation(f"/{n}", "one OWL log per memory: import the logs one by one") for n, _ in logs[1:]],
            "Invalid KnowRob OWL log",
        )

    def rank(item: tuple[str, bytes]) -> int:
        return next((i for i, s in enumerate(SUFFIXES) if item[0].lower().endswith(s)), len(SUFFIXES))

    name, data = min(logs, key=rank)
    metadata = None
    if meta_parts:
        part, meta = meta_parts[0]
        metadata = (PurePath(part).name or "metadata", meta)
    return name, data, metadata


def beside(path: Path) -> dict[str, bytes]:
    """Files a log on disk imports with: the metadata.xml in its directory."""
    found = path.parent / FILE_NAME
    return {found.name: found} if found.is_file() and found != path else {}


def import_files(files: Mapping[str, bytes], name: str | None = None) -> Imported:
    """The log and its metadata.xml (`split_upload`), no arrays; `name` (else the log's file
    stem) is the fallback name when neither metadata nor the log names the experiment."""
    fname, data, metadata = split_upload(files)
    stem = PurePath(fname.replace("\\", "/")).name.rsplit(".", 1)[0] if fname else None
    return import_knowrob_owl(data, name or stem or None, metadata), {}


def identity(files: Mapping[str, Part]) -> dict[str, Part]:
    """The log without its metadata.xml: the same log has one id with or without it."""
    data = {n: as_bytes(p) for n, p in files.items()}
    return {n: files[n] for n, d in data.items() if d and not is_metadata(n, d)}


IMPORTER = Importer(SOURCE, accepts, import_files, beside, identity)
