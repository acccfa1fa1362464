"""Fitted models load without executing code (framework.models): skops files with a JSON
header; a pickle, a type outside the allowed ones, a plugin of another version or one
not installed is refused in one line unless the user trusts the store."""
from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

from framework import models, replay
from framework.errors import ConfigError, CorruptFileError
from framework.testing import checks, synthetic_sequences
from framework.tracking import load_detector, load_model, tracked_run
from plugins._templates.detector_template import ZScore
from plugins.detectors.tpem import TPEM
from plugins.features.skill_frame import SkillFrame


class Evil:
    """A pickle whose loading creates ``marker`` (it could as well run os.system)."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return exec, (f"open({str(self.marker)!r}, 'w').close()",)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A store in a temporary folder; runs there too (MLflow puts a sqlite store's
    artifacts under ./mlruns of the working directory)."""
    d = tmp_path_factory.mktemp("safe_models")
    old = os.getcwd()
    os.chdir(d)
    yield d, f"sqlite:///{d}/mlflow.db"
    os.chdir(old)


@pytest.fixture(scope="module")
def fitted():
    return TPEM(k=3.0).fit(synthetic_sequences(3, seed=1)), SkillFrame(period=0.01)


def _run_with_files(uri: str, files: dict[str, bytes], tmp: Path) -> str:
    """A run whose model/ folder holds exactly ``files`` (name -> content)."""
    folder = tmp / "model_files"
    folder.mkdir(exist_ok=True)
    for p in folder.iterdir():
        p.unlink()
    for name, data in files.items():
        (folder / name).write_bytes(data)
    with tracked_run({}, uri=uri, experiment="safe") as tr:
        tr.mlflow.log_artifacts(str(folder), artifact_path="model")
    return tr.run_id


def _saved(obj, kind: str, tmp: Path) -> dict[str, bytes]:
    d = tmp / f"saved_{kind}"
    d.mkdir(exist_ok=True)
    models.save(obj, kind, d, kind)
    return {p.name: p.read_bytes() for p in d.iterdir()}


def test_a_logged_model_is_skops_with_a_header_and_loads_the_same(store, fitted):
    d, uri = store
    det, feat = fitted
    with tracked_run({}, uri=uri, experiment="safe") as tr:
        tr.log_model(det, feat)
    import mlflow

    names = sorted(f.path for f in mlflow.tracking.MlflowClient(tracking_uri=uri).list_artifacts(tr.run_id, "model"))
    assert names == ["model/detector.json", "model/detector.skops", "model/feature.json", "model/feature.skops"]
    head = json.loads(Path(mlflow.artifacts.download_artifacts(run_id=tr.run_id,
                                                               artifact_path="model/detector.json")).read_text())
    import framework

    assert head == {"format": "framework-model", "format_version": 1, "kind": "detector", "name": "tpem",
                    "class": "plugins.detectors.tpem.TPEM", "version": 0, "framework": framework.__version__,
                    "skops": head["skops"]}
    feature, detector = load_model(tr.run_id, uri)
    s = synthetic_sequences(1, seed=4)[0]
    assert type(detector) is TPEM and detector.plugin_name == "tpem" and np.array_equal(detector.score(s), det.score(s))
    assert type(feature) is SkillFrame and feature.period == 0.01


def test_a_crafted_pickle_is_refused_and_runs_only_with_trust(store, tmp_path, capsys):
    d, uri = store
    marker = tmp_path / "marker"
    evil = pickle.dumps(Evil(marker))
    run_id = _run_with_files(uri, {"detector.pkl": evil, "feature.pkl": evil}, tmp_path)
    with pytest.raises(models.ModelRefused) as exc:
        load_model(run_id, uri)
    msg = str(exc.value)
    assert "model/feature.pkl is a pickle" in msg and "trust=True" in msg and "--trust" in msg, msg
    with pytest.raises(models.ModelRefused, match="detector.pkl is a pickle"):
        load_detector(run_id, uri)
    trial = tmp_path / "t.npz"
    trial.write_bytes(b"")
    capsys.readouterr()
    with pytest.raises(SystemExit) as code:
        replay.main([f"run_id={run_id}", f"trial={trial}", f"tracking_uri={uri}"])
    err = capsys.readouterr().err
    assert code.value.code == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    assert "is a pickle" in err and "--trust" in err, err
    assert not marker.exists(), "the pickle ran without trust"
    with pytest.raises(models.ModelRefused, match="detector.pkl holds a builtins.NoneType, not a detector"):
        load_detector(run_id, uri, trust=True)
    assert marker.exists(), "trust=True must load (and so run) the pickle"
    marker.unlink()
    with pytest.raises(SystemExit) as code:
        replay.main([f"run_id={run_id}", f"trial={trial}", f"tracking_uri={uri}", "--trust"])
    err = capsys.readouterr().err.splitlines()[-1]
    assert code.value.code == 2 and err.startswith("error: ") and "holds a builtins.NoneType, not a feature" in err, err
    assert marker.exists(), "--trust must load (and so run) the pickle"


