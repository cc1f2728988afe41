"""Benchmark of the spatial pipeline: relation extraction speed, similarity, recognition on
synthetic scenes and on the real MANIAC training split (../shared/data/maniac/training).

    .venv/bin/python bench/esec.py [--quick]
    .venv/bin/python bench/esec.py --held-out DIR   # seed 000's protocol on a held-out split

Last line: key=value figures (accuracy, sec_accuracy, prediction_pct, pairs_per_s, ratio_vs_loop,
maniac_cv_accuracy, maniac_cv_purity, maniac_prediction_pct…).

MANIAC figures are cross-validated within the 80 training demonstrations (the validation and
test splits are not here): nearest-class accuracy over repeated stratified 5-fold splits (mean
and standard deviation over splits) and leave-one-demo-out; clustering purity of each held-out
fold in random orders with the ε its training folds choose (`cv` rule, nested), clusters per
class and the most clusters one action is the majority of; the share of the chain (time) after
which online prediction settles on the right class, for held-out chains.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

# the repository in place of bench/ on the path: bench/http.py would shadow the standard library's http
sys.path[0] = str(Path(__file__).resolve().parents[1])

from memories.importers.maniac_graphml import import_maniac  # noqa: E402
from memories.validation import parse_memory  # noqa: E402
from parsers.spatial.derive import esec_from_memory  # noqa: E402
from parsers.spatial.epsilon import EPSILON_RULES  # noqa: E402
from parsers.spatial.esec import BLOCK_NAMES  # noqa: E402
from parsers.spatial.evaluation import cross_validate, kfold_splits, loo_splits, prediction_shares  # noqa: E402
from parsers.spatial.prediction import predict  # noqa: E402
from parsers.spatial.protocol import majority_share, paper_protocol, protocol_splits  # noqa: E402
from parsers.spatial.recognition import ESECModel, cluster_accuracy  # noqa: E402
from parsers.spatial.scenes import ACTIONS, Recording, generate  # noqa: E402
from parsers.spatial.similarity import similarity_matrix  # noqa: E402
from parsers.spatial.streams import relation_arrays  # noqa: E402
from parsers.spatial.timeline import Scene  # noqa: E402
from parsers.spatial.tolerances import DEFAULT  # noqa: E402
from parsers.spatial.vocab import DYNAMIC, STATIC  # noqa: E402
from tests.esec_reference import loop_relations  # noqa: E402


def random_scene(n_obj: int, n_frames: int, rng: np.random.Generator, points: int = 0) -> Scene:
    """Boxes drifting on random walks inside a 1 m cube, so pairs touch now and then."""
    t = np.arange(n_frames) / 30.0
    start = rng.uniform(0.0, 0.6, (n_obj, 3))
    walk = np.cumsum(rng.normal(0, 0.004, (n_frames, n_obj, 3)), axis=0)
    centre = start[None] + walk
    half = rng.uniform(0.03, 0.1, (n_obj, 3))
    lo, hi = centre - half, centre + half
    clouds = {}
    if points:
        unit = rng.uniform(-1, 1, (points, 3))
        for n in range(n_obj):
            clouds[n] = [centre[f, n] + unit * half[n] for f in range(n_frames)]
    return Scene([f"o{k}" for k in range(n_obj)], t, lo, hi, np.ones((n_frames, n_obj), bool), clouds)


def extraction(quick: bool, rng) -> dict[str, float]:
    n_obj, n_frames = 10, 10_000
    pairs = n_obj * (n_obj - 1) // 2
    scene = random_scene(n_obj, n_frames, rng)

    def vectorised() -> tuple[float, dict]:
        """Best of three. On this shared 2-core machine the same call takes 0.10-0.12 s in one
        process and 0.18-0.32 s in another (most often in its first calls: imports, page faults
        on arrays the allocator has not kept yet), so it is timed on both sides of the loop."""
        best, out = float("inf"), {}
        for _ in range(3):
            t0 = time.perf_counter()
            out = relation_arrays(scene, DEFAULT)
            best = min(best, time.perf_counter() - t0)
        return best, out

    vec_before, ctx = vectorised()
    loop_frames = range(100, 100 + (150 if quick else 1000))
    t0 = time.perf_counter()
    loop = loop_relations(scene, loop_frames)
    loop_s = time.perf_counter() - t0
    vec_after, _ = vectorised()  # again after the loop, which is seconds long: the two sides alike
    vec_s = min(vec_before, vec_after)
    loop_rate = len(loop_frames) * pairs / loop_s
    n = n_obj
    vec = [
        ("ANT"[ctx["touching"][f, i, j]], STATIC[ctx["static"][f, i, j]], DYNAMIC[ctx["dynamic"][f, i, j]])
        for f in loop_frames
        for i in range(n)
        for j in range(n)
        if i != j
    ]
    agree = float(np.mean([a == b for a, b in zip(vec, loop, strict=True)]))
    cloud_frames = 1_000 if quick else n_frames
    cscene = random_scene(n_obj, cloud_frames, rng, points=64)
    t0 = time.perf_counter()
    relation_arrays(cscene, DEFAULT)
    cloud_s = time.perf_counter() - t0
    rate = n_frames * pairs / vec_s
    return {
        "pairs_per_s": rate,
        "pairs_per_s_clouds": cloud_frames * pairs / cloud_s,
        "loop_pairs_per_s": loop_rate,
        "ratio_vs_loop": rate / loop_rate,
        "loop_agreement": agree,
        "extract_s": vec_s,
    }


def chains(demos):
    out = []
    for d in tqdm(demos, desc="ESECs", file=sys.stderr, leave=False):
        items = esec_from_memory(d.memory())
        out.append(items[0]["esec"] if items else {"rows": [], "times": [], "start": 0, "end": 0})
    return out


def recognition(quick: bool) -> dict[str, float]:
    """Train on 8 x 5 demos, cluster 8 x 15 (8 x 6 with --quick, so the quick run stays under a
    minute on a loaded 2-core machine; `similarity_matrix_s` is then for those 48 ESECs), and
    classify 8 x 3 recording-like demos (segment centroids, key-frame contacts, second hand)."""
    train = [generate(a, 1000 + k) for a in ACTIONS for k in range(5)]
    test = [generate(a, 5000 + k) for a in ACTIONS for k in range(6 if quick else 15)]
    Xtr, ytr = chains(train), [d.label for d in train]
    Xte, yte = chains(test), [d.label for d in test]
    t0 = time.perf_counter()
    similarity_matrix(Xte)
    sim_s = time.perf_counter() - t0
    order = np.random.default_rng(7).permutation(len(Xte))
    out: dict[str, float] = {"similarity_matrix_s": sim_s, "demos": float(len(Xte))}
    model = ESECModel().fit(Xtr, ytr)
    clusters = model.cluster(Xte, order=order)
    out["accuracy"] = cluster_accuracy(clusters, yte)
    out["clusters"] = float(len(clusters))
    out["epsilon"] = model.epsilon_min_
    robust = ESECModel(epsilon_rule="percentile").fit(Xtr, ytr)
    rc = robust.cluster(Xte, order=order)
    out["accuracy_robust"] = cluster_accuracy(rc, yte)
    out["clusters_robust"] = float(len(rc))
    out["epsilon_robust"] = robust.epsilon_robust_
    out["nn_accuracy"] = model.score(Xte, yte)
    sec = ESECModel(blocks=("touching",)).fit(Xtr, ytr)
    out["sec_accuracy"] = cluster_accuracy(sec.cluster(Xte, order=order), yte)
    out["sec_nn_accuracy"] = sec.score(Xte, yte)
    subset = range(0, len(Xte), 6) if quick else range(len(Xte))
    cache: dict = {}
    times = [
        predict(model, Xte[i], truth=yte[i], cache=cache)["prediction_time"]
        for i in tqdm(subset, desc="predict", file=sys.stderr, leave=False)
    ]
    out["prediction_pct"] = 100.0 * float(np.mean(times))
    rec = [generate(a, 7000 + k, recording=Recording(noise=0.01)) for a in ACTIONS for k in range(3)]
    out["rec_accuracy"] = model.score(chains(rec), [d.label for d in rec])
    out["prediction_demos"] = float(len(times))
    return out


def denoise(quick: bool) -> dict[str, float]:
    """The grammar's denoising (`parsers.spatial.flicker`): every row and block of generated
    demonstrations (the clean sequences), flicker injected at 1 % of frames in runs of 1-6
    frames (half of them by an illegal transition where the block has one), cleaned with no
    cleaning, flicker merging only, and merging plus the grammar (k = 3 frames at 30 fps)."""
    from parsers.spatial.derive import relations_context
    from parsers.spatial.flicker import CLEANERS, denoising

    sequences = []
    for a in ACTIONS:
        for k in range(1 if quick else 4):
            ctx = relations_context(generate(a, 9000 + k).memory(), calculi=("touching", "static", "dynamic"))
            if ctx is None:
                continue
            n = ctx["touching"].shape[1]
            for i in range(n):
                for j in range(n):
                    for blk in ("touching", "static", "dynamic") if i != j else ():
                        if np.any(ctx[blk][:, i, j] != 0):
                            sequences.append((blk, ctx[blk][:, i, j]))
    out: dict[str, float] = {"denoise_sequences": float(len(sequences))}
    for blk in ("static", "dynamic", None):
        part = [x for x in sequences if blk is None or x[0] == blk]
        figures = denoising(part, k=3, rate=0.01, max_run=6)
        tag = "" if blk is None else f"{blk}_"
        for how in CLEANERS:
            out[f"denoise_{tag}frames_{how}"] = figures[how]["frame_accuracy"]
            out[f"denoise_{tag}exact_{how}"] = figures[how]["exact_runs"]
    return out


# ------------------------------------------------------------------ ESEC at scale
def reference_lcs(a, b) -> float:
    """The `lcs` similarity as implemented before it was made fast (the baseline of
    `similarity_ratio_vs_reference` and `classify_ratio_vs_reference`): every row pair compared
    afresh for every chain pair, each block's columns deduplicated per pair, the column LCS by
    the numpy dynamic programme over the 0/1 match matrix."""
    from scipy.optimize import linear_sum_assignment

    from parsers.spatial import similarity as sim

    a, b = sim._canonical(a, b)
    if a.cells.size == 0 or b.cells.size == 0:
        return 0.0

    def row_similarity(x: np.ndarray, y: np.ndarray) -> float:
        x, y = sim._compress(x), sim._compress(y)
        if x.shape[0] == 0 or y.shape[0] == 0:
            return 0.0
        short, long = (x, y) if x.shape[0] <= y.shape[0] else (y, x)
        windows = np.lib.stride_tricks.sliding_window_view(long, short.shape[0])
        return 100.0 * float((windows == short).sum(1).max()) / long.shape[0]

    n_b = a.cells.shape[2]
    psi = np.zeros((len(a.rows), len(b.rows)))
    for k in range(n_b):
        ca, cb = a.cells[:, :, k], b.cells[:, :, k]
        psi += np.array([[row_similarity(x, y) for y in cb] for x in ca]).reshape(psi.shape)
    psi /= max(n_b, 1)
    same_role = np.array([[x == y for y in b.rows] for x in a.rows], float).reshape(psi.shape)
    ra, rb = linear_sum_assignment(psi + 1e-3 * same_role, maximize=True)
    out = []
    for k in range(n_b):
        x = sim.Encoded(a.rows, sim._dedupe_columns(a.cells[:, :, k : k + 1]))
        y = sim.Encoded(b.rows, sim._dedupe_columns(b.cells[:, :, k : k + 1]))
        ka, kb = sim._dedupe_columns(x.cells[ra]), sim._dedupe_columns(y.cells[rb])
        match = (ka[:, :, None, :] == kb[:, None, :, :]).all(axis=(0, 3)).astype(float)
        coverage = len(ra) / max(x.cells.shape[0], y.cells.shape[0])
        out.append(100.0 * sim.lcs_length(match) / max(ka.shape[1], kb.shape[1]) * coverage)
    return float(np.mean(out))


def variants(base: list[dict], n: int, rng: np.random.Generator) -> list[dict]:
    """n chains like real ones: each a generated action's chain with columns dropped or repeated
    at random and a few cells of its dynamic block changed (noise where recordings have it)."""
    out = []
    for i in range(n):
        e = base[i % len(base)]
        n_c = len(e["times"])
        keep = sorted(rng.choice(n_c, size=max(1, n_c - int(rng.integers(0, 3))), replace=False).tolist())
        if rng.random() < 0.5 and n_c:
            keep.insert(int(rng.integers(0, len(keep))), keep[int(rng.integers(0, len(keep)))])
        v = {**e, "times": [e["times"][c] for c in keep]}
        for blk in ("touching", "static", "dynamic"):
            v[blk] = [[row[c] for c in keep] for row in e[blk]]
        for row in v["dynamic"]:
            for c in range(len(row)):
                if rng.random() < 0.03:
                    row[c] = DYNAMIC[int(rng.integers(0, len(DYNAMIC)))]
        out.append(v)
    return out


def at_scale(quick: bool) -> dict[str, float]:
    """The similarity matrix of 1,000 chains (100 with --quick) and classifying one chain
    against 10,000 stored exemplars, each against `reference_lcs` on a
    random sample of the same pairs (the answers must agree). The similarity's caches are
    cleared before the matrix and before every timed query, so no figure reuses an answer."""
    from parsers.spatial import similarity as sim

    rng = np.random.default_rng(11)
    demos = [generate(a, 3000 + k) for a in ACTIONS for k in range(3)]
    kept = [(c, d.label) for c, d in zip(chains(demos), demos, strict=True) if c["rows"]]
    base = [c for c, _ in kept]
    n_chains, n_exemplars = (100, 10_000) if quick else (1_000, 10_000)
    pool = variants(base, n_chains, rng)
    sim.clear_caches()
    t0 = time.perf_counter()
    matrix = similarity_matrix(pool)
    matrix_s = time.perf_counter() - t0
    pairs = n_chains * (n_chains - 1) // 2
    enc = [sim.encode(e) for e in pool]
    sample = [tuple(rng.choice(n_chains, 2, replace=False)) for _ in range(100 if quick else 400)]
    t0 = time.perf_counter()
    ref = [reference_lcs(enc[i], enc[j]) for i, j in tqdm(sample, desc="reference", file=sys.stderr, leave=False)]
    ref_rate = len(sample) / (time.perf_counter() - t0)
    agree = float(np.max(np.abs(np.array(ref) - np.array([matrix[i, j] for i, j in sample]))))
    out = {
        "similarity_chains": float(n_chains),
        "similarity_matrix_chains_s": matrix_s,
        "similarity_pairs_per_s": pairs / matrix_s,
        "similarity_reference_pairs_per_s": ref_rate,
        "similarity_ratio_vs_reference": pairs / matrix_s / ref_rate,
        "similarity_max_diff_vs_reference": agree,
    }
    exemplars = variants(base, n_exemplars, rng)
    labels = [kept[i % len(kept)][1] for i in range(n_exemplars)]  # variants cycle through base
    state = {
        "similarity": "lcs", "blocks": ["touching", "static", "dynamic"], "percentile": 5.0,
        "epsilon": 50.0, "epsilon_min": 50.0, "epsilon_robust": 50.0,
        "classes": sorted(set(labels)), "labels": labels, "exemplars": exemplars,
    }  # fmt: skip
    model = ESECModel.from_state(state)
    query = variants(base, 1, np.random.default_rng(5))
    model.predict(query)  # the exemplars encoded once, as a served model keeps them
    times = []
    for _ in range(3):  # best of three, as for extraction: one query is a short, noisy figure
        sim.clear_caches()  # a new query: nothing it was compared with before is remembered
        t0 = time.perf_counter()
        model.predict(query)
        times.append(time.perf_counter() - t0)
    q = sim.encode(query[0])
    ref_ex = [sim.encode(e) for e in exemplars[:200]]
    t0 = time.perf_counter()
    for e in ref_ex:
        reference_lcs(q, e)
    ref_classify_s = (time.perf_counter() - t0) / len(ref_ex) * n_exemplars
    out.update(
        {
            "classify_exemplars": float(n_exemplars),
            "classify_ms": 1000 * min(times),
            "classify_reference_ms": 1000 * ref_classify_s,
            "classify_ratio_vs_reference": ref_classify_s / min(times),
        }
    )
    return out


MANIAC = Path(__file__).resolve().parents[2] / "shared" / "data" / "maniac" / "training"


def maniac_chains(root: Path = MANIAC) -> tuple[list[dict], list[str]]:
    """The whole-demonstration ESEC and the folder label of every graph under `root`
    (`<ACTION>_SECs/<Demo>/GraphML.xml`; the training split by default)."""
    chains, labels = [], []
    for path in tqdm(sorted(root.glob("*/*/GraphML.xml")), desc="MANIAC", file=sys.stderr, leave=False):
        doc = import_maniac(path.read_bytes(), "/".join(path.parts[-3:]))
        items = esec_from_memory(parse_memory(doc))
        chains.append(items[0]["esec"] if items else {"rows": [], "times": [], "start": 0, "end": 0})
        labels.append(doc["memory"]["meta"]["label"])
    return chains, labels


def per_fold(figures, folds: int, orders: int) -> None:
    """The first repeat's folds one by one (stderr): accuracy, and purity, clusters per class
    and the most clusters of one action over the fold's random orders."""
    for k in range(folds):
        runs = slice(k * orders, (k + 1) * orders)
        print(
            f"fold {k + 1}: accuracy {figures.accuracy[k]:.3f}  purity {np.mean(figures.purity[runs]):.3f}"
            f"  clusters/class {np.mean(figures.clusters_per_class[runs]):.2f}"
            f"  max clusters/action {max(figures.max_clusters_per_action[runs])}  epsilon {figures.epsilon[k]:.1f}",
            file=sys.stderr,
        )


