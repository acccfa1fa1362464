"""Failure identification: the trial classifiers (plugins/classifiers) and
protocol=identify, on files of the UCI "Robot Execution Failures" format written here
with class-dependent synthetic signals (the real files are not downloaded: each class
gets its own force/torque shape, so the numbers measure the code, not the data set)."""
from __future__ import annotations

import csv

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from framework import registry
from framework.cli import CONF_DIR
from framework.errors import ConfigError
from framework.experiment import run_experiment
from framework.interfaces import FeatureSeq
from plugins.classifiers.forest import ForestClassifier, forest_arrays, forest_proba, summaries
from plugins.classifiers.gru import GRUClassifier, gru_steps

#: the learning problems of the UCI files and their classes (normal / ok = success)
UCI_PROBLEMS = {
    "lp1": ("normal", "collision", "fr_collision", "obstruction"),
    "lp2": ("normal", "front_col", "back_col", "right_col", "left_col"),
    "lp3": ("ok", "slightly_moved", "moved", "lost"),
    "lp4": ("normal", "collision", "obstruction"),
    "lp5": ("normal", "bottom_collision", "bottom_obstruction", "collision_in_part", "collision_in_tool"),
}


def uci_signal(k: int, rng) -> np.ndarray:
    """(15, 6) integer Fx Fy Fz Tx Ty Tz of class number ``k``: class 0 noise about a
    baseline; class k > 0 a pulse on axis (k - 1) % 6 (a collision-like spike for odd k,
    a ramp for even k) starting at a random row."""
    v = rng.normal(0, 4, (15, 6)) + np.array([0, 0, -20, 0, 0, 0])
    if k:
        axis, start = (k - 1) % 6, int(rng.integers(2, 8))
        shape = np.exp(-0.5 * (np.arange(15) - start - 2) ** 2) if k % 2 else np.clip(np.arange(15) - start, 0, None) / 4
        v[:, axis] += rng.uniform(40, 60) * shape * (1 if k < 3 else -1)
    return np.round(v).astype(int)


def write_uci(path, classes, per_class: int, seed: int = 0) -> None:
    """A UCI file: for each trial, the class name on a line, then 15 tab-separated rows."""
    rng = np.random.default_rng(seed)
    order = [k for k in range(len(classes)) for _ in range(per_class)]
    rng.shuffle(order)
    lines = []
    for k in order:
        lines.append(classes[k])
        lines += ["\t" + "\t".join(str(x) for x in row) for row in uci_signal(k, rng)]
        lines.append("")
    path.write_text("\n".join(lines) + "\n")


def _compose(overrides):
    registry.register_configs(CONF_DIR)
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose("config", overrides=overrides)


def _uci_cfg(path, *extra):
    return _compose(["experiment=identify", "dataset=recorded", f"dataset.path={path}", "dataset.format=uci",
                     "tracking=none", "figures=false", *extra])


def test_forest_identifies_uci_failure_kinds_per_problem(tmp_path, capsys):
    accuracy = {}
    for i, (lp, classes) in enumerate(UCI_PROBLEMS.items()):
        (tmp_path / lp).mkdir()
        write_uci(tmp_path / lp / f"{lp}.data", classes, per_class=8, seed=i)
        out = run_experiment(_uci_cfg(tmp_path / lp, "protocol.folds=4", "detector.n_estimators=50"))
        m = out["metrics"]
        accuracy[lp] = m["accuracy"]
        expected = ["success"] + sorted(c for c in classes[1:])
        assert out["classes"] == expected and out["confusion"].shape == (len(classes), len(classes))
        assert out["confusion"].sum() == 8 * len(classes) and m["trials"] == 8 * len(classes)
        assert all(f"accuracy_{c}" in m for c in expected)
        assert m["balanced_accuracy"] == pytest.approx(np.mean([m[f"accuracy_{c}"] for c in expected]))
    print("forest accuracy per problem:", {k: round(v, 3) for k, v in accuracy.items()})
    assert min(accuracy.values()) > 0.8  # chance is 0.2-0.33: the classes differ by their shape
    assert "true \\ predicted" in capsys.readouterr().out


def test_gru_identifies_uci_failure_kinds(tmp_path):
    write_uci(tmp_path / "lp4.data", UCI_PROBLEMS["lp4"], per_class=10, seed=3)
    out = run_experiment(_uci_cfg(tmp_path, "detector=gru_classifier", "protocol.folds=3", "detector.epochs=120"))
    print("gru accuracy lp4:", round(out["metrics"]["accuracy"], 3), out["confusion"].tolist())
    assert out["metrics"]["accuracy"] > 0.8


