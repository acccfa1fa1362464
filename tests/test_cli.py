"""End to end: the CLI on the shrunk `smoke` experiment, MLflow writing to a temporary
store in the test's working directory."""
import re
from pathlib import Path

import pytest

from framework.trial import Trial
from conftest import mlflow_runs


def _one_line_error(r, *needles):
    assert r.returncode == 2, (r.stdout[-2000:], r.stderr[-2000:])
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in r.stderr, r.stderr
    for n in needles:
        assert n in errors[0], errors[0]


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    from conftest import run_cli

    cwd = tmp_path_factory.mktemp("e2e")
    r = run_cli(["experiment=smoke"], cwd)
    assert r.returncode == 0, r.stderr[-4000:]
    return cwd, r


def test_run_prints_a_summary_and_records_mlflow(first_run):
    cwd, r = first_run
    out = r.stdout
    for text in ("missed failures", "false alarms", "judged failure", "no_peg", "mlflow run", "simulated"):
        assert text in out, out
    client, runs = mlflow_runs(cwd)
    assert len(runs) == 1
    run = runs[0]
    assert run.info.status == "FINISHED"
    assert run.data.params["detector.k"] == "4" and run.data.params["task._target_"].endswith("PegTask")
    assert run.data.params["seed"] == "0" and run.data.params["protocol.train.success"] == "3"
    assert run.data.tags["protocol"] == "train_test" and not [k for k in run.data.params if k.startswith("dataset")]
    for m in ("missed_failures", "false_alarms", "accuracy", "time_total_s"):
        assert m in run.data.metrics
    arts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"config.yaml", "figures", "model", "results"} <= arts
    figs = {a.path for a in client.list_artifacts(run.info.run_id, "figures")}
    assert figs == {"figures/confusion_matrix.png", "figures/hose.png"}
    images = {a.path.split("+")[0] for a in client.list_artifacts(run.info.run_id, "images")}
    assert images == {"images/figures~confusion_matrix", "images/figures~hose"}  # comparable across runs
    # smoke's 3 training trials are too few: the summary and the run say its rates mean nothing
    caveats = [line for line in out.splitlines() if line.startswith("caveat ")]
    assert len(caveats) == 1 and "not meaningful" in caveats[0], out
    assert run.data.tags["meaningful"] == "false" and "not meaningful" in run.data.tags["caveat"]
    assert "detector    k=4, l=20," in out  # not 4.0: as detector.k=4 on the command line prints it


def test_the_time_line_lists_every_phase_and_adds_up(first_run):
    import re

    _, r = first_run
    line = next(x for x in r.stdout.splitlines() if x.startswith("time "))
    parts, total = line.split("; total ")
    phases = dict((m[0], float(m[1])) for m in re.findall(r"([a-zA-Z][a-zA-Z ]*?) (\d+\.\d) s", parts[4:]))
    assert list(phases) == ["startup", "checks", "MLflow store", "trials", "features and fit", "judging",
                            "results and figures"], line
    assert round(sum(phases.values()) * 10) == round(float(total.split()[0]) * 10), line
    assert phases["startup"] > 0 and phases["MLflow store"] > 0 and phases["results and figures"] > 0, line


def test_the_trials_table_is_rounded_with_units_in_its_header(first_run):
    import csv
    import io

    cwd, _ = first_run
    client, runs = mlflow_runs(cwd)
    path = client.download_artifacts(runs[0].info.run_id, "results/trials.csv", str(cwd))
    rows = list(csv.DictReader(io.StringIO(Path(path).read_text())))
    assert list(rows[0]) == ["label", "seed", "judged_failed", "first_alarm_s", "onset_s", "name", "latency_s",
                             "alarm_before_onset"]
    failed = [r for r in rows if r["label"] != "success"]
    assert len(rows) == 6 and all(r["onset_s"] for r in failed)
    for r in rows:
        for k in ("first_alarm_s", "onset_s", "latency_s"):
            assert r[k] == "" or len(r[k].split(".")[1]) == 4, r
    assert all(r["onset_s"] == "" for r in rows if r["label"] == "success")


def test_second_run_reuses_the_cached_trials(first_run):
    from conftest import run_cli

    cwd, _ = first_run
    r = run_cli(["experiment=smoke", "detector.k=3"], cwd)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "simulated 0, from cache" in r.stdout
    _, runs = mlflow_runs(cwd)
    assert [x.data.params["detector.k"] for x in runs[-2:]] == ["4", "3"]
    # told apart by name: what ran and the overrides given; the preset and overrides as tags
    assert [x.info.run_name for x in runs[-2:]] == ["peg-franka-pybullet-tpem [experiment=smoke]",
                                                    "peg-franka-pybullet-tpem [experiment=smoke,detector.k=3]"]
    assert [x.data.tags["experiment"] for x in runs[-2:]] == ["smoke", "smoke"]
    assert runs[-1].data.tags["overrides"] == "experiment=smoke detector.k=3"
    assert runs[-1].data.tags["plugin.task"] == "peg" and runs[-1].data.tags["plugin.backend"] == "pybullet"
    assert "workflowType=machine_learning&viewStateShareKey=framework" in r.stdout


def test_corrupt_cache_file_is_reported_discarded_and_regenerated(first_run):
    from conftest import run_cli

    cwd, _ = first_run
    files = sorted((Path(cwd) / "cache").rglob("*.npz"))
    assert files
    files[0].write_bytes(b"garbage")
    r = run_cli(["experiment=smoke", "tracking=none"], cwd)
    assert r.returncode == 0, r.stderr[-3000:]
    assert files[0].name in r.stdout + r.stderr
    assert "1 corrupt cache file(s) discarded" in r.stdout and "simulated 1," in r.stdout
    Trial.load(files[0])  # regenerated and readable


