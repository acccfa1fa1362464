"""Online lead-through of the Softbot paper (Sec. IV-B/C): a person pushes the flange of
a rigid servo arm, the trained classifier reads the push from the stream of the robot's
own signals (no force sensor), and the robot moves along the pushed direction.

Each streamed sample (the robot's stream rate, 25 Hz on the TX90) inside the control
loop (``framework.control.rollout`` under the ``JointServo``):

1. the sample the robot's controller reports: its ``signals`` (motor torques with
   friction and noise, joint angles, flange pose and speed) of this cycle, and the
   ``settled`` flag (the command at rest and every joint slower than the task's
   ``settle_speed``, as the ``leadthrough`` trials have it). Each sample's reading is
   drawn on its own (``robot.signals`` of that one cycle): a robot whose sensor model
   draws a constant offset per trial (the Franka's torque bias, 0.2 N m) gets it redrawn
   every sample, extra noise of that size; the TX90's model has none;
2. the feature's streaming step (``softbot_window``: the 11-step window, restarted on a
   gap) and the classifier's monitor (both nets and the heuristics): a class, "no force"
   or one of the ten flange-frame directions (``leadthrough.CLASSES``);
3. the lead-through law: while the class is a direction d, the flange's set-point moves
   at ``speed`` (m/s) along d turned into B by the flange's orientation now, its
   orientation held, reaching that speed within ``accel`` (m/s^2); otherwise it comes to
   rest at the same deceleration. The joint set-point follows by resolved rates on the
   model (damped least squares; the model's Jacobian and pose renewed every
   ``RATE_EVERY`` cycles). A step that would take a joint within ``margin`` of its
   limit or the flange out of the ``workspace`` box is refused: the robot holds (its
   velocity set to zero at once) and the refusal is recorded with the reason.

The simulated operator (``Operator``) pushes toward a goal position: at each sample it
looks at where the flange was ``reaction`` s ago, and when the goal is farther than
``tolerance`` it pushes, with ``force`` N ramped over ``rise`` s, the button of the
direction closest to the goal (the ten directions of the flange frame); it releases
once the remaining distance along that direction, less what it expects the flange to
coast (the speed it saw times ``reaction`` + ``anticipation`` s), is below half the
tolerance, or the direction no longer points at the goal (cosine below 0.5), then
waits ``pause`` s before the next push. It is a model of a person, not of the paper's
participants.

Sample tasks (the paper's Sec. IV-C): ``lead_to_points`` (lead to each goal in turn:
the final distance, the time taken, the refusals) and ``play_back`` (the poses recorded
at the end of each lead, visited in a given order by joint moves of the servo without
the classifier: the distance of each arrival from its recorded pose).

Units: SI (m, s, N, rad). Frames: B robot base, E flange (``ee``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from framework.control import JointServo, JointTarget, Skill, rollout, solve_ik, standstill_cycles
from framework.errors import ConfigError
from framework.geometry import min_jerk, quat_to_matrix
from framework.interfaces import Recording
from plugins.features.softbot_window import raw_row
from plugins.tasks.leadthrough import DIRECTIONS, facing_out, servo_for, start_posture


#: control cycles between two evaluations of the model's Jacobian and flange pose in the
#: lead-through law (between them J is held and the position integrated: at 0.05 m/s and
#: 1 kHz, 10 cycles move the flange 0.5 mm; the model's fk costs about 70 µs and J 6 µs, as
#: much as the rest of a cycle)
RATE_EVERY = 10


@dataclass
class Operator:
    """A simulated person leading the flange to a goal by pushing it (module docstring)."""

    force: float = 25.0  # N, the push's plateau
    rise: float = 0.15  # s, ramp up and down
    tolerance: float = 0.01  # m, close enough
    reaction: float = 0.25  # s, how old the position the operator acts on is
    pause: float = 0.4  # s, between two pushes
    anticipation: float = 0.5  # s, how far ahead the operator judges the flange's coasting

    def __post_init__(self):
        self.goal = None
        self._d, self._pushed, self._level, self._since = 0, 0, 0.0, -np.inf
        self._seen: list[tuple[float, np.ndarray]] = []

    def set_goal(self, goal) -> None:
        """A new goal, and a new lead: its clock starts at 0, so what the operator saw
        in the previous lead is forgotten (kept, its later time stamps held the stale
        positions in view until the new clock passed them) and the hands start off."""
        self.goal = np.asarray(goal, float)
        self._d, self._pushed, self._level, self._since = 0, 0, 0.0, -np.inf
        self._seen = []

    def step(self, t: float, p: np.ndarray, R_BE: np.ndarray, dt: float) -> tuple[int, np.ndarray]:
        """(class pushed, force (3,) N in B) for the sample period after ``t``, given the
        flange's position ``p`` (B) and orientation ``R_BE`` now; ``dt`` the period, s."""
        self._seen.append((t, p.copy()))
        while len(self._seen) > 1 and self._seen[1][0] <= t - self.reaction:
            del self._seen[0]
        (t_old, seen), (t_new, newest) = self._seen[0], self._seen[-1]
        to_goal = self.goal - seen
        dist = float(np.linalg.norm(to_goal))
        dirs_B = DIRECTIONS @ R_BE.T  # the ten buttons' directions in B
        if self._d:
            u = dirs_B[self._d - 1]
            # the way still to go along the push, less what the flange will coast: its speed
            # (seen over the reaction time) times the reaction and the anticipation
            v = float(u @ (newest - seen)) / (t_new - t_old) if t_new > t_old else 0.0
            along = float(u @ to_goal) - max(v, 0.0) * (self.reaction + self.anticipation)
            if along < 0.5 * self.tolerance or float(u @ to_goal) < 0.5 * dist:
                self._d, self._since = 0, t
        elif dist > self.tolerance and t - self._since >= self.pause:
            self._d = int(np.argmax(dirs_B @ (to_goal / dist))) + 1
        target = 1.0 if self._d else 0.0
        self._level = min(max(self._level + np.sign(target - self._level) * dt / self.rise, 0.0), 1.0)
        if self._level <= 0.0:
            self._pushed = 0
            return 0, np.zeros(3)
        d = self._d or self._pushed
        self._pushed = d
        return d, self.force * self._level * dirs_B[d - 1]


