"""Cross-validated recognition figures of labelled ESECs (what bench/esec.py reports).

Everything works on one precomputed similarity matrix of all chains (a chain's similarity to
another does not depend on training), so a split is just index sets: nearest-class accuracy of
the held-out part against the training part, clustering of the held-out part in random orders
with the ε the training part yields (the model's own ε: nested, the held-out part never chooses
it), and online prediction of held-out chains by a model fitted on the training part.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sklearn.model_selection import LeaveOneOut, RepeatedStratifiedKFold

from parsers.spatial.epsilon import EPSILON_RULES, online_clusters, purity
from parsers.spatial.prediction import PrefixCache, column_share, predict, settled_column

Split = tuple[np.ndarray, np.ndarray]


def kfold_splits(labels: Sequence[Any], folds: int = 5, repeats: int = 10, seed: int = 0) -> list[Split]:
    """Repeated stratified k-fold (train, test) index pairs."""
    y = np.asarray(labels, dtype=object)
    splitter = RepeatedStratifiedKFold(n_splits=folds, n_repeats=repeats, random_state=seed)
    return list(splitter.split(np.zeros(len(y)), y.astype(str)))


def loo_splits(n: int) -> list[Split]:
    return list(LeaveOneOut().split(np.zeros(n)))


def nearest_class(sim: np.ndarray, train_labels: np.ndarray) -> np.ndarray:
    """Label of the most similar training chain per row of `sim` (test x train); ties go to the
    class that sorts first, like `ESECModel.predict`."""
    classes = np.array(sorted(set(train_labels.tolist())), dtype=object)
    scores = np.stack([sim[:, train_labels == c].max(1) for c in classes], 1)
    arr: np.ndarray = classes[scores.argmax(1)]
    return arr


def clusters_per_action(clusters: Sequence[Sequence[int]], labels: np.ndarray) -> int:
    """Most clusters any one action is the majority of."""
    owners = Counter(Counter(labels[i] for i in c).most_common(1)[0][0] for c in clusters if c)
    return max(owners.values()) if owners else 0


def summarise(figures: object, names: Sequence[str], *, least: bool = False) -> dict[str, float]:
    """Mean and standard deviation of each named list of per-split figures (with `least`, also its
    minimum); a list nothing was measured for is left out rather than reported as NaN."""
    out: dict[str, float] = {}
    for name in names:
        values = np.asarray(getattr(figures, name), float)
        if values.size:
            out[name] = float(values.mean())
            out[f"{name}_std"] = float(values.std())
            if least:
                out[f"{name}_min"] = float(values.min())
    return out


@dataclass
class Figures:
    """Per-split figures; `summary()` gives means and standard deviations."""

    accuracy: list[float] = field(default_factory=list)
    purity: list[float] = field(default_factory=list)
    clusters_per_class: list[float] = field(default_factory=list)
    max_clusters_per_action: list[int] = field(default_factory=list)
    epsilon: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        names = ("accuracy", "purity", "clusters_per_class", "max_clusters_per_action", "epsilon")
        return summarise(self, names, least=True)


def cross_validate(
    sim: np.ndarray,
    labels: Sequence[Any],
    splits: Sequence[Split],
    epsilon_rule: str = "cv",
    orders: int = 5,
    seed: int = 0,
    cluster: bool = True,
    **rule_args: Any,
) -> Figures:
    """Nearest-class accuracy and (optionally) clustering of every split's held-out part."""
    y = np.asarray(labels, dtype=object)
    rng = np.random.default_rng(seed)
    figures = Figures()
    for train, test in splits:
        predicted = nearest_class(sim[np.ix_(test, train)], y[train])
        figures.accuracy.append(float(np.mean(predicted == y[test])))
        if not cluster or len(test) < 2:
            continue
        eps, _ = EPSILON_RULES[epsilon_rule](sim[np.ix_(train, train)], y[train], seed=seed, **rule_args)
        figures.epsilon.append(eps)
        sub, lab = sim[np.ix_(test, test)], y[test]
        n_classes = len(set(lab.tolist()))
        for _ in range(orders):
            clusters = online_clusters(sub, eps, rng.permutation(len(test)))
            figures.purity.append(purity(clusters, lab))
            figures.clusters_per_class.append(len(clusters) / n_classes)
            figures.max_clusters_per_action.append(clusters_per_action(clusters, lab))
    return figures


def prediction_shares(
    model_factory: Any,
    chains: Sequence[dict[str, Any]],
    labels: Sequence[Any],
    sim: np.ndarray,
    splits: Sequence[Split],
    per_class: int | None = None,
    shuffle_seed: int | None = None,
) -> dict[str, float]:
    """Mean share of the chain (time and columns) after which the true class is the single
    top-ranked one and stays so, over held-out chains of the splits (at most `per_class` of
    each class, for quick runs). A chain that never settles counts 100 % in those means, and
    one settled from its first column (the initial configuration alone) 0 %, so the mean
    mixes three things; `settled_summary` (in the returned figures) keeps them apart.
    `shuffle_seed` gives the chance row: every model is fitted on its training labels
    permuted (the same exemplars), and scored against the true labels."""
    y = np.asarray(labels, dtype=object)
    fit_labels = y if shuffle_seed is None else np.random.default_rng(shuffle_seed).permutation(y)
    times, cols, correct = [], [], []
    first: list[int | None] = []
    taken: Counter[Any] = Counter()
    for train, test in splits:
        chosen = [i for i in test if per_class is None or taken[y[i]] < per_class]
        if not chosen:
            continue
        model = model_factory().fit([chains[i] for i in train], fit_labels[train], sim=sim[np.ix_(train, train)])
        cache: PrefixCache = {}
        for i in chosen:
            if per_class is not None and taken[y[i]] >= per_class:
                continue
            taken[y[i]] += 1
            out = predict(model, chains[i], truth=str(y[i]), cache=cache)
            times.append(out["prediction_time"])
            first.append(settled_column(out["columns"], str(y[i])))
            cols.append(column_share(out["columns"], str(y[i])))
            correct.append(out["label"] == y[i])
    return {
        "time_pct": 100.0 * float(np.mean(times)) if times else float("nan"),
        "column_pct": 100.0 * float(np.mean(cols)) if cols else float("nan"),
        "final_accuracy": float(np.mean(correct)) if correct else float("nan"),
        "chains": float(len(times)),
        **settled_summary(times, first),
    }


def settled_summary(times: Sequence[float], first: Sequence[int | None]) -> dict[str, float]:
    """The prediction paper's average taken apart: the share of chains predicted right at
    t = 0 (settled from their first column), the share never settled, and the mean and median
    time share (%) over the chains that do settle (those at t = 0 included, at 0 %)."""
    settled = [t for t, f in zip(times, first, strict=True) if f is not None]
    n = max(len(times), 1)
    return {
        "t0_share": sum(1 for f in first if f == 0) / n if times else float("nan"),
        "never_share": sum(1 for f in first if f is None) / n if times else float("nan"),
        "settled_mean_pct": 100.0 * float(np.mean(settled)) if settled else float("nan"),
        "settled_median_pct": 100.0 * float(np.median(settled)) if settled else float("nan"),
        "settled_after_t0_mean_pct": (
            100.0 * float(np.mean([t for t, f in zip(times, first, strict=True) if f not in (None, 0)]))
            if any(f not in (None, 0) for f in first)
            else float("nan")
        ),
    }
