"""Cost of Baxter's tactile model per pad-sample: ``Baxter.tactile`` (the taxels of
every sample plus the noise) on 3000 samples of each kind of contact an engine reports on
a pad (nothing; one point; two points, a line along the finger; three and four corners
of a face covering the pad), in CPU microseconds per call (``time.process_time``).
Prints figures; asserts nothing.
Run:
    python benchmarks/bench_tactile.py
The machine's load average is printed too: shared cores slow every figure alike.
"""
import os
import time

import numpy as np

from plugins.robots.baxter import Baxter

N = 3000


def cases(sx: float, sy: float) -> dict:
    corners = np.array([[-sx / 2, -sy / 2, 0.0], [sx / 2, -sy / 2, 0.0], [sx / 2, sy / 2, 0.0], [-sx / 2, sy / 2, 0.0]])
    return {
        "nothing": (np.zeros((0, 3)), np.zeros(0)),
        "1 point": (np.array([[0.001, 0.002, 0.0]]), np.array([20.0])),
        "2 points (line)": (np.array([[0.0005, -0.012, 0.0], [0.0008, 0.015, 0.0]]), np.array([15.0, 5.0])),
        "3 corners": (corners[:3] * 1.001, np.array([12.0, 4.0, 4.0])),
        "4 corners": (corners * 1.001, np.array([12.0, 7.0, 0.0, 1.0])),
    }


def main():
    robot = Baxter()
    rng = np.random.default_rng(0)
    jitter = np.random.default_rng(1).normal(0.0, 2e-5, (N, 4, 3))  # each sample a little different
    for name, (pts, f) in cases(*robot.pad_size).items():
        contacts = [(pts + jitter[i, :len(pts)], f) for i in range(N)]
        robot.tactile(contacts[:10], rng)  # warm-up
        t0 = time.process_time()
        robot.tactile(contacts, rng)
        print(f"{name:16s} {(time.process_time() - t0) / N * 1e6:7.1f} us per pad-sample")
    print("load average", " ".join(f"{x:.2f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()
