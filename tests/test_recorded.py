"""The `recorded` dataset: both layouts and every importer through config, labels,
manifests, phases, units, the skip summary, strict mode, and whole experiments on the
recorded trials (in process and through the CLI)."""
from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from scipy.spatial.transform import Rotation

from framework import registry
from framework.cli import CONF_DIR
from framework.errors import ConfigError, CorruptFileError
from framework.experiment import build, run_experiment
from plugins.datasets.recorded import Recorded
from test_importers import franka_states, uci_block, wrench_rows, write_bag, write_csv, write_rtde

WRENCH_HEADER = ["t"] + [f"wrench_B[{i}]" for i in range(6)]


def _compose(overrides):
    registry.register_configs(CONF_DIR)
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose("config", overrides=overrides)


def make(**kw) -> Recorded:
    ds = Recorded(**kw)
    ds.plugin_name = "recorded"
    return ds


POSE_HEADER = WRENCH_HEADER + [f"pose_B_E[{i}]" for i in range(7)]


def pose_wrench_rows(n=60, rate=100.0, seed=0, step=None):
    """t, wrench (6) and an end-effector pose (7) moving down 1 cm while turning slowly."""
    rows = wrench_rows(n, rate, seed=seed, step=step)
    rng = np.random.default_rng(seed + 7)
    s = np.arange(n) / n
    pos = np.column_stack([0.4 + 0 * s, 0 * s, 0.3 - 0.01 * s]) + rng.normal(0, 1e-4, (n, 3))
    quat = Rotation.from_rotvec(np.column_stack([np.pi + 0 * s, 0 * s, 0.1 * s])).as_quat()
    return np.column_stack([rows, pos, quat])


def table_dataset(root: Path, n_ok=8, n_bad=4, rate=100.0, n=60, pose=False) -> Path:
    """success/ and failure/ folders of CSV tables; failures get a force step at 0.3 s."""
    rows, header = (pose_wrench_rows, POSE_HEADER) if pose else (wrench_rows, WRENCH_HEADER)
    for i in range(n_ok):
        write_csv(root / "success" / f"run{i:02d}.csv", header, rows(n, rate, seed=i).tolist())
    for i in range(n_bad):
        write_csv(root / "failure" / f"run{i:02d}.csv", header, rows(n, rate, seed=100 + i, step=0.3).tolist())
    return root


LABELS = {"^success/": "success", "^failure/": "collision"}  # over the path relative to dataset.path


# ---------------------------------------------------------------------------------------
# table layout
# ---------------------------------------------------------------------------------------
def test_table_layout_labels_from_parent_folders(tmp_path):
    table_dataset(tmp_path, 3, 2)
    trials = make(path=str(tmp_path), label_map=LABELS).load()
    assert sorted(t.label for t in trials) == ["collision"] * 2 + ["success"] * 3
    tr = trials[0]
    assert tr.t[0] == 0 and tr.meta["rate"] == pytest.approx(100.0) and tr.meta["format"] == "table"
    assert tr.meta["source"].endswith(".csv") and tr.meta["name"].count("/") == 1
    assert tr["wrench_B"].shape == (60, 6)


def test_label_regex_with_groups_over_the_relative_path(tmp_path):
    rows = wrench_rows(10).tolist()
    write_csv(tmp_path / "cell_a" / "collision_03.csv", WRENCH_HEADER, rows)
    write_csv(tmp_path / "cell_a" / "ok_01.csv", WRENCH_HEADER, rows)
    write_csv(tmp_path / "cell_b" / "misc.csv", WRENCH_HEADER, rows)
    ds = make(path=str(tmp_path), label_map={r"/(?P<what>[a-z]+)_\d+\.csv$": r"\g<what>", "^cell_b/": "success_b"})
    labels = {t.meta["name"]: t.label for t in ds.load()}
    assert labels == {"cell_a/collision_03.csv": "collision", "cell_a/ok_01.csv": "ok", "cell_b/misc.csv": "success_b"}


def test_unlabelled_trials_are_skipped_and_reported(tmp_path, caplog):
    table_dataset(tmp_path, 2, 1)
    ds = make(path=str(tmp_path), label_map={"^success/": "success"})
    with caplog.at_level(logging.WARNING):
        trials = ds.load()
    assert len(trials) == 2
    assert ds.skipped_ == [("failure/run00.csv", ds.skipped_[0][1])]
    assert "no label" in ds.skipped_[0][1] and "'failure/run00.csv'" in ds.skipped_[0][1]
    assert "failure/run00.csv: no label" in caplog.text and "skipped 1" in caplog.text
    assert len(make(path=str(tmp_path), default_label="success").load()) == 3


