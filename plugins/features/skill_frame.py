"""Pose and external wrench of the end effector in the task's skill frame S."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from framework.errors import ConfigError
from framework.interfaces import Feature, FeatureGives, FeatureSeq
from framework.params import optional, positive
from framework.trial import Trial

COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw", "fx", "fy", "fz", "mx", "my", "mz")


def _skill_frame(trial: Trial) -> tuple[np.ndarray, Rotation]:
    pose = trial.meta.get("skill_frame")
    if pose is None:
        return np.zeros(3), Rotation.identity()
    pose = np.asarray(pose, float)
    if pose.shape != (7,):
        raise ConfigError(f"trial meta 'skill_frame' must be a pose of 7 numbers, got shape {pose.shape}")
    return pose[:3], Rotation.from_quat(pose[3:])


class SkillFrame(Feature):
    """Sequence feature (N, 13): end-effector position (m) and orientation (quaternion
    x, y, z, w) in the skill frame S, then the external wrench on the end effector
    (force N, moment N·m) with its axes in S.

    The skill frame comes from the trial's ``meta['skill_frame']`` (pose of S in the
    base frame B); trials without one use B itself. ``period`` (s) resamples by
    linear interpolation (slerp for the quaternion) onto t = 0, period, 2·period, ...
    from the first sample; None keeps the recorded samples.
    """

    requires = ("pose_B_E", "wrench_B")
    param_rules = {"period": optional(positive)}

    def __init__(self, period: float | None = 0.001):
        self.period = period

    def gives(self) -> FeatureGives:
        return FeatureGives("sequence", quaternions=True, columns=COLUMNS)

    def transform(self, trial: Trial) -> FeatureSeq:
        self.check_trial(trial)
        p_BS, R_BS = _skill_frame(trial)
        R_SB = R_BS.inv()
        pose = np.array(trial["pose_B_E"], dtype=float)  # scipy refuses read-only buffers
        wrench = np.array(trial["wrench_B"], dtype=float)
        pos_S = R_SB.apply(pose[:, :3] - p_BS)
        quat_S = (R_SB * Rotation.from_quat(pose[:, 3:7])).as_quat()
        # keep a continuous hemisphere so interpolation and averaging behave
        flip = np.sign(np.sum(quat_S[1:] * quat_S[:-1], axis=1))
        flip[flip == 0] = 1
        quat_S[1:] *= np.cumprod(flip)[:, None]
        f_S = R_SB.apply(wrench[:, :3])
        m_S = R_SB.apply(wrench[:, 3:6])
        t = np.asarray(trial.t, float)
        t = t - t[0]
        values = np.hstack([pos_S, quat_S, f_S, m_S])
        if self.period is not None and len(t) > 1:
            t_new = np.arange(0.0, t[-1] + 1e-9, self.period)
            if not (len(t_new) == len(t) and np.allclose(t_new, t, atol=1e-9)):
                values = _resample(t, values, t_new)
                t = t_new
        return FeatureSeq(
            t=t, values=values, columns=COLUMNS, quaternions=(3,),
            label=trial.label, onset=trial.onset, meta=dict(trial.meta),
        )


def _resample(t: np.ndarray, values: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    out = np.empty((len(t_new), values.shape[1]))
    for c in (0, 1, 2, 7, 8, 9, 10, 11, 12):
        out[:, c] = np.interp(t_new, t, values[:, c])
    out[:, 3:7] = Slerp(t, Rotation.from_quat(values[:, 3:7]))(np.clip(t_new, t[0], t[-1])).as_quat()
    return out
