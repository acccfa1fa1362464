"""Lead-through task (Softbot paper): the task check suite (shrunk), labels that follow
the applied force and its direction, the push showing in the TX90's motor torques as
-J^T F against a push-free run of the same seed, the settled flag, the motion within
the region and speed limits, the other arms and engines, bad parameters and robots
refused. Trials of a few seconds keep the file fast."""
import numpy as np
import pytest

from framework import registry
from framework.errors import ConfigError, UnsupportedError
from framework.geometry import quat_to_matrix
from framework.testing import parametrize_with_checks
from plugins.tasks.leadthrough import CLASSES, DIRECTIONS, LeadThroughTask, push_profile, start_posture

#: dense pushes and rests in a few seconds
FAST = {"duration": 8.0, "push_gap": (0.2, 0.6), "push_hold": (0.5, 1.0), "rest_probability": 0.7,
        "rest_time": (1.0, 2.0), "move_time": (0.8, 1.5), "settle_time": 0.1}


def _plugin(kind, name, **kw):
    return registry.get(kind, name)(**kw)


_CACHE = {}


def _trial(robot="tx90", backend="pybullet", seed=0, **kw):
    key = (robot, backend, seed, tuple(sorted(kw.items())))
    if key not in _CACHE:
        _CACHE[key] = LeadThroughTask(**{**FAST, **kw}).run(_plugin("robot", robot), _plugin("backend", backend),
                                                            "success", seed)
    return _CACHE[key]


@parametrize_with_checks([LeadThroughTask(duration=2.0, settle_time=0.05)], robot=_plugin("robot", "tx90"),
                         backend=_plugin("backend", "pybullet"))
def test_checks_pybullet(check):
    check()  # the one outcome (label, signals, onset None, meta), again from the same seed: identical


def test_push_profile_and_directions():
    assert np.allclose(np.linalg.norm(DIRECTIONS, axis=1), 1) and DIRECTIONS.shape == (len(CLASSES) - 1, 3)
    assert len({tuple(d) for d in DIRECTIONS}) == 10
    t0, rise, hold, fall, peak = 1.0, 0.2, 0.5, 0.4, 30.0
    f = push_profile(np.array([0.9, 1.0, 1.1, 1.2, 1.5, 1.9, 2.1, 2.2]), t0, rise, hold, fall, peak)
    assert np.allclose(f, [0, 0, 15, 30, 30, 15, 0, 0])  # minimum jerk: half-way at half the ramp
    assert push_profile(1.1, t0, rise, hold, fall, peak) == pytest.approx(15.0)


def test_start_posture_faces_out():
    robot, sim = _plugin("robot", "tx90"), _plugin("backend", "pybullet").create(_plugin("robot", "tx90"), seed=0)
    try:
        region = (0.45, -0.1, 0.4, 0.55, 0.1, 0.6)
        q = start_posture(robot, sim.model, region, limits=sim.arm_joint_limits())
        pose = sim.model.fk(q)
        assert np.allclose(pose[:3], (0.5, 0.0, 0.5), atol=1e-3)
        assert np.allclose(quat_to_matrix(pose[3:])[:, 2], (1, 0, 0), atol=1e-2)  # z_E along +x_B
        with pytest.raises(UnsupportedError, match="task.region"):
            start_posture(robot, sim.model, (2.0, 0, 0.5, 2.1, 0.1, 0.6), limits=sim.arm_joint_limits())
    finally:
        sim.close()


