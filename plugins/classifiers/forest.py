"""Random forest on per-trial summary statistics (``detector=forest``): the baseline of
failure identification on the UCI "Robot Execution Failures" data and elsewhere.

Each prefix of a trial (samples 0..i) is summarised per feature column by its mean,
standard deviation, minimum, maximum, first and last value, plus the time since the
trial's first sample (s); a scikit-learn RandomForestClassifier maps the summary to the
outcome. The whole trial's class is that of its full summary. Training rows: the full
summary of every trial and up to ``prefixes`` - 1 earlier prefixes whose class is known
(plugins.classifiers.base.prefix_targets). The summaries are running moments (cumulative
sums, minima and maxima), so the monitor's state is seven vectors and it scores exactly
as the batch does.

The fitted forest is kept as flat numpy arrays of its trees' nodes (``forest_arrays``;
scikit-learn's tree objects are not among the types framework.models loads without
trust) and evaluated by ``forest_proba``, which takes the same decisions as
``RandomForestClassifier.predict_proba`` (float32 comparisons, leaf class shares
averaged over the trees).
"""
from __future__ import annotations

import numpy as np

from framework.params import integer_at_least, one_of, optional
from plugins.classifiers.base import TrialClassifier

STATISTICS = ("mean", "std", "min", "max", "first", "last")


def summaries(t: np.ndarray, X: np.ndarray, state: dict | None) -> tuple[np.ndarray, dict]:
    """(N, 6 f + 1) summary of each prefix ending at a row of X, continuing ``state``
    (the running moments after the previous rows; None: X starts the trial)."""
    X = np.asarray(X, float)
    if state is None:
        f = X.shape[1]
        state = {"n": 0, "t0": float(t[0]), "first": X[0].copy(), "s1": np.zeros(f), "s2": np.zeros(f),
                 "min": np.full(f, np.inf), "max": np.full(f, -np.inf)}
    s1 = np.cumsum(np.vstack([state["s1"], X]), axis=0)[1:]
    s2 = np.cumsum(np.vstack([state["s2"], X * X]), axis=0)[1:]
    mn = np.minimum.accumulate(np.vstack([state["min"], X]), axis=0)[1:]
    mx = np.maximum.accumulate(np.vstack([state["max"], X]), axis=0)[1:]
    n = (state["n"] + np.arange(1, len(X) + 1, dtype=float))[:, None]
    mean = s1 / n
    std = np.sqrt(np.maximum(s2 / n - mean * mean, 0.0))
    first = np.broadcast_to(state["first"], X.shape)
    rows = np.hstack([mean, std, mn, mx, first, X, (np.asarray(t, float) - state["t0"])[:, None]])
    new = {"n": state["n"] + len(X), "t0": state["t0"], "first": state["first"], "s1": s1[-1], "s2": s2[-1],
           "min": mn[-1], "max": mx[-1]}
    return rows, new


def forest_arrays(forest) -> dict[str, np.ndarray]:
    """The nodes of every tree of a fitted RandomForestClassifier as flat arrays: left,
    right (global node indices, -1 at leaves), feature, threshold, value (class shares
    per node, (nodes, C)) and root (the first node of each tree)."""
    parts = {k: [] for k in ("left", "right", "feature", "threshold", "value")}
    roots, offset = [], 0
    for est in forest.estimators_:
        tree = est.tree_
        leaf = tree.children_left < 0
        roots.append(offset)
        parts["left"].append(np.where(leaf, -1, tree.children_left + offset))
        parts["right"].append(np.where(leaf, -1, tree.children_right + offset))
        parts["feature"].append(np.where(leaf, 0, tree.feature))
        parts["threshold"].append(tree.threshold)
        value = np.asarray(tree.value[:, 0, :], float)
        parts["value"].append(value / np.maximum(value.sum(axis=1, keepdims=True), 1e-300))
        offset += tree.node_count
    out = {k: np.concatenate(v) for k, v in parts.items()}
    out["left"], out["right"], out["feature"] = (out[k].astype(np.int64) for k in ("left", "right", "feature"))
    out["root"] = np.array(roots, np.int64)
    return out


def forest_proba(trees: dict[str, np.ndarray], S: np.ndarray) -> np.ndarray:
    """(N, C) mean over the trees of the class shares of the leaf each row of S reaches."""
    X = np.asarray(S, np.float32)
    rows = np.arange(len(X))[:, None]
    node = np.broadcast_to(trees["root"], (len(X), len(trees["root"]))).copy()
    while True:
        inner = trees["left"][node] >= 0
        if not inner.any():
            break
        go_left = X[rows, trees["feature"][node]] <= trees["threshold"][node]
        node = np.where(inner, np.where(go_left, trees["left"][node], trees["right"][node]), node)
    return trees["value"][node].mean(axis=1)


def summary_columns(columns) -> list[str]:
    return [f"{s}({c})" for s in STATISTICS for c in columns] + ["duration"]


class ForestClassifier(TrialClassifier):
    """Random forest over summary statistics of each trial. Parameters: ``n_estimators``
    (trees), ``max_depth`` (None: grown until pure), ``min_samples_leaf``,
    ``class_weight`` (None or ``balanced``), ``prefixes`` (training rows per trial, the
    full trial included; 1: full trials only), ``seed``."""

    param_rules = {"n_estimators": integer_at_least(1), "max_depth": optional(integer_at_least(1)),
                   "min_samples_leaf": integer_at_least(1), "class_weight": optional(one_of("balanced")),
                   "prefixes": integer_at_least(1), "seed": integer_at_least(0)}

    def __init__(self, n_estimators: int = 100, max_depth: int | None = None, min_samples_leaf: int = 1,
                 class_weight: str | None = None, prefixes: int = 8, seed: int = 0):
        self._store_params(locals())

    def _fit_sequences(self, features, y, targets) -> None:
        from sklearn.ensemble import RandomForestClassifier

        rows, classes = [], []
        for x, target in zip(features, targets):
            S = summaries(np.asarray(x.t, float), np.asarray(x.values, float), None)[0]
            known = np.flatnonzero(target >= 0)
            pick = known[np.unique(np.round(np.linspace(0, len(known) - 1, self.prefixes)).astype(int))]
            rows.append(S[pick])
            classes.append(target[pick])
        forest = RandomForestClassifier(n_estimators=self.n_estimators, max_depth=self.max_depth,
                                        min_samples_leaf=self.min_samples_leaf, class_weight=self.class_weight,
                                        random_state=self.seed, n_jobs=1)
        forest.fit(np.vstack(rows), np.concatenate(classes))
        self.trees_ = forest_arrays(forest)
        self.forest_classes_ = np.asarray(forest.classes_, np.int64)
        self.summary_columns_ = summary_columns(self.columns_)

    def _prefix_proba(self, t, X, state):
        S, state = summaries(t, X, state)
        out = np.zeros((len(S), len(self.classes_)))
        out[:, self.forest_classes_] = forest_proba(self.trees_, S)  # a class seen only in no training row keeps probability 0
        return out, state

    def trial_proba(self, x):
        self.check_fitted()
        S = summaries(np.asarray(x.t, float), np.asarray(x.values, float), None)[0][-1:]
        out = np.zeros(len(self.classes_))
        out[self.forest_classes_] = forest_proba(self.trees_, S)[0]
        return out
