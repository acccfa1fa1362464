"""Push task (CITR paper): the task check suite on pybullet and MuJoCo, the press force
near push_force on success and equal to the engine's contact force, the failures
physically different, the contact angles turning the wrench in B, bad parameters refused.

Short phases (``FAST``) keep each trial about a second of simulated time."""
import math

import numpy as np
import pytest

from framework import registry
from framework.errors import ConfigError, UnsupportedError
from framework.testing import parametrize_with_checks
from plugins.tasks.push import PushTask

FAST = {"approach_time": 0.4, "press_time": 0.5, "retract_time": 0.2, "settle_time": 0.05}
DEG45 = math.pi / 4


def _plugin(kind, name):
    return registry.get(kind, name)()


@parametrize_with_checks([PushTask(**FAST)], robot=_plugin("robot", "franka"), backend=_plugin("backend", "pybullet"))
def test_checks_pybullet(check):
    check()  # every outcome once (label, signals, onset, meta), the first twice (determinism)


@parametrize_with_checks([PushTask(**FAST)], robot=_plugin("robot", "ur5e"), backend=_plugin("backend", "mujoco"))
def test_checks_mujoco(check):
    check()


_CACHE = {}


def _trial(outcome="success", robot="franka", backend="pybullet", seed=0, **kw):
    key = (outcome, robot, backend, seed, tuple(sorted(kw.items())))
    if key not in _CACHE:
        _CACHE[key] = PushTask(**{**FAST, **kw}).run(_plugin("robot", robot), _plugin("backend", backend), outcome, seed)
    return _CACHE[key]


def _press(tr):
    """Samples of the press phase after its first 0.2 s (the contact transient)."""
    ph = dict(tr.meta["phases"])
    return (tr.t >= ph["press"] + 0.2) & (tr.t < ph["retract"])


def _normal(xi, phi):
    """The surface's outward normal R_x(xi) R_y(phi) z_B, written out."""
    return np.array([math.sin(phi), -math.sin(xi) * math.cos(phi), math.cos(xi) * math.cos(phi)])


@pytest.mark.parametrize("robot,backend", [("franka", "pybullet"), ("ur5e", "mujoco"), ("ur10e", "drake")])
def test_success_presses_with_the_commanded_force_from_the_engine_contact(robot, backend):
    tr = _trial("success", robot, backend)
    m = _press(tr)
    f = tr["wrench_B"][m, :3]
    fn = f @ _normal(0.0, 0.0)
    # push_force within the model's gravity error at E (5 % masses) and the sensor's noise
    assert abs(fn.mean() - 20.0) < 3.0, fn.mean()
    # the robot's estimate equals what the engine's contact carries (the cap's force
    # sensor), within its noise over 0.3 s: the UR10e's current-based estimate is the noisiest
    tol = {"franka": 0.5, "ur5e": 1.5, "ur10e": 3.0}[robot]
    assert abs(fn.mean() - tr.meta["surface_force"][0]) < tol
    assert tr.meta["surface_force"][0] > 18.0
    # pressing: negative F_z in S; the sphere sits in the stiff HDPE (tens of um)
    assert tr["wrench_S"][m, 2].mean() < -18.0
    assert 0.0 < tr.meta["final_depth"] < 1e-4


def test_failures_differ_physically():
    ok, none, soft, off = (_trial(o) for o in ("success", "no_surface", "soft_surface", "displaced"))
    n = _normal(0.0, 0.0)
    m = _press(ok)
    # no surface: no contact force at all, the estimate near zero
    assert none.meta["surface_force"] == [0.0, 0.0] and none.meta["final_depth"] is None
    assert np.abs(none["wrench_B"][m, :3] @ n).mean() < 2.0
    # soft cap: the sphere sinks about a millimetre (HDPE: tens of um), and the rubber
    # cushions the impact that the stiff HDPE turns into a force peak
    assert soft.meta["final_depth"] > 0.5e-3 > 1e-4 > ok.meta["final_depth"]
    peak = lambda tr: (tr["wrench_B"][:, :3] @ n).max()  # noqa: E731
    assert peak(ok) > 1.5 * peak(soft), (peak(ok), peak(soft))
    # displaced cap: the sphere slips off the rim; the force leaves the normal by far
    f = off["wrench_B"][m, :3].mean(0)
    assert math.degrees(math.acos(f @ n / np.linalg.norm(f))) > 20.0
    assert off.meta["final_depth"] > 2e-3  # below the cap's top, beside it
    assert np.linalg.norm(off.meta["cap_offset"]) > PushTask().cap_radius
    # onsets: the set-point reaching the believed surface; the first contact
    assert 0.0 < none.onset < FAST["approach_time"]
    assert 0.0 < soft.onset < FAST["approach_time"] and 0.0 < off.onset < FAST["approach_time"]


