"""Push of the CITR paper: a steel sphere fixed to the robot's end effector presses an
HDPE cap on a force sensor with 20 N for 3 s, approaching and leaving along the
surface normal, at the contact angles xi (tool tilt) and phi (surface tilt).

Skill
    Geometry: the tool is a steel sphere of ``tool_radius`` (default 25 mm: the paper's
    50 mm sphere) whose centre sits ``tool_offset`` along z_E from the end effector E
    (the robot's TCP), fixed to it (a grasp that never opens). The surface is the top of
    an HDPE cap (a cylinder of ``cap_radius`` and ``cap_height``) on a force sensor (a
    cylinder of the same radius, ``sensor_height`` long), both static. The skill frame S
    has its origin at the believed centre of the cap top (``position``, default the
    robot's ``work_point``), z_S along the push, into the surface (= -n, n the cap's
    outward normal), x_S = R_x(xi) R_y(phi) x_B (= x_B at xi = phi = 0).

    Contact angles (rad; the paper's Table III uses 0 and +-45 degrees): the robot holds
    the tool pointing straight down (E's orientation Q_DOWN: z_E = -z_B, x_E = x_B) at
    every angle, and the surface is tilted under it, so that the tool's axis makes the
    angle with the surface normal and the push (the set-point's motion, along z_S)
    follows the normal:
        xi    the tilt in the y_B-z_B plane: the surface turned by xi about x_B;
        phi   the tilt in the x_B-z_B plane: the surface turned by phi about y_B;
    the cap's outward normal is n = R_x(xi) R_y(phi) z_B (xi > 0 tips it towards -y_B,
    phi > 0 towards +x_B). The contact force then turns with n: f = F n in B. The tool's
    axis being tilted against n, the force has a lever arm about E: the moment about E is
    m = tool_offset z_E x f = -tool_offset F (z_B x n), for (xi, 0) -tool_offset F sin(xi)
    x_B, for (0, phi) -tool_offset F sin(phi) y_B (zero at 0, 0). The tool's orientation is
    kept fixed because the shared controller's Cartesian damping (diagonal in B axes,
    critical to the Cartesian inertia) is unstable at 500 Hz on the UR5e/UR10e once
    the light last wrist joint's axis leaves z_B (the damping it sees about x_B/y_B is
    several times 2/dt of its inertia, measured: largest eigenvalue of M^-1 J^T D J
    7.9e3 1/s for a 45 degree tool tilt against 1e3 at 2 ms), where a tilted tool would
    be the other way to make the same contact angle.

    Phases (t = 0 at the start of ``approach``; before it the calibration standstill
    with the sphere ``start_gap`` above the believed surface). ``approach``: the
    set-point of the sphere's lowest point moves along z_S in ``approach_time``
    (minimum jerk) to ``push_force`` / k_t + ``depth_margin`` below the believed surface
    (k_t the robot's translational stiffness); the impedance's spring force is capped at
    the force that, added to the tool's weight, pushes with ``push_force`` along z_S
    (framework.control.CartesianImpedance ``force_limit``; the robot is told the tool's
    mass, as the real robots' payload setting is), so on contact the tool presses with
    about push_force whatever the true surface height within the margin.
    ``press`` (``press_time``, default 3 s): the set-point holds. ``retract``: it returns
    to the start in ``retract_time``. Controller: the shared Cartesian impedance with J
    and bias from the *model* (masses perturbed by ``robot.model_error``), so the press
    force also carries the model's gravity error at E.

Outcomes
    success       the sphere presses on the cap: about push_force along n for press_time.
    no_surface    the fixture is empty (neither cap nor sensor): the tool moves through
                  free space, no contact force. onset: the time at which the set-point
                  reaches the believed surface (when nominal contact would start).
    soft_surface  a soft rubber cap in place of the HDPE one (contact stiffness
                  ``soft_stiffness``, damping ``soft_damping``): the sphere sinks
                  about a millimetre into it and the force rises more slowly. onset: the
                  first contact of the tool with the cap.
    displaced     the cap sits off its believed place (its axis ``cap_radius`` + 0.45-0.75
                  ``tool_radius`` beside the believed one, in a random direction in the
                  surface plane): the sphere lands on the cap's rim, where the contact
                  normal is tilted by 27-49 degrees, more than the friction angle (14),
                  slips off the edge and ends 6-15 mm below the cap's top pressing
                  against its side (the force 27-64 degrees off n, Franka, seeds 0-3).
                  onset: the first contact of the tool with the cap.

Signals (the robot's control rate, t from the start of ``approach``)
    The robot's own (q, dq, pose_B_E, wrench_B, and tau/tau_ext, ft_E or current) and
    wrench_S: wrench_B (the wrench the environment exerts on the tool, force N then moment
    N m about E, B axes) in S axes; pressing gives a negative F_z in S. Meta: ``xi``,
    ``phi`` (rad), ``surface_normal`` (n in B), ``surface_error`` (m, true top along n
    from the believed one), ``cap_offset`` (m, S x-y, displaced), ``final_depth`` (m,
    the sphere's lowest point below the true cap top along n at the end of the press;
    negative: above it), ``surface_force`` (the engine's normal contact force between the
    tool and the cap, N: mean and std over the last ``press_time`` minus 0.5 s of the
    press (the whole press if shorter than 1 s), read after every physics step: what the
    force sensor under the cap measures).

Physics model
    The cap's contact is compliant with the stiffness and damping of a 50 mm steel
    sphere on HDPE, linearised at 20 N (Hertz contact): E_HDPE = 1.0 GPa (datasheet
    range 0.8-1.2 GPa), nu 0.46; steel E = 200 GPa, nu 0.3; reduced modulus E* = 1.26
    GPa; F = 4/3 E* sqrt(R) delta^1.5 with R = 25 mm gives delta = 18 um at 20 N and the
    tangent stiffness dF/d delta = 1.5 F / delta = 1.7e6 N/m (``cap_stiffness``). The
    damping is HDPE's loss factor eta ~ 0.1 at room temperature (dynamic mechanical
    analysis, 0.05-0.15) as a viscous damper c = eta sqrt(k m) with an apparent arm mass
    m ~ 2 kg: 180 N s/m (``cap_damping``, an estimate). The soft cap: a Shore-A ~40
    rubber (E ~ 1.5 MPa, nu 0.5) by the same Hertz law: delta = 1.3 mm and 2.3e4 N/m at
    20 N, loss factor ~0.2: 40 N s/m. Friction HDPE on dry steel 0.25 (engineering
    tables: 0.2-0.3), drawn per trial +-``friction_spread``; the tool carries 1.0 (the
    tasks' convention: the pair then has the cap's coefficient on every engine). The
    sphere is 7850 kg/m^3 steel (0.51 kg for 25 mm). Every force comes from the engine's
    contact between the sphere and the cap (or the sensor); nothing is scripted.

    On every engine the sphere is a capsule 10 um long along z_E (a sphere within 10 um;
    MuJoCo and Drake refuse a zero length; Bullet's capsule margin is its radius) on a
    dynamic rigid body (``Sim.add_rigid_body``, whose hull is a small tetrahedron inside
    the sphere that never touches anything) fixed to E by ``attach_to_ee``.

Measured (benchmarks/push_force.py, default parameters, success, seed 0; the estimate
    wrench_B along n over the press after its first 0.5 s, mean / std, and the engine's
    contact force on the cap, N; the five angles (0, 0), (+-45, 0), (0, +-45) degrees)
    Franka   pybullet, Drake 21.3-21.9 / 0.04 (engine 21.4-21.8), MuJoCo 20.9-21.9 / 0.04
    UR5e     every engine 20.2-20.6 / 1.8 (flange sensor noise; engine 20.2-20.5)
    UR10e    every engine 18.6-20.4 / 4.0-5.0 (current-based estimate; engine 20.3-20.6)
    The excess over 20 N is the controller's gravity error at E from the model's masses
    (``robot.model_error``), the same on every engine because the static press is set by
    the controller. On a tilted surface the mean force leaves n by 4-6 degrees on
    pybullet and Drake (friction holds the tool's downhill weight and the lateral
    spring) and by 0.2-0.4 on MuJoCo, whose soft friction lets the sphere creep (see
    plugins/backends/mujoco/compliance.py). The impact at contact peaks at 35-48 N in the
    estimate (default approach, xi = phi = 0, the three robots on the three engines).
    Other robots: the TX90 is refused (no wrench_B); the PR2 and Baxter run but are not
    checked (on the PR2 at phi = 45 degrees the engine reports no sphere-cap contact:
    another part of the arm touches the scene; not examined).

Source
    CITR paper (So et al., ICRA 2024), Table I: push with a 50 mm steel sphere on an
    HDPE cap on a force sensor, 20 N for 3 s; Table III: five contact angles (xi, phi)
    in {0, +-45 degrees}; 6 pushes on the UR5e and 20 on the UR10e. The contact angles'
    exact definition here is this task's (see Skill). Materials: HDPE modulus, Poisson
    ratio, loss factor and friction on steel from engineering material tables; the
    failure outcomes are this task's (the paper records successes only).
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from framework.control import CartesianImpedance, PlannedSkill, Target, reach, rollout, skill_meta, trial_signals
from framework.control.chain import GRAVITY
from framework.errors import ConfigError, UnsupportedError
from framework.geometry import Q_DOWN, matrix_to_quat, min_jerk, quat_to_matrix
from framework.interfaces import Backend, Robot, Task
from framework.params import in_range, non_negative, positive
from framework.trial import Trial
from plugins.tasks.motion import optional_point

_STEEL_DENSITY = 7850.0  # kg/m^3
#: the length of the tool's capsule, m: a sphere elongated by 10 um (MuJoCo and Drake
#: refuse a capsule of zero length)
_SEGMENT = 1e-5
#: the largest contact angle accepted, rad (60 degrees; the paper uses 0 and +-45)
MAX_ANGLE = math.pi / 3


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def surface_rotation(xi: float, phi: float) -> np.ndarray:
    """R_x(xi) R_y(phi): the surface's rotation in B for the contact angles (rad; see the
    task's docstring); its z column is the surface's outward normal n."""
    return _rot_x(xi) @ _rot_y(phi)


def contact_frames(xi: float, phi: float) -> tuple[np.ndarray, np.ndarray]:
    """(R_BS, R_BE): the skill frame's and the end effector's rotations in B for the
    contact angles ``xi``, ``phi`` (rad): S = the surface's frame turned half a turn about
    its x (z_S = -n), E always pointing down (Q_DOWN)."""
    R_down = quat_to_matrix(Q_DOWN)
    return surface_rotation(xi, phi) @ R_down, R_down


class _PushSkill(PlannedSkill):
    """Approach, press, retract: the set-point z_s (m along z_S, positive below the believed
    surface) of the sphere's lowest point; the TCP target is affine in it."""

    def __init__(self, task: "PushTask", robot, S, R_BS, R_BE, sim, tool, cap):
        self.task, self.sim, self.tool, self.cap = task, sim, tool, cap
        self.depth = task.push_force / robot.cart_stiffness_trans + task.depth_margin
        Ta, Tp, Tr = task.approach_time, task.press_time, task.retract_time
        self.starts = (0.0, Ta, Ta + Tp)
        self.duration = Ta + Tp + Tr
        self.phases = [["approach", 0.0], ["press", Ta], ["retract", Ta + Tp]]
        self.ez = R_BS[:, 2].copy()
        # E for the lowest point at S: the centre tool_radius back along -z_S, E tool_offset back along z_E
        self.p0 = S[:3] - task.tool_radius * self.ez - task.tool_offset * R_BE[:, 2]
        self._target = Target(self.p0 - task.start_gap * self.ez, matrix_to_quat(R_BE))
        # the press window of the surface force statistics (s)
        self.window = (Ta + (0.5 if Tp >= 1.0 else 0.0), Ta + Tp)
        self.onset = None  # the first tool-cap contact (s)
        self.force = []  # (t, engine contact force tool-cap N) after every step in the window
        self.final_pose = None  # the tool's pose at the end of the press

    def setpoints(self, t: np.ndarray) -> np.ndarray:
        """z_s (m) at the times t (s; the start before t = 0)."""
        gap, depth = self.task.start_gap, self.depth
        _, t1, t2 = self.starts
        t = np.asarray(t, float)
        z = np.full(t.shape, -gap)
        ap = (t >= 0) & (t < t1)
        pr = (t >= t1) & (t < t2)
        rt = t >= t2
        z[ap] = -gap + (gap + depth) * min_jerk(t[ap] / self.task.approach_time)
        z[pr] = depth
        z[rt] = depth - (gap + depth) * min_jerk((t[rt] - t2) / self.task.retract_time)
        return z

    def touch_time(self) -> float:
        """Time (s) at which the set-point reaches the believed surface (onset of no_surface)."""
        ts = np.linspace(0.0, self.task.approach_time, 4001)
        return float(ts[np.argmax(self.setpoints(ts) >= 0.0)])

    def positions(self, t: np.ndarray) -> np.ndarray:
        return self.p0[None, :] + self.setpoints(t)[:, None] * self.ez[None, :]

    def observe(self, k, t):
        if self.cap is None or t < 0:
            return
        if self.onset is None and self.sim.in_contact(self.tool, self.cap):
            self.onset = t + self.sim.timestep  # the contact exists after this step
        if self.window[0] <= t < self.window[1]:
            self.force.append(self.sim.contact_force(self.tool, self.cap))
        if self.final_pose is None and t + self.sim.timestep >= self.window[1]:
            self.final_pose = self.sim.body_pose(self.tool)


