"""Train the shipped default affordance model on real recordings: the MANIAC training split.

    python -m service.affordance_training [--root ../shared/data/maniac/training]

reads every demonstration through the MANIAC importer (`memories.importers.maniac_graphml`,
the one reader of that format), computes each object's role features
(`parsers.spatial.affordance.roles`), labels the objects by kind (`classes.kind_class`: knives,
spoons and choppers are tools; cucumbers, carrots, sausages, bread, slices, apples and liquid
ingredients; bowls and cups containers; plates and boards supports; boxes, balls and unlabelled
segments none), cross-validates by demonstration (`role_model.cross_validate`) and writes
`parsers/spatial/models/affordance_maniac.json`: the model document the service serves as
`maniac` (the default), with the cross-validated figures beside a majority baseline.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from memories.importers.maniac_graphml import import_maniac
from memories.validation import parse_memory
from parsers.spatial.affordance.role_model import RoleModel, cross_validate, memory_rows, training_rows
from parsers.spatial.affordance.roles import SceneRoles, scene_roles

ROOT = Path(__file__).resolve().parents[2] / "shared" / "data" / "maniac" / "training"
OUT = Path(__file__).resolve().parents[1] / "parsers" / "spatial" / "models" / "affordance_maniac.json"


def demo_paths(root: Path = ROOT) -> list[Path]:
    """Every `<ACTION>_SECs/<Demo>/GraphML.xml` under the root, sorted."""
    return sorted(root.glob("*_SECs/*/GraphML.xml"))


def demo_scene(path: Path, root: Path = ROOT) -> SceneRoles:
    """One demonstration's role features, its memory named by its path under the root."""
    name = str(path.relative_to(root))
    scene = scene_roles(parse_memory(import_maniac(path.read_bytes(), name)))
    return replace(scene, memory_id=str(path.parent.relative_to(root)))


def figures(folds: list[Any], y: list[str], train_majority: list[str]) -> dict[str, float]:
    """Cross-validated figures: accuracy of the answers (an abstention counts as not right),
    the argmax's accuracy, the share abstained, and the majority baseline of the same folds."""
    ya = np.asarray(y, dtype=object)
    right = answered = argmax = total = majority = 0
    for fold, common in zip(folds, train_majority, strict=True):
        for i, v in zip(fold.index, fold.verdicts, strict=True):
            total += 1
            best = max(v.probabilities, key=v.probabilities.get)
            argmax += best == ya[i]
            majority += common == ya[i]
            if v.cls is not None:
                answered += 1
                right += v.cls == ya[i]
    n = max(total, 1)
    return {
        "objects": total,
        "object_accuracy": right / n,
        "argmax_accuracy": argmax / n,
        "answered_accuracy": right / max(answered, 1),
        "abstained": 1 - answered / n,
        "majority_accuracy": majority / n,
    }


def evaluate(scenes: list[SceneRoles], folds: int, n_trees: int, seed: int = 0) -> dict[str, Any]:
    """Cross-validation by demonstration of the role model on these scenes."""
    x, y, groups, _ = training_rows(scenes)
    outer = cross_validate(x, y, groups, folds=folds, seed=seed, n_trees=n_trees, memories=memory_rows(scenes))
    ya = np.asarray(y, dtype=object)
    common = []
    for fold in outer:
        test = set(fold.index.tolist())
        common.append(Counter(ya[k] for k in range(len(ya)) if k not in test).most_common(1)[0][0])
    out: dict[str, Any] = figures(outer, y, common)
    out["thresholds"] = [f.threshold for f in outer]
    ga = np.asarray(groups, dtype=object)
    out["records"] = [  # (memory, answered right, majority right) per object, for intervals
        (str(ga[i]), v.cls == ya[i], c == ya[i])
        for f, c in zip(outer, common, strict=True)
        for i, v in zip(f.index, f.verdicts, strict=True)
    ]
    out["folds"] = len(outer)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", type=Path, default=ROOT)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    paths = demo_paths(args.root)
    if not paths:
        raise SystemExit(f"no MANIAC demonstrations under {args.root}")
    scenes = [demo_scene(p, args.root) for p in paths]
    x, y, groups, _ = training_rows(scenes)
    model = RoleModel(seed=args.seed).fit(x, y, groups, np.array(list(memory_rows(scenes).values())))
    cv = evaluate(scenes, 5, model.n_trees, args.seed)
    from datetime import UTC, datetime

    doc = {
        "name": "maniac",
        "kind": "roles",
        **model.describe(),
        "memories": [s.memory_id for s in scenes],
        "skipped": [
            {"memory": s.memory_id, "reason": "no interacting object of a kind that settles its class"}
            for s in scenes
            if s.memory_id not in set(groups)
        ],
        "trained_at": datetime.now(UTC).isoformat(timespec="microseconds"),
        "command": f"python -m service.affordance_training --seed {args.seed}",
        "data": "MANIAC training split (80 demonstrations), labels by object kind",
        "cross_validated": {k: v for k, v in cv.items() if k != "records"},
        "state": model.to_state(),
    }
    args.out.write_text(json.dumps(doc, separators=(",", ":")))
    print(f"saved {args.out} ({args.out.stat().st_size} bytes): {doc['cross_validated']}", file=sys.stderr)


if __name__ == "__main__":
    main()
