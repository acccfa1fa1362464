"""``python -m framework [group=option ...] [key=value ...]``: compose an experiment with
Hydra from the installed plugins and run it. User mistakes give one line on stderr and
exit status 2."""
from __future__ import annotations

import contextlib
import os
import re
import signal
import sys
import threading
import time
import traceback
import warnings
from pathlib import Path

from framework import registry
from framework.errors import FrameworkError

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
#: config groups a user picks an option of; plugin groups plus the framework's own
GROUPS = (*registry.GROUPS, "experiment", "tracking", "executor")

USAGE = """\
usage: python -m framework [GROUP=OPTION ...] [KEY=VALUE ...] [--cfg job] [--multirun]

Runs one experiment: its protocol (default train_test: simulate or load trials, compute
features, fit a detector on the training trials, judge the test trials) inside one MLflow
run, and prints a summary. The top-level `seed` drives every random draw.

examples:
  python -m framework                                  # task=peg detector=tpem, 20 train, 20+20 test
  python -m framework detector.k=3                     # a second run to compare in MLflow
  python -m framework protocol.train.success=5 protocol.test.success=5 protocol.test.failure=4
  python -m framework seed=1                           # other trials (and seeded detectors)
  python -m framework experiment=tpem_paper            # a paper's protocol (protocol=tpem_paper)
  python -m framework --cfg job                        # print the composed config and exit
  mlflow ui --backend-store-uri sqlite:///mlflow.db    # browse the runs recorded here
"""


def _fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def help_text(argv: list[str] | None = None) -> str:
    plugins = registry.load_plugins()
    lines = [USAGE, "config groups (GROUP=OPTION) and their options:"]
    dirs = [CONF_DIR, *(d for d in config_dirs(argv or []) if d.is_dir())]
    wide = max(map(len, GROUPS))  # the columns fit the longest name
    for group in GROUPS:
        opts = sorted(set().union(*(registry.options(group, d) for d in dirs)))
        lines.append(f"  {group:<{wide}}  {', '.join(opts) if opts else '(none installed)'}")
    lines.append("")
    lines.append("installed plugins (entry-point groups framework.<kind>s):")
    rows = [(kind, name, info.value if info.cls is not None else f"FAILED TO IMPORT: {info.error}", info.dist)
            for kind, infos in plugins.items() for name, info in sorted(infos.items())]
    # a failed import's message is left out of the widths: it would push every row far right
    widths = [max((len(r[i]) for r in rows if i < 2 or not r[2].startswith("FAILED")), default=0) for i in range(3)]
    for kind, name, state, dist in rows:
        lines.append(f"  {kind:<{widths[0]}}  {name:<{widths[1]}}  {state:<{widths[2]}}  [{dist}]")
    lines.append("")
    lines.append("Each option's parameters, with their units: python -m framework GROUP=OPTION --cfg job")
    lines.append("Hydra's own flags (--multirun, --cfg, --info, ...): python -m framework --hydra-help")
    return "\n".join(lines)


_OVERRIDE = re.compile(r"^[+~]{0,2}(?P<group>[a-z_]+)(@[\w.]+)?=(?P<value>[^=]*)$")


_CONFIG_DIR_FLAGS = ("--config-dir", "-cd")
_SEARCHPATH = re.compile(r"^\+{0,2}hydra\.searchpath=(?P<value>.*)$")


def _without_config_dir(argv: list[str]) -> tuple[list[str], list[Path]]:
    """``argv`` without Hydra's ``--config-dir`` / ``-cd`` flags (``--config-dir DIR`` or
    ``--config-dir=DIR``), and their folders."""
    rest, dirs, skip = [], [], False
    for i, arg in enumerate(argv):
        if skip:
            skip = False
            continue
        if arg in _CONFIG_DIR_FLAGS and i + 1 < len(argv):
            dirs.append(Path(argv[i + 1]))
            skip = True
        elif arg.startswith(tuple(f + "=" for f in _CONFIG_DIR_FLAGS)):
            dirs.append(Path(arg.split("=", 1)[1]))
        else:
            rest.append(arg)
    return rest, dirs


