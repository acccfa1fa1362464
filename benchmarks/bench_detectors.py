"""Fit time and streaming update time of every detector (TPEM and the window baselines,
the kitting comparison's ae, slstm, lstm_ed, dagmm and lstm_dagmm included),
with default parameters, on toy skill-frame sequences at 1 kHz.

Fit: 20 successful 5-s trials (the supervised svm also gets 20 failed ones). Streaming:
Monitor.update per sample over 4 successful and 4 failed 5-s trials, median and p99 (the
baselines rescore a window every 50 ms, i.e. on 2 % of the samples, so their p99 is the
cost of one window). Target: p99 <= 1 ms, so each fits a 1 kHz control loop.
The kitting comparison's six score a window through compiled kernels
(plugins/detectors/window_kernels.py); measured on the shared 2-core machine (load 8-12,
two runs each), p99 µs numpy one window per call -> compiled: ae 65-95 -> 32-112, slstm
349-388 -> 59-110, lstm_ed 605-643 -> 66-98, lstm_vae 250-404 -> 122-222, dagmm 129-156
-> 60-61, lstm_dagmm 356-495 -> 67-97; the median, a sample that rescores nothing, 5 µs
before and after.
Run: python benchmarks/bench_detectors.py [--only svm,hmm] [--samples N]
"""
import argparse
import gc
import time

import numpy as np
import torch

from framework.testing import synthetic_sequences
from plugins.detectors.ae import AEDetector
from plugins.detectors.dagmm import DAGMMDetector
from plugins.detectors.hmm import HMMDetector
from plugins.detectors.lstm_dagmm import LSTMDAGMMDetector
from plugins.detectors.lstm_ed import LSTMEDDetector
from plugins.detectors.lstm_vae import LSTMVAEDetector
from plugins.detectors.ocsvm import OCSVMDetector
from plugins.detectors.omnianomaly import OmniAnomalyDetector
from plugins.detectors.slstm import SLSTMDetector
from plugins.detectors.svm import SVMDetector
from plugins.detectors.tpem import TPEM

DETECTORS = {"tpem": TPEM, "svm": SVMDetector, "ocsvm": OCSVMDetector, "hmm": HMMDetector,
             "lstm_vae": LSTMVAEDetector, "omnianomaly": OmniAnomalyDetector}
DETECTORS.update(ae=AEDetector, slstm=SLSTMDetector, lstm_ed=LSTMEDDetector, dagmm=DAGMMDetector,
                 lstm_dagmm=LSTMDAGMMDetector)  # the kitting comparison


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default=",".join(DETECTORS), help="comma-separated detector names")
    ap.add_argument("--samples", type=int, default=40_000, help="streamed samples per detector")
    args = ap.parse_args()
    torch.set_num_threads(1)
    train = synthetic_sequences(20, seed=1, length=5.0, period=0.001)
    failed = synthetic_sequences(20, seed=4, anomaly=True, length=5.0, period=0.001)
    test = (synthetic_sequences(4, seed=2, length=5.0, period=0.001)
            + synthetic_sequences(4, seed=3, anomaly=True, length=5.0, period=0.001))
    rows = [(float(t), x) for s in test for t, x in zip(s.t, s.values)]
    starts = np.cumsum([0] + [len(s) for s in test])
    print(f"{'detector':<12} {'fit s':>7} {'median us':>10} {'p99 us':>9} {'max us':>9}  "
          f"alarms nominal/failed   (20 train trials, 5 s at 1 kHz; target p99 <= 1000 us)")
    for name in args.only.split(","):
        det = DETECTORS[name]()
        fit_x = train + failed if det.supervised else train
        labels = [s.label for s in fit_x] if det.supervised else None
        a = time.perf_counter()
        det.fit(fit_x, labels)
        fit_s = time.perf_counter() - a

        times = np.empty(args.samples)
        mon = det.monitor()
        clock = time.perf_counter_ns
        gc.disable()
        for i in range(args.samples):
            j = i % len(rows)
            if j in starts:
                mon.reset()
            t, x = rows[j]
            a = clock()
            mon.update(t, x)
            times[i] = clock() - a
        gc.enable()
        us = times / 1000
        alarms = [bool(det.alarm(s).any()) for s in test]
        print(f"{name:<12} {fit_s:7.2f} {np.median(us):10.1f} {np.percentile(us, 99):9.1f} {us.max():9.1f}  "
              f"{sum(alarms[:4])}/4 and {sum(alarms[4:])}/4")


if __name__ == "__main__":
    main()
