"""The compiled control cycle (framework.control.rollout with a Sim's ``control_state``
hook, framework.control.kernel ``measure``/``act``) against the plain path a Sim without
the hook runs (``control_inputs``, the controller's ``read``/``torque``, ``record_row``):
the same torques and recorded rows, bit for bit, on every engine (through a Sim of
"another maker" that forwards the contract without the hook), a control-point offset, a force
limit, integral action, feed-forward and posture set-points included."""
import importlib

import numpy as np
import pytest

from framework.control import CartesianImpedance, Skill, Target, reach, rollout
from framework.geometry import Q_DOWN, quat_about_z, quat_mul
from framework.interfaces import Sim

ENGINES = {"pybullet": ("plugins.backends.pybullet", "PyBulletBackend"),
           "drake": ("plugins.backends.drake", "DrakeBackend"),
           "mujoco": ("plugins.backends.mujoco", "MuJoCoBackend")}


class _Moves(Skill):
    """Stand on ``start``, then move 2 cm along x with a twist, the set-point's velocity
    fed forward and a posture given every other cycle; records what the skill saw."""

    phases = [["move", 0.0]]

    def __init__(self, start, q_null):
        self.start, self.q_null, self.seen = start, q_null, []

    def command(self, k, t, state):
        self.seen.append((state.q.copy(), state.pose.copy(), state.J.copy(), state.b.copy()))
        if t < 0:
            return Target(self.start[:3], self.start[3:])
        s = min(t / 0.05, 1.0)
        pos = self.start[:3] + [0.02 * s, 0.0, -0.01 * s]
        v = np.array([0.4, 0.0, -0.2, 0.0, 0.0, 0.5]) if s < 1 else None
        return Target(pos, quat_mul(quat_about_z(0.1 * s), Q_DOWN), v, self.q_null + 0.01 if k % 2 else None)


def _without_hook(sim):
    """A Sim of another maker around ``sim``: the contract's abstract methods and the
    attributes forwarded, no ``control_state`` (the contract's default)."""
    def forward(name):
        return lambda self, *a, **kw: getattr(self._inner, name)(*a, **kw)
    cls = type("ThirdPartySim", (Sim,), {n: forward(n) for n in Sim.__abstractmethods__})
    out = cls()
    out._inner, out.timestep, out.robot, out.model = sim, sim.timestep, sim.robot, sim.model
    return out


def _run(backend, robot, plain: bool):
    with backend.create(robot, seed=3) as engine:
        sim = _without_hook(engine) if plain else engine
        assert sim.supports("control_state") is not plain
        start = np.concatenate((np.asarray(robot.work_point, float), Q_DOWN))
        q0 = reach(sim.model, start, np.asarray(robot.home, float), robot, "test", start, "x")
        sim.reset(q0)
        ctl = CartesianImpedance(robot, sim.model, q0, offset=(0.0, 0.01, 0.02), force_limit=15.0,
                                 integral=((1.0, 0.0, 2.0), (0.01, 0.01, 0.01), sim.timestep))
        skill = _Moves(start, q0)
        rec = rollout(sim, robot, ctl, skill, settle_time=0.02, duration=0.08)
        return rec, skill.seen, ctl


@pytest.mark.parametrize("engine", sorted(ENGINES))
def test_compiled_cycle_gives_the_plain_paths_torques_and_rows(engine):
    from plugins.robots.franka import Franka
    mod, cls = ENGINES[engine]
    backend = getattr(importlib.import_module(mod), cls)()
    robot = Franka()
    fused, seen_f, ctl_f = _run(backend, robot, False)
    plain, seen_p, ctl_p = _run(backend, robot, True)
    assert fused.q.shape == plain.q.shape and fused.q.shape[0] > 100
    for name in ("q", "dq", "tau_cmd", "pose", "jacobian"):
        a, b = getattr(fused, name), getattr(plain, name)
        # the same compiled law on the same numbers: bit for bit (measured: 0.0 on all three)
        assert np.array_equal(a, b), f"{engine}: {name} differs by {np.abs(a - b).max():.2e}"
    # what the skill saw each cycle: the same state (the fused one's arrays are reused)
    for f, p in zip(seen_f, seen_p):
        assert all(np.array_equal(x, y) for x, y in zip(f, p))
    assert np.array_equal(ctl_f._int, ctl_p._int) and ctl_f._int[:, 3].any()  # integral state advanced
    assert np.all(fused.pose[:, 6] >= 0)  # the recorded quaternion's sign (Recording contract)


class _Diverges(_Moves):
    """The set-point jumps to NaN after 10 ms: the torques, then the state, stop being finite."""

    def command(self, k, t, state):
        target = super().command(k, t, state)
        if t > 0.01:
            target.position = np.full(3, np.nan)
        return target


def test_a_diverging_run_is_an_unachieved_trial_naming_when():
    from framework.cache import TrialSpec, _simulate
    from framework.errors import SimulationDiverged
    from framework.registry import get
    from framework.trial import UNACHIEVED

    robot, backend = get("robot", "franka")(), get("backend", "pybullet")()
    with backend.create(robot, seed=3) as sim:
        start = np.concatenate((np.asarray(robot.work_point, float), Q_DOWN))
        q0 = reach(sim.model, start, np.asarray(robot.home, float), robot, "test", start, "x")
        sim.reset(q0)
        with pytest.raises(SimulationDiverged, match=r"diverged at t = 0\.01"):
            rollout(sim, robot, CartesianImpedance(robot, sim.model, q0), _Diverges(start, q0),
                    settle_time=0.02, duration=0.08)

    class _Task:
        plugin_name = "stub"

        def run(self, robot, backend, outcome, seed):
            raise SimulationDiverged("the simulation diverged at t = 1.234 s (state not finite)")

    tr = _simulate(_Task(), robot, backend, TrialSpec("success", 7, "train"))
    assert tr.label == UNACHIEVED and tr.meta["seed"] == 7 and tr.meta["requested"] == "success"
    assert "1.234 s" in tr.meta["unachieved"]


def test_a_recording_through_a_singular_posture_is_a_diverged_simulation():
    from framework.control import trial_signals
    from framework.control.chain import ChainModel
    from framework.errors import SimulationDiverged
    from framework.interfaces import Recording
    from framework.registry import get

    robot = get("robot", "franka")()
    model = ChainModel(robot.urdf_path(), robot.arm_joints, frames=robot.frames, ee_frame=robot.ee_frame)
    n = 50
    q = np.tile(np.asarray(robot.home), (n, 1))
    J = np.tile(model.jacobian(q[0]), (n, 1, 1))
    J[30, 3:] = 0.0  # no angular rows at sample 30: J J^T singular there
    rec = Recording(dt=0.001, q=q, dq=np.zeros_like(q), tau_cmd=np.zeros_like(q), pose=np.tile(model.fk(q[0]), (n, 1)),
                    jacobian=J, calibration=slice(0, 10), record=slice(10, n))
    with pytest.raises(SimulationDiverged, match=r"singular posture at t = 0\.020 s"):
        trial_signals(rec, robot, model, np.random.default_rng(0))
