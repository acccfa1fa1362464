"""Online lead-through (plugins/tasks/leadthrough_online.py) with stand-in classifiers:
one that reports the simulated operator's own push (the law and the operator then lead
the flange to a goal), one that always says "+z" (the flange runs into the workspace's
wall: refused, the robot holds); the per-sample step reads what the robot reports."""
import numpy as np
import pytest

from framework.errors import ConfigError
from framework.registry import load_plugins
from plugins.tasks import leadthrough as lt
from plugins.tasks import leadthrough_online as online


def _plugin(kind, name, **kw):
    return load_plugins()[kind][name].cls(**kw)


class _Oracle:
    """A classifier stand-in whose monitor answers the class the operator pushes."""

    def __init__(self, operator=None, constant=None):
        self.operator, self.constant, self.rows = operator, constant, []

    def monitor(self):
        outer = self

        class _M:
            def classify(self, t, row):
                assert np.all(np.isfinite(row)) and row.shape == (440,)
                outer.rows.append(row)
                return outer.constant if outer.constant is not None else outer.operator._pushed
        return _M()


@pytest.fixture(scope="module")
def setup():
    robot = _plugin("robot", "tx90")
    sim = _plugin("backend", "pybullet").create(robot, seed=0)
    task = lt.LeadThroughTask()
    q0, servo = online.leadthrough_servo(robot, sim.model, task.region, 0.0, sim.arm_joint_limits())
    yield robot, sim, task, q0, servo
    sim.close()


def test_operator_and_law_reach_a_goal(setup):
    robot, sim, task, q0, servo = setup
    op = online.Operator(tolerance=0.01)
    clf = _Oracle(op)
    start = sim.model.fk(q0)[:3]
    goal = start + np.array([0.0, 0.06, -0.04])
    res = online.lead_to_points(sim, robot, clf, _plugin("feature", "softbot_window"), [goal], q0, operator=op,
                                speed=0.05, max_time=20.0, servo=servo, workspace=np.reshape(task.region, (2, 3)) +
                                [[-0.05] * 3, [0.05] * 3])
    r = res[0]
    assert r["time"] is not None and r["distance"] < 0.01, (r["distance"], r["time"])
    assert not r["refusals"]
    log = r["log"]
    assert set(np.unique(log["pushed"])) - {0}  # the operator pushed, in some direction
    assert len(clf.rows) == len(log["t"]) and np.allclose(np.diff(log["t"]), 1 / 25)
    assert np.all(log["cost"] >= 0)
    # each sample reports the torque the servo applied in its cycle (not the previous
    # cycle's set-point: moving at 0.05 m/s that differs by kp dq dt, tens of N m)
    n = len(log["tau_applied"])
    assert n >= len(log["t"]) - 1
    assert np.abs(log["tau"][:n] - log["tau_applied"]).max() < 1e-9
    assert np.abs(log["tau"]).max() > 1.0


def test_leaving_the_workspace_is_refused_and_the_robot_holds(setup):
    robot, sim, task, q0, servo = setup
    op = online.Operator()
    box = np.reshape(task.region, (2, 3))
    start = sim.model.fk(q0)[:3]
    goal = start + np.array([0.2, 0.0, 0.0])  # out along +x_B = the flange's +z: past the box's wall
    res = online.lead_to_points(sim, robot, _Oracle(constant=lt.CLASSES.index("+z")),
                                _plugin("feature", "softbot_window"), [goal], q0, operator=op, speed=0.1,
                                max_time=4.0, servo=servo, workspace=box)
    r = res[0]
    assert r["refusals"] and "workspace box" in r["refusals"][0][1]
    x = r["log"]["position"][:, 0]
    assert x.max() <= box[1, 0] + 0.003  # m: the set-point stopped at the wall, the flange within the servo's give
    assert r["time"] is None


def test_joint_limit_refused(setup):
    robot, sim, task, q0, servo = setup
    lo, hi = sim.arm_joint_limits()
    near = q0.copy()
    near[0] = hi[0] - 0.06  # 0.01 rad from the 0.05 rad margin
    res = online.lead_to_points(sim, robot, _Oracle(constant=lt.CLASSES.index("-y")),
                                _plugin("feature", "softbot_window"), [sim.model.fk(near)[:3] + [0, 0.3, 0]], near,
                                operator=online.Operator(), speed=0.1, max_time=3.0, servo=servo)
    assert any("joint" in why for _, why in res[0]["refusals"])
    assert np.all(res[0]["q"] <= hi) and np.all(res[0]["q"] >= lo)


def test_bad_rates_are_refused(setup):
    robot, sim, task, q0, servo = setup
    with pytest.raises(ConfigError, match="sample_rate"):
        online.lead_to_points(sim, robot, _Oracle(constant=0), _plugin("feature", "softbot_window"), [], q0,
                              sample_rate=33.0)
    with pytest.raises(ConfigError, match="speed"):
        online.lead_to_points(sim, robot, _Oracle(constant=0), _plugin("feature", "softbot_window"), [], q0,
                              speed=0.0)


def test_play_back_reaches_recorded_poses(setup):
    robot, sim, task, q0, servo = setup
    box = np.reshape(task.region, (2, 3))
    poses = [lt.start_posture(robot, sim.model, tuple(np.r_[c, c]), 0.0, sim.arm_joint_limits())
             for c in (box[0] + 0.05, box[1] - 0.05, (box[0] + box[1]) / 2)]
    sim.reset(q0)
    out = online.play_back(sim, robot, poses, [1, 2, 1, 3], move_time=1.5, dwell=0.5)
    assert out["order"] == [1, 2, 1, 3] and len(out["errors"]) == 4
    assert out["max_error"] < 0.002


def test_each_lead_starts_afresh(setup):
    """Three leads of the same 40 mm: each takes about as long as the first (the operator
    kept the previous lead's observations, whose later time stamps held stale positions
    in view: the times added up, 1.4, 3.1, 6.5 s)."""
    robot, sim, task, q0, servo = setup
    op = online.Operator(tolerance=0.01)
    start = sim.model.fk(q0)[:3]
    goals = [start + [0.0, 0.04, 0.0], start + [0.0, 0.04, -0.04], start + [0.0, 0.0, -0.04]]
    res = online.lead_to_points(sim, robot, _Oracle(op), _plugin("feature", "softbot_window"), goals, q0, operator=op,
                                speed=0.05, max_time=20.0, servo=servo)
    times = [r["time"] for r in res]
    assert all(t is not None for t in times) and max(times) < 2.0 * min(times), times
