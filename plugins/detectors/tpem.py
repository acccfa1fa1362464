"""TPEM: the skill-frame predictive encoding model of the TPEM paper.

Fit (eq. 1): every training sequence is padded to the longest one by repeating its
last sample; the time axis is cut into N_s segments of length Δt_s. Per segment j the
model stores, at the support point τ_j (the segment's centre), the mean and standard
deviation of every scalar channel (position, wrench) over all samples of all training
trials in the segment, and for each orientation the mean quaternion (the principal
eigenvector of the quaternions' outer-product matrix, Markley et al. 2007, via
scipy's ``Rotation.mean``) with the per-axis RMS of the orientation error about it.

Run time (eqs. 6-8): mean and σ are interpolated linearly between support points
(before τ_0 and after τ_{N_s-1} they are held). The orientation error of a sample is
e = 2·sign(w)·vec(q̄⁻¹ ⊗ q), the small-angle rotation vector; the interpolated mean
quaternion is the normalised linear blend of its two neighbours (the same arithmetic
in batch and streaming, so both give bit-identical scores). Each channel's score is
|z| = |x − µ(t)| / σ(t); an alarm fires when a channel stays above k on l consecutive
samples (eq. 9).

σ is floored at ``min_sigma_ratio`` times the channel's overall standard deviation in
the training data, so a channel that never varies within a segment (a force that is
exactly zero before contact) cannot give infinite scores.

Time base (``align``): ``time`` segments the time since the start of the skill, as
above. ``phases`` segments every phase of the skill on its own, on the time since the
phase began (the phases are the robot program's, ``meta['phases']``: [name, start]
pairs, the same names in the same order in every training trial), each trial padded
within a phase by its last sample of that phase. A skill whose phases switch on a sensed
event (the screw's search ends when the thread start drops in, after a random angle)
otherwise mixes, at one time since the start, trials that search with trials that
tighten. Online the program tells the monitor when it enters a phase
(``Monitor.enter_phase(name, t)``); batch scoring reads ``meta['phases']``.

Short phases: a phase that has no sample at the feature's period in some training trial
(a recorded 5 ms phase at 50 ms), or lasts less than ``min_phase_duration`` s there, is
short. ``short_phases=merge`` (default) merges it, in every trial and online, into the
phase after it (whose clock then starts at the short phase's start), the last phase into
the one before it, and says so in one warning; ``short_phases=error`` refuses, naming
the trial and the phase.

Persistence ``l``: a count of samples, or a duration (``"0.1s"``, ``"100ms"``) that the
fit turns into the samples covering it at the training sequences' period
(``framework.params.to_samples``). An ``l`` longer than every training trial can never
alarm on trials like them: the fit says so in one warning, with the figures.
"""
from __future__ import annotations

import math
import warnings
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm.auto import tqdm

from framework.errors import ConfigError, InvalidInput
from framework.interfaces import Detector, FeatureSeq, Monitor, check_finite
from framework.params import duration_s, in_range, one_of, optional, positive, samples_or_duration, to_samples

#: relative tolerance of comparisons of periods and durations (time stamps carry round-off)
RTOL = 1e-6


