"""The pybullet Sim's scene bodies: rigid bodies of primitive shapes or of a convex hull,
the grasp (a fixed constraint to a robot link) and contact queries. A mixin of
``PyBulletSim``, which holds the client ``_c``, the robot ``body`` and its links.

Friction: pybullet multiplies the coefficients of two touching bodies.

The grasp's accuracy: the fixed constraint is one more row set of the sequential-impulse
solve, so the held body sits where the solver's last iteration leaves it, not exactly
where the grasp puts it. Measured on the Franka's peg trial (outcome success, seed 1;
offset of the peg's origin from the commanded pose after every step, median / max; CPU
per trial, thread time, median of 3 interleaved): 20 iterations and the solver's
non-contact ERP 0.2 (before) 0.094 / 0.28 mm, tilt 5.7 / 15 mrad; 100 iterations 0.019 /
0.043 mm at +57 % CPU (blocked +46 %); ERP 1 with 20, 30, 40, 50 iterations 0.115,
0.075, 0.059, 0.046 mm max at -13 %, about -5 %, -2 %, +12 % CPU (blocked: +23 % at 50).
The constraint's own ``erp`` (changeConstraint) is not used by pybullet's multibody
solver (no effect); more non-contact inner iterations, warm starting and the residual
threshold have none either; the Dantzig MLCP solver holds it exactly but ignores every
contact's compliance (``contact_stiffness``: the obstructed peg sinks 0.01 mm into the soft
obstruction instead of 0.34 mm) though it runs 10 % faster. So a grasp
sets ``GRASP_ERP`` and at least ``GRASP_SOLVER_ITERATIONS`` for the rest of the scene:
a weld is rigid, so its error is corrected in full at the next step, and the solve
iterates until the error is within 0.05 mm. Median / max offset (mm) before -> with them:
peg success 0.094 / 0.28 -> 0.008 / 0.046, obstructed 0.081 / 0.28 -> 0.007 / 0.046,
blocked 0.20 / 0.27 -> 0.016 / 0.061, lubricated 0.085 / 0.25 -> 0.007 / 0.034; key
success (60 iterations already) 0.016 / 0.022 -> 0.003 / 0.011; screw success_first_turn
(80 iterations already, tightened against the seat) 0.099 / 0.24 -> 0.021 / 0.11; Franka
door (hook) 0.001 / 0.038 -> 0.000 / 0.006.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from framework.scene import IDENTITY_POSE, Box, Capsule, ConvexHull, Cylinder
from plugins.backends.pybullet.client import p
from plugins.backends.pybullet.shapes import MAX_COMPOUND, compound, shape_arrays

#: the solver settings of a scene with a grasp (see the module docstring): the share of a
#: non-contact constraint's error (welds, joint limits) corrected per step, and the
#: least constraint-solver iterations
GRASP_ERP = 1.0
GRASP_SOLVER_ITERATIONS = 50


class SceneBodies:
    """``add_body``, ``add_rigid_body``, ``attach_to_ee``/``release``,
    ``ignore_robot_collisions``, ``body_pose``, ``set_friction``, ``in_contact``,
    ``contact_force`` of framework.interfaces.Sim on pybullet; body handles are
    pybullet body ids."""

    def add_body(self, shapes: Sequence[Box | Cylinder], pose=IDENTITY_POSE, *, mass: float = 0.0,
                 friction: float = 0.5, contact_stiffness: float | None = None,
                 contact_damping: float | None = None, restitution: float = 0.0,
                 rgba=(0.6, 0.6, 0.65, 1.0)) -> int:
        """A static body of more than 16 shapes becomes a base plus fixed links of up to
        16 shapes each (pybullet's compound limit); a dynamic one may have 16."""
        c = self._c
        if any(not isinstance(s, (Box, Cylinder)) for s in shapes):
            raise TypeError(f"unknown shape in {shapes!r}; allowed: Box, Cylinder")
        arr = shape_arrays(shapes)
        if len(shapes) == 1:
            s = shapes[0]
            col = (c.createCollisionShape(p.GEOM_BOX, halfExtents=list(s.half_extents)) if isinstance(s, Box)
                   else c.createCollisionShape(p.GEOM_CYLINDER, radius=s.radius, height=s.length))
            body = c.createMultiBody(mass, col, -1, list(pose[:3]), list(pose[3:]))
            if s.pose != IDENTITY_POSE:  # keep it simple: single shapes sit at the body origin
                body_pose = c.multiplyTransforms(pose[:3], pose[3:], s.pose[:3], s.pose[3:])
                c.resetBasePositionAndOrientation(body, *body_pose)
        else:
            n = MAX_COMPOUND
            chunks = [list(range(i, min(i + n, len(shapes)))) for i in range(0, len(shapes), n)]
            if len(chunks) > 1 and mass > 0:
                raise ValueError(f"a dynamic body may have at most {n} shapes")
            cols = [c.createCollisionShapeArray(**{k: [v[i] for i in ch] for k, v in arr.items()}) for ch in chunks]
            nl = len(cols) - 1
            body = c.createMultiBody(mass, cols[0], -1, list(pose[:3]), list(pose[3:]),
                                     linkMasses=[0.0] * nl, linkCollisionShapeIndices=cols[1:],
                                     linkVisualShapeIndices=[-1] * nl, linkPositions=[[0, 0, 0]] * nl,
                                     linkOrientations=[[0, 0, 0, 1]] * nl,
                                     linkInertialFramePositions=[[0, 0, 0]] * nl,
                                     linkInertialFrameOrientations=[[0, 0, 0, 1]] * nl,
                                     linkParentIndices=[0] * nl, linkJointTypes=[p.JOINT_FIXED] * nl,
                                     linkJointAxis=[[0, 0, 1]] * nl)
        kw = dict(lateralFriction=friction, restitution=restitution, collisionMargin=self._margin,
                  linearDamping=0.0, angularDamping=0.0)
        if contact_stiffness is not None:
            kw.update(contactStiffness=contact_stiffness, contactDamping=contact_damping or 0.0)
        for link in range(-1, c.getNumJoints(body)):
            c.changeDynamics(body, link, **kw)
        c.changeVisualShape(body, -1, rgbaColor=list(rgba))
        return body

    def add_rigid_body(self, hull: ConvexHull, shapes: Sequence[Box | Cylinder | Capsule] = (), *, mass: float,
                       inertia: float, friction: float) -> int:
        """The hull is the body's base, the shapes a compound on a fixed link of
        negligible mass (0.1 g): ``attach_to_ee`` and ``body_pose`` act on the base, so
        call ``ignore_robot_collisions`` after attaching it."""
        c = self._c
        hull_col = c.createCollisionShape(p.GEOM_MESH, vertices=[list(v) for v in hull.vertices])
        if shapes:
            links = dict(linkMasses=[1e-4], linkCollisionShapeIndices=[compound(c, shapes, self._margin)],
                         linkVisualShapeIndices=[-1], linkPositions=[[0, 0, 0]], linkOrientations=[[0, 0, 0, 1]],
                         linkInertialFramePositions=[[0, 0, 0]], linkInertialFrameOrientations=[[0, 0, 0, 1]],
                         linkParentIndices=[0], linkJointTypes=[p.JOINT_FIXED], linkJointAxis=[[0, 0, 1]])
        else:
            links = {}
        body = c.createMultiBody(mass, hull_col, -1, [0, 0, 0], [0, 0, 0, 1], **links)
        c.changeDynamics(body, -1, lateralFriction=friction, collisionMargin=self._margin, restitution=0.0,
                         linearDamping=0.0, angularDamping=0.0, localInertiaDiagonal=[float(inertia)] * 3)
        if shapes:
            c.changeDynamics(body, 0, lateralFriction=friction, restitution=0.0)
        return body

    def attach_to_ee(self, body: int, pose_E_body=None, frame: str | None = None) -> int:
        """A fixed constraint (at most 1e4 N) from the link to the body's base; the base
        stops colliding with the robot. A robot with tactile ``pads`` keeps them touching
        the body and closes its fingers on it with its grasp force, so that the pads'
        contacts carry the grip. From here on the scene's solver runs with ``GRASP_ERP``
        and at least ``GRASP_SOLVER_ITERATIONS`` (the held body within 0.05 mm of where
        the grasp puts it). Returns the constraint id."""
        c = self._c
        c.setPhysicsEngineParameter(erp=GRASP_ERP)
        self.raise_solver_iterations(GRASP_SOLVER_ITERATIONS)
        link = self._ee if frame is None else self._true.link_index(frame)
        ls = c.getLinkState(self.body, link, computeForwardKinematics=True)
        if pose_E_body is None:
            bp, bo = c.getBasePositionAndOrientation(body)
            inv = c.invertTransform(ls[4], ls[5])
            pose_E_body = c.multiplyTransforms(inv[0], inv[1], bp, bo)
            pose_E_body = tuple(pose_E_body[0]) + tuple(pose_E_body[1])
        else:
            wp = c.multiplyTransforms(ls[4], ls[5], pose_E_body[:3], pose_E_body[3:])
            c.resetBasePositionAndOrientation(body, wp[0], wp[1])
        # the constraint acts on the link's inertial frame: express the pose there
        com_inv = c.invertTransform(ls[2], ls[3])  # link frame in the link's COM frame
        parent = c.multiplyTransforms(com_inv[0], com_inv[1], pose_E_body[:3], pose_E_body[3:])
        cid = c.createConstraint(self.body, link, body, -1, p.JOINT_FIXED, [0, 0, 0],
                                 parent[0], [0, 0, 0], parent[1], [0, 0, 0, 1])
        c.changeConstraint(cid, maxForce=1e4)
        # tactile pads keep touching the held body, and the fingers squeeze it with the
        # gripper's force: the pads' contacts then carry the grip for the tactile model,
        # while the weld stands in for the friction that holds the body in the fingers
        pads = {self._true.link_index(f) for f in getattr(self.robot, "pads", {}).values()}
        for lk in self._robot_links:
            if lk not in pads:
                c.setCollisionFilterPair(self.body, body, lk, -1, 0)
        for lk in pads:  # the pads' elastomer cover: a compliant contact
            c.changeDynamics(self.body, lk, contactStiffness=self.robot.pad_contact_stiffness,
                             contactDamping=self.robot.pad_contact_damping)
        if pads:
            self.set_gripper(0.0)
        c.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])
        return cid

    def release(self, grasp: int) -> None:
        """Removes the constraint; the body stays where physics puts it."""
        self._c.removeConstraint(grasp)

    def ignore_robot_collisions(self, body: int) -> None:
        c = self._c
        for lk in range(-1, c.getNumJoints(body)):
            for rl in self._robot_links:
                c.setCollisionFilterPair(self.body, body, rl, lk, 0)

    def body_pose(self, body: int) -> np.ndarray:
        """The pose of the body's base."""
        pos, orn = self._c.getBasePositionAndOrientation(body)
        return np.array(pos + orn)

    def set_friction(self, body: int, friction: float) -> None:
        c = self._c
        for link in range(-1, c.getNumJoints(body)):
            c.changeDynamics(body, link, lateralFriction=friction)

    def in_contact(self, a: int, b: int | None = None) -> bool:
        """After the last step."""
        pts = self._c.getContactPoints(a) if b is None else self._c.getContactPoints(a, b)
        return any(pt[8] <= 0.0 for pt in pts)

    def contact_force(self, a: int, b: int | None = None) -> float:
        """In the last step."""
        pts = self._c.getContactPoints(a) if b is None else self._c.getContactPoints(a, b)
        return float(sum(pt[9] for pt in pts))
