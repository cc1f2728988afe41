"""Validation of v1 documents: every problem is reported with a JSON pointer (RFC 6901).

Validation is total before anything is stored: `parse_memory` either returns a complete
`Memory` or raises `InvalidMemory` listing all problems it found, so ingestion is
all-or-nothing. Big numeric arrays are checked with numpy, not pydantic, so a million samples
validate in milliseconds.
"""

from __future__ import annotations

import json
import math
import re
import uuid
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from core.model import FORMAT, GeometryTrack, Memory, PoseSegment
from memories.schema import MemoryDocument

QUATERNION_TOLERANCE = 1e-6
#: the text escapes that can decode to a NUL or a lone surrogate (`\u0000`, `\ud800`-`\udfff`)
_SUSPECT_ESCAPE = re.compile(rb"\\u(?:0000|[dD][89a-fA-F][0-9a-fA-F]{2})")
#: deepest nesting of JSON arrays/objects accepted; deeper input would exhaust the recursion of
#: the JSON decoder, pydantic and the store encoders (a 500 instead of a problem+json 4xx).
MAX_DEPTH = 64
#: integers must fit in 64 bits: BSON (the MongoDB backend) cannot store wider ones.
INT64 = (-(2**63), 2**63 - 1)


@dataclass(frozen=True)
class Violation:
    """One broken rule of the v1 format, at an RFC 6901 pointer into the document."""

    pointer: str
    message: str

    def as_dict(self) -> dict[str, str]:
        return {"pointer": self.pointer, "detail": self.message}


class InvalidMemory(ValueError):
    """The upload cannot be stored; `problems` says where and why."""

    def __init__(self, problems: list[Violation], title: str = "Invalid episodic memory"):
        super().__init__(f"{title}: " + "; ".join(f"{p.pointer or '/'}: {p.message}" for p in problems))
        self.problems = problems
        self.title = title


class TooLarge(InvalidMemory):
    """Valid, but beyond a configured bound (samples, decompressed size): a 413 upstream."""


@dataclass(frozen=True)
class Limits:
    """Bounds on one upload (the service fills them from its settings; None: unbounded)."""

    max_samples: int | None = None
    max_xml_entity_bytes: int = 16 * 1024 * 1024
    #: bytes an import may decompress or unpack to (bag and MCAP chunks, archive members)
    max_decompressed_bytes: int | None = None
    #: decompressed bytes per uploaded byte, beyond `decompression_allowance` (None: no ratio bound)
    max_decompression_ratio: float | None = None
    #: bytes any upload may decompress to whatever its ratio
    decompression_allowance: int = 64 * 1024 * 1024
    #: bytes one bag or MCAP chunk (or compressed message) may decompress to: the reader holds it whole
    max_chunk_bytes: int | None = None
    #: members one archive (a zipped or tarred bag folder) may hold
    max_archive_members: int = 10_000
    #: charged with the bytes an import holds as it reads (the service's process-wide budget);
    #: raises `memories.inflate.Busy` (or a TooLarge) when they do not fit
    reserve: Callable[[int], None] | None = None


def text_problem(text: str) -> str | None:
    """Why a string cannot be stored and served faithfully (None: it can): NUL characters break
    BSON keys and C strings, lone surrogates cannot be encoded as UTF-8 at all."""
    if "\x00" in text:
        return "must not contain NUL characters (\\u0000)"
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        return f"holds a lone surrogate ({text[exc.start]!r} at character {exc.start}), which is not valid Unicode"
    return None


def check_text(value: Any) -> list[Violation]:
    """A pointed violation for every key or string in `value` that `text_problem` refuses."""
    found: list[Violation] = []
    stack: list[tuple[tuple[Any, ...], Any]] = [((), value)]
    while stack:
        path, node = stack.pop()
        if isinstance(node, str):
            why = text_problem(node)
            if why:
                found.append(Violation(pointer(*path), why))
        elif isinstance(node, dict):
            for k, v in node.items():
                why = text_problem(k) if isinstance(k, str) else None
                if why:
                    found.append(Violation(pointer(*path, k.encode("utf-8", "replace").decode()), f"key {why}"))
                else:
                    stack.append(((*path, k), v))
        elif isinstance(node, list):
            stack.extend(((*path, i), v) for i, v in enumerate(node))
    return sorted(found, key=lambda v: v.pointer)


