"""LSTM variational autoencoder baseline (Park, Hoshi and Kemp, RA-L 2018), trained on
nominal trials.

Follows the paper: an LSTM encoder reads the window of multimodal samples and gives, per
time step, the posterior N(µ_z, σ_z²) of a latent z_t; an LSTM decoder maps the latent
sequence to a per-step Gaussian N(µ_x, σ_x²) over the input (diagonal covariance); training
maximises the ELBO (reconstruction log-likelihood − KL to N(0, I)) with Adam; the anomaly
score is the negative log-likelihood of the current (last) sample of the window under its
reconstruction, with a threshold fitted on nominal data.
Simplified: the prior is N(0, I) (the paper's progress-based prior is not used), the
threshold is constant (quantile of the training scores + margin · their std) instead of the
paper's state-based threshold regressed from the latent by SVR, no input denoising noise,
and the score uses the posterior mean of z instead of samples.

Training runs in torch on one CPU thread (seeded, repeatable); scoring runs the trained
weights (numpy arrays, float64) through a compiled kernel over a batch of windows
(plugins/detectors/window_kernels.py), so a fitted detector pickles without torch, the
monitor needs no torch call per window, and a window's score is the same bit for bit
alone (the monitor) or in a batch (``score``, the fit's threshold).
"""
from __future__ import annotations

import math
from contextlib import contextmanager

import numpy as np

from framework.params import integer_at_least, positive
from plugins.detectors import window_kernels
from plugins.detectors.windows import THRESHOLD_RULES, WINDOW_RULES, WindowDetector

LOG_2PI = math.log(2 * math.pi)
LOGVAR_MIN, LOGVAR_MAX = -12.0, 8.0  # bounds of the decoder's log-variance (standardised units)

TORCH_RULES = {"hidden": integer_at_least(1), "latent": integer_at_least(1), "epochs": integer_at_least(1),
               "batch_size": integer_at_least(1), "learning_rate": positive, "seed": integer_at_least(0)}


# -- training (torch) ---------------------------------------------------------------------
@contextmanager
def one_thread():
    """Train on one torch thread: results then do not depend on the machine's core count
    (public: the torch-trained plugins share it)."""
    import torch
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(n)


def train_torch(build, W: np.ndarray, epochs: int, batch_size: int, learning_rate: float, seed: int) -> dict:
    """Fit the module ``build()`` by minimising ``module.loss(x, generator)`` over
    mini-batches of the windows W with Adam; returns its weights as float64 arrays.
    The global torch random state is left as it was."""
    import torch

    with torch.random.fork_rng(devices=[]), one_thread():
        torch.manual_seed(seed)
        net = build()
        gen = torch.Generator().manual_seed(seed)
        X = torch.as_tensor(W, dtype=torch.float32)
        opt = torch.optim.Adam(net.parameters(), lr=learning_rate)
        for _ in range(epochs):
            order = torch.randperm(len(X), generator=gen)
            for start in range(0, len(X), batch_size):
                loss = net.loss(X[order[start:start + batch_size]], gen)
                opt.zero_grad()
                loss.backward()
                # an occasional huge reconstruction error early on must not blow up the weights
                torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
                opt.step()
    return {k: v.detach().double().numpy().copy() for k, v in net.state_dict().items()}


def gaussian_log_pdf(x, mu, logvar):
    """Σ over the last axis of log N(x | µ, exp(logvar)), for torch tensors or numpy arrays."""
    var = logvar.exp() if hasattr(logvar, "exp") else np.exp(logvar)
    return -0.5 * ((x - mu) ** 2 / var + logvar + LOG_2PI).sum(-1)


