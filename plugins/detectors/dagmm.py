"""Deep Autoencoding Gaussian Mixture Model (DAGMM; Zong et al., ICLR 2018), trained on
nominal trials, and the estimation network, Gaussian mixture and sample energy that
LSTM-DAGMM (plugins/detectors/lstm_dagmm.py) reuses.

Follows the paper: a compression network, here a fully connected autoencoder on the
flattened standardised window x (window · f values), gives a low-dimensional latent z_c
and the reconstruction x'; z = [z_c, relative Euclidean distance ‖x − x'‖ / ‖x‖, cosine
similarity x·x' / (‖x‖ ‖x'‖)]. The estimation network (a tanh hidden layer, dropout while
training, a softmax over K components) gives the memberships γ of z; from a batch's γ and
z, the mixture parameters are φ_k = mean γ_k, µ_k = Σ γ_k z / Σ γ_k and
Σ_k = Σ γ_k (z − µ_k)(z − µ_k)ᵀ / Σ γ_k; the sample energy is
E(z) = −log Σ_k φ_k N(z; µ_k, Σ_k). Both networks train end to end with Adam on
loss = mean ‖x − x'‖² + λ1 · mean E(z) + λ2 · Σ_k Σ_j 1 / Σ_k,jj (the paper's λ1 = 0.1,
λ2 = 0.005). After training, φ, µ and Σ are computed once over all nominal training
windows; the anomaly score of a window is its sample energy under that mixture, with a
threshold fitted on nominal data (quantile of the training energies + margin · their std).

Numerics: E is computed with a log-sum-exp over the components and a Cholesky factor of
Σ_k + ridge · I (the ridge keeps a component whose z collapse onto a subspace
factorisable; the paper relies on the λ2 penalty alone); the mixture part of the training
loss runs in float64.

Simplified / sizes: the paper's compression networks are deeper (e.g. 120-60-30-10-1 with
tanh on KDDCUP99) and train 200 epochs at a learning rate of 1e-4 with batches of 1024;
the defaults here (one tanh layer of ``hidden`` units each side, a ``latent`` of 2, K = 4,
an estimation layer of 10 units with dropout 0.5 as in the paper's KDDCUP99 setting, 30
epochs at 1e-3, batches of 64) suit the few hundred windows of a kitting data set.
Windows of 10 samples at 50 ms, as for the other window baselines. Units: the inputs are
standardised (dimensionless); the energy is a negative log density of z (nats).

Training runs in torch on one CPU thread (seeded, repeatable); scoring runs the trained
weights (float64) through compiled kernels over a batch of windows
(plugins/detectors/window_kernels.py: z, then the sample energy), each window by the same
per-window function, so a window scores the same alone (the monitor) or in a batch.
"""
from __future__ import annotations

import numpy as np

from framework.errors import ConfigError
from framework.params import in_range, integer_at_least, non_negative, positive
from plugins.detectors import window_kernels
from plugins.detectors.lstm_vae import LOG_2PI, TORCH_RULES, TorchWindowDetector
from plugins.detectors.windows import THRESHOLD_RULES, WINDOW_RULES

EPS = 1e-8  # added to the norms in the reconstruction features and to the memberships' sums

#: the parameters of the estimation network and the mixture, shared by dagmm and lstm_dagmm
GMM_RULES = {"components": integer_at_least(1), "est_hidden": integer_at_least(1), "dropout": in_range(0.0, 0.9),
             "lambda_energy": non_negative, "lambda_cov": non_negative, "ridge": positive}


