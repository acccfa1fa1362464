"""Synthetic lead-through trials for the Softbot feature and networks' tests, until the
``leadthrough`` task's simulated trials replace them: a toy six-joint arm (not physics)
whose joints move on smooth random paths and rest in between, with the motor torques a
configuration-dependent baseline (gravity-like) plus the transposed Jacobian of a toy
forward kinematics times a push on the flange in one of the paper's 10 flange-frame
directions, plus sensor noise. Each sample is labelled "none" or the push's direction."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from framework.trial import Trial

S2 = 1.0 / np.sqrt(2.0)
#: the 10 push directions in the flange frame (the paper's six buttons, the tool also rotated 45 deg)
DIRECTIONS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0),
              "+x+y": (S2, S2, 0), "+x-y": (S2, -S2, 0), "-x+y": (-S2, S2, 0), "-x-y": (-S2, -S2, 0),
              "+z": (0, 0, 1), "-z": (0, 0, -1)}
CLASSES = ["none", *DIRECTIONS]
RATE = 25.0

_M = np.array([[0.0, 0.45, 0.35, 0.0, 0.1, 0.0],  # toy position Jacobian (m/rad), fixed
               [0.6, 0.0, 0.0, 0.1, 0.0, 0.05],
               [0.0, 0.5, 0.4, 0.0, 0.1, 0.0]])
_N = np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.3],  # toy rotation vector per joint angle
               [0.0, 1.0, 1.0, 0.0, 1.0, 0.0],
               [1.0, 0.0, 0.0, 0.2, 0.0, 1.0]])


def lead_trial(seed: int, n: int = 500, twist: bool = True, force_scale: float = 1.0, pushes: int = 4) -> Trial:
    """One synthetic trial of ``n`` samples at 25 Hz: ``pushes`` pushes or one more (5-30 N
    times ``force_scale``, 0.6-2 s, ramped in and out over 0.2 s, overlapping ones
    overwrite) while the arm moves or rests."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    # joint velocity: smooth random segments, zero while resting
    dq = np.zeros((n, 6))
    k = 0
    while k < n:
        length = int(rng.integers(40, 120))
        if rng.random() < 0.6:
            amp = rng.uniform(-0.15, 0.15, 6)
            dq[k:k + length] = amp * np.sin(np.pi * np.arange(min(length, n - k)) / length)[:, None]
        k += length
    q = np.array([0.0, -0.4, 1.4, 0.0, 0.6, 0.0]) + rng.uniform(-0.3, 0.3, 6) + np.cumsum(dq, axis=0) / RATE
    pos = np.array([0.6, 0.0, 0.5]) + (q - q[0]) @ _M.T
    R = Rotation.from_rotvec((q - q[0]) @ _N.T) * Rotation.from_euler("XYZ", [0.0, np.pi / 2, 0.0])
    force_E = np.zeros((n, 3))
    labels = np.zeros(n, np.int64)
    for _ in range(pushes + int(rng.integers(0, 2))):
        a = int(rng.integers(0, n - 60))
        length = int(rng.integers(15, 50))
        c = int(rng.integers(1, len(CLASSES)))
        ramp = np.minimum(1.0, np.minimum(np.arange(length) + 1, length - np.arange(length)) / 5.0)
        mag = rng.uniform(5.0, 30.0) * force_scale
        force_E[a:a + length] = mag * ramp[:, None] * np.asarray(DIRECTIONS[CLASSES[c]])
        labels[a:a + length] = c
    force_B = R.apply(force_E)
    baseline = np.column_stack([0.5 * np.sin(q[:, 0]), 60.0 * np.cos(q[:, 1]), 25.0 * np.cos(q[:, 1] + q[:, 2]),
                                0.3 * np.sin(q[:, 3]), 3.0 * np.cos(q[:, 4]), 0.1 * np.sin(q[:, 5])])
    ddq = np.gradient(dq, axis=0) * RATE
    tau = baseline + 2.0 * ddq + 8.0 * np.tanh(dq / 0.01) * 0.1 + force_B @ _M + rng.normal(0, 0.3, (n, 6))
    quat = R.as_quat()
    quat[quat[:, 3] < 0] *= -1
    settled = (np.linalg.norm(dq, axis=1) < 1e-3).astype(float)
    signals = {"tau": tau, "q": q + rng.normal(0, 1e-5, (n, 6)), "pose_B_E": np.column_stack([pos, quat]),
               "settled": settled[:, None]}
    if twist:
        signals["twist_B"] = np.column_stack([dq @ _M.T, dq @ _N.T])
    return Trial(t, signals, "success", meta={"seed": seed, "classes": CLASSES, "robot": "toy"},
                 sample_labels=labels)
