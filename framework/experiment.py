"""One experiment: build the protocol (config group ``protocol``) and the context it
reaches every other plugin through, let it check everything that can be checked before
simulating, then run it inside one MLflow run and print its summary.

The core knows no concrete plugin: plugins are built from the composed config or by
their registered name (framework.registry). Seeds: the top-level ``seed`` is the one
seed of an experiment; trial seeds derive from it (framework.cache.trial_seed) and every
plugin parameter named ``seed`` follows it (``${seed}``) unless set on its own.
"""
from __future__ import annotations

import os
import signal
import time
import warnings
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from omegaconf import DictConfig, OmegaConf

from framework import registry
from framework.cache import TrialCache, TrialSpec, check_writable, trial_seed
from framework.errors import ConfigError
from framework.executors import make_executor
from framework.fits import FitCache
from framework.params import integer_at_least
from framework.trial import UNACHIEVED, is_success



def plugin_name(kind: str, node: Any) -> str:
    """The registered name of the plugin a config node builds (by its _target_)."""
    target = node.get("_target_") if hasattr(node, "get") else None
    if not target:
        raise ConfigError(f"config group {kind!r} has no _target_; choose one of: {', '.join(registry.available(kind))}")
    for name, info in registry.load_plugins()[kind].items():
        if info.cls is not None and info.target == target:
            return name
    raise ConfigError(
        f"{kind} _target_ {target!r} is not an installed {kind} plugin; available: "
        f"{', '.join(registry.available(kind))}"
    )


def construct(kind: str, name: str, params: dict, validate: bool = True):
    """Plugin ``name`` of ``kind`` from keyword ``params``, validated unless ``validate``
    is False (a plugin whose checks need files of another machine); one-line errors."""
    cls = registry.get(kind, name)
    allowed = set(cls.param_names())
    unknown = [k for k in params if k not in allowed]
    if unknown:
        raise ConfigError(
            f"{kind} {name!r} has no parameter {', '.join(map(repr, unknown))}; allowed: {', '.join(sorted(allowed))}"
        )
    try:
        obj = cls(**params)
    except Exception as exc:  # a constructor's own error: show it in one line
        raise ConfigError(f"cannot build {kind} {name!r}: {exc}") from exc
    obj.plugin_name = name
    if validate:
        obj.validate()
    return obj


def build(cfg: DictConfig, kind: str):
    """The plugin of config group ``kind`` as composed in ``cfg``."""
    node = cfg[kind]
    params = OmegaConf.to_container(node, resolve=True)
    params.pop("_target_", None)
    return construct(kind, plugin_name(kind, node), params)


def outcome_counts(node, task, split: str) -> dict[str, int]:
    """outcome -> count. The keys ``success`` and ``failure``, where the task has no
    outcome of that name, spread their count evenly over its successful or failed outcomes."""
    if node is None:
        return {}
    counts: dict[str, int] = {}
    groups = {
        "success": [o for o in task.outcomes if is_success(o)],
        "failure": [o for o in task.outcomes if not is_success(o)],
    }
    for outcome, n in dict(node).items():
        _integer(f"protocol.{split}.{outcome}", n, 0)
        if outcome in groups and outcome not in task.outcomes:
            members = groups[outcome]
            if n and not members:
                raise ConfigError(f"task {task.plugin_name!r} has no {outcome} outcomes")
            for i, o in enumerate(members):
                counts[o] = counts.get(o, 0) + n // len(members) + (1 if i < n % len(members) else 0)
        else:
            task.check_outcome(outcome)
            counts[outcome] = counts.get(outcome, 0) + n
    return {o: n for o, n in counts.items() if n > 0}


def trial_specs(task, counts: dict, split: str, seed: int) -> list[TrialSpec]:
    """TrialSpecs for ``counts`` (outcome or group -> n) of ``split``, seeded per trial."""
    return [TrialSpec(o, trial_seed(seed, split, o, i), split)
            for o, n in outcome_counts(counts, task, split).items() for i in range(n)]


def _container(node):
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node


def _integer(name: str, value, low: int):
    """``value``, or a one-line ConfigError naming setting ``name`` unless it is an
    integer >= ``low`` (framework.params.integer_at_least)."""
    allowed = integer_at_least(low)(value)
    if allowed:
        raise ConfigError(f"{name}={value!r} is invalid; allowed: {allowed}")
    return value


