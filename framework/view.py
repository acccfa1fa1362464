"""``python -m framework.view run_id=<id> trial=<i | split/outcome/i | path> [out=<file>]
[points=<n>] [log=true|false] [tracking_uri=<uri>] [dataset.<key>=<value> ...] [--trust]``

Shows one trial as the monitor fitted by an MLflow run judged it: the robot's motion in
3D (the end effector's path from ``pose_B_E`` and, where the trial has ``q`` and the run
simulated a robot, the links' origins from the robot's chain model), the trial's signals,
the detector's hose (TPEM's mean ± k·σ per channel with the trial's value), its scores
against the threshold and the alarms, on one time axis with the anomaly's onset.

The file is a self-contained HTML page (``out=<name>.html``, the default
``view_<run>_<trial>.html``): data and drawing code inline, no network when it is opened;
drag the 3D view to turn it, scroll to zoom, move the time slider or the mouse over a
plot. ``out=<name>.rrd`` writes a rerun recording instead (``pip install
'framework[viewer]'``; open it with ``rerun <name>.rrd``). The file is also logged as
an artifact ``views/<file>`` of the given run, beside its figures (``log=false``: not).

``trial`` picks the trial:

- ``<i>``: the i-th test trial of the run (row i of its ``results/trials.csv``, in the
  order judged): simulated again from its seed (or taken from the trial cache), or read
  again from the run's dataset by its name;
- ``<split>/<outcome>/<i>``: the i-th trial of that split (``train``, ``test``) and
  outcome (a task outcome, or ``success``/``failure`` over the run's counts) of a
  simulated run, as its protocol drew it;
- a path: a saved Trial (``.npz``) or a recorded file or folder, read as
  ``framework.replay`` reads it (``file#k``, ``dataset.<key>`` overrides).

The fitted model is loaded without executing code, as by replay (``--trust`` as there).
"""
from __future__ import annotations

import html
import json
import math
import os
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from framework import replay
from framework.errors import ConfigError, help_requested, one_line_errors
from framework.interfaces import FeatureSeq
from framework.trial import Trial, is_success

USAGE = ("python -m framework.view run_id=<id> trial=<i | split/outcome/i | path> [out=<file.html|file.rrd>] "
         "[points=<n>] [log=true|false] [tracking_uri=<uri>] [dataset.<key>=<value> ...] [--trust]")
KEYS = ("run_id", "trial", "out", "points", "log", "tracking_uri")
FORMAT = "framework.view/1"
#: the most samples drawn per series by default (longer series are thinned: every n-th sample, scores by maximum)
POINTS = 4000
#: the most time steps of the links' positions kept for the 3D view
FRAMES = 400

_SPEC = re.compile(r"^(train|test)/([A-Za-z0-9_\-]+)/(\d+)$")


# -- units of the signals (docs/architecture.md: signal names carry their frame, SI units) --
def signal_units(name: str, width: int) -> list[str]:
    """The unit of each column of signal ``name`` ('' where it has none)."""
    if name in ("q",):
        return ["rad"] * width
    if name in ("dq",):
        return ["rad/s"] * width
    if name.startswith("tau"):
        return ["N·m"] * width
    if name.startswith("pose_"):
        return (["m"] * 3 + ["1"] * 4)[:width] + [""] * max(0, width - 7)
    if name.startswith(("wrench_", "ft_")):
        return (["N"] * 3 + ["N·m"] * 3)[:width] + [""] * max(0, width - 6)
    if name.startswith("tactile_"):
        return ["Pa"] * width
    if name.startswith(("push_", "force_")):
        return ["N"] * width
    return [""] * width


def _num(a) -> list:
    """A JSON list of 6 significant digits; NaN and inf become null."""
    return [float(f"{v:.6g}") if math.isfinite(v) else None for v in np.asarray(a, float).ravel().tolist()]


def _stride(n: int, points: int) -> int:
    return max(1, math.ceil(n / points))


def _thin_max(a: np.ndarray, step: int) -> np.ndarray:
    """(N, c) -> the maximum over each window of ``step`` samples (peaks stay visible)."""
    if step == 1:
        return a
    n = len(a)
    pad = (-n) % step
    padded = np.concatenate([a, np.full((pad, a.shape[1]), -np.inf)]) if pad else a
    return padded.reshape(-1, step, a.shape[1]).max(axis=1)


def _intervals(t: np.ndarray, on: np.ndarray) -> list[list[float]]:
    """[start, end] (s) of each run of True in ``on``."""
    out, start = [], None
    for i, v in enumerate(on):
        if v and start is None:
            start = i
        if not v and start is not None:
            out.append([float(t[start]), float(t[i - 1])])
            start = None
    if start is not None:
        out.append([float(t[start]), float(t[-1])])
    return out


