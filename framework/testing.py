"""Public conformance checks, one test id per check (like scikit-learn's
``parametrize_with_checks``), passed by every built-in plugin and meant for third-party
packages' own CI::

    from framework.testing import parametrize_with_checks

    @parametrize_with_checks([MyDetector(), MyFeature()])
    def test_conformance(check):
        check()

``checks(kind, plugin, **context)`` yields (check name, callable) pairs; each callable
raises AssertionError with a message naming the plugin and the rule broken. Detectors
and features run on synthetic data unless given their own (``train``, ``nominal``,
``anomalous``; ``trials``); robots, backends and tasks run the checks of
framework.testing_sim (``ROBOT_CHECKS``, ``BACKEND_CHECKS``, ``TASK_CHECKS``) with the
companion plugins given (``backend``; ``robot``; ``robot`` and ``backend``).
``check_detector`` and ``check_feature`` run every check of their kind in one call.

The synthetic data: skill-frame-like sequences (13 columns: position m, quaternion,
force N, torque N m; the column names of the ``skill_frame`` convention, written here so
the core imports no plugin), (angle rad, tangential force N) sequences of door openings,
and trials whose end effector moves on a 0.7 m arc about a vertical axis (pose_B_E,
wrench_B) -- all made up, with timing, amplitude and noise drawn from ``seed``.
"""
from __future__ import annotations

import inspect
import pickle
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from framework.errors import ConfigError, InvalidInput
from framework.interfaces import (Backend, Dataset, Detector, Feature, FeatureSeq, FeatureVec, Protocol, Robot,
                                  SampleClassifier, Task)
from framework.params import clone
from framework.trial import Trial

__all__ = [
    "checks", "parametrize_with_checks", "kind_of", "check_detector", "check_feature", "check_robot",
    "check_backend", "check_task", "check_backends_agree", "synthetic_sequences", "angle_force_sequences",
    "synthetic_trials", "detector_data", "labelled_sequences",
]

#: skill-frame columns: position (m), quaternion (x, y, z, w), force (N), torque (N m)
SKILL_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw", "fx", "fy", "fz", "mx", "my", "mz")
#: per-sample columns of a door opening: opening angle (rad), tangential force (N)
ANGLE_FORCE_COLUMNS = ("angle", "force_tangential")

Check = Callable[[], None]


# ---------------------------------------------------------------------------------------
# Synthetic data
# ---------------------------------------------------------------------------------------
def synthetic_sequences(n: int, seed: int = 0, anomaly: bool = False, length: float = 2.0,
                        period: float = 0.01) -> list[FeatureSeq]:
    """Toy skill-frame-like sequences (13 columns: position, quaternion, wrench) with
    random timing, amplitude and noise; ``anomaly`` adds a force step after mid-trial."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        dur = length * rng.uniform(0.9, 1.1)
        t = np.arange(0.0, dur, period)
        phase = t / dur
        pos = np.stack([0.01 * np.sin(2 * np.pi * phase), 0.005 * np.cos(2 * np.pi * phase), -0.01 * phase], 1)
        pos += rng.normal(0, 2e-4, pos.shape) + rng.normal(0, 3e-4, 3)
        rotvec = np.stack([0.02 * np.sin(np.pi * phase), 0.01 * phase, 0.05 * phase], 1) + rng.normal(0, 2e-3, (len(t), 3))
        quat = Rotation.from_rotvec(rotvec).as_quat()
        force = np.stack([np.zeros_like(t), np.zeros_like(t), -5.0 * (phase > 0.3)], 1) + rng.normal(0, 0.3, (len(t), 3))
        torque = rng.normal(0, 0.02, (len(t), 3))
        onset = None
        if anomaly:
            onset = float(t[len(t) // 2])
            force[len(t) // 2:, 2] -= 15.0
            pos[len(t) // 2:, 2] += 0.004
        values = np.hstack([pos, quat, force, torque])
        out.append(FeatureSeq(t=t, values=values, columns=SKILL_COLUMNS, quaternions=(3,),
                              label="failure" if anomaly else "success", onset=onset, meta={"seed": seed * 1000 + i}))
    return out


def angle_force_sequences(n: int, seed: int = 0, anomaly: bool = False,
                          mechanism_class: str | None = None) -> list[FeatureSeq]:
    """Door openings as (angle rad, tangential force N) sequences over 3 s to 35 deg: a
    force rising 0.2 N/deg from 8 N with noise; ``anomaly`` adds a 45 N ramp from 1.5 s
    (a collision, onset 1.5 s). Meta: mechanism (3 per class), mechanism_class (given, or
    two classes in turn)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = np.arange(0, 3.0, 0.01)
        angle = np.radians(35.0) * t / t[-1]
        force = 8.0 + 0.2 * np.degrees(angle) + rng.normal(0, 0.2, len(t)) + rng.normal(0, 0.5)
        if anomaly:
            force = force + 45.0 * np.clip((t - 1.5) / 0.5, 0, 1)
        cls = mechanism_class or f"class_{i % 2}"
        meta = {"mechanism": f"{cls}_{seed}_{i % 3}", "mechanism_class": cls, "seed": seed * 1000 + i}
        out.append(FeatureSeq(t, np.column_stack([angle, force]), ANGLE_FORCE_COLUMNS,
                              label="collision" if anomaly else "success", onset=1.5 if anomaly else None, meta=meta))
    return out


