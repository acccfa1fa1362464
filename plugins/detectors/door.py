"""Detectors of the door haptics paper: force thresholds over the opening angle.

All three judge the tangential force (N) the operator applies against a threshold
curve over the opening angle; score = force - threshold (N), so an alarm (score > 0)
is the force exceeding the threshold. They take either

- a FeatureVec haptic interaction vector (``door_tangential``: mean force per angle
  bin; a NaN bin, never reached, scores NaN and never alarms), or
- a FeatureSeq with columns ``angle`` (rad) and ``force_tangential`` (N) per sample
  (``DoorTangential.sequence``), for online monitoring at any rate.

Which curve applies depends on the trial: its ``mechanism_class``, its ``mechanism``
and how often it has been opened before. ``score``/``alarm`` read these from the
feature's ``meta`` (keys ``mechanism_class``, ``mechanism``, ``operator``,
``operation``); the previous openings are the fitted vectors of the same mechanism (and
operator) with a smaller ``operation``. For the Monitor, whose samples carry no meta,
pass them: ``monitor(meta, previous=...)``; ``threshold_curve(meta, previous)`` gives
the curve itself. Without meta the detector falls back to its ``mechanism_class``
parameter (null: every fitted class pooled) and the first-operation model.

- ``door_prob`` (the paper's model): first operation, a Gaussian per angle bin with
  the weighted mean and variance of the trials of the *other* mechanisms of the same
  class, each trial weighted 1/(number of trials of its mechanism) (eqs. 2-4); n-th
  operation, the MAP estimate of (mu, sigma^2) per bin from the n-1 previous openings
  under a prior fitted on the class (eq. 8, scipy BFGS). Threshold mu + n_sigma sigma.
  Simplified: the prior's family is ours (mu ~ N, log sigma^2 ~ N, per bin, fitted to
  the per-mechanism means and variances of the class); the paper gives the MAP form.
- ``const_threshold``: a fixed force ``c`` (N) at every angle (the paper's baseline).
- ``ratio_threshold``: ``r`` times the initial opening force, the largest force seen so
  far below ``initial_deg`` degrees of the current opening (the paper's baseline; the
  window is our reading of "initial").
"""
from __future__ import annotations

import warnings
from typing import Sequence

import numpy as np
from scipy.optimize import minimize

from framework.errors import ConfigError
from framework.interfaces import Detector, FeatureSeq, FeatureVec, Monitor, check_finite
from framework.params import non_negative, optional, positive

_SEQ_COLUMNS = ("angle", "force_tangential")


def _hold(curve: np.ndarray) -> np.ndarray:
    """Fill NaN bins with the nearest finite bin (forward, then backward)."""
    c = np.array(curve, float)
    ok = np.isfinite(c)
    if not ok.any():
        return c
    idx = np.where(ok, np.arange(len(c)), 0)
    np.maximum.accumulate(idx, out=idx)
    c = c[idx]
    first = np.flatnonzero(ok)[0]
    c[:first] = c[first]
    return c