class TorchWindowDetector(WindowDetector):
    """Shared by the torch baselines: training through ``_module()``, weights in
    ``weights_`` (numpy), their scoring form ``fused_`` (from ``_fuse``: plain arrays), and
    ``torch_module()`` to rebuild the trained torch module. A subclass scores either a
    window at a time in numpy (``_score_fused``; omnianomaly) or overrides
    ``_score_windows`` with a compiled batch kernel of window_kernels.py and declares
    ``_batch_invariant`` (the kitting comparison's detectors and lstm_vae)."""

    def _module(self, n_features: int):
        raise NotImplementedError

    def _fuse(self, weights: dict) -> dict:
        """The trained weights rearranged for scoring (``_score_fused`` or the kernel)."""
        raise NotImplementedError

    @staticmethod
    def _score_fused(fused: dict, x: np.ndarray) -> float:
        """The score of one standardised window x (T, f)."""
        raise NotImplementedError

    def _fit_windows(self, W, y, seqs):
        f = W.shape[2]
        self.weights_ = train_torch(lambda: self._module(f), W, self.epochs, self.batch_size,
                                    self.learning_rate, self.seed)
        self.fused_ = self._fuse(self.weights_)

    def _score_windows(self, W):
        return np.array([self._score_fused(self.fused_, x) for x in W])

    def torch_module(self):
        """The trained model as a torch module (float64), e.g. to check the numpy scoring."""
        import torch
        net = self._module(len(self.columns_)).double()
        net.load_state_dict({k: torch.as_tensor(v) for k, v in self.weights_.items()})
        return net.eval()


def _lstm_vae_module(n_features: int, hidden: int, latent: int):
    import torch
    from torch import nn

    class LSTMVAE(nn.Module):
        def __init__(self):
            super().__init__()
            self.enc = nn.LSTM(n_features, hidden, batch_first=True)
            self.enc_out = nn.Linear(hidden, 2 * latent)
            self.dec = nn.LSTM(latent, hidden, batch_first=True)
            self.dec_out = nn.Linear(hidden, 2 * n_features)

        def forward(self, x, gen=None):
            """(µ_x, logvar_x, µ_z, logvar_z), each (B, T, ·); z sampled when gen is given."""
            h, _ = self.enc(x)
            mu_z, logvar_z = self.enc_out(h).chunk(2, dim=-1)
            z = mu_z
            if gen is not None:
                z = mu_z + (0.5 * logvar_z).exp() * torch.randn(mu_z.shape, generator=gen, dtype=mu_z.dtype)
            d, _ = self.dec(z)
            mu_x, logvar_x = self.dec_out(d).chunk(2, dim=-1)
            return mu_x, logvar_x.clamp(LOGVAR_MIN, LOGVAR_MAX), mu_z, logvar_z

        def loss(self, x, gen):
            mu_x, logvar_x, mu_z, logvar_z = self(x, gen)
            rec = gaussian_log_pdf(x, mu_x, logvar_x).sum(-1)
            kl = 0.5 * (mu_z ** 2 + logvar_z.exp() - 1.0 - logvar_z).sum((-1, -2))
            return (kl - rec).mean() / x.shape[1]

    return LSTMVAE()


class LSTMVAEDetector(TorchWindowDetector):
    """LSTM-VAE (Park et al. 2018) on 50 ms windows; score = −log p(x_last | reconstruction).

    Parameters: ``period`` s between grid samples; ``window`` grid samples per window;
    ``hidden`` LSTM units; ``latent`` dimension of z_t; ``epochs``, ``batch_size`` (windows)
    and ``learning_rate`` of Adam; ``quantile`` and ``margin`` set the threshold (quantile
    of the training scores + margin · their std); ``persistence`` samples above it in a
    row; ``seed`` of initialisation, batches and sampling.
    """

    param_rules = {**WINDOW_RULES, **THRESHOLD_RULES, **TORCH_RULES}
    _batch_invariant = True  # one compiled per-window function, whatever the batch (window_kernels.py)

    def __init__(self, period: float = 0.05, window: int = 10, hidden: int = 32, latent: int = 4,
                 epochs: int = 30, batch_size: int = 64, learning_rate: float = 1e-3, quantile: float = 1.0,
                 margin: float = 2.0, persistence: int = 1, seed: int = 0):
        self._store_params(locals())

    def _module(self, n_features: int):
        return _lstm_vae_module(n_features, self.hidden, self.latent)

    def _fuse(self, weights: dict) -> dict:
        return _fuse_lstm_vae(weights, self.latent)

    def _score_windows(self, W):
        return window_kernels.lstm_vae_scores(self.fused_, W, LOGVAR_MIN, LOGVAR_MAX)


