"""Beyond one machine: trial generation throughput on each executor, and a sweep's wall
time with Hydra's basic (sequential) and joblib launchers.

1. Throughput: ``framework.cache.generate_jobs`` (the path every protocol's trials take)
   simulates ``--trials`` default peg trials (no cache) with the local executor
   with 1 and 2 workers and with Ray on a local instance of 2 CPUs. Each executor runs
   twice with fresh seeds: the first call includes starting its processes (a local pool
   starts its processes at its first call and keeps them, as Ray keeps its workers), the
   second is reported as steady.
   Besides wall time it prints the CPU seconds spent inside the trial calls (measured in
   whichever process ran them) and in the driver, so a figure taken on a machine shared
   with other work can be read against the CPU the work actually got.
2. Sweep: ``python -m framework -m experiment=smoke workers=1`` over 16 values with
   ``hydra/launcher=basic`` and ``hydra/launcher=joblib hydra.launcher.n_jobs=2``: wall and
   CPU time (children) of the whole command; once over ``seed`` (every job simulates its
   9 trials: the launcher's gain) and once over ``detector.k`` on trials cached beforehand
   (each job is about a second of work: the launcher's overhead).

Targets (issue 20): 2 workers >= 1.8x one; Ray's overhead <= 15 % against local
processes. Ray and the joblib launcher come with ``pip install -e ".[cluster]"``; a
part whose package is missing is skipped with a line saying so.

Run: python benchmarks/bench_scale.py [--trials 16] [--jobs 16] [--skip-sweep] [--skip-throughput]
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import resource
import subprocess
import sys
import tempfile
import time

TASK: dict = {}  # the default peg task (4.7 s of skill at 1 kHz)



def _installed(module: str) -> bool:
    """Whether ``module`` can be imported (False where its parent package is missing too)."""
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def timed_simulate(task, robot, backend, spec):
    """One trial and the CPU seconds of this call in the process that ran it."""
    from framework.cache import _simulate

    c0 = time.process_time()
    trial = _simulate(task, robot, backend, spec)
    return trial, time.process_time() - c0


def _jobs(n: int, base_seed: int):
    from framework.cache import TrialSpec, trial_seed
    from framework.experiment import construct, sim_config

    task = construct("task", "peg", TASK)
    robot = construct("robot", "franka", {})
    backend = construct("backend", "pybullet", {})
    config = sim_config(task, robot, backend)
    outcomes = ["success", "no_peg"]
    specs = [TrialSpec(outcomes[i % 2], trial_seed(base_seed, "bench", outcomes[i % 2], i), "bench") for i in range(n)]
    return [(task, robot, backend, s, config) for s in specs]


def _throughput(executor, n: int, base_seed: int):
    """(wall s, CPU s in the trial calls, driver CPU s, trials) of one generate_jobs-like pass:
    the same call list and executor.run as generate_jobs, with the per-call CPU returned."""
    jobs = _jobs(n, base_seed)
    calls = [(timed_simulate, *job[:4]) for job in jobs]
    cpu = []
    d0, w0 = time.process_time(), time.perf_counter()
    executor.run(calls, lambda i, r: cpu.append(r[1]))
    return time.perf_counter() - w0, sum(cpu), time.process_time() - d0, len(cpu)


def throughput(n: int) -> None:
    from framework.executors import LocalExecutor, RayExecutor

    rows = []
    for label, make in (("local, 1 worker", lambda: LocalExecutor(1)), ("local, 2 workers", lambda: LocalExecutor(2)),
                        ("ray, 2 CPUs (local instance)", lambda: RayExecutor(2))):
        if label.startswith("ray") and importlib.util.find_spec("ray") is None:
            print(f"{label}: skipped (Ray is not installed: pip install -e '.[cluster]')")
            continue
        ex = make()
        try:
            t0 = time.perf_counter()
            if isinstance(ex, RayExecutor):
                ex._ray()  # the instance's start, reported on its own
            start = time.perf_counter() - t0
            first = _throughput(ex, n, 100)
            steady = _throughput(ex, n, 200)
        finally:
            ex.close()
        rows.append((label, start, first, steady))
    print(f"\ntrial throughput, {n} peg trials (Franka, pybullet, phases {TASK}), no cache:")
    print(f"  {'executor':<30} {'start s':>7} {'1st wall s':>10} {'wall s':>7} {'trials/s':>8} "
          f"{'trial CPU s':>11} {'driver CPU s':>12}")
    for label, start, first, (wall, cpu, driver, k) in rows:
        print(f"  {label:<30} {start:7.1f} {first[0]:10.1f} {wall:7.1f} {k / wall:8.2f} {cpu:11.1f} {driver:12.1f}")
    by = {row[0]: row[3][0] for row in rows}  # steady wall s
    one, two = by.get("local, 1 worker"), by.get("local, 2 workers")
    if one and two:
        print(f"  2 local workers vs 1: {one / two:.2f}x (target >= 1.8x)")
        cpu = {row[0]: row[3][1] for row in rows}  # trial CPU s, steady
        c1, c2 = cpu["local, 1 worker"], cpu["local, 2 workers"]
        print(f"  the same trials took {c1:.1f} CPU s one at a time and {c2:.1f} CPU s two at once "
              f"({100 * (c2 / c1 - 1):+.0f} %): with the cores slowing each other so, 2 workers give at most "
              f"{2 * c1 / c2:.2f}x")
    ray_wall = by.get("ray, 2 CPUs (local instance)")
    if two and ray_wall:
        print(f"  ray vs 2 local workers: {100 * (ray_wall / two - 1):+.0f} % wall (target <= +15 %)")


def _cli(args, cwd, env):
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "framework", *args], cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode:
        sys.exit(f"{' '.join(args)} failed:\n{r.stderr[-3000:]}")
    return wall, (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def sweep(jobs: int) -> None:
    if not _installed("hydra_plugins.hydra_joblib_launcher"):
        print("sweep: skipped (hydra-joblib-launcher is not installed: pip install -e '.[cluster]')")
        return
    base = ["experiment=smoke", "figures=false", "workers=1"]
    joblib = ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    seeds = ",".join(str(i) for i in range(jobs))
    ks = ",".join(f"{2 + 0.25 * i:g}" for i in range(jobs))
    rows = []
    with tempfile.TemporaryDirectory() as cwd:
        env = dict(os.environ)
        env.pop("MLFLOW_TRACKING_URI", None)
        for label, extra in (("basic (sequential)", []), ("joblib, n_jobs=2", joblib)):
            env["FRAMEWORK_CACHE"] = os.path.join(cwd, f"cache-{len(rows)}")  # every job simulates
            rows.append((f"seed swept, {label}", *_cli(["-m", *base, f"seed={seeds}", *extra], cwd, env)))
        # detector.k swept on the trials the seed=0 job cached
        env["FRAMEWORK_CACHE"] = os.path.join(cwd, "cache-0")
        for label, extra in (("basic (sequential)", []), ("joblib, n_jobs=2", joblib)):
            rows.append((f"k swept, cached, {label}", *_cli(["-m", *base, f"detector.k={ks}", *extra], cwd, env)))
    print(f"\n{jobs}-job sweeps (experiment=smoke, workers=1 per job):")
    print(f"  {'sweep, launcher':<44} {'wall s':>7} {'CPU s':>7}")
    for label, wall, cpu in rows:
        print(f"  {label:<44} {wall:7.1f} {cpu:7.1f}")
    print(f"  joblib vs sequential: {rows[0][1] / rows[1][1]:.2f}x (seed swept), "
          f"{rows[2][1] / rows[3][1]:.2f}x (k swept, cached)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=16)
    ap.add_argument("--jobs", type=int, default=16)
    ap.add_argument("--skip-sweep", action="store_true")
    ap.add_argument("--skip-throughput", action="store_true")
    a = ap.parse_args()
    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
          "(1 / 5 / 15 min) at the start")
    if not a.skip_throughput:
        throughput(a.trials)
    if not a.skip_sweep:
        sweep(a.jobs)
    load = os.getloadavg()
    print(f"load average at the end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}")


if __name__ == "__main__":
    main()
