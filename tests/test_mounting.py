"""Robots mounted on a wall or a ceiling: the base pose in the world, the chain model and
the engines placing the robot there, and the signals brought back into the base frame."""
import numpy as np
import pytest

from framework.control.chain import ChainModel
from framework.control.rollout import pose_in_base, recording_in_base
from framework.errors import ConfigError
from framework.geometry import MOUNTINGS, quat_to_matrix
from framework.interfaces import Recording
from framework.registry import get

from scipy.spatial.transform import Rotation


@pytest.mark.parametrize("mounting", ["wall", "ceiling"])
@pytest.mark.parametrize("robot_name", ["franka", "ur5e", "ur10e"])
def test_work_point_lies_where_the_mounting_puts_it(robot_name, mounting):
    robot = get("robot", robot_name)(mounting=mounting)
    base = robot.base_pose()
    R_WB = quat_to_matrix(base[3:])
    assert np.allclose(R_WB, MOUNTINGS[mounting])
    wp_B, home = robot.mounted[mounting]
    assert np.allclose(base[:3] + R_WB @ np.asarray(wp_B), robot.work_point)
    assert robot.home == tuple(home)
    # the mounted home puts the tool at the work point, pointing along gravity (-z of W)
    chain = ChainModel(robot.urdf_path(), robot.arm_joints, frames=robot.frames, ee_frame=robot.ee_frame, base=base)
    tcp = chain.fk(np.asarray(robot.home))
    assert np.linalg.norm(tcp[:3] - np.asarray(robot.work_point)) < 1e-2
    assert quat_to_matrix(tcp[3:])[:, 2] @ np.array([0.0, 0.0, -1.0]) > 0.999


def test_table_is_the_identity_and_other_robots_cannot_be_mounted():
    assert np.array_equal(get("robot", "franka")().base_pose(), [0, 0, 0, 0, 0, 0, 1])
    with pytest.raises(ConfigError, match="mounting"):
        get("robot", "franka")(mounting="floor").validate()
    with pytest.raises(TypeError):
        get("robot", "pr2")(mounting="wall")


def test_chain_model_in_the_world_is_the_table_model_moved():
    robot = get("robot", "franka")(mounting="wall")
    kw = dict(frames=robot.frames, ee_frame=robot.ee_frame)
    table = ChainModel(robot.urdf_path(), robot.arm_joints, **kw)
    wall = ChainModel(robot.urdf_path(), robot.arm_joints, base=robot.base_pose(), **kw)
    q, dq = np.asarray(robot.home) + 0.1, np.linspace(-0.3, 0.3, 7)
    R = MOUNTINGS["wall"]
    p_t, p_w = table.fk(q), wall.fk(q)
    assert np.allclose(pose_in_base(p_w, robot.base_pose())[:3], p_t[:3], atol=1e-12)
    J_t, J_w = table.jacobian(q), wall.jacobian(q)
    assert np.allclose(R @ J_t[:3], J_w[:3], atol=1e-12) and np.allclose(R @ J_t[3:], J_w[3:], atol=1e-12)
    # the same arm under gravity along +x of B instead of -z: the bias differs by gravity only
    g_B = R.T @ np.array([0.0, 0.0, -9.81])
    rnea_t = ChainModel(robot.urdf_path(), robot.arm_joints, **kw)
    rnea_t.g = g_B
    rnea_t._build()
    assert np.allclose(wall.bias_torques(q, dq), rnea_t.bias_torques(q, dq), atol=1e-9)
    assert not np.allclose(wall.bias_torques(q, dq), table.bias_torques(q, dq), atol=1e-3)


