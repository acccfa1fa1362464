"""Training time of the Softbot networks and their online per-sample cost.

Data: the synthetic lead-through trials of the tests (tests/softbot_synthetic.py, a toy
arm, not physics; until task=leadthrough gives simulated trials), 500 samples each at
25 Hz, through feature=softbot_window (440 inputs). Training: ``--arch`` (MLP5L) on
``--samples`` rows (60,000) with the paper's schedule (SGD momentum 0.9, 0.1/0.01/0.001
for ``--epochs`` (40) epochs each, batch 512), one torch thread; the errors of Table I on
held-out synthetic trials are printed for orientation (toy data: not the paper's figure).
Online: per sample the raw row (raw_row), the window stream's update, both nets and the
vote (ClassifierMonitor.classify with vote (5, 3)), median and p99 over ``--online``
(1000) samples. Target: well under 2 ms median (the issue), 40 ms at 25 Hz.
Run: python benchmarks/bench_softbot.py [--samples 60000] [--epochs 40] [--arch MLP5L]
"""
import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from softbot_synthetic import RATE, lead_trial  # noqa: E402

from plugins.detectors.softbot import Softbot, table_errors  # noqa: E402
from plugins.features.softbot_window import SoftbotWindow, raw_row  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=60_000)
    ap.add_argument("--epochs", type=int, default=40, help="epochs per learning rate (3 rates)")
    ap.add_argument("--arch", default="MLP5L")
    ap.add_argument("--online", type=int, default=1000)
    args = ap.parse_args()
    torch.set_num_threads(1)
    feat = SoftbotWindow()
    n_trials = max(1, args.samples // 500)
    train = [feat.transform(lead_trial(s, n=500)) for s in range(n_trials)]
    test_trials = [lead_trial(10_000 + s, n=500) for s in range(10)]
    test = [feat.transform(tr) for tr in test_trials]
    rows = sum(len(s) for s in train)
    t0 = time.perf_counter()
    model = Softbot(arch=args.arch, epochs=args.epochs, vote=(5, 3)).fit(train)
    fit_s = time.perf_counter() - t0
    print(f"{args.arch}: trained on {rows} rows x {train[0].values.shape[1]} inputs, {3 * args.epochs} epochs "
          f"(both nets): {fit_s:.1f} s")
    y = np.concatenate([s.sample_labels for s in test])
    p = np.concatenate([model._decide_rows(s.t, s.values) for s in test])  # before the vote
    d = np.concatenate([model.directions(s) for s in test])
    err = table_errors(y, p, d)
    print("  toy held-out errors (no heuristics): " + ", ".join(f"{k} {v:.3f}" for k, v in err.items()))
    print(f"  last validation accuracy: force {model.history_['force']['validation'][-1]:.3f}, "
          f"direction {model.history_['direction']['validation'][-1]:.3f}")

    # online: raw row + window stream + both nets + vote, one sample at a time
    stream, mon = feat.stream(RATE), model.monitor()
    costs, parts = [], {"raw_row": [], "stream": [], "nets+vote": []}
    done = 0
    for tr in test_trials:
        stream.reset()
        mon.reset()
        speed = np.linalg.norm(tr["twist_B"][:, :3], axis=1)
        for i in range(len(tr)):
            a = time.perf_counter()
            r = raw_row(tr["tau"][i], tr["q"][i], tr["pose_B_E"][i], tr["settled"][i], speed[i])
            b = time.perf_counter()
            x = stream.update(tr.t[i], r)
            c = time.perf_counter()
            mon.classify(tr.t[i], x)
            e = time.perf_counter()
            costs.append(e - a)
            parts["raw_row"].append(b - a)
            parts["stream"].append(c - b)
            parts["nets+vote"].append(e - c)
            done += 1
            if done >= args.online:
                break
        if done >= args.online:
            break
    ms = np.array(costs) * 1e3
    print(f"online per sample over {len(ms)} samples: median {np.median(ms):.3f} ms, p99 {np.percentile(ms, 99):.3f} ms"
          + "".join(f"; {k} median {np.median(v) * 1e3:.3f} ms" for k, v in parts.items()))


if __name__ == "__main__":
    main()
