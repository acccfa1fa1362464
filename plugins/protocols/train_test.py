"""The plain protocol (``protocol=train_test``, the default): fit the feature and the
detector on the training trials, judge every test trial, log the confusion matrix
(actual outcome x verdict), the missed-failure and false-alarm rates, the failed trials
alarmed before their anomaly's onset, the latency from onset to first alarm (over alarms
at or after onset), one row per test trial, the figures and the fitted model.

Trials are simulated by the ``task`` on the ``robot`` and ``backend`` (cached by config
and seed), or read by a ``dataset``. Parameters: ``train`` and ``test``, outcome ->
count (``success``/``failure``, where the task has no outcome of that name, spread over
its successful or failed outcomes); ``test_robot``, robot parameters that differ for the
test trials (e.g. ``{mounting: wall}``: train on a table-mounted robot, judge its trials
on a wall; None: the same robot). Trial seeds derive from the experiment's ``seed``,
the split, the outcome and the index (framework.cache.trial_seed).
"""
from __future__ import annotations

import csv
import io
from collections import Counter

from tqdm.auto import tqdm

from framework import evaluation
from framework.compat import check_pair
from framework.errors import ConfigError
from framework.experiment import outcome_counts
from framework.interfaces import Protocol
from framework.params import show
from framework.trial import describe_unachieved, is_success, split_unachieved


def _counts_rule(value) -> str | None:
    ok = isinstance(value, dict) and all(isinstance(k, str) for k in value)
    return None if ok else "a mapping outcome -> number of trials"


