"""The Trial: one execution of a skill, the one data type that travels the whole flow.

A trial is an immutable value: time stamps ``t`` (N,) in seconds from the start of the
skill, ``signals`` mapping a frame-carrying name (``q``, ``tau_ext``, ``pose_B_E``,
``wrench_S`` ...) to an (N, d) float array in SI units, the outcome ``label``, the
anomaly ``onset`` in seconds (None for nominal trials or when unknown), ``meta``
(robot, task, seed, rate, phases, ...; JSON-serialisable) and, for tasks whose every
sample has a class of its own (a push and its direction while leading a robot through),
``sample_labels`` (N,) integers indexing ``meta['classes']`` (class 0 the rest class:
no event).

Trials are saved one file per trial as ``.npz`` (numpy's open zip-of-.npy format): every
array keeps its dtype and bits, and the label, onset and meta travel as a JSON string,
so ``Trial.load(p) == trial`` after ``trial.save(p)``.
"""
from __future__ import annotations

import json
import math
import os
import secrets
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from framework.errors import CorruptFileError, StorageError

FORMAT_VERSION = 1


#: the label of a simulated trial whose requested outcome the physics did not produce
#: (``meta['requested']`` says what was asked, ``meta['unachieved']`` why): protocols
#: leave such trials out and report them, so that no trial carries a label it did not earn
UNACHIEVED = "unachieved"


def split_unachieved(trials):
    """(trials whose requested outcome happened, those labelled ``UNACHIEVED``)."""
    kept = [t for t in trials if t.label != UNACHIEVED]
    return kept, [t for t in trials if t.label == UNACHIEVED]


def describe_unachieved(trials) -> str:
    """One line per left-out trial: its seed, what was asked and why it did not happen."""
    return "; ".join(f"seed {t.meta.get('seed')}: {t.meta.get('requested', '?')} requested, "
                     f"{t.meta.get('unachieved', 'not reached')}" for t in trials)


