"""Key insertion and turning of the TPEM paper on a Franka Emika Panda: a flat key held in
the gripper is inserted into a wafer-tumbler lock right in front of it and turned to
the lock's end stop.

Skill
    The robot stands unloaded with the key tip ``start_gap`` in front of the keyhole
    (calibration: the mean external-torque estimate of this standstill is subtracted
    afterwards). Recording starts (t = 0) with ``approach``: the Cartesian impedance
    set-point brings the tip to the keyhole. ``insert`` moves it along S z to the full
    depth plus ``push_force`` / stiffness, so the key's shoulder ends pressed on the
    plug face. ``turn`` rotates the orientation set-point about S z to the end stop
    (it arrives there at rest), ``hold`` adds ``turn_overshoot`` so the key presses the
    lug on the stop. The turn's damping acts on the error of the turning rate (the set-
    point's rate is fed forward), and the commanded moment about S z saturates at
    ``turn_torque_limit``, as a person stops twisting a key that does not turn.
    Controller otherwise as in the peg task: tau = J^T (K e - D v) + b_model(q, dq) + a
    nullspace term, with the robot's Cartesian stiffness and the *modelled* dynamics.

Outcomes
    success     the correct key, fully inserted: every wafer at its shear line, the plug
                turns against its spring to the end stop. onset None.
    incomplete  the correct key, but the insertion stops short (the insertion set-point
                halts ``short_insertion_min..max`` before full depth, seeded): the teeth
                stand between the wafers, some wafers are off their shear line, and the
                robot's turn that follows is blocked by them (what a robot without
                monitoring does next). onset: the time the nominal set-point passes the
                depth where it stops.
    wrong_key   a similar key (``wrong_bitting``: same blade, same number of 45 degree
                teeth, some tooth heights differ) inserts fully with the same kind of
                force ripple, but leaves wafers off their shear line: the plug stays
                near 0 and the robot's moment about S z rises to the limit against the
                block. onset: the start of the turn (the block is met within ~1 degree).

Signals (1 kHz, t from the start of ``approach``; B = robot base (the world on a table), S = skill frame)
    q, dq, tau, tau_ext, pose_B_E, wrench_B: the robot's (see plugins.robots.franka).
    wrench_S (6): wrench_B in S axes. S: origin at the believed keyhole centre on the
    plug face, z along the insertion axis into the lock (= -z of B), x along the blade's
    width towards the bitting. Insertion resistance gives negative F_z in S; the lock
    resisting the turn gives negative M_z.

Physics model (pybullet)
    Contact forces come from Bullet's contact solver; the applied forces are the
    mechanism's springs and dampers (functions of the simulated joint state), and the
    shear-line block below is an engine constraint. Lock frame L = S displaced by the
    sampled keyhole error. The lock (Sim.add_mechanism) is an articulated body: a
    fixed base; the plug on a revolute joint about L z with a keyway (a floor and two
    walls with 45 degree entry chamfers, boxes) and a lug at its back; one wafer per
    tooth on a prismatic joint along L x inside the plug. A wafer has a round follower
    (a capsule across the keyway) that rides on the key's bitting and an end that
    reaches ``shear_tolerance`` short of the plug radius when the wafer sits on the
    right tooth height. A spring (preload + rate) pushes each wafer towards -x; without
    a key it rests on a joint limit. The plug's torsion spring (preload + rate, viscous
    damping) holds the lug on the housing's rest stop; the end stop at
    ``end_stop_angle`` is a second static block: both are contacts.
    Shear line (a documented mechanism, not a contact): a wafer lifted more than
    ``shear_tolerance`` too little or too much sticks out of the plug into its housing
    groove; the groove's side stops the plug once it has turned 1 degree. This stop is
    the engine's joint velocity constraint on the plug (holding up to 20 N m) while any
    wafer is off its shear line and the plug stands at the groove (1-3 degrees); past
    the groove the housing bore holds every wafer inside, so there is no block. (Housing
    bars that stopped the wafer ends by contact were tried: with 20 solver iterations
    the light wafers were cammed out of the grooves under the turning load.)
    Key: a rigid body fixed to the TCP (the grasp, as the peg): the blade with its
    pointed 45 degree tip as one convex hull (no internal faces for a wafer or the
    keyway's edge to catch on), one 45 degree tooth (a box turned 45 degrees) per
    wafer whose peak height is the bitting, a shoulder that stops on the plug face at
    full depth, and the bow between the fingers. Its mass and inertia (``key_mass``,
    ``key_inertia``) stand for key and clamped finger tips together and are larger than
    a 7 g key alone: the solver then keeps the keyway contacts stiff. Friction: lock
    parts carry the sampled mu, key and housing 1.0 (the engine multiplies them).
    Insertion force ripple: each wafer is lifted up a tooth flank against its spring
    and drops into the next valley, with friction on the flanks, keyway floor and walls.
    Measured (seeds 0-3, pybullet 3.2.7, before the changes below): insertion resistance
    about 1-2 N mean with 7-9 peaks of 0.3-4 N (wafers climbing teeth) for both keys.
    With the defaults (``solver_iterations`` 60, ``turn_time`` 3 s, ``push_force``
    10 N; measured on seeds 0-5): the right key inserts fully (within 0.05 mm) and turns
    to the stop (89.5-90 degrees at the end) in seeds 0, 1, 3, 4, 5; wrong key and short
    insertion (seeds 0-2): plug at most 3 degrees. Before, with 20 iterations, a 2 s
    turn and a 5 N push, only seed 1 stayed at the stop: the blade slipped through the
    keyway walls under the turning moment and the plug sprang back (seeds 0, 5), or the
    key jammed 1 mm short at the largest keyhole offset (seed 3).
    Known defects: in seed 2 the sampled tilt (4.9 mrad about S y, 2.4 sigma) leaves the
    deepest wafer near its shear line (0.12 of 0.15 mm) and the plug is blocked at
    2 degrees; with the wrong key the blade may still slip in hold (seeds 0, 2), so the
    robot's moment falls to ~0 there.

On MuJoCo
    The lock is the same mechanism (a hinge and slides with limits, the block as the held
    hinge's Coulomb friction). The backend gives the light wafers contacts as stiff as
    its ``min_contact_stiffness`` (short contact time constants and physics steps; MuJoCo's
    default contacts let the wafers sink 2 mm and the key pass under them), and a solver
    tolerance of 1e-12: with MuJoCo's 1e-8 the Newton solver stopped early in some physics
    steps where these stiff light contacts change state, and the plug's rest stop threw
    the plug (16-32 kN for one 0.2 ms step); the plug turned 1-12 degrees while the key
    went in (every seed of 0-7; pybullet: within 0.05), was held there by the shear-line
    block, and the blade snagged in the turned keyway (seed 1: peaks of 11-15 N).
    Measured (MuJoCo 4.1, default backend; seeds 0-3): the right key inserts to 27.0 mm
    and turns to 89.3-89.4 degrees (seed 2: unachieved at 2.2 degrees, as on pybullet),
    wrong key and short insertion (22.4-25.3 mm) stop at 2.1-2.2 degrees; the robot's
    moment stays at the limit against the wrong key. Seeds 0-7, both keys: plug within
    0.25 degrees during the insertion, insertion resistance 0.7-1.4 N mean, peaks up to
    4-6.5 N, none above 8 N (pybullet, same seeds: 0.9-1.6 N mean, peaks 6.3-12 N, one
    above 8 N in seeds 3, 4, 5, 7).

Source
    TPEM paper's key experiment (Franka Emika: key grasped and placed in front of the
    lock, inserted, turned; outcomes success, incomplete insertion, wrong key). Lock
    geometry: a wafer-tumbler cabinet lock, plug about 13 mm across, 5 wafers at 4 mm
    pitch, flat key with 45 degree cuts of 0.5 mm steps (estimates from common cabinet
    locks and keys). Springs: wafer springs of a few tenths of a newton, plug return
    torque about 0.1-0.2 N m (estimates). Friction: lubricated brass on brass 0.2-0.4
    (engineering tables give dry brass-brass 0.35-0.5; locks are graphite- or
    oil-lubricated: estimate).
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from framework.control import CartesianImpedance, Skill, Target, reach, rollout, skill_meta, trial_signals
from framework.geometry import Q_DOWN, min_jerk, quat_about_z, quat_mul, quat_to_matrix
from framework.interfaces import Backend, Robot, Task
from framework.params import integer_at_least, non_negative, positive
from framework.trial import UNACHIEVED, Trial
from plugins.tasks.motion import SKILL_RULES, check_friction_spread, optional_point, sample_friction, sample_offset

_BRASS_DENSITY = 8500.0  # kg/m^3 (engineering tables: 8400-8730)
_S2 = math.sqrt(0.5)
#: keyway floor and blade top edge in L x (m): a 5 mm blade with its lower edge 3.5 mm
#: below the axis, the bitting above it (geometry of a cabinet-lock key: estimate)
_WAFER_THICKNESS = 0.001  # m along the insertion axis (typical wafers: 0.8-1.2 mm, estimate)
_WAFER_END_HALF_WIDTH = 4e-4  # m, half width (L y) of the wafer's end
#: plug angle at which a wafer end standing out of the plug meets the side of its housing
#: groove: groove 0.1 mm wider than the wafer end at the 6.5 mm shear radius (estimate)
_BLOCK_ANGLE = math.radians(1.0)
#: largest moment the blocking wafers hold, N m: above any turning moment of the task (estimate)
_BLOCK_STRENGTH = 20.0
#: the block engages only while the plug is within this angle past _BLOCK_ANGLE (rad)
_GROOVE_DEPTH_ANGLE = math.radians(2.0)
_WAFER_DROP = 8e-4  # m the follower rests below the blade's top edge without a key (joint limit)
_KEYWAY_WALL = 0.003  # m, half width of the keyway walls' outer extent (L y)
_CHAMFER_T = 0.001  # m, thickness of the tilted boxes that form the keyway wall chamfers


def _rot(axis: str, angle: float) -> tuple[float, float, float, float]:
    s, c = math.sin(angle / 2), math.cos(angle / 2)
    return {"x": (s, 0.0, 0.0, c), "y": (0.0, s, 0.0, c), "z": (0.0, 0.0, s, c)}[axis]


def _bitting_rule(v):
    if isinstance(v, (list, tuple)) and len(v) >= 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and x > 0 for x in v):
        return None
    return "a list of at least two tooth heights > 0 (m)"


class _KeySkill(Skill):
    """Approach, insert, turn, hold: the set-point of the key tip's depth along S z and of
    the turn about it (its rate fed forward: damping on the rate error, else the damping
    alone would need tens of N m at the turning speed). Every cycle the lock's springs and
    dampers act on its simulated joint state, and the shear line blocks the plug."""

    def __init__(self, task: "KeyTask", robot, S, times, start, z_stop, lock, d_lo, tip_depth):
        self.task, self.lock, self.d_lo, self.tip_depth = task, lock, d_lo, tip_depth
        t_app, t_ins, t_turn, t_hold = self.times = times
        self.starts = np.cumsum([0.0, t_app, t_ins, t_turn])
        self.duration = float(self.starts[-1] + t_hold)
        self.phases = [["approach", 0.0], ["insert", float(self.starts[1])], ["turn", float(self.starts[2])],
                       ["hold", float(self.starts[3])]]
        z_push = task.push_force / robot.cart_stiffness_trans
        self.z_entry = -5e-4
        self.z_full = task.key_depth + z_push
        self.z_stop = z_stop
        self.phi_end = task.end_stop_angle + task.turn_overshoot
        R_BS = quat_to_matrix(S[3:])
        self.p_tcp0 = S[:3] - R_BS[:, 2] * (task.key_stickout + task.key_depth)
        self.ez = R_BS[:, 2].copy()
        self.start = start[:3]
        self.still = np.zeros(6)
        self.angles = []  # plug angle (rad) of every recorded cycle
        self.forces = np.empty(len(task.bitting) + 1)
        self.wafer_err_turn = self.depth_turn = None
        self.blocked = False  # the shear line held the plug in the last cycle

    def setpoint(self, t: float) -> tuple[float, float, float]:
        """(tip depth along S z m, turn angle about S z rad, turn rate rad/s) at t (s)."""
        starts, gap, z_entry, z_full, z_stop = self.starts, self.task.start_gap, self.z_entry, self.z_full, self.z_stop
        t_app, t_ins, t_turn, _ = self.times
        if t < starts[1]:
            return -gap + (gap + z_entry) * min_jerk(t / t_app), 0.0, 0.0
        if t < starts[2]:
            return min(z_entry + (z_full - z_entry) * min_jerk((t - starts[1]) / t_ins), z_stop), 0.0, 0.0
        if t < starts[3]:
            # the set-point arrives at the end stop at rest: the wrist's inertia would
            # otherwise slam the key into the stop; the overshoot follows in hold
            u = (t - starts[2]) / t_turn
            th = self.task.end_stop_angle
            return min(z_full, z_stop), th * min_jerk(u), th / t_turn * 30.0 * u * u * (1 - u) ** 2
        return min(z_full, z_stop), self.phi_end, 0.0

    def stop_time(self) -> float:
        """Time (s) the nominal insertion set-point passes the depth where it stops."""
        starts, z_entry, z_full = self.starts, self.z_entry, self.z_full
        ts = np.linspace(starts[1], starts[2], 4001)
        z_sp = np.array([z_entry + (z_full - z_entry) * min_jerk((t - starts[1]) / self.times[1]) for t in ts])
        return float(ts[np.argmax(z_sp >= self.z_stop)])

    def _act_on_lock(self, t: float) -> None:
        task, lock = self.task, self.lock
        jp, jv = lock.states()
        if t >= 0:
            self.angles.append(jp[0])
        forces = self.forces
        forces[0] = -(task.plug_spring_preload + task.plug_spring_rate * jp[0]) - task.plug_damping * jv[0]
        forces[1:] = -(task.wafer_spring_preload + task.wafer_spring_rate * (jp[1:] - self.d_lo)) \
            - task.wafer_damping * jv[1:]
        lock.apply(forces)
        # shear line: a wafer off it by more than the tolerance sticks out of the plug
        # into its housing groove, whose side stops the plug once it has turned
        # _BLOCK_ANGLE (a rigid, one-sided stop: the engine's joint constraint)
        off_line = bool(np.any(np.abs(jp[1:]) > task.shear_tolerance))
        # (past the groove, the housing bore keeps every wafer end inside: no block)
        at_groove = _BLOCK_ANGLE <= jp[0] <= _BLOCK_ANGLE + _GROOVE_DEPTH_ANGLE
        blocked = off_line and jp[0] >= _BLOCK_ANGLE and (self.blocked or (at_groove and jv[0] >= 0.0))
        if blocked or self.blocked:
            lock.hold(0, _BLOCK_STRENGTH if blocked else 0.0)
        self.blocked = blocked
        if self.wafer_err_turn is None and t >= self.starts[2]:
            self.wafer_err_turn = jp[1:].copy()
            self.depth_turn = self.tip_depth()

    def command(self, k, t, state):
        self._act_on_lock(t)
        if t < 0:
            return Target(self.start, Q_DOWN, self.still)
        zs, phi, w_des = self.setpoint(t)
        return Target(self.p_tcp0 + zs * self.ez, quat_mul(Q_DOWN, quat_about_z(phi)),
                      np.concatenate((self.still[:3], w_des * self.ez)))


class KeyTask(Task):
    __doc__ = __doc__

    plugin_name: ClassVar[str] = "key"
    outcomes: ClassVar[tuple[str, ...]] = ("success", "incomplete", "wrong_key")
    #: 1: a right key fully inserted whose plug did not turn is labelled unachieved;
    #: 2: on Drake the wafers start on their rest limit (a reset before the build was dropped)
    #: 3: the compiled controller and pybullet's F/T and tactile reads (rounding), Drake's
    #: F/T reading of the step just taken; 4: pybullet's grasp solver settings
    version: ClassVar[int] = 4
    robots: ClassVar[tuple[str, ...]] = ()  # any robot with what `needs` lists
    needs: ClassVar[tuple[str, ...]] = ("gripper",)
    backends: ClassVar[tuple[str, ...]] = ("pybullet", "drake", "mujoco")
    signals: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "wrench_B", "wrench_S")

    param_rules = {
        **SKILL_RULES,
        "lock_position": optional_point(),
        "plug_radius": positive,
        "plug_length": positive,
        "blade_width": positive,
        "blade_thickness": positive,
        "keyway_clearance": positive,
        "chamfer": non_negative,
        "key_depth": positive,
        "key_stickout": positive,
        "first_wafer_depth": positive,
        "wafer_pitch": positive,
        "bitting": _bitting_rule,
        "wrong_bitting": _bitting_rule,
        "shear_tolerance": positive,
        "wafer_spring_preload": non_negative,
        "wafer_spring_rate": non_negative,
        "wafer_damping": non_negative,
        "plug_spring_preload": non_negative,
        "plug_spring_rate": non_negative,
        "plug_damping": non_negative,
        "plug_inertia": positive,
        "key_mass": positive,
        "key_inertia": positive,
        "end_stop_angle": lambda v: None if isinstance(v, (int, float)) and 0.2 <= v <= 2.5
        else "an angle in [0.2, 2.5] rad",
        "lock_offset_std": non_negative,
        "lock_offset_max": non_negative,
        "lock_tilt_std": non_negative,
        "turn_overshoot": non_negative,
        "turn_torque_limit": positive,
        "start_gap": positive,
        "approach_time": positive,
        "insert_time": positive,
        "turn_time": positive,
        "timing_jitter": lambda v: None if isinstance(v, (int, float)) and 0 <= v < 0.5 else "a number in [0, 0.5)",
        "short_insertion_min": positive,
        "short_insertion_max": positive,
        "solver_iterations": integer_at_least(1),
    }

    def __init__(self, lock_position: tuple | None = None, plug_radius: float = 0.0065, plug_length: float = 0.03,
                 blade_width: float = 0.005, blade_thickness: float = 0.002, keyway_clearance: float = 1.5e-4,
                 chamfer: float = 8e-4, key_depth: float = 0.027, key_stickout: float = 0.02,
                 first_wafer_depth: float = 0.006, wafer_pitch: float = 0.004,
                 bitting: tuple = (0.0015, 0.0005, 0.002, 0.001, 0.0015),
                 wrong_bitting: tuple = (0.002, 0.001, 0.002, 0.0015, 0.002), shear_tolerance: float = 1.5e-4,
                 wafer_spring_preload: float = 0.3, wafer_spring_rate: float = 100.0, wafer_damping: float = 0.02,
                 plug_spring_preload: float = 0.05, plug_spring_rate: float = 0.1, plug_damping: float = 1e-4,
                 plug_inertia: float = 1e-3, key_mass: float = 0.05, key_inertia: float = 1e-5,
                 end_stop_angle: float = math.pi / 2, lock_offset_std: float = 1e-4, lock_offset_max: float = 3e-4,
                 lock_tilt_std: float = 0.002, friction: float = 0.3, friction_spread: float = 0.05,
                 push_force: float = 10.0, turn_overshoot: float = 0.035, turn_torque_limit: float = 0.6,
                 start_gap: float = 0.003, settle_time: float = 0.3, approach_time: float = 0.5,
                 insert_time: float = 2.5, turn_time: float = 3.0, hold_time: float = 0.8, timing_jitter: float = 0.05,
                 short_insertion_min: float = 0.0015, short_insertion_max: float = 0.0025,
                 solver_iterations: int = 60):
        self._store_params(locals())

    # -- geometry ------------------------------------------------------------------------
    @property
    def _x_floor(self) -> float:
        """Keyway floor (= blade's lower edge) in L x, m: the blade sits below the axis so
        the tallest tooth and its wafer stay inside the plug."""
        return -0.7 * self.blade_width

    @property
    def _x_top(self) -> float:
        return self._x_floor + self.blade_width

    def _wafer_depths(self) -> np.ndarray:
        return self.first_wafer_depth + self.wafer_pitch * np.arange(len(self.bitting))

    def _validate_extra(self) -> None:
        from framework.errors import ConfigError
        n = len(self.bitting)
        if len(self.wrong_bitting) != n:
            raise ConfigError(f"key: wrong_bitting needs {n} tooth heights like bitting, got {len(self.wrong_bitting)}")
        if max(abs(a - b) for a, b in zip(self.bitting, self.wrong_bitting)) <= 2 * self.shear_tolerance:
            raise ConfigError("key: wrong_bitting must differ from bitting by more than 2 shear_tolerance "
                              "on some tooth, or the wrong key opens the lock")
        hmax = self.blade_width / 2
        if max(tuple(self.bitting) + tuple(self.wrong_bitting)) >= hmax:
            raise ConfigError(f"key: tooth heights must stay below blade_width/2 = {hmax} m (45 degree teeth)")
        if self.keyway_clearance * 2 >= self.blade_thickness:
            raise ConfigError("key: keyway_clearance must be below half the blade_thickness")
        deepest = self._wafer_depths()[-1]
        need = deepest + self.blade_width / 2 + max(tuple(self.bitting) + tuple(self.wrong_bitting))
        if self.key_depth < need - 1e-12:
            raise ConfigError(f"key: the deepest wafer ({deepest:.4f} m) needs key_depth >= {need:.4f} m "
                              "(room for the pointed tip in front of its tooth)")
        if self.key_depth + 0.002 > self.plug_length:
            raise ConfigError("key: plug_length must exceed key_depth by 2 mm")
        top = self._x_top + max(tuple(self.bitting) + tuple(self.wrong_bitting)) + 0.5 * _WAFER_THICKNESS
        if top > self.plug_radius - self.shear_tolerance - 5e-4:
            raise ConfigError(f"key: plug_radius {self.plug_radius} m leaves no wafer above the tallest tooth; "
                              f"use at least {top + self.shear_tolerance + 5e-4:.4f} m")
        if self.short_insertion_min > self.short_insertion_max:
            raise ConfigError("key: short_insertion_min must not exceed short_insertion_max")
        if self.short_insertion_max >= self.key_depth - self.first_wafer_depth:
            raise ConfigError("key: short_insertion_max must leave the key in the plug")
        check_friction_spread(self)

    def nominal_duration(self) -> float:
        """Duration of the recorded skill without timing jitter, s."""
        return self.approach_time + self.insert_time + self.turn_time + self.hold_time

    def skill_frame(self, robot: Robot) -> np.ndarray:
        """Pose (7,) of S in B: believed keyhole centre on the plug face (``lock_position``,
        or the robot's ``work_point`` when None), z into the lock (down)."""
        where = robot.work_point if self.lock_position is None else self.lock_position
        return np.concatenate((np.asarray(where, float), Q_DOWN))

    def _key_shapes(self, bitting, Box):
        """Key in its frame K: origin at the tip on the lock axis, axes as S (z towards the
        tip, the blade extending to -z), x the blade width. Returns (blade hull vertices,
        other shapes): the blade with its pointed tip is one convex piece (no internal
        faces for a wafer or the keyway edge to catch on); teeth, shoulder and bow are
        boxes."""
        t, w, D = self.blade_thickness, self.blade_width, self.key_depth
        xf, xt = self._x_floor, self._x_top
        a = w / 2  # 45 degree tip: its point on the blade's mid line, a ahead of the full width
        xm = 0.5 * (xf + xt)
        back = -(D + 0.002)
        verts = []
        for y in (-t / 2, t / 2):
            verts += [(xm, y, 0.0), (xt, y, -a), (xf, y, -a), (xt, y, back), (xf, y, back)]
        q45 = _rot("y", math.pi / 4)
        shapes = []
        for h, z in zip(bitting, self._wafer_depths()):
            # a tooth: a 45 degree peak h above the blade's top edge, under the wafer at depth z
            shapes.append(Box((a * _S2, t / 2, a * _S2), (xt + h - a, 0.0, z - D) + q45))
        gy = self.blade_thickness / 2 + self.keyway_clearance
        # shoulder: wider than the keyway in y, it stops on the plug face at full depth
        shapes.append(Box((0.5 * (w + 0.003), gy + 0.0015, 0.001), (xm + 0.0005, 0.0, -D - 0.001) + (0, 0, 0, 1)))
        bow_len = self.key_stickout + 0.005
        shapes.append(Box((0.008, t / 2, 0.5 * bow_len), (0.0, 0.0, -D - 0.002 - 0.5 * bow_len) + (0, 0, 0, 1)))
        return tuple(verts), shapes

    def _plug_shapes(self, Box):
        """Plug in L (face at z = 0): keyway floor and walls with 45 degree entry chamfers,
        all inside plug_radius - 0.2 mm so the plug never touches the housing bars, and the
        lug at the back that meets the stops."""
        ch, T, L = self.chamfer, _CHAMFER_T, self.plug_length
        gy = self.blade_thickness / 2 + self.keyway_clearance
        yw = _KEYWAY_WALL
        r_in = self.plug_radius - 2e-4
        xw = math.sqrt(r_in**2 - yw**2)  # walls' and floor's x extent
        xf = self._x_floor
        I = (0.0, 0.0, 0.0, 1.0)
        zc, hz = 0.5 * (L + ch), 0.5 * (L - ch)
        shapes = []
        # floor: x in [-xw, xf], one box without an entry chamfer: the key's pointed tip
        # rides over its front edge, while a chamfer parallel to the tip's flank would leave
        # the blade's corner facing the floor box's front face (a jam in the engine)
        shapes.append(Box((0.5 * (xf + xw), yw, 0.5 * L), (0.5 * (xf - xw), 0.0, 0.5 * L) + I))
        off = 0.5 * T * _S2
        for sgn in (1.0, -1.0):
            xc, hx = 0.5 * (xf + xw), 0.5 * (xw - xf)
            shapes.append(Box((hx, 0.5 * (yw - gy), hz), (xc, sgn * 0.5 * (yw + gy), zc) + I))
            shapes.append(Box((hx, 0.5 * (yw - gy - ch), 0.5 * ch), (xc, sgn * 0.5 * (yw + gy + ch), 0.5 * ch) + I))
            shapes.append(Box((hx, ch * _S2, 0.5 * T),
                              (xc, sgn * (gy + 0.5 * ch + off), 0.5 * ch + off) + _rot("x", -sgn * math.pi / 4)))
        # lug behind the plug, on +x at rest
        shapes.append(Box((0.002, 0.001, 0.0015), (self.plug_radius + 0.0025, 0.0, L + 0.0015) + I))
        return shapes

    def _wafer_shapes(self, h, Box, Capsule):
        """Wafer in its joint frame (origin on the axis at the wafer's depth; joint 0 = the
        right lift): a round follower (a capsule across the keyway, one convex shape, so
        the key's corners always meet a curved ramp and never an edge or face) whose
        underside rests on a tooth peak of height h (the lift changes only with the square
        of an axial offset), the +x end above it and the -x end below the keyway floor."""
        rho = 0.5 * _WAFER_THICKNESS
        gy = self.blade_thickness / 2 + self.keyway_clearance - 5e-5
        xe = self.plug_radius - self.shear_tolerance  # both ends at the right lift
        xc = self._x_top + h + rho  # follower axis
        e = _WAFER_END_HALF_WIDTH
        I = (0.0, 0.0, 0.0, 1.0)
        return [
            Capsule(rho, 2 * gy - 2 * rho, (xc, 0.0, 0.0) + _rot("x", math.pi / 2)),
            Box((0.5 * (xe - xc), e, rho), (0.5 * (xe + xc), 0.0, 0.0) + I),
        ]

    def _housing_shapes(self, Box):
        """Static housing in L: the rest stop and the end stop behind the plug that the
        plug's lug meets."""
        I = (0.0, 0.0, 0.0, 1.0)
        zl = self.plug_length + 0.0015
        xl = self.plug_radius + 0.0025
        th = self.end_stop_angle
        c, s = math.cos(th), math.sin(th)
        return [
            Box((0.002, 0.001, 0.0015), (xl, -0.002, zl) + I),  # rest stop: the lug's -y face at 0
            # end stop: beside the lug's +y face turned by end_stop_angle
            Box((0.002, 0.001, 0.0015), (c * xl - s * 0.002, s * xl + c * 0.002, zl) + _rot("z", th)),
        ]

    # -- run ------------------------------------------------------------------------------
    def run(self, robot: Robot, backend: Backend, outcome: str, seed: int) -> Trial:
        self.check_run(robot, backend, outcome)

        rng = np.random.default_rng(seed)
        off = sample_offset(rng, self.lock_offset_std, self.lock_offset_max)
        tilt = np.clip(rng.normal(0.0, self.lock_tilt_std, 3), -3 * self.lock_tilt_std, 3 * self.lock_tilt_std)
        mu = sample_friction(rng, self.friction, self.friction_spread)
        jit = 1.0 + rng.uniform(-self.timing_jitter, self.timing_jitter, 4)
        times = (self.approach_time * jit[0], self.insert_time * jit[1], self.turn_time * jit[2], self.hold_time * jit[3])
        short = float(rng.uniform(self.short_insertion_min, self.short_insertion_max))
        noise_seed = int(rng.integers(2**31))
        with backend.create(robot, seed=seed) as sim:
            return self._run(sim, robot, backend.plugin_name, outcome, seed, off, tilt, mu, times, short, noise_seed)

    def _lock_pose(self, S, off, tilt) -> np.ndarray:
        """True pose of L in B: S displaced by the keyhole error (offset in S x-y, small
        rotation vector ``tilt`` in S axes)."""
        R_BS = quat_to_matrix(S[3:])
        ang = float(np.linalg.norm(tilt))
        dq = np.array([0, 0, 0, 1.0]) if ang == 0 else np.concatenate((np.sin(ang / 2) * tilt / ang, [math.cos(ang / 2)]))
        return np.concatenate((S[:3] + R_BS @ np.array([off[0], off[1], 0.0]), quat_mul(S[3:], dq)))

    def _run(self, sim, robot, backend_name, outcome, seed, off, tilt, mu, times, short, noise_seed):
        from framework.scene import Box, Capsule, ConvexHull, MechLink

        model = sim.model
        S = self.skill_frame(robot)
        R_BS = quat_to_matrix(Q_DOWN)
        tip_stickout = self.key_stickout + self.key_depth  # TCP to key tip along z_E

        q_home = np.asarray(robot.home, float)
        start = np.concatenate((S[:3] - R_BS[:, 2] * (self.start_gap + tip_stickout), Q_DOWN))
        q0 = reach(model, start, q_home, robot, "key", S, "lock_position")
        sim.reset(q0)
        # with the backend's 20 iterations the blade slipped through the keyway walls under
        # the turning moment in 2 of 6 seeds (the plug sprang back); 60: none (measured)
        sim.raise_solver_iterations(self.solver_iterations)

        # -- scene: housing (static), plug + wafers (articulated), key (in the gripper)
        Lp = self._lock_pose(S, off, tilt)
        # housing and key carry 1.0: the engine multiplies coefficients, so every lock contact
        # (key-plug, key-wafer, wafer-housing) gets the sampled mu, not mu squared
        sim.add_body(self._housing_shapes(Box), tuple(Lp), friction=1.0, rgba=(0.5, 0.5, 0.55, 1))
        bitting = self.wrong_bitting if outcome == "wrong_key" else self.bitting
        R, L = self.plug_radius, self.plug_length
        plug_mass = _BRASS_DENSITY * math.pi * R * R * L * 0.6  # keyway and wafer slots hollow it out
        wafer_mass = _BRASS_DENSITY * _WAFER_THICKNESS * (2 * R) * 0.004 * 0.7  # about 0.5 g
        links = [MechLink(self._plug_shapes(Box), "revolute", (0.0, 0.0, 1.0), mass=plug_mass,
                          inertia=(self.plug_inertia, self.plug_inertia, self.plug_inertia),
                          friction=mu, rgba=(0.8, 0.7, 0.3, 1))]
        d_lo = []
        for h, z in zip(self.bitting, self._wafer_depths()):
            lo = -(h + _WAFER_DROP)  # no key: the follower rests _WAFER_DROP below the blade edge
            d_lo.append(lo)
            links.append(MechLink(self._wafer_shapes(h, Box, Capsule), "prismatic", (1.0, 0.0, 0.0), parent=0,
                                  origin=(0.0, 0.0, float(z), 0.0, 0.0, 0.0, 1.0), mass=wafer_mass,
                                  limits=(lo, 0.003), friction=mu, rgba=(0.85, 0.75, 0.4, 1)))
        lock = sim.add_mechanism(tuple(Lp), links)
        d_lo = np.array(d_lo)
        lock.reset(np.r_[0.0, d_lo])  # wafers on their rest limit: no impact at the start

        sim.set_gripper(self.blade_thickness)
        verts, kshapes = self._key_shapes(bitting, Box)
        key = sim.add_rigid_body(ConvexHull(verts), kshapes, mass=self.key_mass, inertia=self.key_inertia, friction=1.0)
        sim.attach_to_ee(key, (0.0, 0.0, tip_stickout, 0.0, 0.0, 0.0, 1.0))
        sim.ignore_robot_collisions(key)

        z_stop = self.key_depth - short if outcome == "incomplete" else np.inf
        skill = _KeySkill(self, robot, S, times, start, z_stop, lock, d_lo, lambda: self._tip_depth(sim, key, Lp))
        # the moment about the key axis saturates at the limit
        ctl = CartesianImpedance(robot, model, q0, moment_limit=(R_BS[:, 2].copy(), self.turn_torque_limit))
        rec = rollout(sim, robot, ctl, skill, settle_time=self.settle_time, duration=skill.duration)
        final_depth = self._tip_depth(sim, key, Lp)

        t_rec, signals = trial_signals(rec, robot, model, np.random.default_rng(noise_seed), S)
        onset = None
        if outcome == "incomplete":
            onset = skill.stop_time()
        elif outcome == "wrong_key":
            onset = float(skill.starts[2])
        ang = np.array(skill.angles)
        meta = skill_meta(self, robot, backend_name, outcome, seed, skill.phases, model, S)
        meta.update({
            "bitting": [float(x) for x in bitting],
            "insertion_depth": skill.depth_turn,  # key tip depth below the plug face at the turn's start, m
            "full_depth": float(self.key_depth),
            "final_insertion_depth": final_depth,
            "plug_angle_max": float(ang.max()),  # rad
            "plug_angle_final": float(ang[-1]),
            "wafer_error_at_turn": [float(x) for x in skill.wafer_err_turn],  # m, + = lifted too high
            "lock_offset_S": [float(off[0]), float(off[1])],
            "lock_tilt_S": [float(x) for x in tilt],
            "friction": float(mu),
            "timing": [float(x) for x in times],
        })
        if outcome == "incomplete":
            meta["short_insertion"] = short
        label = outcome
        if outcome == "success" and ang.max() < 0.5 * self.end_stop_angle:
            # the lock's tilt can leave a wafer off its shear line under the right key (in
            # about 1 of 40 seeds): the plug did not turn, which is no success
            label = UNACHIEVED
            meta["requested"] = outcome
            meta["unachieved"] = (f"the plug turned {math.degrees(ang.max()):.1f} deg of "
                                  f"{math.degrees(self.end_stop_angle):.0f}")
        return Trial(t=t_rec, signals=signals, label=label, onset=onset if label != UNACHIEVED else None,
                     meta=meta)

    def _tip_depth(self, sim, key, Lp) -> float:
        """Depth (m) of the key tip below the plug face along the lock axis."""
        kp = sim.body_pose(key)
        tip = kp[:3]  # the key frame's origin is its tip
        R_BL = quat_to_matrix(Lp[3:])
        return float((tip - Lp[:3]) @ R_BL[:, 2])
