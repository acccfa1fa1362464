"""Estimators the robots' controllers run on their own sensors, shared by the robot
plugins. All causal (sample k uses samples up to k), so computing them in batch after
a run gives what the robot computes online. The model's inverse dynamics is asked once
for the whole recording (``Dynamics.inverse_dynamics_batch``: one compiled call on the
Sims' chain model) and the low-pass filter is a compiled loop (numba, as
framework/control/kernel.py: a numpy row operation per sample cost ~1 µs each)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from framework.errors import UnsupportedError


def external_torque(model, q: np.ndarray, dq: np.ndarray, tau_measured: np.ndarray, dt: float,
                    cutoff: float, calibration: slice) -> np.ndarray:
    """TPEM eq. 3: tau_ext = M~(q) ddq + b~(q, dq) - tau_measured from the *model*
    dynamics, the torque the environment exerts on the joints. ddq is the backward
    difference of dq (one-sample delay), the estimate is low-passed (first order,
    ``cutoff`` Hz) and the mean over the unloaded ``calibration`` samples is removed
    (the TPEM paper's bias calibration)."""
    raw = np.zeros_like(tau_measured)
    ddq = (dq[1:] - dq[:-1]) / dt  # row k - 1: the difference ending at sample k
    if len(q) > 1:
        raw[1:] = model.inverse_dynamics_batch(q[:-1], dq[:-1], ddq) - tau_measured[:-1]
    return calibrated(low_pass(raw, dt, cutoff), calibration)


def low_pass(x: np.ndarray, dt: float, cutoff: float) -> np.ndarray:
    """First-order low-pass filter along axis 0, as robot controllers run it:
    y_k = y_{k-1} + a (x_k - y_{k-1}), y_{-1} = x_0, a = 1 - exp(-2 pi cutoff dt)."""
    a = 1.0 - math.exp(-2 * math.pi * cutoff * dt)
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty(x.shape)
    if len(x):
        _low_pass(x.reshape(len(x), -1), a, out.reshape(len(x), -1))
    return out


@njit(cache=True)
def _low_pass(x, a, out):
    for c in range(x.shape[1]):
        acc = x[0, c]
        for k in range(x.shape[0]):
            acc += a * (x[k, c] - acc)
            out[k, c] = acc


def calibrated(x: np.ndarray, calibration: slice) -> np.ndarray:
    """Subtract the mean over the unloaded samples ``calibration``."""
    return x - x[calibration].mean(axis=0)


def wrench_from_joint_torque(jacobian: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
    """TPEM eq. 4: F = (J J^T)^-1 J tau_ext, the wrench at the Jacobian's point from the
    external joint torques (J: (N, 6, dof), tau_ext: (N, dof)) -> (N, 6), force first."""
    JJt = np.einsum("nij,nkj->nik", jacobian, jacobian)
    return np.linalg.solve(JJt, np.einsum("nij,nj->ni", jacobian, tau_ext)[..., None])[..., 0]


def quat_to_matrices(quat: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices of (N, 4) quaternions (x, y, z, w)."""
    x, y, z, w = (quat[:, i] for i in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def wrist_ft_signals(robot, rec, rng: np.random.Generator, *, cutoff: float | None = None,
                     step: np.ndarray | None = None, hold: int = 1) -> dict[str, np.ndarray]:
    """q, dq, pose_B_E, ft_E and wrench_B of a robot whose F/T sensor frame S has the
    ee frame's axes, the ee lying ``robot.tcp_offset`` m along z_S.

    ``rec.ft`` is the wrench the arm exerts on the tool through the sensor joint (B axes,
    moment about S). The sensor reads the opposite, the load of the tool, in S axes, plus
    a per-trial bias and white noise (stds: the robot's ``force_bias_std`` and
    ``force_noise_std`` on each force axis, N, ``torque_bias_std`` and
    ``torque_noise_std`` on each moment axis, N m), rounded to ``step`` (6) when given,
    and held for ``hold`` control cycles when the sensor streams slower than the control
    loop: ``ft_E``, raw. ``wrench_B`` is that reading in B axes with the moment about the
    ee, low-passed at ``cutoff`` Hz (None: unfiltered) and minus its mean over the
    unloaded ``rec.calibration`` samples (tool weight and bias): the wrench the
    environment exerts on the tool; pushing down on a surface gives +F_z.
    """
    if rec.ft is None:
        raise UnsupportedError(
            f"robot {robot.plugin_name!r} needs the wrench through its force/torque sensor joint {robot.ft_joint!r}, "
            "but the backend recorded none (Recording.ft is None)")
    noise = np.array([robot.force_noise_std] * 3 + [robot.torque_noise_std] * 3)
    bias_std = np.array([robot.force_bias_std] * 3 + [robot.torque_bias_std] * 3)
    R = quat_to_matrices(rec.pose[:, 3:])  # R_B_S = R_B_E
    load_S = -np.concatenate((np.einsum("nji,nj->ni", R, rec.ft[:, :3]), np.einsum("nji,nj->ni", R, rec.ft[:, 3:])), axis=1)
    ft_E = load_S + rng.normal(0.0, bias_std) + rng.normal(0.0, 1.0, load_S.shape) * noise
    if step is not None:
        ft_E = np.round(ft_E / step) * step
    if hold > 1:
        ft_E = ft_E[(np.arange(len(ft_E)) // hold) * hold]
    f_B = np.einsum("nij,nj->ni", R, ft_E[:, :3])
    m_B = np.einsum("nij,nj->ni", R, ft_E[:, 3:])
    r_SE = R[:, :, 2] * robot.tcp_offset
    wrench = np.concatenate((f_B, m_B - np.cross(r_SE, f_B)), axis=1)
    if cutoff is not None:
        wrench = low_pass(wrench, rec.dt, cutoff)
    wrench_B = calibrated(wrench, rec.calibration)
    s = rec.record
    return {"q": rec.q[s], "dq": rec.dq[s], "pose_B_E": rec.pose[s], "ft_E": ft_E[s], "wrench_B": wrench_B[s]}
