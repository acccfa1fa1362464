"""Issue 17, items 3-5: persistence and windows in seconds, warnings where they exceed the
training trials, the period tolerance of TPEM's segments, and phases shorter than the
feature's period (recorded phases of 5 ms at a 50 ms feature period)."""
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from framework.errors import ConfigError
from framework.interfaces import FeatureSeq
from framework.params import samples_or_duration, to_samples
from framework.trial import Trial
from plugins.detectors.ocsvm import OCSVMDetector
from plugins.detectors.tpem import TPEM
from plugins.features.skill_frame import COLUMNS, SkillFrame


def _trial(n, rate=200.0, phases=None, name="run", seed=0):
    """A recorded-looking trial: n samples at ``rate`` Hz of pose and wrench."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    pose = np.zeros((n, 7))
    pose[:, 0] = np.linspace(0, 0.01, n)
    pose[:, 3:] = Rotation.from_rotvec(np.cumsum(rng.normal(0, 1e-3, (n, 3)), 0)).as_quat()
    wrench = rng.normal(0, 1, (n, 6)) + np.sin(2 * t)[:, None]
    meta = {"name": name, **({"phases": phases} if phases else {})}
    return Trial(t=t, signals={"pose_B_E": pose, "wrench_B": wrench}, label="success", meta=meta)


def _seqs(rng, n, period=0.01, length=(60, 140)):
    out = []
    for _ in range(n):
        m = int(rng.integers(*length))
        t = np.arange(m) * period
        pos = np.cumsum(rng.normal(0, 1e-3, (m, 3)), 0)
        quat = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.01, (m, 3)), 0)).as_quat()
        wrench = rng.normal(0, 1, (m, 6)) + np.sin(t)[:, None]
        out.append(FeatureSeq(t, np.hstack([pos, quat, wrench]), COLUMNS, (3,), "success"))
    return out


def _stream(det, x):
    """Alarms of det's monitor on x, entering x's phases as a robot program would."""
    mon = det.monitor()
    phases = list(x.meta.get("phases") or [])
    out = []
    for t, v in zip(x.t, x.values):
        while phases and float(phases[0][1]) <= t:
            mon.enter_phase(phases[0][0], float(phases[0][1]))
            phases.pop(0)
        out.append(mon.update(float(t), v))
    return np.array(out)


# -- item 4: the period tolerance ------------------------------------------------------------
def test_segment_duration_equal_to_the_feature_period_fits():
    # 20 s at 200 Hz resampled at 0.05 s: np.arange's round-off makes the median sample
    # period 0.050000000000000044 s, which was refused as longer than segment_duration=0.05
    feats = [SkillFrame(period=0.05).transform(_trial(4000, seed=s)) for s in range(2)]
    dt = float(np.median(np.diff(feats[0].t)))
    print("median period of the feature:", repr(dt))
    assert dt != 0.05
    det = TPEM(segment_duration=0.05).fit(feats)
    assert det.period_ == pytest.approx(0.05)
    with pytest.raises(ConfigError, match="segment_duration=0.04 s is shorter than the sample period"):
        TPEM(segment_duration=0.04).fit(feats)


# -- item 3: durations in seconds ------------------------------------------------------------
def test_duration_rule_and_conversion():
    rule = samples_or_duration(1)
    assert rule(20) is None and rule("0.1s") is None and rule("100ms") is None and rule("2e-2 s") is None
    for bad in (0, 2.5, "0.1", "0s", "1 min", True):
        assert "duration such as '0.1s'" in rule(bad)
    assert to_samples(20, 0.05) == 20
    assert to_samples("0.1s", 0.005) == 20 and to_samples("100ms", 0.05) == 2
    assert to_samples("0.1s", 0.03) == 4 and to_samples("1ms", 0.05) == 1


def test_tpem_l_in_seconds_is_the_samples_at_the_fitted_period():
    rng = np.random.default_rng(3)
    train, test = _seqs(rng, 6), _seqs(rng, 4)
    for s in test:  # a step in the wrench: alarms to compare
        s.values[len(s) // 2:, 7] += 6.0
    by_samples = TPEM(k=3.0, l=10).fit(train)
    by_time = TPEM(k=3.0, l="0.1s").fit(train)
    assert by_time.persistence == 10 and TPEM(k=3.0, l="100ms").fit(train).persistence == 10
    for s in test:
        assert np.array_equal(by_time.alarm(s), by_samples.alarm(s))
        assert np.array_equal(_stream(by_time, s), by_time.alarm(s))
    assert any(by_time.alarm(s).any() for s in test)
    with pytest.raises(ConfigError, match=r"TPEM: l=0.1 is invalid; allowed: an integer >= 1 \(samples\) or a duration"):
        TPEM(l=0.1).fit(train)


def test_tpem_warns_when_l_exceeds_every_training_trial():
    # the case: UCI blocks of 15 samples with the default l=20 can never alarm
    rng = np.random.default_rng(0)
    train = _seqs(rng, 5, period=0.021, length=(15, 16))
    with pytest.warns(UserWarning) as caught:
        TPEM(l=20, segment_duration=0.042).fit(train)
    message = str(caught[0].message)
    print(message)
    assert "tpem: l=20 is 20 samples (0.399 s at 0.021 s a sample), longer than every training trial " \
           "(at most 15 samples, 0.294 s): it can never alarm" in message
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        TPEM(l="0.1s", segment_duration=0.042).fit(train)  # 5 samples: fine


def test_window_detector_window_and_persistence_in_seconds():
    rng = np.random.default_rng(1)
    train, test = _seqs(rng, 6), _seqs(rng, 2)
    by_samples = OCSVMDetector(window=10, persistence=5, holdout=0.0).fit(train)
    by_time = OCSVMDetector(window="0.5s", persistence="50ms", holdout=0.0).fit(train)
    assert by_time.window_samples() == 10 and by_time.persistence_samples() == 5
    for s in test:
        assert np.array_equal(by_time.score(s), by_samples.score(s))
        assert np.array_equal(by_time.alarm(s), by_samples.alarm(s))
        assert np.array_equal(_stream(by_time, s), by_time.alarm(s))
    with pytest.raises(ConfigError, match=r"window='0.05s' is 1 sample at period=0.05 s; allowed: at least 2 samples"):
        OCSVMDetector(window="0.05s").fit(train)


def test_window_detector_refuses_or_warns_with_the_figures():
    rng = np.random.default_rng(2)
    short = _seqs(rng, 4, period=0.01, length=(40, 41))  # 0.39 s each
    with pytest.raises(ConfigError, match=r"no complete window of 10 samples every 0.05 s \(0.45 s\) in the nominal "
                                          r"training trials \(the longest lasts 0.39 s\)"):
        OCSVMDetector(window="0.5s", holdout=0.0).fit(short)
    with pytest.warns(UserWarning, match=r"ocsvm|OCSVMDetector") as caught:
        OCSVMDetector(window=4, persistence="0.3s", holdout=0.0).fit(short)
    message = str(caught[0].message)
    print(message)
    assert "persistence=0.3s (30 samples at 0.01 s) need 0.44 s before an alarm, longer than every training " \
           "trial (at most 0.39 s)" in message


# -- item 5: phases shorter than the feature's period ------------------------------------------
PHASES = [["approach", 0.0], ["contact", 0.512], ["press", 0.517], ["retract", 1.5]]


def _phase_feats(n_trials=4, period=0.05, phases=PHASES):
    return [SkillFrame(period=period).transform(_trial(400, phases=phases, name=f"trial_{i:02d}", seed=i))
            for i in range(n_trials)]


def test_short_phase_is_refused_naming_trial_and_phase():
    with pytest.raises(ConfigError) as err:
        TPEM(align="phases", short_phases="error").fit(_phase_feats())
    print(err.value)
    assert str(err.value).startswith("tpem: phase 'contact' of training trial 'trial_00' lasts 0.005 s (0 samples at "
                                     "the period 0.05 s); set detector.short_phases=merge")


def test_short_phase_is_merged_into_the_next_one_in_batch_and_online():
    feats = _phase_feats()
    with pytest.warns(UserWarning, match=r"merged short phases .*phase 'contact' of training trial 'trial_00' lasts "
                                         r"0.005 s .* -> into 'press'"):
        det = TPEM(align="phases", l=2, k=2.0).fit(feats)
    assert det.phases_ == ("approach", "press", "retract")
    assert det.merged_phases_ == (("contact", "press", True),)
    test = _phase_feats(3)
    for s in test:
        s.values[15:, 8] += 5.0  # a force step during the press
        alarms = det.alarm(s)
        assert alarms.any()
        assert np.array_equal(_stream(det, s), alarms)
    # the press's clock starts at the merged contact's start: the same hose as phases without it
    plain = [["approach", 0.0], ["press", 0.512], ["retract", 1.5]]
    ref = TPEM(align="phases", l=2, k=2.0).fit(_phase_feats(phases=plain))
    assert np.array_equal(ref.mean_, det.mean_) and ref.phase_segments_ == det.phase_segments_


def test_min_phase_duration_merges_phases_that_have_samples():
    phases = [["approach", 0.0], ["contact", 0.5], ["press", 0.6], ["retract", 1.5]]  # contact: 2 samples
    feats = _phase_feats(phases=phases)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert TPEM(align="phases").fit(feats).phases_ == ("approach", "contact", "press", "retract")
    with pytest.warns(UserWarning, match=r"contact.* lasts 0.1 s \(2 samples at the period 0.05 s, "
                                         r"min_phase_duration=0.2 s\)"):
        det = TPEM(align="phases", min_phase_duration=0.2).fit(feats)
    assert det.phases_ == ("approach", "press", "retract")
    # the last phase merges into the one before it
    tail = [["approach", 0.0], ["press", 0.5], ["retract", 1.99]]
    with pytest.warns(UserWarning, match="into 'press'"):
        det = TPEM(align="phases", l=2).fit(_phase_feats(phases=tail))
    assert det.merged_phases_ == (("retract", "press", False),)
    s = _phase_feats(1, phases=tail)[0]
    assert np.array_equal(_stream(det, s), det.alarm(s))
