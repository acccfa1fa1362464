"""The door haptics paper's protocol (``protocol=door_paper``): the pieces in
recognition.py, excess_force.py, table1.py and figures.py, driven from here; see the
package docstring for what it computes and the choices made.
"""
from __future__ import annotations

import time

from tqdm.auto import tqdm

from framework.compat import check_pair
from framework.errors import ConfigError
from framework.interfaces import Protocol
from framework.params import in_range, integer_at_least, one_of, optional, positive
from plugins.protocols.door_paper import figures
from plugins.protocols.door_paper.excess_force import DETECTORS, excess_curves
from plugins.protocols.door_paper.recognition import CLASSIFIERS, recognition
from plugins.protocols.door_paper.table1 import table1

PAPER = {"loo_accuracy_mechanism": 0.918, "loo_accuracy_class_unseen": 0.864}  # paper: 148 human trials, 28 doors
#: what the protocol needs of its feature (door_tangential has it)
FEATURE_PARAMS = ("bin_deg", "max_deg", "online")


def _sweep_rule(v):
    ok = isinstance(v, (list, tuple)) and len(v) == 3 and all(isinstance(x, (int, float)) for x in v) \
        and v[2] > 0 and v[1] >= v[0]
    return None if ok else "[start, stop, step] with step > 0 and stop >= start"


