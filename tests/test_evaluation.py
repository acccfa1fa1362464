import numpy as np

from framework.evaluation import TrialResult, alarm_timing, confusion_matrix, format_confusion, judge, metrics
from framework.interfaces import FeatureSeq


def test_confusion_and_rates_use_the_unambiguous_names():
    res = [
        TrialResult("success", 1, False, None, None),
        TrialResult("success", 2, True, 0.5, None),      # false alarm
        TrialResult("no_peg", 3, True, 1.2, 1.0),
        TrialResult("no_peg", 4, False, None, 1.0),      # missed failure
        TrialResult("blocked", 5, True, 2.5, 2.0),
    ]
    m = confusion_matrix(res, ["success", "no_peg", "blocked"])
    assert m.tolist() == [[1, 1], [1, 1], [0, 1]]
    r = metrics(res)
    assert r["missed_failures"] == 1 / 3 and r["missed_failures_count"] == 1
    assert r["false_alarms"] == 1 / 2 and r["false_alarms_count"] == 1
    assert np.isclose(r["latency_median"], 0.35) and np.isclose(r["latency_max"], 0.5)
    assert r["alarms_before_onset_count"] == 0 and r["alarms_before_onset"] == 0 and r["latency_trials"] == 2
    assert r["accuracy"] == 3 / 5
    text = format_confusion(m, ["success", "no_peg", "blocked"])
    assert "judged failure" in text and "blocked" in text


def test_alarms_before_onset_are_counted_apart_and_never_averaged_into_latency():
    res = [
        TrialResult("success", 1, False, None, None),
        TrialResult("blocked", 2, True, 0.4, 1.0),      # first alarm 0.6 s before onset
        TrialResult("blocked", 3, True, 1.2, 1.0),      # 0.2 s after onset
        TrialResult("blocked", 4, True, 2.0, 2.0),      # at onset: latency 0
        TrialResult("blocked", 5, True, 3.5, 2.5),      # 1.0 s after onset
        TrialResult("blocked", 6, False, None, 1.0),    # missed
    ]
    r = metrics(res)
    assert r["alarms_before_onset_count"] == 1 and r["alarms_before_onset"] == 1 / 5
    assert r["latency_trials"] == 3
    # the old rule averaged -0.6 in: mean 0.15, median 0.1, min < 0
    assert np.isclose(r["latency_mean"], 0.4) and np.isclose(r["latency_median"], 0.2)
    assert np.isclose(r["latency_max"], 1.0)
    # the verdicts stay: an alarm before onset still judges the failed trial failed
    assert r["missed_failures_count"] == 1 and r["false_alarms_count"] == 0
    assert res[1].latency is None and res[1].before_onset and res[1].as_row()["alarm_before_onset"] is True
    assert res[3].latency == 0.0 and not res[3].before_onset
    assert alarm_timing(None, 1.0) == (None, False) and alarm_timing(0.5, None) == (None, False)


def test_only_early_alarms_leave_latency_undefined_not_negative():
    r = metrics([TrialResult("success", 1, False, None, None), TrialResult("blocked", 2, True, 0.1, 1.0)])
    assert r["alarms_before_onset"] == 1.0 and r["latency_trials"] == 0
    assert not any(k.startswith("latency_") and k != "latency_trials" for k in r)


def test_judge_times_the_first_alarm_of_a_sequence_against_its_onset():
    class Above:  # alarms wherever the one column exceeds 0.5
        def alarm(self, x):
            return x.values[:, 0] > 0.5
    t = np.arange(10) * 0.1
    early = FeatureSeq(t=t, values=np.array([0, 1, 0, 0, 0, 1, 1, 0, 0, 0], float)[:, None], columns=("a",),
                       label="blocked", onset=0.5, meta={"seed": 1})
    late = FeatureSeq(t=t, values=np.array([0, 0, 0, 0, 0, 0, 0, 1, 1, 0], float)[:, None], columns=("a",),
                      label="blocked", onset=0.5, meta={"seed": 2})
    a, b = judge(Above(), [early, late])
    assert a.first_alarm == 0.1 and a.before_onset and a.latency is None
    assert np.isclose(b.latency, 0.2) and not b.before_onset
