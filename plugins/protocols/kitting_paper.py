"""The kitting comparison's evaluation (``protocol=kitting_paper``,
``experiment=kitting_paper``): six deep unsupervised detectors, trained on nominal
executions only, judged per sample by ROC AUC for every combination of the wrench (F),
velocity (V) and tactile (T) modalities, with and without norms, and for several
anomaly windows.

What it does:

1. Trials: ``nominal`` successful and ``anomalous`` failed executions of the task
   (``kitting`` on the Baxter; the failures spread over the task's anomaly outcomes), or
   those a ``dataset`` reads (its successful trials nominal, the others anomalous with an
   ``onset``; a failed trial without one is left out and reported). ``train_share`` of the
   nominal trials train every detector; the other nominal trials and every anomalous one
   are judged.
2. Per-sample labels: a sample of an anomalous trial is anomalous when its time lies in
   the anomaly window [onset + w0, onset + w1] (s; ``window``, the paper's [-1, 1]); [0, 0]
   (or a window between two samples) labels the sample nearest the onset. Nominal trials
   are normal throughout.
3. Scores: the detector's per-sample score (its largest channel); AUC per movement (the
   trials' ``movement`` signal: the six movements 3, 4, 5, 7, 8, 9; a dataset without it
   is one movement) over the judged samples, then the mean over the movements whose
   samples hold both classes.
4. Table 4: that mean AUC for every combination of ``combinations`` (default all seven)
   with and without norms (``norms``) and every detector; combinations needing a signal
   the trials lack are left out (listed). The best (combination, norms): the highest mean
   over the detectors. Table 5: the best combination's AUC for every window of
   ``windows``. Per anomaly type (beyond the paper): the best combination's AUC at
   ``window`` over the nominal test trials and the anomalous trials of that type.
5. Figures: ROC curves per movement, one curve per detector, at the best combination.

Metrics: ``table4/<combination>/<norms|no_norms>/<detector>`` and ``.../mean`` (the
combination with ``_`` for ``+``: ``F_V_T``),
``table5/<w0>_<w1>/<detector>``, ``types/<type>/<detector>``, ``best/mean_auc``,
``fit_cpu_s/<detector>`` (summed over the fits, each as measured when it was made: a
fit the fit cache holds, ``framework.fits``, keeps its CPU time), ``data/fits_cached``
(fits taken from that cache), ``data/*``. Files:
``results/table4.csv``, ``results/table5.csv``, ``results/types.csv``,
``results/left_out.csv``, ``figures/roc.png``.

The paper reports (not tuned to): multimodal combinations beat single modalities, more
modalities do not always help, reconstruction-based detectors beat prediction-based
ones, LSTM-DAGMM is best overall.
"""
from __future__ import annotations

import itertools
import logging
import math
import time

import numpy as np

from framework.compat import check_pair
from framework.errors import ConfigError
from framework.interfaces import Protocol
from framework.params import in_range, integer_at_least

log = logging.getLogger(__name__)

MODALITIES = ("wrench", "velocity", "tactile")
SHORT = {"wrench": "F", "velocity": "V", "tactile": "T"}
#: every non-empty combination, in the paper's order: F, V, T, F+V, F+T, V+T, F+V+T
ALL_COMBINATIONS = [list(c) for n in (1, 2, 3) for c in itertools.combinations(MODALITIES, n)]
DETECTORS = ("ae", "slstm", "lstm_ed", "lstm_vae", "dagmm", "lstm_dagmm")
#: the paper's Table 5 windows (s around the labelled moment)
WINDOWS = ([0.0, 0.0], [-0.5, 0.5], [-1.0, 1.0], [-2.0, 2.0], [0.0, 1.0], [-1.0, 0.0])
MOVEMENTS = (3, 4, 5, 7, 8, 9)


def combination_name(mods) -> str:
    return "+".join(SHORT[m] for m in MODALITIES if m in mods)


def _window_rule(v) -> str | None:
    ok = isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, (int, float)) and math.isfinite(x)
                                                             for x in v) and v[0] <= v[1]
    return None if ok else "[w0, w1] s around the anomaly's moment, w0 <= w1 (e.g. [-1, 1])"


def _windows_rule(v) -> str | None:
    ok = isinstance(v, (list, tuple)) and len(v) > 0 and all(_window_rule(w) is None for w in v)
    return None if ok else "a non-empty list of [w0, w1] windows (s), w0 <= w1"


def _combinations_rule(v) -> str | None:
    ok = isinstance(v, (list, tuple)) and len(v) > 0 and all(
        isinstance(c, (list, tuple)) and len(c) > 0 and len(set(c)) == len(c) and all(m in MODALITIES for m in c)
        for c in v)
    return None if ok else f"a non-empty list of non-empty lists of {', '.join(MODALITIES)}"