def _searchpath(argv: list[str]) -> list[str]:
    """The entries of the (last) ``hydra.searchpath=[...]`` override (``file://DIR``,
    ``pkg://module``), as Hydra takes them."""
    for arg in reversed(argv):
        m = _SEARCHPATH.match(arg)
        if m:
            from hydra.core.override_parser.overrides_parser import OverridesParser

            try:
                value = OverridesParser.create().parse_overrides([f"hydra.searchpath={m['value']}"])[0].value()
            except Exception:  # Hydra reports the bad syntax itself
                return []
            return [str(v) for v in (value if isinstance(value, list) else [value])]
    return []


def _entry_dir(entry: str) -> Path | None:
    """The folder of a search path entry: ``file://DIR`` (or a bare path) as it is, ``pkg://a.b``
    the package's folder; None where no installed package has that name."""
    if entry.startswith("pkg://"):
        import importlib.util

        try:
            spec = importlib.util.find_spec(entry[len("pkg://"):].strip("/").replace("/", "."))
        except (ImportError, ValueError):
            return None
        locations = list(spec.submodule_search_locations or []) if spec else []
        return Path(locations[0]) if locations else None
    return Path(entry[len("file://"):] if entry.startswith("file://") else entry)


def working_conf() -> Path | None:
    """``conf/`` of the working directory, picked up automatically as a config folder
    (unless it is the package's own)."""
    here = Path.cwd() / "conf"
    return here if here.is_dir() and here.resolve() != CONF_DIR.resolve() else None


def config_dirs(argv: list[str]) -> list[Path]:
    """The user's config folders, whose groups' YAML files are options too: Hydra's
    ``--config-dir`` / ``-cd``, the folders of ``hydra.searchpath=[file://DIR, pkg://module]``
    and ``conf/`` in the working directory (``working_conf``)."""
    _, out = _without_config_dir(argv)
    out += [d for d in map(_entry_dir, _searchpath(argv)) if d is not None]
    here = working_conf()
    if here is not None and all(d.resolve() != here.resolve() for d in out if d.is_dir()):
        out.append(here)
    return out


def with_working_conf(argv: list[str]) -> list[str]:
    """``argv`` with ``conf/`` of the working directory (``working_conf``) added to Hydra's
    search path, where it is not already a config folder of the command line."""
    here = working_conf()
    _, flagged = _without_config_dir(argv)
    named = flagged + [d for d in map(_entry_dir, _searchpath(argv)) if d is not None]
    if here is None or any(d.is_dir() and d.resolve() == here.resolve() for d in named):
        return argv
    entries = [*_searchpath(argv), f"file://{here.resolve()}"]
    override = f"hydra.searchpath=[{','.join(entries)}]"
    out = [a for a in argv if not _SEARCHPATH.match(a)]
    return out + [override]


def check_overrides(argv: list[str]) -> None:
    """Unknown options of a config group: one line naming what is available, the options
    of the user's config folders (``config_dirs``) included."""
    _, flagged = _without_config_dir(argv)
    for d in flagged:
        if not d.is_dir():
            _fail(f"--config-dir {str(d)!r} is not a folder")
    for entry in _searchpath(argv):
        d = _entry_dir(entry)
        if d is None or not d.is_dir():
            _fail(f"hydra.searchpath entry {entry!r} is not a folder; allowed: file://<a folder> or "
                  "pkg://<an installed package>")
    extra = config_dirs(argv)
    for arg in argv:
        m = _OVERRIDE.match(arg)
        if not m or m["group"] not in GROUPS:
            continue
        values = [v for v in m["value"].split(",") if v] if "," in m["value"] else [m["value"]]
        known = sorted(set().union(*(registry.options(m["group"], d) for d in [CONF_DIR, *extra])))
        for value in values:
            if value in ("null", "") or value.startswith(("choice(", "range(", "glob(")):
                continue
            if value not in known:
                _fail(f"unknown {m['group']} {value!r}; available: {', '.join(known) or 'none'}")


#: Hydra's flags that choose what the command does (its spellings); Hydra takes one at most
_MODES = {"--run": ("--run", "-r"), "--multirun": ("--multirun", "-m"), "--cfg": ("--cfg", "-c"),
          "--info": ("--info", "-i"), "--shell-completion": ("--shell-completion", "-sc")}


