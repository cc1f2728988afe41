"""KnowRob 2 mongodump (`tf.bson`, optional `triples.bson`, `annotations.bson`) -> v1 document.

`tf.bson` holds one document per transform, `{header: {seq, stamp, frame_id}, child_frame_id,
transform: {translation, rotation}}`. Each frame becomes one v1 pose entry per run of samples
with the same parent (a re-parented frame gets several entries, which never overlap in time).
Frame names lose a leading `/` (tf1 style) so `/map` and `map` are one frame; a second sample of
a frame at an identical stamp is dropped (tf2 ignores repeated data the same way); quaternions
off unit length by rounding are normalised, anything further off is rejected, never repaired.

`triples.bson` holds `{s, p, o | v, graph, scope}` statements. DUL/SOMA actions become v1
actions: type from the executed task's rdf:type, time from the time interval's begin/end,
participants, parent from `dul:hasConstituent`/`soma:hasPhase`, failures if stated.
`annotations.bson`: KnowRob's annotation triples (`{s, p, v}`: rdfs:label, rdfs:comment,
SOMA:symbol of entities) become labels and comments of the items and types they name
(`entity_labels`), never episodic annotations; documents with a time of their own are kept as v1
annotations.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path, PurePosixPath
from typing import Any

import bson
import numpy as np

from core.iri import local_name
from core.model import FORMAT
from memories.importers import Imported, Importer, entity_labels
from memories.importers.statements import Statements, action_status
from memories.validation import InvalidMemory, Violation

TITLE = "Invalid KnowRob mongodump"
#: norms within this of 1 are rounding (float32 logging) and get normalised; beyond it is garbage
QUATERNION_REPAIR_TOLERANCE = 1e-3
COLLECTIONS = ("tf", "triples", "annotations")


# --------------------------------------------------------------------------- plumbing


def _fail(problems: list[Violation]) -> InvalidMemory:
    return InvalidMemory(problems, TITLE)


def decode(name: str, data: bytes) -> list[dict[str, Any]]:
    """All documents of one `.bson` dump file."""
    try:
        return bson.decode_all(data)
    except Exception as exc:  # bson raises several unrelated types on corrupt input
        raise _fail([Violation(f"/{name}", f"not a BSON dump: {exc}")]) from exc


def stamp_seconds(stamp: Any) -> float:
    """Unix seconds from a BSON date (naive = UTC), a ROS `{secs, nsecs}` dict or a number."""
    if isinstance(stamp, datetime):
        return (stamp if stamp.tzinfo else stamp.replace(tzinfo=UTC)).timestamp()
    if isinstance(stamp, Mapping):
        secs = stamp.get("secs", stamp.get("sec"))
        nsecs = stamp.get("nsecs", stamp.get("nanosec", 0))
        if isinstance(secs, int | float) and isinstance(nsecs, int | float):
            return float(secs) + float(nsecs) * 1e-9
    if isinstance(stamp, int | float) and not isinstance(stamp, bool) and math.isfinite(stamp):
        return float(stamp)
    raise ValueError(f"not a time stamp: {stamp!r}")


def frame_name(name: Any) -> str:
    """tf1 names start with `/`, tf2 names do not; both denote the same frame."""
    if not isinstance(name, str) or not name.strip("/"):
        raise ValueError(f"not a frame name: {name!r}")
    return name.lstrip("/")


def json_safe(value: Any) -> Any:
    """BSON values (ObjectId, dates, Int64, bytes) as JSON values."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, datetime):
        return stamp_seconds(value)
    if isinstance(value, bool | str) or value is None:
        return value
    if isinstance(value, int | float):
        return value if math.isfinite(value) else None
    return str(value)


# --------------------------------------------------------------------------- tf


@dataclass
class TfSeries:
    frame: str
    parent: str
    t: np.ndarray
    position: np.ndarray
    orientation: np.ndarray


@dataclass
class TfStats:
    documents: int = 0
    duplicate_stamps: int = 0
    normalised_quaternions: int = 0


