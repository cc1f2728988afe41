"""Analytics over episodic memories: the views of the force-event paper's Figs. 2-4.

Pure functions over store items (plain dicts), so the REST layer, the CLI and notebooks share
them. Only `load` and the per-memory views at the end touch a `Store`; everything else takes
item lists keyed by memory id.

Definitions (the service documents them under `GET /analytics/*`):

* **Error co-occurrence** — rows are action types that have at least one failure, columns are
  failure types, a cell counts the failures of that type raised by actions of that type. Every
  failure belongs to exactly one action (v1 nests failures in their action), so a column total
  is the number of failures of that type. A task recorded at several levels (a KnowRob
  `PuttingDownAnObject` holding the CRAM `PUTDOWN`; `memories.query.levels`) is one action: a
  failure any level lists counts once, for the answering (outermost) level, with `raised_by`
  naming the construct or level that recorded it.
* **Rows by task** (`rows="task"`, both matrices) — instead of the action's type, the row is its
  *task context*: the `goal` of the nearest action, itself or an ancestor, that states one (CRAM's
  `goalContext`, e.g. `(OBJECT-PICKED ?OBJ)`: generic CRAM types such as WithFailureHandling or
  PerformOnProcessModule then group by what the robot was trying to achieve), else the action's
  own `task` (`taskContext`), else `(no task)`. Column totals are the same either way.
* **Action × reasoning task** — a reasoning task counts once, for one action type:
  1. the type of the action its `action` field links to, when that action is in the memory;
  2. otherwise the innermost action *running at the task's start* (closed interval, an open end
     counts as running until the memory's end) — innermost = deepest in the `parent` hierarchy,
     ties broken by the later start;
  3. otherwise the action whose interval overlaps the task's the longest;
  4. otherwise the task is *unattributed* (reported beside the matrix, not as a row).
  An action that is a nested level of a task (`memories.query.levels`) stands for that task: the
  reasoning counts for the task's answering level.
* **Summary** — counts of reasoning tasks and of actions (every node of the hierarchy), and
  times: *action execution* is the length of the union of the **leaf** actions' intervals
  (parents span their children, so summing all actions would count nested time repeatedly, and
  a parent's gaps between children are plan bookkeeping rather than execution); *reasoning* is the
  length of the union of the reasoning tasks' intervals; both clipped to the memory's span.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from memories.query import levels
from memories.store.base import MemoryNotFound, Store, read_each

Items = Mapping[str, Sequence[dict[str, Any]]]  # memory id -> items of one kind
Interval = tuple[float, float]


# ----------------------------------------------------------------------------- loading
@dataclass(frozen=True)
class Loaded:
    """Items of a few kinds per memory, and each memory's [start, end] (the clip for
    open-ended items), for the memories that were read whole."""

    items: dict[str, dict[str, list[dict[str, Any]]]]  # kind -> memory id -> items
    spans: dict[str, Interval]

    @property
    def ids(self) -> list[str]:
        return list(self.spans)

    def __getitem__(self, kind: str) -> dict[str, list[dict[str, Any]]]:
        return self.items[kind]


def load(store: Store, memory_ids: Iterable[str], kinds: Sequence[str], *, named: bool = True) -> Loaded:
    """Each memory's span and items of `kinds`, in the given order, each memory of one revision
    (`Store.consistent`). Named memories must exist (`MemoryNotFound`); of all memories
    (`named=False`), one deleted meanwhile is left out whole (`read_each`)."""

    def read(memory_id: str) -> tuple[Interval, dict[str, list[dict[str, Any]]]]:
        head = store.header(memory_id)
        if head is None:
            raise MemoryNotFound(memory_id)
        span = (float(head.get("start") or 0.0), float(head.get("end") or 0.0))
        return span, {kind: store.items(memory_id, kind) for kind in kinds}

    got = read_each(memory_ids, lambda m: store.consistent(m, lambda: read(m)), named=named)
    return Loaded({k: {m: v[1][k] for m, v in got.items()} for k in kinds}, {m: v[0] for m, v in got.items()})


# ----------------------------------------------------------------------------- matrix
@dataclass(frozen=True)
class Matrix:
    """A count matrix with labelled rows and columns, ordered by frequency then name."""

    rows: list[str]
    cols: list[str]
    counts: list[list[int]]

    @classmethod
    def from_pairs(cls, pairs: Counter[tuple[str, str]]) -> Matrix:
        row_tot: Counter[str] = Counter()
        col_tot: Counter[str] = Counter()
        for (r, c), n in pairs.items():
            row_tot[r] += n
            col_tot[c] += n
        rows = sorted(row_tot, key=lambda k: (-row_tot[k], k))
        cols = sorted(col_tot, key=lambda k: (-col_tot[k], k))
        return cls(rows, cols, [[pairs.get((r, c), 0) for c in cols] for r in rows])

    @property
    def row_totals(self) -> list[int]:
        return [sum(r) for r in self.counts]

    @property
    def col_totals(self) -> list[int]:
        return [sum(r[j] for r in self.counts) for j in range(len(self.cols))]

    def as_dict(self) -> dict[str, Any]:
        return {
            "rows": self.rows,
            "cols": self.cols,
            "counts": self.counts,
            "row_totals": self.row_totals,
            "col_totals": self.col_totals,
            "total": sum(self.row_totals),
        }


# ----------------------------------------------------------------------------- errors
NO_TASK = "(no task)"
ROW_KEYS = {"type": "action_type", "task": "task_context"}


def task_contexts(actions: Sequence[dict[str, Any]]) -> dict[str, str]:
    """Each action's task context (module docstring): nearest stated goal, else own task."""
    by_id = {a["id"]: a for a in actions if a.get("id")}
    goal: dict[str, str | None] = {}
    for aid in by_id:
        chain, node = [], aid
        while node in by_id and node not in goal and node not in chain:
            if by_id[node].get("goal"):
                goal[node] = str(by_id[node]["goal"])
                break
            chain.append(node)
            node = by_id[node].get("parent")
        found = goal.get(node)
        for n in chain:
            goal[n] = found
    return {aid: goal[aid] or (str(a["task"]) if a.get("task") else NO_TASK) for aid, a in by_id.items()}