# -- the robot's links -----------------------------------------------------------------------
def link_frames(robot) -> list[str]:
    """The links the arm's joints move, from the base out, then the end-effector frame:
    the child link of each of ``robot.arm_joints`` in its URDF."""
    import xml.etree.ElementTree as ET

    root = ET.parse(robot.urdf_path()).getroot()
    child = {j.get("name"): j.find("child").get("link") for j in root.findall("joint")}
    return [child[n] for n in robot.arm_joints if n in child] + [robot.ee_frame]


def link_positions(robot, q: np.ndarray) -> tuple[list[str], np.ndarray]:
    """(frame names, (N, frames, 3) positions in the base frame B) of ``link_frames``
    along joint angles ``q`` (N, dof), by the robot's chain model (framework.control.chain)."""
    from framework.control.chain import ChainModel

    chain = ChainModel(robot.urdf_path(), robot.arm_joints, frames=robot.frames, ee_frame=robot.ee_frame)
    names = link_frames(robot)
    pos = np.array([[chain.fk(qi, f)[:3] for f in names] for qi in q])
    return names, pos


def _robot_of(cfg: dict):
    """The robot plugin the run simulated (None for a run on recorded data)."""
    from framework.experiment import construct, plugin_name

    node = dict(cfg.get("robot") or {})
    if not node.get("_target_") or cfg.get("dataset"):
        return None
    name = plugin_name("robot", node)
    node.pop("_target_")
    return construct("robot", name, node, validate=False)


# -- which trial ------------------------------------------------------------------------------
def test_rows(run_id: str, uri: str | None) -> list[dict]:
    """The rows of the run's ``results/trials.csv`` (one per judged test trial)."""
    import csv

    import mlflow

    replay.run_config(run_id, uri)  # sets the tracking URI
    try:
        path = mlflow.artifacts.download_artifacts(run_id=run_id, artifact_path="results/trials.csv")
    except Exception:
        raise ConfigError(f"run {run_id} has no results/trials.csv to index; give trial=<file> or "
                          "trial=<split>/<outcome>/<i>") from None
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def simulate(cfg: dict, outcome: str, seed: int, split: str) -> Trial:
    """The trial the run's task, robot and backend give for (outcome, seed) of ``split``,
    from the trial cache or simulated again (the cache key is the run's resolved config)."""
    from omegaconf import OmegaConf

    from framework.cache import TrialSpec
    from framework.experiment import Context

    cfg = dict(cfg)
    logged = (cfg.get("cache") or {}).get("dir")
    here = os.environ.get("FRAMEWORK_CACHE", ".framework_cache")
    cfg["cache"] = {"dir": logged if logged and Path(logged).is_dir() else here, "enabled": True}
    cfg["workers"] = 1
    ctx = Context(OmegaConf.create(cfg))
    task, robot, backend = (ctx.build(k) for k in ("task", "robot", "backend"))
    test_robot = ((cfg.get("protocol") or {}).get("test_robot") if split == "test" else None)
    if test_robot:
        robot = ctx.build("robot", **dict(test_robot))
    return ctx.simulate(task, robot, backend, [TrialSpec(outcome, int(seed), split)], desc=f"{split} trial")[0]


def resolve_trial(arg: str, run_id: str, uri: str | None, cfg: dict, overrides: dict) -> tuple[Trial, str]:
    """(the trial ``arg`` names, a short tag for file names); module docstring."""
    simulated = bool(cfg.get("task")) and not cfg.get("dataset")
    if arg.isdigit():
        i = int(arg)
        rows = test_rows(run_id, uri)
        if i >= len(rows):
            raise ConfigError(f"trial={i} is out of range: run {run_id} judged {len(rows)} test trials "
                              f"(allowed: 0..{len(rows) - 1})")
        row = rows[i]
        if simulated:
            if not str(row.get("seed", "")).lstrip("-").isdigit() or not row.get("label"):
                raise ConfigError(f"row {i} of run {run_id}'s results/trials.csv names no label and seed")
            return simulate(cfg, row["label"], int(row["seed"]), "test"), f"test{i}"
        name = row.get("name")
        root = (cfg.get("dataset") or {}).get("path")
        if not name:
            raise ConfigError(f"test trial {i} of run {run_id} has no name in its results/trials.csv (the dataset "
                              "names none, or the run is older than trial names): give trial=<file>")
        if not root:
            raise ConfigError(f"run {run_id}'s dataset has no path to read trial {name!r} from: give trial=<file>")
        return replay.load_trial(str(Path(root) / name), cfg.get("dataset"), overrides), f"test{i}"
    m = _SPEC.match(arg)
    if m and not Path(arg).exists():
        if not simulated:
            raise ConfigError(f"trial={arg}: split/outcome/index applies to a simulated run; run {run_id} read "
                              "a dataset: give trial=<i> or trial=<file>")
        return _drawn(cfg, run_id, *m.groups()), arg.replace("/", "-")
    return replay.load_trial(arg, cfg.get("dataset"), overrides), Path(arg.split("#")[0]).stem


