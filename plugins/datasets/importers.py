"""Readers of robot logs: delimited text, Parquet tables, UR RTDE CSV, libfranka states
(CSV or JSON), the UCI "Robot Execution Failures" blocks and ROS 1 / ROS 2 bags.

Every reader returns ``Record`` objects: time stamps in seconds on the source's own
clock and signals in SI units under the framework's names (docs/recorded.md lists
them). A file that cannot be read raises ``BadFile`` with a reason short enough for
the skip summary; the dataset plugin (plugins/datasets/recorded.py) turns records into
Trials.
"""
from __future__ import annotations

import fnmatch
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from framework.errors import ConfigError, CorruptFileError


class BadFile(CorruptFileError):
    """A file that cannot be read as (part of) a trial; ``reason`` goes into the summary."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


class NotData(BadFile):
    """A file that holds no trial data by its content (a description or readme beside
    the data): the dataset lists it as ignored, never as a bad file."""


@dataclass
class Record:
    """One trial as read: ``t`` (N,) seconds on the source's clock, ``signals`` name ->
    (N, d) in SI units, ``meta`` what the source says about itself (joint names,
    frames, class name, per-signal rates). ``suffix`` tells apart several trials of one
    file (``#3`` for the fourth UCI block)."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)
    suffix: str = ""
    label: str | None = None  # a label the format itself carries (UCI class)
    #: cells constant over the trial's rows of a table holding many trials (label, failure
    #: kind and meta columns): column name -> the value (a plain Python value)
    constants: dict[str, Any] = field(default_factory=dict)


@dataclass
class BadPart:
    """One trial of a file holding many (``suffix`` as in Record) that cannot be read, while
    the file's other trials can."""

    suffix: str
    reason: str


@dataclass
class Note:
    """Something the load summary should say about a file that is not an error."""

    text: str


# ---------------------------------------------------------------------------------------
# Units
# ---------------------------------------------------------------------------------------
_PI = math.pi
UNITS = {
    "1": 1.0, "": 1.0, "-": 1.0,
    "m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6,
    "rad": 1.0, "deg": _PI / 180,
    "N": 1.0, "kN": 1e3, "mN": 1e-3,
    "Nm": 1.0, "N*m": 1.0, "N.m": 1.0, "N m": 1.0, "Nmm": 1e-3, "N*mm": 1e-3, "N.mm": 1e-3, "N mm": 1e-3,
    "m/s": 1.0, "mm/s": 1e-3, "rad/s": 1.0, "deg/s": _PI / 180,
    "m/s^2": 1.0, "mm/s^2": 1e-3, "rad/s^2": 1.0, "deg/s^2": _PI / 180,
    "A": 1.0, "mA": 1e-3, "V": 1.0, "mV": 1e-3,
    "s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9,
}
TIME_UNITS = ("s", "ms", "us", "ns")


def unit_factor(unit: Any, where: str) -> float:
    """Factor that converts a value in ``unit`` to SI; a plain number is a factor itself."""
    if isinstance(unit, (int, float)) and not isinstance(unit, bool):
        if not math.isfinite(unit) or unit == 0:
            raise ConfigError(f"{where}: unit factor {unit!r} is invalid; allowed: a finite non-zero number")
        return float(unit)
    key = str(unit).strip()
    if key not in UNITS:
        raise ConfigError(f"{where}: unknown unit {unit!r}; allowed: a number or one of {', '.join(u for u in UNITS if u)}")
    return UNITS[key]


def unit_factors(spec: Any, d: int, where: str) -> np.ndarray:
    """(d,) factors from one unit for all components or a list with one per component."""
    if isinstance(spec, (list, tuple)):
        if len(spec) != d:
            raise ConfigError(f"{where}: {len(spec)} units given for a signal of {d} components")
        return np.array([unit_factor(u, where) for u in spec])
    return np.full(d, unit_factor(spec, where))


# ---------------------------------------------------------------------------------------
# Delimited text
# ---------------------------------------------------------------------------------------
def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


@dataclass
class TextTable:
    """A delimited text file as strings: ``names`` (from the header line, or
    ``"0", "1", ...`` without one), ``rows`` and the 1-based ``lines`` they came from."""

    path: Path
    names: list[str]
    rows: list[list[str]]
    lines: list[int]
    has_header: bool

    def index(self, column: str | int) -> int:
        if isinstance(column, int) and not isinstance(column, bool):
            if not 0 <= column < len(self.names):
                raise BadFile(f"has no column {column} (it has {len(self.names)} columns, counted from 0)")
            return column
        if column in self.names:
            return self.names.index(column)
        if not self.has_header:
            raise BadFile(f"has no header line, so column {column!r} cannot be found; give columns as positions (0 = time)")
        raise BadFile(f"has no column {column!r} (columns: {', '.join(self.names)})")

    def column(self, column: str | int) -> list[str]:
        """The raw cells of one column."""
        j = self.index(column)
        return [r[j] for r in self.rows]

    def floats(self, columns: Sequence[str | int]) -> np.ndarray:
        """(N, k) floats of the given columns; a non-numeric or non-finite cell is a
        BadFile naming its line and column."""
        idx = [self.index(c) for c in columns]
        out = np.empty((len(self.rows), len(idx)))
        for k, j in enumerate(idx):
            cells = [r[j] for r in self.rows]
            try:
                out[:, k] = np.array(cells, dtype=float)
            except ValueError:
                for i, c in enumerate(cells):
                    if not _is_number(c):
                        what = "an empty cell" if c == "" else f"non-numeric cell {c!r}"
                        raise BadFile(f"{what} at line {self.lines[i]}, column {self.names[j]!r}") from None
                raise
            bad = ~np.isfinite(out[:, k])
            if bad.any():
                i = int(np.argmax(bad))
                raise BadFile(f"non-finite value {cells[i]!r} at line {self.lines[i]}, column {self.names[j]!r}")
        return out


def read_text(path: Path, header: bool | None = None) -> TextTable:
    """Comma-, semicolon-, tab- or space-delimited text. Blank lines and lines starting
    with ``#`` or ``%`` are skipped. ``header`` None: the first line is a header when
    one of its fields is not a number. Rows must all have the header's field count."""
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise BadFile(f"cannot be read ({exc.strerror or exc})") from exc
    content = [(i + 1, line.strip()) for i, line in enumerate(text.splitlines())]
    content = [(n, s) for n, s in content if s and not s.startswith(("#", "%"))]
    if not content:
        raise BadFile("empty file")
    first = content[0][1]
    delim = "," if "," in first else ";" if ";" in first else None

    def split(s: str) -> list[str]:
        return [f.strip() for f in s.split(delim)] if delim else s.split()

    fields = split(first)
    has_header = header if header is not None else not all(_is_number(f) for f in fields)
    if has_header:
        names, data = [f.strip('"') for f in fields], content[1:]
    else:
        names, data = [str(i) for i in range(len(fields))], content
    if not data:
        raise BadFile("empty file (a header line but no data rows)")
    rows, lines = [], []
    for n, s in data:
        r = split(s)
        if len(r) != len(names):
            raise BadFile(f"ragged rows: line {n} has {len(r)} fields, expected {len(names)}")
        rows.append(r)
        lines.append(n)
    return TextTable(Path(path), names, rows, lines, has_header)


# ---------------------------------------------------------------------------------------
# Time stamps
# ---------------------------------------------------------------------------------------
def check_time(t: np.ndarray, rate_tolerance: float | None, where: str = "", lines: Sequence[int] | None = None) -> float:
    """Raise BadFile unless ``t`` (s) is finite and strictly increasing with one sample
    rate; return that rate (Hz, from the median interval).

    One rate means that the 5th to 95th percentile of the intervals lie within
    ±``rate_tolerance`` of their median: a few dropped samples pass, a log that
    switches rate half way does not."""
    pre = f"{where}: " if where else ""

    def at(i: int) -> str:
        return f"line {lines[i]}" if lines is not None else f"sample {i}"

    if len(t) < 2:
        raise BadFile(f"{pre}fewer than 2 samples")
    if not np.all(np.isfinite(t)):
        raise BadFile(f"{pre}non-finite time stamp at {at(int(np.argmax(~np.isfinite(t))))}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0)) + 1
        if dt[i - 1] == 0:
            raise BadFile(f"{pre}time stamp repeats at {at(i)} (t={t[i]:.9g})")
        raise BadFile(f"{pre}time stamps go backwards at {at(i)} (t={t[i]:.9g} after {t[i - 1]:.9g})")
    med = float(np.median(dt))
    if rate_tolerance is not None and len(dt) >= 4:
        lo, hi = np.percentile(dt, [5, 95])
        if lo < med * (1 - rate_tolerance) or hi > med * (1 + rate_tolerance):
            raise BadFile(
                f"{pre}a mix of sample rates: intervals from {lo * 1e3:.4g} to {hi * 1e3:.4g} ms around a median of "
                f"{med * 1e3:.4g} ms (5th-95th percentile; dataset.rate_tolerance={rate_tolerance})"
            )
    return 1.0 / med


# ---------------------------------------------------------------------------------------
# Column groups and orientation helpers
# ---------------------------------------------------------------------------------------
_INDEXED = re.compile(r"^(?P<base>.+?)(?:\[(?P<a>\d+)\]|[_.](?P<b>\d+)|(?<=[A-Za-z])(?P<c>\d+))$")


def group_columns(names: Sequence[str], exclude: Sequence[str] = ()) -> dict[str, list[str]]:
    """Group ``name[i]``, ``name_i``, ``name.i`` (and ``namei``) columns into signals
    ``name`` ordered by i; any other column is a one-component signal of its own."""
    groups: dict[str, list[tuple[int, str]]] = {}
    for n in names:
        if n in exclude:
            continue
        m = _INDEXED.match(n)
        if m:
            i = int(m["a"] or m["b"] or m["c"])
            groups.setdefault(m["base"], []).append((i, n))
        else:
            groups.setdefault(n, []).append((0, n))
    out = {}
    for base, cols in groups.items():
        if len(cols) == 1 and _INDEXED.match(cols[0][1]) and cols[0][1] != base:
            # a lone "x1" is a name, not the first component of "x"
            out[cols[0][1]] = [cols[0][1]]
        else:
            out[base] = [n for _, n in sorted(cols)]
    return out


def continuous_quaternions(q: np.ndarray) -> np.ndarray:
    """Flip signs so that neighbouring quaternions lie in the same hemisphere (q and -q
    are the same rotation; interpolation needs them close)."""
    q = np.array(q, dtype=float)
    if len(q) > 1:
        flip = np.sign(np.sum(q[1:] * q[:-1], axis=1))
        flip[flip == 0] = 1
        q[1:] *= np.cumprod(flip)[:, None]
    return q


def interpolate(name: str, t: np.ndarray, values: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """Linear interpolation of a signal onto ``t_new``; a pose's quaternion (columns 3-6
    of a 7-column ``pose_*`` signal) is kept on one hemisphere and renormalised."""
    v = np.asarray(values, float)
    is_pose = name.startswith("pose") and v.shape[1] == 7
    if is_pose:
        v = v.copy()
        v[:, 3:7] = continuous_quaternions(v[:, 3:7])
    out = np.column_stack([np.interp(t_new, t, v[:, c]) for c in range(v.shape[1])])
    if is_pose:
        out[:, 3:7] /= np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
    return out


@dataclass
class Source:
    """Signals sharing one clock: one text file of a folder trial, one topic of a bag."""

    name: str
    t: np.ndarray
    signals: dict[str, np.ndarray]
    rate: float


def join(sources: Sequence[Source], where: str = "") -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
    """Join sources on time. Identical time stamps are joined as they are; otherwise
    every source is interpolated linearly onto the samples of the fastest one inside
    the span all sources cover (no extrapolation). Returns t, signals and meta
    (``rates`` per signal, and ``resampled`` listing interpolated signals)."""
    pre = f"{where}: " if where else ""
    names = [n for s in sources for n in s.signals]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"{pre}signal {', '.join(dup)} comes from more than one file or topic")
    ref = max(sources, key=lambda s: s.rate)
    rates = {n: round(s.rate, 6) for s in sources for n in s.signals}
    same = all(len(s.t) == len(ref.t) and np.allclose(s.t, ref.t, rtol=0, atol=1e-9) for s in sources)
    if same:
        return ref.t, {n: v for s in sources for n, v in s.signals.items()}, {"rates": rates}
    lo, hi = max(s.t[0] for s in sources), min(s.t[-1] for s in sources)
    keep = (ref.t >= lo) & (ref.t <= hi)
    if keep.sum() < 2:
        spans = ", ".join(f"{s.name} {s.t[0]:.6g}..{s.t[-1]:.6g} s" for s in sources)
        raise BadFile(f"{pre}the files or topics do not overlap in time ({spans})")
    t = ref.t[keep]
    signals, resampled = {}, []
    for s in sources:
        for n, v in s.signals.items():
            if s is ref:
                signals[n] = v[keep]
            else:
                signals[n] = interpolate(n, s.t, v, t)
                resampled.append(n)
    return t, signals, {"rates": rates, "resampled": resampled}


def to_seconds(t: np.ndarray, unit: str) -> np.ndarray:
    return np.asarray(t, float) * UNITS[unit]


def is_time_pair(time_column) -> bool:
    """Whether ``time_column`` names two columns: whole seconds and nanoseconds (a ROS
    stamp exported as ``secs, nsecs``)."""
    return isinstance(time_column, (list, tuple)) and len(time_column) == 2


def _integers(cells: Sequence, what: str, lines: Sequence[int] | None) -> np.ndarray:
    try:
        return np.array([int(str(c).strip()) for c in cells], dtype=np.int64)
    except ValueError:
        for i, c in enumerate(cells):
            try:
                int(str(c).strip())
            except ValueError:
                at = f"line {lines[i]}" if lines is not None else f"row {i}"
                raise BadFile(f"non-integer time cell {c!r} at {at}, column {what!r} "
                              "(time_column=[seconds, nanoseconds] takes whole numbers)") from None
        raise


def parse_datetimes(cells: Sequence, fmt: str, what: str, lines: Sequence[int] | None = None) -> np.ndarray:
    """(N,) int64 nanoseconds since the Unix epoch of date-time strings, parsed by
    pandas with ``fmt`` (a strftime format such as ``%Y-%m-%d %H:%M:%S.%f``, or
    ``ISO8601``); zoned stamps are converted to UTC, naive ones kept as written."""
    import pandas as pd

    try:
        stamps = pd.to_datetime(pd.Series(list(cells), dtype=object), format=fmt, utc=False)
    except (ValueError, TypeError) as exc:
        for i, c in enumerate(cells):
            try:
                pd.to_datetime(c, format=fmt)
            except (ValueError, TypeError):
                at = f"line {lines[i]}" if lines is not None else f"row {i}"
                raise BadFile(f"time cell {c!r} at {at}, column {what!r} does not match time_format {fmt!r}") from None
        raise BadFile(f"column {what!r} does not parse with time_format {fmt!r} ({str(exc)[:120]})") from None
    if getattr(stamps.dt, "tz", None) is not None:
        stamps = stamps.dt.tz_convert("UTC").dt.tz_localize(None)
    if stamps.isna().any():
        i = int(np.argmax(stamps.isna().to_numpy()))
        at = f"line {lines[i]}" if lines is not None else f"row {i}"
        raise BadFile(f"empty time cell at {at}, column {what!r}")
    return stamps.to_numpy(dtype="datetime64[ns]").astype(np.int64)


def stamps_of(cells_of, names: Sequence[str], time_column, time_unit: str, time_format: str | None,
              lines: Sequence[int] | None = None) -> tuple[np.ndarray, list[str]]:
    """The time stamps of a table and the column(s) they use. ``cells_of(name)`` gives a
    column's raw cells. A number column in ``time_unit`` gives float seconds; two
    columns (``time_column=[secs, nsecs]``) or date-time strings (``time_format``) give
    int64 nanoseconds, which ``on_clock`` turns into seconds without losing precision."""
    if is_time_pair(time_column):
        cols = [_time_name(names, c) for c in time_column]
        secs, nsecs = (_integers(cells_of(c), c, lines) for c in cols)
        return secs * 1_000_000_000 + nsecs, cols
    tname = _time_name(names, time_column)
    if time_format is not None:
        return parse_datetimes(cells_of(tname), time_format, tname, lines), [tname]
    return None, [tname]  # numeric: the caller reads it with its own float check


def on_clock(stamps: Sequence[np.ndarray]) -> tuple[list[np.ndarray], int]:
    """Float seconds of several sources' stamps on one clock, and the origin (ns) taken
    off: int64 nanoseconds are shifted by the earliest first stamp in integers first
    (epoch times in float64 keep only about 0.2 us), float seconds are kept."""
    ints = [s for s in stamps if s.dtype.kind == "i"]
    if ints and len(ints) < len(stamps):
        raise BadFile("some files give date-time or [seconds, nanoseconds] stamps, others plain numbers")
    origin = min(int(s[0]) for s in ints) if ints else 0
    return [(s - origin) * 1e-9 if s.dtype.kind == "i" else s for s in stamps], origin


# ---------------------------------------------------------------------------------------
# Tables (one file per trial: Parquet or CSV)
# ---------------------------------------------------------------------------------------
TIME_NAMES = ("t", "time", "timestamp", "time_s", "stamp")


def _time_name(names: Sequence[str], time_column: str | int | None) -> str:
    if isinstance(time_column, int) and not isinstance(time_column, bool):
        if time_column >= len(names):
            raise BadFile(f"has no column {time_column} for the time (it has {len(names)} columns, counted from 0)")
        return names[time_column]
    if time_column is not None:
        if time_column not in names:
            raise BadFile(f"has no time column {time_column!r} (columns: {', '.join(map(str, names))})")
        return time_column
    lower = {str(n).lower(): n for n in names}
    for cand in TIME_NAMES:
        if cand in lower:
            return lower[cand]
    return names[0]


def _parquet_frame(path: Path):
    import pandas as pd

    try:
        df = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several unrelated types for broken files
        raise BadFile(f"not a readable Parquet file ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})") from exc
    if len(df) == 0:
        raise BadFile("empty file (no rows)")
    return df


def _frame_floats(df, cols: Sequence[str]) -> np.ndarray:
    out = np.empty((len(df), len(cols)))
    for k, c in enumerate(cols):
        col = df[c]
        if col.dtype.kind not in "biuf":
            raise BadFile(f"column {c!r} is not numeric ({col.dtype})")
        v = col.to_numpy(dtype=float, na_value=np.nan)
        bad = ~np.isfinite(v)
        if bad.any():
            raise BadFile(f"column {c!r} has {int(bad.sum())} empty or non-finite cells (first at row {int(np.argmax(bad))})")
        out[:, k] = v
    return out


def read_table(path: Path, time_column, columns: dict | None, time_unit: str,
               rate_tolerance: float | None, time_format: str | None = None) -> Record:
    """One trial per Parquet or CSV file: a time column and one column per signal
    component, grouped by ``columns`` (signal -> column names) or by name (``name[i]``).
    The time is one number column (in ``time_unit``), two columns of whole seconds and
    nanoseconds (``time_column=[secs, nsecs]``) or date-time strings (``time_format``;
    a Parquet datetime column is read as such without one)."""
    path = Path(path)
    if path.suffix.lower() in (".parquet", ".pq"):
        df = _parquet_frame(path)
        names = [str(c) for c in df.columns]
        df.columns = names
        get = lambda cols: _frame_floats(df, cols)  # noqa: E731
        cells_of = lambda c: df[c].astype(str).tolist() if df[c].dtype.kind not in "Mm" else df[c]  # noqa: E731
        lines = None
    else:
        table = read_text(path, header=True)
        if all(_is_number(n) for n in table.names):
            raise BadFile("has no header line; a table names its columns (time, then one per signal component)")
        names = table.names
        get = table.floats
        cells_of = lambda c: table.column(c)  # noqa: E731
        lines = table.lines
    ns, tcols = stamps_of(cells_of, names, time_column, time_unit, time_format, lines)
    if ns is None and lines is None and df[tcols[0]].dtype.kind == "M":  # a Parquet datetime column
        ns = df[tcols[0]].to_numpy(dtype="datetime64[ns]").astype(np.int64)
    mapping = resolve_columns(columns, names, exclude=tcols)
    t = on_clock([ns])[0][0] if ns is not None else to_seconds(get(tcols)[:, 0], time_unit)
    try:
        rate = check_time(t, rate_tolerance, lines=lines)
    except BadFile as exc:
        if "go backwards" not in exc.reason:
            raise
        # the usual cause: one table holding many executions, each restarting its clock
        raise BadFile(f"{exc.reason}; if the table holds many trials, name the column of each row's execution "
                      "with dataset.trial_column") from None
    return Record(t, {sig: get(cols) for sig, cols in mapping.items()}, {"rate": rate})


def column_list(names: Sequence[str], most: int = 40) -> str:
    """A table's column names for a one-line message: all of them, or the first ``most``
    and how many there are."""
    names = [str(n) for n in names]
    if len(names) <= most:
        return ", ".join(names)
    return f"{', '.join(names[:most])}, ... ({len(names)} columns)"


def resolve_columns(columns: dict | None, names: Sequence[str], exclude: Sequence[str] = ()) -> dict[str, list[str]]:
    """Signal -> its column names: ``columns`` maps a signal to a list of names or to one
    glob over the names (``"motor_torque_*"``: the matching columns in the file's order,
    ``exclude`` left out); without ``columns`` columns are grouped by name
    (``group_columns``). A name or glob the table lacks is a BadFile naming what it has."""
    if not columns:
        return group_columns(names, exclude=exclude)
    out = {}
    for sig, spec in columns.items():
        if isinstance(spec, str):
            cols = [n for n in names if fnmatch.fnmatchcase(n, spec) and n not in exclude]
            if not cols:
                raise BadFile(f"has no column matching {spec!r} for signal {sig!r} (columns: {column_list(names)})")
        else:
            cols = list(spec)
            missing = [c for c in cols if c not in names]
            if missing:
                raise BadFile(f"has no column {', '.join(map(repr, missing))} for signal {sig!r} "
                              f"(columns: {column_list(names)})")
        out[sig] = cols
    return out


# ---------------------------------------------------------------------------------------
# One table holding many trials (a trial-id column), streamed in batches
# ---------------------------------------------------------------------------------------
@dataclass
class TableSplit:
    """What a table holding many trials names: ``trial`` the column whose value is the
    execution's id (None: the whole file is one trial), ``constant`` the columns that
    must be constant over a trial's rows, each with the setting that named it
    (``{"anomaly": "label_column"}``; their values go to ``Record.constants``), and
    ``phase`` the column whose changes of value start the phases (``meta['phases']``).
    ``batch_rows`` rows are read at a time."""

    trial: str | None = None
    constant: dict[str, str] = field(default_factory=dict)
    phase: str | None = None
    batch_rows: int = 16384

    def special(self) -> list[str]:
        """The columns this split reads besides time and signals."""
        out = ([self.trial] if self.trial else []) + list(self.constant) + ([self.phase] if self.phase else [])
        return list(dict.fromkeys(out))


def value_key(v: Any) -> str:
    """A cell's value as the text that value maps (``label_values``) and trial ids compare:
    booleans ``true``/``false`` (also from the strings True/FALSE), integral numbers
    without a fraction (``3`` for 3.0), other numbers by repr, strings stripped; an
    empty cell (None, NaN) is ``""``."""
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return ""
        return str(int(f)) if f.is_integer() else repr(f)
    s = str(v).strip()
    return s.lower() if s.lower() in ("true", "false") else s


def _keys(s) -> np.ndarray:
    """``value_key`` of every cell of a pandas Series, vectorised where the type allows."""
    kind = s.dtype.kind
    if kind in "iu":
        return s.to_numpy().astype(str).astype(object)
    if kind == "b":
        return np.where(s.to_numpy(), "true", "false").astype(object)
    if kind == "f":
        v = s.to_numpy(dtype=float)
        out = np.array([value_key(x) for x in v], dtype=object) if not np.all(np.isfinite(v)) else None
        if out is None:
            integral = (v == np.round(v)) & (np.abs(v) < 2.0**53)
            out = np.where(integral, np.where(integral, v, 0).astype(np.int64).astype(str), v.astype(str)).astype(object)
        return out
    return np.array([value_key(x) for x in s.to_numpy(dtype=object)], dtype=object)


def _plain(v: Any) -> Any:
    """A cell as a JSON-safe Python value (numpy scalars unwrapped, NaN None, stamps ISO)."""
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and math.isnan(v):
        return None
    if hasattr(v, "isoformat"):
        return v.isoformat()
    return v


def _csv_layout(path: Path) -> tuple[list[str], str, int]:
    """(column names, delimiter for pandas, lines before the header) of a CSV table, as
    ``read_text`` splits its header line (comma, semicolon, else whitespace)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            skip = 0
            for line in fh:
                s = line.strip()
                if s and not s.startswith(("#", "%")):
                    break
                skip += 1
            else:
                raise BadFile("empty file")
    except OSError as exc:
        raise BadFile(f"cannot be read ({exc.strerror or exc})") from exc
    sep = "," if "," in s else ";" if ";" in s else r"\s+"
    fields = s.split(sep) if sep != r"\s+" else s.split()
    return [f.strip().strip('"') for f in fields], sep, skip


def table_columns(path: Path) -> list[str]:
    """The column names of a Parquet or CSV table, read from its schema or header line
    only (no rows)."""
    path = Path(path)
    if path.suffix.lower() in (".parquet", ".pq"):
        import pyarrow.parquet as pq

        try:
            return [str(n) for n in pq.read_schema(path).names if not str(n).startswith("__index_level_")]
        except Exception as exc:  # pyarrow raises several unrelated types for broken files
            raise BadFile(f"not a readable Parquet file ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})") from exc
    return _csv_layout(path)[0]


class Batch:
    """Rows of a table read together: ``column(c)`` a pandas Series, ``numbers(c)`` its
    float values (and a mask of cells that are not finite numbers, or None). Parquet
    batches stay Arrow data: numeric columns go to numpy without a pandas frame."""

    def __init__(self, frame=None, arrow=None):
        self._frame, self._arrow, self._series = frame, arrow, {}
        self.n = len(frame) if frame is not None else arrow.num_rows

    def __len__(self) -> int:
        return self.n

    def column(self, c: str):
        if self._frame is not None:
            return self._frame[c]
        if c not in self._series:
            self._series[c] = self._arrow.column(c).to_pandas()
            self._series[c].name = c
        return self._series[c]

    def numbers(self, c: str) -> tuple[np.ndarray, np.ndarray | None]:
        if self._arrow is not None:
            import pyarrow as pa

            col = self._arrow.column(c)
            if pa.types.is_floating(col.type) or pa.types.is_integer(col.type) or pa.types.is_boolean(col.type):
                v = np.asarray(col.to_numpy(zero_copy_only=False), dtype=float)  # nulls become NaN
                bad = ~np.isfinite(v)
                return v, (bad if bad.any() else None)
        return _numbers(self.column(c))


def table_batches(path: Path, columns: Sequence[str], batch_rows: int, text: Sequence[str] = ()):
    """The rows of a Parquet or CSV table as Batches of ``batch_rows`` rows (the last one
    shorter), only ``columns`` read: Parquet row group by row group
    (``ParquetFile.iter_batches``), CSV in chunks (pandas); ``text`` columns of a CSV
    are kept as strings. A file that breaks part way is a BadFile naming the row."""
    import pandas as pd

    path = Path(path)
    wanted = set(columns)
    if path.suffix.lower() in (".parquet", ".pq"):
        import pyarrow.parquet as pq

        try:
            # pre_buffer=False: with pyarrow's default pre-buffering, the column chunks read
            # stay cached until the reader ends, i.e. the whole file (measured: 1.1 GB of
            # Arrow memory for a 1 GB file, against 0.19 GB without)
            pf = pq.ParquetFile(path, pre_buffer=False)
            batches = pf.iter_batches(batch_size=batch_rows, columns=list(columns))
        except Exception as exc:
            raise BadFile(f"not a readable Parquet file ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})") from exc
        convert = lambda b: Batch(arrow=b)  # noqa: E731
    else:
        names, sep, skip = _csv_layout(path)
        batches = pd.read_csv(path, sep=sep, skiprows=skip, usecols=lambda c: c.strip().strip('"') in wanted,
                              dtype={c: str for c in text}, chunksize=batch_rows, skipinitialspace=True, engine="c")

        def convert(df):
            df.columns = [str(c).strip().strip('"') for c in df.columns]
            return Batch(frame=df)
    done = 0
    while True:
        try:
            b = next(batches)
        except StopIteration:
            return
        except Exception as exc:  # pandas' ParserError, pyarrow's ArrowInvalid, ...
            raise BadFile(f"cannot be read after row {done} ({type(exc).__name__}: "
                          f"{str(exc).strip().splitlines()[0][:160]})") from exc
        batch = convert(b)
        done += len(batch)
        yield batch


def _numbers(s) -> tuple[np.ndarray, np.ndarray | None]:
    """(float values, None or a per-row 'unreadable' mask) of one column of a batch."""
    import pandas as pd

    if s.dtype.kind in "biuf":
        v = s.to_numpy(dtype=float, na_value=np.nan)
    else:
        v = pd.to_numeric(s, errors="coerce").to_numpy(dtype=float, na_value=np.nan)
    bad = ~np.isfinite(v)
    return v, (bad if bad.any() else None)


def _comparable(s) -> tuple[np.ndarray, bool]:
    """(values to compare row with row, whether they are ``value_key`` texts): integer
    and boolean columns, and float ones without gaps, as they are (cheap); others as keys."""
    kind = s.dtype.kind
    if kind in "iub":
        return s.to_numpy(), False
    if kind == "f":
        v = s.to_numpy()
        if not np.isnan(v).any():
            return v, False
    return _keys(s), True


class _Cell:
    """The first value of a constant column in a trial, and how to compare others with it."""

    __slots__ = ("key", "value", "row", "comp", "is_key")

    def __init__(self, value, row: int, comp, is_key: bool):
        self.value, self.row, self.comp, self.is_key = value, row, comp, is_key
        self.key = comp if is_key else value_key(comp)

    def differs(self, seg: np.ndarray, is_key: bool) -> np.ndarray:
        if is_key == self.is_key:
            return seg != self.comp
        keys = seg if is_key else np.array([value_key(x) for x in seg], dtype=object)
        return keys != self.key


def _describe_cell(s, i: int, row: int) -> str:
    c = s.iloc[i]
    if c is None or (isinstance(c, float) and math.isnan(c)) or c == "":
        return f"an empty cell at row {row}, column {s.name!r}"
    try:
        float(c)
    except (TypeError, ValueError):
        return f"non-numeric cell {c!r} at row {row}, column {s.name!r}"
    return f"non-finite value {c!r} at row {row}, column {s.name!r}"


class _Open:
    """The rows read so far of one trial of a table holding many trials."""

    __slots__ = ("key", "id", "first_row", "last_row", "t", "v", "n", "first", "phases", "last_phase", "seen_phases",
                 "error")

    def __init__(self, key: str, ident: Any, row: int):
        self.key, self.id, self.first_row, self.last_row = key, ident, row, row
        self.t, self.v, self.n = [], [], 0
        self.first: dict[str, _Cell] = {}
        self.phases: list[list] = []  # [name, index of the trial's sample that starts it]
        self.last_phase, self.seen_phases = None, {}
        self.error: str | None = None


def _runs(ids: np.ndarray, is_key: bool) -> tuple[list[int], list[int], list[str]]:
    """(starts, ends, keys) of the runs of equal ids in one batch."""
    n = len(ids)
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]]).tolist()
    ends = starts[1:] + [n]
    keys = [ids[a] if is_key else value_key(ids[a]) for a in starts]
    return starts, ends, keys


def _ids(s) -> tuple[np.ndarray, bool]:
    """The trial ids of a batch as values to compare row with row (``_runs``): numbers
    and booleans as they are, text stripped (an empty cell ``""``)."""
    if s.dtype.kind in "iub" or (s.dtype.kind == "f" and not np.isnan(s.to_numpy()).any()):
        return s.to_numpy(), False
    return s.fillna("").astype(str).str.strip().to_numpy(dtype=object), False


def _arrow_csv_ids(path: Path, trial: str):
    """The trial-id column of a comma- or semicolon-separated CSV as text, one array a
    block, by pyarrow's streaming CSV reader (about 3 times pandas' speed); None where it
    is not such a file."""
    names, sep, skip = _csv_layout(path)
    if sep not in (",", ";"):
        return None
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.csv as pcsv

    reader = pcsv.open_csv(path, read_options=pcsv.ReadOptions(skip_rows=skip),
                           parse_options=pcsv.ParseOptions(delimiter=sep),
                           convert_options=pcsv.ConvertOptions(include_columns=[trial], column_types={trial: pa.string()}))
    return (pc.utf8_trim_whitespace(b.column(0).fill_null("")).to_numpy(zero_copy_only=False) for b in reader)


def _trial_extent(path: Path, trial: str, batch_rows: int) -> tuple[dict[str, int], dict[str, int]]:
    """A first pass over the trial-id column only: (id -> its last row, id -> how many
    separate runs of rows it has). A CSV's ids are read as text, as in the second pass."""
    path = Path(path)

    def scan(arrays):
        last: dict[str, int] = {}
        runs: dict[str, int] = {}
        prev, r0 = None, 0
        for ids in arrays:
            n = len(ids)
            if n == 0:
                continue
            starts, ends, keys = _runs(ids, False)
            for a, b, k in zip(starts, ends, keys):
                if not (a == 0 and k == prev):
                    runs[k] = runs.get(k, 0) + 1
                last[k] = r0 + b - 1
            prev, r0 = keys[-1], r0 + n
        return last, runs

    if path.suffix.lower() not in (".parquet", ".pq"):
        try:
            arrays = _arrow_csv_ids(path, trial)
            if arrays is not None:
                return scan(arrays)
        except Exception:  # an odd header or row: pandas reads the file (and names what is wrong)
            pass
    return scan(_ids(b.column(trial))[0] for b in table_batches(path, [trial], batch_rows, text=[trial]))


def read_table_trials(path: Path, time_column, columns: dict | None, time_unit: str, rate_tolerance: float | None,
                      time_format: str | None, split: TableSplit):
    """The trials of one Parquet or CSV table, streamed: yields a Record per trial (its
    ``suffix`` ``#<id>``; ``constants`` the cells of ``split.constant``; its phases from
    ``split.phase``), a BadPart per trial that cannot be read (a cell that is not a
    finite number in a signal or time column, a constant column that changes within the
    trial, time stamps that go backwards within it) and Notes.

    With ``split.trial`` a first pass reads the trial-id column alone and finds each
    id's last row; the second reads ``batch_rows`` rows at a time (only the columns in
    use) and yields every trial as soon as its last row has been read, so a table whose
    trials are contiguous holds one trial and one batch at a time (and Parquet one row
    group: pyarrow decodes a row group's column chunks whole). The rows of an id that
    reappears after others join its trial, which is held until its last row (a Note
    says so). Rows with an empty id belong to no trial (a BadPart)."""
    path = Path(path)
    names = table_columns(path)
    special = split.special()
    missing = [c for c in special if c not in names]
    if missing:
        raise BadFile(f"has no column {', '.join(map(repr, missing))} (columns: {column_list(names)})")
    tcols = [_time_name(names, c) for c in time_column] if is_time_pair(time_column) else [_time_name(names, time_column)]
    mapping = resolve_columns(columns, names, exclude=tcols + special)
    sig_cols = [c for cols in mapping.values() for c in cols]
    clash = sorted(set(sig_cols) & set(special))
    if clash:
        raise BadFile(f"column {', '.join(map(repr, clash))} is both a signal component and "
                      f"{', '.join(split.constant.get(c, 'the trial or phase column') for c in clash)}")
    read_cols = list(dict.fromkeys(tcols + special + sig_cols))
    last, runs = _trial_extent(path, split.trial, split.batch_rows) if split.trial else ({}, {})
    scattered = [k for k, n in runs.items() if n > 1]
    if scattered:
        eg = ", ".join(f"{k} ({runs[k]} runs)" for k in scattered[:5])
        yield Note(f"the rows of {len(scattered)} trial id(s) in column {split.trial!r} are not contiguous (e.g. "
                   f"{eg}): their rows were joined, each trial held in memory until its last row")
    widths = [len(mapping[s]) for s in mapping]
    open_: dict[str, _Open] = {}
    empty_ids, first_empty = 0, None
    datetime_time = None
    r0 = 0

    def finish(st: _Open):
        if st.error is not None:
            return BadPart(f"#{st.key}", st.error)
        t = np.concatenate(st.t)
        t = on_clock([t])[0][0] if t.dtype.kind == "i" else to_seconds(t, time_unit)
        try:
            rate = check_time(t, rate_tolerance)
        except BadFile as exc:
            # the sample counts from the trial's first row; say the file's row
            return BadPart(f"#{st.key}", f"{exc.reason} (the trial starts at row {st.first_row})")
        v = np.concatenate(st.v)  # a copy: the batches the rows came from are freed
        st.t, st.v = [], []
        signals, j = {}, 0
        for sig, w in zip(mapping, widths):
            signals[sig] = v[:, j:j + w] if len(mapping) == 1 else np.ascontiguousarray(v[:, j:j + w])
            j += w
        meta: dict[str, Any] = {"rate": rate, "rows": [st.first_row, st.last_row]}
        if split.trial:
            ident = _plain(st.id)  # a CSV's ids are read as text: 17 stays 17, run_a stays run_a
            meta["trial_id"] = int(ident) if isinstance(ident, str) and re.fullmatch(r"[+-]?\d+", ident.strip()) else ident
        if split.phase:
            meta["phases"] = [[name, float(t[i])] for name, i in st.phases]
        rec = Record(t, signals, meta, suffix=f"#{st.key}" if split.trial else "")
        rec.constants = {c: _plain(cell.value) for c, cell in st.first.items()}
        return rec

    for batch in table_batches(path, read_cols, split.batch_rows, text=[split.trial] if split.trial else []):
        n = len(batch)
        if n == 0:
            continue
        rows = r0 + 1 + np.arange(n)  # 1-based data rows of the file
        # time: float in time_unit, or int64 nanoseconds (stamp pairs, date-time strings)
        try:
            if datetime_time is None:
                datetime_time = len(tcols) == 1 and time_format is None and batch.column(tcols[0]).dtype.kind == "M"
            if datetime_time:
                ts = batch.column(tcols[0])
                tv, tbad = ts.to_numpy(dtype="datetime64[ns]").astype(np.int64), ts.isna().to_numpy()
                tbad = tbad if tbad.any() else None
            else:
                ns, _ = stamps_of(lambda c: batch.column(c).astype(str).tolist(), names, time_column, time_unit,
                                  time_format, rows.tolist())
                tv, tbad = (ns, None) if ns is not None else batch.numbers(tcols[0])
        except BadFile as exc:
            raise BadFile(f"{exc.reason} (rows are counted from the first data row)") from None
        vals = np.empty((n, len(sig_cols)))
        bad = np.zeros(n, bool) if tbad is None else tbad.copy()
        for k, c in enumerate(sig_cols):
            vals[:, k], b = batch.numbers(c)
            if b is not None:
                bad |= b
        consts = {c: _comparable(batch.column(c)) for c in split.constant}
        phase = _comparable(batch.column(split.phase)) if split.phase else None
        if split.trial:
            id_col = batch.column(split.trial)
            starts, ends, keys = _runs(*_ids(id_col))
        else:
            id_col, starts, ends, keys = None, [0], [n], [""]
        for a, b, key in zip(starts, ends, keys):
            if id_col is not None and key == "":
                empty_ids += b - a
                first_empty = first_empty or int(rows[a])
                continue
            st = open_.get(key)
            if st is None:
                st = open_[key] = _Open(key, id_col.iloc[a] if id_col is not None else None, int(rows[a]))
            if st.error is None and bad[a:b].any():
                i = a + int(np.argmax(bad[a:b]))
                if tbad is not None and tbad[i]:
                    st.error = _describe_cell(batch.column(tcols[0]), i, int(rows[i]))
                else:
                    col = next(c for k, c in enumerate(sig_cols) if not np.isfinite(vals[i, k]))
                    st.error = _describe_cell(batch.column(col), i, int(rows[i]))
            if st.error is None:
                for c, (comp, is_key) in consts.items():
                    if c not in st.first:
                        st.first[c] = _Cell(batch.column(c).iloc[a], int(rows[a]), comp[a], is_key)
                    cell = st.first[c]
                    diff = cell.differs(comp[a:b], is_key)
                    if diff.any():
                        i = a + int(np.argmax(diff))
                        st.error = (f"column {c!r} (dataset.{split.constant[c]}) is not constant within the trial "
                                    f"({_plain(cell.value)!r} at row {cell.row}, {_plain(batch.column(c).iloc[i])!r} "
                                    f"at row {int(rows[i])})")
                        break
            if st.error is not None:
                st.t, st.v = [], []  # a trial that will be skipped keeps no data
            else:
                if phase is not None:
                    comp, is_key = phase
                    seg = comp[a:b]
                    first_change = st.last_phase is None or (seg[0] if is_key else value_key(seg[0])) != st.last_phase
                    change = np.flatnonzero(np.r_[first_change, seg[1:] != seg[:-1]])
                    for i in change.tolist():
                        name = seg[i] if is_key else value_key(seg[i])
                        count = st.seen_phases[name] = st.seen_phases.get(name, 0) + 1
                        st.phases.append([name if count == 1 else f"{name}#{count}", st.n + i])
                    st.last_phase = seg[-1] if is_key else value_key(seg[-1])
                st.t.append(tv[a:b])
                st.v.append(vals[a:b])
                st.n += b - a
            st.last_row = int(rows[b - 1])
            if id_col is not None and last.get(key) == r0 + b - 1:
                yield finish(open_.pop(key))
        r0 += n
    if r0 == 0:
        raise BadFile("empty file (no rows)")
    for key in list(open_):
        yield finish(open_.pop(key))
    if empty_ids:
        yield BadPart("", f"{empty_ids} row(s) with an empty {split.trial!r} cell (first at row {first_empty}) belong "
                          "to no trial and were left out")


def iter_table(path: Path, time_column, columns: dict | None, time_unit: str, rate_tolerance: float | None,
               time_format: str | None = None, split: TableSplit | None = None):
    """The trials of one table file: ``read_table``'s one Record where the file is one
    trial and no column names labels, kinds, meta or phases (``split`` None), else
    ``read_table_trials``' stream."""
    if split is None:
        yield read_table(path, time_column, columns, time_unit, rate_tolerance, time_format)
        return
    yield from read_table_trials(path, time_column, columns, time_unit, rate_tolerance, time_format, split)


# ---------------------------------------------------------------------------------------
# UR RTDE (ur_rtde's RTDEReceiveInterface data recorder)
# ---------------------------------------------------------------------------------------
#: RTDE output name -> signal name; other recorded outputs keep their RTDE names
RTDE_SIGNALS = {
    "actual_q": "q",
    "actual_qd": "dq",
    "actual_qdd": "ddq",
    "actual_current": "current",
    "actual_TCP_pose": "pose_B_E",
    "actual_TCP_speed": "twist_B",
    "actual_TCP_force": "wrench_B",
    "ft_raw_wrench": "ft_E",
}


def rotvec_pose_to_quat(p: np.ndarray) -> np.ndarray:
    """(N, 6) position + rotation vector (UR's axis-angle) -> (N, 7) position + (x, y, z, w)."""
    q = continuous_quaternions(Rotation.from_rotvec(p[:, 3:6]).as_quat())
    return np.hstack([p[:, :3], q])


def read_rtde(path: Path, time_unit: str, rate_tolerance: float | None) -> Record:
    """UR RTDE CSV: ``timestamp`` (s, controller clock) and outputs as ``name_0..k``.
    ``actual_TCP_pose`` (rotation vector) becomes ``pose_B_E`` with a quaternion;
    ``actual_TCP_force`` (base-frame axes) becomes ``wrench_B``."""
    table = read_text(path, header=True)
    if "timestamp" not in table.names:
        raise BadFile(f"has no 'timestamp' column, so it is not an RTDE recording (columns: {', '.join(table.names[:8])}, ...)")
    t = to_seconds(table.floats(["timestamp"])[:, 0], time_unit)
    rate = check_time(t, rate_tolerance, lines=table.lines)
    signals = {}
    for base, cols in group_columns(table.names, exclude=["timestamp"]).items():
        v = table.floats(cols)
        if base == "actual_TCP_pose":
            if v.shape[1] != 6:
                raise BadFile(f"actual_TCP_pose has {v.shape[1]} columns, expected 6")
            v = rotvec_pose_to_quat(v)
        signals[RTDE_SIGNALS.get(base, base)] = v
    return Record(t, signals, {"rate": rate})


# ---------------------------------------------------------------------------------------
# libfranka robot states (CSV or JSON)
# ---------------------------------------------------------------------------------------
#: franka::RobotState field -> signal name; other numeric fields keep their names
FRANKA_SIGNALS = {
    "q": "q",
    "dq": "dq",
    "tau_J": "tau",
    "tau_ext_hat_filtered": "tau_ext",
    "O_F_ext_hat_K": "wrench_B",
    "O_T_EE": "pose_B_E",
}


def column_major_to_pose(m: np.ndarray) -> np.ndarray:
    """(N, 16) column-major homogeneous transforms (libfranka's O_T_EE) -> (N, 7) poses."""
    T = m.reshape(-1, 4, 4).transpose(0, 2, 1)
    if not np.allclose(T[:, 3, :], [0, 0, 0, 1], atol=1e-6):
        raise BadFile("O_T_EE is not a 4x4 homogeneous transform in column-major order (its bottom row is not 0 0 0 1)")
    q = continuous_quaternions(Rotation.from_matrix(T[:, :3, :3]).as_quat())
    return np.hstack([T[:, :3, 3], q])


def _franka_signals(fields: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    out = {}
    for name, v in fields.items():
        if name == "O_T_EE":
            if v.shape[1] != 16:
                raise BadFile(f"O_T_EE has {v.shape[1]} values, expected 16")
            v = column_major_to_pose(v)
        out[FRANKA_SIGNALS.get(name, name)] = v
    return out


def _franka_states(text: str) -> list[dict]:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as whole:
        doc = []
        for n, line in enumerate(text.splitlines(), 1):  # one state per line, as printed by a control loop
            if not line.strip():
                continue
            try:
                doc.append(json.loads(line))
            except json.JSONDecodeError:
                raise BadFile(f"not JSON: {whole.msg} (line {whole.lineno}), and line {n} is not a JSON object either") from None
    if isinstance(doc, dict):
        doc = doc.get("states", [doc])
    if not isinstance(doc, list) or not all(isinstance(s, dict) for s in doc):
        raise BadFile("JSON must be a list of robot-state objects, {\"states\": [...]}, or one object per line")
    if not doc:
        raise BadFile("empty file (no robot states)")
    return doc


def read_franka(path: Path, time_column: str | None, time_unit: str, rate_tolerance: float | None) -> Record:
    """libfranka states: JSON (as ``operator<<`` of franka::RobotState prints them: a
    list, ``{"states": [...]}`` or one object per line) or CSV with ``q_0..6`` style
    columns. ``time`` is libfranka's Duration, in ms unless ``time_unit`` says otherwise."""
    path = Path(path)
    tname = "time" if time_column is None else time_column
    if path.suffix.lower() in (".json", ".jsonl"):
        if not isinstance(tname, str):
            raise ConfigError(f"time_column={tname!r}: JSON robot states name their fields; give the time field's name")
        try:
            text = path.read_text(encoding="utf-8", errors="replace")
        except OSError as exc:
            raise BadFile(f"cannot be read ({exc.strerror or exc})") from exc
        if not text.strip():
            raise BadFile("empty file")
        states = _franka_states(text)
        first = states[0]
        if tname not in first:
            raise BadFile(f"robot states have no {tname!r} field (fields: {', '.join(list(first)[:10])})")
        keys = [k for k, v in first.items() if _numeric_field(v)]
        fields = {k: [] for k in keys}
        for i, s in enumerate(states):
            for k in keys:
                v = s.get(k)
                if v is None:
                    raise BadFile(f"state {i} has no field {k!r}")
                a = np.atleast_1d(np.asarray(v, dtype=object))
                want = len(fields[k][0]) if fields[k] else a.size
                if a.size != want:
                    raise BadFile(f"ragged states: state {i} has {a.size} values in {k!r}, expected {want}")
                try:
                    fields[k].append(a.astype(float))
                except (TypeError, ValueError):
                    raise BadFile(f"non-numeric value in {k!r} of state {i}") from None
        arrays = {k: np.array(v, dtype=float).reshape(len(states), -1) for k, v in fields.items()}
        for k, a in arrays.items():
            if not np.all(np.isfinite(a)):
                raise BadFile(f"non-finite value in {k!r} of state {int(np.argmax(~np.isfinite(a).all(axis=1)))}")
        t = to_seconds(arrays.pop(tname)[:, 0], time_unit)
        rate = check_time(t, rate_tolerance)
        return Record(t, _franka_signals(arrays), {"rate": rate})
    table = read_text(path, header=True)
    tname = _time_name(table.names, tname)
    t = to_seconds(table.floats([tname])[:, 0], time_unit)
    rate = check_time(t, rate_tolerance, lines=table.lines)
    fields = {base: table.floats(cols) for base, cols in group_columns(table.names, exclude=[tname]).items()}
    return Record(t, _franka_signals(fields), {"rate": rate})


def _numeric_field(v) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float)):
        return True
    return isinstance(v, list) and bool(v) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)


