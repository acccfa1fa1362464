"""Where the work that ``workers`` spreads runs (config group ``executor``): trial
simulation (``framework.cache.generate_jobs``) and a protocol's independent pieces such as
detector fits (``Context.map``, ``Context.fit_many``) all go through ``Executor.run``, the
one place where work is spread.

- ``local`` (the default): ``workers`` spawned processes on this machine, started once
  for the executor's life (``framework.cache.start_pool``), or this process alone with
  ``workers=1``.
- ``ray``: Ray tasks (``executor.address``: unset starts a Ray instance on this machine
  with ``workers`` CPUs; ``auto`` joins the cluster this machine belongs to, started by
  ``ray start``; ``ray://<head>:10001`` reaches a remote cluster through Ray Client).

Every call stands alone and is seeded by its arguments, so its result does not depend on
where it runs: the executors give the same trials, fits and metrics. Results come back to
the calling process (the driver), which alone writes the trial and fit caches: a cluster's
workers never touch the cache, which lives on the driver's disk (one writer per file).
"""
from __future__ import annotations

import contextlib
import importlib.util
import logging
from typing import Any, Callable, Sequence

from framework.errors import ConfigError

log = logging.getLogger(__name__)

#: the executors a config may name
NAMES = ("local", "ray")


class Executor:
    """Runs ``calls`` — ``(fn, *args)`` each, ``fn`` a module-level function and the
    arguments picklable — and hands every result to ``on_result(index, result)`` as it
    completes (in any order). A call that raises, or an interrupt, stops the rest: the
    queued calls are cancelled, the running ones ended, and the results that completed
    before are still handed over (best effort) before the exception propagates."""

    name = "?"

    def __init__(self, workers: int = 1):
        self.workers = workers

    def run(self, calls: Sequence[tuple], on_result: Callable[[int, Any], None]) -> None:
        raise NotImplementedError

    def check(self) -> None:
        """Before anything is simulated: one ConfigError where the executor cannot work."""

    def close(self) -> None:
        """Release what the executor started (its worker processes, a local Ray instance)."""

    def describe(self) -> str:
        return self.name


class LocalExecutor(Executor):
    """``workers`` spawned processes that ignore SIGINT (``framework.cache.start_pool``),
    started at the first ``run`` that needs them and kept until ``close``, so later calls
    (the test trials after the training trials, the fits) find them started; with one
    worker, or one call, this process runs the calls itself. A call that raises, or an
    interrupt, terminates the processes (the next ``run`` starts new ones)."""

    name = "local"

    def __init__(self, workers: int = 1):
        super().__init__(workers)
        self._pool = None

    def run(self, calls, on_result) -> None:
        from concurrent.futures import as_completed

        from framework.cache import start_pool, submit_calls, terminate_pool

        calls = list(calls)
        if self.workers <= 1 or len(calls) <= 1:
            for i, (fn, *args) in enumerate(calls):
                on_result(i, fn(*args))
            return
        if self._pool is None:
            self._pool = start_pool(self.workers)
        futures: dict = {}
        handed: set[int] = set()
        try:
            futures = dict(zip(submit_calls(self._pool, calls), range(len(calls))))
            for fut in as_completed(futures):
                on_result(futures[fut], fut.result())
                handed.add(futures[fut])
        except BaseException:
            pool, self._pool = self._pool, None
            terminate_pool(pool)  # the queue cancelled, the running calls ended now
            # calls a worker finished just before the interrupt (or whose handling was cut short)
            for fut, i in futures.items():
                if i not in handed and fut.done() and not fut.cancelled() and fut.exception() is None:
                    on_result(i, fut.result())
                    handed.add(i)
            raise

    def close(self) -> None:
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.shutdown(wait=True)

    def describe(self) -> str:
        return f"local, {self.workers} worker{'s' if self.workers != 1 else ''}"