def pointer(*parts: Any) -> str:
    """JSON pointer from path parts, escaping `~` and `/` as RFC 6901 says."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in parts)


def loads(body: bytes | str) -> Any:
    """Decode JSON. `NaN`/`Infinity` literals decode to floats so that validation can reject
    them with a pointer to the field that holds them."""
    if isinstance(body, bytes | bytearray) and not body.strip():
        raise InvalidMemory([Violation("", "the request body is empty")], "Empty body")
    if isinstance(body, str) and not body.strip():
        raise InvalidMemory([Violation("", "the request body is empty")], "Empty body")
    try:
        value = json.loads(body)
    except RecursionError as exc:
        raise InvalidMemory([Violation("", f"nested deeper than {MAX_DEPTH} levels")], "Invalid JSON") from exc
    except (ValueError, UnicodeDecodeError) as exc:
        raise InvalidMemory([Violation("", f"not valid JSON: {exc}")], "Invalid JSON") from exc
    raw = body if isinstance(body, bytes | bytearray) else body.encode("utf-8", "surrogatepass")
    if _SUSPECT_ESCAPE.search(raw):  # rare: only then walk the document for the offending text
        problems = check_text(value)
        if problems:
            raise InvalidMemory(problems, "Invalid text")
    return value


# --------------------------------------------------------------------------- arrays


def _array(value: Any, where: str, width: int | None, problems: list[Violation]) -> np.ndarray | None:
    """A finite float64 array of shape (n,) or (n, width), or None with a problem added."""
    if isinstance(value, np.ndarray) and value.dtype.kind not in "iuf":
        problems.append(Violation(where, f"must hold real numbers, not dtype {value.dtype}"))
        return None
    if isinstance(value, list) and _holds_bool(value):
        problems.append(Violation(where, "must hold numbers, not true/false"))
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        shape = f" triples/quads ({width})" if width else ""
        problems.append(Violation(where, "must be an array of numbers" + shape))
        return None
    expected = 1 if width is None else 2
    if arr.ndim != expected or (width is not None and arr.shape[1] != width):
        if arr.size == 0 and arr.ndim == 1:
            return arr.reshape(0, width) if width else arr
        problems.append(Violation(where, f"must have shape (n{', ' + str(width) if width else ''})"))
        return None
    bad = ~np.isfinite(arr)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        problems.append(Violation(f"{where}/{row}", "must be a finite number (no NaN or infinity)"))
        return None
    return arr


def _holds_bool(value: list[Any]) -> bool:
    """Whether a JSON list of numbers (or of rows of numbers) holds a `true`/`false`, which numpy
    would silently read as 1.0/0.0 (`map(type, …)` keeps the scan in C)."""
    if bool in map(type, value):
        return True
    return any(bool in map(type, row) for row in value if type(row) is list)


def _times(value: Any, where: str, problems: list[Violation]) -> np.ndarray | None:
    t = _array(value, where, None, problems)
    if t is None:
        return None
    if t.size == 0:
        problems.append(Violation(where, "must hold at least one time stamp"))
        return None
    steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0)) + 1
        problems.append(Violation(f"{where}/{k}", "time stamps must be strictly increasing"))
        return None
    return t


def _same_length(arr: np.ndarray | None, n: int, where: str, problems: list[Violation]) -> bool:
    if arr is None:
        return False
    if arr.shape[0] != n:
        problems.append(Violation(where, f"has {arr.shape[0]} samples but `t` has {n}"))
        return False
    return True


def _source(entry: Mapping[str, Any], name: str, arrays: Mapping[str, np.ndarray]) -> Any:
    prefix = entry.get("npz")
    if prefix is None:
        return entry.get(name)
    return arrays.get(f"{prefix}/{name}")


def _pose_segment(
    i: int, entry: Mapping[str, Any], arrays: Mapping[str, np.ndarray], problems: list[Violation]
) -> PoseSegment | None:
    base = pointer("poses", i)
    missing = [k for k in ("t", "position", "orientation") if _source(entry, k, arrays) is None]
    if missing:
        where = f"npz part `{entry['npz']}/…`" if entry.get("npz") else "the entry"
        problems.extend(Violation(f"{base}/{k}", f"missing from {where}") for k in missing)
        return None
    t = _times(_source(entry, "t", arrays), f"{base}/t", problems)
    pos = _array(_source(entry, "position", arrays), f"{base}/position", 3, problems)
    quat = _array(_source(entry, "orientation", arrays), f"{base}/orientation", 4, problems)
    if t is None:
        return None
    ok_pos = _same_length(pos, len(t), f"{base}/position", problems)
    ok_quat = _same_length(quat, len(t), f"{base}/orientation", problems)
    if not (ok_pos and ok_quat):
        return None
    norms = np.linalg.norm(quat, axis=1)
    off = np.abs(norms - 1.0) > QUATERNION_TOLERANCE
    if off.any():
        k = int(np.argmax(off))
        problems.append(
            Violation(f"{base}/orientation/{k}", f"quaternion norm {norms[k]:.9f} is not 1 (±{QUATERNION_TOLERANCE})")
        )
        return None
    return PoseSegment(entry["frame"], entry["parent"], t, pos, quat)


def _geometry_track(
    i: int, entry: Mapping[str, Any], arrays: Mapping[str, np.ndarray], problems: list[Violation]
) -> GeometryTrack | None:
    base = pointer("geometry", i)
    raw_t = _source(entry, "t", arrays)
    if raw_t is None:
        problems.append(Violation(f"{base}/t", "missing"))
        return None
    t = _times(raw_t, f"{base}/t", problems)
    cols: dict[str, np.ndarray | None] = {}
    for name in ("aabb_min", "aabb_max", "centroid"):
        raw = _source(entry, name, arrays)
        if raw is not None:
            cols[name] = _array(raw, f"{base}/{name}", 3, problems)
    if not cols:
        problems.append(Violation(base, "needs `aabb_min` and `aabb_max`, or `centroid`"))
        return None
    if ("aabb_min" in cols) != ("aabb_max" in cols):
        problems.append(Violation(base, "`aabb_min` and `aabb_max` go together"))
        return None
    if t is None or not all(_same_length(a, len(t), f"{base}/{k}", problems) for k, a in cols.items()):
        return None
    if "aabb_min" in cols:
        inverted = (cols["aabb_min"] > cols["aabb_max"]).any(axis=1)
        if inverted.any():
            problems.append(Violation(f"{base}/aabb_min/{int(np.argmax(inverted))}", "exceeds `aabb_max`"))
            return None
    extra = {k: v for k, v in entry.items() if k not in ("object", "t", "npz", *cols)}
    return GeometryTrack(entry["object"], t, cols.get("aabb_min"), cols.get("aabb_max"), cols.get("centroid"), extra)


# ------------------------------------------------------------------- cross-references


def _all_ids(doc: Mapping[str, Any]) -> Iterable[tuple[str, str]]:
    for kind in ("objects", "events", "actions", "motions", "reasoning", "annotations"):
        for i, item in enumerate(doc.get(kind) or []):
            yield pointer(kind, i, "id"), item["id"]
    for i, action in enumerate(doc.get("actions") or []):
        for j, failure in enumerate(action.get("failures") or []):
            yield pointer("actions", i, "failures", j, "id"), failure["id"]


def _check_unique_ids(doc: Mapping[str, Any], problems: list[Violation]) -> None:
    seen: dict[str, str] = {}
    for where, ident in _all_ids(doc):
        if ident in seen:
            problems.append(Violation(where, f"duplicate id {ident!r} (first at {seen[ident]})"))
        else:
            seen[ident] = where


def _references(doc: Mapping[str, Any]) -> Iterable[tuple[str, str, str]]:
    """(pointer, referenced id, kind it must be) for every cross-reference of v1."""
    for i, o in enumerate(doc.get("objects") or []):
        for j, part in enumerate(o.get("parts") or []):
            yield pointer("objects", i, "parts", j), part, "objects"
    for i, e in enumerate(doc.get("events") or []):
        for j, ob in enumerate(e["objects"]):
            yield pointer("events", i, "objects", j), ob, "objects"
        for key in ("fluid", "source", "target"):
            if e.get(key) is not None:
                yield pointer("events", i, key), e[key], "objects"
    for i, a in enumerate(doc.get("actions") or []):
        if a.get("parent") is not None:
            yield pointer("actions", i, "parent"), a["parent"], "actions"
        for j, p in enumerate(a.get("participants") or []):
            yield pointer("actions", i, "participants", j, "object"), p["object"], "objects"
    for i, m in enumerate(doc.get("motions") or []):
        yield pointer("motions", i, "part_moved"), m["part_moved"], "objects"
    for i, r in enumerate(doc.get("reasoning") or []):
        if r.get("action") is not None:
            yield pointer("reasoning", i, "action"), r["action"], "actions"
    for i, c in enumerate(doc.get("contacts") or []):
        for j, ob in enumerate(c["objects"]):
            yield pointer("contacts", i, "objects", j), ob, "objects"
    for i, a in enumerate(doc.get("annotations") or []):
        for j, ob in enumerate(a.get("objects") or []):
            yield pointer("annotations", i, "objects", j), ob, "objects"
    for i, g in enumerate(doc.get("geometry") or []):
        yield pointer("geometry", i, "object"), g["object"], "objects"


def _check_references(doc: Mapping[str, Any], problems: list[Violation]) -> None:
    known = {kind: {x["id"] for x in doc.get(kind) or []} for kind in ("objects", "actions")}
    for where, ref, kind in _references(doc):
        if ref not in known[kind]:
            problems.append(Violation(where, f"{ref!r} is not one of the memory's {kind}"))


def _check_intervals(doc: Mapping[str, Any], problems: list[Violation]) -> None:
    header = doc["memory"]
    if header["end"] < header["start"]:
        problems.append(Violation("/memory/end", "ends before the memory starts"))
    for kind in ("actions", "motions", "reasoning", "annotations"):
        for i, item in enumerate(doc.get(kind) or []):
            if item.get("end") is not None and item["end"] < item["start"]:
                problems.append(
                    Violation(pointer(kind, i, "end"), f"ends ({item['end']}) before it starts ({item['start']})")
                )
    for i, c in enumerate(doc.get("contacts") or []):
        for j, (t0, t1) in enumerate(c["intervals"]):
            if t1 < t0:
                problems.append(Violation(pointer("contacts", i, "intervals", j), "ends before it starts"))


def _number_problem(value: Any) -> str | None:
    """Why a scalar cannot be stored faithfully by every backend (None: it can)."""
    if isinstance(value, float) and not math.isfinite(value):
        return "must be a finite number (no NaN or infinity)"
    if isinstance(value, int) and not isinstance(value, bool) and not INT64[0] <= value <= INT64[1]:
        return "integers must fit in 64 bits"
    return None


def _walk_problems(value: Any) -> Iterable[tuple[tuple[Any, ...], str]]:
    """(path, message) for every bad number, unstorable text and nesting deeper than `MAX_DEPTH`.

    Iterative, so a deep document cannot exhaust the interpreter's recursion limit here."""
    stack: list[tuple[tuple[Any, ...], Any]] = [((), value)]
    while stack:
        path, node = stack.pop()
        if isinstance(node, dict | list):
            if len(path) >= MAX_DEPTH:
                yield path, f"nested deeper than {MAX_DEPTH} levels"
                continue
            children = node.items() if isinstance(node, dict) else enumerate(node)
            for k, v in children:
                why = text_problem(k) if isinstance(k, str) else None
                if why:
                    yield (*path, k.encode("utf-8", "replace").decode()), f"key {why}"
                else:
                    stack.append(((*path, k), v))
        else:
            message = text_problem(node) if isinstance(node, str) else _number_problem(node)
            if message:
                yield path, message


