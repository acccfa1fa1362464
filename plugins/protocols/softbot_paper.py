"""The Softbot paper's evaluation (``protocol=softbot_paper``, ``experiment=softbot_paper``):
"Softbot: Software-based Lead-Through for Rigid Servo Robots", on simulated data, with
the task ``leadthrough`` (a rigid servo arm moving and resting while a simulated person
pushes its flange), the feature ``softbot_window`` (the 11-step window of the 20 raw
signals and their differences) and the per-sample classifier ``softbot`` (the force
and direction networks).

What it does:

1. Data: ``samples`` streamed samples of ``robot`` (the TX90 at 25 Hz) in trials of the
   task's ``duration``; ``test_share`` of the trials are held out whole (beyond the
   paper: its 90/10 split is by sample, which puts near-identical neighbouring windows on
   both sides; the held-out trials show what a new session gives).
2. Table I: every architecture of ``architectures`` fitted on the training trials (the
   paper's schedule, or ``epochs`` per learning rate where given), the mean error across
   classes for force, direction and the combined 11-class label on the held-out trials
   and on the network's own 10 % validation split, beside the paper's figures. The
   LSTMs train ``lstm_epochs`` per learning rate (default 2): the paper's 40 would take
   about 4 h per LSTM on 48,000 rows on a 2-core CPU (measured: LSTM1L400 about 60 s an
   epoch per 20,000 rows, both networks), against 2-3 min for an MLP.
   ``MLP5L_ND`` is MLP5L on the feature without differences (220 inputs). A fit made
   before on the same trials with the same code and parameters comes from the fit cache
   (``framework.fits``) with the CPU time it took then; ``data/fits_cached`` counts them.
3. Table II: the row-normalised 11 x 11 confusion matrix of the combined output of
   ``reference`` (MLP5L) on the held-out trials.
4. Fig. 6: the reference's train and validation accuracy per epoch for both networks;
   the ROC of its force network on the held-out samples, overall, moving (not settled)
   and static (settled).
5. Fig. 7/8: torques, the applied force and the classifier's output over a push of a
   held-out trial.
6. The heuristics of Sec. III-B on the reference: the lowered force threshold
   (``heuristics.force_threshold``) and the 3-of-5 vote (``heuristics.vote``), each alone
   and both, against none: the three errors, the detection lag of the pushes (from the
   sample where the push passes the label threshold to the first sample the output
   names its direction; median and 90th percentile, s), the pushes never detected and
   the samples without push classified as a push.
7. Online lead-through (Sec. IV-B/C; ``online``): the reference with both heuristics
   leads the robot to ``points`` random reachable points (final distance and time per
   point, refusals), then to ``key_poses`` poses whose reached postures are recorded and
   played back in ``order`` (the paper's Fig. 9 stacking order; the TX90 here has no
   gripper, so the disks are not simulated: the playback's arrival errors are); the
   per-sample cost (CPU) of the monitoring step (raw row, window, both networks, heuristics).
8. Another servo arm (``other``): the same task, feature and reference network on
   ``other.robot`` (the Franka commanded in joint positions, its stream decimated to
   25 Hz): Table I's errors on its held-out trials and ``other.points`` online leads.

Metrics: ``table1/<arch>/<force|direction|combined>`` (held-out), ``table1_val/...``,
``heuristics/<variant>/<error|lag_median|lag_p90|missed|false_push_rate>``,
``roc_auc/<overall|moving|static>``, ``online/<robot>/distance_max|time_mean|reached``,
``online/<robot>/agreement|false_push|push_as_none`` (the output against the simulated
operator's push, per sample: the share equal, the share of its no-push samples called
a push, of its push samples called none), ``online/playback_max_error``, ``online/step_cost_median_ms``, ``other/<robot>/...``.
Files: ``results/table1.csv`` (ours beside the paper's), ``results/table2.csv``,
``results/heuristics.csv``, ``results/online.csv``, ``figures/table2.png``,
``figures/fig6.png``, ``figures/fig7.png``, ``figures/online.png``.

The paper's Table I (mean error across classes; the simulation is not tuned to them).
"""
from __future__ import annotations