def _remote_call(fn, *args):
    """A Ray task: ``fn(*args)`` with one BLAS thread, as a local worker process runs it."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        return fn(*args)


class RayExecutor(Executor):
    """Ray tasks of ``num_cpus`` CPUs each on the Ray instance ``address`` (None: Ray's
    own default, ``RAY_ADDRESS`` or a new local instance of ``workers`` CPUs on loopback;
    ``auto``: the running cluster; ``ray://host:port``: Ray Client). A Ray already
    initialised in this process (``ray.init`` by the caller) is used as it is and left
    running; one this executor started is shut down by ``close``. Calls are submitted in
    the caller's order (longest first, where it sorted them) and collected as they finish."""

    name = "ray"
    POLL_S = 0.5  # ray.wait's timeout: how often an interrupt is noticed while waiting

    def __init__(self, workers: int = 1, address: str | None = None, num_cpus: float = 1,
                 runtime_env: dict | None = None):
        super().__init__(workers)
        self.address = None if address in (None, "", "local") else str(address)
        self.num_cpus = num_cpus
        self.runtime_env = dict(runtime_env or {}) or None
        self._started = False
        self._remote = None

    def check(self) -> None:
        if importlib.util.find_spec("ray") is None:
            raise ConfigError("executor=ray needs Ray, which is not installed; install it with "
                              "pip install -e '.[cluster]' (or pip install ray), or use executor=local")
        if not (isinstance(self.num_cpus, (int, float)) and not isinstance(self.num_cpus, bool)
                and self.num_cpus > 0):
            raise ConfigError(f"executor.num_cpus={self.num_cpus!r} is invalid; allowed: a number > 0 "
                              "(CPUs each Ray task reserves)")
        if self.address is not None and not (self.address == "auto" or self.address.startswith("ray://")
                                              or ":" in self.address):
            raise ConfigError(f"executor.address={self.address!r} is invalid; allowed: null (a local Ray "
                              "instance), auto (the running cluster), ray://<head>:<port> or <host>:<port>")

    def _ray(self):
        import ray

        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"log_to_driver": False, "configure_logging": False}
            if self.runtime_env:
                kwargs["runtime_env"] = self.runtime_env
            if self.address is None and not _ray_address_in_env():
                kwargs.update(num_cpus=self.workers, include_dashboard=False, _node_ip_address="127.0.0.1")
            try:
                ray.init(address=self.address, **kwargs)
            except Exception as exc:  # no cluster at that address, a version mismatch
                where = self.address or "a new local instance"
                raise ConfigError(f"executor=ray cannot start or reach Ray at {where}: "
                                  f"{' '.join(str(exc).split())[:400]} (start one with `ray start --head`, set "
                                  "executor.address to a running cluster, auto or ray://<head>:10001, "
                                  "or use executor=local)") from exc
            self._started = True
        if self._remote is None:
            self._remote = ray.remote(num_cpus=self.num_cpus, max_retries=0)(_remote_call)
        return ray

    def run(self, calls, on_result) -> None:
        calls = list(calls)
        if not calls:
            return
        ray = self._ray()
        refs = [self._remote.remote(*call) for call in calls]
        index = {ref: i for i, ref in enumerate(refs)}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1, timeout=self.POLL_S)
                for ref in done:
                    on_result(index[ref], ray.get(ref))
        except BaseException:
            with contextlib.suppress(Exception):  # hand over what finished meanwhile, cancel the rest
                ready, rest = ray.wait(pending, num_returns=len(pending), timeout=0) if pending else ([], [])
                for ref in rest:
                    ray.cancel(ref, force=True)
                for ref in ready:
                    on_result(index[ref], ray.get(ref, timeout=0))
            raise

    def close(self) -> None:
        if self._started:
            import ray

            ray.shutdown()
            self._started = False
            self._remote = None

    def describe(self) -> str:
        return f"ray at {self.address or 'a local instance'}"


def _ray_address_in_env() -> bool:
    import os

    return bool(os.environ.get("RAY_ADDRESS"))


def make_executor(node, workers: int) -> Executor:
    """The executor a config node (``executor`` group: ``name`` and its settings; None:
    local) describes, for ``workers``; one ConfigError line for a bad one."""
    node = dict(node or {})
    name = node.pop("name", "local")
    if name == "local":
        if node:
            raise ConfigError(f"executor=local has no setting {', '.join(map(repr, node))}; "
                              "it runs `workers` processes on this machine")
        return LocalExecutor(workers)
    if name == "ray":
        allowed = {"address", "num_cpus", "runtime_env"}
        unknown = [k for k in node if k not in allowed]
        if unknown:
            raise ConfigError(f"executor=ray has no setting {', '.join(map(repr, unknown))}; "
                              f"allowed: {', '.join(sorted(allowed))}")
        return RayExecutor(workers, **node)
    raise ConfigError(f"executor {name!r} is unknown; allowed: {', '.join(NAMES)}")
