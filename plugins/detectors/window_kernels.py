"""Compiled (numba) window scoring of the torch-trained window detectors of the kitting
comparison: ae, slstm, lstm_ed, lstm_vae, dagmm and lstm_dagmm (their trained weights in
numpy, see plugins/detectors/lstm_vae.py ``TorchWindowDetector``).

Every kernel takes a batch of M standardised windows W (M, T, f) and loops over them
inside one compiled call; each window goes through the same compiled per-window function
(``_ae_window``, ``_lstm_vae_window``, ...), whose arithmetic does not depend on M or on
the other windows. The loops are explicit, in float64, with no fastmath and no BLAS, so
the order of every sum is fixed per window (x W sums the products in the order of x's
entries, then adds the bias) and the score of a window is the same bit for bit whether
the monitor scores it alone (M = 1) or a fit or ``score`` scores it among thousands:
these detectors declare ``_batch_invariant = True``. Results differ from the numpy/BLAS
forms (and from torch in float64) by rounding only; the tests compare them with the
torch modules.

Why compiled: one window is ~100 small numpy operations (an LSTM step each of its 10
samples), ~230 µs per window in numpy against a few µs of arithmetic; the kitting
comparison scores ~190 test trials per fitted detector and its fits score their training
windows too (benchmarks/bench_window_scoring.py measures both forms).

The public functions (``ae_scores``, ``dagmm_z``, ``lstm_dagmm_z``, ``mixture_energies``,
``lstm_vae_scores``, ``slstm_predictions``, ``slstm_errors``, ``lstm_ed_reconstructions``,
``lstm_ed_errors``, ``gaussian_nll_means``) take the fitted state as the detectors keep it
(plain dicts of numpy arrays, as framework/models.py saves them), make each array
C-contiguous float64 (no copy where it already is) and call the kernel: the compiled
functions live here, at module level, never on a detector.

``cache=True``: the compiled code is kept next to this file (``__pycache__``), so a new
process loads it (~0.1 s for all kernels) instead of compiling them (several seconds,
once per numba version and change of this file).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

LOG_2PI = math.log(2 * math.pi)
EPS = 1e-8  # as plugins/detectors/dagmm.py: added to the norms of the reconstruction features


def _c(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


# -- shared pieces -------------------------------------------------------------------------
@njit(cache=True)
def _affine(x, W, b, out):
    """out = x W + b: x (n,), W (n, m), b (m,), out (m,). Each output sums its products in
    the order of x's entries, then adds the bias."""
    m = W.shape[1]
    for j in range(m):
        out[j] = 0.0
    for i in range(x.shape[0]):
        xi = x[i]
        for j in range(m):
            out[j] += xi * W[i, j]
    for j in range(m):
        out[j] += b[j]


@njit(cache=True)
def _tanh_inplace(v):
    for j in range(v.shape[0]):
        v[j] = math.tanh(v[j])


@njit(cache=True)
def _lstm_step(xp, Wh, h, c, g):
    """One LSTM step of H = len(h) units in the negated, cell-gate-doubled form of
    ``lstm_layer_numpy`` (plugins/detectors/lstm_vae.py): pre-activations g = xp + h Wh
    (4H,: gates [i f g o], the input part xp already with the bias), a = 1 / (1 + e^g)
    gives every gate (tanh(x) = 2σ(2x) − 1); h and c are updated in place."""
    n = g.shape[0]
    H = h.shape[0]
    for j in range(n):
        g[j] = 0.0
    for k in range(H):
        hk = h[k]
        for j in range(n):
            g[j] += hk * Wh[k, j]
    for j in range(H):
        a_i = 1.0 / (1.0 + math.exp(xp[j] + g[j]))
        a_f = 1.0 / (1.0 + math.exp(xp[H + j] + g[H + j]))
        a_g = 1.0 / (1.0 + math.exp(xp[2 * H + j] + g[2 * H + j]))
        a_o = 1.0 / (1.0 + math.exp(xp[3 * H + j] + g[3 * H + j]))
        cj = a_f * c[j] + a_i * (2.0 * a_g - 1.0)
        c[j] = cj
        h[j] = a_o * math.tanh(cj)


@njit(cache=True)
def _lstm_run(x, n_steps, Wx, Wh, b, h, c, out, xp, g):
    """The LSTM layer (Wx (f, 4H), Wh (H, 4H), b (4H,)) over the first ``n_steps`` rows of
    x (·, f) from the state (h, c), updated in place; the outputs go to the rows of ``out``
    when it has rows (else only the final state is kept)."""
    keep = out.shape[0] > 0
    for s in range(n_steps):
        _affine(x[s], Wx, b, xp)
        _lstm_step(xp, Wh, h, c, g)
        if keep:
            for j in range(h.shape[0]):
                out[s, j] = h[j]


