"""Compliant contacts in the units of the Sim contract: a scene body's
``contact_stiffness`` (N/m) and ``contact_damping`` (N s/m) as MuJoCo contact parameters.

MuJoCo's soft contact has no stiffness in N/m: its direct ``solref`` (-k, -b) is a
reference acceleration, and the force also depends on the constraint's regulariser R
(MuJoCo's computation chapter, "soft constraints" and "solver parameters"; the numbers
below follow its ``mj_makeImpedance``). For one contact row with impedance d (flat
``solimp``: d at every depth), k' = -solref[0] / d^2 and b' = -solref[1] / d, the row's
force is f = (-b' v - k' d r - J qacc) / R, so at rest the contact is the spring
K = k' d / R (N/m) exactly, whatever the bodies' true inertia, and the damper C = b' / R
(N s/m); the term -J qacc / R is an inertia 1/R (kg) the constraint adds along the normal.
R = (1 - d) / d * A0, with A0 MuJoCo's approximation of the contact's inverse mass
(``body_invweight0`` of the two bodies). With pyramidal cones the normal is carried by
2 (condim - 1) edges, each with R_py = 2 mu^2 R0 (mu = friction / sqrt(impratio), R0 from
A0 (1 + friction^2)), so the normal's R is R_py / (2 (condim - 1)).

The conversion therefore needs each pair's A0: a compliant body's contacts are explicit
MuJoCo ``<pair>`` elements (one per geom it can touch; MuJoCo then skips those pairs in its
dynamic collision), whose solref/solimp are set from the compiled model's A0. Each
contact point carries the stiffness (as in pybullet, where ``contactStiffness`` acts per
manifold point; a flat face resting on a box or cylinder face makes 4 points in both
engines, so it sinks F / (4 K); Drake's point contact makes one).

Movable bodies (the same pairs, for every free, hinged or mechanism body of the scene):
MuJoCo's standard solref (timeconst tc, dampratio z) makes a contact row the static
spring K = d^2 / (dmax^2 tc^2 z^2 R) with the R above, i.e. about m / (c (1 - d) tc^2): a
0.3 g lock wafer gets a thousandth of the stiffness of a body of a few hundred grams from
the same settings and sinks tenths of a millimetre under its spring. Each such pair gets
the time constant that makes it ``min_contact_stiffness`` N/m stiff (``light_timeconst``)
where that is shorter than the default, and the world a physics step of at most half of
the shortest (MuJoCo's bound: timeconst >= 2 steps).

Impedance: d is chosen so that the added inertia 1/R is 1 % of the pair's mass (1 / A0),
or more where the explicit spring and damper need it to stay stable at the physics step
h (1/R >= h^2 K and >= h C): the contact is then close to a pure spring-damper. Known
limitation: MuJoCo's friction on such a contact is soft too: inside the cone it acts as a
viscous force of (mu^2 / 2) C (pyramidal) rather than a sticking one.
"""
from __future__ import annotations

import math

import mujoco

#: MuJoCo's bounds on the impedance (mjMINIMP, mjMAXIMP) and the added inertia's share
_MIN_IMP, _MAX_IMP = 1e-4, 0.9999
_ADDED_INERTIA_SHARE = 0.01  # of the pair's mass 1 / A0


def normal_factor(friction: float, cone: int, condim: int, impratio: float) -> float:
    """R of the contact's normal per unit (1 - d) / d * A0 (see the module docstring): 1
    for elliptic cones and frictionless contacts, mu^2 (1 + friction^2) / (condim - 1)
    for pyramidal ones."""
    if condim == 1 or cone == mujoco.mjtCone.mjCONE_ELLIPTIC:
        return 1.0
    mu2 = friction * friction / impratio
    return 2.0 * mu2 * (1.0 + friction * friction) / (2 * (condim - 1))


