"""Failure identification (``protocol=identify``, ``experiment=identify``): stratified
k-fold cross-validation of a trial classifier (``detector=forest`` or
``gru_classifier``: a detector with ``trial_classifier``) that names each trial's
outcome, i.e. which failure happened (collision, obstruction, ...; no peg, obstructed,
blocked, lubricated) or success.

Trials come from a ``dataset`` (e.g. the UCI Robot Execution Failures files through
``dataset=recorded dataset.format=uci``) or are simulated by the ``task`` (``trials``:
outcome -> count, ``failure`` spread over the task's failed outcomes; cached; trials
whose requested outcome did not happen are left out and counted). ``folds`` stratified
folds (scikit-learn's StratifiedKFold, shuffled with ``seed``, the experiment's seed
unless set): in each, a fresh copy of the feature and of the classifier is fitted on the
other folds' trials and names every trial of the fold. Logged: ``accuracy`` (over all
trials), ``balanced_accuracy`` (mean of the per-class ones), ``accuracy_<class>`` (share
of that class's trials named right), ``fold_accuracy`` (one step per fold); tables
``results/identify_trials.csv`` (trial, fold, outcome, predicted), ``results/per_class.csv``
and ``results/confusion.csv`` (rows true outcome, columns predicted), and the figure
``figures/identify_confusion.png``. ``success: false`` leaves the successful trials out
(failure kinds only).
"""
from __future__ import annotations

import re
import time

import numpy as np

from framework import registry
from framework.compat import check_pair
from framework.errors import ConfigError
from framework.experiment import outcome_counts
from framework.interfaces import Protocol
from framework.params import clone, integer_at_least, optional
from framework.trial import describe_unachieved, is_success, split_unachieved


def _counts_rule(value) -> str | None:
    ok = isinstance(value, dict) and all(isinstance(k, str) for k in value)
    return None if ok else "a mapping outcome -> number of trials"


def _metric_name(cls: str) -> str:
    return "accuracy_" + re.sub(r"[^0-9A-Za-z_.-]", "_", cls)


def trial_classifiers() -> list[str]:
    """The registered detectors that are trial classifiers."""
    return [n for n in registry.available("detector") if getattr(registry.get("detector", n), "trial_classifier", False)]


