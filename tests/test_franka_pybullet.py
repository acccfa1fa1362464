"""Franka on pybullet: conformance checks, model error, the Sim contract's queries,
parameter validation."""
import numpy as np
import pytest

from framework.control import CartesianImpedance, Skill, Target, rollout, solve_ik
from framework.errors import ConfigError, UnsupportedError
from framework.geometry import Q_DOWN, quat_to_matrix
from framework.scene import Box
from framework.testing_sim import check_backend, check_external_force, check_grasp, check_robot
from plugins.backends.pybullet import PyBulletBackend, PyBulletSim
from plugins.robots.franka import Franka


def test_robot_conformance():
    check_robot(Franka, PyBulletBackend())


def test_backend_conformance_with_model_error_off():
    check_backend(PyBulletBackend(), Franka(model_error=0.0))


def test_model_differs_from_truth_and_is_seeded():
    robot = Franka(model_error=0.1)
    q = np.asarray(Franka.home)
    with PyBulletBackend().create(robot, seed=1) as a, PyBulletBackend().create(robot, seed=1) as b, \
            PyBulletBackend().create(robot, seed=2) as c:
        g_true, g_a = a.bias_torques(q, 0 * q), a.model.bias_torques(q, 0 * q)
        assert not np.allclose(g_true, g_a)
        assert np.array_equal(g_a, b.model.bias_torques(q, 0 * q))
        assert not np.array_equal(g_a, c.model.bias_torques(q, 0 * q))
        assert np.allclose(a.jacobian(q), a.model.jacobian(q))  # kinematics are exact


def test_sim_contract_queries():
    with PyBulletBackend().create(Franka()) as sim:
        assert sim.supports("release") and sim.supports("ft_wrench") and not sim.supports("add_screw")
        with pytest.raises(ValueError, match="'teleport' is not a method of the Sim contract; allowed: .*add_body"):
            sim.supports("teleport")
        with pytest.raises(UnsupportedError, match="PyBulletSim does not support add_screw"):
            sim.add_screw([], pitch=0.001, mass=0.01)
        with pytest.raises(UnsupportedError, match="has no force/torque sensor"):
            sim.ft_wrench()  # the Franka has none


class _LimpSim(PyBulletSim):
    """A Sim that breaks the contract: external forces vanish, a release raises the
    wrong error."""

    def apply_external_force(self, force, point=None, frame=None):
        pass

    def release(self, grasp):
        raise RuntimeError("no")


class _LimpBackend(PyBulletBackend):
    def create(self, robot, *, seed=0):
        return _LimpSim(self, robot, seed=seed)


def test_backend_checks_catch_a_broken_sim():
    with pytest.raises(AssertionError, match="a force at the origin changed dq by"):
        check_external_force(_LimpBackend(), Franka())
    with pytest.raises(RuntimeError):
        check_grasp(_LimpBackend(), Franka())


@pytest.mark.parametrize("cls,kw", [
    (Franka, {"model_error": -0.1}), (Franka, {"cart_stiffness_trans": 0.0}),
    (Franka, {"calibration_time": float("nan")}), (PyBulletBackend, {"solver_iterations": 0}),
    (PyBulletBackend, {"collision_margin": -1.0}),
])
def test_invalid_params_rejected(cls, kw):
    with pytest.raises(ConfigError, match=list(kw)[0]):
        cls(**kw).validate()


class _Press(Skill):
    """From t = 0 lowers the set-point from ``start`` by ``depth`` (m) in 0.3 s, then
    holds it; ``n`` cycles in all."""

    phases: list = []

    def __init__(self, start, depth, n):
        self.start, self.depth, self.n = np.asarray(start, float), depth, n
        self.target = Target(self.start[:3].copy(), self.start[3:])

    def command(self, k, t, state):
        if k >= self.n:
            return None
        self.target.position = self.start[:3] - np.array([0.0, 0.0, self.depth * min(1.0, max(0.0, t) / 0.3)])
        return self.target


def test_grasp_holds_a_pressed_peg_within_0_05_mm():
    """The peg of the peg task (8 mm x 50 mm steel, 40 mm out of the hand), pressed onto a
    plate with 15 N: after every step its origin stays within 0.05 mm of where the grasp
    puts it (0.016 mm; 20 solver iterations with the non-contact ERP 0.2 left it 0.20 mm off)."""
    robot = Franka()
    with PyBulletBackend().create(robot) as sim:
        q0 = solve_ik(sim.model, np.concatenate((sim.model.fk(np.asarray(robot.home))[:3], Q_DOWN)),
                      np.asarray(robot.home), np.asarray(robot.home))
        sim.reset(q0)
        E0 = sim.pose()
        at = np.array([0.0, 0.0, 0.015, 0.0, 0.0, 0.0, 1.0])  # peg centre 15 mm down z_E, tip 40 mm
        sim.set_gripper(0.008)
        peg = sim.add_cylinder(0.004, 0.05, mass=7900 * np.pi * 0.004 ** 2 * 0.05, friction=1.0)
        sim.attach_to_ee(peg, tuple(at))
        sim.add_body([Box((0.05, 0.05, 0.005))], (E0[0], E0[1], E0[2] - 0.040 - 0.0005 - 0.005, 0, 0, 0, 1))
        offsets = []
        step = sim.step

        def step_and_measure(tau):
            step(tau)
            E = sim.pose()
            want = E[:3] + quat_to_matrix(E[3:]) @ at[:3]
            offsets.append(np.linalg.norm(sim.body_pose(peg)[:3] - want))

        sim.step = step_and_measure
        depth = 0.0005 + 15.0 / robot.cart_stiffness_trans
        rollout(sim, robot, CartesianImpedance(robot, sim.model, q0), _Press(E0, depth, 700), settle_time=0.0)
        assert sim.contact_force(peg) > 5.0  # pressed
        assert max(offsets) < 0.05e-3, f"grasped peg {max(offsets) * 1e3:.3f} mm from its grasp pose"