class TrainTest(Protocol):
    """Train on ``train`` (outcome -> count), judge ``test`` (outcome -> count)."""

    param_rules = {"train": _counts_rule, "test": _counts_rule,
                   "test_robot": lambda v: None if v is None or isinstance(v, dict) else
                   "null or a mapping of robot parameters for the test trials"}

    def __init__(self, train: dict = {"success": 20, "failure": 0}, test: dict = {"success": 20, "failure": 20},  # noqa: B006
                 test_robot: dict | None = None):
        # the defaults are never changed in place: the counts are copied where they are used
        self.train = train
        self.test = test
        self.test_robot = test_robot

    def check(self, ctx) -> None:
        self._feature, self._detector = ctx.build("feature"), ctx.build("detector")
        if getattr(self._detector, "per_sample", False):
            raise ConfigError(f"detector {self._detector.plugin_name!r} is a per-sample classifier; train_test judges "
                              f"whole trials (use its paper's protocol, e.g. experiment=softbot_paper)")
        if self.test_robot and ctx.selected("dataset"):
            raise ConfigError("protocol.test_robot applies to simulated trials; a dataset's trials have their robot")
        source = DatasetTrials(ctx, self) if ctx.selected("dataset") else SimulatedTrials(ctx, self)
        missing = sorted(set(self._feature.requires) - source.provided) if source.provided is not None else []
        if missing:
            raise ConfigError(
                f"feature {self._feature.plugin_name!r} needs {', '.join(missing)}, which robot "
                f"{source.names['robot']!r} does not give on task {source.names['task']!r} "
                f"(it gives {', '.join(sorted(source.provided))})"
            )
        check_pair(self._feature, self._detector, failed_trials=source.failed_trials, source=source.train_source)
        self._source = source
        self._names = dict(source.names, feature=self._feature.plugin_name, detector=self._detector.plugin_name)

    def run_name(self) -> str:
        """What ran: task, robot, backend and detector (``peg-franka-pybullet-tpem``); a
        dataset's trials: dataset and detector. The core adds the overrides."""
        n = self._names
        parts = [n["dataset"]] if "dataset" in n else [n["task"], n["robot"], n["backend"]]
        return "-".join([*parts, n["detector"]])

    def tags(self) -> dict[str, str]:
        return {f"plugin.{k}": v for k, v in self._names.items()}

    def run(self, ctx) -> dict[str, float]:
        import time

        feature, detector, source, tracker = self._feature, self._detector, self._source, ctx.tracker
        t0 = time.perf_counter()
        train, test = source.load()
        t_trials = time.perf_counter() - t0

        t0 = time.perf_counter()
        feature.fit(train)
        train_x = [feature.transform(tr) for tr in tqdm(train, desc="features (train)", leave=False)]
        test_x = [feature.transform(tr) for tr in tqdm(test, desc="features (test)", leave=False)]
        labels = [tr.label for tr in train] if detector.supervised else None
        detector.fit(train_x, labels)
        t_fit = time.perf_counter() - t0

        t0 = time.perf_counter()
        self._results = evaluation.judge(detector, test_x)
        self._matrix = evaluation.confusion_matrix(self._results, source.outcomes)
        metrics = evaluation.metrics(self._results)
        t_judge = time.perf_counter() - t0
        t0 = time.perf_counter()
        metrics.update({"time_trials_s": t_trials, "time_fit_s": t_fit, "time_judge_s": t_judge, **source.metrics()})
        # a rate over an outcome the test set lacks is undefined: said, never logged as a number
        self._undefined = evaluation.warn_undefined(metrics, int(metrics.get("unachieved", 0)))
        if self._undefined:
            tracker.log_text("\n".join(self._undefined) + "\n", "results/undefined_rates.txt")
        tracker.log_text(_results_csv(self._results), "results/trials.csv")
        tracker.log_text(evaluation.format_confusion(self._matrix, source.outcomes), "results/confusion.txt")
        tracker.log_model(detector, feature)
        if ctx.figures and tracker.enabled:
            self._log_figures(tracker, [tr.label for tr in train], test_x)
        metrics["time_logging_s"] = time.perf_counter() - t0  # results, model and figures to MLflow
        return metrics

    def _log_figures(self, tracker, train_labels, test_x) -> None:
        import matplotlib.pyplot as plt

        from framework.plotting import confusion_figure, hose_figure, params_text, run_title

        names, detector = self._names, self._detector
        params = params_text(detector.get_params(), ("k", "l") if hasattr(detector, "hose") else None)
        train_counts = dict(Counter(train_labels))
        test_counts = dict(Counter(r.label for r in self._results))
        fig = confusion_figure(self._matrix, self._source.outcomes,
                               title=run_title(names["detector"], names, params, train_counts, test_counts))
        tracker.log_figure(fig, "figures/confusion_matrix.png")
        plt.close(fig)
        if hasattr(detector, "hose"):
            ok = next((x for x in test_x if is_success(x.label)), None)
            bad = next((x for x in test_x if not is_success(x.label)), None)
            examples = [x for x in (ok, bad) if x is not None]
            fig = hose_figure(detector, examples, n_train=len(train_labels),
                              title=run_title(f"{names['detector']} hose", names, params, train_counts, test_counts))
            tracker.log_figure(fig, "figures/hose.png")
            plt.close(fig)

    def outputs(self) -> dict:
        return {"confusion": self._matrix, "outcomes": self._source.outcomes, "results": self._results,
                "detector": self._detector, "feature": self._feature}

    def summary(self, metrics: dict[str, float]) -> str:
        names, source, detector = self._names, self._source, self._detector
        params = ", ".join(f"{k}={show(v)}" for k, v in detector.get_params().items())

        def counts(c):
            return f"{sum(c.values())} ({', '.join(f'{n} {o}' for o, n in c.items())})"
        lines = [
            "",
            f"experiment  task={names['task']} robot={names['robot']} backend={names['backend']} "
            f"feature={names['feature']} detector={names['detector']}",
            f"detector    {params}",
            f"trials      train {counts(source.train_counts)}; test {counts(source.test_counts)}",
            *source.describe(),
            f"time        {time_line(metrics)}",
            "",
            evaluation.format_confusion(self._matrix, source.outcomes),
            "",
            f"missed failures  {_pct(metrics['missed_failures_count'], metrics['n_failed'], 'failed')}"
            "   (failed executions judged successful)",
            f"false alarms     {_pct(metrics['false_alarms_count'], metrics['n_successful'], 'successful')}"
            "   (successful executions judged failed)",
            *(f"undefined        {line}" for line in getattr(self, "_undefined", [])),
        ]
        if "alarms_before_onset_count" in metrics:
            n_early, n_lat = int(metrics["alarms_before_onset_count"]), int(metrics["latency_trials"])
            n_timed = sum(not r.success and r.onset is not None for r in self._results)
            lines.append(f"before onset     {_pct(n_early, n_timed, 'failed')}"
                         "   (failed executions whose first alarm came before the anomaly began: "
                         "a false alarm of a kind, no latency)")
            if "latency_median" in metrics:
                lines.append(f"latency          onset to first alarm: median {metrics['latency_median']:.3f} s, "
                             f"mean {metrics['latency_mean']:.3f} s, max {metrics['latency_max']:.3f} s "
                             f"(over the {n_lat} alarm{'s' if n_lat != 1 else ''} at or after onset)")
        return "\n".join(lines)


