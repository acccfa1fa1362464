"""The CITR paper's evaluation (``protocol=citr_paper``, ``experiment=citr_paper``):
"CITR: A Coordinate-Invariant Task Representation for Robotic Manipulation", on
simulated executions, with the feature ``citr`` (plugins/features/citr.py: the
invariant, fingerprints, SSIM, the rotation study).

What it does, per robot group (the paper's two: the Franka, and the URs together):

1. Trials: every class entry of ``groups`` (a robot, a task with parameters, a count)
   is simulated on the backend group, outcome ``success`` or the task's first successful
   outcome (``success_outcome``; the paper classifies executions of tasks, not failures); trials whose requested outcome did not happen
   are drawn again (``simulate_achieved``) and, if still unachieved, left out and
   listed. Each trial is brought to the paper's sampling rate of its robot
   (``sample_rates``: the URs' RTDE at 100 Hz in the paper) by keeping every k-th sample
   (k = control rate / sample rate, rounded).
2. The feature: one ``citr`` fitted on the group's trials (the vectors all of them
   have: v, ω, f, τ on the simulated robots), its invariant x per sample and the raw Z.
3. Fingerprints (the paper's Fig. 3): one figure per class (its first trial), rows
   v·v ... τ·τ, time in s.
4. SSIM (Table II): the mean SSIM between the fingerprints (resampled to
   ``fingerprint_width`` columns) of every pair of different trials of two classes, a
   class against itself on the diagonal. Table III: the same within one class across
   the conditions of ``angle_study`` (the pushes at five contact angles).
5. The rotation study (Fig. 7): each class's trials are split by trial into a training
   and a test half (seeded, ``test_share``); per-sample logistic regression on raw Z and
   on x, trained on the training trials as recorded, scored per class on the test
   trials turned by ``n_rotations`` uniformly random rotations; the histograms (50
   bins) and the per-class accuracy table with the paper's invariant figures beside.
   ``samples_per_trial`` evenly spaced samples of each trial enter it (the paper's
   per-sample classifier ignores time; the cap keeps 1000 rotations in seconds).
6. Sequence classification on whole trials (beyond the paper): the nearest fingerprint
   (SSIM) with leave-one-trial-out over the group, and on the held-out split both the
   nearest fingerprint and a logistic regression on the resampled fingerprint, beside
   the per-sample classifier's majority vote per trial.
7. Across robots (beyond the paper): with two groups, the invariant per-sample
   classifier and the nearest fingerprint trained on one group's trials classify the
   other's, over the class ``kind``s the two share.
8. Mounting (beyond the paper; ``mounting_study``): ``count`` trials of every class with
   the robot on each of ``mountings`` (a wall, a ceiling: ``Robot.mounting``; the task
   stays level in the world, so in the base frame its directions and gravity turn),
   classified per sample by the rotation study's classifiers, trained on the
   table-mounted training trials only: per-class accuracy raw Z against invariant x, and
   the invariant classifier's majority vote per trial.

Metrics: ``<group>/invariant_acc/<class>``, ``<group>/raw_acc_mean/<class>``,
``<group>/raw_acc_std/<class>``, ``<group>/invariant_acc_std/<class>``,
``<group>/nearest_loo_acc``, ``<group>/heldout_acc/<classifier>``,
``ssim_across_min|max``, ``ssim_within_min|max``, ``across/<train>_to_<test>/<classifier>``,
``<group>/mounting/<mounting>/raw_acc|invariant_acc/<class>`` and ``.../vote_acc``.
Files: ``figures/fingerprint_<group>_<class>.png``, ``figures/fig7_<group>.png``,
``figures/table2_<group>.png``, ``results/table2_<group>.csv``,
``results/table3.csv``, ``results/accuracy.csv`` (ours beside the paper's),
``results/trials.csv``, ``results/mounting.csv``.

The paper's figures (reported beside ours; the simulation is not tuned to them):
invariant per-class accuracy Franka [0.65, 0.79, 0.77, 0.94] (peg insertion, Ethernet
insertion, lid levering, bolt unscrewing), UR [0.44, 0.58, 0.82] (insertion, push,
levering); SSIM across classes 0.54-0.76, within a class 0.83-0.96.
"""
from __future__ import annotations

