"""Benchmark of object affordances from object–object relations (Pieropan, Ek, Kjellström).

Generated kitchen scenes (`parsers.spatial.affordance.kitchen`, training seeds from 0, held-out
seeds from 10 000) of two varieties. The headline figures are on `variety="paper"` scenes, which
hold what the paper's data set holds (a knife, a board, a bowl, one or two ingredients, every
object used, cutting activities) — the conditions of its 0.85 / 0.96. The same figures on the
broader default scenes (spoons, stirring, transfers, unused cups, plates and spare tools:
objects whose motion says nothing of their function) are printed with a `broad_` prefix.

* `pair_accuracy`: the path-kernel SVM on the smoothed, subsampled distance curves as they are
  (different lengths) — the deployed model; held-out object–object curves (the paper: 0.85);
* `object_accuracy`: the CRF's MAP class per object over the held-out scenes (the paper: 0.96);
* `path_kernel_accuracy`, `linear_accuracy`, `rbf_accuracy`: the paper's kernel comparison
  (Fig. 7): every curve resampled to one length, SVMs with the path, linear and RBF kernels;
  the path kernel with λ chosen by CV (`pairs.py`: exp(λ (k − 1)), λ = 0 the plain kernel),
  `plain_path_kernel_accuracy` the plain path kernel alone.

Real data: the MANIAC training split (80 demonstrations, read by the MANIAC importer), objects
labelled by kind (`classes.kind_class`: knives, spoons, choppers tools; the food ingredients;
bowls and cups containers; plates supports; boxes and unlabelled segments not scored), objects
that touch nothing left out (the model abstains on them: no interaction). The role model (the
shipped default's recipe, `service.affordance_training`) cross-validated by demonstration
(grouped folds: 5, quick 3; calibration and both abstention thresholds fitted inside each
training fold):

* `maniac_object_accuracy` — answers right over all scored objects (an abstention is not right);
* `maniac_answered_accuracy` — right over the answered ones; `maniac_abstained` — the share
  with `class: null`; `maniac_argmax_accuracy` — the most probable class, never abstaining;
* `maniac_majority_accuracy` — every object the training folds' most common class;
* `maniac_transfer_accuracy` — the shipped kitchen curve model's argmax on MANIAC unchanged
  (it abstains there in service: key-frame sampling is outside its domain; quick: every 4th demo).

MANIAC's key-frame centroids (about a dozen per demonstration, of whole segments) carry little
of the motion the curves need, which is why the default reads roles from contacts instead.

Spread, baselines, ablations (the paper's protocol where it has one):

* `object_accuracy_lo` / `_hi` — 95 % interval of the object accuracy, bootstrapped over held-out
  scenes (a scene's objects resampled together); `maniac_object_accuracy_lo` / `_hi` and
  `maniac_majority_accuracy_lo` / `_hi` the same over demonstrations of the cross-validation;
* `argmax_object_accuracy` — each object's class from independent per-pair decisions (every
  pair's most probable pair class votes for both its classes, the hand curve's for its one), no
  CRF; `crf_vs_argmax` the CRF's object accuracy minus it;
* `no_hand_object_accuracy` — the CRF without the hand node (the paper's graph);
* `path_budget`, `linear_budget`, `rbf_budget` — the number of settings each kernel's
  cross-validation chooses among (the budgets differ: path 384, RBF 16, linear 4 on the full
  grid; the small grid of `--quick` 16, 2, 4); the comparison is not at equal budgets.

Last line: `key=value` figures. `--quick` (≤ 60 s on an idle machine) uses fewer scenes and folds.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from memories.importers.maniac_graphml import import_maniac  # noqa: E402
from memories.validation import parse_memory  # noqa: E402
from parsers.spatial.affordance import kitchen  # noqa: E402
from parsers.spatial.affordance.classes import CLASSES, kind_class  # noqa: E402
from parsers.spatial.affordance.curves import resampled  # noqa: E402
from parsers.spatial.affordance.model import AffordanceModel, SceneCurves, default_labels, scene_curves  # noqa: E402
from parsers.spatial.affordance.pairs import LENGTH, PairClassifier  # noqa: E402
from parsers.spatial.affordance.role_model import N_TREES  # noqa: E402
from service.affordance_training import ROOT, demo_paths, demo_scene, evaluate  # noqa: E402
from service.affordances import shipped_doc  # noqa: E402

GENERATED = (
    "pair_accuracy",
    "object_accuracy",
    "object_accuracy_lo",
    "object_accuracy_hi",
    "argmax_object_accuracy",
    "crf_vs_argmax",
    "no_hand_object_accuracy",
    "path_kernel_accuracy",
    "linear_accuracy",
    "rbf_accuracy",
    "plain_path_kernel_accuracy",
)
MANIAC = (
    "maniac_object_accuracy",
    "maniac_majority_accuracy",
    "maniac_abstained",
    "maniac_answered_accuracy",
    "maniac_argmax_accuracy",
    "maniac_objects",
    "maniac_transfer_accuracy",
    "maniac_object_accuracy_lo",
    "maniac_object_accuracy_hi",
    "maniac_majority_accuracy_lo",
    "maniac_majority_accuracy_hi",
)
BUDGETS = ("path_budget", "linear_budget", "rbf_budget")
KEYS = (*GENERATED, *MANIAC, *(f"broad_{k}" for k in GENERATED), *BUDGETS)
BOOTSTRAP = 2000


def interval(groups: list[Any], hits: list[float], seed: int = 0) -> tuple[float, float]:
    """95 % interval of the accuracy by a bootstrap over groups (scenes, demonstrations):
    objects of one group are resampled together, as they are not independent."""
    by: dict[Any, list[float]] = {}
    for g, h in zip(groups, hits, strict=True):
        by.setdefault(g, []).append(float(h))
    sums = np.array([sum(v) for v in by.values()])
    counts = np.array([len(v) for v in by.values()])
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(sums), (BOOTSTRAP, len(sums)))
    acc = sums[draws].sum(1) / counts[draws].sum(1)
    lo, hi = np.quantile(acc, [0.025, 0.975])
    return float(lo), float(hi)


def argmax_classes(model: AffordanceModel, scene: SceneCurves) -> list[str]:
    """Each object's class without the CRF: every pair's most probable pair class votes for
    both its classes (an unordered pair says not which is which), the hand curve's for its one;
    ties go to the larger summed pair probability. Independent per-pair decisions."""
    pair, unary, _ = model.potentials(scene)
    n = len(scene.objects)
    out = []
    for i in range(n):
        votes, mass = np.zeros(len(CLASSES)), np.zeros(len(CLASSES))
        for j in range(n):
            if j != i and not np.allclose(pair[i, j], pair[i, j].flat[0]):  # a curve was classified
                a, b = np.unravel_index(int(np.argmax(pair[i, j])), pair[i, j].shape)
                votes[[a, b]] += 1
                mass += pair[i, j].sum(1)
        if not np.allclose(unary[i], unary[i, 0]):
            votes[int(np.argmax(unary[i]))] += 1
            mass += unary[i]
        best = np.flatnonzero(votes == votes.max())
        out.append(CLASSES[int(best[np.argmax(mass[best])])])
    return out


def per_object(model: AffordanceModel, test: list[SceneCurves]) -> tuple[list[int], list[bool], list[bool]]:
    """(scene index, CRF right, argmax right) per labelled object."""
    groups, crf_hits, argmax_hits = [], [], []
    for k, (scene, out) in enumerate(zip(test, model.predict(test), strict=True)):
        labels = default_labels(scene)
        for o, cls in zip(out["objects"], argmax_classes(model, scene), strict=True):
            if labels.get(o["id"]) in CLASSES:
                groups.append(k)
                crf_hits.append(o["class"] == labels[o["id"]])
                argmax_hits.append(cls == labels[o["id"]])
    return groups, crf_hits, argmax_hits


def scenes(first: int, n: int, variety: str, label: str) -> list[SceneCurves]:
    return [
        scene_curves(parse_memory(kitchen.generate(first + k, variety=variety)))
        for k in tqdm(range(n), desc=f"{label} ({variety})", file=sys.stderr)
    ]


def generated(quick: bool, variety: str) -> dict[str, float]:
    grid = "small" if quick else "full"
    n = (20 if variety == "paper" else 16) if quick else 40
    train = scenes(0, n, variety, "train scenes")
    test = scenes(10_000, n, variety, "test scenes")
    model = AffordanceModel(kernel="path", grid=grid).fit(train)
    tr_c, tr_y, _, _ = model.training_curves(train, [default_labels(s) for s in train])
    te_c, te_y, _, _ = model.training_curves(test, [default_labels(s) for s in test])
    out = {"pair_accuracy": model.pairs_.score(te_c, te_y), "object_accuracy": model.score(test)}
    print(
        f"[{variety}] path kernel on curves as they are: {model.pairs_.params_}, classes {dict(Counter(te_y))}",
        file=sys.stderr,
    )
    groups, crf_hits, argmax_hits = per_object(model, test)
    out["object_accuracy_lo"], out["object_accuracy_hi"] = interval(groups, crf_hits)
    out["argmax_object_accuracy"] = float(np.mean(argmax_hits))
    out["crf_vs_argmax"] = out["object_accuracy"] - out["argmax_object_accuracy"]
    flat = AffordanceModel(kernel="path", hand_node=False, grid=grid).fit(train)
    out["no_hand_object_accuracy"] = flat.score(test)
    print(
        f"[{variety}] object accuracy without the hand node (the paper's graph): {out['no_hand_object_accuracy']:.3f}",
        file=sys.stderr,
    )
    tr_r = [resampled(c, LENGTH) for c in tr_c]
    te_r = [resampled(c, LENGTH) for c in te_c]
    for kernel in ("path", "linear", "rbf"):
        clf = PairClassifier(kernel, grid=grid).fit(tr_r, tr_y)
        out[f"{'path_kernel' if kernel == 'path' else kernel}_accuracy"] = clf.score(te_r, te_y)
        print(f"[{variety}] {kernel:>7} on resampled curves: {clf.params_}", file=sys.stderr)
    plain = PairClassifier("path", grid=grid, lam=0.0).fit(tr_r, tr_y)  # the paper's kernel, λ = 0
    out["plain_path_kernel_accuracy"] = plain.score(te_r, te_y)
    print(f"[{variety}] plain path kernel (λ = 0): {plain.params_}", file=sys.stderr)
    return out


def maniac(quick: bool) -> dict[str, float]:
    """The role model cross-validated by demonstration on the shared MANIAC split (the shipped
    default's recipe), the majority baseline of the same folds, and the shipped kitchen curve
    model applied unchanged (`maniac_transfer_accuracy`: its argmax, abstentions aside)."""
    paths = demo_paths(ROOT)
    if not paths:
        print(f"MANIAC training split not found ({ROOT})", file=sys.stderr)
        return {}
    t0 = time.perf_counter()
    scenes = [demo_scene(p) for p in tqdm(paths, desc="maniac roles", file=sys.stderr)]
    cv = evaluate(scenes, folds=3 if quick else 5, n_trees=40 if quick else N_TREES)
    print(
        f"MANIAC role model, cross-validated by demonstration ({time.perf_counter() - t0:.1f} s): {cv}", file=sys.stderr
    )
    out = {f"maniac_{k}": float(v) for k, v in cv.items() if k not in ("thresholds", "folds", "objects", "records")}
    demos = [r[0] for r in cv["records"]]
    out["maniac_object_accuracy_lo"], out["maniac_object_accuracy_hi"] = interval(demos, [r[1] for r in cv["records"]])
    out["maniac_majority_accuracy_lo"], out["maniac_majority_accuracy_hi"] = interval(
        demos, [r[2] for r in cv["records"]]
    )
    out["maniac_objects"] = float(cv["objects"])
    doc = shipped_doc("kitchen")
    if doc is not None:
        kitchen_model = AffordanceModel.from_state(doc["state"])
        step = 4 if quick else 1
        memories = [parse_memory(import_maniac(p.read_bytes(), str(p.relative_to(ROOT)))) for p in paths[::step]]
        hits = total = 0
        for out_ in kitchen_model.predict(memories):
            for o in out_["objects"]:
                if kind_class(o["type"]) is not None:
                    total += 1
                    hits += o["class"] == kind_class(o["type"])
        acc = hits / total if total else float("nan")
        print(f"shipped kitchen model on MANIAC unchanged (argmax, {total} objects): {acc:.3f}", file=sys.stderr)
        out["maniac_transfer_accuracy"] = acc
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    warnings.filterwarnings("ignore", category=FutureWarning)
    t0 = time.perf_counter()
    figures = generated(args.quick, "paper")
    figures.update({f"broad_{k}": v for k, v in generated(args.quick, "broad").items()})
    figures.update(maniac(args.quick))
    grid = "small" if args.quick else "full"
    for kernel in ("path", "linear", "rbf"):  # settings each kernel's CV chooses among
        figures[f"{kernel}_budget"] = float(len(PairClassifier(kernel, grid=grid)._grid()))
    figures["total_s"] = time.perf_counter() - t0
    for k, v in figures.items():
        print(f"{k:>24}: {v:.4g}", file=sys.stderr)
    sys.stderr.flush()
    print(" ".join(f"{k}={figures.get(k, float('nan')):.4g}" for k in KEYS), flush=True)


if __name__ == "__main__":
    main()
