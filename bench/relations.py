"""Benchmark of the neural-logic relations: grounding accuracy, real-data disagreement, speed.

* `rule_accuracy`, `learned_accuracy`: mean per-relation accuracy on held-out generated pairs
  (seed 1013, never used in training) of the rule-based answer and of the shipped network, both
  on the same noisy observations (eight boundary points of a sampled surface cloud), against the
  rule on the clean boxes. The paper reports 0.98–0.99 per relation.
* `real_disagreement`: share of (frame, evaluated pair, relation) entries where the network and
  the rules disagree on real memories — the MANIAC training split (key-frame centroids: the
  boundary points collapse to one point) and the bundled samples (boxes).
* `contact_disagreement` (MANIAC; `samples_contact_disagreement` the bundled samples): the
  share where the two disagree on Contact alone, which the average over the eight relations
  hides; `directional_disagreement` the six directional relations. Neither has ground truth.
* `learned_inference_accuracy` / `rule_inference_accuracy` (and `_f1`): the complex relations
  inferred from the network's fundamental relations (`grounding=learned`, the
  `learned_inference` calculus) and from the rule's, on the same noisy observations of held-out
  generated scenes of six objects, against those inferred from the clean boxes; with the
  shares of pairs the inference block found contradictory (`*_contradiction_rate`) or related
  both ways through a cycle (`*_cycle_rate`), and Contact's own accuracy.
* `logic_loss_accuracy_150` / `plain_loss_accuracy_150`: held-out accuracy of the network
  trained on 150 labelled pairs per relation (1,200: for each relation 150 pairs in which it
  holds, as the paper selects its training set) with the logic-rule loss and with plain
  supervision (mean and std over seeds; 1 seed with --quick, 5 without).
* `complex_per_s`: (frame, object triple) evaluations of the inference block (closure,
  complex relations, Between) per second; `ratio_vs_loop` against the per-triple Python loop of
  `tests/logic_reference.py` on the same frames.

Last line: `key=value` figures. `--quick` (≤ 60 s) uses fewer pairs and demonstrations.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from memories.validation import parse_memory  # noqa: E402
from parsers.spatial.derive import relations_context  # noqa: E402
from parsers.spatial.directional import CODES  # noqa: E402
from parsers.spatial.grounded_inference import inference_accuracy, loss_comparison, scene_groundings  # noqa: E402
from parsers.spatial.inference import between, infer  # noqa: E402
from parsers.spatial.learned import shipped_model  # noqa: E402
from parsers.spatial.relation_pairs import accuracy, generate_pairs, generate_scenes  # noqa: E402
from tests.logic_reference import infer_frame  # noqa: E402
from tests.maniac import demo_dirs, memory_doc  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[1] / "memories" / "samples"
HELD_OUT_SEED = 1013


def generated(quick: bool) -> dict[str, float]:
    test = generate_pairs(3000 if quick else 20000, HELD_OUT_SEED)
    model = shipped_model()
    learned = accuracy(model.predict(test.features), test.truth)
    rule = accuracy(test.rule, test.truth)
    print(f"{'relation':>10} {'learned':>8} {'rule':>8}   ({len(test)} held-out generated pairs)", file=sys.stderr)
    for code in learned:
        print(f"{code:>10} {learned[code]:8.4f} {rule[code]:8.4f}", file=sys.stderr)
    return {
        "rule_accuracy": rule["mean"],
        "learned_accuracy": learned["mean"],
        "learned_min": min(v for k, v in learned.items() if k != "mean"),
    }


def disagreement(docs: list[dict], label: str) -> tuple[int, np.ndarray]:
    """(evaluated entries, per-relation disagreement counts) over the documents."""
    total, per = 0, np.zeros(len(CODES))
    for doc in tqdm(docs, desc=label, file=sys.stderr, leave=False):
        ctx = relations_context(parse_memory(doc), calculi=("fundamental", "learned"))
        if ctx is None:
            continue
        rule, net = ctx["holds"]["fundamental"], ctx["holds"]["learned"]
        idx, _ = ctx["learned_proba"]
        total += idx[0].size
        per += [np.count_nonzero(rule[c][idx] != net[c][idx]) for c in CODES]
    return total, per


def real(quick: bool) -> dict[str, float]:
    demos = demo_dirs()
    if not demos:
        print("MANIAC training split not found (../shared/data/maniac/training): samples only", file=sys.stderr)
    demos = demos[::5] if quick else demos
    maniac = disagreement([memory_doc(p) for p in demos], "maniac")
    samples = disagreement([json.loads(p.read_text()) for p in sorted(SAMPLES.glob("*.json"))], "samples")
    out = {}
    for name, (n, per) in (("maniac", maniac), ("samples", samples)):
        if n:
            rates = per / n
            print(
                f"disagreement on {name} ({n} frame-pairs): "
                + " ".join(f"{c}={r:.3f}" for c, r in zip(CODES, rates, strict=True)),
                file=sys.stderr,
            )
            out[f"{name}_disagreement"] = float(rates.mean())
            prefix = "" if name == "maniac" else f"{name}_"
            out[f"{prefix}contact_disagreement"] = float(rates[CODES.index("T")])
            out[f"{prefix}directional_disagreement"] = float(rates[: CODES.index("T")].mean())
    n = maniac[0] + samples[0]
    out["real_disagreement"] = float((maniac[1] + samples[1]).sum() / (len(CODES) * max(n, 1)))
    return out


def grounded(quick: bool) -> dict[str, float]:
    """Seed 003's claims (`parsers.spatial.grounded_inference`): complex relations inferred from
    the network's fundamental relations (`grounding=learned`) and from the rule's, both on the
    same noisy observations of held-out generated scenes, against those inferred from the clean
    boxes; and the logic-rule loss against plain supervision at 150 labelled pairs per relation
    (the paper's training set: 8 x 150), same seeds and data, scored on held-out pairs."""
    scenes = generate_scenes(200 if quick else 1000, 6, HELD_OUT_SEED)
    scored = inference_accuracy(scene_groundings(scenes, shipped_model()))
    for name, row in scored.items():
        print(f"{name:>8} grounding: " + " ".join(f"{k}={v:.4f}" for k, v in row.items()), file=sys.stderr)
    losses = loss_comparison(150, seeds=(0,) if quick else (0, 1, 2, 3, 4))
    print(f"loss comparison ({losses['pairs']} labelled pairs): {losses}", file=sys.stderr)
    learned, rule = scored["learned"], scored["rule"]
    return {
        "learned_inference_accuracy": learned["inference_accuracy"],
        "rule_inference_accuracy": rule["inference_accuracy"],
        "learned_inference_f1": learned["inference_f1"],
        "rule_inference_f1": rule["inference_f1"],
        "learned_contact_accuracy": learned["contact_accuracy"],
        "learned_contradiction_rate": learned["contradiction_rate"],
        "learned_cycle_rate": learned["cycle_rate"],
        "rule_contradiction_rate": rule["contradiction_rate"],
        "rule_cycle_rate": rule["cycle_rate"],
        "logic_loss_accuracy_150": losses["logic"],
        "logic_loss_accuracy_150_std": losses["logic_std"],
        "plain_loss_accuracy_150": losses["plain"],
        "plain_loss_accuracy_150_std": losses["plain_std"],
        "logic_loss_contact_150": losses["logic_contact"],
        "plain_loss_contact_150": losses["plain_contact"],
    }


def random_fundamental(rng: np.random.Generator, frames: int, n: int) -> dict[str, np.ndarray]:
    """Consistent fundamental relations of moving random boxes (the rule grounding of them)."""
    from parsers.spatial.directional import fundamental

    centre = rng.uniform(-1, 1, (1, n, 3)) + np.cumsum(rng.normal(0, 0.01, (frames, n, 3)), 0)
    size = rng.uniform(0.05, 0.4, (1, n, 3))
    valid = rng.random((frames, n, n)) < 0.6
    valid = np.triu(valid, 1)
    valid = valid | np.swapaxes(valid, 1, 2)
    touch = rng.random((frames, n, n)) < 0.1
    touch = touch | np.swapaxes(touch, 1, 2)
    return fundamental(centre - size / 2, centre + size / 2, touch, valid, 0.01)


def speed(quick: bool) -> dict[str, float]:
    rng = np.random.default_rng(0)
    n, frames = 12, 100 if quick else 400
    fund = random_fundamental(rng, frames, n)
    t0 = time.perf_counter()
    out, _ = infer(fund)
    between(out)
    vec = time.perf_counter() - t0
    loop_frames = 2 if quick else 6
    t0 = time.perf_counter()
    for f in range(loop_frames):
        infer_frame({k: v[f] for k, v in fund.items()})
    loop = (time.perf_counter() - t0) / loop_frames
    rate = frames * n**3 / vec
    return {"complex_per_s": rate, "ratio_vs_loop": rate / (n**3 / loop)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    t0 = time.perf_counter()
    figures = generated(args.quick)
    figures.update(real(args.quick))
    figures.update(grounded(args.quick))
    figures.update(speed(args.quick))
    figures["total_s"] = time.perf_counter() - t0
    for k, v in figures.items():
        print(f"{k:>22}: {v:.4g}", file=sys.stderr)
    sys.stderr.flush()
    print(" ".join(f"{k}={v:.4g}" for k, v in figures.items()), flush=True)


if __name__ == "__main__":
    main()
