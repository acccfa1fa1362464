"""Real-time factor of the simulated trials and where each 1 ms control cycle goes, per
robot x engine. Run:
    PYTHONPATH=. python benchmarks/bench_speed.py [--robots franka,ur5e,pr2|all]
        [--backends pybullet,drake] [--reps 3] [--experiment]

Scene: the peg task (plugins/tasks/peg.py), outcome ``success`` (the peg goes into the
hole: contact for most of the trial); the door task for the PR2 and the TX90, which
cannot do the peg task. All times are CPU time of the measuring thread
(``time.thread_time``), so other processes on the machine shift them little; each
figure is the median of ``--reps`` runs, the configurations interleaved run by run.

Columns, per control cycle (µs; one cycle lasts 1 / the robot's control_rate):
  engine    ``sim.step`` (the engine stepping the commanded torques, all its sub-steps)
  inputs    the state, pose, the model's Jacobian and bias (from the compiled chain
            model, framework/control/chain.py): a Sim with the compiled cycle's hook
            ``sim.control_state`` + ``kernel.measure`` (``measure_at``), otherwise
            ``sim.control_inputs``
  law       the impedance law and the recorded row: ``kernel.act`` with the hook,
            otherwise the controller's ``read`` + ``torque`` (the row then in loop)
  sensors   the in-loop sensor reads (``ft_wrench``, ``contacts_on``)
  signals   the robot's sensor model after the run (``robot.signals``: noise, the
            external-torque estimate from the model), per cycle
  skill     the task's ``command`` + ``observe``
  loop      the rest of ``rollout``: recording and the loop itself (the timing wrappers'
            own cost measured and taken off)
and per trial: setup (ms: scene, IK, plant build; the first call of each timed function
counts here), and three real-time factors (simulated s / CPU s): ``bare`` is the engine
alone (the sum of ``sim.step`` over the trial: the engine stepping exactly the torques
the trial commanded, in the states it met, without controller), ``loop`` the control
loop (rollout, the timing wrappers' own cost taken off), ``trial`` the whole
``task.run`` measured in a separate run without the timing wrappers. ``overhead`` =
loop time / engine time - 1 (the framework's per-cycle cost over the bare engine; the
robot's sensor model after the run is not in it, but is in ``trial``).

``--grasp``: the held body's offset from where the commanded grasp puts it (the end
effector's pose composed with ``attach_to_ee``'s pose, or with the relative pose at the
moment of a grasp given none), after every step while a grasp holds, on the Franka's
trials named by ``--grasp-trials`` (task:outcome, default peg:success), per engine:
position of the body origin (mm) and tilt of its axis (mrad; its spin about the axis is
no error for a cylinder), median and max over the trial.

``--experiment``: the default experiment's cold wall time (``python -m framework`` with
an empty trial cache) per engine, in a subprocess (``--experiment-only``: nothing else;
``--experiment-repo DIR``: the code of another checkout, e.g. a baseline).
"""
from __future__ import annotations

import argparse
import importlib
import os
import statistics
import subprocess
import sys
import tempfile
import time

from framework.errors import UnsupportedError
from framework.registry import get as get_plugin

ROBOTS = ("franka", "ur5e", "ur10e", "baxter", "pr2", "tx90")
DOOR_ROBOTS = ("pr2", "tx90")  # no peg task on these
PARTS = ("engine", "inputs", "law", "sensors", "signals", "skill", "loop")


class _Timer:
    """CPU time and call count of each timed part; the first call of each wrapped
    function is kept apart (it builds a plant or warms a cache: setup)."""

    def __init__(self):
        self.total, self.calls, self.first = {}, {}, {}

    def wrap(self, name: str, part: str, fn):
        def timed(*a, **kw):
            t0 = time.thread_time()
            out = fn(*a, **kw)
            dt = time.thread_time() - t0
            if name not in self.first:
                self.first[name] = dt
            else:
                self.total[part] = self.total.get(part, 0.0) + dt
            self.calls[name] = self.calls.get(name, 0) + 1
            return out
        return timed


