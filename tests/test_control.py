"""framework.control: the Cartesian impedance law on a model whose numbers are known,
the rollout's recording on a free arm in pybullet, the trial helpers and the IK."""
from types import SimpleNamespace

import numpy as np
import pytest

from framework.control import (CartesianImpedance, ControlState, Skill, Target, reach, rollout, shift_jacobian,
                               skill_meta, solve_ik, standstill_cycles, trial_signals)
from framework.control.rollout import _Buffers
from framework.errors import UnsupportedError
from framework.geometry import Q_DOWN, quat_about_z, quat_mul, quat_to_matrix, rot_error

DOF = 7


class _Model:
    """A 7-joint model with a fixed Jacobian and mass matrix (any posture)."""

    def __init__(self, seed=0):
        rng = np.random.default_rng(seed)
        self.J = rng.normal(size=(6, DOF))
        self.M = np.diag(rng.uniform(0.5, 2.0, DOF))

    def jacobian(self, q):
        return self.J.copy()

    def mass_matrix(self, q):
        return self.M

    def fk(self, q):
        return np.concatenate((np.zeros(3), Q_DOWN))


def _robot(**kw):
    base = dict(cart_stiffness_trans=2000.0, cart_stiffness_rot=150.0, cart_damping_ratio=1.0,
                nullspace_stiffness=5.0, tau_max=(1e6,) * DOF)
    base.update(kw)
    return SimpleNamespace(**base)


def _state(model, dq=None, b=None, pose=None):
    q = np.zeros(DOF)
    dq = np.zeros(DOF) if dq is None else dq
    b = np.zeros(DOF) if b is None else b
    pose = np.concatenate((np.zeros(3), Q_DOWN)) if pose is None else pose
    return ControlState(q, dq, pose, model.J.copy(), b)


def _wrench(model, tau, b):
    """The Cartesian wrench (6,) that joint torques ``tau`` - ``b`` exert statically."""
    J = model.J
    return np.linalg.solve(J @ J.T, J @ (tau - b))


def test_gains_are_critically_damped_against_the_model_inertia():
    model = _Model()
    ctl = CartesianImpedance(_robot(cart_damping_ratio=0.7), model, np.zeros(DOF))
    Lam = np.linalg.inv(model.J @ np.linalg.solve(model.M, model.J.T))
    assert np.allclose(ctl.K, [2000.0] * 3 + [150.0] * 3)
    assert np.allclose(ctl.D, 2 * 0.7 * np.sqrt(ctl.K * np.diag(Lam)))


def test_torque_is_the_impedance_law_plus_bias_and_a_posture_term_without_wrench():
    model = _Model()
    rng = np.random.default_rng(1)
    ctl = CartesianImpedance(_robot(), model, rng.normal(size=DOF))  # q_null away from q = 0
    dq, b = rng.normal(size=DOF) * 0.1, rng.normal(size=DOF)
    p_des = np.array([0.01, -0.02, 0.005])
    q_des = quat_mul(quat_about_z(0.05), Q_DOWN)
    state = _state(model, dq, b)
    tau = ctl.torque(state, Target(p_des, q_des))
    e = np.concatenate((p_des, rot_error(q_des, Q_DOWN)))
    F = ctl.K * e - ctl.D * (model.J @ dq)
    assert np.allclose(_wrench(model, tau, b), F, atol=1e-9)
    # the posture term acts: another null-space posture changes the torque, not the wrench
    tau2 = ctl.torque(state, Target(p_des, q_des, posture=np.zeros(DOF)))
    assert np.abs(tau2 - tau).max() > 1e-3
    assert np.allclose(_wrench(model, tau2, b), F, atol=1e-9)


