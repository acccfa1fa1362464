"""File-system errors (a read-only working directory or cache, a full disk) and cache
files a group can share."""
import builtins
import errno
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from framework.cache import TrialCache, check_writable
from framework.errors import CorruptFileError, StorageError
from framework.experiment import check_store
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

    def full(cfg):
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