class SimulatedTrials:
    """Trials simulated by the task on the robot and backend (cached by config and seed)."""

    def __init__(self, ctx, protocol: TrainTest):
        self.ctx = ctx
        self.robot, self.backend, self.task = (ctx.build(k) for k in ("robot", "backend", "task"))
        self.test_robot = self.robot
        if protocol.test_robot:
            self.test_robot = ctx.build("robot", **dict(protocol.test_robot))
            self.test_robot.validate()
        self.train_counts = outcome_counts(protocol.train, self.task, "train")
        self.test_counts = outcome_counts(protocol.test, self.task, "test")
        if sum(self.train_counts.values()) < 1:
            raise ConfigError("protocol.train has zero training trials; allowed: at least 1 (e.g. protocol.train.success=20)")
        # what the training trials give the detector (framework.compat.check_pair)
        self.failed_trials = any(not is_success(o) for o in self.train_counts)
        self.train_source = "protocol.train (" + ", ".join(f"{o} {n}" for o, n in self.train_counts.items()) + ")"
        if sum(self.test_counts.values()) < 1:
            raise ConfigError("protocol.test has zero test trials; allowed: at least 1")
        self.specs_train = ctx.specs(self.task, self.train_counts, "train")
        self.specs_test = ctx.specs(self.task, self.test_counts, "test")
        self.requested_test = dict(self.test_counts)
        self.task.check_supported(self.robot, self.backend)
        self.task.check_supported(self.test_robot, self.backend)
        self.provided = self.task.provided_signals(self.robot)
        self.names = {k: getattr(self, k).plugin_name for k in ("robot", "backend", "task")}

    def load(self):
        train = self.ctx.simulate(self.task, self.robot, self.backend, self.specs_train, "train")
        test = self.ctx.simulate(self.task, self.test_robot, self.backend, self.specs_test, "test")
        # trials whose requested outcome did not happen are left out, and reported
        train, out_train = split_unachieved(train)
        test, out_test = split_unachieved(test)
        self.unachieved = out_train + out_test
        self.unachieved_test = len(out_test)
        if not train:
            raise ConfigError(f"no training trial reached its requested outcome: {describe_unachieved(out_train)}")
        evaluation.require_judged(test, out_test)
        if self.unachieved:  # the counts of what is used
            self.train_counts, self.test_counts = _tally(train), _tally(test)
        self.outcomes = [o for o in self.task.outcomes if o in self.requested_test]
        return train, test

    def describe(self) -> list[str]:
        cache = self.ctx.cache
        lines = [f"            simulated {cache.misses}, from cache {cache.hits}"]
        if cache.discarded:
            lines.append(f"            {len(cache.discarded)} corrupt cache file(s) discarded and regenerated")
        if getattr(self, "unachieved", None):
            lines.append(f"            left out, requested outcome not reached ({len(self.unachieved)}): "
                         + describe_unachieved(self.unachieved))
        return lines

    def metrics(self) -> dict[str, float]:
        cache = self.ctx.cache
        return {"trials_simulated": float(cache.misses), "trials_from_cache": float(cache.hits),
                "trials_unachieved": float(len(getattr(self, "unachieved", []))),
                "unachieved": float(getattr(self, "unachieved_test", 0))}  # test trials left out


