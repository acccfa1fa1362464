"""Kitting of the HRC multimodal anomaly detection paper on a Baxter (right arm): one
object at a time is picked from the table in front of the robot and placed in its own
spot of an open 300 x 250 x 200 mm container to the robot's right. A trial is one
object's pick-and-place (about 9 s, 7.5-11 s, at the defaults).

Scene (m, base frame B; the table top at ``table_height``)
    The object stands upright at ``pick_position`` +- ``placement_offset`` (uniform in x
    and y) turned by a yaw within +- ``placement_yaw`` (rad): where a person put it; the
    robot is given the true pose (as a perception system would give it) and adapts its
    movements to it. The container (inner 300 x 250 x 200 mm, 5 mm walls and floor, static) stands on
    the table at ``container_position``; object i of ``OBJECTS`` goes to slot i of a
    3 x 2 grid (``SLOTS``). Which object a trial carries: ``object`` (a name) or, when
    null, drawn from the seed.

Skill: six movements, each a DMP of ``movement_primitives`` (``DMP`` over x, y, z, yaw
of the grasp point, the gripper pointing down) imitated from one demonstration written
here (``demonstration``: minimum jerk, the transfer 7 with a lift of ``lift`` m, shown
once in the nominal scene, ``demonstrations``) and configured to the trial's start and
goal (the object's pose, its slot) and execution time; a movement starts where the
previous one's set-point ended.
    3 Home -> Pre-pick, 4 Pre-pick -> Pick, 5 Pick -> Pre-pick, 7 Pre-pick -> Pre-place,
    8 Pre-place -> Place, 9 Place -> Pre-place.
    Movement 5 begins with the gripper closing (``grasp_dwell`` s standing still), 9 with
    it opening (``release_dwell``). Pre-pick is ``approach_height`` above the pick pose;
    Pre-place puts the object's bottom ``container_clearance`` above the container's
    walls; Place puts it ``place_gap`` above the floor. Execution time of each movement:
    ``movement_time`` x (1 +- ``timing_jitter``, uniform per movement). The grasp point
    at Pick is ``_grasp_height`` above the object's bottom. The set-points
    (with the DMP's velocity fed forward) go to the framework's Cartesian impedance
    controller at Baxter's 500 Hz.

Grasp: by friction only. The fingers close (``sim.set_gripper``) to a pad gap 1 mm
narrower than the object with ``grip_force`` N per finger (null: the robot's grasp
force, 20 N); the engine's pad-object contacts and friction hold the object: nothing
is welded. The pad gap of a finger opening is measured on the robot at the start of
each trial (pybullet: gap = opening + 6.5 mm). Measured on pybullet (a 0.5 kg,
40 x 30 x 70 mm box lifted 0.1 m in 1 s, held 1 s): object coefficient 1.0 (pair
0.5: pybullet multiplies the pads' default 0.5 with the object's) held it within
0.3 mm; coefficient 0.4 (pair 0.2, a capacity of 8 N for 4.9 N of weight) let it creep
4 mm in 2 s; so the list below keeps every object's friction capacity (2 x 20 N x
0.5 x its coefficient) above 3x its weight. Dropping the grip to 2-5 N made the box
slide out and fall within 0.2 s. The pads carry pybullet's rigid contacts here (the
backend sets their compliant elastomer only for welded grasps).

Known limits (pybullet, Baxter as modelled)
    * Controller: the robot's rotational stiffness (100 N m/rad) makes the arm chatter
      at the Nyquist rate on pybullet at every pose of this workspace (Baxter's home
      included): standing still, the wrist torques swing at their 15 N m limit and the
      raw wrist force alternates +-39 N each cycle. ``rotational_stiffness`` 30 (or
      1000 N/m translational with 100) is calm (force std < 0.01 N), so the task runs
      its impedance with (robot.cart_stiffness_trans, rotational_stiffness).
    * Tactile: pybullet reports a pad's contact as at most 4 points (a box held flat: the
      corners of the pad's 16 x 37 mm face, which the 4 x 7 grid spans; a cylinder: a
      few points along the finger) with the force split among them arbitrarily, so the
      robot's sensor model spreads their total force over their convex hull (or along
      their line): a box held flat loads the pad uniformly and reads the grip (about
      31 kPa at 20 N per finger) with a taxel std little above the noise (0.75-1.2 kPa
      against 0.5 kPa of noise); a line contact, an edge or a partial contact
      (misgrasp) gives a std of 40-60 kPa. What the real elastomer adds (pressure
      peaks under a face's edges, taxel gain spread) is not modelled. The engine's pad
      forces are in meta 'pad_force_carry'.

Outcomes (trial.label; trial.onset s from t = 0; meta['anomaly'] the type)
    success          the object ends in its slot.
    human_collision  a person pushes the arm: ``push_force`` (uniform range, N) in a
                     random direction on the link ``push_link`` for ``push_duration``
                     (uniform range, s), at a random moment of a random movement. onset:
                     the start of the push.
    object_collision a static obstacle stands in the path: in movement 7 a 40 x 40 mm
                     column on the table reaching the carried object's path at a random
                     point of the transfer, in movement 8 a box left in the slot whose top
                     the descending object meets. onset: first contact with it.
    slip             the grip loosens mid-carry (a random moment of movement 7 or 8):
                     the finger force drops to ``slip_fraction`` (uniform range) of the
                     force the object's own coefficient needs to hold its weight, and the
                     object slides down the pads or drops. onset: the drop of the force.
    no_object        the object is absent: the gripper closes on nothing. onset: the
                     closing.
    misgrasp         the grasp pose is off: too high, the pads overlapping the object's
                     top by ``misgrasp_overlap`` (uniform range, m) only, and for boxes
                     shifted along the pads (x of the gripper) by ``misgrasp_shift``
                     (uniform range, a fraction of the box's half length, random sign):
                     the object is caught off-centre by its top edge and may tilt or slide
                     in the hand. onset: the closing.
    A requested outcome whose physics did not give it (success: the object not in its
    slot; slip: the object moved less than 1 cm in the hand; object_collision: the
    obstacle never touched) is labelled ``UNACHIEVED`` (meta 'requested' keeps the request).

Signals (500 Hz, t from the start of movement 3)
    Baxter's own: q, dq, pose_B_E, twist_B, ft_E, wrench_B, tactile_left, tactile_right;
    plus ``movement`` (N, 1): the number (3, 4, 5, 7, 8, 9) of the movement each sample
    belongs to. meta['segments'] lists [movement, t0, t1] (s).

Source
    The paper's kitting task: Baxter, six objects of different weight, material and
    shape placed one at a time in front of the robot, a 300 x 250 x 200 mm container, the
    movement numbering 3-9 and the anomaly types; movements as DMPs learned from one
    demonstration. The objects below, the heights, the timing (1.4 s a movement) and
    every force range are estimates: the paper gives none of them.
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from framework.control import CartesianImpedance, Skill, Target, reach, rollout, skill_meta, trial_signals
from framework.errors import ConfigError
from framework.geometry import Q_DOWN, min_jerk, quat_mul, quat_to_matrix
from framework.interfaces import Backend, Robot, Task
from framework.params import in_range, non_negative, positive
from framework.trial import UNACHIEVED, Trial

#: the six objects (estimates): shape, half extents (box: x along the pads, y between
#: them, z up) or (radius, half height) for an upright cylinder, m; mass kg; Coulomb
#: coefficient of the object's surface
OBJECTS = (
    {"name": "wooden_block", "shape": "box", "size": (0.025, 0.015, 0.03), "mass": 0.05, "friction": 0.5},
    {"name": "plastic_bottle", "shape": "cylinder", "size": (0.017, 0.05), "mass": 0.1, "friction": 0.4},
    {"name": "cardboard_box", "shape": "box", "size": (0.03, 0.018, 0.035), "mass": 0.25, "friction": 0.6},
    {"name": "aluminium_can", "shape": "cylinder", "size": (0.018, 0.055), "mass": 0.15, "friction": 0.5},
    {"name": "rubber_cylinder", "shape": "cylinder", "size": (0.016, 0.04), "mass": 0.3, "friction": 1.0},
    {"name": "metal_block", "shape": "box", "size": (0.02, 0.015, 0.035), "mass": 0.5, "friction": 0.9},
)
#: slot centres (x, y) in the container, m from its centre: a 3 x 2 grid, object i in slot i
SLOTS = ((-0.09, 0.06), (0.0, 0.06), (0.09, 0.06), (-0.09, -0.06), (0.0, -0.06), (0.09, -0.06))
#: the container's inner size (x, y, z) and wall thickness, m
CONTAINER = (0.30, 0.25, 0.20)
WALL = 0.005
MOVEMENTS = (3, 4, 5, 7, 8, 9)
#: the object of the demonstrations (``KittingTask.demonstrations``)
DEMO_OBJECT = "cardboard_box"
#: the DMP's integration step of the set-point schedule, s (interpolated to the control cycles)
_DMP_DT = 0.01


def _half_width(obj) -> float:
    """Half the object's width between the pads, m."""
    return obj["size"][1] if obj["shape"] == "box" else obj["size"][0]


