"""``python -m framework.replay run_id=<id> trial=<path> [speed=realtime|max|<factor>]
[tracking_uri=<uri>] [start=<s>] [stop=<s>] [target=tcp://<host>:<port>] [dataset.<key>=<value> ...] [--trust]``

Replays a recorded trial into the detector fitted by an MLflow run, sample by sample,
as the robot's monitor would see it: each alarm is printed with its time stamp, and at
the end the per-sample processing time of ``Monitor.update`` and the number of alarms.

The trial is a saved Trial (``.npz``) or a recorded file or folder, read with the
dataset settings of the run (its logged ``config.yaml``), changed by ``dataset.<key>``
arguments; ``file#k`` picks the k-th trial of a multi-trial file (UCI blocks), and
``start``/``stop`` cut a time window (s from the first sample). The run's fitted
feature is computed over the whole trial first (features are per-sample maps or
resamplings of the signals), then the samples stream through the monitor; the alarms
are exactly those of batch evaluation.

``target=tcp://<host>:<port>`` sends the feature's rows to a monitor service
(``python -m framework.serve``) serving the same run instead of the in-process monitor,
through ``framework.client.MonitorClient`` (``server_key``/``client_key`` for CURVE);
the alarms are the same, and the time printed per sample is from send to reply.

The fitted model is loaded without executing code (framework.models): a model holding
types other than the installed plugins', numpy's, scipy's, scikit-learn's, hmmlearn's
and plain Python ones, or saved by another version of its plugin, is refused, and so
is the pickle an older run stored (``model/detector.pkl``). ``--trust`` loads such a
run's types and pickles, which can execute any code: only for a store you trust.
"""
from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from framework.errors import ConfigError, FrameworkError, help_requested, one_line_errors
from framework.trial import Trial

USAGE = ("python -m framework.replay run_id=<id> trial=<path> [speed=realtime|max|<factor>] "
         "[tracking_uri=<uri>] [start=<s>] [stop=<s>] [target=tcp://<host>:<port> [server_key=<file> "
         "client_key=<file>]] [dataset.<key>=<value> ...] [--trust]")
KEYS = ("run_id", "trial", "speed", "tracking_uri", "start", "stop", "target", "server_key", "client_key")


@dataclass
class ReplayResult:
    """What one replay saw: feature time stamps ``t`` (s), the monitor's output per
    sample ``alarms`` (N,) bool, the times alarms began ``onsets`` (s) and the
    processing time of every ``update`` call ``update_s`` (N,) in seconds."""

    t: np.ndarray
    alarms: np.ndarray
    onsets: list[float]
    update_s: np.ndarray

    def timing(self) -> dict[str, float]:
        us = self.update_s * 1e6
        return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "max_us": float(np.max(us))}


def parse_args(argv: list[str], keys: tuple[str, ...] = KEYS, usage: str = USAGE,
               required: tuple[str, ...] = ("run_id", "trial")) -> tuple[dict[str, str], dict[str, Any]]:
    """``key=value`` arguments (and the flag ``--trust``, ``opts['trust']``) -> (options,
    dataset overrides); ``keys`` are the allowed option names, ``required`` those that
    must be given (framework.view parses its own options with this too)."""
    import yaml

    opts: dict[str, str] = {}
    dataset: dict[str, Any] = {}
    for arg in argv:
        if arg == "--trust":
            opts["trust"] = "true"
            continue
        key, eq, value = arg.partition("=")
        if not eq or not key:
            raise ConfigError(f"argument {arg!r} is not key=value; usage: {usage}")
        if key.startswith("dataset."):
            try:
                dataset[key[len("dataset."):]] = yaml.safe_load(value) if value != "" else None
            except yaml.YAMLError as exc:
                raise ConfigError(f"{key}={value!r} is not a YAML value ({str(exc).splitlines()[0]})") from None
        elif key in keys:
            opts[key] = value
        else:
            raise ConfigError(f"unknown argument {key!r}; allowed: {', '.join(keys)}, dataset.<key>, --trust")
    for needed in required:
        if not opts.get(needed):
            raise ConfigError(f"{needed}=... is required; usage: {usage}")
    return opts, dataset


def parse_speed(value: str | None) -> float:
    """``max`` -> inf, ``realtime`` -> 1, a positive number -> that many times real time."""
    if value in (None, "", "max"):
        return math.inf
    if value == "realtime":
        return 1.0
    try:
        f = float(value)
    except ValueError:
        f = -1.0
    if not (f > 0 and math.isfinite(f)):
        raise ConfigError(f"speed={value!r} is invalid; allowed: realtime, max, or a factor > 0 (2 = twice real time)")
    return f


def _split_trial_arg(trial: str) -> tuple[Path, int | None]:
    p = Path(trial)
    if not p.exists() and "#" in trial:
        head, _, k = trial.rpartition("#")
        if k.isdigit():
            return Path(head), int(k)
    return p, None


