"""Kinematic and dynamic queries of the robot alone (no scene) on a continuous Drake
plant: the true robot, or its model with link masses and inertias perturbed. Jacobians
are 6 x dof, linear rows first, at the frame's origin, B axes (Drake's spatial Jacobian
puts angular rows first); the base frame B is Drake's world frame.
"""
from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces, SpatialInertia

from framework.interfaces import Dynamics, Robot
from plugins.backends.common import HeldFingers, as_slice, mass_factor
from plugins.backends.drake.geometry import pose_from_transform
from plugins.backends.drake.urdf import add_robot


class RobotQueries(HeldFingers, Dynamics):
    """Kinematic and dynamic queries of the robot alone (no scene) on a continuous plant:
    arm joints in the interface; the fingers sit at ``finger_q`` (m) with zero velocity.
    ``link_names``: the non-root links in plant order (the order of ``mass_scale``)."""

    def __init__(self, robot: Robot, urdf: str, massless=(), mass_scale_rng: np.random.Generator | None = None,
                 model_error: float = 0.0):
        plant = MultibodyPlant(0.0)
        self.instance = add_robot(plant, robot, urdf)
        plant.Finalize()
        self.plant = plant
        self.ctx = plant.CreateDefaultContext()
        joints = {plant.get_joint(j).name(): plant.get_joint(j) for j in plant.GetJointIndices(self.instance)}
        self.arm_q = as_slice([joints[n].position_start() for n in robot.arm_joints])
        self.arm_v = as_slice([joints[n].velocity_start() for n in robot.arm_joints])
        self.finger_q_idx = np.array([joints[n].position_start() for n in robot.finger_joints], dtype=int)
        self._finger_q = np.zeros(len(robot.finger_joints))
        self.nq, self.nv = plant.num_positions(), plant.num_velocities()
        self._frames = dict(robot.frames)
        self._ee = robot.ee_frame
        self._body_frames = {}
        self._x = np.zeros(self.nq + self.nv)
        self._forces = MultibodyForces(plant)
        self._W = plant.world_frame()
        # one factor for the mass and the inertia of each non-root link (massless ones keep
        # 1), drawn in link order like the pybullet backend, so both give the same model
        bodies = [plant.get_body(b) for b in plant.GetBodyIndices(self.instance)]
        self.link_names = [b.name() for b in bodies[1:]]
        self.mass_scale = np.ones(len(bodies) - 1)
        if mass_scale_rng is not None:
            for i, body in enumerate(bodies[1:]):
                M = body.default_spatial_inertia()
                if body.name() in massless or M.get_mass() <= 0:
                    continue
                s = mass_factor(mass_scale_rng, model_error)
                self.mass_scale[i] = s
                body.SetSpatialInertiaInBodyFrame(self.ctx, SpatialInertia(M.get_mass() * s, M.get_com(),
                                                                            M.get_unit_inertia()))

    def frame(self, frame: str | None):
        frame = frame or self._ee
        f = self._body_frames.get(frame)
        if f is None:
            name = self._frames.get(frame, frame)
            if not self.plant.HasBodyNamed(name, self.instance):
                raise KeyError(f"unknown frame {frame!r}; known: {', '.join(self._frames)} or a link name")
            f = self._body_frames[frame] = self.plant.GetBodyByName(name, self.instance).body_frame()
        return f

    def _set(self, q, dq=None) -> None:
        x = self._x
        x[self.arm_q] = q
        if len(self.finger_q_idx):
            x[self.finger_q_idx] = self.finger_q
        v = x[self.nq:]
        v[:] = 0.0
        if dq is not None:
            v[self.arm_v] = dq
        self.plant.SetPositionsAndVelocities(self.ctx, x)

    def fk(self, q, frame=None) -> np.ndarray:
        f = self.frame(frame)
        self._set(q)
        return pose_from_transform(f.CalcPoseInWorld(self.ctx))

    def _jacobian(self, f) -> np.ndarray:
        J = self.plant.CalcJacobianSpatialVelocity(self.ctx, JacobianWrtVariable.kV, f, np.zeros(3),
                                                   self._W, self._W)
        return np.vstack((J[3:, self.arm_v], J[:3, self.arm_v]))

    def jacobian(self, q, frame=None) -> np.ndarray:
        f = self.frame(frame)
        self._set(q)
        return self._jacobian(f)

    def mass_matrix(self, q) -> np.ndarray:
        self._set(q)
        M = self.plant.CalcMassMatrix(self.ctx)
        return M[self.arm_v, self.arm_v] if isinstance(self.arm_v, slice) else M[np.ix_(self.arm_v, self.arm_v)]

    def _bias(self) -> np.ndarray:
        # manipulator equation M dv + C v = tau_g + tau: Drake's tau_g is the generalized
        # force *of* gravity, so the torque that holds the robot is C v - tau_g
        b = self.plant.CalcBiasTerm(self.ctx) - self.plant.CalcGravityGeneralizedForces(self.ctx)
        return b[self.arm_v]

    def bias_torques(self, q, dq) -> np.ndarray:
        self._set(q, dq)
        return self._bias()

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        self._set(q, dq)
        vdot = np.zeros(self.nv)
        vdot[self.arm_v] = ddq
        # gravity is a force element: add it explicitly, CalcInverseDynamics ignores it
        self.plant.CalcForceElementsContribution(self.ctx, self._forces)
        tau = self.plant.CalcInverseDynamics(self.ctx, vdot, self._forces)
        return tau[self.arm_v]