@dataclass
class LeadLog:
    """Per streamed sample of a lead-through run: time (s), flange position (m, B), the
    operator's push (class and force N, B), the classifier's class, the cost of the
    sample's monitoring step (raw row, window, both nets, heuristics; s of CPU), the
    servo's torque of the sample's cycle before the robot's sensor model (N m), and the
    refusals (time, reason)."""

    t: list = field(default_factory=list)
    position: list = field(default_factory=list)
    pushed: list = field(default_factory=list)
    force: list = field(default_factory=list)
    decided: list = field(default_factory=list)
    cost: list = field(default_factory=list)
    tau: list = field(default_factory=list)
    refusals: list = field(default_factory=list)

    def arrays(self) -> dict:
        return {"t": np.array(self.t), "position": np.array(self.position).reshape(-1, 3),
                "pushed": np.array(self.pushed, int), "force": np.array(self.force).reshape(-1, 3),
                "decided": np.array(self.decided, int), "cost": np.array(self.cost), "tau": np.array(self.tau)}


class _Lead(Skill):
    """The lead-through program of one goal (module docstring): the operator pushes, the
    monitor classifies each streamed sample, the set-point moves along the class's
    direction; the skill ends once the flange is within the operator's tolerance of the
    goal and the robot has settled, or after ``max_time``."""

    def __init__(self, sim, robot, servo, monitor, stream, operator, q0, *, speed, accel, margin, workspace,
                 max_time, rng, log, n_pre, settle_speed, step):
        self.sim, self.robot, self.servo, self.monitor, self.stream = sim, robot, servo, monitor, stream
        self.op, self.speed, self.accel, self.margin = operator, speed, accel, margin
        self.box = np.asarray(workspace, float).reshape(2, 3)
        self.max_time, self.rng, self.log = max_time, rng, log
        self.q_cmd, self.dq_cmd = np.array(q0, float), np.zeros(len(q0))
        self.target = JointTarget(self.q_cmd, self.dq_cmd)
        self.v = np.zeros(3)  # m/s, the flange set-point's velocity (B)
        self.v_goal = np.zeros(3)
        self.lo, self.hi = (np.asarray(x, float) for x in sim.arm_joint_limits())
        self.step_k, self.settle_speed = step, settle_speed
        self.n_pre, self.dt = n_pre, sim.timestep
        self.force = np.zeros(3)
        self.phases = [["lead", 0.0]]
        self.done_at = None
        self._refusing = False
        self._rest_since = None
        self._J, self._JJt, self._p, self._cycle = None, None, None, 0

    def _sample(self, t, state) -> None:
        """The streamed sample at ``t``: what the robot reports, the monitor's class."""
        tau = self.servo.torque(state, self.target)
        self.log.tau.append(tau.copy())
        q, dq = state.q.copy(), state.dq.copy()
        rec = Recording(dt=self.dt, q=q[None], dq=dq[None], tau_cmd=tau[None].copy(), pose=state.pose[None].copy(),
                        jacobian=state.J[None].copy(), calibration=slice(0, 1), record=slice(0, 1))
        sig = self.robot.signals(rec, self.sim.model, self.rng)
        sig.pop("__t__", None)
        settled = float(not self.v.any() and np.max(np.abs(sig["dq"][0])) < self.settle_speed)
        speed = float(np.linalg.norm((state.J @ dq)[:3]))
        c0 = time.process_time()  # the monitoring step: raw row, window, both nets, heuristics
        row = self.stream.update(t, raw_row(sig["tau"][0], sig["q"][0], sig["pose_B_E"][0], settled, speed))
        d = self.monitor.classify(t, row)
        self.log.cost.append(time.process_time() - c0)
        self.log.decided.append(d)
        R = quat_to_matrix(state.pose[3:])
        self.v_goal = self.speed * (R @ DIRECTIONS[d - 1]) if d else np.zeros(3)

    def command(self, k, t, state):
        if t < 0.0:
            return self.target
        j = k - self.n_pre
        p = state.pose[:3]
        sample = j % self.step_k == 0
        if sample:
            R = quat_to_matrix(state.pose[3:])
            pushed, self.force = self.op.step(t, p, R, self.step_k * self.dt)
            self.log.t.append(t), self.log.position.append(p.copy()), self.log.pushed.append(pushed)
            self.log.force.append(self.force.copy())
        # the set-point of this cycle first: the sample reports the torque the servo applies
        # now (a stale set-point would show kp dq dt, at 0.05 m/s 18 N m on the TX90's
        # shoulder, more than a 25 N push's 11 N m); its class steers from the next cycle
        self._move(t)
        if sample:
            self._sample(t, state)
            near = np.linalg.norm(self.op.goal - p) < self.op.tolerance
            if near and not pushed and not self.v.any():
                self._rest_since = t if self._rest_since is None else self._rest_since
                if t - self._rest_since >= 0.2:
                    self.done_at = t
                    return None
            else:
                self._rest_since = None
            if t >= self.max_time:
                return None
        if self.force.any():
            self.sim.apply_external_force(self.force)
        return self.target

    def _move(self, t) -> None:
        """One cycle of the set-point: the velocity towards ``v_goal`` within ``accel``,
        the joints by resolved rates, refused at the limits and the workspace's walls."""
        dv = self.v_goal - self.v
        n = np.linalg.norm(dv)
        a = self.accel * self.dt
        self.v = self.v_goal.copy() if n <= a else self.v + dv * (a / n)
        if not self.v.any():
            self.dq_cmd[:] = 0.0
            return
        self._cycle += 1
        if self._J is None or self._cycle % RATE_EVERY == 0:  # the model's J and pose every few cycles
            model = self.sim.model
            self._J = model.jacobian(self.q_cmd)
            self._JJt = self._J @ self._J.T + 1e-6 * np.eye(6)
            self._p = model.fk(self.q_cmd)[:3]
        twist = np.concatenate((self.v, np.zeros(3)))
        dq = self._J.T @ np.linalg.solve(self._JJt, twist)
        q_next = self.q_cmd + dq * self.dt
        p_next = self._p + self.v * self.dt
        why = None
        near_limit = (q_next < self.lo + self.margin) | (q_next > self.hi - self.margin)
        if near_limit.any():
            i = int(np.argmax(near_limit))
            why = f"joint {i + 1} would come within {self.margin:g} rad of its limit ({q_next[i]:.3f} rad)"
        elif np.any(p_next < self.box[0]) or np.any(p_next > self.box[1]):
            why = f"the flange would leave the workspace box ({np.round(p_next, 3).tolist()} m)"
        if why is not None:
            if not self._refusing:
                self.log.refusals.append((float(t), f"lead-through refused, robot holds: {why}"))
            self._refusing = True
            self.v[:] = 0.0
            self.dq_cmd[:] = 0.0
            return
        self._refusing = False
        self.q_cmd[:] = q_next
        self.dq_cmd[:] = dq
        self._p = p_next


