"""Door opening of the door haptics paper (Jain & Kemp): a robot pulls a hinged door open
by its handle with a hook, slowly, under compliant control, touching the door only at
the handle.

Skill
    The hook hangs behind the handle bar with ``start_clearance`` to spare while the
    robot stands still (settling and the unloaded sensor calibration, not recorded).
    Recording starts (t = 0) with ``pull``: a Cartesian set-point for the hook's contact
    point moves along the arc the robot believes in, at ``speed``: the arc about the
    hinge implied by the handle position and the *perceived* radius (true radius plus a
    Gaussian error of ``perceived_radius_std``), the hook yawing with it. The arm is
    compliant, so the true arc absorbs the mismatch (the hook slides along the bar).
    ``controller``:
        impedance          the believed arc stays fixed: tau = J_P^T (K e - D v) + b(q, dq)
                           + null-space term, at the hook's contact point P.
        equilibrium_point  the virtual set-point (equilibrium point) moves along an arc
                           re-estimated at 10 Hz from the hook's own path (MAP circle fit
                           with the perceived radius as prior, as the paper's robots did),
                           the same compliant law holding the arm to it.
    The hook's height error is also integrated (gain ``height_gain``, settling during
    ``settle_time``): a soft arm sags or rises by its model's gravity error over its
    stiffness (a PR2: 1-4 cm), which would put the hook onto the bar, from where it
    climbs off when pulled.
    The commanded force is limited to ``max_force`` (the set-point may run ahead, the
    spring stops stretching). The pull ends when the door angle the robot estimates from
    its hook path reaches ``open_angle``, when the commanded force has stayed at
    ``max_force`` with the hook slower than a fifth of ``speed`` for ``stall_time`` (the
    robot gives up: the door does not follow), or
    after 1.3 times the planned time, plus 1 s (meta ``pull_end``: open, stall,
    timeout); ``hold`` keeps the set-point for ``hold_time``.

Outcomes
    success    the door opens to ``open_angle``.
    locked     the door is locked: the bolt lets it turn ``lock_play`` only; the force
               rises while the set-point moves on (to ``max_force``). onset: first
               contact of the hook with the handle (the pull starts loading the door).
    collision  a rigid post stands in the door's swing at an angle drawn uniformly in
               ``collision_angle_range``: the door stops there while the force rises.
               onset: first contact of the door with the post; meta ``angle_at_onset``.
    unachieved the requested outcome did not happen, so the trial is not labelled with
               it: a success whose door turned less than 0.9 ``open_angle`` (a pull that
               stalled or timed out: the arm's torque limits, a hook off the handle), a
               locked door whose hook path reached ``open_angle`` (the hook lost the
               handle), a collision without door-post contact. meta ``requested`` keeps the
               outcome asked for, ``unachieved`` says why (framework.trial.UNACHIEVED).

Signals (the robot's control rate, t from the start of ``pull``; B = robot base)
    q, dq, and the robot's own (tau, tau_ext for a Franka; ft_E for a PR2).
    pose_B_E (7): the hook's contact point P on the inner face of the hook tip, at the
        height of the handle bar's axis (m, B), with the end effector's orientation.
    wrench_B (6): the wrench the environment exerts on the hook, force (N) first, B axes:
        a PR2's wrist F/T sensor (moment about its hook TCP), a Franka's joint-torque
        estimate (moment about P). The operator's tangential force is
        -wrench_B[:3] . (z x (P - hinge)) / |...| with the hinge of meta ``hinge``,
        positive when pulling the door open. The door angle is not a signal the robot
        has: meta gives only its summary, and ``perceived_hinge`` the axis the robot
        believes in before it moves (point, direction; the door opens turning positively).

Physics model (pybullet or Drake: each Sim's add_hinged_body)
    The door is a rigid panel on a revolute joint about a vertical axis (joint limits:
    closed at 0, ``lock_play`` when locked). The handle is a horizontal bar parallel to
    the panel on two standoffs, its axis in the plane of the hinge axis so that its
    radius is exactly the mechanism's radius. Resisting torque of the mechanism, N m,
    applied to the joint every step (theta rad, omega rad/s):
        seal      tau_s exp(-theta / theta_s): magnetic gasket that peels off within a
                  few degrees;
        pressure  dp A (w / 2) exp(-theta / theta_p) 0.8^(operation - 1): the low
                  pressure of the cooled interior (dp Pa on the door area A, at the
                  centroid's lever w / 2), gone as air flows in through the opening gap;
                  the air has less time to cool between openings in quick succession;
        latch     dU/dtheta of a spring detent U = U0 exp(-((theta - theta_c)/sigma)^2):
                  a roller climbing a cam; peak tau_l at theta_l = theta_c - sigma/sqrt2,
                  then the catch pushes the door open;
        closer    tau_0 + k theta: a closer linkage's preloaded spring;
        damping   c omega.
    Hinge Coulomb friction is implicit stick-slip without chatter: on pybullet the
    joint's velocity motor held at 0 rad/s with the friction torque as its limit, on
    Drake a damper saturating at the friction torque (SAP's PD actuator). Contact hook-handle and
    door-post is the engine's. The hook of a robot without its own (capability "hook")
    is a 12 mm square aluminium L held in the gripper; a PR2 uses its instrumented hook.

Source
    Jain & Kemp, "The complex structure of simple devices: a survey of trajectories and
    forces that open doors and drawers", BioRob 2010; Jain & Kemp, "Pulling open doors
    and drawers: coordinating an omni-directional base and a compliant arm with
    equilibrium point control", ICRA 2010. The paper reports that refrigerators need
    the largest forces (a high initial peak from the seal), kitchen cabinets peak near
    4 degrees, spring-loaded doors stay high and the force depends on the mechanism, not
    on who opens it. Every number of ``MECHANISMS`` is an estimate (see there).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from framework.control import CartesianImpedance, Skill, Target, rollout, skill_meta, solve_ik, trial_signals
from framework.errors import ConfigError, UnsupportedError
from framework.geometry import matrix_to_quat, quat_about_z, quat_mul, quat_to_matrix, rot_error, rot_z
from framework.interfaces import Backend, Robot, Task
from framework.params import in_range, integer_at_least, non_negative, one_of, optional, positive
from framework.scene import Box, Cylinder
from framework.trial import UNACHIEVED, Trial
from plugins.tasks.motion import optional_point

_DEG = math.pi / 180.0


# ---------------------------------------------------------------------------------------
# Mechanisms
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Mechanism:
    """One door. Lengths m, mass kg, torques N m, angles rad, pressure Pa."""
    name: str
    cls: str
    radius: float  # handle axis from the hinge axis
    width: float  # panel width (free edge from the hinge)
    height: float  # panel height
    mass: float  # panel with its contents (shelves, glass)
    hinge_friction: float = 0.0  # Coulomb
    damping: float = 0.0  # N m s/rad
    seal_torque: float = 0.0
    seal_decay: float = 2.0 * _DEG
    pressure: float = 0.0  # inner low pressure
    pressure_decay: float = 3.0 * _DEG
    latch_torque: float = 0.0  # peak of the detent
    latch_angle: float = 4.0 * _DEG  # where it peaks
    latch_width: float = 3.0 * _DEG  # sigma of the detent's potential
    spring_preload: float = 0.0
    spring_rate: float = 0.0  # N m/rad

    def torque(self, theta: float, omega: float, operation: int = 1) -> float:
        """Resisting torque (N m, > 0 closes) at angle ``theta`` and rate ``omega``,
        without the hinge's Coulomb friction."""
        tau = self.spring_preload + self.spring_rate * theta + self.damping * omega
        if self.seal_torque:
            tau += self.seal_torque * math.exp(-theta / self.seal_decay)
        if self.pressure:
            lever = self.width / 2
            tau += (self.pressure * self.width * self.height * lever * 0.8 ** (operation - 1)
                    * math.exp(-theta / self.pressure_decay))
        if self.latch_torque:
            s = self.latch_width
            centre = self.latch_angle + s / math.sqrt(2)
            u0 = self.latch_torque * s * math.exp(0.5) / math.sqrt(2)
            d = (theta - centre) / s
            tau += -2.0 * u0 * d / s * math.exp(-d * d)
        return tau