def _wrapper_cost() -> float:
    """CPU s that one timing wrapper adds to a call (median of 5 x 20000 calls)."""
    def noop():
        return None
    t = _Timer()
    w = t.wrap("noop", "x", noop)
    out = []
    for _ in range(5):
        t0 = time.thread_time()
        for _ in range(20000):
            noop()
        bare = time.thread_time() - t0
        t0 = time.thread_time()
        for _ in range(20000):
            w()
        out.append((time.thread_time() - t0 - bare) / 20000)
    return statistics.median(out)


def _scene(robot_name: str) -> str:
    return "door" if robot_name in DOOR_ROBOTS else "peg"


def _instrumented(robot_name: str, backend_name: str, seed: int, cost: float) -> dict:
    """One trial with every per-cycle part timed; figures per cycle (s) and per trial."""
    task = get_plugin("task", _scene(robot_name))()
    robot = get_plugin("robot", robot_name)()
    backend = get_plugin("backend", backend_name)()
    timer = _Timer()
    mod = sys.modules[type(task).__module__]
    real_rollout, real_create = mod.rollout, type(backend).create
    ro = importlib.import_module("framework.control.rollout")  # the module (the package exports the function)
    from framework.control.impedance import CartesianImpedance
    real_read, real_torque = CartesianImpedance.read, CartesianImpedance.torque
    real_measure, real_measure_at, real_act = ro.measure, ro.measure_at, ro.act
    loop = {}

    def create(self, robot, seed=0):
        sim = real_create(self, robot, seed=seed)
        for name, part in (("control_inputs", "inputs"), ("control_state", "inputs"), ("step", "engine"),
                           ("ft_wrench", "sensors"), ("contacts_on", "sensors")):
            setattr(sim, name, timer.wrap(name, part, getattr(sim, name)))
        return sim

    def rollout(sim, robot, controller, skill, **kw):
        skill.command = timer.wrap("command", "skill", skill.command)
        skill.observe = timer.wrap("observe", "skill", skill.observe)
        t0 = time.thread_time()
        rec = real_rollout(sim, robot, controller, skill, **kw)
        loop["rollout"] = time.thread_time() - t0
        loop["cycles"] = rec.q.shape[0]
        loop["dt"] = rec.dt
        return rec

    robot.signals = timer.wrap("signals", "post", robot.signals)
    mod.rollout, type(backend).create = rollout, create
    CartesianImpedance.read = timer.wrap("read", "law", real_read)
    CartesianImpedance.torque = timer.wrap("torque", "law", real_torque)
    ro.measure, ro.measure_at = timer.wrap("measure", "inputs", real_measure), timer.wrap("measure_at", "inputs",
                                                                                         real_measure_at)
    ro.act = timer.wrap("act", "law", real_act)
    try:
        t0 = time.thread_time()
        task.run(robot, backend, "success", seed)
        run_s = time.thread_time() - t0
    finally:
        mod.rollout, type(backend).create = real_rollout, real_create
        CartesianImpedance.read, CartesianImpedance.torque = real_read, real_torque
        ro.measure, ro.measure_at, ro.act = real_measure, real_measure_at, real_act
    n = loop["cycles"]
    tot = timer.total
    inner_calls = sum(c for k, c in timer.calls.items() if k != "signals")
    inner = sum(v for k, v in tot.items() if k != "post") + sum(v for k, v in timer.first.items() if k != "signals")
    out = {p: tot.get(p, 0.0) / n for p in PARTS if p not in ("signals", "loop")}
    out["signals"] = (tot.get("post", 0.0) + timer.first.get("signals", 0.0)) / n
    out["loop"] = max(0.0, loop["rollout"] - inner - inner_calls * cost) / n
    out["setup"] = run_s - loop["rollout"] - tot.get("post", 0.0) - timer.first.get("signals", 0.0) \
        + sum(v for k, v in timer.first.items() if k != "signals")
    out["sim_s"] = n * loop["dt"]
    out["bare"] = out["sim_s"] / (tot.get("engine", 0.0) + timer.first.get("step", 0.0))
    # the loop without the timing wrappers' own cost (each wrapped call inside rollout)
    loop_s = loop["rollout"] - inner_calls * cost
    out["loop_rtf"] = out["sim_s"] / loop_s
    out["overhead"] = loop_s / (tot.get("engine", 0.0) + timer.first.get("step", 0.0)) - 1.0
    return out