def has_task_context(actions: Items) -> bool:
    """Does any action carry a task or goal (else rows by task would all be `(no task)`)?"""
    return any(a.get("task") or a.get("goal") for items in actions.values() for a in items)


def row_key(rows: str) -> str:
    """The row field of a matrix row dict for `rows` = "type" | "task"."""
    if rows not in ROW_KEYS:
        raise ValueError(f"rows must be one of {sorted(ROW_KEYS)}, not {rows!r}")
    return ROW_KEYS[rows]


def failure_rows(actions: Items) -> list[dict[str, Any]]:
    """Every failure with its action (the answering level of its task), one flat row each,
    ordered by memory then time."""
    out = []
    for mid, items in actions.items():
        context = task_contexts(items)
        for a in levels.answering(items):
            for f in a.get("failures") or ():
                out.append(
                    {
                        "memory": mid,
                        "action": a.get("id"),
                        "action_type": a.get("type"),
                        "task_context": context.get(a.get("id"), NO_TASK),
                        "failure": f.get("id"),
                        "failure_type": f.get("type"),
                        "time": f.get("time"),
                        "handler": f.get("handler"),
                        "label": f.get("label"),
                        "raised_by": f.get("raised_by"),
                    }
                )
    out.sort(key=lambda r: (r["memory"], r["time"] if r["time"] is not None else float("inf"), r["failure"] or ""))
    return out


def error_matrix(actions: Items, rows: str = "type") -> Matrix:
    """Action type (or task context) × failure type counts (Fig. 2)."""
    key = row_key(rows)
    return Matrix.from_pairs(Counter((r[key], r["failure_type"]) for r in failure_rows(actions)))


def failures_in_cell(
    actions: Items,
    action_type: str | None = None,
    failure_type: str | None = None,
    task_context: str | None = None,
) -> list[dict]:
    """The failures behind one matrix cell (a label None = the whole row/column)."""
    return [
        r
        for r in failure_rows(actions)
        if (action_type is None or r["action_type"] == action_type)
        and (failure_type is None or r["failure_type"] == failure_type)
        and (task_context is None or r["task_context"] == task_context)
    ]


# ----------------------------------------------------------------------------- hierarchy
def depths(actions: Sequence[dict[str, Any]]) -> dict[str, int]:
    """Depth of each action in its `parent` tree (roots 0); cycles are cut, not followed."""
    parent = {a["id"]: a.get("parent") for a in actions if a.get("id")}
    out: dict[str, int] = {}
    for aid in parent:
        chain, node = [], aid
        while node in parent and node not in out and node not in chain:
            chain.append(node)
            node = parent[node]
        base = out.get(node, -1)
        for i, n in enumerate(reversed(chain)):
            out[n] = base + 1 + i
    return out