def _m(name, cls, **kw):
    return Mechanism(name=name, cls=cls, **kw)


#: Instances per class. All figures are estimates chosen to match the paper's qualitative
#: description and household experience; none is measured:
#: - refrigerator (fresh-food door): handle 5-6 cm from the free edge; 6-10 kg with door
#:   shelves; gasket peel-off torque 9-18 N m (18-30 N at the handle; household opening
#:   forces of 20-50 N are commonly quoted); inner low pressure 15-25 Pa left after the
#:   leaks have equalised most of the cooling's vacuum; hinge friction 0.4-0.8 N m.
#: - freezer: smaller door, colder interior, so a larger residual vacuum (40-60 Pa),
#:   equalising more slowly (4 deg).
#: - kitchen_cabinet: 1.2-2 kg panel, roller/ball catch whose detent peaks at 3.5-4.5 deg
#:   with 5-10 N at the handle, nearly free hinges (0.06-0.1 N m).
#: - office_cabinet: 4-5 kg steel door, magnetic catch (peels within 1 deg, 5-8 N) and
#:   stiff pin hinges (0.8-1.3 N m, 2-4 N).
#: - spring_door: 20-25 kg door with an overhead closer; closing moments 12-20 N m span
#:   EN 1154 sizes 2-4 (quoted from memory), rising 6-10 N m/rad with the angle; hydraulic
#:   damping 3-5 N m s/rad.
#: - microwave: 1.4-1.8 kg door, two spring hooks as latch: 8-13 N at the handle peaking
#:   at 1.5-2 deg (narrow), a weak hinge spring (0.15-0.3 N m).
MECHANISMS: dict[str, Mechanism] = {m.name: m for m in (
    _m("refrigerator_1", "refrigerator", radius=0.55, width=0.60, height=1.00, mass=7.0, hinge_friction=0.5,
       damping=0.3, seal_torque=12.0, seal_decay=2.0 * _DEG, pressure=20.0, pressure_decay=3.0 * _DEG),
    _m("refrigerator_2", "refrigerator", radius=0.60, width=0.66, height=1.15, mass=10.0, hinge_friction=0.8,
       damping=0.4, seal_torque=17.0, seal_decay=2.5 * _DEG, pressure=25.0, pressure_decay=3.0 * _DEG),
    _m("refrigerator_3", "refrigerator", radius=0.48, width=0.54, height=0.90, mass=6.0, hinge_friction=0.4,
       damping=0.25, seal_torque=9.0, seal_decay=1.5 * _DEG, pressure=15.0, pressure_decay=2.5 * _DEG),
    _m("freezer_1", "freezer", radius=0.50, width=0.56, height=0.60, mass=5.0, hinge_friction=0.4,
       damping=0.2, seal_torque=10.0, seal_decay=2.0 * _DEG, pressure=50.0, pressure_decay=4.0 * _DEG),
    _m("freezer_2", "freezer", radius=0.55, width=0.60, height=0.70, mass=6.0, hinge_friction=0.5,
       damping=0.25, seal_torque=12.0, seal_decay=2.0 * _DEG, pressure=60.0, pressure_decay=4.0 * _DEG),
    _m("freezer_3", "freezer", radius=0.45, width=0.50, height=0.50, mass=4.0, hinge_friction=0.3,
       damping=0.2, seal_torque=8.0, seal_decay=1.5 * _DEG, pressure=40.0, pressure_decay=3.5 * _DEG),
    _m("kitchen_cabinet_1", "kitchen_cabinet", radius=0.36, width=0.40, height=0.60, mass=1.5,
       hinge_friction=0.08, damping=0.02, latch_torque=2.5, latch_angle=4.0 * _DEG, latch_width=3.0 * _DEG),
    _m("kitchen_cabinet_2", "kitchen_cabinet", radius=0.42, width=0.46, height=0.70, mass=2.0,
       hinge_friction=0.1, damping=0.03, latch_torque=4.2, latch_angle=3.5 * _DEG, latch_width=2.5 * _DEG),
    _m("kitchen_cabinet_3", "kitchen_cabinet", radius=0.31, width=0.35, height=0.50, mass=1.2,
       hinge_friction=0.06, damping=0.02, latch_torque=1.6, latch_angle=4.5 * _DEG, latch_width=3.0 * _DEG),
    _m("office_cabinet_1", "office_cabinet", radius=0.40, width=0.45, height=0.90, mass=4.5, hinge_friction=1.0,
       damping=0.2, seal_torque=2.4, seal_decay=1.0 * _DEG),
    _m("office_cabinet_2", "office_cabinet", radius=0.36, width=0.41, height=1.00, mass=5.0, hinge_friction=1.3,
       damping=0.2, seal_torque=1.8, seal_decay=1.0 * _DEG),
    _m("office_cabinet_3", "office_cabinet", radius=0.44, width=0.49, height=0.80, mass=4.0, hinge_friction=0.8,
       damping=0.2, seal_torque=3.0, seal_decay=1.0 * _DEG),
    _m("spring_door_1", "spring_door", radius=0.60, width=0.66, height=2.0, mass=20.0, hinge_friction=1.0,
       damping=4.0, spring_preload=14.0, spring_rate=8.0),
    _m("spring_door_2", "spring_door", radius=0.64, width=0.70, height=2.0, mass=25.0, hinge_friction=1.2,
       damping=5.0, spring_preload=18.0, spring_rate=6.0),
    _m("spring_door_3", "spring_door", radius=0.56, width=0.62, height=2.0, mass=18.0, hinge_friction=0.8,
       damping=3.0, spring_preload=12.0, spring_rate=10.0),
    _m("microwave_1", "microwave", radius=0.38, width=0.42, height=0.30, mass=1.6, hinge_friction=0.05,
       damping=0.02, latch_torque=3.8, latch_angle=1.5 * _DEG, latch_width=1.2 * _DEG, spring_preload=0.2),
    _m("microwave_2", "microwave", radius=0.34, width=0.38, height=0.28, mass=1.4, hinge_friction=0.05,
       damping=0.02, latch_torque=2.7, latch_angle=2.0 * _DEG, latch_width=1.5 * _DEG, spring_preload=0.15),
    _m("microwave_3", "microwave", radius=0.40, width=0.44, height=0.32, mass=1.8, hinge_friction=0.06,
       damping=0.02, latch_torque=5.2, latch_angle=1.5 * _DEG, latch_width=1.0 * _DEG, spring_preload=0.3),
)}
CLASSES: tuple[str, ...] = tuple(dict.fromkeys(m.cls for m in MECHANISMS.values()))

