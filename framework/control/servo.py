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
system of that natural frequency.

Diagonal gains on a coupled arm: the closed loop's modes are those of M^-1 K, not of
each joint alone. Where two joint axes lie nearly in line (the Franka's 1 and 3, 5 and
7) the mode turning them against each other has little inertia, and the damping gain
removes more than the mode's whole velocity in one control cycle: the discrete loop
chatters (measured, Franka on pybullet at 20 Hz and 1 kHz: the largest eigenvalue of
M^-1 K_d times the period was 2.2, and holding still the torques of joints 1, 3, 5
and 7 swung by 9-15 N m). So both gains are scaled by one factor (the bandwidth
lowered, the damping ratio kept) until that product is at most ``MAX_DAMPING_STEP``;
``scaled`` is the factor (1: the robot's bandwidth as it states it). A push on the tool then shows in the joint torques
(the servo's effort against it, J^T F at rest) while the arm barely gives way (the
deflection is J^T F / kp).

The per-cycle arithmetic is compiled (``kernel.servo_torque``, ``kernel.act_servo``);
``read``/``torque`` serve a Sim without the fused cycle's hook (framework.control.rollout).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from framework.control.impedance import ControlState
from framework.control.kernel import act_servo, servo_torque

#: Hz, the servo bandwidth of a robot that states none (``servo_bandwidth``): an estimate
#: for a stiff industrial position servo (joint loops of a few to tens of Hz)
DEFAULT_BANDWIDTH = 20.0
#: the largest eigenvalue of M^-1 K_d times the control period the gains may give (module
#: docstring): explicit damping is unstable beyond 2; at 1 a mode's velocity is removed in one
#: cycle. The TX90 at its 50 Hz gives 0.89 (kept as it is), the Franka 2.2 and the UR5e 1.3
MAX_DAMPING_STEP = 1.0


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
    them, else ``DEFAULT_BANDWIDTH`` and 1. ``postures`` (rad), for a servo that must
    hold over a session visiting them: each joint's gains the least over ``q0`` and them
    (where its inertia M_cc is smallest, as a drive tuned to stay stable over its
    workspace), and the damping step bounded at every one of them."""

    def __init__(self, robot, model, q0, *, bandwidth: float | None = None, damping_ratio: float | None = None,
                 postures=()):
        f = bandwidth if bandwidth is not None else getattr(robot, "servo_bandwidth", DEFAULT_BANDWIDTH)
        zeta = damping_ratio if damping_ratio is not None else getattr(robot, "servo_damping_ratio", 1.0)
        w = 2.0 * math.pi * float(f)
        Ms = [np.asarray(model.mass_matrix(np.asarray(q, float)), float) for q in [q0, *postures]]
        m = np.min([np.diag(M) for M in Ms], axis=0)
        self.kp, self.kd = w * w * m, 2.0 * float(zeta) * w * m
        # the coupled modes' damping step at the control period (module docstring)
        step = max(float(scipy.linalg.eigh(np.diag(self.kd), M, eigvals_only=True)[-1]) for M in Ms)
        self.scaled = min(1.0, MAX_DAMPING_STEP * float(robot.control_rate) / step)
        self.kp *= self.scaled ** 2
        self.kd *= self.scaled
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
