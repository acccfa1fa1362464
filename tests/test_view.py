"""framework.view: one trial of a run as a self-contained HTML page (or a rerun
recording), for a recorded and a simulated trial; what the page holds agrees with the
run's own verdicts; user mistakes are one line."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import mlflow
import numpy as np
import pytest

from framework import view
from framework.tracking import load_model
from test_recorded import LABELS, _compose, table_dataset


def _run(cwd, overrides):
    """One experiment tracked in a store of its own under ``cwd`` -> (uri, run id)."""
    from framework.experiment import run_experiment

    uri = f"sqlite:///{cwd}/mlflow.db"
    old = os.getcwd()
    os.chdir(cwd)  # MLflow puts the artifacts of a sqlite store under ./mlruns
    try:
        out = run_experiment(_compose([*overrides, f"tracking.uri={uri}", "figures=false"]))
    finally:
        os.chdir(old)
    return uri, out["run_id"]


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    """An experiment on recorded tables (8 successful, 3 failed with a force step)."""
    cwd = tmp_path_factory.mktemp("view_recorded")
    table_dataset(cwd / "data", 8, 3, pose=True)
    uri, run_id = _run(cwd, ["dataset=recorded", f"dataset.path={cwd / 'data'}",
                             f"dataset.label_map={json.dumps([list(kv) for kv in LABELS.items()])}",
                             "feature=signals", "feature.signals=[pose_B_E,wrench_B]", "feature.period=0.01",
                             "detector.l=3", "detector.k=6", "protocol.train.success=5"])
    return cwd, uri, run_id


@pytest.fixture(scope="module")
def simulated_run(tmp_path_factory):
    """The smoke experiment shrunk to 2 training and 2 test trials with short phases."""
    cwd = tmp_path_factory.mktemp("view_simulated")
    uri, run_id = _run(cwd, ["experiment=smoke", "task.sweep_time=0.3", "task.press_time=0.2",
                             "protocol.train.success=2", "protocol.test.success=1", "protocol.test.failure=1",
                             "workers=1", f"cache.dir={cwd / 'cache'}"])
    return cwd, uri, run_id


def _rows(uri, run_id):
    return view.test_rows(run_id, uri)


def _main(capsys, *args):
    try:
        view.main(list(args))
        code = 0
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def _check_page(data, trial, feature, detector, points=view.POINTS):
    """The embedded data hold every signal of ``trial`` and the detector's channels, each
    with the sample count the thinning gives, and the alarms batch evaluation gives."""
    n = len(trial.t)
    step = math.ceil(n / points) if n > points else 1
    assert data["format"] == view.FORMAT and data["thinned"]["signals"] == step
    assert len(data["times"]["signals"]) == len(range(0, n, step))
    assert [s["name"] for s in data["signals"]] == list(trial.signals)
    for s in data["signals"]:
        assert len(s["values"]) == trial[s["name"]].shape[1] == len(s["units"])
        assert all(len(col) == len(data["times"]["signals"]) for col in s["values"])
    x = feature.transform(trial)
    fstep = data["thinned"]["feature"]
    m = len(range(0, len(x.t), fstep))
    assert len(data["times"]["feature"]) == m
    assert data["scores"]["channels"] == detector.channel_names()
    assert all(len(v) == m for v in data["scores"]["values"])
    # each drawn score is the maximum over its window: the largest drawn is the largest score
    top = max(max(v for v in col if v is not None) for col in data["scores"]["values"])
    assert top == pytest.approx(float(np.max(detector.score(x))), rel=1e-5)
    assert [c["name"] for c in data["hose"]["channels"]] == [detector.channel_names()[c] for c in
                                                            range(len(detector.scalar_columns_))]
    for ch in data["hose"]["channels"]:
        assert all(len(ch[k]) == m for k in ("mean", "lower", "upper", "value"))
        assert all(lo <= mu <= up for lo, mu, up in zip(ch["lower"], ch["mean"], ch["upper"]))
    alarms = detector.alarm(x)
    assert data["judged_failed"] == bool(alarms.any())
    if alarms.any():
        assert data["first_alarm"] == pytest.approx(float(x.t[np.argmax(alarms)]))
    assert data["trial"]["label"] == trial.label and data["trial"]["samples"] == n


def test_recorded_trial_by_index_and_by_path(recorded_run, tmp_path, capsys):
    cwd, uri, run_id = recorded_run
    rows = _rows(uri, run_id)
    feature, detector = load_model(run_id, uri)
    failed = next(i for i, r in enumerate(rows) if r["label"] != "success")
    out = tmp_path / "v.html"
    code, text, err = _main(capsys, f"run_id={run_id}", f"trial={failed}", f"tracking_uri={uri}", f"out={out}")
    assert code == 0, err
    data = view.read_html(out)
    cfg = view.replay.run_config(run_id, uri)
    trial = view.replay.load_trial(str(cwd / "data" / rows[failed]["name"]), cfg["dataset"], {})
    _check_page(data, trial, feature, detector)
    assert rows[failed]["name"].endswith(data["trial"]["name"])  # read alone, a file is named by its own name
    assert data["judged_failed"] == (rows[failed]["judged_failed"] == "True")  # the run's own verdict
    assert "motion" in data and len(data["motion"]["ee"]) == len(trial.t) and "links" not in data["motion"]
    logged = [a.path for a in mlflow.tracking.MlflowClient(uri).list_artifacts(run_id, "views")]
    assert logged == ["views/v.html"]
    assert f"logged to run {run_id} as views/v.html" in text
    # the same trial by its file, thinned to 20 samples per series, not logged
    out2 = tmp_path / "thin.html"
    code, _, err = _main(capsys, f"run_id={run_id}", f"trial={cwd / 'data' / rows[failed]['name']}",
                         f"tracking_uri={uri}", f"out={out2}", "points=20", "log=false")
    assert code == 0, err
    thin = view.read_html(out2)
    _check_page(thin, trial, feature, detector, points=20)
    assert len(thin["times"]["signals"]) == 20
    assert [a.path for a in mlflow.tracking.MlflowClient(uri).list_artifacts(run_id, "views")] == ["views/v.html"]


def test_page_is_self_contained(recorded_run, tmp_path, capsys):
    cwd, uri, run_id = recorded_run
    out = tmp_path / "page.html"
    assert _main(capsys, f"run_id={run_id}", "trial=0", f"tracking_uri={uri}", f"out={out}", "log=false")[0] == 0
    text = out.read_text()
    assert "<script src" not in text and "http://" not in text and "https://" not in text
    assert text.count("</script>") == 2  # the data and the code, nothing closes them early


def test_simulated_trial_by_index_and_by_split(simulated_run, tmp_path, capsys):
    cwd, uri, run_id = simulated_run
    rows = _rows(uri, run_id)
    feature, detector = load_model(run_id, uri)
    cfg = view.replay.run_config(run_id, uri)
    failed = next(i for i, r in enumerate(rows) if r["label"] != "success")
    out = tmp_path / "sim.html"
    code, _, err = _main(capsys, f"run_id={run_id}", f"trial={failed}", f"tracking_uri={uri}", f"out={out}")
    assert code == 0, err
    data = view.read_html(out)
    trial = view.simulate(cfg, rows[failed]["label"], int(rows[failed]["seed"]), "test")
    assert trial.meta["seed"] == int(rows[failed]["seed"]) == data["trial"]["seed"]
    _check_page(data, trial, feature, detector)
    assert data["judged_failed"] == (rows[failed]["judged_failed"] == "True")  # the run's own verdict
    motion = data["motion"]
    assert len(motion["ee"]) == len(data["times"]["signals"])
    robot = view._robot_of(cfg)
    assert motion["links"]["names"] == view.link_frames(robot) and motion["links"]["names"][-1] == robot.ee_frame
    # the chain's end-effector frame is where pose_B_E puts the end effector
    k = len(motion["links"]["t"]) // 2
    i = int(np.argmin(np.abs(trial.t - motion["links"]["t"][k])))
    assert np.allclose(motion["links"]["positions"][k][-1], trial["pose_B_E"][i, :3], atol=2e-3)
    # a training trial, drawn as the protocol drew it
    out2 = tmp_path / "train.html"
    code, _, err = _main(capsys, f"run_id={run_id}", "trial=train/success/1", f"tracking_uri={uri}",
                         f"out={out2}", "log=false")
    assert code == 0, err
    train = view.read_html(out2)
    assert train["trial"]["label"] == "success" and train["trial"]["seed"] != data["trial"]["seed"]


def test_rerun_recording_reads_back(recorded_run, tmp_path, capsys):
    rr = pytest.importorskip("rerun")
    cwd, uri, run_id = recorded_run
    out = tmp_path / "v.rrd"
    code, _, err = _main(capsys, f"run_id={run_id}", "trial=0", f"tracking_uri={uri}", f"out={out}", "log=false")
    assert code == 0, err
    rows, static = {}, set()
    for chunk in rr.chunk.RrdReader(out).stream().to_chunks():
        if chunk.is_static:
            static.add(chunk.entity_path)
        else:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    feature, detector = load_model(run_id, uri)
    assert rows["/signals/wrench_B/2"] == rows["/world/ee"] == 60
    assert {f"/scores/{view._entity(c)}" for c in detector.channel_names()} <= set(rows)
    assert rows["/alarm"] == rows["/threshold"] == 60 and "/world/ee_path" in static


def test_rrd_without_rerun_is_one_line(recorded_run, tmp_path, capsys, monkeypatch):
    cwd, uri, run_id = recorded_run
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun raises ImportError
    code, _, err = _main(capsys, f"run_id={run_id}", "trial=0", f"tracking_uri={uri}", f"out={tmp_path / 'v.rrd'}",
                         "log=false")
    assert code == 2 and err.count("\n") == 1 and "pip install 'framework[viewer]'" in err, err


def test_user_mistakes_are_one_line(recorded_run, simulated_run, tmp_path, capsys):
    cwd, uri, run_id = recorded_run
    n = len(_rows(uri, run_id))
    cases = [
        ([f"run_id={run_id}", f"trial={n}"], f"trial={n} is out of range: run {run_id} judged {n} test trials"),
        (["run_id=0123456789abcdef", "trial=0"], "cannot load run '0123456789abcdef'"),
        ([f"run_id={run_id}", "trial=0", "out=v.png"], "out='v.png' is invalid; allowed: a file name ending in .html"),
        ([f"run_id={run_id}", "trial=0", "points=3"], "points='3' is invalid"),
        ([f"run_id={run_id}", "trial=test/success/0"], "split/outcome/index applies to a simulated run"),
        ([f"run_id={run_id}", "trial=0", "colour=red"], "unknown argument 'colour'; allowed: run_id, trial, out"),
        ([f"run_id={run_id}"], "trial=... is required"),
    ]
    for args, needle in cases:
        code, _, err = _main(capsys, *args, f"tracking_uri={uri}")
        assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and needle in err, (args, err)
    _, suri, srun = simulated_run
    code, _, err = _main(capsys, f"run_id={srun}", "trial=test/no_peg/5", f"tracking_uri={suri}")
    assert code == 2 and "trial=test/no_peg/5 is out of range" in err and err.count("\n") == 1, err
    # a run that logged no fitted model
    mlflow.set_tracking_uri(uri)
    with mlflow.start_run() as bare:
        mlflow.log_param("x", 1)
    code, _, err = _main(capsys, f"run_id={bare.info.run_id}", "trial=0", f"tracking_uri={uri}")
    assert code == 2 and err.count("\n") == 1 and "has no fitted feature" in err, err


def test_module_runs_as_a_command(recorded_run, tmp_path):
    cwd, uri, run_id = recorded_run
    r = subprocess.run([sys.executable, "-m", "framework.view", f"run_id={run_id}", "trial=1", f"tracking_uri={uri}",
                        "log=false"], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / f"view_{run_id[:8]}_test1.html").is_file() and "wrote    view_" in r.stdout
    assert "Traceback" not in r.stderr