def is_success(label: str) -> bool:
    """Outcomes whose name starts with ``success`` are successful executions
    (``success``, ``success_first_turn``, ...); every other label is a failure."""
    return str(label).startswith("success")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Trial:
    t: np.ndarray
    signals: Mapping[str, np.ndarray]
    label: str
    onset: float | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)
    #: (N,) int64 class of each sample (an index of ``meta['classes']``), or None
    sample_labels: np.ndarray | None = None

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"Trial.t must be 1-D, got shape {t.shape}")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ValueError("Trial.t must be strictly increasing")
        sig = {}
        for name, value in self.signals.items():
            a = np.asarray(value)
            if a.ndim == 1:
                a = a[:, None]
            if a.ndim != 2 or a.shape[0] != t.shape[0]:
                raise ValueError(
                    f"signal {name!r} must have shape (N, d) with N={t.shape[0]}, got {a.shape}"
                )
            sig[name] = _frozen(a)
        object.__setattr__(self, "t", _frozen(t))
        object.__setattr__(self, "signals", MappingProxyType(sig))
        object.__setattr__(self, "label", str(self.label))
        if self.sample_labels is not None:
            lab = np.asarray(self.sample_labels)
            if lab.shape != t.shape or (lab.size and (lab.dtype.kind not in "iu" or lab.min() < 0)):
                raise ValueError(f"Trial.sample_labels must be (N={t.shape[0]},) non-negative integers, "
                                 f"got shape {lab.shape} of {lab.dtype}")
            object.__setattr__(self, "sample_labels", _frozen(lab.astype(np.int64)))
        if self.onset is not None:
            object.__setattr__(self, "onset", float(self.onset))
        # round-trip through JSON so meta is plain data and comparable after load
        object.__setattr__(self, "meta", MappingProxyType(json.loads(json.dumps(dict(self.meta)))))
        if self.sample_labels is not None:
            classes = self.meta.get("classes")
            if not isinstance(classes, list) or (self.sample_labels.size and self.sample_labels.max() >= len(classes)):
                raise ValueError("a Trial with sample_labels needs meta['classes'] naming every class they index")

    # -- convenience -------------------------------------------------------------------
    @property
    def success(self) -> bool:
        return is_success(self.label)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Trial):
            return NotImplemented
        return (
            self.label == other.label
            and _same_float(self.onset, other.onset)
            and dict(self.meta) == dict(other.meta)
            and np.array_equal(self.t, other.t)
            and (self.sample_labels is None) == (other.sample_labels is None)
            and (self.sample_labels is None or np.array_equal(self.sample_labels, other.sample_labels))
            and set(self.signals) == set(other.signals)
            and all(
                self.signals[k].dtype == other.signals[k].dtype
                and np.array_equal(self.signals[k], other.signals[k], equal_nan=True)
                for k in self.signals
            )
        )

    __hash__ = None  # mutable-looking containers inside: not hashable

    def __reduce__(self):  # mapping proxies do not pickle; rebuild from plain dicts
        return (Trial, (self.t, dict(self.signals), self.label, self.onset, dict(self.meta), self.sample_labels))

    def __repr__(self) -> str:
        sig = ", ".join(f"{k}{tuple(v.shape)}" for k, v in self.signals.items())
        return f"Trial(label={self.label!r}, onset={self.onset}, N={len(self)}, signals=[{sig}])"

    # -- persistence -------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically (temporary file + rename): a crash never leaves half a file.
        The file gets the mode a plain ``open`` gives (0o666 less the umask, so a group
        shares a cache); an OSError (a read-only or full file system) propagates after
        the temporary file is removed."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        header = {
            "format": FORMAT_VERSION,
            "label": self.label,
            "onset": self.onset,
            "meta": dict(self.meta),
            "signals": list(self.signals),
        }
        arrays = {"t": self.t, "__header__": np.frombuffer(json.dumps(header).encode(), np.uint8)}
        for i, name in enumerate(self.signals):
            arrays[f"s{i}"] = self.signals[name]
        if self.sample_labels is not None:
            arrays["sample_labels"] = self.sample_labels
        fd, tmp = _create_temporary(path)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, **arrays)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Trial":
        """The trial saved at ``path``. FileNotFoundError where there is none;
        StorageError where it cannot be opened or read (permissions, an I/O error): the
        file may be fine; CorruptFileError only where it was read and is not a trial file."""
        path = Path(path)
        try:
            fh = open(path, "rb")
        except FileNotFoundError:
            raise
        except OSError as exc:
            raise StorageError.of(exc, f"read the trial file {path}") from exc
        try:
            with fh, np.load(fh, allow_pickle=False) as z:
                header = json.loads(bytes(z["__header__"]).decode())
                if header.get("format") != FORMAT_VERSION:
                    raise ValueError(f"unknown trial format {header.get('format')!r}")
                signals = {name: z[f"s{i}"] for i, name in enumerate(header["signals"])}
                return cls(
                    sample_labels=z["sample_labels"] if "sample_labels" in z.files else None,
                    t=z["t"],
                    signals=signals,
                    label=header["label"],
                    onset=header["onset"],
                    meta=header["meta"],
                )
        except OSError as exc:  # reading failed: not evidence that the file is malformed
            raise StorageError.of(exc, f"read the trial file {path}") from exc
        except (ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError, EOFError) as exc:
            raise CorruptFileError(f"{path}: not a readable trial file ({exc})") from exc


def _create_temporary(path: Path) -> tuple[int, str]:
    """A new file beside ``path`` opened for writing, created with mode 0o666 as ``open``
    does (the kernel applies the umask and the folder's default ACL; tempfile would give
    0o600, which no one else may read)."""
    for _ in range(100):
        tmp = str(path.with_name(f"{path.name}.{secrets.token_hex(6)}.tmp"))
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {path}")


def _same_float(a, b) -> bool:
    if a is None or b is None:
        return a is b
    return a == b or (math.isnan(a) and math.isnan(b))