def test_a_pickle_saved_as_the_skops_file_is_refused_as_not_a_model(store, fitted, tmp_path):
    d, uri = store
    marker = tmp_path / "marker"
    files = _saved(fitted[0], "detector", tmp_path)
    files["detector.skops"] = pickle.dumps(Evil(marker))
    run_id = _run_with_files(uri, files, tmp_path)
    with pytest.raises(CorruptFileError, match="model/detector.skops is not a skops model file"):
        load_detector(run_id, uri)
    assert not marker.exists()


def test_an_old_stores_pickle_points_at_trust_and_loads_with_it(store, fitted, tmp_path):
    d, uri = store
    det, _ = fitted
    run_id = _run_with_files(uri, {"detector.pkl": pickle.dumps(det)}, tmp_path)
    with pytest.raises(models.ModelRefused) as exc:
        load_detector(run_id, uri)
    assert f"run {run_id} model/detector.pkl is a pickle (how older runs stored models" in str(exc.value)
    assert "pass trust=True" in str(exc.value)
    back = load_detector(run_id, uri, trust=True)
    s = synthetic_sequences(1, seed=4)[0]
    assert np.array_equal(back.score(s), det.score(s))


def test_a_type_outside_the_allowed_ones_is_refused_by_name(store, fitted, tmp_path):
    d, uri = store
    det = pickle.loads(pickle.dumps(fitted[0]))
    det.note_ = Decimal("1.5")  # a type no model may hold
    run_id = _run_with_files(uri, _saved(det, "detector", tmp_path), tmp_path)
    with pytest.raises(models.ModelRefused) as exc:
        load_detector(run_id, uri)
    msg = str(exc.value)
    assert "model/detector.skops holds type decimal.Decimal, which a model may not hold" in msg, msg
    assert "trust=True" in msg
    assert load_detector(run_id, uri, trust=True).note_ == Decimal("1.5")


def test_another_plugin_version_is_refused_naming_both(store, fitted, tmp_path, monkeypatch):
    d, uri = store
    run_id = _run_with_files(uri, _saved(fitted[0], "detector", tmp_path), tmp_path)
    monkeypatch.setattr(TPEM, "version", 3, raising=False)
    with pytest.raises(models.ModelRefused) as exc:
        load_detector(run_id, uri)
    assert "saved by detector 'tpem' version 0; the installed 'tpem' is version 3" in str(exc.value), str(exc.value)


def test_a_plugin_not_installed_is_refused_naming_it(fitted, tmp_path):
    models.save(fitted[0], "detector", tmp_path, "detector")
    head = json.loads((tmp_path / "detector.json").read_text())
    (tmp_path / "detector.json").write_text(json.dumps(dict(head, name="nosuch")))
    with pytest.raises(models.ModelRefused, match="saved by detector 'nosuch', which is not installed; installed: ae"):
        models.load(tmp_path, "detector", "detector")
    (tmp_path / "detector.json").write_text(json.dumps(head))
    with pytest.raises(models.ModelRefused, match="holds a detector, not a feature"):
        models.load(tmp_path, "detector", "feature")


def test_an_unregistered_class_is_not_saved(tmp_path):
    det = ZScore().fit(synthetic_sequences(2, seed=1))
    with pytest.raises(ConfigError, match="is not an installed detector plugin"):
        models.save(det, "detector", tmp_path, "detector")


class NoteZScore(ZScore):
    """A detector whose fitted state holds a type no model may hold."""

    def fit(self, seqs, labels=None):
        super().fit(seqs, labels)
        self.note_ = Decimal("2")
        return self


def test_the_conformance_round_trip_fails_on_a_refused_type():
    check = dict(checks("detector", NoteZScore()))["check_model_round_trip"]
    with pytest.raises(AssertionError, match="must save and load without trust .*decimal.Decimal"):
        check()
    dict(checks("detector", ZScore()))["check_model_round_trip"]()  # the plain template passes


def test_replay_documents_and_accepts_trust(capsys):
    opts, _ = replay.parse_args(["run_id=x", "trial=a.csv", "--trust"])
    assert opts["trust"] == "true"
    assert "trust" not in replay.parse_args(["run_id=x", "trial=a.csv"])[0]
    r = subprocess.run([sys.executable, "-m", "framework.replay", "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "[--trust]" in r.stdout and "--trust loads" in r.stdout and "``" not in r.stdout, r.stdout


def test_skops_imports_without_torch_and_leaves_no_placeholder():
    """framework.models.skops_io: scikit-learn's package walk (skops lists its estimators
    on import) would import torch through sklearn's array-API adapter; the placeholder
    that stops it is gone afterwards, and the estimators skops trusts are the same."""
    import subprocess
    import sys

    code = ("import sys\nfrom framework import models\nsio = models.skops_io()\n"
            "from skops.io._trusted_types import SKLEARN_ESTIMATOR_TYPE_NAMES as names\n"
            "assert 'torch' not in sys.modules, 'torch imported'\n"
            "assert 'sklearn.externals.array_api_compat.torch' not in sys.modules\n"
            "from sklearn.utils import all_estimators\n"
            "assert len(names) == len([e for e in all_estimators()]) > 100, len(names)\n"
            "import sklearn.externals.array_api_compat.torch as adapter\n"
            "assert adapter.__file__ and 'torch' in sys.modules\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