import copy
import logging
import math
import time

import numpy as np

from framework.compat import check_pair
from framework.errors import ConfigError
from framework.interfaces import Protocol
from framework.params import in_range, integer_at_least, optional
from plugins.detectors import softbot as softbot_mod
from plugins.tasks import leadthrough_online as online_mod

log = logging.getLogger(__name__)

#: the paper's Table I: architecture -> (force, direction, combined) mean error across classes
PAPER_TABLE1 = {
    "MLP4L": (0.049, 0.026, 0.062), "MLP5L": (0.038, 0.016, 0.045), "MLP6L": (0.052, 0.027, 0.066),
    "MLP5L_ND": (0.049, 0.022, 0.062),
}
#: the paper gives its LSTMs as ranges: force 0.125-0.200, direction 0.064-0.085, combined 0.136-0.196
PAPER_LSTM_RANGE = {"force": (0.125, 0.200), "direction": (0.064, 0.085), "combined": (0.136, 0.196)}
ARCHITECTURES = ("MLP4L", "MLP5L", "MLP6L", "MLP5L_ND", "LSTM1L400", "LSTM2L200", "LSTM2L300", "LSTM5L100")
#: the paper's Fig. 9 stacking order of the key poses (its first eleven moves)
STACK_ORDER = (1, 2, 1, 3, 4, 3, 1, 2, 1, 3, 5)

#: m: the lead-through's workspace box is the task's region grown by this on every side
WORKSPACE_MARGIN = 0.05
DEFAULT_HEURISTICS = {"force_threshold": 0.3, "vote": [5, 3]}
DEFAULT_ONLINE = {"points": 4, "key_poses": 5, "order": list(STACK_ORDER), "speed": 0.05, "max_time": 40.0,
                  "tolerance": 0.01}
DEFAULT_OTHER = {"robot": "franka", "samples": 15000, "points": 2}


def _arch_rule(v):
    if isinstance(v, (list, tuple)) and v and all(a in ARCHITECTURES for a in v):
        return None
    return f"a non-empty list of {', '.join(ARCHITECTURES)}"


def _heuristics_rule(v):
    msg = "{force_threshold: a probability in (0, 1), vote: [length, needed] with 1 <= needed <= length}"
    if not isinstance(v, dict) or set(v) != {"force_threshold", "vote"}:
        return msg
    f, vote = v["force_threshold"], v["vote"]
    if not isinstance(f, (int, float)) or not 0 < f < 1:
        return msg
    if not (isinstance(vote, (list, tuple)) and len(vote) == 2 and all(isinstance(x, int) for x in vote)
            and 1 <= vote[1] <= vote[0]):
        return msg
    return None


def _online_rule(v):
    msg = ("null or {points: int >= 0, key_poses: int >= 1, order: [1-based key pose indices], speed: m/s > 0, "
           "max_time: s > 0, tolerance: m > 0}")
    if v is None:
        return None
    if not isinstance(v, dict) or set(v) != set(DEFAULT_ONLINE):
        return msg
    ok = (isinstance(v["points"], int) and v["points"] >= 0 and isinstance(v["key_poses"], int)
          and v["key_poses"] >= 1 and all(isinstance(i, int) and 1 <= i <= v["key_poses"] for i in v["order"])
          and all(isinstance(v[k], (int, float)) and v[k] > 0 for k in ("speed", "max_time", "tolerance")))
    return None if ok else msg


def _other_rule(v):
    msg = "null or {robot: a robot name, samples: int >= 100, points: int >= 0}"
    if v is None:
        return None
    if not isinstance(v, dict) or set(v) != set(DEFAULT_OTHER):
        return msg
    ok = isinstance(v["robot"], str) and isinstance(v["samples"], int) and v["samples"] >= 100 \
        and isinstance(v["points"], int) and v["points"] >= 0
    return None if ok else msg