def _half_height(obj) -> float:
    return obj["size"][2] if obj["shape"] == "box" else obj["size"][1]


def demonstration(movement: int, start, goal, duration: float, lift: float, n: int = 201):
    """(t (n,) s, Y (n, 4)) of the one demonstration of ``movement`` from ``start`` to
    ``goal`` (x, y, z m in B, yaw rad): minimum jerk in every coordinate; the transfer 7
    rises by ``lift`` m more at its middle (sin^2 bump), as a person moving an object over
    the table would."""
    t = np.linspace(0.0, duration, n)
    s = min_jerk(t / duration)
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    Y = start + s[:, None] * (goal - start)
    if movement == 7:
        Y[:, 2] += lift * np.sin(np.pi * t / duration) ** 2
    return t, Y


def _yaw_quat(yaw: float) -> np.ndarray:
    """Orientation of E pointing down and turned by ``yaw`` about z of B."""
    return quat_mul(np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]), Q_DOWN)


def _range(lo_allowed: float = 0.0):
    """Parameter rule: [lo, hi] with lo_allowed <= lo <= hi."""
    def rule(v):
        if (isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                                 for x in v) and lo_allowed <= v[0] <= v[1]):
            return None
        return f"two numbers [low, high] with {lo_allowed} <= low <= high"
    return rule


