"""Dataset ``recorded``: trials from logs recorded on real robots, described by config.

Layouts and formats (``format``):

- ``table``: one Parquet or CSV file per trial, a time column and one column per signal
  component (``wrench_B[0]``, ``q_3``, ... or mapped by ``columns``).
- ``folder``: one folder per trial holding delimited text files, each starting with a
  time column; ``files`` maps file-name globs to signals, columns and units; the files
  are joined on time. ``phases_file`` names a per-trial file of phase start times.
- ``rosbag`` (ROS 1 ``.bag`` files, ROS 2 bag folders), ``rtde`` (UR RTDE CSV),
  ``franka`` (libfranka states as CSV or JSON), ``uci`` (UCI Robot Execution Failures).

Labels come from the manifest, else from ``label_map`` (regular expressions over the
trial's name and its parent folders; for UCI over the class name), else from
``default_label``. A manifest (CSV with a ``trial`` column and optional ``label``,
``onset``, ``split``, ``start``, ``stop`` and further columns, which go into meta)
also cuts time windows out of a file: one trial per row.

Bad files are skipped and reported (``skipped_``, one logged summary), or stop the load
with ``strict``. Time in trials is seconds from the trial's first sample; sample rates
are read from the data (``meta['rate']``, Hz).
"""
from __future__ import annotations

import csv
import fnmatch
import json
import logging
import math
import os
import re
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path
from typing import Any

import numpy as np

from framework.errors import ConfigError, CorruptFileError
from framework.interfaces import Dataset
from framework.params import one_of, optional, positive
from framework.trial import Trial, is_success
from plugins.datasets import importers as imp
from plugins.datasets.importers import BadFile

log = logging.getLogger(__name__)

FORMATS = ("auto", "table", "folder", "rosbag", "rtde", "franka", "uci")
#: what ``label_from`` may name (or an integer: one component of the relative path)
LABEL_FROM = ("path", "name", "folder", "class")
DEFAULT_PATTERNS = {
    "table": ["*.parquet", "*.csv"],
    "folder": ["*"],
    "rosbag": ["*"],
    "rtde": ["*.csv"],
    "franka": ["*.json", "*.jsonl", "*.csv"],
    "uci": ["*.data", "*.txt"],
}
UCI_PERIOD = 0.021  # s; 15 samples over the 315 ms observation window of the UCI description
FILE_KEYS = ("signal", "columns", "units", "optional")
MANIFEST_FIELDS = ("trial", "label", "onset", "split", "start", "stop")
#: table layout: the settings that name one column each (meta_columns names several)
TABLE_COLUMN_KEYS = ("trial_column", "label_column", "kind_column", "phase_column")


@dataclass
class FileSpec:
    """One ``files`` entry of the folder layout: a glob and the signals it gives."""

    pattern: str
    entries: list[dict]
    optional: bool = False


@dataclass
class ManifestRow:
    line: int
    key: str
    label: str | None = None
    onset: float | None = None
    split: str | None = None
    start: float | None = None
    stop: float | None = None
    extra: dict = field(default_factory=dict)
    error: str | None = None
    base: str = ""  # the trial file or folder the row names
    suffix: str = ""  # "#k": one block of a multi-trial (UCI) file


def _string_list(v) -> bool:
    return isinstance(v, (list, tuple)) and all(isinstance(x, str) and x for x in v)


