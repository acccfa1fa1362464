"""Shared windowing of the baseline detectors (svm, ocsvm, hmm, lstm_vae, omnianomaly).

As in the TPEM paper's baselines, a detector sees pose and wrench every ``period``
(50 ms) through windows of ``window`` (10) samples:

- Resampling: grid times g_k = k·period from t = 0; the grid sample at g_k is the latest
  input sample at or before g_k (sample and hold; a sample within 1e-6 periods of g_k
  counts as at it, so round-off of the time stamps does not shift the grid). It is known
  at the first input sample at or after g_k, so the streaming path needs no look-ahead.
- Orientation: quaternion columns are kept as given, sign-aligned to the previous grid
  sample (the first one to w >= 0), so q and -q, the same rotation, never jump.
- Standardisation: every column by its mean and standard deviation over the training
  grid samples (a floor keeps a column that was constant in training finite).
- Scoring: at each input sample, the score of the most recent complete window; before the
  first complete window ``min(0, threshold_)``, i.e. never an alarm.
- Threshold (detectors with ``_fitted_threshold``): the ``quantile`` of nominal windows'
  scores plus ``margin`` standard deviations of them. A detector with a ``holdout``
  parameter (a fraction, 0: none) sets aside that share of the nominal training trials (drawn
  with its ``seed``), fits on the rest (standardisation included) and takes the scores of
  the held-out windows: a model whose scores on its own training windows are optimistic
  (a one-class SVM's support) then gets the threshold that unseen nominal trials need.

- Durations: ``window`` (grid samples) and ``persistence`` (input samples in a row) are
  counts, or durations with their unit (``"0.5s"``, ``"100ms"``): the window covers the
  duration on the grid (ceil(d / period) samples, at least 2), the persistence the
  input samples that cover it at the training sequences' median period. A window that no
  nominal training trial fills is refused, and a window plus persistence longer than
  every training trial (no alarm possible on trials like them) is one warning, both
  naming the figures.

Subclasses implement ``_fit_windows(W, y)`` and ``_score_windows(W) -> (M,)`` on
standardised windows W (M, window, f). The batch path scores one window per call, like
the monitor, unless the subclass declares ``_batch_invariant`` (its score of a window does
not depend on the other rows of the batch), so both give bit-identical scores.
"""
from __future__ import annotations

import math
import warnings
from typing import ClassVar, Sequence

import numpy as np

from framework.errors import ConfigError, InvalidInput
from framework.interfaces import Detector, FeatureSeq, Monitor, persistent
from framework.params import in_range, integer_at_least, non_negative, positive, samples_or_duration, to_samples
from framework.trial import is_success

TOL = 1e-6  # periods: a time stamp this close to a grid time is taken as at it
MIN_SCALE = 1e-6  # floor of a column's standard deviation (units of the column)

WINDOW_RULES = {"period": positive, "window": samples_or_duration(2), "persistence": samples_or_duration(1)}
THRESHOLD_RULES = {"quantile": in_range(0.5, 1.0), "margin": non_negative}
#: rules of the optional hold-out of nominal training trials for the threshold
HOLDOUT_RULES = {"holdout": in_range(0.0, 0.5), "seed": integer_at_least(0)}


