"""Template protocol: the smallest complete ``framework.interfaces.Protocol``.

Fits the configured feature and detector on ``n_train`` successful simulated trials
and reports the share of ``n_test`` further successful trials that raise an alarm.
It reaches every other plugin through the context (``ctx.build``, ``ctx.specs``,
``ctx.simulate``), never by importing one, and draws its trials from the experiment's
one seed. Register it under the entry-point group ``framework.protocols``;
``python -m framework protocol=<name> protocol.n_test=10`` then runs it.
"""
from __future__ import annotations

from framework import evaluation
from framework.compat import check_pair
from framework.interfaces import Protocol
from framework.params import integer_at_least
from framework.trial import split_unachieved


class FalseAlarmRate(Protocol):
    """``n_train`` training and ``n_test`` test trials, all successful."""

    param_rules = {"n_train": integer_at_least(1), "n_test": integer_at_least(1)}

    def __init__(self, n_train: int = 10, n_test: int = 10):
        self.n_train = n_train
        self.n_test = n_test

    def check(self, ctx) -> None:  # build everything before anything is simulated
        self._parts = {k: ctx.build(k) for k in ("robot", "backend", "task", "feature", "detector")}
        task = self._parts["task"]
        task.check_supported(self._parts["robot"], self._parts["backend"])
        # the detector can take what the feature gives, trained on successful trials only
        check_pair(self._parts["feature"], self._parts["detector"], failed_trials=False,
                   source=f"{self.n_train} successful training trials")
        self._specs = {split: ctx.specs(task, {"success": n}, split)
                       for split, n in (("train", self.n_train), ("test", self.n_test))}

    def run(self, ctx) -> dict[str, float]:
        p = self._parts
        trials = {s: ctx.simulate(p["task"], p["robot"], p["backend"], specs, s) for s, specs in self._specs.items()}
        feature = p["feature"].fit(trials["train"])
        detector = p["detector"].fit([feature.transform(t) for t in trials["train"]])
        test, left_out = split_unachieved(trials["test"])  # a trial whose success did not happen
        evaluation.require_judged(test, left_out)  # no rate over zero trials
        alarms = [bool(detector.alarm(feature.transform(t)).any()) for t in test]
        ctx.tracker.log_text("\n".join(map(str, alarms)) + "\n", "results/alarms.txt")
        return {"false_alarm_rate": sum(alarms) / len(alarms)}
