"""Key task: conformance, determinism and that the lock's physics decides the outcome
(full insertion and a turn to the end stop for the right key, a block for the wrong key
and for the short insertion, a force ripple from the wafers while inserting)."""
import math

import numpy as np
import pytest
from scipy.signal import find_peaks

from framework import registry
from framework.errors import ConfigError, UnsupportedError
from framework.testing_sim import check_task
from plugins.backends.pybullet import PyBulletBackend
from plugins.robots.franka import Franka
from plugins.tasks.key import KeyTask

# seed 1: every outcome behaves as designed (see the measurements in the task docstring)
SEED = 1
#: the engines the outcome tests run on (Drake's key trial: tests/test_drake.py)
BACKENDS = ["pybullet", "mujoco"]


def _backend(name):
    return registry.get("backend", name)()


@pytest.fixture(scope="module", params=BACKENDS)
def trials(request):
    return check_task(KeyTask(), Franka(), _backend(request.param), seed=SEED)


def _insertion_force(tr, task):
    """Insertion resistance (N, -F_z in S) while the tip is inside the lock but the
    shoulder not yet on the face."""
    S = np.asarray(tr.meta["skill_frame"])
    ez = np.array([0.0, 0.0, -1.0])  # S z in B
    depth = (tr["pose_B_E"][:, :3] - S[:3]) @ ez + task.key_stickout + task.key_depth
    phases = dict(tr.meta["phases"])
    i0, i1 = np.searchsorted(tr.t, phases["insert"]), np.searchsorted(tr.t, phases["turn"])
    idx = np.arange(i0, i1)
    idx = idx[(depth[idx] > 0.001) & (depth[idx] < task.key_depth - 0.001)]
    return -tr["wrench_S"][idx, 2]


def test_success_inserts_fully_and_turns_to_the_stop(trials):
    m, task = trials["success"].meta, KeyTask()
    assert abs(m["insertion_depth"] - task.key_depth) < 3e-4, m["insertion_depth"]
    assert max(abs(e) for e in m["wafer_error_at_turn"]) < task.shear_tolerance
    assert m["plug_angle_max"] > task.end_stop_angle - math.radians(5), math.degrees(m["plug_angle_max"])
    assert m["plug_angle_final"] > task.end_stop_angle - math.radians(5), math.degrees(m["plug_angle_final"])


def test_wrong_key_inserts_fully_but_does_not_turn(trials):
    m, task = trials["wrong_key"].meta, KeyTask()
    assert abs(m["insertion_depth"] - task.key_depth) < 3e-4, m["insertion_depth"]
    assert max(abs(e) for e in m["wafer_error_at_turn"]) > 2 * task.shear_tolerance
    assert m["plug_angle_max"] < math.radians(10), math.degrees(m["plug_angle_max"])
    # the robot keeps twisting against the block
    assert np.median(trials["wrong_key"]["wrench_S"][-300:, 5]) < -0.3


def test_incomplete_stops_short_and_is_blocked(trials):
    m, task = trials["incomplete"].meta, KeyTask()
    assert task.key_depth - m["insertion_depth"] > 0.5 * task.short_insertion_min, m["insertion_depth"]
    assert m["plug_angle_max"] < math.radians(10), math.degrees(m["plug_angle_max"])


@pytest.mark.parametrize("outcome", ["success", "wrong_key"])
def test_insertion_force_ripples(trials, outcome):
    task = KeyTask()
    f = _insertion_force(trials[outcome], task)
    smooth = np.convolve(f, np.ones(15) / 15, mode="same")
    peaks, _ = find_peaks(smooth, prominence=0.3)  # N: each wafer climbing a tooth flank
    assert len(peaks) >= 4, (outcome, len(peaks))
    assert 0.2 < f.mean() < 5.0 and f.max() < 15.0, (outcome, f.mean(), f.max())


def test_onsets_and_meta(trials):
    task = KeyTask()
    phases = dict(trials["wrong_key"].meta["phases"])
    assert trials["wrong_key"].onset == pytest.approx(phases["turn"])
    inc = trials["incomplete"]
    p = dict(inc.meta["phases"])
    assert p["insert"] < inc.onset < p["turn"]
    assert trials["success"].onset is None
    m = trials["success"].meta
    assert [p[0] for p in m["phases"]] == ["approach", "insert", "turn", "hold"]
    assert len(m["skill_frame"]) == 7 and m["rate"] == 1000.0
    assert abs(trials["success"].duration - task.nominal_duration()) < 0.2 * task.nominal_duration()
    for key in ("lock_offset_S", "lock_tilt_S", "friction", "timing", "plug_angle_final", "insertion_depth"):
        assert key in m


def test_invalid_params_refused():
    with pytest.raises(ConfigError, match="plug_radius"):
        KeyTask(plug_radius=-1.0).validate()
    with pytest.raises(ConfigError, match="bitting"):
        KeyTask(bitting=(0.001,)).validate()
    with pytest.raises(ConfigError, match="wrong_bitting"):
        KeyTask(wrong_bitting=KeyTask().bitting).validate()
    with pytest.raises(ConfigError, match="blade_width/2"):
        KeyTask(bitting=(0.003, 0.001, 0.001, 0.001, 0.001)).validate()
    with pytest.raises(ConfigError, match="outcome"):
        KeyTask().run(Franka(), PyBulletBackend(), "jammed", 0)


def test_robot_without_gripper_and_other_backend_refused():
    class Bare(Franka):
        capabilities = ("joint_torque",)

    with pytest.raises(UnsupportedError, match="lacks gripper"):
        KeyTask().run(Bare(), PyBulletBackend(), "success", 0)

    class Other(PyBulletBackend):
        plugin_name = "other_engine"

    with pytest.raises(UnsupportedError, match="backend"):
        KeyTask().run(Franka(), Other(), "success", 0)


def test_conf_keys_equal_constructor_params():
    import pathlib

    import yaml
    path = pathlib.Path(__file__).resolve().parents[1] / "conf" / "task" / "key.yaml"
    cfg = yaml.safe_load(path.read_text())
    assert cfg.pop("_target_") == "plugins.tasks.key.KeyTask"
    assert cfg == {k: list(v) if isinstance(v, tuple) else v for k, v in KeyTask.default_params().items()}


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", [0, 3])
def test_the_right_key_stays_at_the_stop_in_other_seeds(seed, backend):
    # seed 0: the blade used to slip through the keyway walls and the plug sprang back;
    # seed 3 (largest keyhole offset): the key used to jam 1 mm short
    task = KeyTask()
    m = task.run(Franka(), _backend(backend), "success", seed).meta
    assert abs(m["insertion_depth"] - task.key_depth) < 3e-4, m["insertion_depth"]
    assert m["plug_angle_final"] > task.end_stop_angle - math.radians(5), math.degrees(m["plug_angle_final"])


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_right_key_whose_plug_does_not_turn_is_unachieved(backend):
    """Seed 2: the lock's 4.9 mrad tilt leaves the deepest wafer 0.12 mm (MuJoCo: 0.15 mm)
    off its shear line under the right key, and the plug stays near 2 degrees. That is no
    success: the trial is labelled unachieved, with what was asked and why, and protocols
    leave it out."""
    from framework.trial import UNACHIEVED, split_unachieved

    tr = KeyTask().run(Franka(), _backend(backend), "success", 2)
    assert tr.label == UNACHIEVED and tr.onset is None
    assert tr.meta["requested"] == "success" and "plug turned" in tr.meta["unachieved"]
    assert math.degrees(tr.meta["plug_angle_max"]) < 10
    assert split_unachieved([tr]) == ([], [tr])