def _drawn(cfg: dict, run_id: str, split: str, outcome: str, index: str) -> Trial:
    """The trial number ``index`` of ``outcome`` among the run's ``split`` trials."""
    from framework.experiment import construct, plugin_name, trial_specs

    counts = ((cfg.get("protocol") or {}).get(split))
    if not isinstance(counts, dict):
        raise ConfigError(f"run {run_id} logged no protocol.{split} counts; give trial=<i> or trial=<file>")
    node = dict(cfg["task"])
    task = construct("task", plugin_name("task", node), {k: v for k, v in node.items() if k != "_target_"},
                     validate=False)
    specs = trial_specs(task, counts, split, int(cfg.get("seed", 0)))
    if outcome in ("success", "failure") and outcome not in task.outcomes:
        chosen = [s for s in specs if is_success(s.outcome) == (outcome == "success")]
    else:
        task.check_outcome(outcome)
        chosen = [s for s in specs if s.outcome == outcome]
    i = int(index)
    if i >= len(chosen):
        raise ConfigError(f"trial={split}/{outcome}/{i} is out of range: run {run_id} drew {len(chosen)} {outcome} "
                          f"trial(s) for {split}" + (f" (allowed: 0..{len(chosen) - 1})" if chosen else ""))
    s = chosen[i]
    return simulate(cfg, s.outcome, s.seed, split)


# -- what is shown ----------------------------------------------------------------------------
def view_data(trial: Trial, feature, detector, robot=None, points: int = POINTS, title: str = "",
              ref: dict | None = None) -> dict:
    """Everything the page (or the recording) shows, JSON-safe: the trial's signals and
    motion, the detector's hose, scores and alarms, thinned to at most ``points``
    samples per series (every n-th sample; scores by their maximum over the n)."""
    x = feature.transform(trial)
    timed = isinstance(x, FeatureSeq)
    n = len(trial.t)
    step = _stride(n, points)
    ts = np.asarray(trial.t, float)
    data: dict[str, Any] = {
        "format": FORMAT, "title": title, **(ref or {}),
        "trial": {"label": trial.label, "success": is_success(trial.label), "onset": trial.onset,
                  "seed": trial.meta.get("seed"), "name": trial.meta.get("name"), "samples": n,
                  "duration_s": float(trial.duration), "rate_hz": trial.meta.get("rate")},
        "phases": [[str(p[0]), float(p[1])] for p in (trial.meta.get("phases") or [])],
        "times": {"signals": _num(ts[::step])},
        "thinned": {"signals": step},
        "signals": [],
        "detector": {"name": detector.plugin_name or type(detector).__name__,
                     "params": _params(detector), "threshold": float(detector.threshold),
                     "persistence": int(detector.persistence)},
        "feature": {"name": feature.plugin_name or type(feature).__name__, "columns": list(x.columns)},
    }
    for name, v in trial.signals.items():
        v = np.asarray(v, float).reshape(n, -1)
        cols = [f"{name}[{j}]" for j in range(v.shape[1])]
        data["signals"].append({"name": name, "columns": cols, "units": signal_units(name, v.shape[1]),
                                "values": [_num(v[::step, j]) for j in range(v.shape[1])]})
    if "pose_B_E" in trial.signals:
        data["motion"] = {"frame": "B", "ee": np.round(np.asarray(trial["pose_B_E"], float)[::step, :3], 6).tolist()}
        if robot is not None and "q" in trial.signals and trial["q"].shape[1] == len(robot.arm_joints):
            fstep = _stride(n, FRAMES)
            names, pos = link_positions(robot, np.asarray(trial["q"], float)[::fstep])
            data["motion"]["links"] = {"names": names, "t": _num(ts[::fstep]), "positions": np.round(pos, 6).tolist()}
    channels = list(detector.channel_names())
    if timed:
        scores = np.asarray(detector.score(x), float)
        channels += [f"score[{c}]" for c in range(len(channels), scores.shape[-1])]
        alarms = np.asarray(detector.alarm(x), bool)
        tx = np.asarray(x.t, float)
        fst = _stride(len(tx), points)
        data["times"]["feature"] = _num(tx[::fst])
        data["thinned"]["feature"] = fst
        thin = _thin_max(np.where(np.isfinite(scores), scores, np.inf), fst)
        data["scores"] = {"channels": channels, "values": [_num(thin[:, c]) for c in range(thin.shape[1])]}
        data["alarms"] = _intervals(tx, alarms)
        data["first_alarm"] = float(tx[np.argmax(alarms)]) if alarms.any() else None
        if hasattr(detector, "hose_along") and hasattr(detector, "scalar_columns_"):
            mu, sig = detector.hose_along(x)
            k = float(getattr(detector, "k", detector.threshold))
            cols = list(detector.scalar_columns_)
            data["hose"] = {"k": k, "channels": [{
                "name": channels[c], "mean": _num(mu[::fst, c]), "lower": _num((mu - k * sig)[::fst, c]),
                "upper": _num((mu + k * sig)[::fst, c]), "value": _num(np.asarray(x.values, float)[::fst, col])}
                for c, col in enumerate(cols)]}
    else:  # one vector per trial (the door detectors): its verdict, no time axis
        alarmed = bool(np.asarray(detector.alarm(x), bool).any())
        data["scores"] = None
        data["alarms"], data["first_alarm"] = [], None
        data["judged_failed_per_trial"] = alarmed
    data["judged_failed"] = bool(data["alarms"]) or bool(data.get("judged_failed_per_trial"))
    return data


