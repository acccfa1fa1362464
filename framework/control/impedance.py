"""The Cartesian impedance controller every simulated skill runs on.

Law (frames: B = robot base, E = end effector, P = control point; every vector in B axes)

    e   = (p_des - p_P,  rot_error(q_des, q_E))              pose error, m and rad
    F   = K e - D J_P dq  [+ D v_ff]                          wrench at P, N and N m
    tau = J_P^T (F - (J_P J_P^T)^-1 J_P tau_0) + tau_0 + b    joint torques, N m
    tau_0 = k_n (q_null - q) - d_n dq                         posture term (null space)

clipped to the robot's ``tau_max``. ``b`` is the bias (Coriolis, centrifugal, gravity)
and ``J_P`` the Jacobian of the robot's *model* (the Sim's ``control_inputs``: masses
perturbed by ``robot.model_error``), as a real controller only has its model.
Gains: K = (k_t, k_t, k_t, k_r, k_r, k_r) from the robot's ``cart_stiffness_trans``
(N/m) and ``cart_stiffness_rot`` (N m/rad) unless given; D critically damped
(``robot.cart_damping_ratio``) against the model's Cartesian inertia at the start
posture, D = 2 zeta sqrt(K diag(Lambda(q0))), Lambda = (J M^-1 J^T)^-1; k_n =
``robot.nullspace_stiffness`` (N m/rad) and d_n = 2 sqrt(0.1 k_n) (a joint inertia of
0.1 kg m^2 critically damped: an estimate; the posture term is weak by design).

Options, each off by default: a control point offset ``p_EP`` from E (e.g. a hook's
contact point); the set-point's velocity fed forward through the damping; a limit on the
translational force (the spring stops stretching: the error is scaled to
``force_limit`` / k_t); a limit on the moment about one axis (as a hand stops twisting a
key that does not turn); integral action on the translational error with anti-windup;
the null-space posture per cycle (``Target.posture``).

Floating-point order is part of the contract: trials are compared bit for bit across
versions, so the operations run in the order written above. The per-cycle arithmetic is
compiled (framework.control.kernel: loops in that order, no Python object per cycle);
tests/test_control.py checks it against the equations written in numpy. ``read`` and
``torque`` serve a Sim without the fused cycle's hook; ``packed`` gives the same law's
constants to the fused cycle (framework.control.rollout), bit for bit the same torques.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from framework.control.kernel import act, impedance_torque, shift_point
from framework.geometry import quat_to_matrix


@dataclass
class Target:
    """The set-point of one control cycle: ``position`` (3,) of the control point (m, B),
    ``orientation`` (4,) of E (quaternion, B); optional ``velocity`` (6,), the set-point's
    twist fed forward (m/s then rad/s, B), and ``posture`` (dof,), the null-space posture
    (rad) in place of the controller's ``q_null``."""

    position: np.ndarray
    orientation: np.ndarray
    velocity: np.ndarray | None = None
    posture: np.ndarray | None = None


class ControlState(NamedTuple):
    """The measured state of one cycle at the control point: joint positions ``q`` (rad)
    and velocities ``dq`` (rad/s), ``pose`` (7,: the control point's position, m, and E's
    orientation, B), the model Jacobian ``J`` (6, dof) at the control point (B axes,
    linear rows first) and the model bias torques ``b`` (N m)."""

    q: np.ndarray
    dq: np.ndarray
    pose: np.ndarray
    J: np.ndarray
    b: np.ndarray