def test_manifest_label_onset_split_and_extras(tmp_path):
    table_dataset(tmp_path, 2, 1)
    (tmp_path / "manifest.csv").write_text(
        "trial,label,onset,split,operator,skill_frame\n"
        "success/run00.csv,success,,train,anna,\n"
        "success/run01,success,,test,ben,\"[0, 0, 0.1, 0, 0, 0, 1]\"\n"
        "failure/run00.csv,jammed,0.3,test,anna,\n"
    )
    ds = make(path=str(tmp_path), manifest="manifest.csv")
    trials = {t.meta["name"]: t for t in ds.load()}
    assert ds.skipped_ == []  # the manifest itself is not a trial
    assert trials["success/run00.csv"].meta["split"] == "train" and trials["success/run00.csv"].meta["operator"] == "anna"
    assert trials["success/run01.csv"].meta["skill_frame"] == [0, 0, 0.1, 0, 0, 0, 1]
    bad = trials["failure/run00.csv"]
    assert bad.label == "jammed" and bad.onset == pytest.approx(0.3) and bad.meta["split"] == "test"


def test_manifest_problems_are_reported(tmp_path):
    table_dataset(tmp_path, 3, 0)
    (tmp_path / "m.csv").write_text(
        "trial,label,onset,split\n"
        "success/run00.csv,success,,training\n"
        "success/run01.csv,success,99,\n"
        "success/gone.csv,success,,\n"
        "run02.csv,success,,test\n"
    )
    ds = make(path=str(tmp_path), manifest="m.csv")
    trials = ds.load()
    reasons = dict(ds.skipped_)
    assert [t.meta["name"] for t in trials] == ["success/run02.csv"]  # a bare name is enough when unique
    assert "split 'training' is invalid; allowed: train, test" in reasons["success/run00.csv"]
    assert "onset 99 s is outside the trial" in reasons["success/run01.csv"]
    assert "listed in the manifest (line 4) but not found" in reasons["success/gone.csv"]
    (tmp_path / "m2.csv").write_text("file,label\nx,success\n")
    with pytest.raises(ConfigError, match="has no 'trial' column"):
        make(path=str(tmp_path), manifest="m2.csv").load()
    with pytest.raises(ConfigError, match="manifest .*nope.csv does not exist"):
        make(path=str(tmp_path), manifest="nope.csv").load()


def test_bad_files_summary_and_strict(tmp_path, caplog):
    table_dataset(tmp_path, 3, 0)
    ok = tmp_path / "success"
    (ok / "ragged.csv").write_text(",".join(WRENCH_HEADER) + "\n0,1,2,3,4,5,6\n0.01,1,2,3\n")
    (ok / "text.csv").write_text(",".join(WRENCH_HEADER) + "\n0,1,2,3,4,5,6\n0.01,1,2,oops,4,5,6\n")
    (ok / "empty.csv").write_text("")
    write_csv(ok / "backwards.csv", WRENCH_HEADER, [[0.0] + [1] * 6, [0.02] + [1] * 6, [0.01] + [1] * 6])
    write_csv(ok / "repeat.csv", WRENCH_HEADER, [[0.0] + [1] * 6, [0.01] + [1] * 6, [0.01] + [1] * 6])
    mixed = np.vstack([wrench_rows(30, 100.0), wrench_rows(30, 50.0, t0=0.3)])
    write_csv(ok / "mixed.csv", WRENCH_HEADER, mixed.tolist())
    ds = make(path=str(tmp_path), label_map=LABELS)
    with caplog.at_level(logging.WARNING, logger="plugins.datasets.recorded"):
        trials = ds.load()
    assert len(trials) == 3
    reasons = dict(ds.skipped_)
    assert set(reasons) == {f"success/{n}.csv" for n in ("ragged", "text", "empty", "backwards", "repeat", "mixed")}
    assert "ragged rows: line 3 has 4 fields, expected 7" in reasons["success/ragged.csv"]
    assert "non-numeric cell 'oops' at line 3" in reasons["success/text.csv"]
    assert reasons["success/empty.csv"] == "empty file"
    assert "go backwards at line 4" in reasons["success/backwards.csv"]
    assert "repeats at line 4" in reasons["success/repeat.csv"]
    assert "a mix of sample rates" in reasons["success/mixed.csv"]
    warning = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warning) == 1 and "read 3 trials" in warning[0].getMessage() and "skipped 6" in warning[0].getMessage()
    for name in reasons:
        assert name in warning[0].getMessage()
    with pytest.raises(CorruptFileError) as exc:
        make(path=str(tmp_path), label_map=LABELS, strict=True).load()
    msg = str(exc.value)
    assert "6 bad file(s)" in msg and "dataset.strict=true" in msg and "\n" not in msg
    assert all(name in msg for name in reasons)
    assert len(make(path=str(tmp_path), label_map=LABELS, rate_tolerance=None).load()) == 4  # mixed rates allowed


