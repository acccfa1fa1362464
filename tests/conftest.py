import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True)
def _no_inherited_tracking_uri(monkeypatch):
    """Each test starts without MLFLOW_TRACKING_URI: ``mlflow.set_tracking_uri`` (an
    earlier test's in-process run with its own store) also sets that variable, and every
    later ``python -m framework`` subprocess would inherit it and log to that store."""
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)


def run_cli(args, cwd, env=None, timeout=600):
    """Run ``python -m framework`` in ``cwd`` with its own MLflow store and cache."""
    full_env = dict(os.environ)
    full_env.pop("MLFLOW_TRACKING_URI", None)
    full_env["FRAMEWORK_CACHE"] = str(Path(cwd) / "cache")
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-m", "framework", *args], cwd=cwd, env=full_env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def cli(tmp_path):
    def call(*args, env=None):
        return run_cli(list(args), tmp_path, env)
    call.cwd = tmp_path
    return call


def mlflow_runs(cwd):
    """(client, runs oldest first) of the MLflow store ``run_cli`` made in ``cwd``."""
    import mlflow

    client = mlflow.tracking.MlflowClient(tracking_uri=f"sqlite:///{cwd}/mlflow.db")
    exp = client.get_experiment_by_name("framework")
    return client, client.search_runs([exp.experiment_id], order_by=["attributes.start_time ASC"])
