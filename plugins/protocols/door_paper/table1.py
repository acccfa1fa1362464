"""Table 1 of the door haptics paper, on simulated openings that lock or collide: time
from onset to detection and excess force at detection (force at the alarm minus force at
onset, N). Each opening is monitored with the online (eq. 14) estimate, the force
averaged causally over ``smoothing_s`` (the thresholds are learnt on bin means), and
each detector runs, per operation, at the lowest n, c or r of its sweep at which at most
``table1_false_alarms`` of the collision-free openings, monitored the same way, raise an
alarm. (At the configured n, chosen on the per-angle false-positive rate of Fig. 11,
most collision-free openings alarm somewhere: the force sample by sample, above all the
break-away peak before the first degree, exceeds curves learnt on bin means.)
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from collections import defaultdict

import numpy as np

from framework import evaluation
from framework.params import clone
from plugins.protocols.door_paper.excess_force import sweep


def detection(t, force, score, onset: float) -> dict:
    """Table 1 for one anomalous opening: the first alarm (score > 0); an alarm before
    ``onset`` is a false alarm (``early``; framework.evaluation.alarm_timing, the rule of
    every protocol). Latency s from onset; excess force = force at the alarm
    minus force at onset (N), the force the anomaly added before it was caught."""
    t, force, alarm = np.asarray(t), np.asarray(force), np.asarray(score).ravel() > 0
    latency, early = evaluation.alarm_timing(evaluation.first_alarm(t, alarm), onset)
    if latency is None:  # an alarm before onset (early), or none at all
        return {"detected": False, "early": early, "latency": math.nan, "excess": math.nan}
    i = int(np.argmax(alarm))
    f_onset = float(np.interp(onset, t, force))
    return {"detected": True, "early": False, "latency": latency, "excess": float(force[i] - f_onset)}


def causal_mean(t, x, window_s: float) -> np.ndarray:
    """Mean of ``x`` over the last ``window_s`` seconds up to each sample (causal)."""
    if window_s <= 0:
        return np.asarray(x, float)
    c = np.concatenate([[0.0], np.cumsum(x)])
    start = np.searchsorted(t, np.asarray(t) - window_s, side="right")
    idx = np.arange(1, len(x) + 1)
    return (c[idx] - c[start]) / (idx - start)


def smoothed(seq, window_s: float):
    """The (angle, force) FeatureSeq with its force averaged causally over ``window_s``
    s (Table 1: thresholds are learnt on bin means), everything else, meta included, kept."""
    force = causal_mean(seq.t, seq.values[:, 1], window_s)
    # by keyword: FeatureSeq's fourth field is `quaternions`; label/onset/meta passed by
    # position had dropped the meta, and with it the trial's class and earlier openings
    return dataclasses.replace(seq, values=np.column_stack([seq.values[:, 0], force]))


def monitored(job):
    """Table 1's view of one opening: the online sequence (angle, force), the force
    averaged causally, the operator and operation in its meta."""
    online, trial, op, robot, smoothing_s = job
    seq = online.sequence(trial)
    seq.meta.setdefault("operator", robot)
    seq.meta["operation"] = seq.meta.get("operation") or op
    return smoothed(seq, smoothing_s)


def table1(ctx, paper, anomalous, nominal, vecs, feature, detectors, tracker) -> tuple[dict[str, float], list[str]]:
    """Table 1 for the ``anomalous`` openings ((trial, operation, robot) each) against the
    collision-free ``nominal`` ones, with the ``detectors`` (DETECTORS -> built; door_prob
    fitted) at their operating points; logs ``results/table1_detection.csv``. Returns the
    metrics and the table's lines."""
    # a monitor cannot fit the circle after the fact: the openings are monitored with
    # the online (eq. 14) estimate whatever the feature's setting
    online = clone(feature, online=True)
    ok = [(tr, op, robot) for tr, op, robot in nominal if tr.label.startswith("success")]
    seqs = ctx.map(monitored, [(online, tr, op, robot, paper.smoothing_s) for tr, op, robot in ok + anomalous],
                   desc="Table 1: online estimates")
    nominal_seqs, anomalous_seqs = seqs[:len(ok)], seqs[len(ok):]

    # operating points, per operation: each detector at the lowest value of its sweep at
    # which at most `table1_false_alarms` of the collision-free openings, monitored as
    # the anomalous ones are, raise an alarm (a robot must still open normal doors).
    # door_prob's first-operation curve leaves the opening's own mechanism out, its
    # n-th uses earlier openings only, so no opening is judged by a curve it shaped
    base = {name: det if name == "door_prob" else clone(det).fit(vecs) for name, det in detectors.items()}
    sweeps = {"door_prob": paper.n_sigma_sweep, "const_threshold": paper.c_sweep, "ratio_threshold": paper.r_sweep}
    critical = {name: defaultdict(list) for name in base}
    for (tr, op, robot), seq in zip(ok, nominal_seqs):
        for name, det in base.items():
            critical[name][2 if op >= 2 else 1].append(det.critical_value(seq))
    at_point = {1: {}, 2: {}}
    operating_points = {}
    for name, det in base.items():
        grid = sweep(sweeps[name])
        for op in (1, 2):
            crit = np.asarray(critical[name][op] or critical[name][1], float)
            rates = np.array([(crit > v).mean() for v in grid]) if len(crit) else np.zeros(len(grid))
            hit = np.flatnonzero(rates <= paper.table1_false_alarms + 1e-12)
            i = int(hit[0]) if len(hit) else len(grid) - 1
            value = float(grid[i])
            operating_points[(name, op)] = (value, float(rates[i]), len(crit), bool(len(hit)))
            at_point[op][name] = clone(det, **{det.parameter: value}).fit(vecs)
    results = defaultdict(list)
    for (trial, op, robot), seq in zip(anomalous, anomalous_seqs):
        force = seq.values[:, 1]
        for name, det in at_point[2 if op >= 2 else 1].items():
            r = detection(seq.t, force, det.score(seq), trial.onset if trial.onset is not None else -math.inf)
            results[(name, trial.label, op)].append(r)
    out, lines = {}, ["detector,anomaly,operation,n,detected,false_alarms,latency_median_s,excess_median_N"]
    for (name, label, op), rs in sorted(results.items()):
        lat = [r["latency"] for r in rs if r["detected"]]
        exc = [r["excess"] for r in rs if r["detected"]]
        row = dict(n=len(rs), detected=sum(r["detected"] for r in rs), early=sum(r["early"] for r in rs),
                   lat=float(np.median(lat)) if lat else math.nan, exc=float(np.median(exc)) if exc else math.nan)
        lines.append(f"{name},{label},{op},{row['n']},{row['detected']},{row['early']},{row['lat']:.3f},{row['exc']:.2f}")
        out[f"table1_{name}_{label}_op{op}_latency_s"] = row["lat"]
        out[f"table1_{name}_{label}_op{op}_excess_N"] = row["exc"]
        out[f"table1_{name}_{label}_op{op}_detected"] = row["detected"] / row["n"]
        out[f"table1_{name}_{label}_op{op}_false_alarms"] = row["early"] / row["n"]
    for (name, op), (value, rate, n, met) in sorted(operating_points.items()):
        par = base[name].parameter
        out[f"table1_{name}_op{op}_operating_point"] = value
        if n:  # a rate over no collision-free opening is undefined, not 0
            out[f"table1_{name}_op{op}_nominal_false_alarms"] = rate
        else:
            warnings.warn(f"door_paper Table 1: no collision-free opening to set {name}'s operating point at "
                          f"operation {op}: its false-alarm rate is undefined and not logged", stacklevel=2)
        lines.append(f"# {name} op{op} at {par} = {value:g}: {round(rate * n)}/{n} collision-free openings alarm"
                     + ("" if met else f" (the sweep's end; none of its values keeps to "
                                       f"{100 * paper.table1_false_alarms:g} %)"))
    if tracker is not None:
        tracker.log_text("\n".join(lines) + "\n", "results/table1_detection.csv")
    return out, lines
