"""The pybullet Sim: one ``p.DIRECT`` physics client for the true robot and its scene,
and a second one holding the *model* (the same robot with link masses and inertias
perturbed by the robot's ``model_error``) for estimation and control.

Frames: the robot base sits at the world origin with identity orientation, so the base
frame B equals pybullet's world frame. Poses are position (3) + quaternion (x, y, z, w).
The robot's state, stepping and sensing are here; the scene API comes from
``scene.SceneBodies`` and ``articulated.ArticulatedBodies``.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from framework.errors import UnsupportedError
from framework.geometry import quat_to_matrix
from framework.interfaces import Robot, Sim
from plugins.backends.common import DelegatedDynamics, DynamicsModel, mass_factor, model_error_rng
from plugins.backends.pybullet.articulated import ArticulatedBodies
from plugins.backends.pybullet.client import _quiet_stdout, bullet_client, p
from plugins.backends.pybullet.dynamics import RobotQueries, _load_robot
from plugins.backends.pybullet.scene import SceneBodies


class PyBulletSim(SceneBodies, ArticulatedBodies, DelegatedDynamics, Sim):
    """One pybullet world with the robot (true dynamics) plus its perturbed model.

    Dynamics queries on the Sim itself give the *true* dynamics; ``sim.model`` gives the
    modelled ones. ``fk`` of both uses the model client (kinematics are identical), so the
    simulation state is never disturbed by a query. ``ft_wrench`` and ``contact_force``
    report the step just taken.
    """

    def __init__(self, backend, robot: Robot, *, seed: int = 0):
        self.robot = robot
        self.timestep = 1.0 / float(robot.control_rate)
        #: physics steps per control cycle (the torque is held over them)
        self.substeps = max(1, math.ceil(backend.physics_rate / float(robot.control_rate) - 1e-9))
        self.time = 0.0
        self._held: list = []  # scene joint torques and external forces of the next cycle, re-applied each sub-step
        self._margin = backend.collision_margin
        with _quiet_stdout():
            self._c = bullet_client.BulletClient(connection_mode=p.DIRECT)
            self._m = bullet_client.BulletClient(connection_mode=p.DIRECT)
        c = self._c
        c.setGravity(0, 0, -9.81)
        c.setPhysicsEngineParameter(
            fixedTimeStep=self.timestep / self.substeps,
            numSolverIterations=backend.solver_iterations,
            contactBreakingThreshold=backend.contact_breaking_threshold,
            erp=backend.contact_erp,
            contactERP=backend.contact_erp,
            frictionERP=backend.contact_erp,
            deterministicOverlappingPairs=1,
        )
        self._m.setGravity(0, 0, -9.81)
        self.body, joints, links = _load_robot(c, robot)
        mbody, _, _ = _load_robot(self._m, robot, collisions=False)
        self._arm = [joints[n] for n in robot.arm_joints]
        self._fingers = [joints[n] for n in robot.finger_joints]
        movable = [j for j in range(c.getNumJoints(self.body))
                   if c.getJointInfo(self.body, j)[2] != p.JOINT_FIXED]
        self._links = links
        self._robot_links = list(range(-1, c.getNumJoints(self.body)))
        frames = dict(robot.frames)
        self._true = RobotQueries(c, self.body, self._arm, self._fingers, movable, links, frames, robot.ee_frame)
        self._kin = RobotQueries(self._m, mbody, self._arm, self._fingers, movable, links, frames, robot.ee_frame)
        self._dyn = self._true  # the Dynamics queries of the Sim: the true robot
        self._ee = self._true.link_index(None)
        self.model = DynamicsModel(self._kin, self._perturb_model(mbody, seed), robot)

        keep = {links[n] for n in getattr(robot, "contact_links", links)}
        for j in self._robot_links:
            if j not in keep:
                c.setCollisionFilterGroupMask(self.body, j, 0, 0)
        # a force/torque sensor: the wrench the engine transmits through that joint
        self._ft = None
        if getattr(robot, "ft_joint", None):
            self._ft = joints[robot.ft_joint]
            c.enableJointForceTorqueSensor(self.body, self._ft, True)
        # torque control: the default velocity motors would otherwise hold the joints
        c.setJointMotorControlArray(self.body, self._arm, p.VELOCITY_CONTROL, forces=[0.0] * len(self._arm))
        self.reset(np.asarray(robot.home, float))
        self.set_gripper(robot.finger_max * 2)

    def _perturb_model(self, mbody: int, seed: int) -> np.ndarray:
        """Perturb the model client's inertial parameters (seeded): one factor for the
        mass and the inertia of each link, so the model stays physically consistent.
        Returns the factors by link (1 for massless links)."""
        rng = model_error_rng(seed)
        err = float(getattr(self.robot, "model_error", 0.0))
        scale = np.ones(self._c.getNumJoints(self.body))
        for j in range(len(scale)):
            mass, _, inertia = self._m.getDynamicsInfo(mbody, j)[:3]
            if mass <= 0:
                continue
            scale[j] = mass_factor(rng, err)
            self._m.changeDynamics(mbody, j, mass=mass * scale[j],
                                   localInertiaDiagonal=[x * scale[j] for x in inertia])
        return scale

    # -- robot state and stepping --------------------------------------------------------
    def reset(self, q, dq=None) -> None:
        dq = np.zeros(len(self._arm)) if dq is None else dq
        for j, x, v in zip(self._arm, q, dq):
            self._c.resetJointState(self.body, j, float(x), float(v))

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        s = self._c.getJointStates(self.body, self._arm)
        return np.array([x[0] for x in s]), np.array([x[1] for x in s])

    def step(self, tau) -> None:
        cid = self._c._client
        forces = tau.tolist() if isinstance(tau, np.ndarray) else list(map(float, tau))
        held = self._held
        for _ in range(self.substeps):
            # a torque command acts for one engine step only: set it again each sub-step
            p.setJointMotorControlArray(self.body, self._arm, p.TORQUE_CONTROL, forces=forces, physicsClientId=cid)
            for apply in held:
                apply()
            p.stepSimulation(physicsClientId=cid)
        held.clear()
        self.time += self.timestep

    def _apply_joint_torques(self, body: int, joints: Sequence[int], forces: Sequence[float]) -> None:
        """Forces (N) or torques (N m) on the joints of a scene multibody (a mechanism, a
        hinged door), held over the next control cycle, all its physics sub-steps."""
        args = (int(body), list(joints), p.TORQUE_CONTROL)
        kw = {"forces": [float(f) for f in forces], "physicsClientId": self._c._client}
        self._held.append(lambda: p.setJointMotorControlArray(*args, **kw))

    def apply_external_force(self, force, point=None, frame: str | None = None) -> None:
        """Held over every physics sub-step of the next control cycle, at the point
        fixed in B when called."""
        link = self._ee if frame is None else self._true.link_index(frame)
        at = self.pose(frame)[:3] if point is None else point
        args = (self.body, link, [float(f) for f in force], [float(x) for x in at], p.WORLD_FRAME)
        cid = self._c._client
        self._held.append(lambda: p.applyExternalForce(*args, physicsClientId=cid))

    def raise_solver_iterations(self, n: int) -> int:
        c = self._c
        it = max(int(n), int(c.getPhysicsEngineParameters()["numSolverIterations"]))
        c.setPhysicsEngineParameter(numSolverIterations=it)
        return it

    def arm_joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = [], []
        for j in self._arm:
            a, b = self._c.getJointInfo(self.body, j)[8:10]
            if a > b:  # pybullet's mark of a continuous joint
                a, b = -np.inf, np.inf
            lo.append(a); hi.append(b)
        return np.array(lo), np.array(hi)

    # -- sensing -------------------------------------------------------------------------
    def control_inputs(self):
        """(q, dq, pose of E, model J at E, model bias): the state of ``control_state``,
        the rest from the model's compiled chain model (``framework.control.chain``, one
        call): the pose is the forward kinematics of the simulated state, exact because
        the model's kinematics are the robot's (only its masses differ), with w >= 0.
        Asking pybullet for it (getLinkState, multiplyTransforms) cost ~5 µs a cycle."""
        q, dq, chain, _ = self.control_state()
        return (q, dq) + chain.control_queries(q, dq)

    def control_state(self):
        """(q, dq, chain, None): the arm state now, new arrays (raw calls), and the
        model's chain model, whose forward kinematics give E's pose."""
        st = p.getJointStates(self.body, self._arm, physicsClientId=self._c._client)
        return np.array([x[0] for x in st]), np.array([x[1] for x in st]), self.model.chain, None

    def ft_wrench(self) -> np.ndarray:
        """After the last step; pybullet reports it in the joint's (child link's) frame."""
        if self._ft is None:
            raise UnsupportedError(f"robot {self.robot.plugin_name!r} has no force/torque sensor joint (ft_joint)")
        cid = self._c._client
        w = p.getJointState(self.body, self._ft, physicsClientId=cid)[2]
        ls = p.getLinkState(self.body, self._ft, computeForwardKinematics=1, physicsClientId=cid)
        R = np.array(p.getMatrixFromQuaternion(ls[5])).reshape(3, 3)
        fx, fy, fz, mx, my, mz = (np.array(w).reshape(2, 3) @ R.T).ravel().tolist()  # rows f, m in B
        # pybullet gives the moment about the child link's centre of mass: move it to the
        # link (joint) origin, where the sensor's frame is (r x f spelt out: per cycle)
        (cx, cy, cz), (ox, oy, oz) = ls[0], ls[4]
        x, y, z = cx - ox, cy - oy, cz - oz
        return np.array((fx, fy, fz, mx + y * fz - z * fy, my + z * fx - x * fz, mz + x * fy - y * fx))

    def contacts_on(self, frame: str):
        """Contact points on the link (its frame, m) and normal forces (N): called per
        pad per cycle, so raw calls and one matrix product for all points."""
        link = self._true.link_index(frame)
        cid = self._c._client
        pts = p.getContactPoints(bodyA=self.body, linkIndexA=link, physicsClientId=cid)
        if not pts:
            return np.zeros((0, 3)), np.zeros(0)
        ls = p.getLinkState(self.body, link, computeForwardKinematics=1, physicsClientId=cid)
        R = quat_to_matrix(ls[5])  # link frame in B; a point in it: R^T (p_B - origin)
        P = (np.array([pt[5] for pt in pts]) - np.array(ls[4])) @ R
        return P, np.array([pt[9] for pt in pts])

    def pose(self, frame: str | None = None) -> np.ndarray:
        link = self._ee if frame is None else self._true.link_index(frame)
        return self._true.link_pose(link)

    def set_gripper(self, width: float, force: float | None = None) -> None:
        """Position control of the finger joints; the fingers also jump to the opening."""
        half = float(np.clip(width / 2, 0.0, self.robot.finger_max))
        force = self.robot.grasp_force if force is None else force
        self._c.setJointMotorControlArray(self.body, self._fingers, p.POSITION_CONTROL,
                                          targetPositions=[half] * len(self._fingers),
                                          forces=[force] * len(self._fingers))
        for j in self._fingers:
            self._c.resetJointState(self.body, j, half)
        self._true.finger_q = np.full(len(self._fingers), half)
        self._kin.finger_q = self._true.finger_q

    # -- Sim interface: true dynamics (fk from the model client, which has the same kinematics)
    def fk(self, q, frame=None):
        return self._kin.fk(q, frame)

    def close(self) -> None:
        for cl in (self._c, self._m):
            try:
                cl.disconnect()
            except Exception:  # already closed
                pass

    def __del__(self):
        self.close()
