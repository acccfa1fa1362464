"""The CITR feature's streaming cost per sample (``CITRStream.update``: one sample's
pose_B_E and wrench_B in, its 10 invariant values out), median and p99, at 1 kHz on
made-up trials (framework.testing.synthetic_trials' arc, resampled to 1 kHz), for the
vectors v, w, f, t with and without smoothing and for f, t alone; and the batch
transform's cost per sample for comparison.

Target (issue 13): median <= 5 us per sample.
Run: python benchmarks/bench_citr.py [--samples N]
"""
import argparse
import gc
import time

import numpy as np

from framework.testing import synthetic_trials
from plugins.features.citr import CITR


def _stream_times(feature, trial, samples):
    stream = feature.stream(trial)
    pose, wrench = np.array(trial["pose_B_E"]), np.array(trial["wrench_B"])
    n = len(trial.t)
    t = np.asarray(trial.t, float)
    for i in range(min(n, 100)):  # compile / load the compiled step first
        stream.update(t[i], pose[i], wrench[i])
    stream.reset()
    times = np.empty(samples)
    clock = time.perf_counter_ns
    gc.disable()
    for k in range(samples):
        i = k % n
        if i == 0 and k:
            stream.reset()
        p, w, ti = pose[i], wrench[i], t[i]
        a = clock()
        stream.update(ti, p, w)
        times[k] = clock() - a
    gc.enable()
    return times / 1000.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=100_000)
    args = ap.parse_args()
    trials = synthetic_trials(4, seed=1, rate=1000.0)
    print(f"CITRStream.update, {args.samples} samples at 1 kHz (target: median <= 5 us)")
    for label, params in (("v, w, f, t", {}), ("v, w, f, t, smoothing 10 ms", {"smoothing": 0.01}),
                          ("f, t (wrench only)", {"vectors": ["f", "t"]})):
        feat = CITR(**params).fit(trials)
        us = _stream_times(feat, trials[0], args.samples)
        print(f"  {label:<30} {len(feat.columns_):>2} values   median {np.median(us):.2f} us   "
              f"p99 {np.percentile(us, 99):.2f} us   max {us.max():.1f} us")
    feat = CITR().fit(trials)
    feat.transform(trials[0])
    a = time.perf_counter()
    for tr in trials:
        feat.transform(tr)
    n = sum(len(tr.t) for tr in trials)
    print(f"  batch transform: {1e6 * (time.perf_counter() - a) / n:.3f} us per sample")


if __name__ == "__main__":
    main()
