"""MLflow tracking: one run per experiment with the flattened resolved config as
params, the resolved config file, metrics, figures and the fitted detector (saved by
framework.models: skops files and a JSON header under ``model/``, loaded without
executing code).

The default store is MLflow's embedded one in the working directory (``mlflow.db``
with artifacts under ``mlruns/``); ``MLFLOW_TRACKING_URI`` or ``tracking.uri`` point
elsewhere. A run that raises ends FAILED, one interrupted (Ctrl-C, SIGTERM) ends
KILLED, either with its reason as the tag ``error`` and the run's description. Every run
carries the PID, host and start time of its process (tags ``framework.pid``,
``framework.host``, ``framework.process_start``); a run left RUNNING by a process that
died (kill -9, out of memory) is marked FAILED the next time a run starts on that host
(``close_stale_runs``; ``python -m framework.runs stale`` does it on demand).

Runs are named by one function, ``run_name``: what the protocol ran (``peg-franka-
pybullet-tpem``) and the command-line overrides that it does not already say
(``[detector.k=3,experiment=smoke]``), at most 80 characters; tags ``experiment`` (the
preset, ``none``) and ``overrides`` (all of them) keep the full story. Opening the
experiment sets its runs view (``set_runs_view``: a saved view of the MLflow UI with the
key metrics and params as columns, ``view_url``). Figures are logged twice: as a PNG
artifact and as a logged image (``mlflow.log_image`` with a key), which the UI's chart
view shows side by side across runs.
"""
from __future__ import annotations

import contextlib
import logging
import os
import re
import signal
import socket
import tempfile
import warnings
from pathlib import Path
from typing import Any, Iterator

log = logging.getLogger(__name__)

#: the artifact folder of the fitted model; ``detector`` and ``feature`` are the stems of its files
MODEL_DIR = "model"


def csv_text(header, rows) -> str:
    """A CSV table: the ``header`` names, then one line per row; floats with 4 decimals,
    None as an empty cell, anything else as ``str``. The paper protocols' result tables."""
    lines = [",".join(header)]
    for r in rows:
        lines.append(",".join("" if x is None else (f"{x:.4f}" if isinstance(x, float) else str(x)) for x in r))
    return "\n".join(lines) + "\n"


#: what an MLflow param name may hold
_PARAM_NAME = re.compile(r"^[\w\-. :/]+$")


def flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dicts and lists as ``a.b.c`` keys. A dict with a key MLflow cannot take in
    a param name (a regular expression of ``dataset.label_map``) stays one value."""
    out: dict[str, Any] = {}
    if isinstance(d, dict) and not all(_PARAM_NAME.match(str(k)) for k in d):
        out[prefix[:-1]] = d
    elif isinstance(d, dict):
        for k, v in d.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif isinstance(d, (list, tuple)) and any(isinstance(v, (dict, list, tuple)) for v in d):
        for i, v in enumerate(d):
            out.update(flatten(v, f"{prefix}{i}."))
    else:
        out[prefix[:-1]] = d
    return out


def _mlflow():
    import mlflow

    # quiet the store's start-up chatter (table creation, migrations, new experiment)
    for name in ("mlflow", "alembic"):
        logging.getLogger(name).setLevel(logging.WARNING)
    return mlflow


@contextlib.contextmanager
def store_lock(uri: str | None) -> Iterator[None]:
    """Hold an exclusive lock beside a sqlite store (``<db>.lock``) while it is opened:
    MLflow creates a new store's schema on first use, and two processes creating it at
    once fail (``duplicate column name``), losing their runs. Other stores: no lock."""
    if not uri or not uri.startswith("sqlite:///"):
        yield
        return
    import fcntl

    db = Path(uri[len("sqlite:///"):])
    db.parent.mkdir(parents=True, exist_ok=True)
    with open(db.with_name(db.name + ".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


class Interrupted(KeyboardInterrupt):
    """The KeyboardInterrupt a signal other than Ctrl-C raises (``raise_interrupt``:
    SIGTERM): ``signum`` names it. A plain KeyboardInterrupt is a SIGINT."""

    def __init__(self, signum: int):
        self.signum = signal.Signals(signum)
        super().__init__(self.signum.name)


#: the signal ``raise_interrupt`` last turned into an ``Interrupted`` (None: none yet)
_received: signal.Signals | None = None


def raise_interrupt(signum, frame) -> None:
    """A signal handler (SIGTERM; SIGINT in the command line's runs): the signal as an
    ``Interrupted``, so that what is running unwinds as from Ctrl-C and its run ends
    KILLED. The signal is remembered (``received``): code that turns the interrupt into
    another exception (a C extension interrupted while it imports) still ends KILLED."""
    global _received
    _received = signal.Signals(signum)
    raise Interrupted(signum)


def received() -> signal.Signals | None:
    """The signal ``raise_interrupt`` has raised since ``clear_received``, if any."""
    return _received


def clear_received() -> None:
    global _received
    _received = None


def signal_of(exc: BaseException) -> signal.Signals:
    """The signal that raised the KeyboardInterrupt ``exc``."""
    return getattr(exc, "signum", None) or signal.SIGINT


def one_line(exc: BaseException) -> str:
    """``exc`` as one line: its type and message, whitespace folded, at most 1000 characters."""
    text = " ".join(str(exc).split())
    return (f"{type(exc).__name__}: {text}" if text else type(exc).__name__)[:1000]


# -- the process that owns a run, and runs whose process died ------------------------------
PID_TAG, HOST_TAG, START_TAG = "framework.pid", "framework.host", "framework.process_start"


def _process_start(pid: int) -> str | None:
    """When process ``pid`` started, ``<boot id>/<clock ticks after boot>`` (Linux /proc),
    which tells a reused PID from the original; None where the process is gone or a
    zombie, or there is no /proc."""
    try:
        boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return None if fields[0] in ("Z", "X") else f"{boot}/{fields[19]}"


def process_tags() -> dict[str, str]:
    """The tags that name this process as a run's owner."""
    return {PID_TAG: str(os.getpid()), HOST_TAG: socket.gethostname(), START_TAG: _process_start(os.getpid()) or ""}


def process_alive(pid: int, start: str | None) -> bool:
    """Whether process ``pid`` of this host still runs and is the one that started at
    ``start`` (``_process_start``; without it, or without /proc, any process ``pid``)."""
    if start and Path("/proc/self/stat").exists():
        return _process_start(pid) == start
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def stale_reason(run) -> str | None:
    """Why RUNNING ``run`` is stale: its process, on this host, is gone. None for a run
    that is not RUNNING, whose process lives, that has no process tags, or that runs on
    another host (no heartbeat is kept, so such a run is never judged from here)."""
    tags = run.data.tags
    pid, host = tags.get(PID_TAG), tags.get(HOST_TAG)
    if run.info.status != "RUNNING" or not (pid or "").isdigit() or host != socket.gethostname():
        return None
    if process_alive(int(pid), tags.get(START_TAG)):
        return None
    return f"process {pid} on {host} ended without closing the run"


def running_runs(client) -> list:
    """Every RUNNING run of the store of MlflowClient ``client``, of any experiment."""
    from mlflow.entities import ViewType

    ids = [e.experiment_id for e in client.search_experiments(view_type=ViewType.ALL)]
    runs, token = [], None
    while ids:
        page = client.search_runs(ids, "attributes.status = 'RUNNING'", run_view_type=ViewType.ALL,
                                  max_results=1000, page_token=token)
        runs += list(page)
        token = page.token
        if not token:
            break
    return runs


def end_run(client, run_id: str, status: str, reason: str | None = None) -> None:
    """End run ``run_id`` with ``status``; a ``reason`` goes to its ``error`` tag and its
    description (``mlflow.note.content``, what the MLflow UI shows)."""
    try:
        if reason:
            client.set_tag(run_id, "error", reason)
            client.set_tag(run_id, "mlflow.note.content", reason)
    finally:
        client.set_terminated(run_id, status=status)


def close_stale_runs(client) -> list[tuple[Any, str]]:
    """Mark every stale run (``stale_reason``) of ``client``'s store FAILED with its
    reason; returns (run, reason) of each."""
    out = []
    for run in running_runs(client):
        reason = stale_reason(run)
        if reason:
            end_run(client, run.info.run_id, "FAILED", reason)
            out.append((run, reason))
    return out


def open_store(uri: str | None, experiment: str):
    """(mlflow, the experiment ``experiment``) on the store ``uri`` (else
    ``MLFLOW_TRACKING_URI``, else MLflow's default), opened under ``store_lock``."""
    mlflow = _mlflow()
    uri = uri or os.environ.get("MLFLOW_TRACKING_URI")
    if uri:
        mlflow.set_tracking_uri(uri)
    with store_lock(mlflow.get_tracking_uri()):
        exp = mlflow.set_experiment(experiment)
        try:
            set_runs_view(mlflow.tracking.MlflowClient(), exp)
        except Exception as exc:  # a store that refuses experiment tags: the run goes on without the view
            log.warning("could not set the experiment's runs view: %s", one_line(exc))
    return mlflow, exp


# -- run names -------------------------------------------------------------------------
#: the longest run name (the tag ``overrides`` holds the whole command line)
NAME_LIMIT = 80
#: overrides that change where or how fast a run goes, not its results: left out of names
_NOT_IN_NAME = ("tracking", "cache", "workers", "hydra")


def name_run(base: str | None, overrides=(), job: int | None = None, limit: int = NAME_LIMIT) -> str | None:
    """A run's name: ``base`` (what the protocol ran, e.g. ``peg-franka-pybullet-tpem``),
    then in brackets the command-line ``overrides`` that tell it apart
    (``peg-franka-pybullet-tpem [detector.k=3,experiment=smoke]``). Left out: a group
    choice the base already says (``task=peg``, ``experiment=door_paper`` of a
    ``door_paper`` run) and settings that do not change results (tracking, cache,
    workers). A sweep's ``job`` with nothing else to tell it apart is ``[job N]``.
    Longer than ``limit`` characters: cut, ending in an ellipsis. The one naming
    function of plain runs and a sweep's child runs."""
    words = set((base or "").split("-"))
    shown = []
    for o in overrides:
        key, _, value = str(o).lstrip("+~").partition("=")
        if key.split(".")[0].split("@")[0] in _NOT_IN_NAME:
            continue
        if "." not in key and value in words:
            continue
        shown.append(str(o))
    if not shown and job is not None:
        shown = [f"job {job}"]
    if not shown:
        return base
    if not base:
        name = ",".join(shown)
        return name if len(name) <= limit else name[:limit - 1] + "\u2026"
    name = f"{base} [{','.join(shown)}]"
    return name if len(name) <= limit else name[:limit - 2] + "\u2026]"


def launch_tags(overrides, experiment: str | None) -> dict[str, str]:
    """The tags that say how a run was launched: ``experiment`` (the preset, ``none``
    without one) and ``overrides`` (the command line's, space-separated, ``none``)."""
    return {"experiment": experiment or "none", "overrides": " ".join(map(str, overrides))[:8000] or "none"}


def hydra_launch() -> tuple[list[str], str | None]:
    """(the command line's overrides, the ``experiment`` preset chosen) of the running
    Hydra job; ([], None) outside Hydra."""
    try:
        from hydra.core.hydra_config import HydraConfig

        hc = HydraConfig.get()
    except (ImportError, ValueError):
        return [], None
    return list(hc.overrides.task), hc.runtime.choices.get("experiment")


# -- the MLflow UI's runs view of the experiment -----------------------------------------
#: the share key of the saved view (``?viewStateShareKey=framework``), its tag and name
VIEW_KEY = "framework"
VIEW_TAG = "mlflow.sharedViewState." + VIEW_KEY
VIEW_NAME = "framework: key metrics"
#: the experiment tag that MLflow 3.0-3.17 read to open the runs table instead of the GenAI pages
KIND_TAG, KIND = "mlflow.experimentKind", "custom_model_development"
#: the protocols' key metrics: train_test's rates and median latency, identify's accuracy
KEY_METRICS = ("missed_failures", "false_alarms", "latency_median", "accuracy")
#: the columns every view starts with: the key metrics, the plugins, the preset and overrides
VIEW_COLUMNS = (
    *(f"metrics.`{m}`" for m in KEY_METRICS),
    *(f"tags.`{t}`" for t in ("plugin.task", "plugin.robot", "plugin.backend", "plugin.detector",
                              "experiment", "overrides")),
)
#: at most this many columns (the view grows by the hyper-parameters of each run's detector)
VIEW_MAX_COLUMNS = 40


def view_url(experiment_id: str, host: str = "http://127.0.0.1:5000") -> str:
    """The MLflow UI's page of the runs table of ``experiment_id`` in the saved view:
    ``workflowType=machine_learning`` opens the runs table instead of the GenAI pages
    (MLflow 3.18 takes the page kind from the browser, not from the experiment), the
    share key selects the view's columns."""
    return f"{host}/#/experiments/{experiment_id}/runs?workflowType=machine_learning&viewStateShareKey={VIEW_KEY}"


def _view_state(tags: dict) -> dict:
    """The state of the saved view in the experiment ``tags``: selected columns, sort,
    chart cards and sections of the UI; {} where there is none or it cannot be read
    (e.g. compressed by the UI)."""
    import json

    try:
        state = json.loads(json.loads(tags[VIEW_TAG])["state"])
    except (KeyError, ValueError, TypeError):
        return {}
    return state if isinstance(state, dict) else {}


#: the UI's ids of the runs table's first columns (run name, created, duration)
RUN_NAME_COLUMN = "attributes.`Run Name`"
_FIRST_COLUMNS = (RUN_NAME_COLUMN, "runDateAndNestInfo", "duration")


def _column_order(columns) -> list[str]:
    """The runs table's column order: name, created, duration, then ``columns`` grouped
    as metrics, plugin tags, params, other tags (each group in the given order)."""
    def rank(c: str) -> int:
        return 0 if c.startswith("metrics.") else 1 if c.startswith("tags.`plugin.") else \
            2 if c.startswith("params.") else 3
    return [*_FIRST_COLUMNS, *sorted(columns, key=rank)]


def _card(kind: str, key: str, section: str) -> dict:
    """A chart card of the UI's chart view: a bar chart of metric ``key`` or an image
    grid of logged-image ``key`` (``kind`` BAR or IMAGE) in ``section``; an image grid
    without each run's params under its name (they filled the card)."""
    base = {"type": kind, "uuid": f"framework.{kind.lower()}.{key}", "metricSectionId": section,
            "isGenerated": True, "deleted": False, "runsCountToCompare": 10, "displayName": key}
    if kind == "BAR":
        return {**base, "metricKey": key}
    return {**base, "imageKeys": [key], "step": 0, "showRunParams": False}


def set_runs_view(client, experiment, params=(), images=()) -> None:
    """Make ``experiment``'s runs useful in the MLflow UI: the tag ``mlflow.
    experimentKind`` (machine learning, not GenAI: read by MLflow 3.0-3.17) and a saved
    view (tag ``mlflow.sharedViewState.framework``, in the UI's Views menu; ``view_url``
    opens it) whose runs table shows the key metrics, the plugin and launch tags and the
    detector ``params`` (names such as ``detector.k``), newest runs first, and whose
    chart view has bar charts of the key metrics and one image grid per logged-image
    key of ``images`` (``figures/hose``: that figure of every run side by side). The
    view only grows: columns and charts already there (also ones a user saved) stay,
    at most VIEW_MAX_COLUMNS columns; nothing is written when nothing changes."""
    import json
    import time

    tags = dict(experiment.tags or {})
    if KIND_TAG not in tags:
        client.set_experiment_tag(experiment.experiment_id, KIND_TAG, KIND)
    state = _view_state(tags)
    columns = [c for c in state.get("selectedColumns", []) if isinstance(c, str)]
    charts = [c for c in state.get("compareRunCharts", []) if isinstance(c, dict)]
    sections = [x for x in state.get("compareRunSections", []) if isinstance(x, dict)]
    new_columns = [c for c in (*VIEW_COLUMNS, *(f"params.`{p}`" for p in params)) if c not in columns]
    have = {c.get("uuid") for c in charts}
    wanted = [("BAR", m, "Model metrics") for m in KEY_METRICS]
    wanted += [("IMAGE", k, k.rsplit("/", 1)[0] if "/" in k else "figures") for k in images]
    new_charts = [(kind, key, sec) for kind, key, sec in wanted if f"framework.{kind.lower()}.{key}" not in have]
    if VIEW_TAG in tags and not new_columns and not new_charts:
        return
    names = {x.get("name"): x.get("uuid") for x in sections}
    for _, _, sec in new_charts:
        if sec not in names:
            names[sec] = f"framework.section.{sec}"
            sections.append({"uuid": names[sec], "name": sec, "display": True, "isReordered": False})
    charts += [_card(kind, key, names[sec]) for kind, key, sec in new_charts]
    columns = (columns + new_columns)[:VIEW_MAX_COLUMNS]
    state.update(selectedColumns=columns, columnOrder=_column_order(columns), compareRunCharts=charts,
                 compareRunSections=sections)
    state.setdefault("columnWidths", {RUN_NAME_COLUMN: 420})  # the whole name: the overrides are at its end
    state.setdefault("orderByKey", "attributes.start_time")
    state.setdefault("orderByAsc", False)
    now = int(time.time() * 1000)
    try:
        created = int(json.loads(tags[VIEW_TAG])["createdAt"])
    except (KeyError, ValueError, TypeError):
        created = now
    client.set_experiment_tag(experiment.experiment_id, VIEW_TAG, json.dumps(
        {"name": VIEW_NAME, "createdAt": created, "updatedAt": now, "state": json.dumps(state)}))


@contextlib.contextmanager
def tracked_run(config: dict, uri: str | None = None, experiment: str = "framework",
                run_name: str | None = None, tags: dict | None = None, enabled: bool = True,
                sweep: "Sweep | None" = None, overrides=None) -> Iterator["Tracker"]:
    """One MLflow run; with ``sweep`` (a Hydra multirun) a child run of the sweep's parent.
    It is named ``name_run(run_name, overrides)`` (``overrides``: the command line's,
    default the sweep job's) and tagged with the overrides (``launch_tags``; the caller's
    ``tags`` win). Opening the store first marks its stale runs FAILED
    (``close_stale_runs``); a finished run adds its detector's hyper-parameters to the
    experiment's runs view (``set_runs_view``)."""
    if not enabled:
        yield Tracker(None)
        return
    mlflow, exp = open_store(uri, experiment)
    client = mlflow.tracking.MlflowClient()
    try:
        stale = close_stale_runs(client)
    except Exception as exc:  # a store that cannot search: the run goes on without the check
        log.warning("could not check the store for stale runs: %s", one_line(exc))
        stale = []
    for run, reason in stale:
        warnings.warn(f"run {run.info.run_id} was left RUNNING ({reason}): marked FAILED", stacklevel=3)
    if overrides is None:
        overrides = sweep.override_list if sweep is not None else []
    tags = {**process_tags(), **launch_tags(overrides, None), **dict(tags or {})}
    if sweep is not None:
        tags["mlflow.parentRunId"] = sweep.parent_run(mlflow, exp.experiment_id, run_name)
    name = name_run(run_name, overrides, job=sweep.job if sweep is not None else None)
    run = mlflow.start_run(run_name=name, tags=tags)
    previous = signal.getsignal(signal.SIGTERM)
    with contextlib.suppress(ValueError):  # not in the main thread
        signal.signal(signal.SIGTERM, raise_interrupt)
    tracker = Tracker(mlflow)

    def end(status: str, reason: str | None) -> None:
        try:
            if reason:
                mlflow.set_tags({"error": reason, "mlflow.note.content": reason})
        finally:
            mlflow.end_run(status=status)
        if sweep is not None:
            sweep.close_parent(mlflow, status)

    try:
        tracker.log_config(config)
        yield tracker
    except KeyboardInterrupt as exc:
        end("KILLED", f"interrupted by {signal_of(exc).name}")
        raise
    except BaseException as exc:
        if received() is not None and not isinstance(exc, SystemExit):  # an interrupt turned into another error
            end("KILLED", f"interrupted by {received().name}")
        else:
            end("FAILED", one_line(exc))
        raise
    else:
        _update_view(client, exp.experiment_id, run.info.run_id, tracker.image_keys)
        end("FINISHED", None)
    finally:
        with contextlib.suppress(ValueError):
            signal.signal(signal.SIGTERM, previous)
        tracker.run_id = run.info.run_id


def _update_view(client, experiment_id: str, run_id: str, images=()) -> None:
    """Add the hyper-parameters run ``run_id`` logged for its detector (``detector.*``
    params) and its logged-image keys ``images`` to the experiment's runs view; a store
    that refuses: a warning."""
    try:
        params = sorted(k for k in client.get_run(run_id).data.params
                        if k.startswith("detector.") and k != "detector._target_")
        set_runs_view(client, client.get_experiment(experiment_id), params, images)
    except Exception as exc:
        log.warning("could not update the experiment's runs view: %s", one_line(exc))


#: the tag that names a sweep's parent run by the sweep's output folder
SWEEP_TAG = "framework.sweep_dir"
#: the file in a sweep's output folder that holds its parent run's id
PARENT_MARKER = "mlflow_parent_run"
#: the folder in a sweep's output folder where each failed job leaves a file (``<job>.json``)
FAILED_DIR = "failed_jobs"


@contextlib.contextmanager
def folder_lock(folder: Path, name: str = ".lock") -> Iterator[None]:
    """An exclusive lock (``flock``) on ``folder/name``, for the processes of one machine
    (the jobs of a parallel sweep) that read and write the same sweep state."""
    import fcntl

    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / name, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


class Sweep:
    """A Hydra multirun: its jobs become child runs of one parent run. The parent is made
    once per sweep — by the launching process before any job starts (the Hydra callback
    ``framework.callbacks.SweepRuns``), else by the first job, under a lock in the sweep's
    output folder — and found by every job in any process, with any launcher: through the
    id kept in the sweep's output folder, else by the tag ``framework.sweep_dir`` in the
    store (a job on another machine that does not share the folder). The parent is never
    left RUNNING: it is closed after each child, FAILED once any child failed or a job
    failed before its run (``job_failed``, which names the failed jobs); the launching
    process settles it once all jobs are done (``settle``)."""

    def __init__(self, sweep_dir: str, job: int, overrides: str = "", override_list=None):
        self.dir = Path(sweep_dir)
        self.job = job
        self.overrides = overrides  # Hydra's override_dirname: the job's overrides, one string
        self.override_list = list(override_list) if override_list is not None else \
            [o for o in overrides.split(",") if o]
        self.parent_id: str | None = None

    @property
    def tag(self) -> str:
        return str(self.dir.resolve())

    def parent_run(self, mlflow, experiment_id: str, name: str | None) -> str:
        marker = self.dir / PARENT_MARKER
        if self.parent_id:
            return self.parent_id
        if marker.exists():
            self.parent_id = marker.read_text().strip()
            return self.parent_id
        client = mlflow.tracking.MlflowClient()
        found = client.search_runs([experiment_id], filter_string=f"tags.`{SWEEP_TAG}` = '{self.tag}'",
                                   max_results=1, order_by=["attributes.start_time ASC"])
        if found:
            self.parent_id = found[0].info.run_id
            return self.parent_id
        with folder_lock(self.dir, ".parent.lock"):  # jobs of one machine at once: one parent
            if marker.exists():
                self.parent_id = marker.read_text().strip()
                return self.parent_id
            run = client.create_run(experiment_id, run_name=f"sweep {name or ''} {self.dir.name}".strip(),
                                    tags={"sweep_dir": str(self.dir), SWEEP_TAG: self.tag, **process_tags()})
            self.parent_id = run.info.run_id
            tmp = marker.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(self.parent_id)
            os.replace(tmp, marker)
        return self.parent_id

    def close_parent(self, mlflow, status: str) -> None:
        client = mlflow.tracking.MlflowClient()
        with folder_lock(self.dir, ".parent.lock"):  # another job's FAILED is never overwritten
            current = client.get_run(self.parent_id).info.status
            if current == "FAILED" and status == "FINISHED":
                status = "FAILED"
            client.set_terminated(self.parent_id, status=status)

    def job_failed(self, reason: str, uri: str | None = None, experiment: str = "framework",
                   name: str | None = None, label: str | None = None, mistake: bool = True) -> None:
        """Name this job, failed for ``reason`` (before or within its child run), in the
        parent run: tags ``failed_jobs`` (job numbers) and ``error`` and the description
        list each failed job with its ``label`` (default: its overrides) and reason; the
        parent ends FAILED. The job is also recorded in the sweep's folder
        (``record_failure``)."""
        line = self.record_failure(reason, label, mistake)
        mlflow, exp = open_store(uri, experiment)
        parent = self.parent_run(mlflow, exp.experiment_id, name)
        client = mlflow.tracking.MlflowClient()
        with folder_lock(self.dir, ".parent.lock"):  # two jobs failing at once: both named
            tags = client.get_run(parent).data.tags
            jobs = [j for j in tags.get("failed_jobs", "").split(",") if j] + [str(self.job)]
            text = "; ".join(x for x in (tags.get("error"), line) if x)[:8000]
            client.set_tag(parent, "failed_jobs", ",".join(jobs))
            end_run(client, parent, "FAILED", text)


    def record_failure(self, reason: str, label: str | None = None, mistake: bool = True) -> str:
        """Leave ``failed_jobs/<job>.json`` in the sweep's folder, from which the launching
        process learns of a job that failed in another process (its exit status); returns
        the job's one line."""
        import json

        line = f"job {self.job} ({label or self.overrides or 'no overrides'}): {reason}"
        with contextlib.suppress(OSError):  # a folder this machine cannot write: the store still says it
            folder = self.dir / FAILED_DIR
            folder.mkdir(parents=True, exist_ok=True)
            tmp = folder / f".{self.job}.{os.getpid()}.tmp"
            tmp.write_text(json.dumps({"job": self.job, "line": line, "mistake": mistake}))
            os.replace(tmp, folder / f"{self.job}.json")
        return line


def failed_jobs(sweep_dir) -> list[dict]:
    """The failed jobs a sweep's folder records (``Sweep.job_failed``), by job number."""
    import json

    out = []
    for f in sorted(Path(sweep_dir, FAILED_DIR).glob("*.json")):
        with contextlib.suppress(OSError, ValueError):
            out.append(json.loads(f.read_text()))
    return sorted(out, key=lambda d: d.get("job", 0))


def settle_parent(client, parent_id: str, sweep_dir) -> str:
    """The final status of a sweep's parent run once every job is done: FAILED where a
    child run failed or a job failed before its run (``failed_jobs``), KILLED where one
    was interrupted, else FINISHED; the failed jobs the sweep's folder records are named in
    its tags. Returns the status."""
    parent = client.get_run(parent_id)
    children = client.search_runs([parent.info.experiment_id],
                                  filter_string=f"tags.mlflow.parentRunId = '{parent_id}'", max_results=10000)
    failed = failed_jobs(sweep_dir)
    statuses = {c.info.status for c in children}
    named = [j for j in parent.data.tags.get("failed_jobs", "").split(",") if j]
    if failed or named or "FAILED" in statuses:
        status = "FAILED"
    elif "KILLED" in statuses:
        status = "KILLED"
    else:
        status = "FINISHED"
    jobs = sorted({*named, *(str(d["job"]) for d in failed)}, key=int)
    if jobs and jobs != named:
        client.set_tag(parent_id, "failed_jobs", ",".join(jobs))
        text = "; ".join(d["line"] for d in failed)[:8000]
        if text:
            client.set_tag(parent_id, "error", text)
            client.set_tag(parent_id, "mlflow.note.content", text)
    client.set_terminated(parent_id, status=status)
    return status


def hydra_sweep() -> Sweep | None:
    """The running Hydra multirun job, if any."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        hc = HydraConfig.get()
    except (ImportError, ValueError):
        return None
    if hc.mode != RunMode.MULTIRUN:
        return None
    return Sweep(hc.sweep.dir, int(hc.job.num), hc.job.override_dirname, list(hc.overrides.task))


def image_key(name: str) -> str:
    """The logged-image key of figure artifact ``name``: without its suffix, characters
    MLflow refuses in a key as ``_`` (``figures/hose.png`` -> ``figures/hose``)."""
    stem = str(Path(name).with_suffix(""))
    return re.sub(r"[^a-zA-Z0-9_\-./ ]", "_", stem)


class Tracker:
    def __init__(self, mlflow):
        self.mlflow = mlflow
        self.run_id = mlflow.active_run().info.run_id if mlflow else None
        self.image_keys: list[str] = []  # the logged-image keys of the figures, in order

    @property
    def enabled(self) -> bool:
        return self.mlflow is not None

    def log_config(self, config: dict, file: bool = True) -> None:
        """``config`` flattened as params (``a.b.c``); with ``file`` also as ``config.yaml``."""
        if not self.enabled:
            return
        import yaml

        from framework.params import show

        params = {k: ("None" if v is None else show(v))[:6000] for k, v in flatten(config).items()}
        self.mlflow.log_params(params)
        if file:
            self.mlflow.log_text(yaml.safe_dump(config, sort_keys=False), "config.yaml")

    def log_metrics(self, metrics: dict[str, float], step: int | None = None) -> None:
        if self.enabled:
            clean = {k: float(v) for k, v in metrics.items() if v is not None and v == v}
            self.mlflow.log_metrics(clean, step=step)

    def log_figure(self, fig, name: str) -> None:
        """Matplotlib figure ``fig`` as the PNG artifact ``name`` (``figures/hose.png``)
        and as the logged image of key ``name`` without its suffix (``figures/hose``,
        step 0), which the MLflow UI's chart view shows beside the same key of every
        other run (an "Image grid" per key). One rendering serves both."""
        if not self.enabled:
            return
        from PIL import Image

        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / Path(name).name
            fig.savefig(path)
            folder = str(Path(name).parent)
            self.mlflow.log_artifact(str(path), artifact_path=None if folder == "." else folder)
            with Image.open(path) as image:
                image.load()
                self.mlflow.log_image(image, key=image_key(name), step=0, synchronous=True)
        if image_key(name) not in self.image_keys:
            self.image_keys.append(image_key(name))

    def log_text(self, text: str, name: str) -> None:
        if self.enabled:
            self.mlflow.log_text(text, name)

    def log_table(self, header, rows, name: str) -> None:
        """A CSV table (``csv_text``) as the artifact ``name`` (e.g. results/table1.csv)."""
        self.log_text(csv_text(header, rows), name)

    def log_model(self, detector, feature=None) -> None:
        """The fitted detector (and the fitted feature that feeds it) under model/:
        ``detector.skops`` and its header ``detector.json`` (framework.models), the same
        for ``feature``."""
        if not self.enabled:
            return
        from framework import models

        with tempfile.TemporaryDirectory() as tmp:
            for obj, kind in ((detector, "detector"), (feature, "feature")):
                if obj is not None:
                    models.save(obj, kind, tmp, kind)
            self.mlflow.log_artifacts(tmp, artifact_path=MODEL_DIR)


def _load_artifact(run_id: str, kind: str, uri: str | None, trust: bool = False):
    """The fitted ``kind`` logged by run ``run_id`` (framework.models.load: refused,
    one line, unless it is a skops model of the installed plugin's version holding only
    allowed types; ``trust`` loads other types and older runs' pickles)."""
    from framework import models

    mlflow = _mlflow()
    if uri:
        mlflow.set_tracking_uri(uri)
    client = mlflow.tracking.MlflowClient()
    names = {Path(f.path).name for f in client.list_artifacts(run_id, MODEL_DIR)}
    wanted = [kind + s for s in (models.MODEL_SUFFIX, models.HEADER_SUFFIX, models.PICKLE_SUFFIX)]
    with tempfile.TemporaryDirectory() as tmp:
        for name in wanted:
            if name in names:
                got = mlflow.artifacts.download_artifacts(run_id=run_id, artifact_path=f"{MODEL_DIR}/{name}",
                                                          dst_path=str(Path(tmp) / name.replace(".", "_")))
                os.replace(got, Path(tmp) / name)
        return models.load(tmp, kind, kind, trust=trust, where=f"run {run_id} {MODEL_DIR}")


def load_detector(run_id: str, uri: str | None = None, trust: bool = False):
    """The fitted detector logged by run ``run_id``; ``trust=True`` also loads types
    outside the allowed ones and the pickles of older runs (which can execute code)."""
    return _load_artifact(run_id, "detector", uri, trust)


def load_model(run_id: str, uri: str | None = None, trust: bool = False):
    """(feature, detector) as fitted and logged by run ``run_id``; ``trust`` as in load_detector."""
    return _load_artifact(run_id, "feature", uri, trust), _load_artifact(run_id, "detector", uri, trust)
