"""Screw task: conformance and determinism, and that the thread model decides the
outcome: the thread start drops in one revolution later on the second turn, the screw
advances a pitch per turn only when engaged, and the drop shakes the wrench. The trial
tests run on every backend the task supports (``ScrewTask.backends``); the others must
refuse it. The unscrewing variant (``operation: unscrew``, on pybullet): the screw rises
about a pitch per counter-clockwise revolution and comes out; a bolt longer than the
robot believes stays in the thread."""
import math

import numpy as np
import pytest

from framework import registry
from framework.errors import ConfigError, UnsupportedError
from framework.testing_sim import check_task
from plugins.backends.pybullet import PyBulletBackend
from plugins.robots.franka import Franka
from plugins.tasks.screw import ScrewTask

# shorter regrasps, hold and search limit than the defaults: the same physics, less time
FAST = dict(regrasp_time=1.5, hold_time=0.1, settle_time=0.1, insert_time=0.5, tighten_speed=2.5,
            max_search_turns=1.25)
OUTCOMES = ("success_first_turn", "success_second_turn", "no_thread", "no_screw")
ENGINES = ("pybullet", "drake", "mujoco")


@pytest.fixture(scope="module")
def task():
    return ScrewTask(**FAST)


@pytest.fixture(scope="module", params=ScrewTask.backends)
def trials(task, request):
    backend = registry.get("backend", request.param)()
    return check_task(task, Franka(), backend, seed=0, outcomes=OUTCOMES)


def _extra_turns(task, tr):
    """Revolutions turned before the drop beyond those the sampled start angle needs."""
    m = tr.meta
    r = task._r
    half = 0.5 * task.tooth_width / (0.5 * (r[1] + r[2]))
    return m["turns_to_engage"] - (m["search_angle_to_start"] + half) / (2 * math.pi)


def test_second_turn_one_revolution_later(task, trials):
    first, second = trials["success_first_turn"], trials["success_second_turn"]
    assert abs(_extra_turns(task, first)) < 0.15, first.meta
    assert abs(_extra_turns(task, second) - 1.0) < 0.15, second.meta
    assert second.meta["engagement_time"] > first.meta["engagement_time"]
    assert second.meta["search_angle_to_start"] < task.touch_angle() < first.meta["search_angle_to_start"]


def test_advance_only_when_engaged(task, trials):
    nominal = task.pitch * task.engaged_turns
    for o in ("success_first_turn", "success_second_turn"):
        m = trials[o].meta
        assert m["engaged"], m
        assert abs(m["final_advance"] - nominal) < 0.5 * task.pitch, (o, m["final_advance"])
        assert abs(m["final_tip_depth"] - task.length) < 0.1e-3, (o, m["final_tip_depth"])  # head on the seat
    m = trials["no_thread"].meta
    assert not m["engaged"]
    assert abs(m["final_advance"]) < 0.25e-3, m["final_advance"]  # well below a pitch x engaged_turns
    assert abs(m["final_tip_depth"] - task.thread_start_depth()) < 0.2e-3
    assert trials["no_screw"].meta["final_tip_depth"] is None
    # nothing to push on (the estimate still shows the fast wrist turns of the regrasps)
    free = np.median(np.abs(trials["no_screw"]["wrench_S"][:, 2]))
    assert free < 0.3 * np.median(np.abs(trials["success_first_turn"]["wrench_S"][:, 2])), free


def test_engagement_transient(trials):
    tr = trials["success_first_turn"]
    t, fz = tr.t, tr["wrench_S"][:, 2]
    d = np.diff(fz)
    quiet = (t[1:] > 0.05) & (t[1:] < 0.4)  # free motion during insert
    noise = d[quiet].std()
    te = tr.meta["engagement_time"]
    near = (t[1:] > te - 0.05) & (t[1:] < te + 0.05)
    assert np.abs(d[near]).max() > 10 * noise, (np.abs(d[near]).max(), noise)
    # the drop: the push vanishes while the screw falls, then the thread stops it
    assert np.ptp(fz[(t > te - 0.05) & (t < te + 0.05)]) > 5.0


