"""Window scoring cost of the kitting comparison's six detectors (ae, slstm, lstm_ed,
lstm_vae, dagmm, lstm_dagmm) at the kitting default: the feature kitting_multimodal with
every modality and the norms (18 columns), windows of 10 grid samples, default
parameters, fitted on made-up 18-column sequences (12 trials of 4 s at 100 Hz).

Per detector: the batch path (``_score_list`` over M windows, what ``score`` and the fits
run: CPU µs per window), the monitor's path (one window per ``_score_windows`` call: CPU µs
per call), and whether the two give the same scores bit for bit. ``--compile``: the first
scoring call of each detector in a fresh process, with an empty numba cache (compiling)
and again with the cache it wrote (loading the cached build).

Measured on the shared 2-core machine (load 7-12: CPU times inflated and noisy; two runs
each, medians of 5 repeats, M = 2000), CPU µs per window, numpy one window per call (the
code before) -> the compiled batch kernels (plugins/detectors/window_kernels.py):

    detector     batch path          monitor path (one window per call)
    ae            31-35  ->   4       33-39  ->  10-14
    slstm        283-343 ->  24-33   270-557 ->  34-54
    lstm_ed      388-418 ->  30-33   324-463 ->  40-44
    lstm_vae     247-362 ->  76-106  237-393 ->  86-135
    dagmm         84-106 ->   4      116-147 ->  14
    lstm_dagmm   364-412 ->  29-41   410-470 ->  40-63

(a call costs ~5-8 µs of argument conversion and numba dispatch besides the window's
arithmetic). ``--compile``: 11.3 s CPU to compile the six detectors' kernels with an empty
cache, 0.75 s CPU to load them from it (0.7 s of it the first load, numba's compiler).
Run: python benchmarks/bench_window_scoring.py [--only ae,dagmm] [--windows M] [--compile]
"""
import argparse
import os
import pickle
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch

from framework.interfaces import FeatureSeq
from plugins.detectors.ae import AEDetector
from plugins.detectors.dagmm import DAGMMDetector
from plugins.detectors.lstm_dagmm import LSTMDAGMMDetector
from plugins.detectors.lstm_ed import LSTMEDDetector
from plugins.detectors.lstm_vae import LSTMVAEDetector
from plugins.detectors.slstm import SLSTMDetector
from plugins.features.kitting_multimodal import KittingMultimodal

DETECTORS = {"ae": AEDetector, "slstm": SLSTMDetector, "lstm_ed": LSTMEDDetector, "lstm_vae": LSTMVAEDetector,
             "dagmm": DAGMMDetector, "lstm_dagmm": LSTMDAGMMDetector}


def sequences(columns, n, seed, length=4.0, rate=100.0):
    """Smooth made-up sequences: per column a random sine mixture plus noise."""
    rng = np.random.default_rng(seed)
    k = len(columns)
    out = []
    for _ in range(n):
        t = np.arange(0.0, length * rng.uniform(0.9, 1.1), 1.0 / rate)
        ph = t[:, None] / t[-1]
        freq, amp, shift = rng.uniform(0.5, 2.0, k), rng.uniform(0.5, 2.0, k), rng.uniform(0, 2 * np.pi, k)
        values = amp * np.sin(2 * np.pi * freq * ph + shift) + rng.normal(0, 0.05, (len(t), k))
        out.append(FeatureSeq(t, values, columns, label="success"))
    return out


def _median_time(fn, repeats):
    """Median CPU seconds of fn() (CPU, not wall time: the machine is shared)."""
    times = []
    for _ in range(repeats):
        a = time.process_time()
        fn()
        times.append(time.process_time() - a)
    return float(np.median(times))


def _first_calls(path):
    """In a child process: the first scoring call of each pickled fitted detector."""
    dets = pickle.load(open(path, "rb"))
    cpu = 0.0
    for d in dets:
        W = np.zeros((3, d.window, len(d.columns_)))
        a, c = time.perf_counter(), time.process_time()
        d._score_windows(W)
        cpu += time.process_time() - c
        print(f"  {type(d).__name__:<18} first call {time.perf_counter() - a:6.3f} s wall, "
              f"{time.process_time() - c:6.3f} s CPU")
    print(f"  all six: {cpu:.2f} s CPU (the first also loads numba's compiler)")


def compile_times(names, columns):
    train = sequences(columns, 4, seed=1)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "detectors.pkl")
        pickle.dump([DETECTORS[n](epochs=1).fit(train) for n in names], open(path, "wb"))
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba"))
        for what in ("empty numba cache (compiles)", "the cache the first process wrote (loads)"):
            print(f"fresh process, {what}:")
            sys.stdout.flush()
            subprocess.run([sys.executable, __file__, "--first-calls", path], env=env, check=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default=",".join(DETECTORS), help="comma-separated detector names")
    ap.add_argument("--windows", type=int, default=2000, help="windows M of the batch path")
    ap.add_argument("--single", type=int, default=300, help="windows scored one per call")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--compile", action="store_true", help="time numba's compile and its cached load instead")
    ap.add_argument("--first-calls", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.first_calls:
        return _first_calls(args.first_calls)
    torch.set_num_threads(1)
    columns = KittingMultimodal().columns
    if args.compile:
        return compile_times(args.only.split(","), columns)
    train = sequences(columns, 12, seed=1)
    W = np.random.default_rng(0).normal(size=(args.windows, 10, len(columns)))
    print(f"{len(columns)} columns ({', '.join(columns)}), window 10, M = {args.windows}")
    print(f"{'detector':<11} {'fit s':>6} {'batch us/window':>16} {'single us/call':>15}  batch == single")
    for name in args.only.split(","):
        det = DETECTORS[name]()
        a = time.perf_counter()
        det.fit(train)
        fit_s = time.perf_counter() - a
        batch = _median_time(lambda: det._score_list(W), args.repeats) / len(W) * 1e6
        n = min(args.single, len(W))
        single = _median_time(lambda: [det._score_windows(W[i:i + 1].copy()) for i in range(n)], args.repeats) / n * 1e6
        same = np.array_equal(det._score_list(W[:n]), np.concatenate([det._score_windows(W[i:i + 1].copy())
                                                                       for i in range(n)]))
        print(f"{name:<11} {fit_s:6.2f} {batch:16.1f} {single:15.1f}  {same}")


if __name__ == "__main__":
    main()
