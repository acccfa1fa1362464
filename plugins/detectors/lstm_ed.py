"""LSTM encoder-decoder baseline (Malhotra et al. 2016, "LSTM-based encoder-decoder for
multi-sensor anomaly detection") of the kitting comparison, trained on nominal trials.

Follows the paper: an LSTM encoder reads the window x_1 … x_T (standardised grid samples);
its final state (h, c) initialises an LSTM decoder of the same size that reconstructs
the window in reverse order: x'_T = w·h_D(T) + b from the encoder's final state, then each
step feeds the decoder the sample after the one it reconstructs, x_{i+1} in training
(teacher forcing) and its own reconstruction x'_{i+1} when scoring, to give x'_i. Training
minimises the mean squared reconstruction error with Adam. The error vector of step i is
e_i = |x_i − x'_i| (f values); a multivariate Gaussian N(µ, Σ) of the e_i of every step of
the windows of set-aside nominal trials (``error_holdout``, the paper's v_N1) gives each
step the score −log N(e_i | µ, Σ) (plugins/detectors/gaussian_error.py).

Score of a window: the mean of its T steps' scores, i.e. the whole window, not only its
last step. In the reverse-order reconstruction the last sample x'_T is read straight off
the encoder's final state, without a decoder step, so a last-step score would never use
the decoder, the part of the model that carries the method; the mean over the window is the
per-point score of the paper pooled over the window (the same one Gaussian for all steps),
as the autoencoder's window error is. An anomaly therefore raises the score from the first
window that contains it.

Defaults are small (16 units, 30 epochs, windows of 10 samples at 50 ms) so that the
conformance checks run in seconds on one core; the paper's sizes are set per data set.
Training runs in torch on one CPU thread (seeded, repeatable); scoring runs the trained
weights (float64) through the compiled batch kernels of plugins/detectors/window_kernels.py.
"""
from __future__ import annotations

import numpy as np

from plugins.detectors import window_kernels
from plugins.detectors.gaussian_error import GAUSSIAN_RULES, GaussianErrorDetector
from plugins.detectors.lstm_vae import TORCH_RULES, lstm_layer_numpy
from plugins.detectors.windows import THRESHOLD_RULES, WINDOW_RULES


def _lstm_ed_module(n_features: int, hidden: int):
    import torch
    from torch import nn

    class LSTMED(nn.Module):
        def __init__(self):
            super().__init__()
            self.enc = nn.LSTM(n_features, hidden, batch_first=True)
            self.dec = nn.LSTM(n_features, hidden, batch_first=True)
            self.out = nn.Linear(hidden, n_features)

        def forward(self, x, teacher: bool = False):
            """The reconstruction of the windows x (B, T, f), in the windows' order; the
            decoder is fed the true next samples when ``teacher``, else its own output."""
            _, state = self.enc(x)
            last = self.out(state[0][-1])
            if teacher:
                d, _ = self.dec(x.flip(1)[:, :-1], state)  # inputs x_T … x_2 give x'_{T−1} … x'_1
                return torch.cat([last[:, None], self.out(d)], 1).flip(1)
            outs = [last]
            for _ in range(x.shape[1] - 1):
                d, state = self.dec(outs[-1][:, None], state)
                outs.append(self.out(d[:, 0]))
            return torch.stack(outs[::-1], 1)

        def loss(self, x, gen):
            return ((self(x, teacher=True) - x) ** 2).mean()

    return LSTMED()


class LSTMEDDetector(GaussianErrorDetector):
    """LSTM encoder-decoder (Malhotra et al. 2016) on 50 ms windows; score = the mean over
    the window's steps of −log N(|x_i − x'_i| | µ, Σ).

    Parameters: ``period`` s between grid samples; ``window`` grid samples per window;
    ``hidden`` LSTM units (encoder and decoder); ``epochs``, ``batch_size`` (windows) and
    ``learning_rate`` of Adam; ``error_holdout`` share of the nominal training trials
    set aside to fit the error Gaussian (0: fit it on the training windows); ``ridge``
    added to its covariance's diagonal (standardised units²); ``quantile`` and ``margin``
    set the threshold (quantile of the training scores + margin · their std);
    ``persistence`` samples above it in a row; ``seed`` of initialisation, batches and the
    set-aside draw.
    """

    param_rules = {**WINDOW_RULES, **THRESHOLD_RULES, **{k: v for k, v in TORCH_RULES.items() if k != "latent"},
                   **GAUSSIAN_RULES}

    def __init__(self, period: float = 0.05, window: int = 10, hidden: int = 16, epochs: int = 30,
                 batch_size: int = 64, learning_rate: float = 1e-3, error_holdout: float = 0.25, ridge: float = 1e-3,
                 quantile: float = 1.0, margin: float = 2.0, persistence: int = 1, seed: int = 0):
        self._store_params(locals())

    def _module(self, n_features: int):
        return _lstm_ed_module(n_features, self.hidden)

    def _fuse(self, weights: dict) -> dict:
        return {"enc": lstm_layer_numpy(weights, "enc"), "dec": lstm_layer_numpy(weights, "dec"),
                "out_W": weights["out.weight"].T.copy(), "out_b": weights["out.bias"]}

    @staticmethod
    def reconstruct(fused: dict, x: np.ndarray) -> np.ndarray:
        """The scoring-time reconstruction x' (T, f) of one standardised window x (T, f)."""
        return window_kernels.lstm_ed_reconstructions(fused, np.asarray(x, float)[None])[0]

    @staticmethod
    def _error_batch(fused: dict, W: np.ndarray) -> np.ndarray:
        return window_kernels.lstm_ed_errors(fused, W)
