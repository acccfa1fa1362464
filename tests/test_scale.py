"""Beyond one machine: the executor setting (local processes or Ray), experiments sharing
one store and one trial cache at once, a parallel Hydra sweep (joblib launcher) against an
MLflow tracking server. Ray and the joblib launcher come with the ``cluster`` extra
(``pip install -e ".[test,cluster]"``); their tests are skipped without it."""
from __future__ import annotations

import contextlib
import importlib.util
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from conftest import mlflow_runs
from framework import registry
from framework.cli import CONF_DIR
from framework.errors import ConfigError
from framework.executors import LocalExecutor, RayExecutor, make_executor
from framework.trial import Trial


def _installed(module: str) -> bool:
    """Whether ``module`` can be imported (False where its parent package is missing too)."""
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


registry.register_configs(CONF_DIR)

#: a protocol smaller than experiment=smoke: 2 training trials, 1 successful and 1 failed test trial
TINY = ["experiment=smoke", "protocol.train.success=2", "protocol.test.success=1", "protocol.test.failure=1",
        "task.sweep_time=0.3", "task.press_time=0.2", "figures=false"]

needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                               reason="Ray is not installed (pip install -e '.[test,cluster]')")
needs_joblib_launcher = pytest.mark.skipif(
    not _installed("hydra_plugins.hydra_joblib_launcher"),
    reason="hydra-joblib-launcher is not installed (pip install -e '.[test,cluster]')")
needs_submitit_launcher = pytest.mark.skipif(
    not _installed("hydra_plugins.hydra_submitit_launcher"),
    reason="hydra-submitit-launcher is not installed (pip install -e '.[test,cluster]')")


def _compose(overrides):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose("config", overrides=overrides)


@contextlib.contextmanager
def _deadline(seconds: int, what: str):
    """TimeoutError once ``seconds`` have passed (SIGALRM, main thread): a bounded test."""
    def expire(signum, frame):
        raise TimeoutError(f"{what} took more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _trial_files(cache: Path) -> dict[str, Path]:
    return {p.name: p for p in sorted(Path(cache).rglob("*.npz"))}


def _same_trials(a: Path, b: Path) -> None:
    ta, tb = Trial.load(a), Trial.load(b)
    assert ta.label == tb.label and ta.onset == tb.onset and list(ta.signals) == list(tb.signals)
    np.testing.assert_array_equal(ta.t, tb.t)
    for name in ta.signals:
        np.testing.assert_array_equal(ta.signals[name], tb.signals[name])


# -- the executor setting ------------------------------------------------------------------
def test_executor_config_errors_are_one_line():
    assert isinstance(make_executor(None, 2), LocalExecutor)
    assert isinstance(make_executor({"name": "local"}, 2), LocalExecutor)
    with pytest.raises(ConfigError, match=r"executor 'spark' is unknown; allowed: local, ray"):
        make_executor({"name": "spark"}, 2)
    with pytest.raises(ConfigError, match=r"executor=local has no setting 'address'"):
        make_executor({"name": "local", "address": "auto"}, 2)
    with pytest.raises(ConfigError, match=r"executor=ray has no setting 'gpus'; allowed: address, num_cpus"):
        make_executor({"name": "ray", "gpus": 1}, 2)


def test_ray_executor_checks_its_settings_before_anything_runs(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    with pytest.raises(ConfigError, match=r"executor=ray needs Ray, which is not installed; .*\[cluster\]"):
        RayExecutor(2).check()
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: object() if name == "ray" else real(name, *a))
    with pytest.raises(ConfigError, match=r"executor.address='nowhere' is invalid; allowed: null"):
        RayExecutor(2, address="nowhere").check()
    with pytest.raises(ConfigError, match=r"executor.num_cpus=0 is invalid"):
        RayExecutor(2, num_cpus=0).check()
    RayExecutor(2, address="ray://head:10001").check()
    RayExecutor(2, address="auto").check()


def test_cli_refuses_an_unknown_executor_in_one_line(cli):
    r = cli("executor=spark")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert "error: unknown executor 'spark'; available: local, ray" in r.stderr
    assert not (cli.cwd / "cache").exists()


def test_every_setting_of_the_ray_config_is_one_the_executor_takes():
    cfg = _compose(["executor=ray"])
    from omegaconf import OmegaConf

    ex = make_executor(OmegaConf.to_container(cfg.executor), 2)
    assert isinstance(ex, RayExecutor) and ex.address is None and ex.num_cpus == 1


@needs_ray
def test_a_protocol_on_local_ray_gives_the_local_executors_trials_and_metrics(tmp_path, monkeypatch):
    """A Ray instance of 2 CPUs on loopback, started here: the tiny protocol simulated on
    Ray gives the trials (bit for bit) and metrics of local processes; the trials came back
    to this process, which cached them."""
    import ray

    from framework.cache import parallel_map
    from framework.experiment import run_experiment

    monkeypatch.chdir(tmp_path)
    with _deadline(900, "the Ray comparison"):
        local = run_experiment(_compose(TINY + ["tracking=none", "workers=2", f"cache.dir={tmp_path / 'local'}"]))
        ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False,
                 configure_logging=False)
        try:
            on_ray = run_experiment(_compose(TINY + ["tracking=none", "workers=2", "executor=ray",
                                                     f"cache.dir={tmp_path / 'ray'}"]))
            # Context.map's path: results in order, whatever worker ran them
            squares = parallel_map(np.square, [np.arange(i + 1.0) for i in range(5)], workers=2,
                                   executor=RayExecutor(2), cost=lambda a: a.size)
            assert ray.is_initialized()  # a Ray the caller started is left running
        finally:
            ray.shutdown()
    for name in ("missed_failures", "false_alarms", "accuracy", "test_trials_success", "test_trials_failure"):
        assert on_ray["metrics"].get(name) == local["metrics"].get(name), name
    a, b = _trial_files(tmp_path / "local"), _trial_files(tmp_path / "ray")
    assert len(a) == 4 and a.keys() == b.keys()
    for key in a:
        _same_trials(a[key], b[key])
    assert [s.tolist() for s in squares] == [np.square(np.arange(i + 1.0)).tolist() for i in range(5)]


