"""The ESEC paper's own recognition protocol, with its chance rows, for several chain kinds at once.

The paper (seed 000, Sec. III-E and Fig. 7) sets ε to the minimum within-class similarity,
takes all demonstrations in a random order, clusters them online (join the most similar
cluster when the best similarity exceeds ε, else start a new one), names each cluster by its
majority label and reports the share of demonstrations whose cluster name is theirs. Here the
same, held out: ε comes from the training part of a split only (`min` rule by default), and the
held-out part is clustered whole, in several random orders. ESEC and SEC (or any other named
similarity matrices) are scored on the same splits and the same orders, so their difference
is not a difference of luck.

Every figure comes with two chance rows: `majority` (every held-out demonstration called the
training part's most common class) and `shuffled` (the very same clusters scored against the
held-out labels permuted: what many small clusters earn by themselves).

Splits are stratified by label and, when the data names the actor of each demonstration,
actor-disjoint (no actor on both sides: `protocol_splits(groups=...)`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sklearn.model_selection import StratifiedGroupKFold

from parsers.spatial.epsilon import EPSILON_RULES, online_clusters, purity
from parsers.spatial.evaluation import Split, kfold_splits, summarise


def protocol_splits(
    labels: Sequence[Any], *, groups: Sequence[Any] | None = None, folds: int = 2, repeats: int = 5, seed: int = 0
) -> list[Split]:
    """Stratified (train, test) splits, repeated; actor-disjoint when `groups` names actors."""
    if groups is None:
        return kfold_splits(labels, folds=folds, repeats=repeats, seed=seed)
    y = np.asarray(labels, dtype=object).astype(str)
    g = np.asarray(groups, dtype=object).astype(str)
    if len(set(g.tolist())) < folds:
        raise ValueError(f"actor-disjoint splits into {folds} folds need at least {folds} actors")
    out: list[Split] = []
    for r in range(repeats):
        splitter = StratifiedGroupKFold(n_splits=folds, shuffle=True, random_state=seed + r)
        out.extend(splitter.split(np.zeros(len(y)), y, g))
    return out


def majority_share(train_labels: np.ndarray, test_labels: np.ndarray) -> float:
    """Accuracy of calling every held-out item the training part's most common class."""
    top = Counter(train_labels.tolist()).most_common(1)[0][0]
    return float(np.mean(test_labels == top))


@dataclass
class ProtocolRuns:
    """Per (split, order) figures of one chain kind; `summary()` gives means and deviations."""

    purity: list[float] = field(default_factory=list)
    shuffled: list[float] = field(default_factory=list)
    clusters_per_class: list[float] = field(default_factory=list)
    epsilon: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        return summarise(self, ("purity", "shuffled", "clusters_per_class", "epsilon"))


@dataclass
class Protocol:
    """The protocol's figures per chain kind, and the majority chance row (one per split)."""

    runs: dict[str, ProtocolRuns]
    majority: list[float]

    def summary(self) -> dict[str, dict[str, float]]:
        out = {name: runs.summary() for name, runs in self.runs.items()}
        out["majority"] = {"purity": float(np.mean(self.majority)), "purity_std": float(np.std(self.majority))}
        return out


def paper_protocol(
    sims: Mapping[str, np.ndarray],
    labels: Sequence[Any],
    splits: Sequence[Split],
    orders: int = 5,
    epsilon_rule: str = "min",
    seed: int = 0,
    **rule_args: Any,
) -> Protocol:
    """Fig. 7's clustering of every split's held-out part, ε from its training part, for each
    similarity matrix of `sims` (all n x n over the same demonstrations) on the same orders."""
    y = np.asarray(labels, dtype=object)
    rng = np.random.default_rng(seed)
    runs = {name: ProtocolRuns() for name in sims}
    majority = []
    for train, test in splits:
        lab = y[test]
        n_classes = len(set(lab.tolist()))
        majority.append(majority_share(y[train], lab))
        perms = [rng.permutation(len(test)) for _ in range(orders)]
        shuffles = [rng.permutation(lab) for _ in range(orders)]
        for name, sim in sims.items():
            eps, _ = EPSILON_RULES[epsilon_rule](sim[np.ix_(train, train)], y[train], seed=seed, **rule_args)
            runs[name].epsilon.append(eps)
            sub = sim[np.ix_(test, test)]
            for order, shuffled in zip(perms, shuffles, strict=True):
                clusters = online_clusters(sub, eps, order)
                runs[name].purity.append(purity(clusters, lab))
                runs[name].shuffled.append(purity(clusters, shuffled))
                runs[name].clusters_per_class.append(len(clusters) / n_classes)
    return Protocol(runs, majority)
