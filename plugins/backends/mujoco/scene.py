"""The MuJoCo Sim's scene API: rigid bodies of primitive shapes or of a convex hull, the
grasp, contact queries, hinged bodies and mechanisms. Each is a body of the world's
MjSpec (see ``sim``); adding one after the world was compiled recompiles it with the
state kept. A mixin of ``MuJoCoSim``; body handles are indices into its ``_bodies``.

The grasp makes the held body a child body of the robot link, without a joint: it
moves with the link exactly (no constraint offset), and ``release`` gives it back its
free joint where it is. Friction: a pair of surfaces gets the smaller of its two
Coulomb coefficients (``model.friction_priority``). Contacts are MuJoCo's soft
constraints (the backend's ``solref``/``solimp``); a body's ``contact_stiffness`` (N/m)
and ``contact_damping`` (N s/m) make each of its contact points that spring and damper,
through explicit contact pairs whose MuJoCo parameters ``compliance`` converts from the
pair's mass (measured: the template press sinks 0.59 mm into a 5000 N/m pad on MuJoCo
and on pybullet, four contact points each; 1.8 mm on Drake's one-point contact). The
contacts of movable scene bodies (free, hinged, mechanism links) are explicit pairs too,
each at least the backend's ``min_contact_stiffness`` stiff (a shorter time constant, and
the world's physics step shortened with it, for light parts such as a lock's wafers). A
held body's contacts with rigid static bodies are of ``min_contact_stiffness`` N/m per
point, critically damped for the pair's mass estimate (its link's): with MuJoCo's standard
contact, whose response scales with the arm's effective mass, a screw held in a threaded
hole was squeezed with single-contact forces of 1.5e3-1.4e4 N (now <= ~105 N; pybullet's
grasp: <= 74 N). They stay MuJoCo's own contacts, found by its broad- and mid-phase: the
held geom carries the direct solref/solimp (``compliance.direct_solref``), the friction
and condim of those contacts and a priority above every other geom's, so MuJoCo's
``mj_contactParam`` takes all of them from it (for equal priorities it would mix solimp
by ``solmix`` and take friction's maximum and solref's element-wise minimum); a static
partner whose smaller friction differs from the one the held geom carries (the most
shared) keeps an explicit pair, as do its contacts with movable and compliant bodies. All
is rebuilt at every grasp and release. As explicit pairs (before), which skip MuJoCo's
broad- and mid-phase, a peg trial's 25 held pairs cost mj_collision 14.7-18.5 us against
9.3-12.0 us now (steps 1500-4500 of the Franka's peg trial, seed 1) and the trial about
15 % more CPU (medians 0.215 / 0.226 s against 0.183 / 0.195 s on seeds 1 / 0; MuJoCo's
standard held contacts: 0.188 / 0.195 s). The peg's success inserts 8.49 / 8.34 mm deep on
seeds 0 / 1 either way (with MuJoCo's standard held contacts 8.41 / 8.17; pybullet 8.39 /
8.25).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import mujoco
import numpy as np

from framework.errors import ConfigError, UnsupportedError
from framework.interfaces import Mechanism
from framework.scene import IDENTITY_POSE, Box, Capsule, ConvexHull, Cylinder, MechLink, check_mech_links
from plugins.backends.common import single_shape_offset
from plugins.backends.mujoco import compliance
from plugins.backends.mujoco.model import NO_ROBOT_BITS, SCENE_BITS, friction_priority, to_wxyz, to_xyzw


@dataclass
class SceneBody:
    """A scene body: what it is made of and where it hangs in the spec."""

    name: str
    shapes: tuple
    pose: tuple  # body frame in B (in the parent link's frame when ``parent`` is set)
    mass: float
    friction: float
    stiffness: float | None = None
    damping: float | None = None
    inertia: float | None = None  # isotropic rotational inertia about the origin (None: from the shapes)
    parent: str | None = None  # robot link body holding it (the grasp)
    ignore_robot: bool = False
    hinge: tuple | None = None  # (com, inertia_diag, lower, upper, Coulomb torque)
    bodies: list = field(default_factory=list)  # MuJoCo body ids once compiled
    hinge_adr: tuple | None = None  # (qpos, dof) address of the hinge once compiled


def _compose(a, b) -> tuple:
    """Pose a * pose b (7,), quaternions (x, y, z, w)."""
    qa, qb, q = np.array(to_wxyz(a[3:])), np.array(to_wxyz(b[3:])), np.zeros(4)
    mujoco.mju_mulQuat(q, qa, qb)
    p = np.zeros(3)
    mujoco.mju_rotVecQuat(p, np.asarray(b[:3], float), qa)
    return tuple(np.asarray(a[:3], float) + p) + tuple(to_xyzw(q))


def _inverse(a) -> tuple:
    q, qi, p = np.array(to_wxyz(a[3:])), np.zeros(4), np.zeros(3)
    mujoco.mju_negQuat(qi, q)
    mujoco.mju_rotVecQuat(p, -np.asarray(a[:3], float), qi)
    return tuple(p) + tuple(to_xyzw(qi))


def _volume(s) -> float:
    if isinstance(s, Box):
        return 8.0 * float(np.prod(s.half_extents))
    if isinstance(s, Cylinder):
        return np.pi * s.radius ** 2 * s.length
    if isinstance(s, Capsule):
        return np.pi * s.radius ** 2 * (s.length + 4.0 / 3.0 * s.radius)
    v = np.asarray(s.vertices, float)
    return float(np.prod(v.max(0) - v.min(0)))


class SceneBodies:
    """The scene methods of framework.interfaces.Sim on MuJoCo (see the module docstring)."""

    _held_geoms: dict = {}  # held geom name -> the friction of its own contacts with static geoms (_sync_pairs)

    # -- spec building ---------------------------------------------------------------------
    def _add_geoms(self, body, sb_name: str, shapes, mass: float, friction: float, bits, stiffness=None,
                   damping=None) -> None:
        vols = [_volume(s) for s in shapes]
        total = sum(vols) or 1.0
        for k, (s, vol) in enumerate(zip(shapes, vols)):
            g = body.add_geom(name=f"{sb_name}_g{k}")
            if isinstance(s, Box):
                g.type, g.size = mujoco.mjtGeom.mjGEOM_BOX, list(s.half_extents)
            elif isinstance(s, (Cylinder, Capsule)):
                g.type = mujoco.mjtGeom.mjGEOM_CYLINDER if isinstance(s, Cylinder) else mujoco.mjtGeom.mjGEOM_CAPSULE
                g.size = [s.radius, s.length / 2, 0.0]
            elif isinstance(s, ConvexHull):
                name = f"{sb_name}_mesh{k}"
                if self._spec.mesh(name) is None:  # a re-added body (grasp, release) keeps its mesh
                    self._spec.add_mesh(name=name).uservert = np.asarray(s.vertices, float).ravel().tolist()
                g.type, g.meshname = mujoco.mjtGeom.mjGEOM_MESH, name
            else:
                raise TypeError(f"unknown shape {s!r}; allowed: Box, Cylinder, Capsule, ConvexHull")
            g.pos, g.quat = list(s.pose[:3]), to_wxyz(s.pose[3:])
            g.mass = max(mass, 1e-6) * vol / total
            g.contype, g.conaffinity = bits
            g.friction = [float(friction), 0.005, 0.0001]
            g.priority = friction_priority(friction)
            g.solref, g.solimp = list(self._solref), list(self._solimp)  # compliant: set per pair

    def _stiff_joint(self, j) -> None:
        """Joint limits and Coulomb friction (``frictionloss``) of scene joints as stiff as
        MuJoCo allows: time constant two physics steps, impedance near 1, so a limit is
        overshot and a held joint creeps as little as the soft constraints permit."""
        ref, imp = [2.0 * self._spec.option.timestep, 1.0], [0.99, 0.999, 0.001, 0.5, 2.0]
        j.solref_limit, j.solimp_limit = ref, imp
        j.solref_friction, j.solimp_friction = ref, imp

    def _spec_body(self, sb: SceneBody) -> None:
        """Add the record's body to the spec under its parent (world or robot link)."""
        parent = self._spec.worldbody if sb.parent is None else self._spec.body(sb.parent)
        b = parent.add_body(name=sb.name, pos=list(sb.pose[:3]), quat=to_wxyz(sb.pose[3:]))
        if sb.hinge is not None:
            com, inertia, lo, hi, fric = sb.hinge
            j = b.add_joint(name=f"{sb.name}_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
            j.range, j.limited, j.frictionloss = [lo, hi], True, fric
            self._stiff_joint(j)
            b.explicitinertial, b.mass, b.ipos, b.inertia = True, sb.mass, list(com), list(inertia)
        elif sb.parent is None and sb.mass > 0:
            b.add_freejoint(name=f"{sb.name}_free")
        if sb.inertia is not None:
            b.explicitinertial, b.mass, b.ipos, b.inertia = True, sb.mass, [0, 0, 0], [sb.inertia] * 3
        bits = NO_ROBOT_BITS if sb.ignore_robot or sb.parent is not None else SCENE_BITS
        self._add_geoms(b, sb.name, sb.shapes, sb.mass, sb.friction, bits, sb.stiffness, sb.damping)
        self._dirty = True

    def _add(self, sb: SceneBody) -> int:
        self._bodies.append(sb)
        self._spec_body(sb)
        return len(self._bodies) - 1

    def _movable_masses(self) -> dict:
        """Mass (kg) of every movable scene body by name: free and hinged bodies, mechanism links."""
        out = {sb.name: sb.mass for sb in self._bodies if sb.parent is None and (sb.mass > 0 or sb.hinge)}
        for mech in self._mechs:
            out.update(mech.masses())
        return out

    def _sync_pairs(self) -> None:
        """Before a compile: one explicit contact pair for each geom of a compliant body
        (``contact_stiffness``) or of a light movable body (``compliance.light_mass_bound``)
        and each geom it can touch, with the smaller friction; their solref/solimp follow
        in ``_after_build`` (see ``compliance``). A held body's contacts with static bodies
        stay MuJoCo's own (``_held_classes``) except where its geom cannot carry them."""
        spec = self._spec
        for p in list(spec.pairs):  # by name: deleting a body may already have taken its pairs
            if p.name.startswith("cpair"):
                spec.delete(p)
        self._pairs, self._pair_kc, self._held_geoms = [], [], {}
        soft = {sb.name: (sb.stiffness, sb.damping or 0.0) for sb in self._bodies if sb.stiffness is not None}
        bound = compliance.light_mass_bound(self.backend.min_contact_stiffness, *self._solref, self._solimp)
        light = {n for n, mass in self._movable_masses().items() if mass < bound}
        held = {sb.name for sb in self._bodies if sb.parent is not None}  # part of a robot link (the grasp)
        if not soft and not light and not held:
            return
        geoms = list(spec.geoms)
        for i, g in enumerate(geoms):
            if not g.name:
                g.name = f"geom{i}_{g.parent.name}"
        welds, excludes = compliance.weld_parents(spec), compliance.excluded(spec)
        special = soft.keys() | light | held
        owner = [g.parent.name for g in geoms]
        picked = [i for i, n in enumerate(owner) if n in special]  # the pairs need one of these
        candidates = []
        for i, g in enumerate(geoms):
            # every later geom for a special one, else the later special ones (same order)
            later = range(i + 1, len(geoms)) if owner[i] in special else [j for j in picked if j > i]
            for j in later:
                if compliance.can_collide(g, geoms[j], welds, excludes):
                    candidates.append((i, j))
        self._held_geoms = self._held_classes(geoms, owner, candidates, held, soft, welds)
        for i, j in candidates:
            g, h = geoms[i], geoms[j]
            kg, kh = soft.get(owner[i]), soft.get(owner[j])
            is_light = owner[i] in light or owner[j] in light
            is_held = owner[i] in held or owner[j] in held
            if kg is None and kh is None and not is_light and not is_held:
                continue
            mu = compliance.contact_friction(g, h)
            a, b = (i, j) if owner[i] in held else (j, i)
            if self._held_geoms.get(geoms[a].name) == mu and owner[b] not in soft and self._static(owner[b], welds):
                continue  # held on rigid static: MuJoCo's own contact with the held geom's parameters
            k = compliance.series(kg and kg[0], kh and kh[0])
            c = compliance.series(kg and kg[1], kh and kh[1])
            if k is None and is_held and not is_light:  # held on static bodies: min_contact_stiffness, critically damped
                k, c = self.backend.min_contact_stiffness, None
            p = spec.add_pair(name=f"cpair{len(self._pairs)}", geomname1=g.name, geomname2=h.name)
            p.friction, p.condim = [mu, mu, 0.005, 0.0001, 0.0001], 3 if mu > 0 else 1  # 1: frictionless
            self._pairs.append(p)
            self._pair_kc.append((k, c, mu))

    @staticmethod
    def _static(body: str, welds: dict) -> bool:
        """Whether the body is welded to the world (``compliance.weld_parents``)."""
        return not welds.get(body, ("", ""))[0]

    @staticmethod
    def _held_classes(geoms, owner, candidates, held: set, soft: dict, welds: dict) -> dict:
        """For each geom of a held body that can touch rigid static geoms: the friction its
        contacts with them get through MuJoCo's own collision (name -> Coulomb coefficient).
        The held geom is given the highest priority after the compile, so such a contact
        takes all its parameters from the held geom (MuJoCo's ``mj_contactParam``), one
        friction for all: the smaller of the two coefficients that the most of its static
        partners share; the other partners keep explicit pairs."""
        static = {}  # held geom index -> [smaller coefficient with each rigid static partner]
        for i, j in candidates:
            for a, b in ((i, j), (j, i)):
                if owner[a] in held and owner[b] not in held | soft.keys() and SceneBodies._static(owner[b], welds):
                    static.setdefault(a, []).append(compliance.contact_friction(geoms[a], geoms[b]))
        out = {}
        for a, mus in static.items():
            out[geoms[a].name] = max(sorted(set(mus)), key=mus.count)  # the most shared (ties: the smallest)
        return out

    def _set_pair_params(self) -> None:
        """After a compile: each explicit pair's solref/solimp from the model's A0: a
        compliant pair's spring and damper; a light body's pair the time constant of
        ``min_contact_stiffness`` where that is shorter than the default, the physics step
        shortened to at most half the shortest (the control period kept a multiple)."""
        m = self.m
        ids = [m.pair(f"cpair{j}").id for j in range(len(self._pair_kc))]  # the model's order may differ
        a0 = [float(m.body_invweight0[m.geom_bodyid[m.pair_geom1[i]], 0] + m.body_invweight0[m.geom_bodyid[m.pair_geom2[i]], 0])
              for i in ids]
        cone, imp = m.opt.cone, float(m.opt.impratio)
        tcs = {j: min(self._solref[0], compliance.light_timeconst(
            self.backend.min_contact_stiffness, a0[j], mu, cone=cone, solimp=self._solimp, dampratio=self._solref[1],
            condim=int(m.pair_dim[ids[j]]), impratio=imp)) for j, (k, _, mu) in enumerate(self._pair_kc) if k is None}
        self.substeps = self._base_substeps
        if tcs and min(tcs.values()) < 2.0 * self.timestep / self.substeps:
            self.substeps = math.ceil(self.timestep / (0.5 * min(tcs.values())) - 1e-9)
        m.opt.timestep = self._spec.option.timestep = self.timestep / self.substeps
        for j, (k, c, mu) in enumerate(self._pair_kc):
            i = ids[j]
            if k is None:
                m.pair_solref[i], m.pair_solimp[i] = [max(tcs[j], 2.0 * m.opt.timestep), self._solref[1]], self._solimp
            else:
                c = 2.0 * math.sqrt(k / a0[j]) if c is None else c  # critical for the pair's mass 1 / A0
                m.pair_solref[i], m.pair_solimp[i] = compliance.direct_solref(
                    k, c, a0[j], mu, cone=cone, condim=int(m.pair_dim[i]), impratio=imp, timestep=float(m.opt.timestep))

    def _set_held_params(self) -> None:
        """After a compile (and the physics step): each held geom of ``_held_geoms`` the
        contact of ``min_contact_stiffness`` N/m per point, critically damped for its
        body's mass estimate 1 / A0 (the static partner adds nothing to A0), as the
        explicit pairs get it, in its own solref/solimp/friction/condim, and a priority
        above every other geom's, so its dynamic contacts take them (``_held_classes``)."""
        m, k = self.m, self.backend.min_contact_stiffness
        top = int(m.geom_priority.max()) + 1
        for name, mu in self._held_geoms.items():
            g = m.geom(name).id
            a0, condim = float(m.body_invweight0[m.geom_bodyid[g], 0]), 3 if mu > 0 else 1
            m.geom_solref[g], m.geom_solimp[g] = compliance.direct_solref(
                k, 2.0 * math.sqrt(k / a0), a0, mu, cone=m.opt.cone, condim=condim, impratio=float(m.opt.impratio),
                timestep=float(m.opt.timestep))
            m.geom_friction[g, 0], m.geom_condim[g], m.geom_priority[g] = mu, condim, top

    def _after_build(self) -> None:
        m = self.m
        self._set_pair_params()
        self._set_held_params()
        for sb in self._bodies:
            sb.bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, sb.name)]
            if sb.hinge is not None:
                j = m.joint(f"{sb.name}_hinge").id
                sb.hinge_adr = (int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j]))
        for mech in self._mechs:
            mech._index()

    def _record(self, body) -> SceneBody:
        if not isinstance(body, (int, np.integer)) or not 0 <= body < len(self._bodies):
            raise ConfigError(f"mujoco: {body!r} is not a scene body handle of this Sim")
        return self._bodies[body]

    # -- bodies ----------------------------------------------------------------------------
    def add_body(self, shapes: Sequence[Box | Cylinder], pose=IDENTITY_POSE, *, mass: float = 0.0,
                 friction: float = 0.5, contact_stiffness: float | None = None,
                 contact_damping: float | None = None, restitution: float = 0.0,
                 rgba=(0.6, 0.6, 0.65, 1.0)) -> int:
        """A single shape's pose moves the body frame onto it (as on pybullet). MuJoCo's
        soft contacts have no restitution coefficient: only 0 is accepted. ``rgba`` is
        unused (nothing renders)."""
        if restitution != 0:
            raise UnsupportedError(f"mujoco: restitution={restitution!r} is not modelled; allowed: 0")
        if any(not isinstance(s, (Box, Cylinder)) for s in shapes):
            raise TypeError(f"unknown shape in {shapes!r}; allowed: Box, Cylinder")
        shapes, offset = single_shape_offset(shapes)
        pose = tuple(float(x) for x in pose)
        if offset is not None:
            pose = _compose(pose, offset)
        return self._add(SceneBody(f"body{len(self._bodies)}", shapes, pose, float(mass), float(friction),
                                   contact_stiffness, contact_damping))

    def add_rigid_body(self, hull: ConvexHull, shapes=(), *, mass: float, inertia: float, friction: float) -> int:
        """One body: the hull (a MuJoCo mesh, collided as its convex hull) and the shapes."""
        return self._add(SceneBody(f"body{len(self._bodies)}", (hull,) + tuple(shapes), IDENTITY_POSE,
                                   float(mass), float(friction), inertia=float(inertia)))

    def add_hinged_body(self, shapes: Sequence[Box | Cylinder], hinge_pose, *, mass: float, com, inertia_diag,
                        friction: float = 0.5, hinge_friction: float = 0.0, lower: float = 0.0,
                        upper: float = 3.0, rgba=(0.75, 0.75, 0.7, 1.0)) -> int:
        """A hinge joint with its limits; the Coulomb friction ``hinge_friction`` (N m) is
        MuJoCo's joint ``frictionloss`` (a soft constraint). ``rgba`` is unused."""
        if not (mass > 0 and hinge_friction >= 0):
            raise ConfigError(f"mujoco: add_hinged_body needs mass > 0 kg and hinge_friction >= 0 N m, "
                              f"got {mass!r}, {hinge_friction!r}")
        hinge = (tuple(map(float, com)), tuple(map(float, inertia_diag)), float(lower), float(upper),
                 float(hinge_friction))
        return self._add(SceneBody(f"body{len(self._bodies)}", tuple(shapes), tuple(map(float, hinge_pose)),
                                   float(mass), float(friction), hinge=hinge))

    def _hinge_adr(self, body) -> tuple[int, int]:
        sb = self._record(body)
        if sb.hinge is None:
            raise ConfigError(f"mujoco: body {body} is not on a hinge (add it with add_hinged_body)")
        if self._dirty:
            self._ensure_built()
        return sb.hinge_adr

    def hinge_state(self, body) -> tuple[float, float]:
        qa, va = self._hinge_adr(body)
        return float(self.d.qpos[qa]), float(self.d.qvel[va])

    def set_hinge_state(self, body, angle: float, rate: float = 0.0) -> None:
        qa, va = self._hinge_adr(body)
        self.d.qpos[qa], self.d.qvel[va] = angle, rate
        mujoco.mj_forward(self.m, self.d)

    def apply_hinge_torque(self, body, torque: float) -> None:
        self._scene_tau[self._hinge_adr(body)[1]] = float(torque)

    def add_mechanism(self, base_pose, links: Sequence[MechLink]) -> "MuJoCoMechanism":
        """Bodies on hinge/slide joints with limits; ``hold`` is the joint's frictionloss."""
        mech = MuJoCoMechanism(self, len(self._mechs), tuple(map(float, base_pose)), tuple(links))
        self._mechs.append(mech)
        self._dirty = True
        return mech

    # -- the grasp -------------------------------------------------------------------------
    def attach_to_ee(self, body, pose_E_body=None, frame: str | None = None) -> int:
        """The body becomes a jointless child of the robot link (see the module
        docstring); it no longer collides with the robot. Returns the body's handle."""
        sb = self._record(body)
        frame = frame or self.robot.ee_frame
        link = self.robot.frames.get(frame, frame)
        self._true.body(frame)  # KeyError for an unknown frame
        X_BF = self.pose(frame) if self.m is not None else self._true.fk(self._q, frame)
        if pose_E_body is None:
            pose_E_body = _compose(_inverse(X_BF), self.body_pose(body))
        self._spec.delete(self._spec.body(sb.name))
        sb.parent, sb.pose = link, tuple(map(float, pose_E_body))
        self._spec_body(sb)
        return body

    def release(self, grasp) -> None:
        """The body gets a free joint back where it is now, moving as it moved with the
        link (the world is recompiled with the state kept; costs ~3 ms)."""
        sb = self._record(grasp)
        if sb.parent is None:
            raise ConfigError(f"mujoco: body {grasp} is not held (attach_to_ee gives the handle)")
        pose = tuple(self.body_pose(grasp))
        vel = np.zeros(6)  # (angular, linear) at the body's origin, world axes
        mujoco.mj_objectVelocity(self.m, self.d, mujoco.mjtObj.mjOBJ_BODY, sb.bodies[0], vel, 0)
        self._spec.delete(self._spec.body(sb.name))
        sb.parent, sb.pose, sb.ignore_robot = None, pose, True
        self._spec_body(sb)
        self._ensure_built()
        # a free joint's velocity: linear in world axes, angular in the body's axes
        v = self.m.jnt_dofadr[self.m.body_jntadr[sb.bodies[0]]]
        self.d.qvel[v:v + 3] = vel[3:]
        self.d.qvel[v + 3:v + 6] = self.d.xmat[sb.bodies[0]].reshape(3, 3).T @ vel[:3]
        mujoco.mj_forward(self.m, self.d)

    def ignore_robot_collisions(self, body) -> None:
        sb = self._record(body)
        sb.ignore_robot = True
        self._dirty = self._dirty or bool(self._pairs or self._held_geoms)  # the compliant pairs follow the bits
        for g in self._spec.body(sb.name).geoms:
            g.contype, g.conaffinity = NO_ROBOT_BITS
        if self.m is not None and not self._dirty:
            for b in sb.bodies:
                sel = self.m.geom_bodyid == b
                self.m.geom_contype[sel], self.m.geom_conaffinity[sel] = NO_ROBOT_BITS

    def body_pose(self, body) -> np.ndarray:
        sb = self._record(body)
        if self.m is None and sb.parent is None:
            return np.array(sb.pose)
        self._ensure_built()
        b = sb.bodies[0]
        return np.concatenate((self.d.xpos[b], to_xyzw(self.d.xquat[b])))

    def set_friction(self, body, friction: float) -> None:
        sb = self._record(body)
        sb.friction = float(friction)
        self._dirty = self._dirty or bool(self._pairs or self._held_geoms)  # and their friction
        for g in self._spec.body(sb.name).geoms:
            g.friction = [float(friction), 0.005, 0.0001]
            g.priority = friction_priority(friction)
        if self.m is not None and not self._dirty:
            for b in sb.bodies:
                sel = self.m.geom_bodyid == b
                self.m.geom_friction[sel, 0] = friction
                self.m.geom_priority[sel] = friction_priority(friction)

    # -- contact queries -------------------------------------------------------------------
    def _bodies_of(self, x) -> set:
        if x is None:
            return None
        return set(self._record(x).bodies)

    def _contacts(self, a: set, b: set | None) -> np.ndarray:
        """Indices (ascending) of the last step's contacts between body-id sets a and b
        (any: None), by a lookup of each contact's two bodies in boolean masks."""
        if self._dirty:
            self._ensure_built()
        d, m = self.d, self.m
        n = d.ncon
        if n == 0:
            return np.zeros(0, dtype=int)
        g = d.contact.geom[:n]
        b1, b2 = m.geom_bodyid[g[:, 0]], m.geom_bodyid[g[:, 1]]
        in_a = np.zeros(m.nbody, bool)
        in_a[list(a)] = True
        if b is None:
            sel = in_a[b1] | in_a[b2]
        else:
            in_b = np.zeros(m.nbody, bool)
            in_b[list(b)] = True
            sel = (in_a[b1] & in_b[b2]) | (in_a[b2] & in_b[b1])
        return np.flatnonzero(sel)

    def _normal_force(self, i: int) -> float:
        f = np.zeros(6)
        mujoco.mj_contactForce(self.m, self.d, i, f)
        return float(f[0])

    def in_contact(self, a, b=None) -> bool:
        """After the last step: a contact of the two at distance <= 0."""
        idx = self._contacts(self._bodies_of(a), self._bodies_of(b))
        return bool(len(idx)) and bool(np.any(self.d.contact.dist[idx] <= 0.0))

    def contact_force(self, a, b=None) -> float:
        """In the last step."""
        return float(sum(self._normal_force(i) for i in self._contacts(self._bodies_of(a), self._bodies_of(b))))

    def contacts_on(self, frame: str):
        self._ensure_built()
        link = self._robot_body(frame)
        idx = self._contacts({link}, None)
        if not len(idx):
            return np.zeros((0, 3)), np.zeros(0)
        R = self.d.xmat[link].reshape(3, 3)
        P = (self.d.contact.pos[idx] - self.d.xpos[link]) @ R
        return P, np.array([self._normal_force(i) for i in idx])


