"""The Softbot window feature (plugins/features/softbot_window.py): its layout, padding,
Stäubli angle convention, speed, the stream against the batch, gaps and bad input."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from softbot_synthetic import RATE, lead_trial

from framework.errors import ConfigError, InvalidInput
from framework.testing import parametrize_with_checks
from framework.trial import Trial
from plugins.features.softbot_window import RAW_COLUMNS, SoftbotWindow, raw_signals, windows

TRIALS = [lead_trial(1, n=120), lead_trial(2, n=80, twist=False)]


@parametrize_with_checks([SoftbotWindow(), SoftbotWindow(window=3, differences=False)], trials=TRIALS)
def test_conformance(check):
    check()


def test_layout_440_step_major_padded():
    tr = TRIALS[0]
    x = SoftbotWindow().transform(tr)
    raw = raw_signals(tr)
    assert raw.shape == (len(tr), 20) and len(RAW_COLUMNS) == 20
    assert x.values.shape == (len(tr), 440)
    assert x.columns[0] == "tau1@-10" and x.columns[20] == "dtau1@-10" and x.columns[-1] == "dsettled@0"
    assert x.meta["window"] == 11 and x.meta["step_width"] == 40 and x.meta["classes"] == tr.meta["classes"]
    assert np.array_equal(x.sample_labels, tr.sample_labels)
    steps = x.values.reshape(len(tr), 11, 40)
    i = 50
    for k in range(11):  # step k is sample i - 10 + k
        assert np.array_equal(steps[i, k, :20], raw[i - 10 + k])
        assert np.allclose(steps[i, k, 20:], raw[i - 10 + k] - raw[i - 11 + k])
    # trial start: padded with the first sample, differences zero
    assert np.array_equal(steps[0, :, :20], np.repeat(raw[:1], 11, axis=0))
    assert not steps[0, :, 20:].any()
    assert np.array_equal(steps[3, :8, :20], np.repeat(raw[:1], 8, axis=0)) and not steps[3, :8, 20:].any()
    assert np.allclose(steps[3, 8, 20:], raw[1] - raw[0])


def test_without_differences_is_the_raw_half():
    tr = TRIALS[0]
    full = SoftbotWindow().transform(tr).values.reshape(len(tr), 11, 40)
    nd = SoftbotWindow(differences=False).transform(tr)
    assert nd.values.shape == (len(tr), 220) and nd.meta["step_width"] == 20
    assert np.array_equal(nd.values.reshape(len(tr), 11, 20), full[:, :, :20])


def test_rotation_is_staubli_xyz():
    """rx, ry, rz: about x, then the new y, then the new z: R = Rx(rx) Ry(ry) Rz(rz)."""
    tr = TRIALS[0]
    raw = raw_signals(tr)

    def rot(axis, a):
        c, s = np.cos(a), np.sin(a)
        return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
                "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
                "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]

    for i in (0, 40, 100):
        rx, ry, rz = raw[i, 15:18]
        R = rot("x", rx) @ rot("y", ry) @ rot("z", rz)
        assert np.allclose(R, Rotation.from_quat(tr["pose_B_E"][i, 3:]).as_matrix(), atol=1e-9)
    assert np.array_equal(raw[:, 12:15], tr["pose_B_E"][:, :3])


def test_speed_from_twist_or_positions():
    with_twist = lead_trial(3, n=200, twist=True)
    without = Trial(with_twist.t, {k: v for k, v in with_twist.signals.items() if k != "twist_B"}, "success",
                    meta=dict(with_twist.meta), sample_labels=with_twist.sample_labels)
    a, b = raw_signals(with_twist)[:, 18], raw_signals(without)[:, 18]
    assert np.allclose(a, np.linalg.norm(with_twist["twist_B"][:, :3], axis=1))
    assert b[0] == 0.0 and a.max() > 0.01
    assert np.max(np.abs(a[1:] - b[1:])) < 0.2 * a.max()  # a backward difference of the same motion


def test_stream_equals_batch_and_restarts_on_gaps():
    tr = TRIALS[0]
    keep = np.ones(len(tr), bool)
    keep[60:64] = False  # four missing samples: a gap of 0.2 s
    gapped = Trial(tr.t[keep], {k: v[keep] for k, v in tr.signals.items()}, "success", meta=dict(tr.meta),
                   sample_labels=tr.sample_labels[keep])
    feat = SoftbotWindow()
    batch = feat.transform(gapped)
    assert batch.meta["restarts"] == 1
    raw = raw_signals(gapped)
    stream = feat.stream(RATE)
    rows = np.array([stream.update(t, r) for t, r in zip(gapped.t, raw)])
    assert stream.restarts == 1
    assert np.array_equal(rows, batch.values)
    after = batch.values[60].reshape(11, 40)  # the first sample after the gap: a fresh window
    assert np.array_equal(after[:, :20], np.repeat(raw[60:61], 11, axis=0)) and not after[:, 20:].any()
    # without the gap the same stream would have mixed samples: the rows differ
    assert not np.array_equal(windows(raw)[60], batch.values[60])


def test_nan_refused():
    tr = TRIALS[0]
    bad = np.array(tr["tau"])
    bad[5, 2] = np.nan
    with pytest.raises(InvalidInput, match="tau"):
        SoftbotWindow().transform(Trial(tr.t, {**tr.signals, "tau": bad}, "success", meta=dict(tr.meta)))
    stream = SoftbotWindow().stream(RATE)
    row = raw_signals(tr)[0].copy()
    stream.update(0.0, row)
    row[3] = np.inf
    with pytest.raises(InvalidInput, match="NaN or inf"):
        stream.update(0.04, row)
    with pytest.raises(InvalidInput, match="raw signals"):
        windows(np.full((3, 20), np.nan))
    with pytest.raises(InvalidInput, match="increase"):
        stream.update(0.0, raw_signals(tr)[1])


def test_bad_params_and_wrong_widths():
    with pytest.raises(ConfigError, match="window"):
        SoftbotWindow(window=0).transform(TRIALS[0])
    with pytest.raises(ConfigError, match="differences"):
        SoftbotWindow(differences="yes").validate()
    with pytest.raises(ConfigError, match="rate"):
        SoftbotWindow().stream(0.0)
    tr = TRIALS[0]
    with pytest.raises(ConfigError, match="'tau' must have 5"):  # one torque per joint of q
        SoftbotWindow().transform(Trial(tr.t, {**tr.signals, "q": tr["q"][:, :5]}, "success"))
    with pytest.raises(ConfigError, match="'pose_B_E' must have 7"):
        SoftbotWindow().transform(Trial(tr.t, {**tr.signals, "pose_B_E": tr["pose_B_E"][:, :6]}, "success"))


def test_raw_row_of_one_sample_matches_raw_signals():
    from plugins.features.softbot_window import raw_row
    tr = TRIALS[0]
    raw = raw_signals(tr)
    for i in (0, 33, 119):
        speed = float(np.linalg.norm(tr["twist_B"][i, :3]))
        assert np.allclose(raw_row(tr["tau"][i], tr["q"][i], tr["pose_B_E"][i], tr["settled"][i], speed), raw[i],
                           rtol=0, atol=1e-12)
