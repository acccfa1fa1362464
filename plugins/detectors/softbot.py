"""The Softbot paper's classifiers (Softbot: Software-based Lead-Through for Rigid Servo
Robots, Sec. III): two networks on the window of the ``softbot_window`` feature, queried
in order: a *force* net (no force / force, binary) and a *direction* net (the push's
direction in the flange frame, 10 classes in the paper, trained on the samples with force
only). The combined output is "no force" unless the force net's probability exceeds
``force_threshold``, else the direction net's most probable direction.

Architectures (Table I, ``arch``): ``MLP<L>L`` (L hidden layers of 100 ReLU units;
``MLP<L>L<U>`` for U units), the paper's MLP4L, MLP5L (its choice, the default) and
MLP6L; ``LSTM<L>L<U>`` (L stacked LSTM layers of U units reading the row as a sequence of
``window`` steps of ``step_width`` columns, the last hidden state -> linear), the paper's
LSTM1L400, LSTM2L200, LSTM2L300 and LSTM5L100. Both nets end in a linear layer and a
softmax. The paper's MLP5L_ND is MLP5L on the feature's ``differences=false`` variant.

Training as the paper: cross-entropy, SGD with momentum 0.9, the learning rates 0.1, 0.01
and 0.001 for 40 epochs each (``learning_rates``, ``epochs`` per rate), batches of 512, a
random 90 % / 10 % train/validation split drawn from ``seed`` (it depends only on the
number of rows and the seed, so every architecture trained on the same data gets the
same split); inputs standardised by the training rows' mean and standard deviation.
torch on the CPU, one thread, ``torch.manual_seed(seed)``: the same data and seed give
the same weights. ``history_`` holds per epoch the training accuracy (over the epoch's
batches, as they were trained) and the validation accuracy (after the epoch) of both
nets (the paper's Fig. 6).

The heuristics of Sec. III-B are parameters: ``force_threshold`` (0.5; the paper lowers
it, e.g. 0.3) and ``vote`` (None; (5, 3): the class holding an absolute majority of the
last five classifications, else "no force", applied by the SampleClassifier base).

Inference runs the trained weights in numpy (float64, ``weights_``): a fitted model
pickles as plain arrays and one sample costs a few matrix-vector products.
``table_errors`` gives the paper's Table I errors (the mean error across classes) and
``confusion`` its Table II (the row-normalised confusion matrix).
"""
from __future__ import annotations

import re
from contextlib import contextmanager
from typing import Sequence

import numpy as np

from framework.errors import ConfigError
from framework.interfaces import FeatureSeq, SampleClassifier
from framework.params import in_range, integer_at_least

#: the architectures of the paper's Table I
ARCHITECTURES = ("MLP4L", "MLP5L", "MLP6L", "LSTM1L400", "LSTM2L200", "LSTM2L300", "LSTM5L100")
MLP_UNITS = 100  # hidden units per MLP layer (paper)
_ARCH = re.compile(r"^(?:MLP(\d+)L(\d+)?|LSTM(\d+)L(\d+))$")


def parse_arch(arch: str) -> tuple[str, int, int]:
    """("mlp" or "lstm", layers, units) of an architecture name; ConfigError else."""
    m = _ARCH.match(arch) if isinstance(arch, str) else None
    if not m or int(m.group(1) or m.group(3)) < 1 or int(m.group(2) or m.group(4) or MLP_UNITS) < 1:
        raise ConfigError(f"softbot: arch={arch!r} is invalid; allowed: {', '.join(ARCHITECTURES)} "
                          f"(or MLP<layers>L[<units>], LSTM<layers>L<units>)")
    if m.group(3):
        return "lstm", int(m.group(3)), int(m.group(4))
    return "mlp", int(m.group(1)), int(m.group(2) or MLP_UNITS)


def _arch_rule(v) -> str | None:
    try:
        parse_arch(v)
    except ConfigError:
        return f"one of {', '.join(ARCHITECTURES)} (or MLP<layers>L[<units>], LSTM<layers>L<units>)"
    return None