@njit(cache=True)
def _reconstruction_features(x, r, z, at):
    """z[at] = ‖x − r‖ / ‖x‖ and z[at + 1] = x·r / (‖x‖ ‖r‖), the norms with EPS as
    plugins/detectors/dagmm.py ``reconstruction_features``."""
    sxx = 0.0
    srr = 0.0
    sdd = 0.0
    sxr = 0.0
    for i in range(x.shape[0]):
        xi = x[i]
        ri = r[i]
        d = xi - ri
        sxx += xi * xi
        srr += ri * ri
        sdd += d * d
        sxr += xi * ri
    nx = math.sqrt(sxx + EPS)
    nr = math.sqrt(srr + EPS)
    z[at] = math.sqrt(sdd + EPS) / nx
    z[at + 1] = sxr / (nx * nr)


# -- ae ----------------------------------------------------------------------------------------
@njit(cache=True)
def _ae_window(v, W1, b1, W2, b2, W3, b3, W4, b4, h1, h2, h3, r):
    """Mean squared reconstruction error of the flattened window v (T·f,): three tanh
    layers and a linear output."""
    _affine(v, W1, b1, h1)
    _tanh_inplace(h1)
    _affine(h1, W2, b2, h2)
    _tanh_inplace(h2)
    _affine(h2, W3, b3, h3)
    _tanh_inplace(h3)
    _affine(h3, W4, b4, r)
    s = 0.0
    for i in range(v.shape[0]):
        d = r[i] - v[i]
        s += d * d
    return s / v.shape[0]


@njit(cache=True)
def _ae_scores(W, W1, b1, W2, b2, W3, b3, W4, b4):
    M, T, f = W.shape
    out = np.empty(M)
    h1, h2, h3, r = np.empty(W1.shape[1]), np.empty(W2.shape[1]), np.empty(W3.shape[1]), np.empty(W4.shape[1])
    for m in range(M):
        out[m] = _ae_window(W[m].reshape(T * f), W1, b1, W2, b2, W3, b3, W4, b4, h1, h2, h3, r)
    return out


def ae_scores(fused: dict, W: np.ndarray) -> np.ndarray:
    """(M,) mean squared reconstruction error of each window of W (M, T, f) under the
    autoencoder ``fused`` (plugins/detectors/ae.py ``_fuse``)."""
    p = fused
    return _ae_scores(_c(W), _c(p["enc1.WT"]), _c(p["enc1.bias"]), _c(p["enc2.WT"]), _c(p["enc2.bias"]),
                      _c(p["dec1.WT"]), _c(p["dec1.bias"]), _c(p["out.WT"]), _c(p["out.bias"]))


# -- dagmm, lstm_dagmm and their mixture ---------------------------------------------------------
@njit(cache=True)
def _dagmm_window(v, W1, b1, W2, b2, W3, b3, W4, b4, h1, h3, r, z):
    """z = [z_c, relative distance, cosine similarity] of the flattened window v (T·f,)."""
    d = W2.shape[1]
    zc = z[:d]
    _affine(v, W1, b1, h1)
    _tanh_inplace(h1)
    _affine(h1, W2, b2, zc)
    _affine(zc, W3, b3, h3)
    _tanh_inplace(h3)
    _affine(h3, W4, b4, r)
    _reconstruction_features(v, r, z, d)


@njit(cache=True)
def _dagmm_z(W, W1, b1, W2, b2, W3, b3, W4, b4):
    M, T, f = W.shape
    out = np.empty((M, W2.shape[1] + 2))
    h1, h3, r = np.empty(W1.shape[1]), np.empty(W3.shape[1]), np.empty(W4.shape[1])
    for m in range(M):
        _dagmm_window(W[m].reshape(T * f), W1, b1, W2, b2, W3, b3, W4, b4, h1, h3, r, out[m])
    return out


def dagmm_z(fused: dict, W: np.ndarray) -> np.ndarray:
    """(M, latent + 2) z = [z_c, relative distance, cosine similarity] of each window of W
    (M, T, f) under DAGMM's compression network ``fused`` (plugins/detectors/dagmm.py)."""
    p = fused
    return _dagmm_z(_c(W), *(_c(p[k]) for k in ("W1", "b1", "W2", "b2", "W3", "b3", "W4", "b4")))


