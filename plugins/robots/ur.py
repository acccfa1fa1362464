"""Universal Robots UR5e and UR10e (e-Series): 6 revolute joints, 500 Hz RTDE rate
(ur_rtde receive interface), each with a Robotiq-2F-85-like parallel gripper.

Model: ``plugins/robots/models/ur5e.urdf`` / ``ur10e.urdf``, written by
``plugins/robots/urdf_writer.py`` from Universal Robots' published DH parameters, link
masses, centres of mass and inertias, with primitive geometry. The base frame B is DH
frame 0 (the controller's base frame); the ``flange`` frame is DH frame 6 (z out of the
flange) and the ``ee`` TCP sits 0.15 m further along that z between the finger pads, with
the flange's orientation. The simulation treats the URDF as the *true* robot; estimation
uses the backend's copy perturbed by ``model_error``.

Sensing: the UR5e has a built-in flange force/torque sensor (``ft_E``); the UR10e is
modelled *without* one (the project's choice; the real UR10e has one too): its wrench is
estimated from the joint currents through the modelled dynamics, as on UR's CB-series.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from framework.interfaces import Recording, Robot
from framework.params import in_range, non_negative, one_of, positive
from plugins.robots.impedance import FT_SENSOR_RULES, IMPEDANCE_RULES
from plugins.robots.estimation import external_torque, wrench_from_joint_torque, wrist_ft_signals
from plugins.robots.urdf_writer import GRIPPER, UR_JOINTS, model_path


class _UR(Robot):
    """Description shared by the e-Series models (see the module docstring)."""

    dof: ClassVar[int] = 6
    control_rate: ClassVar[float] = 500.0  # Hz, RTDE on e-Series (ur_rtde receive interface)
    model: ClassVar[str]

    arm_joints: ClassVar[tuple[str, ...]] = tuple(f"{n}_joint" for n in UR_JOINTS)
    finger_joints: ClassVar[tuple[str, ...]] = ("finger_left_joint", "finger_right_joint")
    #: "ee": TCP between the finger pads, flange orientation; "flange": DH frame 6
    frames: ClassVar[dict[str, str]] = {"ee": "ee", "flange": "flange", "palm": "gripper_palm"}
    ee_frame: ClassVar[str] = "ee"
    contact_links: ClassVar[tuple[str, ...]] = ("gripper_palm", "finger_left", "finger_right")
    #: per finger 0..0.0425 m: the Robotiq 2F-85's 85 mm stroke
    finger_max: ClassVar[float] = GRIPPER["stroke"] / 2
    #: N, the 2F-85's maximum grip force (datasheet: 20-235 N)
    grasp_force: ClassVar[float] = GRIPPER["force"]
    #: TCP distance from the flange along its z, m (gripper estimate, urdf_writer.GRIPPER)
    tcp_offset: ClassVar[float] = GRIPPER["tcp"]

    def urdf_path(self) -> str:
        return model_path(self.model)


class UR5e(_UR):
    """UR5e with its built-in flange force/torque sensor and a Cartesian impedance
    controller (joint torque control at 500 Hz).

    Parameters (SI units):
        force_noise_std: std of the white noise on each force axis of the flange sensor, N.
            UR5e built-in sensor: range +-50 N, precision +-3.5 N, accuracy +-4.0 N
            (torque: +-10 N m, +-0.2 N m, +-0.3 N m), the datasheet figures as tabled in
            Li et al., "Trajectory-aware feedforward admittance control", 2025, Table 2,
            for a UR5e at 500 Hz; we read "precision" as a +-2 sigma band, so 1.75 N.
        torque_noise_std: same for each moment axis, N m (datasheet torque precision
            0.2 N m -> 0.1 N m).
        force_bias_std: std of the per-trial constant offset of each force axis, N
            (datasheet force accuracy 4.0 N read as 2 sigma -> 2.0 N); the unloaded
            baseline removes it from ``wrench_B``, not from the raw ``ft_E``.
        torque_bias_std: same for moments, N m (accuracy 0.3 N m -> 0.15 N m).
        model_error: relative std of the link mass/inertia perturbation of the model used
            for control (drawn per trial from the seed).
        cart_stiffness_trans, cart_stiffness_rot: Cartesian impedance stiffness, N/m and
            N m/rad. 3000 N/m: the peg task's 15 N push and sliding friction need it
            against the 5 % model error (1500 N/m left the peg on the chamfer in pybullet;
            4000 N/m went unstable on the UR10e at 500 Hz).
        cart_damping_ratio: damping ratio of each Cartesian axis (1 = critical).
        nullspace_stiffness: joint stiffness towards the start posture in the null space,
            N m/rad.
        calibration_time: unloaded standstill averaged for the sensor baseline, s.

    Signals: q, dq, pose_B_E (TCP), ft_E (the raw sensor wrench in the flange frame:
    the load the tool puts on the sensor, moment about the flange origin, including the
    tool's weight, bias and noise) and wrench_B (the same in B axes with the moment
    about the TCP, minus the unloaded baseline: the wrench the environment exerts on
    the tool; pressing down gives +F_z). Joint currents are not modelled for the UR5e.
    """

    plugin_name: ClassVar[str] = "ur5e"
    model: ClassVar[str] = "ur5e"
    capabilities: ClassVar[tuple[str, ...]] = ("gripper", "flange_ft")
    provides: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "ft_E", "wrench_B")
    #: the sensor sits between wrist_3 and the flange: what this fixed joint transmits
    ft_joint: ClassVar[str | None] = "flange_joint"
    tau_max: ClassVar[tuple[float, ...]] = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)  # N m, joint_limits.yaml
    #: rad: TCP 0.05 m above work_point, pointing down (E axes: x along x_B, z along -z_B),
    #: elbow up, arm reaching towards +x of B
    home: ClassVar[tuple[float, ...]] = (2.841, -1.696, 1.913, -1.788, -1.571, -1.872)
    #: m in B: where tasks put the scene (TCP above it, pointing down)
    work_point: ClassVar[tuple[float, float, float]] = (0.45, 0.0, 0.2)

    #: mounted on a wall or a ceiling: (where W's work point lies in B (m), home (rad): the
    #: TCP there with the tool along gravity; IK solutions from the table home with reach
    #: 6 cm around them in every direction)
    mounted: ClassVar[dict] = {
        "wall": ((0.5, 0.0, 0.35), (2.58, -1.544, 2.578, -4.176, -1.009, -1.571)),
        "ceiling": ((0.35, 0.0, 0.35), (2.751, -0.879, 2.57, -3.262, -4.712, -1.18)),
    }

    param_rules = {**FT_SENSOR_RULES, **IMPEDANCE_RULES, "mounting": one_of("table", "wall", "ceiling")}

    def __init__(self, force_noise_std: float = 1.75, torque_noise_std: float = 0.1, force_bias_std: float = 2.0,
                 torque_bias_std: float = 0.15, model_error: float = 0.05, cart_stiffness_trans: float = 3000.0,
                 cart_stiffness_rot: float = 100.0, cart_damping_ratio: float = 1.0, nullspace_stiffness: float = 5.0,
                 calibration_time: float = 0.2, mounting: str = "table"):
        self._store_params(locals())
        self._mount()

    def signals(self, rec: Recording, model, rng: np.random.Generator) -> dict[str, np.ndarray]:
        return wrist_ft_signals(self, rec, rng)


class UR10e(_UR):
    """UR10e without a flange sensor: the wrench is estimated from the joint currents
    through the *modelled* dynamics (TPEM eq. 3 and 4), noisier than the UR5e's sensor.

    Joint currents: current = tau / k_t + noise, with k_t the joint-side torque constants
    ``torque_constants`` (N m/A). These are *estimates*: motor constants of about 0.1 N m/A
    times the 101:1 harmonic drives UR uses, scaled up for the larger base and shoulder
    drives; UR publishes none. The controller turns currents back into torque with its
    nominal constants while the drives' true constants differ by ``torque_constant_error``.

    Parameters (SI units):
        current_noise_std: std of the white noise of each joint current reading, A. An
            estimate that lumps what the model omits (joint friction, cogging, current
            ripple) into white noise, chosen so that the estimated TCP force scatters by
            about +-10 N (2 sigma; about 4.5 N std per axis measured here) at standstill, the precision Universal Robots gave for the
            current-based TCP force of its CB-series arms (UR forum, "Internal Force Sensor
            properties", a UR answer: force +-10 N, torque +-5 N m).
        torque_constant_error: relative std of each drive's true torque constant around
            the nominal one the controller uses (drawn per trial). An estimate.
        model_error: relative std of the link mass/inertia perturbation of the model used
            for estimation and control (drawn per trial from the seed).
        cart_stiffness_trans, cart_stiffness_rot: Cartesian impedance stiffness, N/m and
            N m/rad (3000 N/m as for the UR5e: lower left the peg on the chamfer with the
            heavier arm's model error; 4000 N/m went unstable at 500 Hz).
        cart_damping_ratio: damping ratio of each Cartesian axis (1 = critical).
        nullspace_stiffness: joint stiffness towards the start posture in the null space,
            N m/rad.
        calibration_time: unloaded standstill whose mean estimate is subtracted, s.
        estimate_cutoff: cut-off of the first-order low-pass on the external-torque
            estimate, Hz.

    Signals: q, dq, pose_B_E (TCP), current (A, per joint), tau_ext (N m: model
    dynamics minus the torque from the currents, filtered, baseline removed) and
    wrench_B ((J J^T)^-1 J tau_ext at the TCP, B axes; pressing down gives +F_z).
    """

    plugin_name: ClassVar[str] = "ur10e"
    model: ClassVar[str] = "ur10e"
    capabilities: ClassVar[tuple[str, ...]] = ("gripper", "joint_current")
    provides: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "current", "tau_ext", "wrench_B")
    ft_joint: ClassVar[str | None] = None
    tau_max: ClassVar[tuple[float, ...]] = (330.0, 330.0, 150.0, 56.0, 56.0, 56.0)  # N m, joint_limits.yaml
    #: N m/A, joint side: estimates (see the class docstring)
    torque_constants: ClassVar[tuple[float, ...]] = (13.0, 13.0, 10.0, 8.0, 8.0, 8.0)
    #: rad: TCP 0.05 m above work_point, pointing down (E axes: x along x_B, z along -z_B),
    #: elbow up, arm reaching towards +x of B
    home: ClassVar[tuple[float, ...]] = (2.847, -1.647, 2.149, -2.073, -1.571, -1.865)
    work_point: ClassVar[tuple[float, float, float]] = (0.6, 0.0, 0.2)

    #: mounted on a wall or a ceiling (as the UR5e's)
    mounted: ClassVar[dict] = {
        "wall": ((0.6, 0.0, 0.3), (2.592, -1.188, 2.662, -4.615, -1.021, -1.571)),
        "ceiling": ((0.55, 0.0, 0.3), (2.819, -0.762, 2.405, -3.214, -4.712, -1.249)),
    }

    param_rules = {"current_noise_std": non_negative, "torque_constant_error": in_range(0.0, 0.3), **IMPEDANCE_RULES,
                   "estimate_cutoff": positive, "mounting": one_of("table", "wall", "ceiling")}

    def __init__(self, current_noise_std: float = 0.5, torque_constant_error: float = 0.02, model_error: float = 0.05,
                 cart_stiffness_trans: float = 3000.0, cart_stiffness_rot: float = 150.0,
                 cart_damping_ratio: float = 1.0, nullspace_stiffness: float = 10.0, calibration_time: float = 0.2,
                 estimate_cutoff: float = 20.0, mounting: str = "table"):
        self._store_params(locals())
        self._mount()

    def signals(self, rec: Recording, model, rng: np.random.Generator) -> dict[str, np.ndarray]:
        kt = np.asarray(self.torque_constants, float)
        kt_true = kt * (1.0 + self.torque_constant_error * rng.standard_normal(self.dof))
        current = rec.tau_cmd / kt_true + rng.normal(0.0, self.current_noise_std, rec.tau_cmd.shape)
        tau_from_current = current * kt
        tau_ext = external_torque(model, rec.q, rec.dq, tau_from_current, rec.dt, self.estimate_cutoff,
                                  rec.calibration)
        s = rec.record
        return {"q": rec.q[s], "dq": rec.dq[s], "pose_B_E": rec.pose[s], "current": current[s],
                "tau_ext": tau_ext[s], "wrench_B": wrench_from_joint_torque(rec.jacobian[s], tau_ext[s])}
