"""File-system errors (a read-only working directory or cache, a full disk), the one check
of a streamed sample every Monitor runs, and cache files a group can share."""
import builtins
import errno
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from framework.cache import TrialCache, check_writable
from framework.errors import CorruptFileError, InvalidInput, StorageError
from framework.experiment import check_store
from framework.interfaces import Detector, FeatureSeq, SampleClassifier
from framework.testing import angle_force_sequences, labelled_sequences, synthetic_sequences
from framework.trial import Trial
from conftest import REPO, mlflow_runs

ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
as_user = pytest.mark.skipif(ROOT, reason="root reads and writes whatever the permissions say")


def _trial():
    return Trial(np.arange(5) * 0.01, {"q": np.arange(35.0).reshape(5, 7)}, "success", meta={"seed": 1})


def _os_error(code, path=None):
    return OSError(code, os.strerror(code), path)


# ---------------------------------------------------------------------------------------
# item 8: write errors
# ---------------------------------------------------------------------------------------
def test_read_only_cache_folder_is_one_storage_error_at_the_check(tmp_path, monkeypatch):
    import tempfile

    def refuse(*a, **k):
        raise _os_error(errno.EROFS, str(k.get("dir")))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(StorageError) as e:
        TrialCache(tmp_path / "c").check()
    msg = str(e.value)
    assert msg == (f"cannot write the trial cache {tmp_path / 'c' / 'trials'}: read-only file system "
                   "(set cache.dir=<a writable folder> or cache.enabled=false)")
    TrialCache(tmp_path / "c", enabled=False).check()  # a disabled cache is not probed


def test_the_probe_creates_nothing(tmp_path):
    check_writable(tmp_path / "a" / "b", "the trial cache")
    assert list(tmp_path.iterdir()) == []