def _errors(det, seqs, rows=None) -> dict:
    """Table I's errors of the fitted ``det`` on the rows of ``seqs`` (``rows``: indices
    into their concatenation, e.g. the network's validation split ``split_``): the
    combined output (force threshold, no vote) and the direction network's own class.
    The networks run once per row (an LSTM's forward pass is the costly part)."""
    X = np.concatenate([x.values for x in seqs])
    y = np.concatenate([x.sample_labels for x in seqs])
    if rows is not None:
        X, y = X[rows], y[rows]
    p_force, p_dir = det.net_outputs(X)
    d = 1 + np.argmax(p_dir, axis=1)
    p = np.where(p_force > det.force_threshold, d, 0)
    return softbot_mod.table_errors(y, p, d)


def push_episodes(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """(start, end (exclusive), class) of each run of one non-zero class in ``labels``."""
    out, i, n = [], 0, len(labels)
    while i < n:
        if labels[i]:
            j = i
            while j < n and labels[j] == labels[i]:
                j += 1
            out.append((i, j, int(labels[i])))
            i = j
        else:
            i += 1
    return out


def detection(seqs, predictions, rate: float, grace: float = 1.0) -> dict:
    """Detection of the pushes of ``seqs`` by ``predictions`` (one (N,) array each):
    lag (s) from each push's first labelled sample to the first sample, within the push
    or ``grace`` s after it, whose output is the push's class; the share of pushes never
    so detected; the share of samples without push output as a push."""
    lags, missed, n_push, false, n_rest = [], 0, 0, 0, 0
    g = int(round(grace * rate))
    for s, p in zip(seqs, predictions):
        y = np.asarray(s.sample_labels)
        rest = y == 0
        n_rest += int(rest.sum())
        false += int((p[rest] != 0).sum())
        for a, b, c in push_episodes(y):
            n_push += 1
            hit = np.flatnonzero(p[a:min(b + g, len(p))] == c)
            if hit.size:
                lags.append(hit[0] / rate)
            else:
                missed += 1
    lags = np.asarray(lags, float)
    return {"lag_median": float(np.median(lags)) if lags.size else math.nan,
            "lag_p90": float(np.percentile(lags, 90)) if lags.size else math.nan,
            "missed": missed / max(n_push, 1), "false_push_rate": false / max(n_rest, 1), "pushes": n_push}


class SoftbotPaper(Protocol):
    """The Softbot paper's evaluation on simulated data (module docstring)."""

    param_rules = {
        "samples": integer_at_least(100),
        "test_share": in_range(0.05, 0.5),
        "architectures": _arch_rule,
        "reference": lambda v: None if v in ARCHITECTURES else f"one of {', '.join(ARCHITECTURES)}",
        "epochs": optional(integer_at_least(1)),
        "lstm_epochs": optional(integer_at_least(1)),
        "heuristics": _heuristics_rule,
        "online": _online_rule,
        "other": _other_rule,
        "figures": lambda v: None if isinstance(v, bool) else "true or false",
    }

    def __init__(self, samples: int = 60000, test_share: float = 0.2, architectures: tuple = ARCHITECTURES,
                 reference: str = "MLP5L", epochs: int | None = None, lstm_epochs: int | None = 2, heuristics: dict = DEFAULT_HEURISTICS,
                 online: dict | None = DEFAULT_ONLINE, other: dict | None = DEFAULT_OTHER, figures: bool = True):
        self._store_params(locals())

    # -- before anything runs ---------------------------------------------------------
    def check(self, ctx) -> None:
        self.validate()
        if self.reference not in self.architectures:
            raise ConfigError(f"softbot_paper: reference={self.reference!r} must be one of architectures "
                              f"({', '.join(self.architectures)})")
        self._task = ctx.build("task") if ctx.selected("task") == "leadthrough" else ctx.build("task", "leadthrough")
        self._robot = ctx.build("robot")
        self._backend = ctx.build("backend")
        self._task.check_run(self._robot, self._backend, "success")
        feature = ctx.build("feature") if ctx.selected("feature") == "softbot_window" else \
            ctx.build("feature", "softbot_window")
        if ctx.selected("feature") not in (None, "softbot_window"):
            raise ConfigError(f"softbot_paper needs feature=softbot_window, got feature={ctx.selected('feature')}")
        if ctx.selected("detector") not in (None, "softbot"):
            raise ConfigError(f"softbot_paper needs detector=softbot, got detector={ctx.selected('detector')}")
        self._feature_params = feature.get_params()
        for a in self.architectures:
            det = self._detector(ctx, a)
            det.validate()
            check_pair(feature, det, sample_labels=True, source="the lead-through trials")
        if self.other:
            self._other_robot = ctx.build("robot", self.other["robot"])
            self._task.check_run(self._other_robot, self._backend, "success")

    def _detector(self, ctx, arch):
        kw = {"arch": arch.replace("_ND", "")}
        epochs = self.lstm_epochs if arch.startswith("LSTM") and self.lstm_epochs is not None else self.epochs
        if epochs is not None:
            kw["epochs"] = epochs
        base = ctx.build("detector") if ctx.selected("detector") == "softbot" else ctx.build("detector", "softbot")
        params = dict(base.get_params(), **kw)
        return type(base)(**params)

    def _feature(self, ctx, arch):
        params = dict(self._feature_params)
        if arch.endswith("_ND"):
            params["differences"] = False
        return ctx.build("feature", "softbot_window", **params)

    # -- trials -----------------------------------------------------------------------
    def _trials(self, ctx, robot, samples, tag):
        """(train, test) trials of ``robot``: enough trials of the task's duration for
        ``samples`` samples at its sample rate, ``test_share`` of them held out."""
        from framework.cache import TrialSpec, trial_seed

        per_trial = max(1, int(round(self._task.duration * self._task.sample_rate)))
        n = max(2, math.ceil(samples / per_trial))
        n_test = min(n - 1, max(1, int(round(self.test_share * n))))
        jobs = [(self._task, robot, self._backend,
                 TrialSpec("success", trial_seed(ctx.seed, f"softbot/{tag}", "success", i), "softbot"))
                for i in range(n)]
        trials, _ = ctx.simulate_achieved(jobs, desc=f"leadthrough trials ({robot.plugin_name})")
        kept = [t for t in trials if t.label == "success"]
        left = len(trials) - len(kept)
        if left:
            log.warning("softbot_paper: %d trials left out (unachieved)", left)
        order = np.random.default_rng(ctx.seed).permutation(len(kept))
        test = [kept[i] for i in sorted(order[:n_test])]
        train = [kept[i] for i in sorted(order[n_test:])]
        return train, test

    # -- the run ----------------------------------------------------------------------
    def run(self, ctx) -> dict[str, float]:
        metrics: dict[str, float] = {}
        t0 = time.perf_counter()
        train, test = self._trials(ctx, self._robot, self.samples, self._robot.plugin_name)
        rate = float(self._task.sample_rate)
        n_train = sum(len(t) for t in train)
        metrics["data/train_samples"], metrics["data/test_samples"] = n_train, sum(len(t) for t in test)
        metrics["data/simulation_s"] = time.perf_counter() - t0
        # -- Table I: one fit per architecture (worker processes), longest first
        feats = {}
        jobs = []
        for a in self.architectures:
            f = self._feature(ctx, a)
            key = "nd" if a.endswith("_ND") else "d"
            if key not in feats:
                feats[key] = (f, [f.transform(t) for t in train], [f.transform(t) for t in test])
            jobs.append((self._detector(ctx, a), feats[key][1], None))
        results = ctx.fit_many(jobs, desc="networks",
                               cost=lambda j: 10.0 if str(j[0].get_params()["arch"]).startswith("LSTM") else 1.0)
        fitted = {a: (det, cpu) for a, (det, cpu, _) in zip(self.architectures, results)}
        metrics["data/fits_cached"] = float(sum(hit for _, _, hit in results))
        rows = []
        for a in self.architectures:
            det, cpu = fitted[a]
            _, _, test_x = feats["nd" if a.endswith("_ND") else "d"]
            err = _errors(det, test_x)
            train_x = feats["nd" if a.endswith("_ND") else "d"][1]
            val = _errors(det, train_x, rows=det.split_)
            for k, v in err.items():
                metrics[f"table1/{a}/{k}"] = v
            for k, v in val.items():
                metrics[f"table1_val/{a}/{k}"] = v
            metrics[f"fit_cpu_s/{a}"] = cpu
            paper = PAPER_TABLE1.get(a) or tuple(f"{PAPER_LSTM_RANGE[k][0]}-{PAPER_LSTM_RANGE[k][1]}"
                                                   for k in ("force", "direction", "combined"))
            rows.append([a, err["force"], err["direction"], err["combined"], val.get("force"), val.get("direction"),
                         val.get("combined"), *paper, cpu])
        ctx.tracker.log_table(["architecture", "force", "direction", "combined", "val_force", "val_direction",
                                   "val_combined", "paper_force", "paper_direction", "paper_combined", "fit_cpu_s"],
                                  rows, "results/table1.csv")
        ref, _ = fitted[self.reference]
        feature, _, test_x = feats["nd" if self.reference.endswith("_ND") else "d"]
        y = np.concatenate([x.sample_labels for x in test_x])
        classes = list(ref.classes_)
        # -- Table II
        p = np.concatenate([ref.predict(x) for x in test_x])
        conf = softbot_mod.confusion(y, p, len(classes))
        share = conf / np.maximum(conf.sum(axis=1, keepdims=True), 1)
        ctx.tracker.log_table(["true \\ output"] + classes, [[c] + [float(v) for v in r]
                                                                 for c, r in zip(classes, share)],
                             "results/table2.csv")
        # -- Fig. 6: training curves and the force network's ROC
        from sklearn.metrics import roc_auc_score, roc_curve

        p_force = np.concatenate([1.0 - ref._proba_rows(x.t, x.values)[:, 0] for x in test_x])
        settled = np.concatenate([np.asarray(t.signals["settled"])[:, 0] > 0.5 for t in test])
        rocs = {}
        for name, sel in (("overall", np.ones(len(y), bool)), ("moving", ~settled), ("static", settled)):
            yy = y[sel] != 0
            if yy.any() and (~yy).any():
                metrics[f"roc_auc/{name}"] = float(roc_auc_score(yy, p_force[sel]))
                fpr, tpr, _ = roc_curve(yy, p_force[sel])
                rocs[f"{name} (AUC {metrics[f'roc_auc/{name}']:.3f})"] = (fpr, tpr)
        # -- heuristics
        variants = {"none": (0.5, None), "threshold": (self.heuristics["force_threshold"], None),
                    "vote": (0.5, tuple(self.heuristics["vote"])),
                    "both": (self.heuristics["force_threshold"], tuple(self.heuristics["vote"]))}
        hrows, best = [], None
        for name, (thr, vote) in variants.items():
            det = copy.copy(ref)
            det.force_threshold, det.vote = thr, vote
            preds = [det.predict(x) for x in test_x]
            err = softbot_mod.table_errors(y, np.concatenate(preds))
            lag = detection(test_x, preds, rate)
            for k, v in {**err, **lag}.items():
                metrics[f"heuristics/{name}/{k}"] = v
            hrows.append([name, thr, "none" if vote is None else f"{vote[1]} of {vote[0]}", err["force"],
                          err["direction"], err["combined"], lag["lag_median"], lag["lag_p90"], lag["missed"],
                          lag["false_push_rate"]])
            if name == "both":
                best = det
        ctx.tracker.log_table(["variant", "force_threshold", "vote", "force", "direction", "combined",
                                   "lag_median_s", "lag_p90_s", "missed", "false_push_rate"], hrows,
                             "results/heuristics.csv")
        if self.figures and ctx.figures:
            counts = np.zeros((len(classes), len(classes)), int)  # Table II's samples, not its shares
            np.add.at(counts, (np.asarray(y, int), np.asarray(p, int)), 1)
            self._figures(ctx, ref, best, classes, counts, rocs, test, test_x)
        # -- online lead-through
        if self.online:
            metrics.update(self._online(ctx, self._robot, best, feature, self.online["points"], playback=True))
        # -- another servo arm
        if self.other:
            metrics.update(self._other(ctx))
        ctx.tracker.log_table(["what", "value"], [[k, float(v)] for k, v in sorted(metrics.items())],
                             "results/metrics.csv")
        return metrics

    def _figures(self, ctx, ref, best, classes, conf, rocs, test, test_x) -> None:
        import matplotlib.pyplot as plt

        from framework.plotting import confusion_figure, lines_figure, run_title

        where = {"task": self._task.plugin_name, "robot": self._robot.plugin_name,
                 "backend": self._backend.plugin_name}
        held = f"held-out: {len(test_x)} trials, {int(conf.sum())} samples"
        fig = confusion_figure(conf, classes, classes, run_title(f"Table II: {self.reference}", where) + f"\n{held}",
                               xlabel="output", ylabel="true class", counted="sample")
        ctx.tracker.log_figure(fig, "figures/table2.png")
        plt.close(fig)
        h = ref.history_
        panels = {}
        for net in ("force", "direction"):
            e = np.arange(1, len(h[net]["train"]) + 1)
            panels[f"{net} network"] = {"series": {"train": (e, h[net]["train"]), "validation": (e, h[net]["validation"])},
                                        "xlabel": "epoch", "ylabel": "accuracy"}
        if rocs:
            panels["force network ROC (held-out)"] = {"series": rocs, "xlabel": "false positive rate",
                                                      "ylabel": "true positive rate"}
        fig = lines_figure(panels, run_title(f"Fig. 6: {self.reference}, training curves and ROC", where)
                           + f"\naccuracy per sample; ROC on the {held}")
        ctx.tracker.log_figure(fig, "figures/fig6.png")
        plt.close(fig)
        # Fig. 7/8: the first push of the first held-out trial with one, 2 s either side
        for trial, x in zip(test, test_x):
            eps = push_episodes(np.asarray(x.sample_labels))
            if not eps:
                continue
            a, b, _ = eps[0]
            rate = float(self._task.sample_rate)
            lo, hi = max(0, a - int(2 * rate)), min(len(trial), b + int(2 * rate))
            t = trial.t[lo:hi]
            tau = np.asarray(trial.signals["tau"])[lo:hi]
            force = np.linalg.norm(np.asarray(trial.signals["push_E"])[lo:hi], axis=1)
            ticks = (list(range(len(classes))), classes)
            panels = {
                "motor torques": {"series": {f"joint {j + 1}": (t, tau[:, j] - tau[0, j]) for j in range(tau.shape[1])},
                                  "xlabel": "time (s)", "ylabel": "torque − torque at start (N·m)"},
                "applied force": {"series": {"|push|": (t, force)}, "xlabel": "time (s)", "ylabel": "force (N)"},
                "classes": {"series": {"true": (t, np.asarray(x.sample_labels)[lo:hi]),
                                       "output": (t, ref.predict(x)[lo:hi]),
                                       "output, heuristics": (t, best.predict(x)[lo:hi])},
                            "xlabel": "time (s)", "ylabel": "class", "step": True, "yticks": ticks},
            }
            fig = lines_figure(panels, run_title(f"Fig. 7/8: a held-out trial's first push ± 2 s, {self.reference}",
                                                 where), ncols=1, panel_size=(8.0, 2.6))
            ctx.tracker.log_figure(fig, "figures/fig7.png")
            plt.close(fig)
            break

    def _online(self, ctx, robot, classifier, feature, points, playback: bool, tag: str | None = None) -> dict:
        """Online leads on ``robot``: ``points`` random reachable points, then (with
        ``playback``) the key poses and their playback."""
        cfg = self.online or DEFAULT_ONLINE
        name = tag or robot.plugin_name
        rng = np.random.default_rng([ctx.seed, 14])
        task = self._task
        box = np.asarray(task.region, float).reshape(2, 3)
        sim = self._backend.create(robot, seed=ctx.seed)
        out = {}
        try:
            q0, servo = online_mod.leadthrough_servo(robot, sim.model, task.region, task.pitch_for(robot),
                                                     sim.arm_joint_limits())
            op = online_mod.Operator(tolerance=cfg["tolerance"])
            goals = [rng.uniform(box[0], box[1]) for _ in range(points)]
            keys = [rng.uniform(box[0], box[1]) for _ in range(cfg["key_poses"] if playback else 0)]
            res = online_mod.lead_to_points(
                sim, robot, classifier, feature, goals + keys, q0, operator=op, speed=cfg["speed"],
                max_time=cfg["max_time"], workspace=box + [[-WORKSPACE_MARGIN] * 3, [WORKSPACE_MARGIN] * 3],
                settle_speed=task.settle_speed, sample_rate=task.sample_rate, servo=servo, seed=ctx.seed)
            rows = []
            for i, r in enumerate(res):
                kind = "point" if i < len(goals) else "key pose"
                rows.append([name, kind, i + 1, *np.round(r["goal"], 4).tolist(), r["distance"],
                             r["time"] if r["time"] is not None else "not reached", len(r["refusals"])])
            pts = res[:len(goals)]
            if pts:
                out[f"online/{name}/distance_max"] = max(r["distance"] for r in pts)
                out[f"online/{name}/distance_mean"] = float(np.mean([r["distance"] for r in pts]))
                done = [r["time"] for r in pts if r["time"] is not None]
                out[f"online/{name}/reached"] = len(done) / len(pts)
                if done:
                    out[f"online/{name}/time_mean"] = float(np.mean(done))
            costs = np.concatenate([r["log"]["cost"] for r in res]) if res else np.zeros(0)
            if costs.size:
                out[f"online/{name}/step_cost_median_ms"] = float(np.median(costs) * 1e3)
                out[f"online/{name}/step_cost_p99_ms"] = float(np.percentile(costs, 99) * 1e3)
            out[f"online/{name}/refusals"] = sum(len(r["refusals"]) for r in res)
            if res:  # the classifier's output against the operator's push, sample by sample
                pushed = np.concatenate([r["log"]["pushed"] for r in res])
                decided = np.concatenate([r["log"]["decided"] for r in res])
                out[f"online/{name}/agreement"] = float(np.mean(pushed == decided))
                if (pushed == 0).any():
                    out[f"online/{name}/false_push"] = float(np.mean(decided[pushed == 0] != 0))
                if (pushed != 0).any():
                    out[f"online/{name}/push_as_none"] = float(np.mean(decided[pushed != 0] == 0))
            if playback and keys:
                recorded = [r["q"] for r in res[len(goals):]]
                pb = online_mod.play_back(sim, robot, recorded, cfg["order"])
                out[f"online/{name}/playback_max_error"] = pb["max_error"]
                rows += [[name, "playback", k, "", "", "", e, "", ""] for k, e in zip(pb["order"], pb["errors"])]
            ctx.tracker.log_table(["robot", "what", "index", "x", "y", "z", "distance_m", "time_s", "refusals"],
                                      rows, f"results/online_{name}.csv")
            if self.figures and ctx.figures and res:
                self._online_figure(ctx, res, name, list(getattr(classifier, "classes_", [])))
        finally:
            sim.close()
        return out

    def _online_figure(self, ctx, res, name, classes=()) -> None:
        import matplotlib.pyplot as plt

        from framework.plotting import lines_figure

        from framework.plotting import run_title

        # the goals one after another on one time axis, one line per panel (a gap between goals)
        t_off, ts, dist, pushed, decided, n = 0.0, [], [], [], [], 0
        for r in res:
            L = r["log"]
            if not len(L["t"]):
                continue
            t = L["t"] + t_off
            ts += [t, [np.nan]]
            dist += [np.linalg.norm(L["position"] - r["goal"], axis=1) * 1e3, [np.nan]]
            pushed += [L["pushed"], [np.nan]]
            decided += [L["decided"], [np.nan]]
            t_off, n = t[-1] + 1.0 / 25.0, n + 1
        t = np.concatenate(ts)
        ticks = (list(range(len(classes))), [str(c) for c in classes]) if len(classes) else None
        panels = {"distance to the current goal": {"series": {"distance": (t, np.concatenate(dist))},
                                                   "xlabel": "time (s)", "ylabel": "distance (mm)"},
                  "operator's push": {"series": {"push": (t, np.concatenate(pushed))}, "xlabel": "time (s)",
                                      "ylabel": "class", "step": True, "yticks": ticks},
                  "classifier output": {"series": {"output": (t, np.concatenate(decided))}, "xlabel": "time (s)",
                                        "ylabel": "class", "step": True, "yticks": ticks}}
        fig = lines_figure(panels, run_title("online lead-through", {"task": self._task.plugin_name, "robot": name,
                                                                     "backend": self._backend.plugin_name})
                           + f"\n{n} goals one after another", ncols=1, panel_size=(8.0, 2.4))
        ctx.tracker.log_figure(fig, f"figures/online_{name}.png")
        plt.close(fig)

    def _other(self, ctx) -> dict:
        robot = self._other_robot
        name = robot.plugin_name
        train, test = self._trials(ctx, robot, self.other["samples"], name)
        feature = self._feature(ctx, self.reference)
        det = self._detector(ctx, self.reference)
        det.fit([feature.transform(t) for t in train])
        test_x = [feature.transform(t) for t in test]
        out = {f"other/{name}/{k}": v for k, v in _errors(det, test_x).items()}  # as Table I: no heuristics
        det.force_threshold, det.vote = self.heuristics["force_threshold"], tuple(self.heuristics["vote"])
        out[f"other/{name}/train_samples"] = sum(len(t) for t in train)
        if self.other["points"]:
            out.update({k.replace("online/", "other/", 1): v for k, v in
                        self._online(ctx, robot, det, feature, self.other["points"], playback=False).items()})
        return out

    def summary(self, metrics: dict[str, float]) -> str:
        lines = [f"{'architecture':<12} {'force':>7} {'direction':>9} {'combined':>9}   (held-out trials; paper)"]
        for a in self.architectures:
            v = [metrics.get(f"table1/{a}/{k}", math.nan) for k in ("force", "direction", "combined")]
            paper = PAPER_TABLE1.get(a)
            ptxt = "/".join(f"{x:.3f}" for x in paper) if paper else "LSTM range 0.125-0.200/0.064-0.085/0.136-0.196"
            lines.append(f"{a:<12} {v[0]:>7.3f} {v[1]:>9.3f} {v[2]:>9.3f}   {ptxt}")
        for k in sorted(metrics):
            if k.startswith(("heuristics/", "online/", "other/", "roc_auc/")):
                lines.append(f"{k:<45} {metrics[k]:.4g}")
        return "\n".join(lines)