def maniac(quick: bool) -> dict[str, float]:
    """Real-data figures on the MANIAC training split (empty without the shared data)."""
    if not MANIAC.exists():
        print(f"no MANIAC data at {MANIAC}: maniac_* figures skipped", file=sys.stderr)
        return {}
    t0 = time.perf_counter()
    chains, labels = maniac_chains()
    sim = similarity_matrix(chains)
    sec = similarity_matrix(chains, blocks=("touching",))
    out: dict[str, float] = {"maniac_demos": float(len(chains)), "maniac_similarity_s": time.perf_counter() - t0}
    repeats = 3 if quick else 10
    folds = kfold_splits(labels, folds=5, repeats=repeats)
    figures = cross_validate(sim, labels, folds, orders=3 if quick else 10)
    per_fold(figures, folds=5, orders=3 if quick else 10)
    cv = figures.summary()
    out["maniac_cv_accuracy"] = cv["accuracy"]
    out["maniac_cv_accuracy_std"] = cv["accuracy_std"]
    loo = cross_validate(sim, labels, loo_splits(len(labels)), cluster=False)
    out["maniac_loo_accuracy"] = loo.summary()["accuracy"]
    out["maniac_cv_purity"] = cv["purity"]
    out["maniac_cv_purity_std"] = cv["purity_std"]
    out["maniac_clusters_per_class"] = cv["clusters_per_class"]
    out["maniac_max_clusters_per_action"] = cv["max_clusters_per_action"]
    out["maniac_epsilon"] = cv["epsilon"]
    halves = cross_validate(sim, labels, kfold_splits(labels, folds=2, repeats=repeats), orders=3).summary()
    out["maniac_half_purity"] = halves["purity"]
    out["maniac_half_clusters_per_class"] = halves["clusters_per_class"]
    y = np.asarray(labels, dtype=object)
    out["maniac_epsilon_min_rule"] = EPSILON_RULES["min"](sim, y)[0]
    sec_cv = cross_validate(sec, labels, folds, cluster=False).summary()
    out["maniac_sec_cv_accuracy"] = sec_cv["accuracy"]
    out["maniac_sec_cv_accuracy_std"] = sec_cv["accuracy_std"]
    out.update(paper_figures(labels, sim, sec, quick))
    for name, blocks, matrix in (("", BLOCK_NAMES, sim), ("sec_", ("touching",), sec)):
        shares = prediction_shares(
            lambda blocks=blocks: ESECModel(blocks=blocks, epsilon_rule="min"),
            chains,
            labels,
            matrix,
            kfold_splits(labels, 5, 1),
            2 if quick else None,
        )
        if not name:
            out["maniac_prediction_pct"] = shares["time_pct"]
            out["maniac_prediction_col_pct"] = shares["column_pct"]
            out["maniac_prediction_chains"] = shares["chains"]
        for key in ("t0_share", "never_share", "settled_mean_pct", "settled_median_pct", "settled_after_t0_mean_pct"):
            out[f"{name}prediction_{key}"] = shares[key]
    # chance rows: ESEC models fitted on shuffled training labels; always the majority class
    chance = prediction_shares(
        lambda: ESECModel(epsilon_rule="min"),
        chains,
        labels,
        sim,
        kfold_splits(labels, 5, 1),
        1 if quick else None,
        shuffle_seed=0,
    )
    out["prediction_shuffled_t0_share"] = chance["t0_share"]
    out["prediction_shuffled_never_share"] = chance["never_share"]
    out["prediction_majority_t0_share"] = float(
        np.mean(
            [majority_share(np.asarray(labels)[tr], np.asarray(labels)[te]) for tr, te in kfold_splits(labels, 5, 1)]
        )
    )
    return out