import logging
import time
from collections import Counter

import numpy as np

from framework.errors import ConfigError
from framework.interfaces import Protocol
from framework.params import in_range, integer_at_least, optional
from plugins.features import citr as citr_mod

log = logging.getLogger(__name__)

#: the paper's invariant per-class accuracies (its Fig. 7 / text), by group and class kind
PAPER_ACCURACY = {
    "franka": {"peg_insertion": 0.65, "ethernet_insertion": 0.79, "lid_levering": 0.77, "bolt_unscrewing": 0.94},
    "ur": {"insertion": 0.44, "push": 0.58, "levering": 0.82},
}
PAPER_SSIM = {"across": (0.54, 0.76), "within": (0.83, 0.96)}


def _cls(name, robot, task, count, kind, paper=None, params=None):
    return {"name": name, "robot": robot, "task": task, "count": count, "kind": kind,
            **({"paper": paper} if paper else {}), **({"params": params} if params else {})}


#: the default classes (conf/protocol/citr_paper.yaml): the paper's Table I counts
DEFAULT_GROUPS = {
    "franka": [_cls("peg_insertion", "franka", "peg", 12, "insertion", "peg_insertion"),
               _cls("ethernet_insertion", "franka", "plug", 2, "insertion", "ethernet_insertion",
                    {"connector": "rj45"}),
               _cls("lid_levering", "franka", "lever", 2, "levering", "lid_levering"),
               _cls("bolt_unscrewing", "franka", "screw", 3, "unscrewing", "bolt_unscrewing", {"operation": "unscrew"})],
    "ur": [_cls("insertion", "ur5e", "plug", 4, "insertion", "insertion", {"connector": "rj45"}),
           _cls("insertion", "ur10e", "key", 28, "insertion", "insertion"),
           _cls("insertion", "ur10e", "plug", 10, "insertion", "insertion", {"connector": "usb"}),
           _cls("push", "ur5e", "push", 6, "push", "push"),
           _cls("push", "ur10e", "push", 20, "push", "push"),
           _cls("levering", "ur5e", "lever", 15, "levering", "levering")],
}
_Q = 0.7854  # rad, 45 degrees
#: Table III: pushes at five contact angles (the push task's xi, phi)
DEFAULT_ANGLES = {"robot": "ur5e", "task": "push", "count": 2, "conditions": [
    {"name": n, "params": {"xi": xi, "phi": phi}}
    for n, xi, phi in (("0/0", 0.0, 0.0), ("+45/0", _Q, 0.0), ("-45/0", -_Q, 0.0), ("0/+45", 0.0, _Q),
                       ("0/-45", 0.0, -_Q))]}
DEFAULT_RATES = {"franka": 1000, "ur5e": 100, "ur10e": 100}
DEFAULT_MOUNTING = {"mountings": ["wall", "ceiling"], "count": 2}


_KEYS = {"name", "robot", "task", "count", "params", "outcome", "kind", "paper"}


def success_outcome(task, outcome: str | None = None) -> str:
    """The outcome a class simulates: ``outcome`` if given, else ``success`` where the
    task has it, else the task's first successful outcome (the screw's
    ``success_first_turn``)."""
    if outcome is not None:
        return outcome
    if "success" in task.outcomes:
        return "success"
    from framework.trial import is_success

    ok = [o for o in task.outcomes if is_success(o)]
    if not ok:
        raise ConfigError(f"citr_paper: task {task.plugin_name!r} has no successful outcome "
                          f"({', '.join(task.outcomes)}); give the class an outcome")
    return ok[0]


def _groups_rule(v) -> str | None:
    msg = ("a mapping group -> list of classes, each {name, robot, task, count[, params, outcome, kind, paper]} "
           "with count an integer >= 1")
    if not isinstance(v, dict) or not v:
        return msg
    for entries in v.values():
        if not isinstance(entries, (list, tuple)) or not entries:
            return msg
        for e in entries:
            if not isinstance(e, dict) or not {"name", "robot", "task", "count"} <= set(e):
                return msg
            c = e["count"]
            if not isinstance(c, int) or isinstance(c, bool) or c < 1:
                return msg
            if not set(e) <= _KEYS:
                return msg + f"; unknown keys {sorted(set(e) - _KEYS)}"
    return None


