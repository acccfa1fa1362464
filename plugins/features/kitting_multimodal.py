"""The per-sample multimodal feature of the human-robot kitting comparison (a Baxter
picking and placing objects; six deep unsupervised detectors compared by AUC per
modality): the wrench, velocity and tactile modalities, any non-empty subset of them.

Modalities (``modalities``), per sample, SI units, in the order given:

- ``wrench``: force (N) and torque (N m) of the wrist F/T sensor, the signal
  ``wrench`` (default ``ft_E``, the sensor's own reading in its frame; a recorded
  ``geometry_msgs/WrenchStamped`` is the same), columns ``fx fy fz tx ty tz``;
  with ``norms`` also ``|f|`` and ``|t|``.
- ``velocity``: the end effector's Cartesian linear (m/s) and angular (rad/s) velocity,
  the signal ``velocity`` (default ``twist_B``: the robot's own end-point velocity in
  its base frame, as Baxter's ``EndpointState`` reports it), columns ``vx vy vz wx wy
  wz``; with ``norms`` also ``|v|`` and ``|w|``.
- ``tactile``: per finger pad (the signals ``tactile``, default the Baxter's
  ``tactile_left`` and ``tactile_right``, 4 x 7 = 28 taxels each, Pa) the statistics
  ``tactile_stats`` over its taxels: ``std`` (the paper's choice, found the most useful),
  ``max``, ``top5`` (the mean of the five largest) and ``mean``; columns
  ``<pad>.<stat>``. ``norms`` does not apply.

The feature is stateless per sample: ``KittingMultimodal.rows`` computes the block of
any number of samples and ``step`` one sample online, with the same arithmetic. A
sample holding NaN or inf is refused (``InvalidInput``) naming the signal.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from framework.errors import ConfigError, InvalidInput
from framework.interfaces import Feature, FeatureGives, FeatureSeq
from framework.trial import Trial

MODALITIES = ("wrench", "velocity", "tactile")
TACTILE_STATS = ("std", "max", "top5", "mean")
#: the modality names of the paper's tables
SHORT = {"wrench": "F", "velocity": "V", "tactile": "T"}
TOP = 5


def _subset_rule(allowed):
    def rule(v) -> str | None:
        ok = (isinstance(v, (list, tuple)) and len(v) > 0 and all(x in allowed for x in v)
              and len(set(v)) == len(v))
        return None if ok else f"a non-empty list of distinct names of {', '.join(allowed)}"
    return rule


def _name_rule(v) -> str | None:
    return None if isinstance(v, str) and v else "a signal name"


def _names_rule(v) -> str | None:
    ok = isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(s, str) and s for s in v) \
        and len(set(v)) == len(v)
    return None if ok else "a non-empty list of distinct signal names, e.g. [tactile_left, tactile_right]"


def _bool_rule(v) -> str | None:
    return None if isinstance(v, bool) else "true or false"


def tactile_stats(P: np.ndarray, stats: Sequence[str]) -> np.ndarray:
    """(N, len(stats)) statistics of the taxels of one pad ``P`` (N, n_taxels), Pa."""
    P = np.asarray(P, float)
    out = np.empty((P.shape[0], len(stats)))
    for i, s in enumerate(stats):
        if s == "std":
            out[:, i] = P.std(axis=1)
        elif s == "max":
            out[:, i] = P.max(axis=1)
        elif s == "mean":
            out[:, i] = P.mean(axis=1)
        else:  # top5
            out[:, i] = np.sort(P, axis=1)[:, -TOP:].mean(axis=1)
    return out


class KittingMultimodal(Feature):
    __doc__ = __doc__

    param_rules = {"modalities": _subset_rule(MODALITIES), "norms": _bool_rule,
                   "tactile_stats": _subset_rule(TACTILE_STATS), "wrench": _name_rule, "velocity": _name_rule,
                   "tactile": _names_rule}

    def __init__(self, modalities: Sequence[str] = MODALITIES, norms: bool = True,
                 tactile_stats: Sequence[str] = ("std",), wrench: str = "ft_E", velocity: str = "twist_B",
                 tactile: Sequence[str] = ("tactile_left", "tactile_right")):
        self._store_params(locals())

    @property
    def requires(self) -> tuple[str, ...]:
        need = []
        if "wrench" in self.modalities:
            need.append(self.wrench)
        if "velocity" in self.modalities:
            need.append(self.velocity)
        if "tactile" in self.modalities:
            need += list(self.tactile)
        return tuple(need)

    def gives(self) -> FeatureGives:
        """Sequences carrying the trial's per-sample labels (where it has them)."""
        return FeatureGives("sequence", sample_labels=True, columns=self.columns)

    @property
    def columns(self) -> tuple[str, ...]:
        cols: list[str] = []
        for m in self.modalities:
            if m == "wrench":
                cols += ["fx", "fy", "fz", "tx", "ty", "tz"] + (["|f|", "|t|"] if self.norms else [])
            elif m == "velocity":
                cols += ["vx", "vy", "vz", "wx", "wy", "wz"] + (["|v|", "|w|"] if self.norms else [])
            else:
                cols += [f"{pad}.{s}" for pad in self.tactile for s in self.tactile_stats]
        return tuple(cols)

    @property
    def name(self) -> str:
        """The modality combination as the paper's tables write it: F, V, T, F+V, ..."""
        return "+".join(SHORT[m] for m in MODALITIES if m in self.modalities)

    def rows(self, wrench=None, velocity=None, pads: Sequence | None = None) -> np.ndarray:
        """(N, len(columns)) rows from the samples of the selected modalities: ``wrench``
        (N, 6) N and N m, ``velocity`` (N, 6) m/s and rad/s, ``pads`` one (N, n_taxels)
        array per tactile signal, Pa (what a modality not selected gets is ignored)."""
        blocks = []
        for m in self.modalities:
            if m in ("wrench", "velocity"):
                name = self.wrench if m == "wrench" else self.velocity
                v = self._block(name, wrench if m == "wrench" else velocity, 6)
                blocks.append(v)
                if self.norms:
                    blocks.append(np.column_stack((np.linalg.norm(v[:, :3], axis=1), np.linalg.norm(v[:, 3:], axis=1))))
            else:
                if pads is None or len(pads) != len(self.tactile):
                    raise InvalidInput(f"invalid input: feature 'kitting_multimodal' needs {len(self.tactile)} tactile "
                                       f"pads ({', '.join(self.tactile)})")
                for name, P in zip(self.tactile, pads):
                    P = self._block(name, P, None)
                    if "top5" in self.tactile_stats and P.shape[1] < TOP:
                        raise ConfigError(f"feature 'kitting_multimodal': tactile_stats top5 needs at least {TOP} "
                                          f"taxels, signal {name!r} has {P.shape[1]}")
                    blocks.append(tactile_stats(P, self.tactile_stats))
        return np.hstack(blocks)

    @staticmethod
    def _block(name: str, v, width: int | None) -> np.ndarray:
        if v is None:
            raise InvalidInput(f"invalid input: feature 'kitting_multimodal' needs signal {name!r}")
        try:
            v = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInput(f"invalid input: signal {name!r} is not numeric") from None
        v = v.reshape(1, -1) if v.ndim == 1 else v
        if v.ndim != 2 or (width is not None and v.shape[1] != width):
            raise InvalidInput(f"invalid input: signal {name!r} must have {width or 'n_taxels'} columns per sample, "
                               f"got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            bad = np.argwhere(~np.isfinite(v))[0].tolist()
            raise InvalidInput(f"invalid input: signal {name!r} contains NaN or inf (at sample, column {bad})")
        return v

    def step(self, wrench=None, velocity=None, pads: Sequence | None = None) -> np.ndarray:
        """The row (len(columns),) of one sample online: ``wrench`` (6,), ``velocity``
        (6,), ``pads`` one (n_taxels,) per tactile signal; the same as ``rows``."""
        return self.rows(wrench, velocity, None if pads is None else [np.reshape(p, (1, -1)) for p in pads])[0]

    def transform(self, trial: Trial) -> FeatureSeq:
        self.check_trial(trial)
        t = np.asarray(trial.t, float)
        get = trial.signals.get
        values = self.rows(get(self.wrench), get(self.velocity),
                           [trial[p] for p in self.tactile] if "tactile" in self.modalities else None)
        return FeatureSeq(t=t, values=values, columns=self.columns, label=trial.label, onset=trial.onset,
                          meta=dict(trial.meta), sample_labels=trial.sample_labels)
