"""Building the Drake Sim's simulated plant from its collected scene (``scene``): the
robot (fingers welded at the commanded opening or on force-limited PD servos), the scene
bodies (static geometry on the world, free bodies, welds to the robot, screw and hinge
joints), the mechanisms and the collision filters of the grasp, then the contexts and
the fixed input ports. A mixin of ``DrakeSim``; the order in which parts are added fixes
the plant's state layout, so it is part of what makes trials repeatable.
"""
from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, SceneGraphConfig
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import (FixedOffsetFrame, PdControllerGains, RevoluteJoint, RotationalInertia,
                                    ScrewJoint, SpatialInertia)
from pydrake.systems.framework import DiagramBuilder

from framework.errors import UnsupportedError
from plugins.backends.drake.geometry import drake_shape, shape_inertia, transform
from plugins.backends.drake.mechanism import CREEP_RATE
from plugins.backends.drake.urdf import add_robot, robot_urdf

#: finger servo stiffness, N/m: 0.1 mm of deflection per 10 N
_FINGER_KP = 1e5


class PlantBuilder:
    """``_build`` of ``DrakeSim`` and its parts."""

    def _build(self) -> None:
        builder, plant, sg, instance, fingers = self._robot_plant()
        robot_bodies = plant.GetBodyIndices(instance)
        names = {plant.get_body(b).name(): plant.get_body(b) for b in robot_bodies}
        scene = plant.AddModelInstance("scene")
        for i, sb in enumerate(self._bodies):
            props = self._props(sb.friction, sb.stiffness, sb.damping, sb.dynamic)
            if sb.hinge is not None:
                self._add_hinge(plant, scene, i, sb, props)
            elif sb.dynamic:
                self._add_free_or_joined(plant, scene, i, sb, props, names)
            else:
                X_WB = transform(sb.pose)
                for s_i, s in enumerate(sb.shapes):
                    gid = plant.RegisterCollisionGeometry(plant.world_body(), X_WB @ transform(s.pose),
                                                          drake_shape(s), f"scene_{i}_{s_i}", props)
                    sb.geometries.append(gid)
        for k, mech in enumerate(self._mechs):
            mech._build(plant, sg, k)
        # the grasp: attached bodies (and those told so) do not collide with the robot
        self._robot_geoms = [g for b in robot_bodies for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))]
        held = [g for sb in self._bodies if sb.weld is not None or sb.ignore_robot for g in sb.geometries]
        if held and self._robot_geoms:
            sg.collision_filter_manager().Apply(
                CollisionFilterDeclaration().ExcludeBetween(GeometrySet(held), GeometrySet(self._robot_geoms)))
        plant.Finalize()
        self._start(builder, plant, sg, instance, fingers, scene, names)

    def _robot_plant(self):
        """A new diagram with the plant and its scene graph, the robot in it and, with
        ``gripper="servo"``, position servos on the fingers (the discrete solver
        integrates PD actuators implicitly), force-limited like a real gripper. Locking
        the joints instead crashes Drake 1.51 as soon as any contact appears."""
        be, robot = self.backend, self.robot
        # unsampled output ports: a plain discrete update per step (sampling them costs
        # about 10 % of a step), contact results are computed on demand
        cfg = MultibodyPlantConfig(time_step=self._h, contact_model=be.contact_model, use_sampled_output_ports=False,
                                   discrete_contact_approximation=be.discrete_solver,
                                   stiction_tolerance=be.stiction_tolerance)
        sg_cfg = SceneGraphConfig()
        if be.contact_model == "hydroelastic":
            # every pair must be hydroelastic: the robot's own geometry becomes rigid
            sg_cfg.default_proximity_properties.compliance_type = "rigid"
        builder = DiagramBuilder()
        plant, sg = AddMultibodyPlant(cfg, sg_cfg, builder)
        servo = be.gripper == "servo"
        urdf = self._urdf if servo else robot_urdf(robot, weld_fingers_at=self._finger_half)[0]
        instance = add_robot(plant, robot, urdf)
        fingers = robot.finger_joints if servo else ()
        finger_mass = sum(plant.GetJointByName(n, instance).child_body().default_mass()
                          for n in fingers) / max(1, len(fingers))
        for name in fingers:
            joint = plant.GetJointByName(name, instance)
            act = plant.AddJointActuator(f"{name}_servo", joint, self._finger_force)
            kd = 2.0 * math.sqrt(_FINGER_KP * finger_mass)  # critically damped
            act.set_controller_gains(PdControllerGains(p=_FINGER_KP, d=kd))
        return builder, plant, sg, instance, fingers

    def _add_hinge(self, plant, scene, i: int, sb, props) -> None:
        """A body on a RevoluteJoint about z of its pose, with its friction actuator."""
        com, inertia_diag, lower, upper, tau_f = sb.hinge
        rot = RotationalInertia(*map(float, inertia_diag))
        sb.body = plant.AddRigidBody(f"scene_body_{i}", scene,
                                     SpatialInertia.MakeFromCentralInertia(sb.mass, np.asarray(com, float), rot))
        for s_i, s in enumerate(sb.shapes):
            sb.geometries.append(plant.RegisterCollisionGeometry(
                sb.body, transform(s.pose), drake_shape(s), f"scene_{i}_{s_i}", props))
        F = plant.AddFrame(FixedOffsetFrame(f"hinge_{i}_F", plant.world_body().body_frame(), transform(sb.pose)))
        sb.joint = plant.AddJoint(RevoluteJoint(f"hinge_{i}", F, sb.body.body_frame(), [0.0, 0.0, 1.0],
                                                float(lower), float(upper), 0.0))
        if tau_f > 0:
            if self.backend.discrete_solver != "sap":
                raise UnsupportedError("drake: a hinge with friction needs discrete_solver 'sap' (its "
                                       f"friction is a PD actuator); got {self.backend.discrete_solver!r}")
            act = plant.AddJointActuator(f"hinge_{i}_friction", sb.joint, float(tau_f))
            act.set_controller_gains(PdControllerGains(p=0.0, d=float(tau_f) / CREEP_RATE))

    def _add_free_or_joined(self, plant, scene, i: int, sb, props, names) -> None:
        """A body of its own: free, welded to a robot frame, or on a screw joint."""
        if sb.inertia is not None:
            inertia = SpatialInertia.MakeFromCentralInertia(
                sb.mass, np.zeros(3), RotationalInertia(sb.inertia, sb.inertia, sb.inertia))
        else:
            inertia = shape_inertia(sb.shapes, sb.mass if sb.mass > 0 else 1e-3)
        sb.body = plant.AddRigidBody(f"scene_body_{i}", scene, inertia)
        for s_i, s in enumerate(sb.shapes):
            gid = plant.RegisterCollisionGeometry(sb.body, transform(s.pose), drake_shape(s),
                                                  f"scene_{i}_{s_i}", props)
            sb.geometries.append(gid)
        if sb.weld is not None:
            frame_name, pose_F_body = sb.weld
            link = names[self.robot.frames.get(frame_name, frame_name)]
            plant.WeldFrames(link.body_frame(), sb.body.body_frame(), transform(pose_F_body))
        elif sb.screw is not None:
            pitch, damping = sb.screw
            F = plant.AddFrame(FixedOffsetFrame(f"screw_{i}_F", plant.world_body().body_frame(), transform(sb.pose)))
            sb.joint = plant.AddJoint(ScrewJoint(f"screw_{i}", F, sb.body.body_frame(), pitch, damping))

    def _start(self, builder, plant, sg, instance, fingers, scene, names) -> None:
        """The diagram and its contexts, the state indices, the initial state and the
        fixed input ports of the finalized plant."""
        robot = self.robot
        self._diagram = builder.Build()  # kept: the contexts below belong to it
        self._dctx = self._diagram.CreateDefaultContext()
        self._plant, self._sg = plant, sg
        ctx = self._ctx = plant.GetMyMutableContextFromRoot(self._dctx)
        self._sg_ctx = sg.GetMyContextFromRoot(self._dctx)
        joints = {plant.get_joint(j).name(): plant.get_joint(j) for j in plant.GetJointIndices(instance)}
        arm = [joints[n] for n in robot.arm_joints]
        self._finger_joints = [joints[n] for n in fingers]
        nq = plant.num_positions()
        self._arm_q = np.array([j.position_start() for j in arm])
        self._arm_v = nq + np.array([j.velocity_start() for j in arm])  # in x = [q; v]
        self._arm_vi = self._arm_v - nq
        self._ee_body = names[robot.frames.get(robot.ee_frame, robot.ee_frame)]
        ft = getattr(robot, "ft_joint", None)
        self._ft_joint = plant.GetJointByName(ft, instance) if ft else None
        self._names = names
        for sb in self._bodies:
            if sb.body is not None and sb.weld is None and sb.screw is None and sb.hinge is None:
                plant.SetFreeBodyPose(ctx, sb.body, transform(sb.pose))
        self._tau = np.zeros(plant.num_velocities())
        self._tau_in = plant.get_applied_generalized_force_input_port().FixValue(ctx, self._tau)
        self._scene_tau: dict[int, float] = {}  # velocity index -> torque of the next cycle
        for mech in self._mechs:
            mech._start(plant, ctx)
        n_scene = plant.num_actuators(scene)
        if n_scene:  # the hinges' friction dampers: zero desired state, no feed-forward
            plant.get_actuation_input_port(scene).FixValue(ctx, np.zeros(n_scene))
            plant.get_desired_state_input_port(scene).FixValue(ctx, np.zeros(2 * n_scene))
        if self._finger_joints:
            n = len(self._finger_joints)
            plant.get_actuation_input_port(instance).FixValue(ctx, np.zeros(n))
            self._finger_target = plant.get_desired_state_input_port(instance).FixValue(ctx, np.zeros(2 * n))
        self._built = True
        self._apply_arm_state()
        self._apply_fingers(jump=True)
        self._steps = 0
