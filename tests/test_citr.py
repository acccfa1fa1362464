"""The CITR feature (plugins/features/citr.py): rotation invariance of the feature on
whole trials, reconstruction of Z from its invariant, fingerprints, SSIM, the
nearest-fingerprint classifier, the rotation study, the stream against the batch, bad
input, the conformance suite and TPEM on CITR features. Synthetic trials only (made up
here: smooth motions and wrenches with noise, seeded)."""
from __future__ import annotations

import logging

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from framework.errors import ConfigError, InvalidInput
from framework.testing import check_feature, parametrize_with_checks
from framework.trial import Trial
from plugins.features.citr import (CITR, fingerprint, fingerprint_figure, gram, invariant, nearest_fingerprint,
                                   reconstruct, resample, rotation_figure, rotation_study, row_names, similarity)


def _trial(seed: int, n: int = 300, rate: float = 500.0, kind: str = "circle", label: str = "success",
           extra: dict | None = None) -> Trial:
    """A made-up execution: the end effector moves and turns smoothly in B with 10 µm
    position noise, under a wrench that depends on ``kind`` ('circle': drawing an arc
    with a growing push; 'press': a still tool pressing down ever harder)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    s = t / t[-1]
    amp = rng.uniform(0.8, 1.2)
    if kind == "circle":
        p = np.column_stack([0.05 * np.sin(2 * np.pi * s), 0.05 * (np.cos(2 * np.pi * s) - 1), -0.02 * s]) * amp
        rotvec = np.column_stack([0.3 * np.sin(np.pi * s), 0.2 * s, 0.4 * s ** 2]) * amp
        f = np.column_stack([2 * np.sin(3 * s), np.ones(n), -10 * s]) * amp
        tau = np.column_stack([0.1 * np.cos(s), 0.2 * s, 0.05 * np.ones(n)])
    else:
        p = np.column_stack([np.zeros(n), np.zeros(n), -0.002 * s])
        rotvec = np.zeros((n, 3)) + [0.0, np.pi, 0.0]
        f = np.column_stack([np.zeros(n), np.zeros(n), 20 * amp * np.clip(3 * s, 0, 1)])
        tau = np.zeros((n, 3))
    p = p + [0.5, 0.1, 0.3] + rng.normal(0, 1e-5, (n, 3))
    q = Rotation.from_rotvec(rotvec).as_quat()
    wrench = np.hstack([f + rng.normal(0, 0.2, (n, 3)), tau + rng.normal(0, 0.01, (n, 3))])
    signals = {"pose_B_E": np.hstack([p, q]), "wrench_B": wrench}
    signals.update(extra or {})
    meta = {"seed": seed, "rate": rate, "skill_frame": [0.5, 0.1, 0.25, 0.0, 0.0, 0.0, 1.0]}
    return Trial(t, signals, label, meta=meta)


def _turned(trial: Trial, R: Rotation, shift=(0.3, -1.0, 2.0)) -> Trial:
    """The same execution seen from a base frame turned by R (and moved by ``shift``):
    every position, orientation, vector and the skill frame's pose re-expressed."""
    pose, wrench = np.array(trial["pose_B_E"]), np.array(trial["wrench_B"])
    signals = {"pose_B_E": np.hstack([R.apply(pose[:, :3]) + shift, (R * Rotation.from_quat(pose[:, 3:])).as_quat()]),
               "wrench_B": np.hstack([R.apply(wrench[:, :3]), R.apply(wrench[:, 3:])])}
    if "twist_B" in trial.signals:
        tw = np.array(trial["twist_B"])
        signals["twist_B"] = np.hstack([R.apply(tw[:, :3]), R.apply(tw[:, 3:])])
    for k, v in trial.signals.items():
        signals.setdefault(k, np.array(v))
    sf = np.asarray(trial.meta["skill_frame"], float)
    meta = dict(trial.meta, skill_frame=[*(R.apply(sf[:3]) + shift), *(R * Rotation.from_quat(sf[3:])).as_quat()])
    return Trial(trial.t, signals, trial.label, trial.onset, meta)


def _with_twist(trial: Trial, seed: int) -> Trial:
    rng = np.random.default_rng(seed)
    tw = np.cumsum(rng.normal(0, 0.01, (len(trial.t), 6)), axis=0)
    return Trial(trial.t, {**trial.signals, "twist_B": tw, "grip": rng.uniform(0, 0.08, (len(trial.t), 1))},
                 trial.label, trial.onset, trial.meta)