#: classes of ``labelled_sequences``: the rest class first
LABELLED_CLASSES = ("none", "up", "down")


def labelled_sequences(n: int, seed: int = 0, events: bool = True, length: int = 300) -> list[FeatureSeq]:
    """Toy per-sample labelled sequences for SampleClassifiers: 4 noisy columns at
    100 Hz; with ``events`` two or three stretches where column 0 steps up (class 1,
    ``up``) or down (class 2, ``down``) by 8 noise deviations and column 1 follows at
    half that, each row labelled (``sample_labels``, ``meta['classes']``)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = np.arange(length) * 0.01
        values = rng.normal(0.0, 1.0, (length, 4))
        lab = np.zeros(length, np.int64)
        if events:
            for _ in range(int(rng.integers(2, 4))):
                a = int(rng.integers(0, length - 40))
                b = a + int(rng.integers(20, 40))
                c = int(rng.integers(1, 3))
                lab[a:b] = c
        sign = np.where(lab == 1, 1.0, np.where(lab == 2, -1.0, 0.0))
        values[:, 0] += 8.0 * sign
        values[:, 1] += 4.0 * sign
        out.append(FeatureSeq(t=t, values=values, columns=("a", "b", "c", "d"), label="success",
                              meta={"seed": seed * 1000 + i, "classes": list(LABELLED_CLASSES)}, sample_labels=lab))
    return out


def synthetic_trials(n: int, seed: int = 0, rate: float = 200.0, radius: float = 0.7) -> list[Trial]:
    """Trials whose end effector moves on a circle of ``radius`` m about a vertical axis
    through 40 deg in 4 s (``pose_B_E``, base frame), pushing 4-24 N along the tangent and
    3 N outwards (``wrench_B``, on the tool: the reaction), with 1 mm position noise."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = np.arange(0.0, 4.0, 1.0 / rate)
        theta = np.radians(40.0) * (1 - np.cos(np.pi * t / t[-1])) / 2
        r_hat = np.column_stack([np.cos(np.pi + theta), np.sin(np.pi + theta), np.zeros(len(t))])
        tangent = np.cross([0.0, 0.0, 1.0], r_hat)
        p = np.array([0.6, 0.3, 0.8]) + radius * r_hat + rng.normal(0, 0.001, (len(t), 3))
        deg = np.degrees(theta)
        applied = (4.0 + 20.0 * np.exp(-deg / 3.0) + 0.1 * deg)[:, None] * tangent + 3.0 * r_hat
        wrench = np.hstack([-applied + rng.normal(0, 0.2, applied.shape), rng.normal(0, 0.01, (len(t), 3))])
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
        meta = {"seed": seed * 1000 + i, "rate": rate, "mechanism": f"toy_{i % 2}", "mechanism_class": "toy"}
        out.append(Trial(t, {"pose_B_E": np.hstack([p, quat]), "wrench_B": wrench}, "success", meta=meta))
    return out