@njit(cache=True)
def _lstm_dagmm_window(x, eWx, eWh, eb, dWx, dWh, db, oW, ob, h, c, xp, xd, g, d, r, z):
    """z (H + 2,) of window x (T, f): the encoder's final hidden state z_c, then the
    reconstruction features of the decoder's output (it reads z_c at every step)."""
    T, f = x.shape
    H = h.shape[0]
    for j in range(H):
        h[j] = 0.0
        c[j] = 0.0
    _lstm_run(x, T, eWx, eWh, eb, h, c, d[:0], xp, g)  # the encoder's final hidden state is z_c
    for j in range(H):
        z[j] = h[j]
        h[j] = 0.0
        c[j] = 0.0
    _affine(z[:H], dWx, db, xd)  # the decoder reads z_c at every step: its input part once
    for s in range(T):
        _lstm_step(xd, dWh, h, c, g)
        _affine(h, oW, ob, r[s * f:(s + 1) * f])
    _reconstruction_features(x.reshape(T * f), r, z, H)


@njit(cache=True)
def _lstm_dagmm_z(W, eWx, eWh, eb, dWx, dWh, db, oW, ob):
    M, T, f = W.shape
    H = eWh.shape[0]
    out = np.empty((M, H + 2))
    h, c, xp, xd, g = np.empty(H), np.empty(H), np.empty(4 * H), np.empty(4 * H), np.empty(4 * H)
    d, r = np.empty((0, H)), np.empty(T * f)
    for m in range(M):
        _lstm_dagmm_window(W[m], eWx, eWh, eb, dWx, dWh, db, oW, ob, h, c, xp, xd, g, d, r, out[m])
    return out


def lstm_dagmm_z(fused: dict, W: np.ndarray) -> np.ndarray:
    """(M, hidden + 2) z of each window of W (M, T, f) under LSTM-DAGMM's compression
    network ``fused`` (plugins/detectors/lstm_dagmm.py)."""
    e, d = fused["enc"], fused["dec"]
    return _lstm_dagmm_z(_c(W), _c(e["Wx"]), _c(e["Wh"]), _c(e["b"]), _c(d["Wx"]), _c(d["Wh"]), _c(d["b"]),
                         _c(fused["out_W"]), _c(fused["out_b"]))


@njit(cache=True)
def _energy(z, log_phi, mu, L_inv, log_norm, a):
    """−log Σ_k exp(log φ_k + log_norm_k − ½ ‖L_k⁻¹ (z − µ_k)‖²), by log-sum-exp."""
    K, dim = mu.shape
    for k in range(K):
        q = 0.0
        for i in range(dim):
            s = 0.0
            for j in range(dim):
                s += L_inv[k, i, j] * (z[j] - mu[k, j])
            q += s * s
        a[k] = log_phi[k] + log_norm[k] - 0.5 * q
    top = a[0]
    for k in range(1, K):
        if a[k] > top:
            top = a[k]
    s = 0.0
    for k in range(K):
        s += math.exp(a[k] - top)
    return -(top + math.log(s))


@njit(cache=True)
def _mixture_energies(Z, log_phi, mu, L_inv, log_norm):
    M = Z.shape[0]
    out = np.empty(M)
    a = np.empty(mu.shape[0])
    for m in range(M):
        out[m] = _energy(Z[m], log_phi, mu, L_inv, log_norm, a)
    return out


def mixture_energies(mix: dict, Z: np.ndarray) -> np.ndarray:
    """(M,) sample energy −log Σ_k φ_k N(z; µ_k, Σ_k + ridge·I) of each row of Z (M, d)
    under ``fit_mixture``'s mixture (plugins/detectors/dagmm.py), by log-sum-exp."""
    return _mixture_energies(_c(Z), _c(mix["log_phi"]), _c(mix["mu"]), _c(mix["L_inv"]), _c(mix["log_norm"]))