def _grasp_offset(backend_name: str, seed: int, task_name: str = "peg",
                  outcome: str = "success") -> tuple[float, float, float, float]:
    """(median mm, max mm, median mrad, max mrad) of the held body's offset and axis tilt
    from the pose its grasp commands (``attach_to_ee``'s pose, or where the body was when
    grasped if none is given) over the Franka's trial of ``task_name`` / ``outcome`` on
    ``backend_name``, after every step while a grasp holds (a release ends it, a new grasp
    starts again)."""
    import numpy as np
    from framework.geometry import quat_mul, quat_to_matrix, quat_conj
    task, robot = get_plugin("task", task_name)(), get_plugin("robot", "franka")()
    backend = get_plugin("backend", backend_name)()
    real_create = type(backend).create
    dp, da, held = [], [], {}

    def create(self, robot, seed=0):
        sim = real_create(self, robot, seed=seed)
        attach, release, step = sim.attach_to_ee, sim.release, sim.step

        def attach_to_ee(body, pose_E_body=None, frame=None):
            grip = attach(body, pose_E_body, frame)
            if pose_E_body is None:  # the relative pose the grasp keeps: where the body is now
                E, B = sim.pose(frame), sim.body_pose(body)
                R_E = quat_to_matrix(E[3:])
                pose_E_body = np.concatenate((R_E.T @ (B[:3] - E[:3]), quat_mul(quat_conj(E[3:]), B[3:])))
            held.update(body=body, frame=frame, X=np.asarray(pose_E_body, float))
            return grip

        def release_(grip):
            held.clear()
            return release(grip)

        def timed_step(tau):
            step(tau)
            if held:
                body, X = held["body"], held["X"]
                E, B = sim.pose(held["frame"]), sim.body_pose(body)
                want = E[:3] + quat_to_matrix(E[3:]) @ X[:3]
                # the tilt of the body's z axis (its spin about it is no error for a cylinder)
                z_want = quat_to_matrix(quat_mul(E[3:], X[3:]))[:, 2]
                dp.append(np.linalg.norm(B[:3] - want))
                da.append(np.arccos(min(1.0, float(quat_to_matrix(B[3:])[:, 2] @ z_want))))
        sim.attach_to_ee, sim.release, sim.step = attach_to_ee, release_, timed_step
        return sim

    type(backend).create = create
    try:
        task.run(robot, backend, outcome, seed)
    finally:
        type(backend).create = real_create
    if not dp:
        raise UnsupportedError(f"task {task_name!r}, outcome {outcome!r}: nothing is grasped")
    return (float(np.median(dp)) * 1e3, float(np.max(dp)) * 1e3, float(np.median(da)) * 1e3,
            float(np.max(da)) * 1e3)


def _plain(robot_name: str, backend_name: str, seed: int) -> float:
    """CPU s of one untimed ``task.run``."""
    task = get_plugin("task", _scene(robot_name))()
    robot, backend = get_plugin("robot", robot_name)(), get_plugin("backend", backend_name)()
    t0 = time.thread_time()
    task.run(robot, backend, "success", seed)
    return time.thread_time() - t0


