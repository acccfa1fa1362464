"""Multivariate Gaussian model of a network's error vectors, shared by the sLSTM and
LSTM-ED detectors (Malhotra et al. 2015 and 2016).

Both papers model the error vectors e of nominal data (sLSTM: the prediction errors of
the next steps; LSTM-ED: the reconstruction errors per time step) by a normal
distribution N(µ, Σ) fitted by maximum likelihood on nominal data the network did not
train on (their set v_N1), and score a point by how unlikely its error is. Here the score
is the negative log-likelihood

    −log N(e | µ, Σ) = ½ (e − µ)ᵀ Σ⁻¹ (e − µ) + ½ log det Σ + ½ k log 2π,

i.e. the papers' Mahalanobis form (e − µ)ᵀ Σ⁻¹ (e − µ) up to a constant and a factor of ½,
averaged over the error vectors of a window where a window has several (LSTM-ED: one per
time step). Σ is the sample covariance plus ``ridge`` · I (standardised units²), so a
feature whose error hardly varies on nominal data keeps Σ invertible and cannot make a
tiny deviation look enormous.

``GaussianErrorDetector`` is the shared detector: it sets aside ``error_holdout`` of the
nominal training trials (drawn with ``seed``, at least one; 0: none, then the Gaussian is
fitted on the network's own training windows), trains the network on the others, fits the
Gaussian on the errors of the set-aside trials' windows and scores every window with the
same compiled code (plugins/detectors/window_kernels.py: the error vectors and their
mean −log-likelihood of a batch of windows, each window by the same per-window function,
so a window scores the same alone or in a batch). Subclasses give the network
(``_module``, ``_fuse``) and ``_error_batch(fused, W) -> (M, n, k)``, the error vectors of
the standardised windows W (M, T, f).
Units: errors in standardised feature units (see plugins/detectors/windows.py).
"""
from __future__ import annotations

import numpy as np

from framework.errors import ConfigError
from framework.params import in_range, positive
from plugins.detectors import window_kernels
from plugins.detectors.lstm_vae import LOG_2PI, TorchWindowDetector, train_torch

#: rules of the Gaussian error model's parameters
GAUSSIAN_RULES = {"ridge": positive, "error_holdout": in_range(0.0, 0.5)}


def fit_gaussian(E: np.ndarray, ridge: float) -> dict:
    """Maximum-likelihood N(µ, Σ + ridge·I) of the error vectors E (n, k), in the form
    ``gaussian_nll`` reads: µ, the inverse of the Cholesky factor of the covariance, and the
    constant ½ (log det Σ + k log 2π)."""
    E = np.asarray(E, float)
    if E.ndim != 2 or len(E) == 0:
        raise ConfigError(f"the Gaussian error model needs at least one error vector, got shape {E.shape}")
    mean = E.mean(axis=0)
    D = E - mean
    cov = D.T @ D / len(E) + ridge * np.eye(E.shape[1])
    L = np.linalg.cholesky(cov)
    L_inv = np.linalg.solve(L, np.eye(len(L)))
    const = float(np.log(np.diag(L)).sum() + 0.5 * E.shape[1] * LOG_2PI)
    return {"mean": mean, "L_inv": L_inv, "const": const}


def gaussian_nll(model: dict, E: np.ndarray) -> np.ndarray:
    """−log N(e | µ, Σ) of each row e of E (n, k) under ``fit_gaussian``'s model."""
    d = (np.asarray(E, float) - model["mean"]) @ model["L_inv"].T
    return 0.5 * (d * d).sum(axis=-1) + model["const"]


class GaussianErrorDetector(TorchWindowDetector):
    """A torch window detector whose score is the mean negative log-likelihood of its
    window's error vectors under a Gaussian fitted on set-aside nominal trials (see the
    module docstring). Needs the parameters ``ridge``, ``error_holdout`` and ``seed``
    besides those of TorchWindowDetector."""

    _batch_invariant = True  # compiled per-window arithmetic, whatever the batch (window_kernels.py)

    @staticmethod
    def _error_batch(fused: dict, W: np.ndarray) -> np.ndarray:
        """The error vectors (M, n, k) of the standardised windows W (M, T, f)."""
        raise NotImplementedError

    @classmethod
    def _errors(cls, fused: dict, x: np.ndarray) -> np.ndarray:
        """The error vectors (n, k) of one standardised window x (T, f)."""
        return cls._error_batch(fused, np.asarray(x, float)[None])[0]

    def _split_error_trials(self, seqs: list[np.ndarray]) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """(trials the network trains on, trials the Gaussian is fitted on)."""
        if not self.error_holdout:
            return seqs, seqs
        name = self._name()
        if len(seqs) < 2:
            raise ConfigError(f"{name}: error_holdout={self.error_holdout} needs at least 2 successful training "
                              f"trials (one to train the network, one to fit the error model), got {len(seqs)}; "
                              "use more trials or error_holdout=0")
        n_held = min(max(1, int(round(self.error_holdout * len(seqs)))), len(seqs) - 1)
        # a generator of its own, not the one of WindowDetector's threshold holdout
        pick = set(np.random.default_rng([self.seed, 1]).permutation(len(seqs))[:n_held].tolist())
        return [z for i, z in enumerate(seqs) if i not in pick], [z for i, z in enumerate(seqs) if i in pick]

    def _fit_windows(self, W, y, seqs):
        name = self._name()
        train, held = self._split_error_trials(seqs)
        W_train = np.concatenate([self._windows(z) for z in train])
        W_held = np.concatenate([self._windows(z) for z in held])
        if not len(W_train) or not len(W_held):
            raise ConfigError(f"{name}: the trials set aside for the error model (error_holdout={self.error_holdout}) "
                              f"or the others have no complete window of {self.window} samples; use longer or more "
                              "trials, or error_holdout=0")
        f = W.shape[2]
        self.weights_ = train_torch(lambda: self._module(f), W_train, self.epochs, self.batch_size,
                                    self.learning_rate, self.seed)
        self.fused_ = self._fuse(self.weights_)
        E = self._error_batch(self.fused_, W_held)
        self.error_model_ = fit_gaussian(E.reshape(-1, E.shape[2]), self.ridge)

    def _score_windows(self, W):
        return window_kernels.gaussian_nll_means(self.error_model_, self._error_batch(self.fused_, W))
