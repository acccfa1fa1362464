"""Trial classifiers: supervised detectors that also name the outcome of a whole trial.

A trial classifier is a Detector flavour (config group ``detector``, entry-point group
``framework.detectors``), not a new plugin kind: it is fitted on the same FeatureSeqs and
trial labels as a supervised detector, its fitted state is stored by framework.models
like any detector's, the conformance suite checks it as a detector, and ``train_test``
can use it to detect failures (score: P(not successful) of the trial so far). What it
adds is ``predict_trials``: the outcome (``classes_``) of each whole trial, which
``protocol=identify`` cross-validates. Protocols recognise it by ``trial_classifier``.

Every score is causal: the class probabilities at sample i use samples 0..i only, so the
monitor (one sample at a time, carrying a state) gives exactly the batch scores; both
run ``_prefix_proba(t, X, state)``, the one code path.

Training targets at the end of each prefix (``prefix_targets``): a successful trial is
successful at every sample; a failed trial is successful before its ``onset`` and of its
class from the onset on; where no onset is known (recorded logs), only its last sample
is labelled.
"""
from __future__ import annotations

from abc import abstractmethod
from typing import Any, ClassVar, Sequence

import numpy as np

from framework.errors import ConfigError
from framework.interfaces import Detector, FeatureSeq, Monitor, check_finite
from framework.trial import is_success


def prefix_targets(seq: FeatureSeq, label: int, success: int | None) -> np.ndarray:
    """(N,) class index each prefix of ``seq`` ends in (-1: not known, not trained on)."""
    n = len(seq)
    out = np.full(n, -1, np.int64)
    if success is not None and label == success:
        out[:] = label
        return out
    if seq.onset is not None and np.isfinite(seq.onset):
        after = np.asarray(seq.t, float) >= float(seq.onset)
        out[after] = label
        if success is not None:
            out[~after] = success
    out[-1] = label
    return out


class TrialClassifier(Detector):
    """Base of the trial classifiers (module docstring). Subclasses implement
    ``_fit_sequences(features, y, targets)`` (``y`` (n,) class index of each trial,
    ``targets`` its per-sample ``prefix_targets``) and ``_prefix_proba(t, X, state)`` ->
    (proba (N, C), state): the class probabilities after each row of X, continuing from
    ``state`` (None at a trial's start)."""

    supervised: ClassVar[bool] = True
    accepts: ClassVar[tuple[str, ...]] = ("sequence",)
    #: marks a trial classifier among the detectors (protocol=identify asks it)
    trial_classifier: ClassVar[bool] = True

    # -- fitting -------------------------------------------------------------------------
    def fit(self, features: Sequence[FeatureSeq], labels: Sequence[str] | None = None) -> "TrialClassifier":
        self.validate()
        name = self.plugin_name or type(self).__name__
        features = list(features)
        if labels is None or len(labels) != len(features):
            raise ConfigError(f"detector {name!r} is a trial classifier: it needs the outcome of every training trial")
        if not features:
            raise ConfigError(f"detector {name!r}: no training trials")
        columns = tuple(features[0].columns)
        for i, x in enumerate(features):
            if tuple(x.columns) != columns:
                raise ConfigError(f"detector {name!r}: training sequence {i} has columns {x.columns}, "
                                  f"the first has {columns}")
            if len(x) < 1:
                raise ConfigError(f"detector {name!r}: training sequence {i} has no samples")
            check_finite(x.values, "training sequence")
        classes = sorted({str(v) for v in labels}, key=lambda o: (not is_success(o), o))
        if len(classes) < 2:
            raise ConfigError(f"detector {name!r} needs training trials of at least two outcomes; "
                              f"all are {classes[0]!r}")
        index = {c: k for k, c in enumerate(classes)}
        y = np.array([index[str(v)] for v in labels], np.int64)
        success = 0 if is_success(classes[0]) else None
        targets = [prefix_targets(x, int(c), success) for x, c in zip(features, y)]
        self.classes_ = tuple(classes)
        self.columns_ = columns
        self.channels_ = ["P(not success)"]
        self._fit_sequences(features, y, targets)
        return self

    @abstractmethod
    def _fit_sequences(self, features: list[FeatureSeq], y: np.ndarray, targets: list[np.ndarray]) -> None:
        ...

    @abstractmethod
    def _prefix_proba(self, t: np.ndarray, X: np.ndarray, state: Any) -> tuple[np.ndarray, Any]:
        ...

    # -- classifying -----------------------------------------------------------------------
    def proba(self, x: FeatureSeq) -> np.ndarray:
        """(N, C) probabilities of ``classes_`` after each sample of ``x``."""
        self.check_fitted()
        check_finite(x.values, "feature sequence")
        return self._prefix_proba(np.asarray(x.t, float), np.asarray(x.values, float), None)[0]

    def trial_proba(self, x: FeatureSeq) -> np.ndarray:
        """(C,) probabilities of ``classes_`` for the whole trial (after its last sample)."""
        return self.proba(x)[-1]

    def predict_trials(self, features: Sequence[FeatureSeq]) -> list[str]:
        """The most probable outcome of each whole trial (names from ``classes_``)."""
        return [self.classes_[int(np.argmax(self.trial_proba(x)))] for x in features]

    def _not_success(self, proba: np.ndarray) -> np.ndarray:
        if is_success(self.classes_[0]):
            return 1.0 - proba[:, :1]
        return np.ones((proba.shape[0], 1))

    def _score_rows(self, t, X):
        return self._not_success(self._prefix_proba(t, X, None)[0])

    @property
    def threshold(self) -> float:
        return 0.5

    def monitor(self) -> "TrialClassifierMonitor":
        self.check_fitted()
        return TrialClassifierMonitor(self)


class TrialClassifierMonitor(Monitor):
    """Online use of a fitted TrialClassifier: ``update(t, x)`` carries the classifier's
    state from sample to sample (the batch scores, exactly); ``proba()`` gives the class
    probabilities after the last sample, ``outcome()`` the most probable class."""

    def reset(self) -> None:
        super().reset()
        self._state = None
        self._proba = None

    def score_sample(self, t: float, x: np.ndarray) -> np.ndarray:
        p, self._state = self.detector._prefix_proba(np.array([t], float), x[None, :], self._state)
        self._proba = p[-1]
        return self.detector._not_success(p)[0]

    def proba(self) -> np.ndarray | None:
        return self._proba

    def outcome(self) -> str | None:
        return None if self._proba is None else self.detector.classes_[int(np.argmax(self._proba))]
