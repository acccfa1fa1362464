"""task=kitting on robot=baxter, pybullet: the task's checks (every outcome once, the
first twice for determinism) on one short configuration, and that each outcome
really happens in the physics: the friction grasp holds, a slip slides, no object
leaves the pads empty, a collision shows on the wrist sensor, a push moves the arm, a
misgrasp tilts or shifts the object in the hand."""
import numpy as np
import pytest

from framework.errors import ConfigError, UnsupportedError
from framework.registry import get
from framework.testing import check_task
from plugins.tasks.kitting import MOVEMENTS, OBJECTS, KittingTask

# short movements (the defaults are 1.4 s) on the heaviest object
FAST = dict(object="metal_block", movement_time=0.9, grasp_dwell=0.3, release_dwell=0.3, settle_time=0.1)
SEED = 0


@pytest.fixture(scope="module")
def trials():
    robot, backend = get("robot", "baxter")(), get("backend", "pybullet")()
    return check_task(KittingTask(**FAST), robot, backend, seed=SEED)


def _window(tr, t0, t1):
    return (tr.t >= t0) & (tr.t < t1)


def test_segments_and_movement_signal(trials):
    tr = trials["success"]
    seg = tr.meta["segments"]
    assert [m for m, _, _ in seg] == list(MOVEMENTS)
    assert seg[0][1] == 0.0 and all(abs(a[2] - b[1]) < 1e-9 for a, b in zip(seg, seg[1:]))
    mv = tr.signals["movement"][:, 0]
    for m, a, b in seg:
        inside = _window(tr, a + 0.02, b - 0.02)
        assert inside.any() and np.all(mv[inside] == m), m
    assert set(np.unique(mv)) == set(MOVEMENTS)
    # the DMP of movement 4, configured to this object's pose, ends over it
    pick = np.asarray(KittingTask().pick_position) + tr.meta["placement_offset"]
    end4 = np.searchsorted(tr.t, seg[1][2]) - 1
    assert np.linalg.norm(tr.signals["pose_B_E"][end4, :2] - pick) < 0.005


def test_success_places_the_object_held_by_friction(trials):
    tr = trials["success"]
    final, slot = np.array(tr.meta["object_final_position"]), np.array(tr.meta["slot_position"])
    assert np.linalg.norm(final[:2] - slot) < 0.02
    assert tr.meta["object_slide"] < 0.003  # the 0.5 kg block stays in the fingers
    assert tr.meta["pad_force_carry"] > 20.0  # both pads squeeze (20 N per finger)
    # carried: the wrist sensor feels the block's weight (about 4.9 N down) in movement 7
    seg = {m: (a, b) for m, a, b in tr.meta["segments"]}
    w = tr.signals["wrench_B"]
    carry, empty = _window(tr, *seg[7]), _window(tr, *seg[3])
    assert np.median(w[carry, 2]) - np.median(w[empty, 2]) < -3.0


def test_slip_slides_the_object_out_of_the_hand(trials):
    tr = trials["slip"]
    assert tr.meta["anomaly"] == "slip"
    m, a, b = next(s for s in tr.meta["segments"] if s[0] == tr.meta["slip_movement"])
    assert m in (7, 8) and a <= tr.onset < b
    assert tr.meta["object_slide"] > 0.01
    if m == 7:  # dropped on the way (a slip in the descent 8 may still land in the slot)
        slot = np.array(tr.meta["slot_position"])
        assert np.linalg.norm(np.array(tr.meta["object_final_position"][:2]) - slot) > 0.03


def test_no_object_leaves_the_pads_empty(trials):
    tr = trials["no_object"]
    assert tr.meta["pad_force_carry"] < 0.1 < trials["success"].meta["pad_force_carry"]
    seg = {m: (a, b) for m, a, b in tr.meta["segments"]}
    assert abs(tr.onset - seg[5][0]) < 1e-9  # the closing
    # the wrist sensor feels no payload
    w, ws = tr.signals["wrench_B"], trials["success"].signals["wrench_B"]
    carry = _window(tr, *seg[7])
    assert abs(np.median(w[carry, 2])) < 1.0 < abs(np.median(ws[_window(trials["success"], *seg[7]), 2]))


def test_object_collision_shows_a_force_step(trials):
    tr, ok = trials["object_collision"], trials["success"]
    mov = tr.meta["obstacle"]["movement"]
    seg = {m: (a, b) for m, a, b in tr.meta["segments"]}
    assert seg[mov][0] <= tr.onset < seg[mov][1]
    f = np.linalg.norm(tr.signals["ft_E"][:, :3], axis=1)
    before = _window(tr, tr.onset - 0.3, tr.onset)
    after = _window(tr, tr.onset, tr.onset + 0.3)
    assert f[after].max() - np.median(f[before]) > 10.0
    # the same seed without the obstacle: no such step there
    f_ok = np.linalg.norm(ok.signals["ft_E"][:, :3], axis=1)
    assert f_ok[after].max() - np.median(f_ok[before]) < 5.0