def test_velocity_feed_forward_cancels_the_damping_on_a_tracked_rate():
    model = _Model()
    ctl = CartesianImpedance(_robot(), model, np.zeros(DOF))
    dq = np.random.default_rng(2).normal(size=DOF)
    state = _state(model, dq)
    tau = ctl.torque(state, Target(np.array([0.001, 0, 0]), Q_DOWN, velocity=model.J @ dq))
    assert np.allclose(_wrench(model, tau, np.zeros(DOF)), [2.0, 0, 0, 0, 0, 0], atol=1e-9)


def test_torque_clip_holds():
    model = _Model()
    tau_max = (5.0, 5.0, 5.0, 5.0, 1.0, 1.0, 1.0)
    ctl = CartesianImpedance(_robot(tau_max=tau_max), model, np.zeros(DOF))
    tau = ctl.torque(_state(model), Target(np.array([0.5, 0.5, 0.5]), quat_about_z(1.0)))
    assert np.all(np.abs(tau) <= np.array(tau_max))
    assert np.sum(np.isclose(np.abs(tau), tau_max)) >= 3  # the step asks for far more


def test_force_limit_caps_the_commanded_force():
    model = _Model()
    ctl = CartesianImpedance(_robot(), model, np.zeros(DOF), force_limit=30.0)
    far = np.array([0.3, -0.4, 0.0])  # 1000 N of spring at 2000 N/m
    F = _wrench(model, ctl.torque(_state(model), Target(far, Q_DOWN)), np.zeros(DOF))
    assert ctl.saturated
    assert np.linalg.norm(F[:3]) == pytest.approx(30.0, rel=1e-9)
    assert np.allclose(F[:3] / 30.0, far / np.linalg.norm(far))  # along the error
    near = np.array([0.001, 0.002, 0.0])  # 4.5 N: below the limit, untouched
    F = _wrench(model, ctl.torque(_state(model), Target(near, Q_DOWN)), np.zeros(DOF))
    assert not ctl.saturated and np.allclose(F[:3], 2000.0 * near)


def test_moment_limit_about_an_axis():
    model = _Model()
    axis = np.array([0.0, 0.0, 1.0])
    ctl = CartesianImpedance(_robot(), model, np.zeros(DOF), moment_limit=(axis, 0.6))
    q_des = quat_mul(quat_about_z(-0.5), quat_mul(Q_DOWN, np.array([np.sin(0.05), 0, 0, np.cos(0.05)])))
    F = _wrench(model, ctl.torque(_state(model), Target(np.zeros(3), q_des)), np.zeros(DOF))
    e_rot = rot_error(q_des, Q_DOWN)
    assert 150.0 * abs(e_rot[2]) > 0.6  # the spring alone would exceed the limit
    assert F[5] == pytest.approx(-0.6, rel=1e-9)
    assert np.allclose(F[3:5], 150.0 * e_rot[:2])  # the other axes keep their moment


def test_integral_action_with_anti_windup():
    model = _Model()
    dt, gain, limit = 0.001, 5.0, 0.01
    ctl = CartesianImpedance(_robot(), model, np.zeros(DOF), integral=((0, 0, gain), (0, 0, limit), dt))
    target = Target(np.array([0.0, 0.0, 0.004]), Q_DOWN)
    Fz = [_wrench(model, ctl.torque(_state(model), target), np.zeros(DOF))[2] for _ in range(4000)]
    # the integral grows by e dt per cycle: after 100 cycles 0.0004 m s, e_eff = e + gain * that
    assert Fz[99] == pytest.approx(2000.0 * (0.004 + gain * 100 * 0.004 * dt), rel=1e-9)
    assert Fz[-1] == pytest.approx(2000.0 * (0.004 + gain * limit), rel=1e-9)  # held at the limit