def _cold_experiment(backend_name: str, repo: str) -> float:
    """Wall s of ``python -m framework backend=...`` (the code under ``repo``) on an empty
    trial cache, run in a temporary folder that takes its MLflow store and Hydra output."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, FRAMEWORK_CACHE=f"{tmp}/cache", MLFLOW_TRACKING_URI=f"sqlite:///{tmp}/mlflow.db",
                   PYTHONPATH=repo, TQDM_DISABLE="1")
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "framework", f"backend={backend_name}", f"hydra.run.dir={tmp}/hydra"],
                       check=True, env=env, cwd=tmp, stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="franka,ur5e,pr2", help="comma list or 'all' (%s)" % ",".join(ROBOTS))
    ap.add_argument("--backends", default="pybullet,drake,mujoco")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--grasp", action="store_true", help="only the held body's offset from its commanded pose")
    ap.add_argument("--grasp-trials", default="peg:success",
                    help="comma list of task:outcome for --grasp (Franka; default peg:success)")
    ap.add_argument("--experiment", action="store_true", help="also the default experiment's cold wall time")
    ap.add_argument("--experiment-repo", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                    help="the code the experiment runs (default: this checkout)")
    ap.add_argument("--experiment-only", action="store_true", help="only the default experiment's cold wall time")
    args = ap.parse_args(argv)
    robots = ROBOTS if args.robots == "all" else tuple(args.robots.split(","))
    unknown = [r for r in robots if r not in ROBOTS]
    if unknown:
        ap.error(f"unknown robot(s) {', '.join(unknown)}; known: {', '.join(ROBOTS)}")
    backends = tuple(args.backends.split(","))
    if args.experiment_only:
        for b in backends:
            print(f"default experiment, backend={b}: cold wall {_cold_experiment(b, args.experiment_repo):.0f} s")
        return
    if args.grasp:
        for b in backends:
            for trial in args.grasp_trials.split(","):
                task_name, _, outcome = trial.partition(":")
                try:
                    fig = _grasp_offset(b, args.seed, task_name, outcome or "success")
                except UnsupportedError as e:
                    print(f"held body offset, franka {trial}, backend={b}: n/a ({str(e).splitlines()[0]})")
                    continue
                print("held body offset, franka {} {}, backend={}: position median {:.3f} mm, max {:.3f} mm; "
                      "axis tilt median {:.3f} mrad, max {:.3f} mrad".format(
                          task_name, outcome or "success", b, *fig))
        return
    cost = _wrapper_cost()
    configs = [(r, b) for r in robots for b in backends]
    runs = {c: [] for c in configs}
    skipped = {}
    for _ in range(args.reps):
        for c in configs:
            if c in skipped:
                continue
            try:
                fig = _instrumented(*c, args.seed, cost)
                fig["trial"] = fig["sim_s"] / _plain(*c, args.seed)
            except UnsupportedError as e:
                skipped[c] = str(e).splitlines()[0]
                continue
            runs[c].append(fig)
    head = (f"{'robot':7s} {'engine':8s} {'task':4s} " + " ".join(f"{p:>7s}" for p in PARTS)
            + f" {'setup':>7s} {'bare':>6s} {'loop':>6s} {'trial':>6s} {'ovh':>6s}")
    print(f"per cycle µs (CPU, median of {args.reps}); setup ms; real-time factors x; "
          f"timing wrapper {cost * 1e6:.2f} µs/call taken off 'loop'")
    print(head)
    for c in configs:
        if c in skipped:
            print(f"{c[0]:7s} {c[1]:8s} {_scene(c[0]):4s} n/a: {skipped[c]}")
            continue
        med = {k: statistics.median(f[k] for f in runs[c]) for k in runs[c][0]}
        print(f"{c[0]:7s} {c[1]:8s} {_scene(c[0]):4s} " + " ".join(f"{med[p] * 1e6:7.1f}" for p in PARTS)
              + f" {med['setup'] * 1e3:7.0f} {med['bare']:6.1f} {med['loop_rtf']:6.1f} {med['trial']:6.1f}"
              f" {med['overhead'] * 100:5.0f}%")
    if args.experiment:
        for b in backends:
            print(f"default experiment, backend={b}: cold wall {_cold_experiment(b, args.experiment_repo):.0f} s")


if __name__ == "__main__":
    main()
