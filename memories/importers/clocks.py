"""Clocks must meet: a narrative, its poses and its declared start/end on one time line.

An imported memory joins times from different sources: a log's events and actions (the
narrative), the frames of a tf dump or bag given with it (the poses), and the start/end a log
declares for itself (`timeStart`/`timeEnd`, a metadata.xml's `time-start`; importers put them in
`memory.meta.declared_span`). When two of them do not overlap, one of the clocks is wrong
(a logger's clock offset, episode seconds under a unix start, a dump of another run) and a
memory joining them would state what the recording does not support (a memory lasting years,
every pose lookup a miss). So:

* **narrative vs poses** disjoint: refused (a 422 at `/poses` naming both spans and the gap),
  unless the import passes `time_offset` (seconds added to every pose time; the shifted poses
  must then overlap) or `allow_disjoint` (stored as it is, with a warning on the memory);
* **events vs declared span** disjoint, on **different clocks** (one in episode seconds, below
  `UNIX_MIN`, the other unix time): reconciled by one rule — the recorded times win; the memory
  spans its items on their own clock (`time_origin` set from them) and the declared span stays
  in `meta.declared_span`, with a warning on the memory. Nothing is shifted: which unix instant
  episode second 0 was is not in the log;
* **events vs declared span** disjoint on the **same clock**: refused (a 422 at `/memory/start`),
  unless `allow_disjoint`.

Warnings go to `memory.meta.clock_warnings` (a list of sentences); an applied offset to
`memory.meta.time_offset`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import numpy as np

from memories.importers import Imported
from memories.validation import InvalidMemory, Violation

TITLE = "Clocks do not meet"
#: times below this are seconds since an episode's start (1e8 s is March 1973), as
#: `memory.time_origin` reads them
UNIX_MIN = 1e8
YEAR_S = 365.25 * 86400.0
#: (unit, seconds) for the gap between two spans, largest first
GAP_UNITS = (("years", YEAR_S), ("days", 86400.0), ("hours", 3600.0), ("minutes", 60.0), ("seconds", 1.0))


@dataclass(frozen=True)
class Span:
    """A closed interval of times [start, end] (seconds)."""

    start: float
    end: float

    @property
    def episode(self) -> bool:
        """Episode seconds, not unix time (judged by the finite ends: a declared start alone is
        open-ended)."""
        return all(t < UNIX_MIN for t in (self.start, self.end) if np.isfinite(t))

    @property
    def finite(self) -> Span | None:
        """The finite part as a span (a lone declared end is a point), None if there is none."""
        return span_of(t for t in (self.start, self.end) if np.isfinite(t))

    def overlaps(self, other: Span) -> bool:
        return self.start <= other.end and other.start <= self.end

    def gap(self, other: Span) -> float:
        """Seconds between the two (0 when they overlap)."""
        return max(0.0, other.start - self.end, self.start - other.end)

    def shifted(self, offset: float) -> Span:
        return Span(self.start + offset, self.end + offset)


def span_of(times: Iterable[Any]) -> Span | None:
    """The span of the finite numbers among `times` (None: there are none)."""
    ts = [float(t) for t in times if isinstance(t, int | float) and not isinstance(t, bool) and np.isfinite(t)]
    return Span(min(ts), max(ts)) if ts else None


def hull(*spans: Span | None) -> Span | None:
    present = [s for s in spans if s is not None]
    return Span(min(s.start for s in present), max(s.end for s in present)) if present else None


# --------------------------------------------------------------------------- what each side spans


def narrative_span(doc: Mapping[str, Any]) -> Span | None:
    """Events, actions (and their failures), motions, reasoning and annotations of the episode."""
    times: list[Any] = [e.get("time") for e in _items(doc, "events")]
    for a in _items(doc, "actions"):
        times += [a.get("start"), a.get("end")]
        failures = a.get("failures")
        times += [f.get("time") for f in failures if isinstance(f, Mapping)] if isinstance(failures, list) else []
    for kind in ("motions", "reasoning", "annotations"):
        for item in _items(doc, kind):
            times += [item.get("start"), item.get("end")]
    return span_of(times)


def _items(doc: Mapping[str, Any], kind: str) -> list[Mapping[str, Any]]:
    """The mappings of a kind (anything else is validation's to report, not this check's)."""
    items = doc.get(kind)
    return [i for i in items if isinstance(i, Mapping)] if isinstance(items, list) else []


def _pose_times(entry: Any, arrays: Mapping[str, np.ndarray]) -> np.ndarray | None:
    """An entry's sample times (None when it has none, or none that are numbers: validation,
    which runs next, says what is wrong with them)."""
    if not isinstance(entry, Mapping):
        return None
    t = arrays.get(f"{entry['npz']}/t") if entry.get("npz") else entry.get("t")
    if t is None:
        return None
    try:
        times = np.asarray(t, dtype=float).ravel()
    except (TypeError, ValueError):
        return None
    return times if times.size and np.isfinite(times).all() else None


def pose_span(doc: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Span | None:
    """First and last pose sample over every frame."""
    lo, hi = np.inf, -np.inf
    for entry in doc.get("poses") or []:
        t = _pose_times(entry, arrays)
        if t is not None:
            lo, hi = min(lo, float(t.min())), max(hi, float(t.max()))
    return Span(lo, hi) if lo <= hi else None


def _number(value: Any) -> float | None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value)
    return float(value) if ok else None


def declared_span(doc: Mapping[str, Any]) -> Span | None:
    """The start/end the log declares for itself (`meta.declared_span`); a start alone is open
    towards the future, an end alone towards the past."""
    declared = ((doc.get("memory") or {}).get("meta") or {}).get("declared_span") or {}
    start, end = _number(declared.get("start")), _number(declared.get("end"))
    if start is None and end is None:
        return None
    return Span(-np.inf if start is None else start, np.inf if end is None else end)


def all_times_span(doc: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Span | None:
    """Every timed item of a document: what the memory's header must cover."""
    times: list[Any] = []
    for entry in _items(doc, "geometry"):
        t = _pose_times(entry, arrays)
        if t is not None:
            times += [float(t.min()), float(t.max())]
    for c in _items(doc, "contacts"):
        intervals = c.get("intervals")
        for iv in intervals if isinstance(intervals, list) else []:
            times += list(iv) if isinstance(iv, list) else []
    return hull(narrative_span(doc), pose_span(doc, arrays), span_of(times))


