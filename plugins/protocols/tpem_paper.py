"""The TPEM paper's evaluation: every task x every detector on the same trials.

Per task (Franka; ``peg``, ``key``, ``screw``): 20 successful training trials (plus 20
failed ones for the supervised SVM, which the paper trains on both), and 20 test trials
per state. Every detector judges the same cached trials. Logged: per task x detector the
confusion matrix (states x verdict), missed-failure and false-alarm rates, the failed
trials alarmed before their onset and the detection latency over the alarms at or after
onset (framework.evaluation); one combined table (``results/tpem_paper.csv``); figures like the paper's Fig. 6
(confusion matrices of TPEM and the baselines), Figs. 4-5 (TPEM's hose per task with a
successful and a failed trial) and Fig. 2 (TPEM's false alarms on successful trials over
k x l, by rescoring the fitted model; ``experiment=tpem_fig2`` runs the same grid as a
Hydra multirun sweep instead).
"""
from __future__ import annotations

import csv
import io
import time
from typing import Any

import numpy as np

from framework import evaluation
from framework.compat import check_pair, needs_failed_trials
from framework.errors import ConfigError
from framework.interfaces import Protocol, persistent
from framework.params import clone, integer_at_least
from framework.trial import describe_unachieved, is_success, split_unachieved

#: the paper's figures, for comparison (reported beside ours; the simulation is not tuned to them)
PAPER = {
    ("peg", "tpem", "missed_failures"): 0.0, ("key", "tpem", "missed_failures"): 0.0,
    ("screw", "tpem", "missed_failures"): 0.0, ("peg", "tpem", "false_alarms"): 0.10,
    ("peg", "svm", "missed_failures"): 0.35, ("key", "svm", "missed_failures"): 0.35,
    ("screw", "svm", "missed_failures"): 0.35,  # "30-40 %"
    ("peg", "lstm_vae", "missed_failures"): 0.70, ("screw", "lstm_vae", "missed_failures"): 0.35,
}

#: relative fit time per training sample (measured: omnianomaly 35-75 s, lstm_vae 9-15 s,
#: hmm 1-2 s on 20 trials); only orders the fits across the worker processes
_FIT_COST = {"omnianomaly": 8.0, "lstm_vae": 2.0, "hmm": 0.25}

DEFAULT_TEST = {
    "peg": {"success": 20, "failure": 20},
    "key": {"success": 20, "incomplete": 20, "wrong_key": 20},
    "screw": {"success": 20, "failure": 20},
}


def _names(value) -> str | None:
    ok = isinstance(value, (list, tuple)) and value and all(isinstance(v, str) for v in value)
    return None if ok else "a non-empty list of names"