class TPEM(Detector):
    """Skill-frame predictive encoding model (segment-wise mean and σ "hose").

    Parameters: ``k`` z-score threshold; ``l`` samples the threshold must be exceeded
    in a row, or a duration (``"0.1s"``); ``segment_duration`` Δt_s in seconds;
    ``min_sigma_ratio`` floor of σ relative to the channel's overall training standard
    deviation; ``align`` ``time`` (segments of the time since the skill's start) or
    ``phases`` (of the time since the start of each skill phase, from ``meta['phases']``);
    ``short_phases`` ``merge`` or ``error`` and ``min_phase_duration`` (s or None) for
    phases too short to segment (module docstring).
    """

    param_rules = {
        "k": positive,
        "l": samples_or_duration(1),
        "segment_duration": positive,
        "min_sigma_ratio": in_range(0.0, 1.0),
        "align": one_of("time", "phases"),
        "short_phases": one_of("merge", "error"),
        "min_phase_duration": optional(positive),
    }

    def __init__(self, k: float = 4.0, l: int | str = 20, segment_duration: float = 0.05,
                 min_sigma_ratio: float = 0.02, align: str = "time", short_phases: str = "merge",
                 min_phase_duration: float | None = None):
        self._store_params(locals())

    @property
    def threshold(self) -> float:
        return float(self.k)

    @property
    def persistence(self) -> int:
        """``l`` in samples (a duration at the fitted period)."""
        if duration_s(self.l) is None:
            return int(self.l)
        if not hasattr(self, "period_"):
            raise ConfigError(f"tpem: l={self.l!r} is a duration: its samples are known once fitted")
        return to_samples(self.l, self.period_)

    # ------------------------------------------------------------------------------------
    def needs_meta(self) -> tuple[str, ...]:
        return ("phases",) if self.align == "phases" else ()

    def fit(self, features: Sequence[FeatureSeq], labels=None) -> "TPEM":
        self.validate()
        features = list(features)
        if not features:
            raise ConfigError("tpem: fit needs at least one training trial, got 0")
        first = features[0]
        cols = tuple(first.columns)
        quat_starts = tuple(first.quaternions)
        quat_cols = {c for q in quat_starts for c in range(q, q + 4)}
        scalar = [c for c in range(len(cols)) if c not in quat_cols]
        periods = []
        for f in features:
            if tuple(f.columns) != cols:
                raise ConfigError("tpem: all training sequences must have the same columns")
            if len(f) < 2:
                raise ConfigError("tpem: every training sequence needs at least 2 samples")
            periods.append(float(np.median(np.diff(f.t))))
        dt = float(np.median(periods))
        if max(abs(p - dt) for p in periods) > 0.01 * dt:
            raise ConfigError(
                f"tpem: training sequences have different sample periods ({min(periods)}..{max(periods)} s); "
                "resample them with the feature's period"
            )
        if self.segment_duration < dt * (1 - RTOL):
            raise ConfigError(
                f"tpem: segment_duration={self.segment_duration} s is shorter than the sample period {dt} s"
            )
        _warn_persistence(to_samples(self.l, dt), self.l, dt, features)
        merged: tuple = ()
        if self.align == "phases":
            names = _phase_names(features[0])
            for f in features[1:]:
                if _phase_names(f) != names:
                    raise ConfigError(f"tpem: align=phases needs the same phases in every training trial, got "
                                      f"{list(names)} and {list(_phase_names(f))}")
            merged = self._merge_short(features, names, dt)
            names = tuple(n for n in names if n not in {m[0] for m in merged})
        else:
            names = ("",)
        # per phase, every trial's samples of the phase (from the sample at or after its start)
        pieces = [[] for _ in names]
        for i, f in enumerate(tqdm(features, desc="fitting tpem", unit="trial", leave=False)):
            idx, _ = self._phase_of(np.asarray(f.t, float), f, names, merged)
            v = np.asarray(f.values, float)
            for p in range(len(names)):
                piece = v[idx == p]
                if len(piece) == 0:  # a phase that only merging left empty: the trial's own short one
                    raise ConfigError(f"tpem: phase {names[p]!r} of training trial {_trial_name(f, i)} has no "
                                      f"samples at the period {dt:.6g} s")
                pieces[p].append(piece)

        # per phase: pad every trial to the longest one by repeating the last sample (eq. 1)
        # and cut the time since the phase's start into segments
        blocks, durations, offsets = [], [], []
        for p in range(len(names)):
            n_grid = max(len(v) for v in pieces[p])
            durations.append((n_grid - 1) * dt)
            seg_of = (np.arange(n_grid) * dt / self.segment_duration).astype(int)
            n_seg_p = int(seg_of[-1]) + 1  # every segment holds samples
            padded = np.empty((len(features), n_grid, len(cols)))
            for i, v in enumerate(pieces[p]):
                padded[i, : len(v)] = v
                padded[i, len(v):] = v[-1]
            offsets.append(len(blocks))
            blocks += [padded[:, seg_of == j, :].reshape(-1, len(cols)) for j in range(n_seg_p)]
        n_seg = len(blocks)
        t_end = sum(durations)

        mean_s, std_s, mean_q, rms_q = _segment_statistics(blocks, scalar, quat_starts, self.min_sigma_ratio)

        self.period_ = dt
        self.duration_ = t_end
        self.n_segments_ = n_seg
        self.phases_ = tuple(names)
        #: (name, the fitted phase it joins, whether that phase follows it) of each merged short phase
        self.merged_phases_ = merged
        self.phase_offsets_ = tuple(offsets)
        self.phase_segments_ = tuple(np.diff(offsets + [n_seg]).tolist())
        #: support points' times since the start of their phase
        self.support_t_ = np.concatenate([(np.arange(n) + 0.5) * self.segment_duration for n in self.phase_segments_])
        self.columns_ = cols
        self.scalar_columns_ = scalar
        self.quaternion_columns_ = quat_starts
        self.mean_ = mean_s
        self.sigma_ = std_s
        self.mean_quat_ = mean_q
        self.sigma_quat_ = rms_q
        names = [cols[c] for c in scalar]
        for q0 in quat_starts:
            base = cols[q0].rstrip("x") or "q"
            names += [f"{base}_err_{a}" for a in "xyz"]
        self.channels_ = names
        # differences between neighbouring support points, for the interpolation
        self.dmean_ = _steps(mean_s)
        self.dsigma_ = _steps(std_s)
        self.dmean_quat_ = _steps(mean_q)
        self.dsigma_quat_ = _steps(rms_q)
        return self

    # ------------------------------------------------------------------------------------
    def _merge_short(self, features: list[FeatureSeq], names: tuple[str, ...], dt: float) -> tuple:
        """The short phases of the training trials (module docstring) as ``merged_phases_``
        entries; refused with ``short_phases=error`` or when every phase is short."""
        short: dict[str, str] = {}  # name -> why, for its first trial
        for i, f in enumerate(features):
            t = np.asarray(f.t, float)
            starts = [float(p[1]) for p in f.meta["phases"]]
            ends = starts[1:] + [float(t[-1]) + dt]
            for name, a, b in zip(names, starts, ends):
                n = int(np.count_nonzero((t >= a) & (t < b)))
                too_short = self.min_phase_duration is not None and b - a < self.min_phase_duration * (1 - RTOL)
                if name not in short and (n == 0 or too_short):
                    short[name] = (f"phase {name!r} of training trial {_trial_name(f, i)} lasts {b - a:.6g} s "
                                   f"({n} samples at the period {dt:.6g} s"
                                   + (f", min_phase_duration={self.min_phase_duration} s)" if too_short else ")"))
        if not short:
            return ()
        if self.short_phases == "error":
            raise ConfigError(f"tpem: {next(iter(short.values()))}; set detector.short_phases=merge to merge short "
                              "phases into the next one, or a shorter feature.period")
        kept = [n for n in names if n not in short]
        if not kept:
            raise ConfigError(f"tpem: every phase is short ({'; '.join(short.values())}); use align=time or a "
                              "shorter feature.period")
        merged = []
        for i, name in enumerate(names):
            if name in short:
                after = [n for n in names[i + 1:] if n in kept]
                before = [n for n in names[:i] if n in kept]
                merged.append((name, after[0], True) if after else (name, before[-1], False))
        warnings.warn("tpem: merged short phases into their neighbours: " + "; ".join(
            f"{why} -> into {into!r}" for (name, into, _), why in zip(merged, (short[m[0]] for m in merged)))
            + " (detector.short_phases=error refuses instead)", stacklevel=3)
        return tuple(merged)

    def _phase_of(self, t: np.ndarray, x: FeatureSeq | None, names=None, merged=None):
        """Per sample: the index of its phase (in ``names``, default the fitted phases) and
        the phase's start time (s, on the sequence's time axis). A merged short phase
        (``merged``, default the fitted ones) belongs to the phase after it, whose start
        becomes its start, or to the one before it."""
        names = self.phases_ if names is None else names
        merged = getattr(self, "merged_phases_", ()) if merged is None else merged
        if names == ("",):
            return np.zeros(len(t), np.int64), np.zeros(len(t))
        phases = (x.meta if x is not None else {}).get("phases")
        if not phases:
            raise InvalidInput("tpem (align=phases): the sequence has no meta['phases'] ([name, start] pairs)")
        if merged:
            into_next = {m[0]: m[2] for m in merged}
            kept, pending = [], None
            for name, start in phases:
                if name not in into_next:
                    kept.append([name, start if pending is None else pending])
                    pending = None
                elif into_next[name] and pending is None:
                    pending = start
            phases = kept or phases
        pos = {n: i for i, n in enumerate(names)}
        unknown = [p[0] for p in phases if p[0] not in pos]
        if unknown:
            raise InvalidInput(f"tpem (align=phases): phase {unknown[0]!r} is not one of the fitted {list(names)}")
        starts = np.array([float(p[1]) for p in phases])
        k = np.searchsorted(starts, t, side="right") - 1
        if len(t) and k[0] < 0:
            raise InvalidInput(f"tpem (align=phases): sample at t={t[0]} precedes the first phase ({phases[0][1]} s)")
        return np.array([pos[p[0]] for p in phases], np.int64)[k], starts[k]

    def _locate(self, t: np.ndarray, phase: np.ndarray, start: np.ndarray):
        """Segment index j (into the tables) and blend weight w per sample of phase index
        ``phase`` started at ``start``."""
        off = np.asarray(self.phase_offsets_, np.int64)[phase]
        n = np.asarray(self.phase_segments_, np.int64)[phase]
        u = ((t - start) - 0.5 * self.segment_duration) / self.segment_duration
        u = np.minimum(np.maximum(u, 0.0), (n - 1).astype(float))
        j = np.minimum(np.floor(u).astype(np.int64), np.maximum(n - 2, 0))
        w = np.where(n == 1, 0.0, u - j)
        return off + j, w

    def hose(self, t: np.ndarray, phase: int = 0):
        """Interpolated (mean, σ) of the scalar channels at times t (s since the start of
        fitted phase number ``phase``): two (N, c) arrays."""
        t = np.asarray(t, float)
        return self._hose_at(*self._locate(t, np.full(len(t), phase, np.int64), np.zeros(len(t))))

    def hose_along(self, x: FeatureSeq):
        """(mean, σ) of the scalar channels at the samples of ``x``, on its phases."""
        t = np.asarray(x.t, float)
        return self._hose_at(*self._locate(t, *self._phase_of(t, x)))

    def _hose_at(self, j: np.ndarray, w: np.ndarray):
        """(mean, σ) of the scalar channels blended with weights w after support points j."""
        return self.mean_[j] + w[:, None] * self.dmean_[j], self.sigma_[j] + w[:, None] * self.dsigma_[j]

    def score(self, x: FeatureSeq) -> np.ndarray:
        self.check_fitted()
        check_finite(x.values, "feature sequence")
        return self._score_rows(np.asarray(x.t, float), np.asarray(x.values, float), x)

    def _score_rows(self, t: np.ndarray, X: np.ndarray, x: FeatureSeq | None = None) -> np.ndarray:
        if X.shape[1] != len(self.columns_):
            raise InvalidInput(f"tpem: expected {len(self.columns_)} feature columns, got {X.shape[1]}")
        j, w = self._locate(t, *self._phase_of(t, x))
        mu, sig = self._hose_at(j, w)
        out = [np.abs(X[:, self.scalar_columns_] - mu) / sig]
        for g, q0 in enumerate(self.quaternion_columns_):
            qm = self.mean_quat_[j, g] + w[:, None] * self.dmean_quat_[j, g]
            n = np.sqrt(qm[:, 0] * qm[:, 0] + qm[:, 1] * qm[:, 1] + qm[:, 2] * qm[:, 2] + qm[:, 3] * qm[:, 3])
            qm = qm / n[:, None]
            sq = self.sigma_quat_[j, g] + w[:, None] * self.dsigma_quat_[j, g]
            out.append(np.abs(_quat_error(qm, X[:, q0:q0 + 4])) / sq)
        return np.hstack(out)

    def monitor(self) -> "TPEMMonitor":
        self.check_fitted()
        return TPEMMonitor(self)