def test_config_errors_are_one_line(tmp_path):
    with pytest.raises(ConfigError, match="path is not set"):
        make().validate()
    with pytest.raises(ConfigError, match=f"path {tmp_path / 'nope'} does not exist"):
        make(path=str(tmp_path / "nope")).validate()
    with pytest.raises(ConfigError, match="format='hdf5' is invalid; allowed: one of 'auto', 'table', 'folder'"):
        make(path=str(tmp_path), format="hdf5").validate()
    with pytest.raises(ConfigError, match="label_map pattern '\\(' is not a regular expression"):
        make(path=str(tmp_path), label_map={"(": "x"}).validate()
    with pytest.raises(ConfigError, match="unknown unit 'furlong'"):
        make(path=str(tmp_path), units={"wrench_B": "furlong"}).validate()
    with pytest.raises(ConfigError, match="format folder needs files"):
        make(path=str(tmp_path), format="folder").validate()
    with pytest.raises(ConfigError, match="no table trials under"):
        make(path=str(tmp_path), format="table").load()
    with pytest.raises(ConfigError, match="found no trials under .*set dataset.format"):
        make(path=str(tmp_path)).load()


def test_units_and_explicit_columns_with_parquet(tmp_path):
    import pandas as pd

    rows = wrench_rows(20)
    df = pd.DataFrame(rows, columns=["time", "fx", "fy", "fz", "tx", "ty", "tz"])
    df["x_mm"] = 1000.0
    df.to_parquet(tmp_path / "a.parquet")
    ds = make(path=str(tmp_path), default_label="success",
              columns={"wrench_B": ["fx", "fy", "fz", "tx", "ty", "tz"], "x": ["x_mm"]},
              units={"wrench_B": ["N", "N", "N", "Nmm", "Nmm", "Nmm"], "x": "mm"})
    tr = ds.load()[0]
    assert np.allclose(tr["wrench_B"][:, :3], rows[:, 1:4]) and np.allclose(tr["wrench_B"][:, 3:], rows[:, 4:] * 1e-3)
    assert np.allclose(tr["x"], 1.0)
    ds = make(path=str(tmp_path), default_label="success", columns={"wrench_B": ["fx", "fy", "fz", "tx", "ty", "tz"]},
              units={"wrench": "N"})
    with pytest.raises(CorruptFileError, match="units are given for 'wrench', which this trial lacks"):
        ds.load()


# ---------------------------------------------------------------------------------------
# folder layout
# ---------------------------------------------------------------------------------------
FOLDER_FILES = {
    "*force*.txt": {"signal": "wrench_B", "columns": [1, 2, 3, 4, 5, 6], "units": ["N", "N", "N", "Nmm", "Nmm", "Nmm"]},
    "joints.csv": [{"signal": "q", "columns": ["q1", "q2"], "units": "deg"}, {"signal": "dq", "columns": ["dq1", "dq2"]}],
}


def folder_trial(d: Path, rate_ft=100.0, rate_q=50.0, n=50, step=None, header=False, seed=0):
    ft = wrench_rows(n, rate_ft, seed=seed, step=step)
    d.mkdir(parents=True, exist_ok=True)
    lines = (["t fx fy fz mx my mz"] if header else []) + [" ".join(f"{v:.9g}" for v in r) for r in ft]
    (d / "ft_force_log.txt").write_text("\n".join(lines) + "\n")
    tq = np.arange(int(n * rate_q / rate_ft)) / rate_q
    write_csv(d / "joints.csv", ["time", "q1", "q2", "dq1", "dq2"],
              np.column_stack([tq, 90 * tq, np.full_like(tq, 45), np.ones_like(tq), -np.ones_like(tq)]).tolist())
    (d / "notes.md").write_text("not a signal file\n")
    return ft


