"""Peg-in-hole of the TPEM paper on a Franka Emika Panda: a steel peg of 8 mm diameter
held in the gripper is slid across a steel hole with 0.1 mm clearance while pushing down.

Skill
    The robot stands unloaded with the peg tip ``start_gap`` above the plate, a few mm
    beside the believed hole centre (calibration: the mean external-torque estimate of
    this standstill is subtracted afterwards). Recording starts (t = 0) with ``press``:
    the Cartesian impedance set-point descends so that the tip would push with
    ``push_force`` on the surface. ``sweep_out`` moves the set-point along the skill
    frame's x to the opposite side of the hole (+``sweep``), ``sweep_back`` returns it to
    the start, ``hold`` keeps it. The peg falls into the hole through the physics when it
    passes over it; the chamfer centres it against the lateral impedance. Controller:
    tau = J^T (K e - D v) + b_model(q, dq) + nullspace term towards ``robot.home``, with
    J and b from the *modelled* dynamics (masses perturbed by ``robot.model_error``).

Outcomes
    success     the peg drops into the hole and ends several mm deep.
    no_peg      the gripper closed on nothing: no contact at all. onset: the time at which
                the press set-point reaches the surface (when nominal contact would start).
    obstructed  a small soft piece (rubber/paper; compliant contact of
                ``obstruction_stiffness``) sits ``obstruction_depth`` down the bore: the peg
                enters only partially and meets springy resistance. onset: first contact
                with the piece.
    blocked     a peg already sits in the hole (its top ``blocker_recess`` below the
                surface): the robot's peg dips into the chamfer and slides over it.
                onset: first contact with that peg.
    lubricated  water/oil on the plate: friction ``lubricated_friction`` instead of the
                dry value; the peg usually still inserts. onset: first peg-plate contact.

Signals (1 kHz, t from the start of ``press``; B = robot base (the world on a table), S = skill frame)
    q, dq (7): joint positions (rad) and velocities (rad/s).
    tau (7): measured joint torque, N m = applied torque + sensor bias + white noise
        (robot.torque_bias_std, robot.torque_noise_std).
    tau_ext (7): TPEM eq. 3 from the model: tau_ext = M~(q) ddq + b~(q, dq) - tau, the torque
        the environment exerts on the joints, ddq from the difference of dq over one
        cycle (causal, one-sample delay), low-passed at the robot's ``estimate_cutoff``, minus the
        calibration baseline.
    pose_B_E (7): TCP (between the fingertips) position (m) + quaternion in B.
    wrench_B (6): TPEM eq. 4: (J J^T)^-1 J tau_ext, the wrench the environment exerts on
        the TCP (force N first, then moment N m about the TCP) in B axes; pressing down
        on the plate gives +F_z in B.
    wrench_S (6): the same in S axes (S: origin at the believed hole centre on the
        surface, z along the insertion axis = -z of B, x along the sweep); pressing gives
        negative F_z in S.
    The estimates are computed after the run from the recorded samples with causal
    operations only, so they equal what the robot would compute online.

Physics model (pybullet)
    The grasp is a rigid fixed constraint between the TCP and the peg (fingers closed on
    it, finger-peg collisions off); from the grasp on the solver runs at least
    ``solver_iterations`` (100) iterations a step: with pybullet's 50 after a grasp the
    held peg strayed up to 0.061 mm from the grasp pose (outcome blocked, seed 1), a good
    part of the 0.1 mm clearance; with 100 0.032 mm (at most 0.036 mm over the five
    outcomes), at 18-32 % more CPU: 1.3-1.4 s a trial become 1.5-1.8 s (benchmarks/
    bench_speed.py --grasp). The hole is a static compound of primitive boxes:
    ``n_facets`` boxes whose inner faces form a regular polygon with inscribed radius =
    hole radius (a circular peg touches only the faces, so the clearance is exact), a
    45 degree chamfer ring of tilted boxes (``chamfer`` wide) and a surface ring, plus a
    bottom. Collision margins are 0.1 mm (backend ``collision_margin``) instead of
    Bullet's ~1 mm, which would round every edge by 1 mm. Measured with a free peg
    pushed sideways in the bore: lateral play 0.07 mm for the nominal 0.05 mm radial
    clearance (contact penetration about 0.02 mm); a zero-clearance peg still slides
    in, a 0.1 mm interference one stops. The clearance is therefore resolved to about
    0.02 mm, and jamming by tilt is weaker than on the real part (a free peg tilted about
    twice the geometric limit under a 1 N side load). The engine's friction is the
    product of both bodies' coefficients: the peg carries 1.0, the plate the sampled one.

Source
    TPEM paper's peg-in-hole experiment (Franka Emika, 8 mm steel peg, 0.1 mm
    clearance, slide across the hole while pushing). Friction: dry steel on steel
    kinetic about 0.4 (0.3-0.6 in engineering tables), lubricated 0.05-0.15 (estimate).
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from framework.control import CartesianImpedance, PlannedSkill, Target, reach, rollout, skill_meta, trial_signals
from framework.geometry import Q_DOWN, min_jerk, quat_mul, quat_to_matrix
from framework.interfaces import Backend, Robot, Task
from framework.params import in_range, integer_at_least, non_negative, positive
from framework.trial import Trial
from plugins.tasks.motion import SKILL_RULES, check_friction_spread, optional_point, sample_friction, sample_offset

_STEEL_DENSITY = 7850.0  # kg/m^3


class _PegSkill(PlannedSkill):
    """Press, sweep out, sweep back, hold: the set-point of the peg tip at (x_s, 0, z_s)
    in S, the TCP target affine in it; the onset is the first contact of the peg with
    ``probe`` (None: not watched)."""

    def __init__(self, task: "PegTask", robot, S, R_BS, times, start, sim, peg, probe):
        self.task, self.times, self.sim, self.peg, self.probe = task, times, sim, peg, probe
        t_press, t_out, t_back, t_hold = times
        self.z_push = task.push_force / robot.cart_stiffness_trans
        self.starts = np.cumsum([0.0, t_press, t_out, t_back])
        self.duration = float(self.starts[-1] + t_hold)
        self.phases = [["press", 0.0], ["sweep_out", float(self.starts[1])],
                       ["sweep_back", float(self.starts[2])], ["hold", float(self.starts[3])]]
        # the TCP target is affine in the set-point (x_s, z_s): precompute its pieces
        self.p_tcp0 = S[:3] - R_BS[:, 2] * task.peg_stickout
        self.ex, self.ez = R_BS[:, 0].copy(), R_BS[:, 2].copy()
        self.start = start[:3]
        self.onset = None
        self._target = Target(self.start, Q_DOWN)  # one Target, its position set per cycle

    def setpoints(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x_s, z_s) of the tip in S, m, at the times t (s, >= 0; array)."""
        sweep, gap, z_push, starts = self.task.sweep, self.task.start_gap, self.z_push, self.starts
        t_press, t_out, t_back, _ = self.times
        t = np.asarray(t, float)
        xs, zs = np.full(t.shape, -sweep), np.full(t.shape, z_push)
        press = t < t_press
        out = ~press & (t < starts[2])
        back = ~press & ~out & (t < starts[3])
        zs[press] = -gap + (gap + z_push) * min_jerk(t[press] / t_press)
        xs[out] = -sweep + 2 * sweep * min_jerk((t[out] - starts[1]) / t_out)
        xs[back] = sweep - 2 * sweep * min_jerk((t[back] - starts[2]) / t_back)
        return xs, zs

    def touch_time(self) -> float:
        """Time (s) at which the press set-point reaches the surface (onset of no_peg)."""
        ts = np.linspace(0.0, self.times[0], 2001)
        return float(ts[np.argmax(self.setpoints(ts)[1] >= 0.0)])

    def positions(self, t: np.ndarray) -> np.ndarray:
        """TCP target positions (n, 3), m in B, at the cycle times t (s; the start pose
        before t = 0)."""
        P = np.empty((len(t), 3))
        P[:] = self.start
        run = t >= 0
        xs, zs = self.setpoints(t[run])
        P[run] = self.p_tcp0 + xs[:, None] * self.ex + zs[:, None] * self.ez
        return P

    def observe(self, k, t):
        if self.probe is not None and t >= 0 and self.sim.in_contact(self.peg, self.probe):
            self.onset = t + self.sim.timestep  # the contact exists after this step
            self.probe = None


