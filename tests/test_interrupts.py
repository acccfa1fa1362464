"""Runs end promptly and are never left RUNNING: an experiment interrupted by SIGINT
(Ctrl-C reaches the whole process group, workers included) or SIGTERM mid-queue ends
within seconds, its workers gone, its finished trials cached and its MLflow run KILLED
with the reason; a run whose process died (kill -9) is found stale and marked FAILED."""
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, mlflow_runs

#: the smoke experiment with short peg trials (a few seconds each), two workers
SMALL = ["experiment=smoke", "task.sweep_time=0.3", "task.press_time=0.2", "workers=2", "figures=false"]


def _children(pid: int) -> set[int]:
    """PIDs of every live descendant of ``pid`` (from /proc)."""
    parents = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            parents[int(d.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        kids = {c for c, pp in parents.items() if pp == p}
        out |= kids
        todo += kids
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _start(cwd: Path, args):
    env = dict(os.environ)
    env.pop("MLFLOW_TRACKING_URI", None)
    env["FRAMEWORK_CACHE"] = str(cwd / "cache")
    # a session (process group) of its own, as a shell gives a foreground job
    return subprocess.Popen([sys.executable, "-m", "framework", *args], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)


def _cached(cwd: Path) -> set[str]:
    return {p.name for p in (cwd / "cache").rglob("*.npz")}


def _wait_for_first_trial(proc, cwd: Path, timeout=300) -> set[str]:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()
        got = _cached(cwd)
        if got:
            return got
        time.sleep(0.05)
    proc.kill()
    pytest.fail("no trial was cached in time")


@pytest.mark.parametrize("signum, to_group, code", [
    (signal.SIGINT, True, 130),    # Ctrl-C in a terminal: the whole foreground group
    (signal.SIGTERM, False, 143),  # kill <pid>, a scheduler's stop
])
def test_a_signal_mid_queue_ends_the_run_killed_at_once(tmp_path, signum, to_group, code):
    proc = _start(tmp_path, SMALL)
    before = _wait_for_first_trial(proc, tmp_path)
    workers = _children(proc.pid)
    assert workers, "no worker processes"
    t0 = time.monotonic()
    if to_group:
        os.killpg(proc.pid, signum)
    else:
        proc.send_signal(signum)
    out, err = proc.communicate(timeout=60)
    took = time.monotonic() - t0
    print(f"{signal.Signals(signum).name}: exit {proc.returncode} after {took:.2f} s; stderr: {err!r}")
    assert took < 10
    assert proc.returncode == code, err
    name = signal.Signals(signum).name
    # stderr: the progress bars (tqdm) and one line
    lines = [line for line in err.splitlines() if line.strip() and "%|" not in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    # the first of the 3 training trials is cached (the second may have finished at the same moment)
    assert re.match(rf"interrupted by {name}: run \w+ ended KILLED after [12] of 3 trials so far; "
                    "simulated trials are cached$", lines[0]), lines[0]
    time.sleep(0.5)
    left = [p for p in workers if _alive(p)]
    assert not left, f"processes left alive: {left}"
    assert before <= _cached(tmp_path)  # the trials finished before the signal stay cached
    _, runs = mlflow_runs(tmp_path)
    assert len(runs) == 1 and runs[0].info.status == "KILLED"
    assert runs[0].info.run_id in lines[0]
    assert name in runs[0].data.tags["error"] and name in runs[0].data.tags["mlflow.note.content"]


# -- the worker pool: an interrupt keeps what finished and does not wait for the rest -------
class _SleepTask:
    """A task whose trial takes ``seed`` seconds."""

    plugin_name = "sleep"

    def run(self, robot, backend, outcome, seed):
        import numpy as np

        from framework.trial import Trial

        time.sleep(seed)
        return Trial(t=np.arange(2.0), signals={"x": np.zeros((2, 1))}, label=outcome, meta={"seed": seed})


def _workers_of(pid: int) -> set[int]:
    """The spawned pool workers among ``pid``'s children (not multiprocessing's resource tracker)."""
    out = set()
    for c in _children(pid):
        try:
            if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes():
                out.add(c)
        except OSError:
            pass
    return out


def test_an_interrupt_while_caching_keeps_every_finished_trial_and_stops_the_workers(tmp_path):
    """Ctrl-C lands while the parent caches the first trial; the second trial finished
    meanwhile (its result waits in the parent). Both are cached, the long trials queued or
    running are not waited for, and no worker is left."""
    from framework.cache import TrialCache, TrialSpec, cache_key, generate_jobs

    seen = {}

    class InterruptedWhileCaching(TrialCache):
        def put(self, key, trial):
            if not seen:
                seen["workers"] = _workers_of(os.getpid())
                time.sleep(2.0)  # the 1 s trial finishes meanwhile
                raise KeyboardInterrupt
            super().put(key, trial)

    cache = InterruptedWhileCaching(tmp_path)
    specs = [TrialSpec("success", s) for s in (0, 1, 60, 60)]
    jobs = [(_SleepTask(), None, None, s, {"c": 1}) for s in specs]
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        generate_jobs(jobs, cache, workers=2)
    took = time.monotonic() - t0
    print(f"generate_jobs ended {took:.2f} s after it started (2 s of it in put)")
    assert took < 30  # not the 60 s trials
    assert [cache.path(cache_key({"c": 1}, s)).exists() for s in specs] == [True, True, False, False]
    assert seen["workers"] and not [p for p in seen["workers"] if _alive(p)]


def _fails_or_sleeps(seconds):
    if seconds < 0:
        raise ValueError("bad item")
    time.sleep(seconds)
    return seconds


def test_parallel_map_stops_its_workers_when_a_call_fails():
    from framework.cache import parallel_map

    t0 = time.monotonic()
    with pytest.raises(ValueError, match="bad item"):
        parallel_map(_fails_or_sleeps, [60, 2, -1, 60], workers=2)
    took = time.monotonic() - t0
    print(f"parallel_map raised after {took:.2f} s")
    assert took < 30  # the running 60 s call was terminated, the queued one cancelled
    assert not [p for p in _workers_of(os.getpid()) if _alive(p)]


# -- failed, killed and stale runs say why ------------------------------------------------
def _client(uri):
    import mlflow

    return mlflow.tracking.MlflowClient(tracking_uri=uri)


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a SQLite store's artifacts go to ./mlruns
    return f"sqlite:///{tmp_path}/mlflow.db"


def test_a_failed_run_carries_its_error_and_a_killed_run_its_signal(store):
    from framework.tracking import Interrupted, tracked_run

    with pytest.raises(RuntimeError):
        with tracked_run({}, uri=store, experiment="t") as failed:
            raise RuntimeError("boom:\n  the disk is full")
    with pytest.raises(KeyboardInterrupt):
        with tracked_run({}, uri=store, experiment="t") as killed:
            raise Interrupted(signal.SIGTERM)
    run = _client(store).get_run(failed.run_id)
    assert run.info.status == "FAILED"
    assert run.data.tags["error"] == run.data.tags["mlflow.note.content"] == "RuntimeError: boom: the disk is full"
    run = _client(store).get_run(killed.run_id)
    assert run.info.status == "KILLED"
    assert run.data.tags["error"] == run.data.tags["mlflow.note.content"] == "interrupted by SIGTERM"


def _doomed_run(uri: str, cwd: Path):
    """A process that opens a run and waits, killed with SIGKILL: (its pid, the run id)."""
    code = ("import time\nfrom framework.tracking import tracked_run\n"
            f"with tracked_run({{}}, uri={uri!r}, experiment='t', run_name='doomed') as tr:\n"
            "    print(tr.run_id, flush=True)\n    time.sleep(600)\n")
    p = subprocess.Popen([sys.executable, "-c", code], cwd=cwd, stdout=subprocess.PIPE, text=True)
    run_id = p.stdout.readline().strip()
    assert run_id and _client(uri).get_run(run_id).info.status == "RUNNING"
    p.kill()
    p.wait()
    p.stdout.close()
    return p.pid, run_id


def test_a_run_whose_process_was_killed_is_marked_failed_by_the_command_and_the_next_run(store, tmp_path):
    import socket

    from framework.tracking import tracked_run

    host = socket.gethostname()
    pid, run_id = _doomed_run(store, tmp_path)
    command = [sys.executable, "-m", "framework.runs", "stale", "--uri", store]
    r = subprocess.run([*command, "--dry-run"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert f"{run_id} (doomed): stale, process {pid} on {host} ended without closing the run: would be marked" in r.stdout
    assert _client(store).get_run(run_id).info.status == "RUNNING"
    r = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0 and "marked FAILED" in r.stdout, r.stdout + r.stderr
    run = _client(store).get_run(run_id)
    reason = f"process {pid} on {host} ended without closing the run"
    assert run.info.status == "FAILED" and run.data.tags["error"] == run.data.tags["mlflow.note.content"] == reason
    assert run.data.tags["framework.pid"] == str(pid) and run.data.tags["framework.host"] == host
    assert run.data.tags["framework.process_start"]

    pid, run_id = _doomed_run(store, tmp_path)  # the next run on this host finds it
    with pytest.warns(UserWarning, match=f"run {run_id} was left RUNNING"):
        with tracked_run({}, uri=store, experiment="other"):
            pass
    assert _client(store).get_run(run_id).info.status == "FAILED"


def test_live_runs_other_hosts_and_untagged_runs_are_left_alone_a_reused_pid_is_not(store, tmp_path):
    from framework.tracking import close_stale_runs, process_tags

    client = _client(store)
    exp = client.create_experiment("t")
    mine = process_tags()
    runs = {
        "live": mine,  # this very process
        "elsewhere": {**mine, "framework.host": "another-host"},
        "untagged": {},
        "reused": {**mine, "framework.process_start": "another-boot/1"},  # our PID, another process
    }
    ids = {name: client.create_run(exp, run_name=name, tags=tags).info.run_id for name, tags in runs.items()}
    marked = close_stale_runs(client)
    assert [run.info.run_id for run, _ in marked] == [ids["reused"]]
    status = {name: client.get_run(i).info.status for name, i in ids.items()}
    assert status == {"live": "RUNNING", "elsewhere": "RUNNING", "untagged": "RUNNING", "reused": "FAILED"}
    r = subprocess.run([sys.executable, "-m", "framework.runs", "stale", "--uri", store],
                       capture_output=True, text=True, cwd=tmp_path)
    assert "(elsewhere): RUNNING on host another-host: not checked" in r.stdout, r.stdout
    assert "(untagged): RUNNING, no process tags" in r.stdout
    # the command runs in a process of its own: this test's process is alive to it as well
    assert f"(live): RUNNING, process {os.getpid()} alive" in r.stdout


def test_the_command_on_a_store_that_does_not_exist_says_so_and_creates_none(tmp_path):
    r = subprocess.run([sys.executable, "-m", "framework.runs", "stale"], capture_output=True, text=True,
                       cwd=tmp_path, env={k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"})
    assert r.returncode == 2 and r.stderr.startswith("error: no tracking store at sqlite:///"), r.stderr
    assert len(r.stderr.splitlines()) == 1 and not (tmp_path / "mlflow.db").exists()


# -- a sweep with a bad job -------------------------------------------------------------
def test_a_sweep_reports_its_bad_job_runs_the_others_and_ends_failed(tmp_path):
    from conftest import run_cli

    r = run_cli(["-m", *SMALL, "protocol.train.success=2", "protocol.test.success=1", "protocol.test.failure=1",
                 "detector.k=3,-1,5"], tmp_path)
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert r.returncode == 2, r.stderr[-3000:]
    assert len(errors) == 1 and "Traceback" not in r.stderr, r.stderr[-3000:]
    assert "sweep job 1 (detector.k=-1) failed" in errors[0] and "k=-1" in errors[0], errors[0]
    client, runs = mlflow_runs(tmp_path)
    children = [x for x in runs if "mlflow.parentRunId" in x.data.tags]
    assert sorted(c.data.params["detector.k"] for c in children) == ["3", "5"]
    assert all(c.info.status == "FINISHED" for c in children)
    parent = client.get_run(children[0].data.tags["mlflow.parentRunId"])
    assert parent.info.status == "FAILED" and parent.data.tags["failed_jobs"] == "1"
    assert "job 1 (detector.k=-1)" in parent.data.tags["error"] and "k=-1" in parent.data.tags["mlflow.note.content"]


# -- a signal while the command starts: one line, exit 128 + signal, at once ------------------
def _catches_sigterm(pid: int) -> bool:
    """Whether process ``pid`` has its own SIGTERM handler (framework/__main__ installs one
    first thing; Python has none of its own)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    return False


@pytest.mark.parametrize("signum, code, delay", [
    (signal.SIGINT, 130, 0.0),   # during the imports
    (signal.SIGINT, 130, 1.5),   # later in the start: imports or Hydra's composition (or the run, where fast)
    (signal.SIGTERM, 143, 0.0),
])
def test_a_signal_while_the_command_starts_is_one_line(tmp_path, signum, code, delay):
    proc = _start(tmp_path, SMALL)
    end = time.monotonic() + 60
    while not _catches_sigterm(proc.pid) and time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.005)
    time.sleep(delay)
    os.killpg(proc.pid, signum)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert len(err.splitlines()) == 1 and err.startswith(f"interrupted by {signal.Signals(signum).name}"), err
    assert "Traceback" not in err + out


def test_an_error_a_signal_caused_ends_the_run_killed_and_the_command_in_one_line(store, monkeypatch):
    """numpy turns an interrupt inside its import into an ImportError: the run still ends
    KILLED, and the command line's task turns it back into the interrupt."""
    import framework.experiment
    from framework import tracking
    from framework.cli import _task

    def interrupted_import():
        try:
            tracking.raise_interrupt(signal.SIGINT, None)
        except KeyboardInterrupt:
            raise ImportError("PyCapsule_Import could not import module \"datetime\"") from None

    try:
        with pytest.raises(ImportError):
            with tracking.tracked_run({}, uri=store, experiment="t") as run:
                interrupted_import()
        got = _client(store).get_run(run.run_id)
        assert got.info.status == "KILLED" and got.data.tags["error"] == "interrupted by SIGINT"

        monkeypatch.setattr(framework.experiment, "run_experiment", lambda cfg, started=None: interrupted_import())
        with pytest.raises(KeyboardInterrupt) as e:
            _task(None)
        assert tracking.signal_of(e.value) == signal.SIGINT
    finally:
        tracking.clear_received()


def test_an_exit_time_wait_after_an_interrupt_does_not_keep_the_command_alive(tmp_path):
    """After its one line, an interrupted command ends within cli.EXIT_GRACE_S with its
    status even where exit-time clean-up never returns (here an atexit wait)."""
    code = (
        "import atexit, threading\n"
        "from framework import cli\n"
        "cli.EXIT_GRACE_S = 1.0\n"
        "atexit.register(threading.Event().wait)\n"
        "try:\n"
        "    raise KeyboardInterrupt()\n"
        "except KeyboardInterrupt as exc:\n"
        "    cli._interrupted(exc)\n")
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert r.returncode == 130, r.stderr
    assert r.stderr.strip().splitlines() == ["interrupted by SIGINT"]
    assert time.monotonic() - t0 < 30