def lead_to_points(sim, robot, classifier, feature, goals, q0, *, operator: Operator | None = None,
                   speed: float = 0.05, accel: float = 0.5, margin: float = 0.05, workspace=None,
                   max_time: float = 60.0, settle_speed: float = 0.01, sample_rate: float = 25.0,
                   servo: JointServo | None = None, seed: int = 0) -> list[dict]:
    """Lead the flange of ``robot`` on ``sim`` from ``q0`` to each of ``goals`` (m, B) in
    turn with the fitted ``classifier`` (a SampleClassifier on ``feature``'s rows, the
    ``softbot_window`` feature with its ``stream``), sampling at ``sample_rate`` Hz (the
    rate the classifier was trained at). ``servo``: the JointServo (default: gains at
    ``q0``; ``leadthrough_servo`` gives the task's); ``workspace`` ((2, 3) m in B, lower
    and upper corner) the box the flange may not leave. One dict per goal: the goal, the
    final position and distance (m), the time taken (s; None if not reached within
    ``max_time``), the refusals, the posture reached (rad) and the run's per-sample log
    (``LeadLog.arrays``, with ``tau_applied``: the torques the rollout applied in the
    sampled cycles, N m; none in the sample that ended the lead)."""
    if speed <= 0 or accel <= 0:
        raise ConfigError(f"lead-through: speed and accel must be positive (got {speed}, {accel})")
    step = int(round(robot.control_rate / sample_rate))
    if step < 1 or abs(step * sample_rate - robot.control_rate) > 1e-6:
        raise ConfigError(f"lead-through: sample_rate={sample_rate!r} Hz must divide robot {robot.plugin_name!r}'s "
                          f"control rate {robot.control_rate:g} Hz")
    box = np.asarray(workspace if workspace is not None else [[-np.inf] * 3, [np.inf] * 3], float).reshape(2, 3)
    rng = np.random.default_rng(seed)
    op = operator or Operator()
    servo = servo or JointServo(robot, sim.model, q0)
    sim.reset(np.asarray(q0, float))
    q_start = np.asarray(q0, float)
    n_pre = standstill_cycles(robot, sim.timestep, 0.0)[0]
    out = []
    for g in goals:
        op.set_goal(g)
        log = LeadLog()
        monitor, stream = classifier.monitor(), feature.stream(rate=sample_rate, dof=robot.dof)
        skill = _Lead(sim, robot, servo, monitor, stream, op, q_start, speed=speed, accel=accel, margin=margin,
                      workspace=box, max_time=max_time, rng=rng, log=log, n_pre=n_pre, settle_speed=settle_speed,
                      step=step)
        rec = rollout(sim, robot, servo, skill, settle_time=0.0)
        applied = rec.tau_cmd[rec.record][::step][:len(log.t)]
        q_start = skill.q_cmd.copy()
        p = np.asarray(log.position[-1]) if log.position else sim.pose()[:3]
        out.append({"goal": np.asarray(g, float), "final": p, "distance": float(np.linalg.norm(p - g)),
                    "time": skill.done_at, "refusals": list(log.refusals), "q": sim.state()[0].copy(),
                    "log": log.arrays() | {"tau_applied": applied}})
    return out