class Context:
    """What a protocol may use (framework.interfaces.Protocol lists it): the composed
    config, the experiment's seed and workers, plugins by group or by name, cached trial
    generation and the MLflow tracker of the run (set once the run has started). It
    records the config groups the protocol reads (``used``): those are logged."""

    def __init__(self, cfg: DictConfig):
        self.cfg = cfg
        self.seed = _integer("seed", cfg.get("seed", 0), 0)
        self.workers = _integer("workers", cfg.get("workers", 1), 1)
        self.figures = bool(cfg.get("figures", True))
        self.cache = TrialCache(cfg.cache.dir, enabled=cfg.cache.enabled)
        self.fits = FitCache(cfg.cache.dir, enabled=cfg.cache.enabled)
        self.executor = make_executor(_container(cfg.get("executor")), self.workers)
        self.tracker = None
        self.used: set[str] = set()
        self.trials_requested = 0  # trials asked of simulate_many so far
        self.trials_done = 0  # of those, the ones in hand (cached or simulated)

    # -- plugins ---------------------------------------------------------------------------
    def selected(self, kind: str) -> str | None:
        """The registered name of the plugin config group ``kind`` selects; None where the
        group is not set (an optional group such as ``dataset``)."""
        node = self.cfg.get(kind)
        return None if node is None else plugin_name(kind, node)

    def plugin(self, kind: str, name: str):
        """The class registered as ``name`` in ``kind``."""
        return registry.get(kind, name)

    def build(self, kind: str, name: str | None = None, **params):
        """A plugin of config group ``kind``: the one the group selects, or ``name``. The
        composed group's parameters apply where it selects that plugin, else the
        constructor's defaults; ``params`` override either. A ``seed`` parameter not
        given follows the experiment's seed."""
        chosen = self.selected(kind)
        if name is None and chosen is None:
            raise ConfigError(f"no {kind} is selected; choose one with {kind}=<name> "
                              f"(available: {', '.join(registry.available(kind)) or 'none installed'})")
        name = chosen if name is None else name
        if name == chosen:
            node = OmegaConf.to_container(self.cfg[kind], resolve=True)
            node.pop("_target_", None)
            self._use(kind)
        else:
            node = dict(self.plugin(kind, name).default_params())
            if registry.SEED_PARAM in node:
                node[registry.SEED_PARAM] = self.seed
        node.update(params)
        return construct(kind, name, node)

    def _use(self, kind: str) -> None:
        """Mark group ``kind`` as read; once the run has started, log its params now."""
        if kind in self.used:
            return
        self.used.add(kind)
        if self.tracker is not None:
            self.tracker.log_config({kind: OmegaConf.to_container(self.cfg[kind], resolve=True)}, file=False)

    def specs(self, task, counts: dict, split: str) -> list[TrialSpec]:
        """TrialSpecs for ``counts`` (outcome, or ``success``/``failure`` spread over the
        task's outcomes, -> n) of ``split``, seeded from the experiment's seed."""
        return trial_specs(task, counts, split, self.seed)

    # -- trials and work -------------------------------------------------------------------
    def simulate(self, task, robot, backend, specs, desc: str = "trials"):
        """Trials for ``specs`` (TrialSpec list), from the cache or simulated."""
        return self.simulate_many([(task, robot, backend, s) for s in specs], desc)

    def simulate_many(self, jobs, desc: str = "trials"):
        """Trials for ``jobs`` — (task, robot, backend, spec) each — in order, in one pool."""
        from framework.cache import generate_jobs

        configs = {}
        full = []
        for task, robot, backend, spec in jobs:
            key = (id(task), id(robot), id(backend))
            if key not in configs:
                configs[key] = sim_config(task, robot, backend)
            full.append((task, robot, backend, spec, configs[key]))
        self.trials_requested += len(full)

        def done(n: int) -> None:
            self.trials_done += n

        return generate_jobs(full, self.cache, self.workers, desc, on_done=done, executor=self.executor)

    def simulate_achieved(self, jobs, desc: str = "trials", rounds: int = 3):
        """As ``simulate_many``, but a trial labelled ``unachieved`` (its requested outcome
        did not happen) is replaced by a fresh draw of the same outcome, up to ``rounds``
        times; the replacement's seed derives from the replaced one, so the protocol stays
        repeatable. Returns (trials in job order, the replaced trials); a trial still
        unachieved after the last round stays in the list, for the caller to leave out."""
        jobs = list(jobs)
        trials = list(self.simulate_many(jobs, desc))
        replaced = []
        for r in range(rounds):
            bad = [i for i, t in enumerate(trials) if t.label == UNACHIEVED]
            if not bad:
                break
            redo = []
            for i in bad:
                task, robot, backend, spec = jobs[i]
                seed = trial_seed(spec.seed, f"{spec.split}/redraw", spec.outcome, r)
                redo.append((task, robot, backend, TrialSpec(spec.outcome, seed, spec.split)))
            replaced += [trials[i] for i in bad]
            for i, job, trial in zip(bad, redo, self.simulate_many(redo, f"{desc} (redrawn)")):
                jobs[i], trials[i] = job, trial
        return trials, replaced

    def map(self, fn, items, desc: str = "work", cost=None) -> list:
        """``[fn(item) for item in items]`` on the run's executor (``workers`` local processes
        or Ray, framework.executors), in order (``fn`` a module-level function, items
        picklable): for independent pieces of a protocol such as one detector fit per task;
        ``cost(item)`` estimates run times, so the longest start first
        (``framework.cache.parallel_map``)."""
        from framework.cache import parallel_map

        return parallel_map(fn, items, self.workers, desc, cost, executor=self.executor)

    def fit_many(self, fits, desc: str = "fits", cost=None) -> list[tuple]:
        """Fit every ``(detector, sequences, labels or None)`` of ``fits``: [(fitted
        detector, fit CPU s, cached?)] in order. A fit made before on the same data by the
        same detector code and parameters comes from the fit cache (framework.fits); the
        others run in the run's ``workers`` processes (``map``; ``cost(fit)`` as there) and
        are stored."""
        from framework.fits import fit_key, fit_one

        fits = list(fits)
        keys = [fit_key(det, seqs, labels) for det, seqs, labels in fits] if self.fits.enabled else [None] * len(fits)
        out: list = [None] * len(fits)
        todo = []
        for i, key in enumerate(keys):
            hit = self.fits.get(key) if key is not None else None
            if hit is not None:
                out[i] = (hit[0], hit[1], True)
                self.fits.hits += 1
            else:
                todo.append(i)
        self.fits.misses += len(todo)
        done = self.map(fit_one, [fits[i] for i in todo], desc, cost)
        for i, (det, cpu) in zip(todo, done):
            out[i] = (det, cpu, False)
            if keys[i] is not None:
                self.fits.put(keys[i], det, cpu)
        return out


