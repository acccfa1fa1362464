"""Trial generation with a cache keyed by the resolved task, robot and backend config,
the outcome and the seed: the same config and seed never simulate twice.

Files are written atomically by ``Trial.save``, readable by the group (a shared cache);
a cache file that was read and is malformed is reported by name, discarded and
regenerated; one that cannot be opened is never deleted (``TrialCache``).
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import signal
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from tqdm.auto import tqdm

from framework.errors import CorruptFileError, SimulationDiverged, StorageError
from framework.trial import FORMAT_VERSION, UNACHIEVED, Trial

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrialSpec:
    """What to simulate: one outcome with one seed."""

    outcome: str
    seed: int
    split: str = ""


def trial_seed(base_seed: int, split: str, outcome: str, index: int) -> int:
    """A stable seed per (base seed, split, outcome, index), independent of list order."""
    words = [base_seed] + list(hashlib.sha256(f"{split}/{outcome}".encode()).digest()[:8]) + [index]
    return int(np.random.SeedSequence(words).generate_state(1, dtype=np.uint32)[0])


def cache_key(config: dict[str, Any], spec: TrialSpec) -> str:
    payload = json.dumps(
        {"config": config, "outcome": spec.outcome, "seed": spec.seed, "format": FORMAT_VERSION},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(payload.encode()).hexdigest()


def check_writable(folder: str | os.PathLike, what: str, remedy: str = "") -> None:
    """StorageError ``cannot write <what> <folder>: <problem> (<remedy>)`` unless a file
    can be created and written in ``folder``, or, where it does not exist yet, in its
    nearest existing parent (nothing is created: a probe file is written and removed)."""
    folder = probe_in = Path(folder)
    try:
        while not probe_in.exists() and probe_in != probe_in.parent:
            probe_in = probe_in.parent
        fd, probe = tempfile.mkstemp(dir=probe_in, prefix=".probe-", suffix=".tmp")
        try:
            os.write(fd, b"probe")
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise StorageError.of(exc, f"write {what} {folder}", remedy) from exc


class CacheFolder:
    """A cache under ``root`` (None: no cache) and its counts: entries found (``hits``),
    made (``misses``) and found unusable and made again (``discarded``, by path)."""

    REMEDY = "set cache.dir=<a writable folder> or cache.enabled=false"

    def __init__(self, root: str | os.PathLike | None, enabled: bool = True):
        self.root = Path(root) if root is not None else None
        self.enabled = enabled and root is not None
        self.hits = 0
        self.misses = 0
        self.discarded: list[str] = []


class TrialCache(CacheFolder):
    """Trial files under ``root/trials``. A file that was read and is malformed is
    reported, deleted and regenerated; one that cannot be opened or read (another
    user's file without group read permission, an I/O error) is never deleted: a
    warning names it, the trial is simulated and the file is left as it is. A folder
    or file system that cannot take a trial (read-only, full) is one StorageError
    naming the folder, at start-up (``check``) or when a trial is written."""

    def __init__(self, root: str | os.PathLike | None, enabled: bool = True):
        super().__init__(root, enabled)
        self.unreadable: list[str] = []

    def path(self, key: str) -> Path:
        return self.root / "trials" / key[:2] / f"{key}.npz"

    def check(self) -> None:
        """Before simulating: a probe file in the cache folder (framework.cache.check_writable),
        so a read-only or full file system is one error line now, not a failure later."""
        if self.enabled:
            check_writable(self.root / "trials", "the trial cache", self.REMEDY)

    def get(self, key: str) -> Trial | None:
        if not self.enabled:
            return None
        p = self.path(key)
        try:
            return Trial.load(p)
        except FileNotFoundError:
            return None
        except CorruptFileError as exc:
            log.warning("corrupt cache file discarded and regenerated: %s", exc)
            self.discarded.append(str(p))
            p.unlink(missing_ok=True)
            return None
        except StorageError as exc:
            log.warning("%s; the trial is simulated again and the file left as it is (make it readable to "
                        "this user, e.g. chmod g+r, or %s)", exc, self.REMEDY)
            self.unreadable.append(str(p))
            return None

    def put(self, key: str, trial: Trial) -> None:
        if not self.enabled:
            return
        p = self.path(key)
        if str(p) in self.unreadable:  # another's file this user cannot read: not replaced
            return
        try:
            trial.save(p)
        except OSError as exc:
            raise StorageError.of(exc, f"write the trial cache {self.root / 'trials'}", self.REMEDY) from exc


def _simulate(task, robot, backend, spec: TrialSpec) -> Trial:
    """One trial; a run that diverged numerically is an unachieved trial naming why (it
    is left out and reported like any trial whose requested outcome did not happen).
    One BLAS thread wherever it runs (this process, a local worker, a Ray task), so the
    same arithmetic runs everywhere; a trial's small matrices gain nothing from more."""
    from threadpoolctl import threadpool_limits

    try:
        with threadpool_limits(1):
            return task.run(robot, backend, spec.outcome, spec.seed)
    except SimulationDiverged as exc:
        return Trial(t=np.zeros(1), signals={}, label=UNACHIEVED,
                     meta={"requested": spec.outcome, "unachieved": str(exc), "seed": int(spec.seed),
                           "task": task.plugin_name, "robot": robot.plugin_name, "backend": backend.plugin_name})


def generate_trials(
    task,
    robot,
    backend,
    specs: Sequence[TrialSpec],
    config: dict[str, Any],
    cache: TrialCache,
    workers: int = 1,
    desc: str = "trials",
    executor=None,
) -> list[Trial]:
    """Trials for ``specs`` in order, from the cache where present, else simulated
    (in ``workers`` processes, or on ``executor``) and cached."""
    return generate_jobs([(task, robot, backend, s, config) for s in specs], cache, workers, desc,
                         executor=executor)


def generate_jobs(jobs: Sequence[tuple], cache: TrialCache, workers: int = 1, desc: str = "trials",
                  on_done=None, executor=None) -> list[Trial]:
    """Trials for ``jobs`` — (task, robot, backend, spec, config) each, tasks and robots
    may differ — in order, from the cache or simulated on ``executor``
    (``framework.executors``; default: a local pool of ``workers``). ``on_done(n)`` is
    told of every n trials in hand (the cached ones at once). Each simulated trial comes
    back to this process, which alone caches it as it completes; on an interrupt (or any
    error) the queued ones are cancelled, the workers ended, and every trial finished by
    then is cached."""
    on_done = on_done or (lambda n: None)
    keys = [cache_key(job[4], job[3]) for job in jobs]
    trials: list[Trial | None] = [cache.get(k) for k in keys]
    todo = [i for i, t in enumerate(trials) if t is None]
    cache.hits += len(jobs) - len(todo)
    cache.misses += len(todo)
    on_done(len(jobs) - len(todo))
    if todo:
        bar = tqdm(total=len(todo), desc=f"simulating {desc}", unit="trial", leave=False)

        def keep(k: int, trial: Trial) -> None:
            i = todo[k]
            trials[i] = trial
            cache.put(keys[i], trial)
            bar.update()
            on_done(1)

        own = executor is None
        ex = _executor(executor, workers)
        try:
            ex.run([(_simulate, *jobs[i][:4]) for i in todo], keep)
        finally:
            bar.close()
            if own:
                ex.close()
    return trials  # type: ignore[return-value]


def _executor(executor, workers: int):
    if executor is not None:
        return executor
    from framework.executors import LocalExecutor

    return LocalExecutor(workers)


def _init_worker() -> None:
    """Pool worker initializer. A terminal's Ctrl-C goes to its whole foreground process
    group, the workers included: they ignore it and the parent decides (it terminates them).
    (Every call a worker runs limits itself to one BLAS thread: ``_simulate``,
    ``_call_single_threaded``.)"""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def start_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes that ignore SIGINT (``submit_calls`` starts
    them). An executor keeps its pool for its life, so the processes start (and import the
    framework, the engine and the plugins) once, not once per batch of calls."""
    import multiprocessing as mp

    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_init_worker)


def submit_calls(pool: ProcessPoolExecutor, calls: Sequence[tuple]) -> list:
    """The futures of ``calls`` — (fn, *args) each — on ``pool``. Workers start on submit:
    with SIGINT ignored here meanwhile they inherit it ignored, so a Ctrl-C while one still
    starts up (before its initializer) does not reach it; one in these few milliseconds of
    submitting is lost to the parent too."""
    previous = signal.getsignal(signal.SIGINT)
    try:
        with contextlib.suppress(ValueError):  # not the main thread: nothing to do
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        return [pool.submit(*call) for call in calls]
    finally:
        with contextlib.suppress(ValueError, TypeError):
            signal.signal(signal.SIGINT, previous)


def terminate_pool(pool: ProcessPoolExecutor, grace: float = 2.0) -> None:
    """Cancel ``pool``'s queued calls and end its worker processes now: SIGTERM, then
    SIGKILL for any still alive after ``grace`` seconds. Python 3.14's
    ``ProcessPoolExecutor.terminate_workers`` does this; before it there is no public way,
    so the processes are reached through the executor's ``_processes`` mapping."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(grace)
            if p.is_alive():
                p.kill()
                p.join(grace)


def _call_single_threaded(fn, item):
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):  # one process per core: no BLAS threads on top
        return fn(item)