class PegTask(Task):
    __doc__ = __doc__

    plugin_name: ClassVar[str] = "peg"
    outcomes: ClassVar[tuple[str, ...]] = ("success", "no_peg", "obstructed", "blocked", "lubricated")
    #: trial cache key. 1: the compiled controller and pybullet's F/T and tactile reads
    #: (rounding), Drake's F/T reading of the step just taken; 2: pybullet's grasp solver settings;
    #: 3: ``solver_iterations`` 100 from the grasp on (pybullet's grasp gave 50)
    version: ClassVar[int] = 3
    robots: ClassVar[tuple[str, ...]] = ()  # any robot with what `needs` lists
    needs: ClassVar[tuple[str, ...]] = ("gripper",)
    backends: ClassVar[tuple[str, ...]] = ("pybullet", "drake", "mujoco")
    #: every robot's trial has these; each robot adds its own (tau, tau_ext, ft_E, current)
    signals: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "wrench_B", "wrench_S")
    adds: ClassVar[tuple[str, ...]] = ("wrench_S",)

    param_rules = {
        **SKILL_RULES,
        "peg_diameter": positive,
        "peg_length": positive,
        "peg_stickout": positive,
        "clearance": positive,
        "hole_depth": positive,
        "chamfer": non_negative,
        "n_facets": integer_at_least(8),
        "hole_position": optional_point(),
        "hole_offset_std": non_negative,
        "hole_offset_max": non_negative,
        "lubricated_friction": positive,
        "sweep": positive,
        "start_gap": non_negative,
        "press_time": positive,
        "sweep_time": positive,
        "timing_jitter": in_range(0.0, 0.3),
        "obstruction_depth": non_negative,
        "obstruction_thickness": positive,
        "obstruction_stiffness": positive,
        "obstruction_damping": non_negative,
        "blocker_recess": non_negative,
        "solver_iterations": integer_at_least(1),
    }

    def __init__(self, peg_diameter: float = 0.008, peg_length: float = 0.05, peg_stickout: float = 0.04,
                 clearance: float = 1e-4, hole_depth: float = 0.02, chamfer: float = 0.001, n_facets: int = 8,
                 hole_position: tuple | None = None, hole_offset_std: float = 3e-4, hole_offset_max: float = 8e-4,
                 friction: float = 0.4, friction_spread: float = 0.05, lubricated_friction: float = 0.08,
                 push_force: float = 15.0, sweep: float = 0.004, start_gap: float = 0.002, settle_time: float = 0.3,
                 press_time: float = 0.5, sweep_time: float = 2.0, hold_time: float = 0.3, timing_jitter: float = 0.05,
                 obstruction_depth: float = 0.002, obstruction_thickness: float = 0.003,
                 obstruction_stiffness: float = 1e4, obstruction_damping: float = 50.0, blocker_recess: float = 3e-4,
                 solver_iterations: int = 100):
        self._store_params(locals())

    def _validate_extra(self) -> None:
        from framework.errors import ConfigError
        if self.peg_stickout >= self.peg_length:
            raise ConfigError("peg: peg_stickout must be shorter than peg_length (the fingers hold the rest)")
        check_friction_spread(self)

    # -- public helpers ----------------------------------------------------------------------
    def nominal_duration(self) -> float:
        """Duration of the recorded skill without timing jitter, s."""
        return self.press_time + 2 * self.sweep_time + self.hold_time

    def skill_frame(self, robot: Robot) -> np.ndarray:
        """Pose (7,) of S in B: believed hole centre on the surface (``hole_position``, or
        the robot's ``work_point`` when None), z down the bore."""
        where = robot.work_point if self.hole_position is None else self.hole_position
        return np.concatenate((np.asarray(where, float), Q_DOWN))

    # -- scene ----------------------------------------------------------------------------
    def _hole_shapes(self, Box):
        """Primitive boxes of the plate with its bore, chamfer and bottom (hole frame:
        origin at the hole centre on the surface, z up)."""
        rh = 0.5 * (self.peg_diameter + self.clearance)
        ch, depth, n = self.chamfer, self.hole_depth, self.n_facets
        L = 0.02  # radial extent of each box
        shapes = []
        for k in range(n):
            a = 2 * math.pi * k / n
            ca, sa = math.cos(a), math.sin(a)
            yaw = (0.0, 0.0, math.sin(a / 2), math.cos(a / 2))
            # bore wall below the chamfer; tangentially wide so the ring closes outside
            r_in = rh
            w = max(0.004, 1.2 * (r_in + L) * math.tan(math.pi / n))
            hz = 0.5 * (depth - ch)
            shapes.append(Box((L / 2, w, hz), ((r_in + L / 2) * ca, (r_in + L / 2) * sa, -ch - hz) + yaw))
            if ch > 0:
                r_top = rh + ch
                shapes.append(Box((L / 2, w, ch / 2), ((r_top + L / 2) * ca, (r_top + L / 2) * sa, -ch / 2) + yaw))
                # 45 degree facet through (rh, -ch) and (rh + ch, 0), solid below/outside it
                t = 0.002
                s_half = ch * math.sqrt(2) / 2
                cr = rh + ch / 2 + t / 2 / math.sqrt(2)
                cz = -ch / 2 - t / 2 / math.sqrt(2)
                wc = 1.2 * (rh + ch) * math.tan(math.pi / n)
                # yaw a, then pitch +45 deg about the box's tangential (y) axis
                p45 = (0.0, math.sin(math.pi / 8), 0.0, math.cos(math.pi / 8))
                q = quat_mul(np.array(yaw), np.array(p45))
                shapes.append(Box((t / 2, wc, s_half), (cr * ca, cr * sa, cz) + tuple(q)))
        shapes.append(Box((rh + L, rh + L, 0.002), (0.0, 0.0, -depth - 0.002, 0.0, 0.0, 0.0, 1.0)))
        return shapes

    # -- run ------------------------------------------------------------------------------
    def run(self, robot: Robot, backend: Backend, outcome: str, seed: int) -> Trial:
        self.check_run(robot, backend, outcome)
        from framework.scene import Box

        rng = np.random.default_rng(seed)
        # -- nominal variations
        off = sample_offset(rng, self.hole_offset_std, self.hole_offset_max)
        mu = sample_friction(rng, self.friction, self.friction_spread)
        if outcome == "lubricated":
            mu = self.lubricated_friction * rng.uniform(0.8, 1.2)
        jit = 1.0 + rng.uniform(-self.timing_jitter, self.timing_jitter, 4)
        t_press, t_out, t_back, t_hold = (self.press_time * jit[0], self.sweep_time * jit[1],
                                          self.sweep_time * jit[2], self.hold_time * jit[3])
        obs_depth = self.obstruction_depth * rng.uniform(0.75, 1.25)
        recess = self.blocker_recess * rng.uniform(0.5, 1.5)
        noise_seed = int(rng.integers(2**31))
        with backend.create(robot, seed=seed) as sim:
            return self._run(sim, robot, backend.plugin_name, outcome, seed, off, mu, (t_press, t_out, t_back, t_hold),
                             obs_depth, recess, noise_seed, Box)

    def _run(self, sim, robot, backend_name, outcome, seed, off, mu, times, obs_depth, recess, noise_seed, Box):
        model = sim.model
        S = self.skill_frame(robot)
        R_BS = quat_to_matrix(Q_DOWN)
        hole_true = S[:3] + R_BS @ np.array([off[0], off[1], 0.0])
        rp = self.peg_diameter / 2

        # TCP pose over the tip: E axes = S axes, tip at +peg_stickout along z_E
        def tcp_target(x_s, z_s):
            """TCP pose for the peg tip at (x_s, 0, z_s) in S."""
            tip = S[:3] + R_BS @ np.array([x_s, 0.0, z_s])
            return np.concatenate((tip - R_BS[:, 2] * self.peg_stickout, Q_DOWN))

        q_home = np.asarray(robot.home, float)
        start = tcp_target(-self.sweep, -self.start_gap)
        q0 = reach(model, start, q_home, robot, "peg", S, "hole_position")
        sim.reset(q0)  # the controller's nullspace keeps the start posture (near home)

        # -- scene
        plate = sim.add_body(self._hole_shapes(Box), tuple(hole_true) + (0.0, 0.0, 0.0, 1.0), friction=mu)
        peg = None
        probe = None  # body whose first contact with the peg marks the onset
        if outcome == "no_peg":
            sim.set_gripper(0.0)
        else:
            sim.set_gripper(self.peg_diameter)
            mass = _STEEL_DENSITY * math.pi * rp * rp * self.peg_length
            peg = sim.add_cylinder(rp, self.peg_length, friction=1.0, mass=mass, rgba=(0.8, 0.8, 0.85, 1))
            # peg axis along z_E, tip peg_stickout below the TCP
            sim.attach_to_ee(peg, (0.0, 0.0, self.peg_stickout - self.peg_length / 2, 0.0, 0.0, 0.0, 1.0))
            if sim.supports("raise_solver_iterations"):
                sim.raise_solver_iterations(self.solver_iterations)
            probe = plate
        if outcome == "obstructed":
            h = self.obstruction_thickness
            probe = sim.add_cylinder(rp - 0.0002, h, tuple(hole_true - np.array([0, 0, obs_depth + h / 2])) + (0, 0, 0, 1),
                                     friction=mu, contact_stiffness=self.obstruction_stiffness,
                                     contact_damping=self.obstruction_damping, rgba=(0.9, 0.3, 0.2, 1))
        elif outcome == "blocked":
            L = self.hole_depth - recess
            probe = sim.add_cylinder(rp, L, tuple(hole_true - np.array([0, 0, recess + L / 2])) + (0, 0, 0, 1),
                                     friction=mu, rgba=(0.5, 0.5, 0.9, 1))

        skill = _PegSkill(self, robot, S, R_BS, times, start, sim, peg, probe if outcome != "success" else None)
        rec = rollout(sim, robot, CartesianImpedance(robot, model, q0), skill, settle_time=self.settle_time,
                      duration=skill.duration)
        tip_depth = None
        if peg is not None:
            pp = sim.body_pose(peg)
            tip = pp[:3] + quat_to_matrix(pp[3:]) @ np.array([0, 0, self.peg_length / 2])
            tip_depth = float(hole_true[2] - tip[2])  # m below the true surface

        # -- what the robot's sensors give (noise, bias, model-based estimates)
        t_rec, signals = trial_signals(rec, robot, model, np.random.default_rng(noise_seed), S)
        meta = skill_meta(self, robot, backend_name, outcome, seed, skill.phases, model, S)
        meta.update({
            "hole_offset_S": [float(off[0]), float(off[1])],
            "friction": float(mu),
            "timing": [float(x) for x in times],
            "final_tip_depth": tip_depth,
        })
        if outcome == "obstructed":
            meta["obstruction_depth"] = float(obs_depth)
        if outcome == "blocked":
            meta["blocker_recess"] = float(recess)
        onset = skill.touch_time() if outcome == "no_peg" else skill.onset
        return Trial(t=t_rec, signals=signals, label=outcome, onset=onset if outcome != "success" else None, meta=meta)