def _norms_rule(v) -> str | None:
    ok = isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, bool) for x in v) and len(set(v)) == len(v)
    return None if ok else "a non-empty list of true/false"


def _detectors_rule(v) -> str | None:
    ok = isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(d, str) and d for d in v) \
        and len(set(v)) == len(v)
    return None if ok else "a non-empty list of detector names"


def _params_rule(v) -> str | None:
    ok = isinstance(v, dict) and all(isinstance(k, str) and isinstance(p, dict) for k, p in v.items())
    return None if ok else "a mapping detector name -> its parameters, e.g. {ae: {epochs: 5}}"


def window_labels(t: np.ndarray, onset: float | None, window) -> np.ndarray:
    """(N,) bool: the samples at times ``t`` (s) inside [onset + w0, onset + w1]; where no
    sample lies inside (the window [0, 0], or narrower than a sample step) the sample
    nearest ``onset + (w0 + w1) / 2``; none for a trial without onset (nominal)."""
    t = np.asarray(t, float)
    out = np.zeros(len(t), bool)
    if onset is None or not len(t):
        return out
    lo, hi = onset + float(window[0]), onset + float(window[1])
    out[(t >= lo - 1e-9) & (t <= hi + 1e-9)] = True
    if not out.any():
        out[int(np.argmin(np.abs(t - 0.5 * (lo + hi))))] = True
    return out


def mean_movement_auc(scores, labels, movements) -> tuple[float, dict]:
    """(mean over movements, {movement: AUC}) of the per-sample ``scores`` against
    ``labels`` (bool), within each movement of ``movements`` whose samples hold both
    classes; NaN where none does."""
    from sklearn.metrics import roc_auc_score

    per = {}
    for m in np.unique(movements):
        sel = movements == m
        y = labels[sel]
        if y.any() and (~y).any():
            per[int(m)] = float(roc_auc_score(y, scores[sel]))
    return (float(np.mean(list(per.values()))) if per else float("nan")), per


