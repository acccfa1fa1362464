"""Lid levering of the CITR paper's Table I: a robot levers a car's charge-port cover (a
hinged lid, 70 mm square) open with a rod-ended tool held in its gripper, the latch
holding the lid shut until it breaks away.

Skill
    The tool is an L: a square shank held in the gripper along z_E, a foot at its lower
    end pointing along +x_E and, across the foot's end, a steel rod (axis parallel to the
    hinge). The lid lies flat (closed: horizontal) with its free edge towards the robot
    (-x_B) and its hinge axis along y_B; it overhangs the housing by ``notch`` (the finger
    notch of the port), under which the rod stands at rest: its axis ``engagement``
    inside the free edge the robot believes in, ``start_clearance`` below the lid, the
    shank outside the edge. This is the settling and calibration standstill (not
    recorded). Recording starts (t = 0) with ``engage``: in ``engage_time`` (minimum
    jerk) the rod's set-point rises by the clearance plus ``push_force`` / stiffness, so
    the rod presses on the lid's underside with about ``push_force``. ``lift``: the
    set-point turns about the hinge axis the robot believes in (the true one displaced
    by a Gaussian radius error of ``radius_error_std``), the rod moving along the arc at
    ``speed``; the tool's orientation stays fixed (a rod meets the turning lid the same
    way at every angle). While the latch holds, the set-point
    runs ahead of the rod and the spring force rises (capped at ``max_force``); when the
    latch breaks away the lid follows the rod. The lift ends when the lid angle the robot
    estimates from the rod's path about the believed hinge reaches ``open_angle``
    (meta ``lift_end`` "open"), when the force has stayed at ``max_force`` with the rod
    slower than a fifth of ``speed`` for ``stall_time`` ("stall": the robot gives up),
    or after 1.3 times the planned time plus 1 s ("timeout"); ``hold`` keeps the
    set-point for ``hold_time``. Controller: framework.control.CartesianImpedance at the
    TCP with the robot's stiffness and the *modelled* dynamics, its set-point the rod's
    minus the tool's fixed offset (an impedance at the rod's axis itself, the controller's
    ``offset``, set the UR e-Series' wrists oscillating at 500 Hz, see ``_run``).

Outcomes
    success      the latch breaks away (a force peak, then a drop) and the lid turns open
                 to ``open_angle`` on the rod.
    stuck_latch  the latch does not release (frozen, or the car's locking pin engaged):
                 the lid turns ``latch_play`` and meets a rigid stop (the engine's joint
                 limit); the force rises to ``max_force`` and the robot gives up (stall).
                 onset: the first tool-lid contact (the lift starts loading the latch).
    slip         the robot misjudged the edge: the rod's axis stands ``slip_engagement``
                 from the true edge (negative: outside it), so it catches only the lid's
                 lower corner. The contact normal there tilts outwards, the lateral
                 impedance yields as the force builds towards breakaway, and the rod
                 slides off the edge; the lid springs back shut. onset: the slip, the first
                 cycle at which the rod's axis, in the lid's frame (the engine's hinge
                 angle), stands beyond the edge at the height of the lid's underside or
                 above (past the corner: it no longer holds the lid up); meta
                 ``slip_time``.
    lid_missing  the cover is gone (broken off): the rod sweeps through free space.
                 onset: the time the set-point reaches the believed underside of the lid
                 (when the nominal contact would start).
    unachieved   the requested outcome did not physically happen, so the trial is not
                 labelled with it: a success whose lid opened less than 0.9 ``open_angle``
                 (at any time) or ended below 0.8 of it, a stuck latch whose lid opened
                 more than twice ``latch_play``, a slip whose rod never passed the edge or
                 whose lid stayed open past the latch. meta ``requested`` keeps the outcome asked
                 for, ``unachieved`` says why (framework.trial.UNACHIEVED).

Signals (the robot's control rate, t from the start of ``engage``; B = robot base)
    q, dq and the robot's own (tau, tau_ext for a Franka; ft_E for a UR5e; current for a
    UR10e). pose_B_E (7): the TCP (m, B; the rod's axis centre is at ``rod_in_E()`` =
    (0.016, 0, ``tool_length``) m in E) with its orientation. wrench_B (6): the wrench the
    environment exerts on the tool, force (N) first, B axes, moment about the TCP (the
    Franka's and UR10e's joint-based estimates, the UR5e's flange sensor reading moved
    there; see each robot). Lifting the closed lid gives negative F_z. wrench_S (6):
    wrench_B in the axes of the skill frame S, the hinge the robot believes in: origin on
    the believed hinge axis at the lid's centre line, x from the hinge towards the free
    edge (-x_B), y the closed lid's normal (+z_B), z along the hinge axis (+y_B); the lid
    opens turning positively about S z. The lid angle is not a robot signal: meta gives ``max_angle``, ``final_angle``
    (rad, from the engine's hinge state), ``latch_release_time`` (s, the first cycle
    past the latch, None if never) and ``hinge`` (the true axis: point, direction).

Physics model (every engine's add_hinged_body)
    The lid is a rigid plate (``lid_length`` from the hinge axis to the free edge,
    ``lid_width``, ``lid_thickness``; ``lid_mass`` with its centre halfway out) on a
    revolute joint about the hinge axis at the plate's mid-plane and back edge, with
    limits closed at 0 and open at 110 degrees (``latch_play`` when stuck); it rests on
    its lower limit 0.5 mm above the housing. Gravity acts on it (about 0.017 N m closing
    at 0). Contact between the rod and the lid (and housing) is the engine's. The task
    applies, every control cycle through ``Sim.apply_hinge_torque``, the resisting torque
    (N m, > 0 closing; theta rad, omega rad/s):
        spring   ``spring_preload`` + ``spring_rate`` theta: the hinge's torsion spring
                 that holds the cover shut;
        damping  ``hinge_damping`` omega: the hinge's grease;
        latch    a snap catch: ``latch_torque`` theta / ``latch_angle`` while its hook
                 deflects (up to theta = ``latch_angle``: the breakaway torque), falling
                 linearly to 0 over ``latch_release`` as the hook slides off its ramp;
                 once past, the latch is released for the rest of the trial (the robot
                 never pushes the lid back onto its catch).
    The breakaway torque of each trial is drawn uniformly within ``latch_spread``
    (relative) of ``latch_torque``. The hinge's Coulomb friction ``hinge_friction`` is the
    engine's implicit joint friction (add_hinged_body). Friction of the lid's surfaces:
    ``friction`` +- ``friction_spread`` (the tool carries 1.0, so the pair gets the lid's).
    Estimated lid inertia about the hinge m L^2 / 3 = 8e-5 kg m^2: the latch's stiffness
    (0.35 N m over 1.5 degrees, 13 N m/rad) gives the lid alone a natural frequency of
    400 rad/s, 0.8 rad per 2 ms cycle of a UR: the explicit, once-a-cycle torque stays
    stable (below 2).

Measured (defaults, seeds 0-3, Franka, UR5e and UR10e on pybullet, MuJoCo and Drake:
every trial got its requested label)
    success: the lid turns to 61.5-63.7 degrees (the robot stops at 60 by its own
    estimate, its rod lagging the set-point); the lifting force (-F_z, 10 ms mean) peaks
    at the breakaway at 5.2-6.6 N on the Franka (0.30-0.40 N m of breakaway over the
    rod's 65 mm lever is 4.6-6.2 N, plus the spring, weight and friction), 6.3-7.8 N on
    the UR5e, 6.7-12.8 N on the UR10e (its current-based estimate is noisy), then falls to
    0.5-1.2 N with the lid open on the rod. The arms sag under their models' gravity
    error (the Franka by 1.3 mm at 2000 N/m), so the rod meets the lid at the start of
    the lift rather than in engage. stuck_latch: the lid stays at its 0.5 degree stop, the
    force stays at the limit until the robot gives up. slip: the rod slides off 0.4-0.6 s
    into the trial with the lid lifted 0-0.9 degrees and 0.6-2.5 N on it (Franka, UR5e;
    the UR10e's estimate is noisier than that); at 0.08 m/s instead of 0.03 the latch
    sometimes breaks first and the rod slides off the corner mid-opening (4-11 degrees,
    still a slip). About 1 s of CPU per 3 s trial on pybullet (Franka, 1 kHz).

Source
    The CITR paper's lever task (Table I): a hinged lid, a charge-port cover, levered open
    with a tool held by the robot; 2 leverings on a Franka, 15 on a UR5e. The paper gives
    no mechanism figures; every number here is an estimate from typical fuel-filler and
    charge-port covers, none measured: covers of 60-80 mm in 3 mm ABS/PC, 30-60 g with the
    hinge arm; snap catches that open with 4-8 N at the edge (about 0.35 N m at 70 mm)
    after 1-2 mm of the hook's travel (1-2 degrees); a torsion spring of a few hundredths
    of a N m holding the cover shut; steel on painted plastic friction 0.25-0.4
    (engineering tables give 0.2-0.5 for steel on polymers).
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from framework.control import CartesianImpedance, Skill, Target, reach, rollout, skill_meta, solve_ik, trial_signals
from framework.errors import ConfigError, UnsupportedError
from framework.geometry import Q_DOWN, matrix_to_quat, min_jerk, quat_to_matrix, rot_error
from framework.interfaces import Backend, Robot, Task
from framework.params import in_range, non_negative, positive
from framework.scene import Box, Cylinder
from framework.trial import UNACHIEVED, Trial
from plugins.tasks.motion import SKILL_RULES, check_friction_spread, optional_point, sample_friction

_DEG = math.pi / 180.0
_OPEN_LIMIT = 110 * _DEG  # the cover's hinge stop, rad
_SEAT_GAP = 5e-4  # m between the closed lid's underside and the housing
#: the tool (estimates): square shank section, shank from the grasp to the foot (m), foot
#: from the shank's axis to the rod's axis along x_E, foot thickness, rod length, mass (kg)
_TOOL = {"section": 0.01, "foot": 0.016, "foot_thickness": 0.003, "rod_length": 0.03, "mass": 0.08}
#: R_BS: the hinge frame's axes in B (x towards the free edge, y up, z along the hinge)
_R_BH = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]).T
_Q_BH = tuple(float(x) for x in matrix_to_quat(_R_BH))
#: the start posture's IK along the believed arc (framework.control.solve_ik)
_IK = {"iters": 80, "tol": 1e-7, "damping": 1e-6, "null_gain": 0.05, "via": (0.25, 0.5, 0.75)}


def latch_torque(theta: float, breakaway: float, angle: float, release: float) -> float:
    """Closing torque (N m) of the snap catch at lid angle ``theta`` (rad) while it is
    engaged: linear to ``breakaway`` at ``angle``, then down to 0 over ``release``."""
    if theta <= 0.0:
        return 0.0
    if theta <= angle:
        return breakaway * theta / angle
    if theta < angle + release:
        return breakaway * (1.0 - (theta - angle) / release)
    return 0.0


class _LeverSkill(Skill):
    """Engage, lift, hold: the rod's set-point in the believed lid frame (u along the
    lid from the believed hinge, v along its normal), turned by phi about the believed
    hinge axis. Every cycle the lid's spring, damping and latch act on its hinge; after
    each step the task watches for the first tool-lid contact; before each, whether the rod
    has passed the lid's edge (the slip)."""

    def __init__(self, task: "LeverTask", ctl, sim, lid, tool, c_b, u, v0, lift_v, breakaway, t_engage, p_EP,
                 hinge):
        self.task, self.ctl, self.sim, self.lid, self.tool = task, ctl, sim, lid, tool
        self.hinge = np.asarray(hinge, float)  # the true axis' centre (B): for the slip's bookkeeping
        self.p_EP = np.asarray(p_EP, float)
        self.off0 = quat_to_matrix(Q_DOWN) @ self.p_EP  # E -> rod axis in B at the fixed orientation
        dt = sim.timestep
        self.c_b, self.u, self.v0, self.lift_v = np.asarray(c_b, float), u, v0, lift_v
        self.breakaway = breakaway
        self.t_engage = t_engage
        self.radius = math.hypot(u, v0 + lift_v)  # of the set-point's arc about the believed axis
        self.w = task.speed / self.radius  # rad/s of the set-point's turn
        self.t_lift_max = 1.3 * task.open_angle / self.w + 1.0
        self.n_stall = max(1, int(round(task.stall_time / dt)))
        self.n_hold = int(round(task.hold_time / dt))
        self.released = False
        self.phi = 0.0  # the set-point's turn (rad)
        self.t_stop = self.n_end = None
        self.lift_end = "timeout"
        self.n_saturated = 0
        self.angles: list[float] = []  # lid angle (rad) of every recorded cycle
        self.release_time = None  # first recorded cycle past the latch (s)
        self.touch_time = None  # set-point at the believed underside (s)
        self.first_contact = None  # first tool-lid contact (s)
        self.slip_time = None
        self.psi0 = None  # the rod's start angle about the believed axis
        self.state = None
        self._target = Target(self._point(0.0, 0.0) - self.off0, np.array(Q_DOWN, float))

    @property
    def phases(self):
        t_stop = len(self.angles) * self.sim.timestep if self.t_stop is None else self.t_stop
        return [["engage", 0.0], ["lift", float(self.t_engage)], ["hold", float(max(t_stop, self.t_engage))]]

    def _point(self, lift: float, phi: float) -> np.ndarray:
        """The rod's set-point (3,) m in B: the lid-frame point (u, v0 + lift) turned by
        phi."""
        u, v = self.u, self.v0 + lift
        c, s = math.cos(phi), math.sin(phi)
        h = np.array([u * c - v * s, u * s + v * c, 0.0])  # in the hinge frame's axes
        return self.c_b + _R_BH @ h

    def rod(self, pose) -> np.ndarray:
        """The rod's axis centre (3,) m in B for the end-effector ``pose``."""
        return np.asarray(pose[:3]) + quat_to_matrix(pose[3:]) @ self.p_EP

    def _lid_torque(self, th: float, om: float) -> float:
        task = self.task
        tau = task.spring_preload + task.spring_rate * th + task.hinge_damping * om
        if not self.released:
            if th >= task.latch_angle + task.latch_release:
                self.released = True
            else:
                tau += latch_torque(th, self.breakaway, task.latch_angle, task.latch_release)
        return tau

    def _rod_angle(self, pose) -> float:
        """The rod's angle (rad) about the believed hinge axis, in the hinge frame, for
        the end-effector ``pose``."""
        d = _R_BH.T @ (self.rod(pose) - self.c_b)
        return math.atan2(d[1], d[0])

    def _past_edge(self, pose, th: float) -> bool:
        """Whether the rod's axis stands beyond the lid's free edge at or above the lid's
        underside, in the true lid frame at angle ``th`` (the task's bookkeeping of the
        slip, not the robot's program)."""
        d = _R_BH.T @ (self.rod(pose) - self.hinge)
        c, s = math.cos(th), math.sin(th)
        u, v = d[0] * c + d[1] * s, -d[0] * s + d[1] * c
        return u > self.task.lid_length and v >= -0.5 * self.task.lid_thickness

    def _stop(self, k, t, why):
        self.t_stop, self.lift_end = t, why
        self.n_end = k + self.n_hold + 1

    def command(self, k, t, state):
        if self.n_end is not None and k >= self.n_end:
            return None
        sim, lid, task = self.sim, self.lid, self.task
        if lid is not None:
            th, om = sim.hinge_state(lid)
            sim.apply_hinge_torque(lid, -self._lid_torque(th, om))
            if t >= 0:
                self.angles.append(th)
                if self.released and self.release_time is None:
                    self.release_time = t
                if self.slip_time is None and self._past_edge(state.pose, th):
                    self.slip_time = t
        elif t >= 0:
            self.angles.append(0.0)
        self.state = state
        target = self._target
        if t < 0:
            return target
        if t < self.t_engage:
            s = t / self.t_engage
            target.position = self._point(self.lift_v * min_jerk(s), 0.0) - self.off0
            if self.touch_time is None and self.lift_v * min_jerk(s) >= self.lift_v - task.push_force / self._k():
                self.touch_time = t
            return target
        if self.psi0 is None:  # the rod where the lift starts: angle 0 of the estimate
            self.psi0 = self._rod_angle(state.pose)
        if self.t_stop is None:
            est = self._rod_angle(state.pose) - self.psi0
            if est >= task.open_angle or t - self.t_engage >= self.t_lift_max:
                self._stop(k, t, "open" if est >= task.open_angle else "timeout")
            else:
                self.phi += self.w * sim.timestep
        target.position = self._point(self.lift_v, self.phi) - self.off0
        return target

    def _k(self) -> float:
        return float(self.ctl.K[0])

    def observe(self, k, t):
        if t < 0:
            return
        sim = self.sim
        if self.t_stop is None and t >= self.t_engage:
            slow = False
            if self.ctl.saturated:
                v = self.state.J[:3] @ self.state.dq
                slow = float(v @ v) < (0.2 * self.task.speed) ** 2
            self.n_saturated = self.n_saturated + 1 if slow else 0
            if self.n_saturated >= self.n_stall:
                self._stop(k, t, "stall")
        if self.lid is not None and self.first_contact is None and sim.in_contact(self.tool, self.lid):
            self.first_contact = t + sim.timestep  # the contact exists after this step


