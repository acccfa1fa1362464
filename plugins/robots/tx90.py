"""Stäubli TX90: a 6-axis industrial arm with rigid, position-servoed joints (no joint
torque sensors, no force sensor, no gripper here), CS8 controller.

Model: ``plugins/robots/models/tx90.urdf`` from ``plugins/robots/urdf_writer.py``: joint
origins, axes, limits, speeds and efforts as published (ROS-Industrial
staubli_tx90_support, Stäubli's manual), CAD link masses; the centres of mass
and inertias are *estimates* (solid cylinders). The flange frame is link_6's frame,
0.100 m beyond the wrist centre; ``ee`` is the flange (no tool).

Rates: the CS8 trajectory cycle is about 4 ms (250 Hz; VAL3 manuals, rate not
confirmed), and its drives close their position loops faster than that; the control rate
simulated here is 1 kHz, the servo's loop (an estimate: a joint PD run at the 4 ms cycle
is stable only up to about 20 Hz of bandwidth, which left the wrist soft, 1.9 mm of give
under 45 N at the flange; at 1 kHz the 50 Hz default gives 0.3 mm). The Softbot paper
streams the state at 25 Hz (``stream_rate``): the signals are every k-th control sample.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from framework.errors import ConfigError
from framework.interfaces import Recording, Robot
from framework.params import non_negative, positive
from plugins.robots.impedance import IMPEDANCE_RULES
from plugins.robots.urdf_writer import TX90 as _SPEC
from plugins.robots.urdf_writer import model_path


class TX90(Robot):
    """Stäubli TX90, a rigid servo arm: it reports joint positions, velocities and motor
    torques and its flange pose and velocity, streamed at ``stream_rate``. It has no
    force sensor (``wrench_B`` is not given: features that need it refuse its trials)
    and no gripper (tasks that grasp refuse it).

    Parameters (SI units):
        torque_noise_rel: std of the white noise of each reported motor torque, as a share
            of that joint's rated effort. An estimate (Stäubli publishes no figure): motor
            torques are computed from the drive currents, a few tenths of a percent of the
            rating.
        model_error: relative std of the link mass/inertia perturbation of the model used
            for control (drawn per trial from the seed).
        cart_stiffness_trans, cart_stiffness_rot: stiffness of the Cartesian controller
            the tasks run, N/m and N m/rad: high, to behave like the stiff position servo
            of the real arm (an estimate of its servo stiffness at the tool).
        cart_damping_ratio: damping ratio of each Cartesian axis (1 = critical).
        nullspace_stiffness: joint stiffness towards the start posture in the null space,
            N m/rad.
        calibration_time: unloaded standstill before a skill, s.
        stream_rate: rate of the streamed signals, Hz (Softbot paper: 25 Hz); must divide
            the 1 kHz control rate.
        servo_bandwidth, servo_damping_ratio: the joint position servo
            (framework.control.servo.JointServo) that tasks commanding joint positions run
            (``leadthrough``): natural frequency (Hz) and damping ratio of every joint.
            An estimate: 50 Hz gives about 0.3 mm of give under 45 N at the flange at the
            home posture (joint gains from the link inertias, which omit the motors'); 80
            Hz oscillated at the 1 kHz cycle. The CS8's servo gains are not published.
        coulomb_friction_rel, viscous_friction_rel, friction_speed: the drive friction
            the reported motor torque carries (the engines simulate no joint friction,
            and under the stiff servo the motion is the same whether or not they do):
            tau_reported = tau_cmd + Fc tanh(dq / v_s) + Fv dq + noise per joint, with
            Fc = ``coulomb_friction_rel`` x rated effort (N m), Fv =
            ``viscous_friction_rel`` x rated effort per rad/s (N m s/rad) and v_s =
            ``friction_speed`` (rad/s, the width of the smoothed stiction step).
            Estimates: industrial gear friction is a few percent of the rated torque
            (Stäubli publishes no figure); 2 % Coulomb, 1 % per rad/s viscous, 0.02 rad/s.

    Signals (at stream_rate; key ``__t__`` gives their times from the record start, s):
    q, dq (6), tau (6, motor torque = applied + drive friction + noise, N m), pose_B_E (flange pose in B)
    and twist_B (flange linear then angular velocity in B, m/s and rad/s).
    """

    plugin_name: ClassVar[str] = "tx90"
    dof: ClassVar[int] = 6
    control_rate: ClassVar[float] = 1000.0  # Hz, the drives' position loop (the CS8 trajectory cycle is 4 ms)
    capabilities: ClassVar[tuple[str, ...]] = ("joint_torque", "flange_pose")
    provides: ClassVar[tuple[str, ...]] = ("q", "dq", "tau", "pose_B_E", "twist_B")

    arm_joints: ClassVar[tuple[str, ...]] = tuple(f"joint_{i}" for i in range(1, 7))
    finger_joints: ClassVar[tuple[str, ...]] = ()
    frames: ClassVar[dict[str, str]] = {"ee": "ee", "flange": "flange"}
    ee_frame: ClassVar[str] = "ee"
    contact_links: ClassVar[tuple[str, ...]] = ("link_6",)
    #: rad: flange 0.05 m above work_point, pointing down (E axes: x along x_B, z along
    #: -z_B), elbow up, in front of the robot (+x of B)
    home: ClassVar[tuple[float, ...]] = (-0.083, 0.753, 1.738, 0.0, 0.651, 3.058)
    tau_max: ClassVar[tuple[float, ...]] = tuple(_SPEC["efforts"])  # N m (staubli_tx90_support)
    finger_max: ClassVar[float] = 0.0
    grasp_force: ClassVar[float] = 0.0
    ft_joint: ClassVar[str | None] = None
    #: m in B: reachable with the flange pointing down
    work_point: ClassVar[tuple[float, float, float]] = (0.6, 0.0, 0.3)

    param_rules = {"torque_noise_rel": non_negative, **IMPEDANCE_RULES, "stream_rate": positive,
                   "servo_bandwidth": positive, "servo_damping_ratio": positive,
                   "coulomb_friction_rel": non_negative, "viscous_friction_rel": non_negative,
                   "friction_speed": positive}

    def __init__(self, torque_noise_rel: float = 0.003, model_error: float = 0.05,
                 cart_stiffness_trans: float = 10000.0, cart_stiffness_rot: float = 1000.0,
                 cart_damping_ratio: float = 1.0, nullspace_stiffness: float = 20.0, calibration_time: float = 0.2,
                 stream_rate: float = 25.0, servo_bandwidth: float = 50.0, servo_damping_ratio: float = 1.0,
                 coulomb_friction_rel: float = 0.02, viscous_friction_rel: float = 0.01, friction_speed: float = 0.02):
        self._store_params(locals())

    def _validate_extra(self) -> None:
        k = self.control_rate / self.stream_rate
        if k < 1 - 1e-9 or abs(k - round(k)) > 1e-9:
            raise ConfigError(
                f"tx90: stream_rate={self.stream_rate!r} is invalid; allowed: {self.control_rate:g} Hz "
                f"divided by a whole number (1000, 500, ..., 25, ...)")

    @property
    def stream_step(self) -> int:
        """Control cycles per streamed sample."""
        return int(round(self.control_rate / self.stream_rate))

    def friction_torque(self, dq) -> np.ndarray:
        """The drive friction (N m) at joint speeds ``dq`` (..., 6) rad/s: Fc tanh(dq /
        v_s) + Fv dq (see the parameters)."""
        rated = np.asarray(self.tau_max, float)
        dq = np.asarray(dq, float)
        return (self.coulomb_friction_rel * rated * np.tanh(dq / self.friction_speed)
                + self.viscous_friction_rel * rated * dq)

    def urdf_path(self) -> str:
        return model_path("tx90")

    def signals(self, rec: Recording, model, rng: np.random.Generator) -> dict[str, np.ndarray]:
        self.validate()
        rated = np.asarray(self.tau_max, float)
        sigma = self.torque_noise_rel * rated
        tau = rec.tau_cmd + self.friction_torque(rec.dq) + rng.normal(0.0, 1.0, rec.tau_cmd.shape) * sigma
        idx = np.arange(len(rec.q))[rec.record][:: self.stream_step]
        twist = np.einsum("nij,nj->ni", rec.jacobian[idx], rec.dq[idx])
        return {
            "q": rec.q[idx], "dq": rec.dq[idx], "tau": tau[idx], "pose_B_E": rec.pose[idx], "twist_B": twist,
            "__t__": (idx - idx[0]) * rec.dt if len(idx) else np.zeros(0),
        }


