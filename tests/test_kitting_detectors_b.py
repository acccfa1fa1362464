"""dagmm and lstm_dagmm (kitting comparison): conformance, separation of nominal and
anomalous synthetic sequences, repeatability, the numpy scoring against the torch model,
and the sample energy against scipy's mixture density (small models, few epochs)."""
import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal
from sklearn.metrics import roc_auc_score

from framework.errors import ConfigError
from framework.testing import check_detector, synthetic_sequences
from plugins.detectors.dagmm import (DAGMMDetector, fit_mixture, mixture_parameters, sample_energy,
                                     sample_energy_torch)
from plugins.detectors.lstm_dagmm import LSTMDAGMMDetector

torch.set_num_threads(1)

SMALL = {
    "dagmm": lambda **kw: DAGMMDetector(hidden=16, epochs=6, **kw),
    "lstm_dagmm": lambda **kw: LSTMDAGMMDetector(hidden=8, epochs=6, **kw),
}
NAMES = list(SMALL)


@pytest.fixture(scope="module")
def fitted():
    train = synthetic_sequences(12, seed=1)
    return {name: SMALL[name]().fit(train) for name in NAMES}


@pytest.mark.parametrize("name", NAMES)
def test_conformance(name):
    check_detector(SMALL[name]())


@pytest.mark.parametrize("name", NAMES)
def test_energy_separates_anomalous_from_nominal_sequences(name, fitted):
    """Samples from 0.5 s after the force step of anomalous sequences against the samples
    of unseen nominal ones (after the first window): ROC AUC well above chance."""
    det = fitted[name]
    nominal = synthetic_sequences(6, seed=2)
    anomalous = synthetic_sequences(6, seed=3, anomaly=True)
    s_nom = np.concatenate([det.score(s)[:, 0][s.t > 0.5] for s in nominal])
    s_an = np.concatenate([det.score(s)[:, 0][s.t >= s.onset + 0.5] for s in anomalous])
    auc = roc_auc_score(np.r_[np.zeros(len(s_nom)), np.ones(len(s_an))], np.r_[s_nom, s_an])
    assert auc > 0.85, f"{name}: AUC {auc:.3f}"
    assert np.isfinite(s_nom).all() and np.isfinite(s_an).all()


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_scores_other_seed_other_scores(name, fitted):
    train = synthetic_sequences(12, seed=1)
    s = synthetic_sequences(1, seed=3, anomaly=True)[0]
    torch.manual_seed(7)
    before = torch.rand(2)
    again = SMALL[name]().fit(train)
    other = SMALL[name](seed=1).fit(train)
    torch.manual_seed(7)
    assert torch.equal(torch.rand(2), before)  # the global torch random state is untouched
    assert np.array_equal(again.score(s), fitted[name].score(s))
    assert again.threshold_ == fitted[name].threshold_
    assert not np.array_equal(other.score(s), fitted[name].score(s))


@pytest.mark.parametrize("name", NAMES)
def test_numpy_z_and_energy_match_the_torch_model(name, fitted):
    det = fitted[name]
    W = np.random.default_rng(0).normal(size=(6, det.window, len(det.columns_)))
    net = det.torch_module()
    with torch.no_grad():
        _, z = net(torch.as_tensor(W))
    assert np.allclose(det.z_of(W), z.numpy(), rtol=1e-9, atol=1e-10)
    mix = det.mixture_
    with torch.no_grad():
        e, _ = sample_energy_torch(z, *(torch.as_tensor(mix[k]) for k in ("phi", "mu", "sigma")), mix["ridge"])
    assert np.allclose(det._score_windows(W), e.numpy(), rtol=1e-9, atol=1e-9)


def test_mixture_fitted_after_training_comes_from_all_training_windows(fitted):
    det = fitted["dagmm"]
    assert det.mixture_["phi"].sum() == pytest.approx(1.0)
    # the threshold is the maximum training energy + 2 std: no training window exceeds it
    train = synthetic_sequences(12, seed=1)
    assert max(det.score(s)[:, 0].max() for s in train) <= det.threshold_


def test_sample_energy_matches_scipy_mixture_density():
    rng = np.random.default_rng(5)
    z = rng.normal(size=(40, 3)) @ np.diag([1.0, 0.3, 2.0]) + 0.5
    gamma = rng.dirichlet(np.ones(2), size=40)
    ridge = 1e-3
    mix = fit_mixture(gamma, z, ridge)
    phi = gamma.mean(0)
    mu = (gamma.T @ z) / gamma.sum(0)[:, None]
    points = np.vstack([z[:5], rng.normal(size=(3, 3)) * 4])
    density = sum(phi[k] * multivariate_normal(mu[k], np.cov(z.T, aweights=gamma[:, k], bias=True)
                                               + ridge * np.eye(3)).pdf(points) for k in range(2))
    assert np.allclose(sample_energy(mix, points), -np.log(density), rtol=1e-9)
    # the same energy from the torch path of the training loss
    phi_t, mu_t, sig_t = mixture_parameters(torch.as_tensor(gamma), torch.as_tensor(z))
    e, penalty = sample_energy_torch(torch.as_tensor(points), phi_t, mu_t, sig_t, ridge)
    assert np.allclose(e.numpy(), -np.log(density), rtol=1e-9)
    assert penalty.item() == pytest.approx(sum((1.0 / np.diag(mix["sigma"][k] + ridge * np.eye(3))).sum()
                                               for k in range(2)))


def test_energy_far_in_the_tail_stays_finite():
    """Log-sum-exp: a point where every component's density underflows still has a finite
    energy (a direct evaluation gives log 0)."""
    rng = np.random.default_rng(0)
    z = rng.normal(size=(50, 2)) * 0.01
    mix = fit_mixture(rng.dirichlet(np.ones(3), size=50), z, 1e-6)
    e = sample_energy(mix, np.array([[50.0, -50.0]]))
    assert np.isfinite(e).all() and e[0] > 1e6


@pytest.mark.parametrize("cls, param, value", [
    (DAGMMDetector, "components", 0), (DAGMMDetector, "dropout", 1.0), (DAGMMDetector, "lambda_energy", -0.1),
    (DAGMMDetector, "ridge", 0.0), (LSTMDAGMMDetector, "hidden", 0), (LSTMDAGMMDetector, "lambda_cov", -1.0),
    (LSTMDAGMMDetector, "est_hidden", 2.5),
])
def test_invalid_parameters_are_refused(cls, param, value):
    with pytest.raises(ConfigError, match=f"{param}={value!r} is invalid; allowed: "):
        cls(**{param: value}).fit(synthetic_sequences(2, seed=1))


def test_a_singular_batch_covariance_is_reported():
    z = torch.zeros(5, 2, dtype=torch.float64)
    phi, mu, sigma = mixture_parameters(torch.full((5, 1), 1.0, dtype=torch.float64), z)
    with pytest.raises(ConfigError, match="not positive definite with ridge=-1.0"):
        sample_energy_torch(z, phi, mu, sigma, -1.0)