class Recorded(Dataset):
    """Trials read from a file or folder of robot logs (see the module docstring and
    docs/recorded.md). Parameters are documented in conf/dataset/recorded.yaml."""

    param_rules = {
        "format": one_of(*FORMATS),
        "label_from": lambda v: None if v is None or v in LABEL_FROM or (isinstance(v, int) and not isinstance(v, bool))
        else f"null, one of {', '.join(LABEL_FROM)}, or an integer (a component of the relative path: 0 the "
             "topmost folder, -1 the trial itself, -2 its folder)",
        "time_format": lambda v: None if v is None or (isinstance(v, str) and v) else
        "null, ISO8601 or a strftime format such as '%Y-%m-%d %H:%M:%S.%f'",
        "time_unit": optional(one_of(*imp.TIME_UNITS)),
        "stamp": one_of("header", "receive"),
        "period": optional(positive),
        "rate_tolerance": optional(positive),
        "strict": one_of(True, False),
    }

    def __init__(self, path: str | None = None, format: str = "auto", pattern: str | list[str] | None = None,
                 manifest: str | None = None, label_map: dict | None = None, default_label: str | None = None,
                 label_from: str | int | None = None,
                 time_column: str | int | list | None = None, time_unit: str | None = None,
                 time_format: str | None = None, columns: dict | None = None,
                 files: dict | None = None, phases_file: str | None = None, units: dict | None = None,
                 topics: dict | None = None, stamp: str = "header", period: float | None = None,
                 rate_tolerance: float | None = 0.25, strict: bool = False,
                 trial_column: str | None = None, label_column: str | None = None, label_values: dict | None = None,
                 kind_column: str | None = None, kind_values: dict | None = None, phase_column: str | None = None,
                 meta_columns: list[str] | None = None):
        self._store_params(locals())

    # -- configuration checks -------------------------------------------------------------
    @property
    def _where(self) -> str:
        return f"dataset {self.plugin_name or 'recorded'}"

    def _validate_extra(self) -> None:
        self.check_settings()
        if self.path is None or str(self.path) == "":
            raise ConfigError(f"{self._where}: path is not set; give the file or folder of recorded trials, "
                              "e.g. dataset.path=/data/my_logs")
        if not Path(self.path).exists():
            raise ConfigError(f"{self._where}: path {self.path} does not exist")
        if self.manifest is not None and not self._manifest_path().is_file():
            raise ConfigError(f"{self._where}: manifest {self._manifest_path()} does not exist")

    def check_settings(self) -> None:
        """Every parameter check that needs no files (replay uses these settings on
        another machine, where ``path`` may not exist)."""
        w = self._where
        for name, rule in self.param_rules.items():
            allowed = rule(getattr(self, name))
            if allowed is not None:
                raise ConfigError(f"{w}: {name}={getattr(self, name)!r} is invalid; allowed: {allowed}")
        if self.pattern is not None and not (isinstance(self.pattern, str) or _string_list(self.pattern)):
            raise ConfigError(f"{w}: pattern={self.pattern!r} is invalid; allowed: a glob or a list of globs")
        tc = self.time_column

        def one(c) -> bool:
            return (isinstance(c, str) and c) or (isinstance(c, int) and not isinstance(c, bool) and c >= 0)
        if tc is not None and not (one(tc) or (imp.is_time_pair(tc) and all(one(c) for c in tc))):
            raise ConfigError(f"{w}: time_column={tc!r} is invalid; allowed: a column name, a position >= 0, "
                              "a pair [seconds, nanoseconds] of them, or null")
        if imp.is_time_pair(tc) and self.time_format is not None:
            raise ConfigError(f"{w}: time_column={list(tc)!r} (seconds and nanoseconds) and time_format="
                              f"{self.time_format!r} exclude each other; allowed: one of them")
        for name in ("manifest", "default_label", "phases_file"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, str) and v):
                raise ConfigError(f"{w}: {name}={v!r} is invalid; allowed: a non-empty string or null")
        self._label_patterns()
        if self.columns is not None:
            if not isinstance(self.columns, dict) or not all(
                    (_string_list(v) and v) or (isinstance(v, str) and v) for v in self.columns.values()):
                raise ConfigError(f"{w}: columns must map signal names to lists of column names or to one glob "
                                  f"over the names (e.g. {{tau: 'motor_torque_*'}}), got {self.columns!r}")
        self._check_column_settings()
        if self.units is not None:
            if not isinstance(self.units, dict):
                raise ConfigError(f"{w}: units must map signal names to units, got {self.units!r}")
            for sig, spec in self.units.items():
                for u in spec if isinstance(spec, (list, tuple)) else [spec]:
                    imp.unit_factor(u, f"{w}: units[{sig!r}]")
        if self.topics is not None:
            if not isinstance(self.topics, dict):
                raise ConfigError(f"{w}: topics must map topic names to signal names, got {self.topics!r}")
            for topic, names in self.topics.items():
                ok = names is None or isinstance(names, str) or (
                    isinstance(names, (list, tuple)) and 0 < len(names) <= 3
                    and all(n is None or isinstance(n, str) for n in names)) or (
                    isinstance(names, dict) and len(names) > 0
                    and all(isinstance(k, str) and k and isinstance(v, str) and v for k, v in names.items()))
                if not ok:
                    raise ConfigError(f"{w}: topics[{topic!r}]={names!r} is invalid; allowed: a signal name, "
                                      "for a JointState a list of up to 3 names [position, velocity, effort], "
                                      "or for any message a map of signal name -> field path, e.g. {twist_B: twist}")
        specs = self._file_specs()
        if self._fmt == "folder" and not specs:
            raise ConfigError(f"{w}: format folder needs files: a map of file-name glob -> "
                              "{signal, columns, units}, e.g. files={'wrench*.txt': {signal: wrench_B}}")

    def _label_patterns(self) -> list[tuple[re.Pattern, str]]:
        if self.label_map is None:
            return []
        # a list of [regex, label] pairs is accepted too: Hydra's override grammar
        # cannot quote dict keys, and regexes need characters such as ^ and $
        if isinstance(self.label_map, dict):
            pairs = list(self.label_map.items())
        elif isinstance(self.label_map, (list, tuple)) and all(
                isinstance(p, (list, tuple)) and len(p) == 2 for p in self.label_map):
            pairs = [tuple(p) for p in self.label_map]
        else:
            raise ConfigError(f"{self._where}: label_map must map regular expressions to labels (a dict, or a list of "
                              f"[regex, label] pairs), got {self.label_map!r}")
        out = []
        for pattern, label in pairs:
            try:
                rx = re.compile(str(pattern))
            except re.error as exc:
                raise ConfigError(f"{self._where}: label_map pattern {pattern!r} is not a regular expression ({exc})") from None
            if not isinstance(label, str) or not label:
                raise ConfigError(f"{self._where}: label_map[{pattern!r}]={label!r} is invalid; allowed: a label")
            out.append((rx, label))
        return out

    # -- a table holding many trials: trial, label, kind, phase and meta columns ---------
    def _column_settings(self) -> dict[str, str]:
        """setting -> column of the table-layout options that name columns (set ones only)."""
        out = {k: getattr(self, k) for k in TABLE_COLUMN_KEYS if getattr(self, k) is not None}
        for c in self.meta_columns or []:
            out.setdefault(f"meta_columns[{c!r}]", c)
        return out

    def _check_column_settings(self) -> None:
        w = self._where
        for name in TABLE_COLUMN_KEYS:
            v = getattr(self, name)
            if v is not None and not (isinstance(v, str) and v):
                raise ConfigError(f"{w}: {name}={v!r} is invalid; allowed: a column name or null")
        mc = self.meta_columns
        if mc is not None and not _string_list(mc):
            raise ConfigError(f"{w}: meta_columns={mc!r} is invalid; allowed: a list of column names or null")
        for name, column in (("label_values", "label_column"), ("kind_values", "kind_column")):
            if getattr(self, name) is not None and getattr(self, column) is None:
                raise ConfigError(f"{w}: {name} maps the values of {column}, which is not set; set "
                                  f"dataset.{column} or leave {name} null")
            self._value_map(name)
        named = self._column_settings()
        seen: dict[str, str] = {}
        for setting, col in named.items():
            if col in seen:
                raise ConfigError(f"{w}: column {col!r} is named by both {seen[col]} and {setting}; allowed: one role "
                                  "per column")
            seen[col] = setting
        if named and self.format not in ("auto", "table"):
            raise ConfigError(f"{w}: {', '.join(named)} apply to the table layout only, not format {self.format}; "
                              "allowed: format table or auto")

    def _value_map(self, name: str) -> dict[str, str] | None:
        """``label_values`` / ``kind_values`` as value key -> label (``imp.value_key``:
        booleans true/false, integral numbers without a fraction): a mapping, or a list of
        [value, label] pairs (Hydra's command line)."""
        m = getattr(self, name)
        if m is None:
            return None
        if isinstance(m, dict):
            pairs = list(m.items())
        elif isinstance(m, (list, tuple)) and all(isinstance(p, (list, tuple)) and len(p) == 2 for p in m):
            pairs = [tuple(p) for p in m]
        else:
            raise ConfigError(f"{self._where}: {name} must map column values to labels (e.g. {{false: success, true: "
                              f"failure}}, or a list of [value, label] pairs), got {m!r}")
        out = {}
        for value, label in pairs:
            if not isinstance(label, str) or not label:
                raise ConfigError(f"{self._where}: {name}[{value!r}]={label!r} is invalid; allowed: a label")
            out[imp.value_key(value)] = label
        return out

    def _split(self) -> imp.TableSplit | None:
        """What the table reader needs to split a table into trials and read the label,
        kind, meta and phase columns; None where no such column is named."""
        constant = {}
        for name in ("label_column", "kind_column"):
            if getattr(self, name):
                constant[getattr(self, name)] = name
        for c in self.meta_columns or []:
            constant.setdefault(c, "meta_columns")
        if not (self.trial_column or constant or self.phase_column):
            return None
        return imp.TableSplit(self.trial_column, constant, self.phase_column)

    def _check_table_columns(self, candidates: list[tuple[str, Path]]) -> None:
        """Before any row is read: every column a setting names, and every ``columns``
        glob, must be in the header of some table; else one error line naming the column
        and what the first table has. (A table lacking it while others have it is a bad
        file, reported when read.)"""
        named = self._column_settings()
        globs = {sig: spec for sig, spec in (self.columns or {}).items() if isinstance(spec, str)}
        if not named and not globs:
            return
        headers = []
        for rel, p in candidates:
            try:
                headers.append((rel, imp.table_columns(p)))
            except BadFile:
                continue  # reported when read
        if not headers:
            return
        first_rel, first = headers[0]
        where = f"{first_rel}" + ("" if len(headers) == 1 else f" (and {len(headers) - 1} other table(s))")
        for setting, col in named.items():
            if not any(col in names for _, names in headers):
                raise ConfigError(f"{self._where}: {setting}={col!r} is not a column of {where}; it has "
                                  f"{imp.column_list(first)}")
        for sig, spec in globs.items():
            if not any(fnmatch.fnmatchcase(n, spec) for _, names in headers for n in names):
                raise ConfigError(f"{self._where}: columns[{sig!r}]={spec!r} matches no column of {where}; it has "
                                  f"{imp.column_list(first)}")
        if self.label_column and self.label_values is None:
            for rel, p in candidates:
                kind = _parquet_kind(p, self.label_column)
                if kind is not None and kind in "biuf":
                    raise ConfigError(f"{self._where}: label_column {self.label_column!r} of {rel} holds "
                                      f"{'booleans' if kind == 'b' else 'numbers'}, not labels; map them with "
                                      "dataset.label_values, e.g. {false: success, true: failure}")

    def _column_label(self, rec: imp.Record) -> str | None:
        """The label from the label and failure-kind columns: the label column's value
        (through ``label_values``), and for a failed trial (or without a label column)
        the failure kind (through ``kind_values``; without a map a string kind is the
        label, a number ``<kind_column>_<value>``)."""
        label = None
        if self.label_column:
            label = self._mapped(rec.constants.get(self.label_column), "label_column", "label_values")
        if self.kind_column and (label is None or not is_success(label)):
            label = self._mapped(rec.constants.get(self.kind_column), "kind_column", "kind_values")
        return label

    def _mapped(self, value, column: str, values: str) -> str:
        col = getattr(self, column)
        key = imp.value_key(value)
        if key == "":
            raise BadFile(f"empty cells in {column} {col!r}")
        m = self._value_map(values)
        if m is not None:
            if key not in m:
                raise BadFile(f"{column} {col!r} holds {value!r}, which dataset.{values} does not map (it maps "
                              f"{', '.join(m)})")
            return m[key]
        if isinstance(value, str):
            return key
        if column == "kind_column":
            return f"{col}_{key}"
        raise ConfigError(f"{self._where}: label_column {col!r} holds {value!r}, not a label; map its values with "
                          "dataset.label_values, e.g. {false: success, true: failure}")

    def _file_specs(self) -> list[FileSpec]:
        if self.files is None:
            return []
        w = self._where
        if not isinstance(self.files, dict):
            raise ConfigError(f"{w}: files must map file-name globs to signal entries, got {self.files!r}")
        specs = []
        for pattern, value in self.files.items():
            entries = value if isinstance(value, (list, tuple)) else [value]
            clean, optional_file = [], False
            for e in entries:
                if isinstance(e, str):
                    e = {"signal": e}
                if not isinstance(e, dict) or not isinstance(e.get("signal"), str):
                    raise ConfigError(f"{w}: files[{pattern!r}] entries need a signal name, got {e!r}")
                unknown = [k for k in e if k not in FILE_KEYS]
                if unknown:
                    raise ConfigError(f"{w}: files[{pattern!r}] has unknown key {', '.join(unknown)}; allowed: {', '.join(FILE_KEYS)}")
                cols = e.get("columns")
                if cols is not None and not (isinstance(cols, (list, tuple)) and cols and all(
                        isinstance(c, (int, str)) and not isinstance(c, bool) for c in cols)):
                    raise ConfigError(f"{w}: files[{pattern!r}].columns={cols!r} is invalid; allowed: a list of "
                                      "column positions (0 = the time column) or header names, or null for all")
                units = e.get("units")
                if units is not None:
                    for u in units if isinstance(units, (list, tuple)) else [units]:
                        imp.unit_factor(u, f"{w}: files[{pattern!r}].units")
                optional_file = optional_file or bool(e.get("optional", False))
                clean.append(dict(e))
            specs.append(FileSpec(str(pattern), clean, optional_file))
        return specs

    def _time_unit(self) -> str:
        return self.time_unit or ("ms" if self._fmt == "franka" else "s")

    @property
    def _fmt(self) -> str:
        """The format in use: ``format``, or the one detected under ``path`` (auto)."""
        return getattr(self, "detected_format_", None) or self.format

    def detect(self, root: Path) -> str:
        """Set and return the format of the data under ``root``: ``format`` itself, or
        with ``auto`` the layout found (``detected_`` says what was found). Ambiguous or
        unknown contents raise a ConfigError listing what is there."""
        if self.format != "auto":
            self.detected_format_, self.detected_ = self.format, f"format {self.format} (set)"
            return self.format
        manifest = self._manifest_path().resolve() if self.manifest else None
        fmt, what = detect_layout(root, manifest, files=self.files is not None, topics=self.topics is not None)
        self.detected_format_, self.detected_ = fmt, f"format {fmt} (detected: {what})"
        log.info("%s: found %s under %s: format %s", self._where, what, root, fmt)
        if fmt == "folder" and not self._file_specs():
            raise ConfigError(f"{self._where}: found {what} under {root}: the folder layout needs dataset.files, a map "
                              "of file-name glob -> {signal, columns, units}, e.g. files={'ft*.txt': {signal: wrench_B}} "
                              "(docs/recorded.md, layout 2)")
        return fmt

    def _manifest_path(self) -> Path:
        m = Path(self.manifest)
        return m if m.is_absolute() or self.path is None else Path(self.path) / m

    # -- loading --------------------------------------------------------------------------
    def load(self) -> list[Trial]:
        """Every trial under ``path``; sets ``skipped_`` to (name, reason) pairs."""
        self.validate()
        root = Path(self.path)
        self.detect(root)
        rows, skipped = self._read_manifest()
        candidates = self._discover(root)
        if not candidates:
            raise ConfigError(
                f"{self._where}: no {self._fmt} trials under {root} matching {', '.join(self._patterns())}"
            )
        ignored: list[tuple[str, str]] = []
        by_key: dict[str, list[str]] = {}
        for rel, p in candidates:
            for k in self._keys(rel, p):
                by_key.setdefault(k, []).append(rel)
        rows_of: dict[str, list[ManifestRow]] = {}
        for row in rows:
            owners = sorted(set(by_key.get(_norm(row.base), [])))
            if not owners:
                skipped.append((row.key, f"listed in the manifest (line {row.line}) but not found under {root}"))
            elif len(owners) > 1:
                skipped.append((row.key, f"manifest line {row.line} matches {len(owners)} trials ({', '.join(owners)}); "
                                         "give the path relative to dataset.path"))
            else:
                rows_of.setdefault(owners[0], []).append(row)

        named = self._column_settings()
        if named and self._fmt != "table":
            raise ConfigError(f"{self._where}: {', '.join(named)} apply to the table layout only, and the data under "
                              f"{root} is {self.detected_}; set dataset.format=table or leave them null")
        if self._fmt == "table":
            self._check_table_columns(candidates)
        trials: list[Trial] = []
        file_notes: list[str] = []
        for rel, p in candidates:
            read = 0
            try:
                # records are turned into trials one at a time as the reader yields them
                # (a table holding many trials is streamed)
                for rec in self._import(p):
                    if isinstance(rec, imp.BadPart):
                        skipped.append((rel + rec.suffix, rec.reason))
                        continue
                    if isinstance(rec, imp.Note):
                        file_notes.append(f"{rel}: {rec.text}")
                        continue
                    read += 1
                    name = rel + rec.suffix
                    mine = rows_of.get(rel, [])
                    exact = [r for r in mine if r.suffix == rec.suffix]
                    chosen = exact or [r for r in mine if r.suffix == ""]
                    for row in chosen or [None]:
                        tname = _window_name(name, row)
                        try:
                            trials.append(self._trial(rec, tname, p, row, self._label_texts(rel, p)))
                        except BadFile as exc:
                            skipped.append((tname, exc.reason))
            except imp.NotData as exc:
                ignored.append((rel, exc.reason))
            except BadFile as exc:
                skipped.append((rel, exc.reason if not read else f"{exc.reason} (after {read} of its trials were read)"))
        self.skipped_ = skipped
        self.ignored_ = ignored
        self.notes_ = file_notes + _notes(trials, ignored)
        self._report(root, trials, skipped)
        return trials

    def read(self, target: str | os.PathLike, label: str = "unknown") -> list[Trial]:
        """The trials of one file or folder, read with these settings but without the
        manifest (for replay); unlabelled trials get ``label``."""
        self.check_settings()
        p = Path(target)
        if not p.exists():
            raise ConfigError(f"trial {p} does not exist")
        self.detect(p)
        rel = p.name
        if self.path is not None and Path(self.path).is_dir():
            try:  # inside the dataset, parent folders name the label as they do in load()
                rel = _rel(p.resolve(), Path(self.path).resolve())
            except ValueError:
                pass
        try:
            items = list(self._import(p))
            records = [r for r in items if isinstance(r, imp.Record)]
            bad = [(r.suffix, r.reason) for r in items if isinstance(r, imp.BadPart)]
            if bad and not records:
                raise BadFile("; ".join(f"{k}: {r}" for k, r in bad))
            return [self._trial(r, p.name + r.suffix, p, None, self._label_texts(rel, p), fallback_label=label)
                    for r in records]
        except BadFile as exc:
            raise CorruptFileError(f"{p}: {exc.reason}") from None

    def _report(self, root: Path, trials: list[Trial], skipped: list[tuple[str, str]]) -> None:
        summary = "; ".join(f"{n}: {r}" for n, r in skipped)
        if skipped:
            log.warning("%s: read %d trials under %s, skipped %d:\n%s", self._where, len(trials), root, len(skipped),
                        "\n".join(f"  {n}: {r}" for n, r in skipped))
        else:
            log.info("%s: read %d trials under %s, skipped 0", self._where, len(trials), root)
        for note in self.notes_:
            log.warning("%s: %s", self._where, note)
        if skipped and self.strict:
            raise CorruptFileError(f"{self._where}: {len(skipped)} bad file(s) under {root} (dataset.strict=true): {summary}")
        if not trials:
            raise CorruptFileError(f"{self._where}: no trial could be read under {root}: {summary}")

    def _patterns(self) -> list[str]:
        if self.pattern is None:
            return DEFAULT_PATTERNS[self._fmt]
        return [self.pattern] if isinstance(self.pattern, str) else list(self.pattern)

    def _discover(self, root: Path) -> list[tuple[str, Path]]:
        """(name relative to root, path) of every trial file or folder, sorted."""
        pats = self._patterns()

        def match(name: str) -> bool:
            return any(fnmatch.fnmatch(name, q) for q in pats)

        manifest = self._manifest_path().resolve() if self.manifest else None
        if self._fmt == "folder":
            if root.is_file():
                raise ConfigError(f"{self._where}: format folder needs a folder of trial folders, {root} is a file")
            globs = [s.pattern for s in self._file_specs()]
            found = []
            for d, dirs, names in os.walk(root):
                dirs[:] = sorted(x for x in dirs if not x.startswith("."))
                dp = Path(d)
                if dp != root and not match(dp.name):
                    continue
                if any(fnmatch.fnmatch(n, g) for n in names for g in globs):
                    found.append((_rel(dp, root), dp))
            return sorted(found)
        if self._fmt == "rosbag":
            if root.is_file() or imp.is_ros2_bag(root):
                return [(root.name, root)]
            found = []
            for dp, bags, names in _walk(root):
                found += [(_rel(dp / x, root), dp / x) for x in bags if match(x)]
                found += [(_rel(dp / n, root), dp / n) for n in names if n.endswith(".bag") and match(n)]
            return sorted(found)
        if root.is_file():
            return [(root.name, root)]
        found = []
        for d, dirs, names in os.walk(root):
            dirs[:] = sorted(x for x in dirs if not x.startswith("."))
            for n in names:
                p = Path(d) / n
                if n.startswith(".") or not match(n) or (manifest is not None and p.resolve() == manifest):
                    continue
                found.append((_rel(p, root), p))
        return sorted(found)

    @staticmethod
    def _keys(rel: str, p: Path) -> set[str]:
        """Names a manifest may use for a trial: its relative path, with or without the
        extension, or its bare name when that is unique."""
        stem_rel = rel[: -len(p.suffix)] if p.suffix and rel.endswith(p.suffix) else rel
        return {_norm(k) for k in (rel, stem_rel, p.name, p.stem)}

    def _import(self, p: Path):
        """The file's records, its unreadable parts (``imp.BadPart``) and notes
        (``imp.Note``), as an iterable (a table holding many trials is a stream)."""
        fmt, tu, tol = self._fmt, self._time_unit(), self.rate_tolerance
        if fmt == "table":
            return imp.iter_table(p, self.time_column, self.columns, tu, tol, self.time_format, self._split())
        if fmt == "folder":
            return [self._read_folder(p)]
        if fmt == "rtde":
            return [imp.read_rtde(p, tu, tol)]
        if fmt == "franka":
            return [imp.read_franka(p, self.time_column, tu, tol)]
        if fmt == "uci":
            records, bad = imp.read_uci(p, self.period or UCI_PERIOD)
            return [imp.BadPart(k, r) for k, r in bad] + records
        if fmt == "rosbag":
            return [imp.read_rosbag(p, self.topics, self.stamp, tol)]
        raise ConfigError(f"{self._where}: unknown format {fmt!r}")  # pragma: no cover - validate() catches it

    # -- the folder layout ----------------------------------------------------------------
    def _read_folder(self, folder: Path) -> imp.Record:
        files = sorted(f for f in folder.iterdir() if f.is_file() and not f.name.startswith("."))
        tu = self._time_unit()
        units = self.units or {}
        read = []  # (file name, raw stamps, signals, lines)
        for spec in self._file_specs():
            matches = [f for f in files if fnmatch.fnmatch(f.name, spec.pattern)]
            if not matches:
                if spec.optional:
                    continue
                raise BadFile(f"no file matching {spec.pattern!r} (files: {', '.join(f.name for f in files) or 'none'})")
            if len(matches) > 1:
                raise BadFile(f"{len(matches)} files match {spec.pattern!r} ({', '.join(f.name for f in matches)})")
            f = matches[0]
            try:
                table = imp.read_text(f)
                tc = self.time_column if self.time_column is not None else 0
                ns, tcols = imp.stamps_of(table.column, table.names, tc, tu, self.time_format, table.lines)
                t = ns if ns is not None else imp.to_seconds(table.floats(tcols)[:, 0], tu)
                tidx = [table.index(c) for c in tcols]
                sigs = {}
                for e in spec.entries:
                    cols = e.get("columns") or [j for j in range(len(table.names)) if j not in tidx]
                    v = table.floats(cols)
                    u = e.get("units", units.get(e["signal"]))
                    sigs[e["signal"]] = v * imp.unit_factors(1 if u is None else u, v.shape[1], f"{self._where}: {f.name}")
            except BadFile as exc:
                raise BadFile(f"{f.name}: {exc.reason}") from None
            read.append((f.name, t, sigs, table.lines))
        if not read:
            raise BadFile("none of the files in dataset.files is present")
        sources = []
        clock, origin = imp.on_clock([r[1] for r in read])
        for (name, _, sigs, lines), t in zip(read, clock):
            try:
                rate = imp.check_time(t, self.rate_tolerance, lines=lines)
            except BadFile as exc:
                raise BadFile(f"{name}: {exc.reason}") from None
            sources.append(imp.Source(name, t, sigs, rate))
        t, signals, meta = imp.join(sources)
        meta["files"] = {s: src.name for src in sources for s in src.signals}
        meta["rate"] = max(src.rate for src in sources)
        meta["units_applied"] = True
        if self.phases_file:
            # a trial whose phases cannot be read keeps its data and says why (phases_missing):
            # only a detector that follows the phases leaves it out (plugins/protocols/train_test.py)
            found = [f for f in files if fnmatch.fnmatch(f.name, self.phases_file)]
            try:
                if len(found) > 1:
                    raise BadFile(f"{len(found)} files match phases_file {self.phases_file!r} "
                                  f"({', '.join(f.name for f in found)})")
                if not found:
                    raise BadFile(f"no file matching phases_file {self.phases_file!r}")
                meta["phases"] = _read_phases(found[0], tu, shift_ns=origin)
            except BadFile as exc:
                meta["phases_missing"] = exc.reason
        return imp.Record(t, signals, meta)

    # -- records to trials ----------------------------------------------------------------
    def _label_texts(self, rel: str, p: Path) -> list[str]:
        """What label_map searches for the trial at ``rel`` (its path relative to
        dataset.path), by ``label_from``: ``path`` (default) the relative path itself,
        ``name`` the trial's own name (a file without its extension), ``folder`` the
        folder that holds it, an integer k the k-th component of the relative path.
        (``class``, the UCI class name, is the record's own label: see ``_label``.)"""
        r = Path(rel)
        how = self.label_from
        if how is None or how == "path":
            return [r.as_posix()]
        if how == "name":
            return [p.stem if p.is_file() else r.name]
        if how == "folder":
            return [r.parent.name] if r.parent.name else []
        if how == "class":
            return []
        parts = r.parts
        return [parts[how]] if -len(parts) <= how < len(parts) else []

    def _label(self, texts: list[str], intrinsic: str | None) -> str | None:
        """The first label_map pattern that matches, trying the format's own label (the
        UCI class, unless label_from names another part) and then ``texts``."""
        patterns = self._label_patterns()
        first = [intrinsic] if intrinsic and self.label_from in (None, "class") else []
        for part in first + texts:
            for rx, label in patterns:
                m = rx.search(part)
                if m:
                    return m.expand(label)
        if intrinsic is not None and self._fmt == "uci":
            return "success" if intrinsic in imp.UCI_SUCCESS else intrinsic
        return self.default_label

    def _trial(self, rec: imp.Record, name: str, p: Path, row: ManifestRow | None, parts: list[str],
               fallback_label: str | None = None) -> Trial:
        if row is not None and row.error:
            raise BadFile(f"manifest line {row.line}: {row.error}")
        t, signals = rec.t, dict(rec.signals)
        if row is not None and (row.start is not None or row.stop is not None):
            rel = t - t[0]
            lo = row.start if row.start is not None else 0.0
            hi = row.stop if row.stop is not None else math.inf
            keep = (rel >= lo) & (rel < hi)
            if keep.sum() < 2:
                raise BadFile(f"manifest line {row.line}: window {lo:g}-{hi:g} s holds fewer than 2 samples "
                              f"(the file lasts {rel[-1]:.6g} s)")
            t = t[keep]
            signals = {k: v[keep] for k, v in signals.items()}
        t0 = float(t[0])
        t_rel = t - t0
        duration = float(t_rel[-1])

        if row is not None and row.label:
            label = row.label
        elif self._fmt == "table" and (self.label_column or self.kind_column):
            label = self._column_label(rec)
        else:
            label = self._label(parts, rec.label)
        if label is None:
            label = fallback_label
        if label is None:
            raise BadFile(
                f"no label: no manifest row, no label_map pattern matches {', '.join(map(repr, parts)) or 'nothing'} "
                f"(dataset.label_from={self.label_from or 'path'}), and dataset.default_label is null"
            )
        onset = row.onset if row is not None else None
        if onset is not None and not 0 <= onset <= duration:
            raise BadFile(f"manifest line {row.line}: onset {onset:g} s is outside the trial (0..{duration:.6g} s)")

        if not rec.meta.get("units_applied") and self.units:
            for sig, spec in self.units.items():
                if sig not in signals:
                    raise BadFile(f"units are given for {sig!r}, which this trial lacks (it has {', '.join(signals)})")
                signals[sig] = signals[sig] * imp.unit_factors(spec, signals[sig].shape[1], f"{self._where}: units[{sig!r}]")

        meta: dict[str, Any] = {"name": name, "source": str(p), "format": self._fmt}
        meta.update({k: v for k, v in rec.meta.items() if k not in ("phases", "units_applied")})
        meta["rate"] = float(rec.meta.get("rate") or 1.0 / float(np.median(np.diff(t_rel))))
        meta.update(rec.constants)  # label, kind and meta columns of a table holding many trials
        if "phases" in rec.meta:
            meta["phases"] = _shift_phases(rec.meta["phases"], t0, duration)
        if row is not None:
            if row.split:
                meta["split"] = row.split
            if row.start is not None or row.stop is not None:
                meta["window"] = [row.start or 0.0, row.stop]
            meta.update(row.extra)
        return Trial(t_rel, signals, label, onset, meta)

    # -- the manifest ---------------------------------------------------------------------
    def _read_manifest(self) -> tuple[list[ManifestRow], list[tuple[str, str]]]:
        if self.manifest is None:
            return [], []
        mp = self._manifest_path()
        try:
            with open(mp, newline="", encoding="utf-8") as fh:
                reader = csv.DictReader(fh)
                header = [h.strip() for h in (reader.fieldnames or [])]
                if "trial" not in header:
                    raise ConfigError(f"{self._where}: manifest {mp} has no 'trial' column (columns: {', '.join(header) or 'none'}); "
                                      f"allowed columns: {', '.join(MANIFEST_FIELDS)} and any others for meta")
                raw_rows = []
                for r in reader:
                    ragged = None in r  # DictReader files surplus fields under the key None
                    cells = {k.strip(): (v or "").strip() for k, v in r.items() if k is not None}
                    raw_rows.append((reader.line_num, cells, ragged))
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise ConfigError(f"{self._where}: manifest {mp} cannot be read ({exc})") from exc
        rows, skipped, seen = [], [], {}
        for line, r, ragged in raw_rows:
            if ragged:
                skipped.append((f"{mp.name} line {line}", "ragged row: more fields than the header"))
                continue
            key = _norm(r.get("trial", ""))
            if not key:
                skipped.append((f"{mp.name} line {line}", "empty 'trial' cell"))
                continue
            row = ManifestRow(line, key, base=key)
            if (self._fmt == "uci" or (self._fmt == "table" and self.trial_column)) and "#" in key:
                row.base, k = key.rsplit("#", 1)
                row.suffix = "#" + k
            try:
                row.label = r.get("label") or None
                row.onset = _number(r.get("onset"), "onset")
                row.start = _number(r.get("start"), "start")
                row.stop = _number(r.get("stop"), "stop")
                split = r.get("split") or None
                if split not in (None, "train", "test"):
                    raise ValueError(f"split {split!r} is invalid; allowed: train, test or empty")
                row.split = split
                if row.start is not None and row.stop is not None and row.stop <= row.start:
                    raise ValueError(f"stop {row.stop:g} s is not after start {row.start:g} s")
                row.extra = {k: _cell(v) for k, v in r.items() if k not in MANIFEST_FIELDS and k and v != ""}
            except ValueError as exc:
                row.error = str(exc)
            window = (row.start, row.stop)
            if (key, window) in seen:
                row.error = f"lists {key!r} again (first at line {seen[(key, window)]})"
            seen.setdefault((key, window), line)
            rows.append(row)
        return rows, skipped