# -- lstm_vae ------------------------------------------------------------------------------------
@njit(cache=True)
def _lstm_vae_window(x, Wf, Wx, b, oW, ob, lo, hi, h, c, xp, g, out):
    """The encoder and decoder LSTMs fused into one of 2H units, the decoder one step
    behind (``_fuse_lstm_vae``), then −log N(x_last | µ_x, exp(logvar_x))."""
    T, f = x.shape
    H2 = h.shape[0]
    H = H2 // 2
    for j in range(H2):
        h[j] = 0.0
        c[j] = 0.0
    for s in range(T + 1):
        if s < T:
            _affine(x[s], Wx, b, xp)
        else:
            for j in range(xp.shape[0]):
                xp[j] = b[j]
        _lstm_step(xp, Wf, h, c, g)
        if s == 0:  # the decoder starts one step later, from a zero state
            for j in range(H, H2):
                h[j] = 0.0
                c[j] = 0.0
    _affine(h[H:], oW, ob, out)
    total = 0.0
    for i in range(f):
        lv = min(max(out[f + i], lo), hi)
        d = x[T - 1, i] - out[i]
        total += d * d / math.exp(lv) + lv + LOG_2PI
    return 0.5 * total


@njit(cache=True)
def _lstm_vae_scores(W, Wf, Wx, b, oW, ob, lo, hi):
    M = W.shape[0]
    H2 = Wf.shape[0]
    res = np.empty(M)
    h, c, xp, g, out = np.empty(H2), np.empty(H2), np.empty(4 * H2), np.empty(4 * H2), np.empty(oW.shape[1])
    for m in range(M):
        res[m] = _lstm_vae_window(W[m], Wf, Wx, b, oW, ob, lo, hi, h, c, xp, g, out)
    return res


def lstm_vae_scores(fused: dict, W: np.ndarray, logvar_min: float, logvar_max: float) -> np.ndarray:
    """(M,) −log p(x_last | reconstruction) of each window of W (M, T, f) under the fused
    LSTM-VAE ``fused`` (plugins/detectors/lstm_vae.py ``_fuse_lstm_vae``), the decoder's
    log-variance clipped to [logvar_min, logvar_max]."""
    p = fused
    return _lstm_vae_scores(_c(W), _c(p["W"]), _c(p["Wx"]), _c(p["b"]), _c(p["out_W"]), _c(p["out_b"]),
                            float(logvar_min), float(logvar_max))


# -- slstm -----------------------------------------------------------------------------------------
@njit(cache=True)
def _slstm_window(x, n, aWx, aWh, ab, bWx, bWh, bb, oW, ob, h0, c0, h1, c1, xp0, g0, xp1, g1, seq, pred):
    """The prediction (n·f,) of the last n samples of window x (T, f) from the ones before:
    two stacked LSTM layers, a linear layer on the top one's last output."""
    T = x.shape[0]
    for j in range(h0.shape[0]):
        h0[j] = 0.0
        c0[j] = 0.0
    for j in range(h1.shape[0]):
        h1[j] = 0.0
        c1[j] = 0.0
    _lstm_run(x, T - n, aWx, aWh, ab, h0, c0, seq, xp0, g0)
    _lstm_run(seq, T - n, bWx, bWh, bb, h1, c1, seq[:0], xp1, g1)
    _affine(h1, oW, ob, pred)