#: the synthetic data families a detector is tried on, in order: (train, nominal, anomalous)
DATA = (
    lambda: (synthetic_sequences(12, seed=1), synthetic_sequences(4, seed=2), synthetic_sequences(4, seed=3, anomaly=True)),
    lambda: (angle_force_sequences(12, seed=1), angle_force_sequences(4, seed=2),
             angle_force_sequences(4, seed=3, anomaly=True)),
)


def _labels(detector, train):
    """(train, labels): a supervised detector also gets failed sequences of the same kind
    (a per-sample classifier: its rows' labels, in the sequences)."""
    if not detector.supervised or getattr(detector, "per_sample", False):
        return list(train), None
    if len({s.label for s in train}) < 2:
        family = angle_force_sequences if train[0].columns == ANGLE_FORCE_COLUMNS else synthetic_sequences
        train = list(train) + family(len(train), seed=4, anomaly=True)
    return list(train), [s.label for s in train]


def detector_data(detector: Detector):
    """(train, nominal, anomalous) of the first synthetic family (``DATA``) the detector
    fits without refusing its columns (ConfigError, InvalidInput)."""
    refused = []
    families = ((lambda: (labelled_sequences(8, seed=1), labelled_sequences(3, seed=2, events=False),
                          labelled_sequences(3, seed=3)),) if getattr(detector, "per_sample", False) else DATA)
    for make in families:
        train, nominal, anomalous = make()
        try:
            clone(detector).fit(*_labels(detector, train))
        except (ConfigError, InvalidInput) as exc:
            refused.append(str(exc))
            continue
        return train, nominal, anomalous
    raise AssertionError(f"{_name(detector)} refuses every synthetic data family; give train=, nominal=, "
                         f"anomalous= (it said: {' | '.join(refused)})")


# ---------------------------------------------------------------------------------------
# Checks every plugin kind shares
# ---------------------------------------------------------------------------------------
def _name(plugin) -> str:
    return plugin.plugin_name or type(plugin).__name__


def _fitted_names(obj) -> list[str]:
    return [k for k in vars(obj) if k.endswith("_") and not k.startswith("_")]


