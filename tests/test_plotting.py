"""The figures a paper reader sees: units on the axes, a legend that groups trials, text
that reads (framework.plotting), inspected on the matplotlib Figure objects."""
import matplotlib.text
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from framework.interfaces import FeatureSeq
from framework.plotting import (MIN_FONT_PT, confusion_figure, heatmap_figure, histograms_figure, hose_figure,
                                lines_figure, plt, run_title, unit_of, with_unit)
from plugins.detectors.tpem import TPEM
from plugins.features.skill_frame import COLUMNS


def _texts(fig):
    return [t for t in fig.findobj(matplotlib.text.Text) if t.get_visible() and t.get_text().strip()]


def _small_text(fig):
    return [(t.get_text(), t.get_fontsize()) for t in _texts(fig) if t.get_fontsize() < MIN_FONT_PT]


def _legend_labels(fig):
    return [t.get_text() for leg in fig.legends + [a.get_legend() for a in fig.axes if a.get_legend()]
            for t in leg.get_texts()]


def _seq(rng, label="success", onset=None, push=0.0, seed=0):
    m = 120
    t = np.arange(m) * 0.01
    pos = 1e-3 * np.sin(t)[:, None] + rng.normal(0, 1e-4, (m, 3))
    quat = Rotation.from_rotvec(rng.normal(0, 0.01, (m, 3))).as_quat()
    wrench = np.sin(t)[:, None] + rng.normal(0, 0.1, (m, 6))
    if onset is not None:
        wrench[t >= onset, 2] += push
    return FeatureSeq(t, np.hstack([pos, quat, wrench]), COLUMNS, (3,), label, onset, {"seed": seed})


@pytest.fixture(scope="module")
def hose():
    rng = np.random.default_rng(0)
    det = TPEM(k=3.0, l=3, segment_duration=0.1).fit([_seq(rng, seed=i) for i in range(8)])
    ok, bad = _seq(rng, seed=100), _seq(rng, "blocked", onset=0.6, push=50.0, seed=101)
    fig = hose_figure(det, [ok, bad], n_train=8, title=run_title("tpem hose", {"task": "peg", "robot": "franka",
                                                                               "backend": "pybullet"},
                                                                 "k=3, l=3", {"success": 8},
                                                                 {"success": 1, "blocked": 1}))
    yield det, fig
    plt.close(fig)


def test_hose_axes_carry_units_and_explain_the_orientation_scores(hose):
    det, fig = hose
    panels = [a for a in fig.axes if a.get_visible() and a.axison]
    assert len(panels) == len(det.channels_) == 12
    ylabels = {a.get_title().split(":")[0]: a.get_ylabel() for a in panels}
    assert ylabels["x"] == "x (m)" and ylabels["fz"] == "fz (N)" and ylabels["mx"] == "mx (N·m)"
    for name in ("q_err_x", "q_err_y", "q_err_z"):
        assert ylabels[name].startswith("|z| = |error| / σ")
    assert all(a.get_xlabel() == "time in skill (s)" for a in panels[-3:])
    assert "|z| = |orientation error| / σ" in fig._suptitle.get_text()


def test_hose_band_of_a_score_never_goes_below_zero(hose):
    det, fig = hose
    for a in fig.axes:
        if a.get_title().startswith("q_err"):
            assert a.get_ylim()[0] == 0.0
            band = [p for p in a.patches]
            assert band and min(p.get_extents().y0 for p in band) >= a.transData.transform((0, 0))[1] - 1e-6


def test_hose_legend_groups_trials_names_the_onset_and_shows_no_seed(hose):
    _, fig = hose
    labels = _legend_labels(fig)
    assert "training mean ± 3σ (n=8)" in labels
    assert "successful test" in labels and "failed test (blocked)" in labels
    assert "failed test, onset" in labels and "failed test, first alarm" in labels
    assert not any("seed" in lab for lab in labels)
    assert len(fig.legends) == 1  # one legend for the figure, not one per panel
    title = fig._suptitle.get_text()
    assert "k=3, l=3" in title and "peg task" in title and "train 8 success" in title
    assert not _small_text(fig)


def test_confusion_figure_says_rows_are_normalised_and_shows_counts():
    m = np.array([[8, 2], [1, 9], [0, 5]])
    fig = confusion_figure(m, ["success", "blocked", "no_peg"], title="tpem (k=4, l=20), peg task\ntrials: test 25")
    ax = fig.axes[0]
    assert "rows normalised" in ax.get_xlabel() and ax.get_xlabel().startswith("verdict")
    cells = [t.get_text() for t in ax.texts]
    assert "8\n(80 %)" in cells and "0\n(0 %)" in cells and "5\n(100 %)" in cells
    assert [t.get_text() for t in ax.get_yticklabels()] == ["success (n=10)", "blocked (n=10)", "no_peg (n=5)"]
    assert "k=4, l=20" in ax.get_title()
    assert not _small_text(fig)
    plt.close(fig)


def test_every_shared_figure_reads_at_the_smallest_font():
    figs = [
        heatmap_figure(np.arange(6.0).reshape(2, 3), [3, 4], [5, 10, 20], "k", "l (samples)", "t",
                       colorbar_label="false alarms (%)"),
        histograms_figure({"a": {"raw": [0.1, 0.2], "invariant": [0.5, 0.6]}, "b": {"raw": [0.3], "invariant": [0.9]}},
                          value_range=(0, 1), xlabel="accuracy", title="t"),
        lines_figure({"p": {"series": {"train": ([1, 2], [0.5, 0.6]), "validation": ([1, 2], [0.4, 0.5])},
                            "xlabel": "epoch", "ylabel": "accuracy"}}, "t"),
        confusion_figure(np.eye(12, dtype=int), [f"c{i}" for i in range(12)], [f"c{i}" for i in range(12)]),
    ]
    for fig in figs:
        assert not _small_text(fig)
        plt.close(fig)
    assert figs[0].axes[1].get_ylabel() == "false alarms (%)"  # the colour bar names its unit


@pytest.mark.parametrize("name,unit", [("x", "m"), ("fy", "N"), ("mz", "N·m"), ("tx", "N·m"), ("|f|", "N"),
                                       ("wrench_B[1]", "N"), ("wrench_B[4]", "N·m"), ("ft_E[5]", "N·m"),
                                       ("pose_B_E[2]", "m"), ("q[0]", "rad"), ("dq[3]", "rad/s"),
                                       ("tau_ext[2]", "N·m"), ("tactile_left.std", "Pa"), ("q_err_x", "rad"),
                                       ("vx", "m/s"), ("wz", "rad/s"), ("angle", "rad"),
                                       ("force_tangential", "N"), ("q3", "rad"), ("tau6", "N·m")])
def test_units_follow_the_framework_names(name, unit):
    assert unit_of(name) == unit and with_unit(name) == f"{name} ({unit})"


def test_a_name_without_a_known_unit_gets_none_not_a_guess():
    assert unit_of("v.v") is None and with_unit("v.v") == "v.v"


def test_run_title_says_what_was_run():
    title = run_title("tpem", {"task": "peg", "robot": "franka", "backend": "pybullet"}, "k=4, l=20",
                      {"success": 20}, {"success": 10, "blocked": 10})
    assert title == ("tpem (k=4, l=20), peg task, franka on pybullet\n"
                     "trials: train 20 success; test 20 (10 success, 10 blocked)")
    assert run_title("forest", {"task": "rec", "robot": "recorded", "backend": "-", "dataset": "rec"}) == \
        "forest, dataset rec"
