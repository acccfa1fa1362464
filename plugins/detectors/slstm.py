"""Stacked LSTM prediction baseline (Malhotra et al. 2015, "Long short term memory
networks for anomaly detection in time series") of the kitting comparison, trained on
nominal trials.

Follows the paper: two stacked LSTM layers read the window's samples up to T − l
(standardised grid samples, T = ``window``, l = ``horizon``) and a linear layer on the top
layer's last output predicts the next l samples at once (l·f values); training minimises
their mean squared error with Adam. The error vector is the prediction error of those l
samples, e = x_{T−l+1…T} − x̂ (l·f values: each of the window's last l samples predicted l,
l − 1, … 1 steps ahead, the window form of the paper's vector of a point's errors as
predicted from l earlier times); a multivariate Gaussian N(µ, Σ) fitted on the errors of
set-aside nominal trials (``error_holdout``, the paper's v_N1) gives the score
−log N(e | µ, Σ) (plugins/detectors/gaussian_error.py), so the score rises as soon as the
newest sample departs from what the recent past predicts.
Simplified: the network predicts from the window's end only, not from every time step.

Defaults are small (16 units per layer, horizon 2, 30 epochs, windows of 10 samples at
50 ms) so that the conformance checks run in seconds on one core; the paper's sizes are set
per data set. Training runs in torch on one CPU thread (seeded, repeatable); scoring runs
the trained weights (float64) through the compiled batch kernels of
plugins/detectors/window_kernels.py.
"""
from __future__ import annotations

import numpy as np

from framework.errors import ConfigError
from framework.params import integer_at_least
from plugins.detectors import window_kernels
from plugins.detectors.gaussian_error import GAUSSIAN_RULES, GaussianErrorDetector
from plugins.detectors.lstm_vae import TORCH_RULES, lstm_layer_numpy
from plugins.detectors.windows import THRESHOLD_RULES, WINDOW_RULES


def _slstm_module(n_features: int, hidden: int, horizon: int):
    from torch import nn

    class StackedLSTM(nn.Module):
        def __init__(self):
            super().__init__()
            self.lstm = nn.LSTM(n_features, hidden, num_layers=2, batch_first=True)
            self.out = nn.Linear(hidden, horizon * n_features)

        def forward(self, x):
            """The prediction (B, horizon, f) of the last ``horizon`` samples of the windows
            x (B, T, f) from the ones before."""
            h, _ = self.lstm(x[:, :-horizon])
            return self.out(h[:, -1]).reshape(x.shape[0], horizon, x.shape[2])

        def loss(self, x, gen):
            return ((self(x) - x[:, -horizon:]) ** 2).mean()

    return StackedLSTM()


class SLSTMDetector(GaussianErrorDetector):
    """Stacked LSTM prediction (Malhotra et al. 2015) on 50 ms windows; score =
    −log N(e | µ, Σ) of the error of the window's last ``horizon`` samples as predicted
    from the ones before.

    Parameters: ``period`` s between grid samples; ``window`` grid samples per window;
    ``horizon`` samples predicted (less than ``window``); ``hidden`` LSTM units per layer
    (two layers); ``epochs``, ``batch_size`` (windows) and ``learning_rate`` of Adam;
    ``error_holdout`` share of the nominal training trials set aside to fit the error
    Gaussian (0: fit it on the training windows); ``ridge`` added to its covariance's
    diagonal (standardised units²); ``quantile`` and ``margin`` set the threshold
    (quantile of the training scores + margin · their std); ``persistence`` samples above
    it in a row; ``seed`` of initialisation, batches and the set-aside draw.
    """

    param_rules = {**WINDOW_RULES, **THRESHOLD_RULES, **{k: v for k, v in TORCH_RULES.items() if k != "latent"},
                   **GAUSSIAN_RULES, "horizon": integer_at_least(1)}

    def __init__(self, period: float = 0.05, window: int = 10, horizon: int = 2, hidden: int = 16,
                 epochs: int = 30, batch_size: int = 64, learning_rate: float = 1e-3, error_holdout: float = 0.25,
                 ridge: float = 1e-3, quantile: float = 1.0, margin: float = 2.0, persistence: int = 1,
                 seed: int = 0):
        self._store_params(locals())

    def _validate_extra(self) -> None:
        if self.horizon >= self.window:
            raise ConfigError(f"{self._name()}: horizon={self.horizon} must be less than window={self.window} "
                              "(the network reads the window's first window − horizon samples)")

    def _module(self, n_features: int):
        return _slstm_module(n_features, self.hidden, self.horizon)

    def _fuse(self, weights: dict) -> dict:
        return {"l0": lstm_layer_numpy(weights, "lstm", 0), "l1": lstm_layer_numpy(weights, "lstm", 1),
                "out_W": weights["out.weight"].T.copy(), "out_b": weights["out.bias"], "horizon": self.horizon}

    @staticmethod
    def predict(fused: dict, x: np.ndarray) -> np.ndarray:
        """The prediction (horizon, f) of the last ``horizon`` samples of one standardised
        window x (T, f) from the ones before."""
        return window_kernels.slstm_predictions(fused, np.asarray(x, float)[None])[0]

    @staticmethod
    def _error_batch(fused: dict, W: np.ndarray) -> np.ndarray:
        return window_kernels.slstm_errors(fused, W)
