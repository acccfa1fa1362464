"""PR2 and Baxter: the reduced models against example-robot-data's full URDFs, the
conformance checks on both backends, the wrist F/T signals and the taxel model."""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from importlib import metadata

import numpy as np
import pytest
import yaml

from framework.errors import ConfigError, UnsupportedError
from framework.interfaces import Recording
from framework.testing_sim import check_robot
from plugins.backends.pybullet import PyBulletBackend, _quiet_stdout, p
from plugins.robots import reduce_urdf
from plugins.robots.baxter import Baxter, taxels
from plugins.robots.pr2 import PR2

ROBOTS = [PR2, Baxter]
CONF = os.path.join(os.path.dirname(__file__), "..", "conf", "robot")

try:
    metadata.distribution("example-robot-data")
    HAVE_ERD = True
except metadata.PackageNotFoundError:
    HAVE_ERD = False
needs_erd = pytest.mark.skipif(not HAVE_ERD, reason="example-robot-data is not installed")

#: the tool frame compared with the package, the package's root, the joints fixed in the reduction
FULL = {
    PR2: ("pr2", "r_gripper_tool_frame", {"torso_lift_joint": reduce_urdf.PR2["torso_height"]}),
    Baxter: ("baxter", "right_gripper", {}),
}


@pytest.mark.parametrize("robot_cls", ROBOTS)
def test_loads_and_passes_check_robot(robot_cls):
    check_robot(robot_cls(), PyBulletBackend())


@pytest.mark.parametrize("robot_cls", ROBOTS)
def test_passes_check_robot_on_drake(robot_cls):
    pytest.importorskip("pydrake")
    from plugins.backends.drake import DrakeBackend

    check_robot(robot_cls(), DrakeBackend())


@pytest.mark.parametrize("robot_cls", ROBOTS)
def test_drake_parses_the_model_without_meshes(robot_cls):
    pytest.importorskip("pydrake")
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    text = open(robot_cls().urdf_path()).read()
    assert "<mesh" not in text and ".stl" not in text.lower()
    plant = MultibodyPlant(0.001)
    Parser(plant).AddModels(robot_cls().urdf_path())
    root = ET.parse(robot_cls().urdf_path()).getroot().find("link").get("name")
    plant.WeldFrames(plant.world_frame(), plant.GetBodyByName(root).body_frame())
    plant.Finalize()
    assert plant.num_positions() == robot_cls.dof + len(robot_cls.finger_joints)


def _strip_geometry(src: str, dst: str) -> None:
    """The full URDF without meshes (pybullet cannot resolve package:// URIs)."""
    tree = ET.parse(src)
    for link in tree.getroot().findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    tree.write(dst)


def _load(client, path):
    body = client.loadURDF(path, useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE)
    info = [client.getJointInfo(body, j) for j in range(client.getNumJoints(body))]
    return body, {i[1].decode(): i[0] for i in info}, {i[12].decode(): i[0] for i in info}


@needs_erd
@pytest.mark.parametrize("robot_cls", ROBOTS)
def test_reduced_fk_equals_the_package_fk(robot_cls, tmp_path):
    from pybullet_utils import bullet_client

    name, tool, fixed = FULL[robot_cls]
    full = str(tmp_path / "full.urdf")
    _strip_geometry(reduce_urdf.source_urdf(name), full)
    with _quiet_stdout():
        c = bullet_client.BulletClient(connection_mode=p.DIRECT)
    try:
        bf, jf, lf = _load(c, full)
        br, jr, lr = _load(c, robot_cls().urdf_path())
        for n, v in fixed.items():
            c.resetJointState(bf, jf[n], v)
        rng = np.random.default_rng(1)
        for _ in range(5):
            q = np.asarray(robot_cls.home) + rng.uniform(-1.0, 1.0, 7)
            for n, v in zip(robot_cls.arm_joints, q):
                c.resetJointState(bf, jf[n], v)
                c.resetJointState(br, jr[n], v)
            a = c.getLinkState(bf, lf[tool], computeForwardKinematics=True)
            b = c.getLinkState(br, lr[tool], computeForwardKinematics=True)
            assert np.abs(np.subtract(a[4], b[4])).max() < 1e-6
            dq = np.abs(np.subtract(a[5], b[5]))
            assert min(dq.max(), np.abs(np.add(a[5], b[5])).max()) < 1e-6
    finally:
        c.disconnect()