def check_modes(argv: list[str]) -> None:
    """Two of Hydra's mode flags (``-m`` and ``--cfg job``): one line saying what each
    does and what to run instead, not Hydra's ValueError traceback."""
    given = [mode for mode, spellings in _MODES.items()
             if any(a in spellings or a.startswith(tuple(f"{s}=" for s in spellings if s.startswith("--")))
                    for a in argv)]
    if len(given) < 2:
        return
    if set(given) == {"--multirun", "--cfg"}:
        _fail("--cfg prints the config of one run and cannot be combined with --multirun (-m); allowed: drop -m and "
              "give one value of each swept override, e.g. python -m framework detector.k=3 --cfg job")
    _fail(f"{' and '.join(given)} cannot be combined; allowed: one of {', '.join(_MODES)}")


def precompose(argv: list[str]) -> None:
    """Compose once before Hydra's own run so that a bad override (a key that does not
    exist, a type mismatch, bad syntax) is one line, not Hydra's report. Skipped for
    multirun sweeps, whose override values are sweep expressions."""
    argv, flagged = _without_config_dir(argv)  # composed here through the search path
    if any(a in ("-m", "--multirun") for a in argv) or any(a.startswith("-") for a in argv):
        return
    _compose_user_config(argv, flagged)


def _compose_user_config(argv: list[str], flagged: list[Path], hydra_config: bool = False):
    """The config ``argv``'s overrides compose to (Hydra's own ``hydra.``/``hydra/``
    settings left out), with the user's config folders (``flagged``, ``hydra.searchpath``)
    on the search path; an error Hydra raises for an override is one line."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    overrides = [a for a in argv if not a.startswith(("hydra.", "hydra/"))]
    entries = _searchpath(argv) + [f"file://{d.resolve()}" for d in flagged]
    if entries:
        overrides.append(f"hydra.searchpath=[{','.join(entries)}]")
    try:
        GlobalHydra.instance().clear()
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
            return compose("config", overrides=overrides, return_hydra_config=hydra_config)
    except Exception as exc:  # hydra's errors for user overrides
        _fail(_first_lines(exc))
    finally:
        GlobalHydra.instance().clear()


def _first_lines(exc: Exception) -> str:
    """Hydra's error as one line: its first two lines joined (its type where it is empty)."""
    return " ".join(str(exc).split("\n")[:2]).strip() or type(exc).__name__


def _cfg_job(argv: list[str]) -> bool:
    """Whether ``argv`` asks for ``--cfg job`` (``-c job``, ``--cfg=job``), without
    ``--package`` (which Hydra prints itself)."""
    if any(a in ("-p", "--package") or a.startswith("--package=") for a in argv):
        return False
    pairs = zip(argv, [*argv[1:], ""])
    return "--cfg=job" in argv or any(a in ("--cfg", "-c") and b == "job" for a, b in pairs)


def print_job_config(argv: list[str]) -> None:
    """``--cfg job``: the composed config as Hydra prints it, each key followed by the
    comment (units, meaning) its YAML file gives it (framework.annotate); ``--resolve``
    resolves the interpolations. A bad override is one line."""
    from omegaconf import OmegaConf, open_dict

    from framework.annotate import annotate, config_notes

    rest, flagged = _without_config_dir(argv)
    drop = set()
    for i, a in enumerate(rest):
        if a in ("--cfg", "-c") and i + 1 < len(rest) and rest[i + 1] == "job":
            drop |= {i, i + 1}
        elif a in ("--cfg=job", "--resolve"):
            drop.add(i)
    rest = [a for i, a in enumerate(rest) if i not in drop]
    cfg = _compose_user_config(rest, flagged, hydra_config=True)
    try:
        choices = dict(OmegaConf.to_container(cfg.hydra.runtime.choices))
        with open_dict(cfg):
            del cfg["hydra"]
        text = OmegaConf.to_yaml(cfg, resolve="--resolve" in argv)
    except Exception as exc:  # an interpolation --resolve cannot resolve
        _fail(_first_lines(exc))
    dirs = [CONF_DIR, *(d for d in config_dirs(argv) if d.is_dir())]
    print(annotate(text, config_notes(dirs, choices)), end="")