def test_identify_logs_tables_and_a_labelled_figure(tmp_path, monkeypatch):
    import mlflow

    write_uci(tmp_path / "lp1.data", UCI_PROBLEMS["lp1"], per_class=6)
    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    cfg = _compose(["experiment=identify", "dataset=recorded", f"dataset.path={tmp_path}", "dataset.format=uci",
                    f"tracking.uri={uri}", "protocol.folds=3", "detector.n_estimators=20", "figures=true"])
    out = run_experiment(cfg)
    client = mlflow.MlflowClient(uri)
    run = client.get_run(out["run_id"])
    assert run.data.metrics["accuracy"] == pytest.approx(out["metrics"]["accuracy"])
    assert len(client.get_metric_history(out["run_id"], "fold_accuracy")) == 3
    art = tmp_path / "dl"
    art.mkdir()
    client.download_artifacts(out["run_id"], "", str(art))
    with open(art / "results" / "confusion.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["outcome \\ predicted", *out["classes"]]
    assert [[int(v) for v in r[1:]] for r in rows[1:]] == out["confusion"].tolist()
    with open(art / "results" / "per_class.csv") as f:
        per = {r["outcome"]: r for r in csv.DictReader(f)}
    assert set(per) == set(out["classes"]) and all(int(r["trials"]) == 6 for r in per.values())
    with open(art / "results" / "identify_trials.csv") as f:
        assert len(list(csv.DictReader(f))) == 24
    assert (art / "figures" / "identify_confusion.png").stat().st_size > 1000


def test_identify_refuses_a_detector_that_names_no_class(tmp_path):
    write_uci(tmp_path / "lp1.data", UCI_PROBLEMS["lp1"], per_class=5)
    with pytest.raises(ConfigError, match=r"needs a trial classifier, not detector 'tpem'; allowed: "
                                          r"detector=forest, detector=gru_classifier"):
        run_experiment(_uci_cfg(tmp_path, "detector=tpem"))


def test_identify_refuses_an_outcome_with_fewer_trials_than_folds(tmp_path):
    write_uci(tmp_path / "lp4.data", UCI_PROBLEMS["lp4"], per_class=3)
    with pytest.raises(ConfigError, match=r"protocol.folds=5 needs at least 5 trials of each outcome; "
                                          r"'recorded' has collision 3, obstruction 3, success 3"):
        run_experiment(_uci_cfg(tmp_path))


def test_identify_without_success_classifies_failure_kinds_only(tmp_path):
    write_uci(tmp_path / "lp4.data", UCI_PROBLEMS["lp4"], per_class=6)
    out = run_experiment(_uci_cfg(tmp_path, "protocol.success=false", "protocol.folds=3", "detector.n_estimators=20"))
    assert out["classes"] == ["collision", "obstruction"] and out["metrics"]["trials"] == 12


def _seqs(n_per_class=6, seed=0):
    rng = np.random.default_rng(seed)
    seqs, labels = [], []
    for k, name in enumerate(("success", "blocked", "obstructed")):
        for _ in range(n_per_class):
            v = uci_signal(k, rng).astype(float)
            seqs.append(FeatureSeq(np.arange(15) * 0.021, v, tuple(f"w[{i}]" for i in range(6)), label=name))
            labels.append(name)
    return seqs, labels


def test_monitor_outcome_is_the_trial_prediction():
    seqs, labels = _seqs()
    for clf in (ForestClassifier(n_estimators=10), GRUClassifier(epochs=30)):
        clf.fit(seqs, labels)
        assert clf.classes_ == ("success", "blocked", "obstructed")
        for s in seqs[::5]:
            mon = clf.monitor()
            for t, x in zip(s.t, s.values):
                mon.update(t, x)
            assert mon.outcome() == clf.predict_trials([s])[0]
            assert np.array_equal(mon.proba(), clf.proba(s)[-1])


def test_running_summaries_continue_exactly():
    rng = np.random.default_rng(1)
    t, X = np.arange(20) * 0.1, rng.normal(size=(20, 3))
    whole = summaries(t, X, None)[0]
    head, state = summaries(t[:7], X[:7], None)
    tail = summaries(t[7:], X[7:], state)[0]
    assert np.array_equal(np.vstack([head, tail]), whole)
    assert np.allclose(whole[-1, :3], X.mean(axis=0)) and np.allclose(whole[-1, 3:6], X.std(axis=0))
    assert whole[-1, -1] == pytest.approx(1.9)


def test_forest_arrays_decide_as_scikit_learn():
    from sklearn.ensemble import RandomForestClassifier

    rng = np.random.default_rng(2)
    X, y = rng.normal(size=(200, 5)), rng.integers(0, 3, 200)
    forest = RandomForestClassifier(n_estimators=15, random_state=0).fit(X, y)
    Z = rng.normal(size=(50, 5))
    assert np.allclose(forest_proba(forest_arrays(forest), Z), forest.predict_proba(Z), atol=1e-12)


def test_numpy_gru_equals_torch():
    import torch

    torch.manual_seed(0)
    gru = torch.nn.GRU(4, 5, batch_first=True)
    x = torch.randn(1, 9, 4)
    ref = gru(x)[0][0].detach().numpy()
    w = {k.removesuffix("_l0"): v.detach().numpy().astype(float) for k, v in gru.state_dict().items()}
    assert np.allclose(gru_steps(x[0].numpy().astype(float), np.zeros(5), w), ref, atol=1e-5)


def test_trial_classifier_refuses_one_outcome():
    seqs, labels = _seqs()
    with pytest.raises(ConfigError, match="needs training trials of at least two outcomes; all are 'success'"):
        ForestClassifier().fit(seqs[:6], labels[:6])