# -- shared by both detectors (torch tensors or numpy arrays alike where noted) ------------
def reconstruction_features(x, x_hat):
    """(…, 2): relative Euclidean distance ‖x − x'‖ / ‖x‖ and cosine similarity
    x·x' / (‖x‖ ‖x'‖) over the last axis; torch tensors or numpy arrays."""
    nx = ((x * x).sum(-1) + EPS) ** 0.5
    nr = ((x_hat * x_hat).sum(-1) + EPS) ** 0.5
    d = x - x_hat
    rel = ((d * d).sum(-1) + EPS) ** 0.5 / nx
    cos = (x * x_hat).sum(-1) / (nx * nr)
    if hasattr(x, "detach"):
        import torch
        return torch.stack([rel, cos], -1)
    return np.stack([rel, cos], -1)


def mixture_parameters(gamma, z):
    """(φ (K,), µ (K, d), Σ (K, d, d)) of a Gaussian mixture from memberships γ (N, K) and
    points z (N, d), the paper's estimates; torch tensors or numpy arrays."""
    lib = _lib(z)
    n_k = gamma.sum(0) + EPS
    phi = n_k / gamma.shape[0]
    mu = lib.einsum("nk,nd->kd", gamma, z) / n_k[:, None]
    diff = z[:, None, :] - mu[None]  # (N, K, d)
    sigma = lib.einsum("nk,nki,nkj->kij", gamma, diff, diff) / n_k[:, None, None]
    return phi, mu, sigma


def _lib(a):
    if hasattr(a, "detach"):
        import torch
        return torch
    return np


def sample_energy_torch(z, phi, mu, sigma, ridge: float):
    """(E (N,), Σ_k Σ_j 1 / Σ_k,jj): the sample energy −log Σ_k φ_k N(z; µ_k, Σ_k + ridge·I)
    by log-sum-exp over a Cholesky factor, and the paper's penalty on small variances
    (of the ridged Σ), for torch tensors."""
    import torch
    d = z.shape[-1]
    cov = sigma + ridge * torch.eye(d, dtype=sigma.dtype)
    L, info = torch.linalg.cholesky_ex(cov)
    if bool((info != 0).any()) or not bool(torch.isfinite(cov).all()):
        raise ConfigError(f"DAGMM: a mixture covariance of a training batch is not positive definite with "
                          f"ridge={ridge} (training diverged or z collapsed); use a larger ridge or a lower "
                          "learning_rate")
    diff = (z[:, None, :] - mu[None]).unsqueeze(-1)  # (N, K, d, 1)
    y = torch.linalg.solve_triangular(L.unsqueeze(0).expand(len(z), -1, -1, -1), diff, upper=False).squeeze(-1)
    log_det = 2.0 * torch.log(torch.diagonal(L, dim1=-2, dim2=-1)).sum(-1)
    log_n = -0.5 * ((y ** 2).sum(-1) + log_det + d * LOG_2PI)
    energy = -torch.logsumexp(torch.log(phi) + log_n, dim=-1)
    penalty = (1.0 / torch.diagonal(cov, dim1=-2, dim2=-1)).sum()
    return energy, penalty


def estimation_module(n_in: int, hidden: int, components: int, dropout: float):
    """The estimation network (torch): tanh layer, dropout (training only), softmax over
    K components. ``forward(z, gen)`` gives γ; dropout is drawn from ``gen`` when given."""
    import torch
    from torch import nn

    class Estimation(nn.Module):
        def __init__(self):
            super().__init__()
            self.hidden = nn.Linear(n_in, hidden)
            self.out = nn.Linear(hidden, components)

        def forward(self, z, gen=None):
            h = torch.tanh(self.hidden(z))
            if gen is not None and dropout > 0:
                keep = (torch.rand(h.shape, generator=gen) >= dropout).to(h.dtype)
                h = h * keep / (1.0 - dropout)
            return torch.softmax(self.out(h), dim=-1)

    return Estimation()


def dagmm_loss(x, x_hat, z, gamma, lambda_energy: float, lambda_cov: float, ridge: float):
    """The paper's objective for a batch (torch): mean squared reconstruction error (summed
    over the window's values) + λ1 · mean energy + λ2 · inverse-variance penalty, with the
    mixture estimated from this batch's memberships (float64)."""
    rec = ((x - x_hat) ** 2).sum(-1).mean()
    z, gamma = z.double(), gamma.double()
    phi, mu, sigma = mixture_parameters(gamma, z)
    energy, penalty = sample_energy_torch(z, phi, mu, sigma, ridge)
    return rec + lambda_energy * energy.mean() + lambda_cov * penalty