def check_output_dir(argv: list[str]) -> None:
    """Hydra creates its output folder (``hydra.run.dir``, a sweep's ``hydra.sweep.dir``)
    before the task runs: where it cannot (a read-only working directory), one line now
    instead of Hydra's traceback. Skipped with Hydra's flags (``--cfg`` runs no job)."""
    if any(a.startswith("-") and a not in ("-m", "--multirun") for a in argv):
        return
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    key = "hydra.sweep.dir" if any(a in ("-m", "--multirun") for a in argv) else "hydra.run.dir"
    try:
        GlobalHydra.instance().clear()
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
            cfg = compose("config", overrides=[a for a in argv if a.lstrip("+~").startswith(("hydra.", "hydra/"))],
                          return_hydra_config=True)
        folder = OmegaConf.select(cfg, key)
    except Exception:  # Hydra reports a bad hydra.* override itself
        return
    finally:
        GlobalHydra.instance().clear()
    from framework.cache import check_writable

    try:
        check_writable(folder, "Hydra's output folder", f"run from a writable working directory, or set {key}=<a writable folder>")
    except FrameworkError as exc:
        _fail(str(exc))


#: (job number, whether a user mistake) of each failed job of a multirun sweep
_FAILED_JOBS: list[tuple[int, bool]] = []


def _task(cfg) -> None:
    """One run; in a multirun sweep a job that fails is reported in one line (with its
    traceback where it is not a user mistake), named in the sweep's parent run, and the
    sweep goes on with the next job. An interrupt stops the sweep."""
    from framework.experiment import run_experiment
    from framework.tracking import hydra_sweep, one_line

    sweep = hydra_sweep()
    _unwind_on_signals()
    try:
        run_experiment(cfg, started=STARTED)
    except FrameworkError as exc:
        if sweep is None:
            _fail(str(exc))
        _job_failed(cfg, sweep, str(exc), mistake=True)
    except OSError as exc:  # the file system mid-run (full, read-only): the path and the problem
        message = f"{exc.filename or 'file system'}: {(exc.strerror or str(exc)).lower()}"
        if sweep is None:
            _fail(message)
        _job_failed(cfg, sweep, message, mistake=True)
    except Exception as exc:
        from framework.tracking import Interrupted, received

        if received() is not None:  # an error the signal caused (an import it cut short)
            raise Interrupted(received()) from exc
        if sweep is None:
            raise
        traceback.print_exc()
        _job_failed(cfg, sweep, one_line(exc), mistake=False)


def _job_failed(cfg, sweep, reason: str, mistake: bool) -> None:
    label = _swept_values(sweep.overrides)
    print(f"error: sweep job {sweep.job} ({label}) failed: {reason}", file=sys.stderr)
    _FAILED_JOBS.append((sweep.job, mistake))
    tracking = cfg.get("tracking") or {}
    if not tracking.get("enabled", True):
        sweep.record_failure(reason, label, mistake)  # for the launching process's exit status
    else:
        try:
            sweep.job_failed(reason, uri=tracking.get("uri"), experiment=tracking.get("experiment", "framework"),
                             label=label, mistake=mistake)
        except Exception as exc:  # the store: the sweep goes on, its exit status says it failed
            warnings.warn(f"could not record the failed job in the sweep's parent run: {exc}", stacklevel=1)