def episode_bounds(
    start: float | None, end: float | None, recorded: Iterable[float]
) -> tuple[float | None, float | None]:
    """An importer's episode start/end: the declared ones, each end missing or on another clock
    than the recorded times (episode seconds under a unix `timeStart`) replaced by theirs, so
    "still touching at the end" is judged on the events' own clock."""
    span = span_of(recorded)
    if span is None:
        return start, end
    if start is None or (start < UNIX_MIN) != span.episode:
        start = span.start
    if end is None or (end < UNIX_MIN) != span.episode:
        end = span.end
    return start, end


# --------------------------------------------------------------------------- saying it


def _utc(t: float) -> datetime:
    return datetime.fromtimestamp(t, UTC)


def describe(what: str, span: Span) -> str:
    """`narrative 2014-04-03 08:06–08:21 UTC`, or `… 11.6–33.5 s (episode seconds)`."""
    if not np.isfinite(span.start) or not np.isfinite(span.end):
        finite = span.finite
        assert finite is not None
        side = "from" if np.isfinite(span.start) else "until"
        return f"{describe(what, finite).replace(what, f'{what} {side}', 1)}"
    if span.episode or span.start < UNIX_MIN:
        return f"{what} {span.start:.1f}–{span.end:.1f} s (episode seconds)"
    a, b = _utc(span.start), _utc(span.end)
    if span.start == span.end:
        return f"{what} {a:%Y-%m-%d %H:%M:%S} UTC"
    if f"{a:%Y-%m-%d %H:%M}" == f"{b:%Y-%m-%d %H:%M}":  # within one minute: say the seconds
        return f"{what} {a:%Y-%m-%d %H:%M:%S}–{b:%H:%M:%S} UTC"
    if a.date() == b.date():
        return f"{what} {a:%Y-%m-%d %H:%M}–{b:%H:%M} UTC"
    return f"{what} {a:%Y-%m-%d %H:%M}–{b:%Y-%m-%d %H:%M} UTC"


def apart(seconds: float) -> str:
    """`9.8 years apart`, `3.0 hours apart`, `12.5 seconds apart`."""
    for unit, size in GAP_UNITS:
        if seconds >= size or unit == "seconds":
            return f"{seconds / size:.1f} {unit} apart"
    raise AssertionError("unreachable")


def sentence(a_what: str, a: Span, b_what: str, b: Span) -> str:
    """Both spans and the gap: what the 422 and the warnings say."""
    if a.episode != b.episode:
        gap = "one clock is episode seconds, the other unix time"
    else:
        gap = apart(a.gap(b))
    return f"{describe(a_what, a)}, {describe(b_what, b)}: {gap}"


# --------------------------------------------------------------------------- the rule