# ---------------------------------------------------------------------------------------
# Invariance, the invariant, reconstruction
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("params", [{}, {"vectors": ["v", "w", "f", "t", "p"], "smoothing": 0.01},
                                    {"velocity": "twist", "scalars": ["grip"]}])
def test_feature_is_invariant_to_rotations_of_the_base_frame(params):
    trial = _with_twist(_trial(1), 2)
    feat = CITR(**params).fit([trial])
    x = feat.transform(trial).values
    z0 = feat.stack(trial)[1]
    for R in Rotation.random(6, random_state=np.random.default_rng(3)):
        turned = _turned(trial, R)
        assert not np.allclose(feat.stack(turned)[1], z0, atol=1e-3)  # the raw vectors did change
        np.testing.assert_allclose(feat.transform(turned).values, x, rtol=1e-9, atol=1e-9)


def test_invariant_is_the_upper_triangle_of_dot_products():
    rng = np.random.default_rng(0)
    Z = rng.normal(size=(7, 3, 4))
    x = invariant(Z)
    names = row_names(("v", "w", "f", "t"))
    assert names == ("v·v", "v·ω", "v·f", "v·τ", "ω·ω", "ω·f", "ω·τ", "f·f", "f·τ", "τ·τ")
    assert row_names(("f", "t"), ascii=True) == ("f.f", "f.t", "t.t")
    assert x.shape == (7, 10)
    col = {"v": 0, "ω": 1, "f": 2, "τ": 3}
    for k, name in enumerate(names):
        a, b = name.split("·")
        np.testing.assert_allclose(x[:, k], np.sum(Z[:, :, col[a]] * Z[:, :, col[b]], axis=1), rtol=1e-14)
    np.testing.assert_allclose(invariant(Z[0]), x[0])
    np.testing.assert_allclose(gram(x)[0], Z[0].T @ Z[0], rtol=1e-14)


def _procrustes(Z_rec, Z):
    """The orthogonal R nearest to mapping Z onto Z_rec."""
    u, _, vt = np.linalg.svd(Z_rec @ Z.T)
    return u @ vt


@pytest.mark.parametrize("case", ["full", "parallel", "two_vectors", "zero", "one_zero_column"])
def test_reconstruct_recovers_Z_up_to_an_orthogonal_transform(case):
    rng = np.random.default_rng(5)
    Z = rng.normal(size=(20, 3, 4))
    if case == "parallel":  # rank 1: every column along one direction
        Z = rng.normal(size=(20, 3, 1)) * rng.normal(size=(20, 1, 4))
    elif case == "two_vectors":
        Z = rng.normal(size=(20, 3, 2))
    elif case == "zero":
        Z = np.zeros((20, 3, 4))
    elif case == "one_zero_column":
        Z[:, :, 1] = 0.0
    m = Z.shape[2]
    for source in (invariant(Z), np.einsum("nki,nkj->nij", Z, Z)):
        Zr = reconstruct(source, m)
        assert Zr.shape == Z.shape
        G = np.einsum("nki,nkj->nij", Z, Z)
        np.testing.assert_allclose(np.einsum("nki,nkj->nij", Zr, Zr), G, rtol=1e-9, atol=1e-9)
        for zr, z in zip(Zr, Z):
            R = _procrustes(zr, z)
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
            np.testing.assert_allclose(R @ z, zr, atol=1e-7)


def test_reconstruct_clips_rounding_and_refuses_a_non_gram_matrix():
    z = np.array([[1.0, 2.0], [0.0, 0.0], [0.0, 0.0]])  # rank 1
    G = z.T @ z
    G_noisy = G + np.array([[0.0, 1e-13], [1e-13, 0.0]])  # tiny negative eigenvalue from rounding
    assert np.all(np.isfinite(reconstruct(G_noisy)))
    with pytest.raises(InvalidInput, match="not a Gram matrix"):
        reconstruct(np.array([[1.0, 0.0], [0.0, -1.0]]))
    with pytest.raises(InvalidInput, match="m\\(m\\+1\\)/2"):
        reconstruct(np.ones(4))