def shift_jacobian(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Jacobian (6, dof) of the point at ``r`` (m, B axes) from the point of ``J``:
    v_P = v_E + w x r = v_E - [r]x w."""
    x, y, z = r
    Jp = J.copy()
    # a skew matrix product: np.cross costs more per cycle
    Jp[:3] -= np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]) @ J[3:]
    return Jp


class CartesianImpedance:
    """Cartesian impedance control of ``robot`` whose dynamics ``model`` (the Sim's
    ``model``) the gains are computed on, at the start posture ``q0`` (rad).

    stiffness       (k_t N/m, k_r N m/rad); default: the robot's.
    offset          p_EP (3,), the control point in E (m); default: E itself.
    rotation0       R_BE (3, 3) at q0 for the gains' Jacobian at the offset point;
                    default: the model's fk(q0).
    force_limit     N: the translational spring force is capped at this value.
    moment_limit    (axis (3,) unit vector in B, N m): the moment about the axis is capped.
    integral        (gains (3,) 1/s, limits (3,) m s, dt s): e_t += gains * clip(sum e_t dt).

    ``read(control_inputs)`` turns the Sim's ``control_inputs()`` into a ControlState at
    the control point; ``torque(state, target)`` returns the clipped joint torques.
    ``saturated`` tells whether the last cycle's force was capped by ``force_limit``.
    """

    def __init__(self, robot, model, q0, *, stiffness: tuple[float, float] | None = None, offset=None,
                 rotation0=None, force_limit: float | None = None, moment_limit=None, integral=None):
        kt, kr = stiffness if stiffness is not None else (robot.cart_stiffness_trans, robot.cart_stiffness_rot)
        self.K = np.array([kt] * 3 + [kr] * 3)
        self.offset = None if offset is None else np.asarray(offset, float)
        q0 = np.asarray(q0, float)
        J0 = model.jacobian(q0)
        if self.offset is not None:
            R0 = quat_to_matrix(model.fk(q0)[3:]) if rotation0 is None else np.asarray(rotation0, float)
            J0 = shift_jacobian(J0, R0 @ self.offset)
        Lam = np.linalg.inv(J0 @ np.linalg.solve(model.mass_matrix(q0), J0.T))
        self.D = 2.0 * robot.cart_damping_ratio * np.sqrt(self.K * np.diag(Lam))
        self.kn = robot.nullspace_stiffness
        self.dn = 2.0 * math.sqrt(self.kn * 0.1)
        self.tau_max = np.asarray(robot.tau_max, float)
        self.q_null = q0.copy()
        # the kernel's limits: the translational error (m) at force_limit, the moment's
        # axis (B) and bound (N m); a negative limit is no limit
        self._e_max = -1.0 if force_limit is None else float(force_limit / self.K[0])
        self._axis, self._m_max = (np.zeros(3), -1.0) if moment_limit is None else (
            np.asarray(moment_limit[0], float), float(moment_limit[1]))
        # integral action: rows [axis, gain, limit, value] of each translational axis with a gain
        self._int, self._dt = np.zeros((0, 4)), 0.0
        if integral is not None:
            gains, limits, self._dt = integral
            self._int = np.array([[i, float(g), float(m), 0.0] for i, (g, m) in enumerate(zip(gains, limits))
                                  if g != 0.0]).reshape(-1, 4)
        self.saturated = False
        self._zero6 = np.zeros(6)

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """(cfg, integ): the constants of the law packed for the fused control cycle
        (framework.control.kernel ``measure``/``act``: offset flag, offset m, K, D, k_n,
        d_n, force-limit error m, moment axis, moment limit N m, dt s, tau_max N m) and
        the integral action's rows, the same array ``torque`` updates."""
        cfg = np.concatenate(([0.0 if self.offset is None else 1.0],
                              np.zeros(3) if self.offset is None else self.offset, self.K, self.D,
                              [self.kn, self.dn, self._e_max], self._axis, [self._m_max, self._dt], self.tau_max))
        return cfg.astype(float), self._int

    def fused_control(self, S, cfg, integ):
        """The fused cycle's ``control(k, state, target, tau, ROWS)`` on the state array
        ``S`` (framework.control.rollout): ``kernel.act`` into ``tau`` and row k."""
        zero6, q_null = self._zero6, self.q_null

        def control(k, state, target, tau, ROWS):
            v, posture = target.velocity, target.posture
            self.saturated = act(k, S, cfg, integ, target.position, target.orientation, zero6 if v is None else v,
                                 v is not None, q_null if posture is None else posture, tau, ROWS)
        return control

    def read(self, inputs) -> ControlState:
        """ControlState at the control point from the Sim's ``control_inputs()`` tuple
        (q, dq, pose of E, Jacobian at E, bias); new arrays where the point is shifted."""
        q, dq, pose, J, b = inputs
        if self.offset is None:
            return ControlState(q, dq, pose, J, b)
        P, JP = np.empty(7), np.empty(J.shape)
        shift_point(pose, J, self.offset, P, JP)
        return ControlState(q, dq, P, JP, b)

    def torque(self, state: ControlState, target: Target, out: np.ndarray | None = None) -> np.ndarray:
        """Joint torques (dof,) N m, clipped to ``tau_max``, into ``out`` where given."""
        q, dq, pose, J, b = state
        tau = np.empty(len(q)) if out is None else out
        v, posture = target.velocity, target.posture
        self.saturated = impedance_torque(
            q, dq, pose, J, b, target.position, target.orientation, self._zero6 if v is None else v, v is not None,
            self.q_null if posture is None else posture, self.K, self.D, self.kn, self.dn, self.tau_max,
            self._e_max, self._axis, self._m_max, self._int, self._dt, tau)
        return tau