def paper_figures(labels: list[str], sim: np.ndarray, sec: np.ndarray, quick: bool) -> dict[str, float]:
    """Seed 000's protocol beside ours (`parsers.spatial.protocol`): ESEC and SEC on the same
    stratified halves (the training split names no actors, so the splits cannot be
    actor-disjoint), ε by the paper's `min` rule on the training half, the held-out half
    clustered whole in random orders; the chance rows; our `cv` rule on the same splits; and
    the paper's literal in-sample run (all 80 clustered, ε from all 80)."""
    splits = protocol_splits(labels, folds=2, repeats=2 if quick else 10)
    orders = 3 if quick else 10
    sims = {"esec": sim, "sec": sec}
    paper = paper_protocol(sims, labels, splits, orders=orders, epsilon_rule="min").summary()
    ours = paper_protocol(sims, labels, splits, orders=orders, epsilon_rule="cv").summary()
    every = [(np.arange(len(labels)), np.arange(len(labels)))]
    insample = paper_protocol(sims, labels, every, orders=orders, epsilon_rule="min").summary()
    for name, figures in (("paper", paper), ("ours", ours), ("insample", insample)):
        for kind in ("esec", "sec"):
            print(
                f"{name:>8} {kind}: purity {figures[kind]['purity']:.3f} ± {figures[kind]['purity_std']:.3f}"
                f"  shuffled {figures[kind]['shuffled']:.3f}  clusters/class {figures[kind]['clusters_per_class']:.2f}"
                f"  epsilon {figures[kind]['epsilon']:.1f}",
                file=sys.stderr,
            )
    return {
        "paper_protocol_esec": paper["esec"]["purity"],
        "paper_protocol_esec_std": paper["esec"]["purity_std"],
        "paper_protocol_sec": paper["sec"]["purity"],
        "paper_protocol_sec_std": paper["sec"]["purity_std"],
        "paper_protocol_epsilon": paper["esec"]["epsilon"],
        "paper_protocol_sec_epsilon": paper["sec"]["epsilon"],
        "purity_shuffled": paper["esec"]["shuffled"],
        "purity_shuffled_sec": paper["sec"]["shuffled"],
        "purity_majority": paper["majority"]["purity"],
        "cv_protocol_esec": ours["esec"]["purity"],
        "cv_protocol_sec": ours["sec"]["purity"],
        "cv_purity_shuffled": ours["esec"]["shuffled"],
        "insample_protocol_esec": insample["esec"]["purity"],
        "insample_protocol_sec": insample["sec"]["purity"],
        "paper_protocol_actor_disjoint": 0.0,
    }