def _params(detector) -> dict:
    """The detector's hyper-parameters, JSON-safe."""
    try:
        params = detector.get_params()
    except Exception:
        return {}
    return json.loads(json.dumps(params, default=str))


# -- the HTML page ------------------------------------------------------------------------------
def write_html(data: dict, path: Path) -> Path:
    """A page holding ``data`` (JSON in ``<script id="view-data">``) and its drawing code."""
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    page = _PAGE.replace("%TITLE%", html.escape(data.get("title") or "trial")).replace("%DATA%", payload)
    page = page.replace("%SCRIPT%", _SCRIPT)
    path.write_text(page, encoding="utf-8")
    return path


def read_html(path: str | os.PathLike) -> dict:
    """The data embedded in a page written by ``write_html``."""
    text = Path(path).read_text(encoding="utf-8")
    m = re.search(r'<script type="application/json" id="view-data">(.*?)</script>', text, re.S)
    if not m:
        raise ValueError(f"{path}: no view data")
    return json.loads(m.group(1))  # "<\\/" in its strings is JSON's escaped "/"


# -- the rerun recording ------------------------------------------------------------------------
def write_rrd(data: dict, path: Path) -> Path:
    """A rerun recording of ``data``: timeline ``time`` (s in the trial), entities
    ``signals/<signal>/<j>``, ``hose/<channel>/{mean,lower,upper,value}``,
    ``scores/<channel>``, ``threshold``, ``alarm`` (1 while raised), ``world/ee_path`` (the
    whole path), ``world/ee`` (the end effector at each time) and ``world/links``."""
    try:
        import rerun as rr
    except ImportError:
        raise ConfigError("out=*.rrd needs rerun-sdk: pip install 'framework[viewer]' "
                          "(or write out=<file>.html)") from None
    rec = rr.RecordingStream("framework-view")
    rec.save(str(path))

    def series(entity: str, t, values) -> None:
        v = np.array([np.nan if x is None else x for x in values], float)
        rec.send_columns(entity, indexes=[rr.TimeColumn("time", duration=np.asarray(t, float))],
                         columns=rr.Scalars.columns(scalars=v))

    ts = data["times"]["signals"]
    for sig in data["signals"]:
        for j, col in enumerate(sig["values"]):
            series(f"signals/{sig['name']}/{j}", ts, col)
    tx = data["times"].get("feature")
    if tx is not None:
        for c, name in enumerate(data["scores"]["channels"]):
            series(f"scores/{_entity(name)}", tx, data["scores"]["values"][c])
        series("threshold", tx, [data["detector"]["threshold"]] * len(tx))
        on = np.zeros(len(tx))
        for a, b in data["alarms"]:
            on[(np.asarray(tx) >= a) & (np.asarray(tx) <= b)] = 1.0
        series("alarm", tx, on.tolist())
        for ch in (data.get("hose") or {}).get("channels", []):
            for part in ("mean", "lower", "upper", "value"):
                series(f"hose/{_entity(ch['name'])}/{part}", tx, ch[part])
    motion = data.get("motion")
    if motion:
        ee = np.asarray(motion["ee"], float)
        rec.log("world/ee_path", rr.LineStrips3D([ee]), static=True)
        rec.send_columns("world/ee", indexes=[rr.TimeColumn("time", duration=np.asarray(ts, float))],
                         columns=rr.Points3D.columns(positions=ee))
        links = motion.get("links")
        if links:
            for t, frame in zip(links["t"], links["positions"]):
                rec.set_time("time", duration=t)
                rec.log("world/links", rr.LineStrips3D([[[0.0, 0.0, 0.0], *frame]]))
    rec.flush()
    rec.disconnect()
    return path


def _entity(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_\-]+", "_", name).strip("_") or "channel"


# -- the command --------------------------------------------------------------------------------
def _points(value: str | None) -> int:
    if value in (None, ""):
        return POINTS
    if not value.isdigit() or int(value) < 10:
        raise ConfigError(f"points={value!r} is invalid; allowed: an integer >= 10 (samples drawn per series)")
    return int(value)