def _segment_statistics(blocks: list[np.ndarray], scalar: list[int], quat_starts: tuple[int, ...],
                        min_sigma_ratio: float):
    """Per segment (one block of samples (M, columns) each): mean and σ of the scalar
    channels (n_seg, c), mean quaternion (n_seg, g, 4) in one hemisphere along the
    segments, and the per-axis RMS of the orientation error about it (n_seg, g, 3) in rad;
    both σ floored at ``min_sigma_ratio`` times the overall spread (module docstring)."""
    n_seg = len(blocks)
    mean_s = np.empty((n_seg, len(scalar)))
    std_s = np.empty((n_seg, len(scalar)))
    mean_q = np.empty((n_seg, len(quat_starts), 4))
    rms_q = np.empty((n_seg, len(quat_starts), 3))
    overall = np.concatenate([b[:, scalar] for b in blocks]).std(axis=0)
    for j in range(n_seg):
        block = blocks[j]
        mean_s[j] = block[:, scalar].mean(axis=0)
        std_s[j] = block[:, scalar].std(axis=0, ddof=1 if len(block) > 1 else 0)
        for g, q0 in enumerate(quat_starts):
            qm = Rotation.from_quat(block[:, q0:q0 + 4]).mean().as_quat()
            mean_q[j, g] = qm
            rms_q[j, g] = np.sqrt(np.mean(_quat_error(np.broadcast_to(qm, (len(block), 4)), block[:, q0:q0 + 4]) ** 2, axis=0))
    # the same hemisphere for neighbouring means, so the linear blend is well defined
    for j in range(1, n_seg):
        for g in range(len(quat_starts)):
            if np.dot(mean_q[j, g], mean_q[j - 1, g]) < 0:
                mean_q[j, g] *= -1
    overall_q = rms_q.max(axis=0)
    std_s = np.maximum(std_s, min_sigma_ratio * np.maximum(overall, 1e-12))
    rms_q = np.maximum(rms_q, min_sigma_ratio * np.maximum(overall_q, 1e-12))
    return mean_s, std_s, mean_q, rms_q