def test_control_point_offset():
    model = _Model()
    rng = np.random.default_rng(3)
    J, dq, r = model.J, rng.normal(size=DOF), np.array([0.1, -0.05, 0.2])
    v = J @ dq
    assert np.allclose(shift_jacobian(J, r) @ dq, np.concatenate((v[:3] + np.cross(v[3:], r), v[3:])))
    p_EP = np.array([0.0, 0.0, 0.1])
    ctl = CartesianImpedance(_robot(), model, np.zeros(DOF), offset=p_EP)
    pose = np.concatenate((np.array([0.3, 0.1, 0.5]), Q_DOWN))
    state = ctl.read((np.zeros(DOF), dq, pose, J, np.zeros(DOF)))
    assert np.allclose(state.pose[:3], pose[:3] + quat_to_matrix(Q_DOWN) @ p_EP)  # 0.1 m below E
    assert np.allclose(state.J, shift_jacobian(J, quat_to_matrix(Q_DOWN) @ p_EP))


def test_compiled_torque_matches_the_law_written_in_numpy():
    """The kernel (framework.control.kernel) against the equations of
    framework.control.impedance in numpy: every option on, random state, rounding only."""
    model = _Model(4)
    rng = np.random.default_rng(5)
    axis = np.array([0.0, 0.6, 0.8])
    ctl = CartesianImpedance(_robot(), model, rng.normal(size=DOF), force_limit=40.0, moment_limit=(axis, 0.3),
                             integral=((2.0, 0.0, 3.0), (0.01, 0.01, 0.01), 0.001))
    q, dq, b = rng.normal(size=DOF), rng.normal(size=DOF), rng.normal(size=DOF)
    pose = np.concatenate((rng.normal(size=3) * 0.01, quat_mul(quat_about_z(0.2), Q_DOWN)))
    J = model.J
    target = Target(np.array([0.04, -0.03, 0.02]), Q_DOWN, velocity=rng.normal(size=6), posture=rng.normal(size=DOF))
    tau = ctl.torque(ControlState(q, dq, pose, J, b), target)
    # the reference: one cycle of the law, integral from zero
    e = np.concatenate((target.position - pose[:3], rot_error(Q_DOWN, pose[3:])))
    acc = np.clip(e[[0, 2]] * 0.001, -0.01, 0.01)
    e[[0, 2]] += np.array([2.0, 3.0]) * acc
    sat = np.linalg.norm(e[:3]) > 40.0 / 2000.0
    if sat:
        e[:3] *= (40.0 / 2000.0) / np.linalg.norm(e[:3])
    F = ctl.K * e - ctl.D * (J @ dq) + ctl.D * target.velocity
    m = F[3:] @ axis
    if abs(m) > 0.3:
        F[3:] -= (m - np.copysign(0.3, m)) * axis
    tau0 = ctl.kn * (target.posture - q) - ctl.dn * dq
    ref = J.T @ (F - np.linalg.solve(J @ J.T, J @ tau0)) + tau0 + b
    assert sat and ctl.saturated and abs(m) > 0.3  # every option acted
    assert np.allclose(tau, ref, rtol=1e-12, atol=1e-9)


# -- on a free Franka in pybullet (exact model: model_error 0) ---------------------------
@pytest.fixture(scope="module")
def franka():
    from plugins.backends.pybullet import PyBulletBackend
    from plugins.robots.franka import Franka
    robot = Franka(model_error=0.0)
    sim = PyBulletBackend().create(robot, seed=0)
    start = np.concatenate((np.asarray(robot.work_point, float), Q_DOWN))
    q0 = reach(sim.model, start, np.asarray(robot.home, float), robot, "test", start, "x")
    yield robot, sim, q0, start
    sim.close()


class _Step(Skill):
    """Hold ``start`` before t = 0, then ``goal``; end at cycle ``end`` (None: never)."""

    phases = [["step", 0.0]]

    def __init__(self, start, goal, end=None):
        self.start, self.goal, self.end, self.seen = start, goal, end, []

    def command(self, k, t, state):
        if self.end is not None and k >= self.end:
            return None
        return Target(self.start[:3], self.start[3:]) if t < 0 else Target(self.goal[:3], self.goal[3:])

    def prepare(self, t):
        self.prepared = None if t is None else t.copy()

    def observe(self, k, t):
        self.seen.append((k, t))


