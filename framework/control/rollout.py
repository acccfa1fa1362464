"""The control loop of a simulated skill, and what turns its recording into a trial.

``rollout`` runs a Skill under a CartesianImpedance controller on a Sim, one control
cycle per physics step (the Sim's ``timestep``, s): the robot first stands still on the
skill's start set-point for ``settle_time`` plus the robot's ``calibration_time`` (the
last ``calibration_time`` of it is the unloaded standstill whose mean the robot's
estimators subtract), then the skill runs from t = 0 until it ends or the cycle budget
is spent. Every cycle it records the true joint state, the commanded torques, the control
point's pose and model Jacobian, the wrench through the robot's force/torque sensor
joint (robots with ``ft_joint``) and the engine's contacts on the robot's tactile pads
(robots with ``pads``), and returns a framework.interfaces.Recording.

Before the loop, ``skill.prepare`` (the times of the cycles). Each cycle, in this order:
the measured state (a Sim with the ``control_state`` hook: the arm state it exposes and
the chain model's pose (or the engine's, where the hook gives it), J and bias in one
compiled call, ``kernel.measure``; otherwise
the Sim's ``control_inputs()`` and the controller's ``read``); ``skill.command(k, t,
state)`` (the skill may act on its scene here: mechanism forces, grasps) returns the
Target or None to end; the controller's torque and the recorded row (one compiled call,
``kernel.act``, with the hook); ``sim.step``; the sensor reads;
``skill.observe(k, t)`` (what the skill's program senses after the step). A run whose
state stops being finite, or whose arm runs into a singular Jacobian, raises
``SimulationDiverged`` naming the time (``trial_signals`` too, for a recording that
passed a singular posture, where the wrench estimate is undefined).

``trial_signals`` and ``skill_meta`` give what every task's Trial carries: the robot's
sensor signals (its own noise and estimation), the wrench in the skill frame S, the time
stamps and the common meta keys.
"""
from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from framework.control.impedance import CartesianImpedance, ControlState, Target
from framework.control.kernel import measure, measure_at, record_row, row_width, state_size, state_views
from framework.errors import SimulationDiverged, UnsupportedError
from framework.interfaces import Recording
from framework.geometry import quat_conj, quat_mul, quat_to_matrix


class Skill:
    """What a task supplies to ``rollout``: its set-point schedule and what it senses.

    ``command(k, t, state)`` is called every cycle k (t = time from the skill's start, s;
    negative during the standstill) with the measured ControlState before the torque is
    computed; it returns the Target, or None to end the skill (the cycle is not run).
    ``observe(k, t)`` is called after the physics step of cycle k. ``phases`` lists
    [name, start time s] of the skill's phases (meta ``phases``), complete once the
    rollout has ended.

    ``prepare(t)`` is called once before the first cycle with the times (s, as ``command``
    gets them) of every cycle the rollout may run (None where it runs until the skill
    ends): a skill whose set-points depend on time only can compute them all here as
    arrays and hand out the rows (one Target reused, its ``position`` set to a row)."""

    phases: list

    def prepare(self, t: np.ndarray | None) -> None:
        """Before the first cycle; default: nothing."""

    def command(self, k: int, t: float, state: ControlState) -> Target | None:
        raise NotImplementedError

    def observe(self, k: int, t: float) -> None:
        """After the physics step of cycle k; default: nothing."""