def _tf_row(name: str, i: int, doc: Mapping[str, Any]) -> tuple[str, str, float, list[float]]:
    where = f"/{name}/{i}"
    try:
        header = doc["header"]
        parent = frame_name(header["frame_id"])
        child = frame_name(doc["child_frame_id"])
        t = stamp_seconds(header["stamp"])
        tr, rot = doc["transform"]["translation"], doc["transform"]["rotation"]
        values = [float(tr[k]) for k in "xyz"] + [float(rot[k]) for k in "xyzw"]
    except (KeyError, TypeError, ValueError) as exc:
        raise _fail([Violation(where, f"not a tf document: {exc!r}")]) from exc
    if parent == child:
        raise _fail([Violation(f"{where}/child_frame_id", f"frame {child!r} is its own parent")])
    if not all(math.isfinite(v) for v in values):
        raise _fail([Violation(f"{where}/transform", "must be finite numbers")])
    return child, parent, t, values


def _check_quaternions(q: np.ndarray, where: list[str], stats: TfStats) -> np.ndarray:
    norms = np.linalg.norm(q, axis=1)
    bad = np.abs(norms - 1.0) > QUATERNION_REPAIR_TOLERANCE
    if bad.any():
        k = int(np.argmax(bad))
        raise _fail([Violation(f"{where[k]}/transform/rotation", f"quaternion norm {norms[k]:.6g} is not 1")])
    off = norms != 1.0
    stats.normalised_quaternions += int(off.sum())
    return np.where(off[:, None], q / norms[:, None], q)


def _runs(parents: list[str]) -> list[tuple[int, int]]:
    """Index ranges [a, b) of consecutive equal parents."""
    out, a = [], 0
    for k in range(1, len(parents) + 1):
        if k == len(parents) or parents[k] != parents[a]:
            out.append((a, k))
            a = k
    return out


def tf_series(files: Iterable[tuple[str, list[dict[str, Any]]]], stats: TfStats) -> list[TfSeries]:
    """Per frame and parent run, the time-ordered samples of some tf dumps."""
    by_frame: dict[str, list[tuple[float, int, str, list[float], str]]] = {}
    order = 0
    for name, docs in files:
        for i, doc in enumerate(docs):
            child, parent, t, values = _tf_row(name, i, doc)
            by_frame.setdefault(child, []).append((t, order, parent, values, f"/{name}/{i}"))
            order += 1
            stats.documents += 1
    out = []
    for frame in sorted(by_frame):
        rows = sorted(by_frame[frame], key=lambda r: (r[0], r[1]))
        kept = [r for k, r in enumerate(rows) if k == 0 or r[0] != rows[k - 1][0]]
        stats.duplicate_stamps += len(rows) - len(kept)
        t = np.array([r[0] for r in kept])
        v = np.array([r[3] for r in kept], dtype=np.float64)
        q = _check_quaternions(v[:, 3:], [r[4] for r in kept], stats)
        for a, b in _runs([r[2] for r in kept]):
            out.append(TfSeries(frame, kept[a][2], t[a:b], v[a:b, :3].copy(), q[a:b].copy()))
    return out


# --------------------------------------------------------------------------- triples


GENERIC_TYPES = {"NamedIndividual", "Thing", "Action", "Task", "Event", "Object", "PhysicalObject", "TimeInterval"}
PARENT_PROPS = {"hasConstituent", "hasPhase", "hasSubAction", "subAction"}
CHILD_PROPS = {"isConstituentOf", "isPhaseOf"}
#: participant properties and the role they imply (the ontology's class, as `role` filters expect)
PARTICIPANT_PROPS = {
    "hasParticipant": None,
    "involvesAgent": "AgentRole",
    "hasAgent": "AgentRole",
    "isPerformedBy": "AgentRole",
}
FAILURE_PROPS = {"hasFailure", "eventFailure", "failure"}
STATES = {"Failed": "failed", "Succeeded": "succeeded", "Active": "active", "Cancelled": "cancelled"}