# -- four experiments at once on one folder --------------------------------------------------
def test_four_experiments_at_once_share_one_store_and_one_cache(tmp_path):
    """Four runs started together in one working directory (one mlflow.db, one trial
    cache, the same trials): all finish, four runs are recorded, and every cache file
    is whole (it loads) with no temporary file left behind."""
    env = dict(os.environ, FRAMEWORK_CACHE=str(tmp_path / "cache"))
    env.pop("MLFLOW_TRACKING_URI", None)
    procs = [subprocess.Popen([sys.executable, "-m", "framework", *TINY, "workers=1", f"detector.k={k}"],
                              cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k in (2, 3, 4, 5)]
    outs = []
    try:
        for p in procs:
            outs.append(p.communicate(timeout=900))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    client, runs = mlflow_runs(tmp_path)
    assert len(runs) == 4 and all(r.info.status == "FINISHED" for r in runs)
    assert sorted(r.data.params["detector.k"] for r in runs) == ["2", "3", "4", "5"]
    files = _trial_files(tmp_path / "cache")
    assert len(files) == 4
    for f in files.values():
        Trial.load(f)
    assert not [p for p in (tmp_path / "cache").rglob("*") if p.is_file() and p.suffix != ".npz"]


# -- a parallel sweep against a tracking server ---------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _mlflow_server(folder: Path, timeout: float = 180.0):
    """``mlflow server`` on loopback with a sqlite backend and a served artifact root;
    yields its URI once it answers, kills its process group at the end."""
    port = _free_port()
    mlflow_bin = Path(sys.executable).with_name("mlflow")
    command = [str(mlflow_bin), "server", "--host", "127.0.0.1", "--port", str(port), "--workers", "1",
               "--backend-store-uri", f"sqlite:///{folder / 'server.db'}",
               "--artifacts-destination", str(folder / "artifacts")]
    log = open(folder / "server.log", "w")
    proc = subprocess.Popen(command, cwd=folder, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    uri = f"http://127.0.0.1:{port}"
    try:
        end = time.monotonic() + timeout
        while True:
            try:
                with urllib.request.urlopen(f"{uri}/health", timeout=5) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > end:
                raise RuntimeError(f"mlflow server did not answer: {(folder / 'server.log').read_text()[-2000:]}")
            time.sleep(1.0)
        yield uri
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(20)
        log.close()


@needs_joblib_launcher
def test_a_joblib_sweep_against_a_tracking_server_records_every_run(tmp_path):
    """A 4-job sweep in 2 joblib processes logs to an MLflow server started here: one
    parent run, four FINISHED children linked to it, each with its params, metrics,
    config and model artifacts, the artifacts stored by the server."""
    import mlflow

    with _mlflow_server(tmp_path) as uri:
        env = dict(os.environ, FRAMEWORK_CACHE=str(tmp_path / "cache"), MLFLOW_TRACKING_URI=uri)
        r = subprocess.run([sys.executable, "-m", "framework", "-m", *TINY, "workers=1", "detector.k=2,3,4,5",
                            "hydra/launcher=joblib", "hydra.launcher.n_jobs=2"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stderr[-3000:]
        client = mlflow.tracking.MlflowClient(tracking_uri=uri)
        exp = client.get_experiment_by_name("framework")
        runs = client.search_runs([exp.experiment_id])
        children = [x for x in runs if "mlflow.parentRunId" in x.data.tags]
        parents = [x for x in runs if "mlflow.parentRunId" not in x.data.tags]
        assert len(children) == 4 and len(parents) == 1, [x.info.run_name for x in runs]
        assert {c.data.tags["mlflow.parentRunId"] for c in children} == {parents[0].info.run_id}
        assert parents[0].info.status == "FINISHED" and parents[0].info.run_name.startswith("sweep peg-franka-pybullet-tpem")
        assert sorted(c.data.params["detector.k"] for c in children) == ["2", "3", "4", "5"]
        for c in children:
            assert c.info.status == "FINISHED"
            assert {"missed_failures", "false_alarms", "accuracy", "time_total_s"} <= set(c.data.metrics)
            assert c.info.artifact_uri.startswith("mlflow-artifacts:"), c.info.artifact_uri
            top = {a.path for a in client.list_artifacts(c.info.run_id)}
            assert {"config.yaml", "model", "results"} <= top
            model = {a.path for a in client.list_artifacts(c.info.run_id, "model")}
            assert {"model/detector.skops", "model/detector.json"} <= model
            got = mlflow.artifacts.download_artifacts(run_id=c.info.run_id, artifact_path="config.yaml",
                                                      dst_path=str(tmp_path / "dl" / c.info.run_id),
                                                      tracking_uri=uri)
            assert "detector" in Path(got).read_text()
        stored = {p.name for p in (tmp_path / "artifacts").rglob("*") if p.is_file()}
        assert {"config.yaml", "detector.skops", "trials.csv"} <= stored
    assert not (tmp_path / "mlflow.db").exists()  # nothing went to a local store


@needs_ray
def test_ctrl_c_under_ray_ends_the_run_killed_in_one_line_and_stops_ray(tmp_path):
    """SIGINT to the command's process group (a terminal's Ctrl-C) once Ray's first trial
    is cached: exit 130, one line naming the KILLED run, the finished trials cached, and
    the Ray instance the run started shut down (no raylet left)."""
    from conftest import mlflow_runs

    cache = tmp_path / "cache"
    env = dict(os.environ, FRAMEWORK_CACHE=str(cache))
    proc = subprocess.Popen([sys.executable, "-m", "framework", "experiment=quick", "executor=ray", "workers=2",
                             "figures=false"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        end = time.monotonic() + 300
        while not list(cache.rglob("*.npz")):
            assert proc.poll() is None and time.monotonic() < end, "no trial was cached in time"
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err[-2000:]
    last = err.strip().splitlines()[-1]
    assert last.startswith("interrupted by SIGINT: run ") and "ended KILLED" in last, err[-2000:]
    assert "Traceback" not in err
    _, runs = mlflow_runs(tmp_path)
    assert [r.info.status for r in runs] == ["KILLED"]
    alive = subprocess.run(["pgrep", "-s", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert alive == [], f"processes of the run's session still alive: {alive}"


@needs_submitit_launcher
def test_a_submitit_sweep_makes_child_runs_of_one_parent(tmp_path):
    """hydra/launcher=submitit_local: the SLURM launcher's code with local processes in
    place of cluster jobs. Each job becomes a FINISHED child of the sweep's parent run."""
    from conftest import mlflow_runs

    env = dict(os.environ, FRAMEWORK_CACHE=str(tmp_path / "cache"))
    r = subprocess.run([sys.executable, "-m", "framework", "-m", *TINY, "workers=1", "detector.k=3,4",
                        "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    _, runs = mlflow_runs(tmp_path)
    parents = [x for x in runs if "mlflow.parentRunId" not in x.data.tags]
    children = [x for x in runs if "mlflow.parentRunId" in x.data.tags]
    assert len(parents) == 1 and parents[0].info.run_name.startswith("sweep ")
    assert parents[0].info.status == "FINISHED"
    assert {c.data.tags["mlflow.parentRunId"] for c in children} == {parents[0].info.run_id}
    assert sorted(c.data.params["detector.k"] for c in children) == ["3", "4"]
    assert all(c.info.status == "FINISHED" and "missed_failures" in c.data.metrics for c in children)


# -- a sweep's parent run, whatever launcher runs its jobs ------------------------------------
def _parent_of(args):
    """A sweep job in its own process: the parent run it finds or makes."""
    uri, folder, job = args
    from framework.tracking import Sweep, open_store

    mlflow, exp = open_store(uri, "framework")
    return Sweep(folder, job).parent_run(mlflow, exp.experiment_id, "peg-tpem")


def test_jobs_started_at_once_share_one_parent_run_and_a_job_elsewhere_finds_it(tmp_path, monkeypatch):
    import multiprocessing as mp

    import mlflow

    from framework.tracking import PARENT_MARKER, SWEEP_TAG

    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    folder = str(tmp_path / "sweep")
    with mp.get_context("spawn").Pool(4) as pool:
        ids = pool.map(_parent_of, [(uri, folder, j) for j in range(4)])
    assert len(set(ids)) == 1
    client = mlflow.tracking.MlflowClient(tracking_uri=uri)
    runs = client.search_runs([client.get_experiment_by_name("framework").experiment_id])
    assert len(runs) == 1 and runs[0].data.tags[SWEEP_TAG] == str(Path(folder).resolve())
    # a job on a machine without the sweep folder (no marker) finds the parent by its tag
    (Path(folder) / PARENT_MARKER).unlink()
    assert _parent_of((uri, folder, 4)) == ids[0]


def test_the_parent_is_settled_from_its_children_and_the_failed_jobs_of_other_processes(tmp_path, monkeypatch):
    import mlflow

    from framework.tracking import Sweep, failed_jobs, open_store, settle_parent

    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    mlflow_, exp = open_store(uri, "framework")
    sweep = Sweep(str(tmp_path / "sweep"), 0)
    parent = sweep.parent_run(mlflow_, exp.experiment_id, "peg-tpem")
    client = mlflow.tracking.MlflowClient(tracking_uri=uri)
    for job in range(2):
        child = client.create_run(exp.experiment_id, tags={"mlflow.parentRunId": parent})
        client.set_terminated(child.info.run_id, "FINISHED")
    client.set_terminated(parent, "FINISHED")  # as the last child to close left it
    assert settle_parent(client, parent, sweep.dir) == "FINISHED"
    # job 2 failed in a joblib process before its run, its store update lost: the folder says so
    Sweep(str(sweep.dir), 2, "detector.k=-1").record_failure("tpem: k=-1 is invalid", mistake=True)
    assert [d["job"] for d in failed_jobs(sweep.dir)] == [2]
    assert settle_parent(client, parent, sweep.dir) == "FAILED"
    tags = client.get_run(parent).data.tags
    assert tags["failed_jobs"] == "2" and "job 2 (detector.k=-1): tpem: k=-1 is invalid" in tags["error"]