def test_onsets_and_phases(task, trials):
    for o in ("no_thread", "no_screw"):
        tr = trials[o]
        search = dict(tr.meta["phases"])["search"]
        assert search < tr.onset < search + 4.0, (o, tr.onset)
    assert [p[0] for p in trials["success_first_turn"].meta["phases"]] == ["insert", "search", "tighten", "hold"]


def test_invalid_params_refused():
    with pytest.raises(ConfigError, match="pitch"):
        ScrewTask(pitch=0.001).validate()
    with pytest.raises(ConfigError, match="tooth_thickness"):
        ScrewTask(tooth_thickness=5e-4).validate()
    with pytest.raises(ConfigError, match="wrist"):
        ScrewTask(engaged_turns=1.0).validate()
    with pytest.raises(ConfigError, match="outcome"):
        ScrewTask().run(Franka(), PyBulletBackend(), "success", 0)


@pytest.mark.parametrize("name", [e for e in ENGINES if e not in ScrewTask.backends])
def test_unsupported_backends_refused(name):
    with pytest.raises(UnsupportedError, match="backend"):
        ScrewTask().run(Franka(), registry.get("backend", name)(), "success_first_turn", 0)


def test_mujoco_release_keeps_the_motion():
    """The regrasp's release on MuJoCo (the held body gets its free joint back in a
    recompiled world) keeps the arm's state and the released body's pose and velocity
    (before: the body restarted at rest)."""
    from framework.scene import Cylinder

    robot = Franka()
    with registry.get("backend", "mujoco")().create(robot) as sim:
        sim.reset(np.asarray(robot.home, float))
        p = sim.pose()
        body = sim.add_body([Cylinder(0.0035, 0.01)], tuple(p[:3] - [0.0, 0.0, 0.03]) + (0.0, 0.0, 0.0, 1.0),
                            mass=0.0065)
        grip = sim.attach_to_ee(body)
        tau = np.zeros(robot.dof)
        tau[0] = 3.0
        for _ in range(99):
            sim.step(tau)
        before = sim.body_pose(body)[:3]
        sim.step(tau)
        held = sim.body_pose(body)[:3]
        v_held = (held - before) / sim.timestep
        assert np.linalg.norm(v_held) > 0.1, v_held  # it moves with the hand
        q, dq = sim.state()
        sim.release(grip)
        q2, dq2 = sim.state()
        np.testing.assert_array_equal(q2, q)
        np.testing.assert_array_equal(dq2, dq)
        np.testing.assert_allclose(sim.body_pose(body)[:3], held, atol=1e-12)
        sim.step(tau)
        v_free = (sim.body_pose(body)[:3] - held) / sim.timestep
        # the same velocity, less what one step of gravity and the hand's pull changed
        assert np.linalg.norm(v_free - v_held) < 0.2 * np.linalg.norm(v_held), (v_held, v_free)


def test_mujoco_held_screw_contacts_are_newton_per_metre():
    """On MuJoCo the held screw (part of the hand link) touches the static hole through
    MuJoCo's own contacts with the screw geom's parameters in N/m (MuJoCo's direct
    solref: negative; no explicit pair), rebuilt at every release (the free screw's
    pair: a time constant, positive) and grasp."""
    from framework.scene import Box, Cylinder

    robot = Franka()
    with registry.get("backend", "mujoco")().create(robot) as sim:
        sim.reset(np.asarray(robot.home, float))
        p = sim.pose()
        hole = sim.add_body([Box((0.01, 0.01, 0.002), (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))],
                            tuple(p[:3] - [0.0, 0.0, 0.05]) + (0.0, 0.0, 0.0, 1.0))
        screw = sim.add_body([Cylinder(0.0035, 0.01)], tuple(p[:3] - [0.0, 0.0, 0.03]) + (0.0, 0.0, 0.0, 1.0),
                             mass=0.0065)

        def solrefs():  # (the pairs' solref[0], the screw geom's solref[0])
            sim.step(np.zeros(robot.dof))
            m = sim.m
            ids = {sim._record(b).bodies[0] for b in (hole, screw)}
            g = int(np.flatnonzero(m.geom_bodyid == sim._record(screw).bodies[0])[0])
            return [float(m.pair_solref[i][0]) for i in range(m.npair)
                    if {int(m.geom_bodyid[m.pair_geom1[i]]), int(m.geom_bodyid[m.pair_geom2[i]])} == ids], \
                float(m.geom_solref[g][0])

        grip = sim.attach_to_ee(screw)
        held = solrefs()
        sim.release(grip)
        free = solrefs()
        sim.attach_to_ee(screw)
        again = solrefs()
    assert held[0] == [] and held[1] < 0, held
    assert len(free[0]) == 1 and free[0][0] > 0 and free[1] > 0, free
    assert again[0] == [] and again[1] == pytest.approx(held[1], rel=1e-3)  # A0 follows the arm a little