# ---------------------------------------------------------------------------------------
# Fingerprints and SSIM
# ---------------------------------------------------------------------------------------
def test_fingerprint_scales_each_row_to_its_peak():
    X = np.column_stack([np.linspace(0, 4, 50), -np.linspace(1, 3, 50), np.zeros(50),
                         np.sin(np.linspace(0, 6, 50)) * 0.01])
    fp = fingerprint(X)
    assert fp.shape == (4, 50)
    np.testing.assert_allclose(np.abs(fp).max(axis=1), [1, 1, 0, 1])
    np.testing.assert_allclose(fp[0], X[:, 0] / 4)
    np.testing.assert_allclose(fp[1], X[:, 1] / 3)  # sign kept: the row lies in [-1, -1/3]
    assert np.all(fp[2] == 0)  # a row that is zero throughout stays zero, no division
    assert fp.min() >= -1 and fp.max() <= 1


def test_fingerprint_edge_cases_are_explicit():
    with pytest.raises(InvalidInput, match="at least 2 samples"):
        fingerprint(np.ones((1, 10)))
    with pytest.raises(InvalidInput, match="at least 2 samples"):
        fingerprint(np.ones((0, 10)))
    bad = np.ones((5, 3))
    bad[2, 1] = np.nan
    with pytest.raises(InvalidInput, match="NaN"):
        fingerprint(bad)
    r = resample(fingerprint(np.column_stack([np.arange(11.0), np.arange(11.0) ** 2])), 21)
    assert r.shape == (2, 21)
    np.testing.assert_allclose(r[0], np.linspace(0, 1, 21))  # a linear row stays linear
    assert r[1, 0] == 0 and r[1, -1] == 1
    with pytest.raises(InvalidInput, match="width"):
        resample(r, 1)


def test_ssim_is_one_for_identical_fingerprints_and_lower_for_others():
    a = fingerprint(CITR().fit([_trial(1)]).transform(_trial(1)))
    near = fingerprint(CITR().fit([_trial(2)]).transform(_trial(2)))  # the same motion, other noise and amplitude
    far = fingerprint(CITR().fit([_trial(3, kind="press")]).transform(_trial(3, kind="press")))
    assert similarity(a, a) == pytest.approx(1.0, abs=1e-12)
    s_near, s_far = similarity(a, near), similarity(a, far)
    assert s_near < 1.0 and s_far < s_near
    with pytest.raises(InvalidInput, match="width"):
        similarity(a, a[:, :100])
    assert similarity(a, a[:, ::2], width=80) > 0.95


def test_nearest_fingerprint_classifies_synthetic_classes():
    fps, labels = [], []
    for i in range(6):
        kind = "circle" if i % 2 else "press"
        tr = _trial(10 + i, n=int(250 + 20 * i), kind=kind)
        fps.append(fingerprint(CITR().fit([tr]).transform(tr)))
        labels.append(kind)
    hits = 0
    for i in range(len(fps)):  # leave one out
        rest = [f for j, f in enumerate(fps) if j != i]
        rest_labels = [lab for j, lab in enumerate(labels) if j != i]
        ans = nearest_fingerprint(rest, rest_labels, fps[i], width=120)
        assert ans.scores.shape == (len(rest),) and ans.score == ans.scores.max()
        hits += ans.label == labels[i]
    assert hits == len(fps)


def test_figures_label_rows_and_panels():
    fp = fingerprint(CITR().fit([_trial(1)]).transform(_trial(1)))
    fig = fingerprint_figure(fp, ("v", "w", "f", "t"), duration=0.6, title="circle")
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_yticklabels()] == list(row_names(("v", "w", "f", "t")))
    assert len(fig.axes) == 2 and ax.get_xlim() == (0.0, 0.6)  # the image and its colour bar
    study = rotation_study(*_direction_free_classes(60, 0), n_rotations=5, rng=1)
    fig = rotation_figure(study, bins=50)
    titles = [a.get_title() for a in fig.axes if a.get_title()]
    assert titles == list(study.classes)
    assert len(fig.axes[0].patches) == 100  # 50 bins of each of the two series


