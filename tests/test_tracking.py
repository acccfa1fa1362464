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


def test_run_names_say_what_ran_and_the_overrides_that_tell_runs_apart():
    from framework.tracking import NAME_LIMIT, name_run

    base = "peg-franka-pybullet-tpem"
    assert name_run(base, []) == base
    assert name_run(base, ["experiment=smoke", "detector.k=3"]) == f"{base} [experiment=smoke,detector.k=3]"
    # a choice the base already says, and settings that do not change results, are left out
    assert name_run(base, ["task=peg", "robot=franka", "workers=1", "tracking.uri=sqlite:///x.db"]) == base
    assert name_run("door_paper", ["experiment=door_paper", "dataset=door_haptics"]) == \
        "door_paper [dataset=door_haptics]"
    assert name_run(base, ["workers=2"], job=3) == f"{base} [job 3]"  # a sweep job with nothing else
    long = name_run(base, [f"protocol.test.success={i}" for i in range(20)])
    assert len(long) == NAME_LIMIT and long.endswith("\u2026]") and long.startswith(base + " [")


def test_runs_with_other_overrides_get_other_names_and_launch_tags(store):
    import mlflow

    ids = []
    for overrides in (["experiment=smoke"], ["experiment=smoke", "detector.k=3"]):
        with tracked_run({}, uri=store, experiment="names", run_name="peg-franka-pybullet-tpem",
                         overrides=overrides, tags={"experiment": "smoke"}) as tr:
            pass
        ids.append(tr.run_id)
    client = mlflow.tracking.MlflowClient(tracking_uri=store)
    a, b = (client.get_run(i) for i in ids)
    assert a.info.run_name == "peg-franka-pybullet-tpem [experiment=smoke]"
    assert b.info.run_name == "peg-franka-pybullet-tpem [experiment=smoke,detector.k=3]"
    assert b.data.tags["overrides"] == "experiment=smoke detector.k=3" and b.data.tags["experiment"] == "smoke"
    with tracked_run({}, uri=store, experiment="names", run_name="door_paper") as tr:
        pass
    plain = client.get_run(tr.run_id)
    assert plain.info.run_name == "door_paper"
    assert plain.data.tags["experiment"] == "none" and plain.data.tags["overrides"] == "none"


def _figure():
    from framework.plotting import plt

    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1])
    return fig


def test_the_experiment_opens_on_a_runs_view_with_the_key_columns_and_figure_grids(store):
    import json

    import mlflow

    from framework.tracking import KIND_TAG, VIEW_TAG, view_url

    with tracked_run({"detector": {"_target_": "x.Y", "k": 3.0, "l": 20}}, uri=store, experiment="view") as tr:
        tr.log_figure(_figure(), "figures/hose.png")
    client = mlflow.tracking.MlflowClient(tracking_uri=store)
    exp = client.get_experiment_by_name("view")
    assert exp.tags[KIND_TAG] == "custom_model_development"
    envelope = json.loads(exp.tags[VIEW_TAG])
    assert envelope["name"] and isinstance(envelope["createdAt"], int)
    state = json.loads(envelope["state"])
    columns = state["selectedColumns"]
    for col in ("metrics.`missed_failures`", "metrics.`false_alarms`", "metrics.`latency_median`",
                "tags.`plugin.task`", "tags.`plugin.robot`", "tags.`plugin.detector`", "tags.`experiment`",
                "params.`detector.k`", "params.`detector.l`"):
        assert col in columns, col
    assert "params.`detector._target_`" not in columns
    order = state["columnOrder"]  # name first, then the key metrics in their order, plugins, params
    assert order[0] == "attributes.`Run Name`" and order.index("metrics.`missed_failures`") < \
        order.index("metrics.`false_alarms`") < order.index("tags.`plugin.task`") < order.index("params.`detector.k`")
    cards = {c["uuid"]: c for c in state["compareRunCharts"]}
    image = next(c for c in cards.values() if c["type"] == "IMAGE")
    assert image["imageKeys"] == ["figures/hose"] and image["showRunParams"] is False
    assert {c["metricKey"] for c in cards.values() if c["type"] == "BAR"} >= {"missed_failures", "false_alarms"}
    sections = {x["uuid"] for x in state["compareRunSections"]}
    assert all(c["metricSectionId"] in sections for c in cards.values())
    assert view_url(exp.experiment_id).endswith(
        f"#/experiments/{exp.experiment_id}/runs?workflowType=machine_learning&viewStateShareKey=framework")
    # a second run adds only what is new, keeping what is there
    with tracked_run({"detector": {"k": 3.0, "nu": 0.1}}, uri=store, experiment="view"):
        pass
    again = json.loads(json.loads(client.get_experiment(exp.experiment_id).tags[VIEW_TAG])["state"])
    assert again["selectedColumns"] == columns + ["params.`detector.nu`"]
    assert again["compareRunCharts"] == state["compareRunCharts"]


def test_figures_are_logged_as_png_artifacts_and_as_images_comparable_across_runs(store):
    import mlflow

    with tracked_run({}, uri=store, experiment="figures") as tr:
        tr.log_figure(_figure(), "figures/confusion_matrix.png")
    client = mlflow.tracking.MlflowClient(tracking_uri=store)
    assert [a.path for a in client.list_artifacts(tr.run_id, "figures")] == ["figures/confusion_matrix.png"]
    images = [a.path for a in client.list_artifacts(tr.run_id, "images")]
    # the key's logged image (what the UI's image grid reads): a PNG and its compressed copy, at step 0
    assert len(images) == 2 and all(p.startswith("images/figures~confusion_matrix+step+0+") for p in images)
    assert {p.rsplit(".", 1)[1] for p in images} == {"png", "webp"}
    assert client.get_run(tr.run_id).data.tags["mlflow.loggedImages"] == "True"
    assert tr.image_keys == ["figures/confusion_matrix"]