def _masses(path: str) -> dict[str, float]:
    out = {}
    for link in ET.parse(path).getroot().findall("link"):
        m = link.find("inertial/mass")
        out[link.get("name")] = float(m.get("value")) if m is not None else 0.0
    return out


@needs_erd
@pytest.mark.parametrize("robot_cls", ROBOTS)
def test_kept_links_have_the_package_masses(robot_cls):
    full = _masses(reduce_urdf.source_urdf(FULL[robot_cls][0]))
    reduced = _masses(robot_cls().urdf_path())
    kept = [n for n in reduced if n in full]
    assert len(kept) >= 12
    for n in kept:
        assert reduced[n] == pytest.approx(full[n], rel=1e-9, abs=1e-12), n


@needs_erd
def test_regenerating_gives_the_committed_files():
    for name, text in reduce_urdf.build().items():
        with open(os.path.join(reduce_urdf.MODELS_DIR, name), encoding="utf-8") as f:
            assert f.read() == text, f"{name} differs from the generator's output: run python -m plugins.robots.reduce_urdf"


@pytest.mark.parametrize("robot_cls", ROBOTS)
def test_home_puts_the_ee_above_the_work_point_pointing_down(robot_cls):
    sim = PyBulletBackend().create(robot_cls())
    try:
        pose = sim.fk(np.asarray(robot_cls.home))
    finally:
        sim.close()
    assert np.linalg.norm(pose[:3] - (np.asarray(robot_cls.work_point) + [0, 0, 0.05])) < 2e-4
    # E axes: x along x_B, z along -z_B: the quaternion of a half turn about x
    assert abs(abs(pose[3]) - 1.0) < 1e-3


@pytest.mark.parametrize("robot_cls", ROBOTS)
def test_standing_sensor_reads_the_tool_weight(robot_cls):
    """Gravity-compensated standstill: the wrench through ft_joint carries the tool's
    weight (the hook; the gripper with fingers and pads)."""
    tool = {PR2: ["r_hook", "r_hook_tcp"],
            Baxter: ["right_gripper_base_link", "right_gripper", "right_grasp_point", "r_gripper_l_finger",
                     "r_gripper_r_finger", "r_gripper_l_finger_tip", "r_gripper_r_finger_tip", "r_gripper_l_pad",
                     "r_gripper_r_pad"]}[robot_cls]
    masses = _masses(robot_cls().urdf_path())
    weight = 9.81 * sum(masses[n] for n in tool)
    sim = PyBulletBackend().create(robot_cls())
    try:
        for _ in range(20):
            q, dq = sim.state()
            sim.step(sim.bias_torques(q, dq))
        ft = sim.ft_wrench()
    finally:
        sim.close()
    assert np.allclose(ft[:3], [0.0, 0.0, weight], atol=1e-3 * weight)


def _recording(robot, n=60, ft=None, extra=None):
    q = np.tile(np.asarray(robot.home), (n, 1))
    pose = np.tile(np.array([0.5, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0]), (n, 1))  # E z down, x along x_B
    rec = Recording(dt=1 / robot.control_rate, q=q, dq=np.zeros_like(q), tau_cmd=np.zeros_like(q), pose=pose,
                    jacobian=np.zeros((n, 6, 7)), calibration=slice(0, 20), record=slice(20, n), ft=ft)
    if extra is not None:
        rec.extra = extra
    return rec


