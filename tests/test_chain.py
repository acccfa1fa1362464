"""The compiled chain model (framework/control/chain.py) against every engine's own model
of every robot: the same perturbed links, the same fingers, the same numbers to rounding.
"""
import numpy as np
import pytest

from framework.control.chain import ChainModel
from framework.errors import ConfigError
from framework.geometry import quat_to_matrix
from framework.registry import get

ROBOTS = ("franka", "ur5e", "ur10e", "tx90", "pr2", "baxter")
BACKENDS = ("pybullet", "drake", "mujoco")
#: relative agreement (to 1 + the reference's largest entry). pybullet and MuJoCo agree to
#: ~1e-15; Drake to ~4e-10, because it gives the URDF's massless links with a rotational
#: inertia a mass of 1e-9 kg (plugins/backends/drake/urdf.py)
TOL = 1e-9
#: pybullet's own queries of a frame other than the end effector whose inertial origin is
#: offset (the Panda's hand) are approximate: the pose ~1e-8 off (its quaternion not unit to
#: 1e-7), the Jacobian up to 0.04 m/rad off finite differences of its fk; the chain's agree
#: with MuJoCo's and Drake's to TOL. There only the pose is compared, to this tolerance
PYBULLET_FRAME_TOL = 1e-6


def _rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / (1.0 + np.abs(b).max()))


def _states(sim, robot, n, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = sim.arm_joint_limits()
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    for _ in range(n):
        yield rng.uniform(lo, hi), rng.normal(0, 1.0, robot.dof), rng.normal(0, 3.0, robot.dof)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_chain_matches_engine_model(robot_name, backend):
    robot = get("robot", robot_name)()
    with get("backend", backend)().create(robot, seed=7) as sim:
        chain, ref = sim.model.chain, sim.model.engine
        assert sim.model.mass_scale.size and not np.all(sim.model.mass_scale == 1.0)  # a perturbed model
        frames = [None] + [f for f in robot.frames if f != robot.ee_frame]
        for opening in (robot.finger_max * 2, robot.finger_max):  # the fingers move: the chain follows
            sim.set_gripper(opening)
            Q, DQ, DDQ = map(np.array, zip(*_states(sim, robot, 4)))
            for q, dq, ddq in zip(Q, DQ, DDQ):
                for frame in frames:
                    rough = backend == "pybullet" and frame is not None
                    tol = PYBULLET_FRAME_TOL if rough else TOL
                    p, r = chain.fk(q, frame), ref.fk(q, frame)
                    assert _rel(p[:3], r[:3]) < tol and abs(abs(p[3:] @ r[3:]) - 1.0) < tol, (frame, p, r)
                    if not rough:
                        assert _rel(chain.jacobian(q, frame), ref.jacobian(q, frame)) < TOL, frame
                assert _rel(chain.mass_matrix(q), ref.mass_matrix(q)) < TOL
                b = ref.bias_torques(q, dq)
                assert _rel(chain.bias_torques(q, dq), b) < TOL
                assert _rel(chain.inverse_dynamics(q, dq, ddq), ref.inverse_dynamics(q, dq, ddq)) < TOL
                J, jb = chain.jacobian_and_bias(q, dq)
                assert _rel(J, ref.jacobian(q)) < TOL and _rel(jb, b) < TOL
            batch = sim.model.inverse_dynamics_batch(Q, DQ, DDQ)
            rows = np.array([chain.inverse_dynamics(*x) for x in zip(Q, DQ, DDQ)])
            assert np.array_equal(batch, rows)
        # control_inputs: J and the bias are the model's at the simulated state
        q, dq, pose, J, b = sim.control_inputs()
        assert _rel(J, ref.jacobian(q)) < TOL and _rel(b, ref.bias_torques(q, dq)) < TOL


def test_prismatic_arm_joints_match_pybullet():
    """The Panda with its two finger slides as arm joints 8 and 9 (prismatic) against
    pybullet's inverse dynamics of the full joint vector and its link pose; the Jacobian
    against finite differences (pybullet's own is approximate at an offset inertial frame)."""
    import pybullet as p

    robot = get("robot", "franka")()
    joints = robot.arm_joints + robot.finger_joints
    chain = ChainModel(robot.urdf_path(), joints, frames=robot.frames, ee_frame="panda_leftfinger")
    cid = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        body = p.loadURDF(robot.urdf_path(), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                          physicsClientId=cid)
        names = {p.getJointInfo(body, j, physicsClientId=cid)[1].decode(): j
                 for j in range(p.getNumJoints(body, physicsClientId=cid))}
        movable = [j for j in range(p.getNumJoints(body, physicsClientId=cid))
                   if p.getJointInfo(body, j, physicsClientId=cid)[2] != p.JOINT_FIXED]
        assert [names[n] for n in joints] == movable  # pybullet's vectors are in this order
        link = names["panda_finger_joint1"]
        rng = np.random.default_rng(3)
        for _ in range(3):
            q = np.concatenate((rng.uniform(-1.5, 1.5, 7), rng.uniform(0.0, 0.04, 2)))
            dq, ddq = rng.normal(0, 1, 9), rng.normal(0, 3, 9)
            tau = p.calculateInverseDynamics(body, q.tolist(), dq.tolist(), ddq.tolist(), physicsClientId=cid)
            assert _rel(chain.inverse_dynamics(q, dq, ddq), tau) < TOL
            # the finger's Jacobian (prismatic columns included) against finite differences of
            # the chain's fk, which is checked against pybullet's link pose (its centre of mass)
            J, eps = chain.jacobian(q), 1e-6
            for i in range(9):
                d = np.zeros(9)
                d[i] = eps
                assert _rel(J[:3, i], (chain.fk(q + d)[:3] - chain.fk(q - d)[:3]) / (2 * eps)) < 1e-8
            assert np.allclose(J[3:, 7:], 0.0)
            for j, x in zip(movable, q):
                p.resetJointState(body, j, float(x), physicsClientId=cid)
            com = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=cid)[0]
            info = p.getDynamicsInfo(body, link, physicsClientId=cid)
            pose = chain.fk(q)
            assert _rel(pose[:3] + quat_to_matrix(pose[3:]) @ np.array(info[3]), com) < 1e-9
    finally:
        p.disconnect(cid)


def test_bad_input_is_named():
    robot = get("robot", "ur5e")()
    with pytest.raises(ConfigError, match="arm joint 'nope'"):
        ChainModel(robot.urdf_path(), ("nope",))
    with pytest.raises(ConfigError, match="mass_scale names links"):
        ChainModel(robot.urdf_path(), robot.arm_joints, mass_scale={"no_link": 1.1})
    with pytest.raises(ConfigError, match="from the base out"):
        ChainModel(robot.urdf_path(), robot.arm_joints[::-1])
    with pytest.raises(ConfigError, match="cannot read the URDF"):
        ChainModel("/no/such.urdf", robot.arm_joints)
    chain = ChainModel(robot.urdf_path(), robot.arm_joints, frames=robot.frames, ee_frame="ee")
    with pytest.raises(KeyError, match="unknown frame"):
        chain.fk(np.zeros(6), "no_such_frame")
