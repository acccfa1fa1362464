"""The kitting comparison's protocol (plugins/protocols/kitting_paper.py): the anomaly
window's labels, the AUC per movement, and a run on recorded Baxter bags (synthetic,
written by the test: a wrist push in the failed ones, its moment in a manifest) with two
detectors and two modality combinations, logging Tables 4 and 5 and the per-type AUC."""
import subprocess
import sys

import numpy as np
import pytest

from plugins.protocols.kitting_paper import ALL_COMBINATIONS, combination_name, mean_movement_auc, window_labels
from conftest import mlflow_runs
from test_baxter_bags import EXAMPLE, write_baxter_bag


def test_window_labels():
    t = np.arange(0, 5, 0.1)
    y = window_labels(t, 2.0, [-1.0, 1.0])
    assert y.sum() == 21 and t[y].min() == pytest.approx(1.0) and t[y].max() == pytest.approx(3.0)
    one = window_labels(t, 2.03, [0.0, 0.0])  # the sample nearest the moment
    assert one.sum() == 1 and t[one][0] == pytest.approx(2.0)
    after = window_labels(t, 2.0, [0.0, 1.0])
    assert t[after].min() == pytest.approx(2.0) and after.sum() == 11
    assert not window_labels(t, None, [-1.0, 1.0]).any()


def test_mean_movement_auc_skips_movements_with_one_class():
    rng = np.random.default_rng(0)
    y = np.r_[np.zeros(50, bool), np.ones(50, bool), np.zeros(30, bool)]
    mv = np.r_[np.full(100, 3), np.full(30, 4)]
    perfect = y.astype(float) + rng.normal(0, 0.01, len(y))
    mean, per = mean_movement_auc(perfect, y, mv)
    assert per == {3: pytest.approx(1.0)} and mean == pytest.approx(1.0)
    mean, _ = mean_movement_auc(rng.normal(size=len(y)), y, mv)
    assert 0.3 < mean < 0.7
    assert np.isnan(mean_movement_auc(perfect[100:], y[100:], mv[100:])[0])


def test_combinations():
    assert [combination_name(c) for c in ALL_COMBINATIONS] == ["F", "V", "T", "F+V", "F+T", "V+T", "F+V+T"]


def test_protocol_on_recorded_baxter_bags(tmp_path):
    logs = tmp_path / "logs"
    for i in range(5):
        write_baxter_bag(logs / "success" / f"s{i}.bag", i, n=300)
    lines = ["trial,label,onset"]
    for i in range(4):
        write_baxter_bag(logs / "failed" / f"f{i}.bag", 20 + i, n=300, push=True)
        lines.append(f"f{i}.bag,collision,{100 / 100.0}")  # the push starts at sample n // 3 (100 Hz)
    lines.append("s0.bag,success,")
    (logs / "manifest.csv").write_text("\n".join(lines) + "\n")
    r = subprocess.run(
        [sys.executable, "-m", "framework", f"--config-dir={EXAMPLE.parent.parent}", "experiment=baxter_kitting_bags",
         "protocol=kitting_paper", f"dataset.path={logs}", "dataset.manifest=manifest.csv",
         "protocol.detectors=[ae,dagmm]", "protocol.combinations=[[wrench],[velocity],[wrench,velocity]]", "protocol.norms=[true]",
         "protocol.window=[0.0,0.5]", "protocol.windows=[[0.0,0.0],[-1.0,1.0]]", "protocol.train_share=0.6",
         "protocol.detector_params={ae:{epochs:20},dagmm:{epochs:10}}"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "kitting comparison" in r.stdout and "best:" in r.stdout
    client, runs = mlflow_runs(tmp_path)
    run = runs[-1]
    assert run.info.status == "FINISHED"
    m = run.data.metrics
    assert m["data/test_anomalous"] == 4 and m["data/train_nominal"] == 3
    for d in ("ae", "dagmm"):
        for c in ("F", "V"):
            assert 0.0 <= m[f"table4/{c}/norms/{d}"] <= 1.0
        assert 0.0 <= m[f"types/collision/{d}"] <= 1.0 and f"table5/0_0/{d}" in m
    # the push (0.5 s from the labelled moment, the window judged) is in the wrist force
    # only: the wrench modality finds it, the velocity one cannot
    assert m["table4/F/norms/mean"] > 0.8, m["table4/F/norms/mean"]
    assert m["table4/F/norms/mean"] > m["table4/V/norms/mean"] + 0.2
    t4 = open(client.download_artifacts(run.info.run_id, "results/table4.csv")).read().splitlines()
    assert t4[0] == "modalities,norms,ae,dagmm,mean" and len(t4) == 4 and t4[3].startswith("F+V,yes,")
    assert 0.0 <= m["table4/F_V/norms/mean"] <= 1.0
    left = open(client.download_artifacts(run.info.run_id, "results/left_out.csv")).read()
    assert "nothing left out" in left
    figs = {a.path for a in client.list_artifacts(run.info.run_id, "figures")}
    assert "figures/roc.png" in figs