# ---------------------------------------------------------------------------------------
# UCI Robot Execution Failures
# ---------------------------------------------------------------------------------------
UCI_ROWS = 15
#: UCI classes of nominal executions (lp1, lp2, lp4, lp5 say "normal"; lp3 says "ok")
UCI_SUCCESS = ("normal", "ok")


def _integer_row(s: str) -> bool:
    fields = s.split()
    return bool(fields) and all(re.fullmatch(r"[+-]?\d+", f) for f in fields)


def uci_not_data(text: str) -> str | None:
    """Why ``text`` is not a UCI data file, judged by its content, or None. A data file
    is blocks of a class-name line and rows of integers, so most of its lines are rows
    of integers; a description (the data set's ``robot.names`` or a readme) is prose."""
    lines = [s.strip() for s in text.splitlines() if s.strip()]
    if not lines:
        return None  # an empty data file: read_uci names it as such
    rows = sum(_integer_row(s) for s in lines)
    if rows == 0 or rows < len(lines) / 2:
        first = lines[0] if len(lines[0]) <= 60 else lines[0][:57] + "..."
        return (f"not UCI data by its content: {rows} of {len(lines)} lines are rows of integers (a UCI file is "
                f"blocks of a class-name line and {UCI_ROWS} rows of 6 integers); it begins {first!r}")
    return None