# ---------------------------------------------------------------------------------------
def _walk(root: Path):
    """``os.walk`` over ``root``, folders in sorted order, hidden folders skipped and
    ROS 2 bag folders never entered: (folder, the ROS 2 bag folders in it, its file names)."""
    for d, dirs, names in os.walk(root):
        dp = Path(d)
        bags, keep = [], []
        for x in sorted(dirs):
            if not x.startswith("."):
                (bags if imp.is_ros2_bag(dp / x) else keep).append(x)
        dirs[:] = keep
        yield dp, bags, names


def _rel(p: Path, root: Path) -> str:
    rel = p.relative_to(root).as_posix()
    return root.name if rel == "." else rel


def _norm(key: str) -> str:
    key = key.strip().replace("\\", "/")
    while key.startswith("./"):
        key = key[2:]
    return key.rstrip("/")


def _notes(trials: list[Trial], ignored: list[tuple[str, str]]) -> list[str]:
    """Lines for the load summary beside the skipped files: files ignored as not data,
    and bag topics that the default topics did not read (with their types)."""
    notes = [f"ignored {n}: {r}" for n, r in ignored]
    unread: dict[tuple[str, str], int] = {}
    for tr in trials:
        for topic, typ in (tr.meta.get("unread_topics") or {}).items():
            unread[(topic, typ)] = unread.get((topic, typ), 0) + 1
    if unread:
        listed = ", ".join(f"{t} ({typ}, in {n} of {len(trials)} bags)" for (t, typ), n in sorted(unread.items()))
        notes.append(f"topics not read (no default signal for their type): {listed}; read them with dataset.topics, "
                     "e.g. topics={<topic>: {twist_B: twist}} (a map of signal -> field path)")
    return notes