class PushTask(Task):
    __doc__ = __doc__

    plugin_name: ClassVar[str] = "push"
    outcomes: ClassVar[tuple[str, ...]] = ("success", "no_surface", "soft_surface", "displaced")
    backends: ClassVar[tuple[str, ...]] = ("pybullet", "drake", "mujoco")
    signals: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "wrench_B", "wrench_S")
    adds: ClassVar[tuple[str, ...]] = ("wrench_S",)

    param_rules = {name: positive for name in (
        "push_force", "approach_time", "press_time", "retract_time", "start_gap", "depth_margin", "tool_radius",
        "cap_radius", "cap_height", "sensor_height", "cap_stiffness", "soft_stiffness", "friction")}
    param_rules.update({name: non_negative for name in (
        "settle_time", "surface_error", "tool_offset", "cap_damping", "soft_damping", "friction_spread")})
    param_rules.update({"xi": in_range(-MAX_ANGLE, MAX_ANGLE), "phi": in_range(-MAX_ANGLE, MAX_ANGLE),
                        "position": optional_point()})

    def __init__(self, xi: float = 0.0, phi: float = 0.0, push_force: float = 20.0, approach_time: float = 1.5,
                 press_time: float = 3.0, retract_time: float = 1.0, start_gap: float = 0.01,
                 depth_margin: float = 0.003, settle_time: float = 0.1, surface_error: float = 0.001,
                 tool_radius: float = 0.025, tool_offset: float = 0.03, cap_radius: float = 0.015,
                 cap_height: float = 0.008, sensor_height: float = 0.03, cap_stiffness: float = 1.7e6,
                 cap_damping: float = 180.0, soft_stiffness: float = 2.3e4, soft_damping: float = 40.0,
                 friction: float = 0.25, friction_spread: float = 0.03, position: tuple | None = None):
        self._store_params(locals())

    def _validate_extra(self) -> None:
        if self.friction_spread >= self.friction:
            raise ConfigError("push: friction_spread must be below friction (the drawn coefficient stays positive)")
        if self.surface_error >= self.depth_margin:
            raise ConfigError(f"push: surface_error ({self.surface_error} m) must be below depth_margin "
                              f"({self.depth_margin} m), or a low surface is pressed with less than push_force")

    def check_supported(self, robot: Robot, backend: Backend) -> None:
        super().check_supported(robot, backend)
        if "wrench_B" not in robot.provides:  # wrench_S is computed from it
            raise UnsupportedError(f"task {self.plugin_name!r} needs a robot that senses wrench_B; robot "
                                   f"{robot.plugin_name!r} gives {', '.join(robot.provides)}")

    def skill_frame(self, robot: Robot) -> np.ndarray:
        """Pose (7,) of S in B: the believed centre of the cap top, z_S into the surface."""
        where = robot.work_point if self.position is None else self.position
        return np.concatenate((np.asarray(where, float), matrix_to_quat(contact_frames(self.xi, self.phi)[0])))

    def run(self, robot: Robot, backend: Backend, outcome: str, seed: int) -> Trial:
        self.check_run(robot, backend, outcome)
        from framework.scene import Capsule, ConvexHull

        rng = np.random.default_rng(seed)  # every draw of the trial from its seed, in a fixed order
        dz = rng.uniform(-self.surface_error, self.surface_error)
        mu = self.friction + rng.uniform(-self.friction_spread, self.friction_spread)
        ang = rng.uniform(0.0, 2 * math.pi)
        dist = self.cap_radius + self.tool_radius * rng.uniform(0.45, 0.75)
        noise_seed = int(rng.integers(2**31))
        off = np.array([math.cos(ang), math.sin(ang)]) * dist if outcome == "displaced" else np.zeros(2)

        R_BS, R_BE = contact_frames(self.xi, self.phi)
        S = self.skill_frame(robot)
        ex, ey, ez = R_BS[:, 0], R_BS[:, 1], R_BS[:, 2]
        top = S[:3] - dz * ez + off[0] * ex + off[1] * ey  # the true centre of the cap top (dz up along n)
        q_cap = tuple(matrix_to_quat(surface_rotation(self.xi, self.phi)))  # the cylinders' axes along n = -z_S
        r, L = self.tool_radius, self.tool_offset
        with backend.create(robot, seed=seed) as sim:
            model = sim.model
            skill_probe = None
            start = np.concatenate((S[:3] - (r + self.start_gap) * ez - L * R_BE[:, 2], matrix_to_quat(R_BE)))
            q0 = reach(model, start, np.asarray(robot.home, float), robot, "push", S, "position")
            sim.reset(q0)
            # the tool: a sphere (a capsule 10 um long) on a rigid body whose hull lies inside it
            h = 0.2 * r
            hull = ConvexHull(((h, 0.0, -h / 2), (-h, h, -h / 2), (-h, -h, -h / 2), (0.0, 0.0, h)))
            mass = _STEEL_DENSITY * 4.0 / 3.0 * math.pi * r ** 3
            tool = sim.add_rigid_body(hull, [Capsule(r, _SEGMENT)], mass=mass, inertia=0.4 * mass * r * r, friction=1.0)
            sim.attach_to_ee(tool, (0.0, 0.0, L, 0.0, 0.0, 0.0, 1.0))
            sim.ignore_robot_collisions(tool)
            cap = None
            if outcome != "no_surface":
                hc, hs = self.cap_height, self.sensor_height
                soft = outcome == "soft_surface"
                n = -ez
                cap = sim.add_cylinder(self.cap_radius, hc, tuple(top - n * hc / 2) + q_cap, friction=mu,
                                       contact_stiffness=self.soft_stiffness if soft else self.cap_stiffness,
                                       contact_damping=self.soft_damping if soft else self.cap_damping,
                                       rgba=(0.2, 0.3, 0.9, 1.0) if soft else (0.95, 0.95, 0.9, 1.0))
                sim.add_cylinder(self.cap_radius, hs, tuple(top - n * (hc + hs / 2)) + q_cap, friction=0.4,
                                 rgba=(0.5, 0.5, 0.55, 1.0))  # the force sensor (aluminium/steel, rigid)
                skill_probe = cap
            skill = _PushSkill(self, robot, S, R_BS, R_BE, sim, tool, skill_probe)
            # the robot knows its payload (the tool's mass, as the real robots' load setting):
            # the spring is capped at the force that, with the tool's weight, presses push_force along z_S
            f_lim = float(np.linalg.norm(self.push_force * ez - mass * GRAVITY))
            ctl = CartesianImpedance(robot, model, q0, force_limit=f_lim)
            rec = rollout(sim, robot, ctl, skill, settle_time=self.settle_time, duration=skill.duration)
            final = skill.final_pose
            t, signals = trial_signals(rec, robot, model, np.random.default_rng(noise_seed), S)
            meta = skill_meta(self, robot, backend.plugin_name, outcome, seed, skill.phases, model, S)
        final_depth = None
        if final is not None:  # the lowest point along z_S of the sphere below the true top
            final_depth = float((final[:3] + r * ez - top) @ ez)
        f = np.asarray(skill.force, float)
        meta.update({
            "xi": float(self.xi), "phi": float(self.phi), "surface_normal": [float(x) for x in -ez],
            "surface_error": float(dz), "friction": float(mu), "cap_offset": [float(x) for x in off],
            "final_depth": final_depth,
            "surface_force": [float(f.mean()), float(f.std())] if len(f) else [0.0, 0.0],
        })
        onset = {"success": None, "no_surface": skill.touch_time(), "soft_surface": skill.onset,
                 "displaced": skill.onset}[outcome]
        return Trial(t=t, signals=signals, label=outcome, onset=onset, meta=meta)