def direct_solref(stiffness: float, damping: float, inv_weight: float, friction: float, *, cone: int,
                  condim: int = 3, impratio: float = 1.0, timestep: float = 1e-3) -> tuple[list, list]:
    """(solref, solimp) of a contact pair that make each of its contact points the spring
    ``stiffness`` (N/m) and damper ``damping`` (N s/m) along the normal. ``inv_weight``:
    the pair's A0 (1/kg; MuJoCo's ``body_invweight0[:, 0]`` of both bodies summed)."""
    if not (stiffness > 0 and damping >= 0 and inv_weight > 0 and (friction > 0 or condim == 1)):
        raise ValueError(f"mujoco: a compliant pair needs stiffness > 0 N/m, damping >= 0 N s/m, a movable body "
                         f"and friction > 0 (or condim 1), got {stiffness!r}, {damping!r}, {inv_weight!r}, "
                         f"{friction!r}")
    c = normal_factor(friction, cone, condim, impratio)
    added = max(_ADDED_INERTIA_SHARE / inv_weight, timestep ** 2 * stiffness, timestep * damping)  # kg, = 1/R
    x = 1.0 / (added * c * inv_weight)  # (1 - d) / d
    d = min(_MAX_IMP, max(_MIN_IMP, 1.0 / (1.0 + x)))
    R = c * (1.0 - d) / d * inv_weight
    return [-stiffness * d * R, -damping * d * R], [d, d, 0.001, 0.5, 2.0]


def light_timeconst(k_min: float, inv_weight: float, friction: float, *, cone: int, solimp, dampratio: float,
                    condim: int = 3, impratio: float = 1.0) -> float:
    """Time constant (s) of MuJoCo's standard solref that makes a contact row with A0
    ``inv_weight`` (1/kg) the static spring ``k_min`` (N/m) at the impedance of a shallow
    penetration (``solimp[0]``; see the module docstring); inf where A0 is 0."""
    d, dmax = float(solimp[0]), float(solimp[1])
    c = normal_factor(friction, cone, condim, impratio)
    if inv_weight <= 0 or c <= 0:
        return math.inf  # nothing moves along the normal (A0 = 0) or no friction edges: no bound
    return d / (dmax * dampratio * math.sqrt(k_min * c * (1.0 - d) * inv_weight))


def light_mass_bound(k_min: float, timeconst: float, dampratio: float, solimp) -> float:
    """Mass (kg) above which a movable body's default contacts (``timeconst``,
    ``dampratio``) are at least ``k_min`` N/m stiff for friction <= 1 and either cone
    (normal factor <= 1, A0 <= 1/m), with a factor 2 for the other body's share of A0:
    lighter bodies get explicit pairs."""
    d = float(solimp[0])
    return 2.0 * k_min * (1.0 - d) * (timeconst * dampratio) ** 2 / d ** 2


def series(a: float | None, b: float | None) -> float | None:
    """Two compliances in series (N/m or N s/m); None is rigid."""
    if a is None or b is None:
        return a if b is None else b
    return a * b / (a + b) if a + b > 0 else 0.0


def weld_parents(spec) -> dict:
    """For every body of ``spec`` (by name): (its weld body, the weld body of that body's
    parent), as MuJoCo's collision filter sees them: a body without joints moves with its
    parent; the world is ''."""
    out = {}

    def walk(body, weld, parent_weld):
        for child in body.bodies:
            own = child.name if len(child.joints) else weld
            out[child.name] = (own, weld if own == child.name else parent_weld)
            walk(child, own, out[child.name][1])

    walk(spec.worldbody, "", "")
    return out


def excluded(spec) -> set:
    """The body-name pairs of the spec's ``<exclude>`` elements, both orders."""
    out = set()
    for e in spec.excludes:
        out |= {(e.bodyname1, e.bodyname2), (e.bodyname2, e.bodyname1)}
    return out


def can_collide(g, h, welds: dict, excludes: set = frozenset()) -> bool:
    """Whether MuJoCo's dynamic collision would test geoms g and h: compatible bits, not
    excluded, not on one weld body, not parent and child (unless the parent is the world),
    not both static."""
    if not ((g.contype & h.conaffinity) or (h.contype & g.conaffinity)):
        return False
    if (g.parent.name, h.parent.name) in excludes:
        return False
    (wg, pg), (wh, ph) = welds.get(g.parent.name, ("", "")), welds.get(h.parent.name, ("", ""))
    if wg == wh:
        return False
    return not ((wg and wh) and (pg == wh or ph == wg))


def contact_friction(g, h) -> float:
    """The smaller Coulomb coefficient of the two geoms (what the backend's geom priorities
    give a dynamic contact)."""
    return float(min(g.friction[0], h.friction[0]))