def _xy(v):
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                            for x in v):
        return None
    return "two numbers (x, y) in m, base frame"


def _xyz(v):
    if isinstance(v, (list, tuple)) and len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                            for x in v):
        return None
    return "three numbers (x, y, z) in m, base frame"


def _object_name(v):
    if v is None or v in [o["name"] for o in OBJECTS]:
        return None
    return "null (drawn from the seed) or one of " + ", ".join(o["name"] for o in OBJECTS)


class _KittingSkill(Skill):
    """The set-point schedule (x, y, z, yaw and their rates on the DMP grid) handed out
    per control cycle, the gripper commands at their times, the push, and the watch for
    the first contact with the obstacle."""

    def __init__(self, sim, T, Y, Yd, start, events, push, probe, body, hold, pads):
        self.sim, self.T, self.Y, self.Yd = sim, T, Y, Yd
        self.start = start  # (x, y, z, yaw) before t = 0
        self.events = sorted(events, key=lambda e: e[0])  # (t, width, force)
        self.push = push  # None or (t0, t1, force (3,), frame)
        self.probe = probe  # a static obstacle touching nothing: its first contact is the onset
        self.onset = None  # first contact with the probe, s
        self.body, self.hold, self.pads = body, hold, pads  # the object, (t0, t1) of the grasp, pad frames
        self.in_hand, self.pad_force = [], []  # every 10th cycle within ``hold``
        self.phases = []
        self._target = Target(np.zeros(3), Q_DOWN.copy(), np.zeros(6))
        self._P = None

    def prepare(self, t):
        if t is None:
            return
        tt = np.clip(t, 0.0, self.T[-1])
        P = np.stack([np.interp(tt, self.T, self.Y[:, i]) for i in range(4)], axis=1)
        V = np.stack([np.interp(tt, self.T, self.Yd[:, i]) for i in range(4)], axis=1)
        P[t < 0] = self.start
        V[(t < 0) | (t > self.T[-1])] = 0.0
        self._P, self._V = P, V
        half = 0.5 * P[:, 3]  # the yaw's rotation about z of B, composed with Q_DOWN per cycle
        zero = np.zeros_like(half)
        self._Q = np.stack([zero, zero, np.sin(half), np.cos(half)], axis=1)

    def command(self, k, t, state):
        if t > self.T[-1]:
            return None
        while self.events and t >= self.events[0][0]:
            _, width, force = self.events.pop(0)
            self.sim.set_gripper(width, force)
        if self.push is not None and self.push[0] <= t < self.push[1]:
            self.sim.apply_external_force(self.push[2], None, self.push[3])
        tg = self._target
        tg.position = self._P[k, :3]
        tg.orientation = quat_mul(self._Q[k], Q_DOWN)
        tg.velocity[:3] = self._V[k, :3]
        tg.velocity[5] = self._V[k, 3]
        return tg

    def observe(self, k, t):
        if k % 10 == 0 and self.hold[0] <= t < self.hold[1]:
            # the pads' normal force (N); where the object sits in the hand: position (m)
            # and orientation in the grasp point's frame
            self.pad_force.append((t, sum(float(self.sim.contacts_on(f)[1].sum()) for f in self.pads)))
            if self.body is not None:
                e, o = self.sim.pose(), self.sim.body_pose(self.body)
                R_E = quat_to_matrix(e[3:])
                self.in_hand.append((t, *(R_E.T @ (o[:3] - e[:3])), *(R_E.T @ quat_to_matrix(o[3:])).ravel()))
        if self.probe is not None and t >= 0:
            if self.sim.in_contact(self.probe):
                self.onset = t + self.sim.timestep
                self.probe = None


