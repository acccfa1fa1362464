"""Trial-level evaluation: verdicts, the confusion matrix actual outcome × verdict,
*missed failures* (failed executions judged successful) and *false alarms*
(successful executions judged failed), and the latency from onset to first alarm.

Alarms before onset: a failed trial whose first alarm fires before the anomaly's onset
was judged failed, but not because of the anomaly (a monitor stops the robot at its first
alarm, before the anomaly began). Such a trial counts in ``alarms_before_onset`` (a kind
of false alarm, its own count and rate) and has no latency; latency is measured only over
first alarms at or after onset, so it is never negative. ``alarm_timing`` is the one rule,
used by every protocol that times alarms."""
from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np

from framework.errors import ConfigError
from framework.interfaces import Detector, FeatureSeq, FeatureVec
from framework.trial import describe_unachieved, is_success

VERDICTS = ("judged success", "judged failure")


@dataclass
class TrialResult:
    label: str
    seed: int | None
    judged_failed: bool
    first_alarm: float | None
    onset: float | None
    #: the trial's ``meta['name']`` (a recorded trial's path in its dataset; None when simulated)
    name: str | None = None

    @property
    def success(self) -> bool:
        return is_success(self.label)

    @property
    def before_onset(self) -> bool:
        """The first alarm fired before the anomaly's onset (module docstring)."""
        return alarm_timing(self.first_alarm, self.onset)[1]

    @property
    def latency(self) -> float | None:
        """s from onset to the first alarm, where that alarm is at or after onset; None
        without an alarm time, an onset, or with an alarm before onset."""
        return alarm_timing(self.first_alarm, self.onset)[0]

    def as_row(self) -> dict:
        d = asdict(self)
        d["latency"] = self.latency
        d["alarm_before_onset"] = self.before_onset
        return d


def alarm_timing(first_alarm: float | None, onset: float | None) -> tuple[float | None, bool]:
    """(latency s or None, whether the alarm came before onset) of a first alarm at
    ``first_alarm`` s for an anomaly starting at ``onset`` s: an alarm at or after onset
    has latency ``first_alarm - onset`` >= 0; one before onset has no latency and counts
    as an alarm before onset; without either time, (None, False)."""
    if first_alarm is None or onset is None:
        return None, False
    if first_alarm < onset:
        return None, True
    return float(first_alarm - onset), False


def first_alarm(t, alarms) -> float | None:
    """Time of the first True of the per-sample ``alarms`` at times ``t``, None if none."""
    alarms = np.asarray(alarms, bool).ravel()
    return float(np.asarray(t, float)[np.argmax(alarms)]) if alarms.any() else None


def judge(detector: Detector, seqs: Sequence[FeatureSeq | FeatureVec]) -> list[TrialResult]:
    """A trial is judged failed when any alarm fires during it. A FeatureVec (one vector
    per trial) has no time stamps: its first alarm and latency are None."""
    out = []
    for s in seqs:
        alarms = np.asarray(detector.alarm(s), bool)
        timed = isinstance(s, FeatureSeq)
        first = first_alarm(s.t, alarms) if timed else None
        out.append(TrialResult(s.label, s.meta.get("seed"), bool(alarms.any()), first, s.onset if timed else None,
                               s.meta.get("name")))
    return out


def confusion_matrix(results: Sequence[TrialResult], outcomes: Sequence[str]) -> np.ndarray:
    """(len(outcomes), 2) counts: rows the actual outcome, columns the verdict."""
    m = np.zeros((len(outcomes), 2), dtype=int)
    index = {o: i for i, o in enumerate(outcomes)}
    for r in results:
        m[index[r.label], int(r.judged_failed)] += 1
    return m


