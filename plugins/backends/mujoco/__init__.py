"""The MuJoCo backend (entry point ``plugins.backends.mujoco:MuJoCoBackend``).

The plugin and its parameters are here; modules: ``sim`` (the Sim: robot state,
stepping, sensing), ``model`` (the robot's committed MJCF file, written by ``mjcf``
from its URDF, or the URDF converted at load time; queries of the robot alone) and ``scene`` (scene bodies, the grasp, contact queries,
hinged bodies and mechanisms). The ``mujoco`` package of the package index; no model
is downloaded.
"""
from __future__ import annotations

import warnings
from typing import ClassVar

import mujoco

from framework.interfaces import Backend, Robot
from framework.params import integer_at_least, one_of, optional, positive
from plugins.backends.mujoco.sim import MuJoCoSim


def _warn(message: str) -> None:
    warnings.warn(f"mujoco: {message}", RuntimeWarning, stacklevel=2)


# MuJoCo's warnings (an unstable simulation) as Python warnings, instead of its default
# of printing them and appending them to MUJOCO_LOG.TXT in the working directory
mujoco.set_mju_user_warning(_warn)


def impedance_pair(value) -> str | None:
    """Rule of ``contact_impedance``: two numbers in (0, 1), dmin <= dmax."""
    try:
        d0, d1 = (float(x) for x in value)
    except (TypeError, ValueError):
        return "two numbers (dmin, dmax) in (0, 1)"
    if not (0 < d0 <= d1 < 1):
        return "two numbers (dmin, dmax) with 0 < dmin <= dmax < 1"
    return None


class MuJoCoBackend(Backend):
    """MuJoCo (generalized coordinates, soft convex contact constraints).

    Parameters:
        physics_rate: lowest physics rate, Hz: a robot controlled more slowly gets
            ceil(physics_rate / control_rate) physics steps per control cycle with its
            torque held (as on pybullet).
        timestep: physics step, s; None = 1 / physics_rate rounded to divide the control
            period. Must divide the control period.
        integrator: "implicitfast" (implicit in the velocity-dependent forces, the
            finger servos' damping included; MuJoCo's recommendation), "euler",
            "implicit" or "rk4".
        solver: constraint solver, "newton", "cg" or "pgs".
        cone: friction cone, "pyramidal" or "elliptic".
        iterations: most solver iterations per step (it stops once converged).
        tolerance: the solver's convergence tolerance (MuJoCo's ``opt.tolerance``), 1: it
            stops when one iteration lowers the cost, scaled by the inertia, by less, or the
            scaled gradient is below it. 1e-12: with MuJoCo's 1e-8 the Newton solver
            stopped after 2 iterations at a wrong solution in physics steps where the key
            lock's stiff light contacts change state (measured, seed 1: the plug's rest
            stop pushed 16-32 kN for one 0.2 ms step and threw the 20 g plug to 42 rad/s;
            the same step at 1e-10 or 1e-12 takes a third iteration: 7 N; ls_tolerance
            1e-6 alone does not help). With 1e-8 the plug turned 1-12 degrees during the
            key insertion in every seed of 0-7 and the blade snagged in seed 1; with 1e-12
            it stays within 0.25 degrees (seeds 0-7; pybullet: 0.05), 9 % more iterations
            per step, CPU per key, peg or door trial unchanged within noise (medians of 3).
        noslip_iterations: post-solve iterations that remove slip (0: off).
        impratio: ratio of frictional to normal constraint impedance (elliptic cones).
        contact_timeconst: time constant of the contacts' soft constraint (MuJoCo's
            solref[0]), s: smaller is stiffer; keep it >= 2 physics steps (MuJoCo's own
            bound). 0.02 (MuJoCo's default): the peg enters a 0.1 mm clearance hole.
        contact_dampratio: damping ratio of the contacts' soft constraint (solref[1]), 1.
        contact_impedance: (dmin, dmax) of the contacts' impedance (MuJoCo's solimp[0:2], at
            zero and at 1 mm penetration), each in (0, 1): nearer 1 is harder. A contact
            carrying F on a body of effective mass m settles about (1 - d) d F
            timeconst^2 / m deep, so light bodies (a 0.5 g lock wafer) need d near 1.
        min_contact_stiffness: the least static stiffness of a movable scene body's contact,
            N/m. MuJoCo's standard contact is stiffer the heavier the body (about
            m / (c (1 - dmin) timeconst^2); c: 1 on elliptic cones, mu^2 (1 + mu^2) / 2 on
            pyramidal ones), so a light part gets a softer contact than the parts it
            touches: a movable body's contacts get the time constant that gives this
            stiffness where that is shorter than ``contact_timeconst``, and the world a
            physics step of at most half of it (see ``compliance``). 1e6 N/m: 10 N sink
            10 um, well below the tasks' 0.1 mm clearances and tolerances (metal contacts
            are stiffer still: Hertz 1e7-1e8 N/m; Drake's default point contact 1e7 N/m).
            Measured: the key's 0.3 g lock wafers get 0.42 ms and the key world 0.2 ms
            steps; the door's 1.5 kg panel 4 ms at 1 ms steps; peg has no movable body.
        native_ccd: MuJoCo's native convex collision code (True) or its libccd fallback
            (False: slower, but without the wrong contact normals that jam stiff contacts).
    """

    plugin_name: ClassVar[str] = "mujoco"

    param_rules = {
        "physics_rate": positive,
        "timestep": optional(positive),
        "integrator": one_of("implicitfast", "euler", "implicit", "rk4"),
        "solver": one_of("newton", "cg", "pgs"),
        "cone": one_of("pyramidal", "elliptic"),
        "iterations": integer_at_least(1),
        "tolerance": positive,
        "noslip_iterations": integer_at_least(0),
        "impratio": positive,
        "contact_timeconst": positive,
        "contact_dampratio": positive,
        "native_ccd": one_of(True, False),
        "min_contact_stiffness": positive,
        "contact_impedance": impedance_pair,
    }

    def __init__(self, physics_rate: float = 1000.0, timestep: float | None = None,
                 integrator: str = "implicitfast", solver: str = "newton", cone: str = "pyramidal",
                 iterations: int = 100, tolerance: float = 1e-12, noslip_iterations: int = 0, impratio: float = 1.0,
                 contact_timeconst: float = 0.02, contact_dampratio: float = 1.0, native_ccd: bool = True,
                 contact_impedance: tuple = (0.9, 0.95), min_contact_stiffness: float = 1e6):
        self._store_params(locals())

    def create(self, robot: Robot, *, seed: int = 0) -> MuJoCoSim:
        self.validate()
        robot.validate()
        return MuJoCoSim(self, robot, seed=seed)


__all__ = ["MuJoCoBackend", "MuJoCoSim"]