def _angle_rule(v) -> str | None:
    msg = "null or {robot, task, count, conditions: [{name, params}, ...]} with count >= 2"
    if v is None:
        return None
    if not isinstance(v, dict) or not {"robot", "task", "count", "conditions"} <= set(v):
        return msg
    if not isinstance(v["count"], int) or v["count"] < 2 or not v["conditions"]:
        return msg
    if not all(isinstance(c, dict) and "name" in c for c in v["conditions"]):
        return msg
    return None


def _mounting_rule(v) -> str | None:
    msg = "null or {mountings: [wall and/or ceiling], count: an integer >= 1}"
    if v is None:
        return None
    if not isinstance(v, dict) or set(v) != {"mountings", "count"}:
        return msg
    m, c = v["mountings"], v["count"]
    if not isinstance(m, (list, tuple)) or not m or not set(m) <= {"wall", "ceiling"}:
        return msg
    return None if isinstance(c, int) and not isinstance(c, bool) and c >= 1 else msg


def _rates_rule(v) -> str | None:
    if isinstance(v, dict) and all(isinstance(x, (int, float)) and x > 0 for x in v.values()):
        return None
    return "a mapping robot -> sample rate (Hz, > 0)"


def decimate(trial, rate: float | None):
    """``trial`` at about ``rate`` Hz: every k-th sample, k = the trial's rate / ``rate``
    rounded (1: the trial itself). The trial's ``meta['rate']`` is its sample rate."""
    from framework.trial import Trial

    src = float(trial.meta.get("rate") or 0.0)
    if not rate or not src or rate >= src:
        return trial
    k = int(round(src / rate))
    if k <= 1:
        return trial
    meta = dict(trial.meta, rate=src / k, decimated_from=src)
    return Trial(trial.t[::k], {n: s[::k] for n, s in trial.signals.items()}, trial.label, trial.onset, meta)


def _split(n: int, share: float, rng: np.random.Generator) -> tuple[list[int], list[int]]:
    """(train, test) indices of n trials: ``share`` of them tested, at least one on each
    side where n >= 2 (n = 1: the one trial trains and tests)."""
    order = rng.permutation(n)
    if n == 1:
        return [0], [0]
    k = min(n - 1, max(1, int(round(share * n))))
    return sorted(order[k:].tolist()), sorted(order[:k].tolist())


