"""Plug task: conformance (framework.testing_sim.check_task), determinism, and that the
latch mechanism's physics decides the outcome: the catch (RJ45) or follower (USB) is
pushed aside by contact and snaps back (the click), the insertion force rises to a peak
and drops, the tug does not pull a latched plug out; an upside-down plug jams near the
entry and a latchless one comes back out. Short timings keep the file fast."""
import pathlib

import numpy as np
import pytest
import yaml

from framework import registry
from framework.errors import ConfigError, UnsupportedError
from framework.testing_sim import check_task
from plugins.backends.pybullet import PyBulletBackend
from plugins.robots.franka import Franka
from plugins.tasks.plug import CONNECTORS, PlugTask

#: short phases (s): 1 s insertion instead of 2
SHORT = dict(approach_time=0.15, insert_time=1.0, hold_time=0.15, tug_time=0.3, check_time=0.15, settle_time=0.1)


def _task(connector):
    return PlugTask(connector=connector, **SHORT)


@pytest.fixture(scope="module")
def rj45():
    """Every RJ45 outcome on pybullet."""
    return check_task(_task("rj45"), Franka(), PyBulletBackend(), seed=0)


@pytest.fixture(scope="module")
def usb():
    """USB success and the missing detent on MuJoCo."""
    return check_task(_task("usb"), Franka(), registry.get("backend", "mujoco")(), seed=0,
                      outcomes=("success", "no_latch"))


def _press(tr):
    """(t, force along the insertion axis pressing the plug in, N): wrench_B's F_z (the
    insertion axis is -z of B, so resistance to the push is +F_z in B)."""
    return tr.t, tr["wrench_B"][:, 2]


def _phase(tr, name):
    return dict(tr.meta["phases"])[name]


@pytest.mark.parametrize("which", ["rj45", "usb"])
def test_success_clicks_and_stays_latched(which, rj45, usb):
    tr = {"rj45": rj45, "usb": usb}[which]["success"]
    m, task = tr.meta, _task(which)
    D = CONNECTORS[which]["depth"]
    (_, _), drop = task._ride()
    assert m["latched"] and m["click_time"] is not None, m
    # the latch rode on the plug (pushed aside through contact), then fell back
    assert m["latch_lift_ride"] > 0.5 * drop, m["latch_lift_ride"]
    assert m["latch_lift_final"] < m["latch_lift_ride"] - 0.4 * drop
    # fully in before the tug, still in after it
    assert m["insertion_depth"] > D - 3e-4 and m["final_depth"] > D - 1e-3, m
    assert _phase(tr, "insert") < m["click_time"] < _phase(tr, "hold") + 0.05


@pytest.mark.parametrize("which", ["rj45", "usb"])
def test_insertion_force_peaks_then_drops_before_the_click(which, rj45, usb):
    tr = {"rj45": rj45, "usb": usb}[which]["success"]
    t, f = _press(tr)
    sel = (t >= _phase(tr, "insert")) & (t <= tr.meta["click_time"])
    fs = f[sel]
    k = int(np.argmax(fs))
    peak = fs[k]
    assert 4.0 < peak < 35.0, peak  # N: the latch's cam resistance (USB: the spec allows up to 35 N)
    # after the peak (the ramp's top, the follower over the plug's edge) the resistance
    # falls to sliding friction before the click
    assert k < len(fs) - 20
    assert fs[k + 1:].min() < 0.8 * peak, (peak, fs[k + 1:].min())
    # the force was low while the plug moved freely before meeting the latch
    early = (t >= _phase(tr, "insert")) & (t < _phase(tr, "insert") + 0.15)
    assert np.abs(f[early]).max() < 0.5 * peak