#: protocol.test as conf/protocol/train_test.yaml sets it; a dataset refuses any other
DEFAULT_TEST = {"success": 20, "failure": 20}


class DatasetTrials:
    """Trials read by a dataset plugin. A trial whose ``meta['split']`` is ``train`` or
    ``test`` goes there; the others are split by ``protocol.train`` (label -> count,
    drawn with the experiment's seed; ``success`` and ``failure``, where no trial has
    that label, draw from every successful or failed label), and every trial not drawn
    for training is a test trial. ``protocol.test`` counts are refused: they would be
    ignored. Trials lacking a meta key the detector needs (``Detector.needs_meta``, e.g.
    ``phases``) are left out and listed with the dataset's skipped files."""

    provided = None  # the signals are known once read; the feature checks them per trial

    def __init__(self, ctx, protocol: TrainTest):
        self.dataset = ctx.build("dataset")
        self.detector = protocol._detector
        self.seed = ctx.seed
        self.train_request = {str(k): int(v) for k, v in dict(protocol.train or {}).items()}
        name = self.dataset.plugin_name
        test = {str(k): v for k, v in dict(protocol.test or {}).items()}
        if test != DEFAULT_TEST:
            raise ConfigError(
                f"protocol.test={test} does not apply to dataset {name!r}: its test trials are every trial not drawn "
                "for training; allowed: protocol.train counts (label -> n) or a manifest's split column")
        needs = getattr(self.detector, "needs_meta", None)
        self.needs_meta = tuple(needs()) if callable(needs) else ()
        # failed training trials: known where protocol.train asks for them, else only once read
        self.failed_trials = True if any(n > 0 and not is_success(o) for o, n in self.train_request.items()) else None
        self.train_source = f"protocol.train of dataset {name!r}"
        self.names = {"task": name, "robot": "recorded", "backend": "-", "dataset": name}

    def load(self):
        import numpy as np

        trials = self.dataset.load()
        if not trials:
            raise ConfigError(f"dataset {self.dataset.plugin_name!r} yielded no trials")
        trials = self._with_needed_meta(trials)
        fixed = {i: t.meta.get("split") for i, t in enumerate(trials) if t.meta.get("split") in ("train", "test")}
        free = [i for i in range(len(trials)) if i not in fixed]
        rng = np.random.default_rng(self.seed)
        order = [free[j] for j in rng.permutation(len(free))]
        train_idx = [i for i, s in fixed.items() if s == "train"]
        labels = {t.label for t in trials}
        for outcome, n in self.train_request.items():
            if outcome in ("success", "failure") and outcome not in labels:  # every successful / failed label
                pool = [i for i in order if is_success(trials[i].label) == (outcome == "success")]
            else:
                pool = [i for i in order if trials[i].label == outcome]
            if len(pool) < n and not any(s == "train" for s in fixed.values()):
                raise ConfigError(
                    f"protocol.train.{outcome}={n}, but dataset {self.dataset.plugin_name!r} has only "
                    f"{len(pool)} {outcome!r} trials without a split"
                )
            train_idx += pool[:n]
        if not train_idx:
            raise ConfigError("no training trials: give a split in the dataset or protocol.train counts")
        if not self.detector.supervised:
            bad = sorted({trials[i].label for i in train_idx if not is_success(trials[i].label)})
            if bad:
                raise ConfigError(f"detector {self.detector.plugin_name!r} is one-class, but the training split holds {', '.join(bad)}")
        chosen = set(train_idx)
        train = [trials[i] for i in sorted(chosen)]
        test = [t for i, t in enumerate(trials) if i not in chosen]
        if not test:
            raise ConfigError("no test trials left after the training split")
        self.outcomes = sorted({t.label for t in test}, key=lambda o: (not is_success(o), o))
        self.train_counts = _tally(train)
        self.test_counts = _tally(test)
        self.n_read = len(trials)
        return train, test

    def _with_needed_meta(self, trials):
        """The trials that have every meta key the detector needs; the others are added
        to the dataset's skipped list with the reason the dataset gave (``<key>_missing``)."""
        if not self.needs_meta:
            return trials
        keep, left = [], []
        for t in trials:
            lacking = [k for k in self.needs_meta if not t.meta.get(k)]
            if not lacking:
                keep.append(t)
                continue
            why = "; ".join(t.meta.get(f"{k}_missing") or f"no {k}" for k in lacking)
            left.append((t.meta.get("name", "?"), f"detector {self.detector.plugin_name!r} needs "
                                                   f"{', '.join(lacking)}: {why}"))
        if left:
            skipped = list(getattr(self.dataset, "skipped_", None) or []) + left
            self.dataset.skipped_ = skipped
            listed = "; ".join(f"{n}: {r}" for n, r in left)
            if getattr(self.dataset, "strict", False):
                raise ConfigError(f"{len(left)} trial(s) lack what detector {self.detector.plugin_name!r} needs "
                                  f"(dataset.strict=true): {listed}")
            import warnings

            warnings.warn(f"left out {len(left)} trial(s) without {', '.join(self.needs_meta)}: {listed}", stacklevel=2)
        return keep

    def describe(self) -> list[str]:
        skipped = getattr(self.dataset, "skipped_", None) or []
        lines = [f"            read {self.n_read} trials from {self.dataset.plugin_name}, skipped {len(skipped)}"]
        found = getattr(self.dataset, "detected_", None)
        if found:
            lines.append(f"            {found}")
        lines += [f"            {note}" for note in getattr(self.dataset, "notes_", None) or []]
        return lines

    def metrics(self) -> dict[str, float]:
        return {"trials_read": float(self.n_read), "trials_skipped": float(len(getattr(self.dataset, "skipped_", None) or []))}


