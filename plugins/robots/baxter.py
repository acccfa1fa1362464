"""Rethink Robotics Baxter, right arm: 7 revolute joints driven through series elastic
actuators, the electric parallel gripper (two prismatic fingers), a wrist 6-axis
force/torque sensor between the hand and the gripper, and a 4 x 7 taxel pressure array
on each finger pad.

Control rate 500 Hz: the Baxter SDK's joint command and state topics run at 100 Hz by
default and "up to 800 Hz reliably", above a 1 kHz real-time motor loop (Rethink SDK
wiki, "Arm Control Overview"). 100 Hz is too slow for a Cartesian impedance loop
computed outside the robot: the wrist roll carries under 1e-3 kg m^2, so any useful
rotational stiffness or joint damping is unstable at 10 ms steps (checked with the
peg task's controller). The wrist sensor, a Robotiq FT 300, streams at 100 Hz (FT 300
manual, 4.4.2 "Data Stream"): ``ft_E`` holds each reading for 5 cycles.

Model: ``plugins/robots/models/baxter_right_arm.urdf``, derived by
``plugins/robots/reduce_urdf.py`` from example-robot-data's ``baxter.urdf``: the chain
from ``base`` (the base frame B, at the torso) to the gripper, with the package's
masses, centres of mass and arm inertias; the gripper's placeholder inertias
(0.01 kg m^2 on 10-20 g fingers, 2e-8 kg m^2 on the 0.3 kg gripper base) are replaced by
box estimates. The sensor's own thickness and mass are not added (the package's hand
and gripper are kept as they are). The tactile pads replace the package's round
fingertips by flat 16 x 37 mm faces.
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from scipy.special import erf

from framework.errors import ConfigError
from framework.interfaces import Recording, Robot
from framework.params import non_negative, positive
from plugins.robots.impedance import FT_SENSOR_RULES, IMPEDANCE_RULES, check_cutoff_below_nyquist
from plugins.robots.estimation import wrist_ft_signals
from plugins.robots.reduce_urdf import BAXTER as _BAXTER, BAXTER_TCP_OFFSET
from plugins.robots.urdf_writer import model_path


def taxels(points: np.ndarray, forces: np.ndarray, pad_size=(0.016, 0.028), grid=(4, 7),
           spread: float = 0.0) -> np.ndarray:
    """Pressure (Pa) on each taxel of a pad from point contacts.

    ``points`` (k, 2 or 3): contact points in the pad frame (x across, y along the
    finger; z, the normal, is ignored), m. ``forces`` (k,): normal forces, N. The pad is
    ``pad_size`` (m) centred on the origin, divided into ``grid`` = (nx, ny) taxels;
    the result (nx * ny,) is ordered x fastest: index = iy * nx + ix. Each contact's force
    spreads as a Gaussian of std ``spread`` (m; 0: onto the taxel under it) integrated
    over each taxel, renormalised over the pad, so the force of every contact inside the
    pad is kept whole; contacts outside the pad are not sensed.
    """
    nx, ny = grid
    sx, sy = pad_size
    f = np.asarray(forces, float).reshape(-1)
    out = np.zeros(nx * ny)
    if f.size == 0:
        return out
    pts = np.asarray(points, float).reshape(f.size, -1)
    inside = (np.abs(pts[:, 0]) <= sx / 2) & (np.abs(pts[:, 1]) <= sy / 2) & (f > 0)
    pts, f = pts[inside], f[inside]
    if f.size == 0:
        return out
    ex = np.linspace(-sx / 2, sx / 2, nx + 1)
    ey = np.linspace(-sy / 2, sy / 2, ny + 1)
    wx = _cell_weights(pts[:, 0], ex, spread)  # (k, nx)
    wy = _cell_weights(pts[:, 1], ey, spread)  # (k, ny)
    w = wy[:, :, None] * wx[:, None, :]  # (k, ny, nx)
    w /= w.sum(axis=(1, 2), keepdims=True)
    area = (sx / nx) * (sy / ny)
    return np.einsum("k,kyx->yx", f, w).reshape(-1) / area


def _cell_weights(x: np.ndarray, edges: np.ndarray, spread: float) -> np.ndarray:
    """(k, n) share of a Gaussian (mean x, std spread) in each of the n cells."""
    if spread <= 0:
        idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
        w = np.zeros((len(x), len(edges) - 1))
        w[np.arange(len(x)), idx] = 1.0
        return w
    cdf = 0.5 * (1.0 + erf((edges[None, :] - x[:, None]) / (spread * math.sqrt(2.0))))
    w = np.diff(cdf, axis=1)
    return np.maximum(w, 1e-300)  # a contact far into a corner keeps a non-zero share



class Baxter(Robot):
    """Baxter right arm with a wrist F/T sensor, finger tactile pads and a Cartesian
    impedance controller.

    Parameters (SI units):
        force_noise_std: std of the white noise on each force axis of the wrist sensor,
            N. Robotiq FT 300 (a 6-axis sensor made for such arms): signal noise 0.1 N
            (Robotiq's specification as listed by a sensor selection guide; the datasheet
            itself was not checked offline).
        torque_noise_std: the same for each moment axis, N m (FT 300 specification
            0.005 N m, quoted from memory: an estimate).
        force_bias_std: std of the per-trial offset of each force axis, N (estimate);
            removed from ``wrench_B`` by the unloaded baseline, not from ``ft_E``.
        torque_bias_std: the same for moments, N m (estimate).
        tactile_noise_std: std of the white noise of each taxel, Pa (estimate: about
            8 mN on a 4 x 4 mm taxel).
        tactile_spread: std of the spatial spread of a contact's pressure over the pad,
            m (estimate: the elastomer cover spreads a point load over about its
            thickness).
        model_error: relative std of the link mass/inertia perturbation of the model used
            for control (drawn per trial). 0.1: the gripper inertias are estimates.
        cart_stiffness_trans, cart_stiffness_rot: Cartesian impedance stiffness, N/m and
            N m/rad (3000 and 100, as for the UR arms: with a softer 600 and 20 the peg
            task's 15 N push held the peg on the plate by friction, which needs about
            10 mm of set-point lag at 600 N/m to slide, and the model error tilted it by
            1.5-4.5 degrees; the arm's series elasticity is not modelled).
        cart_damping_ratio: damping ratio of each Cartesian axis (1 = critical).
        nullspace_stiffness: joint stiffness towards the start posture in the null space,
            N m/rad; low, because the light wrist roll makes larger values (and their
            damping) unstable at 500 Hz.
        calibration_time: unloaded standstill averaged for the sensor baseline, s.
        estimate_cutoff: cut-off of the first-order low-pass on ``wrench_B``, Hz (below
            the 50 Hz Nyquist frequency of the sensor's 100 Hz stream).

    Signals: q, dq, pose_B_E (the grasp point between the pads), ft_E (raw sensor
    reading in the sensor frame, which has the grasp point's axes; quantised to the FT
    300's 0.01 N and 0.001 N m: its stream sends force x 100 and moment x 1000 as
    integers, manual 4.4.2), wrench_B (see ``plugins.robots.estimation.wrist_ft_signals``),
    twist_B (the grasp point's linear then angular velocity in B, m/s and rad/s, J dq: the
    end-point velocity Baxter's ``EndpointState`` reports) and,
    when the recording carries the pads' contacts, tactile_left and tactile_right
    (N, 28) pressures, Pa, ordered as ``taxels`` orders them. Without contact data
    (``rec.extra["contacts"]``, see ``tactile``) the tactile signals are omitted.
    """

    plugin_name: ClassVar[str] = "baxter"
    dof: ClassVar[int] = 7
    control_rate: ClassVar[float] = 500.0  # Hz, see the module docstring
    #: Hz, the FT 300's stream rate
    ft_rate: ClassVar[float] = 100.0
    capabilities: ClassVar[tuple[str, ...]] = ("gripper", "wrist_ft", "flange_ft", "tactile")
    provides: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "twist_B", "ft_E", "wrench_B", "tactile_left",
                                            "tactile_right")

    arm_joints: ClassVar[tuple[str, ...]] = _BAXTER["arm_joints"]
    #: both open with positive values (the right finger's package axis is flipped)
    finger_joints: ClassVar[tuple[str, ...]] = ("r_gripper_l_finger_joint", "r_gripper_r_finger_joint")
    #: "ee": between the pad centres, gripper-base axes (z out of the hand, fingers
    #: moving along y); "flange": the sensor frame (gripper base); "endpoint": the
    #: package's right_gripper frame, 15 mm beyond the pad centres
    frames: ClassVar[dict[str, str]] = {
        "ee": "right_grasp_point", "flange": "right_gripper_base_link", "hand": "right_hand_link",
        "endpoint": "right_gripper", "pad_left": "r_gripper_l_pad", "pad_right": "r_gripper_r_pad",
    }
    ee_frame: ClassVar[str] = "ee"
    contact_links: ClassVar[tuple[str, ...]] = (
        "right_gripper_base_link", "r_gripper_l_finger", "r_gripper_r_finger", "r_gripper_l_pad", "r_gripper_r_pad")
    #: the package's hand -> gripper joint: the sensor sits between hand and gripper
    ft_joint: ClassVar[str | None] = "right_gripper_base_joint"
    tcp_offset: ClassVar[float] = BAXTER_TCP_OFFSET
    #: pad links and their tactile signal names
    pads: ClassVar[dict[str, str]] = {"tactile_left": "r_gripper_l_pad", "tactile_right": "r_gripper_r_pad"}
    pad_size: ClassVar[tuple[float, float]] = _BAXTER["pad_size"]
    #: N/m and N s/m: contact stiffness and damping of the pads' elastomer cover
    #: (estimates: the 20 N grip compresses it by 0.4 mm); a grasp closes the fingers
    #: on the held body with ``grasp_force`` and these contacts carry the grip
    pad_contact_stiffness: ClassVar[float] = 5e4
    pad_contact_damping: ClassVar[float] = 50.0
    pad_grid: ClassVar[tuple[int, int]] = _BAXTER["pad_grid"]
    #: N m: the package's effort limits (shoulder and elbow 50, wrist 15); s1 adds the
    #: largest gravity torque of this model over the joint ranges (56.4 N m in 2000
    #: samples, rounded up), which the real arm's shoulder springs carry (not modelled:
    #: the controller's gravity term stands in for them)
    tau_max: ClassVar[tuple[float, ...]] = (50.0, 107.0, 50.0, 50.0, 15.0, 15.0, 15.0)
    #: m per finger, the package's prismatic range (0.020833 m)
    finger_max: ClassVar[float] = 0.020833
    #: N, the package's finger effort limit
    grasp_force: ClassVar[float] = 20.0
    #: rad: grasp point 0.05 m above work_point, pointing down (E axes: x along x_B,
    #: z along -z_B)
    #: (damped least squares within the joint limits, most margin; 0.02 mm from exact)
    home: ClassVar[tuple[float, ...]] = (0.1445, -0.3338, 0.8844, 1.4938, 2.0424, -0.9621, 0.582)
    #: m in B: in front of the right arm, 0.15 m below the torso origin
    work_point: ClassVar[tuple[float, float, float]] = (0.7, -0.3, -0.15)

    param_rules = {**FT_SENSOR_RULES, "tactile_noise_std": non_negative, "tactile_spread": non_negative,
                   **IMPEDANCE_RULES, "estimate_cutoff": positive}

    def __init__(self, force_noise_std: float = 0.1, torque_noise_std: float = 0.005, force_bias_std: float = 1.0,
                 torque_bias_std: float = 0.05, tactile_noise_std: float = 500.0, tactile_spread: float = 0.002,
                 model_error: float = 0.1, cart_stiffness_trans: float = 3000.0, cart_stiffness_rot: float = 100.0,
                 cart_damping_ratio: float = 1.0, nullspace_stiffness: float = 0.3, calibration_time: float = 0.2,
                 estimate_cutoff: float = 20.0):
        self._store_params(locals())

    def _validate_extra(self) -> None:
        check_cutoff_below_nyquist(self, self.ft_rate, " of the wrist sensor's stream")
        if self.calibration_time * self.control_rate < 2:
            raise ConfigError(f"baxter: calibration_time={self.calibration_time!r} s gives fewer than 2 samples "
                              f"at {self.control_rate} Hz")

    def urdf_path(self) -> str:
        return model_path("baxter_right_arm")

    def tactile(self, contacts, rng: np.random.Generator) -> np.ndarray:
        """(N, 28) pressures, Pa, of one pad from its per-sample contacts: a sequence of
        N pairs (points (k, 3) in the pad frame, m; normal forces (k,), N). Noise is
        white, readings are clipped at zero (a pressure taxel reads no suction)."""
        clean = np.array([taxels(pts, f, self.pad_size, self.pad_grid, self.tactile_spread) for pts, f in contacts])
        clean = clean.reshape(len(contacts), self.pad_grid[0] * self.pad_grid[1])
        return np.maximum(clean + rng.normal(0.0, self.tactile_noise_std, clean.shape), 0.0)

    def signals(self, rec: Recording, model, rng: np.random.Generator) -> dict[str, np.ndarray]:
        out = wrist_ft_signals(self, rec, rng, cutoff=self.estimate_cutoff, step=np.array([0.01] * 3 + [0.001] * 3),
                               hold=max(1, round(self.control_rate / self.ft_rate)))
        r = rec.record
        out["twist_B"] = np.einsum("nij,nj->ni", rec.jacobian[r], rec.dq[r])
        contacts = (getattr(rec, "extra", None) or {}).get("contacts", {})
        if all(link in contacts for link in self.pads.values()):
            for name, link in self.pads.items():
                out[name] = self.tactile(contacts[link], rng)[rec.record]
        return out
