"""Recorded logs as users have them (issue 17, items 1, 6-10): the layout detected
without `format`, phase files optional unless the detector follows phases, labels over
the path relative to the dataset root, protocol keys for datasets, CSV time in two
columns or as date-time strings, bag topics the defaults cannot read listed, and UCI
description files skipped by their content. Every fixture is written here."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from framework.errors import ConfigError
from framework.experiment import run_experiment
from plugins.datasets import importers as imp
from test_baxter_bags import write_baxter_bag
from test_importers import uci_block, wrench_rows, write_csv
from test_recorded import WRENCH_HEADER, _compose, make, table_dataset

FT_FILES = {"ft.txt": {"signal": "wrench_B", "columns": [1, 2, 3, 4, 5, 6]}}


def ft_trial(d: Path, n=60, rate=200.0, seed=0, phases: str | None = "approach 0\ncontact 0.1\nretract 0.2\n",
             step=None):
    """A folder-per-trial F/T log at 200 Hz (time, then six wrench columns) with a
    phase-start file."""
    d.mkdir(parents=True, exist_ok=True)
    rows = wrench_rows(n, rate, seed=seed, step=step)
    (d / "ft.txt").write_text("\n".join(" ".join(f"{v:.9g}" for v in r) for r in rows) + "\n")
    if phases is not None:
        (d / "phases.txt").write_text(phases)
    return rows


def ft_dataset(root: Path, n_ok=6, n_bad=3, empty_phases_in=None) -> Path:
    for i in range(n_ok):
        ft_trial(root / "success" / f"t{i:02d}", seed=i)
    for i in range(n_bad):
        ft_trial(root / "failure" / f"t{i:02d}", seed=50 + i, step=0.15)
    if empty_phases_in:
        (root / empty_phases_in / "phases.txt").write_text("")
    return root


# ---------------------------------------------------------------------------------------
# 1. the layout is detected and said; format is asked for only when ambiguous
# ---------------------------------------------------------------------------------------
def test_layouts_are_detected_and_named(tmp_path, caplog):
    from plugins.datasets.recorded import detect_layout

    ft_dataset(tmp_path / "ft", 2, 1)
    fmt, what = detect_layout(tmp_path / "ft")
    assert fmt == "folder" and what.startswith("3 trial folders (e.g. failure/t00 holding ft.txt, phases.txt)")
    # without dataset.files the message says what was found and what to add
    with pytest.raises(ConfigError, match=r"found 3 trial folders .* the folder layout needs dataset.files"):
        make(path=str(tmp_path / "ft")).load()
    ds = make(path=str(tmp_path / "ft"), files=FT_FILES, label_map={"^success/": "success", "^failure/": "collision"})
    with caplog.at_level(logging.INFO):
        assert len(ds.load()) == 3
    assert ds.detected_ == "format folder (detected: dataset.files set)"

    table_dataset(tmp_path / "tables", 2, 1)
    assert detect_layout(tmp_path / "tables") == ("table", "3 tables")
    ds = make(path=str(tmp_path / "tables"), default_label="success")
    with caplog.at_level(logging.INFO):
        assert len(ds.load()) == 3
    assert ds.detected_ == "format table (detected: 3 tables)" and "found 3 tables under" in caplog.text

    write_baxter_bag(tmp_path / "bags" / "success" / "a.bag", 0, n=10)
    assert detect_layout(tmp_path / "bags") == ("rosbag", "1 ROS bags")
    (tmp_path / "uci").mkdir()
    (tmp_path / "uci" / "lp1.data").write_text(uci_block("normal") + uci_block("collision", seed=1))
    (tmp_path / "uci" / "robot.txt").write_text("1. Title: Robot Execution Failures\n\n2. Sources: ...\n")
    assert detect_layout(tmp_path / "uci") == ("uci", "1 UCI data files")

    # bags beside CSV tables: ambiguous, so format is asked for, naming what is there
    write_csv(tmp_path / "bags" / "export" / "a.csv", WRENCH_HEADER, wrench_rows(10).tolist())
    with pytest.raises(ConfigError, match=r"ambiguous \(rosbag: 1 \(e.g. success/a.bag\); table: 1 \(e.g. export/a.csv\)\); "
                                          r"set dataset.format to one of rosbag, table"):
        make(path=str(tmp_path / "bags"), default_label="success").load()
    assert len(make(path=str(tmp_path / "bags"), format="table", default_label="success").load()) == 1


# ---------------------------------------------------------------------------------------
# 6. an empty phase file drops a trial only for a detector that follows phases
# ---------------------------------------------------------------------------------------
def _ft_experiment(root, *extra):
    labels = "[['^success/',success],['^failure/',collision]]"
    return _compose(["dataset=recorded", f"dataset.path={root}", "dataset.files={ft.txt:wrench_B}",
                     "dataset.phases_file=phases.txt", f"dataset.label_map={labels}", "feature=signals",
                     "feature.period=0.005", "detector.l=3", "detector.segment_duration=0.01",
                     "protocol.train.success=4", "tracking=none", "figures=false", *extra])


def test_an_empty_phase_file_keeps_the_trial_unless_the_detector_follows_phases(tmp_path):
    root = ft_dataset(tmp_path / "ft", 6, 3, empty_phases_in="failure/t01")
    out = run_experiment(_ft_experiment(root))
    assert out["metrics"]["trials_read"] == 9 and out["metrics"]["trials_skipped"] == 0  # the failed trial is kept
    assert out["metrics"]["n_failed"] == 3 and out["metrics"]["missed_failures_count"] == 0
    with pytest.warns(UserWarning, match=r"left out 1 trial\(s\) without phases: failure/t01: detector 'tpem' needs "
                                         r"phases: phases.txt: empty phases file"):
        out = run_experiment(_ft_experiment(root, "detector.align=phases"))
    assert out["metrics"]["n_failed"] == 2 and out["metrics"]["trials_skipped"] == 1
    with pytest.raises(ConfigError, match=r"1 trial\(s\) lack what detector 'tpem' needs \(dataset.strict=true\): "
                                          r"failure/t01"):
        run_experiment(_ft_experiment(root, "detector.align=phases", "dataset.strict=true"))


# ---------------------------------------------------------------------------------------
# 7. labels over the relative path; protocol keys for datasets
# ---------------------------------------------------------------------------------------
def test_labels_match_the_relative_path_not_the_file_name(tmp_path):
    for i in range(2):
        write_baxter_bag(tmp_path / "succes" / f"run_{i:02d}.bag", i, n=10)  # misspelled folder
        write_baxter_bag(tmp_path / "failure" / f"baxter_success_{i:02d}.bag", 10 + i, n=10)
    labels = {"^succes/": "success", "^failure/": "failure"}
    trials = make(path=str(tmp_path), label_map=labels).load()
    got = {t.meta["name"]: t.label for t in trials}
    assert got == {"failure/baxter_success_00.bag": "failure", "failure/baxter_success_01.bag": "failure",
                   "succes/run_00.bag": "success", "succes/run_01.bag": "success"}
    # the part to match: the file name, the folder or a path component
    by_name = {t.meta["name"]: t.label for t in make(path=str(tmp_path), label_map={"success": "success"},
                                                      label_from="name", default_label="failure").load()}
    assert by_name["failure/baxter_success_00.bag"] == "success" and by_name["succes/run_00.bag"] == "failure"
    for how in ("folder", 0, -2):
        got = {t.meta["name"]: t.label for t in make(path=str(tmp_path), label_map={"^succes$": "success", "^failure$": "failure"},
                                                      label_from=how).load()}
        assert got["failure/baxter_success_00.bag"] == "failure" and got["succes/run_01.bag"] == "success"
    with pytest.raises(ConfigError, match="label_from='parent' is invalid; allowed: null, one of path, name, folder"):
        make(path=str(tmp_path), label_from="parent").validate()


def test_protocol_train_failure_needs_no_plus_and_test_counts_are_refused(tmp_path):
    table_dataset(tmp_path, 8, 4)
    labels = "[['^success/',success],['^failure/',collision]]"
    base = ["dataset=recorded", f"dataset.path={tmp_path}", f"dataset.label_map={labels}", "feature=signals",
            "feature.signals=[wrench_B]", "feature.period=0.01", "detector=svm", "protocol.train.success=4",
            "tracking=none", "figures=false"]
    # `failure` (no `+`) draws from every failed label: here `collision`
    out = run_experiment(_compose(base + ["protocol.train.failure=2"]))
    assert out["metrics"]["n_failed"] == 2 and out["metrics"]["n_successful"] == 4
    with pytest.raises(ConfigError, match=r"protocol.test=\{'success': 20, 'failure': 3\} does not apply to dataset "
                                          r"'recorded': its test trials are every trial not drawn for training"):
        run_experiment(_compose(base + ["protocol.train.failure=2", "protocol.test.failure=3"]))


# ---------------------------------------------------------------------------------------
# 8. CSV time in two columns and as date-time strings
# ---------------------------------------------------------------------------------------
def test_csv_time_in_seconds_and_nanoseconds_and_as_datetimes(tmp_path):
    rows = wrench_rows(20, 200.0)
    ns = 1_700_000_000 * 10**9 + np.round(rows[:, 0] * 1e9).astype(np.int64) + 123
    sec_rows = [[int(n // 10**9), int(n % 10**9), *r[1:]] for n, r in zip(ns, rows)]
    write_csv(tmp_path / "pair" / "a.csv", ["secs", "nsecs"] + WRENCH_HEADER[1:], sec_rows)
    tr = make(path=str(tmp_path / "pair"), time_column=["secs", "nsecs"], default_label="success").load()[0]
    assert np.allclose(tr.t, rows[:, 0], rtol=0, atol=1e-12) and tr.meta["rate"] == pytest.approx(200.0)
    assert np.allclose(tr["wrench_B"], rows[:, 1:])  # secs and nsecs are not signals

    stamps = [f"2024-03-01 12:00:{s:09.6f}" for s in 5 + rows[:, 0]]
    write_csv(tmp_path / "dt" / "a.csv", ["time"] + WRENCH_HEADER[1:], [[s, *r[1:]] for s, r in zip(stamps, rows)])
    tr = make(path=str(tmp_path / "dt"), time_format="%Y-%m-%d %H:%M:%S.%f", default_label="success").load()[0]
    assert np.allclose(tr.t, rows[:, 0], rtol=0, atol=1e-9)
    iso = [s.replace(" ", "T") + "+01:00" for s in stamps]
    write_csv(tmp_path / "iso" / "a.csv", ["time"] + WRENCH_HEADER[1:], [[s, *r[1:]] for s, r in zip(iso, rows)])
    assert np.allclose(make(path=str(tmp_path / "iso"), time_format="ISO8601", default_label="success").load()[0].t,
                       rows[:, 0], atol=1e-9)
    # a cell that does not parse is named; the pair and a format exclude each other
    with open(tmp_path / "dt" / "a.csv", "a") as fh:
        fh.write("yesterday,1,2,3,4,5,6\n")
    ds = make(path=str(tmp_path / "dt"), time_format="%Y-%m-%d %H:%M:%S.%f", default_label="success", strict=True)
    with pytest.raises(Exception, match=r"time cell 'yesterday' at line 22, column 'time' does not match time_format"):
        ds.load()
    with pytest.raises(ConfigError, match="exclude each other"):
        make(path=str(tmp_path), time_column=["secs", "nsecs"], time_format="ISO8601").validate()


def test_folder_files_with_epoch_pair_stamps_share_one_clock(tmp_path):
    """Two files of a folder trial stamped in epoch [secs, nsecs] join on one clock, and
    the phase file (epoch seconds) lands on it."""
    d = tmp_path / "t1"
    d.mkdir()
    base = 1_700_000_000
    t = np.arange(40) / 200.0
    (d / "ft.txt").write_text("".join(f"{base + int(x)} {round((x % 1) * 1e9)} 1 2 3 4 5 6\n" for x in t))
    (d / "grip.txt").write_text("".join(f"{base + int(x)} {round((x % 1) * 1e9)} 0.5\n" for x in t[10::2]))
    (d / "phases.txt").write_text(f"a {base}.0\nb {base}.1\n")
    ds = make(path=str(tmp_path), files={"ft.txt": "wrench_B", "grip.txt": "grip"}, time_column=[0, 1],
              phases_file="phases.txt", default_label="success")
    tr = ds.load()[0]
    assert tr.t[0] == 0 and len(tr) == 29 and tr.meta["phases"] == [["a", 0.0], ["b", pytest.approx(0.05)]]


# ---------------------------------------------------------------------------------------
# 9. bag topics of types the defaults cannot read are listed with their types
# ---------------------------------------------------------------------------------------
def test_unread_bag_topics_are_listed_with_their_types(tmp_path, caplog):
    write_baxter_bag(tmp_path / "success" / "a.bag", 0, n=10)
    write_baxter_bag(tmp_path / "success" / "b.bag", 1, n=10)
    ds = make(path=str(tmp_path), default_label="success")
    with caplog.at_level(logging.WARNING):
        trials = ds.load()
    assert set(trials[0].signals) == {"wrench_B"}
    note = ("topics not read (no default signal for their type): /robot/limb/right/endpoint_state "
            "(baxter_core_msgs/msg/EndpointState, in 2 of 2 bags)")
    assert ds.notes_[0].startswith(note) and note in caplog.text


# ---------------------------------------------------------------------------------------
# 10. UCI description files are skipped by content, with a clear reason
# ---------------------------------------------------------------------------------------
def test_uci_description_file_is_ignored_by_its_content(tmp_path):
    (tmp_path / "lp1.data").write_text(uci_block("normal") + uci_block("collision", seed=1))
    (tmp_path / "robot.txt").write_text("1. Title: Robot Execution Failures\n\n2. Source Information\n"
                                        "   -- Creator: L. Seabra Lopes\n3. Number of instances: 463\n")
    (tmp_path / "lp9.txt").write_text("normal\n1 2 3\n")  # a broken data file stays a bad file
    ds = make(path=str(tmp_path), strict=False)
    trials = ds.load()
    assert len(trials) == 2 and ds.detected_ == "format uci (detected: 1 UCI data files)"
    assert ds.ignored_ == [("robot.txt", "not UCI data by its content: 0 of 4 lines are rows of integers (a UCI file is "
                                         "blocks of a class-name line and 15 rows of 6 integers); it begins "
                                         "'1. Title: Robot Execution Failures'")]
    assert [n for n, _ in ds.skipped_] == ["lp9.txt#0"]
    assert f"ignored robot.txt: {ds.ignored_[0][1]}" in ds.notes_
    assert imp.uci_not_data(uci_block("normal")) is None