def held_out(root: Path, orders: int = 10) -> dict[str, float]:
    """Seed 000's protocol on held-out demonstrations (a MANIAC split under `root`, laid out
    as the training one): ε by the `min` rule on the training split only, every held-out
    demonstration clustered in `orders` random orders, ESEC and SEC on the same orders."""
    train, train_labels = maniac_chains()
    test, test_labels = maniac_chains(root)
    if not test:
        raise SystemExit(f"no <ACTION>_SECs/<Demo>/GraphML.xml under {root}")
    chains, labels = train + test, train_labels + test_labels
    split = [(np.arange(len(train)), np.arange(len(train), len(chains)))]
    sims = {"esec": similarity_matrix(chains), "sec": similarity_matrix(chains, blocks=("touching",))}
    out: dict[str, float] = {"heldout_demos": float(len(test))}
    for rule, tag in (("min", "paper"), ("cv", "cv")):
        figures = paper_protocol(sims, labels, split, orders=orders, epsilon_rule=rule).summary()
        for kind in ("esec", "sec"):
            out[f"heldout_{tag}_protocol_{kind}"] = figures[kind]["purity"]
            out[f"heldout_{tag}_protocol_{kind}_std"] = figures[kind]["purity_std"]
            out[f"heldout_{tag}_{kind}_shuffled"] = figures[kind]["shuffled"]
            out[f"heldout_{tag}_{kind}_epsilon"] = figures[kind]["epsilon"]
        out["heldout_majority"] = figures["majority"]["purity"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument(
        "--held-out",
        type=Path,
        help="a held-out MANIAC split (laid out as training/): only the paper protocol on it, ε from training",
    )
    args = ap.parse_args()
    if args.held_out is not None:
        figures = held_out(args.held_out, orders=3 if args.quick else 10)
        print(" ".join(f"{k}={v:.4g}" for k, v in figures.items()), flush=True)
        return
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    figures = extraction(args.quick, rng)
    figures.update(recognition(args.quick))
    figures.update(denoise(args.quick))
    figures.update(at_scale(args.quick))
    figures.update(maniac(args.quick))
    figures["total_s"] = time.perf_counter() - t0
    for k, v in figures.items():
        print(f"{k:>22}: {v:.4g}", file=sys.stderr)
    sys.stderr.flush()
    print(" ".join(f"{k}={v:.4g}" for k, v in figures.items()), flush=True)


if __name__ == "__main__":
    main()
