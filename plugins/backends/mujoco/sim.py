"""The MuJoCo Sim: the robot and its scene in one MjSpec, compiled into the simulated
MjModel at the first query that needs it (``state``, ``step``, ``control_inputs``,
``pose``, contact queries) and recompiled, the state kept, when a body, weld or joint
is added or released afterwards; plus two robot-only models for the queries: the *true*
robot and its *model* (link masses and inertias perturbed by the robot's
``model_error``, drawn exactly as the pybullet and Drake backends draw them).

Frames: the robot's root link is welded to the world at the origin, so the base frame B
is MuJoCo's world frame. Arm torques enter as generalized forces (``qfrc_applied``) held
over every physics sub-step of a control cycle; the fingers are force-limited position
actuators. The robot's state, stepping and sensing are here; the scene API comes from
``scene.SceneBodies``.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from framework.errors import ConfigError, UnsupportedError
from framework.interfaces import Robot, Sim
from plugins.backends.common import DelegatedDynamics, DynamicsModel, as_slice, model_error_rng
from plugins.backends.mujoco.model import RobotQueries, robot_spec, to_xyzw
from plugins.backends.mujoco.scene import SceneBodies

_INTEGRATORS = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT, "rk4": mujoco.mjtIntegrator.mjINT_RK4}
_SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG, "pgs": mujoco.mjtSolver.mjSOL_PGS}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
#: finger position servo: stiffness N/m and damping N s/m (its force is limited to the grasp force)
_FINGER_KP, _FINGER_KV = 2.0e3, 40.0


class MuJoCoSim(SceneBodies, DelegatedDynamics, Sim):
    """One MuJoCo world with the robot (true dynamics) plus its perturbed model.

    Dynamics queries on the Sim give the *true* robot's dynamics (robot alone, without
    scene bodies, as on pybullet and Drake); ``sim.model`` gives the modelled ones.
    ``ft_wrench``, ``contact_force``, ``in_contact`` and ``contacts_on`` report MuJoCo's
    last physics step (its sensors and contacts are computed at the start of a step,
    from the state before the step's integration). ``raise_solver_iterations`` sets
    MuJoCo's solver iteration limit (it stops earlier once converged).
    """

    unsupported = {"add_screw": "the MuJoCo backend has no screw joint (MuJoCo has none; not modelled yet)",
                   "screw_state": "the MuJoCo backend has no screw joint",
                   "set_screw_state": "the MuJoCo backend has no screw joint"}

    def __init__(self, backend, robot: Robot, *, seed: int = 0):
        self.robot = robot
        self.backend = backend
        self.timestep = 1.0 / float(robot.control_rate)
        h = backend.timestep or 1.0 / backend.physics_rate
        self.substeps = self._base_substeps = max(1, math.ceil(self.timestep / h - 1e-9))  # scene may shorten
        if backend.timestep and abs(self.timestep / backend.timestep - self.substeps) > 1e-6:
            raise ConfigError(f"mujoco: timestep={backend.timestep!r} must divide the control period "
                              f"{self.timestep!r} s of robot {robot.plugin_name!r}")
        self.time = 0.0
        self._true = RobotQueries(robot)
        self._dyn = self._true  # the Dynamics queries of the Sim: the true robot
        self._kin = RobotQueries(robot, model_error_rng(seed))
        self.model = DynamicsModel(self._kin, self._kin.mass_scale, robot)
        self._spec = self._world_spec(backend, robot)
        self.m = self.d = None
        self._dirty = True
        self._bodies = []  # scene.SceneBody records
        self._mechs = []
        self._pairs, self._pair_kc = [], []  # compliant contact pairs (scene._sync_pairs)
        self._q = np.asarray(robot.home, float).copy()
        self._dq = np.zeros(robot.dof)
        self._finger_half = 0.0
        self._finger_force = float(robot.grasp_force)
        self._scene_tau = {}  # dof address -> generalized force of the next cycle
        self._xfrc = False  # external forces set for the next cycle
        self._ci = None  # control_inputs' buffers, made at its first call
        self.set_gripper(robot.finger_max * 2)

    def _world_spec(self, backend, robot) -> mujoco.MjSpec:
        spec = robot_spec(robot)
        o = spec.option
        o.timestep = self.timestep / self.substeps
        o.integrator = _INTEGRATORS[backend.integrator]
        o.solver = _SOLVERS[backend.solver]
        o.cone = _CONES[backend.cone]
        o.iterations = int(backend.iterations)
        o.tolerance = float(backend.tolerance)
        o.noslip_iterations = int(backend.noslip_iterations)
        o.impratio = float(backend.impratio)
        o.gravity = [0.0, 0.0, -9.81]
        if not backend.native_ccd:
            o.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_NATIVECCD)
        self._solref = (float(backend.contact_timeconst), float(backend.contact_dampratio))
        d0, d1 = float(backend.contact_impedance[0]), float(backend.contact_impedance[1])
        self._solimp = (d0, d1, 0.001, 0.5, 2.0)
        for g in spec.geoms:
            g.solref, g.solimp = list(self._solref), list(self._solimp)
        for name in robot.finger_joints:
            a = spec.add_actuator(name=f"servo_{name}", target=name)
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
            a.gainprm[0] = _FINGER_KP
            a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            a.biasprm[:3] = [0.0, -_FINGER_KP, -_FINGER_KV]
            a.forcelimited = True
            a.forcerange = [-robot.grasp_force, robot.grasp_force]
        ft = getattr(robot, "ft_joint", None)
        if ft:
            child = self._ft_child(robot.urdf_path(), ft)
            spec.body(child).add_site(name="ft_site")
            spec.add_sensor(name="ft_force", type=mujoco.mjtSensor.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE,
                            objname="ft_site")
            spec.add_sensor(name="ft_torque", type=mujoco.mjtSensor.mjSENS_TORQUE, objtype=mujoco.mjtObj.mjOBJ_SITE,
                            objname="ft_site")
        return spec

    @staticmethod
    def _ft_child(urdf_path: str, joint: str) -> str:
        """The child link of a URDF joint (a fixed joint is no MuJoCo joint, its child a body)."""
        import xml.etree.ElementTree as ET

        for j in ET.parse(urdf_path).getroot().findall("joint"):
            if j.get("name") == joint:
                return j.find("child").get("link")
        raise ConfigError(f"mujoco: ft_joint {joint!r} is not a joint of the robot's URDF")

    # -- the compiled world ----------------------------------------------------------------
    def _ensure_built(self) -> None:
        if not self._dirty:
            return
        first = self.m is None
        self._sync_pairs()  # compliant contacts as explicit pairs (scene)
        if first:
            self.m = self._spec.compile()
            self.d = mujoco.MjData(self.m)
        else:
            self.m, self.d = self._spec.recompile(self.m, self.d)
        self._dirty = False
        self._ci = None  # control_inputs' views of the old MjData
        self._index()
        if first:
            self._apply_arm_state()
        self._apply_fingers(jump=first)
        self._after_build()
        mujoco.mj_forward(self.m, self.d)

    def _index(self) -> None:
        m = self.m
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.robot.arm_joints]
        self._arm_q = as_slice([m.jnt_qposadr[j] for j in jid])
        self._arm_v = as_slice([m.jnt_dofadr[j] for j in jid])
        fj = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.robot.finger_joints]
        self._finger_qa = np.array([m.jnt_qposadr[j] for j in fj], dtype=int)
        self._finger_va = np.array([m.jnt_dofadr[j] for j in fj], dtype=int)
        self._ee_body = self._robot_body(None)
        # the arm's applied forces as a view (``step``), where the arm's dofs are consecutive
        self._arm_qfrc = self.d.qfrc_applied[self._arm_v] if isinstance(self._arm_v, slice) else None
        self._robot_bodies = set()
        root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, self._true.m.body(1).name)
        for b in range(m.nbody):
            x = b
            while x > 0 and x != root:
                x = m.body_parentid[x]
            if x == root:
                self._robot_bodies.add(b)
        self._ft_adr = None
        if getattr(self.robot, "ft_joint", None):
            sf = m.sensor("ft_force").id
            st = m.sensor("ft_torque").id
            self._ft_adr = af, at, site = (m.sensor_adr[sf], m.sensor_adr[st], m.site("ft_site").id)
            # views for ft_wrench: the site's rotation matrix and the two sensors' readings
            self._ft_views = (self.d.site_xmat[site].reshape(3, 3), self.d.sensordata[af:af + 3],
                              self.d.sensordata[at:at + 3])

    def _robot_body(self, frame: str | None) -> int:
        frame = frame or self.robot.ee_frame
        self._true.body(frame)  # raises KeyError naming the known frames
        return mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, self.robot.frames.get(frame, frame))

    def _apply_arm_state(self) -> None:
        self.d.qpos[self._arm_q] = self._q
        self.d.qvel[self._arm_v] = self._dq

    def _apply_fingers(self, jump: bool = False) -> None:
        if not len(self.robot.finger_joints) or self.m is None:
            return
        self.d.ctrl[: len(self._finger_qa)] = self._finger_half
        f = self._finger_force
        self.m.actuator_forcerange[: len(self._finger_qa)] = (-f, f)
        if jump:
            self.d.qpos[self._finger_qa] = self._finger_half
            self.d.qvel[self._finger_va] = 0.0

    # -- robot state and stepping --------------------------------------------------------
    def reset(self, q, dq=None) -> None:
        self._q = np.asarray(q, float).copy()
        self._dq = np.zeros(len(self._q)) if dq is None else np.asarray(dq, float).copy()
        if self.m is not None:
            self._ensure_built()
            self._apply_arm_state()
            mujoco.mj_forward(self.m, self.d)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        self._ensure_built()
        return self.d.qpos[self._arm_q].copy(), self.d.qvel[self._arm_v].copy()

    def step(self, tau) -> None:
        if self._dirty:
            self._ensure_built()
        m, d = self.m, self.d
        # the arm's applied forces through a view made once per build (``_index``): an
        # MjData attribute and a slice assignment cost ~1.4 µs a cycle, the copy 0.2 µs
        if self._arm_qfrc is not None:
            np.copyto(self._arm_qfrc, tau)
        else:
            d.qfrc_applied[self._arm_v] = tau
        if self._scene_tau:
            for i, t in self._scene_tau.items():
                d.qfrc_applied[i] = t
        mujoco.mj_step(m, d, self.substeps)
        # mj_step leaves the link poses of the state before its integration: bring them to
        # the new state (poses then agree with ``state``; contacts and sensors stay the step's)
        mujoco.mj_kinematics(m, d)
        if self._scene_tau:  # scene torques act for one control cycle
            for i in self._scene_tau:
                d.qfrc_applied[i] = 0.0
            self._scene_tau.clear()
        if self._xfrc:  # and so do external forces
            d.xfrc_applied[:] = 0.0
            self._xfrc = False
        self.time += self.timestep

    def apply_external_force(self, force, point=None, frame: str | None = None) -> None:
        """A force on the link's body at the point fixed in B when called, held over every
        physics sub-step of the next control cycle (MuJoCo's ``xfrc_applied`` acts at the
        body's centre of mass: the moment of the offset is added)."""
        self._ensure_built()
        b = self._robot_body(frame)
        f = np.asarray(force, float)
        at = self.pose(frame)[:3] if point is None else np.asarray(point, float)
        self.d.xfrc_applied[b, :3] += f
        self.d.xfrc_applied[b, 3:] += np.cross(at - self.d.xipos[b], f)
        self._xfrc = True

    def raise_solver_iterations(self, n: int) -> int:
        it = max(int(n), int(self._spec.option.iterations))
        self._spec.option.iterations = it
        if self.m is not None:
            self.m.opt.iterations = it
        return it

    def arm_joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """From the robot-only model: the Sim stays unbuilt; unlimited joints +-inf."""
        m = self._true.m
        lo, hi = [], []
        for n in self.robot.arm_joints:
            j = m.joint(n)
            if m.jnt_limited[j.id]:
                lo.append(m.jnt_range[j.id, 0]); hi.append(m.jnt_range[j.id, 1])
            else:
                lo.append(-np.inf); hi.append(np.inf)
        return np.array(lo), np.array(hi)

    # -- sensing -------------------------------------------------------------------------
    def control_inputs(self):
        """(q, dq, pose of E, model J at E, model bias), new arrays each call: the state
        and E's pose of ``control_state`` copied (the quaternion with w >= 0), J and the
        bias from the model's compiled chain model (``framework.control.chain``)."""
        q, dq, chain, (xpos, xquat) = self.control_state()
        q, dq = q.copy(), dq.copy()
        pose, J, b = chain.control_queries(q, dq)
        s = -1.0 if xquat[0] < 0 else 1.0
        pose[:3], pose[3:6], pose[6] = xpos, s * xquat[1:], s * xquat[0]
        return q, dq, pose, J, b

    def control_state(self):
        """(q, dq, chain, (position, quaternion w-first) of E): views of the world's arm
        qpos/qvel and of E's xpos/xquat, made once per build (``_control_views``;
        MuJoCo updates them in place each step; ``step`` brings the poses to the new
        state), and the model's chain model."""
        if self._dirty:
            self._ensure_built()
        c = self._ci
        if c is None:
            c = self._ci = self._control_views()
        return c

    def _control_views(self) -> tuple:
        """For ``control_state``, made after each build."""
        d = self.d
        if not all(isinstance(v, slice) for v in (self._arm_q, self._arm_v)):
            raise ConfigError("mujoco: the robot's arm joints must have consecutive qpos/qvel addresses")
        b = self._ee_body
        return d.qpos[self._arm_q], d.qvel[self._arm_v], self.model.chain, (d.xpos[b], d.xquat[b])

    def ft_wrench(self) -> np.ndarray:
        """MuJoCo's force and torque sensors at a site on the ``ft_joint``'s child link
        origin: the force the parent exerts on the child's subtree, rotated into B."""
        if self._dirty:
            self._ensure_built()
        if self._ft_adr is None:
            raise UnsupportedError(f"robot {self.robot.plugin_name!r} has no force/torque sensor joint (ft_joint)")
        R, f, t = self._ft_views
        out = np.empty(6)
        np.matmul(R, f, out=out[:3])
        np.matmul(R, t, out=out[3:])
        return out

    def pose(self, frame: str | None = None) -> np.ndarray:
        self._ensure_built()
        b = self._robot_body(frame)
        return np.concatenate((self.d.xpos[b], to_xyzw(self.d.xquat[b])))

    def set_gripper(self, width: float, force: float | None = None) -> None:
        """Force-limited position servos; before the first step the fingers jump to the
        opening."""
        self._finger_half = float(np.clip(width / 2, 0.0, self.robot.finger_max))
        self._finger_force = float(self.robot.grasp_force if force is None else force)
        for dyn in (self._true, self._kin):
            dyn.finger_q = np.full(len(self.robot.finger_joints), self._finger_half)
        self._ci = None  # control_inputs sets the model's fingers anew
        if self.m is not None:
            self._apply_fingers(jump=self.time == 0.0)

    def close(self) -> None:
        self.m = self.d = None
