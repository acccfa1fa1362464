"""A GRU sequence classifier (``detector=gru_classifier``): the sequence model of failure
identification.

One GRU layer reads the standardised feature rows; a linear layer and a softmax map its
hidden state after each sample to the class probabilities of the trial so far. Training
(torch, one CPU thread, seeded, full batch with Adam) minimises the cross-entropy at every
sample whose class is known (plugins.classifiers.base.prefix_targets) plus that at each
trial's last sample, so the whole trial's class weighs as much as its prefixes. The fitted
weights are kept as float64 numpy arrays and scoring runs the GRU's equations in numpy
(torch's gate order r, z, n), so a fitted classifier stores without torch and the monitor
carries only the hidden state. Long recordings: resample them first (e.g.
``feature=signals feature.period=0.02``); training time grows with the longest trial.
"""
from __future__ import annotations


import numpy as np

from framework.params import integer_at_least, positive
from plugins.classifiers.base import TrialClassifier
from plugins.detectors.lstm_vae import one_thread


def _sigmoid(v):
    return 1.0 / (1.0 + np.exp(-v))


def gru_steps(X: np.ndarray, h: np.ndarray, w: dict) -> np.ndarray:
    """(N, H) hidden states after each row of X (standardised), starting from ``h``;
    the equations of torch.nn.GRU, weights ``w`` (weight_ih (3H, f), weight_hh (3H, H),
    bias_ih, bias_hh)."""
    H = h.shape[0]
    out = np.empty((len(X), H))
    for i, x in enumerate(X):
        gi = w["weight_ih"] @ x + w["bias_ih"]
        gh = w["weight_hh"] @ h + w["bias_hh"]
        r = _sigmoid(gi[:H] + gh[:H])
        z = _sigmoid(gi[H:2 * H] + gh[H:2 * H])
        n = np.tanh(gi[2 * H:] + r * gh[2 * H:])
        h = (1.0 - z) * n + z * h
        out[i] = h
    return out


class GRUClassifier(TrialClassifier):
    """GRU over the trial's samples. Parameters: ``hidden`` (units), ``epochs``,
    ``learning_rate``, ``seed`` (initialisation)."""

    param_rules = {"hidden": integer_at_least(1), "epochs": integer_at_least(1), "learning_rate": positive,
                   "seed": integer_at_least(0)}

    def __init__(self, hidden: int = 16, epochs: int = 150, learning_rate: float = 0.01, seed: int = 0):
        self._store_params(locals())

    def _fit_sequences(self, features, y, targets) -> None:
        import torch

        rows = np.vstack([np.asarray(x.values, float) for x in features])
        mean, scale = rows.mean(axis=0), rows.std(axis=0)
        scale = np.where(scale > 1e-12, scale, 1.0)
        n, T, f, C = len(features), max(len(x) for x in features), rows.shape[1], len(self.classes_)
        Xp = np.zeros((n, T, f), np.float32)
        Yp = np.full((n, T), -1, np.int64)
        last = np.array([len(x) - 1 for x in features])
        for i, (x, target) in enumerate(zip(features, targets)):
            Xp[i, :len(x)] = (np.asarray(x.values, float) - mean) / scale
            Yp[i, :len(x)] = target
        with torch.random.fork_rng(devices=[]), one_thread():
            torch.manual_seed(self.seed)
            gru, head = torch.nn.GRU(f, self.hidden, batch_first=True), torch.nn.Linear(self.hidden, C)
            params = list(gru.parameters()) + list(head.parameters())
            opt = torch.optim.Adam(params, lr=self.learning_rate)
            X, Y = torch.as_tensor(Xp), torch.as_tensor(Yp)
            idx, yl = torch.as_tensor(last), torch.as_tensor(y)
            ce = torch.nn.CrossEntropyLoss(ignore_index=-1)
            for _ in range(self.epochs):
                opt.zero_grad()
                logits = head(gru(X)[0])
                loss = ce(logits.reshape(-1, C), Y.reshape(-1)) + ce(logits[torch.arange(n), idx], yl)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, 5.0)
                opt.step()
            self.weights_ = {k.removesuffix("_l0"): v.detach().numpy().astype(float) for k, v in gru.state_dict().items()}
            self.head_ = {k: v.detach().numpy().astype(float) for k, v in head.state_dict().items()}
        self.mean_, self.scale_ = mean, scale

    def _prefix_proba(self, t, X, state):
        h = np.zeros(self.hidden) if state is None else state
        Hs = gru_steps((np.asarray(X, float) - self.mean_) / self.scale_, h, self.weights_)
        W, b = self.head_["weight"], self.head_["bias"]
        logits = np.array([W @ h + b for h in Hs])  # row by row: a block and a streamed sample give the same bits
        logits -= logits.max(axis=1, keepdims=True)
        e = np.exp(logits)
        return e / e.sum(axis=1, keepdims=True), Hs[-1].copy()