@pytest.mark.parametrize("robot_cls", ROBOTS)
def test_signals_turn_the_engine_wrench_into_the_environment_wrench(robot_cls):
    robot = robot_cls(force_noise_std=0.0, torque_noise_std=0.0, force_bias_std=0.0, torque_bias_std=0.0)
    n, w = 60, 2.0
    ft = np.zeros((n, 6))
    ft[:, 2] = w  # the arm holds the tool up against its weight
    ft[30:, 2] = w - 10.0  # a surface pushes the tool up with 10 N: the arm now pushes it down
    out = robot.signals(_recording(robot, n, ft), None, np.random.default_rng(0))
    assert set(out) >= {"q", "dq", "pose_B_E", "ft_E", "wrench_B"}
    assert out["ft_E"].shape == (n - 20, 6) and out["wrench_B"].shape == (n - 20, 6)
    # the sensor reads the tool's load in its own axes (z down in B: +z_S is down)
    assert out["ft_E"][0, 2] == pytest.approx(w, abs=0.02)
    # after the step, the environment pushes up (+z in B) with 10 N, the baseline removed
    settled = out["wrench_B"][-1]
    assert settled[2] == pytest.approx(10.0, abs=0.3)
    assert np.abs(settled[[0, 1, 3, 4, 5]]).max() < 1e-6
    assert np.abs(out["wrench_B"][:8, 2]).max() < 1e-9


@pytest.mark.parametrize("robot_cls", ROBOTS)
def test_signals_without_ft_are_refused(robot_cls):
    with pytest.raises(UnsupportedError, match="Recording.ft is None"):
        robot_cls().signals(_recording(robot_cls()), None, np.random.default_rng(0))


def test_baxter_sensor_is_quantised_and_held_at_its_stream_rate():
    robot = Baxter()
    n = 60
    out = robot.signals(_recording(robot, n, np.zeros((n, 6))), None, np.random.default_rng(0))
    f = out["ft_E"]
    assert np.allclose(f[:, :3] / 0.01, np.round(f[:, :3] / 0.01))
    # 500 Hz control, 100 Hz stream: each reading repeats for 5 cycles (recording starts at 20)
    assert np.all(f[0:5] == f[0]) and not np.all(f[5] == f[4])


def test_baxter_reports_the_end_point_velocity():
    robot = Baxter()
    n = 60
    rec = _recording(robot, n, np.zeros((n, 6)))
    rng = np.random.default_rng(1)
    rec.jacobian[:] = rng.normal(size=(n, 6, 7))
    rec.dq[:] = rng.normal(size=(n, 7))
    out = robot.signals(rec, None, np.random.default_rng(0))
    want = np.einsum("nij,nj->ni", rec.jacobian[20:], rec.dq[20:])
    assert out["twist_B"].shape == (40, 6) and np.allclose(out["twist_B"], want)


def test_taxels_keep_the_force_and_put_it_under_the_contact():
    size, grid = (0.016, 0.028), (4, 7)
    area = size[0] / 4 * size[1] / 7
    # one contact in the centre of taxel (ix=1, iy=5), no spread: everything there
    x, y = -0.008 + 1.5 * 0.004, -0.014 + 5.5 * 0.004
    p0 = taxels(np.array([[x, y, 0.0]]), np.array([2.0]), size, grid, spread=0.0)
    assert p0.shape == (28,)
    assert p0[5 * 4 + 1] == pytest.approx(2.0 / area)
    assert np.count_nonzero(p0) == 1
    # with spread: the force is kept whole and peaks under the contact, symmetric across
    # (two separate contacts: the points of one call are one patch)
    ps = taxels(np.array([[x, y, 0.0]]), np.array([2.0]), size, grid, spread=0.002) + \
        taxels(np.array([[0.0, -0.014 + 0.5 * 0.004, 0.0]]), np.array([1.0]), size, grid, spread=0.002)
    assert ps.sum() * area == pytest.approx(3.0)
    grid_p = ps.reshape(7, 4)
    assert np.unravel_index(np.argmax(grid_p), grid_p.shape) == (5, 1)
    assert grid_p[0, 1] == pytest.approx(grid_p[0, 2])  # the second contact sits on the x centre line
    # a contact off the pad and non-positive forces are not sensed (several points of one
    # sample are one patch: tests/test_tactile.py)
    assert not taxels(np.array([[0.02, 0.0, 0.0]]), np.array([5.0]), size, grid, 0.002).any()
    assert not taxels(np.array([[0.0, 0.0, 0.0]]), np.array([0.0]), size, grid, 0.002).any()
    assert not taxels(np.zeros((0, 3)), np.zeros(0), size, grid, 0.002).any()