class DoorPaper(Protocol):
    """Recognition, excess-force curves, Table 1 and the figures of the door haptics
    paper (package docstring). Real data when a ``dataset`` is selected, else openings of
    the ``task`` plugin simulated by the ``robots`` on the backend group. The detectors
    door_prob, const_threshold and ratio_threshold are built by name (door_prob with the
    detector group's parameters where it selects door_prob), on the feature's bins."""

    param_rules = {
        "operations": integer_at_least(2),
        "anomalies_per_mechanism": integer_at_least(0),
        "max_components": integer_at_least(1),
        "variance_target": in_range(0.5, 1.0),
        "dim_rule": one_of("inner", "variance"),
        "svm_c": positive,
        "headline": one_of(*CLASSIFIERS),
        "n_sigma_sweep": _sweep_rule,
        "c_sweep": _sweep_rule,
        "r_sweep": _sweep_rule,
        "collision_from_deg": in_range(0.0, 360.0),
        "smoothing_s": lambda v: None if isinstance(v, (int, float)) and v >= 0 else "a number of seconds >= 0",
        "table1_false_alarms": in_range(0.0, 1.0),
        "mechanisms": optional(lambda v: None if isinstance(v, (list, tuple)) and v else "a non-empty list"),
    }

    def __init__(self, robots=("pr2", "franka"), task: str = "door", task_params: dict | None = None,
                 mechanisms: list | None = None, mechanism_param: str = "mechanism", operations: int = 2,
                 anomalies: tuple = ("locked", "collision"), anomalies_per_mechanism: int = 1,
                 anomaly_robots: list | None = None,
                 max_components: int = 10, dim_rule: str = "inner", variance_target: float = 0.95,
                 svm_c: float = 1000.0, headline: str = "knn1", n_sigma_sweep=(-1.0, 30.0, 0.25), c_sweep=(2.0, 150.0, 2.0),
                 r_sweep=(1.0, 15.0, 0.1), report_fp_rates=(0.01, 0.05, 0.1), collision_from_deg: float = 1.0,
                 smoothing_s: float = 0.1, table1_false_alarms: float = 0.05):
        self._store_params(locals())  # each parameter under its own name, untouched

    # -- before anything runs ---------------------------------------------------------
    def check(self, ctx) -> None:
        feature = ctx.build("feature") if ctx.selected("feature") else ctx.build("feature", "door_tangential")
        if not set(FEATURE_PARAMS) <= set(feature.param_names()) or not hasattr(feature, "sequence"):
            raise ConfigError(f"door_paper needs feature=door_tangential (parameters {', '.join(FEATURE_PARAMS)} "
                              f"and a sequence() of angle and force), got feature={feature.plugin_name}")
        self._feature = feature
        self._detectors = {name: ctx.build("detector", name, bin_deg=feature.bin_deg, max_deg=feature.max_deg)
                           for name in DETECTORS}
        for det in self._detectors.values():  # fitted on the collision-free openings
            check_pair(feature, det, failed_trials=False, source="door_paper's collision-free openings")
        self._dataset = ctx.build("dataset") if ctx.selected("dataset") else None
        if self._dataset is None:
            self._check_simulation(ctx)

    def _check_simulation(self, ctx) -> None:
        try:
            task_cls = ctx.plugin("task", self.task)
        except ConfigError as exc:
            raise ConfigError(f"simulated door openings need task {self.task!r}, which is not installed ({exc}); "
                              "the real recordings run with dataset=door_haptics") from None
        if self.mechanism_param not in task_cls.param_names():
            raise ConfigError(f"task {self.task!r} has no parameter {self.mechanism_param!r} "
                              f"(protocol.mechanism_param); it has {', '.join(task_cls.param_names())}")
        if self.mechanisms:
            self._mechanisms = list(self.mechanisms)
        else:
            found = getattr(task_cls, "mechanisms", None) or getattr(task_cls, "MECHANISMS", None)
            if not found:
                raise ConfigError(f"task {self.task!r} lists no mechanisms (class attribute `mechanisms`); "
                                  "set protocol.mechanisms=[...]")
            self._mechanisms = list(found)
        self._backend = ctx.build("backend")
        self._robots = {name: ctx.build("robot", name) for name in self.robots}
        task = self._task(ctx, self._mechanisms[0], 1)
        for o in (*self.anomalies, "success"):
            task.check_outcome(o)
        for robot in self._robots.values():
            task.check_supported(robot, self._backend)

    def _task(self, ctx, mechanism: str, operation: int):
        params = {**(self.task_params or {}), self.mechanism_param: mechanism}
        if "operation" in ctx.plugin("task", self.task).param_names():
            params["operation"] = operation
        return ctx.build("task", self.task, **params)

    # -- trials -----------------------------------------------------------------------
    def _simulate(self, ctx):
        from framework.cache import TrialSpec, trial_seed

        jobs, tags = [], []
        for name, robot in self._robots.items():
            for mech in self._mechanisms:
                for op in range(1, self.operations + 1):
                    task = self._task(ctx, mech, op)
                    tag = f"{name}/{mech}/{op}"
                    specs = [TrialSpec("success", trial_seed(ctx.seed, tag, "success", 0), "nominal")]
                    # Table 1 reports the first and the second operation; anomalies are
                    # simulated for `anomaly_robots` (default: the first robot) to keep
                    # the protocol within minutes
                    if op <= 2 and name in (self.anomaly_robots or list(self.robots)[:1]):
                        specs += [TrialSpec(o, trial_seed(ctx.seed, tag, o, i), "anomaly")
                                  for o in self.anomalies for i in range(self.anomalies_per_mechanism)]
                    jobs += [(task, robot, self._backend, s) for s in specs]
                    tags += [(op, name)] * len(specs)
        nominal, anomalous = [], []
        # one pool for every opening: robots and mechanisms mixed
        for (task, robot, backend, spec), (op, name), trial in zip(jobs, tags, ctx.simulate_many(jobs, "door openings")):
            (nominal if spec.outcome == "success" else anomalous).append((trial, op, name))
        return nominal, anomalous

    def _simulated_vectors(self, ctx, metrics):
        """The haptic vectors of the simulated collision-free openings, and the openings
        (trial, operation, robot) of each kind; unachieved ones are counted and left out."""
        nominal, anomalous = self._simulate(ctx)
        # openings that did not give the requested outcome (label "unachieved": a pull that
        # stalled, a hook off the handle) are counted and left out, never used as what was asked
        incomplete = [(tr, op, robot) for tr, op, robot in nominal + anomalous if not (
            tr.label.startswith("success") or tr.label in self.anomalies)]
        metrics["n_incomplete"] = float(len(incomplete))
        self._incomplete = sorted(f"{robot}/{tr.meta.get('mechanism')}/op{op}/{tr.meta.get('requested', '?')}"
                                  for tr, op, robot in incomplete)
        anomalous = [a for a in anomalous if a[0].label in self.anomalies]
        vecs = []
        for tr, op, robot in tqdm(nominal, desc="haptic vectors", leave=False):
            v = self._feature.transform(tr)
            v.meta.setdefault("operator", robot)
            v.meta["operation"] = v.meta.get("operation") or op
            vecs.append(v)
        return vecs, nominal, anomalous

    # -- the protocol -------------------------------------------------------------------
    def run(self, ctx) -> dict[str, float]:
        t0 = time.perf_counter()
        metrics: dict[str, float] = {}
        nominal, anomalous = [], []
        if self._dataset is not None:
            trials = self._dataset.load()
            vecs = [self._feature.transform(tr) for tr in tqdm(trials, desc="haptic vectors", leave=False)]
            self._source = "real"
        else:
            vecs, nominal, anomalous = self._simulated_vectors(ctx, metrics)
            self._source = "simulated"
        vecs = [v for v in vecs if v.label.startswith("success")]
        if len(vecs) < 4:
            raise ConfigError(f"door_paper needs at least 4 collision-free openings, got {len(vecs)}")
        metrics["time_trials_s"] = time.perf_counter() - t0
        metrics["n_trials"] = float(len(vecs))
        metrics["n_mechanisms"] = float(len({v.meta.get("mechanism") for v in vecs}))
        tracker = ctx.tracker
        draw = ctx.figures and tracker.enabled

        t1 = time.perf_counter()
        metrics.update(recognition(vecs, self, tracker, draw))
        metrics["time_recognition_s"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        metrics.update(excess_curves(vecs, self, self._detectors, tracker, draw))
        metrics["time_excess_s"] = time.perf_counter() - t1
        self._n_sigma = self._detectors["door_prob"].n_sigma
        if anomalous:
            t1 = time.perf_counter()
            found, self._table = table1(ctx, self, anomalous, nominal, vecs, self._feature, self._detectors, tracker)
            metrics.update(found)
            metrics["time_table1_s"] = time.perf_counter() - t1
        if draw:
            figures.log(tracker, figures.forces(vecs), "figures/fig1_4_5_force_vs_angle.png")
            figures.log(tracker, figures.max_force_10deg(vecs), "figures/fig10_max_force_first_10deg.png")
        return metrics

    # -- the one-screen summary -------------------------------------------------------------
    def summary(self, m: dict[str, float]) -> str:
        def pct(key):
            v = m.get(key)
            return "     -" if v is None or v != v else f"{100 * v:5.1f} %"

        src = getattr(self, "_source", "?")
        lines = ["", f"door haptics paper on {src} openings: {m.get('n_trials', 0):.0f} trials, "
                     f"{m.get('n_mechanisms', 0):.0f} mechanisms; headline classifier {self.headline} "
                     + (f"(PCA dim per fold: variance >= {self.variance_target:g})" if self.dim_rule == "variance"
                        else "(PCA dim per fold: best nearest neighbour on an inner split of the training fold)"),
                 f"PCA variance explained  1: {pct('pca_variance_explained_1')}  2: {pct('pca_variance_explained_2')}"
                 f"  3: {pct('pca_variance_explained_3')}",
                 "",
                 f"{'recognition':<38}{'paper':>9}{'ours':>9}{'people':>9}{'knn1':>9}{'knn3':>9}{'svm':>9}"]
        for key, label in (("loo_accuracy_mechanism", "specific mechanism (leave-one-out)"),
                           ("loo_accuracy_class_unseen", "class of an unseen mechanism")):
            paper = f"{100 * PAPER[key]:5.1f} %"
            lines.append(f"{label:<38}{paper:>9}{pct(key):>9}{pct('human_' + key):>9}"
                         + "".join(f"{pct(f'{key}_{c}'):>9}" for c in CLASSIFIERS))
        for key, label in (("human_to_robot_accuracy_class", "class: trained on people, robots tested"),
                           ("human_to_robot_accuracy_mechanism", "mechanism: people -> robots"),
                           ("pr2_to_cody_accuracy_mechanism", "mechanism: pr2 -> cody"),
                           ("cody_to_pr2_accuracy_mechanism", "mechanism: cody -> pr2")):
            if key in m:
                note = "" if m[key] == m[key] else "   (no mechanism opened by both)"
                lines.append(f"{label:<38}{'':>9}{pct(key):>9}{'':>9}"
                             + "".join(f"{pct(f'{key}_{c}'):>9}" for c in CLASSIFIERS) + note)
        lines.append(f"{'chance (most frequent label)':<38}{'':>9}  mechanism {pct('chance_mechanism')}, class {pct('chance_class')}")
        lines.append("(paper: 148 human trials of 28 doors; ours: 'ours' all trials, 'people' human trials only)")
        lines += ["", "rigid-collision analysis (Sec. 7.4): mean excess force (N) at a false-alarm rate (the paper's false-positive rate) <= ..."]
        rates = [round(100 * r) for r in self.report_fp_rates]
        lines.append(f"{'detector':<22}" + "".join(f"{f'op{o} {r:g}%':>10}" for o in (1, 2) for r in rates))
        for det in DETECTORS:
            cells = []
            for o in (1, 2):
                for r in rates:
                    v = m.get(f"excess_force_op{o}_{det}_false_alarms_{r:g}pct")
                    cells.append(f"{v:10.2f}" if v is not None and v == v else f"{'-':>10}")
            lines.append(f"{det:<22}" + "".join(cells))
        for o in (1, 2):
            if f"excess_force_op{o}_door_prob_at_n" in m:
                lines.append(f"door_prob at n={self._n_sigma:g}, op{o}: false alarms {pct(f'false_alarm_rate_op{o}_door_prob_at_n')}, "
                             f"mean excess {m[f'excess_force_op{o}_door_prob_at_n']:.2f} N")
        if getattr(self, "_incomplete", None):
            lines += ["", f"left out, requested outcome not reached ({len(self._incomplete)}): "
                      + ", ".join(self._incomplete)]
        if getattr(self, "_table", None):
            lines += ["", "Table 1 (simulated anomalies)", *self._table]
        lines.append("")
        lines.append(f"time: trials {m.get('time_trials_s', 0):.1f} s, recognition {m.get('time_recognition_s', 0):.1f} s, "
                     f"excess force {m.get('time_excess_s', 0):.1f} s, "
                     + (f"Table 1 {m['time_table1_s']:.1f} s, " if "time_table1_s" in m else "") + f"total {m.get('time_total_s', 0):.1f} s")
        return "\n".join(lines)