class MuJoCoMechanism(Mechanism):
    """A mechanism of the MuJoCo Sim: a static base body and one body per link on a
    hinge or slide joint; links never collide with each other (contact excludes)."""

    def __init__(self, sim, k: int, base_pose, links: Sequence[MechLink]):
        check_mech_links(links)
        self._sim = sim
        self._names = [f"mech{k}_link{i}" for i in range(len(links))]
        self._masses = [float(lk.mass) for lk in links]
        spec = sim._spec
        base = spec.worldbody.add_body(name=f"mech{k}_base", pos=list(base_pose[:3]), quat=to_wxyz(base_pose[3:]))
        bodies = []
        for i, lk in enumerate(links):
            parent = base if lk.parent < 0 else bodies[lk.parent]
            b = parent.add_body(name=self._names[i], pos=list(lk.origin[:3]), quat=to_wxyz(lk.origin[3:]))
            kind = mujoco.mjtJoint.mjJNT_HINGE if lk.joint == "revolute" else mujoco.mjtJoint.mjJNT_SLIDE
            j = b.add_joint(name=f"{self._names[i]}_joint", type=kind, axis=list(lk.axis))
            if lk.limits is not None:
                j.range, j.limited = list(lk.limits), True
            sim._stiff_joint(j)
            if lk.inertia is not None:
                b.explicitinertial, b.mass, b.ipos, b.inertia = True, lk.mass, [0, 0, 0], list(lk.inertia)
            sim._add_geoms(b, self._names[i], lk.shapes, lk.mass, lk.friction, SCENE_BITS)
            bodies.append(b)
        names = [f"mech{k}_base"] + self._names
        for x in range(len(names)):
            for y in range(x + 1, len(names)):
                spec.add_exclude(bodyname1=names[x], bodyname2=names[y])

    def masses(self) -> dict:
        """Mass (kg) of each link body by name."""
        return dict(zip(self._names, self._masses))

    def _index(self) -> None:
        m = self._sim.m
        self._ids = [m.body(n).id for n in self._names]
        jids = [m.joint(f"{n}_joint").id for n in self._names]
        self._qa = np.array([m.jnt_qposadr[j] for j in jids])
        self._va = np.array([m.jnt_dofadr[j] for j in jids])

    def reset(self, positions) -> None:
        s = self._sim
        s._ensure_built()
        s.d.qpos[self._qa] = positions
        s.d.qvel[self._va] = 0.0
        mujoco.mj_forward(s.m, s.d)

    def states(self) -> tuple[np.ndarray, np.ndarray]:
        s = self._sim
        s._ensure_built()
        return s.d.qpos[self._qa].copy(), s.d.qvel[self._va].copy()

    def apply(self, forces) -> None:
        s = self._sim
        s._ensure_built()
        for a, f in zip(self._va, forces):
            s._scene_tau[int(a)] = float(f)

    def hold(self, i: int, max_effort: float) -> None:
        """MuJoCo's joint frictionloss of ``max_effort``: a soft constraint, so a held
        joint creeps under efforts near the limit (measured in check_mechanisms)."""
        s = self._sim
        s._ensure_built()
        s.m.dof_frictionloss[self._va[i]] = float(max_effort)
        s._spec.joint(f"{self._names[i]}_joint").frictionloss = float(max_effort)

    def link_pose(self, i: int) -> np.ndarray:
        s = self._sim
        s._ensure_built()
        b = self._ids[i]
        return np.concatenate((s.d.xpos[b], to_xyzw(s.d.xquat[b])))

    def in_contact(self, other, link: int | None = None) -> bool:
        s = self._sim
        ids = set(self._ids) if link is None else {self._ids[link]}
        idx = s._contacts(ids, s._bodies_of(other))
        return bool(len(idx)) and bool(np.any(s.d.contact.dist[idx] <= 0.0))