class TPEMPaper(Protocol):
    """Parameters: ``tasks``, ``detectors`` (plugin names), ``n_train`` (successful
    training trials per task), ``n_train_failed`` (failed training trials for supervised
    detectors), ``test`` (task -> outcome or group -> count; null: the paper's 20 per
    state), ``k_grid``/``l_grid`` (Fig. 2). The robot and backend are the config groups';
    a task or detector the groups select keeps the group's parameters."""

    param_rules = {
        "tasks": _names, "detectors": _names,
        "n_train": integer_at_least(1), "n_train_failed": integer_at_least(0),
    }

    def __init__(self, tasks=("peg", "key", "screw"),
                 detectors=("tpem", "svm", "ocsvm", "hmm", "lstm_vae", "omnianomaly"),
                 n_train: int = 20, n_train_failed: int = 20,
                 test: dict | None = None, k_grid=(1, 2, 3, 4, 5), l_grid=(1, 5, 10, 15, 20, 25)):
        self._store_params(locals())  # each parameter under its own name, untouched

    # ------------------------------------------------------------------------------------
    def check(self, ctx) -> None:
        self._robot = ctx.build("robot")
        self._backend = ctx.build("backend")
        self._tasks = {name: ctx.build("task", name) for name in self.tasks}
        self._detectors = {name: ctx.build("detector", name) for name in self.detectors}
        self._feature = ctx.build("feature")
        for det in self._detectors.values():  # supervised detectors get the failed training trials too
            check_pair(self._feature, det, failed_trials=needs_failed_trials(det) and self.n_train_failed > 0,
                       source=f"the protocol's training trials (protocol.n_train_failed={self.n_train_failed})",
                       add_failed="protocol.n_train_failed=20")
        tests = dict(DEFAULT_TEST, **(self.test or {}))
        self._specs = {}
        for name, task in self._tasks.items():
            task.check_supported(self._robot, self._backend)
            if name not in tests:
                raise ConfigError(f"protocol.test has no counts for task {name!r}")
            self._specs[name] = {
                "train": ctx.specs(task, {"success": self.n_train}, "train"),
                "train_failed": ctx.specs(task, {"failure": self.n_train_failed}, "train"),
                "test": ctx.specs(task, tests[name], "test"),
            }

    # ------------------------------------------------------------------------------------
    def run(self, ctx) -> dict[str, float]:
        import matplotlib.pyplot as plt

        from framework.plotting import hose_figure, params_text, run_title

        metrics: dict[str, float] = {}
        self.rows: list[dict[str, Any]] = []
        matrices = {}
        supervised = any(det.supervised for det in self._detectors.values())
        # every trial of every task in one pool, so no core waits at the end of a batch
        splits = ("train", "test") + (("train_failed",) if supervised else ())
        jobs, where = [], []
        for tname, task in self._tasks.items():
            for split in splits:
                specs = self._specs[tname][split]
                jobs += [(task, self._robot, self._backend, s) for s in specs]
                where += [(tname, split)] * len(specs)
        trials = {(t, sp): [] for t in self._tasks for sp in splits}
        # a trial whose requested outcome did not happen is drawn again (a new seed), so each
        # split keeps its counts; one still unachieved after 3 draws is left out; all are listed
        simulated, replaced = ctx.simulate_achieved(jobs, "tpem_paper trials")
        for key, trial in zip(where, simulated):
            trials[key].append(trial)
        self._replaced = replaced
        for t in replaced:
            metrics[f"{t.meta.get('task')}.trials_redrawn"] = metrics.get(f"{t.meta.get('task')}.trials_redrawn", 0.0) + 1
        self._unachieved = {}
        for key in trials:
            trials[key], out = split_unachieved(trials[key])
            if out:
                self._unachieved[key] = out
                metrics[f"{key[0]}.trials_unachieved_{key[1]}"] = float(len(out))
            if key[1] == "train" and not trials[key]:
                raise ConfigError(f"task {key[0]!r}: no training trial reached its requested outcome")
            if key[1] == "test":
                evaluation.require_judged(trials[key], out, where=f"task {key[0]!r}: ")

        # features in this process, then every (task, detector) fitted and judged in the
        # worker pool: each fit is seeded by its own parameters, so the numbers do not
        # depend on the number of workers
        features, fits = {}, []
        for tname in self._tasks:
            feature = clone(self._feature).fit(trials[(tname, "train")])
            x = {sp: [feature.transform(t) for t in trials[(tname, sp)]] for sp in splits}
            features[tname] = x
            for dname, proto in self._detectors.items():
                fits.append((tname, dname, proto, x["train"], x.get("train_failed") if proto.supervised else None,
                             x["test"]))
        done = ctx.map(_fit_and_judge, fits, desc="fitting and judging detectors",
                       cost=lambda fit: _FIT_COST.get(fit[1], 0.05) * sum(len(x.t) for x in fit[3]))

        self._undefined = []
        for (tname, dname, *_), (det, results, fit_s) in zip(fits, done):
            task, test, test_x = self._tasks[tname], trials[(tname, "test")], features[tname]["test"]
            outcomes = [o for o in task.outcomes if any(t.label == o for t in test)]
            m = evaluation.metrics(results)
            if dname == next(iter(self._detectors)):  # one test set per task: said once, not per detector
                left = len(self._unachieved.get((tname, "test"), []))
                self._undefined += evaluation.warn_undefined(m, left, where=f"task {tname!r}: ")
                for key in ("test_trials_success", "test_trials_failure"):
                    metrics[f"{tname}.{key}"] = m[key]
                metrics[f"{tname}.unachieved"] = float(left)
            matrix = evaluation.confusion_matrix(results, outcomes)
            matrices[(tname, dname)] = (matrix, outcomes)
            row = {"task": tname, "detector": dname, "fit_s": fit_s, **m,
                   "paper_missed_failures": PAPER.get((tname, dname, "missed_failures")),
                   "paper_false_alarms": PAPER.get((tname, dname, "false_alarms"))}
            self.rows.append(row)
            for key in ("missed_failures", "false_alarms", "alarms_before_onset", "latency_median"):
                if key in m:
                    metrics[f"{tname}.{dname}.{key}"] = m[key]
            ctx.tracker.log_text(evaluation.format_confusion(matrix, outcomes), f"results/{tname}/{dname}_confusion.txt")
            if dname == "tpem":
                ok = next((x for x in test_x if is_success(x.label)), None)
                bad = next((x for x in test_x if not is_success(x.label)), None)
                fig = hose_figure(det, [x for x in (ok, bad) if x is not None],
                                  n_train=len(trials[(tname, "train")]),
                                  title=run_title("TPEM hose", self._where(tname), params_text(det.get_params(),
                                                                                                ("k", "l", "align")),
                                                  self._counts(trials, tname, "train"),
                                                  self._counts(trials, tname, "test")))
                ctx.tracker.log_figure(fig, f"figures/hose_{tname}.png")
                plt.close(fig)
                self._fig2(ctx, tname, det, [x for x in test_x if is_success(x.label)], metrics)
        if "screw" in self._tasks:
            test = trials[("screw", "test")]
            first = sum(t.label == "success_first_turn" for t in test)
            n_ok = sum(is_success(t.label) for t in test)
            metrics["screw.first_turn_share_of_successes"] = first / n_ok if n_ok else float("nan")
        self._fig6(ctx, matrices)
        ctx.tracker.log_text(self._table_csv(), "results/tpem_paper.csv")
        return metrics

    def _fig2(self, ctx, tname, det, nominal_x, metrics) -> None:
        """False-alarm rate on successful test trials over k x l (rescoring, no refit)."""
        import matplotlib.pyplot as plt

        from framework.plotting import heatmap_figure

        scores = [det.score(x) for x in nominal_x]
        grid = np.array([[np.mean([persistent(s > k, l).any() for s in scores]) for l in self.l_grid]
                         for k in self.k_grid])
        from framework.plotting import run_title

        fig = heatmap_figure(100 * grid, self.k_grid, self.l_grid, "k (z-score threshold, |z| = |x − µ| / σ)",
                             "l (samples over k in a row)",
                             run_title("TPEM false alarms over k × l (Fig. 2)", self._where(tname),
                                       test={"success": len(nominal_x)})
                             + ", rescored without refitting", fmt="{:.0f}", vmax=100,
                             colorbar_label=f"false alarms (% of the {len(nominal_x)} successful test trials)")
        ctx.tracker.log_figure(fig, f"figures/fig2_false_alarms_{tname}.png")
        plt.close(fig)
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["k \\ l", *self.l_grid])
        for k, row in zip(self.k_grid, grid):
            w.writerow([k, *np.round(row, 4)])
        ctx.tracker.log_text(buf.getvalue(), f"results/fig2_false_alarms_{tname}.csv")

    def _fig6(self, ctx, matrices) -> None:
        import matplotlib.pyplot as plt

        from framework.plotting import CONFUSION_NOTE, confusion_figure, params_text, wrap

        tasks, dets = list(self._tasks), list(self._detectors)
        rows = max(len(matrices[(t, dets[0])][1]) for t in tasks)
        fig, axes = plt.subplots(len(tasks), len(dets), figsize=(2.3 * len(dets) + 1.6, (0.45 * rows + 1.0) * len(tasks) + 1.4),
                                 squeeze=False)
        for i, t in enumerate(tasks):
            for j, d in enumerate(dets):
                m, outcomes = matrices[(t, d)]
                confusion_figure(m, outcomes, ("ok", "fail"), f"{d}, {t}", ax=axes[i][j], xlabel="", ylabel="",
                                 note=False)
                if j:
                    axes[i][j].set_yticklabels([])
        tpem = self._detectors.get("tpem")
        fig.suptitle(wrap("Confusion matrices (Fig. 6): actual outcome (n: test trials) × verdict (ok | fail), "
                          f"{self._robot.plugin_name} on {self._backend.plugin_name}"
                          + (f"; tpem {params_text(tpem.get_params(), ('k', 'l'))}" if tpem is not None else "")
                          + f"\n{CONFUSION_NOTE}", fig.get_size_inches()[0] - 0.3, 11))
        fig.tight_layout()
        ctx.tracker.log_figure(fig, "figures/fig6_confusion_matrices.png")
        plt.close(fig)

    def _where(self, tname: str) -> dict:
        """The task, robot and backend of a figure's title."""
        return {"task": tname, "robot": self._robot.plugin_name, "backend": self._backend.plugin_name}

    @staticmethod
    def _counts(trials, tname: str, split: str) -> dict:
        """{outcome: count} of a task's trials of ``split`` (those judged: achieved)."""
        out: dict = {}
        for t in trials[(tname, split)]:
            out[t.label] = out.get(t.label, 0) + 1
        return out

    def _table_csv(self) -> str:
        buf = io.StringIO()
        keys = ["task", "detector", "missed_failures", "false_alarms", "alarms_before_onset", "latency_median",
                "latency_trials", "accuracy",
                "n_failed", "n_successful", "fit_s", "paper_missed_failures", "paper_false_alarms"]
        w = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(self.rows)
        return buf.getvalue()

    def summary(self, metrics) -> str:
        def pct(v):
            return "   -  " if v is None or v != v else f"{100 * v:5.1f}%"
        lines = ["", "TPEM paper protocol (ours | paper)",
                 f"{'task':<7}{'detector':<13}{'missed failures':>22}{'false alarms':>22}{'before onset':>14}"
                 f"{'latency':>10}"]
        for r in self.rows:
            lat = r.get("latency_median")
            lines.append(f"{r['task']:<7}{r['detector']:<13}"
                         f"{pct(r.get('missed_failures')):>12} | {pct(r['paper_missed_failures']):>6}"
                         f"{pct(r.get('false_alarms')):>12} | {pct(r['paper_false_alarms']):>6}"
                         f"{pct(r.get('alarms_before_onset')):>14}"
                         f"{'' if lat is None else f'{lat:8.3f} s':>10}")
        lines.append("before onset: failed trials whose first alarm came before the anomaly began (a false alarm "
                     "of a kind); latency: median s from onset over the alarms at or after onset")
        if "screw.first_turn_share_of_successes" in metrics:
            lines.append(f"screw: thread found on the first revolution in "
                         f"{100 * metrics['screw.first_turn_share_of_successes']:.0f} % of successful test trials "
                         "(set by the protocol's outcome counts; paper: 85 %)")
        if getattr(self, "_replaced", None):
            lines.append(f"drawn again, requested outcome not reached ({len(self._replaced)}): "
                         + "; ".join(f"{t.meta.get('task')} " + describe_unachieved([t]) for t in self._replaced))
        for (tname, split), out in sorted(getattr(self, "_unachieved", {}).items()):
            lines.append(f"{tname} {split}: left out, requested outcome not reached ({len(out)}): "
                         + describe_unachieved(out))
        lines += [f"undefined: {line}" for line in getattr(self, "_undefined", [])]
        lines.append(f"total {metrics.get('time_total_s', float('nan')):.0f} s")
        return "\n".join(lines)


def _fit_and_judge(job):
    """One (task, detector) of the protocol: a copy of the detector fitted on the task's
    successful training features (and the failed ones, for a supervised detector), then
    judged on its test features. Returns (fitted detector, judgements, fit seconds)."""
    tname, dname, proto, train_x, failed_x, test_x = job
    det = clone(proto)
    t0 = time.perf_counter()
    if det.supervised:
        xs = list(train_x) + list(failed_x or [])
        det.fit(xs, [x.label for x in xs])
    else:
        det.fit(train_x)
    fit_s = time.perf_counter() - t0
    return det, evaluation.judge(det, test_x), fit_s