def estimation_numpy(w: dict, z: np.ndarray, prefix: str = "est") -> np.ndarray:
    """Memberships γ (N, K) of z (N, d) from the trained estimation network's weights
    (no dropout)."""
    h = np.tanh(z @ w[f"{prefix}.hidden.weight"].T + w[f"{prefix}.hidden.bias"])
    a = h @ w[f"{prefix}.out.weight"].T + w[f"{prefix}.out.bias"]
    a = np.exp(a - a.max(-1, keepdims=True))
    return a / a.sum(-1, keepdims=True)


def fit_mixture(gamma: np.ndarray, z: np.ndarray, ridge: float) -> dict:
    """The mixture of the memberships γ (N, K) of points z (N, d) in the form
    ``sample_energy`` evaluates: log φ, µ, the inverse Cholesky factors of Σ_k + ridge·I
    and the log normalisers −(d log 2π + log det)/2."""
    phi, mu, sigma = mixture_parameters(np.asarray(gamma, float), np.asarray(z, float))
    d = mu.shape[1]
    cov = sigma + ridge * np.eye(d)
    try:
        L = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise ConfigError(f"DAGMM: a mixture covariance is not positive definite even with ridge={ridge}; "
                          "use a larger ridge") from None
    L_inv = np.linalg.inv(L)
    log_det = 2.0 * np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(-1)
    return {"log_phi": np.log(phi), "mu": mu, "L_inv": L_inv, "log_norm": -0.5 * (d * LOG_2PI + log_det),
            "phi": phi, "sigma": sigma, "ridge": float(ridge)}


def sample_energy(mix: dict, z: np.ndarray) -> np.ndarray:
    """E(z) = −log Σ_k φ_k N(z; µ_k, Σ_k + ridge·I) of points z (…, d) under the mixture
    ``fit_mixture`` gave, by log-sum-exp over the components."""
    diff = np.asarray(z, float)[..., None, :] - mix["mu"]  # (…, K, d)
    y = np.einsum("kij,...kj->...ki", mix["L_inv"], diff)
    a = mix["log_phi"] + mix["log_norm"] - 0.5 * (y * y).sum(-1)  # (…, K)
    m = a.max(-1)
    return -(m + np.log(np.exp(a - m[..., None]).sum(-1)))