def leaves(actions: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Actions no other action names as its parent."""
    parents = {a.get("parent") for a in actions}
    return [a for a in actions if a.get("id") not in parents]


# ----------------------------------------------------------------------------- intervals
def span(item: dict[str, Any], clip: Interval) -> Interval | None:
    """The item's [start, end] clipped to the memory; an open end runs to the memory's end."""
    start = item.get("start", item.get("time"))
    if start is None:
        return None
    end = item.get("end")
    lo, hi = max(float(start), clip[0]), min(float(clip[1] if end is None else end), clip[1])
    return (lo, hi) if hi >= lo else None


def union_length(intervals: Iterable[Interval]) -> float:
    """Length of the union of closed intervals."""
    total, cur = 0.0, None
    for lo, hi in sorted(intervals):
        if cur is None or lo > cur[1]:
            if cur is not None:
                total += cur[1] - cur[0]
            cur = [lo, hi]
        else:
            cur[1] = max(cur[1], hi)
    return total + (cur[1] - cur[0] if cur is not None else 0.0)


def merged(intervals: Iterable[Interval]) -> list[Interval]:
    """Disjoint sorted intervals covering the same points."""
    out: list[list[float]] = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [(a, b) for a, b in out]


def intersection_length(a: Sequence[Interval], b: Sequence[Interval]) -> float:
    """Length of the intersection of two unions (each given as merged, sorted intervals)."""
    i = j = 0
    total = 0.0
    while i < len(a) and j < len(b):
        lo, hi = max(a[i][0], b[j][0]), min(a[i][1], b[j][1])
        total += max(0.0, hi - lo)
        if a[i][1] < b[j][1]:
            i += 1
        else:
            j += 1
    return total


# ----------------------------------------------------------------------------- reasoning
def attribute_task(
    task: dict[str, Any], by_id: Mapping[str, dict], actions: Sequence[dict], depth: Mapping[str, int], clip: Interval
) -> tuple[dict[str, Any] | None, str | None]:
    """The one action a reasoning task counts for, and which rule (module docstring) chose it."""
    linked = by_id.get(task.get("action") or "")
    if linked is not None:
        return linked, "linked"
    t_span = span(task, clip)
    if t_span is None:
        return None, None
    t0 = t_span[0]
    running = [a for a in actions if (s := span(a, clip)) is not None and s[0] <= t0 <= s[1]]
    if running:
        return max(running, key=lambda a: (depth.get(a.get("id"), 0), a["start"])), "running"
    best, best_overlap = None, 0.0
    for a in actions:
        s = span(a, clip)
        if s is not None and (ov := min(s[1], t_span[1]) - max(s[0], t_span[0])) > best_overlap:
            best, best_overlap = a, ov
    return best, ("overlap" if best is not None else None)


def reasoning_rows(actions: Items, reasoning: Items, spans: Mapping[str, Interval]) -> list[dict[str, Any]]:
    """Every reasoning task with the action it counts for and the rule that chose it."""
    out = []
    for mid, tasks in reasoning.items():
        acts = [a for a in actions.get(mid, ()) if a.get("start") is not None]
        by_id = {a["id"]: a for a in acts if a.get("id")}
        depth = depths(acts)
        context = task_contexts(acts)
        answers_for = levels.answering_level(acts)
        clip = spans.get(mid, (float("-inf"), float("inf")))
        for task in tasks:
            action, rule = attribute_task(task, by_id, acts, depth, clip)
            if action is not None and action.get("id") in answers_for:  # a nested level: its task's
                action = by_id[answers_for[action["id"]]]
            out.append(
                {
                    "memory": mid,
                    "task": task.get("id"),
                    "task_type": task.get("type"),
                    "start": task.get("start"),
                    "end": task.get("end"),
                    "action": action.get("id") if action else None,
                    "action_type": action.get("type") if action else None,
                    "task_context": context.get(action.get("id"), NO_TASK) if action else None,
                    "rule": rule,
                }
            )
    return out


def reasoning_matrix(
    actions: Items, reasoning: Items, spans: Mapping[str, Interval], rows: str = "type"
) -> dict[str, Any]:
    """Action type (or task context) × reasoning-task type counts (Fig. 3), plus tasks no action covers."""
    key = row_key(rows)
    found = reasoning_rows(actions, reasoning, spans)
    pairs = Counter((r[key], r["task_type"]) for r in found if r["action"] is not None)
    unattributed = Counter(r["task_type"] for r in found if r["action"] is None)
    out = Matrix.from_pairs(pairs).as_dict()
    out["unattributed"] = dict(sorted(unattributed.items()))
    out["n_tasks"] = len(found)
    return out


def tasks_in_cell(
    actions: Items,
    reasoning: Items,
    spans: Mapping[str, Interval],
    action_type: str | None = None,
    task_type: str | None = None,
    task_context: str | None = None,
) -> list[dict[str, Any]]:
    """The reasoning tasks behind one cell (a label None = the whole row/column)."""
    return [
        r
        for r in reasoning_rows(actions, reasoning, spans)
        if r["action"] is not None
        and (action_type is None or r["action_type"] == action_type)
        and (task_type is None or r["task_type"] == task_type)
        and (task_context is None or r["task_context"] == task_context)
    ]


# ----------------------------------------------------------------------------- summary
def memory_summary(actions: Sequence[dict], reasoning: Sequence[dict], clip: Interval) -> dict[str, Any]:
    """Counts and times of one memory (Fig. 4). Actions and failures are counted as queries answer
    them, each task once however many levels record it (`levels.answering`); `n_recorded_actions`
    keeps the count of every recorded level."""
    tasks = levels.answering(actions)
    act = merged(s for a in leaves(actions) if (s := span(a, clip)) is not None)
    rsn = merged(s for r in reasoning if (s := span(r, clip)) is not None)
    action_time = sum(b - a for a, b in act)
    reasoning_time = sum(b - a for a, b in rsn)
    return {
        "n_actions": len(tasks),
        "n_recorded_actions": len(actions),
        "n_leaf_actions": len(leaves(actions)),
        "n_reasoning": len(reasoning),
        "n_failures": sum(len(a.get("failures") or ()) for a in tasks),
        "action_time": action_time,
        "reasoning_time": reasoning_time,
        "overlap_time": intersection_length(act, rsn),
        "episode_time": max(0.0, clip[1] - clip[0]),
    }


SUMMED = (
    "n_actions",
    "n_recorded_actions",
    "n_leaf_actions",
    "n_reasoning",
    "n_failures",
    "action_time",
    "reasoning_time",
)


def summary(actions: Items, reasoning: Items, spans: Mapping[str, Interval]) -> dict[str, Any]:
    """Totals over memories, the per-memory figures, and counts per type for the charts."""
    per = {mid: memory_summary(actions.get(mid, ()), reasoning.get(mid, ()), spans[mid]) for mid in spans}
    totals: dict[str, Any] = {k: sum(p[k] for p in per.values()) for k in SUMMED}
    totals["overlap_time"] = sum(p["overlap_time"] for p in per.values())
    totals["episode_time"] = sum(p["episode_time"] for p in per.values())
    totals["actions_by_type"] = _by_type(a for items in actions.values() for a in levels.answering(items))
    totals["reasoning_by_type"] = _by_type(r for items in reasoning.values() for r in items)
    totals["memories"] = [{"memory": mid, **p} for mid, p in per.items()]
    return totals


def _by_type(items: Iterable[dict[str, Any]]) -> dict[str, int]:
    counts = Counter(i.get("type") for i in items)
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], str(kv[0]))))


# ----------------------------------------------------------------------------- timeline
TIMELINE_KINDS = (
    "actions",
    "annotations",
    "activities",
    "motions",
    "derived_motions",
    "situations",
    "events",
    "reasoning",
)
TIMELINE_KEYS = ("id", "type", "start", "end", "time", "parent", "status", "objects", "part_moved", "action")


def timeline_item(kind: str, item: dict[str, Any]) -> dict[str, Any]:
    """The fields a timeline or hierarchy view needs, without designators and evidence."""
    out = {k: item[k] for k in TIMELINE_KEYS if k in item}
    if kind == "actions":
        out["failures"] = [{k: f.get(k) for k in ("id", "type", "time", "handler")} for f in item.get("failures") or ()]
        out["participants"] = [p.get("object") for p in item.get("participants") or ()]
        for key in ("task", "goal", "label", "comment"):
            if item.get(key):
                out[key] = item[key]
    return out


def entity_labels(store: Store, memory_id: str) -> dict[str, dict[str, str]]:
    """Object id -> its `label` / `comment` (a NEEM's annotation triples, `importers.entity_labels`)."""
    out = {}
    for o in store.items(memory_id, "objects"):
        said = {k: str(o[k]) for k in ("label", "comment") if o.get(k)}
        if said:
            out[str(o["id"])] = said
    return out


def timeline(store: Store, memory_id: str) -> dict[str, Any]:
    """Every interval-bearing kind of one memory, trimmed for drawing, and which actions have an ESEC."""
    out: dict[str, Any] = {k: [timeline_item(k, i) for i in store.items(memory_id, k)] for k in TIMELINE_KINDS}
    out["esec_actions"] = sorted({e["action"] for e in store.items(memory_id, "esec") if e.get("action")})
    out["object_labels"] = entity_labels(store, memory_id)
    return out


def esec_chains(store: Store, memory_id: str, action: str | None = None) -> list[dict[str, Any]]:
    """Stored ESEC items of one memory: of one action, or the whole-memory chain when action is None."""
    return [e for e in store.items(memory_id, "esec") if e.get("action") == action]