def _rates_rule(v) -> str | None:
    ok = (isinstance(v, (list, tuple)) and len(v) > 0
          and all(isinstance(r, (int, float)) and not isinstance(r, bool) and np.isfinite(r) and r > 0 for r in v))
    return None if ok else "a non-empty list of learning rates > 0, e.g. [0.1, 0.01, 0.001]"


def _vote_rule(v) -> str | None:
    ok = v is None or (isinstance(v, (list, tuple)) and len(v) == 2
                       and all(isinstance(k, int) and not isinstance(k, bool) for k in v) and 1 <= v[1] <= v[0])
    return None if ok else "null or [length, needed] with 1 <= needed <= length, e.g. [5, 3]"


# -- training (torch) ---------------------------------------------------------------------
@contextmanager
def _torch_state(seed: int):
    """One thread (results then do not depend on the core count) and a seeded global
    generator; the caller's torch random state and thread count are restored."""
    import torch
    n = torch.get_num_threads()
    with torch.random.fork_rng(devices=[]):
        torch.set_num_threads(1)
        torch.manual_seed(seed)
        try:
            yield torch
        finally:
            torch.set_num_threads(n)


def _module(kind: str, layers: int, units: int, n_in: int, n_out: int, steps: int, width: int):
    from torch import nn

    if kind == "mlp":
        mods, d = [], n_in
        for _ in range(layers):
            mods += [nn.Linear(d, units), nn.ReLU()]
            d = units
        mods.append(nn.Linear(d, n_out))
        return nn.Sequential(*mods)

    class LSTMNet(nn.Module):
        def __init__(self):
            super().__init__()
            self.lstm = nn.LSTM(width, units, num_layers=layers, batch_first=True)
            self.out = nn.Linear(units, n_out)

        def forward(self, x):
            h, _ = self.lstm(x.reshape(x.shape[0], steps, width))
            return self.out(h[:, -1])

    return LSTMNet()


def _train(build, X, y, Xv, yv, rates, epochs, batch_size, seed):
    """Fit ``build()`` by cross-entropy with SGD (momentum 0.9) over the learning rates,
    ``epochs`` each; returns (weights as float64 arrays, history, epoch). The weights are
    those of the epoch with the best validation accuracy (``epoch``, 1-based; 0: the
    initial weights; the last epoch's without validation rows): at the paper's first
    rate, 0.1, the direction net of MLP5L reached 0.98 training accuracy on simulated
    lead-through data and then diverged to chance (0.13 validation accuracy after 40
    epochs), so the last epoch's weights would report a collapse the schedule had passed
    through. Each rate after the first starts from the best weights so far (fresh
    momentum), and a rate whose loss turns non-finite stops at once: on the 597,000
    training rows of the paper's data set the direction net's loss turned non-finite in
    its second epoch at 0.1. Without this guard every later rate went on from the
    diverged weights (held-out direction error 0.900, chance); with it, 0.01 and 0.001
    start from the best weights before the divergence and reach 0.015."""
    with _torch_state(seed) as torch:
        net = build()
        gen = torch.Generator().manual_seed(seed)
        Xt, yt = torch.as_tensor(X, dtype=torch.float32), torch.as_tensor(y, dtype=torch.int64)
        Xvt, yvt = torch.as_tensor(Xv, dtype=torch.float32), torch.as_tensor(yv, dtype=torch.int64)
        loss_fn = torch.nn.CrossEntropyLoss()
        hist = {"train": [], "validation": [], "diverged": []}

        def validation() -> float:
            net.eval()
            with torch.no_grad():
                return float((net(Xvt).argmax(1) == yvt).float().mean()) if len(Xvt) else float("nan")

        def weights() -> dict:
            return {k: v.detach().double().numpy().copy() for k, v in net.state_dict().items()}

        best = (validation(), 0, weights())  # (validation accuracy, epoch, weights) of the best so far
        for i, rate in enumerate(rates):
            if i:  # from the best weights so far, with fresh momentum
                net.load_state_dict({k: torch.as_tensor(v, dtype=torch.float32) for k, v in best[2].items()})
            opt = torch.optim.SGD(net.parameters(), lr=float(rate), momentum=0.9)
            for _ in range(epochs):
                net.train()
                order = torch.randperm(len(Xt), generator=gen)
                right, finite = 0, True
                for start in range(0, len(Xt), batch_size):
                    idx = order[start:start + batch_size]
                    logits = net(Xt[idx])
                    loss = loss_fn(logits, yt[idx])
                    if not torch.isfinite(loss):
                        finite = False
                        break
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    right += int((logits.argmax(1) == yt[idx]).sum())
                hist["train"].append(right / len(Xt))
                val = validation() if finite else float("nan")
                hist["validation"].append(val)
                if not finite:
                    hist["diverged"].append(len(hist["validation"]))
                    break  # this rate diverged: the next one starts from the best weights
                if not val <= best[0]:  # better, or NaN (no validation rows): the last
                    best = (val, len(hist["validation"]), weights())
    return best[2], hist, best[1]