def _check_numbers(doc: Mapping[str, Any]) -> list[Violation]:
    """Free-form fields (meta, params, extra keys) must be storable numbers, as shallow as any
    backend can encode; checked before pydantic, which has recursion limits of its own."""
    found = sorted(_walk_problems(dict(doc)), key=lambda pm: [str(p) for p in pm[0]])
    return [Violation(pointer(*path), message) for path, message in found]


def _check_object_boxes(doc: Mapping[str, Any], problems: list[Violation]) -> None:
    for i, o in enumerate(doc.get("objects") or []):
        box = o.get("aabb")
        if box and any(lo > hi for lo, hi in zip(box["min"], box["max"], strict=True)):
            problems.append(Violation(pointer("objects", i, "aabb", "min"), "exceeds `aabb.max`"))


def _check_action_tree(doc: Mapping[str, Any], problems: list[Violation]) -> None:
    parent = {a["id"]: a.get("parent") for a in doc.get("actions") or []}
    for i, a in enumerate(doc.get("actions") or []):
        seen, node = {a["id"]}, a.get("parent")
        while node is not None and node in parent:
            if node in seen:
                problems.append(Violation(pointer("actions", i, "parent"), "the action tree has a cycle here"))
                break
            seen.add(node)
            node = parent[node]


def _check_frame_segments(segments: list[tuple[int, PoseSegment]], problems: list[Violation]) -> None:
    """A frame may be re-parented over time, but its entries must not overlap in time."""
    by_frame: dict[str, list[tuple[int, PoseSegment]]] = {}
    for i, seg in segments:
        by_frame.setdefault(seg.frame, []).append((i, seg))
    for entries in by_frame.values():
        entries.sort(key=lambda e: e[1].t[0])
        for (_, a), (j, b) in zip(entries, entries[1:], strict=False):
            if b.t[0] <= a.t[-1]:
                problems.append(
                    Violation(pointer("poses", j, "t", 0), f"overlaps another entry of frame {b.frame!r} in time")
                )