def leadthrough_servo(robot, model, region, pitch: float, limits) -> tuple[np.ndarray, JointServo]:
    """(start posture, JointServo) of an online lead-through in ``region`` (the
    ``leadthrough`` task's box (x_min, y_min, z_min, x_max, y_max, z_max), m in B)
    facing out at ``pitch``: the start posture at the region's centre
    (``leadthrough.start_posture``) and the task's servo (``leadthrough.servo_for``) over
    it and the region's eight corners, so the gains stay stable wherever the operator
    leads the arm."""
    q0 = start_posture(robot, model, region, pitch, limits)
    box = np.asarray(region, float)
    postures = [q0]
    for corner in np.array(np.meshgrid(*zip(box[:3], box[3:]))).reshape(3, -1).T:
        postures.append(solve_ik(model, np.concatenate((corner, facing_out(pitch))), q0, q0, limits=limits,
                                 tol=1e-7, iters=100))
    return q0, servo_for(robot, model, postures)


class _Move(Skill):
    """A joint move of the servo through ``poses`` (rad) in turn, each a min-jerk
    profile of ``move_time`` s followed by ``dwell`` s at rest."""

    def __init__(self, q0, poses, move_time, dwell):
        self.path = [np.asarray(q0, float)] + [np.asarray(p, float) for p in poses]
        self.move_time, self.dwell = move_time, dwell
        self.target = JointTarget(self.path[0].copy(), np.zeros(len(q0)))
        self.phases = [[f"move_{i + 1}", i * (move_time + dwell)] for i in range(len(poses))]
        self.arrivals: list[float] = []

    def command(self, k, t, state):
        if t < 0:
            return self.target
        seg = self.move_time + self.dwell
        i = int(t // seg)
        if i >= len(self.path) - 1:
            return None
        s = min((t - i * seg) / self.move_time, 1.0)
        a, b = self.path[i], self.path[i + 1]
        self.target.q[:] = a + (b - a) * min_jerk(s)
        self.target.dq[:] = 0.0
        return self.target


def play_back(sim, robot, recorded, order, *, move_time: float = 2.0, dwell: float = 0.5) -> dict:
    """Visit the recorded joint postures ``recorded`` (list of (dof,) rad; 1-based
    ``order``) with the servo: per visit the distance (m) of the flange, at the end of
    the dwell, from the flange pose of the recorded posture (the model's fk), and the
    largest such distance."""
    poses = [np.asarray(recorded[i - 1], float) for i in order]
    q0 = np.asarray(sim.state()[0], float)
    servo = JointServo(robot, sim.model, q0)
    skill = _Move(q0, poses, move_time, dwell)
    rec = rollout(sim, robot, servo, skill, settle_time=0.0)
    n0, seg = rec.record.start, int(round((move_time + dwell) / rec.dt))
    errors = []
    for i, q in enumerate(poses):
        k = min(n0 + (i + 1) * seg - 1, len(rec.q) - 1)
        errors.append(float(np.linalg.norm(rec.pose[k, :3] - sim.model.fk(q)[:3])))
    return {"order": list(order), "errors": errors, "max_error": max(errors) if errors else 0.0}