def _gate_major(a: np.ndarray, H: int) -> list[np.ndarray]:
    return [a[..., g * H:(g + 1) * H] for g in range(4)]


def _gate_scale(H: int) -> np.ndarray:
    """Factor of each gate block [i f g o] of H units: 2 for the cell gate, so that one exp
    gives every gate (tanh(x) = 2σ(2x) − 1), 1 for the others."""
    scale = np.ones(4 * H)
    scale[2 * H:3 * H] = 2.0
    return scale


def lstm_layer_numpy(w: dict, name: str, layer: int = 0) -> dict:
    """One layer of the trained torch ``nn.LSTM`` ``name`` (weights ``w`` as numpy arrays)
    in the negated form the compiled LSTM step reads (window_kernels.py): input weights ``Wx`` (f, 4H), recurrent
    weights ``Wh`` (H, 4H) and bias ``b`` (4H,), each multiplied by −1 (by −2 in the cell
    gate's columns)."""
    Wih, Whh = w[f"{name}.weight_ih_l{layer}"], w[f"{name}.weight_hh_l{layer}"]
    H = Whh.shape[1]
    scale = -_gate_scale(H)
    b = w[f"{name}.bias_ih_l{layer}"] + w[f"{name}.bias_hh_l{layer}"]
    return {"H": H, "Wx": np.ascontiguousarray(scale * Wih.T), "Wh": np.ascontiguousarray(scale * Whh.T),
            "b": scale * b}


def _fuse_lstm_vae(w: dict, latent: int) -> dict:
    """The encoder and decoder LSTMs as one LSTM of 2H units, the decoder one step behind
    (it reads µ_z of the encoder's previous output), so each step is one LSTM step of
    both (window_kernels.lstm_vae_scores). Gates are interleaved [i_e i_d f_e f_d g_e g_d o_e o_d]; the weights
    are negated, and the cell gate's doubled, so one exp gives every gate:
    σ(x) = 1 / (1 + e^-x) and tanh(x) = 2σ(2x) − 1."""
    H = w["enc.weight_hh_l0"].shape[1]
    Wmu, bmu = w["enc_out.weight"][:latent], w["enc_out.bias"][:latent]
    Wd, bd = w["dec.weight_ih_l0"], w["dec.bias_ih_l0"] + w["dec.bias_hh_l0"]
    enc_h = _gate_major(w["enc.weight_hh_l0"].T, H)  # (H, H) each: h_e -> encoder gates
    enc_to_dec = _gate_major(Wmu.T @ Wd.T, H)  # h_e -> µ_z -> decoder gates
    dec_h = _gate_major(w["dec.weight_hh_l0"].T, H)
    zero = np.zeros((H, H))
    top = np.hstack([m for g in range(4) for m in (enc_h[g], enc_to_dec[g])])
    bottom = np.hstack([m for g in range(4) for m in (zero, dec_h[g])])
    scale = _gate_scale(2 * H)
    Wx = _gate_major(w["enc.weight_ih_l0"].T, H)
    bx = _gate_major(w["enc.bias_ih_l0"] + w["enc.bias_hh_l0"], H)
    bdec = _gate_major(bmu @ Wd.T + bd, H)
    zx = np.zeros_like(Wx[0])
    return {
        "H": H,
        "W": np.ascontiguousarray(-scale * np.vstack([top, bottom])),
        "Wx": np.ascontiguousarray(-scale * np.hstack([m for g in range(4) for m in (Wx[g], zx)])),
        "b": -scale * np.concatenate([v for g in range(4) for v in (bx[g], bdec[g])]),
        "out_W": w["dec_out.weight"].T.copy(),
        "out_b": w["dec_out.bias"],
    }
