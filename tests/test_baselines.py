"""The window baselines: svm, ocsvm, hmm, lstm_vae, omnianomaly (small models, few epochs)."""
import pickle

import numpy as np
import pytest
import torch

from framework.errors import ConfigError, InvalidInput
from framework.interfaces import FeatureSeq
from framework.testing import synthetic_sequences
from plugins.detectors.hmm import HMMDetector
from plugins.detectors.lstm_vae import LSTMVAEDetector, gaussian_log_pdf
from plugins.detectors.ocsvm import OCSVMDetector
from plugins.detectors.omnianomaly import OmniAnomalyDetector
from plugins.detectors.svm import SVMDetector
from plugins.detectors.windows import resample

torch.set_num_threads(1)

SMALL = {
    "svm": lambda: SVMDetector(),
    "ocsvm": lambda: OCSVMDetector(),
    "hmm": lambda: HMMDetector(n_components=4, n_iter=20),
    "lstm_vae": lambda: LSTMVAEDetector(hidden=16, epochs=4),
    "omnianomaly": lambda: OmniAnomalyDetector(hidden=16, flows=2, epochs=4),
}
NAMES = list(SMALL)


def _train(name):
    nominal = synthetic_sequences(12, seed=1)
    if SMALL[name]().supervised:
        failed = synthetic_sequences(12, seed=4, anomaly=True)
        return nominal + failed, [s.label for s in nominal + failed]
    return nominal, None


@pytest.fixture(scope="module")
def fitted():
    return {name: SMALL[name]().fit(*_train(name)) for name in NAMES}


def _irregular(seed):
    """Sequences whose time stamps jitter, skip grid times, start late or sit exactly on them."""
    rng = np.random.default_rng(seed)
    out = []
    for base in synthetic_sequences(2, seed=10 + seed) + synthetic_sequences(2, seed=20 + seed, anomaly=True):
        t = base.t + rng.uniform(0, 0.004, len(base.t)).cumsum() * (seed % 2)
        keep = rng.random(len(t)) > 0.3  # drop samples: gaps over several grid times
        keep[:3] = True
        t, v = t[keep] + 0.013 * (seed == 2), base.values[keep]
        out.append(FeatureSeq(t, v, base.columns, base.quaternions, base.label, base.onset))
    return out


@pytest.mark.parametrize("name", NAMES)
def test_monitor_gives_the_batch_scores_and_alarms(name, fitted):
    det = fitted[name]
    for seed in range(3):
        for s in _irregular(seed):
            mon = det.monitor()
            stream_scores, stream_alarms = [], []
            for t, x in zip(s.t, s.values):
                stream_alarms.append(mon.update(t, x))
                stream_scores.append(mon._score)
            assert np.array_equal(np.array(stream_scores), det.score(s)[:, 0])
            assert np.array_equal(np.array(stream_alarms), det.alarm(s))


def test_persistence_delays_the_alarm(fitted):
    det = pickle.loads(pickle.dumps(fitted["ocsvm"]))
    s = synthetic_sequences(1, seed=3, anomaly=True)[0]
    first = np.argmax(det.alarm(s))
    det.persistence = 30
    assert det.persistence == 30 and np.argmax(det.alarm(s)) == first + 29
    mon = det.monitor()
    assert np.array_equal([mon.update(t, x) for t, x in zip(s.t, s.values)], det.alarm(s))


def test_no_score_before_the_first_complete_window(fitted):
    s = synthetic_sequences(1, seed=3, anomaly=True)[0]
    for det in fitted.values():
        scores = det.score(s)[:, 0]
        first_window = int(np.searchsorted(s.t, 9 * 0.05 - 1e-9))
        assert np.all(scores[:first_window] == det.idle_score) and det.idle_score <= det.threshold


def test_resampling_holds_the_latest_sample_at_or_before_each_grid_time():
    t = np.array([0.0, 0.03, 0.0499999999, 0.07, 0.26, 0.3])
    ks, src, known = resample(t, np.zeros((6, 1)), 0.05)
    assert ks.tolist() == [0, 1, 2, 3, 4, 5, 6]
    assert src.tolist() == [0, 2, 3, 3, 3, 3, 5]  # 0.0499999999 counts as at 0.05
    assert known.tolist() == [0, 2, 4, 4, 4, 4, 5]  # 0.10 ... 0.25 are known at 0.26
    ks, src, _ = resample(np.array([0.02, 0.07]), np.zeros((2, 1)), 0.05)
    assert ks.tolist() == [1] and src.tolist() == [0]  # no sample at or before t = 0


def test_quaternion_sign_flips_do_not_change_the_score(fitted):
    s = synthetic_sequences(1, seed=2)[0]
    v = s.values.copy()
    v[1::2, 3:7] *= -1
    flipped = FeatureSeq(s.t, v, s.columns, s.quaternions)
    for det in fitted.values():
        assert np.allclose(det.score(flipped), det.score(s), rtol=1e-9, atol=1e-9)


def test_svm_refuses_to_fit_without_failed_trials():
    train = synthetic_sequences(4, seed=1)
    with pytest.raises(ConfigError, match="supervised.*successful and failed"):
        SVMDetector().fit(train, [s.label for s in train])
    with pytest.raises(ConfigError, match="supervised.*got none"):
        SVMDetector().fit(train)