@pytest.mark.parametrize("xi,phi", [(DEG45, 0.0), (-DEG45, 0.0), (0.0, DEG45), (0.0, -DEG45)])
def test_contact_angles_turn_the_wrench_in_B(xi, phi):
    tr = _trial("success", xi=xi, phi=phi)
    m = _press(tr)
    n = _normal(xi, phi)
    assert np.allclose(tr.meta["surface_normal"], n, atol=1e-9)
    w = tr["wrench_B"][m].mean(0)
    f, mom = w[:3], w[3:]
    # the force along the tilted normal (friction holds a few degrees of tangential force)
    assert math.degrees(math.acos(f @ n / np.linalg.norm(f))) < 10.0
    assert abs(f @ n - 20.0) < 3.0
    # the moment about E from the sphere's lever arm: (tool_offset z_E - tool_radius n) x f
    task = PushTask()
    arm = task.tool_offset * np.array([0.0, 0.0, -1.0]) - task.tool_radius * n
    assert np.allclose(mom, np.cross(arm, f), atol=0.06), (mom, np.cross(arm, f))
    # about -x_B for xi > 0, -y_B for phi > 0: tool_offset F sin(angle) ~ 0.4 N m
    axis = 3 if xi else 4
    assert np.sign(w[axis]) == -np.sign(xi or phi) and abs(w[axis]) > 0.25


def test_angles_on_the_ur10e_and_drake():
    """A tilted surface on the paper's UR10e (noisy current-based estimate), on Drake."""
    tr = _trial("success", "ur10e", "drake", xi=0.0, phi=-DEG45)
    f = tr["wrench_B"][_press(tr), :3].mean(0)
    n = _normal(0.0, -DEG45)
    assert math.degrees(math.acos(f @ n / np.linalg.norm(f))) < 12.0
    assert abs(tr.meta["surface_force"][0] - 20.0) < 3.0


def test_set_points_follow_the_schedule():
    """approach -> press depth -> back to the start gap; the TCP moves along z_S."""
    from plugins.tasks.push import _PushSkill, contact_frames
    robot = _plugin("robot", "franka")
    task = PushTask(**FAST)
    R_BS, R_BE = contact_frames(0.3, -0.2)
    skill = _PushSkill(task, robot, task.skill_frame(robot), R_BS, R_BE, None, None, None)
    t = np.array([-0.1, 0.0, FAST["approach_time"], 0.6, skill.duration])
    z = skill.setpoints(t)
    depth = task.push_force / robot.cart_stiffness_trans + task.depth_margin
    assert np.allclose(z, [-task.start_gap, -task.start_gap, depth, depth, -task.start_gap])
    P = skill.positions(t)
    assert np.allclose(P[2] - P[0], (depth + task.start_gap) * R_BS[:, 2])
    assert 0.0 < skill.touch_time() < FAST["approach_time"]


def test_bad_params_and_outcome_are_refused():
    with pytest.raises(ConfigError, match="xi"):
        PushTask(xi=2.0).validate()
    with pytest.raises(ConfigError, match="phi"):
        PushTask(phi="45").validate()
    with pytest.raises(ConfigError, match="push_force"):
        PushTask(push_force=-1.0).validate()
    with pytest.raises(ConfigError, match="position"):
        PushTask(position=(0.4, 0.0)).validate()
    with pytest.raises(ConfigError, match="friction_spread"):
        PushTask(friction=0.2, friction_spread=0.2).validate()
    with pytest.raises(ConfigError, match="surface_error"):
        PushTask(surface_error=0.004).validate()
    with pytest.raises(ConfigError, match="outcome"):
        PushTask(**FAST).run(_plugin("robot", "franka"), _plugin("backend", "pybullet"), "crushed", 0)


def test_unreachable_surface_is_refused_before_simulating():
    with pytest.raises(UnsupportedError, match="cannot reach"):
        PushTask(position=(2.0, 0.0, 0.2)).run(_plugin("robot", "franka"), _plugin("backend", "pybullet"), "success", 0)


def test_conf_keys_equal_constructor_params():
    import pathlib
    import yaml
    path = pathlib.Path(__file__).resolve().parents[1] / "conf" / "task" / "push.yaml"
    cfg = yaml.safe_load(path.read_text())
    assert cfg.pop("_target_") == "plugins.tasks.push.PushTask"
    assert cfg == PushTask.default_params()


def test_robot_without_a_wrench_is_refused_naming_it():
    with pytest.raises(UnsupportedError, match="wrench_B"):
        PushTask().check_supported(_plugin("robot", "tx90"), _plugin("backend", "pybullet"))