# ------------------------------------------------------------------------ entry point


def _pydantic_problems(err: ValidationError) -> list[Violation]:
    return [Violation(pointer(*e["loc"]), str(e["msg"]).removeprefix("Value error, ")) for e in err.errors()]


def _restore_null_extras(model: BaseModel, dumped: dict[str, Any]) -> None:
    """Put back extra keys whose value is null: `exclude_none` is meant for the optional fields
    of v1, not for user keys, which must survive upload -> export unchanged."""
    for key, value in (model.model_extra or {}).items():
        if value is None:
            dumped[key] = None
    for name in type(model).model_fields:
        value = getattr(model, name)
        if isinstance(value, BaseModel) and isinstance(dumped.get(name), dict):
            _restore_null_extras(value, dumped[name])
        elif isinstance(value, list) and isinstance(dumped.get(name), list):
            for sub, out in zip(value, dumped[name], strict=False):
                if isinstance(sub, BaseModel) and isinstance(out, dict):
                    _restore_null_extras(sub, out)


def _strip_arrays(entries: list[Any], keys: tuple[str, ...]) -> list[Any]:
    return [{k: v for k, v in e.items() if k not in keys} if isinstance(e, dict) else e for e in entries]


def _samples(entries: Any, arrays: Mapping[str, np.ndarray]) -> Iterable[tuple[int, int]]:
    """(entry index, sample count) of pose or geometry entries, before anything is converted."""
    for i, entry in enumerate(entries if isinstance(entries, list) else []):
        if not isinstance(entry, dict):
            continue
        t = arrays.get(f"{entry['npz']}/t") if isinstance(entry.get("npz"), str) else entry.get("t")
        if isinstance(t, list):
            yield i, len(t)
        elif isinstance(t, np.ndarray) and t.ndim >= 1:
            yield i, t.shape[0]