def _log(value: str | None) -> bool:
    if value in (None, "", "true", "True", "1", "yes"):
        return True
    if value in ("false", "False", "0", "no"):
        return False
    raise ConfigError(f"log={value!r} is invalid; allowed: true, false")


def _out(value: str | None, run_id: str, tag: str) -> Path:
    if not value:
        return Path(f"view_{run_id[:8]}_{tag}.html")
    p = Path(value)
    if p.suffix not in (".html", ".rrd"):
        raise ConfigError(f"out={value!r} is invalid; allowed: a file name ending in .html or .rrd")
    return p


def make_view(opts: dict, overrides: dict) -> tuple[Path, dict]:
    """Load the run's model, pick the trial, write the file; returns (its path, its data)."""
    run_id = opts["run_id"]
    points, log = _points(opts.get("points")), _log(opts.get("log"))
    if opts.get("out"):
        _out(opts["out"], run_id, "")
    uri = opts.get("tracking_uri") or os.environ.get("MLFLOW_TRACKING_URI")
    feature, detector = replay._load_model(run_id, uri, trust=opts.get("trust") == "true")
    cfg = replay.run_config(run_id, uri)
    trial, tag = resolve_trial(opts["trial"], run_id, uri, cfg, overrides)
    robot = _robot_of(cfg)
    det = detector.plugin_name or type(detector).__name__
    title = f"{trial.label} trial ({opts['trial']}) judged by {det} of run {run_id[:8]}"
    data = view_data(trial, feature, detector, robot, points, title,
                     ref={"run_id": run_id, "trial_ref": opts["trial"]})
    out = _out(opts.get("out"), run_id, tag)
    out.parent.mkdir(parents=True, exist_ok=True)
    (write_rrd if out.suffix == ".rrd" else write_html)(data, out)
    if log:
        import mlflow

        client = mlflow.tracking.MlflowClient(tracking_uri=uri) if uri else mlflow.tracking.MlflowClient()
        client.log_artifact(run_id, str(out), artifact_path="views")
    return out, data


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if help_requested(argv, __doc__):
        return
    with one_line_errors():
        opts, overrides = replay.parse_args(argv, KEYS, USAGE)
        out, data = make_view(opts, overrides)
    tr = data["trial"]
    verdict = "judged failed" if data["judged_failed"] else "judged successful"
    first = f", first alarm at t={data['first_alarm']:.3f} s" if data.get("first_alarm") is not None else ""
    onset = f", onset at t={tr['onset']:.3f} s" if tr.get("onset") is not None else ""
    print(f"trial    {opts['trial']}: {tr['label']}, {tr['samples']} samples, {tr['duration_s']:.3f} s{onset}; "
          f"{verdict}{first}")
    print(f"wrote    {out} ({out.stat().st_size / 1e6:.2f} MB)" + ("; logged to run "
          f"{opts['run_id']} as views/{out.name}" if _log(opts.get("log")) else ""))
    print(f"open     {'rerun ' + str(out) if out.suffix == '.rrd' else 'it in a browser (no network needed)'}")


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>%TITLE%</title>
<style>
body{font:13px system-ui,sans-serif;margin:0;color:#222;background:#fafafa}
header{padding:8px 14px;background:#fff;border-bottom:1px solid #ddd}
h1{font-size:16px;margin:0 0 4px}
#facts span{margin-right:14px}
#bar{position:sticky;top:0;z-index:2;background:#fff;padding:6px 14px;border-bottom:1px solid #ddd;display:flex;gap:10px;align-items:center}
#bar input[type=range]{flex:1}
main{display:flex;gap:10px;padding:10px;align-items:flex-start}
#left{position:sticky;top:48px;flex:none;width:422px}
#plots{flex:1;min-width:0}
canvas{background:#fff;border:1px solid #ddd;display:block}
.panel{margin-bottom:6px}
.ttl{font-weight:600;margin:4px 0 2px}
.note{color:#666;font-size:12px}
.bad{color:#b00020}.ok{color:#087f23}
</style></head><body>
<header><h1 id="title"></h1><div id="facts"></div><div class="note" id="notes"></div></header>
<div id="bar"><button id="play">play</button><input id="time" type="range" min="0" max="1000" value="0"><span id="now"></span></div>
<main><div id="left"><div class="ttl">end-effector path in the base frame B (drag: turn, wheel: zoom)</div>
<canvas id="world" width="420" height="420"></canvas><div class="note" id="wnote"></div></div>
<div id="plots"></div></main>
<script type="application/json" id="view-data">%DATA%</script>
<script>%SCRIPT%</script>
</body></html>
"""

_SCRIPT = r"""
"use strict";
const D = JSON.parse(document.getElementById("view-data").textContent);  // "<\/" in strings is JSON's "/"
const $ = id => document.getElementById(id);
const COL = ["#1f77b4","#ff7f0e","#2ca02c","#9467bd","#8c564b","#e377c2","#17becf","#bcbd22","#7f7f7f","#d62728"];
const T = D.trial;
$("title").textContent = D.title;
const facts = [["label", T.label], ["verdict", D.judged_failed ? "judged failed" : "judged successful"],
  ["samples", T.samples], ["duration", T.duration_s.toFixed(3) + " s"],
  ["onset", T.onset == null ? "none" : T.onset.toFixed(3) + " s"],
  ["first alarm", D.first_alarm == null ? "none" : D.first_alarm.toFixed(3) + " s"],
  ["detector", D.detector.name + " " + Object.entries(D.detector.params).map(([k, v]) => k + "=" + v).join(" ")],
  ["feature", D.feature.name], ["seed", T.seed], ["name", T.name]];
$("facts").innerHTML = facts.filter(f => f[1] != null).map(([k, v]) => "<span><b>" + k + "</b> " +
  String(v).replace(/&/g, "&amp;").replace(/</g, "&lt;") + "</span>").join("");
const wrong = D.judged_failed === T.success;
$("facts").querySelectorAll("span")[1].className = wrong ? "bad" : "ok";
const ts = D.times.signals, tf = D.times.feature || [];
const t0 = Math.min(ts[0], tf.length ? tf[0] : Infinity), t1 = Math.max(ts[ts.length - 1], tf.length ? tf[tf.length - 1] : -Infinity);
let now = t0;
const notes = [];
if (D.thinned.signals > 1) notes.push("signals drawn at every " + D.thinned.signals + "th sample");
if ((D.thinned.feature || 1) > 1) notes.push("features every " + D.thinned.feature + "th sample, scores as the maximum over each " + D.thinned.feature);
notes.push("red shading: alarm raised; dashed red: anomaly onset; dashed orange: first alarm; grey: phase starts");
$("notes").textContent = notes.join("; ");

function nearest(arr, t) { let lo = 0, hi = arr.length - 1; while (hi - lo > 1) { const m = (lo + hi) >> 1; if (arr[m] < t) lo = m; else hi = m; } return Math.abs(arr[lo] - t) <= Math.abs(arr[hi] - t) ? lo : hi; }
function fmt(v) { if (v == null) return "-"; const a = Math.abs(v); return (a !== 0 && (a < 1e-3 || a >= 1e5)) ? v.toExponential(3) : v.toPrecision(4); }

const panels = [];
function addPanel(title, unit, t, lines, opts) {
  opts = opts || {};
  const div = document.createElement("div"); div.className = "panel";
  div.innerHTML = "<div class='ttl'></div>"; div.firstChild.textContent = title + (unit ? "  [" + unit + "]" : "");
  const c = document.createElement("canvas"); c.height = opts.height || 150; div.appendChild(c); $("plots").appendChild(div);
  let lo = Infinity, hi = -Infinity;
  for (const l of lines) for (const v of l.y) if (v != null) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (opts.hline != null) { lo = Math.min(lo, opts.hline); hi = Math.max(hi, opts.hline); }
  if (opts.band) for (const b of opts.band) for (const v of b) if (v != null) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (!isFinite(lo)) { lo = 0; hi = 1; }
  if (hi - lo < 1e-12) { lo -= 0.5; hi += 0.5; }
  const pad = 0.05 * (hi - lo); lo -= pad; hi += pad;
  const p = {c, t, lines, lo, hi, opts};
  panels.push(p);
  c.addEventListener("mousemove", e => { const r = c.getBoundingClientRect(); setTime(xInv(p, e.clientX - r.left)); });
}
const L = 62, R = 8, TOP = 6, B = 20;
function xOf(p, t) { return L + (t - t0) / (t1 - t0 || 1) * (p.c.width - L - R); }
function xInv(p, x) { return t0 + (x - L) / (p.c.width - L - R) * (t1 - t0); }
function yOf(p, v) { return TOP + (p.hi - v) / (p.hi - p.lo) * (p.c.height - TOP - B); }
function drawPanel(p) {
  const c = p.c, g = c.getContext("2d"), w = c.width, h = c.height;
  g.clearRect(0, 0, w, h); g.font = "11px sans-serif";
  g.fillStyle = "rgba(214,39,40,0.12)";
  for (const [a, b] of D.alarms) g.fillRect(xOf(p, a), TOP, Math.max(1, xOf(p, b) - xOf(p, a)), h - TOP - B);
  g.strokeStyle = "#ddd"; g.fillStyle = "#555"; g.lineWidth = 1;
  for (let i = 0; i <= 4; i++) { const v = p.lo + (p.hi - p.lo) * i / 4, y = yOf(p, v); g.beginPath(); g.moveTo(L, y); g.lineTo(w - R, y); g.stroke(); g.fillText(fmt(v), 2, y + 4); }
  for (let i = 0; i <= 8; i++) { const t = t0 + (t1 - t0) * i / 8, x = xOf(p, t); g.fillText(t.toFixed(2) + (i === 8 ? " s" : ""), x - 12, h - 5); }
  g.strokeStyle = "#aaa"; g.setLineDash([2, 3]);
  for (const [name, s] of D.phases) { const x = xOf(p, s); g.beginPath(); g.moveTo(x, TOP); g.lineTo(x, h - B); g.stroke(); g.fillText(name, x + 2, TOP + 10); }
  g.setLineDash([]);
  g.save(); g.beginPath(); g.rect(L, TOP, w - L - R, h - TOP - B); g.clip();
  if (p.opts.band) { const [lw, up] = p.opts.band; g.fillStyle = "rgba(120,120,120,0.25)"; g.beginPath();
    let started = false; for (let i = 0; i < p.t.length; i++) { if (up[i] == null) continue; const x = xOf(p, p.t[i]), y = yOf(p, up[i]); if (!started) { g.moveTo(x, y); started = true; } else g.lineTo(x, y); }
    for (let i = p.t.length - 1; i >= 0; i--) { if (lw[i] == null) continue; g.lineTo(xOf(p, p.t[i]), yOf(p, lw[i])); } g.closePath(); g.fill(); }
  if (p.opts.hline != null) { g.strokeStyle = "#d62728"; g.setLineDash([6, 3]); const y = yOf(p, p.opts.hline); g.beginPath(); g.moveTo(L, y); g.lineTo(w - R, y); g.stroke(); g.setLineDash([]); }
  for (const l of p.lines) { g.strokeStyle = l.color; g.lineWidth = l.width || 1.2; g.beginPath(); let pen = false;
    for (let i = 0; i < p.t.length; i++) { const v = l.y[i]; if (v == null) { pen = false; continue; } const x = xOf(p, p.t[i]), y = yOf(p, Math.max(p.lo, Math.min(p.hi, v))); if (pen) g.lineTo(x, y); else { g.moveTo(x, y); pen = true; } } g.stroke(); }
  g.lineWidth = 1.2; g.setLineDash([5, 3]);
  if (T.onset != null) { g.strokeStyle = "#d62728"; const x = xOf(p, T.onset); g.beginPath(); g.moveTo(x, TOP); g.lineTo(x, h - B); g.stroke(); }
  if (D.first_alarm != null) { g.strokeStyle = "#ff7f0e"; const x = xOf(p, D.first_alarm); g.beginPath(); g.moveTo(x, TOP); g.lineTo(x, h - B); g.stroke(); }
  g.setLineDash([]); g.restore();
  const x = xOf(p, now); g.strokeStyle = "#000"; g.beginPath(); g.moveTo(x, TOP); g.lineTo(x, h - B); g.stroke();
  const i = nearest(p.t, now); let lx = L + 6;
  g.fillStyle = "rgba(255,255,255,0.85)"; g.fillRect(L + 2, TOP + 12, w - L - R - 4, 14);
  for (const l of p.lines) { const s = l.name + " " + fmt(l.y[i]); g.fillStyle = l.color; g.fillText(s, lx, TOP + 23); lx += g.measureText(s).width + 12; }
  if (p.opts.band) { const s = p.opts.bandName + " " + fmt(p.opts.band[0][i]) + ".." + fmt(p.opts.band[1][i]); g.fillStyle = "#666"; g.fillText(s, lx, TOP + 23); }
}

if (D.hose) for (const ch of D.hose.channels)
  addPanel("hose: " + ch.name + " (trial's feature value in the mean ± " + D.hose.k + "σ band)", "", tf,
    [{name: "mean", y: ch.mean, color: "#555", width: 0.8}, {name: "trial", y: ch.value, color: T.success ? "#2ca02c" : "#d62728"}],
    {band: [ch.lower, ch.upper], bandName: "mean ± " + D.hose.k + "σ"});
if (D.scores && D.scores.values) addPanel("scores of " + D.detector.name + " per channel (alarm: above the threshold " + fmt(D.detector.threshold) +
  " on " + D.detector.persistence + " consecutive samples)", "", tf,
  D.scores.channels.map((n, c) => ({name: n, y: D.scores.values[c], color: COL[c % COL.length]})), {hline: D.detector.threshold, height: 190});
for (const s of D.signals) {
  const units = [...new Set(s.units.filter(u => u))];
  addPanel("signal " + s.name, units.join(", "), ts, s.values.map((y, j) => ({name: s.columns[j] + (s.units[j] ? " " + s.units[j] : ""), y, color: COL[j % COL.length]})));
}
if (!D.scores) $("notes").textContent += "; the feature gives one vector per trial: a verdict, no scores over time";

// the 3D view: orthographic, turned by yaw and pitch about the path's centre
const W = $("world"), M = D.motion;
let yaw = -0.7, pitch = 0.45, zoom = 1, drag = null;
let centre = [0, 0, 0], span = 1;
if (M) {
  const all = M.ee.concat(M.links ? M.links.positions.flat().concat([[0, 0, 0]]) : []);
  const lo = [0, 1, 2].map(k => Math.min(...all.map(p => p[k]))), hi = [0, 1, 2].map(k => Math.max(...all.map(p => p[k])));
  centre = lo.map((v, k) => (v + hi[k]) / 2); span = Math.max(1e-6, ...hi.map((v, k) => v - lo[k]));
  $("wnote").textContent = "path of " + M.ee.length + " samples; blue: before the cursor, grey: after" + (M.links ? "; black: links " + M.links.names.join(", ") : "") + "; axes 5 cm: x red, y green, z blue";
} else { $("wnote").textContent = "no pose_B_E signal: no motion to show"; }
function proj(p) {
  const x = p[0] - centre[0], y = p[1] - centre[1], z = p[2] - centre[2];
  const cx = Math.cos(yaw) * x - Math.sin(yaw) * y, cy = Math.sin(yaw) * x + Math.cos(yaw) * y;
  const u = cx, v = Math.cos(pitch) * z - Math.sin(pitch) * cy;
  const s = zoom * 0.8 * W.width / span;
  return [W.width / 2 + s * u, W.height / 2 - s * v];
}
function drawWorld() {
  const g = W.getContext("2d"); g.clearRect(0, 0, W.width, W.height);
  if (!M) return;
  const o = [0, 0, 0]; const axes = [[[0.05, 0, 0], "#d62728"], [[0, 0.05, 0], "#2ca02c"], [[0, 0, 0.05], "#1f77b4"]];
  for (const [a, c] of axes) { const p = proj(o), q = proj(a); g.strokeStyle = c; g.lineWidth = 2; g.beginPath(); g.moveTo(...p); g.lineTo(...q); g.stroke(); }
  const i = nearest(ts, now);
  g.lineWidth = 1.5;
  for (let j = 1; j < M.ee.length; j++) { g.strokeStyle = j <= i ? "#1f77b4" : "#bbb"; g.beginPath(); g.moveTo(...proj(M.ee[j - 1])); g.lineTo(...proj(M.ee[j])); g.stroke(); }
  if (M.links) { const f = M.links.positions[nearest(M.links.t, now)]; g.strokeStyle = "#222"; g.lineWidth = 3; g.beginPath(); g.moveTo(...proj(o));
    for (const p of f) g.lineTo(...proj(p)); g.stroke(); g.fillStyle = "#222"; for (const p of f) { const q = proj(p); g.fillRect(q[0] - 2, q[1] - 2, 4, 4); } }
  const q = proj(M.ee[i]); g.fillStyle = D.first_alarm != null && now >= D.first_alarm ? "#d62728" : "#ff7f0e";
  g.beginPath(); g.arc(q[0], q[1], 5, 0, 2 * Math.PI); g.fill();
  g.fillStyle = "#333"; g.font = "11px sans-serif";
  g.fillText("x " + fmt(M.ee[i][0]) + "  y " + fmt(M.ee[i][1]) + "  z " + fmt(M.ee[i][2]) + " m", 6, W.height - 6);
}
W.addEventListener("mousedown", e => { drag = [e.clientX, e.clientY, yaw, pitch]; });
window.addEventListener("mouseup", () => { drag = null; });
window.addEventListener("mousemove", e => { if (!drag) return; yaw = drag[2] + (e.clientX - drag[0]) * 0.01; pitch = Math.max(-1.5, Math.min(1.5, drag[3] + (e.clientY - drag[1]) * 0.01)); drawWorld(); });
W.addEventListener("wheel", e => { e.preventDefault(); zoom *= Math.exp(-e.deltaY * 0.001); drawWorld(); }, {passive: false});

function setTime(t) { now = Math.max(t0, Math.min(t1, t)); $("time").value = Math.round((now - t0) / (t1 - t0 || 1) * 1000); $("now").textContent = "t = " + now.toFixed(3) + " s"; redraw(); }
function redraw() { for (const p of panels) drawPanel(p); drawWorld(); }
function resize() { const w = $("plots").clientWidth - 4; for (const p of panels) p.c.width = Math.max(300, w); redraw(); }
$("time").addEventListener("input", e => setTime(t0 + e.target.value / 1000 * (t1 - t0)));
let timer = null;
$("play").addEventListener("click", () => { if (timer) { clearInterval(timer); timer = null; $("play").textContent = "play"; return; }
  $("play").textContent = "pause"; if (now >= t1) now = t0; const wall = performance.now(), start = now;
  timer = setInterval(() => { const t = start + (performance.now() - wall) / 1000; setTime(t); if (t >= t1) $("play").click(); }, 40); });
window.addEventListener("resize", resize);
setTime(T.onset != null ? T.onset : t0); resize();
"""


if __name__ == "__main__":
    main()
