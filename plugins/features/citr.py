"""Feature ``citr``: the coordinate-invariant task representation of "CITR: A
Coordinate-Invariant Task Representation for Robotic Manipulation", its task
fingerprints, their SSIM similarity and the paper's rotation study.

The method (the paper's definitions; this file's code):

- Per sample, 3-vectors measured at the end effector E with their axes in one static
  frame, the robot's base B: linear velocity ``v`` (m/s), angular velocity ``w`` = ω
  (rad/s), force ``f`` (N) and torque ``t`` = τ (N m), and optionally ``p`` (m), the
  tool's translation relative to the task object (the paper's "relative translations
  between task entities"; here E's position minus the origin of the trial's skill frame
  ``meta['skill_frame']``, both in B). They are stacked as the columns of
  Z = [z_1 ... z_m] (3 x m).
- The invariant ``x = H(Z) = vec(triu(Zᵀ Z))``: the m(m+1)/2 dot products z_i · z_j
  (i <= j, row by row of the upper triangle: v·v, v·ω, v·f, v·τ, ω·ω, ..., τ·τ; 10 for
  v, ω, f, τ). For any orthogonal R, (R Z)ᵀ (R Z) = Zᵀ Z: x does not depend on how the
  base frame is turned (a robot on a table, a wall or a ceiling). Frame-free scalar
  signals may be appended (``scalars``). Units: products of the vectors' SI units
  (m²/s², N², N m·rad/s, ...).
- ``reconstruct`` recovers Z up to a rotation (or reflection) from Zᵀ Z = Q Λ Qᵀ:
  Z_rec = Λ^½ Qᵀ (its 3 largest eigenpairs).
- The task fingerprint of a trial: X = [x_1 ... x_n] with each row divided by its
  largest absolute value, so every row lies in [-1, 1] (the paper's eqs. 8-11), drawn
  as a heat map with labelled rows; fingerprints are compared by SSIM after resampling
  to a common width, and a trial is classified as the class of the most similar
  labelled fingerprint.
- The rotation study (the paper's Fig. 7): logistic regression per sample, ignoring
  time, from raw Z (3m values) and from x (m(m+1)/2 values) to the task class, scored
  per class on the data turned by uniformly random rotations of the frame.

Where the vectors come from (this implementation's choices):

- f, τ: the trial's ``wrench_B`` (the wrench the environment exerts on the tool, force
  then moment about E, B axes).
- v, ω with ``velocity='pose'`` (the default): backward (causal) differences of
  ``pose_B_E``, v_i = (p_i - p_{i-1}) / (t_i - t_{i-1}) and ω_i = rotvec(R_i R_{i-1}ᵀ) /
  (t_i - t_{i-1}) (the base-frame, "spatial" angular velocity: R_i = exp([ω dt]) R_{i-1});
  the first sample has no predecessor and gets v = ω = 0 (the skills start at rest).
  Both are equivariant: a frame turned by R gives R v, R ω exactly (up to rounding).
  With ``velocity='twist'`` they are read from a ``twist_B`` signal (linear then
  angular velocity, B axes: UR RTDE's actual_TCP_speed, the TX90's twist).
- ``smoothing`` (s, optional): a causal first-order low-pass of v and ω, y_i = y_{i-1} +
  a_i (u_i - y_{i-1}) with a_i = dt_i / (smoothing + dt_i), y_0 = u_0; one scalar gain for
  all three components keeps it rotation-equivariant. Differences of a noisy pose are
  noisy; None (the default) leaves them raw.
- ``vectors=None`` (the default) uses what the trial has: f, τ (``wrench_B``, required)
  and v, ω where the trial has the velocity source (``pose_B_E`` or ``twist_B``). A
  wrench-only log therefore gives f·f, f·τ, τ·τ (3 values). ``fit`` fixes the vectors
  every training trial has (``vectors_``, row names in ``columns_``) and logs them at
  INFO; the FeatureSeq's ``meta['citr_vectors']`` names them for each trial.

Streaming: ``CITR.stream()`` returns a ``CITRStream`` whose ``update(t, pose=...,
wrench=..., twist=..., scalars=...)`` gives, sample by sample, exactly the rows of
``transform`` (with ``period=None``); its arithmetic is one compiled (numba) call,
``benchmarks/bench_citr.py`` measures it (target <= 5 µs per sample at 1 kHz).

Bad input: a trial without a signal a vector needs is refused with ConfigError naming
it (as every feature); a signal of the wrong shape, a NaN or infinite value, time stamps
that do not increase, or a streamed sample without a vector it needs raise
framework.errors.InvalidInput naming the channel (signal and vector) and the sample.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numba import njit
from numba.core.errors import NumbaError
from scipy.spatial.transform import Rotation

from framework.errors import ConfigError, InvalidInput
from framework.interfaces import Feature, FeatureGives, FeatureSeq
from framework.params import one_of, optional, positive
from framework.trial import Trial

log = logging.getLogger(__name__)

#: the vectors CITR can stack, in the order of Z's columns
VECTORS = ("v", "w", "f", "t", "p")
#: symbols of the vectors in row names (figures)
SYMBOLS = {"v": "v", "w": "ω", "f": "f", "t": "τ", "p": "p"}
#: what each vector is, for messages
MEANING = {"v": "linear velocity", "w": "angular velocity", "f": "force", "t": "torque",
           "p": "translation to the task object"}
#: SSIM window (samples, odd): see ``similarity``
SSIM_WINDOW = 3
#: SSIM data range: fingerprints lie in [-1, 1]
SSIM_DATA_RANGE = 2.0

_VID = {name: i for i, name in enumerate(VECTORS)}


# ---------------------------------------------------------------------------------------
# The invariant and its inverse
# ---------------------------------------------------------------------------------------
def n_values(m: int) -> int:
    """m(m+1)/2: the number of invariant values of m vectors."""
    return m * (m + 1) // 2


def _m_of(k: int) -> int:
    m = int(round((math.sqrt(8 * k + 1) - 1) / 2))
    if n_values(m) != k:
        raise InvalidInput(f"citr: {k} values are not m(m+1)/2 for any m (allowed: 1, 3, 6, 10, 15, ...)")
    return m


def invariant(Z: np.ndarray) -> np.ndarray:
    """x = vec(triu(Zᵀ Z)) of each sample: ``Z`` (N, 3, m) (or one (3, m)) -> (N, m(m+1)/2)
    (or (m(m+1)/2,)): the dot products z_i · z_j for i <= j, row by row of the upper
    triangle (the order of ``row_names``)."""
    Z = np.asarray(Z, float)
    single = Z.ndim == 2
    if single:
        Z = Z[None]
    if Z.ndim != 3 or Z.shape[1] != 3:
        raise InvalidInput(f"citr.invariant: Z must be (N, 3, m) or (3, m), got shape {np.shape(Z)}")
    m = Z.shape[2]
    iu = np.triu_indices(m)
    G = np.einsum("nki,nkj->nij", Z, Z)
    x = G[:, iu[0], iu[1]]
    return x[0] if single else x


def gram(x: np.ndarray, m: int | None = None) -> np.ndarray:
    """The symmetric Gram matrices Zᵀ Z (..., m, m) from invariant values ``x`` (..., m(m+1)/2)."""
    x = np.asarray(x, float)
    k = x.shape[-1]
    m = _m_of(k) if m is None else m
    if n_values(m) != k:
        raise InvalidInput(f"citr.gram: {k} values do not belong to m={m} vectors (that needs {n_values(m)})")
    iu = np.triu_indices(m)
    G = np.zeros(x.shape[:-1] + (m, m))
    G[..., iu[0], iu[1]] = x
    G[..., iu[1], iu[0]] = x
    return G


def reconstruct(xg: np.ndarray, m: int | None = None, tol: float = 1e-9) -> np.ndarray:
    """Z up to an orthogonal transform from its invariant: ``xg`` is x (..., m(m+1)/2) or
    the Gram matrix G = Zᵀ Z (..., m, m) (m given or inferred). Returns Z_rec (..., 3, m)
    with Z_recᵀ Z_rec = G and Z_rec = R Z for some orthogonal R (a rotation or a
    reflection: the Gram matrix cannot tell them apart).

    From the eigen-decomposition G = Q Λ Qᵀ (eigenvalues in decreasing order), Z_rec =
    Λ^½ Qᵀ restricted to the 3 largest eigenpairs (G of 3-vectors has rank <= 3). A
    rank-deficient G (parallel or zero vectors, fewer than 3 vectors) gives zero rows.
    Eigenvalues that rounding made slightly negative (down to -tol times the largest
    |eigenvalue|) are clipped to 0; a more negative one means G is no Gram matrix and
    raises InvalidInput. A G of rank > 3 (not from 3-vectors, e.g. a mean of Gram
    matrices) gets its best rank-3 approximation. A trailing square (m, m) is read as G
    unless ``m`` says otherwise (``m=4`` reads a (10, 10) array as ten x's)."""
    a = np.asarray(xg, float)
    square = a.ndim >= 2 and a.shape[-1] == a.shape[-2]
    if square and (m is None or m == a.shape[-1]):
        G = 0.5 * (a + np.swapaxes(a, -1, -2))
    else:
        G = gram(a, m)
    if not np.all(np.isfinite(G)):
        raise InvalidInput("citr.reconstruct: the invariant holds NaN or inf")
    m = G.shape[-1]
    lam, Q = np.linalg.eigh(G)  # ascending
    lam, Q = lam[..., ::-1], Q[..., ::-1]
    scale = np.maximum(np.abs(lam).max(axis=-1, keepdims=True), np.finfo(float).tiny)
    if np.any(lam < -tol * scale):
        worst = float((lam / scale).min())
        raise InvalidInput(f"citr.reconstruct: not a Gram matrix (an eigenvalue is {worst:.3g} times the largest; "
                           f"allowed down to -{tol:g})")
    lam = np.clip(lam, 0.0, None)
    r = min(3, m)
    Z = np.zeros(G.shape[:-2] + (3, m))
    Z[..., :r, :] = np.sqrt(lam[..., :r])[..., :, None] * np.swapaxes(Q[..., :, :r], -1, -2)
    return Z


def row_names(vectors: Sequence[str], ascii: bool = False) -> tuple[str, ...]:
    """Names of the invariant values of ``vectors`` (in Z's column order), in the order
    of ``invariant``: 'v·v', 'v·ω', ..., 'τ·τ'; with ``ascii`` 'v.v', 'v.w', ..., 't.t'
    (the FeatureSeq's column names)."""
    vectors = _check_vectors(vectors)
    sym = (lambda v: v) if ascii else SYMBOLS.get
    dot = "." if ascii else "·"
    return tuple(f"{sym(vectors[i])}{dot}{sym(vectors[j])}" for i in range(len(vectors))
                 for j in range(i, len(vectors)))


def _check_vectors(vectors) -> tuple[str, ...]:
    err = _vectors_rule(vectors)
    if err or vectors is None:
        raise ConfigError(f"citr: vectors {vectors!r} is not {err or 'a list of vectors'}")
    return tuple(vectors)


def _vectors_rule(v) -> str | None:
    if v is None:
        return None
    ok = isinstance(v, (list, tuple)) and len(v) > 0 and len(set(v)) == len(v) and all(s in VECTORS for s in v)
    return None if ok else (f"null (all the trial has) or a non-empty list of distinct names from "
                            f"{', '.join(VECTORS)} (v linear velocity, w angular velocity, f force, t torque, "
                            f"p translation to the task object)")


def _scalars_rule(v) -> str | None:
    ok = isinstance(v, (list, tuple)) and all(isinstance(s, str) and s for s in v) and len(set(v)) == len(v)
    return None if ok else "a list (possibly empty) of distinct names of one-column trial signals"


# ---------------------------------------------------------------------------------------
# Fingerprints and their similarity
# ---------------------------------------------------------------------------------------
def fingerprint(X) -> np.ndarray:
    """The task fingerprint (k, n) of a trial's invariant trajectory: ``X`` is (n, k),
    samples as rows (a FeatureSeq's ``values``, or the FeatureSeq itself); the result
    has one row per invariant value and one column per sample, each row divided by its
    largest absolute value so that it lies in [-1, 1] (the paper's eqs. 8-11).

    Edge cases, defined here: a row that is zero at every sample (max |x| = 0, e.g. v·ω
    of a tool that never turns) stays a row of zeros (no division); a trial of fewer than
    two samples has no fingerprint (InvalidInput: there is nothing to resample or
    compare); NaN or inf raises InvalidInput."""
    values = X.values if isinstance(X, FeatureSeq) else X
    a = np.asarray(values, float)
    if a.ndim != 2:
        raise InvalidInput(f"citr.fingerprint: X must be (n samples, k values), got shape {a.shape}")
    if a.shape[0] < 2:
        raise InvalidInput(f"citr.fingerprint: a fingerprint needs at least 2 samples, the trial has {a.shape[0]}")
    if not np.all(np.isfinite(a)):
        row = int(np.argwhere(~np.isfinite(a))[0][0])
        raise InvalidInput(f"citr.fingerprint: X holds NaN or inf (sample {row})")
    fp = a.T.copy()
    peak = np.abs(fp).max(axis=1)
    nz = peak > 0
    fp[nz] /= peak[nz, None]
    return fp


def resample(fp: np.ndarray, width: int) -> np.ndarray:
    """A fingerprint (k, n) resampled to (k, ``width``) columns by linear interpolation
    over the trial's normalised time [0, 1] (first and last samples kept), so trials of
    different lengths compare column by column. Values stay in [-1, 1]."""
    fp = np.asarray(fp, float)
    if not (isinstance(width, (int, np.integer)) and not isinstance(width, bool) and width >= 2):
        raise InvalidInput(f"citr.resample: width must be an integer >= 2, got {width!r}")
    if fp.ndim != 2 or fp.shape[1] < 2:
        raise InvalidInput(f"citr.resample: a fingerprint is (k rows, n >= 2 samples), got shape {fp.shape}")
    src = np.linspace(0.0, 1.0, fp.shape[1])
    dst = np.linspace(0.0, 1.0, int(width))
    return np.vstack([np.interp(dst, src, row) for row in fp])


def similarity(fp_a: np.ndarray, fp_b: np.ndarray, width: int | None = None, win_size: int = SSIM_WINDOW) -> float:
    """SSIM of two fingerprints, by scikit-image's ``structural_similarity``: 1 for
    identical fingerprints, lower the more they differ (it can reach -1).

    With ``width`` both are resampled to it first (``resample``); without, their shapes
    must agree. Settings: ``data_range=2`` (fingerprints lie in [-1, 1]); a uniform
    ``win_size`` x ``win_size`` window, 3 by default: a fingerprint has only 10 rows (3
    with a wrench alone), and a window spans that many neighbouring rows, so a small
    window keeps each row's own structure; the mean is taken over the full SSIM map
    (``full=True``; skimage's filters reflect the image at its borders) rather than
    skimage's mean over the interior, which would leave out the first and last
    (win_size-1)/2 rows (v·v and τ·τ) entirely."""
    from skimage.metrics import structural_similarity

    a, b = np.asarray(fp_a, float), np.asarray(fp_b, float)
    if width is not None:
        a, b = resample(a, width), resample(b, width)
    if a.shape != b.shape or a.ndim != 2:
        raise InvalidInput(f"citr.similarity: fingerprints of shapes {a.shape} and {b.shape} differ; "
                           "pass width= to resample both")
    if not (isinstance(win_size, int) and win_size >= 3 and win_size % 2 == 1):
        raise InvalidInput(f"citr.similarity: win_size must be an odd integer >= 3, got {win_size!r}")
    if min(a.shape) < win_size:
        raise InvalidInput(f"citr.similarity: fingerprints of shape {a.shape} are smaller than the "
                           f"{win_size} x {win_size} SSIM window")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise InvalidInput("citr.similarity: a fingerprint holds NaN or inf")
    _, smap = structural_similarity(a, b, data_range=SSIM_DATA_RANGE, win_size=win_size, full=True)
    return float(smap.mean())


@dataclass(frozen=True)
class Nearest:
    """The answer of ``nearest_fingerprint``: the predicted ``label``, the SSIM ``score``
    of the most similar fingerprint, its ``index`` and every similarity (``scores``)."""

    label: str
    score: float
    index: int
    scores: np.ndarray


def nearest_fingerprint(train_fps: Sequence[np.ndarray], train_labels: Sequence, fp: np.ndarray,
                        width: int | None = None, win_size: int = SSIM_WINDOW) -> Nearest:
    """Nearest-fingerprint classification: the class of the labelled fingerprint most
    similar (SSIM, ``similarity``) to ``fp``; ties go to the first. ``width`` resamples
    every fingerprint to a common width (needed where their lengths differ)."""
    train_fps = list(train_fps)
    train_labels = list(train_labels)
    if not train_fps or len(train_fps) != len(train_labels):
        raise InvalidInput(f"citr.nearest_fingerprint: needs labelled fingerprints, got {len(train_fps)} "
                           f"fingerprints and {len(train_labels)} labels")
    scores = np.array([similarity(f, fp, width=width, win_size=win_size) for f in train_fps])
    i = int(np.argmax(scores))
    return Nearest(train_labels[i], float(scores[i]), i, scores)


def fingerprint_figure(fp: np.ndarray, vectors: Sequence[str] | None = None, duration: float | None = None,
                       title: str = "", ax=None):
    """The fingerprint heat map (framework.plotting.labelled_heatmap): rows labelled
    v·v ... τ·τ (``row_names(vectors)``; ``vectors`` None: v, ω, f, τ, or numbered rows
    for another count), colour -1..1, time axis 0..``duration`` s (or sample index)."""
    from framework.plotting import labelled_heatmap

    fp = np.asarray(fp, float)
    if vectors is None:
        rows = row_names(("v", "w", "f", "t")) if fp.shape[0] == 10 else tuple(f"x{i}" for i in range(fp.shape[0]))
    else:
        rows = row_names(vectors) + tuple(f"s{i}" for i in range(fp.shape[0] - n_values(len(vectors))))
    return labelled_heatmap(fp, rows, extent=None if duration is None else (0.0, float(duration)),
                            xlabel="time (s)" if duration is not None else "sample",
                            colorbar_label="dot product, scaled to -1..1 per row (1)",
                            vmin=-1.0, vmax=1.0, cmap="coolwarm", title=title, ax=ax)


# ---------------------------------------------------------------------------------------
# The rotation study (the paper's Fig. 7)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RotationStudy:
    """Per-class accuracies (recall: the share of a class's samples predicted as that
    class) of the per-sample logistic regressions on raw Z and on x = H(Z), each row one
    random rotation of the test data's frame. ``raw``, ``invariant``: (n_rotations,
    n_classes); ``raw_unrotated``, ``invariant_unrotated``: (n_classes,) on the data as
    given; ``rotations``: (n_rotations, 4) quaternions (x, y, z, w) applied;
    ``invariant_model``, ``raw_model``: the fitted pipelines on x
    (``predict(invariant(Z))``) and on raw Z (``predict(Z.reshape(len(Z), -1))``)."""

    classes: tuple
    raw: np.ndarray
    invariant: np.ndarray
    raw_unrotated: np.ndarray
    invariant_unrotated: np.ndarray
    rotations: np.ndarray
    invariant_model: object = None
    raw_model: object = None


def per_class_accuracy(y_true: np.ndarray, y_pred: np.ndarray, classes) -> np.ndarray:
    """Per class of ``classes`` the share of its samples predicted as it (NaN for a class
    with no sample)."""
    return np.array([np.mean(y_pred[y_true == c] == c) if np.any(y_true == c) else np.nan for c in classes])


def rotation_study(Z_samples: np.ndarray, labels: Sequence, n_rotations: int = 1000,
                   rng: np.random.Generator | int | None = 0, test: tuple | None = None,
                   max_iter: int = 1000, C: float = 1.0) -> RotationStudy:
    """The paper's validation study. Two scikit-learn pipelines (standardisation, then
    multinomial logistic regression with ``C`` and ``max_iter``) are fitted per sample,
    ignoring time, on ``Z_samples`` (N, 3, m) with ``labels`` (N,): one on raw Z
    flattened (3m values, 12 for v, ω, f, τ), one on x = ``invariant(Z)`` (m(m+1)/2, 10).
    Both are then scored on the test samples (``test`` = (Z_test, labels_test); default
    the training samples themselves) turned by ``n_rotations`` rotations drawn uniformly
    (scipy ``Rotation.random`` seeded from ``rng``): the invariant classifier sees the
    same x under every rotation (its accuracies stay flat up to rounding), the raw one
    sees other numbers. Returns per-class accuracies per rotation (``RotationStudy``)."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    Z = np.asarray(Z_samples, float)
    y = np.asarray(labels)
    if Z.ndim != 3 or Z.shape[1] != 3 or len(y) != len(Z):
        raise InvalidInput(f"citr.rotation_study: Z_samples must be (N, 3, m) with N labels, got {Z.shape} "
                           f"and {len(y)} labels")
    if not np.all(np.isfinite(Z)):
        raise InvalidInput("citr.rotation_study: Z_samples holds NaN or inf")
    if not (isinstance(n_rotations, (int, np.integer)) and n_rotations >= 1):
        raise InvalidInput(f"citr.rotation_study: n_rotations must be an integer >= 1, got {n_rotations!r}")
    classes = tuple(np.unique(y).tolist())
    if len(classes) < 2:
        raise InvalidInput(f"citr.rotation_study: needs at least 2 classes, got {classes}")
    Zt, yt = (Z, y) if test is None else (np.asarray(test[0], float), np.asarray(test[1]))
    if Zt.ndim != 3 or Zt.shape[1:] != Z.shape[1:] or len(yt) != len(Zt):
        raise InvalidInput(f"citr.rotation_study: test samples must be (N, 3, {Z.shape[2]}) with N labels, "
                           f"got {Zt.shape} and {len(yt)} labels")

    def model():
        return make_pipeline(StandardScaler(), LogisticRegression(C=C, max_iter=max_iter))

    raw_model = model().fit(Z.reshape(len(Z), -1), y)
    inv_model = model().fit(invariant(Z), y)
    rots = Rotation.random(int(n_rotations), random_state=rng)
    mats = rots.as_matrix()
    raw = np.empty((len(mats), len(classes)))
    inv = np.empty_like(raw)
    for r, R in enumerate(mats):
        Zr = np.einsum("ij,njm->nim", R, Zt)
        raw[r] = per_class_accuracy(yt, raw_model.predict(Zr.reshape(len(Zr), -1)), classes)
        inv[r] = per_class_accuracy(yt, inv_model.predict(invariant(Zr)), classes)
    return RotationStudy(
        classes=classes, raw=raw, invariant=inv,
        raw_unrotated=per_class_accuracy(yt, raw_model.predict(Zt.reshape(len(Zt), -1)), classes),
        invariant_unrotated=per_class_accuracy(yt, inv_model.predict(invariant(Zt)), classes),
        rotations=rots.as_quat(),
        invariant_model=inv_model,
        raw_model=raw_model,
    )


def rotation_figure(study: RotationStudy, title: str = "", bins: int = 50):
    """The Fig. 7 histograms of a study: one panel per class, the per-class accuracy over
    the rotations of the raw and of the invariant classifier, ``bins`` bins on [0, 1]
    (framework.plotting.histograms_figure)."""
    from framework.plotting import histograms_figure

    panels = {str(c): {"raw Z": study.raw[:, i], "invariant x": study.invariant[:, i]}
              for i, c in enumerate(study.classes)}
    return histograms_figure(panels, bins=bins, value_range=(0.0, 1.0),
                             xlabel="per-class accuracy (share of samples)", ylabel="rotations (count)", title=title)


# ---------------------------------------------------------------------------------------
# The compiled per-sample step (stream) and its batch helpers
# ---------------------------------------------------------------------------------------
@njit(cache=True)
def _lowpass(t, u, tc):
    """Causal first-order low-pass of the rows of ``u`` (N, 3): y_0 = u_0, y_i = y_{i-1} +
    a (u_i - y_{i-1}), a = dt / (tc + dt)."""
    y = np.empty_like(u)
    for c in range(u.shape[1]):
        y[0, c] = u[0, c]
    for i in range(1, u.shape[0]):
        dt = t[i] - t[i - 1]
        a = dt / (tc + dt)
        for c in range(u.shape[1]):
            y[i, c] = y[i - 1, c] + a * (u[i, c] - y[i - 1, c])
    return y


@njit(cache=True)
def _finite(a):
    for i in range(a.shape[0]):
        if not np.isfinite(a[i]):
            return False
    return True


# the stream's one state array (float64): what _step reads and writes at these offsets
_SEEN, _TPREV, _PPREV, _QPREV, _VF, _WF = 0, 1, 2, 5, 9, 12   # velocity state
_TWIST, _TC, _ORIGIN, _M, _SEL = 15, 16, 17, 20, 21              # configuration (sel: up to 5 vector ids)
_Z = 26                                                          # scratch: the columns v, w, f, t, p (3 x 5)
_STATE = _Z + 15


@njit(cache=True)
def _step(st, t, pose, wrench, twist, scal, out):
    """One sample: fills ``out`` with x then the scalars; returns 0, or the channel of a
    bad value: 1 t, 2 pose, 3 wrench, 4 twist, 5 scalars (NaN or inf), 6 time not
    increasing, 7 zero quaternion, 8-11 the shape of pose, wrench, twist, scalars,
    12 the length of ``out``. ``st``: the state and configuration at the offsets above;
    the stream's vectors' ids are st[_SEL:_SEL + m] (0 v, 1 w, 2 f, 3 t, 4 p)."""
    m = int(st[_M])
    use_twist = st[_TWIST] > 0.5
    tc = st[_TC]
    need_vel = False
    need_pose = False
    need_wrench = False
    for i in range(m):
        vid = int(st[_SEL + i])
        if vid <= 1:
            need_vel = True
        elif vid == 4:
            need_pose = True
        else:
            need_wrench = True
    if not np.isfinite(t):
        return 1
    seen = st[_SEEN] > 0.5
    dt = t - st[_TPREV]
    if seen and not dt > 0.0:
        return 6
    pose_in = need_pose or (need_vel and not use_twist)
    if pose_in and pose.shape[0] != 7:
        return 8
    if need_wrench and wrench.shape[0] != 6:
        return 9
    if need_vel and use_twist and twist.shape[0] != 6:
        return 10
    if out.shape[0] != m * (m + 1) // 2 + scal.shape[0]:
        return 12
    if need_wrench and not _finite(wrench):
        return 3
    if pose_in and not _finite(pose):
        return 2
    if need_vel and use_twist and not _finite(twist):
        return 4
    if not _finite(scal):
        return 5
    z = _Z
    if need_vel:
        if use_twist:
            for c in range(3):
                st[z + 5 * c] = twist[c]
                st[z + 5 * c + 1] = twist[3 + c]
        else:
            qx, qy, qz, qw = pose[3], pose[4], pose[5], pose[6]
            nq = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
            if nq == 0.0:
                return 7
            qx, qy, qz, qw = qx / nq, qy / nq, qz / nq, qw / nq
            if seen:
                for c in range(3):
                    st[z + 5 * c] = (pose[c] - st[_PPREV + c]) / dt
                # r = q conj(q_prev): the turn since the previous sample, base axes
                px, py, pz, pw = -st[_QPREV], -st[_QPREV + 1], -st[_QPREV + 2], st[_QPREV + 3]
                rx = qw * px + qx * pw + qy * pz - qz * py
                ry = qw * py - qx * pz + qy * pw + qz * px
                rz = qw * pz + qx * py - qy * px + qz * pw
                rw = qw * pw - qx * px - qy * py - qz * pz
                if rw < 0.0:
                    rx, ry, rz, rw = -rx, -ry, -rz, -rw
                sn = math.sqrt(rx * rx + ry * ry + rz * rz)
                k = 2.0 * math.atan2(sn, rw) / sn if sn > 1e-12 else 2.0 / rw
                st[z + 1] = k * rx / dt
                st[z + 6] = k * ry / dt
                st[z + 11] = k * rz / dt
            else:
                for c in range(3):
                    st[z + 5 * c] = 0.0
                    st[z + 5 * c + 1] = 0.0
            for c in range(3):
                st[_PPREV + c] = pose[c]
            st[_QPREV], st[_QPREV + 1], st[_QPREV + 2], st[_QPREV + 3] = qx, qy, qz, qw
        if tc > 0.0:
            if seen:
                a = dt / (tc + dt)
                for c in range(3):
                    st[_VF + c] += a * (st[z + 5 * c] - st[_VF + c])
                    st[_WF + c] += a * (st[z + 5 * c + 1] - st[_WF + c])
            else:
                for c in range(3):
                    st[_VF + c] = st[z + 5 * c]
                    st[_WF + c] = st[z + 5 * c + 1]
            for c in range(3):
                st[z + 5 * c] = st[_VF + c]
                st[z + 5 * c + 1] = st[_WF + c]
    if need_wrench:
        for c in range(3):
            st[z + 5 * c + 2] = wrench[c]
            st[z + 5 * c + 3] = wrench[3 + c]
    if need_pose:
        for c in range(3):
            st[z + 5 * c + 4] = pose[c] - st[_ORIGIN + c]
    k = 0
    for i in range(m):
        a_ = int(st[_SEL + i])
        for j in range(i, m):
            b_ = int(st[_SEL + j])
            out[k] = st[z + a_] * st[z + b_] + st[z + 5 + a_] * st[z + 5 + b_] + st[z + 10 + a_] * st[z + 10 + b_]
            k += 1
    for i in range(scal.shape[0]):
        out[k + i] = scal[i]
    st[_SEEN] = 1.0
    st[_TPREV] = t
    return 0


_EMPTY = np.zeros(0)
_ND = np.ndarray
_CODES = {1: "the time stamp is NaN or inf", 2: "pose_B_E (v, w or p) holds NaN or inf",
          3: "wrench_B (f, t) holds NaN or inf", 4: "twist_B (v, w) holds NaN or inf",
          5: "a scalar holds NaN or inf", 6: "time stamps must increase", 7: "pose_B_E has a zero quaternion",
          8: "pose_B_E must have 7 values (position, quaternion x y z w)", 9: "wrench_B must have 6 values",
          10: "twist_B must have 6 values", 11: "wrong number of scalars", 12: "wrong output length"}


class CITRStream:
    """The per-sample (online) form of a CITR feature: ``update(t, ...)`` takes one
    sample's time (s) and the signals its vectors need, ``pose`` (7,) = ``pose_B_E``,
    ``wrench`` (6,) = ``wrench_B``, ``twist`` (6,) = ``twist_B``, ``scalars`` (s,)
    (float64 arrays; other array-likes are converted), and returns its feature row (k,),
    a new array equal to the row of ``CITR.transform`` (period None). ``vectors`` are
    used in the order v, w, f, t, p; ``scalars`` names the scalars (the last columns).
    The velocity state (previous pose, low-pass) carries over between calls; ``reset``
    starts a new trial.
    A missing signal, a wrong shape, NaN/inf or a time that does not increase raises
    InvalidInput naming the channel. The arithmetic and the checks are one compiled
    call (``_step``)."""

    def __init__(self, vectors: Sequence[str], velocity: str = "pose", smoothing: float | None = None,
                 scalars: Sequence[str] = (), origin=None):
        self.vectors = tuple(v for v in VECTORS if v in _check_vectors(vectors))
        twist = velocity == "twist"
        vel = bool({"v", "w"} & set(self.vectors))
        self._needs_pose = "p" in self.vectors or (vel and not twist)
        self._needs_wrench = bool({"f", "t"} & set(self.vectors))
        self._needs_twist = vel and twist
        self.n_scalars = len(scalars)
        self.columns = row_names(self.vectors, ascii=True) + tuple(scalars)
        self._k = len(self.columns)
        cfg = np.zeros(_STATE)
        cfg[_TWIST] = float(twist)
        cfg[_TC] = float(smoothing or 0.0)
        cfg[_ORIGIN:_ORIGIN + 3] = np.zeros(3) if origin is None else np.asarray(origin, float).reshape(3)
        cfg[_M] = len(self.vectors)
        cfg[_SEL:_SEL + len(self.vectors)] = [_VID[v] for v in self.vectors]
        self._cfg = cfg
        self.reset()

    def reset(self) -> None:
        """Forget the previous samples (a new trial starts)."""
        self._st = self._cfg.copy()

    def _missing(self, t, what: str, needed: str):
        raise InvalidInput(f"citr stream at t={t}: the sample has no {what} (needed for {needed})")

    def update(self, t: float, pose=None, wrench=None, twist=None, scalars=None) -> np.ndarray:
        if pose is None:
            if self._needs_pose:
                self._missing(t, "pose_B_E", ", ".join(v for v in self.vectors if v in ("v", "w", "p")))
            pose = _EMPTY
        if wrench is None:
            if self._needs_wrench:
                self._missing(t, "wrench_B", ", ".join(v for v in self.vectors if v in ("f", "t")))
            wrench = _EMPTY
        if twist is None:
            if self._needs_twist:
                self._missing(t, "twist_B", "v, w")
            twist = _EMPTY
        if scalars is None:
            if self.n_scalars:
                self._missing(t, "scalars", f"{self.n_scalars} scalars")
            scalars = _EMPTY
        out = np.empty(self._k)
        if (type(pose) is not _ND or type(wrench) is not _ND or type(twist) is not _ND or type(scalars) is not _ND
                or pose.ndim != 1 or wrench.ndim != 1 or twist.ndim != 1 or scalars.ndim != 1):
            try:  # not 1-D arrays: converted (slower); the compiled step takes 1-D arrays of any dtype
                pose, wrench, twist, scalars = (np.ascontiguousarray(a, dtype=float).reshape(-1)
                                                for a in (pose, wrench, twist, scalars))
            except (TypeError, ValueError) as exc:
                raise InvalidInput(f"citr stream at t={t}: a sample is not numbers ({exc})") from None
        try:
            code = _step(self._st, t, pose, wrench, twist, scalars, out)
        except (TypeError, NumbaError) as exc:
            raise InvalidInput(f"citr stream at t={t}: a sample is not numbers ({type(exc).__name__})") from None
        if code:
            if code == 12:
                raise InvalidInput(f"citr stream at t={t}: {self.n_scalars} scalars expected")
            raise InvalidInput(f"citr stream at t={t}: {_CODES[code]}")
        return out


# ---------------------------------------------------------------------------------------
# The feature plugin
# ---------------------------------------------------------------------------------------
class CITR(Feature):
    """Sequence feature (N, m(m+1)/2 + s): CITR's invariant x = vec(triu(Zᵀ Z)) of the
    end-effector vectors ``vectors`` (subset of v, w, f, t, p; None: f, t and, where the
    trial has its velocity source, v, w), then the one-column signals ``scalars``.
    Z's columns are in the order v, w, f, t, p whatever the order of ``vectors``;
    columns 'v.v', 'v.w', ..., 't.t' (``row_names(vectors, ascii=True)``), then the
    scalars' names. ``velocity``: 'pose' (differences of pose_B_E) or 'twist' (the
    trial's twist_B); ``smoothing`` (s): causal low-pass of v, w; ``period`` (s):
    resample x linearly onto 0, period, ... (None keeps the samples; only then the
    stream equals the batch). See the module docstring for the definitions."""

    param_rules = {"vectors": _vectors_rule, "velocity": one_of("pose", "twist"), "smoothing": optional(positive),
                   "scalars": _scalars_rule, "period": optional(positive)}

    def __init__(self, vectors: tuple[str, ...] | None = None, velocity: str = "pose",
                 smoothing: float | None = None, scalars: tuple[str, ...] = (), period: float | None = None):
        self.vectors = vectors
        self.velocity = velocity
        self.smoothing = smoothing
        self.scalars = scalars
        self.period = period

    # -- which vectors ----------------------------------------------------------------
    @property
    def _velocity_signal(self) -> str:
        return "twist_B" if self.velocity == "twist" else "pose_B_E"

    def _signals_for(self, vectors) -> list[str]:
        out = []
        if {"v", "w"} & set(vectors):
            out.append(self._velocity_signal)
        if "p" in vectors and "pose_B_E" not in out:
            out.append("pose_B_E")
        if {"f", "t"} & set(vectors):
            out.append("wrench_B")
        return out

    def gives(self) -> FeatureGives:
        return FeatureGives("sequence")

    @property
    def requires(self) -> tuple[str, ...]:
        vecs = getattr(self, "vectors_", None) or self.vectors
        base = ["wrench_B"] if vecs is None else self._signals_for(vecs)
        return tuple(base) + tuple(self.scalars)

    def vectors_for(self, trial: Trial) -> tuple[str, ...]:
        """The vectors this feature uses on ``trial``: the fitted ``vectors_``, the given
        ``vectors``, or (unfitted, ``vectors`` None) f, t plus v, w where the trial has
        the velocity source."""
        fitted = getattr(self, "vectors_", None)
        if fitted is not None:
            return fitted
        if self.vectors is not None:
            return tuple(v for v in VECTORS if v in self.vectors)
        have = (("v", "w") if self._velocity_signal in trial.signals else ()) + ("f", "t")
        return have

    def fit(self, trials: Sequence[Trial]) -> "CITR":
        """Fix the vectors every training trial has (``vectors_``) and the column names
        (``columns_``); logs them."""
        self.validate()
        trials = list(trials)
        self.__dict__.pop("vectors_", None)  # a new fit decides afresh
        if self.vectors is not None:
            vecs = tuple(v for v in VECTORS if v in self.vectors)
        else:
            for tr in trials:
                self.check_trial(tr)
            common = set(("v", "w", "f", "t"))
            for tr in trials:
                common &= set(self.vectors_for(tr))
            vecs = tuple(v for v in VECTORS if v in common)
        self.vectors_ = vecs
        self.columns_ = row_names(vecs, ascii=True) + tuple(self.scalars)
        log.info("citr: vectors %s (%d values) from %s%s", ", ".join(SYMBOLS[v] for v in vecs), n_values(len(vecs)),
                 ", ".join(self._signals_for(vecs)), f", scalars {', '.join(self.scalars)}" if self.scalars else "")
        return self

    # -- the vectors of a trial -------------------------------------------------------
    def _signal(self, trial: Trial, name: str, cols: int, for_: str) -> np.ndarray:
        if name not in trial.signals:
            raise ConfigError(f"feature 'citr' needs signal {name} for {for_}; the trial has "
                              f"{', '.join(trial.signals) or 'none'}")
        a = np.array(trial[name], dtype=float)
        if a.ndim != 2 or a.shape[1] != cols or a.shape[0] != len(trial.t):
            raise InvalidInput(f"citr: signal {name} ({for_}) must be (N={len(trial.t)}, {cols}), got {a.shape}")
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.argwhere(bad)[0][0])
            raise InvalidInput(f"citr: signal {name} ({for_}) holds NaN or inf at sample {i} (t={trial.t[i]:.6g} s)")
        return a

    def stack(self, trial: Trial) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """(t (N,) s from the first sample, Z (N, 3, m), the vectors of Z's columns) of
        ``trial``: the raw vectors behind the invariant (what ``rotation_study`` takes)."""
        vecs = self.vectors_for(trial)
        for s in self._signals_for(vecs):
            if s not in trial.signals:
                raise ConfigError(f"feature 'citr' needs signal {s} for "
                                  f"{', '.join(v for v in vecs if s in self._signals_for((v,)))}; "
                                  f"the trial has {', '.join(trial.signals) or 'none'}")
        t = np.asarray(trial.t, float)
        if not np.all(np.isfinite(t)):
            raise InvalidInput("citr: the trial's time stamps hold NaN or inf")
        if len(t) > 1 and not np.all(np.diff(t) > 0):
            i = int(np.argwhere(~(np.diff(t) > 0))[0][0]) + 1
            raise InvalidInput(f"citr: the trial's time stamps must increase (sample {i})")
        n = len(t)
        cols = {}
        if {"v", "w"} & set(vecs):
            if self.velocity == "twist":
                tw = self._signal(trial, "twist_B", 6, "v, w")
                v, w = tw[:, :3].copy(), tw[:, 3:6].copy()
            else:
                pose = self._signal(trial, "pose_B_E", 7, "v, w")
                if np.any(np.linalg.norm(pose[:, 3:7], axis=1) == 0):
                    raise InvalidInput("citr: signal pose_B_E (v, w) has a zero quaternion")
                v, w = np.zeros((n, 3)), np.zeros((n, 3))
                if n > 1:
                    dt = np.diff(t)[:, None]
                    v[1:] = np.diff(pose[:, :3], axis=0) / dt
                    R = Rotation.from_quat(pose[:, 3:7])
                    w[1:] = (R[1:] * R[:-1].inv()).as_rotvec() / dt
            if self.smoothing:
                v, w = _lowpass(t, v, float(self.smoothing)), _lowpass(t, w, float(self.smoothing))
            cols["v"], cols["w"] = v, w
        if {"f", "t"} & set(vecs):
            wr = self._signal(trial, "wrench_B", 6, "f, t")
            cols["f"], cols["t"] = wr[:, :3], wr[:, 3:6]
        if "p" in vecs:
            pose = self._signal(trial, "pose_B_E", 7, "p")
            cols["p"] = pose[:, :3] - self._origin(trial)
        Z = np.stack([cols[v] for v in vecs], axis=2) if vecs else np.zeros((n, 3, 0))
        return t - t[0], Z, vecs

    @staticmethod
    def _origin(trial: Trial) -> np.ndarray:
        sf = trial.meta.get("skill_frame")
        if sf is None:
            raise ConfigError("feature 'citr': vector p (translation to the task object) needs the trial's "
                              "meta['skill_frame'] (pose of the task object's frame in B); the trial has none")
        sf = np.asarray(sf, float)
        if sf.shape != (7,) or not np.all(np.isfinite(sf)):
            raise ConfigError(f"trial meta 'skill_frame' must be a pose of 7 finite numbers, got {sf!r}")
        return sf[:3]

    def transform(self, trial: Trial) -> FeatureSeq:
        self.check_trial(trial)
        t, Z, vecs = self.stack(trial)
        if not vecs:
            raise ConfigError("feature 'citr': no vector to use (the training trials share none)")
        parts = [invariant(Z)]
        for s in self.scalars:
            parts.append(self._signal(trial, s, 1, f"scalar {s}"))
        values = np.hstack(parts)
        columns = row_names(vecs, ascii=True) + tuple(self.scalars)
        if self.period is not None and len(t) > 1:
            t_new = np.arange(0.0, t[-1] + 1e-9, self.period)
            if not (len(t_new) == len(t) and np.allclose(t_new, t, rtol=0, atol=1e-9)):
                values = np.column_stack([np.interp(t_new, t, values[:, c]) for c in range(values.shape[1])])
                t = t_new
        log.debug("citr: trial %s: vectors %s", trial.meta.get("seed"), ", ".join(vecs))
        meta = {**trial.meta, "citr_vectors": list(vecs), "citr_velocity": self.velocity}
        return FeatureSeq(t=t, values=values, columns=columns, label=trial.label, onset=trial.onset, meta=meta)

    def stream(self, trial: Trial | None = None, origin=None) -> CITRStream:
        """The per-sample form (``CITRStream``) of this feature with its fitted or given
        vectors (or those of ``trial``); for vector p, ``origin`` (3, m in B) or
        ``trial``'s skill-frame origin."""
        if getattr(self, "vectors_", None) is None and self.vectors is None and trial is None:
            raise ConfigError("citr.stream: fit the feature, set vectors or pass a trial, so the vectors are known")
        vecs = self.vectors_for(trial) if trial is not None or self.vectors is not None else self.vectors_
        if "p" in vecs and origin is None:
            if trial is None:
                raise ConfigError("citr.stream: vector p needs origin= (the task object's position in B) or a trial")
            origin = self._origin(trial)
        return CITRStream(vecs, self.velocity, self.smoothing, tuple(self.scalars), origin)
