"""Data generation rate of the kitting task (Baxter, pybullet): samples per CPU second
(one process, ``time.process_time``) of default trials at 500 Hz, one per outcome and
seed, scene, DMPs and sensor models included, after one warm-up trial (numba's cached
kernels load once per process), and the CPU time of the paper's protocol counts (18
nominal and 180 anomalous executions) at that rate. Prints figures; asserts nothing. Run:
    python benchmarks/bench_kitting.py [seeds per outcome]
The machine's load average is printed too: shared cores slow every figure alike.
"""
import os
import sys
import time

from framework import registry
from plugins.tasks.kitting import KittingTask

PAPER_TRIALS = 18 + 180  # the paper's nominal and anomalous executions


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1
    robot, backend = registry.get("robot", "baxter")(), registry.get("backend", "pybullet")()
    task = KittingTask()
    task.run(robot, backend, "success", 999)  # warm-up
    samples, cpu, wall, trials, sim_time = 0, 0.0, 0.0, 0, 0.0
    for outcome in task.outcomes:
        for seed in range(n):
            c0, w0 = time.process_time(), time.perf_counter()
            tr = task.run(robot, backend, outcome, seed)
            cpu += time.process_time() - c0
            wall += time.perf_counter() - w0
            samples += len(tr.t)
            sim_time += float(tr.t[-1])
            trials += 1
    print(f"kitting on baxter/pybullet: {trials} trials, {sim_time / trials:.1f} s simulated each, "
          f"{samples} samples at 500 Hz")
    print(f"  {samples / cpu:.0f} samples per CPU second ({cpu / trials:.2f} CPU s a trial; wall {wall / trials:.2f} s)")
    print(f"  the paper's {PAPER_TRIALS} executions: about {PAPER_TRIALS * cpu / trials / 60:.1f} CPU minutes")
    print(f"  load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
