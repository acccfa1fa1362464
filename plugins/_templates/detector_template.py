"""Template detector: the smallest complete ``framework.interfaces.Detector``.

Alarm where a feature column leaves its training mean by more than ``k`` standard
deviations on ``samples`` consecutive samples. Register it in your pyproject.toml::

    [project.entry-points."framework.detectors"]
    zscore = "my_package.zscore:ZScore"

and test it with ``framework.testing.parametrize_with_checks([ZScore()])``.
"""
from __future__ import annotations

import numpy as np

from framework.interfaces import Detector
from framework.params import integer_at_least, positive


class ZScore(Detector):
    """Per-column z-score against the training samples; ``k`` (standard deviations),
    ``samples`` (consecutive samples over ``k`` that raise an alarm)."""

    param_rules = {"k": positive, "samples": integer_at_least(1)}
    # what the feature must give, checked before anything is simulated (framework.compat):
    # sequences (FeatureSeq); no quaternion blocks, per-sample labels or named contents;
    # one-class (supervised = True would need failed training trials too)
    accepts = ("sequence",)
    needs_quaternions = False
    needs_sample_labels = False
    needs_contents = ()
    supervised = False

    def __init__(self, k: float = 6.0, samples: int = 3):
        self.k = k  # stored untouched, under its own name: get_params and clone read it back
        self.samples = samples

    @property
    def persistence(self) -> int:
        return self.samples

    def fit(self, features, labels=None):
        X = np.vstack([f.values for f in features])
        self.mean_ = X.mean(axis=0)  # fitted attributes end in '_'
        self.std_ = X.std(axis=0) + 1e-9
        self.threshold_ = float(self.k)
        self.channels_ = list(features[0].columns)
        return self

    def _score_rows(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        return np.abs(X - self.mean_) / self.std_  # (N, channels); never changes the fitted state
