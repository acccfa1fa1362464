"""Lever task: conformance (framework.testing's task checks on every outcome), that the
physics decides the outcome (the lid opens on success and stays shut when the latch is
stuck, angles read from the engine's hinge), that the latch's breakaway shows in the
robot's wrench as a peak then a drop, that the slip and the missing lid show as what
they are, and that bad parameters are refused before any simulation."""
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from framework import registry
from framework.errors import ConfigError
from framework.testing_sim import check_task
from framework.trial import UNACHIEVED
from plugins.tasks.lever import LeverTask, latch_torque

DEG = math.pi / 180
#: short trials: a faster lift to a smaller opening than the defaults
FAST = dict(open_angle=40 * DEG, speed=0.05, settle_time=0.2, hold_time=0.2)


def _robot(name):
    return registry.get("robot", name)()


def _backend(name):
    return registry.get("backend", name)()


@pytest.fixture(scope="module")
def trials():
    return check_task(LeverTask(**FAST), _robot("franka"), _backend("pybullet"), seed=0)


def _lift_force(tr, window=0.01):
    """The force lifting the lid (N, -F_z of wrench_B: the lid pressing the rod down),
    averaged over ``window`` s."""
    n = max(1, int(round(window * tr.meta["rate"])))
    return np.convolve(-tr["wrench_B"][:, 2], np.ones(n) / n, mode="same")


def _at(tr, t):
    return int(np.searchsorted(tr.t, t))


# -- the latch model (no simulation) ----------------------------------------------------
def test_latch_rises_to_breakaway_then_releases():
    task = LeverTask()
    th = np.linspace(0.0, 4 * DEG, 401)
    tau = np.array([latch_torque(x, task.latch_torque, task.latch_angle, task.latch_release) for x in th])
    k = int(np.argmax(tau))
    assert abs(th[k] - task.latch_angle) < 0.02 * DEG and abs(tau[k] - task.latch_torque) < 1e-3
    assert np.all(np.diff(tau[:k]) > 0) and tau[th >= task.latch_angle + task.latch_release].max() == 0.0


# -- simulated outcomes -----------------------------------------------------------------
def test_success_opens_the_lid(trials):
    tr = trials["success"]
    m = tr.meta
    assert m["lift_end"] == "open"
    # the engine's hinge angle, not the robot's estimate
    assert m["max_angle"] > 0.9 * FAST["open_angle"] and m["final_angle"] > 0.8 * FAST["open_angle"], m
    assert m["latch_release_time"] is not None and 0.0 < m["latch_release_time"] < tr.t[-1]
    assert [p[0] for p in m["phases"]] == ["engage", "lift", "hold"]


