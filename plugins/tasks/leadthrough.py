"""Lead-through data of the Softbot paper: a rigid servo arm moves about a region in
front of it and rests there, while a simulated person pushes its flange in one of ten
directions of the flange frame; every sample is labelled with the push's direction.

Skill
    The arm is held by the joint position servo (``framework.control.JointServo``: the
    stiff joint-space PD of the robot's ``servo_bandwidth`` with the model's bias
    feed-forward, torques clipped at ``tau_max``). Its set-point runs through a random
    sequence of *moves* and *rests* within ``region`` (a box in B, m), the flange "facing
    out": the flange z axis along +x_B, tilted down by ``pitch`` (rad; None: 0, the
    Franka 0.6, ``DEFAULT_PITCH``) and turned about
    itself by a random roll within +-``roll`` (rad) per waypoint. A move goes to a random
    point of the box: inverse kinematics on the model (``framework.control.solve_ik``,
    within the joint limits, continued from the previous waypoint), then joint-space
    minimum-jerk (quintic) interpolation whose duration keeps every joint below
    ``joint_speed`` (rad/s) and the flange below ``speed`` (m/s; bounded through the
    path's largest |dp/du| on 16 model samples) and is at least ``move_time[0]`` s, at
    most ``move_time[1]`` s where the speed limits allow. After a move the arm rests for
    a time drawn from ``rest_time`` (s) with probability ``rest_probability``, else the
    next move starts at once. The trial starts at the region's centre
    (``start_posture``) and lasts ``duration`` s.

    Pushes, independent of the motion (so they fall both on moves and on rests): after a
    gap drawn from ``push_gap`` (s), a push of peak force drawn from [``force_min``,
    ``force_max``] N in one of the ten directions (``DIRECTIONS``, uniform) rises in a
    time drawn from ``push_ramp`` (s, minimum jerk), holds for one from ``push_hold`` and
    falls in one from ``push_ramp`` (``push_profile``). The force is applied every
    control cycle through the engine (``Sim.apply_external_force`` at the end effector,
    the TX90's flange), its direction turned from E into B with the flange orientation
    measured at that cycle: the arm gives way only by the servo's compliance and the
    push shows in the motor torques.

    Robots: the rigid servo arms tx90, ur5e and franka, on a table (PR2 and Baxter, compliant
    arms, are refused; so are other mountings).

Outcomes
    success   the only one: a lead-through session has no failure (onset None).

Signals (at ``sample_rate`` Hz, t from the start of the first move)
    The robot's own (tx90: q, dq, tau (motor torque, with the drive friction of the
    TX90 model), pose_B_E, twist_B at its 25 Hz stream; a robot streaming faster, the
    Franka at 1 kHz, the UR5e at 500 Hz, is decimated to ``sample_rate``) and
    settled  (N, 1) 0/1: the Stäubli "settled" flag: the commanded trajectory is at rest
             (a rest, or the standstill) and every joint speed of ``dq`` is below
             ``settle_speed`` (rad/s).
    push_E   (N, 3) the force applied in the cycle of the sample, in the flange axes E,
             N: ground truth, never a classifier input. It acts during that cycle's
             step, after the sample's state and torque were taken: the torques answer
             it from the next control cycle on.
    Per-sample labels (``Trial.sample_labels``, ``meta['classes'] = list(CLASSES)``):
    the push's class (1..10) while its magnitude is at least ``label_threshold`` N,
    else 0 ("none"). meta also lists the ``pushes`` (t0, rise, hold, fall, peak N,
    class) and the ``segments`` ([kind, t0, t1]).

Source
    Softbot paper (Sec. III-A): a Stäubli TX90 under its stiff position servo streaming
    at 25 Hz; random trajectories within a 3D region in front of it, flange facing out,
    and rests at points of it; a person pushes one of six buttons of a tool on the
    flange (four in the flange plane, two along its axis), also rotated 45 degrees in
    the plane: ten directions in E; pushes from a light touch to a firm push, of varying
    duration, rise and fall; 747,000 samples in all. Not from the paper, estimates:
    the region (0.4-0.6, -0.2-0.2, 0.35-0.65 m: reachable facing out by the TX90 and the
    UR5e level, by the Franka tilted down 0.6 rad), the force range 5-50 N (a
    fingertip touch to a firm push of the hand), the ramps 0.1-0.5 s, holds 0.3-2 s,
    gaps 0.5-3 s, rests 0.5-4 s, speed limits 0.25 m/s and 1 rad/s, ``settle_speed``
    0.01 rad/s (about 0.6 deg/s, well above the give of the servo under a push ramp,
    below any move but its first and last instants), the label threshold 2 N.
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from framework.control import JointServo, JointTarget, Skill, rollout, skill_meta, solve_ik, trial_signals
from framework.errors import ConfigError, UnsupportedError
from framework.geometry import matrix_to_quat, min_jerk, quat_to_matrix, rot_error
from framework.interfaces import Backend, Robot, Task
from framework.params import in_range, non_negative, optional, positive
from framework.trial import Trial

#: the per-sample classes: no push, then the ten push directions in the flange frame E
CLASSES = ("none", "+x", "-x", "+y", "-y", "+x+y", "+x-y", "-x+y", "-x-y", "+z", "-z")
_R2 = 1.0 / math.sqrt(2.0)
#: (10, 3) unit vectors in E of classes 1..10 (row i is class i + 1); diagonals normalised
DIRECTIONS = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (_R2, _R2, 0), (_R2, -_R2, 0),
                       (-_R2, _R2, 0), (-_R2, -_R2, 0), (0, 0, 1), (0, 0, -1)], float)
DIRECTIONS.setflags(write=False)

#: the region's default box in B, m: (x_min, y_min, z_min, x_max, y_max, z_max)
DEFAULT_REGION = (0.4, -0.2, 0.35, 0.6, 0.2, 0.65)
#: the flange's tilt below level (rad) where ``pitch`` is None, by robot (else 0): the
#: Franka's wrist (joint 6 <= 3.82 rad) cannot hold its hand level facing out in the
#: default region, tilted down by 0.6 rad it can (measured with solve_ik)
DEFAULT_PITCH = {"franka": 0.6}
#: rotation of the flange facing out: z_E along +x_B, x_E along +z_B, y_E along -y_B
R_OUT = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
#: IK tolerances of a waypoint: m and rad
_TOL_POS, _TOL_ROT = 1e-3, 1e-2
#: the waypoints' IK (framework.control.solve_ik): converged well inside the tolerances
#: above; iterating to solve_ik's default 1e-10 took 40 % of a trial's time
_IK = {"tol": 1e-7, "iters": 100}


def push_profile(t, t0: float, rise: float, hold: float, fall: float, peak: float):
    """Magnitude (N) at times ``t`` (s, float or array) of one push starting at ``t0``:
    a minimum-jerk rise to ``peak`` N in ``rise`` s, ``hold`` s at the peak, a
    minimum-jerk fall to 0 in ``fall`` s; 0 before and after."""
    t = np.asarray(t, float)
    up = min_jerk((t - t0) / rise)
    down = 1.0 - min_jerk((t - t0 - rise - hold) / fall)
    f = peak * np.where(t < t0 + rise, up, down)
    f = np.where((t <= t0) | (t >= t0 + rise + hold + fall), 0.0, f)
    return float(f) if f.ndim == 0 else f


def facing_out(pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """Quaternion (x, y, z, w) in B of the flange facing out: z_E along +x_B tilted down
    by ``pitch`` rad (about y_B), turned by ``roll`` rad about z_E."""
    c, s = math.cos(pitch), math.sin(pitch)
    Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    c, s = math.cos(roll), math.sin(roll)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return matrix_to_quat(Ry @ R_OUT @ Rz)


def _miss(model, q, pose) -> tuple[float, float]:
    f = model.fk(q)
    return float(np.linalg.norm(f[:3] - pose[:3])), float(np.linalg.norm(rot_error(pose[3:], f[3:])))


def start_posture(robot, model, region=DEFAULT_REGION, pitch: float = 0.0, limits=None) -> np.ndarray:
    """The home posture of a lead-through (rad): the model's end effector (the TX90's
    flange) at the centre of ``region`` ((x_min, y_min, z_min, x_max, y_max, z_max), m in
    B) facing out (``facing_out(pitch)``), by IK on ``model`` from ``robot.home`` within
    ``limits`` ((lower, upper) rad, e.g. ``sim.arm_joint_limits()``; None: unbounded).
    A robot that cannot get there (1 mm, 0.01 rad) is refused with UnsupportedError
    naming ``task.region`` and ``task.pitch``."""
    box = np.asarray(region, float)
    pose = np.concatenate(((box[:3] + box[3:]) / 2, facing_out(pitch)))
    home = np.asarray(robot.home, float)
    q = solve_ik(model, pose, home, home, limits=limits, via=(0.25, 0.5, 0.75))
    dp, dr = _miss(model, q, pose)
    if dp > _TOL_POS or dr > _TOL_ROT:
        raise UnsupportedError(
            f"robot {robot.plugin_name!r} cannot face out at the centre of the lead-through region "
            f"{np.round(pose[:3], 3).tolist()} m (base frame, pitch {pitch:g} rad): {dp * 1000:.1f} mm, "
            f"{dr:.3f} rad away at best; set task.region or task.pitch (tilt down, rad)")
    return q


def _pair(v) -> str | None:
    ok = (isinstance(v, (list, tuple)) and len(v) == 2
          and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v))
    if ok and 0 < v[0] <= v[1]:
        return None
    return "two numbers [min, max] with 0 < min <= max"


def _region(v) -> str | None:
    ok = (isinstance(v, (list, tuple)) and len(v) == 6
          and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v))
    if ok and all(v[i] <= v[i + 3] for i in range(3)):
        return None
    return "six numbers (x_min, y_min, z_min, x_max, y_max, z_max), m in the base frame, each min <= max"


def _dmin_jerk(s):
    """d min_jerk / ds at ``s`` (array, clipped to [0, 1])."""
    s = np.clip(s, 0.0, 1.0)
    return 30.0 * s * s * (1.0 - s) ** 2


def servo_for(robot, model, postures) -> JointServo:
    """The JointServo of ``robot`` (gains on ``model``) for a session visiting
    ``postures`` (rad, the first the start): each joint's gains are the least of
    those JointServo sets at any of them (kp = w^2 M_cc(q) where the model's inertia
    M_cc is smallest), as a drive tuned to stay stable over its whole workspace is.
    Gains set at the start posture alone lose stability where the inertia is much lower
    (measured, TX90 on pybullet, default region: near the base M_11 is half its value
    at the centre and joint 1 chattered at 5 rad/s, saturated, within 3 mrad of its
    set-point)."""
    postures = [np.asarray(q, float) for q in postures]
    return JointServo(robot, model, postures[0], postures=postures[1:])


class _Plan:
    """The set-point schedule and the pushes of one trial, drawn from ``rng``."""

    def __init__(self, task: "LeadThroughTask", robot, model, limits, q0, pitch: float, rng: np.random.Generator):
        self.q0 = q0
        self.segments = []  # (kind, t0, t1, qa, qb)
        box = np.asarray(task.region, float)
        lo, hi = box[:3], box[3:]
        t, q = 0.0, q0
        while t < task.duration:
            for _ in range(20):  # redraw a waypoint the arm cannot reach facing out
                p = rng.uniform(lo, hi)
                pose = np.concatenate((p, facing_out(pitch, rng.uniform(-task.roll, task.roll))))
                qb = solve_ik(model, pose, q, q0, limits=limits, **_IK)
                dp, dr = _miss(model, qb, pose)
                if dp <= _TOL_POS and dr <= _TOL_ROT:
                    break
            else:
                raise UnsupportedError(f"robot {robot.plugin_name!r} cannot reach the lead-through region "
                                       f"{list(task.region)} facing out (20 waypoints in a row missed); "
                                       f"set task.region or task.pitch")
            T = self._move_time(task, model, q, qb, rng)
            self.segments.append(("move", t, t + T, q, qb))
            t, q = t + T, qb
            if t < task.duration and rng.random() < task.rest_probability:
                T = rng.uniform(*task.rest_time)
                self.segments.append(("rest", t, t + T, q, q))
                t += T
        self.pushes = []  # (t0, rise, hold, fall, peak, class)
        t = rng.uniform(*task.push_gap)
        while t < task.duration:
            rise, hold, fall = rng.uniform(*task.push_ramp), rng.uniform(*task.push_hold), rng.uniform(*task.push_ramp)
            peak, cls = rng.uniform(task.force_min, task.force_max), int(rng.integers(1, len(CLASSES)))
            self.pushes.append((t, rise, hold, fall, peak, cls))
            t += rise + hold + fall + rng.uniform(*task.push_gap)

    def postures(self) -> list:
        """The start posture and every waypoint (rad)."""
        return [self.q0] + [qb for kind, t0, t1, qa, qb in self.segments if kind == "move"]

    @staticmethod
    def _move_time(task, model, qa, qb, rng) -> float:
        """Duration (s) of the minimum-jerk move qa -> qb within the speed limits (its
        peak rate is 1.875 / T of the path parameter)."""
        dq = qb - qa
        u = np.linspace(0.0, 1.0, 17)
        P = np.array([model.fk(qa + x * dq)[:3] for x in u])
        dpdu = float(np.max(np.linalg.norm(np.diff(P, axis=0), axis=1)) * (len(u) - 1))
        T_min = 1.875 * max(float(np.max(np.abs(dq))) / task.joint_speed, dpdu / task.speed)
        return max(T_min, rng.uniform(*task.move_time))

    def arrays(self, t: np.ndarray):
        """Per cycle at times ``t`` (s): joint set-points Q (n, dof) and their rates DQ,
        the commanded rest flag (n,) bool, the push magnitude (n,) N and class (n,)."""
        n, dof = len(t), len(self.q0)
        Q, DQ = np.tile(self.q0, (n, 1)), np.zeros((n, dof))
        rest = np.ones(n, bool)
        for kind, t0, t1, qa, qb in self.segments:
            i = np.nonzero((t >= t0) & (t < t1))[0]
            if kind == "move":
                s = (t[i] - t0) / (t1 - t0)
                Q[i] = qa + np.outer(min_jerk(s), qb - qa)
                DQ[i] = np.outer(_dmin_jerk(s) / (t1 - t0), qb - qa)
                rest[i] = False
            else:
                Q[i] = qa
        if self.segments:  # after the last segment: hold its end
            last = self.segments[-1]
            Q[t >= last[2]] = last[4]
        mag, cls = np.zeros(n), np.zeros(n, np.int64)
        for t0, rise, hold, fall, peak, c in self.pushes:
            i = np.nonzero((t > t0) & (t < t0 + rise + hold + fall))[0]
            mag[i] = push_profile(t[i], t0, rise, hold, fall, peak)
            cls[i] = c
        return np.ascontiguousarray(Q), np.ascontiguousarray(DQ), rest, mag, cls


class _Lead(Skill):
    """Hands out the planned joint set-points and applies the push of each cycle."""

    def __init__(self, sim, plan: _Plan, duration: float):
        self.sim, self.plan, self.duration = sim, plan, duration
        self.phases = [[kind, float(t0)] for kind, t0, *_ in plan.segments]
        self.target = JointTarget(plan.q0.copy(), np.zeros(len(plan.q0)))

    def prepare(self, t) -> None:
        self.t = t
        self.Q, self.DQ, self.rest, self.mag, self.cls = self.plan.arrays(t)
        self.dirs = np.vstack((np.zeros(3), DIRECTIONS))  # row = class

    def command(self, k, t, state):
        target = self.target
        target.q, target.dq = self.Q[k], self.DQ[k]
        m = self.mag[k]
        if m > 0.0:  # the push of this cycle, from E into the world through the measured flange pose
            self.sim.apply_external_force(quat_to_matrix(state.pose[3:]) @ (self.dirs[self.cls[k]] * m))
        return target


class LeadThroughTask(Task):
    __doc__ = __doc__

    plugin_name: ClassVar[str] = "leadthrough"
    #: 1: the servo's gains bounded by its coupled modes' damping step (framework.control.servo)
    version: ClassVar[int] = 1
    outcomes: ClassVar[tuple[str, ...]] = ("success",)
    #: rigid servo arms with joint torques the servo holds (PR2 and Baxter are compliant arms)
    robots: ClassVar[tuple[str, ...]] = ("tx90", "ur5e", "franka")
    backends: ClassVar[tuple[str, ...]] = ("pybullet", "mujoco", "drake")
    signals: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "settled", "push_E")
    adds: ClassVar[tuple[str, ...]] = ("settled", "push_E")

    param_rules = {"duration": positive, "sample_rate": positive, "force_min": positive, "force_max": positive,
                   "label_threshold": positive, "speed": positive, "joint_speed": positive,
                   "settle_speed": positive, "settle_time": non_negative, "pitch": optional(in_range(-1.2, 1.2)),
                   "roll": in_range(0.0, math.pi), "rest_probability": in_range(0.0, 1.0), "region": _region}
    param_rules.update({name: _pair for name in ("move_time", "rest_time", "push_ramp", "push_hold", "push_gap")})

    def __init__(self, duration: float = 60.0, sample_rate: float = 25.0, region: tuple = DEFAULT_REGION,
                 pitch: float | None = None, roll: float = 0.3, speed: float = 0.25, joint_speed: float = 1.0,
                 move_time: tuple = (0.8, 3.0), rest_probability: float = 0.5, rest_time: tuple = (0.5, 4.0),
                 force_min: float = 5.0, force_max: float = 50.0, push_ramp: tuple = (0.1, 0.5),
                 push_hold: tuple = (0.3, 2.0), push_gap: tuple = (0.5, 3.0), label_threshold: float = 2.0,
                 settle_speed: float = 0.01, settle_time: float = 0.2):
        self._store_params(locals())

    def _validate_extra(self) -> None:
        if self.force_min > self.force_max:
            raise ConfigError(f"leadthrough: force_min={self.force_min!r} > force_max={self.force_max!r}; "
                              "allowed: force_min <= force_max (N)")
        if self.label_threshold >= self.force_min:
            raise ConfigError(f"leadthrough: label_threshold={self.label_threshold!r} is invalid; allowed: "
                              f"below force_min={self.force_min!r} N (every push must reach it)")

    def check_supported(self, robot: Robot, backend: Backend) -> None:
        super().check_supported(robot, backend)
        if robot.mounting != "table":  # the region and the facing-out pose are set in B = W
            raise UnsupportedError(f"task 'leadthrough' needs the robot on a table (its region is in the base "
                                   f"frame, which is the world's there); robot {robot.plugin_name!r} has "
                                   f"mounting={robot.mounting!r}")
        rate = self.stream_rate(robot)
        m = rate / self.sample_rate
        if m < 1 - 1e-9 or abs(m - round(m)) > 1e-9:
            raise UnsupportedError(f"task 'leadthrough': sample_rate={self.sample_rate!r} Hz does not divide robot "
                                   f"{robot.plugin_name!r}'s stream rate {rate:g} Hz; allowed: {rate:g} Hz divided "
                                   "by a whole number")

    def pitch_for(self, robot) -> float:
        """The flange's tilt below level (rad) on ``robot``: ``pitch``, or where it is
        None the robot's ``DEFAULT_PITCH`` (0 for the TX90 and the UR5e)."""
        return float(DEFAULT_PITCH.get(robot.plugin_name, 0.0) if self.pitch is None else self.pitch)

    @staticmethod
    def stream_rate(robot) -> float:
        """The rate (Hz) of ``robot``'s signals: its ``stream_rate`` where it has one, else
        its control rate."""
        return float(getattr(robot, "stream_rate", robot.control_rate))

    def run(self, robot: Robot, backend: Backend, outcome: str, seed: int) -> Trial:
        self.check_run(robot, backend, outcome)
        rng = np.random.default_rng(seed)
        plan_seed, noise_seed = (int(x) for x in rng.integers(2**31, size=2))
        with backend.create(robot, seed=seed) as sim:
            limits = sim.arm_joint_limits()
            pitch = self.pitch_for(robot)
            q0 = start_posture(robot, sim.model, self.region, pitch, limits)
            plan = _Plan(self, robot, sim.model, limits, q0, pitch, np.random.default_rng(plan_seed))
            sim.reset(q0)
            skill = _Lead(sim, plan, self.duration)
            rec = rollout(sim, robot, servo_for(robot, sim.model, plan.postures()), skill,
                          settle_time=self.settle_time, duration=self.duration)
            t, signals = trial_signals(rec, robot, sim.model, np.random.default_rng(noise_seed))
            meta = skill_meta(self, robot, backend.plugin_name, outcome, seed, skill.phases, sim.model)
        # the cycle of each sample, then every ``step``-th sample (the sample rate)
        step = int(round(self.stream_rate(robot) / self.sample_rate))
        keep = slice(None, None, step)
        t = t[keep]
        signals = {name: a[keep] for name, a in signals.items()}
        k = rec.record.start + np.rint(t / rec.dt).astype(np.int64)
        mag, cls = skill.mag[k], skill.cls[k]
        push_E = skill.dirs[cls] * mag[:, None]
        labels = np.where(mag >= self.label_threshold, cls, 0)
        moving = np.max(np.abs(signals["dq"]), axis=1) >= self.settle_speed
        signals["settled"] = (skill.rest[k] & ~moving).astype(float)[:, None]
        signals["push_E"] = push_E
        meta.update({
            "classes": list(CLASSES), "sample_rate": float(self.sample_rate),
            "region": [float(x) for x in self.region], "pitch": pitch, "start_posture": [float(x) for x in q0],
            "segments": [[kind, float(t0), float(t1)] for kind, t0, t1, *_ in plan.segments],
            "pushes": [[float(a), float(b), float(c), float(d), float(e), int(f)] for a, b, c, d, e, f in plan.pushes],
        })
        return Trial(t=t - t[0], signals=signals, label=outcome, onset=None, meta=meta, sample_labels=labels)
