"""Whether a feature and a detector can work together, decided before anything is
simulated: the feature declares what its output gives (``Feature.gives()``, a
``FeatureGives``), the detector what it needs (class attributes ``accepts``,
``needs_quaternions``, ``needs_sample_labels``, ``needs_contents``, ``supervised`` and
its ``refuses(gives)``), and the protocol what its training trials give (failed trials
or not, per-sample labels or not). ``check_pair`` compares them and raises one
ConfigError naming both plugins, the need and what would work instead. Every protocol
that pairs a feature with a detector calls it in its ``check``.

The alternatives it names come from the registry: the registered features whose
``gives()`` with their default parameters has what was missing, and the registered
detectors whose declared needs the feature meets.
"""
from __future__ import annotations

from framework import registry
from framework.errors import ConfigError
from framework.interfaces import FORMS, Detector, Feature, FeatureGives


def needs_failed_trials(detector: Detector) -> bool:
    """Whether ``detector`` learns from failed training trials (a supervised trial-level
    detector; a per-sample classifier learns from its rows' labels instead)."""
    return bool(detector.supervised) and not detector.needs_sample_labels


def _name(plugin) -> str:
    return plugin.plugin_name or type(plugin).__name__


def unmet(gives: FeatureGives, detector: Detector) -> str | None:
    """What ``detector`` needs that a feature giving ``gives`` lacks, or None."""
    if gives.form not in detector.accepts:
        return "form"
    if detector.needs_quaternions and not gives.quaternions:
        return "quaternions"
    if detector.needs_sample_labels and not gives.sample_labels:
        return "sample_labels"
    missing = [c for c in detector.needs_contents if c not in gives.contents]
    if missing:
        return "contents"
    return None


def _registered_gives() -> dict[str, FeatureGives]:
    """Registered feature name -> its ``gives()`` with default parameters (features that
    cannot be built with their defaults are left out)."""
    out = {}
    for name in registry.available("feature"):
        try:
            feature = registry.get("feature", name)()
            out[name] = feature.gives()
        except Exception:  # noqa: BLE001 - a third party's feature that needs arguments: not listed
            continue
    return out


def features_giving(detector: Detector) -> list[str]:
    """Registered features whose default output meets ``detector``'s declared needs."""
    return [n for n, g in _registered_gives().items() if unmet(g, detector) is None]


def detectors_taking(gives: FeatureGives) -> list[str]:
    """Registered detectors whose declared needs a feature giving ``gives`` meets."""
    out = []
    for name in registry.available("detector"):
        try:
            cls = registry.get("detector", name)
        except ConfigError:
            continue
        if unmet(gives, cls) is None:  # class attributes only: no detector is built
            out.append(name)
    return out


def _describe(gives: FeatureGives) -> str:
    parts = [FORMS[gives.form]]
    if gives.quaternions:
        parts.append("with quaternion blocks")
    if gives.sample_labels:
        parts.append("with per-sample labels")
    if gives.contents:
        parts.append("of " + ", ".join(sorted(gives.contents)))
    return " ".join(parts)


def check_pair(feature: Feature, detector: Detector, *, failed_trials: bool | None = None,
               sample_labels: bool | None = None, source: str = "the training trials",
               add_failed: str = "protocol.train.failure=20") -> None:
    """Raise ConfigError where ``detector`` cannot take what ``feature`` gives, or where
    the training trials do not give what it learns from: ``failed_trials`` (True: the
    training trials include failed ones; False: successful ones only; None: not known
    before the data) and ``sample_labels`` (whether they label their samples; None: not
    known), ``source`` naming them in the message (e.g. "protocol.train (success 20)")
    and ``add_failed`` the setting that adds failed ones.
    A one-class detector given failed training trials is refused too."""
    f, d = _name(feature), _name(detector)
    gives = feature.gives()
    what = unmet(gives, detector)
    if what is not None:
        if what == "form":
            need = " or ".join(FORMS[a] for a in detector.accepts)
        elif what == "quaternions":
            need = "quaternion blocks (orientation on the rotation group)"
        elif what == "sample_labels":
            need = "per-sample labels (a class for every sample)"
        else:
            need = "data of " + ", ".join(c for c in detector.needs_contents if c not in gives.contents)
        other_f = [n for n in features_giving(detector) if n != f]
        other_d = [n for n in detectors_taking(gives) if n != d]
        raise ConfigError(
            f"detector {d!r} needs {need}, which feature {f!r} does not give (it gives {_describe(gives)}); "
            f"features that give it: {', '.join(other_f) or 'none installed'}; "
            f"detectors that take feature {f!r}: {', '.join(other_d) or 'none installed'}"
        )
    why = detector.refuses(gives)
    if why:
        raise ConfigError(f"detector {d!r} cannot take feature {f!r} as configured: {why}")
    if failed_trials is False and needs_failed_trials(detector):
        raise ConfigError(
            f"detector {d!r} is supervised: it learns from failed training trials as well as successful ones, "
            f"but {source} holds successful trials only (feature {f!r}); add failed ones "
            f"(e.g. {add_failed}) or choose a one-class detector "
            f"({', '.join(n for n in detectors_taking(gives) if not registry.get('detector', n).supervised)})"
        )
    if failed_trials and not detector.supervised:
        raise ConfigError(
            f"detector {d!r} is one-class: it trains on successful trials only, but {source} holds failed "
            f"ones too (feature {f!r}); train on successful trials only or choose a supervised detector "
            f"({', '.join(n for n in detectors_taking(gives) if needs_failed_trials(registry.get('detector', n)))})"
        )
    if sample_labels is False and detector.needs_sample_labels:
        raise ConfigError(f"detector {d!r} learns from per-sample labels, but {source} has none "
                          f"(feature {f!r}); use trials that label their samples, e.g. task=leadthrough")
