"""The robot as a MuJoCo model, and the kinematic and dynamic queries of the robot alone on
one compiled model (the true robot, or its model with link masses and inertias perturbed).

Each registered robot loads from its MJCF file in ``models/<robot>.xml``, generated from
the URDF the other engines load (``python -m plugins.backends.mujoco.mjcf``; every number
exact, so it compiles to the same model as the conversion below, bit for bit; a test
checks the files are up to date). A robot without such a file (a third-party robot) has
its URDF converted by MuJoCo's URDF compiler at load time instead.

Conversion (in memory; the URDF stays untouched): visual geometry is dropped, and so is
the collision geometry of links outside ``robot.contact_links`` (as the pybullet and
Drake backends do); mesh paths ``package://...`` are resolved against the URDF's folder
and ``robot.package_dirs()`` (the Panda's collision meshes become their convex hulls,
MuJoCo's mesh collision); fixed joints are kept as bodies (``fusestatic`` off, so every
link frame is a body frame); ``<mimic>`` and ``<safety_controller>`` are dropped and
joint damping and friction are zeroed (the controller owns damping). Links the URDF
declares massless keep their rotational inertia, as on pybullet.

Frames: the robot's root link is welded to the world at the origin, so B is MuJoCo's
world frame. MuJoCo writes quaternions (w, x, y, z); the framework's (x, y, z, w).
"""
from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from framework import registry
from framework.errors import ConfigError
from framework.geometry import quat_mul, quat_to_matrix
from framework.interfaces import Dynamics, Robot
from plugins.backends.common import HeldFingers, as_slice, mass_factor

#: collision bits: a collides with b where (contype_a & conaffinity_b) or (contype_b & conaffinity_a)
ROBOT_BITS = (1, 2)  # robot links: touch scene bodies, never each other
SCENE_BITS = (2, 3)  # scene bodies: touch the robot and each other
NO_ROBOT_BITS = (4, 6)  # scene bodies that ignore the robot: touch only scene bodies
#: the committed MJCF files, one per registered robot (written by ``mjcf``)
MODELS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "models")


def to_xyzw(q_wxyz) -> np.ndarray:
    return np.array((q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0]))


def to_wxyz(q_xyzw) -> list:
    return [float(q_xyzw[3]), float(q_xyzw[0]), float(q_xyzw[1]), float(q_xyzw[2])]


def friction_priority(mu: float) -> int:
    """Geom priority from the Coulomb coefficient: MuJoCo takes the friction of the
    higher-priority geom of a pair, so ranking lower coefficients higher gives a pair the
    smaller of its two coefficients (the tools' 1.0 then yields the other body's)."""
    return int(round(1e6 - 1e4 * float(mu)))


def _resolve(filename: str, folder: str, packages: dict) -> str:
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        pkg, _, sub = rest.partition("/")
        if pkg in packages:
            return os.path.join(packages[pkg], sub)
        return os.path.join(folder, rest)
    return filename if os.path.isabs(filename) else os.path.join(folder, filename)


def robot_urdf(robot: Robot) -> str:
    """The robot's URDF text with the fix-ups of the module docstring."""
    path = robot.urdf_path()
    folder = os.path.dirname(os.path.abspath(path))
    packages = dict(robot.package_dirs()) if hasattr(robot, "package_dirs") else {}
    root = ET.parse(path).getroot()
    keep = set(getattr(robot, "contact_links", ()))
    for link in root.findall("link"):
        for vis in link.findall("visual"):
            link.remove(vis)
        for col in link.findall("collision"):
            if link.get("name") not in keep:
                link.remove(col)
                continue
            for mesh in col.iter("mesh"):
                mesh.set("filename", _resolve(mesh.get("filename"), folder, packages))
    for joint in root.findall("joint"):
        for tag in joint.findall("safety_controller") + joint.findall("mimic") + joint.findall("dynamics"):
            joint.remove(tag)
    for old in root.findall("mujoco"):
        root.remove(old)
    mj = ET.Element("mujoco")
    ET.SubElement(mj, "compiler", fusestatic="false", strippath="false", discardvisual="true",
                  balanceinertia="false", boundmass="0", boundinertia="0")
    root.insert(0, mj)
    return ET.tostring(root, encoding="unicode")


def converted_spec(robot: Robot) -> mujoco.MjSpec:
    """A fresh MjSpec of the robot converted from its URDF (``robot_urdf``): joints without
    damping, friction or armature, collision geoms with the robot's collision bits and
    friction 1. The committed MJCF files are this spec written out (``mjcf``)."""
    spec = mujoco.MjSpec.from_string(robot_urdf(robot))
    spec.compiler.autolimits = True
    for j in spec.joints:
        j.damping = [0.0, 0.0, 0.0]
        j.frictionloss = 0.0
        j.armature = 0.0
    for g in spec.geoms:
        g.contype, g.conaffinity = ROBOT_BITS
        g.friction = [1.0, 0.005, 0.0001]
        g.priority = friction_priority(1.0)
    return spec


def mjcf_path(robot: Robot) -> str | None:
    """The robot's committed MJCF file, ``models/<plugin_name>.xml``, or None where there is
    none: a third-party robot, or a class other than the one registered under that name (a
    subclass may change the URDF or the contact links, so it is converted instead)."""
    path = os.path.join(MODELS_DIR, f"{robot.plugin_name}.xml")
    if not os.path.isfile(path):
        return None
    try:
        registered = registry.get("robot", robot.plugin_name)
    except ConfigError:
        return None
    return path if type(robot) is registered else None