class KittingPaper(Protocol):
    __doc__ = __doc__

    param_rules = {"nominal": integer_at_least(2), "anomalous": integer_at_least(1),
                   "train_share": in_range(0.1, 0.95), "detectors": _detectors_rule,
                   "combinations": _combinations_rule, "norms": _norms_rule, "window": _window_rule,
                   "windows": _windows_rule, "detector_params": _params_rule}

    def __init__(self, nominal: int = 18, anomalous: int = 180, train_share: float = 0.67,
                 detectors: tuple = DETECTORS, combinations: list | None = None, norms: tuple = (True, False),
                 window: tuple = (-1.0, 1.0), windows: tuple = WINDOWS, detector_params: dict | None = None,
                 figures: bool = True):
        self.nominal, self.anomalous, self.train_share = nominal, anomalous, train_share
        self.detectors, self.norms, self.window, self.windows = detectors, norms, window, windows
        self.combinations = combinations if combinations is not None else [list(c) for c in ALL_COMBINATIONS]
        self.detector_params = detector_params if detector_params is not None else {}
        self.figures = figures

    # -- before anything is simulated -------------------------------------------------------
    def check(self, ctx) -> None:
        self.validate()
        for name in self.detectors:
            det = ctx.build("detector", name, **self.detector_params.get(name, {}))
            det.validate()
            if getattr(det, "supervised", False) or getattr(det, "per_sample", False):
                raise ConfigError(f"kitting_paper: detector {name!r} is not an unsupervised anomaly detector "
                                  "(it is trained on nominal executions only)")
        unknown = sorted(set(self.detector_params) - set(self.detectors))
        if unknown:
            raise ConfigError(f"kitting_paper: detector_params names {', '.join(unknown)}, not among detectors "
                              f"({', '.join(self.detectors)})")
        self._feature = ctx.build("feature", "kitting_multimodal") if ctx.selected("feature") != "kitting_multimodal" \
            else ctx.build("feature")
        if ctx.selected("feature") not in (None, "kitting_multimodal"):
            raise ConfigError(f"kitting_paper needs feature=kitting_multimodal, got feature={ctx.selected('feature')}")
        for name in self.detectors:  # trained on nominal executions only
            check_pair(self._feature, ctx.build("detector", name, **self.detector_params.get(name, {})),
                       failed_trials=False, source="kitting_paper's training trials (nominal executions)")
        if ctx.selected("dataset"):
            self._dataset = ctx.build("dataset")
            self._task = None
        else:
            self._dataset = None
            self._task = ctx.build("task") if ctx.selected("task") == "kitting" else ctx.build("task", "kitting")
            self._robot, self._backend = ctx.build("robot"), ctx.build("backend")
            self._task.check_run(self._robot, self._backend, "success")

    # -- trials ---------------------------------------------------------------------------
    def _trials(self, ctx):
        """(nominal, anomalous, left out [(name, why)])."""
        from framework.trial import is_success

        left = []
        if self._dataset is not None:
            trials = self._dataset.load()
            if not trials:
                raise ConfigError(f"dataset {self._dataset.plugin_name!r} yielded no trials")
        else:
            jobs = [(self._task, self._robot, self._backend, s) for s in
                    ctx.specs(self._task, {"success": self.nominal}, "kitting_nominal")
                    + ctx.specs(self._task, {"failure": self.anomalous}, "kitting_anomalous")]
            trials, _ = ctx.simulate_achieved(jobs, desc="kitting trials")
            kept = []
            for i, tr in enumerate(trials):
                if tr.label == "unachieved":
                    left.append((f"trial {i}", f"unachieved ({tr.meta.get('unachieved', '')})"))
                else:
                    kept.append(tr)
            trials = kept
        nominal = [t for t in trials if is_success(t.label)]
        anomalous = []
        for i, t in enumerate(trials):
            if is_success(t.label):
                continue
            if t.onset is None:
                left.append((str(t.meta.get("source", f"trial {i}")), f"{t.label} without an onset"))
            else:
                anomalous.append(t)
        if len(nominal) < 2 or not anomalous:
            raise ConfigError(f"kitting_paper needs at least 2 nominal and 1 anomalous trial with an onset; "
                              f"got {len(nominal)} and {len(anomalous)}")
        return nominal, anomalous, left

    # -- the run --------------------------------------------------------------------------
    def run(self, ctx) -> dict[str, float]:
        t0 = time.perf_counter()
        nominal, anomalous, left = self._trials(ctx)
        rng = np.random.default_rng([ctx.seed, 15])
        order = rng.permutation(len(nominal))
        n_train = min(len(nominal) - 1, max(1, int(round(self.train_share * len(nominal)))))
        train = [nominal[i] for i in sorted(order[:n_train])]
        test = [nominal[i] for i in sorted(order[n_train:])] + anomalous
        metrics = {"data/train_nominal": float(len(train)), "data/test_nominal": float(len(test) - len(anomalous)),
                   "data/test_anomalous": float(len(anomalous)), "data/left_out": float(len(left)),
                   "data/trials_s": time.perf_counter() - t0}
        have = set.intersection(*(set(t.signals) for t in train + test))
        variants = []
        for mods in self.combinations:
            for norms in self.norms:
                f = ctx.build("feature", "kitting_multimodal",
                              **dict(self._feature.get_params(), modalities=list(mods), norms=norms))
                missing = sorted(set(f.requires) - have)
                if missing:
                    left.append((f"{combination_name(mods)} {'norms' if norms else 'no norms'}",
                                 f"the trials lack {', '.join(missing)}"))
                    continue
                variants.append((combination_name(mods), norms, f))
        if not variants:
            raise ConfigError("kitting_paper: every modality combination needs signals the trials lack: "
                              + "; ".join(why for _, why in left[-len(self.combinations) * len(self.norms):]))
        movements = [np.asarray(t["movement"], float)[:, 0] if "movement" in t.signals else np.zeros(len(t))
                     for t in test]
        feats = {}
        jobs = []
        for name, norms, f in variants:
            feats[(name, norms)] = [f.transform(t) for t in test]
            train_x = [f.transform(t) for t in train]
            for d in self.detectors:
                det = ctx.build("detector", d, **self.detector_params.get(d, {}))
                jobs.append(((name, norms, d), det, train_x))
        results = ctx.fit_many([(det, train_x, None) for _, det, train_x in jobs], desc="detectors",
                               cost=lambda j: 3.0 if "lstm" in (j[0].plugin_name or "") else 1.0)
        fitted = {key: (det, cpu) for (key, _, _), (det, cpu, _) in zip(jobs, results)}
        metrics["data/fits_cached"] = float(sum(hit for _, _, hit in results))
        for d in self.detectors:
            metrics[f"fit_cpu_s/{d}"] = float(sum(cpu for (_, _, dd), (_, cpu) in fitted.items() if dd == d))
        scores = {key: [np.max(det.score(x).reshape(len(x.t), -1), axis=1) for x in feats[key[:2]]]
                  for key, (det, _) in fitted.items()}
        mv = np.concatenate(movements)

        n_nom = len(test) - len(anomalous)

        def labels(window):
            return np.concatenate([window_labels(t.t, None if i < n_nom else t.onset, window)
                                   for i, t in enumerate(test)])

        def auc(key, window, keep=None):
            s, y, m = np.concatenate(scores[key]), labels(window), mv
            if keep is not None:
                s, y, m = s[keep], y[keep], m[keep]
            return mean_movement_auc(s, y, m)
        # -- Table 4
        rows, best, best_mean = [], None, -np.inf
        for name, norms, _ in variants:
            vals = [auc((name, norms, d), self.window)[0] for d in self.detectors]
            mean = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
            tag = "norms" if norms else "no_norms"
            key = name.replace("+", "_")  # MLflow's names take no "+"
            for d, v in zip(self.detectors, vals):
                metrics[f"table4/{key}/{tag}/{d}"] = v
            metrics[f"table4/{key}/{tag}/mean"] = mean
            rows.append([name, "yes" if norms else "no", *vals, mean])
            if np.isfinite(mean) and mean > best_mean:
                best, best_mean = (name, norms), mean
        ctx.tracker.log_table(["modalities", "norms", *self.detectors, "mean"], rows, "results/table4.csv")
        if best is None:
            raise ConfigError("kitting_paper: no AUC could be computed (no movement holds both classes)")
        metrics["best/mean_auc"] = best_mean
        # -- Table 5: the best combination's windows
        rows = []
        for w in self.windows:
            vals = [auc((*best, d), w)[0] for d in self.detectors]
            for d, v in zip(self.detectors, vals):
                metrics[f"table5/{w[0]:g}_{w[1]:g}/{d}"] = v
            rows.append([f"[{w[0]:g}, {w[1]:g}]", *vals])
        ctx.tracker.log_table(["window_s", *self.detectors], rows, "results/table5.csv")
        # -- per anomaly type
        sizes = [len(t) for t in test]
        rows = []
        for kind in sorted({t.label for t in anomalous}):
            keep = np.concatenate([np.full(n, i < n_nom or test[i].label == kind) for i, n in enumerate(sizes)])
            vals = [auc((*best, d), self.window, keep)[0] for d in self.detectors]
            for d, v in zip(self.detectors, vals):
                metrics[f"types/{kind}/{d}"] = v
            rows.append([kind, sum(t.label == kind for t in anomalous), *vals])
        ctx.tracker.log_table(["anomaly", "trials", *self.detectors], rows, "results/types.csv")
        ctx.tracker.log_table(["what", "why"], left or [["-", "nothing left out"]], "results/left_out.csv")
        ctx.tracker.log_text(f"{best[0]} {'with' if best[1] else 'without'} norms, mean AUC {best_mean:.3f}\n",
                             "results/best.txt")
        self._best = best
        if self.figures and ctx.figures:
            self._roc_figure(ctx, best, scores, labels(self.window), mv)
        return metrics

    def _roc_figure(self, ctx, best, scores, y, mv) -> None:
        import matplotlib.pyplot as plt
        from sklearn.metrics import roc_curve

        from framework.plotting import lines_figure

        panels = {}
        for m in np.unique(mv):
            sel = mv == m
            if not (y[sel].any() and (~y[sel]).any()):
                continue
            series = {}
            for d in self.detectors:
                s = np.concatenate(scores[(*best, d)])[sel]
                fpr, tpr, _ = roc_curve(y[sel], s)
                series[d] = (fpr, tpr)
            panels[f"movement {int(m)}" if m else "all samples"] = {
                "series": series, "xlabel": "false positive rate", "ylabel": "true positive rate"}
        if panels:
            fig = lines_figure(panels, f"ROC per movement of the test samples ({int(len(y))}), modalities {best[0]} "
                                       f"{'with' if best[1] else 'without'} norms", legend="figure")
            ctx.tracker.log_figure(fig, "figures/roc.png")
            plt.close(fig)

    def summary(self, metrics: dict[str, float]) -> str:
        lines = ["kitting comparison: mean AUC across movements (Table 4)"]
        for k in sorted(metrics):
            if k.startswith("table4/") and k.endswith("/mean"):
                lines.append(f"  {k[7:-5]:24s} {metrics[k]:.3f}")
        if hasattr(self, "_best"):
            b = self._best
            lines.append(f"best: {b[0]} {'with' if b[1] else 'without'} norms, mean AUC {metrics['best/mean_auc']:.3f}")
            for k in sorted(metrics):
                if k.startswith(f"table4/{b[0].replace('+', '_')}/{'norms' if b[1] else 'no_norms'}/") \
                        and not k.endswith("/mean"):
                    lines.append(f"  {k.rsplit('/', 1)[1]:12s} {metrics[k]:.3f}")
        return "\n".join(lines)
