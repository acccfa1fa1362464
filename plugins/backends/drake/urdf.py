"""The robot's URDF for Drake and its parsing into a plant.

Fix-ups (in memory, the file stays untouched): links with zero mass but a rotational
inertia get a negligible mass (Drake would otherwise give them 1 kg: it cannot
re-express the inertia of a massless body; pybullet keeps such an inertia, so both
engines then simulate the same robot), visual geometry, ``<safety_controller>`` and
``<mimic>`` tags are dropped (unused; they only slow parsing and warn), and the
collision geometry of links outside ``robot.contact_links`` is removed (the pybullet
backend disables it likewise). ``weld_fingers_at`` turns the finger joints into fixed
joints at the commanded opening (the backend's ``gripper="weld"``).
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from framework.geometry import quat_to_matrix
from framework.interfaces import Robot

#: mass given to links that the URDF declares massless but with a rotational inertia, kg:
#: Drake cannot re-express an inertia without mass, pybullet keeps it (the Panda's
#: panda_link8 and panda_grasptarget carry 0.1 kg m^2 each); the weight is negligible
_MASSLESS_KG = 1e-9


def robot_urdf(robot: Robot, weld_fingers_at: float | None = None) -> tuple[str, set]:
    """The robot's URDF text with the fix-ups of the module docstring, and the names of
    the links the file declares massless. ``weld_fingers_at`` (m) turns the finger joints
    into fixed joints at that opening per finger."""
    massless = set()
    path = robot.urdf_path()
    tree = ET.parse(path)
    root = tree.getroot()
    keep = set(getattr(robot, "contact_links", ()))
    for link in root.findall("link"):
        for vis in link.findall("visual"):
            link.remove(vis)
        if link.get("name") not in keep:
            for col in link.findall("collision"):
                link.remove(col)
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        if mass is None or float(mass.get("value", "0")) <= 0.0:
            massless.add(link.get("name"))
            inertia = inertial.find("inertia")
            if inertia is not None and any(float(inertia.get(k, "0")) != 0.0 for k in ("ixx", "iyy", "izz")):
                if mass is None:
                    mass = ET.SubElement(inertial, "mass")
                mass.set("value", repr(_MASSLESS_KG))
            else:
                link.remove(inertial)
    for joint in root.findall("joint"):
        # mimic: SAP turns it into a coupler constraint, which degenerates (NaN) once the
        # Sim locks both fingers; the Sim holds the fingers at the same opening itself
        for tag in joint.findall("safety_controller") + joint.findall("mimic"):
            joint.remove(tag)
        if weld_fingers_at is not None and joint.get("name") in robot.finger_joints:
            origin = joint.find("origin")
            if origin is None:
                origin = ET.SubElement(joint, "origin")
            xyz = np.array([float(x) for x in origin.get("xyz", "0 0 0").split()])
            rpy = [float(x) for x in origin.get("rpy", "0 0 0").split()]
            axis = np.array([float(x) for x in (joint.find("axis").get("xyz") if joint.find("axis") is not None
                                                 else "1 0 0").split()])
            R = RotationMatrix(RollPitchYaw(rpy)).matrix()
            origin.set("xyz", " ".join(repr(float(x)) for x in xyz + R @ axis * weld_fingers_at))
            joint.set("type", "fixed")
            for tag in ("limit", "dynamics", "axis"):
                for el in joint.findall(tag):
                    joint.remove(el)
    return ET.tostring(root, encoding="unicode"), massless


def add_robot(plant: MultibodyPlant, robot: Robot, urdf: str):
    """Parse the robot into ``plant``, weld its root link to the world at its mounting
    (``robot.base_pose()``; the origin on a table) and
    switch joint damping off (the controller owns damping). Returns the model instance."""
    parser = Parser(plant)
    folder = os.path.dirname(os.path.abspath(robot.urdf_path()))
    packages = parser.package_map()
    # pybullet_data's Panda names its meshes package://meshes/... relative to the URDF
    if os.path.isdir(os.path.join(folder, "meshes")) and not packages.Contains("meshes"):
        packages.Add("meshes", os.path.join(folder, "meshes"))
    for name, where in robot.package_dirs().items():
        if not packages.Contains(name):
            packages.Add(name, where)
    instance = parser.AddModelsFromString(urdf, "urdf")[0]
    children = {plant.get_joint(j).child_body().index() for j in plant.GetJointIndices(instance)}
    roots = [b for b in plant.GetBodyIndices(instance) if b not in children]
    base = robot.base_pose()
    X_WB = RigidTransform() if robot.mounting == "table" else RigidTransform(
        RotationMatrix(quat_to_matrix(base[3:])), base[:3])
    plant.WeldFrames(plant.world_frame(), plant.get_body(roots[0]).body_frame(), X_WB)
    for j in plant.GetJointIndices(instance):
        joint = plant.get_joint(j)
        if joint.num_velocities() > 0:
            joint.set_default_damping_vector(np.zeros(joint.num_velocities()))
    return instance