@njit(cache=True)
def _slstm_batch(W, n, aWx, aWh, ab, bWx, bWh, bb, oW, ob, errors):
    """Predictions (M, n·f) of the windows' last n samples, or (``errors``) their errors
    x_{T−n+1…T} − x̂ (M, 1, n·f)."""
    M, T, f = W.shape
    H0, H1 = aWh.shape[0], bWh.shape[0]
    h0, c0, xp0, g0 = np.empty(H0), np.empty(H0), np.empty(4 * H0), np.empty(4 * H0)
    h1, c1, xp1, g1 = np.empty(H1), np.empty(H1), np.empty(4 * H1), np.empty(4 * H1)
    seq = np.empty((T - n, H0))
    pred = np.empty(n * f)
    out = np.empty((M, 1, n * f))
    for m in range(M):
        x = W[m]
        _slstm_window(x, n, aWx, aWh, ab, bWx, bWh, bb, oW, ob, h0, c0, h1, c1, xp0, g0, xp1, g1, seq, pred)
        if errors:
            for i in range(n * f):
                out[m, 0, i] = x[T - n + i // f, i % f] - pred[i]
        else:
            for i in range(n * f):
                out[m, 0, i] = pred[i]
    return out


def _slstm_call(fused: dict, W: np.ndarray, errors: bool) -> np.ndarray:
    a, b = fused["l0"], fused["l1"]
    return _slstm_batch(_c(W), int(fused["horizon"]), _c(a["Wx"]), _c(a["Wh"]), _c(a["b"]), _c(b["Wx"]),
                        _c(b["Wh"]), _c(b["b"]), _c(fused["out_W"]), _c(fused["out_b"]), errors)


def slstm_predictions(fused: dict, W: np.ndarray) -> np.ndarray:
    """(M, horizon, f) predictions of the last ``horizon`` samples of each window of W
    (M, T, f) from the ones before (plugins/detectors/slstm.py)."""
    return _slstm_call(fused, W, False).reshape(len(W), int(fused["horizon"]), np.shape(W)[2])


def slstm_errors(fused: dict, W: np.ndarray) -> np.ndarray:
    """(M, 1, horizon·f) prediction errors of the last ``horizon`` samples of each window."""
    return _slstm_call(fused, W, True)


# -- lstm_ed ---------------------------------------------------------------------------------------
@njit(cache=True)
def _lstm_ed_window(x, eWx, eWh, eb, dWx, dWh, db, oW, ob, h, c, xp, g, rec):
    """The scoring-time reconstruction rec (T, f) of window x: the encoder's final state
    starts the decoder, which reconstructs the window in reverse order from its own outputs."""
    T = x.shape[0]
    for j in range(h.shape[0]):
        h[j] = 0.0
        c[j] = 0.0
    _lstm_run(x, T, eWx, eWh, eb, h, c, rec[:0], xp, g)
    _affine(h, oW, ob, rec[T - 1])
    for i in range(T - 2, -1, -1):
        _affine(rec[i + 1], dWx, db, xp)
        _lstm_step(xp, dWh, h, c, g)
        _affine(h, oW, ob, rec[i])


@njit(cache=True)
def _lstm_ed_batch(W, eWx, eWh, eb, dWx, dWh, db, oW, ob, errors):
    """Reconstructions (M, T, f), or (``errors``) the errors |x − x'| (M, T, f)."""
    M, T, f = W.shape
    H = eWh.shape[0]
    h, c, xp, g = np.empty(H), np.empty(H), np.empty(4 * H), np.empty(4 * H)
    out = np.empty((M, T, f))
    for m in range(M):
        x = W[m]
        rec = out[m]
        _lstm_ed_window(x, eWx, eWh, eb, dWx, dWh, db, oW, ob, h, c, xp, g, rec)
        if errors:
            for s in range(T):
                for i in range(f):
                    rec[s, i] = abs(x[s, i] - rec[s, i])
    return out


def _lstm_ed_call(fused: dict, W: np.ndarray, errors: bool) -> np.ndarray:
    e, d = fused["enc"], fused["dec"]
    return _lstm_ed_batch(_c(W), _c(e["Wx"]), _c(e["Wh"]), _c(e["b"]), _c(d["Wx"]), _c(d["Wh"]), _c(d["b"]),
                          _c(fused["out_W"]), _c(fused["out_b"]), errors)


def lstm_ed_reconstructions(fused: dict, W: np.ndarray) -> np.ndarray:
    """(M, T, f) scoring-time reconstructions of the windows W (plugins/detectors/lstm_ed.py)."""
    return _lstm_ed_call(fused, W, False)


def lstm_ed_errors(fused: dict, W: np.ndarray) -> np.ndarray:
    """(M, T, f) reconstruction errors |x_i − x'_i| of the windows W."""
    return _lstm_ed_call(fused, W, True)


# -- the Gaussian error model (slstm, lstm_ed) -------------------------------------------------------
@njit(cache=True)
def _gaussian_nll_means(E, mean, L_inv_T, const):
    """(M,) mean over each window's n error vectors (E (M, n, k)) of −log N(e | µ, Σ):
    ½ ‖L⁻¹ (e − µ)‖² + const, d = (e − µ) L⁻ᵀ summed in the order of e's entries."""
    M, n, k = E.shape
    out = np.empty(M)
    d = np.empty(k)
    for m in range(M):
        total = 0.0
        for r in range(n):
            for j in range(k):
                d[j] = 0.0
            for i in range(k):
                di = E[m, r, i] - mean[i]
                for j in range(k):
                    d[j] += di * L_inv_T[i, j]
            q = 0.0
            for j in range(k):
                q += d[j] * d[j]
            total += 0.5 * q + const
        out[m] = total / n
    return out


def gaussian_nll_means(model: dict, E: np.ndarray) -> np.ndarray:
    """(M,) mean −log N(e | µ, Σ) over each window's error vectors E (M, n, k) under
    ``fit_gaussian``'s model (plugins/detectors/gaussian_error.py)."""
    return _gaussian_nll_means(_c(E), _c(model["mean"]), _c(np.asarray(model["L_inv"]).T), float(model["const"]))