# -- the detector base and DAGMM ----------------------------------------------------------
class DAGMMBase(TorchWindowDetector):
    """Shared by dagmm and lstm_dagmm: after training, the mixture over every nominal
    training window's z (``mixture_``), and the score = sample energy of z. A subclass
    gives ``_module`` (a torch module with ``loss(x, gen)`` and ``forward(x) -> (x', z)``),
    ``_fuse`` and ``_z_batch(fused, W) -> Z`` (M, d) of standardised windows W (M, T, f)
    (a compiled kernel of window_kernels.py)."""

    _batch_invariant = True  # compiled per-window arithmetic, whatever the batch (window_kernels.py)

    @staticmethod
    def _z_batch(fused: dict, W: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    @classmethod
    def _z(cls, fused: dict, x: np.ndarray) -> np.ndarray:
        """z (d,) of one standardised window x (T, f)."""
        return cls._z_batch(fused, np.asarray(x, float)[None])[0]

    def _fit_windows(self, W, y, seqs):
        super()._fit_windows(W, y, seqs)
        Z = self._z_batch(self.fused_, W)
        if not np.isfinite(Z).all():
            raise ConfigError(f"{self._name()}: training diverged (non-finite latent); lower learning_rate")
        self.mixture_ = fit_mixture(estimation_numpy(self.weights_, Z), Z, self.ridge)

    def _score_windows(self, W):
        return window_kernels.mixture_energies(self.mixture_, self._z_batch(self.fused_, W))

    def z_of(self, W: np.ndarray) -> np.ndarray:
        """z = [z_c, relative distance, cosine similarity] (M, d) of standardised windows W."""
        return self._z_batch(self.fused_, W)


def _dagmm_module(n_in: int, hidden: int, latent: int, est_hidden: int, components: int, dropout: float,
                  lambda_energy: float, lambda_cov: float, ridge: float):
    import torch
    from torch import nn

    class DAGMM(nn.Module):
        def __init__(self):
            super().__init__()
            self.enc = nn.Sequential(nn.Linear(n_in, hidden), nn.Tanh(), nn.Linear(hidden, latent))
            self.dec = nn.Sequential(nn.Linear(latent, hidden), nn.Tanh(), nn.Linear(hidden, n_in))
            self.est = estimation_module(latent + 2, est_hidden, components, dropout)

        def forward(self, x):
            """(x' (B, T·f), z (B, latent + 2)) of windows x (B, T, f)."""
            flat = x.reshape(len(x), -1)
            z_c = self.enc(flat)
            rec = self.dec(z_c)
            return rec, torch.cat([z_c, reconstruction_features(flat, rec)], -1)

        def loss(self, x, gen):
            rec, z = self(x)
            return dagmm_loss(x.reshape(len(x), -1), rec, z, self.est(z, gen), lambda_energy, lambda_cov, ridge)

    return DAGMM()


class DAGMMDetector(DAGMMBase):
    """DAGMM (Zong et al. 2018) on 50 ms windows; score = sample energy of the window.

    Parameters: ``period`` s between grid samples; ``window`` grid samples per window;
    ``hidden`` tanh units of the autoencoder's hidden layer (each side); ``latent``
    dimension of z_c; ``components`` K of the mixture; ``est_hidden`` units and ``dropout``
    of the estimation network; ``lambda_energy`` (λ1) and ``lambda_cov`` (λ2) of the loss;
    ``ridge`` added to the mixture's covariances; ``epochs``, ``batch_size`` (windows) and
    ``learning_rate`` of Adam; ``quantile`` and ``margin`` set the threshold (quantile of
    the training energies + margin · their std); ``persistence`` samples above it in a
    row; ``seed`` of initialisation, batches and dropout.
    """

    param_rules = {**WINDOW_RULES, **THRESHOLD_RULES, **TORCH_RULES, **GMM_RULES}

    def __init__(self, period: float = 0.05, window: int = 10, hidden: int = 32, latent: int = 2,
                 components: int = 4, est_hidden: int = 10, dropout: float = 0.5, lambda_energy: float = 0.1,
                 lambda_cov: float = 0.005, ridge: float = 1e-6, epochs: int = 30, batch_size: int = 64,
                 learning_rate: float = 1e-3, quantile: float = 1.0, margin: float = 2.0, persistence: int = 1,
                 seed: int = 0):
        self._store_params(locals())

    def _module(self, n_features: int):
        return _dagmm_module(self.window * n_features, self.hidden, self.latent, self.est_hidden, self.components,
                             self.dropout, self.lambda_energy, self.lambda_cov, self.ridge)

    def _fuse(self, weights: dict) -> dict:
        return {
            "W1": weights["enc.0.weight"].T.copy(), "b1": weights["enc.0.bias"],
            "W2": weights["enc.2.weight"].T.copy(), "b2": weights["enc.2.bias"],
            "W3": weights["dec.0.weight"].T.copy(), "b3": weights["dec.0.bias"],
            "W4": weights["dec.2.weight"].T.copy(), "b4": weights["dec.2.bias"],
        }

    @staticmethod
    def _z_batch(fused: dict, W: np.ndarray) -> np.ndarray:
        return window_kernels.dagmm_z(fused, W)