def test_folder_layout_joins_files_converts_units_and_reads_phases(tmp_path):
    ft = folder_trial(tmp_path / "robot1" / "ok" / "trial_01", header=True)
    (tmp_path / "robot1" / "ok" / "trial_01" / "phases.txt").write_text("approach 0.0\ncontact,0.12\n0.3\n")
    folder_trial(tmp_path / "robot1" / "failed" / "trial_02", step=0.2)
    ds = make(path=str(tmp_path), format="folder", files=FOLDER_FILES, phases_file="phases*.txt",
              label_from=-2, label_map={"^ok$": "success", "^failed$": "collision"})  # -2: the trial folder's folder
    trials = {t.meta["name"]: t for t in ds.load()}
    assert ds.skipped_ == []
    tr = trials["robot1/ok/trial_01"]
    assert tr.label == "success" and trials["robot1/failed/trial_02"].label == "collision"
    assert tr.meta["phases"] == [["approach", 0.0], ["contact", 0.12], ["phase2", 0.3]]
    assert tr.meta["rates"] == {"wrench_B": 100.0, "q": 50.0, "dq": 50.0} and tr.meta["resampled"] == ["q", "dq"]
    assert tr.meta["files"] == {"wrench_B": "ft_force_log.txt", "q": "joints.csv", "dq": "joints.csv"}
    # the 100 Hz force file is the time base, inside the span of the 50 Hz joint file
    assert len(tr) == 49 and np.allclose(tr["wrench_B"][:, :3], ft[:49, 1:4])
    assert np.allclose(tr["wrench_B"][:, 3:], ft[:49, 4:] * 1e-3)
    assert np.allclose(tr["q"][:, 0], np.deg2rad(90 * tr.t)) and np.allclose(tr["q"][:, 1], np.pi / 4)
    assert np.allclose(tr["dq"], [[1, -1]] * len(tr))


def test_folder_layout_bad_folders_are_named(tmp_path):
    folder_trial(tmp_path / "good")
    folder_trial(tmp_path / "no_joints")
    (tmp_path / "no_joints" / "joints.csv").unlink()
    folder_trial(tmp_path / "ragged")
    with open(tmp_path / "ragged" / "ft_force_log.txt", "a") as fh:
        fh.write("0.9 1 2\n")
    folder_trial(tmp_path / "two_ft")
    (tmp_path / "two_ft" / "ft_force_b.txt").write_text("0 1 2 3 4 5 6\n")
    folder_trial(tmp_path / "mixed", rate_q=50.0)
    jt = np.concatenate([np.arange(10) * 0.02, 0.2 + np.arange(10) * 0.05])
    write_csv(tmp_path / "mixed" / "joints.csv", ["time", "q1", "q2", "dq1", "dq2"],
              np.column_stack([jt, jt, jt, jt, jt]).tolist())
    folder_trial(tmp_path / "bad_phases")
    (tmp_path / "bad_phases" / "phases.txt").write_text("0.2\n0.1\n")
    ds = make(path=str(tmp_path), format="folder", files=FOLDER_FILES, default_label="success", phases_file="phases.txt")
    trials = ds.load()
    # bad phases do not drop a trial: it keeps its data and says why it has no phases
    assert [t.meta["name"] for t in trials] == ["bad_phases", "good"]
    assert "phase start times must increase" in trials[0].meta["phases_missing"] and "phases" not in trials[0].meta
    assert trials[1].meta["phases_missing"] == "no file matching phases_file 'phases.txt'"
    reasons = dict(ds.skipped_)
    assert reasons["no_joints"].startswith("no file matching 'joints.csv' (files: ft_force_log.txt, notes.md)")
    assert reasons["ragged"].startswith("ft_force_log.txt: ragged rows: line 51 has 3 fields, expected 7")
    assert reasons["two_ft"] == "2 files match '*force*.txt' (ft_force_b.txt, ft_force_log.txt)"
    assert reasons["mixed"].startswith("joints.csv: a mix of sample rates")
    assert "bad_phases" not in reasons


