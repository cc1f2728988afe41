"""Cold-start import benchmark: how long a fresh interpreter takes to import each layer.

Each target is imported in a new Python process (nothing cached in `sys.modules`; the OS file
cache is warm after the first round), timed inside the child around the import alone, median
over the rounds. The baseline, run the same way in the same process, is `import numpy`: the
floor under every module of the project. `app` is `service.app.create_app()` (every router
imported), the cost of the service coming up. A light module must stay light: the child also
reports which heavy libraries (scikit-learn, open3d, owlready2, scipy, rdflib, FastAPI) the
import pulled in. `--root DIR` measures another checkout (e.g. a worktree of an older commit);
`--modules` names other targets. `--against DIR` (optionally with `--against-python`, e.g. that
checkout's own virtualenv) imports every target from that checkout too, interleaved in the same
rounds: `*_before_ms` and `*_vs_before` (this checkout's time over that one's) compare the two, e.g.
a checkout of the commit before a change. Last line: `key=value` figures (milliseconds, ratios).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from rich.console import Console
from rich.progress import track

ROOT = Path(__file__).resolve().parents[1]
console = Console(stderr=True)

HEAVY = ("sklearn", "open3d", "owlready2", "scipy", "rdflib", "fastapi")
#: short name -> module ("app" creates the application)
TARGETS = {
    "core": "core.model",
    "vocab": "parsers.spatial.vocab",
    "kinds": "parsers.force.kinds",
    "relations": "memories.query.relations",
    "language": "memories.query.language",
    "rdf": "memories.abox.rdf",
    "cli": "service.cli",
    "app": "service.app",
}
CHILD = """
import importlib, json, sys, time
name = sys.argv[1]
t0 = time.perf_counter()
module = importlib.import_module(name)
if name == "service.app":
    module.create_app()
elapsed = time.perf_counter() - t0
print(json.dumps({"ms": elapsed * 1000, "loaded": sorted({m.split(".")[0] for m in sys.modules})}))
"""


def cold_import(module: str, root: Path, python: str = sys.executable) -> dict:
    out = subprocess.run([python, "-c", CHILD, module], cwd=root, capture_output=True, text=True, timeout=300)
    if out.returncode != 0:
        raise RuntimeError(f"importing {module} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="2 rounds instead of 7 (≤ 60 s)")
    ap.add_argument("--root", type=Path, default=ROOT, help="checkout whose modules to import")
    ap.add_argument("--modules", help="short=module,… instead of the default targets")
    ap.add_argument("--against", type=Path, help="another checkout to import every target from too")
    ap.add_argument("--against-python", default=sys.executable, help="the interpreter for --against")
    args = ap.parse_args()
    targets = dict(t.split("=", 1) for t in args.modules.split(",")) if args.modules else TARGETS
    rounds = 2 if args.quick else 7
    runs: dict[str, list[float]] = {name: [] for name in ["numpy", *targets]}
    before: dict[str, list[float]] = {name: [] for name in targets}
    heavy: dict[str, list[str]] = {}
    for _ in track(range(rounds), description="cold imports", console=console):
        runs["numpy"].append(cold_import("numpy", args.root)["ms"])
        for name, module in targets.items():
            result = cold_import(module, args.root)
            runs[name].append(result["ms"])
            heavy[name] = [h for h in HEAVY if h in result["loaded"]]
            if args.against is not None:
                before[name].append(cold_import(module, args.against, args.against_python)["ms"])
    base = statistics.median(runs["numpy"])
    figures = {}
    for name, times in runs.items():
        ms = statistics.median(times)
        figures[f"{name}_ms"] = f"{ms:.0f}"
        if name != "numpy":
            figures[f"{name}_vs_numpy"] = f"{ms / base:.2f}"
            console.print(
                f"{name:10s} {targets[name]:28s} {ms:7.0f} ms  x{ms / base:5.2f}  heavy: {heavy[name] or '-'}"
            )
            if before.get(name):
                was = statistics.median(before[name])
                figures[f"{name}_before_ms"] = f"{was:.0f}"
                figures[f"{name}_vs_before"] = f"{ms / was:.2f}"
                console.print(f"{'':10s} {'(--against)':28s} {was:7.0f} ms  now x{ms / was:5.2f}")
    print(" ".join(f"{k}={v}" for k, v in figures.items()))


if __name__ == "__main__":
    main()