class Identify(Protocol):
    """Stratified k-fold cross-validation of a trial classifier (module docstring)."""

    param_rules = {"folds": integer_at_least(2), "seed": optional(integer_at_least(0)), "trials": _counts_rule,
                   "success": lambda v: None if isinstance(v, bool) else "true or false"}

    def __init__(self, folds: int = 5, seed: int | None = None, trials: dict = {"success": 10, "failure": 40},  # noqa: B006
                 success: bool = True):
        self.folds = folds
        self.seed = seed
        self.trials = trials
        self.success = success

    def check(self, ctx) -> None:
        self.validate()
        self._feature, self._detector = ctx.build("feature"), ctx.build("detector")
        if not getattr(self._detector, "trial_classifier", False):
            raise ConfigError(f"protocol identify needs a trial classifier, not detector {self._detector.plugin_name!r}; "
                              f"allowed: {', '.join(f'detector={n}' for n in trial_classifiers())}")
        check_pair(self._feature, self._detector, failed_trials=True, source="protocol identify")
        self._dataset = ctx.build("dataset") if ctx.selected("dataset") else None
        if self._dataset is None:
            self._task, self._robot, self._backend = (ctx.build(k) for k in ("task", "robot", "backend"))
            self._task.check_supported(self._robot, self._backend)
            counts = outcome_counts(self.trials, self._task, "identify")
            if not self.success:
                counts = {o: n for o, n in counts.items() if not is_success(o)}
            if len(counts) < 2:
                raise ConfigError(f"protocol.trials asks for {len(counts)} outcome(s) of task "
                                  f"{self._task.plugin_name!r}; identification needs at least 2 "
                                  f"(e.g. protocol.trials.failure=20)")
            small = {o: n for o, n in counts.items() if n < self.folds}
            if small:
                raise ConfigError(f"protocol.folds={self.folds} needs at least {self.folds} trials of each outcome; "
                                  f"protocol.trials gives {', '.join(f'{o} {n}' for o, n in small.items())}")
            self._specs = ctx.specs(self._task, counts, "identify")
            self._names = {"source": self._task.plugin_name, "robot": self._robot.plugin_name,
                           "backend": self._backend.plugin_name}
        else:
            self._names = {"source": self._dataset.plugin_name}
        self._names.update(feature=self._feature.plugin_name, detector=self._detector.plugin_name)
        self._seed = ctx.seed if self.seed is None else self.seed

    def run_name(self) -> str:
        """``identify-`` and what ran: task, robot, backend (or the dataset) and detector."""
        n = self._names
        parts = [n[k] for k in ("source", "robot", "backend") if k in n]
        return "-".join(["identify", *parts, n["detector"]])

    def tags(self) -> dict[str, str]:
        return {f"plugin.{k}": v for k, v in self._names.items()}

    def _load(self, ctx):
        if self._dataset is not None:
            trials = self._dataset.load()
            self._left_out = []
            if not self.success:
                trials = [t for t in trials if not is_success(t.label)]
        else:
            trials = ctx.simulate(self._task, self._robot, self._backend, self._specs, "identify")
            trials, self._left_out = split_unachieved(trials)
        counts: dict[str, int] = {}
        for t in trials:
            counts[t.label] = counts.get(t.label, 0) + 1
        if len(counts) < 2:
            raise ConfigError(f"identification needs trials of at least 2 outcomes; {self._names['source']!r} "
                              f"gives {', '.join(f'{o} {n}' for o, n in counts.items()) or 'none'}")
        small = {o: n for o, n in counts.items() if n < self.folds}
        if small:
            raise ConfigError(f"protocol.folds={self.folds} needs at least {self.folds} trials of each outcome; "
                              f"{self._names['source']!r} has {', '.join(f'{o} {n}' for o, n in sorted(small.items()))}"
                              f"{' (unachieved left out: ' + describe_unachieved(self._left_out) + ')' if self._left_out else ''}"
                              f"; lower protocol.folds or add trials")
        return trials, counts

    def run(self, ctx) -> dict[str, float]:
        from sklearn.model_selection import StratifiedKFold

        t0 = time.perf_counter()
        trials, counts = self._load(ctx)
        t_trials = time.perf_counter() - t0
        classes = sorted(counts, key=lambda o: (not is_success(o), o))
        index = {c: k for k, c in enumerate(classes)}
        y = np.array([index[t.label] for t in trials])
        folds = StratifiedKFold(n_splits=self.folds, shuffle=True, random_state=self._seed)
        predicted = np.empty(len(trials), object)
        fold_of = np.empty(len(trials), int)
        fold_acc = []
        t0 = time.perf_counter()
        for k, (train, test) in enumerate(folds.split(np.zeros(len(y)), y)):
            feature, clf = clone(self._feature), clone(self._detector)
            feature.fit([trials[i] for i in train])
            clf.fit([feature.transform(trials[i]) for i in train], [trials[i].label for i in train])
            names = clf.predict_trials([feature.transform(trials[i]) for i in test])
            predicted[test], fold_of[test] = names, k
            fold_acc.append(float(np.mean([names[j] == trials[i].label for j, i in enumerate(test)])))
            ctx.tracker.log_metrics({"fold_accuracy": fold_acc[-1]}, step=k)
        t_fit = time.perf_counter() - t0
        columns = classes + sorted({p for p in predicted if p not in index})  # never, unless a fold lacks a class
        matrix = np.zeros((len(classes), len(columns)), int)
        for t, p in zip(trials, predicted):
            matrix[index[t.label], columns.index(p)] += 1
        per_class = {c: matrix[i, i] / matrix[i].sum() for i, c in enumerate(classes)}
        metrics = {"accuracy": float(np.trace(matrix[:, :len(classes)]) / matrix.sum()),
                   "balanced_accuracy": float(np.mean(list(per_class.values()))),
                   **{_metric_name(c): float(v) for c, v in per_class.items()},
                   "trials": float(len(trials)), "classes": float(len(classes)), "folds": float(self.folds),
                   "trials_unachieved": float(len(self._left_out)),
                   "time_trials_s": t_trials, "time_folds_s": t_fit}
        tracker = ctx.tracker
        tracker.log_table(["trial", "fold", "outcome", "predicted"],
                          [[t.meta.get("name", str(i)), int(fold_of[i]), t.label, predicted[i]]
                           for i, t in enumerate(trials)], "results/identify_trials.csv")
        tracker.log_table(["outcome", "trials", "correct", "accuracy"],
                          [[c, int(matrix[i].sum()), int(matrix[i, i]), round(per_class[c], 6)]
                           for i, c in enumerate(classes)], "results/per_class.csv")
        tracker.log_table(["outcome \\ predicted", *columns], [[c, *matrix[i].tolist()] for i, c in enumerate(classes)],
                          "results/confusion.csv")
        self._matrix, self._classes, self._columns, self._per_class = matrix, classes, columns, per_class
        self._fold_acc = fold_acc
        if ctx.figures and tracker.enabled:
            import matplotlib.pyplot as plt

            from framework.plotting import confusion_figure, params_text, run_title

            where = self._names if "robot" in self._names else {"dataset": self._names["source"]}
            title = run_title(f"{self._names['detector']}, {self.folds}-fold cross-validation", where,
                              params_text(self._detector.get_params()))
            title += f"\ntrials: {len(trials)}, each predicted once, by the fold that held it out"
            fig = confusion_figure(matrix, classes, columns, xlabel="predicted outcome", ylabel="true outcome",
                                   title=title)
            tracker.log_figure(fig, "figures/identify_confusion.png")
            plt.close(fig)
        return metrics

    def outputs(self) -> dict:
        return {"confusion": self._matrix, "classes": self._classes, "predicted_columns": self._columns,
                "per_class": self._per_class, "fold_accuracy": self._fold_acc}

    def summary(self, metrics: dict[str, float]) -> str:
        n = self._names
        width = max(len(c) for c in self._columns) + 2
        lines = ["", f"identify    source={n['source']} feature={n['feature']} detector={n['detector']}, "
                     f"{self.folds}-fold stratified (seed {self._seed})",
                 f"trials      {int(metrics['trials'])} of {int(metrics['classes'])} outcomes"
                 + (f"; left out, requested outcome not reached: {len(self._left_out)}" if self._left_out else ""),
                 f"time        trials {metrics['time_trials_s']:.1f} s, folds {metrics['time_folds_s']:.1f} s", "",
                 "true \\ predicted".ljust(width) + "".join(c.rjust(width) for c in self._columns)]
        for i, c in enumerate(self._classes):
            lines.append(c.ljust(width) + "".join(str(v).rjust(width) for v in self._matrix[i])
                         + f"   {100 * self._per_class[c]:.1f} %")
        lines += ["", f"accuracy    {100 * metrics['accuracy']:.1f} % (balanced {100 * metrics['balanced_accuracy']:.1f} %)"]
        return "\n".join(lines)