def _steps(a: np.ndarray) -> np.ndarray:
    """a[j + 1] - a[j] along the segments (zeros for a single segment)."""
    return np.diff(a, axis=0) if len(a) > 1 else np.zeros_like(a)


def _quat_error(qm: np.ndarray, q: np.ndarray) -> np.ndarray:
    """e = 2·sign(w)·vec(qm⁻¹ ⊗ q) for (N, 4) arrays of (x, y, z, w) quaternions."""
    ax, ay, az, aw = -qm[:, 0], -qm[:, 1], -qm[:, 2], qm[:, 3]
    bx, by, bz, bw = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    w = aw * bw - ax * bx - ay * by - az * bz
    s = np.where(w < 0, -2.0, 2.0)
    return np.stack([s * x, s * y, s * z], axis=1)


class TPEMMonitor(Monitor):
    """Streaming TPEM in plain Python floats: the same operations in the same order as
    the batch path (IEEE +, −, ×, ÷ and sqrt round identically), at a few µs a sample."""

    def __init__(self, detector: TPEM):
        d = detector
        self._half = 0.5 * d.segment_duration
        self._dts = float(d.segment_duration)
        self._phase_index = {n: i for i, n in enumerate(d.phases_)}
        self._merged = {m[0]: (m[1], m[2]) for m in getattr(d, "merged_phases_", ())}
        self._timed = d.phases_ == ("",)
        self._offsets = list(d.phase_offsets_)
        self._nseg = list(d.phase_segments_)
        self._scalar = list(d.scalar_columns_)
        self._mean = d.mean_.tolist()
        self._dmean = d.dmean_.tolist()
        self._sig = d.sigma_.tolist()
        self._dsig = d.dsigma_.tolist()
        self._quats = list(d.quaternion_columns_)
        self._mq = d.mean_quat_.tolist()
        self._dq = d.dmean_quat_.tolist()
        self._sq = d.sigma_quat_.tolist()
        self._dsq = d.dsigma_quat_.tolist()
        self._ncols = len(d.columns_)
        self._nch = len(d.channels_)
        super().__init__(detector)

    def reset(self) -> None:
        super().reset()
        self._runs = [0] * self._nch
        self._phase = 0 if self._timed else None
        self._start = 0.0
        self._pending = None  # start of merged short phases the next phase takes over

    def enter_phase(self, name: str, t: float) -> None:
        """The skill entered phase ``name`` at time ``t`` (s): with align=phases the hose
        follows the time since then; with align=time nothing changes."""
        if self._timed:
            return
        if name in self._merged:  # a short phase: the next phase's hose from now, or the previous one's
            into, after = self._merged[name]
            if after:
                self._pending = float(t) if self._pending is None else self._pending
                self._phase, self._start = self._phase_index[into], self._pending
            return
        if name not in self._phase_index:
            raise InvalidInput(f"tpem (align=phases): phase {name!r} is not one of the fitted {list(self._phase_index)}")
        self._phase = self._phase_index[name]
        self._start = float(t) if self._pending is None else self._pending
        self._pending = None

    def score_sample(self, t: float, x) -> list[float]:
        if self._phase is None:
            raise InvalidInput(f"invalid input at t={t}: tpem (align=phases) needs enter_phase(name, t) "
                               "before the first sample")
        n = self._nseg[self._phase]
        u = ((t - self._start) - self._half) / self._dts
        u = min(max(u, 0.0), float(n - 1))
        j = min(math.floor(u), max(n - 2, 0))
        w = 0.0 if n == 1 else u - j
        j += self._offsets[self._phase]
        mean, dmean, sig, dsig = self._mean[j], self._dmean[j], self._sig[j], self._dsig[j]
        out = []
        for i, c in enumerate(self._scalar):
            out.append(abs(x[c] - (mean[i] + w * dmean[i])) / (sig[i] + w * dsig[i]))
        for g, q0 in enumerate(self._quats):
            m, dm, s, ds = self._mq[j][g], self._dq[j][g], self._sq[j][g], self._dsq[j][g]
            qx = m[0] + w * dm[0]
            qy = m[1] + w * dm[1]
            qz = m[2] + w * dm[2]
            qw = m[3] + w * dm[3]
            n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
            ax, ay, az, aw = -(qx / n), -(qy / n), -(qz / n), qw / n
            bx, by, bz, bw = x[q0], x[q0 + 1], x[q0 + 2], x[q0 + 3]
            ex = aw * bx + ax * bw + ay * bz - az * by
            ey = aw * by - ax * bz + ay * bw + az * bx
            ez = aw * bz + ax * by - ay * bx + az * bw
            ew = aw * bw - ax * bx - ay * by - az * bz
            sg = -2.0 if ew < 0 else 2.0
            out.append(abs(sg * ex) / (s[0] + w * ds[0]))
            out.append(abs(sg * ey) / (s[1] + w * ds[1]))
            out.append(abs(sg * ez) / (s[2] + w * ds[2]))
        return out

    def update(self, t: float, x_t) -> bool:
        t, x = self.accept(t, x_t)
        x = x.tolist()
        scores = self.score_sample(t, x)
        k, runs, fire = self._thr, self._runs, False
        for i, s in enumerate(scores):
            if s > k:
                runs[i] += 1
                if runs[i] >= self._len:
                    fire = True
            else:
                runs[i] = 0
        if fire:
            self.alarms.append(t)
        return fire