class LeverTask(Task):
    __doc__ = __doc__

    plugin_name: ClassVar[str] = "lever"
    outcomes: ClassVar[tuple[str, ...]] = ("success", "stuck_latch", "slip", "lid_missing")
    version: ClassVar[int] = 1
    robots: ClassVar[tuple[str, ...]] = ()  # any robot with a gripper to hold the tool
    needs: ClassVar[tuple[str, ...]] = ("gripper",)
    backends: ClassVar[tuple[str, ...]] = ("pybullet", "drake", "mujoco")
    signals: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "wrench_B", "wrench_S")
    adds: ClassVar[tuple[str, ...]] = ("wrench_S",)

    param_rules = {
        **SKILL_RULES,
        "lid_length": in_range(0.03, 0.15),
        "lid_width": in_range(0.03, 0.15),
        "lid_thickness": in_range(0.001, 0.01),
        "lid_mass": positive,
        "notch": positive,
        "latch_torque": positive,
        "latch_angle": in_range(0.1 * _DEG, 10 * _DEG),
        "latch_release": in_range(0.1 * _DEG, 10 * _DEG),
        "latch_spread": in_range(0.0, 0.5),
        "latch_play": in_range(0.0, 5 * _DEG),
        "spring_preload": non_negative,
        "spring_rate": non_negative,
        "hinge_friction": non_negative,
        "hinge_damping": non_negative,
        "open_angle": in_range(10 * _DEG, 100 * _DEG),
        "speed": positive,
        "max_force": positive,
        "engagement": positive,
        "slip_engagement": lambda v: None if isinstance(v, (int, float)) and not isinstance(v, bool)
        and -0.01 <= v <= 0 else "a number in [-0.01, 0] m (the rod's axis outside the edge)",
        "position_error": non_negative,
        "radius_error_std": non_negative,
        "start_clearance": positive,
        "tool_length": in_range(0.03, 0.3),
        "rod_radius": in_range(0.001, 0.01),
        "lid_position": optional_point("the rod's path centred on the robot's work point"),
        "engage_time": positive,
        "stall_time": positive,
    }

    def __init__(self, lid_length: float = 0.07, lid_width: float = 0.07, lid_thickness: float = 0.003,
                 lid_mass: float = 0.05, notch: float = 0.012, latch_torque: float = 0.35,
                 latch_angle: float = 0.0262, latch_release: float = 0.0175, latch_spread: float = 0.15,
                 latch_play: float = 0.0087, spring_preload: float = 0.02, spring_rate: float = 0.02,
                 hinge_friction: float = 0.01, hinge_damping: float = 0.002, friction: float = 0.3,
                 friction_spread: float = 0.05, open_angle: float = 1.0472, speed: float = 0.03,
                 push_force: float = 3.0, max_force: float = 20.0, engagement: float = 0.005,
                 slip_engagement: float = -0.0028, position_error: float = 0.001, radius_error_std: float = 0.001,
                 start_clearance: float = 0.0015, tool_length: float = 0.08, rod_radius: float = 0.003,
                 lid_position: tuple | None = None, settle_time: float = 0.3, engage_time: float = 0.3,
                 hold_time: float = 0.3, stall_time: float = 0.5):
        self._store_params(locals())

    def _validate_extra(self) -> None:
        check_friction_spread(self)
        if self.latch_play >= self.latch_angle:
            raise ConfigError(f"lever: latch_play={self.latch_play!r} rad must be below latch_angle="
                              f"{self.latch_angle!r} rad (a stuck latch stops the lid before it breaks away)")
        room = self.notch - self.rod_radius - 0.001
        if self.engagement + self.position_error > room:
            raise ConfigError(f"lever: engagement={self.engagement!r} m + position_error={self.position_error!r} m "
                              f"must stay within notch - rod_radius - 1 mm = {room:.4f} m (the rod under the "
                              "overhang must clear the housing)")
        if self.slip_engagement <= -self.rod_radius:
            raise ConfigError(f"lever: slip_engagement={self.slip_engagement!r} m must be above -rod_radius="
                              f"{-self.rod_radius!r} m (the rod must still catch the lid's corner)")
        if self.notch >= self.lid_length / 2:
            raise ConfigError(f"lever: notch={self.notch!r} m must be below half the lid_length")

    # -- public helpers ----------------------------------------------------------------
    def planned_duration(self) -> float:
        """Recorded length (s) of a lift that ends on time: engage, the lift along the
        planned arc, hold."""
        r = self.lid_length - self.engagement
        return self.engage_time + self.open_angle * r / self.speed + self.hold_time

    def rod_in_E(self) -> np.ndarray:
        """The rod's axis centre (3,) m in the end-effector frame E (x along the foot,
        z down the shank)."""
        return np.array([_TOOL["foot"], 0.0, self.tool_length])

    # -- run ----------------------------------------------------------------------------
    def run(self, robot: Robot, backend: Backend, outcome: str, seed: int) -> Trial:
        self.check_run(robot, backend, outcome)
        rng = np.random.default_rng(seed)  # every draw from the trial's seed, in a fixed order
        pos_err = float(rng.uniform(-self.position_error, self.position_error))  # true lid along S x
        std = self.radius_error_std
        r_err = float(np.clip(rng.normal(0.0, std), -2.5 * std, 2.5 * std)) if std > 0 else 0.0
        breakaway = self.latch_torque * float(rng.uniform(1 - self.latch_spread, 1 + self.latch_spread))
        mu = sample_friction(rng, self.friction, self.friction_spread)
        noise_seed = int(rng.integers(2**31))
        with backend.create(robot, seed=seed) as sim:
            return self._run(sim, robot, backend.plugin_name, outcome, seed, pos_err, r_err, breakaway, mu,
                             noise_seed)

    def _frames(self, robot: Robot, outcome: str, pos_err: float, r_err: float):
        """(believed hinge centre c_b (B), true hinge centre (B), rod's u along the lid from
        c_b, rod's v0 below the lid's mid-plane, the set-point's rise in engage): the rod
        stands ``engagement`` inside the believed edge (``slip_engagement`` from the true
        edge in a slip), the true lid ``pos_err`` further out along S x than believed,
        the believed hinge ``r_err`` further from the rod than the true one."""
        t, rho = self.lid_thickness, self.rod_radius
        v0 = -(t / 2 + rho + self.start_clearance)
        k = robot.cart_stiffness_trans
        lift_v = self.start_clearance + self.push_force / k
        # the rod's distance from the true axis, along the lid
        u_true = self.lid_length - (self.slip_engagement if outcome == "slip" else self.engagement - pos_err)
        u_b = u_true + r_err  # from the believed axis
        if self.lid_position is None:
            # the rod's path's middle at the work point: turn half the opening
            half = 0.5 * self.open_angle
            c, s = math.cos(half), math.sin(half)
            v = v0 + lift_v
            mid_h = np.array([u_true * c - v * s, u_true * s + v * c, 0.0])
            hinge = np.asarray(robot.work_point, float) - _R_BH @ mid_h
        else:
            hinge = np.asarray(self.lid_position, float)
        c_b = hinge - _R_BH[:, 0] * r_err  # the believed axis, r_err behind the true one
        return c_b, hinge, u_b, v0, lift_v

    def _start_posture(self, sim, robot, model, c_b, u, v0, lift_v, p_EP) -> np.ndarray:
        """Start posture (the rod at rest under the lid) by the model's IK, checked at the
        middle and end of the believed arc (UnsupportedError where the robot cannot
        follow it)."""
        q_home = np.asarray(robot.home, float)
        R_BE = quat_to_matrix(Q_DOWN)

        def tcp(lift, phi):
            v = v0 + lift
            h = np.array([u * math.cos(phi) - v * math.sin(phi), u * math.sin(phi) + v * math.cos(phi), 0.0])
            P = c_b + _R_BH @ h
            return np.concatenate((P - R_BE @ p_EP, Q_DOWN))

        start = tcp(0.0, 0.0)
        q0 = reach(model, start, q_home, robot, "lever", start[:3], "lid_position")
        lo, hi = sim.arm_joint_limits()
        for phi in (0.5 * self.open_angle, self.open_angle + 5 * _DEG):
            goal = tcp(lift_v, phi)
            q = solve_ik(model, goal, q0, q_home, limits=(lo, hi), **_IK)
            got = model.fk(q)
            miss = float(np.linalg.norm(got[:3] - goal[:3]))
            if miss > 2e-3 or np.linalg.norm(rot_error(goal[3:], got[3:])) > 2e-2:
                raise UnsupportedError(
                    f"robot {robot.plugin_name!r} cannot follow the lid's arc: the tool at "
                    f"{np.round(goal[:3], 3).tolist()} m (base frame, {math.degrees(phi):.0f} deg open) is "
                    f"{miss * 1000:.1f} mm away at best; set task.lid_position to a reachable hinge position "
                    "or lower open_angle")
        return q0

    def _tool_shapes(self):
        """The tool in its frame T (origin at the rod's axis centre, axes as E: x towards
        the hinge, z down): rod across the foot's end, foot, shank up to the grasp."""
        a, f, tf = _TOOL["section"], _TOOL["foot"], _TOOL["foot_thickness"]
        rho, L, rl = self.rod_radius, self.tool_length, _TOOL["rod_length"]
        s2 = math.sqrt(0.5)
        along_y = (s2, 0.0, 0.0, s2)  # cylinder axis z -> y
        return [
            Cylinder(rho, rl, (0.0, 0.0, 0.0) + along_y),
            # foot: its top at the rod's axis (z_T up is -z), below the rod's top by rho
            Box((f / 2, a / 2, tf / 2), (-f / 2, 0.0, tf / 2, 0.0, 0.0, 0.0, 1.0)),
            # shank: from the foot to 1 cm above the grasp (z_E = -0.01)
            Box((a / 2, a / 2, (L + 0.01 + tf) / 2), (-f, 0.0, (tf - L - 0.01) / 2, 0.0, 0.0, 0.0, 1.0)),
        ]

    def _run(self, sim, robot, backend_name, outcome, seed, pos_err, r_err, breakaway, mu, noise_seed):
        model = sim.model
        p_EP = self.rod_in_E()
        c_b, hinge, u_b, v0, lift_v = self._frames(robot, outcome, pos_err, r_err)
        q0 = self._start_posture(sim, robot, model, c_b, u_b, v0, lift_v, p_EP)
        sim.reset(q0)

        # -- scene: housing (static), the lid on its hinge, the tool in the gripper
        L, W, t = self.lid_length, self.lid_width, self.lid_thickness
        hinge_pose = tuple(hinge) + _Q_BH
        depth = 0.03
        x_face = L - self.notch
        R = _R_BH
        # housing under the lid, its top _SEAT_GAP below the closed lid (hinge frame axes)
        h_c = np.array([(x_face - 0.01) / 2, -t / 2 - _SEAT_GAP - depth / 2, 0.0])
        sim.add_body([Box(((x_face + 0.01) / 2, depth / 2, W / 2 + 0.01), (0.0, 0.0, 0.0) + _Q_BH)],
                     tuple(hinge + R @ h_c) + (0.0, 0.0, 0.0, 1.0), friction=mu, rgba=(0.3, 0.3, 0.35, 1))
        lid = None
        if outcome != "lid_missing":
            m = self.lid_mass
            inertia = m / 12.0 * np.array([t * t + W * W, L * L + W * W, L * L + t * t])
            upper = self.latch_play if outcome == "stuck_latch" else _OPEN_LIMIT
            lid = sim.add_hinged_body([Box((L / 2, t / 2, W / 2), (L / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))],
                                      hinge_pose, mass=m, com=(L / 2, 0.0, 0.0), inertia_diag=inertia, friction=mu,
                                      hinge_friction=self.hinge_friction, lower=0.0, upper=upper,
                                      rgba=(0.85, 0.85, 0.9, 1))
        sim.set_gripper(_TOOL["section"])
        tool = sim.add_body(self._tool_shapes(), (0, 0, -5, 0, 0, 0, 1), mass=_TOOL["mass"], friction=1.0,
                            rgba=(0.7, 0.7, 0.75, 1))
        sim.attach_to_ee(tool, tuple(p_EP) + (0.0, 0.0, 0.0, 1.0))

        # the control point is the TCP, the set-point the rod's minus the fixed offset: an
        # impedance at the rod's axis (framework.control's offset) set the UR e-Series'
        # wrists oscillating at 500 Hz (measured: 2-cycle torque reversals at the limits,
        # 2 cm of offset already), the TCP's stays still
        ctl = CartesianImpedance(robot, model, q0, force_limit=self.max_force)
        skill = _LeverSkill(self, ctl, sim, lid, tool, c_b, u_b, v0, lift_v, breakaway, self.engage_time, p_EP,
                            hinge)
        rec = rollout(sim, robot, ctl, skill, settle_time=self.settle_time,
                      duration=self.engage_time + skill.t_lift_max + self.hold_time)

        S = np.concatenate((c_b, _Q_BH))
        t_rec, signals = trial_signals(rec, robot, model, np.random.default_rng(noise_seed), S)
        meta = skill_meta(self, robot, backend_name, outcome, seed, skill.phases, model, S)
        ang = np.asarray(skill.angles) if skill.angles else np.zeros(1)
        meta.update({
            "lift_end": skill.lift_end,
            "max_angle": float(ang.max()), "final_angle": float(ang[-1]),
            "latch_release_time": None if skill.release_time is None else float(skill.release_time),
            "breakaway_torque": float(breakaway),
            "first_contact": None if skill.first_contact is None else float(skill.first_contact),
            "slip_time": None if skill.slip_time is None else float(skill.slip_time),
            "hinge": [float(x) for x in hinge] + [float(x) for x in R[:, 2]],
            "position_error": pos_err, "radius_error": r_err, "friction": float(mu),
            "rod_radius_from_hinge": float(u_b - r_err),
            "open_angle": float(self.open_angle),
        })
        onset = {"success": None, "stuck_latch": skill.first_contact, "slip": skill.slip_time,
                 "lid_missing": skill.touch_time}[outcome]
        label = outcome
        why = self._unachieved(outcome, skill, ang)
        if why is not None:
            label, onset = UNACHIEVED, None
            meta["unachieved"] = why
        meta["requested"] = outcome
        return Trial(t=t_rec, signals=signals, label=label, onset=onset, meta=meta)

    def _unachieved(self, outcome: str, skill, ang: np.ndarray) -> str | None:
        """Why the requested outcome did not physically happen, or None."""
        top, end = float(ang.max()), float(ang[-1])
        latch = self.latch_angle + self.latch_release
        if outcome == "success" and (top < 0.9 * self.open_angle or end < 0.8 * self.open_angle):
            return (f"the lid opened {math.degrees(top):.1f} deg (ended at {math.degrees(end):.1f}) of "
                    f"{math.degrees(self.open_angle):.0f} (lift end: {skill.lift_end})")
        if outcome == "stuck_latch" and top > 2 * self.latch_play + 1e-3:
            return f"the stuck lid opened {math.degrees(top):.2f} deg"
        if outcome == "stuck_latch" and skill.first_contact is None:
            return "the tool never touched the lid"
        if outcome == "slip" and skill.slip_time is None:
            return "the rod did not slide off the lid's edge"
        if outcome == "slip" and end > latch:
            return f"the lid stayed open at {math.degrees(end):.1f} deg after the slip"
        return None
