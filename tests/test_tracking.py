import pytest

from framework.testing import synthetic_sequences
from framework.tracking import flatten, load_detector, load_model, tracked_run
from plugins.detectors.tpem import TPEM
from plugins.features.skill_frame import SkillFrame


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A store in a temporary folder; runs there too, since MLflow puts the artifacts
    of a SQLite store under ./mlruns of the working directory."""
    import os

    d = tmp_path_factory.mktemp("mlflow")
    old = os.getcwd()
    os.chdir(d)
    yield f"sqlite:///{d}/mlflow.db"
    os.chdir(old)


def _status(uri, run_id):
    import mlflow

    return mlflow.tracking.MlflowClient(tracking_uri=uri).get_run(run_id).info.status


def test_flatten():
    assert flatten({"a": {"b": 1, "c": [1, 2]}, "d": None}) == {"a.b": 1, "a.c": [1, 2], "d": None}
    # regular expressions as keys (a dataset's label_map) are not param names: one value
    assert flatten({"label_map": {"^ok$": "success"}, "topics": {"/a/b": "x"}}) == {
        "label_map": {"^ok$": "success"}, "topics./a/b": "x"}


def test_finished_run_logs_config_and_a_loadable_detector(store):
    det = TPEM(k=3.0).fit(synthetic_sequences(3, seed=1))
    with tracked_run({"detector": {"k": 3.0}}, uri=store, experiment="t") as tr:
        tr.log_metrics({"m": 1.0, "nan": float("nan")})
        tr.log_model(det, SkillFrame(period=0.01))
    assert _status(store, tr.run_id) == "FINISHED"
    import mlflow

    run = mlflow.tracking.MlflowClient(tracking_uri=store).get_run(tr.run_id)
    assert run.data.params["detector.k"] == "3" and run.data.metrics["m"] == 1.0  # framework.params.show
    back = load_detector(tr.run_id, uri=store)
    s = synthetic_sequences(1, seed=4)[0]
    assert (back.score(s) == det.score(s)).all()
    feature, _ = load_model(tr.run_id, uri=store)
    assert feature.period == 0.01


def test_crash_ends_failed(store):
    with pytest.raises(RuntimeError):
        with tracked_run({}, uri=store, experiment="t") as tr:
            raise RuntimeError("boom")
    assert _status(store, tr.run_id) == "FAILED"


def test_interrupt_ends_killed(store):
    with pytest.raises(KeyboardInterrupt):
        with tracked_run({}, uri=store, experiment="t") as tr:
            raise KeyboardInterrupt
    assert _status(store, tr.run_id) == "KILLED"


def _one_run(uri):
    from framework.tracking import tracked_run

    with tracked_run({"a": 1}, uri=uri) as tr:
        tr.log_metrics({"m": 1.0})
    return tr.run_id


def test_runs_started_at_once_on_a_new_store_are_all_recorded(tmp_path, monkeypatch):
    """Four processes open a store that does not exist yet at the same moment: MLflow
    creates the schema once (under the store's lock) and every run is recorded."""
    import multiprocessing as mp

    import mlflow

    monkeypatch.chdir(tmp_path)  # the artifacts of a SQLite store go to ./mlruns
    uri = f"sqlite:///{tmp_path / 'new' / 'mlflow.db'}"
    with mp.get_context("spawn").Pool(4) as pool:
        ids = pool.map(_one_run, [uri] * 4)
    client = mlflow.tracking.MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("framework")
    runs = client.search_runs([exp.experiment_id])
    assert sorted(r.info.run_id for r in runs) == sorted(ids)
    assert all(r.info.status == "FINISHED" for r in runs)