# ---------------------------------------------------------------------------------------
# The rotation study
# ---------------------------------------------------------------------------------------
def _unit(rng, base, spread, n):
    d = base + rng.normal(0, spread, (n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _direction_free_classes(n: int, seed: int):
    """Samples Z (v, ω, f, τ) of three classes with the same magnitudes, different only
    in the angles between their vectors: 'push' (f along v, τ along ω), 'slide' (f across
    v), 'resist' (f against v, τ across ω). In the training frame each class also moves
    along its own directions, as a robot at a table would."""
    rng = np.random.default_rng(seed)
    ex, ey, ez = np.eye(3)
    Z, y = [], []
    for label, dv, dw, df, dt in (("push", ez, ex, ez, ex), ("slide", ex, ez, ey, ez), ("resist", ey, ey, -ey, ex)):
        v = _unit(rng, dv, 0.15, n) * rng.uniform(0.04, 0.06, (n, 1))
        w = _unit(rng, dw, 0.15, n) * rng.uniform(0.08, 0.12, (n, 1))
        f = _unit(rng, df, 0.15, n) * rng.uniform(8, 12, (n, 1))
        t = _unit(rng, dt, 0.15, n) * rng.uniform(0.4, 0.6, (n, 1))
        Z.append(np.stack([v, w, f, t], axis=2))
        y += [label] * n
    return np.concatenate(Z), np.array(y)


def test_rotation_study_invariant_flat_raw_varies():
    Z, y = _direction_free_classes(150, 0)
    Zt, yt = _direction_free_classes(100, 1)
    study = rotation_study(Z, y, n_rotations=40, rng=np.random.default_rng(7), test=(Zt, yt))
    assert study.classes == ("push", "resist", "slide")
    assert study.raw.shape == study.invariant.shape == (40, 3)
    # the invariant classifier sees the same x under every rotation
    assert np.all(np.ptp(study.invariant, axis=0) == 0)
    np.testing.assert_array_equal(study.invariant[0], study.invariant_unrotated)
    assert study.invariant.min() > 0.9
    # the raw one learned directions: right in the training frame, lost when turned
    assert study.raw_unrotated.min() > 0.9
    assert np.std(study.raw, axis=0).max() > 0.1
    assert study.raw.mean() < study.invariant.mean() - 0.2
    again = rotation_study(Z, y, n_rotations=40, rng=np.random.default_rng(7), test=(Zt, yt))
    np.testing.assert_array_equal(again.raw, study.raw)  # seeded
    with pytest.raises(InvalidInput, match="2 classes"):
        rotation_study(Z[:5], y[:5], n_rotations=2)


# ---------------------------------------------------------------------------------------
# Stream = batch, which vectors, bad input
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("params", [{}, {"smoothing": 0.005}, {"vectors": ["v", "w", "f", "t", "p"]},
                                    {"velocity": "twist", "scalars": ["grip"]}, {"vectors": ["t", "v"]}])
def test_stream_equals_batch(params):
    trial = _with_twist(_trial(4), 5)
    feat = CITR(**params).fit([trial])
    x = feat.transform(trial)
    stream = feat.stream(trial)
    assert stream.columns == x.columns == feat.columns_
    sig = {k: np.array(v) for k, v in trial.signals.items()}
    for rep in range(2):  # reset starts a new trial
        rows = np.array([stream.update(t, pose=sig["pose_B_E"][i], wrench=sig["wrench_B"][i],
                                       twist=sig["twist_B"][i], scalars=sig["grip"][i] if feat.scalars else None)
                         for i, t in enumerate(trial.t)])
        np.testing.assert_allclose(rows, x.values, rtol=1e-9, atol=1e-12)
        stream.reset()


def test_wrench_only_logs_use_f_and_tau(caplog):
    full = _trial(1)
    wrench_only = Trial(full.t, {"wrench_B": full["wrench_B"]}, "success", meta={"seed": 1})
    with caplog.at_level(logging.INFO, logger="plugins.features.citr"):
        feat = CITR().fit([wrench_only])
    assert feat.vectors_ == ("f", "t")
    assert "vectors f, τ (3 values)" in caplog.text
    x = feat.transform(wrench_only)
    assert x.columns == ("f.f", "f.t", "t.t") and x.meta["citr_vectors"] == ["f", "t"]
    np.testing.assert_allclose(x.values[:, 0], np.sum(full["wrench_B"][:, :3] ** 2, axis=1))
    # a trial set that mixes both: the vectors every trial has
    assert CITR().fit([full, wrench_only]).vectors_ == ("f", "t")
    feat = CITR().fit([full])
    assert feat.vectors_ == ("v", "w", "f", "t")
    assert feat.fit([wrench_only]).vectors_ == ("f", "t")  # a new fit decides afresh
    assert feat.requires == ("wrench_B",)
    with pytest.raises(ConfigError, match="pose_B_E"):
        CITR(vectors=["v", "f"]).transform(wrench_only)


def test_bad_input_names_the_channel():
    trial = _trial(1)
    feat = CITR().fit([trial])
    for signal, col, channel in (("wrench_B", 4, "wrench_B"), ("pose_B_E", 1, "pose_B_E"), ("pose_B_E", 5, "pose_B_E")):
        sig = {k: np.array(v) for k, v in trial.signals.items()}
        sig[signal][17, col] = np.inf if col == 5 else np.nan
        with pytest.raises(InvalidInput, match=f"{channel}.*sample 17"):
            feat.transform(Trial(trial.t, sig, "success", meta=trial.meta))
    short = {**trial.signals, "wrench_B": np.array(trial["wrench_B"])[:, :3]}
    with pytest.raises(InvalidInput, match="wrench_B"):
        feat.transform(Trial(trial.t, short, "success", meta=trial.meta))
    with pytest.raises(ConfigError, match="wrench_B"):
        feat.transform(Trial(trial.t, {"pose_B_E": trial["pose_B_E"]}, "success"))
    with pytest.raises(ConfigError, match="skill_frame"):
        CITR(vectors=["p"]).transform(Trial(trial.t, trial.signals, "success"))

    stream = feat.stream()
    pose, wrench = np.array(trial["pose_B_E"][0]), np.array(trial["wrench_B"][0])
    stream.update(0.0, pose, wrench)
    with pytest.raises(InvalidInput, match="no wrench_B.*f, t"):
        stream.update(0.002, pose)
    with pytest.raises(InvalidInput, match="no pose_B_E"):
        stream.update(0.002, wrench=wrench)
    with pytest.raises(InvalidInput, match="wrench_B .*NaN"):
        stream.update(0.002, pose, np.array([0, 0, np.nan, 0, 0, 0.0]))
    with pytest.raises(InvalidInput, match="pose_B_E .*NaN"):
        stream.update(0.002, np.full(7, np.nan), wrench)
    with pytest.raises(InvalidInput, match="7 values"):
        stream.update(0.002, pose[:3], wrench)
    with pytest.raises(InvalidInput, match="increase"):
        stream.update(0.0, pose, wrench)
    with pytest.raises(InvalidInput, match="not numbers"):
        stream.update(0.002, pose, ["a"] * 6)
    # a list is converted, and the bad samples above left the state as it was
    row = stream.update(float(trial.t[1]), list(trial["pose_B_E"][1]), list(trial["wrench_B"][1]))
    np.testing.assert_allclose(row, feat.transform(trial).values[1], rtol=1e-12)
    with pytest.raises(ConfigError, match="vectors"):
        CITR(vectors=["v", "q"]).validate()
    with pytest.raises(ConfigError, match="velocity"):
        CITR(velocity="imu").validate()


# ---------------------------------------------------------------------------------------
# Through the framework
# ---------------------------------------------------------------------------------------
@parametrize_with_checks([CITR(), CITR(vectors=["f", "t"], period=0.01)])
def test_conformance(check):
    check()


def test_conformance_on_our_trials():
    # the framework's synthetic trials carry no skill frame, which vector p needs; ours do
    check_feature(CITR(vectors=["v", "w", "f", "t", "p"], smoothing=0.01), trials=[_trial(i) for i in range(3)])


def test_tpem_on_citr_features_flags_a_force_anomaly():
    from framework import registry

    def anomalous(seed):
        tr = _trial(seed)
        w = np.array(tr["wrench_B"])
        w[150:, :3] += [0.0, 12.0, -12.0]  # an unexpected push from sample 150 on
        return Trial(tr.t, {**tr.signals, "wrench_B": w}, "obstructed", float(tr.t[150]), tr.meta)

    feat = CITR(vectors=["f", "t"]).fit([_trial(i) for i in range(12)])
    detector = registry.get("detector", "tpem")()
    detector.fit([feat.transform(_trial(i)) for i in range(12)])
    nominal = [detector.alarm(feat.transform(_trial(100 + i))).any() for i in range(4)]
    failed = [detector.alarm(feat.transform(anomalous(200 + i))) for i in range(4)]
    assert not any(nominal)
    assert all(a[150:].any() and not a[:140].any() for a in failed)