# ---------------------------------------------------------------------------------------
# importers through the dataset
# ---------------------------------------------------------------------------------------
def test_rtde_and_franka_datasets(tmp_path):
    write_rtde(tmp_path / "ur" / "ok_1.csv")
    write_rtde(tmp_path / "ur" / "ok_2.csv")
    (tmp_path / "ur" / "broken.csv").write_text("timestamp,actual_q_0\n0,1\n0.002\n")
    ds = make(path=str(tmp_path / "ur"), format="rtde", label_map={"^ok": "success"})
    trials = ds.load()
    assert len(trials) == 2 and trials[0].meta["rate"] == pytest.approx(500.0) and trials[0].t[0] == 0
    assert "pose_B_E" in trials[0].signals and ds.skipped_[0][0] == "broken.csv"
    (tmp_path / "fr").mkdir()
    (tmp_path / "fr" / "press.json").write_text(json.dumps(franka_states()))
    tr = make(path=str(tmp_path / "fr" / "press.json"), format="franka", default_label="success").load()[0]
    assert tr.meta["rate"] == pytest.approx(1000.0) and tr.duration == pytest.approx(0.009)
    assert {"q", "dq", "tau", "tau_ext", "wrench_B", "pose_B_E"} <= set(tr.signals)


def test_uci_dataset_labels_and_manifest_split_per_file(tmp_path, caplog):
    (tmp_path / "lp1.data").write_text(uci_block("normal", seed=1) + uci_block("collision", seed=2)
                                       + uci_block("obstruction", rows=13) + uci_block("normal", seed=3))
    (tmp_path / "lp3.data").write_text(uci_block("ok", seed=4) + uci_block("slightly_moved", seed=5))
    ds = make(path=str(tmp_path), format="uci")
    trials = ds.load()
    assert [(t.meta["name"], t.label) for t in trials] == [
        ("lp1.data#0", "success"), ("lp1.data#1", "collision"), ("lp1.data#3", "success"),
        ("lp3.data#0", "success"), ("lp3.data#1", "slightly_moved")]
    assert ds.skipped_ == [("lp1.data#2", "block 'obstruction' at line 35 has 13 rows, expected 15")]
    assert trials[1].meta["class"] == "collision" and trials[1].duration == pytest.approx(14 * 0.021)
    (tmp_path / "m.csv").write_text("trial,split\nlp1.data,train\nlp3.data,test\nlp3.data#1,test\n")
    ds = make(path=str(tmp_path), format="uci", manifest="m.csv", label_map={"moved$": "displaced"}, pattern="*.data")
    trials = ds.load()
    assert [t.meta.get("split") for t in trials] == ["train", "train", "train", "test", "test"]
    assert trials[-1].label == "displaced"


def test_rosbag_dataset_with_time_windows_from_the_manifest(tmp_path):
    write_bag(tmp_path / "bags" / "session.bag", version=1, n_wrench=100)
    write_bag(tmp_path / "bags" / "ros2_run", version=2)
    (tmp_path / "bags" / "m.csv").write_text(
        "trial,label,start,stop,onset\n"
        "session.bag,success,0,0.4,\n"
        "session.bag,collision,0.4,0.8,0.1\n"
        "session.bag,collision,5,6,\n"
        "ros2_run,success,,,\n"
    )
    ds = make(path=str(tmp_path / "bags"), format="rosbag", manifest="m.csv")
    trials = {t.meta["name"]: t for t in ds.load()}
    assert set(trials) == {"session.bag@0-0.4s", "session.bag@0.4-0.8s", "ros2_run"}
    w = trials["session.bag@0.4-0.8s"]
    assert w.label == "collision" and w.onset == pytest.approx(0.1) and w.meta["window"] == [0.4, 0.8]
    assert w.t[0] == 0 and len(w) == 40 and np.allclose(w["q"][0, 0], 0.4)
    assert ds.skipped_ == [("session.bag@5-6s", ds.skipped_[0][1])] and "holds fewer than 2 samples" in ds.skipped_[0][1]


# ---------------------------------------------------------------------------------------
# experiments on recorded trials
# ---------------------------------------------------------------------------------------
def test_missing_signal_fails_naming_what_is_needed_and_what_the_data_has(tmp_path):
    (tmp_path / "lp1.data").write_text("".join(uci_block("normal", seed=i) for i in range(4)) + uci_block("collision"))
    cfg = _compose(["dataset=recorded", f"dataset.path={tmp_path}", "dataset.format=uci", "tracking=none",
                    "protocol.train.success=2", "figures=false"])
    with pytest.raises(ConfigError) as exc:
        run_experiment(cfg)
    assert "pose_B_E" in str(exc.value) and "the trial has wrench_B" in str(exc.value)


