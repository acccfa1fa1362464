"""The Softbot paper protocol, shrunk: a few short lead-through trials of the TX90, two
architectures for a few epochs, one online lead and a short playback, the Franka with
a few hundred samples. What it checks is that every table, figure and metric the
protocol promises is logged, that bad settings stop it before simulating, and the
push-episode bookkeeping its heuristics table rests on."""
import numpy as np
import pytest

from framework.interfaces import FeatureSeq
from plugins.protocols.softbot_paper import detection, push_episodes
from conftest import mlflow_runs

SMALL = ["experiment=softbot_paper", "protocol.samples=900", "task.duration=12", "protocol.architectures=[MLP5L,MLP5L_ND]",
         "protocol.epochs=2", "detector.batch_size=64", "protocol.online={points:1,key_poses:2,order:[1,2,1],"
         "speed:0.05,max_time:6.0,tolerance:0.01}", "protocol.other={robot:franka,samples:300,points:0}"]


def test_protocol_logs_tables_figures_and_metrics(tmp_path):
    from conftest import run_cli

    r = run_cli(SMALL, tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "MLP5L" in r.stdout and "paper" in r.stdout
    client, runs = mlflow_runs(tmp_path)
    run = next(x for x in runs if x.data.tags.get("protocol") == "softbot_paper")
    assert run.info.status == "FINISHED"
    m = run.data.metrics
    for a in ("MLP5L", "MLP5L_ND"):
        for k in ("force", "direction", "combined"):
            assert 0.0 <= m[f"table1/{a}/{k}"] <= 1.0 and 0.0 <= m[f"table1_val/{a}/{k}"] <= 1.0
    for v in ("none", "threshold", "vote", "both"):
        assert 0.0 <= m[f"heuristics/{v}/missed"] <= 1.0 and f"heuristics/{v}/combined" in m
    assert m["online/tx90/step_cost_median_ms"] > 0 and "online/tx90/playback_max_error" in m
    assert 0.0 <= m["online/tx90/agreement"] <= 1.0 and 0.0 <= m.get("online/tx90/false_push", 0.0) <= 1.0
    assert 0.0 <= m["other/franka/force"] <= 1.0
    figs = {a.path for a in client.list_artifacts(run.info.run_id, "figures")}
    assert {"figures/table2.png", "figures/fig6.png", "figures/fig7.png", "figures/online_tx90.png"} <= figs
    t1 = open(client.download_artifacts(run.info.run_id, "results/table1.csv")).read().splitlines()
    assert t1[0].startswith("architecture,force,direction,combined") and len(t1) == 3
    assert t1[1].split(",")[7:10] == ["0.0380", "0.0160", "0.0450"]  # the paper's MLP5L beside ours
    t2 = open(client.download_artifacts(run.info.run_id, "results/table2.csv")).read().splitlines()
    assert len(t2) == 12 and t2[0].split(",")[1:] == ["none", "+x", "-x", "+y", "-y", "+x+y", "+x-y", "-x+y", "-x-y",
                                                      "+z", "-z"]
    online = open(client.download_artifacts(run.info.run_id, "results/online_tx90.csv")).read().splitlines()
    assert sum(",playback," in line for line in online) == 3


@pytest.mark.parametrize("override, message", [
    ("protocol.architectures=[MLP7]", "architectures"),
    ("protocol.architectures=[MLP5L] protocol.reference=MLP4L", "reference"),
    ("feature=skill_frame", "softbot_window"),
    ("protocol.heuristics={force_threshold:1.5,vote:[5,3]}", "heuristics"),
    ("robot=pr2", "pr2"),
])
def test_bad_settings_stop_before_simulating(tmp_path, override, message):
    from conftest import run_cli

    r = run_cli(["experiment=softbot_paper", *override.split()], tmp_path, timeout=120)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").rglob("*.npz"))


def test_push_episodes_and_detection_lag():
    y = np.array([0, 0, 3, 3, 3, 0, 0, 5, 5, 0, 0, 0])
    assert push_episodes(y) == [(2, 5, 3), (7, 9, 5)]
    seq = FeatureSeq(np.arange(12) * 0.04, np.zeros((12, 1)), ("a",), sample_labels=y)
    pred = np.array([0, 0, 0, 3, 3, 0, 1, 0, 0, 0, 0, 0])  # the first push found one sample late, the second never
    d = detection([seq], [pred], rate=25.0, grace=0.04)
    assert d["pushes"] == 2 and d["missed"] == 0.5 and d["lag_median"] == pytest.approx(0.04)
    assert d["false_push_rate"] == pytest.approx(1 / 7)
