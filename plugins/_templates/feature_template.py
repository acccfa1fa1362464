"""Template feature: the smallest complete ``framework.interfaces.Feature``.

The magnitude of the force in the base frame (N) and the end effector's speed (m/s)
over time, from the trial signals ``wrench_B`` and ``pose_B_E``. Register it under the
entry-point group ``framework.features``.
"""
from __future__ import annotations

import numpy as np

from framework.interfaces import Feature, FeatureGives, FeatureSeq
from framework.params import non_negative


class ForceSpeed(Feature):
    """Columns ``force`` (N, |f| of wrench_B) and ``speed`` (m/s, of pose_B_E's position),
    the speed smoothed over ``smoothing`` samples (0: none)."""

    requires = ("pose_B_E", "wrench_B")
    param_rules = {"smoothing": non_negative}

    def __init__(self, smoothing: int = 5):
        self.smoothing = smoothing

    def gives(self) -> FeatureGives:
        # what transform gives, declared before any trial (framework.compat checks the detector)
        return FeatureGives("sequence", quaternions=False, sample_labels=False, columns=("force", "speed"))

    def transform(self, trial) -> FeatureSeq:
        self.check_trial(trial)  # a trial without a required signal: one line naming it
        force = np.linalg.norm(trial["wrench_B"][:, :3], axis=1)
        speed = np.linalg.norm(np.gradient(trial["pose_B_E"][:, :3], trial.t, axis=0), axis=1)
        if self.smoothing:
            speed = np.convolve(speed, np.ones(self.smoothing) / self.smoothing, mode="same")
        return FeatureSeq(t=np.asarray(trial.t, float), values=np.column_stack([force, speed]),
                          columns=("force", "speed"), label=trial.label, onset=trial.onset, meta=dict(trial.meta))
