"""The Drake Sim: the robot and its scene on a discrete ``MultibodyPlant`` (built from the
collected scene at the first query that needs it: ``state``, ``step``,
``control_inputs``, ``pose``, ``body_pose`` of a moving body, ``in_contact``,
``contact_force``), plus two robot-only continuous plants for the queries: the *true*
robot and its *model* (link masses and inertias perturbed by the robot's
``model_error``, drawn exactly as the pybullet backend draws them).

Frames: the robot's root link is welded to the world at the origin, so the base frame B
is Drake's world frame W. The robot's state, stepping and sensing are here; the scene
API comes from ``scene.SceneBodies`` and ``contact.ContactQueries``, the plant from
``build.PlantBuilder``.
"""
from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce

from framework.errors import ConfigError, UnsupportedError
from framework.interfaces import Robot, Sim
from plugins.backends.common import DelegatedDynamics, DynamicsModel, model_error_rng
from plugins.backends.drake.build import PlantBuilder
from plugins.backends.drake.contact import ContactQueries
from plugins.backends.drake.dynamics import RobotQueries
from plugins.backends.drake.geometry import pose_from_transform
from plugins.backends.drake.scene import SceneBodies
from plugins.backends.drake.urdf import robot_urdf


class DrakeSim(SceneBodies, ContactQueries, PlantBuilder, DelegatedDynamics, Sim):
    """One Drake world with the robot (true dynamics) plus its perturbed model.

    Dynamics queries on the Sim give the *true* robot's dynamics (robot alone, without
    attached scene bodies, as on pybullet); ``sim.model`` gives the modelled ones.
    Friction: see plugins.backends.drake.contact. ``raise_solver_iterations`` is a
    no-op: SAP iterates to convergence, it has no iteration count.
    """

    unsupported = {
        "release": "Drake fixes welds when it builds the plant, so a grasp made by attach_to_ee "
                   "holds for the whole run",
        "contacts_on": "the Drake Sim reports no contacts per robot link (no tactile sensing on Drake)",
    }

    def __init__(self, backend, robot: Robot, *, seed: int = 0):
        self.robot = robot
        self.backend = backend
        self.timestep = 1.0 / float(robot.control_rate)
        h = backend.time_step or self.timestep
        n_sub = self.timestep / h
        if abs(n_sub - round(n_sub)) > 1e-6 or round(n_sub) < 1:
            raise ConfigError(f"drake: time_step={backend.time_step!r} must divide the control period "
                              f"{self.timestep!r} s of robot {robot.plugin_name!r}")
        self._h = h
        self._n_sub = int(round(n_sub))
        self.time = 0.0
        self._urdf, massless = robot_urdf(robot)
        self._true = RobotQueries(robot, self._urdf)
        self._dyn = self._true  # the Dynamics queries of the Sim: the true robot
        rng = model_error_rng(seed)
        self._kin = RobotQueries(robot, self._urdf, massless, rng, float(getattr(robot, "model_error", 0.0)))
        self.model = DynamicsModel(self._kin, self._kin.mass_scale, robot)
        self._bodies = []  # scene.SceneBody records
        self._mechs = []  # mechanism.DrakeMechanism
        self._external = []  # ExternallyAppliedSpatialForce of the next cycle
        self._built = False
        self._ft_last = None  # the force/torque sensor's wrench of the last step (B)
        self._q = np.asarray(robot.home, float).copy()
        self._dq = np.zeros(robot.dof)
        self._finger_half = 0.0
        self.set_gripper(robot.finger_max * 2)

    def _ensure_built(self) -> None:
        if not self._built:
            self._build()

    def _apply_arm_state(self) -> None:
        x = self._ctx.get_mutable_discrete_state_vector()
        v = x.CopyToVector()
        v[self._arm_q] = self._q
        v[self._arm_v] = self._dq
        x.SetFromVector(v)

    def _apply_fingers(self, jump: bool = False) -> None:
        n = len(self._finger_joints)
        if not n:
            return
        if jump:
            for j in self._finger_joints:
                j.set_translation(self._ctx, self._finger_half)
                j.set_translation_rate(self._ctx, 0.0)
        xd = np.concatenate((np.full(n, self._finger_half), np.zeros(n)))
        self._finger_target.GetMutableData().get_mutable_value().SetFromVector(xd)

    def _robot_body(self, frame: str | None):
        """The plant body of robot ``frame`` (None: the end effector); the plant built."""
        if frame is None:
            return self._ee_body
        self._true.frame(frame)  # raises KeyError naming the known frames
        return self._names[self.robot.frames.get(frame, frame)]

    # -- robot state and stepping --------------------------------------------------------
    def reset(self, q, dq=None) -> None:
        self._q = np.asarray(q, float).copy()
        self._dq = np.zeros(len(self._q)) if dq is None else np.asarray(dq, float).copy()
        self._ft_last = None
        if self._built:
            self._apply_arm_state()

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        self._ensure_built()
        x = self._ctx.get_discrete_state_vector().value()
        return x[self._arm_q], x[self._arm_v]

    def step(self, tau) -> None:
        self._ensure_built()
        self._tau[self._arm_vi] = tau
        for i, t in self._scene_tau.items():
            self._tau[i] = t
        # GetMutableData marks the input changed (holding the vector would not)
        self._tau_in.GetMutableData().get_mutable_value().SetFromVector(self._tau)
        if self._external:
            self._set_external(self._external)
        plant, ctx = self._plant, self._ctx
        # the plant's own periodic update, without a Simulator around it (nothing else in
        # the diagram has state or events)
        for i in range(self._n_sub):
            if self._ft_joint is not None and i == self._n_sub - 1:
                # the sensor's reading of this step: the reaction force comes from the
                # contact solve the update then reuses (cached); read after the step, it
                # costs a second solve
                self._ft_last = self._reaction_wrench()
            ctx.SetDiscreteState(plant.EvalUniquePeriodicDiscreteUpdate(ctx))
        if self._scene_tau:  # scene torques act for one control cycle
            for i in self._scene_tau:
                self._tau[i] = 0.0
            self._scene_tau.clear()
        if self._external:  # and so do external forces
            self._external.clear()
            self._set_external([])
        self._steps += 1
        self._dctx.SetTime(self._steps * self.timestep)
        self.time += self.timestep

    def _set_external(self, forces: list) -> None:
        port = self._plant.get_applied_spatial_force_input_port()
        port.FixValue(self._ctx, Value[list[ExternallyAppliedSpatialForce]](list(forces)))

    def apply_external_force(self, force, point=None, frame: str | None = None) -> None:
        """An ExternallyAppliedSpatialForce on the link's body, at the point fixed in
        the body when called, for every plant step of the next control cycle."""
        self._ensure_built()
        body = self._robot_body(frame)
        f = ExternallyAppliedSpatialForce()
        f.body_index = body.index()
        if point is None:
            f.p_BoBq_B = np.zeros(3)
        else:
            X_WB = self._plant.EvalBodyPoseInWorld(self._ctx, body)
            f.p_BoBq_B = X_WB.inverse() @ np.asarray(point, float)
        f.F_Bq_W = SpatialForce(np.zeros(3), np.asarray(force, float))
        self._external.append(f)

    def arm_joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Read from the robot-only plant: the Sim stays unbuilt."""
        plant, inst = self._true.plant, self._true.instance
        joints = [plant.GetJointByName(n, inst) for n in self.robot.arm_joints]
        lo = np.array([j.position_lower_limits()[0] for j in joints])
        hi = np.array([j.position_upper_limits()[0] for j in joints])
        return lo, hi

    # -- sensing -------------------------------------------------------------------------
    def ft_wrench(self) -> np.ndarray:
        """Drake's joint reaction force of the (last sub-)step just taken, as pybullet
        reports it, moment about the joint's child frame origin, axes of that frame at
        the step's start, expressed in B; before any step, that of the step that starts
        from the current state."""
        self._ensure_built()
        if self._ft_joint is None:
            raise UnsupportedError(f"robot {self.robot.plugin_name!r} has no force/torque sensor joint (ft_joint)")
        return self._reaction_wrench() if self._ft_last is None else self._ft_last.copy()

    def _reaction_wrench(self) -> np.ndarray:
        """The sensor joint's reaction wrench (6,) of the step from the current state."""
        plant, ctx = self._plant, self._ctx
        F = plant.get_reaction_forces_output_port().Eval(ctx)[int(self._ft_joint.index())]
        R_WJc = self._ft_joint.frame_on_child().CalcPoseInWorld(ctx).rotation().matrix()
        return np.concatenate((R_WJc @ F.translational(), R_WJc @ F.rotational()))

    def control_inputs(self):
        """q and dq from the simulation's context (``control_state``); E's pose, the
        model's Jacobian and its bias from the compiled chain model
        (``framework.control.chain``, one call): the pose is the forward kinematics of the
        simulated state, exact because the model's kinematics are the robot's (only its
        masses differ), with w >= 0 (Drake's sign). Asking the plant for the pose cost
        ~10 µs a cycle (Franka peg)."""
        q, dq, chain, _ = self.control_state()
        return (q, dq) + chain.control_queries(q, dq)

    def control_state(self):
        """(q, dq, chain, None): the arm state from the simulation's context and the
        model's chain model, whose forward kinematics give E's pose."""
        self._ensure_built()
        x = self._ctx.get_discrete_state_vector().value()
        return x[self._arm_q], x[self._arm_v], self.model.chain, None

    def pose(self, frame: str | None = None) -> np.ndarray:
        self._ensure_built()
        return pose_from_transform(self._plant.EvalBodyPoseInWorld(self._ctx, self._robot_body(frame)))

    def set_gripper(self, width: float, force: float | None = None) -> None:
        """PD servos (backend ``gripper="servo"``) whose force limit is fixed when the
        plant is built (the last value before it counts); before the plant is built the
        fingers jump to the opening. With ``gripper="weld"`` the opening is fixed once
        the plant is built."""
        if self._built and self.backend.gripper == "weld":
            raise UnsupportedError("drake: gripper='weld' fixes the finger opening when the plant is built; "
                                   "use the backend's gripper='servo' to move the fingers during a run")
        self._finger_half = float(np.clip(width / 2, 0.0, self.robot.finger_max))
        if not self._built:
            self._finger_force = float(self.robot.grasp_force if force is None else force)
        for dyn in (self._true, self._kin):
            dyn.finger_q = np.full(len(self.robot.finger_joints), self._finger_half)
        if self._built:
            self._apply_fingers()