def _quiet_mlflow() -> None:
    # the per-download progress bars of mlflow would bury the alarm lines
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")


def run_config(run_id: str, uri: str | None) -> dict:
    """The resolved config logged by the run (``config.yaml``), {} when it has none."""
    _quiet_mlflow()
    import mlflow
    import yaml

    if uri:
        mlflow.set_tracking_uri(uri)
    try:
        path = mlflow.artifacts.download_artifacts(run_id=run_id, artifact_path="config.yaml")
    except Exception:  # an older run without the artifact still replays .npz trials
        return {}
    with open(path) as fh:
        return yaml.safe_load(fh) or {}


#: the dataset plugin that reads a recorded log when the run had no dataset (a simulated run)
DEFAULT_DATASET = "recorded"


def build_dataset(node: dict | None, overrides: dict[str, Any]):
    """The run's dataset plugin (found in the registry by its ``_target_``) with
    ``overrides``; the ``recorded`` plugin when the run had none (a simulated run
    replaying a recorded log)."""
    from framework.experiment import construct, plugin_name

    node = dict(node or {})
    name = plugin_name("dataset", node) if node.get("_target_") else DEFAULT_DATASET
    node.pop("_target_", None)
    ds = construct("dataset", name, {**node, **overrides}, validate=False)  # its path is checked on reading
    if not hasattr(ds, "read"):
        raise ConfigError(f"dataset {name!r} cannot read single trials; give a saved trial .npz")
    return ds


def load_trial(trial: str, dataset_node: dict | None, overrides: dict[str, Any]) -> Trial:
    p, k = _split_trial_arg(trial)
    if not p.exists():
        raise ConfigError(f"trial {trial} does not exist")
    if p.is_file() and p.suffix == ".npz" and not overrides:
        return Trial.load(p)
    trials = build_dataset(dataset_node, overrides).read(p)
    if k is None:
        if len(trials) > 1:
            raise ConfigError(f"{p} holds {len(trials)} trials; pick one with trial={p}#<k>, k in 0..{len(trials) - 1}")
        return trials[0]
    names = [str(tr.meta.get("name", "")) for tr in trials]
    wanted = f"{p.name}#{k}"
    if wanted not in names:
        raise ConfigError(f"{p} has no readable trial #{k}; it has {', '.join(n.rsplit('#', 1)[-1] for n in names)}")
    return trials[names.index(wanted)]


def crop(trial: Trial, start: float | None, stop: float | None) -> Trial:
    """The samples with start <= t < stop (s from the first sample), time from 0 again."""
    if start is None and stop is None:
        return trial
    rel = trial.t - trial.t[0]
    keep = (rel >= (start or 0.0)) & (rel < (math.inf if stop is None else stop))
    if keep.sum() < 2:
        raise ConfigError(f"window start={start} stop={stop} holds fewer than 2 samples of a {rel[-1]:.6g} s trial")
    t = trial.t[keep]
    onset = trial.onset - (t[0] - trial.t[0]) if trial.onset is not None else None
    return Trial(t - t[0], {k: v[keep] for k, v in trial.signals.items()}, trial.label,
                 onset if onset is None or onset >= 0 else None, trial.meta)


def watch_scores(monitor) -> list:
    """Make ``monitor`` keep the scores its last ``update`` computed in the returned
    one-element list (None where it computed none, e.g. a SampleClassifier's monitor),
    so an alarm's channels over threshold are read without scoring the sample again
    (which would advance a monitor with running state: a trial classifier, ratio_threshold)."""
    holder: list = [None]
    score = monitor.score_sample

    def kept(t, x):
        s = score(t, x)
        holder[0] = s
        return s

    monitor.score_sample = kept
    return holder


