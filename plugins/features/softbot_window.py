"""The Softbot paper's input window (Softbot: Software-based Lead-Through for Rigid Servo
Robots, Sec. III-A): per sample the 20 raw signals a Stäubli TX90's controller streams at
25 Hz, and at every sample the ``window`` (paper: 11) most recent steps of them,
including the current one, with (option ``differences``, paper: yes) their differences
from the previous step: 11 x 40 = 440 network inputs (220 without differences, the
paper's MLP5L_ND).

The 20 raw signals (``RAW_COLUMNS``), SI units:

- ``tau1..tau6``: the motor torques (N m), the trial's ``tau``;
- ``q1..q6``: the joint angles (rad), ``q``;
- ``x, y, z``: the flange position in the base frame B (m), from ``pose_B_E``;
- ``rx, ry, rz``: the flange rotation in B (rad) in Stäubli's convention: about x, then
  the new y, then the new z (intrinsic X-Y-Z, scipy ``Rotation.as_euler("XYZ")``);
- ``speed``: the flange speed (m/s), the norm of ``twist_B``'s linear part where the
  trial has ``twist_B``, else the position difference over the time step (0 at the
  first sample and after a gap);
- ``settled``: the controller's settled flag (0 or 1), ``settled``.

Layout of a row: step-major, the oldest step first (lag ``window - 1``), within a step
the 20 raw signals and then their 20 differences, so an LSTM reshapes a row to
(window, 40). Columns are named ``<name>@-<lag>`` and ``d<name>@-<lag>`` (``tau1@-10``,
``dtau1@-10``, ..., ``settled@0``, ``dsettled@0``). The differences of rx, ry, rz are
wrapped to [-pi, pi) so that an angle passing +-pi does not give a 2 pi step (the
angles themselves are kept as the controller gives them). Near ry = +-pi/2, the flange
facing straight out, the convention is singular and rx, rz swing against each other: the
paper's controller gave the same angles.

At the start of a trial the window is padded with the first sample (differences zero).
A gap in the time stamps (a step longer than 1.5 sample periods; the period is the
trial's median step) restarts the window the same way, so old and new samples are never mixed;
``SoftbotWindow.stream(rate)`` gives the same rows sample by sample and counts its
``restarts``.
"""
from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from framework.errors import ConfigError, InvalidInput
from framework.interfaces import Feature, FeatureGives, FeatureSeq
from framework.params import integer_at_least, positive
from framework.trial import Trial

def raw_columns(dof: int = 6) -> tuple[str, ...]:
    """The raw signals of one sample of a ``dof``-joint arm, in the order of a step's
    columns: 2 dof + 8 (the TX90's 20)."""
    return (tuple(f"tau{i}" for i in range(1, dof + 1)) + tuple(f"q{i}" for i in range(1, dof + 1))
            + ("x", "y", "z", "rx", "ry", "rz", "speed", "settled"))


def angle_columns(dof: int = 6) -> tuple[int, int, int]:
    """The columns of the rotation angles, whose differences are wrapped to [-pi, pi)."""
    return (2 * dof + 3, 2 * dof + 4, 2 * dof + 5)


#: the TX90's 20 raw signals
RAW_COLUMNS: tuple[str, ...] = raw_columns(6)
N_RAW = len(RAW_COLUMNS)
ANGLE_COLUMNS = angle_columns(6)
#: a time step longer than this many sample periods is a gap
GAP_FACTOR = 1.5


def _period(trial: Trial) -> float:
    """The trial's sample period (s): its median time step (a trial's ``meta['rate']`` is
    the control rate of the rollout, not the rate of the streamed samples)."""
    dt = np.diff(np.asarray(trial.t, float))
    return float(np.median(dt)) if dt.size else 1.0


def gap_starts(t: np.ndarray, period: float) -> np.ndarray:
    """(N,) bool: True where a window starts, at the first sample and after every step
    longer than ``GAP_FACTOR`` sample periods."""
    t = np.asarray(t, float)
    starts = np.zeros(t.shape[0], bool)
    if t.size:
        starts[0] = True
        starts[1:] = np.diff(t) > GAP_FACTOR * period
    return starts