def test_baxter_tactile_signals_from_recorded_contacts():
    robot = Baxter(tactile_noise_std=0.0)
    n = 60
    hit = (np.array([[0.0, 0.0, 0.0]]), np.array([4.0]))
    none = (np.zeros((0, 3)), np.zeros(0))
    contacts = {"r_gripper_l_pad": [hit] * n, "r_gripper_r_pad": [none] * n}
    out = robot.signals(_recording(robot, n, np.zeros((n, 6)), {"contacts": contacts}), None, np.random.default_rng(0))
    area = robot.pad_size[0] / 4 * robot.pad_size[1] / 7
    assert out["tactile_left"].shape == (n - 20, 28)
    assert out["tactile_left"].sum(axis=1) * area == pytest.approx(np.full(n - 20, 4.0))
    assert not out["tactile_right"].any()
    # without contact data the tactile signals are left out
    assert "tactile_left" not in robot.signals(_recording(robot, n, np.zeros((n, 6))), None, np.random.default_rng(0))


def test_baxter_pads_sense_the_grasp_and_the_peg_inserts():
    """The grasp keeps the pads touching the held peg and the fingers squeeze it, so the
    taxels carry the grip through the engine's contacts; with nothing in the gripper
    they read nothing. The stiffer default impedance inserts the peg."""
    from plugins.tasks.peg import PegTask

    robot = Baxter(tactile_noise_std=0.0)
    area = (robot.pad_size[0] / robot.pad_grid[0]) * (robot.pad_size[1] / robot.pad_grid[1])
    ok = PegTask().run(robot, PyBulletBackend(), "success", 0)
    assert ok.meta["final_tip_depth"] > 0.003
    for name in ("tactile_left", "tactile_right"):
        grip = ok[name].sum(axis=1) * area  # N on the pad
        assert np.median(grip) > 2.0 and grip.max() < 2 * robot.grasp_force + 5.0
    empty = PegTask().run(robot, PyBulletBackend(), "no_peg", 0)
    assert not empty["tactile_left"].any() and not empty["tactile_right"].any()


@pytest.mark.parametrize("robot_cls,bad", [
    (PR2, {"force_noise_std": -1.0}), (PR2, {"model_error": 0.9}), (PR2, {"cart_stiffness_trans": 0.0}),
    (PR2, {"estimate_cutoff": 600.0}), (Baxter, {"tactile_spread": -0.001}), (Baxter, {"estimate_cutoff": 60.0}),
    (Baxter, {"calibration_time": float("nan")}),
])
def test_invalid_params_are_refused(robot_cls, bad):
    with pytest.raises(ConfigError):
        robot_cls(**bad).validate()


def test_tasks_needing_a_gripper_refuse_the_pr2():
    from plugins.tasks.peg import PegTask

    with pytest.raises(UnsupportedError, match="lacks gripper"):
        PegTask().check_supported(PR2(), PyBulletBackend())


@pytest.mark.parametrize("robot_cls,name", [(PR2, "pr2"), (Baxter, "baxter")])
def test_yaml_lists_every_parameter_with_its_default(robot_cls, name):
    node = yaml.safe_load(open(os.path.join(CONF, f"{name}.yaml")))
    assert node.pop("_target_") == f"{robot_cls.__module__}.{robot_cls.__name__}"
    assert node == robot_cls.default_params()


def test_model_constants_agree_with_the_urdf():
    # the sensor -> ee offsets the signals use are the generated fixed joints
    for robot_cls, joint in ((PR2, "r_hook_tcp_joint"), (Baxter, "right_grasp_point_joint")):
        root = ET.parse(robot_cls().urdf_path()).getroot()
        j = next(el for el in root.findall("joint") if el.get("name") == joint)
        assert [float(v) for v in j.find("origin").get("xyz").split()] == pytest.approx([0, 0, robot_cls.tcp_offset])
        parent = j.find("parent").get("link")
        assert parent == robot_cls.frames["flange"]
        ft = next(el for el in root.findall("joint") if el.get("name") == robot_cls.ft_joint)
        assert ft.find("child").get("link") == robot_cls.frames["flange"]
    assert math.isclose(Baxter.finger_max, 0.020833)