# -- inference (numpy) ----------------------------------------------------------------------
def _mlp_forward(layers: list, X: np.ndarray) -> np.ndarray:
    h = X
    for W, b in layers[:-1]:
        h = h @ W
        h += b
        np.maximum(h, 0.0, out=h)
    W, b = layers[-1]
    return h @ W + b


def _sigmoid(x):
    return 0.5 * (np.tanh(0.5 * x) + 1.0)


def _lstm_forward(net: dict, X: np.ndarray) -> np.ndarray:
    steps, width, H = net["steps"], net["width"], net["units"]
    seq = X.reshape(X.shape[0], steps, width)
    n = X.shape[0]
    for Wih, Whh, b in net["layers"]:
        # (N, T, 4H), PyTorch's gate order i, f, g, o: one 2-D product (a batched 3-D matmul
        # runs one small BLAS call per row, minutes on a held-out set)
        pre = (seq.reshape(n * steps, -1) @ Wih).reshape(n, steps, -1) + b
        h = np.zeros((X.shape[0], H))
        c = np.zeros((X.shape[0], H))
        out = np.empty((X.shape[0], steps, H))
        for k in range(steps):
            z = pre[:, k] + h @ Whh
            i, f, g, o = _sigmoid(z[:, :H]), _sigmoid(z[:, H:2 * H]), np.tanh(z[:, 2 * H:3 * H]), _sigmoid(z[:, 3 * H:])
            c = f * c + i * g
            h = o * np.tanh(c)
            out[:, k] = h
        seq = out
    W, b = net["out"]
    return seq[:, -1] @ W + b


def _softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def _inference_form(kind: str, weights: dict, steps: int, width: int) -> dict:
    """The trained weights arranged for the numpy forward pass (transposed, biases summed)."""
    if kind == "mlp":
        n = len([k for k in weights if k.endswith(".weight")])
        idx = sorted({int(k.split(".")[0]) for k in weights})
        assert len(idx) == n
        return {"kind": "mlp", "layers": [(np.ascontiguousarray(weights[f"{i}.weight"].T), weights[f"{i}.bias"].copy())
                                          for i in idx]}
    layers, k = [], 0
    while f"lstm.weight_ih_l{k}" in weights:
        layers.append((np.ascontiguousarray(weights[f"lstm.weight_ih_l{k}"].T),
                       np.ascontiguousarray(weights[f"lstm.weight_hh_l{k}"].T),
                       weights[f"lstm.bias_ih_l{k}"] + weights[f"lstm.bias_hh_l{k}"]))
        k += 1
    return {"kind": "lstm", "steps": steps, "width": width, "units": layers[0][1].shape[0], "layers": layers,
            "out": (np.ascontiguousarray(weights["out.weight"].T), weights["out.bias"].copy())}


def _forward(net: dict, X: np.ndarray) -> np.ndarray:
    return _mlp_forward(net["layers"], X) if net["kind"] == "mlp" else _lstm_forward(net, X)