def _euler_xyz(quat: np.ndarray) -> np.ndarray:
    """(N, 3) Stäubli rx, ry, rz (rad) of quaternions (N, 4) (x, y, z, w). At ry = +-pi/2
    (the flange facing straight out along B's x axis) the convention is singular: scipy
    then sets rz to zero and puts the whole turn about the axis into rx, as here."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        return Rotation.from_quat(quat).as_euler("XYZ")


def raw_row(tau, q, pose_B_E, settled, speed: float) -> np.ndarray:
    """(2 dof + 8,) raw signals of one sample (``raw_columns``; the TX90's 20) from the
    controller's values: torques (dof,) N m, angles (dof,) rad, flange pose (7,) in B,
    settled flag, speed m/s (e.g. the norm of twist_B's linear part): what
    ``WindowStream.update`` takes online."""
    n = len(q)
    out = np.empty(2 * n + 8)
    out[:n], out[n:2 * n] = tau, q
    pose = np.asarray(pose_B_E, float)
    out[2 * n:2 * n + 3] = pose[:3]
    out[2 * n + 3:2 * n + 6] = _euler_xyz(pose[None, 3:7])[0]
    out[2 * n + 6] = speed
    out[2 * n + 7] = 1.0 if float(np.ravel(settled)[0]) > 0.5 else 0.0
    return out


def raw_signals(trial: Trial) -> np.ndarray:
    """(N, 2 dof + 8) raw signals of every sample (``raw_columns``, SI units; the TX90's
    20), dof the width of ``q``. InvalidInput where a signal holds NaN or inf,
    ConfigError where one has the wrong width."""
    dof = trial["q"].shape[1] if "q" in trial.signals else 6
    need = {"tau": dof, "q": dof, "pose_B_E": 7, "settled": 1}
    for name, width in need.items():
        if name in trial.signals and trial[name].shape[1] != width:
            raise ConfigError(f"feature 'softbot_window': signal {name!r} must have {width} columns "
                              f"(one per joint of q, a pose (7), a flag), got {trial[name].shape[1]}")
    pose = np.asarray(trial["pose_B_E"], float)
    for name in ("tau", "q", "pose_B_E", "settled") + (("twist_B",) if "twist_B" in trial.signals else ()):
        if not np.all(np.isfinite(trial[name])):
            bad = np.argwhere(~np.isfinite(np.asarray(trial[name], float)))[0].tolist()
            raise InvalidInput(f"invalid input: signal {name!r} contains NaN or inf (at sample, column {bad})")
    n = len(trial)
    pos = pose[:, :3]
    euler = _euler_xyz(pose[:, 3:7]) if n else np.zeros((0, 3))
    if "twist_B" in trial.signals:
        speed = np.linalg.norm(np.asarray(trial["twist_B"], float)[:, :3], axis=1)
    else:
        t = np.asarray(trial.t, float)
        speed = np.zeros(n)
        if n > 1:
            speed[1:] = np.linalg.norm(np.diff(pos, axis=0), axis=1) / np.diff(t)
            speed[gap_starts(t, _period(trial))] = 0.0
    settled = (np.asarray(trial["settled"], float)[:, 0] > 0.5).astype(float)
    return np.column_stack([np.asarray(trial["tau"], float), np.asarray(trial["q"], float), pos, euler,
                            speed, settled])


def _differences(raw: np.ndarray, starts: np.ndarray) -> np.ndarray:
    d = np.zeros_like(raw)
    d[1:] = raw[1:] - raw[:-1]
    a = list(angle_columns((raw.shape[1] - 8) // 2))
    d[:, a] = (d[:, a] + np.pi) % (2 * np.pi) - np.pi
    d[starts] = 0.0
    return d


def windows(raw: np.ndarray, window: int = 11, differences: bool = True,
            starts: np.ndarray | None = None) -> np.ndarray:
    """(N, window * 40) rows (``window * 20`` without differences) of the raw signals
    ``raw`` (N, 20; 2 dof + 8 for another arm): step-major, oldest first, each step its
    raw signals then their differences. ``starts`` (N,) bool marks where a window
    restarts (padded with that sample, differences zero); default: only at the first
    sample."""
    raw = np.asarray(raw, float)
    if raw.ndim != 2 or raw.shape[1] < 10 or raw.shape[1] % 2:
        raise InvalidInput(f"invalid input: raw signals must be (N, 2 dof + 8), e.g. (N, {N_RAW}), got {raw.shape}")
    if not np.all(np.isfinite(raw)):
        raise InvalidInput(f"invalid input: raw signals contain NaN or inf (at {np.argwhere(~np.isfinite(raw))[0].tolist()})")
    n = raw.shape[0]
    if starts is None:
        starts = np.zeros(n, bool)
        starts[:1] = True
    starts = np.asarray(starts, bool)
    idx = np.arange(n)
    first = np.maximum.accumulate(np.where(starts, idx, 0)) if n else idx  # the first sample of each row's segment
    lags = np.arange(window - 1, -1, -1)
    src = np.maximum(idx[:, None] - lags[None, :], first[:, None])  # (N, window) sample of each step
    blocks = [raw]
    if differences:
        blocks.append(_differences(raw, starts))
    step = np.concatenate(blocks, axis=1)  # (N, 20 or 40)
    # a padded step (src clamped to the segment's first sample) has zero differences: d[first] = 0
    return step[src].reshape(n, -1)


def column_names(window: int = 11, differences: bool = True, dof: int = 6) -> tuple[str, ...]:
    """The names of ``windows``' columns: ``<name>@-<lag>`` and ``d<name>@-<lag>``."""
    out, raw = [], raw_columns(dof)
    for lag in range(window - 1, -1, -1):
        suffix = f"@-{lag}" if lag else "@0"
        out += [c + suffix for c in raw]
        if differences:
            out += ["d" + c + suffix for c in raw]
    return tuple(out)


class WindowStream:
    """The window sample by sample: ``update(t, raw_row)`` with the 20 raw signals of one
    sample (s, ``RAW_COLUMNS``) returns its row, the same as ``windows`` gives in batch.
    A NaN or inf sample raises InvalidInput; a step longer than 1.5 sample periods
    restarts the window (``restarts`` counts them); time must increase."""

    def __init__(self, rate: float, window: int = 11, differences: bool = True, dof: int = 6):
        if not (isinstance(rate, (int, float)) and np.isfinite(rate) and rate > 0):
            raise ConfigError(f"softbot_window stream: rate={rate!r} is invalid; allowed: a finite rate > 0 (Hz)")
        self.rate, self.window, self.differences = float(rate), int(window), bool(differences)
        self._gap = GAP_FACTOR / self.rate
        self._n = n = 2 * int(dof) + 8
        self._columns = raw_columns(int(dof))
        self._w = 2 * n if self.differences else n
        self._buf = np.zeros((self.window, self._w))
        self._angles = np.array(angle_columns(int(dof)))
        self.reset()

    def reset(self) -> None:
        """Forget the samples: the next one starts a window (not counted as a restart)."""
        self._t = None
        self._prev = None
        self.restarts = 0

    def update(self, t: float, raw_row) -> np.ndarray:
        x = np.asarray(raw_row, float)
        N = self._n
        if x.shape != (N,):
            raise InvalidInput(f"invalid input at t={t}: a sample has {N} raw signals ({', '.join(self._columns)}), "
                               f"got shape {x.shape}")
        if not (np.isfinite(x).all() and np.isfinite(t)):
            raise InvalidInput(f"invalid input at t={t}: sample contains NaN or inf")
        buf = self._buf
        if self._t is not None and t <= self._t:
            raise InvalidInput(f"invalid input at t={t}: time stamps must increase (previous {self._t})")
        if self._t is None or t - self._t > self._gap:
            if self._t is not None:
                self.restarts += 1
            buf[:, :N] = x
            buf[:, N:] = 0.0
        else:
            buf[:-1] = buf[1:]
            buf[-1, :N] = x
            if self.differences:
                d = x - self._prev
                a = self._angles
                d[a] = (d[a] + np.pi) % (2 * np.pi) - np.pi
                buf[-1, N:] = d
        self._t, self._prev = float(t), x
        return buf.ravel().copy()


def _bool(v) -> str | None:
    return None if isinstance(v, bool) else "true or false"


class SoftbotWindow(Feature):
    """Sequence feature ``softbot_window``: at every sample the ``window`` most recent
    steps of the 20 raw signals (and, with ``differences``, their differences): the
    Softbot paper's 440 network inputs (220 without differences); an arm of another dof
    (the Franka's 7) gives 2 dof + 8 raw signals a step. The FeatureSeq carries the
    trial's ``sample_labels``, label, onset and meta, plus meta ``window`` and
    ``step_width`` (40 or 20 on the TX90: the columns of one step) and ``restarts``
    (gaps found)."""

    requires = ("tau", "q", "pose_B_E", "settled")
    param_rules = {"window": integer_at_least(1), "differences": _bool}

    def __init__(self, window: int = 11, differences: bool = True):
        self.window = window
        self.differences = differences

    def gives(self) -> FeatureGives:
        """Sequences carrying the trial's per-sample labels (where it has them); the
        columns depend on the arm's dof."""
        return FeatureGives("sequence", sample_labels=True)

    def step_width(self, dof: int = 6) -> int:
        """Columns of one step of a ``dof``-joint arm."""
        return (2 if self.differences else 1) * (2 * dof + 8)

    def columns(self, dof: int = 6) -> tuple[str, ...]:
        return column_names(self.window, self.differences, dof)

    def transform(self, trial: Trial) -> FeatureSeq:
        self.validate()
        self.check_trial(trial)
        raw = raw_signals(trial)
        starts = gap_starts(trial.t, _period(trial))
        values = windows(raw, self.window, self.differences, starts)
        meta = dict(trial.meta)
        dof = (raw.shape[1] - 8) // 2
        meta.update(window=self.window, step_width=self.step_width(dof), restarts=int(starts[1:].sum()))
        return FeatureSeq(t=np.asarray(trial.t, float), values=values, columns=self.columns(dof), label=trial.label,
                          onset=trial.onset, meta=meta, sample_labels=trial.sample_labels)

    def stream(self, rate: float, dof: int = 6) -> WindowStream:
        """The window online at ``rate`` (Hz) of a ``dof``-joint arm: ``update(t,
        raw_row)`` per sample."""
        self.validate()
        if positive(rate) is not None:
            raise ConfigError(f"softbot_window stream: rate={rate!r} is invalid; allowed: a finite rate > 0 (Hz)")
        return WindowStream(rate, self.window, self.differences, dof)
