"""Keyword hyper-parameters, scikit-learn style: ``__init__`` stores them untouched,
``get_params`` reads them back from the signature, ``validate`` checks them against
``param_rules`` before any expensive work, with a message naming the value and what
is allowed."""
from __future__ import annotations

import copy
import inspect
import math
import re
from typing import Any, Callable, ClassVar

from framework.errors import ConfigError

Rule = Callable[[Any], "str | None"]  # returns None when fine, else what is allowed


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def show(value) -> str:
    """A parameter value as the summary prints and MLflow logs it, the same whether it
    came from a YAML file or the command line: a whole float as an integer (``4.0`` and
    ``4`` both ``4``; Hydra gives ``detector.k=3`` as an int), other floats in their
    shortest exact form (``0.05``, ``1e-06``), anything else as ``str``."""
    if isinstance(value, float) and math.isfinite(value) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return str(value)


def positive(v) -> str | None:
    return None if _number(v) and v > 0 else "a finite number > 0"


def non_negative(v) -> str | None:
    return None if _number(v) and v >= 0 else "a finite number >= 0"


def integer_at_least(n: int) -> Rule:
    def rule(v):
        return None if isinstance(v, int) and not isinstance(v, bool) and v >= n else f"an integer >= {n}"
    return rule


def in_range(lo: float, hi: float) -> Rule:
    def rule(v):
        return None if _number(v) and lo <= v <= hi else f"a number in [{lo}, {hi}]"
    return rule


def one_of(*choices) -> Rule:
    def rule(v):
        return None if v in choices else "one of " + ", ".join(map(repr, choices))
    return rule


def optional(rule: Rule) -> Rule:
    def opt(v):
        return None if v is None else rule(v)
    return opt


class Plugin:
    """Base of every plugin kind. Subclasses write an explicit ``__init__`` with keyword
    hyper-parameters that stores each under its own name, untouched (by assignments or
    by ``self._store_params(locals())``), and declare ``param_rules``."""

    #: the entry-point name this plugin is registered under (set by the registry)
    plugin_name: ClassVar[str | None] = None
    #: parameter name -> rule; checked by validate()
    param_rules: ClassVar[dict[str, Rule]] = {}

    @classmethod
    def param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [
            p.name for p in sig.parameters.values()
            if p.name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
        ]

    @classmethod
    def default_params(cls) -> dict[str, Any]:
        sig = inspect.signature(cls.__init__)
        return {
            name: sig.parameters[name].default
            for name in cls.param_names()
            if sig.parameters[name].default is not inspect.Parameter.empty
        }

    def _store_params(self, values: dict[str, Any]) -> None:
        """Store every ``__init__`` parameter under its own name, untouched, from
        ``values``: the ``locals()`` of ``__init__`` called before anything else."""
        for name in self.param_names():
            setattr(self, name, values[name])

    def get_params(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.param_names()}

    def validate(self) -> "Plugin":
        where = self.plugin_name or type(self).__name__
        for name, rule in self.param_rules.items():
            value = getattr(self, name)
            allowed = rule(value)
            if allowed is not None:
                raise ConfigError(f"{where}: {name}={value!r} is invalid; allowed: {allowed}")
        self._validate_extra()
        return self

    def _validate_extra(self) -> None:
        """Checks that involve several parameters; raise ConfigError."""

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


def clone(plugin: "Plugin", **params) -> "Plugin":
    """A new, unfitted plugin of the same class with the same parameters (scikit-learn's
    ``clone``): parameter values are deep-copied, fitted state is not carried over.
    Keyword ``params`` replace the named parameters. Raises ConfigError for a parameter
    the class does not take, and TypeError where ``__init__`` did not store a parameter
    untouched under its own name (the rule every plugin follows)."""
    cls = type(plugin)
    names = cls.param_names()
    unknown = sorted(set(params) - set(names))
    if unknown:
        where = plugin.plugin_name or cls.__name__
        raise ConfigError(f"{where}: no parameter {', '.join(unknown)}; allowed: {', '.join(names)}")
    current = {k: getattr(plugin, k, _MISSING) for k in names}
    lost = [k for k, v in current.items() if v is _MISSING and k not in params]
    if lost:
        raise TypeError(f"{cls.__name__}.__init__ did not store parameter {lost[0]!r}: every parameter must be "
                        "stored untouched under its own name")
    given = {k: copy.deepcopy(v) for k, v in dict(current, **params).items()}
    new = cls(**given)
    for k, v in given.items():
        stored = getattr(new, k, _MISSING)
        if stored is not v:  # the very object passed, as scikit-learn's clone checks
            raise TypeError(f"{cls.__name__}.__init__ changed parameter {k!r} ({v!r} stored as {stored!r}): "
                            "every parameter must be stored untouched under its own name")
    return new


_MISSING = object()


_DURATION = re.compile(r"^\s*((?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)\s*(s|ms)\s*$")


def duration_s(value) -> float | None:
    """Seconds of a duration written with its unit (``"0.1s"``, ``"100ms"``); None for
    anything else (a sample count, a number without a unit)."""
    m = _DURATION.match(value) if isinstance(value, str) else None
    if m is None:
        return None
    return float(m[1]) * (1e-3 if m[2] == "ms" else 1.0)


def samples_or_duration(n: int) -> Rule:
    """A count of samples (an integer >= n) or a duration with its unit (``"0.1s"``,
    ``"100ms"``, > 0), converted to samples with ``to_samples`` once the period is known."""
    def rule(v):
        if isinstance(v, int) and not isinstance(v, bool) and v >= n:
            return None
        d = duration_s(v)
        return None if d is not None and d > 0 else f"an integer >= {n} (samples) or a duration such as '0.1s' or '100ms'"
    return rule


def to_samples(value, period: float) -> int:
    """Samples of a ``samples_or_duration`` value at ``period`` (s): a count as it is; a
    duration d as the samples that cover it, ceil(d / period) (at least 1; a ratio within
    1e-6 of an integer counts as that integer, so 0.1s at 0.05 s is 2)."""
    d = duration_s(value)
    if d is None:
        return int(value)
    return max(1, math.ceil(d / period - 1e-6))
