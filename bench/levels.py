"""Benchmark: what answering each task once (folding a task's levels) costs an action query.

    .venv/bin/python bench/levels.py [--quick]

A synthetic CRAM-shaped memory in an embedded SQLite store: put-downs, each a KnowRob
`PuttingDownAnObject` holding GOAL-PERFORM > PERFORM-ACTION-DESIGNATOR >
GOAL-PERFORM-ON-PROCESS-MODULE > WITH-FAILURE-HANDLING > the CRAM `PUTDOWN`, under one plan
(7 actions a put-down; quick: 2,000 put-downs, else 20,000). The same selection
(`memories.query.narrative.select`, what `POST /query` and the listings run) is timed with the
levels folded (the default) and with `nested=all` (every level as recorded: the baseline,
run in the same process, alternating, best of 5 each). Both read every action; the ratio is the
folding's own cost. A third baseline is the selection as it ran before levels existed: the
store filtering by type, reading only the put-downs (`levels_vs_typed_read_ratio`). And
`POST /query` as the service answers it after its first query of a memory revision (the
context, actions and their levels, kept): `levels_kept_context_query_s`. The last line is
`key=value` figures.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

# the repository in place of bench/ on the path: bench/http.py would shadow the standard library's http
sys.path[0] = str(Path(__file__).resolve().parents[1])

from memories.query import language  # noqa: E402
from memories.query.narrative import Selection, row, select, type_closure  # noqa: E402
from memories.store.sqlite import SQLiteStore  # noqa: E402
from memories.validation import parse_memory  # noqa: E402

CONSTRUCTS = (
    ("CRAMPerform", "GOAL-PERFORM"),
    ("PerformActionDesignator", "PERFORM-ACTION-DESIGNATOR"),
    ("PerformOnProcessModule", "GOAL-PERFORM-ON-PROCESS-MODULE"),
    ("WithFailureHandling", "WITH-FAILURE-HANDLING"),
)


def memory(n: int) -> dict:
    """A v1 memory with `n` put-downs, each at seven levels of the plan tree."""
    acts = [{"id": "plan", "type": "Transporting", "start": 0.0, "end": 10.0 * n + 10, "status": "succeeded"}]
    for i in range(n):
        t = 10.0 * i + 1
        above = f"kr{i}"
        acts.append(
            {"id": above, "type": "PuttingDown", "original_type": "PuttingDownAnObject", "parent": "plan"}
            | {"start": t, "end": t + 8, "status": "succeeded"}
        )
        for k, (cls, task) in enumerate(CONSTRUCTS):
            here = f"c{i}_{k}"
            acts.append(
                {"id": here, "type": cls, "original_type": cls, "task": task, "parent": above}
                | {"start": t + 0.1 * (k + 1), "end": t + 8 - 0.1 * (k + 1), "status": "succeeded"}
            )
            above = here
        acts.append(
            {"id": f"put{i}", "type": "PuttingDown", "original_type": "CRAMAction", "task": "PUTDOWN"}
            | {"parent": above, "start": t + 1, "end": t + 7, "status": "succeeded"}
        )
    return {
        "format": "robomemory/1",
        "memory": {"id": "levels", "name": "levels", "start": 0.0, "end": 10.0 * n + 10, "time_origin": "episode"},
        "actions": acts,
    }


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2,000 put-downs (under a minute)")
    args = ap.parse_args()
    n = 2_000 if args.quick else 20_000
    with tempfile.TemporaryDirectory() as tmp:
        store = SQLiteStore(Path(tmp))
        store.put_memory(parse_memory(memory(n)), {})
        folded = Selection(type="PuttingDown")
        every = Selection(type="PuttingDown", nested="all")
        got, all_levels = select(store, "levels", "actions", folded), select(store, "levels", "actions", every)
        if len(got) != n or len(all_levels) != 2 * n:
            print(f"MISMATCH: {len(got)} put-downs folded, {len(all_levels)} levels (expected {n}, {2 * n})")
            sys.exit(1)
        types = type_closure("PuttingDown")

        def typed_read() -> list:  # the selection as it ran before levels: the store filters by type
            return [row("actions", it, {}) for it in store.items("levels", "actions", types=types)]

        # POST /query as the service runs it: the memory's context (its actions and their levels)
        # kept per revision, so a query after the first folds nothing again
        kept = language.MemoryContext.load(store, "levels", language.pose_services(store))
        query = {"memory": "levels", "find": {"actions": {"type": "PuttingDown"}}, "limit": 100_000}

        def cached_query() -> dict:
            return language.run(store, query, contexts=lambda *_: kept)

        assert cached_query()["total"] == n
        t_fold, t_all, t_typed, t_query = [], [], [], []
        for _ in range(5):  # alternating: a change of the machine's load hits all alike
            t_all.append(best(lambda: select(store, "levels", "actions", every), 1))
            t_fold.append(best(lambda: select(store, "levels", "actions", folded), 1))
            t_typed.append(best(typed_read, 1))
            t_query.append(best(cached_query, 1))
    fold, base, typed, cached = min(t_fold), min(t_all), min(t_typed), min(t_query)
    figures = {
        "levels_put_downs": n,
        "levels_actions": 7 * n + 1,
        "levels_folded_query_s": round(fold, 4),
        "levels_nested_all_query_s": round(base, 4),
        "levels_typed_read_s": round(typed, 4),
        "levels_kept_context_query_s": round(cached, 4),
        "levels_fold_ratio": round(fold / base, 3),
        "levels_vs_typed_read_ratio": round(fold / typed, 3),
    }
    print(" ".join(f"{k}={v}" for k, v in figures.items()))


if __name__ == "__main__":
    main()