def _shift_poses(doc: dict[str, Any], arrays: dict[str, np.ndarray], offset: float) -> None:
    """Add `offset` seconds to every pose sample (each array once, however many entries share it)."""
    done: set[str] = set()
    poses = []
    for entry in doc.get("poses") or []:
        times = _pose_times(entry, arrays)
        if times is None:  # nothing to shift (validation reports what is wrong, if anything)
            poses.append(entry)
        elif entry.get("npz"):
            key = f"{entry['npz']}/t"
            if key not in done:
                arrays[key] = times + offset
                done.add(key)
            poses.append(entry)
        else:
            poses.append({**entry, "t": (times + offset).tolist()})
    doc["poses"] = poses


def offset(results: Mapping[str, Imported], seconds: float) -> dict[str, Imported]:
    """Each importer's result with its poses `seconds` later (the import's `time_offset`), its
    header spanning what it holds then; a 422 at `/time_offset` when no part has poses."""
    if not any(pose_span(doc, arrays) is not None for doc, arrays in results.values()):
        raise InvalidMemory(
            [Violation("/time_offset", "time_offset shifts poses, and this import has none (no tf, no bag)")], TITLE
        )
    out: dict[str, Imported] = {}
    for kind, (doc, arrays) in results.items():
        if pose_span(doc, arrays) is None:
            out[kind] = (doc, arrays)
            continue
        doc, arrays = {**doc, "memory": {**doc["memory"]}}, dict(arrays)
        _shift_poses(doc, arrays, seconds)
        header = doc["memory"]
        covered = hull(all_times_span(doc, arrays), _finite(declared_span(doc)))
        if covered is not None:
            header["start"], header["end"] = covered.start, covered.end
        header["meta"] = {**(header.get("meta") or {}), "time_offset": seconds}
        out[kind] = (doc, arrays)
    return out


def _finite(span: Span | None) -> Span | None:
    return None if span is None else span.finite


def _on_clock_of(span: Span, header: Mapping[str, Any]) -> Span | None:
    """The header's ends that are on the same clock as `span` (episode seconds or unix)."""
    ends = [t for t in (header.get("start"), header.get("end")) if span_of([t]) is not None]
    return span_of(t for t in ends if (t < UNIX_MIN) == span.episode)


def meet(
    doc: dict[str, Any],
    arrays: Mapping[str, np.ndarray],
    *,
    allow_disjoint: bool = False,
    time_offset: float | None = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The document with its clocks checked, or InvalidMemory naming the spans that do not
    meet (see the module's rule); `time_offset`, already applied (`offset`), is recorded in
    the memory's meta. The input is not modified."""
    doc = {**doc, "memory": {**(doc.get("memory") or {})}}
    header = doc["memory"]
    meta = dict(header.get("meta") or {})
    if time_offset is not None:
        meta["time_offset"] = time_offset
    warnings: list[str] = list(meta.get("clock_warnings") or [])
    poses, narrative, declared = pose_span(doc, arrays), narrative_span(doc), declared_span(doc)
    problems: list[Violation] = []
    if narrative is not None and declared is not None and not narrative.overlaps(declared):
        said = sentence("events", narrative, "declared start/end", declared)
        if narrative.episode != declared.episode:
            warnings.append(f"{said}; kept the events' clock, the declared span is in meta.declared_span")
            covered = hull(all_times_span(doc, arrays), _on_clock_of(narrative, header))
            assert covered is not None
            header["start"], header["end"] = covered.start, covered.end
            header["time_origin"] = "episode" if narrative.episode else "unix"
            declared = None
        elif allow_disjoint:
            warnings.append(f"{said}; stored with allow_disjoint=true")
        else:
            problems.append(Violation("/memory/start", f"{said} (pass allow_disjoint=true to store it anyway)"))
    if narrative is not None and declared is not None and narrative.overlaps(declared):
        # the log's own span is its narrative's too (metadata.xml's times of a CRAM log)
        narrative = hull(narrative, declared.finite)
    if narrative is not None and poses is not None and not narrative.overlaps(poses):
        said = sentence("narrative", narrative, "poses", poses)
        if allow_disjoint:
            warnings.append(f"{said}; stored with allow_disjoint=true: pose lookups at the narrative's times miss")
        else:
            hint = f"time_offset={narrative.start - poses.start:.3f} aligns the starts"
            problems.append(
                Violation(
                    "/poses",
                    f"{said} (pass time_offset=SECONDS added to the poses, e.g. {hint}, or allow_disjoint=true)",
                )
            )
    if problems:
        raise InvalidMemory(problems, TITLE)
    if warnings:
        meta["clock_warnings"] = warnings
    header["meta"] = meta
    return doc, dict(arrays)
