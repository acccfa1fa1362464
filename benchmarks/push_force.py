"""Print the push task's press force per robot x engine x contact angle (default
parameters: 20 N for 3 s): the mean and std of the robot's estimate wrench_B along the
surface normal over the press (after its first 0.5 s), the engine's contact force on
the cap (the force sensor) and the angle of the mean force from the normal. Figures,
not a test.

    python benchmarks/push_force.py [robots] [backends] [angles: xi:phi,... in degrees]
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from framework import registry
from framework.errors import UnsupportedError


def main(robots=("franka", "ur5e", "ur10e"), backends=("pybullet", "drake", "mujoco"),
         angles=((0, 0), (45, 0), (-45, 0), (0, 45), (0, -45)), seed=0):
    task_cls = registry.get("task", "push")
    print(f"{'robot':7s} {'engine':9s} {'xi':>4s} {'phi':>4s} {'F.n mean':>9s} {'std':>6s} {'engine F':>9s} "
          f"{'angle':>6s} {'wall s':>7s}")
    for rb in robots:
        for be in backends:
            for xi, phi in angles:
                task = task_cls(xi=math.radians(xi), phi=math.radians(phi))
                t0 = time.perf_counter()
                try:
                    tr = task.run(registry.get("robot", rb)(), registry.get("backend", be)(), "success", seed)
                except UnsupportedError as e:
                    print(f"{rb:7s} {be:9s} {xi:4d} {phi:4d} unsupported: {e}")
                    continue
                wall = time.perf_counter() - t0
                ph = dict(tr.meta["phases"])
                m = (tr.t >= ph["press"] + 0.5) & (tr.t < ph["retract"])
                n = np.array(tr.meta["surface_normal"])
                f = tr["wrench_B"][m, :3]
                fn = f @ n
                fm = f.mean(0)
                ang = math.degrees(math.acos(min(1.0, fm @ n / np.linalg.norm(fm))))
                print(f"{rb:7s} {be:9s} {xi:4d} {phi:4d} {fn.mean():9.2f} {fn.std():6.2f} "
                      f"{tr.meta['surface_force'][0]:9.2f} {ang:6.1f} {wall:7.1f}")


if __name__ == "__main__":
    args = sys.argv[1:]
    kw = {}
    if args:
        kw["robots"] = tuple(args[0].split(","))
    if len(args) > 1:
        kw["backends"] = tuple(args[1].split(","))
    if len(args) > 2:
        kw["angles"] = tuple(tuple(int(v) for v in a.split(":")) for a in args[2].split(","))
    main(**kw)