def test_labels_follow_the_applied_force():
    tr = _trial()
    task = LeadThroughTask(**FAST)
    assert tr.meta["classes"] == list(CLASSES) and tr.sample_labels.shape == tr.t.shape
    assert np.allclose(np.diff(tr.t), 1 / 25) and tr.t[0] == 0
    F = tr["push_E"]
    mag = np.linalg.norm(F, axis=1)
    lab = tr.sample_labels
    assert np.array_equal(lab != 0, mag >= task.label_threshold)
    on = lab != 0
    assert np.allclose(F[on] / mag[on, None], DIRECTIONS[lab[on] - 1])
    # the magnitudes are the pushes listed in meta, at the sample times
    want = np.zeros(len(tr))
    for t0, rise, hold, fall, peak, _ in tr.meta["pushes"]:
        want += push_profile(tr.t, t0, rise, hold, fall, peak)
    assert np.allclose(mag, want)
    assert len(set(lab[on])) >= 4 and on.mean() > 0.3 and (~on).mean() > 0.1  # several directions, and rest


def test_the_push_shows_in_the_motor_torques():
    """The same seed without pushes (gaps longer than the trial: the same moves, rests and
    noise): where a push holds its peak, the motor torques differ by -J^T F (the servo's
    effort against the push, F the force in B through the flange orientation)."""
    tr, free = _trial(), _trial(push_gap=(100.0, 200.0))
    assert np.all(free["push_E"] == 0) and np.array_equal(free["q"][:5], tr["q"][:5])
    robot = _plugin("robot", "tx90")
    sim = _plugin("backend", "pybullet").create(robot, seed=0)
    try:
        dtau = tr["tau"] - free["tau"]
        expected = np.empty_like(dtau)
        for i in range(len(tr)):
            F_B = quat_to_matrix(tr["pose_B_E"][i, 3:]) @ tr["push_E"][i]
            expected[i] = -sim.model.jacobian(tr["q"][i])[:3].T @ F_B
    finally:
        sim.close()
    # samples 0.2 s into the hold of a push of at least 15 N
    steady = np.zeros(len(tr), bool)
    for t0, rise, hold, fall, peak, _ in tr.meta["pushes"]:
        steady |= (peak >= 15.0) & (tr.t >= t0 + rise + 0.2) & (tr.t <= t0 + rise + hold)
    assert steady.sum() >= 10
    err = np.linalg.norm(dtau[steady] - expected[steady], axis=1) / np.linalg.norm(expected[steady], axis=1)
    assert np.median(err) < 0.02 and err.max() < 0.1, (np.median(err), err.max())  # measured 0.15 %, 0.22 %
    quiet = np.linalg.norm(tr["push_E"], axis=1) == 0
    assert np.abs(dtau[quiet]).max() < np.abs(dtau[steady]).max()  # without a push the torques nearly agree


def test_settled_at_rests_and_not_while_moving():
    tr = _trial(push_gap=(1.5, 3.0))  # sparser pushes: rests without one
    task = LeadThroughTask(**FAST)
    settled = tr["settled"][:, 0]
    assert set(np.unique(settled)) == {0.0, 1.0}
    rests = [(t0, t1) for kind, t0, t1 in tr.meta["segments"] if kind == "rest"]
    moves = [(t0, t1) for kind, t0, t1 in tr.meta["segments"] if kind == "move"]
    assert rests and moves
    pushed = np.zeros(len(tr), bool)  # during a push and 0.3 s after (the arm springs back)
    for t0, rise, hold, fall, peak, _ in tr.meta["pushes"]:
        pushed |= (tr.t > t0) & (tr.t < t0 + rise + hold + fall + 0.3)
    for t0, t1 in moves:
        assert np.all(settled[(tr.t >= t0) & (tr.t < t1)] == 0)
    quiet_rest = np.zeros(len(tr), bool)
    for t0, t1 in rests:
        quiet_rest |= (tr.t >= t0 + 0.3) & (tr.t < t1)
    quiet_rest &= ~pushed
    assert quiet_rest.sum() >= 5 and np.all(settled[quiet_rest] == 1)
    assert np.all(np.abs(tr["dq"][settled == 1]).max(axis=1) < task.settle_speed)
    dq_moving = np.abs(tr["dq"][settled == 0]).max(axis=1)
    assert np.median(dq_moving) > 10 * task.settle_speed


