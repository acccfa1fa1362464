"""LSTM-DAGMM: DAGMM (Zong et al., ICLR 2018) with an LSTM encoder-decoder as the
compression network, trained on nominal trials; one of the six detectors of the kitting
comparison, where it was the best overall.

The compression network: an LSTM encoder reads the standardised window x (T, f) and its
final hidden state h_T is the latent z_c (``hidden`` values); an LSTM decoder reads z_c at
every one of the T steps (from a zero state) and a linear layer maps its outputs to the
reconstruction x' (T, f). z = [z_c, relative Euclidean distance, cosine similarity of the
flattened x and x'], and everything after it (estimation network with dropout, the
mixture from the batch's memberships, loss = mean ‖x − x'‖² + λ1 · mean energy + λ2 ·
inverse-variance penalty with λ1 = 0.1, λ2 = 0.005, the mixture over all nominal training
windows after training, score = sample energy) is DAGMM's, from plugins/detectors/dagmm.py.

Simplified / sizes: the decoder is fed z_c rather than its previous output (no teacher
forcing), in forward order; ``hidden`` = 16 LSTM units by default, so the mixture lives in
18 dimensions (a few hundred nominal windows in the kitting data set). Windows of 10
samples at 50 ms. Units: standardised inputs; the energy in nats.

Training runs in torch on one CPU thread (seeded, repeatable); scoring runs the trained
weights (float64) through the compiled batch kernels of plugins/detectors/window_kernels.py.
"""
from __future__ import annotations

import numpy as np

from plugins.detectors import window_kernels
from plugins.detectors.dagmm import (GMM_RULES, DAGMMBase, dagmm_loss, estimation_module,
                                     reconstruction_features)
from plugins.detectors.lstm_vae import TORCH_RULES, lstm_layer_numpy
from plugins.detectors.windows import THRESHOLD_RULES, WINDOW_RULES


def _lstm_dagmm_module(n_features: int, hidden: int, est_hidden: int, components: int, dropout: float,
                       lambda_energy: float, lambda_cov: float, ridge: float):
    import torch
    from torch import nn

    class LSTMDAGMM(nn.Module):
        def __init__(self):
            super().__init__()
            self.enc = nn.LSTM(n_features, hidden, batch_first=True)
            self.dec = nn.LSTM(hidden, hidden, batch_first=True)
            self.dec_out = nn.Linear(hidden, n_features)
            self.est = estimation_module(hidden + 2, est_hidden, components, dropout)

        def forward(self, x):
            """(x' (B, T·f), z (B, hidden + 2)) of windows x (B, T, f)."""
            _, (h, _) = self.enc(x)
            z_c = h[0]
            d, _ = self.dec(z_c[:, None, :].expand(-1, x.shape[1], -1))
            rec = self.dec_out(d).reshape(len(x), -1)
            return rec, torch.cat([z_c, reconstruction_features(x.reshape(len(x), -1), rec)], -1)

        def loss(self, x, gen):
            rec, z = self(x)
            return dagmm_loss(x.reshape(len(x), -1), rec, z, self.est(z, gen), lambda_energy, lambda_cov, ridge)

    return LSTMDAGMM()


class LSTMDAGMMDetector(DAGMMBase):
    """LSTM-DAGMM on 50 ms windows; score = sample energy of the window.

    Parameters: ``period`` s between grid samples; ``window`` grid samples per window;
    ``hidden`` LSTM units of encoder and decoder (the dimension of z_c); ``components`` K
    of the mixture; ``est_hidden`` units and ``dropout`` of the estimation network;
    ``lambda_energy`` (λ1) and ``lambda_cov`` (λ2) of the loss; ``ridge`` added to the
    mixture's covariances; ``epochs``, ``batch_size`` (windows) and ``learning_rate`` of
    Adam; ``quantile`` and ``margin`` set the threshold (quantile of the training energies
    + margin · their std); ``persistence`` samples above it in a row; ``seed`` of
    initialisation, batches and dropout.
    """

    param_rules = {**WINDOW_RULES, **THRESHOLD_RULES, **TORCH_RULES, **GMM_RULES}
    param_rules.pop("latent")  # z_c is the encoder's hidden state

    def __init__(self, period: float = 0.05, window: int = 10, hidden: int = 16, components: int = 4,
                 est_hidden: int = 10, dropout: float = 0.5, lambda_energy: float = 0.1, lambda_cov: float = 0.005,
                 ridge: float = 1e-6, epochs: int = 30, batch_size: int = 64, learning_rate: float = 1e-3,
                 quantile: float = 1.0, margin: float = 2.0, persistence: int = 1, seed: int = 0):
        self._store_params(locals())

    def _module(self, n_features: int):
        return _lstm_dagmm_module(n_features, self.hidden, self.est_hidden, self.components, self.dropout,
                                  self.lambda_energy, self.lambda_cov, self.ridge)

    def _fuse(self, weights: dict) -> dict:
        return {"enc": lstm_layer_numpy(weights, "enc"), "dec": lstm_layer_numpy(weights, "dec"),
                "out_W": weights["dec_out.weight"].T.copy(), "out_b": weights["dec_out.bias"]}

    @staticmethod
    def _z_batch(fused: dict, W: np.ndarray) -> np.ndarray:
        return window_kernels.lstm_dagmm_z(fused, W)
