"""``python -m framework [group=option ...] [key=value ...]``: compose an experiment with
Hydra from the installed plugins and run it. User mistakes give one line on stderr and
exit status 2."""
from __future__ import annotations

import contextlib
import re
import signal
import sys
import traceback
import warnings
from pathlib import Path

from framework import registry
from framework.errors import FrameworkError

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
#: config groups a user picks an option of; plugin groups plus the framework's own
GROUPS = (*registry.GROUPS, "experiment", "tracking")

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


def help_text() -> str:
    plugins = registry.load_plugins()
    lines = [USAGE, "config groups (GROUP=OPTION) and their options:"]
    for group in GROUPS:
        opts = registry.options(group, CONF_DIR)
        lines.append(f"  {group:<10} {', '.join(opts) if opts else '(none installed)'}")
    lines.append("")
    lines.append("installed plugins (entry-point groups framework.<kind>s):")
    for kind, infos in plugins.items():
        for name, info in sorted(infos.items()):
            state = info.value if info.cls is not None else f"FAILED TO IMPORT: {info.error}"
            lines.append(f"  {kind:<10} {name:<14} {state}  [{info.dist}]")
    lines.append("")
    lines.append("Each option's parameters: python -m framework GROUP=OPTION --cfg job")
    lines.append("Hydra's own flags (--multirun, --cfg, --info, ...): python -m framework --hydra-help")
    return "\n".join(lines)


_OVERRIDE = re.compile(r"^[+~]{0,2}(?P<group>[a-z_]+)(@[\w.]+)?=(?P<value>[^=]*)$")


def config_dirs(argv: list[str]) -> list[Path]:
    """The user's config folders of Hydra's ``--config-dir`` / ``-cd`` flags (``--config-dir
    DIR`` or ``--config-dir=DIR``): their groups' YAML files are options too."""
    out = []
    for i, arg in enumerate(argv):
        for flag in ("--config-dir", "-cd"):
            if arg == flag and i + 1 < len(argv):
                out.append(Path(argv[i + 1]))
            elif arg.startswith(flag + "="):
                out.append(Path(arg.split("=", 1)[1]))
    return out


def check_overrides(argv: list[str]) -> None:
    """Unknown options of a config group: one line naming what is available."""
    extra = config_dirs(argv)
    for d in extra:
        if not d.is_dir():
            _fail(f"--config-dir {str(d)!r} is not a folder")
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


def precompose(argv: list[str]) -> None:
    """Compose once before Hydra's own run so that a bad override (a key that does not
    exist, a type mismatch, bad syntax) is one line, not Hydra's report. Skipped for
    multirun sweeps, whose override values are sweep expressions."""
    if any(a in ("-m", "--multirun") for a in argv) or any(a.startswith("-") for a in argv):
        return
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    overrides = [a for a in argv if not a.startswith("hydra.") and not a.startswith("hydra/")]
    try:
        GlobalHydra.instance().clear()
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
            compose("config", overrides=overrides)
    except Exception as exc:  # hydra's errors for user overrides
        first = " ".join(str(exc).split("\n")[:2]).strip()
        _fail(first or type(exc).__name__)
    finally:
        GlobalHydra.instance().clear()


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
    try:
        run_experiment(cfg)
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
        if sweep is None:
            raise
        traceback.print_exc()
        _job_failed(cfg, sweep, one_line(exc), mistake=False)


def _job_failed(cfg, sweep, reason: str, mistake: bool) -> None:
    label = _swept_values(sweep.overrides)
    print(f"error: sweep job {sweep.job} ({label}) failed: {reason}", file=sys.stderr)
    _FAILED_JOBS.append((sweep.job, mistake))
    tracking = cfg.get("tracking") or {}
    if tracking.get("enabled", True):
        try:
            sweep.job_failed(reason, uri=tracking.get("uri"), experiment=tracking.get("experiment", "framework"),
                             label=label)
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
    sys.exit(128 + int(signum))


def _warning_line(message, category, filename, lineno, line=None) -> str:
    return f"warning: {message}\n"


def main(argv: list[str] | None = None) -> None:
    """The command line: SIGTERM unwinds like Ctrl-C, and either ends in one line with
    exit status 130 (SIGINT) or 143 (SIGTERM); a sweep with failed jobs exits non-zero."""
    from framework.tracking import raise_interrupt

    with contextlib.suppress(ValueError):  # not the main thread
        signal.signal(signal.SIGTERM, raise_interrupt)
    try:
        _main(argv)
    except KeyboardInterrupt as exc:
        _interrupted(exc)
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
        print(help_text())
        return
    argv = ["--help" if a == "--hydra-help" else a for a in argv]
    check_overrides(argv)
    registry.register_configs(CONF_DIR)
    precompose(argv)
    check_output_dir(argv)

    import hydra

    sys.argv = [sys.argv[0] if sys.argv else "framework"] + argv
    hydra.main(version_base=None, config_path=str(CONF_DIR), config_name="config")(_task)()