class Softbot(SampleClassifier):
    """The Softbot force and direction networks (see the module docstring).

    Parameters: ``arch`` (Table I name); ``learning_rates`` of SGD (momentum 0.9), each
    for ``epochs`` epochs; ``batch_size`` rows; ``validation`` share of the rows held out
    (drawn from ``seed``); ``seed`` of the split, initialisation and batches;
    ``force_threshold`` on the force net's probability; ``vote`` None or (length, needed).

    Fitted: ``classes_``; ``mean_``, ``std_`` of the inputs; ``weights_`` (per net the
    trained parameters, numpy float64, PyTorch names); ``steps_``, ``width_`` (an LSTM's
    reading of a row); ``split_`` (the validation row indices); ``history_``;
    ``best_epoch_`` (per net the epoch whose weights were kept: the best validation
    accuracy; 0 the initial weights); ``history_[net]['diverged']`` the epochs whose loss
    turned non-finite (their rate stopped there).
    """

    param_rules = {"arch": _arch_rule, "learning_rates": _rates_rule, "epochs": integer_at_least(1),
                   "batch_size": integer_at_least(1), "validation": in_range(0.0, 0.5),
                   "seed": integer_at_least(0), "force_threshold": in_range(0.0, 1.0), "vote": _vote_rule}

    def __init__(self, arch: str = "MLP5L", learning_rates: Sequence[float] = (0.1, 0.01, 0.001), epochs: int = 40,
                 batch_size: int = 512, validation: float = 0.1, seed: int = 0, force_threshold: float = 0.5,
                 vote: tuple[int, int] | None = None):
        self._store_params(locals())

    # -- fitting ----------------------------------------------------------------------------
    def _reading(self, features: Sequence[FeatureSeq], f: int) -> tuple[int, int]:
        """(steps, width) of a row: the feature's ``window`` and ``step_width`` where its
        meta gives them, else 40-column steps where the count divides, else one step."""
        meta = features[0].meta
        w, s = meta.get("window"), meta.get("step_width")
        if isinstance(w, int) and isinstance(s, int) and w * s == f:
            return w, s
        if f % 40 == 0:
            return f // 40, 40
        return 1, f

    def fit(self, features: Sequence[FeatureSeq], labels=None) -> "Softbot":
        self.validate()
        X, y, classes = self.training_rows(features, "softbot")
        if len(classes) < 2:
            raise ConfigError(f"softbot: needs the rest class and at least one direction; the classes are {list(classes)}")
        force = y != 0
        if force.all() or not force.any():
            raise ConfigError("softbot: the training rows must hold samples with and without force "
                              f"({int(force.sum())} of {len(y)} have force)")
        kind, layers, units = parse_arch(self.arch)
        steps, width = self._reading(features, X.shape[1])
        rng = np.random.default_rng(self.seed)
        order = rng.permutation(len(X))
        n_val = int(round(self.validation * len(X)))
        val, train = np.sort(order[:n_val]), np.sort(order[n_val:])
        mean = X[train].mean(axis=0)
        std = X[train].std(axis=0)
        std[std < 1e-12] = 1.0
        Z = (X - mean) / std
        nets, hist, best = {}, {}, {}
        n_dir = len(classes) - 1
        for name, rows_t, rows_v, target, n_out in (
                ("force", train, val, force.astype(np.int64), 2),
                ("direction", train[force[train]], val[force[val]], y - 1, n_dir)):
            w, h, e = _train(lambda: _module(kind, layers, units, Z.shape[1], n_out, steps, width),
                          Z[rows_t], target[rows_t], Z[rows_v], target[rows_v], self.learning_rates, self.epochs,
                          self.batch_size, self.seed)
            nets[name], hist[name], best[name] = w, h, e
        self.classes_ = tuple(classes)
        self.columns_ = tuple(features[0].columns)  # the monitor checks a sample's width against it
        self.mean_, self.std_ = mean, std
        self.steps_, self.width_ = steps, width
        self.split_ = val
        self.weights_ = nets
        self.history_ = hist
        self.best_epoch_ = best
        self._nets = None
        return self

    # -- inference ----------------------------------------------------------------------------
    def _forms(self) -> tuple[dict, dict]:
        nets = getattr(self, "_nets", None)
        if nets is None:
            kind = parse_arch(self.arch)[0]
            nets = tuple(_inference_form(kind, self.weights_[n], self.steps_, self.width_) for n in ("force", "direction"))
            self._nets = nets
        return nets

    def __getstate__(self):
        state = dict(vars(self))
        state.pop("_nets", None)  # derived from weights_: rebuilt on first use
        return state

    def net_outputs(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p_force (N,), p_direction (N, C-1)) of the rows X (N, f): the two nets' softmax."""
        force, direction = self._forms()
        Z = (np.asarray(X, float) - self.mean_) / self.std_
        return _softmax(_forward(force, Z))[:, 1], _softmax(_forward(direction, Z))

    def _proba_rows(self, t, X):
        pf, pd = self.net_outputs(X)
        return np.column_stack([1.0 - pf, pf[:, None] * pd])

    def _decide_rows(self, t, X):
        pf, pd = self.net_outputs(X)
        return np.where(pf > self.force_threshold, 1 + np.argmax(pd, axis=1), 0).astype(np.int64)

    def directions(self, x: FeatureSeq) -> np.ndarray:
        """(N,) the direction net's class of every row (1 + its argmax, an index of
        ``classes_``), whatever the force net says: its Table I error uses these."""
        self.check_fitted()
        return 1 + np.argmax(self.net_outputs(x.values)[1], axis=1)

    def torch_module(self, net: str = "force"):
        """The trained ``net`` ("force" or "direction") as a torch module (float64), e.g.
        to check the numpy forward pass."""
        import torch
        kind, layers, units = parse_arch(self.arch)
        w = self.weights_[net]
        n_out = (2 if net == "force" else len(self.classes_) - 1)
        m = _module(kind, layers, units, len(self.mean_), n_out, self.steps_, self.width_).double()
        m.load_state_dict({k: torch.as_tensor(v) for k, v in w.items()})
        return m.eval()