def _pair_means(fps, labels, classes, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(mean SSIM (C, C) over the pairs of different trials of classes a and b, the SSIM
    (n, n) of every pair of trials, NaN on the diagonal)."""
    n = len(fps)
    R = [citr_mod.resample(f, width) for f in fps]
    S = np.full((n, n), np.nan)
    for i in range(n):
        for j in range(i + 1, n):
            S[i, j] = S[j, i] = citr_mod.similarity(R[i], R[j])
    lab = np.asarray(labels)
    out = np.full((len(classes), len(classes)), np.nan)
    for a, ca in enumerate(classes):
        for b, cb in enumerate(classes):
            block = S[np.ix_(lab == ca, lab == cb)]
            vals = block[np.isfinite(block)]
            if vals.size:
                out[a, b] = float(vals.mean())
    return out, S


class CITRPaper(Protocol):
    """The CITR paper's evaluation on simulated executions (module docstring)."""

    param_rules = {
        "groups": _groups_rule,
        "angle_study": _angle_rule,
        "mounting_study": _mounting_rule,
        "sample_rates": _rates_rule,
        "fingerprint_width": integer_at_least(8),
        "n_rotations": integer_at_least(1),
        "samples_per_trial": integer_at_least(2),
        "test_share": in_range(0.05, 0.95),
        "max_iter": integer_at_least(10),
        "heldout_width": integer_at_least(4),
        "figures": optional(lambda v: None if isinstance(v, bool) else "true or false"),
    }

    def __init__(self, groups: dict = DEFAULT_GROUPS, angle_study: dict | None = DEFAULT_ANGLES,
                 mounting_study: dict | None = DEFAULT_MOUNTING, sample_rates: dict = DEFAULT_RATES, fingerprint_width: int = 200, n_rotations: int = 1000,
                 samples_per_trial: int = 200, test_share: float = 0.5, max_iter: int = 1000,
                 heldout_width: int = 50, figures: bool = True):
        self._store_params(locals())

    # -- before anything runs ---------------------------------------------------------
    def check(self, ctx) -> None:
        if self.groups is None:
            raise ConfigError("protocol citr_paper needs groups (see conf/protocol/citr_paper.yaml)")
        self.validate()
        feature = ctx.build("feature") if ctx.selected("feature") else ctx.build("feature", "citr")
        if feature.plugin_name != "citr":
            raise ConfigError(f"citr_paper needs feature=citr, got feature={feature.plugin_name}")
        self._feature_params = feature.get_params()
        self._backend = ctx.build("backend")
        self._robots, self._tasks = {}, {}
        entries = [e for g in self.groups.values() for e in g]
        if self.angle_study:
            entries += [dict(robot=self.angle_study["robot"], task=self.angle_study["task"],
                             params=c.get("params") or {}, name=c["name"]) for c in self.angle_study["conditions"]]
        for e in entries:
            robot = self._robot(ctx, e["robot"])
            task = self._task(ctx, e["task"], e.get("params") or {})
            task.check_outcome(success_outcome(task, e.get("outcome")))
            task.check_supported(robot, self._backend)
        for m in self._mountings():
            for e in (e for g in self.groups.values() for e in g):
                robot = self._robot(ctx, e["robot"], m)
                self._task(ctx, e["task"], e.get("params") or {}).check_supported(robot, self._backend)

    def _mountings(self) -> list:
        return list(self.mounting_study["mountings"]) if self.mounting_study else []

    def _robot(self, ctx, name, mounting=None):
        key = (name, mounting)
        if key not in self._robots:
            if mounting is None:
                self._robots[key] = ctx.build("robot", name)
            else:
                if mounting not in ctx.plugin("robot", name).mounted:
                    raise ConfigError(f"citr_paper: mounting_study needs robots that can be mounted on a wall "
                                      f"or a ceiling; robot {name!r} cannot (set protocol.mounting_study=null)")
                self._robots[key] = ctx.build("robot", name, mounting=mounting).validate()
        return self._robots[key]

    def _task(self, ctx, name, params):
        key = (name, repr(sorted(params.items())))
        if key not in self._tasks:
            try:
                ctx.plugin("task", name)
            except ConfigError as exc:
                raise ConfigError(f"citr_paper: task {name!r} is not installed ({exc})") from None
            self._tasks[key] = ctx.build("task", name, **params)
        return self._tasks[key]

    # -- trials -----------------------------------------------------------------------
    def _simulate(self, ctx):
        """{group: [(class name, kind, trial)]}, the angle study's [(condition, trial)],
        and the trials left out (unachieved) as (where, class, robot, seed, why); the
        mounted trials go to ``self._mounted`` {(mounting, group): [(class, kind, trial)]}."""
        from framework.cache import TrialSpec, trial_seed

        groups = {g: [] for g in self.groups}
        mounted = {(m, g): [] for m in self._mountings() for g in self.groups}
        angles = []
        jobs, tags = [], []  # tags: (where, the list the trial goes to, class name, kind)

        def add(task, robot, tag, outcome, count, where, dest, name, kind):
            for i in range(count):
                jobs.append((task, robot, self._backend, TrialSpec(outcome, trial_seed(ctx.seed, tag, outcome, i),
                                                                    "citr")))
                tags.append((where, dest, name, kind))

        for m in [None] + self._mountings():  # the table first, then each mounting
            for gname, entries in self.groups.items():
                for e in entries:
                    task = self._task(ctx, e["task"], e.get("params") or {})
                    tag = f"citr/{gname}/{e['name']}/{e['robot']}" + ("" if m is None else f"/{m}")
                    add(task, self._robot(ctx, e["robot"], m), tag, success_outcome(task, e.get("outcome")),
                        e["count"] if m is None else self.mounting_study["count"],
                        gname if m is None else f"{gname} on a {m}",
                        groups[gname] if m is None else mounted[(m, gname)], e["name"], e.get("kind") or e["name"])
        if self.angle_study:
            a = self.angle_study
            robot = self._robot(ctx, a["robot"])
            for c in a["conditions"]:
                task = self._task(ctx, a["task"], c.get("params") or {})
                add(task, robot, f"citr/angles/{c['name']}", success_outcome(task), a["count"], "angle study",
                    angles, c["name"], None)
        trials, _ = ctx.simulate_achieved(jobs, "citr trials")
        left_out = []
        for (task, robot, _b, spec), (where, dest, name, kind), tr in zip(jobs, tags, trials):
            if not tr.success:
                left_out.append((where, name, robot.plugin_name, spec.seed, tr.meta.get("unachieved", tr.label)))
                continue
            tr = decimate(tr, (self.sample_rates or {}).get(robot.plugin_name))
            dest.append((name, tr) if dest is angles else (name, kind, tr))
        self._mounted = mounted
        return groups, angles, left_out

    # -- the protocol -----------------------------------------------------------------
    def run(self, ctx) -> dict[str, float]:
        t0 = time.perf_counter()
        groups, angles, left_out = self._simulate(ctx)
        metrics: dict[str, float] = {"trials_left_out": float(len(left_out))}
        rng = np.random.default_rng(ctx.seed)
        rows_acc, rows_trials, rows_mount = [], [], []
        within, across = [], []
        data = {}
        for gname, items in groups.items():
            if not items:
                raise ConfigError(f"citr_paper: group {gname!r} has no achieved trial")
            feat = ctx.build("feature", "citr", **self._feature_params)
            feat.fit([tr for _, _, tr in items])
            names = [n for n, _, _ in items]
            classes = list(dict.fromkeys(names))
            stacks = [feat.stack(tr) for _, _, tr in items]
            X = [citr_mod.invariant(Z) for _, Z, _ in stacks]
            fps = [citr_mod.fingerprint(x) for x in X]
            for (n, k, tr), (t, Z, _) in zip(items, stacks):
                rows_trials.append((gname, n, tr.meta.get("robot"), tr.meta.get("task"), tr.meta.get("seed"),
                                    len(t), float(t[-1]) if len(t) else 0.0))
            # 3. fingerprints: the first trial of each class
            if self.figures:
                for c in classes:
                    i = names.index(c)
                    fig = citr_mod.fingerprint_figure(fps[i], feat.vectors_, duration=float(stacks[i][0][-1]),
                                                      title=f"CITR fingerprint, {gname}: {c} "
                                                            f"({items[i][2].meta.get('robot')}, one of "
                                                            f"{names.count(c)} trials)")
                    ctx.tracker.log_figure(fig, f"figures/fingerprint_{gname}_{c}.png")
                    _close(fig)
            # 4. Table II
            table, S = _pair_means(fps, names, classes, self.fingerprint_width)
            for a in range(len(classes)):
                for b in range(len(classes)):
                    if np.isfinite(table[a, b]):
                        (within if a == b else across).append(table[a, b])
            ctx.tracker.log_table(["class"] + classes, [[c] + [float(x) for x in table[a]]
                                                           for a, c in enumerate(classes)],
                                 f"results/table2_{gname}.csv")
            if self.figures:
                from framework.plotting import heatmap_figure
                fig = heatmap_figure(table, classes, classes, "class", "class",
                                     title=f"{gname}: mean SSIM of fingerprints (Table II), {len(items)} trials",
                                     vmax=1.0, colorbar_label="mean SSIM over trial pairs (1)")
                ctx.tracker.log_figure(fig, f"figures/table2_{gname}.png")
                _close(fig)
            # 6a. nearest fingerprint, leave one trial out
            lab = np.asarray(names)
            loo = []
            for i in range(len(items)):
                row = S[i].copy()
                row[i] = -np.inf
                loo.append(lab[int(np.argmax(row))] == lab[i] if len(items) > 1 else False)
            metrics[f"{gname}/nearest_loo_acc"] = float(np.mean(loo))
            # 5. the rotation study on a split by trial
            train, test = [], []
            for c in classes:
                idx = [i for i, n in enumerate(names) if n == c]
                tr_i, te_i = _split(len(idx), self.test_share, rng)
                train += [idx[j] for j in tr_i]
                test += [idx[j] for j in te_i]
            Ztr, ytr = self._samples(stacks, names, train)
            Zte, yte = self._samples(stacks, names, test)
            study = citr_mod.rotation_study(Ztr, ytr, n_rotations=self.n_rotations, rng=rng, test=(Zte, yte),
                                            max_iter=self.max_iter)
            if self.figures:
                fig = citr_mod.rotation_figure(study, title=f"{gname}: per-class accuracy over "
                                                            f"{self.n_rotations} rotations (Fig. 7)")
                ctx.tracker.log_figure(fig, f"figures/fig7_{gname}.png")
                _close(fig)
            paper_of = {e["name"]: e.get("paper") for e in self.groups[gname]}
            for ci, c in enumerate(study.classes):
                paper = paper_of.get(c)
                paper_acc = PAPER_ACCURACY.get(gname, {}).get(paper) if paper else None
                inv, raw = study.invariant[:, ci], study.raw[:, ci]
                metrics[f"{gname}/invariant_acc/{c}"] = float(np.mean(inv))
                metrics[f"{gname}/invariant_acc_std/{c}"] = float(np.std(inv))
                metrics[f"{gname}/raw_acc_mean/{c}"] = float(np.mean(raw))
                metrics[f"{gname}/raw_acc_std/{c}"] = float(np.std(raw))
                rows_acc.append((gname, c, paper or "", float(study.raw_unrotated[ci]), float(np.mean(raw)),
                                 float(np.std(raw)), float(np.min(raw)), float(np.max(raw)), float(np.mean(inv)),
                                 float(np.std(inv)), paper_acc))
            # 6b. held-out trials: per-sample vote, nearest fingerprint, fingerprint regression
            held = self._heldout(X, fps, names, train, test, study.invariant_model)
            for k, v in held.items():
                metrics[f"{gname}/heldout_acc/{k}"] = v
            # 8. mounted on a wall, a ceiling: the table-trained classifiers
            for m in self._mountings():
                items_m = self._mounted.get((m, gname), [])
                if items_m:
                    metrics.update(self._mounting(feat, study, items_m, gname, m, rows_mount))
            data[gname] = dict(stacks=stacks, fps=fps, names=names, kinds=[k for _, k, _ in items])
        metrics["ssim_across_min"] = float(min(across)) if across else float("nan")
        metrics["ssim_across_max"] = float(max(across)) if across else float("nan")
        metrics["ssim_within_min"] = float(min(within)) if within else float("nan")
        metrics["ssim_within_max"] = float(max(within)) if within else float("nan")
        # 7. across robot groups
        gl = list(data)
        if len(gl) == 2:
            for a, b in ((gl[0], gl[1]), (gl[1], gl[0])):
                metrics.update(self._across(data[a], data[b], f"across/{a}_to_{b}"))
        # Table III
        if angles:
            conds = list(dict.fromkeys(n for n, _ in angles))
            feat = ctx.build("feature", "citr", **self._feature_params).fit([tr for _, tr in angles])
            fps = [citr_mod.fingerprint(citr_mod.invariant(feat.stack(tr)[1])) for _, tr in angles]
            table3, _ = _pair_means(fps, [n for n, _ in angles], conds, self.fingerprint_width)
            ctx.tracker.log_table(["condition"] + conds, [[c] + [float(x) for x in table3[i]]
                                                             for i, c in enumerate(conds)], "results/table3.csv")
            vals = table3[np.isfinite(table3)]
            metrics["table3_ssim_min"], metrics["table3_ssim_max"] = float(vals.min()), float(vals.max())
            if self.figures:
                from framework.plotting import heatmap_figure
                fig = heatmap_figure(table3, conds, conds, "condition", "condition",
                                     title=f"mean SSIM across contact angles (Table III), {len(angles)} trials",
                                     vmax=1.0, colorbar_label="mean SSIM over trial pairs (1)")
                ctx.tracker.log_figure(fig, "figures/table3.png")
                _close(fig)
        ctx.tracker.log_table(["group", "class", "paper class", "raw (as recorded)", "raw mean", "raw std",
                                   "raw min", "raw max", "invariant mean", "invariant std", "paper invariant"],
                                  rows_acc, "results/accuracy.csv")
        ctx.tracker.log_table(["group", "class", "robot", "task", "seed", "samples", "duration s"], rows_trials,
                             "results/trials.csv")
        if rows_mount:
            ctx.tracker.log_table(["group", "mounting", "class", "trials", "raw (table test)", "raw",
                                       "invariant (table test)", "invariant", "invariant vote"], rows_mount,
                                 "results/mounting.csv")
        if left_out:
            ctx.tracker.log_table(["group", "class", "robot", "seed", "why"], left_out, "results/left_out.csv")
        self._rows_acc, self._left_out, self._rows_mount = rows_acc, left_out, rows_mount
        metrics["wall_s"] = time.perf_counter() - t0
        return metrics

    def _samples(self, stacks, names, idx):
        """(Z (N, 3, m), labels) of ``samples_per_trial`` evenly spaced samples of each
        trial in ``idx``."""
        Zs, ys = [], []
        for i in idx:
            Z = stacks[i][1]
            take = np.unique(np.linspace(0, len(Z) - 1, min(len(Z), self.samples_per_trial)).round().astype(int))
            Zs.append(Z[take])
            ys += [names[i]] * len(take)
        return np.concatenate(Zs), np.asarray(ys)

    def _mounting(self, feat, study, items, gname, m, rows) -> dict[str, float]:
        """Per-class accuracy on the trials ``items`` of robots mounted ``m`` of the
        rotation study's raw and invariant classifiers (trained on the table-mounted
        training trials), beside theirs on the table test trials; rows into ``rows``."""
        names = [n for n, _, _ in items]
        stacks = [feat.stack(tr) for _, _, tr in items]
        Z, y = self._samples(stacks, names, range(len(items)))
        raw = citr_mod.per_class_accuracy(y, study.raw_model.predict(Z.reshape(len(Z), -1)), study.classes)
        inv = citr_mod.per_class_accuracy(y, study.invariant_model.predict(citr_mod.invariant(Z)), study.classes)
        out = {}
        votes = []
        for (n, _, _), (_, Zi, _) in zip(items, stacks):
            pred = study.invariant_model.predict(citr_mod.invariant(Zi))
            votes.append(_majority(pred) == n)
        for ci, c in enumerate(study.classes):
            if not np.isfinite(raw[ci]):
                continue
            out[f"{gname}/mounting/{m}/raw_acc/{c}"] = float(raw[ci])
            out[f"{gname}/mounting/{m}/invariant_acc/{c}"] = float(inv[ci])
            rows.append((gname, m, c, names.count(c), float(study.raw_unrotated[ci]), float(raw[ci]),
                         float(study.invariant_unrotated[ci]), float(inv[ci]),
                         float(np.mean([v for v, n in zip(votes, names) if n == c]))))
        out[f"{gname}/mounting/{m}/vote_acc"] = float(np.mean(votes))
        return out

    def _heldout(self, X, fps, names, train, test, model) -> dict[str, float]:
        """Accuracy over the held-out trials (their invariants ``X``) of: the per-sample
        invariant classifier ``model`` (the rotation study's, fitted on the training
        trials) per sample and by majority vote, the nearest fingerprint among the
        training trials, and a logistic regression on the training trials' fingerprints
        resampled to ``heldout_width``."""
        from sklearn.linear_model import LogisticRegression

        lab = np.asarray(names)
        vote, sample_acc, nearest = [], [], []
        for i in test:
            pred = model.predict(X[i])
            sample_acc.append(float(np.mean(pred == lab[i])))
            vote.append(_majority(pred) == lab[i])
            nn = citr_mod.nearest_fingerprint([fps[j] for j in train], [names[j] for j in train], fps[i],
                                              width=self.fingerprint_width)
            nearest.append(nn.label == lab[i])
        out = {"per_sample": float(np.mean(sample_acc)), "per_sample_vote": float(np.mean(vote)),
               "nearest_fingerprint": float(np.mean(nearest))}
        if len(set(lab[train])) >= 2:
            F = lambda ids: np.stack([citr_mod.resample(fps[j], self.heldout_width).ravel() for j in ids])  # noqa: E731
            clf = LogisticRegression(max_iter=self.max_iter).fit(F(train), lab[train])
            out["fingerprint_regression"] = float(np.mean(clf.predict(F(test)) == lab[test]))
        return out

    def _across(self, src, dst, prefix) -> dict[str, float]:
        """The invariant per-sample classifier (majority vote per trial) and the nearest
        fingerprint trained on ``src``'s trials, on ``dst``'s trials of the kinds both share."""
        from sklearn.linear_model import LogisticRegression
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        shared = sorted(set(src["kinds"]) & set(dst["kinds"]))
        if len(shared) < 2:
            return {}
        s_idx = [i for i, k in enumerate(src["kinds"]) if k in shared]
        d_idx = [i for i, k in enumerate(dst["kinds"]) if k in shared]
        if src["stacks"][s_idx[0]][2] != dst["stacks"][d_idx[0]][2]:
            return {}  # different vectors: nothing to compare
        kinds_s = [src["kinds"][i] for i in s_idx]
        Ztr, ytr = self._samples([src["stacks"][i] for i in s_idx], kinds_s, range(len(s_idx)))
        model = make_pipeline(StandardScaler(), LogisticRegression(max_iter=self.max_iter)).fit(
            citr_mod.invariant(Ztr), ytr)
        vote, nearest = [], []
        for i in d_idx:
            pred = model.predict(citr_mod.invariant(dst["stacks"][i][1]))
            vote.append(_majority(pred) == dst["kinds"][i])
            nn = citr_mod.nearest_fingerprint([src["fps"][j] for j in s_idx], kinds_s, dst["fps"][i],
                                              width=self.fingerprint_width)
            nearest.append(nn.label == dst["kinds"][i])
        return {f"{prefix}/per_sample_vote": float(np.mean(vote)), f"{prefix}/nearest_fingerprint": float(np.mean(nearest)),
                f"{prefix}/n_classes": float(len(shared))}

    def summary(self, metrics) -> str:
        lines = ["CITR paper: per-class accuracy of the per-sample classifiers over "
                 f"{self.n_rotations} rotations (mean ± std; paper = its invariant figure)",
                 f"{'group':<8} {'class':<22} {'raw':>13} {'invariant':>13} {'paper':>6}"]
        for g, c, _p, _ru, rm, rs, _mn, _mx, im, ist, pa in getattr(self, "_rows_acc", []):
            lines.append(f"{g:<8} {c:<22} {rm:6.2f} ± {rs:4.2f} {im:6.2f} ± {ist:4.2f} "
                         f"{'' if pa is None else f'{pa:6.2f}':>6}")
        for g in self.groups:
            lines.append(f"{g}: nearest fingerprint (leave one out) {metrics.get(f'{g}/nearest_loo_acc', float('nan')):.2f}; "
                         "held out: " + ", ".join(f"{k.split('/')[-1]} {v:.2f}" for k, v in sorted(metrics.items())
                                                  if k.startswith(f"{g}/heldout_acc/")))
        lines.append(f"SSIM across classes {metrics.get('ssim_across_min', float('nan')):.2f}-"
                     f"{metrics.get('ssim_across_max', float('nan')):.2f} (paper {PAPER_SSIM['across'][0]}-"
                     f"{PAPER_SSIM['across'][1]}), within {metrics.get('ssim_within_min', float('nan')):.2f}-"
                     f"{metrics.get('ssim_within_max', float('nan')):.2f} (paper {PAPER_SSIM['within'][0]}-"
                     f"{PAPER_SSIM['within'][1]})")
        across = sorted(k for k in metrics if k.startswith("across/") and not k.endswith("n_classes"))
        if across:
            lines.append("across robots: " + ", ".join(f"{k[7:]} {metrics[k]:.2f}" for k in across))
        for g, m, c, _n, rt, rm, it, im, _v in getattr(self, "_rows_mount", []):
            lines.append(f"{g:<8} {c:<22} on a {m:<7}: raw {rm:4.2f} (table {rt:4.2f}), invariant {im:4.2f} "
                         f"(table {it:4.2f})")
        if getattr(self, "_left_out", None):
            lines.append(f"left out (requested outcome not achieved): {len(self._left_out)} trials, "
                         "see results/left_out.csv")
        return "\n".join(lines)


def _majority(pred) -> str:
    """The most frequent of a trial's per-sample predictions (its vote)."""
    return Counter(pred.tolist()).most_common(1)[0][0]


def _close(fig) -> None:
    import matplotlib.pyplot as plt

    plt.close(fig)
