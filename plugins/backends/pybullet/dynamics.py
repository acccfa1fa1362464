"""Kinematic and dynamic queries of one robot in one pybullet client (the simulated robot
or its model): the URDF loaded without visuals, pybullet's joint-indexed queries turned
into arm-joint vectors in the base frame B (= pybullet's world frame: the robot's base
stands at the origin with identity orientation).
"""
from __future__ import annotations

import numpy as np

from framework.interfaces import Dynamics
from plugins.backends.common import HeldFingers
from plugins.backends.pybullet.client import p


def _load_robot(client, robot, collisions: bool = True) -> tuple[int, dict[str, int], dict[str, int]]:
    """The robot's URDF in ``client`` at its mounting (``robot.base_pose()``), with the inertia of the file. Visual meshes are
    never loaded (nothing renders; they took 60-250 ms of a 3-10 s trial), nor collision
    shapes where ``collisions`` is false (the controller's model client)."""
    path = robot.urdf_path()
    flags = p.URDF_USE_INERTIA_FROM_FILE | p.URDF_IGNORE_VISUAL_SHAPES
    if not collisions:
        flags |= p.URDF_IGNORE_COLLISION_SHAPES
    base = robot.base_pose()  # the robot's mounting: B in the world
    body = client.loadURDF(path, base[:3].tolist(), base[3:].tolist(), useFixedBase=True, flags=flags)
    joints, links = {}, {}
    for j in range(client.getNumJoints(body)):
        info = client.getJointInfo(body, j)
        joints[info[1].decode()] = j
        links[info[12].decode()] = j
    for j in range(-1, client.getNumJoints(body)):
        # torque control needs the engine's own damping off: the controller owns it
        client.changeDynamics(body, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
    return body, joints, links


class RobotQueries(HeldFingers, Dynamics):
    """Kinematic and dynamic queries of one robot in one client (arm joints only in the
    interface; the fingers are held at their current opening inside). ``link_names``:
    the links by pybullet index (the order of the Sim's ``mass_scale``)."""

    def __init__(self, client, body, arm_idx, finger_idx, movable_idx, links, frames, ee_frame):
        self._c = client
        self._cid = client._client
        self._body = body
        self._arm = list(arm_idx)
        self._fingers = list(finger_idx)
        self._movable = list(movable_idx)
        # position of each arm / finger joint in the vector of movable joints
        self._arm_cols = [self._movable.index(j) for j in self._arm]
        self._finger_cols = [self._movable.index(j) for j in self._fingers]
        self._n = len(self._movable)
        self._links = links
        self.link_names = sorted(links, key=links.get)
        self._frames = frames
        self._ee = ee_frame
        self._zeros = [0.0] * self._n
        # the per-cycle queries build the full joint vector as arm values + a fixed tail
        # where the arm joints come first among the movable ones (every robot here)
        self._arm_first = self._arm_cols == list(range(len(self._arm)))
        self._dof = len(self._arm)
        self.finger_q = np.zeros(len(self._fingers))
        # link frame in the link's inertial (COM) frame: pybullet's Jacobian point and its
        # double-precision link pose refer to the COM frame (worldLinkFramePosition is
        # only float32-accurate, which spoils finite differences)
        self._com_to_frame = {}
        for name, j in links.items():
            info = client.getDynamicsInfo(body, j)
            inv = client.invertTransform(info[3], info[4])
            ident = np.allclose(inv[0], 0) and np.allclose(inv[1], (0, 0, 0, 1))
            self._com_to_frame[j] = None if ident else (tuple(inv[0]), tuple(inv[1]))

    def _fingers_moved(self) -> None:
        # the per-cycle queries' full joint vectors: arm values + this fixed tail
        tail = [0.0] * (self._n - self._dof)
        if self._arm_first:
            for c, x in zip(self._finger_cols, self._finger_q.tolist()):
                tail[c - self._dof] = x
        self._q_tail, self._v_tail = tail, [0.0] * (self._n - self._dof)

    def link_index(self, frame: str | None) -> int:
        frame = frame or self._ee
        name = self._frames.get(frame, frame)
        if name not in self._links:
            raise KeyError(f"unknown frame {frame!r}; known: {', '.join(self._frames)} or a link name")
        return self._links[name]

    def _full(self, q) -> list:
        v = [0.0] * self._n
        for c, x in zip(self._arm_cols, q.tolist() if isinstance(q, np.ndarray) else q):
            v[c] = float(x)
        for c, x in zip(self._finger_cols, self.finger_q.tolist()):
            v[c] = x
        return v

    def _full_vel(self, dq) -> list:
        v = [0.0] * self._n
        for c, x in zip(self._arm_cols, dq.tolist() if isinstance(dq, np.ndarray) else dq):
            v[c] = float(x)
        return v

    def fk(self, q, frame=None) -> np.ndarray:
        link = self.link_index(frame)
        for j, x in zip(self._arm, q):
            self._c.resetJointState(self._body, j, float(x))
        for j, x in zip(self._fingers, self.finger_q):
            self._c.resetJointState(self._body, j, float(x))
        return self.link_pose(link)

    def link_pose(self, link: int) -> np.ndarray:
        s = self._c.getLinkState(self._body, link, computeForwardKinematics=True)
        off = self._com_to_frame[link]
        if off is None:
            return np.array(s[0] + s[1])
        pos, orn = self._c.multiplyTransforms(s[0], s[1], off[0], off[1])
        return np.array(tuple(pos) + tuple(orn))

    def jacobian(self, q, frame=None) -> np.ndarray:
        link = self.link_index(frame)
        off = self._com_to_frame[link]
        lin, ang = self._c.calculateJacobian(self._body, link, list(off[0]) if off else [0.0, 0.0, 0.0],
                                             self._full(q), self._zeros, self._zeros)
        J = np.vstack((np.asarray(lin), np.asarray(ang)))
        return J[:, self._arm_cols]

    def mass_matrix(self, q) -> np.ndarray:
        M = np.asarray(self._c.calculateMassMatrix(self._body, self._full(q)))
        return M[np.ix_(self._arm_cols, self._arm_cols)]

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        # the raw function (the client wrapper's attribute lookup costs more than the query)
        if self._arm_first:
            tau = p.calculateInverseDynamics(self._body, list(map(float, q)) + self._q_tail,
                                             list(map(float, dq)) + self._v_tail, list(map(float, ddq)) + self._v_tail,
                                             physicsClientId=self._cid)
            return np.array(tau[:self._dof])
        tau = p.calculateInverseDynamics(self._body, self._full(q), self._full_vel(dq), self._full_vel(ddq),
                                         physicsClientId=self._cid)
        return np.asarray(tau)[self._arm_cols]

    def bias_torques(self, q, dq) -> np.ndarray:
        return self.inverse_dynamics(q, dq, self._zeros[: len(self._arm)])