# the unscrewing variant, short: a bolt engaged 0.75 revolutions beyond the thread start
UNSCREW = dict(FAST, operation="unscrew", bolt_turns=0.75, lift_time=0.5)
UNSCREW_OUTCOMES = ("no_screw", "success_unscrewed", "long_bolt")  # the first is run twice (determinism)


@pytest.fixture(scope="module")
def unscrew_task():
    return ScrewTask(**UNSCREW)


@pytest.fixture(scope="module")
def unscrew_trials(unscrew_task):
    assert set(UNSCREW_OUTCOMES) == set(unscrew_task.outcomes)
    return check_task(unscrew_task, Franka(), PyBulletBackend(), seed=0, outcomes=UNSCREW_OUTCOMES)


def test_unscrew_rises_a_pitch_per_turn_and_comes_out(unscrew_task, unscrew_trials):
    task, m = unscrew_task, unscrew_trials["success_unscrewed"].meta
    # the simulation's truth: the tip's rise against the screw's counter-clockwise turns
    # while held and pulled (the thread alone couples them)
    assert 0.8 * task.pitch < m["rise_per_turn"] < 1.2 * task.pitch, m["rise_per_turn"]
    assert m["free_time"] is not None and m["out_of_hole"] and m["final_tip_depth"] < -1e-3, m
    assert m["screw_turns"] < -task.bolt_turns, m["screw_turns"]  # turned out counter-clockwise
    assert m["loose_time"] < m["free_time"] < dict(m["phases"])["lift"] + 1e-9


def test_unscrew_long_bolt_stays_in(unscrew_task, unscrew_trials):
    """One revolution more of thread than the robot believes: its turn budget runs out
    before the tooth leaves the thread and the lift cannot pull the screw out."""
    task, tr = unscrew_task, unscrew_trials["long_bolt"]
    m = tr.meta
    assert m["free_time"] is None and not m["out_of_hole"], m
    assert m["final_tip_depth"] > m["thread_start_depth"] + 0.5 * task.pitch, m["final_tip_depth"]
    assert abs(m["screw_turns"] + task.bolt_turns + 0.5) < 0.1, m["screw_turns"]
    assert 0.8 * task.pitch < m["rise_per_turn"] < 1.2 * task.pitch, m["rise_per_turn"]
    assert tr.onset == pytest.approx(dict(m["phases"])["lift"])


def test_unscrew_phases_and_no_screw(unscrew_trials):
    for o, tr in unscrew_trials.items():
        names = [p[0] for p in tr.meta["phases"]]
        starts = [p[1] for p in tr.meta["phases"]]
        assert names == ["grasp", "breakaway", "turn_out", "lift"], (o, names)
        assert starts == sorted(starts), (o, starts)
    tr = unscrew_trials["no_screw"]
    assert tr.meta["final_tip_depth"] is None and tr.meta["free_time"] is None
    assert tr.onset == pytest.approx(dict(tr.meta["phases"])["breakaway"], abs=0.2)


def test_unscrew_bad_input_refused():
    with pytest.raises(ConfigError, match="operation"):
        ScrewTask(operation="twist").validate()
    with pytest.raises(ConfigError, match="thread_length"):
        ScrewTask(operation="unscrew", bolt_turns=2.5).validate()
    with pytest.raises(ConfigError, match="outcome"):
        ScrewTask(operation="unscrew").run(Franka(), PyBulletBackend(), "success_first_turn", 0)


def test_config_keys_match_constructor():
    import yaml
    from pathlib import Path

    cfg = yaml.safe_load((Path(__file__).parents[1] / "conf" / "task" / "screw.yaml").read_text())
    assert cfg.pop("_target_") == "plugins.tasks.screw.ScrewTask"
    assert list(cfg) == ScrewTask.param_names()
    assert cfg == ScrewTask.default_params()