def test_human_collision_pushes_the_arm(trials):
    tr, ok = trials["human_collision"], trials["success"]
    push = tr.meta["push"]
    assert 20.0 <= np.linalg.norm(push["force"]) <= 60.0 and 0.2 <= push["t1"] - push["t0"] <= 0.6
    assert push["t0"] == tr.onset
    # the same seed, the same noise: identical before the push, the arm moved after it
    pre = tr.t < tr.onset
    assert np.array_equal(tr.signals["pose_B_E"][pre], ok.signals["pose_B_E"][pre])
    during = _window(tr, push["t0"], push["t1"] + 0.2)
    dev = np.linalg.norm(tr.signals["pose_B_E"][during, :3] - ok.signals["pose_B_E"][during, :3], axis=1)
    assert dev.max() > 0.005
    dft = np.linalg.norm(tr.signals["ft_E"][during, :3] - ok.signals["ft_E"][during, :3], axis=1)
    assert dft.max() > 1.0  # the wrist sensor feels the arm's reaction


def test_misgrasp_catches_the_object_off_centre(trials):
    tr, ok = trials["misgrasp"], trials["success"]
    assert abs(tr.meta["grasp_shift"][0]) > 0.01 and tr.meta["grasp_shift"][1] > 0.0
    assert tr.meta["object_tilt"] > ok.meta["object_tilt"] + 0.05 or tr.meta["object_slide"] > 0.005


def test_friction_not_welded_and_objects_fit_the_gripper():
    robot = get("robot", "baxter")()
    for o in OBJECTS:
        width = 2 * (o["size"][1] if o["shape"] == "box" else o["size"][0])
        assert 0.0065 < width < 2 * robot.finger_max + 0.0065  # the pad gap's range
        assert 0.05 <= o["mass"] <= 0.5 and 0.4 <= o["friction"] <= 1.0
    import inspect
    import plugins.tasks.kitting as k
    assert "attach_to_ee(" not in inspect.getsource(k)


def test_bad_input_and_unsupported():
    robot, backend = get("robot", "baxter")(), get("backend", "pybullet")()
    with pytest.raises(ConfigError, match="object"):
        KittingTask(object="anvil").run(robot, backend, "success", 0)
    with pytest.raises(ConfigError, match="push_force"):
        KittingTask(push_force=(60.0, 20.0)).run(robot, backend, "success", 0)
    with pytest.raises(UnsupportedError, match="kitting"):
        KittingTask().run(get("robot", "franka")(), backend, "success", 0)
    with pytest.raises(UnsupportedError, match="pybullet"):
        KittingTask().run(robot, get("backend", "mujoco")(), "success", 0)


def test_tactile_pads_read_a_box_held_flat(trials):
    """The metal block held flat covers both pads' faces: pybullet reports the corners of
    the face, which the sensed grid spans, and the pads read the grip spread over the
    face (before the patches and the 37 mm grid: noise only, std 282 Pa, mean 0.2 kPa);
    caught by its top edge (misgrasp) the block covers part of the pads."""
    robot = get("robot", "baxter")()
    pad_area = robot.pad_size[0] * robot.pad_size[1]
    ok, mis = trials["success"], trials["misgrasp"]
    seg = {m: (a, b) for m, a, b in ok.meta["segments"]}
    seg_mis = {m: (a, b) for m, a, b in mis.meta["segments"]}
    carry, empty = _window(ok, *seg[7]), _window(ok, *seg[3])
    grip = ok.meta["pad_force_carry"] / 2  # N per pad, the engine's
    stds = {}
    for pad in ("tactile_left", "tactile_right"):
        p = ok.signals[pad]
        noise, held = p[empty].std(axis=1).mean(), p[carry].std(axis=1).mean()
        mean = p[carry].mean()
        stds[pad] = (noise, held, mis.signals[pad][_window(mis, *seg_mis[7])].std(axis=1).mean())
        print(f"{pad}: std {held:.0f} Pa held flat, {stds[pad][2]:.0f} Pa misgrasp, {noise:.0f} Pa empty; "
              f"mean {mean:.0f} Pa, the grip over the pad {grip / pad_area:.0f} Pa")
        assert mean == pytest.approx(grip / pad_area, rel=0.15)  # the whole grip, spread over the face
        assert held > 2.0 * noise  # uniform, so little above the noise
    for noise, held, partial in stds.values():
        assert partial > 20.0 * held  # an edge across the pad


def test_tactile_pads_sense_a_held_cylinder():
    """The pads' taxels see a held cylinder (line contacts along the fingers) far above
    their noise."""
    robot, backend = get("robot", "baxter")(), get("backend", "pybullet")()
    tr = KittingTask(**dict(FAST, object="rubber_cylinder")).run(robot, backend, "success", SEED)
    seg = {m: (a, b) for m, a, b in tr.meta["segments"]}
    for pad in ("tactile_left", "tactile_right"):
        p = tr.signals[pad]
        held, empty = p[_window(tr, *seg[7])], p[_window(tr, *seg[3])]
        assert held.sum(axis=1).mean() > 5 * empty.sum(axis=1).mean(), pad