def grid_cells(t: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Per time stamp: the index of the latest grid time at or before it, and whether it
    lies at that grid time. The monitor does the same float operations on scalars."""
    r = np.asarray(t, float) / period + TOL
    c = np.floor(r)
    return c.astype(np.int64), (r - c) <= 2 * TOL


def resample(t: np.ndarray, X: np.ndarray, period: float):
    """Sample and hold onto the grid: (grid index k, input row held at g_k, input row at
    which g_k becomes known), for every grid time from 0 that has a sample at or before it."""
    if len(t) == 0:
        empty = np.zeros(0, np.int64)
        return empty, empty, empty
    c, at = grid_cells(t, period)
    ks = np.arange(0, max(int(c[-1]), -1) + 1)
    known = np.searchsorted(c, ks, side="left")
    own = (c[known] == ks) & at[known]
    src = np.where(own, known, known - 1)
    keep = src >= 0
    return ks[keep], src[keep], known[keep]


def align_quaternions(G: np.ndarray, quats: Sequence[int]) -> np.ndarray:
    """Flip each quaternion block so it has a non-negative dot product with the previous
    (already aligned) one; the first to w >= 0."""
    G = np.array(G, float, copy=True)
    for q0 in quats:
        q = G[:, q0:q0 + 4]
        if len(q) == 0:
            continue
        d = q[1:, 0] * q[:-1, 0] + q[1:, 1] * q[:-1, 1] + q[1:, 2] * q[:-1, 2] + q[1:, 3] * q[:-1, 3]
        step = np.where(d < 0, -1.0, 1.0)
        first = -1.0 if q[0, 3] < 0 else 1.0
        sign = first * np.concatenate([[1.0], np.cumprod(step)])
        G[:, q0:q0 + 4] = q * sign[:, None]
    return G


class WindowDetector(Detector):
    """Base of the window baselines: resampling, standardisation, windows, thresholds and
    the shared WindowMonitor. One score channel ("score")."""

    #: True when _score_windows(W)[i] depends on W[i] only, bit for bit
    _batch_invariant: ClassVar[bool] = False
    #: True when the threshold comes from the training scores (quantile, margin params)
    _fitted_threshold: ClassVar[bool] = True

    # -- to implement ---------------------------------------------------------------------
    def _fit_windows(self, W: np.ndarray, y: np.ndarray | None, seqs: list[np.ndarray]) -> None:
        """Fit the model on standardised windows W (M, window, f); y (M,) is 1 for an
        anomalous window (supervised detectors) or None; seqs are the standardised grid
        sequences of the nominal training trials (for sequence models)."""
        raise NotImplementedError

    def _score_windows(self, W: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    # -- shared ---------------------------------------------------------------------------
    #: a plain attribute, not the base class's property, so that the constructor
    #: parameter of the same name is what the alarm rule reads
    persistence: int = 1

    @property
    def threshold(self) -> float:
        return float(getattr(self, "threshold_", 0.0))

    def _name(self) -> str:
        return self.plugin_name or type(self).__name__

    def window_samples(self) -> int:
        """``window`` in grid samples (a duration at ``period``)."""
        return to_samples(self.window, self.period)

    def persistence_samples(self) -> int:
        """``persistence`` in input samples (a duration at the fitted input period)."""
        return to_samples(self.persistence, getattr(self, "input_period_", None) or self.period)

    def alarm(self, x: FeatureSeq) -> np.ndarray:
        return persistent(self.score(x) > self.threshold, self.persistence_samples())

    def _grid(self, t: np.ndarray, X: np.ndarray, quats: Sequence[int]):
        """(grid indices, aligned grid samples (K, f) unstandardised, known-at rows)."""
        if len(t) > 1 and not np.all(np.diff(t) > 0):
            raise InvalidInput(f"{self._name()}: feature time stamps must increase")
        ks, src, known = resample(t, X, self.period)
        return ks, align_quaternions(X[src], quats), known

    def _windows(self, Z: np.ndarray) -> np.ndarray:
        w = self.window_samples()
        if len(Z) < w:
            return np.zeros((0, w, Z.shape[1]))
        return np.ascontiguousarray(np.lib.stride_tricks.sliding_window_view(Z, w, axis=0).transpose(0, 2, 1))

    def fit(self, features: Sequence[FeatureSeq], labels: Sequence[str] | None = None) -> "WindowDetector":
        self.validate()
        features = list(features)
        name = self._name()
        if not features:
            raise ConfigError(f"{name}: fit needs at least one training trial, got 0")
        if self.window_samples() < 2:
            raise ConfigError(f"{name}: window={self.window!r} is {self.window_samples()} sample at period={self.period} s;"
                              f" allowed: at least 2 samples (window >= {2 * self.period:.6g}s)")
        if labels is not None and len(labels) != len(features):
            raise ConfigError(f"{name}: got {len(labels)} labels for {len(features)} training trials")
        cols = tuple(features[0].columns)
        if any(tuple(f.columns) != cols for f in features):
            raise ConfigError(f"{name}: all training sequences must have the same columns")
        if labels is None:
            failed = [False] * len(features)
        else:
            failed = [not is_success(lab) for lab in labels]
        if self.supervised and (labels is None or not any(failed) or all(failed)):
            raise ConfigError(
                f"{name} is supervised: fit needs labels of successful and failed training trials, got "
                + ("none" if labels is None else ", ".join(sorted(set(map(str, labels)))))
            )
        if not self.supervised:  # one-class: only the nominal trials train
            features = [f for f, bad in zip(features, failed) if not bad]
            failed = [False] * len(features)
            if not features:
                raise ConfigError(f"{name}: fit needs at least one successful training trial")
        held: list[FeatureSeq] = []
        if self._fitted_threshold and getattr(self, "holdout", 0):
            features, failed, held = self._split_holdout(features, failed)
        quats = tuple(features[0].quaternions)
        grids = [self._grid(np.asarray(f.t, float), np.asarray(f.values, float), quats) for f in features]
        nominal = np.concatenate([g for (_, g, _), bad in zip(grids, failed) if not bad])
        mean = nominal.mean(axis=0)
        scale = np.maximum(nominal.std(axis=0), MIN_SCALE)
        self.columns_ = cols
        self.quaternion_columns_ = quats
        self.mean_, self.scale_ = mean, scale
        self.channels_ = ["score"]
        steps = [np.diff(np.asarray(f.t, float)) for f in features if len(f) > 1]
        self.input_period_ = float(np.median(np.concatenate(steps))) if steps else float(self.period)

        Ws, ys, seqs = [], [], []
        for f, (ks, G, _), bad in zip(features, grids, failed):
            Z = (G - mean) / scale
            W = self._windows(Z)
            if not bad:
                seqs.append(Z)
                Ws.append(W)
                ys.append(np.zeros(len(W), int))
            else:
                # windows that end at or after the onset are anomalous; earlier ones of a
                # failed trial are ambiguous and left out
                end_t = ks[self.window_samples() - 1:] * self.period
                after = np.ones(len(W), bool) if f.onset is None else end_t >= f.onset - TOL * self.period
                Ws.append(W[after])
                ys.append(np.ones(int(after.sum()), int))
        W = np.concatenate(Ws) if Ws else np.zeros((0, self.window_samples(), len(cols)))
        y = np.concatenate(ys)
        if not (y == 0).any():
            w = self.window_samples()
            longest = max(float(f.t[-1] - f.t[0]) for f, bad in zip(features, failed) if not bad)
            raise ConfigError(
                f"{name}: no complete window of {w} samples every {self.period} s ({(w - 1) * self.period:.6g} s) in "
                f"the nominal training trials (the longest lasts {longest:.6g} s); use longer trials or a shorter "
                "window"
            )
        self._warn_too_long(features)
        if self.supervised and not (y == 1).any():
            raise ConfigError(f"{name}: the failed training trials have no complete window at or after their onset")
        self._fit_windows(W, y if self.supervised else None, seqs)
        if self._fitted_threshold:
            if held:
                s = np.concatenate([self._score_list(self._windows(
                    (self._grid(np.asarray(f.t, float), np.asarray(f.values, float), quats)[1] - mean) / scale))
                    for f in held])
                if not len(s):
                    raise ConfigError(f"{name}: the held-out nominal trials have no complete window of "
                                      f"{self.window_samples()} samples; use longer trials or a shorter window")
            else:
                s = self._score_windows(W[y == 0])
            q = float(np.quantile(s, self.quantile))
            self.threshold_ = q + self.margin * float(np.std(s))
        else:
            self.threshold_ = 0.0
        return self

    def _warn_too_long(self, features: Sequence[FeatureSeq]) -> None:
        """One warning where the first possible alarm, a full window plus ``persistence``
        input samples, comes after the end of every training trial."""
        w, n, dt = self.window_samples(), self.persistence_samples(), self.input_period_
        earliest = (w - 1) * self.period + (n - 1) * dt
        longest = max(float(f.t[-1] - f.t[0]) if len(f) else 0.0 for f in features)
        if earliest > longest * (1 + 1e-6) + 1e-12:
            warnings.warn(
                f"{self._name()}: window={self.window} ({w} samples every {self.period} s) and persistence="
                f"{self.persistence} ({n} samples at {dt:.6g} s) need {earliest:.6g} s before an alarm, longer than "
                f"every training trial (at most {longest:.6g} s): it can never alarm on trials like them", stacklevel=3)

    def _split_holdout(self, features: list, failed: list):
        """(fit features, their failed flags, held-out nominal features): ``holdout`` of the
        nominal trials, at least one, drawn with ``seed``; at least one nominal trial fits."""
        nominal = [i for i, bad in enumerate(failed) if not bad]
        if len(nominal) < 2:
            raise ConfigError(f"{self._name()}: holdout={self.holdout} needs at least 2 successful training trials "
                              f"(one to fit, one for the threshold), got {len(nominal)}")
        n_held = min(max(1, int(round(self.holdout * len(nominal)))), len(nominal) - 1)
        pick = np.random.default_rng(self.seed).permutation(nominal)[:n_held]
        keep = [i for i in range(len(features)) if i not in set(pick.tolist())]
        return [features[i] for i in keep], [failed[i] for i in keep], [features[i] for i in sorted(pick)]

    def _score_list(self, W: np.ndarray) -> np.ndarray:
        if self._batch_invariant or len(W) <= 1:
            return np.asarray(self._score_windows(W), float).reshape(len(W))
        return np.array([float(self._score_windows(W[i:i + 1].copy())[0]) for i in range(len(W))])

    def _score_rows(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        if X.shape[1] != len(self.columns_):
            raise InvalidInput(f"{self._name()}: expected {len(self.columns_)} feature columns, got {X.shape[1]}")
        _, G, known = self._grid(t, X, self.quaternion_columns_)
        Z = (G - self.mean_) / self.scale_
        W = self._windows(Z)
        out = np.full((len(t), 1), self.idle_score)
        if len(W):
            s = self._score_list(W)
            last = np.searchsorted(known[self.window_samples() - 1:], np.arange(len(t)), side="right") - 1
            ok = last >= 0
            out[ok, 0] = s[last[ok]]
        return out

    @property
    def idle_score(self) -> float:
        """Score before the first complete window: never above the threshold."""
        return min(0.0, self.threshold)

    def monitor(self) -> "WindowMonitor":
        self.check_fitted()
        return WindowMonitor(self)


class WindowMonitor(Monitor):
    """Streaming window detector: sample and hold onto the grid, a buffer of the last
    ``window`` standardised grid samples, and a new score only when a grid sample
    completes; the same float operations as the batch path, so the same alarms."""

    def __init__(self, detector: WindowDetector):
        d = detector
        self._period = float(d.period)
        self._w = d.window_samples()
        self._mean, self._scale = d.mean_, d.scale_
        self._quats = list(d.quaternion_columns_)
        self._ncols = len(d.columns_)
        self._score_fn = d._score_windows
        self._idle = d.idle_score
        super().__init__(detector)
        self._len = d.persistence_samples()

    def reset(self) -> None:
        self._last_k = -1
        self._prev = None
        self._qprev = {}
        self._sign = {}
        self._buf = np.zeros((self._w, self._ncols))
        self._count = 0
        self._score = self._idle
        super().reset()
        self._run = 0

    def _push(self, g: np.ndarray) -> None:
        g = g.copy()
        for q0 in self._quats:
            q = g[q0:q0 + 4]
            prev = self._qprev.get(q0)
            if prev is None:
                s = -1.0 if q[3] < 0 else 1.0
            else:
                d = q[0] * prev[0] + q[1] * prev[1] + q[2] * prev[2] + q[3] * prev[3]
                s = -self._sign[q0] if d < 0 else self._sign[q0]
            self._qprev[q0], self._sign[q0] = q.copy(), s
            g[q0:q0 + 4] = q * s
        self._buf[:-1] = self._buf[1:]
        self._buf[-1] = (g - self._mean) / self._scale
        self._count += 1

    def score_sample(self, t: float, x: np.ndarray) -> np.ndarray:
        """Advance the grid to sample (t, x) and return the latest window's score (1,).
        Calling it again with the same sample (as replay does after update) changes nothing."""
        r = t / self._period + TOL
        c = math.floor(r)
        at = (r - c) <= 2 * TOL
        new = False
        for k in range(max(self._last_k + 1, 0), c + 1):
            src = x if (k == c and at) else self._prev
            if src is not None:
                self._push(src)
                new = True
        self._last_k = max(self._last_k, c)
        self._prev = x
        if new and self._count >= self._w:
            self._score = float(self._score_fn(self._buf.copy()[None])[0])
        return np.array([self._score])

    def update(self, t: float, x_t) -> bool:
        t, x = self.accept(t, x_t)
        s = self.score_sample(t, x.copy())[0]  # the monitor keeps the row: never the caller's buffer
        self._run = self._run + 1 if s > self._thr else 0
        fire = self._run >= self._len
        if fire:
            self.alarms.append(t)
        return fire