def test_breakaway_is_a_force_peak_then_a_drop(trials):
    tr = trials["success"]
    m = tr.meta
    f = _lift_force(tr)
    k = _at(tr, m["latch_release_time"])
    w = int(0.1 * m["rate"])
    peak = f[k - w:k + w // 5].max()
    after = np.median(f[k + w:k + 3 * w])  # the lid open on the rod: its spring and weight only
    # the peak carries the latch's breakaway torque through the rod's lever arm
    expected = m["breakaway_torque"] / m["rod_radius_from_hinge"]
    assert 0.7 * expected < peak < 1.6 * expected, (peak, expected)
    assert after < 0.35 * peak, (after, peak)
    # the rise comes before the release: the latch held while the set-point ran ahead
    assert f[k - w] < 0.6 * peak


def test_stuck_latch_stays_shut(trials):
    tr = trials["stuck_latch"]
    m, task = tr.meta, LeverTask(**FAST)
    assert m["max_angle"] < task.latch_play + 0.1 * DEG, math.degrees(m["max_angle"])
    assert m["latch_release_time"] is None and m["lift_end"] == "stall"
    f = _lift_force(tr)
    assert np.median(f[_at(tr, tr.t[-1] - 0.1):]) > 0.6 * task.max_force
    assert tr.onset == m["first_contact"] and 0.0 < tr.onset < dict(m["phases"])["lift"] + 0.1


def test_slip_drops_the_force_and_the_lid(trials):
    tr = trials["slip"]
    m, task = tr.meta, LeverTask(**FAST)
    assert tr.onset == m["slip_time"] is not None
    assert m["latch_release_time"] is None and abs(m["final_angle"]) < task.latch_angle
    f = _lift_force(tr)
    k, w = _at(tr, tr.onset), int(0.05 * m["rate"])
    assert f[k - w:k].max() > 1.5, f[k - w:k].max()  # pressing on the corner until it slid off
    assert np.abs(f[k + w:k + 3 * w]).max() < 0.8, np.abs(f[k + w:k + 3 * w]).max()


def test_missing_lid_is_free_space(trials):
    tr = trials["lid_missing"]
    assert np.abs(_lift_force(tr)).max() < 1.0
    assert 0.0 < tr.onset < dict(tr.meta["phases"])["lift"]
    assert tr.meta["first_contact"] is None


def test_lid_that_does_not_open_is_not_a_success():
    # 3 N cannot break a ~5 N latch: the robot stalls, and the trial says so
    tr = LeverTask(max_force=3.0, **FAST).run(_robot("franka"), _backend("pybullet"), "success", 0)
    assert tr.label == UNACHIEVED and tr.meta["requested"] == "success" and tr.onset is None
    assert "opened" in tr.meta["unachieved"] and tr.meta["lift_end"] == "stall"


@pytest.mark.parametrize("backend", ["mujoco", "drake"])
def test_other_engines_break_the_latch_as_pybullet(trials, backend):
    """The same lid on MuJoCo and Drake: it opens, and the breakaway peak matches
    pybullet's within 15 % (the latch is the task's model, the contact each engine's)."""
    tr = LeverTask(**FAST).run(_robot("franka"), _backend(backend), "success", 0)
    assert tr.label == "success", tr.meta.get("unachieved")
    peaks = []
    for t in (tr, trials["success"]):
        k, w = _at(t, t.meta["latch_release_time"]), int(0.1 * t.meta["rate"])
        peaks.append(_lift_force(t)[k - w:k + w // 5].max())
    assert abs(peaks[0] - peaks[1]) < 0.15 * peaks[1], peaks


@pytest.mark.parametrize("robot", ["ur5e", "ur10e"])
def test_universal_robots_open_the_lid(robot):
    tr = LeverTask(**FAST).run(_robot(robot), _backend("pybullet"), "success", 1)
    assert tr.label == "success" and tr.meta["max_angle"] > 0.9 * FAST["open_angle"], tr.meta.get("unachieved")


# -- configuration ----------------------------------------------------------------------
@pytest.mark.parametrize("kw, word", [
    (dict(latch_play=0.03), "latch_play"),
    (dict(engagement=0.009), "engagement"),
    (dict(slip_engagement=0.001), "slip_engagement"),
    (dict(slip_engagement=-0.004), "slip_engagement"),
    (dict(open_angle=2.0), "open_angle"),
    (dict(lid_length=0.5), "lid_length"),
    (dict(friction_spread=0.4), "friction_spread"),
    (dict(lid_position=(0.5, 0.0)), "lid_position"),
])
def test_invalid_params_refused(kw, word):
    with pytest.raises(ConfigError, match=word):
        LeverTask(**kw).run(_robot("franka"), _backend("pybullet"), "success", 0)


def test_unknown_outcome_refused():
    with pytest.raises(ConfigError, match="stuck_latch"):
        LeverTask().run(_robot("franka"), _backend("pybullet"), "jammed", 0)


def test_yaml_lists_every_parameter():
    node = yaml.safe_load((Path(__file__).parents[1] / "conf/task/lever.yaml").read_text())
    assert node.pop("_target_") == "plugins.tasks.lever.LeverTask"
    defaults = LeverTask.default_params()
    assert set(node) == set(defaults)
    for k, v in defaults.items():
        assert node[k] == (list(v) if isinstance(v, tuple) else v), k
