"""The joint position servo (framework.control.servo): its law against the equation in
numpy, the fused and the plain cycle giving the same torques, and a push on a held
TX90 showing in the motor torques as J^T F while the flange barely moves."""
import numpy as np
import pytest
import scipy.linalg

from framework.control import JointServo, JointTarget, Skill, rollout
from framework.control.servo import MAX_DAMPING_STEP
from framework.registry import load_plugins
from plugins.tasks.leadthrough import start_posture


def _plugin(kind, name):
    return load_plugins()[kind][name].cls()


class _Hold(Skill):
    """Hold the start posture; push ``force`` (N, B) on the flange from 0.2 to 0.8 s."""
    phases = []

    def __init__(self, sim, q0, force):
        self.sim, self.target, self.force = sim, JointTarget(np.array(q0, float)), np.asarray(force, float)

    def command(self, k, t, state):
        if 0.2 <= t < 0.8:
            self.sim.apply_external_force(self.force)
        return self.target


def test_servo_law_is_the_equation():
    robot = _plugin("robot", "tx90")
    sim = _plugin("backend", "pybullet").create(robot, seed=0)
    try:
        q0 = np.array(robot.home)
        ctl = JointServo(robot, sim.model, q0)
        M = sim.model.mass_matrix(q0)
        w = 2 * np.pi * robot.servo_bandwidth
        s = ctl.scaled  # the bandwidth lowered by the coupled modes' damping step, the damping ratio kept
        assert 0.5 < s <= 1.0
        assert np.allclose(ctl.kp, s * s * w * w * np.diag(M))
        assert np.allclose(ctl.kd, s * 2 * robot.servo_damping_ratio * w * np.diag(M))
        step = scipy.linalg.eigh(np.diag(ctl.kd), M, eigvals_only=True)[-1] / robot.control_rate
        assert step <= MAX_DAMPING_STEP + 1e-9
        rng = np.random.default_rng(0)
        q, dq, b = q0 + rng.normal(0, 0.01, 6), rng.normal(0, 0.1, 6), rng.normal(0, 5, 6)
        qd, dqd = q0, rng.normal(0, 0.05, 6)
        state = ctl.read((q, dq, np.zeros(7), np.zeros((6, 6)), b))
        want = np.clip(ctl.kp * (qd - q) + ctl.kd * (dqd - dq) + b, -ctl.tau_max, ctl.tau_max)
        assert np.allclose(ctl.torque(state, JointTarget(qd, dqd)), want, rtol=0, atol=1e-12)
    finally:
        sim.close()


@pytest.mark.parametrize("backend", ["pybullet", "mujoco"])
def test_push_on_a_held_tx90_shows_in_the_torques(backend):
    robot = _plugin("robot", "tx90")
    sim = _plugin("backend", backend).create(robot, seed=0)
    try:
        q0 = np.array(robot.home)
        sim.reset(q0)
        F = np.array([0.0, 20.0, 0.0])
        rec = rollout(sim, robot, JointServo(robot, sim.model, q0), _Hold(sim, q0, F), settle_time=0.1, duration=1.0)
        i0, i1 = rec.record.start + int(0.15 / rec.dt), rec.record.start + int(0.7 / rec.dt)
        dtau = rec.tau_cmd[i1] - rec.tau_cmd[i0]
        # the servo holds against the push: its extra effort balances J^T F
        assert np.allclose(dtau, -rec.jacobian[i1][:3].T @ F, atol=0.05 * np.abs(rec.jacobian[i1][:3].T @ F).max())
        assert np.linalg.norm(rec.pose[i1, :3] - rec.pose[i0, :3]) < 2e-3  # m: a rigid servo gives way by ~1 mm
    finally:
        sim.close()


def test_fused_and_plain_cycles_agree():
    robot = _plugin("robot", "tx90")
    runs = []
    for fused in (True, False):
        sim = _plugin("backend", "pybullet").create(robot, seed=0)
        if not fused:  # hide the compiled cycle's hook: the rollout takes the plain path
            sim.supports = lambda name, _s=sim: False if name == "control_state" else type(_s).supports(_s, name)
        q0 = np.array(robot.home)
        sim.reset(q0)
        rec = rollout(sim, robot, JointServo(robot, sim.model, q0), _Hold(sim, q0, [5.0, 0, -5.0]),
                      settle_time=0.05, duration=0.4)
        runs.append(rec.tau_cmd)
        sim.close()
    assert np.allclose(runs[0], runs[1], rtol=0, atol=1e-9)


def test_a_franka_held_by_the_servo_stays_still():
    """The Franka's nearly aligned axes (1 and 3, 5 and 7): with each joint's gains from
    its own inertia the mode turning two of them against each other took more than its
    velocity away each cycle and the held arm chattered (torques swinging 9-15 N m);
    bounded by its damping step it holds still."""
    robot = _plugin("robot", "franka")
    sim = _plugin("backend", "pybullet").create(robot, seed=0)
    try:
        # facing out in front of it, the lead-through's start (its wrist tilted down 0.6 rad)
        q0 = start_posture(robot, sim.model, pitch=0.6, limits=sim.arm_joint_limits())
        sim.reset(q0)
        servo = JointServo(robot, sim.model, q0)
        assert servo.scaled < 0.6  # the diagonal gains at the Franka's 20 Hz: a damping step over 2
        rec = rollout(sim, robot, servo, _Hold(sim, q0, [5.0, 0.0, -5.0]), settle_time=0.1, duration=1.5)
        tau = rec.tau_cmd[rec.record][-500:]
        assert np.abs(tau - tau.mean(axis=0)).max() < 0.2, np.ptp(tau, axis=0)
        assert np.abs(rec.dq[rec.record][-500:]).max() < 1e-3
    finally:
        sim.close()