def test_free_arm_tracks_a_step(franka):
    robot, sim, q0, start = franka
    sim.reset(q0)
    goal = np.concatenate((start[:3] + [0.02, 0.0, 0.0], quat_mul(quat_about_z(0.1), Q_DOWN)))
    rec = rollout(sim, robot, CartesianImpedance(robot, sim.model, q0), _Step(start, goal), settle_time=0.1,
                  duration=1.0)
    pose = rec.pose[rec.record]
    # measured: 0.008 mm and 0.01 mrad after 1 s; critically damped, so no overshoot
    assert np.linalg.norm(pose[-1, :3] - goal[:3]) < 1e-4
    assert np.linalg.norm(rot_error(goal[3:], pose[-1, 3:])) < 1e-3
    assert pose[:, 0].max() < goal[0] + 5e-4
    assert np.all(np.abs(rec.tau_cmd) <= np.array(robot.tau_max) + 1e-12)


def test_prepare_gets_the_times_command_gets(franka):
    robot, sim, q0, start = franka
    sim.reset(q0)
    skill = _Step(start, start)
    rollout(sim, robot, CartesianImpedance(robot, sim.model, q0), skill, settle_time=0.05, duration=0.1)
    n_pre, _ = standstill_cycles(robot, sim.timestep, 0.05)
    assert len(skill.prepared) == n_pre + round(0.1 / sim.timestep) == len(skill.seen)
    assert [t for _, t in skill.seen] == list(skill.prepared)  # bit for bit
    skill = _Step(start, start, end=n_pre + 3)
    rollout(sim, robot, CartesianImpedance(robot, sim.model, q0), skill, settle_time=0.05)
    assert skill.prepared is None  # open-ended: no times known before


def test_recording_shapes_and_calibration_slice(franka):
    robot, sim, q0, start = franka
    sim.reset(q0)
    dt = sim.timestep
    n_pre, n_cal = standstill_cycles(robot, dt, 0.05)
    assert (n_pre, n_cal) == (round(0.25 / dt), round(0.2 / dt))
    skill = _Step(start, start)
    rec = rollout(sim, robot, CartesianImpedance(robot, sim.model, q0), skill, settle_time=0.05, duration=0.1)
    n = n_pre + round(0.1 / dt)
    assert rec.q.shape == rec.dq.shape == rec.tau_cmd.shape == (n, DOF)
    assert rec.pose.shape == (n, 7) and rec.jacobian.shape == (n, 6, DOF)
    assert rec.calibration == slice(n_pre - n_cal, n_pre) and rec.record == slice(n_pre, n)
    assert rec.ft is None and rec.extra == {}  # a Franka has neither F/T sensor nor pads
    assert skill.seen[0] == (0, -n_pre * dt) and skill.seen[n_pre] == (n_pre, 0.0)
    # standing still on its start set-point: the pose stays put
    assert np.abs(rec.pose[:, :3] - start[:3]).max() < 1e-4
    # a skill that ends early truncates the recording
    sim.reset(q0)
    rec = rollout(sim, robot, CartesianImpedance(robot, sim.model, q0), _Step(start, start, end=n_pre + 7),
                  settle_time=0.05, duration=0.1)
    assert rec.q.shape == (n_pre + 7, DOF) and rec.record == slice(n_pre, n_pre + 7)


