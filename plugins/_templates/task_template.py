"""Template task: the smallest complete ``framework.interfaces.Task``. It imports only
``framework``: the scene through the Sim contract, everything control-related from
``framework.control``, no engine and no other plugin. It runs any robot whose signals
include ``wrench_B``, on pybullet, Drake or MuJoCo. Register it in your pyproject.toml::

    [project.entry-points."framework.tasks"]
    press = "my_package.press:PressTask"

and test it with ``framework.testing.parametrize_with_checks([PressTask()], robot=franka,
backend=pybullet)``, the two built by name (``framework.registry.get("robot", "franka")()``):
every outcome runs once, the first twice (see docs/plugins.md).

Skill
    A tool (a cylinder fixed to the end effector, pointing down) stands still with its
    tip ``start_gap`` above where the robot believes the top of a box to be: at
    ``position`` (m, B; default the robot's ``work_point``). This is the calibration
    standstill. ``approach`` (from t = 0): the set-point of the tip descends
    in ``approach_time`` (minimum jerk) to push_force / k_t below the believed top, so
    that the impedance (stiffness k_t, the robot's) pushes with about ``push_force``;
    ``press``: it stays there for ``press_time``.

Outcomes
    success       the tool presses on the box.
    no_surface    the box is missing: the tool sinks through free space. onset: the time
                  at which the set-point reaches the believed top (nominal contact).
    soft_surface  a foam pad (contact stiffness ``soft_stiffness`` N/m, damping 20 N s/m):
                  the tool sinks into it and the force rises more slowly. onset: the first tool-box contact.

Signals (the robot's control rate, t from the start of ``approach``)
    The robot's own (q, dq, pose_B_E, wrench_B, ...) and wrench_S: wrench_B in the axes of
    the skill frame S (origin at the believed centre of the box top, z down into the box,
    x along x_B); pressing gives a negative F_z in S.

Source
    Made up for the template. The true top lies within +-``surface_error`` (uniform) of
    where the robot believes it, as a part placed by hand would; 10 N is a gentle press.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from framework.control import CartesianImpedance, Skill, Target, reach, rollout, skill_meta, trial_signals
from framework.errors import UnsupportedError
from framework.geometry import Q_DOWN, min_jerk
from framework.interfaces import Backend, Robot, Task
from framework.params import non_negative, positive
from framework.trial import Trial


def _point(v) -> str | None:
    """Parameter rule: None or a point (x, y, z), m in B."""
    if v is None or (isinstance(v, (list, tuple)) and len(v) == 3
                     and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
        return None
    return "null (the robot's work_point) or three numbers (x, y, z) in m, base frame"


class _Press(Skill):
    """The tip's set-point descends from ``start_gap`` above the believed top ``S`` to
    ``depth`` below it, then holds. TCP targets: the tip plus ``tool_length`` up."""

    def __init__(self, task: "PressTask", S, depth: float, sim, tool, probe):
        self.task, self.sim, self.tool, self.probe = task, sim, tool, probe
        self.S, self.depth = np.asarray(S[:3], float), depth
        self.end = task.approach_time + task.press_time
        self.phases = [["approach", 0.0], ["press", task.approach_time]]
        self.touch = None  # when the set-point reaches the believed top (s)
        self.onset = None  # the first contact of the tool with ``probe`` (s; None: no box)

    def tcp(self, tip_z: float) -> np.ndarray:
        """TCP position (m, B) with the tip ``tip_z`` m above the believed top."""
        return self.S + (0.0, 0.0, tip_z + self.task.tool_length)

    def command(self, k, t, state):
        if t >= self.end:
            return None  # the skill is over
        gap = self.task.start_gap
        z = gap if t < 0 else gap - (gap + self.depth) * min_jerk(t / self.task.approach_time)
        if self.touch is None and z <= 0.0:
            self.touch = t
        return Target(self.tcp(z), Q_DOWN)

    def observe(self, k, t):
        if self.onset is None and self.probe is not None and t >= 0 and self.sim.in_contact(self.tool, self.probe):
            self.onset = t + self.sim.timestep  # the contact exists after this step


class PressTask(Task):
    __doc__ = __doc__

    plugin_name: ClassVar[str] = "press"  # the name it is registered under
    outcomes: ClassVar[tuple[str, ...]] = ("success", "no_surface", "soft_surface")
    backends: ClassVar[tuple[str, ...]] = ("pybullet", "drake", "mujoco")
    signals: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "wrench_B", "wrench_S")
    adds: ClassVar[tuple[str, ...]] = ("wrench_S",)  # on top of the robot's own

    param_rules = {name: positive for name in ("push_force", "start_gap", "approach_time", "press_time",
                                               "tool_length", "tool_radius", "soft_stiffness")}
    param_rules.update({"settle_time": non_negative, "surface_error": non_negative, "position": _point})

    def __init__(self, push_force: float = 10.0, start_gap: float = 0.005, approach_time: float = 0.5,
                 press_time: float = 0.6, settle_time: float = 0.1, surface_error: float = 0.001,
                 tool_length: float = 0.05, tool_radius: float = 0.01, soft_stiffness: float = 5000.0,
                 position: tuple | None = None):
        self._store_params(locals())

    def check_supported(self, robot: Robot, backend: Backend) -> None:
        super().check_supported(robot, backend)  # the backend, and robots/needs
        if "wrench_B" not in robot.provides:  # wrench_S is computed from it
            raise UnsupportedError(f"task {self.plugin_name!r} needs a robot that senses wrench_B; robot "
                                   f"{robot.plugin_name!r} gives {', '.join(robot.provides)}")

    def run(self, robot: Robot, backend: Backend, outcome: str, seed: int) -> Trial:
        self.check_run(robot, backend, outcome)  # before anything is simulated
        rng = np.random.default_rng(seed)  # every draw of the trial from its seed, in a fixed order
        dz = rng.uniform(-self.surface_error, self.surface_error)
        noise_seed = int(rng.integers(2**31))
        where = robot.work_point if self.position is None else self.position
        S = np.concatenate((where, Q_DOWN))  # believed centre of the box top
        start = np.concatenate((S[:3] + (0.0, 0.0, self.start_gap + self.tool_length), Q_DOWN))  # TCP
        top = S[:3] + (0.0, 0.0, dz)  # the true top
        with backend.create(robot, seed=seed) as sim:
            q0 = reach(sim.model, start, np.asarray(robot.home, float), robot, "press", S, "position")
            sim.reset(q0)
            tool = sim.add_cylinder(self.tool_radius, self.tool_length, mass=0.05, friction=1.0)
            sim.attach_to_ee(tool, (0.0, 0.0, self.tool_length / 2, 0.0, 0.0, 0.0, 1.0))  # z_E points down
            box = None
            if outcome != "no_surface":
                soft = {"contact_stiffness": self.soft_stiffness, "contact_damping": 20.0}
                box = sim.add_box((0.04, 0.04, 0.02), tuple(top - (0.0, 0.0, 0.02)) + (0.0, 0.0, 0.0, 1.0),
                                  **(soft if outcome == "soft_surface" else {}))
            skill = _Press(self, S, self.push_force / robot.cart_stiffness_trans, sim, tool, box)
            rec = rollout(sim, robot, CartesianImpedance(robot, sim.model, q0), skill, settle_time=self.settle_time)
            tip_z = sim.body_pose(tool)[2] - self.tool_length / 2
            t, signals = trial_signals(rec, robot, sim.model, np.random.default_rng(noise_seed), S)
            meta = skill_meta(self, robot, backend.plugin_name, outcome, seed, skill.phases, sim.model, S)
        meta.update({"surface_error": float(dz), "final_tip_depth": float(top[2] - tip_z)})  # m below the true top
        onset = {"success": None, "no_surface": skill.touch, "soft_surface": skill.onset}[outcome]
        return Trial(t=t, signals=signals, label=outcome, onset=onset, meta=meta)
