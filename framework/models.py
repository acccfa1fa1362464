"""Fitted models saved in a format that does not execute code on loading.

A fitted detector or feature is written with ``skops.io`` (a zip of JSON and ``.npy``
arrays: objects are rebuilt from their attributes, no pickle) beside a JSON header::

    <stem>.skops   the fitted plugin
    <stem>.json    {"format": "framework-model", "format_version": 1, "kind": "detector",
                    "name": "tpem", "class": "plugins.detectors.tpem.TPEM",
                    "version": 0, "framework": "0.1.0", "skops": "0.16.0"}

Loading lists the types the file would construct (``skops.io.get_untrusted_types``)
and refuses any outside the allowed ones (``allowed_types``): the classes defined in the
modules of the installed detector and feature plugins (and of their base classes'
modules in the same package), the framework's own classes, hmmlearn's classes, and
what skops trusts itself (numpy arrays and dtypes, scipy sparse matrices,
scikit-learn estimators, plain Python values and containers). The header's plugin
must be installed under its name and be of the same ``version`` (a plugin's class
attribute, 0 where it sets none). Every refusal is one ConfigError line naming what
differs. ``trust=True`` loads a file with other types, and the pickles older runs
stored (``<stem>.pkl``), whose loading can run any code: only for a store one trusts.
"""
from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path
from typing import Any

from framework.errors import ConfigError, CorruptFileError

FORMAT = "framework-model"
FORMAT_VERSION = 1
#: the suffixes of a model file, its header and the pickle of older runs
MODEL_SUFFIX, HEADER_SUFFIX, PICKLE_SUFFIX = ".skops", ".json", ".pkl"
#: model libraries whose classes (in modules already imported) a model may hold
LIBRARIES = ("hmmlearn",)
#: standard-library containers a model may hold (hmmlearn's ConvergenceMonitor keeps a deque)
PLAIN_TYPES = ("collections.deque",)
TRUST_HINT = "pass trust=True (python -m framework.replay ... --trust) only if you trust the store, or refit"


class ModelRefused(ConfigError):
    """A saved model that is not loaded: a type outside the allowed ones, a pickle
    without trust, a plugin not installed or of another version."""


def plugin_version(cls) -> int:
    """A plugin class's ``version`` (class attribute; 0 where it sets none)."""
    return getattr(cls, "version", 0)


def _classes_of(module_name: str) -> set[str]:
    mod = sys.modules.get(module_name)
    if mod is None:
        return set()
    return {f"{module_name}.{v.__qualname__}" for v in vars(mod).values()
            if isinstance(v, type) and v.__module__ == module_name}


def _plugin_modules(cls) -> set[str]:
    """The module of ``cls`` and those of its base classes in the same top package."""
    top = cls.__module__.split(".")[0]
    return {c.__module__ for c in cls.__mro__ if c.__module__.split(".")[0] == top}


def allowed_types(*extra: type) -> frozenset[str]:
    """The type names (``module.Class``) a model may hold beyond what skops trusts
    itself; ``extra`` classes (a plugin not registered, a template) add their modules'."""
    from framework import registry

    modules: set[str] = set()
    for kind in ("detector", "feature"):
        for name in registry.available(kind):
            modules |= _plugin_modules(registry.get(kind, name))
    for cls in extra:
        modules |= _plugin_modules(cls)
    modules |= {m for m in list(sys.modules) if m == "framework" or m.startswith("framework.")}
    modules |= {m for m in list(sys.modules) if m.split(".")[0] in LIBRARIES}
    names = set(PLAIN_TYPES)
    for m in modules:
        names |= _classes_of(m)
    return frozenset(names)


#: scikit-learn's vendored array-API adapters for other array libraries. skops lists the
#: estimators it trusts on import (``sklearn.utils.all_estimators``), whose package walk
#: imports every sub-package, ``sklearn.externals`` included, though it lists none of its
#: classes: ``array_api_compat.torch`` imports torch (2.2 of skops's 3.1 s of CPU on top of
#: scikit-learn, measured on 2 loaded cores)
_ADAPTERS = {"torch": "sklearn.externals.array_api_compat.torch", "cupy": "sklearn.externals.array_api_compat.cupy",
             "dask": "sklearn.externals.array_api_compat.dask"}


def skops_io():
    """``skops.io``, imported without the array libraries that scikit-learn's package walk
    would import for nothing (``_ADAPTERS``): while it imports, each adapter whose library
    is not imported yet is an empty placeholder package, removed afterwards, so a later
    ``import`` of the adapter is the real one. The estimators skops trusts are the same."""
    if "skops.io" in sys.modules:
        return sys.modules["skops.io"]
    import types

    import sklearn.externals.array_api_compat  # noqa: F401 - the adapters' parent, real

    placed = {}
    for library, name in _ADAPTERS.items():
        if library not in sys.modules and name not in sys.modules:
            stub = types.ModuleType(name)
            stub.__path__ = []  # a package with no sub-packages: the walk stops here
            placed[name] = sys.modules[name] = stub
    try:
        import skops.io as sio
    finally:
        for name, stub in placed.items():
            if sys.modules.get(name) is stub:
                del sys.modules[name]
    return sio


def dumps(obj) -> bytes:
    """``obj`` as skops bytes."""
    return skops_io().dumps(obj)