def read_uci(path: Path, period: float) -> tuple[list[Record], list[tuple[str, str]]]:
    """Blocks of a class-name line and 15 rows of six integers (Fx Fy Fz Tx Ty Tz, raw
    sensor values), ``period`` seconds apart. Returns the readable blocks and
    (``#k``, reason) for the others: one bad block does not spoil its file."""
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise BadFile(f"cannot be read ({exc.strerror or exc})") from exc
    why = uci_not_data(text)
    if why:
        raise NotData(why)
    blocks: list[tuple[int, str, list[tuple[int, str]]]] = []
    for n, raw in enumerate(text.splitlines(), 1):
        s = raw.strip()
        if not s:
            continue
        if not _is_number(s.split()[0]):
            blocks.append((n, s, []))
        elif not blocks:
            raise BadFile(f"line {n}: data before the first class-name line")
        else:
            blocks[-1][2].append((n, s))
    if not blocks:
        raise BadFile("empty file (no class-name line)")
    records, bad = [], []
    for k, (n, cls, rows) in enumerate(blocks):
        try:
            if len(rows) != UCI_ROWS:
                raise BadFile(f"block {cls!r} at line {n} has {len(rows)} rows, expected {UCI_ROWS}")
            values = []
            for ln, s in rows:
                f = s.split()
                if len(f) != 6:
                    raise BadFile(f"ragged rows: line {ln} has {len(f)} values, expected 6 (Fx Fy Fz Tx Ty Tz)")
                try:
                    values.append([int(x) for x in f])
                except ValueError:
                    raise BadFile(f"line {ln}: non-integer value in {s!r}") from None
        except BadFile as exc:
            bad.append((f"#{k}", exc.reason))
            continue
        t = np.arange(UCI_ROWS) * float(period)
        records.append(Record(t, {"wrench_B": np.array(values, float)}, {"class": cls, "line": n, "rate": 1.0 / period},
                              suffix=f"#{k}", label=cls))
    return records, bad


