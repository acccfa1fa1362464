"""The kitting comparison's AE, LSTM-ED and sLSTM detectors: conformance, separation of
nominal from anomalous synthetic sequences, repeatability, the numpy scoring against the
torch model, and the shared Gaussian error model (small models, default epochs)."""
import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal
from sklearn.metrics import roc_auc_score

from framework.errors import ConfigError
from framework.interfaces import FeatureSeq
from framework.testing import parametrize_with_checks, synthetic_sequences
from plugins.detectors.ae import AEDetector
from plugins.detectors.gaussian_error import fit_gaussian, gaussian_nll
from plugins.detectors.lstm_ed import LSTMEDDetector
from plugins.detectors.slstm import SLSTMDetector

torch.set_num_threads(1)

DETECTORS = {"ae": AEDetector, "lstm_ed": LSTMEDDetector, "slstm": SLSTMDetector}


@parametrize_with_checks([cls(epochs=5) for cls in DETECTORS.values()])
def test_conformance(check):
    check()


# -- separation on synthetic multimodal sequences ----------------------------------------
COLUMNS = ("fx", "fy", "fz", "vx", "vy", "vz")
RATE = 100.0  # Hz


def _movements(n, seed, anomaly=None):
    """Toy pick movements of 3 s ± 10 % at 100 Hz: a force (N) and a velocity (m/s)
    profile per axis with random amplitude and noise. ``anomaly``: "bump" adds a 0.3 s
    force bump of 2.5 N on one axis (a collision), "freeze" holds every column's mean at its
    value for 0.5 s (a stall: values within the nominal range, only their course is wrong);
    onset uniform in [1, 2] s."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        dur = 3.0 * rng.uniform(0.9, 1.1)
        t = np.arange(0.0, dur, 1.0 / RATE)
        ph = t / dur
        amp = rng.uniform(0.9, 1.1, 6)
        mean = np.column_stack([5 * np.sin(np.pi * ph), 2 * np.sin(2 * np.pi * ph), -3 * ph,
                                0.2 * np.sin(2 * np.pi * ph), 0.1 * np.cos(2 * np.pi * ph), -0.05 * np.sin(np.pi * ph)])
        mean = mean * amp
        onset = None
        if anomaly:
            onset = float(rng.uniform(1.0, 2.0))
            if anomaly == "bump":
                ax = int(rng.integers(0, 3))
                mean[:, ax] += 2.5 * np.sin(np.pi * np.clip((t - onset) / 0.3, 0, 1))
            else:
                k = int(np.searchsorted(t, onset))
                stop = (t >= onset) & (t < onset + 0.5)
                mean[stop] = mean[k]
        noise = np.array([0.1, 0.1, 0.1, 0.005, 0.005, 0.005])
        values = mean + rng.normal(0, 1, mean.shape) * noise
        out.append(FeatureSeq(t, values, COLUMNS, label=anomaly or "success", onset=onset))
    return out


#: s after the onset during which a window holds part of the anomaly: its duration + 0.5 s
SPAN = {"bump": 0.3 + 0.5, "freeze": 0.5 + 0.5}


def _auc(det, nominal, anomalous, span):
    """AUC of the per-sample scores: samples of anomalous sequences in [onset, onset + span]
    against every sample of the nominal ones after the first complete window."""
    first = det.window * det.period
    neg = np.concatenate([det.score(s)[s.t >= first, 0] for s in nominal])
    pos = np.concatenate([det.score(s)[(s.t >= s.onset) & (s.t <= s.onset + span), 0] for s in anomalous])
    y = np.r_[np.zeros(len(neg)), np.ones(len(pos))]
    return roc_auc_score(y, np.r_[neg, pos])


@pytest.fixture(scope="module")
def movement_fits():
    train = _movements(12, seed=1)
    return {name: cls().fit(train) for name, cls in DETECTORS.items()}


@pytest.mark.parametrize("kind", ["bump", "freeze"])
@pytest.mark.parametrize("name", list(DETECTORS))
def test_anomalous_samples_score_above_nominal_ones(name, kind, movement_fits):
    det = movement_fits[name]
    auc = _auc(det, _movements(4, seed=2), _movements(6, seed=3, anomaly=kind), SPAN[kind])
    assert auc > 0.75, f"{name} on {kind}: AUC {auc:.3f}"


# -- repeatability ------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(DETECTORS))
def test_the_same_seed_gives_the_same_scores_and_another_seed_others(name):
    train = synthetic_sequences(6, seed=1)
    s = synthetic_sequences(1, seed=3, anomaly=True)[0]
    small = dict(epochs=2)
    torch.manual_seed(7)
    before = torch.rand(3)
    torch.manual_seed(7)
    a = DETECTORS[name](**small).fit(train).score(s)
    assert torch.equal(torch.rand(3), before), "fitting must leave the global torch random state alone"
    b = DETECTORS[name](**small).fit(train).score(s)
    c = DETECTORS[name](seed=1, **small).fit(train).score(s)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


# -- numpy scoring against the torch model -------------------------------------------------
@pytest.fixture(scope="module")
def small_fits():
    train = synthetic_sequences(6, seed=1)
    return {name: cls(epochs=3).fit(train) for name, cls in DETECTORS.items()}


def _random_windows(det, n=6):
    return np.random.default_rng(0).normal(size=(n, det.window, len(det.columns_)))


def test_ae_numpy_score_is_the_torch_reconstruction_error(small_fits):
    det = small_fits["ae"]
    W = _random_windows(det)
    with torch.no_grad():
        rec = det.torch_module()(torch.as_tensor(W)).numpy()
    assert np.allclose(det._score_windows(W), ((rec - W) ** 2).mean(axis=(1, 2)), rtol=1e-10, atol=1e-12)


def test_lstm_ed_numpy_reconstruction_is_the_torch_one(small_fits):
    det = small_fits["lstm_ed"]
    W = _random_windows(det)
    net = det.torch_module()
    with torch.no_grad():
        free = net(torch.as_tensor(W)).numpy()
        forced = net(torch.as_tensor(W), teacher=True).numpy()
    ours = np.array([det.reconstruct(det.fused_, x) for x in W])
    assert np.allclose(ours, free, rtol=1e-10, atol=1e-12)
    # the last sample comes straight from the encoder: the same in both modes; the others differ
    assert np.allclose(forced[:, -1], free[:, -1], atol=1e-12) and not np.allclose(forced[:, :-1], free[:, :-1])
    E = np.abs(W - free)
    expected = [np.mean(gaussian_nll(det.error_model_, e)) for e in E]
    assert np.allclose(det._score_windows(W), expected, rtol=1e-10)


def test_slstm_numpy_prediction_is_the_torch_one(small_fits):
    det = small_fits["slstm"]
    W = _random_windows(det)
    with torch.no_grad():
        pred = det.torch_module()(torch.as_tensor(W)).numpy()
    ours = np.array([det.predict(det.fused_, x) for x in W])
    assert pred.shape == (len(W), det.horizon, W.shape[2]) and np.allclose(ours, pred, rtol=1e-10, atol=1e-12)
    # the prediction reads only the samples before the horizon
    W2 = W.copy()
    W2[:, -det.horizon:] += 5.0
    assert np.array_equal(np.array([det.predict(det.fused_, x) for x in W2]), ours)
    E = (W[:, -det.horizon:] - pred).reshape(len(W), -1)
    assert np.allclose(det._score_windows(W), gaussian_nll(det.error_model_, E), rtol=1e-10)


# -- the Gaussian error model ---------------------------------------------------------------
def test_gaussian_nll_is_the_negative_log_density_with_the_ridge():
    rng = np.random.default_rng(0)
    E = rng.normal(size=(200, 3)) @ np.array([[1.0, 0.5, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, 1e-4]])
    model = fit_gaussian(E, ridge=1e-3)
    cov = np.cov(E.T, bias=True) + 1e-3 * np.eye(3)
    x = rng.normal(size=(5, 3))
    assert np.allclose(gaussian_nll(model, x), -multivariate_normal(E.mean(0), cov).logpdf(x), rtol=1e-10)


def test_the_error_model_is_fitted_on_the_set_aside_trials():
    train = synthetic_sequences(8, seed=1)
    det = SLSTMDetector(epochs=2, error_holdout=0.25).fit(train)
    seqs = [(s.values[::5] - det.mean_) / det.scale_ for s in train]  # 100 Hz samples on the 50 ms grid
    fit_on, held = det._split_error_trials(seqs)
    assert len(held) == 2 and len(fit_on) == 6
    E = np.concatenate([det._errors(det.fused_, x) for z in held for x in det._windows(z)])
    ref = fit_gaussian(E, det.ridge)
    assert np.allclose(ref["mean"], det.error_model_["mean"]) and np.isclose(ref["const"], det.error_model_["const"])
    # with no set-aside trial the network trains on all of them: another model
    assert not np.allclose(SLSTMDetector(epochs=2, error_holdout=0.0).fit(train).error_model_["mean"], ref["mean"])


# -- bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize("cls, params, match", [
    (SLSTMDetector, {"horizon": 10}, "horizon=10 must be less than window=10"),
    (SLSTMDetector, {"horizon": 0}, "horizon=0 is invalid; allowed: "),
    (LSTMEDDetector, {"ridge": 0.0}, "ridge=0.0 is invalid; allowed: "),
    (LSTMEDDetector, {"error_holdout": 0.8}, "error_holdout=0.8 is invalid; allowed: "),
    (AEDetector, {"latent": 0}, "latent=0 is invalid; allowed: "),
    (AEDetector, {"window": 1}, "window=1 is invalid; allowed: "),
])
def test_invalid_parameters_are_refused(cls, params, match):
    with pytest.raises(ConfigError, match=match):
        cls(**params).fit(synthetic_sequences(2, seed=1))


def test_the_error_model_needs_a_trial_to_set_aside():
    with pytest.raises(ConfigError, match="error_holdout=0.25 needs at least 2 successful training trials"):
        LSTMEDDetector(epochs=1).fit(synthetic_sequences(1, seed=1))
    LSTMEDDetector(epochs=1, error_holdout=0.0).fit(synthetic_sequences(1, seed=1))