def test_recording_in_base_rotates_poses_jacobians_and_wrenches():
    base = np.concatenate(([0.3, -0.2, 1.1], Rotation.from_rotvec([0.4, -1.0, 0.3]).as_quat()))
    R_WB = quat_to_matrix(base[3:])
    rng = np.random.default_rng(0)
    n = 5
    pose_B = np.concatenate((rng.normal(size=(n, 3)), Rotation.random(n, random_state=1).as_quat()), axis=1)
    J_B, ft_B = rng.normal(size=(n, 6, 7)), rng.normal(size=(n, 6))
    pose_W = np.array([np.concatenate((base[:3] + R_WB @ p[:3], (Rotation.from_quat(base[3:])
                                                                  * Rotation.from_quat(p[3:])).as_quat())) for p in pose_B])
    J_W = np.concatenate((np.einsum("ij,kjn->kin", R_WB, J_B[:, :3]), np.einsum("ij,kjn->kin", R_WB, J_B[:, 3:])), 1)
    ft_W = np.concatenate((ft_B[:, :3] @ R_WB.T, ft_B[:, 3:] @ R_WB.T), axis=1)
    q = rng.normal(size=(n, 7))
    rec = Recording(dt=0.001, q=q, dq=q, tau_cmd=q, pose=pose_W, jacobian=J_W, calibration=slice(0, 1),
                    record=slice(1, n), ft=ft_W)
    out = recording_in_base(rec, base)
    assert np.allclose(out.pose[:, :3], pose_B[:, :3])
    assert np.allclose(np.abs(np.sum(out.pose[:, 3:] * pose_B[:, 3:], axis=1)), 1.0)  # the same rotations
    assert np.all(out.pose[:, 6] >= 0)
    assert np.allclose(out.jacobian, J_B) and np.allclose(out.ft, ft_B)
    assert out.q is rec.q and rec.pose is pose_W  # joint space shared, the input untouched


@pytest.mark.parametrize("backend", ["pybullet", "mujoco", "drake"])
def test_peg_on_a_wall_mounted_franka_inserts_and_reports_in_its_base(backend):
    """The wall-mounted robot pushes the peg down (along +x of its base) into the same
    hole: the press force appears along -x of B (on a table it is +z), and the skill
    frame in meta is in B."""
    task = get("task", "peg")(sweep_time=0.6, hold_time=0.1)
    tr = task.run(get("robot", "franka")(mounting="wall"), get("backend", backend)(), "success", 1)
    assert tr.label == "success" and tr.meta["final_tip_depth"] > 0.005
    assert tr.meta["mounting"] == "wall"
    S = np.asarray(tr.meta["skill_frame"])
    assert np.allclose(quat_to_matrix(S[3:])[:, 2], [1.0, 0.0, 0.0], atol=1e-9)  # down the bore = down in W = +x_B
    z_E = np.array([quat_to_matrix(p[3:])[:, 2] for p in tr.signals["pose_B_E"][::100]])
    assert np.all(z_E[:, 0] > 0.99)
    t, w = tr.t, tr.signals["wrench_B"]
    press = (t > 0.3) & (t < 0.5)
    assert w[press, 0].mean() < -5.0 and abs(w[press, 2].mean()) < 0.5 * abs(w[press, 0].mean())


SHORT_PEG = ["task.sweep_time=0.4", "task.press_time=0.2", "task.hold_time=0.1", "task.settle_time=0.1"]


def test_train_on_a_table_judge_on_a_wall(tmp_path):
    """protocol.test_robot: the test trials on a wall-mounted Franka, the training ones on
    a table; the trial cache keeps them apart."""
    from conftest import run_cli

    r = run_cli(["task=peg", "feature=citr", "detector=tpem", "protocol.train.success=3",
                 "protocol.test={success:1,failure:1}", "protocol.test_robot={mounting:wall}"] + SHORT_PEG, tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "simulated 5, from cache 0" in r.stdout
    # the same on a table: the training trials come from the cache, the test ones are new
    r = run_cli(["task=peg", "feature=citr", "detector=tpem", "protocol.train.success=3",
                 "protocol.test={success:1,failure:1}"] + SHORT_PEG, tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "simulated 2, from cache 3" in r.stdout


def test_test_robot_that_cannot_be_mounted_is_refused(tmp_path):
    from conftest import run_cli

    r = run_cli(["task=door", "robot=pr2", "protocol.test_robot={mounting:wall}"], tmp_path)
    assert r.returncode == 2 and "mounting" in r.stderr and "Traceback" not in r.stderr
