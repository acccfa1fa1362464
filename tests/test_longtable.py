"""One table holding many trials (docs/recorded.md, "One table, many trials"): a trial-id
column, label / failure-kind / meta columns, phases from a column, signals chosen by
column-name globs, bad trials reported by id, streaming, Parquet and CSV alike. The
fixtures are written here, in the shape of public robot anomaly data sets (time, sample,
anomaly, category, setting, action, then per-joint columns)."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from framework import registry
from framework.cli import CONF_DIR
from framework.errors import ConfigError, CorruptFileError
from framework.experiment import run_experiment
from plugins.datasets import importers as imp
from plugins.datasets.recorded import Recorded

JOINTS = (1, 2, 3)
PER_JOINT = ("target_position", "joint_position", "joint_velocity", "motor_current", "motor_torque")
KINDS = {1: "collision", 2: "jammed"}
RATE = 100.0


def long_table(n_success=4, n_per_kind=4, rows=40, seed=0) -> pd.DataFrame:
    """Trials one after another (ids from 100 on), each on its own clock from 0 at 100 Hz,
    three program steps (`action`) per trial; a collision lifts motor torque 1 from the
    second step on, a jam slows joint 2. 21 columns."""
    rng = np.random.default_rng(seed)
    kinds = [0] * n_success + [k for k in KINDS for _ in range(n_per_kind)]
    parts = []
    for i, kind in enumerate(kinds):
        t = np.arange(rows) / RATE
        action = np.repeat([10, 20, 30], [rows // 4, rows // 2, rows - rows // 4 - rows // 2])
        d = {"time": t, "sample": 100 + i, "anomaly": kind != 0, "category": kind, "setting": 1 + i % 2,
             "action": action}
        for j in JOINTS:
            q = 0.1 * j + 0.5 * t
            d[f"target_position_{j}"] = q
            d[f"joint_position_{j}"] = q + rng.normal(0, 1e-3, rows)
            d[f"joint_velocity_{j}"] = 0.5 + rng.normal(0, 1e-2, rows) - (0.4 if kind == 2 and j == 2 else 0.0)
            d[f"motor_current_{j}"] = 1.0 + rng.normal(0, 0.01, rows)
            d[f"motor_torque_{j}"] = 2.0 + rng.normal(0, 0.05, rows) + (3.0 * (action > 10) if kind == 1 and j == 1 else 0)
        parts.append(pd.DataFrame(d))
    return pd.concat(parts, ignore_index=True)


def write(df: pd.DataFrame, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".parquet":
        df.to_parquet(path, index=False, row_group_size=64)  # several row groups: streamed in pieces
    else:
        df.to_csv(path, index=False)
    return path


SETTINGS = dict(trial_column="sample", label_column="anomaly", label_values={False: "success", True: "failure"},
                kind_column="category", kind_values=KINDS, phase_column="action", meta_columns=["setting"],
                columns={"tau": "motor_torque_*", "q": "joint_position_*", "dq": "joint_velocity_*"})


def make(path, **kw) -> Recorded:
    ds = Recorded(path=str(path), **{**SETTINGS, **kw})
    ds.plugin_name = "recorded"
    return ds


@pytest.fixture(params=["parquet", "csv"])
def ext(request):
    return request.param


def test_one_table_splits_into_trials_with_labels_kinds_meta_and_phases(tmp_path, ext):
    df = long_table()
    p = write(df, tmp_path / f"robot.{ext}")
    trials = make(p).load()
    assert [tr.meta["name"] for tr in trials] == [f"robot.{ext}#{100 + i}" for i in range(12)]
    assert [tr.label for tr in trials] == ["success"] * 4 + ["collision"] * 4 + ["jammed"] * 4
    for i, tr in enumerate(trials):
        rows = df[df["sample"] == 100 + i]
        assert tr.t[0] == 0 and np.allclose(tr.t, rows["time"]) and tr.meta["rate"] == pytest.approx(RATE)
        assert np.array_equal(tr["tau"], rows[[f"motor_torque_{j}" for j in JOINTS]].to_numpy())
        assert np.array_equal(tr["dq"], rows[[f"joint_velocity_{j}" for j in JOINTS]].to_numpy())
        assert set(tr.signals) == {"tau", "q", "dq"}
        assert tr.meta["trial_id"] == 100 + i and tr.meta["setting"] == 1 + i % 2
        assert tr.meta["category"] == (0 if i < 4 else 1 if i < 8 else 2) and tr.meta["anomaly"] == (i >= 4)
        assert tr.meta["phases"] == [["10", 0.0], ["20", 0.1], ["30", 0.3]]
        assert tr.meta["rows"] == [40 * i + 1, 40 * i + 40]


def test_without_trial_column_the_restarting_clock_points_at_it(tmp_path):
    p = write(long_table(1, 1), tmp_path / "t.parquet")
    ds = Recorded(path=str(p), default_label="success")
    ds.plugin_name = "recorded"
    with pytest.raises(CorruptFileError, match=r"time stamps go backwards at sample 40 \(t=0 after 0.39\); if the "
                                                r"table holds many trials, name the column .* dataset.trial_column"):
        ds.load()


def test_labels_without_a_kind_map_and_string_labels(tmp_path):
    df = long_table(2, 2)
    df["outcome"] = np.where(df["anomaly"], "nok", "ok")
    p = write(df, tmp_path / "t.parquet")
    trials = make(p, kind_values=None).load()
    assert [tr.label for tr in trials] == ["success"] * 2 + ["category_1"] * 2 + ["category_2"] * 2
    trials = make(p, label_column="outcome", label_values=[["ok", "success"], ["nok", "failure"]],
                  kind_column=None, kind_values=None).load()
    assert [tr.label for tr in trials] == ["success"] * 2 + ["failure"] * 4
    # without a label column the kind names the outcome (its map may say success)
    trials = make(p, label_column=None, label_values=None, kind_values={0: "success", 1: "collision", 2: "jam"}).load()
    assert [tr.label for tr in trials] == ["success"] * 2 + ["collision"] * 2 + ["jam"] * 2
    # a manifest row names one trial of the table by its id and wins over the columns
    (tmp_path / "m.csv").write_text("trial,label,split\nt.parquet#101,odd,train\n")
    trials = make(tmp_path, manifest="m.csv").load()
    assert trials[1].label == "odd" and trials[1].meta["split"] == "train" and trials[0].label == "success"
    # replay reads a file's trials with the same settings and picks one by its name (file#id)
    read = make(p).read(p)
    assert [tr.meta["name"] for tr in read] == [f"t.parquet#{100 + i}" for i in range(6)]
    assert np.array_equal(read[3]["tau"], trials[3]["tau"])


def test_bad_trials_are_reported_by_id_and_strict_stops(tmp_path, ext, caplog):
    df = long_table()
    df["motor_torque_2"] = df["motor_torque_2"].astype(object)
    df.loc[df.index[df["sample"] == 102][5], "motor_torque_2"] = "oops" if ext == "csv" else None
    df.loc[df.index[df["sample"] == 105][-1], "anomaly"] = False  # the label changes within trial 105
    df.loc[df.index[df["sample"] == 107][3], "setting"] = 9  # a meta column changes within trial 107
    df.loc[df.index[df["sample"] == 110][7], "time"] = 0.0  # its clock goes back
    if ext == "parquet":
        df["motor_torque_2"] = df["motor_torque_2"].astype(float)
    p = write(df, tmp_path / f"robot.{ext}")
    ds = make(p)
    with caplog.at_level(logging.WARNING, logger="plugins.datasets.recorded"):
        trials = ds.load()
    assert len(trials) == 8
    reasons = dict(ds.skipped_)
    name = f"robot.{ext}#"
    assert set(reasons) == {name + i for i in ("102", "105", "107", "110")}
    cell = "non-numeric cell 'oops'" if ext == "csv" else "an empty cell"
    assert reasons[name + "102"] == f"{cell} at row 86, column 'motor_torque_2'"
    assert reasons[name + "105"] == ("column 'anomaly' (dataset.label_column) is not constant within the trial "
                                     "(True at row 201, False at row 240)")
    assert "column 'setting' (dataset.meta_columns) is not constant" in reasons[name + "107"]
    assert reasons[name + "110"].startswith("time stamps go backwards at sample 7") and "row 401" in reasons[name + "110"]
    message = " ".join(r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)
    assert "read 8 trials" in message and "skipped 4" in message
    with pytest.raises(CorruptFileError) as exc:
        make(p, strict=True).load()
    assert "4 bad file(s)" in str(exc.value) and all(n in str(exc.value) for n in reasons)
    assert "\n" not in str(exc.value)


def test_rows_not_grouped_by_trial_are_joined_and_said(tmp_path, ext, caplog):
    df = long_table(2, 1)
    shuffled = pd.concat([df.iloc[0:20], df.iloc[40:60], df.iloc[20:40], df.iloc[60:]], ignore_index=True)
    p = write(shuffled, tmp_path / f"mixed.{ext}")
    ds = make(p)
    with caplog.at_level(logging.WARNING, logger="plugins.datasets.recorded"):
        trials = ds.load()
    ref = make(write(df, tmp_path / "ref" / f"grouped.{ext}")).load()
    assert sorted(tr.meta["trial_id"] for tr in trials) == [100, 101, 102, 103]
    by_id = {tr.meta["trial_id"]: tr for tr in trials}
    for r in ref:
        tr = by_id[r.meta["trial_id"]]
        assert np.array_equal(tr.t, r.t) and np.array_equal(tr["tau"], r["tau"]) and tr.label == r.label
        assert tr.meta["phases"] == r.meta["phases"]
    assert ds.skipped_ == []
    note = next(n for n in ds.notes_ if "not contiguous" in n)
    assert note.startswith(f"mixed.{ext}: the rows of 2 trial id(s) in column 'sample' are not contiguous")
    assert "100 (2 runs)" in note and "101 (2 runs)" in note
    assert any("not contiguous" in r.getMessage() for r in caplog.records)


def test_trials_are_yielded_as_their_last_row_is_read(tmp_path, monkeypatch):
    df = long_table(3, 1)  # 5 trials of 40 rows
    p = write(df, tmp_path / "t.parquet")
    batches = []
    real = imp.table_batches

    def counting(path, columns, batch_rows, text=()):
        for b in real(path, columns, batch_rows, text):
            if len(columns) > 1:  # the second pass (the first reads the trial ids only)
                batches.append(len(b))
            yield b
    monkeypatch.setattr(imp, "table_batches", counting)
    split = imp.TableSplit("sample", {"anomaly": "label_column"}, "action", batch_rows=16)
    stream = imp.read_table_trials(p, None, {"tau": "motor_torque_*"}, "s", 0.25, None, split)
    seen = []
    for rec in stream:
        seen.append((rec.suffix, sum(batches)))
    assert [s for s, _ in seen] == [f"#{100 + i}" for i in range(5)]
    assert [rows for _, rows in seen] == [48, 80, 128, 160, 200]  # each trial as soon as its last row is in
    # the same trials whatever the batch size (batches end inside trials and phases)
    one = list(imp.read_table_trials(p, None, {"tau": "motor_torque_*"}, "s", 0.25, None,
                                     imp.TableSplit("sample", {"anomaly": "label_column"}, "action", batch_rows=10**6)))
    small = list(imp.read_table_trials(p, None, {"tau": "motor_torque_*"}, "s", 0.25, None, split))
    for a, b in zip(one, small):
        assert np.array_equal(a.t, b.t) and np.array_equal(a.signals["tau"], b.signals["tau"])
        assert a.meta == b.meta and a.constants == b.constants


def test_settings_are_checked_before_any_row_is_read(tmp_path, monkeypatch):
    p = write(long_table(1, 1), tmp_path / "t.parquet")

    def no_reading(*a, **k):
        raise AssertionError("rows were read")
    monkeypatch.setattr(imp, "table_batches", no_reading)
    cases = [
        (dict(trial_column="run"), r"trial_column='run' is not a column of t.parquet; it has time, sample, anomaly"),
        (dict(label_column="outcome"), r"label_column='outcome' is not a column of t.parquet; it has time, sample"),
        (dict(meta_columns=["operator"]), r"meta_columns\['operator'\]='operator' is not a column of t.parquet"),
        (dict(columns={"tau": "torque_*"}), r"columns\['tau'\]='torque_\*' matches no column of t.parquet; it has "
                                             r"time, sample"),
        (dict(label_values="success"), r"label_values must map column values to labels"),
        (dict(label_values=None), r"label_column 'anomaly' of t.parquet holds booleans, not labels; map them with "
                                  r"dataset.label_values"),
        (dict(kind_column=None), r"kind_values maps the values of kind_column, which is not set"),
        (dict(phase_column="sample"), r"column 'sample' is named by both trial_column and phase_column"),
        (dict(format="uci"), r"trial_column, label_column, kind_column, phase_column, meta_columns\['setting'\] apply "
                             r"to the table layout only"),
        (dict(meta_columns="setting"), r"meta_columns='setting' is invalid; allowed: a list of column names"),
    ]
    for kw, match in cases:
        with pytest.raises(ConfigError, match=match) as exc:
            make(p, **kw).load()
        assert "\n" not in str(exc.value)


# ---------------------------------------------------------------------------------------
# whole experiments: identification of the failure kinds, TPEM on the phases, the CLI
# ---------------------------------------------------------------------------------------
def _compose(overrides):
    registry.register_configs(CONF_DIR)
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose("config", overrides=overrides)


def _dataset_overrides(p):
    return [f"dataset.path={p}", "dataset.trial_column=sample", "dataset.label_column=anomaly",
            "dataset.label_values={false:success,true:failure}", "dataset.kind_column=category",
            "dataset.kind_values={1:collision,2:jammed}", "dataset.phase_column=action",
            "dataset.meta_columns=[setting]", "dataset.columns={tau:'motor_torque_*',dq:'joint_velocity_*'}"]


def test_identify_names_the_failure_kinds_of_the_kind_column(tmp_path):
    p = write(long_table(6, 6), tmp_path / "robot.parquet")
    cfg = _compose(["experiment=identify", "dataset=recorded", *_dataset_overrides(p), "feature.signals=[tau,dq]",
                    "protocol.folds=3", "detector.n_estimators=30", "tracking=none", "figures=false"])
    out = run_experiment(cfg)
    assert out["classes"] == ["success", "collision", "jammed"] and out["confusion"].sum() == 18
    assert out["metrics"]["accuracy"] > 0.8  # the kinds differ in torque 1 and velocity 2


def test_cli_runs_tpem_on_the_phases_of_one_table(tmp_path):
    from conftest import run_cli

    p = write(long_table(6, 2), tmp_path / "robot.csv")
    r = run_cli(["dataset=recorded", *_dataset_overrides(p), "feature=signals", "feature.signals=[tau]",
                 "feature.period=0.01", "detector=tpem", "detector.align=phases", "detector.l=3",
                 "detector.segment_duration=0.05", "protocol.train.success=4", "tracking=none", "figures=false"],
                tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "read 10 trials from recorded, skipped 0" in r.stdout
    r = run_cli(["dataset=recorded", f"dataset.path={p}", "dataset.trial_column=run", "tracking=none"], tmp_path)
    assert r.returncode == 2 and r.stderr.strip().startswith("error:") and "trial_column='run' is not a column" in r.stderr