class _DoorDetector(Detector):
    """Shared parts: binning, the database of fitted vectors, the per-trial condition."""

    #: haptic vectors or (angle, force) sequences of door openings (feature door_tangential)
    accepts = ("vector", "sequence")
    needs_contents = ("door_haptics",)

    def refuses(self, gives) -> str | None:
        if gives.form == "vector" and gives.columns is not None and len(gives.columns) != self.n_bins:
            return (f"the feature's haptic vectors have {len(gives.columns)} angle bins, the detector's "
                    f"bin_deg={self.bin_deg} and max_deg={self.max_deg} make {self.n_bins}; set detector.bin_deg "
                    "and detector.max_deg as the feature's")
        return None

    def _validate_extra(self) -> None:
        for name in ("bin_deg", "max_deg"):
            if positive(getattr(self, name)) is not None:
                raise ConfigError(f"{self.plugin_name or type(self).__name__}: {name}={getattr(self, name)!r} "
                                  "is invalid; allowed: a finite number > 0")

    @property
    def n_bins(self) -> int:
        return int(np.ceil(self.max_deg / self.bin_deg - 1e-9))

    # -- inputs ---------------------------------------------------------------------
    def _vector(self, x) -> np.ndarray:
        from plugins.features.door_tangential import bin_forces

        if isinstance(x, FeatureVec):
            v = np.asarray(x.values, float).ravel()
            bin_deg = x.meta.get("bin_deg", self.bin_deg)
            if len(v) != self.n_bins or abs(bin_deg - self.bin_deg) > 1e-9:
                raise ConfigError(f"{self.plugin_name or type(self).__name__}: a haptic vector of {len(v)} bins of "
                                  f"{bin_deg} deg; the detector has {self.n_bins} of {self.bin_deg} deg "
                                  "(set detector.bin_deg/max_deg as the feature's)")
            return v
        angle, force = self._columns(x)
        return bin_forces(angle, force, self.bin_deg, self.max_deg)

    @staticmethod
    def _columns(x: FeatureSeq) -> tuple[np.ndarray, np.ndarray]:
        cols = list(x.columns)
        if not all(c in cols for c in _SEQ_COLUMNS):
            raise ConfigError(f"door detectors need feature columns {', '.join(_SEQ_COLUMNS)} "
                              f"(feature door_tangential); got {', '.join(cols)}")
        return x.values[:, cols.index("angle")], x.values[:, cols.index("force_tangential")]

    def _bin_of(self, angle: np.ndarray) -> np.ndarray:
        idx = np.floor(np.degrees(np.asarray(angle, float)) / self.bin_deg + 1e-9).astype(int)
        return np.clip(idx, 0, self.n_bins - 1)  # before 0 deg: the first bin; beyond: the last

    def fit(self, features: Sequence[FeatureVec | FeatureSeq], labels: Sequence[str] | None = None):
        """Store the nominal haptic vectors with their mechanism, class, operator and
        operation (from meta); nothing else is learnt before a trial is seen."""
        feats = list(features)
        if not feats:
            raise ConfigError(f"{self.plugin_name or type(self).__name__}: fit needs at least one haptic vector")
        self.vectors_ = np.array([self._vector(x) for x in feats])
        self.mechanisms_ = [str(x.meta.get("mechanism", f"trial_{i}")) for i, x in enumerate(feats)]
        self.classes_ = [str(x.meta.get("mechanism_class", "unknown")) for x in feats]
        self.operators_ = [x.meta.get("operator") for x in feats]
        self.operations_ = [x.meta.get("operation") for x in feats]
        self.channels_ = ["force_tangential"]
        self.threshold_ = 0.0
        return self

    def _previous(self, meta: dict) -> np.ndarray:
        """The fitted vectors of earlier openings of the same mechanism (and operator)."""
        n, mech = meta.get("operation"), meta.get("mechanism")
        if n is None or mech is None:
            return np.empty((0, self.n_bins))
        rows = [i for i in range(len(self.vectors_))
                if self.mechanisms_[i] == mech and self.operations_[i] is not None and self.operations_[i] < n
                and (meta.get("operator") is None or self.operators_[i] == meta.get("operator"))]
        return self.vectors_[rows]

    # -- to implement -----------------------------------------------------------------
    def threshold_curve(self, meta: dict | None = None, previous=None) -> np.ndarray:
        """Threshold (N) per angle bin for a trial described by ``meta``; ``previous``
        (k, bins) are earlier openings of its mechanism (None: looked up in the fit)."""
        raise NotImplementedError

    # -- scoring ----------------------------------------------------------------------
    def condition(self, meta: dict | None = None, previous=None) -> "_Conditioned":
        """This trial's threshold curve, fixed, for batch scoring and the Monitor."""
        self.check_fitted()
        return _Conditioned(self, meta or {}, previous)

    def _trial_scores(self, curve: np.ndarray, angle: np.ndarray, force: np.ndarray, initial: float):
        """(force - threshold (N, 1), N; the running initial opening force after these
        samples) for samples of angle (rad) and force (N) against ``curve`` (N per bin).
        ``initial`` matters to ratio_threshold only, which overrides this."""
        return (force - curve[self._bin_of(angle)])[:, None], initial

    def score(self, x) -> np.ndarray:
        """force - threshold (N): (bins, 1) for a FeatureVec (NaN where not reached), (N, 1) for a FeatureSeq."""
        self.check_fitted()
        cond = self.condition(dict(x.meta), None)
        if isinstance(x, FeatureVec):
            v = self._vector(x)
            out = np.full((len(v), 1), np.nan)
            ok = np.isfinite(v)
            angle = np.radians(np.arange(len(v)) * self.bin_deg)
            out[ok] = cond.scores(np.column_stack([angle[ok], v[ok]]))[0]
            return out
        check_finite(x.values, "feature sequence")
        angle, force = self._columns(x)
        return cond.scores(np.column_stack([angle, force]))[0]

    def _score_rows(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        return self.condition().scores(X)[0]

    def monitor(self, meta: dict | None = None, previous=None) -> Monitor:
        """Online: ``update(t, [angle rad, force N])`` per sample, for the trial ``meta``."""
        return _DoorMonitor(self, self.condition(meta, previous))

    # -- operating points -------------------------------------------------------------
    parameter: str = ""  # the parameter that sets how high the threshold lies

    def critical_value(self, x: FeatureSeq) -> float:
        """The value of ``parameter`` (door_prob's n_sigma, const_threshold's c,
        ratio_threshold's r) above which the sequence ``x`` (columns angle,
        force_tangential; its meta selects the curve) raises no alarm, and below which it
        does: -inf where no value alarms. The share of openings whose critical value
        exceeds v is the share that alarm at v, which sets an operating point by the
        false-alarm rate of whole openings."""
        self.check_fitted()
        check_finite(x.values, "feature sequence")
        angle, force = self._columns(x)
        ratio = self._critical_ratios(dict(x.meta), angle, force)
        return float(np.max(ratio)) if len(ratio) else -np.inf

    def _critical_ratios(self, meta: dict, angle: np.ndarray, force: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class _Conditioned:
    """One trial's view of a fitted door detector: the threshold curve its ``meta`` (and
    ``previous`` openings) select, computed once. It holds no running state: ``scores``
    takes ratio_threshold's running initial force and returns it updated."""

    def __init__(self, parent: _DoorDetector, meta: dict, previous):
        self.parent = parent
        self.curve = parent.threshold_curve(meta, previous)

    def scores(self, X: np.ndarray, initial: float = -np.inf):
        """X (N, 2) of (angle rad, force N) -> (force - threshold (N, 1), N; the running
        initial opening force after these samples)."""
        return self.parent._trial_scores(self.curve, X[:, 0], X[:, 1], initial)


class _DoorMonitor(Monitor):
    """Streams one trial against its conditioned curve; ratio_threshold's running initial
    opening force is this monitor's state, never the detector's."""

    def __init__(self, detector: _DoorDetector, conditioned: _Conditioned):
        self._conditioned = conditioned
        super().__init__(detector)
        self.columns = 2  # a door sample is [angle rad, force N]

    def reset(self) -> None:
        super().reset()
        self._initial = -np.inf

    def score_sample(self, t: float, x: np.ndarray) -> np.ndarray:
        s, self._initial = self._conditioned.scores(x[None, :], self._initial)
        return s[0]


# ---------------------------------------------------------------------------------------
class DoorProb(_DoorDetector):
    """The paper's probabilistic model (module docstring): threshold mu + n_sigma sigma
    per angle bin; first operation from the class (eqs. 2-4), n-th by MAP (eq. 8)."""

    param_rules = {"n_sigma": lambda v: None if isinstance(v, (int, float)) and not isinstance(v, bool) else "a number",
                   "min_sigma": positive, "mechanism_class": optional(lambda v: None if isinstance(v, str) else "a class name")}

    def __init__(self, n_sigma: float = 3.0, min_sigma: float = 0.5, bin_deg: float = 1.0, max_deg: float = 36,
                 mechanism_class: str | None = None):
        self.n_sigma = n_sigma
        self.min_sigma = min_sigma
        self.bin_deg = bin_deg
        self.max_deg = max_deg
        self.mechanism_class = mechanism_class

    # -- eqs. 2-4 -----------------------------------------------------------------------
    def _class_rows(self, mechanism_class: str | None, exclude: str | None) -> np.ndarray:
        rows = [i for i in range(len(self.vectors_))
                if (mechanism_class is None or self.classes_[i] == mechanism_class) and self.mechanisms_[i] != exclude]
        if not rows and mechanism_class is not None:
            # no other mechanism of this class was fitted: fall back to every other mechanism
            rows = [i for i in range(len(self.vectors_)) if self.mechanisms_[i] != exclude]
        if not rows:
            raise ConfigError(f"door_prob has no fitted trial of another mechanism than {exclude!r}")
        return np.array(rows)

    def first_operation(self, mechanism_class: str | None = None, exclude: str | None = None):
        """(mu, sigma^2) per bin (N, N^2): eqs. 2-4, each trial of the class's other
        mechanisms weighted 1/(its mechanism's number of trials), NaN bins left out."""
        rows = self._class_rows(mechanism_class, exclude)
        mechs = [self.mechanisms_[i] for i in rows]
        counts = {m: mechs.count(m) for m in set(mechs)}
        w = np.array([1.0 / counts[m] for m in mechs])[:, None]
        F = self.vectors_[rows]
        W = np.where(np.isfinite(F), w, 0.0)
        Fz = np.nan_to_num(F)
        with np.errstate(invalid="ignore", divide="ignore"):
            mu = (W * Fz).sum(0) / W.sum(0)
            var = (W * (Fz - mu) ** 2).sum(0) / W.sum(0)
        return _hold(mu), np.maximum(_hold(var), self.min_sigma ** 2)

    # -- eq. 8 --------------------------------------------------------------------------
    def class_prior(self, mechanism_class: str | None = None, exclude: str | None = None):
        """Per bin: (a, b^2) of mu ~ N(a, b^2) and (c, d^2) of log sigma^2 ~ N(c, d^2),
        fitted to the per-mechanism means and variances of the class's other mechanisms."""
        rows = self._class_rows(mechanism_class, exclude)
        F = self.vectors_[rows]
        names = [self.mechanisms_[i] for i in rows]
        means, logvars = [], []
        for m in dict.fromkeys(names):
            Fm = F[[j for j, n in enumerate(names) if n == m]]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                means.append(np.nanmean(Fm, axis=0))
                if len(Fm) >= 2:
                    logvars.append(np.log(np.maximum(np.nanvar(Fm, axis=0), self.min_sigma ** 2)))
        means = np.array(means)
        mu0, var0 = self.first_operation(mechanism_class, exclude)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            a = _hold(np.nanmean(means, axis=0))
            b2 = _hold(np.nanvar(means, axis=0)) if len(means) > 1 else var0
            if logvars:
                c = _hold(np.nanmean(np.array(logvars), axis=0))
                d2 = _hold(np.nanvar(np.array(logvars), axis=0)) if len(logvars) > 1 else np.ones_like(c)
            else:  # no mechanism opened twice: centre the variance prior on the class's spread
                c, d2 = np.log(var0), np.ones_like(a)
        a = np.where(np.isfinite(a), a, mu0)
        b2 = np.maximum(np.where(np.isfinite(b2), b2, var0), self.min_sigma ** 2)
        d2 = np.maximum(np.where(np.isfinite(d2), d2, 1.0), 0.05)  # keeps the prior proper with few mechanisms
        c = np.where(np.isfinite(c), c, np.log(var0))
        return a, b2, c, d2

    def nth_operation(self, previous, mechanism_class: str | None = None, exclude: str | None = None):
        """(mu, sigma^2) per bin: the MAP estimate (eq. 8) from ``previous`` (k, bins)
        earlier openings of this mechanism under the class prior, by scipy's BFGS."""
        P = np.atleast_2d(np.asarray(previous, float))
        a, b2, c, d2 = self.class_prior(mechanism_class, exclude)
        M = np.isfinite(P)
        Pz = np.nan_to_num(P)
        k = M.sum(0)
        B = len(a)

        def objective(z):
            mu, s = z[:B], z[B:]
            inv = np.exp(-s)
            r = np.where(M, Pz - mu, 0.0)
            sq = (r ** 2).sum(0)
            f = 0.5 * (inv * sq + k * s).sum() + ((mu - a) ** 2 / (2 * b2)).sum() + ((s - c) ** 2 / (2 * d2)).sum()
            g_mu = -inv * r.sum(0) + (mu - a) / b2
            g_s = 0.5 * (k - inv * sq) + (s - c) / d2
            return f, np.concatenate([g_mu, g_s])

        res = minimize(objective, np.concatenate([a, c]), jac=True, method="BFGS", options={"gtol": 1e-6})
        mu, s = res.x[:B], res.x[B:]
        return mu, np.maximum(np.exp(s), self.min_sigma ** 2)

    def moments(self, meta: dict | None = None, previous=None):
        """(mu, sigma^2) per bin for the trial ``meta`` (first or n-th operation)."""
        self.check_fitted()
        meta = meta or {}
        cls = meta.get("mechanism_class", self.mechanism_class)
        exclude = meta.get("mechanism")
        prev = self._previous(meta) if previous is None else np.atleast_2d(np.asarray(previous, float))
        if prev.size == 0:
            return self.first_operation(cls, exclude)
        return self.nth_operation(prev, cls, exclude)

    def threshold_curve(self, meta: dict | None = None, previous=None) -> np.ndarray:
        mu, var = self.moments(meta, previous)
        return mu + self.n_sigma * np.sqrt(var)

    parameter = "n_sigma"

    def _critical_ratios(self, meta, angle, force):
        # alarm where force > mu + n sigma, i.e. where n < (force - mu) / sigma
        mu, var = self.moments(meta)
        b = self._bin_of(angle)
        return (force - mu[b]) / np.sqrt(var[b])


class ConstThreshold(_DoorDetector):
    """Alarm when the tangential force exceeds ``c`` (N) at any angle."""

    param_rules = {"c": positive}

    def __init__(self, c: float = 30.0, bin_deg: float = 1.0, max_deg: float = 36):
        self.c = c
        self.bin_deg = bin_deg
        self.max_deg = max_deg

    def threshold_curve(self, meta: dict | None = None, previous=None) -> np.ndarray:
        return np.full(self.n_bins, float(self.c))

    parameter = "c"

    def _critical_ratios(self, meta, angle, force):
        return force  # alarm where force > c


class RatioThreshold(_DoorDetector):
    """Alarm when the tangential force exceeds ``r`` times the initial opening force
    (the largest force below ``initial_deg`` degrees of this opening, so far; no
    threshold while that force is <= 0)."""

    param_rules = {"r": positive, "initial_deg": non_negative}

    def __init__(self, r: float = 2.0, initial_deg: float = 1.0, bin_deg: float = 1.0, max_deg: float = 36):
        self.r = r
        self.initial_deg = initial_deg
        self.bin_deg = bin_deg
        self.max_deg = max_deg

    def threshold_curve(self, meta: dict | None = None, previous=None) -> np.ndarray:
        """Not defined before the trial is seen: r x its initial force is applied causally
        in scoring; use ``ratio_curve(vector)`` for a whole haptic vector."""
        return np.full(self.n_bins, np.nan)

    def ratio_curve(self, vector) -> np.ndarray:
        """Threshold per bin (N) for one haptic vector, as the causal rule gives it when
        the bins stream in order (NaN bins skipped): inf until an initial force is seen."""
        v = np.asarray(vector, float)
        start = np.arange(len(v)) * self.bin_deg
        inside = (start < self.initial_deg) & np.isfinite(v)
        run = np.maximum.accumulate(np.where(inside, v, -np.inf))
        return np.where(run > 0, self.r * run, np.inf)

    parameter = "r"

    def _critical_ratios(self, meta, angle, force):
        # alarm where force > r x the running initial force (once that force is > 0)
        run = self._running_initial(angle, force)
        ok = run > 0
        return force[ok] / run[ok]

    def _trial_scores(self, curve, angle, force, initial):
        # causal: the initial force is the running maximum inside the initial window; no
        # threshold until an opening force (> 0) is seen: r times a force <= 0 would lie
        # below every positive force, an alarm at the first pull
        run = self._running_initial(angle, force, initial)
        thr = np.where(run > 0, self.r * run, np.inf)
        return (force - thr)[:, None], (float(run[-1]) if len(run) else initial)

    def _running_initial(self, angle: np.ndarray, force: np.ndarray, start: float = -np.inf) -> np.ndarray:
        """The initial opening force so far at each sample: the running maximum of the
        force while the opening is below ``initial_deg`` (never below ``start``)."""
        inside = np.degrees(angle) < self.initial_deg
        return np.maximum(np.maximum.accumulate(np.where(inside, force, -np.inf)), start)
