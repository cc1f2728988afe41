"""The role model: each object's functional class from its role features, calibrated, abstaining.

A random forest on the role features (`roles.FEATURES`), its probabilities calibrated by
scikit-learn's `CalibratedClassifierCV(method="sigmoid")` over folds grouped by memory (a
demonstration's objects never calibrate each other). Two thresholds, both chosen on the
training data it is fitted on and nothing else (inside the outer folds when it is
cross-validated):

* `threshold_` — below it the answer is `class: null`. Out-of-fold calibrated probabilities of
  the training memories (inner folds grouped by memory, each with its own calibration) choose
  it as the value of `THRESHOLDS` with the least risk `wrong + ABSTAIN_COST · abstained` (an
  abstention costs half a wrong answer: Chow's rule would put it at 1 − 0.5 for perfectly
  calibrated probabilities; the inner folds correct for calibration that is not perfect).
* `novelty_threshold_` — an object whose standardised features are farther than this from
  their `NEIGHBOURS` nearest training objects (mean distance) is unlike the training data:
  the `NOVELTY_QUANTILE` quantile of the same distance of each training object to the
  training objects of other memories.

Fixed, not selected (no hyper-parameter search, so nothing to nest): `N_TREES` trees with at
least `MIN_LEAF` objects per leaf and balanced class weights, `FOLDS` grouped folds for the
calibration and for the inner folds.

`cross_validate` is the honest estimate: folds grouped by memory, every threshold and the
calibration fitted inside the training folds. `to_state` / `from_state` are plain JSON (the
training features, labels, groups and parameters; the forest is refitted, seeded).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from parsers.spatial.affordance.classes import kind_class
from parsers.spatial.affordance.roles import DESCRIPTORS, FEATURES, SceneRoles

N_TREES = 100
MIN_LEAF = 2
FOLDS = 3  # calibration and the inner folds that choose the threshold
OUTER_FOLDS = 5  # `cross_validate`
THRESHOLDS = tuple(round(0.25 + 0.05 * k, 2) for k in range(14))  # 0.25 … 0.90
ABSTAIN_COST = 0.5
NEIGHBOURS = 5
NOVELTY_QUANTILE = 0.99
MEMORY_MARGIN = 0.5  # of the training memories' spread, on both sides of their range (held-out demos vary)


def memory_range(memories: np.ndarray | None) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    """The training memories' range of each descriptor, widened by `MEMORY_MARGIN` of it."""
    if memories is None or not len(memories):
        return None
    m = np.asarray(memories, float).reshape(-1, len(DESCRIPTORS))
    lo, hi = m.min(0), m.max(0)
    pad = MEMORY_MARGIN * (hi - lo) + 1e-9
    return tuple(map(float, lo - pad)), tuple(map(float, hi + pad))


@dataclass(frozen=True)
class Verdict:
    """One object's answer: its class or None, the calibrated probabilities, why not."""

    cls: str | None
    probability: float
    probabilities: dict[str, float]
    reason: str | None
    novelty: float


