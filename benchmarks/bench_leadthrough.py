"""Data generation rate of the lead-through task (Softbot paper): samples per CPU second
(one process, ``time.process_time``) of 60 s trials at 25 Hz on pybullet, scene, IK
plan and sensor models included, after one short warm-up trial (numba's cached
kernels load once per process), and the CPU time the paper's 747,000 samples would
take at that rate. Prints figures; asserts nothing. Run:
    python benchmarks/bench_leadthrough.py [robot [backend [trials]]]
The machine's load average is printed too: shared cores slow every figure alike.
"""
import os
import sys
import time

from framework import registry
from plugins.tasks.leadthrough import LeadThroughTask

PAPER_SAMPLES = 747_000  # Softbot paper's data set


def main():
    robot_name = sys.argv[1] if len(sys.argv) > 1 else "tx90"
    backend_name = sys.argv[2] if len(sys.argv) > 2 else "pybullet"
    n = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    robot, backend = registry.get("robot", robot_name)(), registry.get("backend", backend_name)()
    LeadThroughTask(duration=2.0).run(robot, backend, "success", 999)  # warm-up
    task = LeadThroughTask()  # 60 s trials at 25 Hz
    samples, cpu, wall = 0, 0.0, 0.0
    for seed in range(n):
        c0, w0 = time.process_time(), time.perf_counter()
        tr = task.run(robot, backend, "success", seed)
        cpu += time.process_time() - c0
        wall += time.perf_counter() - w0
        samples += len(tr)
    rate = samples / cpu
    print(f"leadthrough {robot_name}/{backend_name}: {n} trials x {task.duration:g} s, {samples} samples, "
          f"{cpu:.1f} s CPU ({wall:.1f} s wall): {rate:.0f} samples per CPU second, "
          f"{rate / task.sample_rate:.1f}x real time")
    print(f"the paper's {PAPER_SAMPLES} samples: {PAPER_SAMPLES / rate / 60:.0f} CPU minutes in one process "
          f"({PAPER_SAMPLES / task.sample_rate / task.duration:.0f} trials of {task.duration:g} s)")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