def loads(data: bytes, allowed: frozenset[str] | None = None, trust: bool = False, where: str = "model"):
    """The object in skops ``data``; refused (ModelRefused) where it holds a type
    neither skops nor ``allowed`` (default ``allowed_types()``) trusts, unless ``trust``."""
    sio = skops_io()

    try:
        untrusted = sio.get_untrusted_types(data=data)
    except Exception as exc:  # noqa: BLE001 - not a zip, not skops JSON: the file is not a model
        raise CorruptFileError(f"{where} is not a skops model file ({type(exc).__name__}: {exc})") from None
    if not trust:
        allowed = allowed_types() if allowed is None else allowed
        bad = sorted(t for t in untrusted if t not in allowed)
        if bad:
            raise ModelRefused(f"{where} holds type{'s' if len(bad) > 1 else ''} {', '.join(bad)}, which a model "
                               "may not hold (allowed: the installed plugins' and the framework's classes, numpy, "
                               f"scipy, scikit-learn, hmmlearn and plain Python types); {TRUST_HINT}")
    try:
        return sio.loads(data, trusted=untrusted)
    except Exception as exc:  # noqa: BLE001 - a damaged file: one line naming it
        raise CorruptFileError(f"{where} cannot be read ({type(exc).__name__}: {exc})") from None


def registered_name(kind: str, obj) -> str:
    """The registry name of ``obj``'s class (its ``plugin_name`` where set)."""
    from framework import registry

    cls = type(obj)
    name = getattr(obj, "plugin_name", None)
    if name and name in registry.available(kind) and registry.get(kind, name) is cls:
        return name
    for candidate in registry.available(kind):
        if registry.get(kind, candidate) is cls:
            return candidate
    raise ConfigError(f"{kind} class {cls.__module__}.{cls.__qualname__} is not an installed {kind} plugin; "
                      "only a registered plugin's fitted model is saved (declare it as an entry point)")


def header(kind: str, obj) -> dict[str, Any]:
    """The JSON header of ``obj``'s model file."""
    import skops

    import framework

    cls = type(obj)
    return {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": kind, "name": registered_name(kind, obj),
            "class": f"{cls.__module__}.{cls.__qualname__}", "version": plugin_version(cls),
            "framework": framework.__version__, "skops": skops.__version__}


def check_header(head: Any, kind: str, where: str = "model"):
    """The installed plugin class ``head`` names; ModelRefused where the header is not
    one of this format, names another kind, a plugin not installed or another version."""
    from framework import registry

    if not isinstance(head, dict) or head.get("format") != FORMAT:
        raise ModelRefused(f"{where} has no {FORMAT} header")
    if head.get("format_version") != FORMAT_VERSION:
        raise ModelRefused(f"{where} is of format version {head.get('format_version')!r}; this framework reads "
                           f"version {FORMAT_VERSION} (saved by framework {head.get('framework')}): refit the model")
    if head.get("kind") != kind:
        raise ModelRefused(f"{where} holds a {head.get('kind')}, not a {kind}")
    name = head.get("name")
    if name not in registry.available(kind):
        raise ModelRefused(f"{where} was saved by {kind} {name!r}, which is not installed; installed: "
                           f"{', '.join(registry.available(kind))}")
    cls = registry.get(kind, name)
    saved, installed = head.get("version"), plugin_version(cls)
    if saved != installed:
        raise ModelRefused(f"{where} was saved by {kind} {name!r} version {saved!r}; the installed {name!r} is "
                           f"version {installed!r}: refit the model")
    return cls


def save(obj, kind: str, folder: str | Path, stem: str) -> list[Path]:
    """Write ``<stem>.skops`` and ``<stem>.json`` of the fitted ``obj`` into ``folder``."""
    folder = Path(folder)
    head = header(kind, obj)
    model, head_path = folder / f"{stem}{MODEL_SUFFIX}", folder / f"{stem}{HEADER_SUFFIX}"
    model.write_bytes(dumps(obj))
    head_path.write_text(json.dumps(head, indent=1) + "\n")
    return [model, head_path]


def load(folder: str | Path, stem: str, kind: str, trust: bool = False, where: str | None = None):
    """The fitted ``kind`` plugin saved in ``folder`` as ``stem``: the skops model and
    its header, checked; where only the pickle of an older run is there, it is loaded
    with ``trust`` and refused without."""
    folder = Path(folder)
    where = where or str(folder)
    model, head_path, old = (folder / f"{stem}{s}" for s in (MODEL_SUFFIX, HEADER_SUFFIX, PICKLE_SUFFIX))
    if not model.exists():
        if old.exists():
            if not trust:
                raise ModelRefused(f"{where}/{old.name} is a pickle (how older runs stored models; loading a pickle "
                                   f"can execute any code): refused; {TRUST_HINT}")
            with open(old, "rb") as fh:
                obj = pickle.load(fh)
            from framework.interfaces import Detector, Feature

            base = {"detector": Detector, "feature": Feature}[kind]
            if not isinstance(obj, base):
                raise ModelRefused(f"{where}/{old.name} holds a {type(obj).__module__}.{type(obj).__qualname__}, "
                                   f"not a {kind}")
            return obj
        raise ConfigError(f"{where} has no fitted {kind} ({model.name})")
    if not head_path.exists():
        raise ModelRefused(f"{where}/{model.name} has no header {head_path.name}")
    try:
        head = json.loads(head_path.read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise CorruptFileError(f"{where}/{head_path.name} is not JSON ({exc})") from None
    cls = check_header(head, kind, f"{where}/{model.name}")
    obj = loads(model.read_bytes(), trust=trust, where=f"{where}/{model.name}")
    if type(obj) is not cls:
        raise ModelRefused(f"{where}/{model.name} holds a {type(obj).__module__}.{type(obj).__qualname__}, but its "
                           f"header names {kind} {head['name']!r} ({cls.__module__}.{cls.__qualname__})")
    obj.plugin_name = head["name"]
    return obj