class Graph(Statements):
    """A dump's triples: subject -> local property name -> values, with IRIs kept for identity."""

    def __init__(self, docs: Iterable[Mapping[str, Any]]):
        super().__init__()
        for d in docs:
            s, p = d.get("s"), d.get("p")
            o = d["o"] if "o" in d else d.get("v")
            if s is None or p is None or o is None:
                continue
            self.add(str(s), local_name(p), o)

    def types(self, s: str) -> list[str]:
        return [local_name(o) for o in self.values(s, "type")]

    def specific_type(self, s: str) -> str | None:
        return next((t for t in self.types(s) if t not in GENERIC_TYPES), None)

    def number(self, s: str, prop: str) -> float | None:
        for v in self.values(s, prop):
            try:
                return stamp_seconds(v) if not isinstance(v, str) else float(v)
            except ValueError:
                continue
        return None

    def subjects(self) -> list[str]:
        return [str(s) for s in self.props]


def _interval(g: Graph, action: str) -> tuple[float | None, float | None]:
    for ti in g.values(action, "hasTimeInterval"):
        begin, end = g.number(str(ti), "hasIntervalBegin"), g.number(str(ti), "hasIntervalEnd")
        if begin is not None:
            return begin, end
    return g.number(action, "hasIntervalBegin"), g.number(action, "hasIntervalEnd")


def _is_action(g: Graph, s: str) -> bool:
    return "Action" in g.types(s) or bool(g.values(s, "executesTask"))


def _action_type(g: Graph, s: str) -> tuple[str, str | None]:
    for task in g.values(s, "executesTask"):
        kind = g.specific_type(str(task))
        if kind:
            return kind, local_name(task)
    tasks = g.values(s, "executesTask")
    return g.specific_type(s) or "Action", local_name(tasks[0]) if tasks else None


def _status(g: Graph, s: str, end: float | None, failures: list[dict[str, Any]]) -> str:
    states = (
        status
        for state in g.values(s, "hasExecutionState")
        for key, status in STATES.items()
        if key in local_name(state)
    )
    return action_status(next(states, None), bool(failures), end)


def _failures(g: Graph, s: str, start: float, end: float | None) -> list[dict[str, Any]]:
    out = []
    for prop in FAILURE_PROPS:
        for f in g.values(s, prop):
            iri = str(f)
            time = g.number(iri, "hasIntervalBegin")
            if time is None:
                time = end if end is not None else start
            out.append({"id": local_name(iri), "type": g.specific_type(iri) or "Failure", "time": time, "iri": iri})
    return out


def _object(g: Graph, iri: str) -> dict[str, Any]:
    obj: dict[str, Any] = {"id": local_name(iri), "type": g.specific_type(iri) or "PhysicalObject", "iri": iri}
    for prop in ("hasBaseLinkName", "frameName", "hasFrameName"):
        for v in g.values(iri, prop):
            if isinstance(v, str) and v.strip("/"):
                obj["frame"] = frame_name(v)
    return obj


def _task_role(g: Graph, obj: str, tasks: list[Any]) -> str | None:
    """The role `obj` plays in the action: KnowRob 2 states `obj dul:hasRole R` and
    `task dul:isTaskOf R` (R typed by a role class such as `soma:AgentRole`)."""
    task_roles = {str(r) for t in tasks for r in g.values(str(t), "isTaskOf")}
    for r in g.values(obj, "hasRole"):
        if str(r) in task_roles:
            return g.specific_type(str(r))
    return None


def actions_from_triples(docs: Iterable[Mapping[str, Any]]) -> tuple[list[dict], list[dict], int]:
    """(actions, objects, number of actions skipped for want of a begin time)."""
    g = Graph(docs)
    parent_of: dict[str, str] = {}
    for s in g.subjects():
        for prop in PARENT_PROPS:
            for child in g.values(s, prop):
                parent_of[str(child)] = s
        for prop in CHILD_PROPS:
            for parent in g.values(s, prop):
                parent_of[s] = str(parent)
    actions, objects, skipped = [], {}, 0
    for s in sorted(x for x in g.subjects() if _is_action(g, x)):
        start, end = _interval(g, s)
        if start is None:
            skipped += 1
            continue
        kind, task = _action_type(g, s)
        roles: dict[str, str | None] = {}  # object id -> role; one entry per object
        for prop, implied in PARTICIPANT_PROPS.items():
            for o in g.values(s, prop):
                objects.setdefault(str(o), _object(g, str(o)))
                role = _task_role(g, str(o), g.values(s, "executesTask")) or implied
                roles[local_name(o)] = roles.get(local_name(o)) or role
        participants = [{"object": o, **({"role": r} if r else {})} for o, r in roles.items()]
        failures = _failures(g, s, start, end)
        action = {"id": local_name(s), "type": kind, "start": start, "status": _status(g, s, end, failures), "iri": s}
        action.update({k: v for k, v in (("end", end), ("task", task)) if v is not None})
        action.update({"participants": participants, "failures": failures})
        if s in parent_of:
            action["parent"] = local_name(parent_of[s])
        actions.append(action)
    known = {a["id"] for a in actions}
    for a in actions:
        if a.get("parent") not in known:
            a.pop("parent", None)
    return actions, list(objects.values()), skipped


