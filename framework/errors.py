"""Errors the user can cause. The CLI prints them as one line, without a traceback."""
from __future__ import annotations

import contextlib
import re
import sys


class FrameworkError(Exception):
    """A mistake in the input (config, data, command line): shown as one line."""


class ConfigError(FrameworkError, ValueError):
    """An invalid configuration value or an unknown plugin name."""


class CorruptFileError(FrameworkError, ValueError):
    """A file that exists but cannot be read as what it claims to be."""


class StorageError(FrameworkError):
    """A file or folder that cannot be read or written (permissions, a read-only or full
    file system): one line naming the path, the problem and what to set instead."""

    @classmethod
    def of(cls, exc: OSError, what: str, remedy: str = "") -> "StorageError":
        """``cannot <what>: <the OS's problem, e.g. read-only file system> (<remedy>)``."""
        problem = (exc.strerror or str(exc) or type(exc).__name__).lower()
        return cls(f"cannot {what}: {problem}" + (f" ({remedy})" if remedy else ""))


class InvalidInput(FrameworkError, ValueError):
    """A stream sample that is NaN, infinite or of the wrong shape."""


class UnsupportedError(FrameworkError):
    """A plugin combination that cannot work (a robot that cannot do a task, ...)."""


class SimulationDiverged(RuntimeError):
    """A simulated run whose state stopped being finite or whose arm ran into a singular
    Jacobian (the controller cannot go on): the trial generator turns it into an
    unachieved trial that names the cause, so one diverging trial does not end an
    experiment (framework.cache)."""


def plain_text(doc: str) -> str:
    """A docstring as a terminal shows it: reST's inline literals (````x````) as plain x."""
    return re.sub(r"``([^`]+)``", r"\1", doc)


def help_requested(argv: list[str], doc: str | None) -> bool:
    """Whether a command-line tool's ``argv`` asks for ``-h``/``--help``; prints ``doc`` if so."""
    if any(a in ("-h", "--help") for a in argv):
        print(plain_text(doc or ""))
        return True
    return False


@contextlib.contextmanager
def one_line_errors():
    """The command-line tools' (replay, view, serve) exits: a FrameworkError as one
    ``error:`` line and status 2, an interrupt as ``interrupted`` and 130."""
    try:
        yield
    except FrameworkError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