def _tally(trials) -> dict[str, int]:
    out: dict[str, int] = {}
    for t in trials:
        out[t.label] = out.get(t.label, 0) + 1
    return out


#: the unit of each column of results/trials.csv that has one (its name gets ``_<unit>``)
CSV_UNITS = {"first_alarm": "s", "onset": "s", "latency": "s"}


def _results_csv(results) -> str:
    """One row per test trial; times in s to 0.1 ms (the samples are 1 ms or more apart),
    the unit in the column's name (``latency_s``), an empty cell where there is none."""
    buf = io.StringIO()
    rows = [r.as_row() for r in results]
    names = list(rows[0])
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([f"{n}_{CSV_UNITS[n]}" if n in CSV_UNITS else n for n in names])
    for row in rows:
        w.writerow(["" if v is None else f"{v:.4f}" if isinstance(v, float) else v for v in row.values()])
    return buf.getvalue()


#: (metric, label) of every phase of a run, in order: together they take ``time_total_s``
TIME_PHASES = (("time_startup_s", "startup"), ("time_checks_s", "checks"), ("time_store_s", "MLflow store"),
               ("time_trials_s", "trials"), ("time_fit_s", "features and fit"), ("time_judge_s", "judging"),
               ("time_logging_s", "results and figures"))


def time_line(metrics: dict) -> str:
    """Every phase of the run and the total, in s to 0.1 s, rounded so that the listed
    phases add up to the listed total (largest remainders); phases not measured (a run
    without the command line has no startup) are left out."""
    phases = [(label, metrics[k]) for k, label in TIME_PHASES if k in metrics]
    total = metrics.get("time_total_s", sum(v for _, v in phases))
    tenths = [int(v * 10) for _, v in phases]
    rest = round(total * 10) - sum(tenths)
    order = sorted(range(len(phases)), key=lambda i: phases[i][1] * 10 - tenths[i], reverse=True)
    for i in order[:max(0, rest)]:
        tenths[i] += 1
    parts = [f"{label} {t / 10:.1f} s" for (label, _), t in zip(phases, tenths)]
    return ", ".join(parts) + f"; total {sum(tenths) / 10:.1f} s"


def _pct(n: float, d: float, outcome: str) -> str:
    return f"{int(n)}/{int(d)} ({100 * n / d:.1f} %)" if d else f"undefined (no {outcome} test trial)"