def _trial_name(x: FeatureSeq, i: int) -> str:
    """How a message names training sequence ``i``: its trial's name or source, else its
    seed, else its position."""
    meta = x.meta or {}
    for key in ("name", "source"):
        if meta.get(key):
            return repr(str(meta[key]))
    return f"#{i} (seed {meta['seed']})" if meta.get("seed") is not None else f"#{i}"


def _warn_persistence(n: int, given, dt: float, features) -> None:
    """One warning where a persistence of ``n`` samples at period ``dt`` is longer than
    every training sequence: no alarm is possible on sequences like them."""
    longest = max(len(f) for f in features)
    if n > longest:
        warnings.warn(f"tpem: l={given} is {n} samples ({(n - 1) * dt:.6g} s at {dt:.6g} s a sample), longer than every "
                      f"training trial (at most {longest} samples, {(longest - 1) * dt:.6g} s): it can never alarm on "
                      f"trials like them; set l to at most {longest} samples or a duration such as "
                      f"l={max(dt, (longest // 2) * dt):.3g}s", stacklevel=3)


def _phase_names(x: FeatureSeq) -> tuple[str, ...]:
    phases = x.meta.get("phases")
    if not phases:
        raise ConfigError("tpem: align=phases needs training sequences with meta['phases'] ([name, start] pairs)")
    return tuple(str(p[0]) for p in phases)
