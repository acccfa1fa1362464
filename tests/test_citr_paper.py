"""The CITR paper protocol, shrunk: two classes of two robots each, a few rotations."""
import numpy as np
import pytest
from conftest import mlflow_runs

SHORT = "sweep_time:0.4,press_time:0.2,hold_time:0.1,settle_time:0.1"
# two classes of peg work: a gentle press with a wide sweep, a firm one with a narrow sweep
A = "{name:%s,robot:%s,task:peg,count:2,kind:%s,params:{" + SHORT + ",push_force:10.0,sweep:0.004}}"
B = "{name:%s,robot:%s,task:peg,count:2,kind:%s,params:{" + SHORT + ",push_force:25.0,sweep:0.001}}"
SMALL = ["experiment=citr_paper",
         "protocol.groups={franka:[%s,%s],ur:[%s,%s]}" % (A % ("gentle", "franka", "g"), B % ("firm", "franka", "f"),
                                                         A % ("gentle", "ur5e", "g"), B % ("firm", "ur5e", "f")),
         "protocol.angle_study={robot:franka,task:peg,count:2,conditions:[{name:a,params:{" + SHORT + "}},"
         "{name:b,params:{" + SHORT + ",clearance:0.0003}}]}",
         "protocol.n_rotations=20", "protocol.samples_per_trial=50",
         "protocol.mounting_study={mountings:[wall],count:1}"]


def test_protocol_logs_tables_figures_and_accuracies(tmp_path):
    from conftest import run_cli

    r = run_cli(SMALL, tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "CITR paper" in r.stdout and "SSIM across classes" in r.stdout
    client, runs = mlflow_runs(tmp_path)
    run = next(x for x in runs if x.data.tags.get("protocol") == "citr_paper")
    assert run.info.status == "FINISHED"
    m = run.data.metrics
    for g in ("franka", "ur"):
        for c in ("gentle", "firm"):
            # the invariant classifier sees the same x under every rotation: flat
            assert m[f"{g}/invariant_acc_std/{c}"] < 1e-9
            assert 0.0 <= m[f"{g}/invariant_acc/{c}"] <= 1.0
            assert f"{g}/raw_acc_std/{c}" in m
        assert 0.0 <= m[f"{g}/nearest_loo_acc"] <= 1.0
        assert {"per_sample", "per_sample_vote", "nearest_fingerprint", "fingerprint_regression"} <= {
            k.split("/")[-1] for k in m if k.startswith(f"{g}/heldout_acc/")}
    assert -1.0 <= m["ssim_across_min"] <= m["ssim_across_max"] <= 1.0
    assert "table3_ssim_min" in m and "across/franka_to_ur/nearest_fingerprint" in m
    figs = {a.path for a in client.list_artifacts(run.info.run_id, "figures")}
    assert {"figures/fingerprint_franka_gentle.png", "figures/fig7_ur.png", "figures/table2_franka.png",
            "figures/table3.png"} <= figs
    acc = open(client.download_artifacts(run.info.run_id, "results/accuracy.csv")).read().splitlines()
    assert acc[0].startswith("group,class,paper class") and len(acc) == 5
    t2 = open(client.download_artifacts(run.info.run_id, "results/table2_ur.csv")).read().splitlines()
    assert t2[0] == "class,gentle,firm" and len(t2) == 3
    # the classes again on wall-mounted robots, judged by the table-trained classifiers
    for g in ("franka", "ur"):
        for c in ("gentle", "firm"):
            assert 0.0 <= m[f"{g}/mounting/wall/invariant_acc/{c}"] <= 1.0
            assert 0.0 <= m[f"{g}/mounting/wall/raw_acc/{c}"] <= 1.0
    mount = open(client.download_artifacts(run.info.run_id, "results/mounting.csv")).read().splitlines()
    assert mount[0].startswith("group,mounting,class") and len(mount) == 5
    assert "on a wall" in r.stdout


def test_unknown_task_is_refused_before_simulating(tmp_path):
    from conftest import run_cli

    r = run_cli(["experiment=citr_paper", "protocol.angle_study=null",
                 "protocol.groups={franka:[{name:a,robot:franka,task:nosuchtask,count:2}]}"], tmp_path)
    assert r.returncode != 0
    assert "nosuchtask" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").rglob("*.npz"))


def test_bad_groups_are_a_one_line_error(tmp_path):
    from conftest import run_cli

    r = run_cli(["experiment=citr_paper", "protocol.groups={franka:[{name:a,robot:franka,task:peg,count:0}]}"],
                tmp_path)
    assert r.returncode != 0 and "groups" in r.stderr and "Traceback" not in r.stderr


def test_decimate_keeps_every_kth_sample():
    from framework.trial import Trial
    from plugins.protocols.citr_paper import decimate

    t = np.arange(100) * 0.002
    tr = Trial(t, {"x": np.arange(100.0)}, "success", meta={"rate": 500.0})
    d = decimate(tr, 100.0)
    assert d.meta["rate"] == pytest.approx(100.0) and len(d) == 20
    assert np.array_equal(d["x"][:, 0], np.arange(0, 100, 5.0))
    assert decimate(tr, 1000.0) is tr and decimate(tr, None) is tr


def test_classes_simulate_the_tasks_successful_outcome():
    from framework.errors import ConfigError
    from framework.registry import get
    from plugins.protocols.citr_paper import success_outcome

    assert success_outcome(get("task", "peg")()) == "success"
    assert success_outcome(get("task", "screw")()) == "success_first_turn"
    assert success_outcome(get("task", "screw")(), "success_second_turn") == "success_second_turn"

    class NoSuccess:
        plugin_name, outcomes = "broken", ("jam", "drop")
    with pytest.raises(ConfigError, match="no successful outcome"):
        success_outcome(NoSuccess())