def metrics(results: Sequence[TrialResult]) -> dict[str, float]:
    """Counts and rates of the judged test trials. A rate over an outcome the test set
    lacks is undefined and left out, never a number: ``missed_failures`` (and latency)
    needs a failed test trial, ``false_alarms`` a successful one, and ``accuracy`` both
    (over one outcome alone it would be one rate presented as overall); see
    ``undefined_rates``. ``test_trials_success`` and ``test_trials_failure`` count what
    the rates are over.

    ``alarms_before_onset_count``: failed trials whose first alarm fired before the
    anomaly's onset; ``alarms_before_onset`` its rate over the failed trials with an
    onset and alarm times (only where there is one). They stay judged failed in
    ``missed_failures``; ``latency_*`` (s, >= 0) are over the first alarms at or after
    onset only, ``latency_trials`` their count (module docstring)."""
    ok = [r for r in results if r.success]
    bad = [r for r in results if not r.success]
    missed = sum(not r.judged_failed for r in bad)
    false_alarms = sum(r.judged_failed for r in ok)
    lat = [r.latency for r in bad if r.judged_failed and r.latency is not None]
    timed = [r for r in bad if r.onset is not None]  # where "before onset" can be told
    early = sum(r.before_onset for r in timed)
    m = {
        "n_test": float(len(results)),
        "n_failed": float(len(bad)),
        "n_successful": float(len(ok)),
        "test_trials_success": float(len(ok)),
        "test_trials_failure": float(len(bad)),
        "missed_failures_count": float(missed),
        "false_alarms_count": float(false_alarms),
    }
    if bad:
        m["missed_failures"] = missed / len(bad)
    if ok:
        m["false_alarms"] = false_alarms / len(ok)
    if ok and bad:
        m["accuracy"] = (len(results) - missed - false_alarms) / len(results)
    if timed:
        m["alarms_before_onset_count"] = float(early)
        m["alarms_before_onset"] = early / len(timed)
        m["latency_trials"] = float(len(lat))
    if lat:
        m["latency_mean"] = float(np.mean(lat))
        m["latency_median"] = float(np.median(lat))
        m["latency_max"] = float(np.max(lat))
    return m


def undefined_rates(m: dict[str, float], unachieved: int = 0, where: str = "") -> list[str]:
    """One line per outcome the judged test set lacks (``m`` from ``metrics``), naming
    the rates that are therefore undefined and how many test trials were left out as
    unachieved (``unachieved``); ``where`` prefixes each line (e.g. a task's name)."""
    n_ok, n_bad = int(m["test_trials_success"]), int(m["test_trials_failure"])
    left = (f"; {unachieved} test trial{'s' if unachieved != 1 else ''} left out, requested outcome not reached"
            if unachieved else "")
    lines = []
    if not n_ok:
        lines.append(f"{where}no successful test trial ({n_bad} failed judged{left}): false_alarms and accuracy "
                     "are undefined and not logged")
    if not n_bad:
        lines.append(f"{where}no failed test trial ({n_ok} successful judged{left}): missed_failures, latency and "
                     "accuracy are undefined and not logged")
    return lines


def warn_undefined(m: dict[str, float], unachieved: int = 0, where: str = "") -> list[str]:
    """``undefined_rates`` issued as warnings (one ``warning:`` line each on the command
    line); returns the lines."""
    lines = undefined_rates(m, unachieved, where)
    for line in lines:
        warnings.warn(line, stacklevel=2)
    return lines


def require_judged(test: Sequence, unachieved: Sequence, where: str = "") -> None:
    """ConfigError where no test trial is left to judge because every one was unachieved
    (``unachieved``, the trials left out): nothing could be measured."""
    if not test:
        raise ConfigError(f"{where}every test trial was unachieved ({len(unachieved)} of {len(unachieved)}), "
                          f"nothing to judge: {describe_unachieved(list(unachieved)) or 'no test trials'}")


def format_confusion(matrix: np.ndarray, outcomes: Sequence[str]) -> str:
    head = "actual \\ verdict"
    w = max(len(head), *(len(o) for o in outcomes))
    lines = [f"{head:<{w}}  " + "  ".join(f"{v:>14}" for v in VERDICTS)]
    for o, row in zip(outcomes, matrix):
        lines.append(f"{o:<{w}}  " + "  ".join(f"{c:>14d}" for c in row))
    return "\n".join(lines)