def parallel_map(fn, items: Sequence, workers: int = 1, desc: str = "work", cost=None, executor=None) -> list:
    """``[fn(item) for item in items]``, in order, on ``executor`` (``framework.executors``;
    default: ``workers`` spawned local processes; ``fn`` must be a module-level function and
    the items picklable), with a progress bar. Each call stands alone (one BLAS thread in
    a worker), so the results do not depend on how or where the items are shared out.
    ``cost(item)``, an estimate of an item's run time, starts the longest items first, so
    that no worker is left with a long one at the end (a schedule only)."""
    items = list(items)
    out: list = [None] * len(items)
    own = executor is None
    executor = _executor(executor, workers)
    with tqdm(total=len(items), desc=desc, leave=False) as bar, contextlib.ExitStack() as stack:
        if own:
            stack.callback(executor.close)
        if executor.name == "local" and (executor.workers <= 1 or len(items) <= 1):
            for i, item in enumerate(items):  # this process: its own BLAS threads
                out[i] = fn(item)
                bar.update()
            return out
        order = list(range(len(items))) if cost is None else sorted(range(len(items)), key=lambda i: -cost(items[i]))

        def keep(k: int, result) -> None:
            out[order[k]] = result
            bar.update()

        executor.run([(_call_single_threaded, fn, items[i]) for i in order], keep)
    return out