def _check_sample_count(raw: Mapping[str, Any], arrays: Mapping[str, np.ndarray], limit: int) -> None:
    total = 0
    for kind in ("poses", "geometry"):
        for i, n in _samples(raw.get(kind), arrays):
            total += n
            if total > limit:
                detail = f"the upload holds more than {limit} pose and geometry samples (ROBOMEMORY_MAX_SAMPLES)"
                raise TooLarge([Violation(pointer(kind, i, "t"), detail)], "Too many samples")


def parse_memory(raw: Any, arrays: Mapping[str, np.ndarray] | None = None, *, limits: Limits | None = None) -> Memory:
    """Validate a decoded v1 document (and its `.npz` arrays) into a `Memory`, or raise."""
    arrays = arrays or {}
    if not isinstance(raw, dict):
        raise InvalidMemory([Violation("", "the document must be a JSON object")])
    if raw.get("format") != FORMAT:
        found = raw.get("format")
        raise InvalidMemory([Violation("/format", f"must be {FORMAT!r}, found {found!r}")], "Unsupported format")
    if limits is not None and limits.max_samples is not None:
        _check_sample_count(raw, arrays, limits.max_samples)
    poses = raw.get("poses") or []
    geometry = raw.get("geometry") or []
    light = dict(raw)
    if isinstance(poses, list):
        light["poses"] = _strip_arrays(poses, ("t", "position", "orientation"))
    if isinstance(geometry, list):
        light["geometry"] = _strip_arrays(geometry, ("t", "aabb_min", "aabb_max", "centroid"))
    early = _check_numbers(light)
    if early:
        raise InvalidMemory(early)
    try:
        model = MemoryDocument.model_validate(light)
    except ValidationError as err:
        raise InvalidMemory(_pydantic_problems(err)) from err
    doc = model.model_dump(mode="json", exclude_none=True)
    _restore_null_extras(model, doc)
    problems: list[Violation] = []
    _check_object_boxes(doc, problems)
    _check_unique_ids(doc, problems)
    _check_references(doc, problems)
    _check_intervals(doc, problems)
    _check_action_tree(doc, problems)
    segments = []
    for i, entry in enumerate(doc.pop("poses")):
        full = {**entry, **{k: poses[i][k] for k in ("t", "position", "orientation") if k in poses[i]}}
        seg = _pose_segment(i, full, arrays, problems)
        if seg is not None:
            segments.append((i, seg))
    _check_frame_segments(segments, problems)
    tracks = []
    for i, entry in enumerate(doc.pop("geometry")):
        full = {**entry, **{k: geometry[i][k] for k in ("t", "aabb_min", "aabb_max", "centroid") if k in geometry[i]}}
        track = _geometry_track(i, full, arrays, problems)
        if track is not None:
            tracks.append(track)
    if problems:
        raise InvalidMemory(problems)
    if not doc["memory"].get("id"):
        doc["memory"]["id"] = uuid.uuid4().hex[:16]
    return Memory(doc=doc, poses=[s for _, s in segments], geometry=tracks)