# --------------------------------------------------------------------------- annotations


def annotation_items(docs: list[dict[str, Any]], start: float, end: float, objects: set[str]) -> list[dict]:
    out = []
    for i, d in enumerate(docs):
        item = json_safe({k: v for k, v in d.items() if k != "_id"})
        a = item.pop("start", item.pop("time", start))
        b = item.pop("end", a)
        names = [str(o) for o in item.pop("objects", [])] if isinstance(item.get("objects"), list) else []
        out.append(
            {
                **item,
                "id": str(d.get("_id", f"annotation{i}")),
                "type": str(item.pop("type", "Annotation")),
                "start": float(a) if isinstance(a, int | float) else start,
                "end": float(b) if isinstance(b, int | float) else end,
                "objects": [o for o in names if o in objects],
                **({"object_names": names} if any(o not in objects for o in names) else {}),
            }
        )
    return out


# --------------------------------------------------------------------------- entry points


def _collection(path: str) -> str | None:
    stem = PurePosixPath(path.replace("\\", "/")).name
    for c in COLLECTIONS:
        if stem == f"{c}.bson":
            return c
    return None


def _collection_of(docs: list[dict[str, Any]]) -> str | None:
    """Which collection an unnamed dump (a raw body) holds, from its first document's keys."""
    first = docs[0] if docs else {}
    if "child_frame_id" in first and "transform" in first:
        return "tf"
    if "s" in first and "p" in first:
        return "triples"
    return None


BSON_TYPES = frozenset([*range(0x01, 0x14), 0x7F, 0xFF])
HOW_TO_SEND = (
    "send the dump's files as multipart parts named by their file names (curl -F tf.bson=@tf.bson "
    "-F triples.bson=@triples.bson), a raw tf.bson body, or load the dump folder with `robomemory load DIR`"
)


def _metadata_of(path: str) -> str | None:
    """The collection whose `<collection>.metadata.json` (indexes, options) mongodump wrote."""
    stem = PurePosixPath(path.replace("\\", "/")).name
    return next((c for c in COLLECTIONS if stem == f"{c}.metadata.json"), None)


def _looks_like_dump(head: bytes) -> bool:
    """Bytes that start like a BSON document of tf or triples (a raw body has no file name)."""
    if len(head) < 5:
        return False
    size = int.from_bytes(head[:4], "little")
    looks_like_tf_or_triples = b"child_frame_id" in head or b"\x02p\x00" in head
    return 5 <= size <= 16 * 1024 * 1024 and head[4] in BSON_TYPES and looks_like_tf_or_triples


def accepts(name: str, head: bytes) -> bool:
    """A dump file of one of the collections read (`tf.bson`, `triples.bson`, …) or its
    `.metadata.json`, or bytes under another name that start like a tf or triples dump."""
    if _collection(name) is not None or _metadata_of(name) is not None:
        return True
    if name.lower().endswith((".owl", ".bag", ".mcap", ".db3", ".json", ".yaml")):
        return False
    return _looks_like_dump(head)


def _default_name(files: Mapping[str, bytes]) -> str:
    parts = [PurePosixPath(k.replace("\\", "/")).parts for k in files]
    if parts and all(len(p) > 1 for p in parts) and len({p[0] for p in parts}) == 1:
        return parts[0][0]
    return "KnowRob mongodump"