# -- geometry (estimates: a 16 mm bar pull, 20 cm long, 3.5 cm clear of the panel) -------
_BAR_RADIUS = 0.008
_BAR_LENGTH = 0.20
_BAR_GAP = 0.035  # bar's back to the panel face
_PANEL_THICKNESS = 0.02  # collision slab only; mass and inertia come from the Mechanism
_BAR_BELOW_SHANK = 0.004  # clearance between the hook's shank and the bar's top
_POST_RADIUS = 0.03  # the collision obstacle: a rigid post (a chair leg, a box corner)
#: attached hook (robots without their own): 12 mm square aluminium bar, shank 0.16 m from
#: the grasp to the tip's inner face, tip 0.05 m, 0.12 kg (estimate)
_HOOK = {"section": 0.012, "shank": 0.16, "tip": 0.05, "mass": 0.12, "grip": 0.02}


class _HookFrames(NamedTuple):
    """Where the hook sits: ``own`` (the robot's own hook, else one held in the gripper),
    its section ``a``, ``tip`` and ``shank`` lengths (m), the pull direction ``t0`` (B), the
    ee orientation at the start ``R_BE0`` (and as ``q_BE0``), the hook frame H in E
    (``p_EH``, ``R_EH``) and the contact point ``p_EP`` in E (m)."""
    own: bool
    a: float
    tip: float
    shank: float
    t0: np.ndarray
    R_BE0: np.ndarray
    q_BE0: np.ndarray
    p_EH: np.ndarray
    R_EH: np.ndarray
    p_EP: np.ndarray


