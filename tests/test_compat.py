"""A feature and a detector that cannot work together are refused before anything is
simulated (framework.compat), and a rate over an outcome the test set lacks is reported
as undefined, never as a number (framework.evaluation)."""
import time

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from framework import evaluation, registry
from framework.cli import CONF_DIR
from framework.compat import check_pair, needs_failed_trials
from framework.errors import ConfigError
from framework.evaluation import TrialResult
from framework.experiment import Context, construct, run_experiment
from framework.interfaces import FeatureSeq, FeatureVec
from framework.testing import angle_force_sequences, synthetic_sequences, synthetic_trials
from framework.trial import UNACHIEVED, Trial
from plugins._templates.detector_template import ZScore

registry.register_configs(CONF_DIR)
#: smaller values of parameters that only set how long a fit takes (by parameter name,
#: whatever the detector): the pair test fits every accepted pair on a tiny input
SMALL = {"epochs": 2, "n_iter": 5, "hidden": 8, "n_components": 2, "flows": 1, "batch_size": 64}


def _compose(overrides):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose("config", overrides=overrides)


# ---------------------------------------------------------------------------------------
# Synthetic input from what a feature declares
# ---------------------------------------------------------------------------------------
def _synthetic(gives, n: int, seed: int, anomaly: bool = False):
    """``n`` feature outputs of the form, width, quaternion blocks, per-sample labels and
    contents that ``gives`` (a FeatureGives) declares."""
    if "door_haptics" in gives.contents:
        seqs = angle_force_sequences(n, seed=seed, anomaly=anomaly)
        if gives.form == "sequence":
            return seqs
        bins = len(gives.columns) if gives.columns else 36
        rng = np.random.default_rng(seed)
        out = []
        for s in seqs:
            v = 8.0 + 0.2 * np.arange(bins) + rng.normal(0, 0.3, bins)
            if anomaly:
                v[bins // 2:] += 45.0
            out.append(FeatureVec(values=v, columns=tuple(gives.columns or [f"b{i}" for i in range(bins)]),
                                  label=s.label, meta=dict(s.meta)))
        return out
    assert gives.form == "sequence", f"no synthetic input for {gives}"
    base = synthetic_sequences(n, seed=seed, anomaly=anomaly)
    quats = 4 if gives.quaternions else 0
    width = len(gives.columns) if gives.columns else 9 + quats
    out = []
    for s in base:
        scalar = np.delete(s.values, range(3, 7), axis=1)  # position, force, torque
        reps = int(np.ceil((width - quats) / scalar.shape[1]))
        cols = np.hstack([scalar * (1 + 0.1 * k) for k in range(reps)])[:, :width - quats]
        values = np.hstack([cols[:, :3], s.values[:, 3:7], cols[:, 3:]]) if quats else cols
        labels, meta = None, dict(s.meta)
        if gives.sample_labels:
            labels = np.zeros(len(s), np.int64)
            labels[len(s) // 3: 2 * len(s) // 3] = 1
            values = values + 5.0 * labels[:, None]
            meta["classes"] = ["none", "push"]
        out.append(FeatureSeq(t=s.t, values=values, columns=tuple(gives.columns or [f"c{i}" for i in range(width)]),
                              quaternions=(3,) if quats else (), label=s.label, onset=s.onset, meta=meta,
                              sample_labels=labels))
    return out


def _detector(name: str):
    cls = registry.get("detector", name)
    return construct("detector", name, {k: v for k, v in SMALL.items() if k in cls.param_names()})


PAIRS = [(f, d) for f in registry.available("feature") for d in registry.available("detector")]


def test_every_registered_pair_is_refused_before_simulating_or_runs():
    """Every registered feature with every registered detector (iterating the registry):
    check_pair refuses it with one line naming both plugins, or the detector fits and
    judges a tiny input of what the feature declares. No pair is accepted and then fails."""
    accepted, refused, slowest_refusal = [], [], 0.0
    for fname, dname in PAIRS:
        feature, detector = construct("feature", fname, {}), _detector(dname)
        t0 = time.perf_counter()
        try:  # the training trials give what the detector learns from
            check_pair(feature, detector, failed_trials=needs_failed_trials(detector), sample_labels=True)
        except ConfigError as exc:
            slowest_refusal = max(slowest_refusal, time.perf_counter() - t0)
            msg = str(exc)
            assert f"detector {dname!r}" in msg and f"feature {fname!r}" in msg and "\n" not in msg, msg
            refused.append((fname, dname))
            continue
        gives = feature.gives()
        train = _synthetic(gives, 4, seed=1)
        labels = None
        if needs_failed_trials(detector):
            train += _synthetic(gives, 3, seed=4, anomaly=True)
            labels = [x.label for x in train]
        test = _synthetic(gives, 2, seed=2) + _synthetic(gives, 2, seed=3, anomaly=True)
        try:
            detector.fit(train, labels)
            results = evaluation.judge(detector, test)
            scores = detector.score(test[0])
        except Exception as exc:  # noqa: BLE001 - the point: name the pair that broke
            raise AssertionError(f"feature {fname!r} with detector {dname!r} was accepted, then failed: "
                                 f"{type(exc).__name__}: {exc}") from exc
        assert len(results) == len(test) and np.shape(scores)[0] > 0, (fname, dname)
        accepted.append((fname, dname))
    print(f"{len(accepted)} pairs accepted and run, {len(refused)} refused; slowest refusal "
          f"{1000 * slowest_refusal:.1f} ms")
    assert accepted and refused
    assert ("door_tangential", "tpem") in refused and ("skill_frame", "tpem") in accepted
    assert ("door_tangential", "door_prob") in accepted and ("skill_frame", "door_prob") in refused


def _trials_for(fname: str):
    """Trials that carry what registered feature ``fname`` reads (the toy arcs, or the
    lead-through and kitting trials of their own tests, which label their samples)."""
    if fname == "softbot_window":
        from softbot_synthetic import lead_trial
        return [lead_trial(1, n=120)]
    if fname == "kitting_multimodal":
        from test_kitting_multimodal import kitting_trial
        return [kitting_trial(seed=1)]
    return synthetic_trials(2)


@pytest.mark.parametrize("fname", registry.available("feature"))
def test_a_feature_gives_what_it_declares(fname):
    """The pair test trusts ``gives()``: every registered feature's transform has the
    declared form, quaternion blocks, per-sample labels and columns."""
    feature = construct("feature", fname, {})
    trials = _trials_for(fname)
    gives = feature.fit(trials).gives()
    for tr in trials:
        x = feature.transform(tr)
        assert isinstance(x, FeatureSeq if gives.form == "sequence" else FeatureVec), (fname, type(x))
        if isinstance(x, FeatureSeq):
            assert bool(x.quaternions) == gives.quaternions, (fname, x.quaternions)
            if tr.sample_labels is not None:
                assert (x.sample_labels is not None) == gives.sample_labels, fname
        if gives.columns is not None:
            assert tuple(x.columns) == tuple(gives.columns), fname


def _no_simulation(monkeypatch):
    import framework.cache

    def refuse(*a, **k):
        raise AssertionError("simulated before the check refused the configuration")
    monkeypatch.setattr(framework.cache, "generate_jobs", refuse)


def _check(overrides):
    ctx = Context(_compose(overrides))
    protocol = ctx.build("protocol")
    t0 = time.perf_counter()
    try:
        protocol.check(ctx)
    finally:
        print(f"check of {overrides}: {time.perf_counter() - t0:.2f} s")


def test_train_test_refuses_a_vector_feature_for_a_sequence_detector_before_simulating(monkeypatch):
    _no_simulation(monkeypatch)
    with pytest.raises(ConfigError) as err:
        _check(["feature=door_tangential", "detector=tpem"])
    msg = str(err.value)
    assert "detector 'tpem' needs sequences" in msg and "feature 'door_tangential'" in msg, msg
    assert "skill_frame" in msg and "door_prob" in msg, msg  # what would work: features, detectors


def test_train_test_refuses_a_supervised_detector_without_failed_training_trials(monkeypatch):
    _no_simulation(monkeypatch)
    with pytest.raises(ConfigError) as err:
        _check(["detector=svm", "protocol.train={success:3}", "protocol.test={success:1,failure:1}"])
    msg = str(err.value)
    assert "detector 'svm' is supervised" in msg and "feature 'skill_frame'" in msg, msg
    assert "protocol.train (success 3)" in msg and "protocol.train.failure" in msg and "tpem" in msg, msg
    _check(["detector=svm", "protocol.train.success=3", "protocol.train.failure=2", "protocol.test={success:1,failure:1}"])


def test_train_test_refuses_a_one_class_detector_given_failed_training_trials(monkeypatch):
    _no_simulation(monkeypatch)
    with pytest.raises(ConfigError, match="detector 'tpem' is one-class"):
        _check(["protocol.train.success=3", "protocol.train.failure=2"])


def test_tpem_paper_refuses_a_supervised_detector_without_failed_training_trials(monkeypatch):
    _no_simulation(monkeypatch)
    with pytest.raises(ConfigError, match="detector 'svm' is supervised.*protocol.n_train_failed=20"):
        _check(["experiment=tpem_paper", "protocol.detectors=[tpem,svm]", "protocol.n_train_failed=0"])


def test_a_need_names_the_features_that_meet_it():
    class NeedsQuaternions(ZScore):
        needs_quaternions = True

    det = NeedsQuaternions()
    det.plugin_name = "zq"
    with pytest.raises(ConfigError) as err:
        check_pair(construct("feature", "citr", {}), det)
    msg = str(err.value)
    assert "needs quaternion blocks" in msg and "feature 'citr'" in msg, msg
    assert "features that give it: skill_frame" in msg, msg
    # a feature whose output depends on its parameters: signals with a pose gives quaternions
    check_pair(construct("feature", "signals", {"signals": ["pose_B_E", "wrench_B"]}), det)
    with pytest.raises(ConfigError):
        check_pair(construct("feature", "signals", {"signals": ["wrench_B"]}), det)


def test_door_detector_bins_must_match_the_feature_s():
    feature = construct("feature", "door_tangential", {"bin_deg": 2.0})
    with pytest.raises(ConfigError, match="18 angle bins.*make 36.*detector.bin_deg"):
        check_pair(feature, construct("detector", "door_prob", {}))
    check_pair(feature, construct("detector", "door_prob", {"bin_deg": 2.0}))


def test_judge_takes_one_vector_per_trial():
    """A FeatureVec has no time stamps: judged, without a first alarm time."""
    det = construct("detector", "const_threshold", {"c": 30.0})
    gives = construct("feature", "door_tangential", {}).gives()
    det.fit(_synthetic(gives, 3, seed=1))
    res = evaluation.judge(det, _synthetic(gives, 1, seed=2) + _synthetic(gives, 1, seed=3, anomaly=True))
    assert [r.judged_failed for r in res] == [False, True] and all(r.first_alarm is None for r in res)


# ---------------------------------------------------------------------------------------
# Rates over zero trials
# ---------------------------------------------------------------------------------------
def test_a_rate_over_a_missing_outcome_is_undefined_not_a_number():
    failed_only = [TrialResult("no_peg", 1, True, 1.2, 1.0), TrialResult("blocked", 2, False, None, 2.0)]
    m = evaluation.metrics(failed_only)
    assert "false_alarms" not in m and "accuracy" not in m and m["missed_failures"] == 0.5
    assert m["test_trials_success"] == 0 and m["test_trials_failure"] == 2
    lines = evaluation.undefined_rates(m, unachieved=6)
    assert len(lines) == 1 and "no successful test trial" in lines[0] and "false_alarms and accuracy" in lines[0]
    assert "6 test trials left out" in lines[0], lines
    m = evaluation.metrics([TrialResult("success", 1, False, None, None)])
    assert "missed_failures" not in m and "accuracy" not in m and m["false_alarms"] == 0.0
    assert "no failed test trial" in evaluation.undefined_rates(m)[0]
    both = evaluation.metrics(failed_only + [TrialResult("success", 3, False, None, None)])
    assert both["accuracy"] == 2 / 3 and not evaluation.undefined_rates(both)


def _trials_from(monkeypatch, test_labels):
    """Context.simulate answers with synthetic trials (no simulation): 3 successful
    training trials, then test trials labelled ``test_labels`` (UNACHIEVED: requested
    ``success``, not reached)."""
    def simulate(self, task, robot, backend, specs, desc="trials"):
        base = synthetic_trials(len(specs), seed=0 if desc == "train" else 1)
        if desc == "train":
            return base
        out = []
        for tr, label in zip(base, test_labels):
            meta = dict(tr.meta)
            if label == UNACHIEVED:
                meta.update(requested="success", unachieved="the peg did not go in")
            out.append(Trial(tr.t, dict(tr.signals), label, None if label in (UNACHIEVED, "success") else 2.0, meta))
        return out
    monkeypatch.setattr(Context, "simulate", simulate)


OVERRIDES = ["tracking=none", "figures=false", "feature.period=0.005", "detector.segment_duration=0.05",
             "protocol.train={success:3}", "protocol.test.success=2", "protocol.test.failure=0",
             "+protocol.test.no_peg=3"]


def test_train_test_says_which_rates_are_undefined(monkeypatch, capsys):
    """The door-on-UR5e case: the successful test trials were unachieved, so the test set
    holds failed trials only: no false-alarm rate, no accuracy, a warning naming the
    missing outcome and the trials left out; the counts are logged."""
    _trials_from(monkeypatch, ["no_peg", "no_peg", "no_peg", UNACHIEVED, UNACHIEVED])
    with pytest.warns(UserWarning, match="no successful test trial .*2 test trials left out"):
        out = run_experiment(_compose(OVERRIDES))
    m = out["metrics"]
    assert "false_alarms" not in m and "accuracy" not in m and "missed_failures" in m
    assert (m["test_trials_success"], m["test_trials_failure"], m["unachieved"]) == (0, 3, 2)
    text = capsys.readouterr().out
    assert "false alarms     undefined (no successful test trial)" in text, text
    assert "undefined        no successful test trial" in text, text


def test_train_test_fails_when_every_test_trial_is_unachieved(monkeypatch):
    _trials_from(monkeypatch, [UNACHIEVED] * 5)
    with pytest.raises(ConfigError, match=r"every test trial was unachieved \(5 of 5\)"):
        run_experiment(_compose(OVERRIDES))