@as_user
def test_read_only_folder_by_permissions(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(StorageError, match=f"cannot write the trial cache {ro}/c/trials: permission denied"):
            TrialCache(ro / "c").check()
        with pytest.raises(StorageError, match="cannot write the trial cache"):
            TrialCache(ro / "c").put("ab" * 32, _trial())
    finally:
        ro.chmod(0o755)


def test_disk_full_while_writing_a_trial_is_one_storage_error_and_leaves_no_file(tmp_path, monkeypatch):
    def full(*a, **k):
        raise _os_error(errno.ENOSPC)

    monkeypatch.setattr(np, "savez", full)
    cache = TrialCache(tmp_path)
    key = "cd" * 32
    with pytest.raises(StorageError, match=f"cannot write the trial cache {tmp_path / 'trials'}: no space left on device"):
        cache.put(key, _trial())
    assert list((tmp_path / "trials").rglob("*")) == [cache.path(key).parent]  # no final, no temporary file


@pytest.mark.parametrize("uri, folder", [(None, "."), ("sqlite:///{d}/store/mlflow.db", "{d}/store"),
                                         ("{d}/runs", "{d}/runs"), ("file://{d}/runs", "{d}/runs")])
def test_the_mlflow_store_folder_is_probed(tmp_path, monkeypatch, uri, folder):
    import tempfile

    seen = []

    def refuse(*a, **k):
        seen.append(k.get("dir"))
        raise _os_error(errno.EROFS)

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    # an earlier test's run may have set the process's tracking URI: the default is asked here
    monkeypatch.setattr("mlflow.tracking._tracking_service.utils._tracking_uri", None)
    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(StorageError, match="cannot write the MLflow store's folder .*read-only file system.*tracking=none"):
        check_store({"uri": uri and uri.format(d=tmp_path), "enabled": True})
    want = Path(folder.format(d=tmp_path))
    assert Path(seen[0]).resolve() == (want if want.exists() else tmp_path).resolve()
    check_store({"uri": "http://localhost:5000", "enabled": True})  # remote: not probed
    check_store({"uri": None, "enabled": False})


def _cli(args, cwd, patch=""):
    """``python -m framework`` in ``cwd`` after ``patch`` (Python run first in the same
    process: a simulated file-system failure), with the cache in ``cwd/cache``."""
    env = dict(os.environ, FRAMEWORK_CACHE=str(Path(cwd) / "cache"), PYTHONPATH=str(REPO / "tests"))
    env.pop("MLFLOW_TRACKING_URI", None)
    code = f"{patch}\nfrom framework.cli import main\nmain({list(args)!r})"
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def _one_line_error(r, *needles):
    assert r.returncode == 2, (r.stdout[-2000:], r.stderr[-3000:])
    lines = [ln for ln in r.stderr.replace("\r", "\n").splitlines() if ln.strip() and "simulating" not in ln]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in r.stderr, r.stderr[-3000:]
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


#: Python that makes the folder CWD (and everything in it) a read-only file system for
#: os.mkdir and os.open (tempfile, Hydra's output folder, Trial.save) and open()
READ_ONLY_CWD = """
import builtins, errno, os
_ro = os.path.realpath(os.getcwd())
def _inside(p):
    q = os.path.realpath(os.fspath(p))
    return q == _ro or q.startswith(_ro + os.sep)
def _fail(p):
    raise OSError(errno.EROFS, os.strerror(errno.EROFS), os.fspath(p))
_mkdir, _open, _bopen = os.mkdir, os.open, builtins.open
def mkdir(p, *a, **k):
    if _inside(p) and not os.path.isdir(p): _fail(p)
    return _mkdir(p, *a, **k)
def osopen(p, flags, *a, **k):
    if _inside(p) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT): _fail(p)
    return _open(p, flags, *a, **k)
def bopen(p, mode="r", *a, **k):
    if isinstance(p, (str, bytes, os.PathLike)) and _inside(p) and any(c in mode for c in "wax+"): _fail(p)
    return _bopen(p, mode, *a, **k)
os.mkdir, os.open, builtins.open = mkdir, osopen, bopen
"""


def test_read_only_working_directory_is_one_line_before_hydra_runs(tmp_path):
    r = _cli(["experiment=smoke", "workers=1"], tmp_path, READ_ONLY_CWD)
    _one_line_error(r, "cannot write Hydra's output folder .framework/outputs/", "read-only file system",
                    "hydra.run.dir=")
    assert not (tmp_path / ".framework").exists() and not (tmp_path / "mlflow.db").exists()


def test_read_only_store_folder_is_one_line_before_simulating(tmp_path):
    out = tmp_path.parent / f"{tmp_path.name}_out"
    r = _cli(["experiment=smoke", "workers=1", f"hydra.run.dir={out}", f"cache.dir={out}/cache"], tmp_path, READ_ONLY_CWD)
    _one_line_error(r, f"cannot write the MLflow store's folder {tmp_path}: read-only file system", "tracking=none")
    assert not (out / "cache").exists()  # nothing simulated, nothing cached


@as_user
def test_read_only_working_directory_by_permissions(tmp_path):
    tmp_path.chmod(0o555)
    try:
        r = _cli(["experiment=smoke", "workers=1"], tmp_path)
    finally:
        tmp_path.chmod(0o755)
    _one_line_error(r, "cannot write Hydra's output folder", "permission denied")


def test_disk_full_mid_run_is_one_line_and_the_run_ends_failed(tmp_path):
    full = ("import errno, os, numpy\n"
            "def _full(*a, **k): raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))\n"
            "numpy.savez = _full\n")
    r = _cli(["experiment=smoke", "workers=1"], tmp_path, full)
    _one_line_error(r, f"cannot write the trial cache {tmp_path / 'cache' / 'trials'}: no space left on device",
                    "cache.enabled=false")
    _, runs = mlflow_runs(tmp_path)
    assert [x.info.status for x in runs] == ["FAILED"]
    assert not list((tmp_path / "cache").rglob("*.npz")) and not list((tmp_path / "cache").rglob("*.tmp"))


def test_any_other_os_error_of_the_run_is_one_line(monkeypatch, capsys):
    import framework.experiment
    from framework.cli import _task

    def full(cfg, started=None):
        raise _os_error(errno.ENOSPC, "/data/mlruns/1/figures/hose.png")

    monkeypatch.setattr(framework.experiment, "run_experiment", full)
    with pytest.raises(SystemExit) as e:
        _task(None)
    assert e.value.code == 2
    assert capsys.readouterr().err == "error: /data/mlruns/1/figures/hose.png: no space left on device\n"


# ---------------------------------------------------------------------------------------
# item 10: shared caches
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_a_new_cache_file_has_the_mode_a_plain_open_gives(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        cache = TrialCache(tmp_path)
        cache.put("ef" * 32, _trial())
    finally:
        os.umask(old)
    assert cache.path("ef" * 32).stat().st_mode & 0o777 == mode
    assert cache.get("ef" * 32) == _trial()


def test_a_file_that_cannot_be_opened_is_never_deleted(tmp_path, monkeypatch, caplog):
    cache = TrialCache(tmp_path)
    key = "01" * 32
    cache.put(key, _trial())
    p = cache.path(key)
    real_open = builtins.open

    def no_permission(file, *a, **k):
        if os.fspath(file) == os.fspath(p):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fspath(file))
        return real_open(file, *a, **k)

    monkeypatch.setattr(builtins, "open", no_permission)
    with pytest.raises(StorageError, match=f"cannot read the trial file {p}: permission denied"):
        Trial.load(p)
    assert cache.get(key) is None  # a miss: the trial is simulated again
    assert p.exists() and cache.unreadable == [str(p)] and not cache.discarded
    assert "chmod g+r" in caplog.text and str(p) in caplog.text
    before = p.stat().st_mtime_ns
    cache.put(key, Trial(np.arange(3) * 0.01, {}, "success"))  # another user's file is not replaced
    monkeypatch.undo()
    assert p.stat().st_mtime_ns == before and Trial.load(p) == _trial()


@as_user
def test_an_unreadable_file_by_permissions_is_not_deleted(tmp_path):
    cache = TrialCache(tmp_path)
    key = "02" * 32
    cache.put(key, _trial())
    p = cache.path(key)
    p.chmod(0o000)
    try:
        assert cache.get(key) is None and p.exists() and not cache.discarded
    finally:
        p.chmod(0o644)


def test_a_malformed_file_is_still_discarded(tmp_path):
    cache = TrialCache(tmp_path)
    key = "03" * 32
    cache.put(key, _trial())
    cache.path(key).write_bytes(b"garbage")
    with pytest.raises(CorruptFileError):
        Trial.load(cache.path(key))
    assert cache.get(key) is None and not cache.path(key).exists() and cache.discarded == [str(cache.path(key))]
    cache.put(key, _trial())
    assert cache.get(key) == _trial()


# ---------------------------------------------------------------------------------------
# item 9: the one check of a streamed sample, in every monitor
# ---------------------------------------------------------------------------------------
class _Mean(Detector):
    """The smallest detector: the base Monitor, no columns_ (the first sample fixes the width)."""

    plugin_name = "test_mean"

    def fit(self, features, labels=None):
        self.mean_ = np.vstack([f.values for f in features]).mean(axis=0)
        self.threshold_ = 1.0
        return self

    def _score_rows(self, t, X):
        return np.abs(X - self.mean_)


class _Nearest(SampleClassifier):
    plugin_name = "test_nearest"

    def fit(self, features, labels=None):
        X, y, classes = self.training_rows(features, "test_nearest")
        self.centres_ = np.array([X[y == c].mean(axis=0) for c in range(len(classes))])
        self.classes_ = classes
        return self

    def _proba_rows(self, t, X):
        d = -((X[:, None, :] - self.centres_[None]) ** 2).sum(axis=2)
        p = np.exp(d - d.max(axis=1, keepdims=True))
        return p / p.sum(axis=1, keepdims=True)


def _monitors():
    from plugins.detectors.door import DoorProb
    from plugins.detectors.ocsvm import OCSVMDetector
    from plugins.detectors.tpem import TPEM

    skill = synthetic_sequences(4, seed=1)
    door = angle_force_sequences(6, seed=1)
    return {
        "tpem": (TPEM().fit(skill).monitor, skill[0]),
        "window": (OCSVMDetector().fit(skill).monitor, skill[0]),
        "door": (lambda: DoorProb().fit(door).monitor(door[0].meta), door[0]),
        "base": (_Mean().fit(door).monitor, door[0]),
        "classifier": (_Nearest().fit(labelled_sequences(3, seed=1)).monitor, labelled_sequences(1, seed=2)[0]),
    }


@pytest.fixture(scope="module")
def monitors():
    return _monitors()


NAMES = ["tpem", "window", "door", "base", "classifier"]


def _bad_cases(s: FeatureSeq):
    x = np.array(s.values[1], float)
    return [
        (s.t[0], x, "time stamp repeats (previous 0.0)"),
        (s.t[0] - 1.0, x, "time stamp goes back (previous 0.0)"),
        (math.nan, x, "time stamp t=nan is not finite"),
        (math.inf, x, "time stamp t=inf is not finite"),
        (None, x, "time stamp None is not a number"),
        ("0.5", x, "time stamp '0.5' is not a number"),
        (s.t[1], None, "sample None is not a vector of numbers"),
        (s.t[1], "1.0", "sample '1.0' is not a vector of numbers"),
        (s.t[1], {"a": 1.0}, "sample {'a': 1.0} is not a vector of numbers"),
        (s.t[1], [1.0, None] + [0.0] * (len(x) - 2), "is not a vector of numbers"),
        (s.t[1], 1.0, f"expected {len(x)} values, got 1.0 of shape ()"),
        (s.t[1], x[:-1], f"expected {len(x)} values"),
        (s.t[1], np.append(x, 0.0), f"expected {len(x)} values"),
        (s.t[1], x[None], f"expected {len(x)} values"),
        (s.t[1], np.where(np.arange(len(x)) == 1, np.nan, x), "NaN or inf (value nan at column 1)"),
    ]


@pytest.mark.parametrize("name", NAMES)
def test_every_monitor_refuses_bad_samples_in_one_line(monitors, name):
    make, s = monitors[name]
    for t, x, needle in _bad_cases(s):
        mon = make()
        step = mon.classify if name == "classifier" else mon.update
        step(s.t[0], s.values[0])
        with pytest.raises(InvalidInput) as e:
            step(t, x)
        msg = str(e.value)
        assert needle in msg and "\n" not in msg, (t, x, msg)
        assert msg.startswith("invalid input"), msg
        step(s.t[1], s.values[1])  # a refused sample leaves the monitor as it was


@pytest.mark.parametrize("name", NAMES)
def test_repeated_time_stamp_is_refused(monitors, name):
    make, s = monitors[name]
    mon = make()
    mon.update(s.t[0], s.values[0])
    with pytest.raises(InvalidInput, match=r"time stamp repeats \(previous 0.0\); time stamps must increase"):
        mon.update(s.t[0], s.values[1])


@pytest.mark.parametrize("name", ["tpem", "window"])
@pytest.mark.parametrize("q, norm", [((0.0, 0.0, 0.0, 0.0), "0"), ((0.0, 0.0, 0.0, 0.5), "0.5"),
                                     ((0.0, 0.0, 0.0, 1.002), "1.002")])
def test_non_unit_quaternions_are_refused(monitors, name, q, norm):
    make, s = monitors[name]
    x = np.array(s.values[1], float)
    x[3:7] = q
    mon = make()
    with pytest.raises(InvalidInput, match=rf"quaternion at columns 3..6 .* has norm {norm}; a unit quaternion"):
        mon.update(s.t[1], x)
    ok = np.array(s.values[1], float)
    ok[3:7] = ok[3:7] * (1 + 5e-4)  # within the tolerance: a log's rounding
    mon.update(s.t[1], ok)


def test_max_gap_refuses_a_jump_only_where_set(monitors):
    make, s = monitors["tpem"]
    mon = make()
    mon.update(0.0, s.values[0])
    mon.update(100.0, s.values[1])  # no limit by default: a log at any rate passes
    mon = make()
    mon.max_gap = 0.5
    mon.update(0.0, s.values[0])
    with pytest.raises(InvalidInput, match=r"at t=0.75: 0.75 s after the previous sample at 0.0, more than max_gap=0.5 s"):
        mon.update(0.75, s.values[1])
    mon.update(0.5, s.values[1])


def test_reset_starts_the_time_stamps_again(monitors):
    for name in NAMES:
        make, s = monitors[name]
        mon = make()
        step = mon.classify if name == "classifier" else mon.update
        step(s.t[0], s.values[0])
        step(s.t[1], s.values[1])
        mon.reset()
        step(s.t[0], s.values[0])


@pytest.mark.parametrize("name", NAMES)
def test_normal_streams_give_exactly_the_batch_alarms(monitors, name):
    make, s = monitors[name]
    mon = make()
    if name == "classifier":
        assert [mon.classify(t, x) for t, x in zip(s.t, s.values)] == mon.detector.predict(s).tolist()
    else:
        assert [mon.update(t, x) for t, x in zip(s.t, s.values)] == mon.detector.alarm(s).tolist()