# ---------------------------------------------------------------------------------------
# ROS 1 and ROS 2 bags (through rosbags)
# ---------------------------------------------------------------------------------------
WRENCH = "geometry_msgs/msg/WrenchStamped"
JOINTS = "sensor_msgs/msg/JointState"
POSE = "geometry_msgs/msg/PoseStamped"
#: message type -> default signal name(s)
BAG_DEFAULTS = {WRENCH: "wrench_B", JOINTS: ["q", "dq", "tau"], POSE: "pose_B_E"}


def is_ros2_bag(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def _short(msgtype: str) -> str:
    return msgtype.split("/")[-1]


#: geometry messages read as flat vectors: attribute groups in order (a Pose: position then
#: orientation x y z w; a Twist: linear then angular; a Wrench: force then torque)
_GROUPS = (("position", "orientation"), ("linear", "angular"), ("force", "torque"))


def field_values(msg, path: str) -> list[float]:
    """The numbers at ``path`` (dotted attribute names, e.g. ``twist`` or
    ``pose.position``) of a deserialised message: a number gives one value, a Vector3 or
    Point three, a Quaternion four (x y z w), a Pose seven, a Twist or Wrench six (linear
    or force first), an array its elements. KeyError names the first missing field."""
    obj = msg
    for name in path.split("."):
        if not hasattr(obj, name):
            fields = [f for f in getattr(type(obj), "__dataclass_fields__", {}) if not f.startswith("_")]
            raise KeyError(f"no field {name!r} in {path!r} (fields there: {', '.join(fields) or 'none'})")
        obj = getattr(obj, name)
    return _flatten(obj, path)


def _flatten(obj, path: str) -> list[float]:
    if isinstance(obj, (bool, int, float, np.integer, np.floating)):
        return [float(obj)]
    if isinstance(obj, np.ndarray) or isinstance(obj, (list, tuple)):
        return [float(x) for x in np.asarray(obj, float).ravel()]
    for group in _GROUPS:
        if all(hasattr(obj, g) for g in group):
            return [x for g in group for x in _flatten(getattr(obj, g), path)]
    if all(hasattr(obj, c) for c in "xyz"):
        return [float(obj.x), float(obj.y), float(obj.z)] + ([float(obj.w)] if hasattr(obj, "w") else [])
    raise KeyError(f"field {path!r} is a {type(obj).__name__}, not numbers (name a numeric field inside it)")


def read_rosbag(path: Path, topics: dict | None, stamp: str, rate_tolerance: float | None) -> Record:
    """One bag (a ROS 1 ``.bag`` file or a ROS 2 bag folder): the chosen topics of
    type WrenchStamped (-> force then torque), JointState (-> position, velocity,
    effort) and PoseStamped (-> position + quaternion), joined on time.

    ``topics`` maps topic -> signal name (a list of up to three names for a
    JointState; null drops a field), or, for a message of any type, a map of signal name
    -> field path (``field_values``; e.g. a ``baxter_core_msgs/EndpointState`` topic as
    ``{pose_B_E: pose, twist_B: twist}``); None takes every topic of a supported type
    under its default name. Message types are read from the definitions the bag stores
    (a ROS 1 bag always does), else from ROS 2 Humble's; a type found in neither is
    reported with its topic. ``stamp`` ``header`` uses the messages' header stamps,
    ``receive`` the bag's record times."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - rosbags is a declared dependency
        raise ConfigError("reading ROS bags needs the rosbags package: pip install rosbags") from exc

    try:
        reader = AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises its own error types per bag version
        raise BadFile(f"not a readable ROS bag ({type(exc).__name__}: {str(exc).splitlines()[0][:120] if str(exc) else ''})") from exc
    try:
        by_topic = {c.topic: c for c in reader.connections}
        available = ", ".join(f"{t} ({_short(c.msgtype)})" for t, c in sorted(by_topic.items())) or "none"
        if topics is None:
            chosen = {t: BAG_DEFAULTS[c.msgtype] for t, c in by_topic.items() if c.msgtype in BAG_DEFAULTS}
            if not chosen:
                raise BadFile(f"has no WrenchStamped, JointState or PoseStamped topic (topics: {available})")
            for typ in BAG_DEFAULTS:
                same = sorted(t for t in chosen if by_topic[t].msgtype == typ)
                if len(same) > 1:
                    raise BadFile(f"has {len(same)} {_short(typ)} topics ({', '.join(same)}); choose with dataset.topics")
        else:
            chosen = {}
            for topic, names in topics.items():
                if topic not in by_topic:
                    raise BadFile(f"has no topic {topic!r} (topics: {available})")
                typ = by_topic[topic].msgtype
                if typ not in BAG_DEFAULTS and not isinstance(names, dict):
                    raise BadFile(f"topic {topic!r} is a {typ}; supported by name: WrenchStamped, JointState, "
                                  "PoseStamped; any type with a map of signal -> field path, e.g. {twist_B: twist}")
                chosen[topic] = BAG_DEFAULTS[typ] if names is None else names
        undefined = [t for t in chosen if by_topic[t].msgtype not in reader.typestore.types]
        if undefined:
            t = undefined[0]
            raise BadFile(f"topic {t}: message type {by_topic[t].msgtype} is defined neither in the bag nor in "
                          "ROS 2 Humble's packages")
        conns = [by_topic[t] for t in chosen]
        stamps: dict[str, list[int]] = {t: [] for t in chosen}
        values: dict[str, list] = {t: [] for t in chosen}
        frames: dict[str, str] = {}
        joint_names: dict[str, list[str]] = {}
        for conn, t_rec, raw in reader.messages(connections=conns):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:  # rosbags' own error types
                raise BadFile(f"topic {conn.topic}: message {len(values[conn.topic])} does not deserialise as "
                              f"{conn.msgtype} ({str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__})"
                              ) from None
            topic = conn.topic
            header = getattr(msg, "header", None)
            frames.setdefault(topic, header.frame_id if header is not None else "")
            if stamp == "header":
                if header is None:
                    raise BadFile(f"topic {topic}: {_short(conn.msgtype)} messages have no header; "
                                  "set dataset.stamp=receive")
                stamps[topic].append(int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec))
            else:
                stamps[topic].append(int(t_rec))
            if isinstance(chosen[topic], dict):
                try:
                    values[topic].append([field_values(msg, path) for path in chosen[topic].values()])
                except KeyError as exc:
                    raise BadFile(f"topic {topic} ({_short(conn.msgtype)}): {exc.args[0]}") from None
            else:
                values[topic].append(_message_values(conn.msgtype, msg, topic, len(values[topic]), joint_names))
    finally:
        reader.close()

    empty = [t for t in chosen if not stamps[t]]
    if empty:
        raise BadFile(f"topic {', '.join(empty)} has no messages")
    if stamp == "header":
        zero = [t for t in chosen if not any(stamps[t])]
        if zero:
            raise BadFile(f"topic {', '.join(zero)} has header stamps of zero; set dataset.stamp=receive")
    origin = min(s[0] for s in stamps.values())  # subtract in integer ns: unix time in float loses µs
    sources = []
    for topic, names in chosen.items():
        t = (np.array(stamps[topic], dtype=np.int64) - origin) * 1e-9
        rate = check_time(t, rate_tolerance, where=f"topic {topic}")
        sigs = {}
        if isinstance(names, dict):
            for k, sig in enumerate(names):
                try:
                    part = np.array([m[k] for m in values[topic]], dtype=float)
                except ValueError:
                    raise BadFile(f"topic {topic}: field {names[sig]!r} changes its length between messages") from None
                if names[sig].split(".")[-1] in ("pose", "orientation") and part.shape[1] in (4, 7):
                    part[:, -4:] = continuous_quaternions(part[:, -4:])
                sigs[sig] = part
            sources.append(Source(topic, t, sigs, rate))
            continue
        v = np.array(values[topic], dtype=float)
        if by_topic[topic].msgtype == JOINTS:
            names = [names] if isinstance(names, str) else list(names)
            for k, sig in enumerate(names[:3]):
                part = v[:, k]
                if sig is None:
                    continue
                missing = np.isnan(part).all(axis=1)
                if missing.all():
                    continue  # the driver does not publish this field (e.g. no effort)
                if missing.any():
                    field_name = ("position", "velocity", "effort")[k]
                    raise BadFile(f"topic {topic}: {int(missing.sum())} of {len(part)} messages have no {field_name}")
                sigs[sig] = part
        else:
            if not isinstance(names, str):
                raise ConfigError(f"dataset.topics[{topic!r}]: a {_short(by_topic[topic].msgtype)} topic gives one signal; got {names!r}")
            if by_topic[topic].msgtype == POSE:
                v = v.copy()
                v[:, 3:7] = continuous_quaternions(v[:, 3:7])
            sigs[names] = v
        sources.append(Source(topic, t, sigs, rate))
    t, signals, meta = join(sources, where="")
    if topics is None:  # what the defaults could not read: listed in the dataset's summary
        meta["unread_topics"] = {tp: c.msgtype for tp, c in sorted(by_topic.items()) if tp not in chosen}
    meta["topics"] = {s: src.name for src in sources for s in src.signals}
    meta["frames"] = {s: frames[src.name] for src in sources for s in src.signals}
    if joint_names:
        meta["joint_names"] = next(iter(joint_names.values()))
    meta["rate"] = max(src.rate for src in sources)
    return Record(t, signals, meta)


def _message_values(msgtype: str, msg, topic: str, index: int, joint_names: dict) -> Any:
    if msgtype == WRENCH:
        f, m = msg.wrench.force, msg.wrench.torque
        return [f.x, f.y, f.z, m.x, m.y, m.z]
    if msgtype == POSE:
        p, o = msg.pose.position, msg.pose.orientation
        return [p.x, p.y, p.z, o.x, o.y, o.z, o.w]
    names = list(msg.name)
    first = joint_names.setdefault(topic, names)
    if names != first:
        if sorted(names) != sorted(first):
            raise BadFile(f"message {index} on {topic} names joints {names}, the first named {first}")
        order = [names.index(n) for n in first]
    else:
        order = list(range(len(first)))
    out = []
    for field_name in ("position", "velocity", "effort"):
        arr = np.asarray(getattr(msg, field_name), dtype=float)
        if arr.size == 0:
            out.append([math.nan] * len(first))
        elif arr.size != len(first):
            raise BadFile(f"message {index} on {topic} has {arr.size} {field_name} values for {len(first)} joints")
        else:
            out.append(arr[order].tolist())
    return out