def _same(a, b) -> bool:
    """Deep equality of parameter or state values (arrays, containers, plain objects)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and a != a:
        return b != b
    if hasattr(a, "__dict__") and not isinstance(a, type):
        return pickle.dumps(a) == pickle.dumps(b)  # a fitted model of another library
    try:
        return bool(a == b)
    except Exception:  # noqa: BLE001 - an == that does not answer: compare the bytes
        return pickle.dumps(a) == pickle.dumps(b)


def _saved_and_loaded(name: str, fitted):
    """``fitted`` written and read back as framework.models does (skops), without trust:
    every type it holds must be one a model may hold (the plugin's own module's classes
    count, so an unregistered plugin or a template passes too)."""
    from framework import models

    try:
        restored = models.loads(models.dumps(fitted), models.allowed_types(type(fitted)), where=f"{name}'s model")
    except Exception as exc:  # noqa: BLE001 - skops cannot store it, or it holds a refused type
        raise AssertionError(f"{name}: its fitted model must save and load without trust "
                             f"(framework.models): {type(exc).__name__}: {exc}") from None
    assert type(restored) is type(fitted), f"{name}: a saved model must load as {type(fitted).__name__}"
    return restored


def check_init_stores_params(plugin) -> None:
    """``__init__`` stores every keyword parameter untouched, ``get_params`` returns each,
    and no fitted attribute (ending in '_') exists before fitting."""
    name = _name(plugin)
    params = plugin.get_params()
    assert set(params) == set(type(plugin).param_names()), f"{name}: get_params must return every __init__ parameter"
    try:
        copy = clone(plugin)
    except TypeError as exc:
        raise AssertionError(f"{name}: {exc}") from None
    assert _same(copy.get_params(), params), f"{name}: __init__ must store its parameters untouched"
    assert not _fitted_names(copy), f"{name}: __init__ must not set fitted attributes (ending in '_')"


def check_clone_is_unfitted(plugin, fitted=None) -> None:
    """``framework.params.clone`` of a (fitted) plugin is an unfitted plugin of the same
    class with equal parameters, and changes nothing in the original."""
    name = _name(plugin)
    source = plugin if fitted is None else fitted
    before = pickle.dumps(vars(source))
    copy = clone(source)
    assert type(copy) is type(source), f"{name}: clone must keep the class"
    assert _same(copy.get_params(), source.get_params()), f"{name}: clone must keep the parameters"
    assert not _fitted_names(copy), f"{name}: clone of a fitted plugin must be unfitted, has {_fitted_names(copy)}"
    assert pickle.dumps(vars(source)) == before, f"{name}: clone must not change the original"


def _common(plugin) -> Iterator[tuple[str, Check]]:
    yield "check_init_stores_params", lambda: check_init_stores_params(plugin)
    yield "check_clone_is_unfitted", lambda: check_clone_is_unfitted(plugin)


# ---------------------------------------------------------------------------------------
# Detectors
# ---------------------------------------------------------------------------------------
class _Fit:
    """One fit of a detector on its data, shared by its checks (each gets its own copy,
    so one check's changes cannot leak into another)."""

    def __init__(self, detector, train, nominal, anomalous):
        self.detector, self._data, self._fitted = detector, (train, nominal, anomalous), None

    @property
    def data(self):
        if self._data[0] is None:
            self._data = detector_data(self.detector)
        return self._data

    def fit(self):
        train, labels = _labels(self.detector, self.data[0])
        return clone(self.detector).fit(train, labels)

    def fitted(self):
        if self._fitted is None:
            self._fitted = pickle.dumps(self.fit())
        return pickle.loads(self._fitted)


def _detector_checks(detector: Detector, fit: _Fit) -> Iterator[tuple[str, Check]]:
    name = _name(detector)

    def fit_returns_self():
        train, labels = _labels(detector, fit.data[0])
        fresh = clone(detector)
        assert fresh.fit(train, labels) is fresh, f"{name}: fit must return self"

    def fit_sets_fitted_attributes():
        assert _fitted_names(fit.fitted()), f"{name}: fit must set fitted attributes ending in '_'"

    def scores_are_finite_per_sample():
        fitted = fit.fitted()
        for s in fit.data[1] + fit.data[2]:
            a = fitted.score(s)
            assert a.ndim == 2 and a.shape[0] == len(s), f"{name}: score must be (N, channels), got {a.shape}"
            assert np.all(np.isfinite(a)), f"{name}: scores must be finite"

    def fit_is_repeatable():
        a, b = fit.fitted(), fit.fit()
        for s in fit.data[1] + fit.data[2]:
            assert np.array_equal(a.score(s), b.score(s)), f"{name}: two fits on the same data must give the same scores"

    def anomalies_score_higher():
        fitted, (_, nominal, anomalous) = fit.fitted(), fit.data
        peak = [np.mean([float(np.max(fitted.score(s))) for s in seqs]) for seqs in (nominal, anomalous)]
        assert peak[1] > peak[0], f"{name}: anomalous sequences must score higher than nominal ones ({peak[1]:.3g} <= {peak[0]:.3g})"

    def anomalies_alarm_more():
        fitted, (_, nominal, anomalous) = fit.fitted(), fit.data
        assert sum(fitted.alarm(s).any() for s in anomalous) > sum(fitted.alarm(s).any() for s in nominal), \
            f"{name}: must raise alarms on more anomalous than nominal sequences"

    def monitor_matches_batch():
        fitted = fit.fitted()
        for s in fit.data[1] + fit.data[2]:
            batch, mon = fitted.alarm(s), fitted.monitor()
            stream = np.array([mon.update(t, x) for t, x in zip(s.t, s.values)])
            assert np.array_equal(batch, stream), \
                f"{name}: Monitor alarms differ from batch alarms at samples {np.flatnonzero(batch != stream)[:5]}"

    def monitor_refuses_nan():
        bad = np.array(fit.data[1][0].values[0], float)
        bad[0] = np.nan
        try:
            fit.fitted().monitor().update(0.0, bad)
        except InvalidInput:
            return
        raise AssertionError(f"{name}: Monitor.update must raise InvalidInput on a NaN sample")

    def pickle_round_trip():
        fitted = fit.fitted()
        restored = pickle.loads(pickle.dumps(fitted))
        s = fit.data[1][0]
        assert np.array_equal(restored.score(s), fitted.score(s)), f"{name}: a pickled and restored detector must score the same"

    def model_round_trip():
        fitted = fit.fitted()
        restored = _saved_and_loaded(name, fitted)
        for s in fit.data[1][:1] + fit.data[2][:1]:
            assert np.array_equal(restored.score(s), fitted.score(s)), \
                f"{name}: a saved and loaded model (framework.models) must score the same"
            assert np.array_equal(restored.alarm(s), fitted.alarm(s)), \
                f"{name}: a saved and loaded model (framework.models) must give the same alarms"

    def scoring_keeps_fitted_state():
        fitted = fit.fitted()
        before = pickle.loads(pickle.dumps({k: v for k, v in vars(fitted).items() if not k.startswith("_")}))
        for s in fit.data[1][:1] + fit.data[2][:1]:
            fitted.score(s), fitted.alarm(s)
            mon = fitted.monitor()
            for t, x in zip(s.t, s.values):
                mon.update(t, x)
        after = {k: v for k, v in vars(fitted).items() if not k.startswith("_")}
        changed = sorted(set(before) ^ set(after) | {k for k in before.keys() & after.keys()
                                                      if not _same(before[k], after[k])})
        assert not changed, f"{name}: score/alarm/monitor changed the fitted detector's {', '.join(changed)}"

    def clone_of_fitted_is_unfitted():
        check_clone_is_unfitted(detector, fit.fitted())

    for fn in (fit_returns_self, fit_sets_fitted_attributes, scores_are_finite_per_sample, fit_is_repeatable,
               anomalies_score_higher, anomalies_alarm_more, monitor_matches_batch, monitor_refuses_nan,
               pickle_round_trip, model_round_trip, scoring_keeps_fitted_state, clone_of_fitted_is_unfitted):
        yield f"check_{fn.__name__}", fn


def _classifier_checks(clf: SampleClassifier, fit: _Fit) -> Iterator[tuple[str, Check]]:
    name = _name(clf)

    def predict_gives_classes():
        fitted = fit.fitted()
        assert len(fitted.classes_) >= 2, f"{name}: classes_ must name the classes (the rest class first)"
        for s in fit.data[1] + fit.data[2]:
            p = fitted.predict(s)
            assert p.shape == (len(s),) and p.dtype.kind in "iu", f"{name}: predict must give (N,) integers"
            assert p.min() >= 0 and p.max() < len(fitted.classes_), f"{name}: predict must index classes_"

    def predict_beats_chance():
        fitted = fit.fitted()
        seqs = [s for s in fit.data[2] if s.sample_labels is not None]
        y = np.concatenate([s.sample_labels for s in seqs])
        p = np.concatenate([fitted.predict(s) for s in seqs])
        events = y != 0
        assert events.any() and np.mean(p[events] == y[events]) > 0.5, \
            f"{name}: must classify most event samples right ({np.mean(p[events] == y[events]):.2f})"

    def classify_matches_predict():
        fitted = fit.fitted()
        for s in fit.data[1] + fit.data[2]:
            mon = fitted.monitor()
            stream = np.array([mon.classify(t, x) for t, x in zip(s.t, s.values)])
            batch = fitted.predict(s)
            assert np.array_equal(batch, stream), \
                f"{name}: streamed classes differ from predict at samples {np.flatnonzero(batch != stream)[:5]}"

    def unlabelled_training_is_refused():
        plain = [FeatureSeq(s.t, s.values, s.columns, meta=dict(s.meta)) for s in fit.data[0]]
        try:
            clone(clf).fit(plain)
        except ConfigError:
            return
        raise AssertionError(f"{name}: fit on sequences without sample_labels must raise ConfigError")

    for fn in (predict_gives_classes, predict_beats_chance, classify_matches_predict, unlabelled_training_is_refused):
        yield f"check_{fn.__name__}", fn


def _detector(detector, train=None, nominal=None, anomalous=None) -> Iterator[tuple[str, Check]]:
    yield "check_init_stores_params", lambda: check_init_stores_params(detector)
    yield "check_params_validate", lambda: clone(detector).validate()
    given = None if train is None else (list(train), list(nominal or []), list(anomalous or []))
    fit = _Fit(detector, *(given or (None, None, None)))
    yield from _detector_checks(detector, fit)
    if isinstance(detector, SampleClassifier):
        yield from _classifier_checks(detector, fit)


# ---------------------------------------------------------------------------------------
# Features, datasets, protocols
# ---------------------------------------------------------------------------------------
def _feature(feature: Feature, trials: Sequence[Trial] | None = None) -> Iterator[tuple[str, Check]]:
    name = _name(feature)
    trials = list(trials) if trials is not None else synthetic_trials(3)

    def fitted():
        out = clone(feature).fit(trials)
        assert out is not None and type(out) is type(feature), f"{name}: fit must return self"
        return out

    def transform_is_finite_and_named():
        f = fitted()
        for tr in trials:
            a = f.transform(tr)
            assert isinstance(a, (FeatureSeq, FeatureVec)), f"{name}: transform must return FeatureSeq or FeatureVec"
            assert np.all(np.isfinite(a.values)), f"{name}: feature values must be finite"
            assert len(a.columns) == a.values.shape[-1], f"{name}: one column name per feature column"
            if isinstance(a, FeatureSeq):
                assert np.all(np.diff(a.t) > 0), f"{name}: feature time stamps must increase"

    def transform_is_repeatable():
        f = fitted()
        for tr in trials:
            assert np.array_equal(f.transform(tr).values, f.transform(tr).values), f"{name}: transform must be repeatable"

    def model_round_trip():
        f = fitted()
        restored = _saved_and_loaded(name, f)
        for tr in trials:
            a, b = f.transform(tr), restored.transform(tr)
            assert type(a) is type(b) and list(a.columns) == list(b.columns) and np.array_equal(a.values, b.values), \
                f"{name}: a saved and loaded model (framework.models) must transform the same"

    def missing_signal_is_refused():
        f = fitted()
        for needed in f.requires:
            tr = trials[0]
            stripped = Trial(tr.t, {k: v for k, v in tr.signals.items() if k != needed}, tr.label, tr.onset, tr.meta)
            try:
                f.transform(stripped)
            except ConfigError as exc:
                assert needed in str(exc), f"{name}: the error for a missing signal must name it"
            else:
                raise AssertionError(f"{name}: a trial without {needed!r} must be refused")

    yield from _common(feature)
    yield "check_params_validate", lambda: clone(feature).validate()
    for fn in (transform_is_finite_and_named, transform_is_repeatable, model_round_trip, missing_signal_is_refused):
        yield f"check_{fn.__name__}", fn


def _dataset(dataset: Dataset) -> Iterator[tuple[str, Check]]:
    """Parameter checks; where the dataset validates as given (its files are here), the
    trials it loads are checked too."""
    yield from _common(dataset)
    try:
        clone(dataset).validate()
    except ConfigError:
        return

    def load_gives_labelled_trials():
        try:
            trials = clone(dataset).load()
        except ConfigError as exc:  # its files are not on this machine: say so, do not pass
            import pytest

            pytest.skip(f"{_name(dataset)}: {exc}")
        assert trials and all(isinstance(t, Trial) and t.label for t in trials), \
            f"{_name(dataset)}: load must give labelled Trials"
    yield "check_load_gives_labelled_trials", load_gives_labelled_trials


def _protocol(protocol: Protocol) -> Iterator[tuple[str, Check]]:
    name = _name(protocol)

    def run_is_implemented():
        assert not inspect.isabstract(type(protocol)), f"{name}: run(ctx) must be implemented"
        for method in ("check", "run", "summary", "run_name", "tags", "outputs"):
            assert callable(getattr(protocol, method, None)), f"{name}: {method} is missing"

    yield from _common(protocol)
    yield "check_params_validate", lambda: clone(protocol).validate()
    yield "check_run_is_implemented", run_is_implemented


# ---------------------------------------------------------------------------------------
# Simulation kinds: the tuples of framework.testing_sim
# ---------------------------------------------------------------------------------------
def _call(check, *args, **context):
    """``check(*args, **context)`` with the keyword arguments the check takes."""
    params = inspect.signature(check).parameters
    takes_all = any(p.kind == p.VAR_KEYWORD for p in params.values())
    return check(*args, **{k: v for k, v in context.items() if takes_all or k in params})


def _simulation(kind: str, plugin, context: dict) -> Iterator[tuple[str, Check]]:
    from framework import testing_sim

    needs = {"robot": ("backend",), "backend": ("robot",), "task": ("robot", "backend")}[kind]
    missing = [n for n in needs if n not in context]
    if missing:
        raise TypeError(f"the {kind} checks need {', '.join(f'{n}=' for n in missing)} (the plugins to run with)")
    companions = [context.pop(n) for n in needs]
    table = {"robot": testing_sim.ROBOT_CHECKS, "backend": testing_sim.BACKEND_CHECKS, "task": testing_sim.TASK_CHECKS}
    yield from _common(plugin)
    for check in table[kind]:
        yield check.__name__, (lambda check=check: _call(check, plugin, *companions, **context))


# ---------------------------------------------------------------------------------------
# The public entry points
# ---------------------------------------------------------------------------------------
KINDS = {Detector: "detector", Feature: "feature", Robot: "robot", Backend: "backend", Task: "task",
         Dataset: "dataset", Protocol: "protocol"}


def kind_of(plugin) -> str:
    """The plugin kind of an instance (its interface in framework.interfaces)."""
    for base, kind in KINDS.items():
        if isinstance(plugin, base):
            return kind
    raise TypeError(f"{type(plugin).__name__} is no framework plugin (subclass one of "
                    f"{', '.join(b.__name__ for b in KINDS)})")


def checks(kind: str, plugin, **context: Any) -> Iterator[tuple[str, Check]]:
    """(check name, callable) for every check of ``kind`` on ``plugin``. ``context``:
    detector ``train``/``nominal``/``anomalous`` FeatureSeqs; feature ``trials``; robot
    ``backend``; backend ``robot``; task ``robot`` and ``backend`` (and keywords of the
    task checks such as ``seed``, ``outcomes``)."""
    if kind == "detector":
        return _detector(plugin, **context)
    if kind == "feature":
        return _feature(plugin, **context)
    if kind == "dataset":
        return _dataset(plugin)
    if kind == "protocol":
        return _protocol(plugin)
    if kind in ("robot", "backend", "task"):
        return _simulation(kind, plugin, dict(context))
    raise ValueError(f"unknown plugin kind {kind!r}; allowed: {', '.join(KINDS.values())}")


def parametrize_with_checks(plugins: Sequence, **context: Any):
    """A ``pytest.mark.parametrize`` over every check of every plugin (kind from its
    class), one test id ``<plugin name>-<check name>`` each; the test takes ``check``
    and calls it. ``context`` is passed to ``checks`` for every plugin."""
    import pytest

    params = []
    for plugin in plugins:
        for name, fn in checks(kind_of(plugin), plugin, **context):
            params.append(pytest.param(fn, id=f"{_name(plugin)}-{name}"))
    return pytest.mark.parametrize("check", params)


def _run_all(kind: str, plugin, **context) -> None:
    for _, fn in checks(kind, plugin, **context):
        fn()


def check_detector(detector: Detector, train: Sequence[FeatureSeq] | None = None,
                   nominal: Sequence[FeatureSeq] | None = None,
                   anomalous: Sequence[FeatureSeq] | None = None) -> None:
    """Every detector check in one call (scikit-learn style plus streaming)."""
    _run_all("detector", detector, train=train, nominal=nominal, anomalous=anomalous)


def check_feature(feature: Feature, trials: Sequence[Trial] | None = None) -> None:
    """Every feature check in one call."""
    _run_all("feature", feature, trials=trials)


def check_robot(*args, **kwargs):
    from framework.testing_sim import check_robot as impl
    return impl(*args, **kwargs)


def check_backend(*args, **kwargs):
    from framework.testing_sim import check_backend as impl
    return impl(*args, **kwargs)


def check_task(*args, **kwargs):
    from framework.testing_sim import check_task as impl
    return impl(*args, **kwargs)


def check_backends_agree(*args, **kwargs):
    from framework.testing_sim import check_backends_agree as impl
    return impl(*args, **kwargs)