def import_files(files: Mapping[str, bytes], name: str | None = None) -> Imported:
    """v1 document and `.npz`-named pose arrays from dump files (keys: file names or paths)."""
    by_kind: dict[str, list[tuple[str, list[dict[str, Any]]]]] = {c: [] for c in COLLECTIONS}
    ignored, metadata = [], []
    for path in sorted(files):
        if _metadata_of(path) is not None:  # indexes and options of a collection: nothing to import
            metadata.append(path)
            continue
        kind = _collection(path)
        if kind is not None:
            by_kind[kind].append((path, decode(path, files[path])))
            continue
        docs = decode(path or "body", files[path])
        kind = _collection_of(docs)
        if kind is None:
            ignored.append(path or "(body)")
        else:  # a dump under another name (a raw body): known by its documents
            by_kind[kind].append((path or f"{kind}.bson", docs))
    if ignored:
        dumps = ", ".join(f"{c}.bson" for c in COLLECTIONS)
        raise _fail([Violation(f"/{p}", f"{p!r} is not one of the dump's {dumps}; {HOW_TO_SEND}") for p in ignored])
    if not by_kind["tf"]:
        listed = ", ".join(sorted(files)) or "none"
        raise _fail([Violation("", f"no tf.bson among the files ({listed}); {HOW_TO_SEND}")])
    stats = TfStats()
    series = tf_series(by_kind["tf"], stats)
    actions, objects, skipped = actions_from_triples(d for _, docs in by_kind["triples"] for d in docs)
    times = [s.t[0] for s in series] + [s.t[-1] for s in series]
    times += [a["start"] for a in actions] + [a["end"] for a in actions if "end" in a]
    start, end = float(min(times)), float(max(times))
    arrays: dict[str, np.ndarray] = {}
    poses = []
    for i, s in enumerate(series):
        prefix = f"tf/{i}"
        arrays.update({f"{prefix}/t": s.t, f"{prefix}/position": s.position, f"{prefix}/orientation": s.orientation})
        poses.append({"frame": s.frame, "parent": s.parent, "npz": prefix})
    notes = [d for _, docs in by_kind["annotations"] for d in docs]
    # only notes with a time of their own are about the episode; KnowRob's are labels of entities
    episodic = [d for d in notes if entity_labels.is_episodic(d)]
    annotations = annotation_items(episodic, start, end, {o["id"] for o in objects})
    meta = {
        "source": "knowrob-mongodump",
        "files": sorted(p for kind in by_kind.values() for p, _ in kind),
        "metadata_files": metadata,
        "tf_documents": stats.documents,
        "dropped_duplicate_stamps": stats.duplicate_stamps,
        "normalised_quaternions": stats.normalised_quaternions,
        "actions_without_begin": skipped,
    }
    doc = {
        "format": FORMAT,
        "memory": {
            "name": name or _default_name(files),
            "start": start,
            "end": end,
            "time_origin": "unix",
            "meta": meta,
        },
        "objects": objects,
        "actions": actions,
        "annotations": annotations,
        "poses": poses,
    }
    if notes:
        entity_labels.apply(doc, notes)
    return doc, arrays


#: a pose source: its tf joins an OWL narrative given with it (its triples are a narrative of their own)
def dump_name(path: Path) -> str | None:
    """The name of the recording a dump file belongs to, from mongodump's layout
    `OUT/DB/COLLECTION.bson` (with `COLLECTION.metadata.json` beside it): OUT, or the folder
    above OUT when OUT is only named for what it dumps (`NEEM_1/tf/roslog/tf.bson` -> NEEM_1).
    None for a file not in that layout."""
    path = path.resolve()
    if not path.with_name(path.name.removesuffix(".bson") + ".metadata.json").exists():
        return None
    ancestors = path.parents  # DB, OUT, above
    if len(ancestors) < 3:
        return None
    out = ancestors[1]
    if out.name.lower() in {"dump", *COLLECTIONS} and len(ancestors) > 3 and ancestors[2].name:
        out = ancestors[2]
    return out.name or None


IMPORTER = Importer("knowrob-mongodump", accepts, import_files, named=dump_name, role="poses")