def test_tug_pulls_on_a_latched_plug_and_out_a_latchless_one(rj45, usb):
    for trials in (rj45, usb):
        ok, loose = trials["success"], trials["no_latch"]
        chk = lambda tr: tr.t >= _phase(tr, "check")  # noqa: E731
        # latched: the robot pulls (negative press force); latchless: the plug follows, ~0
        assert ok["wrench_B"][chk(ok), 2].mean() < -1.5
        assert abs(loose["wrench_B"][chk(loose), 2].mean()) < 1.0
        m = loose.meta
        assert m["click_time"] is None
        assert m["final_depth"] < m["insertion_depth"] - 1e-3, m


def test_upside_down_jams_near_the_entry(rj45):
    tr, task = rj45["upside_down"], _task("rj45")
    m = tr.meta
    assert m["insertion_depth"] < task.tab_offset + 0.003, m["insertion_depth"]
    assert m["click_time"] is None and m["latch_lift_max"] < 1e-4
    # the robot still pushes against the jam at the end
    assert tr["wrench_B"][tr.t >= _phase(tr, "check"), 2].mean() > 5.0
    assert _phase(tr, "insert") < tr.onset < _phase(tr, "hold")


def test_no_plug_and_onsets(rj45):
    tr = rj45["no_plug"]
    assert tr.meta["final_depth"] is None
    assert np.abs(tr["wrench_B"][:, :3]).max() < 2.0
    assert _phase(tr, "insert") < tr.onset < _phase(tr, "hold")
    nl = rj45["no_latch"]
    assert _phase(nl, "insert") < nl.onset < _phase(nl, "hold")
    assert rj45["success"].onset is None
    m = rj45["success"].meta
    assert [p[0] for p in m["phases"]] == ["approach", "insert", "hold", "tug", "check"]
    assert m["connector"] == "rj45" and m["requested"] == "success" and len(m["skill_frame"]) == 7


def test_invalid_params_refused():
    with pytest.raises(ConfigError, match="connector"):
        PlugTask(connector="hdmi").validate()
    with pytest.raises(ConfigError, match="latch_engagement"):
        PlugTask(latch_engagement=0.002).validate()
    with pytest.raises(ConfigError, match="latch_preload"):
        PlugTask(latch_preload=-1.0).validate()
    with pytest.raises(ConfigError, match="window_depth"):
        PlugTask(connector="usb", window_depth=0.002).validate()
    with pytest.raises(ConfigError, match="plug_stickout"):
        PlugTask(plug_stickout=0.01).validate()
    with pytest.raises(ConfigError, match="outcome"):
        PlugTask().run(Franka(), PyBulletBackend(), "melted", 0)


def test_robot_without_gripper_refused():
    class Bare(Franka):
        capabilities = ("joint_torque",)

    with pytest.raises(UnsupportedError, match="lacks gripper"):
        PlugTask().run(Bare(), PyBulletBackend(), "success", 0)


def test_conf_keys_equal_constructor_params():
    path = pathlib.Path(__file__).resolve().parents[1] / "conf" / "task" / "plug.yaml"
    cfg = yaml.safe_load(path.read_text())
    assert cfg.pop("_target_") == "plugins.tasks.plug.PlugTask"
    assert cfg == PlugTask.default_params()


@pytest.mark.parametrize("robot_name", ["ur5e", "ur10e"])
def test_the_ur_arms_latch_the_plug(robot_name):
    """Any arm with a gripper runs the task: the UR5e (flange F/T sensor, 500 Hz) and the
    UR10e (wrench from joint currents) click the RJ45 plug in and the tug leaves it in."""
    from plugins.robots.ur import UR5e, UR10e

    robot = {"ur5e": UR5e, "ur10e": UR10e}[robot_name]()
    tr = _task("rj45").run(robot, PyBulletBackend(), "success", 0)
    assert tr.label == "success" and tr.meta["rate"] == 500.0 and tr.meta["robot"] == robot_name
    assert tr.meta["latched"] and tr.meta["final_depth"] > CONNECTORS["rj45"]["depth"] - 1e-3
    assert ("ft_E" in tr.signals) == (robot_name == "ur5e")