def _radial(th: float) -> np.ndarray:
    """Unit vector from the hinge axis to the handle at door angle ``th`` (rad), B."""
    return np.array([-math.sin(th), math.cos(th), 0.0])


#: the start posture's IK (framework.control.solve_ik): by continuation along the pull's
#: first stretch, within the joint limits, its null space weakly pulled towards home
_IK = {"iters": 80, "tol": 1e-7, "damping": 1e-6, "null_gain": 0.05, "via": (0.25, 0.5, 0.75)}


def _fit_circle(xy: np.ndarray, c0: np.ndarray, r0: float, r_prior: float, sigma_r: float,
                sigma_pos: float = 0.005) -> tuple[np.ndarray, float]:
    """MAP circle (centre, radius) of 2-D points with a Gaussian prior on the radius, by a
    few Gauss-Newton steps from (c0, r0)."""
    z = np.array([c0[0], c0[1], r0])
    w = sigma_pos / sigma_r
    for _ in range(8):
        d = xy - z[:2]
        dist = np.sqrt((d * d).sum(axis=1)) + 1e-12
        res = np.concatenate((dist - z[2], [w * (z[2] - r_prior)]))
        Jr = np.zeros((len(xy) + 1, 3))
        Jr[:-1, :2] = -d / dist[:, None]
        Jr[:-1, 2] = -1.0
        Jr[-1, 2] = w
        step = np.linalg.lstsq(Jr, -res, rcond=None)[0]
        z = z + step
        if np.abs(step).max() < 1e-7:
            break
    return z[:2], float(z[2])