def sim_config(task, robot, backend) -> dict:
    """What a simulated trial depends on besides its outcome and seed: every parameter
    of the task, robot and backend plugins (the trial cache's key), the same however the
    plugins were built (from the config or by name), so every protocol shares cached trials."""
    return json_safe({
        kind: dict(obj.get_params(), _target_=f"{type(obj).__module__}.{type(obj).__qualname__}")
        for kind, obj in (("task", task), ("robot", robot), ("backend", backend))
    } | {"version": getattr(task, "version", 0)}
      # a robot whose signal models changed says so by its `version` (0 adds no key: older keys hold)
      | ({"robot_version": robot.version} if getattr(robot, "version", 0) else {}))


def json_safe(value):
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def plugin_tags(ctx: "Context") -> dict[str, str]:
    """``plugin.<group>``: the plugin each config group the protocol read selects
    (``plugin.task: peg``), the runs table's columns of what ran."""
    return {f"plugin.{kind}": ctx.selected(kind) for kind in sorted(ctx.used)
            if kind in registry.GROUPS and kind != "protocol" and ctx.cfg.get(kind) is not None}


def logged_config(cfg: DictConfig, used: set[str]) -> dict:
    """The resolved config without the plugin groups the protocol did not read."""
    resolved = OmegaConf.to_container(cfg, resolve=True)
    return {k: v for k, v in resolved.items() if k not in registry.GROUPS or k in used}


def _warn_ignored(cfg: DictConfig, used: set[str], protocol: str) -> None:
    """One warning per group the command line set that the protocol does not read."""
    try:
        from hydra.core.hydra_config import HydraConfig

        overrides = list(HydraConfig.get().overrides.task)
    except (ImportError, ValueError):  # not under Hydra's main (tests, a notebook)
        return
    for group in sorted({o.lstrip("+~").split("=")[0].split(".")[0].split("@")[0] for o in overrides}):
        if group in registry.GROUPS and group not in used and cfg.get(group) is not None:
            warnings.warn(f"{group} is set but protocol {protocol!r} does not use it here: left out of the "
                          "run's params", stacklevel=2)


def check_store(tracking) -> None:
    """Before simulating: the folder of a local MLflow store (``sqlite:///<file>``, a
    ``file:`` URI or a path; the default is ``mlflow.db`` in the working directory) takes
    a probe file, else one StorageError naming it. Remote stores are not probed."""
    if not tracking.get("enabled", True):
        return
    uri = tracking.get("uri") or os.environ.get("MLFLOW_TRACKING_URI")
    if not uri:
        import mlflow

        uri = mlflow.get_tracking_uri()
    uri = str(uri)
    if uri.startswith("sqlite:///"):
        folder = Path(uri[len("sqlite:///"):]).parent
    elif uri.startswith("file:"):
        folder = Path(urlparse(uri).path)
    elif "://" not in uri:
        folder = Path(uri)
    else:
        return
    check_writable(folder, "the MLflow store's folder", "run from a writable working directory, or set "
                   "tracking.uri=sqlite:///<a writable folder>/mlflow.db, or tracking=none")