def test_motion_stays_in_the_region_facing_out_within_the_speed_limits():
    tr = _trial()
    task = LeadThroughTask(**FAST)
    box = np.array(task.region)
    p = tr["pose_B_E"][:, :3]
    assert np.all(p >= box[:3] - 0.03) and np.all(p <= box[3:] + 0.03)
    assert np.all(np.ptp(p, axis=0) > 0.3 * (box[3:] - box[:3]))  # it moves about the whole box
    z_E = np.array([quat_to_matrix(q)[:, 2] for q in tr["pose_B_E"][:, 3:]])
    assert np.all(z_E[:, 0] > np.cos(0.2))  # facing out (+x_B), pitch 0
    free = _trial(push_gap=(100.0, 200.0))
    assert np.abs(free["dq"]).max() <= 1.1 * task.joint_speed
    assert np.linalg.norm(free["twist_B"][:, :3], axis=1).max() <= 1.1 * task.speed


def test_seeds_differ():
    a, b = _trial(duration=2.0), _trial(duration=2.0, seed=1)
    assert not np.array_equal(a["q"], b["q"]) and a.meta["pushes"] != b.meta["pushes"]


@pytest.mark.parametrize("robot,kw", [("ur5e", {}), ("franka", {})])
def test_other_arms_decimated_to_the_sample_rate(robot, kw):
    tr = _trial(robot=robot, duration=1.5, push_gap=(0.1, 0.2), **kw)
    assert np.allclose(np.diff(tr.t), 1 / 25) and len(tr) == 38
    assert set(LeadThroughTask.signals) <= set(tr.signals) and set(_plugin("robot", robot).provides) <= set(tr.signals)
    assert (tr.sample_labels != 0).any() and np.all(np.isfinite(tr["q"]))


@pytest.mark.parametrize("backend", ["mujoco", "drake"])
def test_other_engines(backend):
    tr = _trial(backend=backend, duration=1.5, push_gap=(0.1, 0.2))
    assert len(tr) == 38 and (tr.sample_labels != 0).any() and tr.meta["backend"] == backend
    assert np.all(np.isfinite(tr["tau"])) and np.ptp(tr["pose_B_E"][:, :3], axis=0).max() > 0.01


@pytest.mark.parametrize("kw,name", [
    ({"force_min": 60.0}, "force_min"), ({"label_threshold": 10.0}, "label_threshold"),
    ({"push_ramp": (0.5, 0.1)}, "push_ramp"), ({"region": (0.4, 0.0, 0.3)}, "region"),
    ({"region": (0.6, -0.2, 0.3, 0.4, 0.2, 0.6)}, "region"), ({"duration": -1.0}, "duration"),
    ({"rest_probability": 1.5}, "rest_probability"), ({"sample_rate": 0.0}, "sample_rate"),
])
def test_bad_params_refused(kw, name):
    with pytest.raises(ConfigError, match=name) as exc:
        LeadThroughTask(**kw).validate()
    assert "\n" not in str(exc.value)


def test_unsupported_robots_and_rates_refused_before_simulating():
    pybullet = _plugin("backend", "pybullet")
    for robot in ("pr2", "baxter"):
        with pytest.raises(UnsupportedError, match=robot):
            LeadThroughTask().run(_plugin("robot", robot), pybullet, "success", 0)
    with pytest.raises(UnsupportedError, match="mounting"):
        LeadThroughTask().check_supported(_plugin("robot", "franka", mounting="wall"), pybullet)
    with pytest.raises(UnsupportedError, match="sample_rate"):
        LeadThroughTask(sample_rate=30.0).check_supported(_plugin("robot", "tx90"), pybullet)
    with pytest.raises(UnsupportedError, match="task.pitch"):  # the Franka cannot face out level there
        LeadThroughTask(duration=1.0, pitch=0.0).run(_plugin("robot", "franka"), pybullet, "success", 0)