# -- the paper's figures --------------------------------------------------------------------
def mean_class_error(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """1 - the mean over the classes present in ``y_true`` of their recall (NaN when
    there are no samples)."""
    y_true, y_pred = np.asarray(y_true), np.asarray(y_pred)
    present = np.unique(y_true)
    if not present.size:
        return float("nan")
    return float(1.0 - np.mean([np.mean(y_pred[y_true == c] == c) for c in present]))


def table_errors(y_true, y_pred, y_direction=None) -> dict[str, float]:
    """The paper's Table I errors, each the mean error across classes: ``force`` (two
    classes: no force vs any direction), ``direction`` (the direction net's error on the
    samples whose true label is a direction: ``y_direction`` its per-sample class, e.g.
    ``Softbot.directions``; without it the combined output's, a "no force" counting as
    wrong) and ``combined`` (the 11-class label)."""
    y_true, y_pred = np.asarray(y_true, np.int64), np.asarray(y_pred, np.int64)
    if y_true.shape != y_pred.shape or (y_direction is not None and np.shape(y_direction) != y_true.shape):
        raise ConfigError(f"table_errors: labels and predictions must have the same shape, got {y_true.shape}, "
                          f"{y_pred.shape}" + ("" if y_direction is None else f", {np.shape(y_direction)}"))
    pushed = y_true != 0
    direction = y_pred if y_direction is None else np.asarray(y_direction, np.int64)
    return {"force": mean_class_error(pushed, y_pred != 0),
            "direction": mean_class_error(y_true[pushed], direction[pushed]),
            "combined": mean_class_error(y_true, y_pred)}


def confusion(y_true, y_pred, n_classes: int) -> np.ndarray:
    """(n_classes, n_classes) confusion matrix, rows the true class normalised to sum 1
    (a class without samples: a row of zeros), columns the output (Table II)."""
    from sklearn.metrics import confusion_matrix
    return confusion_matrix(np.asarray(y_true), np.asarray(y_pred), labels=np.arange(n_classes), normalize="true")