def run_times(metrics: dict, started: float, begun: float, checked: float, opened: float, ran: float,
              now: float) -> dict[str, float]:
    """The time metrics of a run (s) from ``time.perf_counter()`` marks: the command
    ``started``, the experiment ``begun``, ``checked``, the MLflow run ``opened``, the
    protocol ``ran``, ``now``. ``time_startup_s`` (imports, Hydra's composition),
    ``time_checks_s`` (plugins built, everything checked before simulating),
    ``time_store_s`` (the MLflow store opened, stale runs closed, params logged; after the
    protocol: the metrics logged, the run closed) and ``time_total_s``; the protocol's own
    phases (``time_<phase>_s`` of its metrics) fall between ``opened`` and ``ran``."""
    return {"time_startup_s": begun - started, "time_checks_s": checked - begun,
            "time_store_s": (opened - checked) + (now - ran), "time_total_s": now - started}


class RunInterrupted(KeyboardInterrupt):
    """An experiment stopped by a signal (Ctrl-C, SIGTERM); its run has ended KILLED.
    ``str()`` is the one line the command line prints."""

    def __init__(self, signum: int, run_id: str | None, done: int, requested: int):
        super().__init__(signum, run_id, done, requested)
        self.signum, self.run_id, self.done, self.requested = signal.Signals(signum), run_id, done, requested

    def __str__(self) -> str:
        counts = f"after {self.done} of {self.requested} trials so far"
        run = f"run {self.run_id} ended KILLED {counts}" if self.run_id else f"stopped {counts} (no MLflow run)"
        return f"interrupted by {self.signum.name}: {run}; simulated trials are cached"


def run_experiment(cfg: DictConfig, started: float | None = None) -> dict[str, Any]:
    """Build the protocol, check it, run it in one MLflow run and print its summary.
    Returns ``metrics``, ``run_id``, ``protocol`` and the protocol's own ``outputs()``.
    A signal while it runs raises ``RunInterrupted`` once the run has ended KILLED.
    ``started`` (``time.perf_counter()`` when the command started; default: now) is where
    the time metrics count from (``run_times``)."""
    from framework.tracking import (clear_received, hydra_launch, hydra_sweep, launch_tags, received, signal_of,
                                    tracked_run)

    clear_received()
    t_start = time.perf_counter()
    started = t_start if started is None else started
    ctx = Context(cfg)
    protocol = ctx.build("protocol")
    protocol.check(ctx)  # everything checkable before any simulation
    ctx.executor.check()
    ctx.cache.check()  # the folders written to: one line now, not a traceback mid-run
    check_store(cfg.tracking)
    _warn_ignored(cfg, ctx.used, protocol.plugin_name)
    tracking = cfg.tracking
    experiment = tracking.get("experiment", "framework")
    overrides, preset = hydra_launch()
    caveat = cfg.get("caveat")
    tags = {"protocol": protocol.plugin_name, **plugin_tags(ctx), **launch_tags(overrides, preset), **protocol.tags(),
            **({"caveat": str(caveat), "meaningful": "false"} if caveat else {})}
    marks = [started, t_start, time.perf_counter()]
    try:
        with tracked_run(logged_config(cfg, ctx.used), uri=tracking.get("uri"), experiment=experiment,
                         run_name=protocol.run_name(), tags=tags, overrides=overrides,
                         enabled=tracking.get("enabled", True), sweep=hydra_sweep()) as tracker:
            ctx.tracker = tracker
            marks.append(time.perf_counter())
            metrics = dict(protocol.run(ctx) or {})
            marks.append(time.perf_counter())
            metrics.update(run_times(metrics, *marks, time.perf_counter()))
            tracker.log_metrics(metrics)
            run_id = tracker.run_id
    except BaseException as exc:
        # an interrupt, or an error a signal caused (an import the signal cut short)
        if not isinstance(exc, KeyboardInterrupt) and (received() is None or isinstance(exc, SystemExit)):
            raise
        run = ctx.tracker.run_id if ctx.tracker is not None else None
        signum = signal_of(exc) if isinstance(exc, KeyboardInterrupt) else received()
        raise RunInterrupted(signum, run, ctx.trials_done, ctx.trials_requested) from exc
    finally:
        ctx.executor.close()  # a Ray instance it started
    metrics.update(run_times(metrics, *marks, time.perf_counter()))  # the summary's: with closing the run
    print(protocol.summary(metrics))
    if caveat:
        print(f"caveat           {caveat}")
    if run_id:
        import mlflow

        from framework.tracking import view_url

        uri = mlflow.get_tracking_uri()
        exp_id = mlflow.get_run(run_id).info.experiment_id
        print(f"mlflow run       {run_id} in experiment '{experiment}' at {uri}")
        print(f"                 browse: mlflow ui --backend-store-uri {uri}")
        print(f"                 then open {view_url(exp_id)}")
    return {"metrics": metrics, "run_id": run_id, "protocol": protocol, **protocol.outputs()}