def test_svm_learns_the_windows_after_the_onset(fitted):
    det = fitted["svm"]
    s = synthetic_sequences(1, seed=7, anomaly=True)[0]
    alarm = det.alarm(s)
    assert alarm.any() and not alarm[s.t < s.onset - 0.1].any()
    assert s.t[np.argmax(alarm)] - s.onset < 0.1


def test_one_class_detectors_train_on_the_successful_trials_only():
    nominal, failed = synthetic_sequences(6, seed=1), synthetic_sequences(3, seed=4, anomaly=True)
    a = OCSVMDetector().fit(nominal)
    b = OCSVMDetector().fit(nominal + failed, [s.label for s in nominal + failed])
    s = synthetic_sequences(1, seed=2)[0]
    assert np.array_equal(a.score(s), b.score(s))


@pytest.mark.parametrize("name", ["hmm", "lstm_vae", "omnianomaly"])
def test_the_seed_changes_the_model_and_the_global_rng_is_untouched(name, fitted):
    torch.manual_seed(123)
    before = torch.rand(3)
    torch.manual_seed(123)
    other = SMALL[name]()
    other.seed = 1
    other.fit(*_train(name))
    assert torch.equal(torch.rand(3), before)
    s = synthetic_sequences(1, seed=2)[0]
    assert not np.array_equal(other.score(s), fitted[name].score(s))


@pytest.mark.parametrize("name", ["lstm_vae", "omnianomaly"])
def test_numpy_scoring_matches_the_torch_model(name, fitted):
    det = fitted[name]
    W = np.random.default_rng(0).normal(size=(8, det.window, len(det.columns_)))
    net = det.torch_module()
    with torch.no_grad():
        out = net(torch.as_tensor(W))
    expected = -gaussian_log_pdf(torch.as_tensor(W[:, -1]), out[0][:, -1], out[1][:, -1]).numpy()
    assert np.allclose(det._score_windows(W), expected, rtol=1e-9, atol=1e-9)


def test_hmm_log_space_forward_matches_the_scaled_one(fitted):
    det = fitted["hmm"]
    W = np.random.default_rng(0).normal(size=(5, det.window, len(det.columns_)))
    for w, s in zip(W, det._score_windows(W)):
        assert np.isclose(-det._log_forward(det._emission(w)) / len(w), s, rtol=1e-10)


@pytest.mark.parametrize("name", NAMES)
def test_pickle_round_trip_keeps_scores_and_monitor(name, fitted):
    det = fitted[name]
    restored = pickle.loads(pickle.dumps(det))
    s = synthetic_sequences(1, seed=3, anomaly=True)[0]
    assert np.array_equal(restored.score(s), det.score(s))
    mon = restored.monitor()
    assert np.array_equal([mon.update(t, x) for t, x in zip(s.t, s.values)], det.alarm(s))


def test_monitor_refuses_bad_samples(fitted):
    mon = fitted["hmm"].monitor()
    x = np.zeros(13)
    x[6] = 1.0  # the identity quaternion (an all-zero one is refused)
    mon.update(0.0, x)
    with pytest.raises(InvalidInput, match="expected 13 values"):
        mon.update(0.001, x[:12])
    with pytest.raises(InvalidInput, match="must increase"):
        mon.update(0.0, x)


@pytest.mark.parametrize("cls, param, value", [
    (SVMDetector, "C", 0.0), (SVMDetector, "gamma", "wide"), (SVMDetector, "class_weight", "equal"),
    (SVMDetector, "period", -0.05), (SVMDetector, "window", 1), (OCSVMDetector, "nu", 1.5),
    (OCSVMDetector, "quantile", 0.2), (OCSVMDetector, "margin", -1.0), (HMMDetector, "covariance_type", "tied"),
    (HMMDetector, "n_components", 0), (HMMDetector, "persistence", 0), (LSTMVAEDetector, "hidden", 0),
    (LSTMVAEDetector, "learning_rate", 0.0), (LSTMVAEDetector, "seed", -1), (OmniAnomalyDetector, "flows", -1),
    (OmniAnomalyDetector, "epochs", 2.5),
])
def test_invalid_parameters_are_refused(cls, param, value):
    with pytest.raises(ConfigError, match=f"{param}={value!r} is invalid; allowed: "):
        cls(**{param: value}).fit(synthetic_sequences(2, seed=1))


def test_training_needs_a_complete_window():
    with pytest.raises(ConfigError, match="no complete window"):
        OCSVMDetector(window=100).fit(synthetic_sequences(2, seed=1))


def test_ocsvm_threshold_comes_from_held_out_nominal_trials():
    nominal = synthetic_sequences(8, seed=1)
    det = OCSVMDetector().fit(nominal)
    # below the bound rho of the score (a window far from every support vector): reachable
    assert det.threshold_ < det.ocsvm_.offset_[0]
    pick = set(np.random.default_rng(0).permutation(8)[:2].tolist())
    held = [s for i, s in enumerate(nominal) if i in pick]
    rest = OCSVMDetector(holdout=0.0).fit([s for i, s in enumerate(nominal) if i not in pick])
    s = synthetic_sequences(1, seed=3, anomaly=True)[0]
    assert np.array_equal(det.score(s), rest.score(s))  # the held-out trials do not fit
    assert det.threshold_ == pytest.approx(max(rest.score(h)[:, 0].max() for h in held))
    with pytest.raises(ConfigError, match="holdout=0.25 needs at least 2 successful training trials"):
        OCSVMDetector().fit(nominal[:1])