@pytest.mark.parametrize("args, needles", [
    (["detector=nope"], ["unknown detector 'nope'", "available: ", "tpem"]),
    (["task=nope"], ["unknown task 'nope'", "peg"]),
    (["detector.k=0"], ["k=0", "> 0"]),
    (["detector.k=-2"], ["k=-2"]),
    (["detector.l=0"], ["l=0", "integer >= 1"]),
    (["detector.segment_duration=0"], ["segment_duration=0"]),
    (["protocol.train.success=0"], ["zero training trials"]),
    (["+protocol.test.nope=3"], ["no outcome 'nope'", "success"]),
    (["protocol.test.nope=3"], ["Could not override 'protocol.test.nope'"]),
    (["detector.k=abc"], ["k='abc'"]),
    (["robot=franka", "nonsense"], ["nonsense"]),
    (["+detector.bogus=1"], ["no parameter 'bogus'"]),
    (["protocol=nope"], ["unknown protocol 'nope'", "train_test", "tpem_paper"]),
    (["seed=-1"], ["seed=-1", "integer >= 0"]),
    (["protocol.seed=3"], ["protocol.seed"]),
])
def test_bad_input_fails_in_one_line_before_simulating(cli, args, needles):
    r = cli(*args)
    _one_line_error(r, *needles)
    assert not (cli.cwd / "cache").exists() and not (cli.cwd / "mlflow.db").exists()


def test_help_lists_groups_and_plugins(cli):
    r = cli("--help")
    assert r.returncode == 0
    for text in ("robot", "backend", "task", "feature", "detector", "protocol", "tracking", "experiment",
                 "tpem", "peg", "franka", "pybullet", "skill_frame", "train_test", "door_paper", "mlflow ui"):
        assert text in r.stdout
    # the columns line up however long a name is (kitting_multimodal, lstm_dagmm)
    rows = r.stdout.split("installed plugins")[1].splitlines()[1:]
    rows = [x for x in rows if x.startswith("  ") and "[" in x]
    assert len(rows) > 40
    starts = {tuple(m.start() for m in re.finditer(r"(?<=  )[^ ]", x)) for x in rows}  # where each column starts
    assert len(starts) == 1 and len(next(iter(starts))) == 4, rows
    groups = [x for x in r.stdout.split("options:")[1].split("installed plugins")[0].splitlines() if x.strip()]
    assert len({tuple(m.start() for m in re.finditer(r"(?<=  )[^ ]", x)) for x in groups}) == 1, groups


def test_cfg_job_prints_the_config_with_the_units_of_its_yaml_files(cli):
    import yaml
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from framework import registry
    from framework.cli import CONF_DIR

    r = cli("experiment=smoke", "detector.k=3", "--cfg", "job")
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    out = r.stdout
    for text in ("  clearance: 0.0001  # m, diametral clearance", "  k: 3  # z-score threshold",
                 "  segment_duration: 0.05  # s;", "seed: 0  # the experiment's one seed", "  push_force: 15.0  # N,",
                 "  cart_stiffness_rot: 150.0  # N m/rad"):
        assert text in out, out
    # the same config as Hydra's own --cfg job (comments aside)
    registry.register_configs(CONF_DIR)
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose("config", overrides=["experiment=smoke", "detector.k=3"])
    GlobalHydra.instance().clear()
    assert yaml.safe_load(out) == yaml.safe_load(OmegaConf.to_yaml(cfg))
    assert "_target_: plugins.detectors.tpem.TPEM" in out and "cache.dir" not in out
    assert not (cli.cwd / "cache").exists() and not (cli.cwd / "mlflow.db").exists()


def test_cfg_job_with_a_sweep_or_a_bad_override_is_one_line(cli):
    r = cli("-m", "detector.k=3,4", "--cfg", "job")
    _one_line_error(r, "--cfg", "--multirun (-m)", "detector.k=3 --cfg job")
    r = cli("--info", "-m")
    _one_line_error(r, "--multirun and --info cannot be combined")
    r = cli("detector.nope=1", "--cfg", "job")
    _one_line_error(r, "nope")


def test_replay_help_is_plain_text():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "framework.replay", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "run_id=<id>" in r.stdout
    assert "``" not in r.stdout and "Monitor.update" in r.stdout


def test_multirun_sweep_makes_child_runs_of_one_parent(first_run):
    from conftest import run_cli

    cwd, _ = first_run
    r = run_cli(["-m", "experiment=smoke", "detector.l=5,10", "figures=false"], cwd)
    assert r.returncode == 0, r.stderr[-3000:]
    client, runs = mlflow_runs(cwd)
    children = [x for x in runs if "mlflow.parentRunId" in x.data.tags and x.data.params.get("detector.l") in ("5", "10")]
    assert len(children) == 2 and len({c.data.tags["mlflow.parentRunId"] for c in children}) == 1
    parent = client.get_run(children[0].data.tags["mlflow.parentRunId"])
    assert parent.info.status == "FINISHED" and all(c.info.status == "FINISHED" for c in children)
    # the same naming function as a plain run: what ran, then the job's overrides
    assert sorted(c.info.run_name for c in children) == [
        f"peg-franka-pybullet-tpem [experiment=smoke,detector.l={v},figures=False]" for v in (10, 5)]


def test_a_feature_the_robot_cannot_feed_is_refused_before_simulating(cli):
    # the UR10e has no flange sensor, so no ft_E
    r = cli("robot=ur10e", "feature=signals", "feature.signals=[ft_E]")
    _one_line_error(r, "needs ft_E", "ur10e")
    assert not (cli.cwd / "cache").exists()