def _swept_values(default: str) -> str:
    """This sweep job's values of the swept overrides (``detector.k=-1`` of
    ``detector.k=3,-1,5``); ``default`` where Hydra cannot tell."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.core.override_parser.overrides_parser import OverridesParser

        parsed = OverridesParser.create().parse_overrides([a for a in sys.argv[1:] if not a.startswith("-")])
        swept = {o.key_or_group for o in parsed if o.is_sweep_override()}
        mine = [o for o in HydraConfig.get().overrides.task if o.split("=", 1)[0].lstrip("+~") in swept]
    except Exception:  # not under Hydra, or an override it cannot parse again
        mine = []
    return ",".join(mine) or default or "no overrides"


def _interrupted(exc: KeyboardInterrupt) -> None:
    """One line for an interrupt (the run's own where there was one), exit 128 + signal."""
    from framework.tracking import signal_of

    signum = signal_of(exc)
    experiment = sys.modules.get("framework.experiment")  # not imported: no run yet
    ran = experiment is not None and isinstance(exc, experiment.RunInterrupted)
    print(str(exc) if ran else f"interrupted by {signum.name}", file=sys.stderr)
    code = 128 + int(signum)
    # the run is recorded and the line printed: whatever exit-time clean-up still waits
    # (a worker pool's manager thread joining a pipe its killed workers no longer read, a
    # store's handler) is given EXIT_GRACE_S, then the process ends with the same status
    sys.stderr.flush()
    sys.stdout.flush()
    guard = threading.Timer(EXIT_GRACE_S, os._exit, (code,))
    guard.daemon = True
    guard.start()
    sys.exit(code)


#: seconds an interrupted command's exit-time clean-up may take before the process ends anyway
EXIT_GRACE_S = 5.0


def _warning_line(message, category, filename, lineno, line=None) -> str:
    return f"warning: {message}\n"


#: ``time.perf_counter()`` when the command started (``framework.__main__``; else when
#: ``main`` was called): the summary's time line counts from here
STARTED: float | None = None
#: SIGINT and SIGTERM, the signals that stop the command
_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: whether ``main`` runs (and owns the signal handlers)
_IN_MAIN = False


def exit_at_once(signum, frame) -> None:
    """The signal handler while the command starts (imports, Hydra's composition, the
    checks): nothing needs cleaning up yet, so one line and exit 128 + the signal, at
    once; an interrupt raised inside an import would become that import's error and
    traceback (numpy turns it into an ImportError)."""
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    os.write(2, f"interrupted by {signal.Signals(signum).name}\n".encode())
    os._exit(128 + int(signum))


def _handle_signals(handler) -> dict:
    """Install ``handler`` for SIGINT and SIGTERM (the main thread only); the previous ones."""
    previous = {}
    for signum in _SIGNALS:
        with contextlib.suppress(ValueError):  # not the main thread
            previous[signum] = signal.signal(signum, handler)
    return previous


def _unwind_on_signals() -> None:
    """From the run on (``_task``): SIGINT and SIGTERM raise an interrupt that unwinds
    the run (its workers terminated, its trials cached, its MLflow run ended KILLED)."""
    if _IN_MAIN:
        from framework.tracking import raise_interrupt

        _handle_signals(raise_interrupt)


def main(argv: list[str] | None = None, started: float | None = None) -> None:
    """The command line. A signal while it starts exits at once (``exit_at_once``); once
    a run has begun SIGINT and SIGTERM unwind it. Either ends in one line with exit status
    130 (SIGINT) or 143 (SIGTERM); a sweep with failed jobs exits non-zero."""
    global STARTED, _IN_MAIN
    STARTED = time.perf_counter() if started is None else started
    previous = _handle_signals(exit_at_once)
    _IN_MAIN = True
    try:
        _main(argv)
    except KeyboardInterrupt as exc:
        _interrupted(exc)
    except BrokenPipeError:  # the reader of stdout left (| head): no traceback, as the docs of signal advise
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)
    finally:
        _IN_MAIN = False
        for signum, handler in previous.items():
            with contextlib.suppress(ValueError, TypeError):
                signal.signal(signum, handler)
    if _FAILED_JOBS:
        sys.exit(2 if all(mistake for _, mistake in _FAILED_JOBS) else 1)


def _main(argv: list[str] | None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    warnings.formatwarning = _warning_line
    try:
        registry.load_plugins()
    except FrameworkError as exc:
        _fail(str(exc))
    if "--help" in argv or "-h" in argv:
        print(help_text(argv))
        return
    argv = ["--help" if a == "--hydra-help" else a for a in argv]
    check_modes(argv)
    check_overrides(argv)
    argv = with_working_conf(argv)
    registry.register_configs(CONF_DIR)
    if _cfg_job(argv):
        print_job_config(argv)
        return
    precompose(argv)
    check_output_dir(argv)

    import hydra

    sys.argv = [sys.argv[0] if sys.argv else "framework"] + argv
    hydra.main(version_base=None, config_path=str(CONF_DIR), config_name="config")(_task)()