class KittingTask(Task):
    __doc__ = __doc__

    plugin_name: ClassVar[str] = "kitting"
    outcomes: ClassVar[tuple[str, ...]] = ("success", "human_collision", "object_collision", "slip", "no_object",
                                           "misgrasp")
    #: 2: the tactile pads sense contact patches over their whole face (cached trials of
    #: version 1 carry the old tactile signals)
    version: ClassVar[int] = 2
    robots: ClassVar[tuple[str, ...]] = ("baxter",)
    needs: ClassVar[tuple[str, ...]] = ("gripper", "wrist_ft", "tactile")
    backends: ClassVar[tuple[str, ...]] = ("pybullet",)
    signals: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "twist_B", "ft_E", "wrench_B", "tactile_left",
                                          "tactile_right", "movement")
    adds: ClassVar[tuple[str, ...]] = ("movement",)

    param_rules = {
        "object": _object_name,
        "table_height": lambda v: None if isinstance(v, (int, float)) and not isinstance(v, bool) else "a number, m",
        "pick_position": _xy,
        "container_position": _xy,
        "home_position": _xyz,
        "placement_offset": non_negative,
        "placement_yaw": in_range(0.0, 1.0),
        "approach_height": positive,
        "container_clearance": positive,
        "place_gap": non_negative,
        "lift": non_negative,
        "movement_time": positive,
        "timing_jitter": in_range(0.0, 0.5),
        "grasp_dwell": positive,
        "release_dwell": positive,
        "settle_time": non_negative,
        "grip_force": lambda v: None if v is None or (isinstance(v, (int, float)) and v > 0) else
        "null (the robot's grasp force) or a positive number, N",
        "dmp_weights": lambda v: None if isinstance(v, int) and v >= 2 else "an integer >= 2",
        "push_force": _range(0.0),
        "push_duration": _range(0.0),
        "push_link": lambda v: None if isinstance(v, str) and v else "a robot frame or link name",
        "slip_fraction": _range(0.0),
        "misgrasp_shift": _range(0.0),
        "misgrasp_overlap": _range(0.0),
        "anomaly_window": _range(0.0),
        "rotational_stiffness": positive,
    }

    def __init__(self, object: str | None = None, table_height: float = -0.20, pick_position=(0.68, -0.30),
                 container_position=(0.60, -0.68), home_position=(0.55, -0.35, 0.0), placement_offset: float = 0.03,
                 placement_yaw: float = 0.35, approach_height: float = 0.10, container_clearance: float = 0.04,
                 place_gap: float = 0.005, lift: float = 0.06, movement_time: float = 1.4, timing_jitter: float = 0.2,
                 grasp_dwell: float = 0.4, release_dwell: float = 0.4, settle_time: float = 0.2,
                 grip_force: float | None = None, dmp_weights: int = 20, push_force=(20.0, 60.0),
                 push_duration=(0.2, 0.6), push_link: str = "hand", slip_fraction=(0.1, 0.5),
                 misgrasp_shift=(0.5, 0.8), misgrasp_overlap=(0.006, 0.012), anomaly_window=(0.15, 0.75), rotational_stiffness: float = 30.0):
        self._store_params(locals())

    def _validate_extra(self) -> None:
        if self.anomaly_window[1] > 1.0:
            raise ConfigError("kitting: anomaly_window must lie within [0, 1] (fractions of a movement)")

    # -- geometry --------------------------------------------------------------------------
    def _grasp_height(self, obj) -> float:
        """Height of the grasp point above the object's bottom, m: the pads' centre 10 mm
        above the object's middle, the finger tips (14 mm further down) clear of the table."""
        h = 2 * _half_height(obj)
        return min(h / 2 + 0.01, h - 0.012)

    def _waypoints(self, obj, slot, pick_xy, yaw, grasp_shift=(0.0, 0.0)):
        """Home, pre-pick, pick, pre-place, place (x, y, z, yaw) of the grasp point."""
        zt = self.table_height
        gh = self._grasp_height(obj) + grasp_shift[1]
        c, s = math.cos(yaw), math.sin(yaw)
        px, py = pick_xy[0] + c * grasp_shift[0], pick_xy[1] + s * grasp_shift[0]
        pick = np.array([px, py, zt + gh, yaw])
        pre_pick = pick + (0.0, 0.0, self.approach_height, 0.0)
        cx, cy = self.container_position
        sx, sy = SLOTS[slot]
        floor = zt + WALL
        place = np.array([cx + sx, cy + sy, floor + self.place_gap + gh, 0.0])
        pre_place = place.copy()
        pre_place[2] = floor + CONTAINER[2] + self.container_clearance + gh
        home = np.array(tuple(self.home_position) + (0.0,))
        return home, pre_pick, pick, pre_place, place

    def demonstrations(self) -> dict:
        """The one demonstration of each movement: {movement: (t s, Y (n, 4))}, shown
        in the nominal scene (the demonstration object ``DEMO_OBJECT`` at
        ``pick_position``, yaw 0, into its slot) in ``movement_time`` s."""
        i = [o["name"] for o in OBJECTS].index(DEMO_OBJECT)
        home, pre_pick, pick, pre_place, place = self._waypoints(OBJECTS[i], i, self.pick_position, 0.0)
        ends = {3: (home, pre_pick), 4: (pre_pick, pick), 5: (pick, pre_pick), 7: (pre_pick, pre_place),
                8: (pre_place, place), 9: (place, pre_place)}
        return {m: demonstration(m, a, b, self.movement_time, self.lift) for m, (a, b) in ends.items()}

    # -- run ----------------------------------------------------------------------------
    def run(self, robot: Robot, backend: Backend, outcome: str, seed: int) -> Trial:
        self.check_run(robot, backend, outcome)
        from movement_primitives.dmp import DMP  # the maintained DMP library (pyproject dependency)

        rng = np.random.default_rng(seed)
        # -- nominal variations, in a fixed order
        i_obj = int(rng.integers(len(OBJECTS))) if self.object is None else \
            [o["name"] for o in OBJECTS].index(self.object)
        obj = OBJECTS[i_obj]
        off = rng.uniform(-self.placement_offset, self.placement_offset, 2)
        yaw = float(rng.uniform(-self.placement_yaw, self.placement_yaw))
        durations = self.movement_time * (1.0 + rng.uniform(-self.timing_jitter, self.timing_jitter, 6))
        # -- the anomaly's draws (always drawn, so the nominal draws are the same for every outcome)
        any_mov = int(rng.integers(6))
        carry_mov = int(rng.integers(2))  # 0: movement 7, 1: movement 8
        frac = float(rng.uniform(*self.anomaly_window))
        push_mag = float(rng.uniform(*self.push_force))
        push_len = float(rng.uniform(*self.push_duration))
        d = rng.normal(size=3)
        push_dir = d / np.linalg.norm(d)
        slip_frac = float(rng.uniform(*self.slip_fraction))
        mis_shift = float(rng.uniform(*self.misgrasp_shift)) * (1.0 if rng.random() < 0.5 else -1.0)
        mis_overlap = float(rng.uniform(*self.misgrasp_overlap))
        noise_seed = int(rng.integers(2**31))

        pick_xy = np.asarray(self.pick_position, float) + off
        shift = (0.0, 0.0)
        if outcome == "misgrasp":
            # too high, the pads overlapping the object's top by mis_overlap only, and (boxes)
            # off-centre along the pads; a cylinder's chord off its axis would be narrower
            # than the closing fingers, so it is caught high only
            up = 2 * _half_height(obj) - mis_overlap + robot.pad_size[1] / 2 - self._grasp_height(obj)
            shift = (mis_shift * obj["size"][0] if obj["shape"] == "box" else 0.0, up)
        home, pre_pick, pick, pre_place, place = self._waypoints(obj, i_obj, pick_xy, yaw, shift)
        goals = {3: pre_pick, 4: pick, 5: pre_pick, 7: pre_place, 8: place, 9: pre_place}
        dwell = {5: self.grasp_dwell, 9: self.release_dwell}

        # -- the set-point schedule: one DMP per movement, each from the previous end
        T_all, Y_all, Yd_all, segments = [], [], [], []
        t0, y = 0.0, home.copy()
        demos = self.demonstrations()
        for m, T_m in zip(MOVEMENTS, durations):
            seg0 = t0
            if m in dwell:
                n_d = int(round(dwell[m] / _DMP_DT))
                T_all.append(t0 + np.arange(n_d) * _DMP_DT)
                Y_all.append(np.repeat(y[None], n_d, axis=0))
                Yd_all.append(np.zeros((n_d, 4)))
                t0 += n_d * _DMP_DT
            # learnt from the one demonstration (at the nominal time), run at this trial's
            # execution time from where the last movement ended to this trial's goal
            dmp = DMP(4, execution_time=self.movement_time, dt=_DMP_DT, n_weights_per_dim=self.dmp_weights)
            dmp.imitate(*demos[m])
            dmp.execution_time_ = float(T_m)
            dmp.configure(start_y=y, goal_y=goals[m])
            T, Y = dmp.open_loop()
            Yd = np.gradient(Y, T, axis=0)
            T_all.append(t0 + T)
            Y_all.append(Y)
            Yd_all.append(Yd)
            t0 += T[-1] + _DMP_DT
            y = Y[-1].copy()
            segments.append([m, float(seg0), float(t0)])
        T_all, Y_all, Yd_all = np.concatenate(T_all), np.concatenate(Y_all), np.concatenate(Yd_all)
        seg = {m: (a, b) for m, a, b in segments}

        with backend.create(robot, seed=seed) as sim:
            model = sim.model
            start = np.concatenate((home[:3], _yaw_quat(home[3])))
            q0 = reach(model, start, np.asarray(robot.home, float), robot, "kitting", home[:3], "home_position")
            sim.reset(q0)
            w_max = 2 * robot.finger_max
            sim.set_gripper(0.0)
            gap0 = float(np.linalg.norm(sim.pose("pad_left")[:3] - sim.pose("pad_right")[:3]))
            sim.set_gripper(w_max)
            grip = robot.grasp_force if self.grip_force is None else float(self.grip_force)
            hw = _half_width(obj)
            close_w = max(0.0, 2 * hw - 0.001 - gap0)
            # -- scene: table, container, object
            zt = self.table_height
            sim.add_box((0.35, 0.6, 0.02), (0.65, -0.45, zt - 0.02, 0.0, 0.0, 0.0, 1.0), friction=0.5)
            # the floor (0.72 m below the table top), where a dropped object ends
            sim.add_box((1.5, 1.5, 0.02), (0.65, -0.45, zt - 0.74, 0.0, 0.0, 0.0, 1.0), friction=0.5)
            cx, cy = self.container_position
            self._add_container(sim, cx, cy, zt)
            body = None
            if outcome != "no_object":
                pose = (pick_xy[0], pick_xy[1], zt + _half_height(obj), 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
                if obj["shape"] == "box":
                    body = sim.add_box(obj["size"], pose, mass=obj["mass"], friction=obj["friction"])
                else:
                    body = sim.add_cylinder(obj["size"][0], 2 * obj["size"][1], pose, mass=obj["mass"],
                                            friction=obj["friction"])
            t_close, t_open = seg[5][0], seg[9][0]
            events = [(t_close, close_w, grip), (t_open, w_max, grip)]
            push, probe, onset = None, None, None
            m_slip = None
            if outcome == "human_collision":
                m = MOVEMENTS[any_mov]
                a, b = seg[m]
                t_p = a + frac * (b - a)
                push = (t_p, t_p + push_len, push_mag * push_dir, self.push_link)
                onset = t_p
            elif outcome == "slip":
                m_slip = (7, 8)[carry_mov]
                a, b = seg[m_slip]
                onset = a + frac * (b - a)
                need = obj["mass"] * 9.81 / (2 * obj["friction"])  # N per finger the object's own coefficient needs
                events.append((onset, close_w, slip_frac * need))
            elif outcome in ("no_object", "misgrasp"):
                onset = t_close
            if outcome == "object_collision":
                probe = self._add_obstacle(sim, (7, 8)[carry_mov], seg, T_all, Y_all, frac, obj, zt, place)
            skill = _KittingSkill(sim, T_all, Y_all, Yd_all, home, events, push, probe, body,
                                  (seg[5][0], seg[9][0] + self.release_dwell), ("pad_left", "pad_right"))
            rec = ctl = CartesianImpedance(robot, model, q0, stiffness=(robot.cart_stiffness_trans, self.rotational_stiffness))
            rec = rollout(sim, robot, ctl, skill, settle_time=self.settle_time,
                          duration=float(T_all[-1]))
            final = None if body is None else sim.body_pose(body)
            obstacle = None if probe is None else [float(x) for x in sim.body_pose(probe)[:3]]
            t_rec, signals = trial_signals(rec, robot, model, np.random.default_rng(noise_seed))
            meta = skill_meta(self, robot, backend.plugin_name, outcome, seed,
                              [[f"movement_{m}", a] for m, a, _ in segments], model)
        movement = np.zeros((len(t_rec), 1))
        for m, a, b in segments:
            movement[(t_rec >= a - 1e-9) & (t_rec < b - 1e-9)] = m
        movement[t_rec >= segments[-1][2] - 1e-9] = segments[-1][0]
        signals["movement"] = movement
        if outcome == "object_collision":
            onset = skill.onset
        slot_xy = np.array(self.container_position) + SLOTS[i_obj]
        meta.update({
            "anomaly": None if outcome == "success" else outcome,
            "segments": segments,
            "object": obj["name"], "object_mass": obj["mass"], "object_friction": obj["friction"],
            "placement_offset": [float(x) for x in off], "placement_yaw": yaw,
            "timing": [float(x) for x in durations],
            "object_final_position": None if final is None else [float(x) for x in final[:3]],
            "slot_position": [float(x) for x in slot_xy],
        })
        meta.update(self._grasp_meta(skill, seg))
        if push is not None:
            meta["push"] = {"force": [float(x) for x in push[2]], "t0": push[0], "t1": push[1], "link": push[3]}
        if m_slip is not None:
            meta["slip_movement"] = m_slip
        if outcome == "misgrasp":
            meta["grasp_shift"] = [float(shift[0]), float(shift[1])]  # m, along the pads and up
        if obstacle is not None:
            meta["obstacle"] = {"movement": (7, 8)[carry_mov], "position": obstacle}
        label = outcome
        if outcome == "success":
            placed = (final is not None and np.linalg.norm(final[:2] - slot_xy) < 0.03
                      and final[2] < zt + CONTAINER[2] / 2)
            if not placed:
                label = UNACHIEVED
                meta["requested"] = outcome
        if outcome == "slip" and not (meta["object_slide"] or 0.0) > 0.01:
            label = UNACHIEVED  # the loosened grip still held it
            meta["requested"] = outcome
        if outcome == "object_collision" and onset is None:
            label = UNACHIEVED  # the obstacle was never touched
            meta["requested"] = outcome
        return Trial(t=t_rec, signals=signals, label=label, onset=onset if label not in ("success", UNACHIEVED) else None,
                     meta=meta)

    def _grasp_meta(self, skill, seg) -> dict:
        """meta 'pad_force_carry' (N, both pads, mean over movement 7: the engine's
        contact forces on the pads), 'object_slide' (m, the largest displacement of the
        object in the hand from its place at the end of the grasp dwell, up to the
        release) and 'object_tilt' (rad, the largest rotation in the hand over that time);
        the last two None without an object."""
        F = np.array(skill.pad_force)
        a, b = seg[7]
        carry = (F[:, 0] >= a) & (F[:, 0] < b)
        out = {"pad_force_carry": float(F[carry, 1].mean()), "object_slide": None, "object_tilt": None}
        if skill.in_hand:
            H = np.array(skill.in_hand)
            ref = H[np.argmin(np.abs(H[:, 0] - (seg[5][0] + self.grasp_dwell)))]
            held = (H[:, 0] >= ref[0]) & (H[:, 0] < seg[9][0])
            out["object_slide"] = float(np.linalg.norm(H[held, 1:4] - ref[1:4], axis=1).max())
            R0 = ref[4:].reshape(3, 3)
            cos = (np.einsum("ij,nij->n", R0, H[held, 4:].reshape(-1, 3, 3)) - 1.0) / 2.0  # trace(R0^T R) = 1 + 2 cos
            out["object_tilt"] = float(np.arccos(np.clip(cos, -1.0, 1.0)).max())
        return out

    def _add_container(self, sim, cx, cy, zt):
        """The open container: floor and four walls (static boxes), inner size CONTAINER."""
        lx, ly, lz = CONTAINER
        w = WALL
        q = (0.0, 0.0, 0.0, 1.0)
        sim.add_box((lx / 2 + w, ly / 2 + w, w / 2), (cx, cy, zt + w / 2) + q, friction=0.5)
        zc = zt + w + lz / 2
        for sx in (-1, 1):
            sim.add_box((w / 2, ly / 2 + w, lz / 2), (cx + sx * (lx / 2 + w / 2), cy, zc) + q, friction=0.5)
        for sy in (-1, 1):
            sim.add_box((lx / 2, w / 2, lz / 2), (cx, cy + sy * (ly / 2 + w / 2), zc) + q, friction=0.5)

    def _add_obstacle(self, sim, movement, seg, T, Y, frac, obj, zt, place):
        """A static obstacle in the path of ``movement`` (7: a 40 x 40 mm column on the
        table reaching 2 cm up the carried object's side where the set-point has moved
        0.12 m + ``frac`` of the rest but 0.12 m of the transfer's horizontal distance,
        clear of the other movements (within 0.12 m of the pick they passed it); 8: a box left in the slot, its top ``frac`` of the way down the
        object's descent). Both float 1 mm above their support, so that their first
        contact is the robot's or the object's. Returns its body."""
        a, b = seg[movement]
        q = (0.0, 0.0, 0.0, 1.0)
        inside = (T >= a) & (T < b)
        Ym = Y[inside]
        if movement == 7:
            d = np.linalg.norm(Ym[:, :2] - Ym[0, :2], axis=1)
            k = int(np.argmax(d >= 0.12 + frac * max(0.0, d[-1] - 0.24)))
            x, y, z = Ym[k, :3]
            top = z - self._grasp_height(obj) + 0.02
            h = max(0.01, top - zt)
            return sim.add_box((0.02, 0.02, h / 2), (x, y, zt + 0.001 + h / 2) + q, friction=0.5)
        bottom = Ym[0, 2] - self._grasp_height(obj)  # the carried object's bottom at Pre-place
        floor = zt + WALL
        top = floor + self.place_gap + (1.0 - frac) * (bottom - floor - self.place_gap)
        h = max(0.01, top - floor)
        return sim.add_box((0.03, 0.03, h / 2), (place[0], place[1], floor + 0.001 + h / 2) + q, friction=0.5)
