"""The joint-space position servo of a rigid industrial arm (a Stäubli TX90 under its
CS8 controller, a UR or a Franka commanded in joint positions), beside the Cartesian
impedance controller (framework.control.impedance) for skills that need one.

Law (joint space, every arm joint c)

    tau_c = kp_c (q_des_c - q_c) + kd_c (dq_des_c - dq_c) + b_c(q, dq)

clipped to the robot's ``tau_max``; ``b`` the *model*'s bias torques (Coriolis,
centrifugal, gravity: the feed-forward a servo drive computes from its model, masses
off by ``robot.model_error``). Gains from a bandwidth: kp_c = w^2 M_cc(q0), kd_c =
2 zeta w M_cc(q0), w = 2 pi ``bandwidth`` (Hz), M the model's joint inertia at the start
posture, so every joint answers like a critically damped (zeta = 1) second-order
system of that natural frequency. A push on the tool then shows in the joint torques
(the servo's effort against it, J^T F at rest) while the arm barely gives way (the
deflection is J^T F / kp).

The per-cycle arithmetic is compiled (``kernel.servo_torque``, ``kernel.act_servo``);
``read``/``torque`` serve a Sim without the fused cycle's hook (framework.control.rollout).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from framework.control.impedance import ControlState
from framework.control.kernel import act_servo, servo_torque

#: Hz, the servo bandwidth of a robot that states none (``servo_bandwidth``): an estimate
#: for a stiff industrial position servo (joint loops of a few to tens of Hz)
DEFAULT_BANDWIDTH = 20.0


@dataclass
class JointTarget:
    """The set-point of one cycle of the joint servo: positions ``q`` (dof,) rad and
    optional velocities ``dq`` (dof,) rad/s fed forward (None: zero)."""

    q: np.ndarray
    dq: np.ndarray | None = None


class JointServo:
    """Joint position servo of ``robot`` whose gains are computed on its *model*
    (``model.mass_matrix`` at ``q0``, rad). ``bandwidth`` Hz and ``damping_ratio``
    default to the robot's ``servo_bandwidth`` and ``servo_damping_ratio`` where it has
    them, else ``DEFAULT_BANDWIDTH`` and 1."""

    def __init__(self, robot, model, q0, *, bandwidth: float | None = None, damping_ratio: float | None = None):
        f = bandwidth if bandwidth is not None else getattr(robot, "servo_bandwidth", DEFAULT_BANDWIDTH)
        zeta = damping_ratio if damping_ratio is not None else getattr(robot, "servo_damping_ratio", 1.0)
        w = 2.0 * math.pi * float(f)
        m = np.diag(model.mass_matrix(np.asarray(q0, float))).copy()
        self.kp, self.kd = w * w * m, 2.0 * float(zeta) * w * m
        self.tau_max = np.asarray(robot.tau_max, float)
        self.gains = np.ascontiguousarray(np.stack((self.kp, self.kd, self.tau_max)))
        self._zero = np.zeros(len(m))
        self.saturated = False

    def packed(self):
        """(cfg, gains): the measure step's layout (no control-point offset) and the
        servo's rows kp, kd, tau_max."""
        cfg = np.zeros(24 + len(self.tau_max))
        cfg[24:] = self.tau_max
        return cfg, self.gains

    def fused_control(self, S, cfg, gains):
        """The fused cycle's ``control(k, state, target, tau, ROWS)`` on the state array
        ``S`` (framework.control.rollout)."""
        zero = self._zero

        def control(k, state, target, tau, ROWS):
            act_servo(k, S, gains, target.q, zero if target.dq is None else target.dq, tau, ROWS)
        return control

    def read(self, inputs) -> ControlState:
        """ControlState from the Sim's ``control_inputs()`` (q, dq, pose, J, bias)."""
        return ControlState(*inputs)

    def torque(self, state, target: JointTarget, out: np.ndarray | None = None) -> np.ndarray:
        """Joint torques (dof,) N m, clipped to ``tau_max``, into ``out`` where given."""
        q, dq, _, _, b = state
        tau = np.empty(len(q)) if out is None else out
        servo_torque(q, dq, b, np.asarray(target.q, float), self._zero if target.dq is None else target.dq,
                     self.kp, self.kd, self.tau_max, tau)
        return tau