#: file suffixes by the layout they suggest
_TABLE_SUFFIXES = (".parquet", ".pq")
_TEXT_SUFFIXES = (".txt", ".csv", ".dat", ".tsv", ".log")


def _csv_kind(path: Path) -> str:
    """``rtde``, ``franka`` or ``table`` by a CSV file's header line."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            header = fh.readline()
    except OSError:
        return "table"
    names = {n.strip().strip('"') for n in re.split(r"[,;\t]", header)}
    if "timestamp" in names and any(n.startswith("actual_") for n in names):
        return "rtde"
    if any(n.startswith(("O_T_EE", "tau_J", "O_F_ext_hat_K")) for n in names):
        return "franka"
    return "table"


def _is_uci(path: Path) -> bool:
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False
    if imp.uci_not_data(text) is not None:
        return False
    lines = [x.strip() for x in text.splitlines() if x.strip()]
    return bool(lines) and not imp._integer_row(lines[0]) and any(len(x.split()) == 6 for x in lines[1:3])


def detect_layout(root: Path, manifest: Path | None = None, files: bool = False, topics: bool = False) -> tuple[str, str]:
    """(format, what was found) of the recorded data under ``root``: ROS bags, UCI
    blocks (by content), tables (Parquet, CSV; UR RTDE and libfranka CSV by their
    header, libfranka JSON) or a folder per trial (folders holding text files whose
    names, digits aside, recur from folder to folder, each once). ``files`` or
    ``topics`` set say folder or rosbag. A ConfigError lists what was found where it
    is ambiguous or nothing is recognised."""
    if files:
        return "folder", "dataset.files set"
    if topics:
        return "rosbag", "dataset.topics set"
    kinds: dict[str, list[str]] = {}

    def add(kind: str, rel: str) -> None:
        kinds.setdefault(kind, []).append(rel)

    def classify(p: Path, rel: str) -> str | None:
        suf = p.suffix.lower()
        if suf == ".bag":
            return "rosbag"
        if suf in _TABLE_SUFFIXES:
            return "table"
        if suf in (".json", ".jsonl"):
            return "franka"
        if suf in (".data", ".txt") and _is_uci(p):
            return "uci"
        if suf == ".csv":
            return _csv_kind(p)
        return None

    if root.is_file():
        kind = classify(root, root.name)
        if kind is None:
            raise ConfigError(f"dataset recorded: cannot tell the format of {root}; set dataset.format "
                              f"(allowed: {', '.join(FORMATS[1:])})")
        return kind, f"one {kind} file"
    if imp.is_ros2_bag(root):
        return "rosbag", "one ROS 2 bag"
    texts: dict[Path, list[str]] = {}
    others: list[str] = []
    for dp, bags, names in _walk(root):
        for x in bags:
            add("rosbag", _rel(dp / x, root))
        for n in sorted(names):
            p = dp / n
            if n.startswith(".") or (manifest is not None and p.resolve() == manifest):
                continue
            if p.suffix.lower() in _TEXT_SUFFIXES:
                texts.setdefault(dp, []).append(n)
            kind = classify(p, _rel(p, root))
            if kind is not None:
                add(kind, _rel(p, root))
            elif p.suffix.lower() not in _TEXT_SUFFIXES:
                others.append(n)
    # a folder per trial: several folders, each holding text files whose names (digits
    # aside) recur from folder to folder and appear once in each
    sig = {d: [re.sub(r"\d+", "#", n) for n in ns] for d, ns in texts.items()}
    single = {d: set(v) for d, v in sig.items() if len(v) == len(set(v)) and d != root}
    counts: dict[str, int] = {}
    for v in single.values():
        for x in v:
            counts[x] = counts.get(x, 0) + 1
    trial_dirs = [d for d, v in single.items() if any(counts[x] >= 2 for x in v)]
    if len(trial_dirs) >= 2 and len(trial_dirs) >= len(sig) / 2:
        inside = {_rel(d / n, root) for d in trial_dirs for n in texts[d]}
        for k in list(kinds):
            kinds[k] = [r for r in kinds[k] if r not in inside]
            if not kinds[k]:
                del kinds[k]
        example = sorted(trial_dirs)[0]
        add_folder = (f"{len(trial_dirs)} trial folders (e.g. {_rel(example, root)} holding "
                      f"{', '.join(texts[example])})")
        if not kinds:
            return "folder", add_folder
        kinds["folder"] = [add_folder]
    if len(kinds) == 1:
        kind, found = next(iter(kinds.items()))
        what = {"rosbag": "ROS bags", "uci": "UCI data files", "table": "tables", "rtde": "UR RTDE logs",
                "franka": "libfranka state files"}[kind]
        return kind, f"{len(found)} {what}"
    if not kinds:
        seen = sorted({Path(n).suffix or n for ns in texts.values() for n in ns} | {Path(n).suffix or n for n in others})
        raise ConfigError(f"dataset recorded: found no trials under {root} (files: {', '.join(seen) or 'none'}); "
                          f"set dataset.format (allowed: {', '.join(FORMATS[1:])})")
    found = "; ".join(f"{k}: {len(v) if k != 'folder' else v[0]}" + ("" if k == "folder" else f" (e.g. {v[0]})")
                      for k, v in sorted(kinds.items()))
    raise ConfigError(f"dataset recorded: the layout under {root} is ambiguous ({found}); set dataset.format to one "
                      f"of {', '.join(sorted(kinds))} (and dataset.pattern to choose the files)")


def _parquet_kind(p: Path, column: str) -> str | None:
    """The numpy-style kind (b, i, f; O for others) of a Parquet column, from the schema
    alone; None for other files, a missing column or an unreadable schema."""
    if p.suffix.lower() not in _TABLE_SUFFIXES:
        return None
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq

        schema = pq.read_schema(p)
    except Exception:  # reported when the file is read
        return None
    if column not in schema.names:
        return None
    t = schema.field(column).type
    return "b" if pa.types.is_boolean(t) else "i" if pa.types.is_integer(t) else "f" if pa.types.is_floating(t) else "O"


def _window_name(name: str, row: ManifestRow | None) -> str:
    if row is None or (row.start is None and row.stop is None):
        return name
    hi = "end" if row.stop is None else f"{row.stop:g}"
    return f"{name}@{row.start or 0:g}-{hi}s"


def _number(s: str | None, what: str) -> float | None:
    if s is None or s == "":
        return None
    try:
        v = float(s)
    except ValueError:
        raise ValueError(f"{what} {s!r} is not a number (seconds)") from None
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"{what} {s!r} is invalid; allowed: a finite number of seconds >= 0")
    return v


def _cell(s: str) -> Any:
    """Extra manifest cells become numbers or JSON values where they parse (a
    ``skill_frame`` column of ``[x, y, z, qx, qy, qz, qw]``), else stay strings."""
    try:
        return float(s)
    except ValueError:
        pass
    try:
        return json.loads(s)
    except json.JSONDecodeError:
        return s


def _read_phases(path: Path, time_unit: str, shift_ns: int = 0) -> list[list]:
    """Phase start times, one a line: ``t``, ``name t`` or ``t name`` (comma or space
    separated), on the clock of the data files (``shift_ns`` taken off, in decimal: the
    origin of data files stamped in epoch nanoseconds)."""
    out = []
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise BadFile(f"{path.name}: cannot be read ({exc.strerror or exc})") from exc
    for n, raw in enumerate(lines, 1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        fields = [f for f in re.split(r"[,\s;]+", s) if f]
        nums = [f for f in fields if imp._is_number(f)]
        if len(nums) != 1 or len(fields) > 2:
            raise BadFile(f"{path.name}: line {n} is not a phase start time ('t', 'name t' or 't name'): {s!r}")
        name = next((f for f in fields if f not in nums), f"phase{len(out)}")
        t = float(nums[0]) * imp.UNITS[time_unit] if not shift_ns else float(
            Decimal(nums[0]) * Decimal(repr(imp.UNITS[time_unit])) - Decimal(shift_ns) / Decimal(10**9))
        if out and t <= out[-1][1]:
            raise BadFile(f"{path.name}: phase start times must increase (line {n}: {t:g} s after {out[-1][1]:g} s)")
        out.append([name, t])
    if not out:
        raise BadFile(f"{path.name}: empty phases file")
    return out


def _shift_phases(phases: list[list], t0: float, duration: float) -> list[list]:
    """Phases on the trial's clock: a phase that began before the trial's first sample
    begins at 0, phases after its end are dropped."""
    shifted = [[n, float(t) - t0] for n, t in phases]
    before = [p for p in shifted if p[1] <= 0]
    inside = [p for p in shifted if 0 < p[1] <= duration]
    return ([[before[-1][0], 0.0]] if before else []) + inside
