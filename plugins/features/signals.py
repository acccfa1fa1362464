"""Named trial signals side by side, for data without a pose (a wrench-only log)."""
from __future__ import annotations

import numpy as np

from framework.errors import ConfigError
from framework.interfaces import Feature, FeatureGives, FeatureSeq
from framework.params import optional, positive
from framework.trial import Trial


def _signal_list(v) -> str | None:
    ok = isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(s, str) and s for s in v) and len(set(v)) == len(v)
    return None if ok else "a non-empty list of distinct signal names, e.g. [wrench_B]"


class Signals(Feature):
    """Sequence feature: the trial signals named in ``signals`` concatenated in that
    order, in the trial's own units and frames, with columns ``name[i]``.

    ``period`` (s) resamples linearly onto t = 0, period, 2·period, ... from the first
    sample (a ``pose_*`` signal's quaternion is kept on one hemisphere and
    renormalised); None keeps the recorded samples. Quaternion blocks of 7-column
    ``pose_*`` signals are declared to the detector (orientation on the rotation group).
    """

    param_rules = {"signals": _signal_list, "period": optional(positive)}

    def __init__(self, signals: tuple[str, ...] = ("wrench_B",), period: float | None = None):
        self.signals = signals
        self.period = period

    @property
    def requires(self) -> tuple[str, ...]:
        return tuple(self.signals)

    def gives(self) -> FeatureGives:
        """Sequences; quaternion blocks where a ``pose_*`` signal is among ``signals``."""
        return FeatureGives("sequence", quaternions=any(s.startswith("pose") for s in self.signals))

    def transform(self, trial: Trial) -> FeatureSeq:
        self.check_trial(trial)
        t = np.asarray(trial.t, float)
        t = t - t[0]
        blocks, columns, quats = [], [], []
        for name in self.signals:
            v = np.array(trial[name], dtype=float)
            if name.startswith("pose") and v.shape[1] == 7:
                flip = np.sign(np.sum(v[1:, 3:7] * v[:-1, 3:7], axis=1))
                flip[flip == 0] = 1
                v[1:, 3:7] *= np.cumprod(flip)[:, None]
                quats.append(len(columns) + 3)
            blocks.append(v)
            columns += [f"{name}[{i}]" for i in range(v.shape[1])]
        values = np.hstack(blocks)
        if not np.all(np.isfinite(values)):
            bad = [n for n, b in zip(self.signals, blocks) if not np.all(np.isfinite(b))]
            raise ConfigError(f"feature {self.plugin_name or 'signals'!r}: signal {', '.join(bad)} holds NaN or inf")
        if self.period is not None and len(t) > 1:
            t_new = np.arange(0.0, t[-1] + 1e-9, self.period)
            if not (len(t_new) == len(t) and np.allclose(t_new, t, rtol=0, atol=1e-9)):
                values = np.column_stack([np.interp(t_new, t, values[:, c]) for c in range(values.shape[1])])
                for q0 in quats:
                    values[:, q0:q0 + 4] /= np.linalg.norm(values[:, q0:q0 + 4], axis=1, keepdims=True)
                t = t_new
        return FeatureSeq(t=t, values=values, columns=tuple(columns), quaternions=tuple(quats),
                          label=trial.label, onset=trial.onset, meta=dict(trial.meta))
