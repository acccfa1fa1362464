"""Fully connected autoencoder baseline of the kitting comparison, trained on nominal
trials only.

The window of ``window`` standardised grid samples (T, f) is flattened to T·f inputs and
passed through three hidden layers, encoder ``hidden`` → bottleneck ``latent`` → decoder
``hidden`` units (tanh), to a linear output of T·f values; training minimises the mean
squared reconstruction error with Adam. The anomaly score is the window's reconstruction
error: the mean over its T·f entries of the squared difference, in standardised units
(dimensionless: each feature column divided by its nominal standard deviation). The
threshold is the quantile of the nominal training windows' scores plus ``margin`` of their
standard deviations (plugins/detectors/windows.py).

Defaults are small (32 → 4 → 32 units, 30 epochs) so that the conformance checks run in
seconds on one core; the kitting paper's layer widths are not among the project's facts,
so none are claimed here. Training runs in torch on one CPU thread (seeded, repeatable);
scoring runs the trained weights (float64) through a compiled kernel over a batch of
windows (plugins/detectors/window_kernels.py), each window by the same per-window
function, so a window scores the same alone (the monitor) or in a batch.
"""
from __future__ import annotations

from plugins.detectors import window_kernels
from plugins.detectors.lstm_vae import TORCH_RULES, TorchWindowDetector
from plugins.detectors.windows import THRESHOLD_RULES, WINDOW_RULES


def _ae_module(n_inputs: int, hidden: int, latent: int):
    from torch import nn

    class AutoEncoder(nn.Module):
        def __init__(self):
            super().__init__()
            self.enc1 = nn.Linear(n_inputs, hidden)
            self.enc2 = nn.Linear(hidden, latent)
            self.dec1 = nn.Linear(latent, hidden)
            self.out = nn.Linear(hidden, n_inputs)

        def forward(self, x):
            """The reconstruction of the windows x (B, T, f), same shape."""
            v = x.reshape(x.shape[0], -1)
            v = self.out(self.dec1(self.enc2(self.enc1(v).tanh()).tanh()).tanh())
            return v.reshape(x.shape)

        def loss(self, x, gen):
            return ((self(x) - x) ** 2).mean()

    return AutoEncoder()


class AEDetector(TorchWindowDetector):
    """Fully connected autoencoder on flattened 50 ms windows; score = the window's mean
    squared reconstruction error (standardised units).

    Parameters: ``period`` s between grid samples; ``window`` grid samples per window;
    ``hidden`` units of the encoder's and the decoder's hidden layer; ``latent`` units of
    the bottleneck; ``epochs``, ``batch_size`` (windows) and ``learning_rate`` of Adam;
    ``quantile`` and ``margin`` set the threshold (quantile of the training scores +
    margin · their std); ``persistence`` samples above it in a row; ``seed`` of
    initialisation and batches.
    """

    param_rules = {**WINDOW_RULES, **THRESHOLD_RULES, **TORCH_RULES}
    _batch_invariant = True  # one compiled per-window function, whatever the batch (window_kernels.py)

    def __init__(self, period: float = 0.05, window: int = 10, hidden: int = 32, latent: int = 4,
                 epochs: int = 30, batch_size: int = 64, learning_rate: float = 1e-3, quantile: float = 1.0,
                 margin: float = 2.0, persistence: int = 1, seed: int = 0):
        self._store_params(locals())

    def _module(self, n_features: int):
        return _ae_module(self.window * n_features, self.hidden, self.latent)

    def _fuse(self, weights: dict) -> dict:
        return {k.replace(".weight", ".WT"): (v.T.copy() if k.endswith(".weight") else v) for k, v in weights.items()}

    def _score_windows(self, W):
        return window_kernels.ae_scores(self.fused_, W)