class _DoorSkill(Skill):
    """Pull, then hold: the hook point's set-point moves along the believed arc, in polar
    form about the believed centre (angle psi, radius rho), at the task's ``speed``; with
    the equilibrium-point controller the arc is re-estimated at 10 Hz from the hook's
    own path. Every cycle the mechanism's torque acts on the hinge. The pull ends when
    the door angle the robot estimates reaches ``open_angle``, on a stall or a timeout;
    ``hold_time`` of hold follows. ``watch`` = (locked: watch hook-handle contact, the
    attached hook body or None, the post or None) for the onset.

    Per cycle the skill works on Python floats (the set-point, the believed centre and
    the hook's yaw) and writes them into its one Target's arrays, the same operations in
    the same order as numpy's (the trials stay bit-identical): the set-point reacts to
    the hook's path every cycle, so there is nothing to precompute but its constants."""

    def __init__(self, task: "DoorTask", ctl, sim, mech, door, P0, c_b, r_perceived, q_BE0, watch):
        self.task, self.ctl, self.sim, self.mech, self.door, self.q_BE0 = task, ctl, sim, mech, door, q_BE0
        self.watch_contact, self.hook_body, self.post = watch
        dt = sim.timestep
        self.t_pull_max = 1.3 * (task.open_angle * r_perceived / task.speed) + 1.0
        self.P0, self.r_perceived = P0, r_perceived
        self.centre, self.r_est = c_b[:2].copy(), r_perceived
        self._cx, self._cy = float(self.centre[0]), float(self.centre[1])  # the centre as floats
        self.psi0 = math.atan2(P0[1] - self.centre[1], P0[0] - self.centre[0])
        self.psi, self.rho = self.psi0, float(np.linalg.norm((P0 - c_b)[:2]))
        self.z_sp = float(P0[2])
        self.ep = task.controller == "equilibrium_point"
        self.path: list = []
        self.sigma_r = max(task.perceived_radius_std, 0.005)
        self.refit_every = int(round(0.1 / dt))  # the EP loop's 10 Hz
        self.n_stall = int(round(task.stall_time / dt))
        self.n_hold = int(round(task.hold_time / dt))
        self.n_saturated = 0  # cycles in a row at the force limit during the pull
        self.t_stop = self.n_end = self.onset = self.angle_at_onset = self.state = None
        self.pull_end = "timeout"
        self.angles = []  # door angle (rad) of every recorded cycle
        # per-cycle constants: the set-point's step along the arc (m), the radius's largest
        # step (m), the start orientation's components, the mechanism's operation
        self._step, self._rho_step = task.speed * dt, 0.02 * dt
        self._bx, self._by, self._bz, self._bw = (float(x) for x in q_BE0)
        self._op, self._open = task.operation, task.open_angle
        # one Target whose arrays are written in place: the start set-point until t = 0
        sp = (self._cx + self.rho * math.cos(self.psi), self._cy + self.rho * math.sin(self.psi), self.z_sp)
        self._target = Target(np.array(sp), np.array(q_BE0, float))

    @property
    def phases(self):
        t_stop = len(self.angles) * self.sim.timestep if self.t_stop is None else self.t_stop
        return [["pull", 0.0], ["hold", float(t_stop)]]

    def _stop(self, k, t, why):
        self.t_stop, self.pull_end = t, why
        self.n_end = k + self.n_hold + 1

    def _refit(self, P):
        """Re-estimate the arc from the hook's path; keep the set-point where it is, in
        the new polar frame."""
        path = self.path
        pts = np.asarray(path[:: max(1, len(path) // 100)])
        c_new, r_new = _fit_circle(pts, self.centre, self.r_est, self.r_perceived, self.sigma_r)
        if 0.5 * self.r_perceived < r_new < 2.0 * self.r_perceived:
            sp = self.centre + self.rho * np.array([math.cos(self.psi), math.sin(self.psi)])
            self.centre, self.r_est = c_new, r_new
            self._cx, self._cy = float(c_new[0]), float(c_new[1])
            self.psi = math.atan2(sp[1] - self.centre[1], sp[0] - self.centre[0])
            self.rho = float(np.linalg.norm(sp - self.centre))
            self.psi0 = math.atan2(self.P0[1] - self.centre[1], self.P0[0] - self.centre[0])

    def _advance(self, k, t, P, x, y) -> float:
        """One cycle of the pull for the hook point P (pose, B; x, y its position as
        floats): the arc's refit, the stop test, the set-point's step. Returns the door
        angle the robot estimates from the hook (rad)."""
        if self.ep and k % 10 == 0:
            self.path.append(P[:2].copy())
        if self.ep and k % self.refit_every == 0 and len(self.path) > 5 and \
                np.linalg.norm(self.path[-1] - self.path[0]) > 0.04:
            self._refit(P)
        est = math.atan2(y - self._cy, x - self._cx) - self.psi0
        if est >= self._open or t >= self.t_pull_max:
            self._stop(k, t, "open" if est >= self._open else "timeout")
        else:
            rho = self.rho
            self.psi += self._step / rho
            self.rho = rho + min(max(self.r_est - rho, -self._rho_step), self._rho_step)
        return est

    def command(self, k, t, state):
        if self.n_end is not None and k >= self.n_end:
            return None
        sim, door = self.sim, self.door
        th, om = sim.hinge_state(door)
        sim.apply_hinge_torque(door, -self.mech.torque(th, om, self._op))
        self.state = state
        if t < 0:  # the standstill: the start set-point
            return self._target
        self.angles.append(th)
        P = state.pose
        x, y = float(P[0]), float(P[1])
        target = self._target
        if self.t_stop is None:
            # the hook yaws with the door as its own path shows it (not with the set-point:
            # against a stuck door that would twist the hook against the handle)
            phi = self._advance(k, t, P, x, y)
            sp, rho, psi = target.position, self.rho, self.psi
            sp[0] = self._cx + rho * math.cos(psi)
            sp[1] = self._cy + rho * math.sin(psi)
        else:
            phi = math.atan2(y - self._cy, x - self._cx) - self.psi0
        # orientation: quat_about_z(phi) * q_BE0 (framework.geometry.quat_mul's terms
        # without its products by the zero x, y of the rotation about z)
        s, c = math.sin(phi / 2), math.cos(phi / 2)
        bx, by, bz, bw = self._bx, self._by, self._bz, self._bw
        o = target.orientation
        o[0] = c * bx - s * by
        o[1] = c * by + s * bx
        o[2] = c * bz + s * bw
        o[3] = c * bw - s * bz
        return target

    def observe(self, k, t):
        if t < 0:
            return
        sim, door, dt = self.sim, self.door, self.sim.timestep
        if self.t_stop is None:
            # stalled: at the force limit with the hook no longer following (a door that
            # still creeps open at the limit, e.g. against an arm's torque limits, goes on)
            slow = False
            if self.ctl.saturated:  # the hook's speed only matters at the limit
                v = self.state.J[:3] @ self.state.dq
                slow = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < (0.2 * self.task.speed) ** 2
            self.n_saturated = self.n_saturated + 1 if slow else 0
            if self.n_saturated >= self.n_stall:
                self._stop(k, t, "stall")
        if self.onset is None:
            hook_body, post = self.hook_body, self.post
            if self.watch_contact and sim.in_contact(hook_body if hook_body is not None else door,
                                                     door if hook_body is not None else None):
                self.onset = t + dt
            if post is not None and sim.in_contact(door, post):
                self.onset = t + dt
                self.angle_at_onset = sim.hinge_state(door)[0]


class DoorTask(Task):
    __doc__ = __doc__

    plugin_name: ClassVar[str] = "door"
    outcomes: ClassVar[tuple[str, ...]] = ("success", "locked", "collision")
    #: 1: a trial whose requested outcome did not happen is labelled unachieved (was incomplete);
    #: 2: meta carries model_mass_scale like every task's (the shared controller's meta)
    #: 3: the compiled controller and pybullet's F/T and tactile reads (rounding), Drake's
    #: F/T reading of the step just taken; 4: pybullet's grasp solver settings (held hook)
    version: ClassVar[int] = 4
    #: every mechanism instance, by name (the door_paper analysis opens each)
    mechanisms: ClassVar[tuple[str, ...]] = tuple(MECHANISMS)
    robots: ClassVar[tuple[str, ...]] = ()  # any arm: the hook is a tool attached to its ee
    needs: ClassVar[tuple[str, ...]] = ()
    backends: ClassVar[tuple[str, ...]] = ("pybullet", "drake", "mujoco")
    signals: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "wrench_B")

    param_rules = {
        "mechanism": lambda v: None if v in MECHANISMS or v in CLASSES else
        "an instance (" + ", ".join(MECHANISMS) + ") or a class (" + ", ".join(CLASSES) + ")",
        "operation": integer_at_least(1),
        "open_angle": in_range(2 * _DEG, 90 * _DEG),
        "speed": positive,
        "perceived_radius_std": non_negative,
        "controller": one_of("equilibrium_point", "impedance"),
        "stiffness": optional(positive),
        "rot_stiffness": optional(positive),
        "max_force": positive,
        "collision_angle_range": lambda v: None if (
            isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)
            and 0 < v[0] <= v[1]) else "two angles (rad) 0 < low <= high",
        "door_position": optional_point("derived from the robot's work point"),
        "start_clearance": positive,
        "lock_play": non_negative,
        "settle_time": non_negative,
        "hold_time": non_negative,
        "stall_time": positive,
        "height_gain": non_negative,
    }

    def __init__(self, mechanism: str = "refrigerator_1", operation: int = 1, open_angle: float = 0.6981,
                 speed: float = 0.05, perceived_radius_std: float = 0.02, controller: str = "equilibrium_point",
                 stiffness: float | None = None, rot_stiffness: float | None = None, max_force: float = 45.0,
                 collision_angle_range: tuple = (0.14, 0.44), door_position: tuple | None = None,
                 start_clearance: float = 0.003, lock_play: float = 0.0035, settle_time: float = 0.5,
                 hold_time: float = 0.5, stall_time: float = 1.0, height_gain: float = 6.0):
        self._store_params(locals())

    def _validate_extra(self) -> None:
        if self.collision_angle_range[1] > self.open_angle - 3 * _DEG:
            raise ConfigError(f"door: collision_angle_range={list(self.collision_angle_range)!r} must end at least "
                              f"3 deg below open_angle={self.open_angle!r} rad (the door must meet the post first)")
        if self.start_clearance > _BAR_GAP / 3:
            raise ConfigError(f"door: start_clearance={self.start_clearance!r} m is invalid; allowed: up to "
                              f"{_BAR_GAP / 3:.4f} m (the hook tip must stay in the gap behind the bar)")

    # -- public helpers ----------------------------------------------------------------
    def draw_mechanism(self, rng: np.random.Generator) -> Mechanism:
        """The instance ``mechanism`` names, or one drawn uniformly from its class."""
        if self.mechanism in MECHANISMS:
            return MECHANISMS[self.mechanism]
        names = [n for n, m in MECHANISMS.items() if m.cls == self.mechanism]
        return MECHANISMS[names[int(rng.integers(len(names)))]]

    # -- run ----------------------------------------------------------------------------
    def run(self, robot: Robot, backend: Backend, outcome: str, seed: int) -> Trial:
        self.check_run(robot, backend, outcome)
        rng = np.random.default_rng(seed)
        mech = self.draw_mechanism(rng)
        std = self.perceived_radius_std
        err = float(np.clip(rng.normal(0.0, std), -2.5 * std, 2.5 * std)) if std > 0 else 0.0
        r_perceived = max(0.5 * mech.radius, mech.radius + err)
        post_angle = float(rng.uniform(*self.collision_angle_range))
        noise_seed = int(rng.integers(2**31))
        with backend.create(robot, seed=seed) as sim:
            return self._run(sim, robot, backend.plugin_name, outcome, seed, mech, r_perceived, post_angle,
                             noise_seed)

    def _hook(self, robot: Robot):
        """(own, section, tip length, shank length): a robot with capability "hook" has
        its own, whose ee is the inner face of the tip on the shank axis, the shank along
        z_E and the tip along x_E (the PR2's), with its dimensions in ``robot.hook_dims``
        (m: ``hook_section``, ``hook_tip``, ``hook_shank``)."""
        if "hook" in robot.capabilities:
            dims = getattr(robot, "hook_dims", None)
            if dims is None:
                raise UnsupportedError(f"robot {robot.plugin_name!r} has capability 'hook' but no hook_dims "
                                       "(hook_section, hook_tip, hook_shank in m)")
            return True, float(dims["hook_section"]), float(dims["hook_tip"]), float(dims["hook_shank"])
        return False, _HOOK["section"], _HOOK["tip"], _HOOK["shank"]

    def _hook_frames(self, robot: Robot, model) -> "_HookFrames":
        """Where the hook sits on the robot (see _HookFrames).

        Hook frame H: origin on the tip's inner face at the shank axis, z_H along the
        shank towards the door, x_H along the tip (down); the door opens towards the
        robot (t0 = -x_B), turning positively about +z with its hinge on the -y side."""
        own, a, tip, shank = self._hook(robot)
        t0 = np.array([-1.0, 0.0, 0.0])
        z_H = -t0
        x_H = np.array([0.0, 0.0, -1.0])
        R_BH0 = np.column_stack((x_H, np.cross(z_H, x_H), z_H))
        drop = a / 2 + _BAR_BELOW_SHANK + _BAR_RADIUS  # shank axis above the bar axis
        p_HP = np.array([drop, 0.0, 0.0])  # contact point: inner face, bar-axis height
        if own:
            R_BE0 = R_BH0
            p_EH, R_EH = np.zeros(3), np.eye(3)
        else:
            # ee pointing down with the shank along +-x_E, whichever is nearer home (wrist)
            R_home = quat_to_matrix(model.fk(np.asarray(robot.home, float))[3:])
            s = 1.0 if R_home[:, 0] @ z_H >= 0 else -1.0
            R_BE0 = np.column_stack((s * z_H, np.cross(x_H, s * z_H), x_H))
            R_EH = R_BE0.T @ R_BH0
            p_EH = R_EH @ np.array([0.0, 0.0, shank - _HOOK["grip"]])  # grasp on the shank
        return _HookFrames(own, a, tip, shank, t0, R_BE0, matrix_to_quat(R_BE0), p_EH, R_EH, p_EH + R_EH @ p_HP)

    def _start_posture(self, sim, robot, model, mech, r_perceived, hk) -> tuple[np.ndarray, np.ndarray]:
        """(start posture, handle bar position in B): the pull's middle at the robot's
        work point, moved in 5 cm steps (nearest first) where the arm cannot follow the
        whole believed arc from there (UnsupportedError when no place works)."""
        t0, R_BE0, p_EP, q_BE0 = hk.t0, hk.R_BE0, hk.p_EP, hk.q_BE0
        q_home = np.asarray(robot.home, float)
        off0 = R_BE0 @ p_EP  # ee -> P in B at the start
        half = self.open_angle / 2
        if self.door_position is None:
            p_mid = np.asarray(robot.work_point, float) + rot_z(half) @ off0
            mid0 = p_mid - mech.radius * _radial(half) + mech.radius * _radial(0.0)
            shifts = sorted(((dx, dy) for dx in (0.0, 0.05, 0.1, 0.15) for dy in (0.0, -0.05, 0.05, -0.1, 0.1, -0.15)),
                            key=lambda d: (math.hypot(*d), d))
            candidates = [mid0 + np.array([dx, dy, 0.0]) for dx, dy in shifts]
        else:
            candidates = [np.asarray(self.door_position, float)]
        lo, hi = sim.arm_joint_limits()

        def reach(bar):
            """Start posture for the handle at ``bar``, or (None, where it fails, miss):
            the start, middle and end of the believed pull by the model's IK."""
            P0 = bar - (_BAR_RADIUS + self.start_clearance) * t0
            c_b = P0 - r_perceived * _radial(0.0)
            q_start = None
            end = self.open_angle + 5 * _DEG
            # each solve starts from home, so the order only decides how soon a handle out
            # of reach is given up: the PR2 misses the middle of the pull first, by 1-6 cm
            for phi in (0.5 * end, end, 0.0):
                P = c_b + rot_z(phi) @ (P0 - c_b)
                R = rot_z(phi) @ R_BE0
                target = np.concatenate((P - R @ p_EP, quat_mul(quat_about_z(phi), q_BE0)))
                q = solve_ik(model, target, q_home, q_home, limits=(lo, hi), **_IK)
                got = model.fk(q)
                miss = float(np.linalg.norm(got[:3] - target[:3]))
                if miss > 2e-3 or np.linalg.norm(rot_error(target[3:], got[3:])) > 2e-2:
                    return None, (P, phi, miss)
                if phi == 0.0:
                    q_start = q.copy()
            return q_start, None

        first_fail = None
        for bar0 in candidates:
            q0, fail = reach(bar0)
            if q0 is not None:
                return q0, bar0
            first_fail = first_fail or fail
        P, phi, miss = first_fail
        raise UnsupportedError(
            f"robot {robot.plugin_name!r} cannot reach the door handle of {mech.name!r}: the hook point at "
            f"{np.round(P, 3).tolist()} m (base frame, {math.degrees(phi):.0f} deg open) is {miss * 1000:.1f} "
            "mm away at best; set task.door_position to a reachable handle position or lower open_angle")

    def _run(self, sim, robot, backend_name, outcome, seed, mech, r_perceived, post_angle, noise_seed):
        model = sim.model
        hk = self._hook_frames(robot, model)
        own, a, tip, shank, p_EH, R_EH, p_EP = hk.own, hk.a, hk.tip, hk.shank, hk.p_EH, hk.R_EH, hk.p_EP
        q0, bar0 = self._start_posture(sim, robot, model, mech, r_perceived, hk)
        hinge_pt = bar0 - mech.radius * _radial(0.0)  # true axis, at the bar's height
        P0 = bar0 - (_BAR_RADIUS + self.start_clearance) * hk.t0
        c_b = P0 - r_perceived * _radial(0.0)  # the hinge the robot believes in (handle seen)
        sim.reset(q0)

        # -- scene: the door on its hinge, the hook, the post
        w, H = mech.width, mech.height
        x_face = _BAR_RADIUS + _BAR_GAP  # panel face behind the hinge plane (x_D into the door)
        z_panel = -0.25 * H + 0.1 if H > 0.5 else 0.0  # handle in the panel's upper part
        panel_c = np.array([x_face + _PANEL_THICKNESS / 2, 0.005 + w / 2, z_panel])
        cyl_y = tuple(matrix_to_quat(np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])))  # axis z -> y
        shapes = [
            Box((_PANEL_THICKNESS / 2, w / 2, H / 2), tuple(panel_c) + (0.0, 0.0, 0.0, 1.0)),
            Cylinder(_BAR_RADIUS, _BAR_LENGTH, (0.0, mech.radius, 0.0) + cyl_y),
        ]
        for side in (-1, 1):
            y = mech.radius + side * (_BAR_LENGTH / 2 - 0.01)
            shapes.append(Box((x_face / 2, 0.006, 0.006), (x_face / 2, y, 0.0, 0.0, 0.0, 0.0, 1.0)))
        thick = _PANEL_THICKNESS
        inertia = mech.mass / 12.0 * np.array([w * w + H * H, thick * thick + H * H, w * w + thick * thick])
        upper = self.lock_play if outcome == "locked" else 170 * _DEG
        door = sim.add_hinged_body(shapes, tuple(hinge_pt) + (0.0, 0.0, 0.0, 1.0), mass=mech.mass,
                                   com=panel_c, inertia_diag=inertia, friction=0.5,
                                   hinge_friction=mech.hinge_friction, lower=0.0, upper=upper)
        hook_body = None  # a robot's own hook is one of its contact links
        if not own:
            sim.set_gripper(a)
            pieces = [Box((a / 2, a / 2, (shank + a) / 2), (0.0, 0.0, (a - shank) / 2, 0.0, 0.0, 0.0, 1.0)),
                      Box((tip / 2, a / 2, a / 2), (tip / 2 - a / 2, 0.0, a / 2, 0.0, 0.0, 0.0, 1.0))]
            hook_body = sim.add_body(pieces, (0, 0, -5, 0, 0, 0, 1), mass=_HOOK["mass"], friction=1.0,
                                     rgba=(0.7, 0.7, 0.75, 1))
            pose_EH = tuple(p_EH) + tuple(matrix_to_quat(R_EH))
            sim.attach_to_ee(hook_body, pose_EH)
        post = None
        if outcome == "collision":
            s_post = 0.5 * mech.radius
            centre = hinge_pt + rot_z(post_angle) @ np.array([x_face - _POST_RADIUS, s_post, 0.0])
            centre[2] = hinge_pt[2] + z_panel
            post = sim.add_cylinder(_POST_RADIUS, H, tuple(centre) + (0.0, 0.0, 0.0, 1.0), friction=0.5,
                                    rgba=(0.4, 0.3, 0.3, 1))

        ctl = self._controller(robot, model, q0, hk, sim.timestep)
        skill = _DoorSkill(self, ctl, sim, mech, door, P0, c_b, r_perceived, hk.q_BE0,
                           (outcome == "locked", hook_body, post))
        rec = rollout(sim, robot, ctl, skill, settle_time=self.settle_time, duration=skill.t_pull_max + self.hold_time)

        t_rec, signals = trial_signals(rec, robot, model, np.random.default_rng(noise_seed))
        meta = skill_meta(self, robot, backend_name, outcome, seed, skill.phases, model)
        meta.update(self._outcome_meta(skill, robot, mech, hinge_pt, r_perceived, c_b, own, p_EP, ctl.K[0]))
        if outcome == "collision":
            meta["post_angle"] = float(post_angle)
            meta["angle_at_onset"] = None if skill.angle_at_onset is None else float(skill.angle_at_onset)
        label = outcome
        why = self._unachieved(outcome, skill)
        if why is not None:
            label = UNACHIEVED
            meta["unachieved"] = why
        meta["requested"] = outcome
        return Trial(t=t_rec, signals=signals, label=label,
                     onset=skill.onset if label not in ("success", UNACHIEVED) else None, meta=meta)

    def _controller(self, robot, model, q0, hk, dt) -> CartesianImpedance:
        """The impedance at the hook's contact point P, critically damped w.r.t. the
        model's Cartesian inertia there, with the force limit and the height integral."""
        kt = float(self.stiffness or robot.cart_stiffness_trans)
        kr = float(self.rot_stiffness or robot.cart_stiffness_rot)
        # integral action on the height only: a compliant arm sags or rises by the model's
        # gravity error / stiffness (a PR2: up to 2 cm), which puts the hook onto the bar
        # it should hang behind, and it climbs off when pulled; anti-windup: 6 cm of spring
        integral = None
        if self.height_gain > 0:
            integral = ((0.0, 0.0, self.height_gain), (0.0, 0.0, 0.06 / self.height_gain), dt)
        return CartesianImpedance(robot, model, q0, stiffness=(kt, kr), offset=hk.p_EP, rotation0=hk.R_BE0,
                                  force_limit=self.max_force, integral=integral)

    def _outcome_meta(self, skill, robot, mech, hinge_pt, r_perceived, c_b, own, p_EP, kt) -> dict:
        ang = np.array(skill.angles)
        return {
            "pull_end": skill.pull_end,
            "mechanism": mech.name, "mechanism_class": mech.cls, "operator": robot.plugin_name,
            "radius": float(mech.radius),
            "hinge": [float(x) for x in hinge_pt] + [0.0, 0.0, 1.0],
            "operation": int(self.operation), "perceived_radius": float(r_perceived),
            # the hinge the robot believes in (handle seen, radius perceived), +z: opening
            "perceived_hinge": [float(x) for x in c_b] + [0.0, 0.0, 1.0],
            "controller": self.controller, "stiffness": float(kt), "open_angle": float(self.open_angle),
            "final_angle": float(ang[-1]), "max_angle": float(ang.max()),
            "hook": "robot" if own else "attached",
            "contact_offset_E": [float(x) for x in p_EP],
            "mechanism_params": {k: v for k, v in asdict(mech).items() if k not in ("name", "cls")},
        }

    def _unachieved(self, outcome: str, skill) -> str | None:
        """Why the requested outcome did not happen, or None."""
        max_angle = float(np.max(skill.angles))
        if outcome == "success" and max_angle < 0.9 * self.open_angle:
            return (f"the door opened {math.degrees(max_angle):.1f} deg of {math.degrees(self.open_angle):.0f} "
                    f"(pull end: {skill.pull_end})")
        if outcome == "locked" and skill.pull_end == "open":
            return "the hook path reached the opening angle (the hook lost the handle)"
        if outcome == "collision" and skill.onset is None:
            return "the door never touched the post"
        return None


def tangential_force(trial: Trial) -> tuple[np.ndarray, np.ndarray]:
    """(door angle of the hook path about the *true* hinge (rad, 0 at the start), force
    the operator applies along the handle's arc (N, > 0 opening)) of a door trial."""
    hx, hy = trial.meta["hinge"][:2]
    P = np.asarray(trial["pose_B_E"])[:, :3]
    d = P[:, :2] - np.array([hx, hy])
    tang = np.column_stack((-d[:, 1], d[:, 0]))
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    f = -(np.asarray(trial["wrench_B"])[:, :2] * tang).sum(axis=1)
    ang = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return ang - ang[0], f