def _folds(y: np.ndarray, groups: np.ndarray, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Folds grouped by memory, classes stratified as far as the groups allow."""
    from sklearn.model_selection import StratifiedGroupKFold

    n = min(n, len(set(groups.tolist())))
    if n < 2:
        return []
    counts = np.unique(y, return_counts=True)[1]
    if counts.min() < n:  # StratifiedGroupKFold warns; grouping is what matters
        from sklearn.model_selection import GroupKFold

        return list(GroupKFold(n).split(np.zeros(len(y)), y, groups))
    return list(StratifiedGroupKFold(n, shuffle=True, random_state=seed).split(np.zeros(len(y)), y, groups))


class RoleModel:
    kind = "roles"

    def __init__(self, n_trees: int = N_TREES, folds: int = FOLDS, seed: int = 0, positions: bool = True) -> None:
        self.n_trees = n_trees
        self.folds = folds
        self.seed = seed
        self.positions = positions  # trained on memories with positions: needs them to answer

    # -------------------------------------------------------------- fitting
    def _forest(self) -> Any:
        from sklearn.ensemble import RandomForestClassifier

        return RandomForestClassifier(
            self.n_trees, min_samples_leaf=MIN_LEAF, class_weight="balanced", random_state=self.seed, n_jobs=1
        )

    def _calibrated(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> Any:
        from sklearn.calibration import CalibratedClassifierCV

        folds = _folds(y, groups, self.folds, self.seed)
        if not folds:  # one memory: nothing to calibrate on that it was not fitted on
            raise ValueError("the role model needs labelled objects from at least two memories")
        return CalibratedClassifierCV(self._forest(), method="sigmoid", cv=folds).fit(x, y)

    def fit(
        self, x: np.ndarray, y: Sequence[str], groups: Sequence[str], memories: np.ndarray | None = None
    ) -> RoleModel:
        """The calibrated forest, then both thresholds on the same training data; `memories`
        (one row of `DESCRIPTORS` per training memory) give the range of memories it knows."""
        self._fit_model(x, y, groups)
        self.threshold_, self.inner_risk_ = self._choose_threshold(self.x_, self.y_, self.groups_)
        self.novelty_threshold_ = self._novelty_threshold()
        self.memory_range_ = memory_range(memories)
        return self

    def _fit_model(self, x: np.ndarray, y: Sequence[str], groups: Sequence[str]) -> None:
        x = np.asarray(x, float)
        ya, ga = np.asarray(y, dtype=object), np.asarray(groups, dtype=object)
        if x.ndim != 2 or x.shape[1] != len(FEATURES) or x.shape[0] != ya.size:
            raise ValueError(f"features must be (objects, {len(FEATURES)}) with one label each")
        if len(set(ya.tolist())) < 2:
            raise ValueError("the role model needs at least two classes among the labelled objects")
        self.classes_ = np.array(sorted(set(ya.tolist())), dtype=object)
        self.x_, self.y_, self.groups_ = x, ya, ga
        self.mean_ = x.mean(0)
        self.std_ = np.where(x.std(0) > 1e-9, x.std(0), 1.0)
        self.model_ = self._calibrated(x, ya, ga)

    def _oof(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> np.ndarray:
        """Out-of-fold calibrated probabilities (inner folds by memory), columns `classes_`."""
        out = np.full((len(y), len(self.classes_)), np.nan)
        for tr, te in _folds(y, groups, self.folds, self.seed + 1):
            if len(set(y[tr].tolist())) < 2 or len(set(groups[tr].tolist())) < 2:
                continue
            inner = RoleModel(self.n_trees, self.folds, self.seed, self.positions)
            inner.classes_ = self.classes_
            model = inner._calibrated(x[tr], y[tr], groups[tr])
            cols = [list(model.classes_).index(c) if c in model.classes_ else -1 for c in self.classes_]
            p = model.predict_proba(x[te])
            out[te] = np.where(np.array(cols) >= 0, p[:, np.maximum(cols, 0)], 0.0)
        return out

    def _choose_threshold(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> tuple[float, float]:
        p = self._oof(x, y, groups)
        ok = ~np.isnan(p[:, 0])
        if not ok.any():
            return 0.5, float("nan")
        best = p[ok].max(1)
        right = self.classes_[p[ok].argmax(1)] == y[ok]
        risks = [float(np.mean(np.where(best >= t, ~right, ABSTAIN_COST))) for t in THRESHOLDS]
        k = int(np.argmin(risks))  # the lowest threshold of least risk
        return float(THRESHOLDS[k]), risks[k]

    def _z(self, x: np.ndarray) -> np.ndarray:
        arr: np.ndarray = (np.asarray(x, float) - self.mean_) / self.std_
        return arr

    def _knn(self, z: np.ndarray, train: np.ndarray) -> np.ndarray:
        d = np.sqrt(((z[:, None, :] - train[None, :, :]) ** 2).sum(2))
        k = min(NEIGHBOURS, train.shape[0])
        arr: np.ndarray = np.sort(d, axis=1)[:, :k].mean(1)
        return arr

    def _novelty_threshold(self) -> float:
        z = self._z(self.x_)
        scores = []
        for g in sorted(set(self.groups_.tolist())):
            mine = self.groups_ == g
            if (~mine).sum():
                scores.append(self._knn(z[mine], z[~mine]))
        return float(np.quantile(np.concatenate(scores), NOVELTY_QUANTILE)) if scores else float("inf")

    def unlike(self, descriptors: Mapping[str, float]) -> str | None:
        """Why the memory is outside the training memories' range (`memory_range`), or None."""
        if self.memory_range_ is None:
            return None
        lo, hi = self.memory_range_
        for name, a, b in zip(DESCRIPTORS, lo, hi, strict=True):
            v = float(descriptors.get(name, 0.0))
            if not a <= v <= b:
                return (
                    f"the memory is unlike the training data: {name} {v:.2f} outside the training "
                    f"memories' {a:.2f}–{b:.2f}"
                )
        return None

    # -------------------------------------------------------------- answering
    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        """(n, len(classes_)) calibrated probabilities."""
        x = np.asarray(x, float).reshape(-1, len(FEATURES))
        if not len(x):
            return np.zeros((0, len(self.classes_)))
        p = self.model_.predict_proba(x)
        order = [list(self.model_.classes_).index(c) for c in self.classes_]
        arr: np.ndarray = p[:, order]
        return arr

    def novelty(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float).reshape(-1, len(FEATURES))
        return self._knn(self._z(x), self._z(self.x_)) if len(x) else np.zeros(0)

    def verdicts(self, x: np.ndarray) -> list[Verdict]:
        """Each row's class, or None when the probability is below `threshold_` or the
        features are unlike the training data (`novelty_threshold_`)."""
        p, nov = self.predict_proba(x), self.novelty(x)
        out = []
        for row, n in zip(p, nov, strict=True):
            k = int(row.argmax())
            probs = {str(c): float(v) for c, v in zip(self.classes_, row, strict=True)}
            reason = None
            if n > self.novelty_threshold_:
                reason = (
                    f"features unlike the training data (novelty {n:.2f} > {self.novelty_threshold_:.2f}, "
                    f"the {NOVELTY_QUANTILE:.0%} quantile of training objects)"
                )
            elif row[k] < self.threshold_:
                reason = f"probability {row[k]:.2f} below the threshold {self.threshold_:.2f}"
            out.append(Verdict(None if reason else str(self.classes_[k]), float(row[k]), probs, reason, float(n)))
        return out

    # -------------------------------------------------------------- state
    def get_params(self, deep: bool = True) -> dict[str, Any]:
        return {"n_trees": self.n_trees, "folds": self.folds, "seed": self.seed, "positions": self.positions}

    def to_state(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "params": self.get_params(),
            "features": list(FEATURES),
            "x": np.round(self.x_, 6).tolist(),
            "y": [str(v) for v in self.y_],
            "groups": [str(g) for g in self.groups_],
            "threshold": self.threshold_,
            "inner_risk": self.inner_risk_,
            "novelty_threshold": self.novelty_threshold_,
            "memory_range": None if self.memory_range_ is None else [list(r) for r in self.memory_range_],
        }

    def describe(self) -> dict[str, Any]:
        labels, counts = np.unique(self.y_.astype(str), return_counts=True)
        return {
            "kernel": "roles",
            "hand_node": True,
            "pair_classes": [],
            "classes": [str(c) for c in self.classes_],
            "counts": {str(k): int(v) for k, v in zip(labels, counts, strict=True)},
            "cv_score": None,
            "threshold": self.threshold_,
            "novelty_threshold": self.novelty_threshold_,
            "sampling": "any (contacts and key-frame or continuous positions)",
            "needs_positions": self.positions,
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> RoleModel:
        if list(state.get("features") or []) != list(FEATURES):
            raise ValueError("stored role features differ from this version's: retrain the model")
        model = cls(**state["params"])
        model._fit_model(np.asarray(state["x"], float), state["y"], state["groups"])
        if "threshold" not in state:  # chosen on the stored training data, as `fit` does
            model.threshold_, model.inner_risk_ = model._choose_threshold(model.x_, model.y_, model.groups_)
            model.novelty_threshold_ = model._novelty_threshold()
        else:
            model.threshold_, model.novelty_threshold_ = float(state["threshold"]), float(state["novelty_threshold"])
            model.inner_risk_ = float(state.get("inner_risk", float("nan")))
        rng = state.get("memory_range")
        model.memory_range_ = None if rng is None else (tuple(rng[0]), tuple(rng[1]))
        return model


@dataclass(frozen=True)
class Fold:
    test_groups: list[str]
    threshold: float
    verdicts: list[Verdict]
    index: np.ndarray  # rows of the test objects


def cross_validate(
    x: np.ndarray,
    y: Sequence[str],
    groups: Sequence[str],
    folds: int = OUTER_FOLDS,
    seed: int = 0,
    n_trees: int = N_TREES,
    memories: Mapping[str, Sequence[float]] | None = None,
) -> list[Fold]:
    """Outer folds grouped by memory; each fold's model (calibration, both thresholds, the
    memory range from `memories`: descriptors by memory) sees its training memories only."""
    ya, ga = np.asarray(y, dtype=object), np.asarray(groups, dtype=object)
    out = []
    for tr, te in _folds(ya, ga, folds, seed):
        known = set(ga[tr].tolist())
        rows = None if memories is None else np.array([v for g, v in memories.items() if g in known], float)
        model = RoleModel(n_trees, FOLDS, seed).fit(x[tr], ya[tr], ga[tr], rows)
        verdicts = model.verdicts(x[te])
        if memories is not None:  # a test memory outside the training memories' range: every object null
            for k, g in enumerate(ga[te]):
                reason = model.unlike(dict(zip(DESCRIPTORS, memories[g], strict=True))) if g in memories else None
                if reason:
                    v = verdicts[k]
                    verdicts[k] = Verdict(None, v.probability, v.probabilities, reason, v.novelty)
        out.append(Fold(sorted(set(ga[te].tolist())), model.threshold_, verdicts, te))
    return out


def training_rows(
    scenes: Sequence[SceneRoles], labels: Sequence[Mapping[str, str | None]] | None = None
) -> tuple[np.ndarray, list[str], list[str], list[str | None]]:
    """(features, classes, memory of each, type of each) of the objects the role model learns
    from: those that interact and whose class is given (`labels`, per scene) or settled by
    their kind (`kind_class`)."""
    rows, ys, gs, ts = [], [], [], []
    for n, scene in enumerate(scenes):
        given = labels[n] if labels is not None else {}
        for k, o in enumerate(scene.objects):
            cls = given[o] if o in given else kind_class(scene.types.get(o))
            if cls is not None and scene.interactions.get(o, 0) > 0:
                rows.append(scene.features[k])
                ys.append(cls)
                gs.append(scene.memory_id)
                ts.append(scene.types.get(o))
    return np.array(rows, float).reshape(-1, len(FEATURES)), ys, gs, ts


def memory_rows(scenes: Sequence[SceneRoles]) -> dict[str, list[float]]:
    """Each memory's `DESCRIPTORS`, by memory id (memories without objects left out)."""
    return {s.memory_id: [s.descriptors[d] for d in DESCRIPTORS] for s in scenes if s.objects and s.descriptors}
