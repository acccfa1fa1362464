"""Franka Emika Panda (FR3's predecessor): 7 torque-controlled joints with link-side
joint torque sensors, a two-finger parallel gripper and the 1 kHz FCI control rate.

Model: ``franka_panda/panda.urdf`` shipped inside the pybullet wheel (pybullet_data).
Its masses are rough (2.7, 2.73, 2.04, 2.08, 3, 1.3, 0.2 kg, every inertia 0.1 kg m^2)
compared with the identified ones (Gaz et al., RA-L 2019); the simulation treats the URDF
as the *true* robot and the estimator uses a copy perturbed by ``model_error``.
"""
from __future__ import annotations

import math
from typing import ClassVar

from framework.interfaces import Robot
from framework.params import non_negative, one_of, positive
from plugins.robots.impedance import IMPEDANCE_RULES
from plugins.robots.estimation import external_torque, wrench_from_joint_torque


class Franka(Robot):
    """Franka Emika Panda with joint torque sensing and a Cartesian impedance controller.

    Parameters (SI units):
        torque_noise_std: std of the white noise of each joint torque sensor, N m. An
            estimate: Franka publishes no per-joint noise figure; its datasheet gives the
            end-effector force resolution < 0.05 N and a torque resolution < 0.02 N m, and
            logged tau_J of a standing Panda shows a few hundredths of a N m.
        torque_bias_std: std of the constant per-joint offset of the torque sensors, N m
            (drawn once per trial). An estimate of uncalibrated sensor offsets; removed by
            the unloaded-baseline calibration before each skill, as in the TPEM paper.
        model_error: relative std of the perturbation of every link mass and inertia in
            the *model* used for estimation and control (drawn per trial from the seed).
        cart_stiffness_trans: Cartesian impedance translational stiffness, N/m (libfranka's
            cartesian_impedance_control example uses 150-3000 N/m).
        cart_stiffness_rot: rotational stiffness, N m/rad.
        cart_damping_ratio: damping ratio of each Cartesian axis; 1 = critically damped
            with respect to the operational-space inertia at the start of the skill.
        nullspace_stiffness: joint stiffness towards the home configuration inside the
            null space of the end-effector task, N m/rad.
        calibration_time: duration of the unloaded standstill whose mean external-torque
            estimate is subtracted afterwards (bias calibration), s.
        estimate_cutoff: cut-off of the first-order low-pass on the external-torque
            estimate, Hz (libfranka's tau_ext_hat_filtered is low-passed likewise).

    Signals: q, dq, tau (measured joint torque = applied + bias + noise), tau_ext
    (TPEM eq. 3 from the modelled dynamics, filtered, baseline removed), pose_B_E and
    wrench_B (TPEM eq. 4, as libfranka's O_F_ext_hat_K).
    """

    plugin_name: ClassVar[str] = "franka"
    dof: ClassVar[int] = 7
    control_rate: ClassVar[float] = 1000.0
    capabilities: ClassVar[tuple[str, ...]] = ("gripper", "joint_torque")
    provides: ClassVar[tuple[str, ...]] = ("q", "dq", "tau", "tau_ext", "pose_B_E", "wrench_B")

    # -- description used by backends ---------------------------------------------------
    #: URDF path relative to pybullet_data's folder
    urdf: ClassVar[str] = "franka_panda/panda.urdf"
    arm_joints: ClassVar[tuple[str, ...]] = tuple(f"panda_joint{i}" for i in range(1, 8))
    finger_joints: ClassVar[tuple[str, ...]] = ("panda_finger_joint1", "panda_finger_joint2")
    #: link frames by name; "ee" is the TCP midway between the fingertips (z along the
    #: fingers, 0.105 m below the hand), the default frame of every query
    frames: ClassVar[dict[str, str]] = {
        "ee": "panda_grasptarget",
        "flange": "panda_link8",
        "hand": "panda_hand",
    }
    ee_frame: ClassVar[str] = "ee"
    #: links that may touch the scene; the others get no collision shape in the
    #: simulation (saves broad-phase time; the arm links stay far from the workpieces)
    contact_links: ClassVar[tuple[str, ...]] = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
    #: libfranka's "ready" configuration: hand pointing down in front of the robot, rad
    home: ClassVar[tuple[float, ...]] = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)
    #: joint torque limits, N m (Franka datasheet)
    tau_max: ClassVar[tuple[float, ...]] = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
    #: gripper: each finger travels 0..0.04 m, continuous grasp force up to 70 N (datasheet)
    finger_max: ClassVar[float] = 0.04
    grasp_force: ClassVar[float] = 70.0

    #: mounted on a wall or a ceiling: (where W's work point lies in B (m), home (rad): the
    #: TCP there with the tool along gravity; joint-limit-respecting IK solutions from the
    #: table home, chosen with reach 6 cm around them in every direction)
    mounted: ClassVar[dict] = {
        "wall": ((0.4, 0.0, 0.8), (0.0, -0.87, 0.0, -2.363, 0.0, 3.063, 0.785)),
        "ceiling": ((0.6, 0.0, 0.4), (0.758, 1.019, -0.758, -1.869, -2.071, 0.73, 1.426)),
    }

    param_rules = {"torque_noise_std": non_negative, "torque_bias_std": non_negative, **IMPEDANCE_RULES,
                   "estimate_cutoff": positive, "mounting": one_of("table", "wall", "ceiling")}

    def __init__(self, torque_noise_std: float = 0.03, torque_bias_std: float = 0.2, model_error: float = 0.05,
                 cart_stiffness_trans: float = 2000.0, cart_stiffness_rot: float = 150.0,
                 cart_damping_ratio: float = 1.0, nullspace_stiffness: float = 5.0, calibration_time: float = 0.2,
                 estimate_cutoff: float = 50.0, mounting: str = "table"):
        self._store_params(locals())
        self._mount()

    #: a point in B the TCP reaches pointing down, in front of the robot (m)
    work_point: ClassVar[tuple[float, float, float]] = (0.45, 0.0, 0.2)

    def urdf_path(self) -> str:
        import os

        import pybullet_data

        return os.path.join(pybullet_data.getDataPath(), self.urdf)

    def signals(self, rec, model, rng):
        bias = rng.normal(0.0, self.torque_bias_std, self.dof)
        tau = rec.tau_cmd + bias + rng.normal(0.0, self.torque_noise_std, rec.tau_cmd.shape)
        tau_ext = external_torque(model, rec.q, rec.dq, tau, rec.dt, self.estimate_cutoff, rec.calibration)
        r = rec.record
        return {
            "q": rec.q[r], "dq": rec.dq[r], "tau": tau[r], "tau_ext": tau_ext[r],
            "pose_B_E": rec.pose[r], "wrench_B": wrench_from_joint_torque(rec.jacobian[r], tau_ext[r]),
        }
