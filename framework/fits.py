"""Fitted detectors cached beside the trials, so a protocol run again on the same data
does not train its detectors again (``Context.fit_many``).

A fit is looked up by a key (SHA-256) over everything its result depends on:

- the detector's registered name, class, ``version`` and parameters;
- a digest of the source files of the modules that define the class and its bases (so an
  edited detector never reuses a fit of the code before the edit);
- the training data: every sequence's time stamps, values (bytes), columns,
  quaternion columns, onset and label, in order, and the labels passed to ``fit``;
- the versions of the framework, numpy and, where installed, torch and scikit-learn.

A cached fit is a folder ``<cache.dir>/fits/<key[:2]>/<key>/`` holding the model as
``framework.models`` writes it (skops and a JSON header: loading never executes code)
and ``fit.json`` (the fit's CPU seconds when it was made). It is written into a
temporary folder and renamed into place, so a reader never sees half a fit; a folder that
cannot be read back is reported by name, deleted and fitted again.
"""
from __future__ import annotations

import hashlib
import inspect
import json
import logging
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from framework import models
from framework.cache import CacheFolder
from framework.errors import ConfigError, CorruptFileError, StorageError

log = logging.getLogger(__name__)

STEM = "model"
INFO = "fit.json"


def _versions() -> dict:
    import framework

    out = {"framework": framework.__version__, "numpy": np.__version__}
    for lib in ("torch", "sklearn"):
        mod = sys.modules.get(lib)
        if mod is None:
            try:
                mod = __import__(lib)
            except ImportError:
                continue
        out[lib] = getattr(mod, "__version__", "?")
    return out


def source_digest(cls) -> str:
    """SHA-256 over the source files of the modules defining ``cls`` and its bases."""
    h = hashlib.sha256()
    files = []
    for c in cls.__mro__:
        if c is object:
            continue
        try:
            files.append(inspect.getsourcefile(c))
        except TypeError:  # a built-in base
            continue
    for f in sorted({f for f in files if f}):
        h.update(f.encode())
        h.update(Path(f).read_bytes())
    return h.hexdigest()


def _digest_seqs(h, seqs, labels) -> None:
    for s in seqs:
        for arr in (s.t, s.values):
            a = np.ascontiguousarray(arr, dtype=float)
            h.update(str(a.shape).encode())
            h.update(a.tobytes())
        h.update(json.dumps([list(s.columns), list(s.quaternions), s.onset, s.label]).encode())
    h.update(json.dumps(None if labels is None else [str(x) for x in labels]).encode())


def fit_key(detector, seqs: Sequence, labels: Sequence | None = None) -> str | None:
    """The cache key of fitting ``detector`` on ``seqs`` (FeatureSeq list) and ``labels``;
    None for a detector class that is not an installed plugin (its fits are not cached)."""
    cls = type(detector)
    try:
        name = models.registered_name("detector", detector)
    except ConfigError:
        return None
    h = hashlib.sha256()
    head = {"name": name, "class": f"{cls.__module__}.{cls.__qualname__}",
            "version": models.plugin_version(cls), "params": detector.get_params(), "source": source_digest(cls),
            "versions": _versions()}
    h.update(json.dumps(head, sort_keys=True, default=repr).encode())
    _digest_seqs(h, seqs, labels)
    return h.hexdigest()


class FitCache(CacheFolder):
    """Fitted detectors under ``root/fits`` (see the module docstring)."""

    def folder(self, key: str) -> Path:
        return self.root / "fits" / key[:2] / key

    def get(self, key: str):
        """(fitted detector, CPU s of its fit) or None."""
        if not self.enabled:
            return None
        d = self.folder(key)
        if not d.is_dir():
            return None
        try:
            det = models.load(d, STEM, "detector", where=str(d))
            info = json.loads((d / INFO).read_text())
            return det, float(info["fit_cpu_s"])
        except (CorruptFileError, ConfigError, OSError, ValueError, KeyError, TypeError) as exc:
            log.warning("cached fit %s cannot be used (%s): discarded and fitted again", d, str(exc).splitlines()[0])
            self.discarded.append(str(d))
            shutil.rmtree(d, ignore_errors=True)
            return None

    def put(self, key: str, detector, fit_cpu_s: float) -> None:
        if not self.enabled:
            return
        d = self.folder(key)
        try:
            d.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(dir=d.parent, prefix=f".{key[:8]}-", suffix=".tmp"))
            try:
                models.save(detector, "detector", tmp, STEM)
                (tmp / INFO).write_text(json.dumps({"fit_cpu_s": fit_cpu_s, "written": time.time()}) + "\n")
                for p in tmp.iterdir():
                    p.chmod(0o644)
                tmp.chmod(0o755)
                try:
                    os.rename(tmp, d)
                except OSError:  # another process stored the same fit first: keep theirs
                    if not d.is_dir():
                        raise
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
        except OSError as exc:
            raise StorageError.of(exc, f"write the fit cache {self.root / 'fits'}", self.REMEDY) from exc


def fit_one(job):
    """One fit (a worker process): (fitted detector, fit CPU s)."""
    det, seqs, labels = job
    c0 = time.process_time()
    det.fit(seqs) if labels is None else det.fit(seqs, labels)
    return det, time.process_time() - c0
