"""The compiled batch scoring of the kitting comparison's six detectors
(plugins/detectors/window_kernels.py): a window's score is the same bit for bit whether it
is scored alone (as the monitor does), in a batch of many, or among other windows, and the
monitor's per-sample scores are the batch ones; the kernels of the mixture energy and the
Gaussian error model agree with their numpy forms (small models, few epochs)."""
import numpy as np
import pytest
import torch

from framework.testing import synthetic_sequences
from plugins.detectors import window_kernels
from plugins.detectors.ae import AEDetector
from plugins.detectors.dagmm import DAGMMDetector, sample_energy
from plugins.detectors.gaussian_error import gaussian_nll
from plugins.detectors.lstm_dagmm import LSTMDAGMMDetector
from plugins.detectors.lstm_ed import LSTMEDDetector
from plugins.detectors.lstm_vae import LSTMVAEDetector
from plugins.detectors.slstm import SLSTMDetector

torch.set_num_threads(1)

SMALL = {
    "ae": lambda: AEDetector(epochs=2),
    "slstm": lambda: SLSTMDetector(hidden=8, epochs=2),
    "lstm_ed": lambda: LSTMEDDetector(hidden=8, epochs=2),
    "lstm_vae": lambda: LSTMVAEDetector(hidden=8, epochs=2),
    "dagmm": lambda: DAGMMDetector(hidden=8, epochs=2),
    "lstm_dagmm": lambda: LSTMDAGMMDetector(hidden=8, epochs=2),
}
NAMES = list(SMALL)


@pytest.fixture(scope="module")
def fitted():
    train = synthetic_sequences(6, seed=1)
    return {name: SMALL[name]().fit(train) for name in NAMES}


def _windows(det, n, seed=0):
    """Standardised-like windows: mostly nominal-sized values, some far out."""
    rng = np.random.default_rng(seed)
    W = rng.normal(size=(n, det.window, len(det.columns_)))
    W[::7] *= 20.0
    return W


@pytest.mark.parametrize("name", NAMES)
def test_a_batch_scores_each_window_as_it_scores_it_alone(name, fitted):
    det = fitted[name]
    assert det._batch_invariant
    W = _windows(det, 400)
    batch = det._score_windows(W)
    alone = np.array([det._score_windows(W[i:i + 1].copy())[0] for i in range(len(W))])
    assert batch.shape == (len(W),) and np.isfinite(batch).all()
    assert np.array_equal(batch, alone)
    # other neighbours, another order: the same scores
    order = np.random.default_rng(1).permutation(len(W))
    assert np.array_equal(det._score_windows(W[order]), batch[order])
    assert np.array_equal(det._score_windows(np.concatenate([_windows(det, 37, seed=2), W[:50]]))[37:], batch[:50])


@pytest.mark.parametrize("name", NAMES)
def test_the_monitor_gives_the_batch_scores_bit_for_bit(name, fitted):
    det = fitted[name]
    for s in synthetic_sequences(1, seed=2) + synthetic_sequences(1, seed=3, anomaly=True):
        mon = det.monitor()
        stream = np.array([mon.score_sample(t, x)[0] for t, x in zip(s.t, s.values)])
        assert np.array_equal(stream, det.score(s)[:, 0])


def test_the_mixture_energy_kernel_is_the_numpy_energy(fitted):
    for name in ("dagmm", "lstm_dagmm"):
        det = fitted[name]
        Z = det.z_of(_windows(det, 50))
        assert np.allclose(window_kernels.mixture_energies(det.mixture_, Z), sample_energy(det.mixture_, Z),
                           rtol=1e-12, atol=1e-12)


def test_the_gaussian_error_kernel_is_the_numpy_likelihood(fitted):
    for name in ("slstm", "lstm_ed"):
        det = fitted[name]
        E = det._error_batch(det.fused_, _windows(det, 30))
        expected = [np.mean(gaussian_nll(det.error_model_, e)) for e in E]
        assert np.allclose(window_kernels.gaussian_nll_means(det.error_model_, E), expected, rtol=1e-12)