def test_experiment_on_recorded_tables(tmp_path, capsys):
    table_dataset(tmp_path / "data", 10, 4, pose=True)
    (tmp_path / "data" / "success" / "broken.csv").write_text("t,x\n0,1\n0,2\n")
    cfg = _compose(["dataset=recorded", f"dataset.path={tmp_path / 'data'}",
                    f"dataset.label_map={json.dumps([list(kv) for kv in LABELS.items()])}",
                    "feature=signals", "feature.signals=[pose_B_E,wrench_B]", "feature.period=0.01",
                    "detector.l=3", "detector.k=6",
                    "protocol.train.success=6", "tracking=none", "figures=false"])
    assert build(cfg, "dataset").plugin_name == "recorded"
    out = run_experiment(cfg)
    text = capsys.readouterr().out
    assert "read 14 trials from recorded, skipped 1" in text
    assert out["outcomes"] == ["success", "collision"]
    assert out["metrics"]["trials_read"] == 14 and out["metrics"]["trials_skipped"] == 1
    assert out["metrics"]["missed_failures_count"] == 0  # a 15 N step is caught


def test_uci_wrench_only_experiment(tmp_path, capsys):
    """The UCI logs hold a wrench only: feature=signals and tpem, labels from the classes."""
    blocks = "".join(uci_block("normal", seed=i) for i in range(8)) + "".join(
        uci_block("collision", seed=50 + i, offset=400) for i in range(3))
    (tmp_path / "lp1.data").write_text(blocks)
    cfg = _compose(["dataset=recorded", f"dataset.path={tmp_path}", "dataset.format=uci", "feature=signals",
                    "detector.l=1", "detector.segment_duration=0.042", "protocol.train.success=5",
                    "tracking=none", "figures=false"])
    out = run_experiment(cfg)
    assert out["outcomes"] == ["success", "collision"] and out["metrics"]["trials_read"] == 11
    assert out["metrics"]["missed_failures_count"] == 0
    assert "read 11 trials from recorded, skipped 0" in capsys.readouterr().out


def test_cli_runs_on_a_recorded_folder(tmp_path):
    from conftest import run_cli

    table_dataset(tmp_path / "logs", 6, 2, pose=True)
    (tmp_path / "logs" / "success" / "empty.csv").write_text("")
    r = run_cli(["dataset=recorded", f"dataset.path={tmp_path / 'logs'}", "dataset.default_label=success",
                 "dataset.label_map=[['^failure/',collision]]", "feature=skill_frame", "feature.period=0.01",
                 "detector=tpem", "detector.l=3", "protocol.train.success=4", "tracking=none", "figures=false"],
                tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "read 8 trials from recorded, skipped 1" in r.stdout
    assert "success/empty.csv: empty file" in r.stdout + r.stderr
    r = run_cli(["dataset=recorded", f"dataset.path={tmp_path / 'nowhere'}", "tracking=none"], tmp_path)
    assert r.returncode == 2 and r.stderr.strip().startswith("error:") and "nowhere does not exist" in r.stderr


def test_citr_feature_on_recorded_logs(tmp_path):
    """feature=citr on imported logs: RTDE and libfranka logs carry pose and wrench (v, ω
    from the pose, f, τ: 10 values); a wrench-only log gives f, τ (3 values), and the
    feature names the vectors it used."""
    from plugins.features.citr import CITR

    write_rtde(tmp_path / "ur" / "ok_1.csv")
    ur = make(path=str(tmp_path / "ur"), format="rtde", label_map={"^ok": "success"}).load()
    (tmp_path / "fr").mkdir()
    (tmp_path / "fr" / "press.json").write_text(json.dumps(franka_states()))
    fr = make(path=str(tmp_path / "fr" / "press.json"), format="franka", default_label="success").load()
    for trials in (ur, fr):
        f = CITR().fit(trials)
        assert f.vectors_ == ("v", "w", "f", "t")
        seq = f.transform(trials[0])
        assert seq.values.shape == (len(trials[0]), 10) and np.all(np.isfinite(seq.values))
        assert seq.meta["citr_vectors"] == ["v", "w", "f", "t"]
    (tmp_path / "lp1.data").write_text(uci_block("normal", seed=1) + uci_block("collision", seed=2))
    uci = make(path=str(tmp_path / "lp1.data"), format="uci").load()
    f = CITR().fit(uci)
    assert f.vectors_ == ("f", "t") and f.columns_ == ("f.f", "f.t", "t.t")
    seq = f.transform(uci[0])
    assert seq.values.shape == (len(uci[0]), 3)
    # f.f is the squared force magnitude of the log's wrench
    assert np.allclose(seq.values[:, 0], np.sum(uci[0]["wrench_B"][:, :3] ** 2, axis=1))