@functools.lru_cache(maxsize=None)
def _read(path: str) -> str:
    with open(path, encoding="utf-8") as f:
        return f.read()


def robot_spec(robot: Robot) -> mujoco.MjSpec:
    """A fresh MjSpec of the robot: from its committed MJCF file (``mjcf_path``; mesh files
    are found in the URDF's folder), or, for a robot that has none, converted from its URDF
    at load time (``converted_spec``). Both give the same compiled model, bit for bit. The
    root body stands at the robot's mounting (``robot.base_pose()``)."""
    path = mjcf_path(robot)
    if path is None:
        spec = converted_spec(robot)
    else:
        spec = mujoco.MjSpec.from_string(_read(path))
        spec.meshdir = os.path.dirname(os.path.abspath(robot.urdf_path()))
    if robot.mounting != "table":  # the root body at the robot's mounting in the world
        root = spec.worldbody.first_body()
        base = robot.base_pose()
        R_WB = quat_to_matrix(base[3:])
        root.pos = (base[:3] + R_WB @ np.asarray(root.pos, float)).tolist()
        root.quat = to_wxyz(quat_mul(base[3:], to_xyzw(np.asarray(root.quat, float))))
    return spec


class RobotQueries(HeldFingers, Dynamics):
    """Kinematic and dynamic queries of the robot alone on one compiled model, contact
    and joint limits off: arm joints in the interface; the fingers sit at ``finger_q``
    (m) with zero velocity. Jacobians at the frame's (body's) origin, linear rows first.
    ``link_names``: the robot's non-root links in body order (the order of ``mass_scale``)."""

    def __init__(self, robot: Robot, rng: np.random.Generator | None = None):
        spec = robot_spec(robot)
        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(
            mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.m = m = spec.compile()
        self.d = mujoco.MjData(m)
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in robot.arm_joints]
        fid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in robot.finger_joints]
        self.arm_q = as_slice([m.jnt_qposadr[j] for j in jid])
        self.arm_v = as_slice([m.jnt_dofadr[j] for j in jid])
        self.finger_qadr = np.array([m.jnt_qposadr[j] for j in fid], dtype=int)
        self._finger_q = np.zeros(len(fid))
        self._frames = dict(robot.frames)
        self._ee = robot.ee_frame
        self._body = {}
        self._jp = np.zeros((3, m.nv))
        self._jr = np.zeros((3, m.nv))
        self._M = np.zeros((m.nv, m.nv))
        self._dof = len(jid)
        self._rne = np.zeros(m.nv)
        # one factor for the mass and the inertia of each non-root link (massless ones keep
        # 1), drawn in link order like the pybullet backend, so every engine gives the same model
        links = range(2, m.nbody)  # 0 is the world, 1 the robot's root link
        self.link_names = [m.body(b).name for b in links]
        self.mass_scale = np.ones(m.nbody - 2)
        if rng is not None:
            err = float(getattr(robot, "model_error", 0.0))
            for i, b in enumerate(links):
                if m.body_mass[b] <= 0:
                    continue
                s = self.mass_scale[i] = mass_factor(rng, err)
                m.body_mass[b] *= s
                m.body_inertia[b] *= s

    def body(self, frame: str | None) -> int:
        frame = frame or self._ee
        b = self._body.get(frame)
        if b is None:
            name = self._frames.get(frame, frame)
            b = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, name)
            if b < 0:
                raise KeyError(f"unknown frame {frame!r}; known: {', '.join(self._frames)} or a link name")
            self._body[frame] = b
        return b

    def _set(self, q, dq=None) -> None:
        d = self.d
        d.qpos[self.arm_q] = q
        d.qpos[self.finger_qadr] = self.finger_q
        d.qvel[:] = 0.0
        if dq is not None:
            d.qvel[self.arm_v] = dq

    def fk(self, q, frame=None) -> np.ndarray:
        b = self.body(frame)
        self._set(q)
        mujoco.mj_kinematics(self.m, self.d)
        return np.concatenate((self.d.xpos[b], to_xyzw(self.d.xquat[b])))

    def _jacobian(self, b: int) -> np.ndarray:
        mujoco.mj_jacBody(self.m, self.d, self._jp, self._jr, b)
        J = np.empty((6, self._dof))
        J[:3], J[3:] = self._jp[:, self.arm_v], self._jr[:, self.arm_v]
        return J

    def jacobian(self, q, frame=None) -> np.ndarray:
        b = self.body(frame)
        self._set(q)
        mujoco.mj_kinematics(self.m, self.d)
        mujoco.mj_comPos(self.m, self.d)
        return self._jacobian(b)

    def mass_matrix(self, q) -> np.ndarray:
        self._set(q)
        mujoco.mj_fwdPosition(self.m, self.d)
        mujoco.mj_fullM(self.m, self.d, self._M)
        return self._M[self.arm_v, self.arm_v].copy() if isinstance(self.arm_v, slice) else \
            self._M[np.ix_(self.arm_v, self.arm_v)]

    def bias_torques(self, q, dq) -> np.ndarray:
        self._set(q, dq)
        mujoco.mj_fwdPosition(self.m, self.d)
        mujoco.mj_fwdVelocity(self.m, self.d)
        return self.d.qfrc_bias[self.arm_v].copy()

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        self._set(q, dq)
        self.d.qacc[:] = 0.0
        self.d.qacc[self.arm_v] = ddq
        mujoco.mj_inverse(self.m, self.d)
        return self.d.qfrc_inverse[self.arm_v].copy()