class PlannedSkill(Skill):
    """A Skill whose set-point depends on time only: ``positions(t)`` gives the target
    positions (n, 3) m in B at cycle times ``t`` (s), and one Target (``self._target``,
    made by the subclass: orientation, velocity feed-forward and posture that hold
    throughout) is handed out every cycle with its ``position`` set to the cycle's row.
    ``prepare`` computes every row at once where the rollout knows the cycle times;
    otherwise ``command`` computes its cycle's row. ``observe`` stays the subclass's."""

    _target: Target
    _P: np.ndarray | None = None

    def positions(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def prepare(self, t) -> None:
        self._P = None if t is None else self.positions(t)

    def command(self, k, t, state):
        target = self._target
        target.position = self.positions(np.array([t]))[0] if self._P is None else self._P[k]
        return target


class _Buffers:
    """The per-cycle rows (``kernel.record_row``: q, dq, tau, pose, J) and F/T readings,
    grown by doubling where the length is not known before."""

    def __init__(self, n: int, dof: int, ft: bool):
        self.n, self.dof = n, dof
        self.rows = np.empty((n, row_width(dof)))
        self.ft = np.empty((n, 6)) if ft else None

    def ensure(self, k: int) -> None:
        if k < self.n:
            return
        for name in ("rows", "ft"):
            a = getattr(self, name)
            if a is not None:
                b = np.empty((2 * self.n,) + a.shape[1:])
                b[:self.n] = a
                setattr(self, name, b)
        self.n *= 2

    def arrays(self, k: int) -> dict:
        """The first ``k`` rows as the Recording's arrays (contiguous copies)."""
        n, R = self.dof, self.rows[:k]
        cut = lambda a, b: np.ascontiguousarray(R[:, a:b])  # noqa: E731
        return {"q": cut(0, n), "dq": cut(n, 2 * n), "tau_cmd": cut(2 * n, 3 * n), "pose": cut(3 * n, 3 * n + 7),
                "jacobian": cut(3 * n + 7, 9 * n + 7).reshape(k, 6, n),
                "ft": None if self.ft is None else self.ft[:k].copy()}


def standstill_cycles(robot, dt: float, settle_time: float) -> tuple[int, int]:
    """(cycles before t = 0, of which the last are the calibration standstill) for a
    settle time (s) and the robot's ``calibration_time`` at the control period ``dt`` (s)."""
    return int(round((settle_time + robot.calibration_time) / dt)), int(round(robot.calibration_time / dt))


def rollout(sim, robot, controller: CartesianImpedance, skill: Skill, *, settle_time: float,
            duration: float | None = None) -> Recording:
    """Run ``skill`` on ``sim`` (holding ``robot``) under ``controller`` (the
    CartesianImpedance, whose skills return Targets, or the JointServo of
    framework.control.servo, whose skills return JointTargets): a standstill of
    ``settle_time`` + ``robot.calibration_time`` s, then at most ``duration`` s of skill
    (None: until ``skill.command`` returns None). The Recording's ``record`` slice starts
    at t = 0; its arrays end with the last cycle run."""
    dt = sim.timestep
    n_pre, n_cal = standstill_cycles(robot, dt, settle_time)
    n_max = None if duration is None else n_pre + int(round(duration / dt))
    if robot.ft_joint and not sim.supports("ft_wrench"):
        raise UnsupportedError(f"simulation {type(sim).__name__!r} cannot read robot {robot.plugin_name!r}'s "
                               f"force/torque sensor ({robot.ft_joint}); use backend=pybullet")
    buf = _Buffers(n_max if n_max is not None else n_pre + int(round(10.0 / dt)), robot.dof, bool(robot.ft_joint))
    # tactile pads: the engine's contacts on them, every cycle, for the sensor model
    pads = list(getattr(robot, "pads", {}).values()) if sim.supports("contacts_on") else []
    contacts = {link: [] for link in pads}
    skill.prepare(None if n_max is None else (np.arange(n_max) - n_pre) * dt)
    sense, control = (_fused if sim.supports("control_state") else _plain)(sim, controller)
    tau = np.empty(robot.dof)  # the commanded torques, reused: recorded every cycle
    # the per-cycle calls and buffers as locals (the buffers anew when they grow)
    command, step, observe = skill.command, sim.step, skill.observe
    ft = sim.ft_wrench if buf.ft is not None else None
    ROWS, FT = buf.rows, buf.ft
    k = 0
    while n_max is None or k < n_max:
        t = (k - n_pre) * dt
        state = sense()
        target = command(k, t, state)
        if target is None:
            break
        if k >= buf.n:
            buf.ensure(k)
            ROWS, FT = buf.rows, buf.ft
        try:
            control(k, state, target, tau, ROWS)
        except ValueError as exc:  # the law's solve met a singular J J^T: the arm ran away
            what = "state not finite" if not np.all(np.isfinite(state.q)) else str(exc)
            raise SimulationDiverged(f"the simulation diverged at t = {t:.3f} s ({what})") from None
        step(tau)
        if ft is not None:
            FT[k] = ft()
        for link in pads:
            contacts[link].append(sim.contacts_on(link))
        observe(k, t)
        k += 1
    if not np.all(np.isfinite(ROWS[:k])):
        bad = int(np.argmax(~np.all(np.isfinite(ROWS[:k]), axis=1)))
        raise SimulationDiverged(f"the simulation diverged at t = {(bad - n_pre) * dt:.3f} s (state not finite)")
    return Recording(dt=dt, **buf.arrays(k), calibration=slice(n_pre - n_cal, n_pre), record=slice(n_pre, k),
                     extra={"contacts": contacts} if pads else {})


def _fused(sim, controller: CartesianImpedance):
    """(sense, control) of a Sim with the ``control_state`` hook, two compiled calls a
    cycle: ``sense()`` the hook's state through ``kernel.measure`` (one ControlState whose
    arrays are rewritten each cycle), ``control(k, state, target, tau, ROWS)`` the law
    into ``tau`` and row k through ``kernel.act``."""
    dof = len(controller.tau_max)
    S = np.zeros(state_size(dof))
    state = ControlState(*state_views(S, dof)[:5])
    cfg, integ = controller.packed()
    io = sim.control_state

    def sense():
        q, dq, chain, pose = io()
        if pose is None:
            measure(q, dq, chain.fb, chain.ib, cfg, S)
        else:
            measure_at(q, dq, chain.fb, chain.ib, cfg, S, pose[0], pose[1])
        return state
    return sense, controller.fused_control(S, cfg, integ)


def _plain(sim, controller: CartesianImpedance):
    """(sense, control) of a Sim without the hook (e.g. a third-party engine): its
    ``control_inputs`` through the controller's ``read``, then ``torque`` and
    ``kernel.record_row``; the same law and rows as ``_fused``."""
    inputs, read, torque = sim.control_inputs, controller.read, controller.torque

    def sense():
        return read(inputs())

    def control(k, state, target, tau, ROWS):
        torque(state, target, tau)
        record_row(k, state.q, state.dq, tau, state.pose, state.J, ROWS)
    return sense, control


def trial_signals(rec: Recording, robot, model, rng: np.random.Generator,
                  skill_frame: Sequence[float] | None = None) -> tuple[np.ndarray, dict]:
    """(time stamps s from t = 0, signals) of a Recording: the robot's sensor signals
    (``robot.signals``; a robot that streams below its control rate gives its own time
    stamps), plus ``wrench_S``, ``wrench_B`` in the axes of the skill frame S (pose (7,) in
    the world W) where one is given. A mounted robot's recording (poses, Jacobians and
    F/T wrenches in W) is brought into its base frame B first (``recording_in_base``):
    the signals are in B, as the robot reports them."""
    if robot.mounting != "table":  # the run in the world W, the sensors in the robot's base B
        base = robot.base_pose()
        rec = recording_in_base(rec, base)
        skill_frame = None if skill_frame is None else pose_in_base(skill_frame, base)
    try:
        signals = robot.signals(rec, model, rng)
    except np.linalg.LinAlgError:  # the estimator's J J^T solve: the arm passed a singular posture
        JJt = np.einsum("nij,nkj->nik", rec.jacobian, rec.jacobian)
        k = int(np.argmin(np.abs(np.linalg.det(JJt))))
        raise SimulationDiverged(f"the arm passed a singular posture at t = {(k - rec.record.start) * rec.dt:.3f} s "
                                 "(J J^T singular: the wrench estimate is undefined)") from None
    t = signals.pop("__t__", None)  # a robot that streams below its control rate
    if skill_frame is not None:
        wrench_B = signals["wrench_B"]
        R_SB = quat_to_matrix(skill_frame[3:]).T
        signals["wrench_S"] = np.concatenate((wrench_B[:, :3] @ R_SB.T, wrench_B[:, 3:] @ R_SB.T), axis=1)
    if t is None:
        t = np.arange(rec.record.stop - rec.record.start) * rec.dt
    return t, signals


def skill_meta(task, robot, backend_name: str, outcome: str, seed: int, phases, model=None,
               skill_frame: Sequence[float] | None = None) -> dict:
    """The meta keys every simulated trial has: robot, task, backend, requested outcome,
    seed, control rate (Hz), the skill frame (pose (7,) given in W, stored in B, where the
    task has one; meta ``mounting`` for a robot not on a table), the
    phases ([name, start s]) and the model's mass scale (``model.mass_scale``)."""
    meta = {"robot": robot.plugin_name, "task": task.plugin_name, "backend": backend_name,
            "outcome": outcome, "seed": int(seed), "rate": float(robot.control_rate)}
    mounted = robot.mounting != "table"
    if skill_frame is not None:
        meta["skill_frame"] = [float(x) for x in (pose_in_base(skill_frame, robot.base_pose()) if mounted
                                                  else skill_frame)]
    if mounted:
        meta["mounting"] = robot.mounting
    meta["phases"] = [[str(name), float(t0)] for name, t0 in phases]
    if model is not None:
        meta["model_mass_scale"] = [float(x) for x in model.mass_scale]
    return meta


def pose_in_base(pose_W, base_W) -> np.ndarray:
    """Poses (7,) or (N, 7) given in the world W as seen from the robot's base B at
    ``base_W`` (the pose of B in W, ``Robot.base_pose``)."""
    pose_W = np.asarray(pose_W, float)
    R_WB = quat_to_matrix(base_W[3:])
    q = quat_mul(quat_conj(base_W[3:]), pose_W[..., 3:].T).T  # quat_mul on the rows' components
    return np.concatenate(((pose_W[..., :3] - base_W[:3]) @ R_WB, q), axis=-1)


def recording_in_base(rec: Recording, base_W) -> Recording:
    """A copy of ``rec`` with its W quantities in the base frame B at ``base_W``: the
    poses (quaternions with w >= 0, as the chain model gives them), the Jacobians' linear
    and angular rows, the F/T wrenches (force and moment rotated; the moment is about the
    sensor, which moves with them). The joint-space arrays are frame-free; the tactile
    contacts (``extra``) are not converted, so a robot with tactile pads cannot be
    mounted (none of them lists ``mounted``)."""
    R_BW = quat_to_matrix(base_W[3:]).T
    pose = pose_in_base(rec.pose, base_W)
    pose[:, 3:] *= np.where(pose[:, 6:7] < 0, -1.0, 1.0)
    n = len(rec.jacobian)
    J = np.einsum("ij,kbjn->kbin", R_BW, rec.jacobian.reshape(n, 2, 3, -1)).reshape(rec.jacobian.shape)
    ft = None if rec.ft is None else (rec.ft.reshape(-1, 2, 3) @ R_BW.T).reshape(-1, 6)
    return dataclasses.replace(rec, pose=pose, jacobian=J, ft=ft)