def test_trial_signals_rotate_the_wrench_into_the_skill_frame(franka):
    robot, sim, q0, start = franka
    sim.reset(q0)
    rec = rollout(sim, robot, CartesianImpedance(robot, sim.model, q0), _Step(start, start), settle_time=0.05,
                  duration=0.05)
    S = np.concatenate((start[:3], quat_about_z(0.7)))
    t, sig = trial_signals(rec, robot, sim.model, np.random.default_rng(0), S)
    R_BS = quat_to_matrix(S[3:])
    assert np.allclose(t, np.arange(50) * sim.timestep)
    assert np.allclose(sig["wrench_S"][:, :3], sig["wrench_B"][:, :3] @ R_BS)
    assert np.allclose(sig["wrench_S"][:, 3:], sig["wrench_B"][:, 3:] @ R_BS)
    assert "wrench_S" not in trial_signals(rec, robot, sim.model, np.random.default_rng(0))[1]
    meta = skill_meta(SimpleNamespace(plugin_name="peg"), robot, "pybullet", "success", 3, [["step", 0.0]],
                      sim.model, S)
    assert meta["task"] == "peg" and meta["seed"] == 3 and meta["rate"] == robot.control_rate
    assert meta["phases"] == [["step", 0.0]] and len(meta["skill_frame"]) == 7
    assert len(meta["model_mass_scale"]) > 0


def test_buffers_grow_and_keep_their_rows():
    buf = _Buffers(4, DOF, ft=True)
    for k in range(11):
        buf.ensure(k)
        buf.rows[k] = k + np.arange(buf.rows.shape[1]) / 1000
        buf.ft[k] = -k
    a = buf.arrays(11)
    assert a["q"].shape == (11, DOF) and a["ft"].shape == (11, 6) and a["jacobian"].shape == (11, 6, DOF)
    assert all(v.flags.c_contiguous for v in a.values())
    assert np.array_equal(a["q"][:, 0], np.arange(11)) and np.array_equal(a["ft"][:, 0], -np.arange(11))
    # the row layout: q, dq, tau, pose, J row-major
    assert a["dq"][3, 0] == 3 + DOF / 1000 and a["pose"][3, 0] == 3 + 3 * DOF / 1000
    assert a["jacobian"][3, 1, 2] == 3 + (3 * DOF + 7 + DOF + 2) / 1000


def test_force_torque_sensor_is_recorded():
    from plugins.backends.pybullet import PyBulletBackend
    from plugins.robots.pr2 import PR2
    robot = PR2()
    with PyBulletBackend().create(robot, seed=0) as sim:
        q0 = np.asarray(robot.home, float)
        sim.reset(q0)
        pose = sim.model.fk(q0)
        rec = rollout(sim, robot, CartesianImpedance(robot, sim.model, q0), _Step(pose, pose), settle_time=0.0,
                      duration=0.05)
    assert rec.ft.shape == (rec.q.shape[0], 6) and np.all(np.isfinite(rec.ft))
    assert np.abs(rec.ft[-1, :3]).max() > 0.1  # the hook's weight hangs on the sensor


# -- inverse kinematics ----------------------------------------------------------------
def test_solve_ik_reaches_a_pose_within_limits_and_by_continuation(franka):
    robot, sim, q0, start = franka
    model, home = sim.model, np.asarray(robot.home, float)
    goal = np.concatenate((start[:3] + [0.05, 0.1, -0.05], quat_mul(quat_about_z(0.3), Q_DOWN)))
    for kw in ({}, {"limits": (home - 1.0, home + 1.0), "via": (0.5,)}):
        q = solve_ik(model, goal, home, home, **kw)
        got = model.fk(q)
        assert np.linalg.norm(got[:3] - goal[:3]) < 1e-6, kw
        assert np.linalg.norm(rot_error(goal[3:], got[3:])) < 1e-5, kw
    q = solve_ik(model, goal, home, home, limits=(home - 0.05, home + 0.05), margin=0.02)
    assert np.all(np.abs(q - home) <= 0.03 + 1e-12)  # clipped inside the tight limits


def test_reach_refuses_an_unreachable_scene(franka):
    robot, sim, q0, start = franka
    far = np.concatenate((np.array([2.0, 0.0, 0.2]), Q_DOWN))
    with pytest.raises(UnsupportedError, match="cannot reach the test scene.*task.hole_position"):
        reach(sim.model, far, np.asarray(robot.home, float), robot, "test", far, "hole_position")