def replay(feature, detector, trial: Trial, speed: float = math.inf,
           emit: Callable[[str], None] = print, client=None) -> ReplayResult:
    """Stream ``trial`` through ``detector.monitor()``, or through the monitor service
    with ``client`` (a framework.client.MonitorClient with an open stream of the run:
    ``update_s`` is then the time from send to reply); ``speed`` inf runs as fast as
    possible, 1 at the pace of the time stamps."""
    x = feature.transform(trial)
    names = detector.channel_names()
    mon = detector.monitor() if client is None else client
    scores = watch_scores(mon) if client is None else None
    n = len(x)
    alarms = np.zeros(n, dtype=bool)
    update_s = np.empty(n)
    onsets: list[float] = []
    values = np.asarray(x.values, float)
    wall0, t0 = time.perf_counter(), float(x.t[0]) if n else 0.0
    clock = time.perf_counter
    phases = list(x.meta.get("phases") or [])  # the program announces its phases as it enters them
    for i in range(n):
        t = float(x.t[i])
        if speed != math.inf:
            delay = wall0 + (t - t0) / speed - clock()
            if delay > 0:
                time.sleep(delay)
        while phases and float(phases[0][1]) <= t:
            name, start = phases.pop(0)
            mon.enter_phase(name, float(start))
        row = values[i]
        a = clock()
        if scores is not None:
            scores[0] = None
        fired = mon.update(t, row)
        update_s[i] = clock() - a
        alarms[i] = fired
        if fired and (i == 0 or not alarms[i - 1]):
            onsets.append(t)
            if client is not None:
                over = list(client.over)
            else:
                s = np.asarray([] if scores[0] is None else scores[0], float)
                over = [names[c] if c < len(names) else str(c) for c in np.flatnonzero(s > detector.threshold)]
            emit(f"ALARM  t={t:.6f} s  (over threshold: {', '.join(over) or '-'})")
    return ReplayResult(np.asarray(x.t, float), alarms, onsets, update_s)


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if help_requested(argv, __doc__):
        return
    with one_line_errors():
        opts, overrides = parse_args(argv)
        speed = parse_speed(opts.get("speed"))
        start = _seconds(opts.get("start"), "start")
        stop = _seconds(opts.get("stop"), "stop")
        p, _ = _split_trial_arg(opts["trial"])
        if not p.exists():
            raise ConfigError(f"trial {opts['trial']} does not exist")
        uri = opts.get("tracking_uri") or os.environ.get("MLFLOW_TRACKING_URI")
        feature, detector = _load_model(opts["run_id"], uri, trust=opts.get("trust") == "true")
        cfg = run_config(opts["run_id"], uri)
        trial = crop(load_trial(opts["trial"], cfg.get("dataset"), overrides), start, stop)
        rate = trial.meta.get("rate") or (1.0 / float(np.median(np.diff(trial.t))) if len(trial) > 1 else float("nan"))
        print(f"replay   run {opts['run_id']}: feature {feature.plugin_name or type(feature).__name__}, "
              f"detector {detector.plugin_name or type(detector).__name__}")
        print(f"trial    {opts['trial']}: label {trial.label}, {len(trial)} samples, {trial.duration:.3f} s at {rate:.4g} Hz; "
              f"speed {'max' if speed == math.inf else f'{speed:g}x real time'}")
        client = _client(opts) if opts.get("target") else None
        try:
            if client is not None:
                info = client.open(run_id=opts["run_id"], robot="replay")
                print(f"target   {opts['target']}: stream {info['stream']} of run {info['run_id']} "
                      f"(detector {info['detector']})")
            result = replay(feature, detector, trial, speed, client=client)
            if client is not None:
                summary = client.close()
                print(f"service  stream {summary['stream']}: {summary['samples']} samples, "
                      f"{summary['alarm_samples']} in alarm, results written by the service")
        finally:
            if client is not None:
                client.disconnect()
    n = len(result.t)
    first = f" (first at t={result.onsets[0]:.6f} s)" if result.onsets else ""
    print(f"alarms   {len(result.onsets)}{first}; samples in alarm {int(result.alarms.sum())} of {n}")
    if n:
        tm = result.timing()
        how = f"send to reply over {opts['target']}" if opts.get("target") else "Monitor.update"
        print(f"time     per sample ({how}): median {tm['median_us']:.1f} us, p99 {tm['p99_us']:.1f} us, "
              f"max {tm['max_us']:.1f} us")


def _client(opts: dict[str, str]):
    """A MonitorClient of the service at ``target`` (CURVE with server_key and client_key)."""
    from framework.client import MonitorClient

    target = opts["target"]
    if not target.startswith(("tcp://", "ipc://", "inproc://")):
        raise ConfigError(f"target={target!r} is not a service address; allowed: tcp://<host>:<port>, ipc://<path>")
    return MonitorClient(target, server_key=opts.get("server_key") or None, client_key=opts.get("client_key") or None)


def _seconds(value: str | None, what: str) -> float | None:
    if value in (None, ""):
        return None
    try:
        v = float(value)
    except ValueError:
        v = -1.0
    if not (v >= 0 and math.isfinite(v)):
        raise ConfigError(f"{what}={value!r} is invalid; allowed: seconds >= 0 from the trial's first sample")
    return v


def _load_model(run_id: str, uri: str | None, trust: bool = False):
    _quiet_mlflow()
    from framework.tracking import load_model

    try:
        return load_model(run_id, uri, trust=trust)
    except FrameworkError:  # a refused or damaged model: its own line
        raise
    except FileNotFoundError as exc:
        raise ConfigError(f"run {run_id!r} has no fitted model artifacts ({exc})") from None
    except Exception as exc:  # mlflow reports unknown runs and stores with its own exception types
        import mlflow

        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise ConfigError(f"cannot load run {run_id!r} from {uri or mlflow.get_tracking_uri()}: {first}") from None


if __name__ == "__main__":
    main()
