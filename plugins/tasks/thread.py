"""A thread as contact geometry, and the regrasp a parallel gripper needs to turn a screw
further than its wrist's range: helpers of the screw task (plugins/tasks/screw.py).

Thread model: the internal thread of the hole is a single helical ridge built from
primitive boxes (``n_seg`` per revolution, each tilted by the helix angle), the screw's
thread a single short tooth at its tip. Nothing couples them but contact: the tooth
rides on the ridge's upper flank, climbs it when the screw turns counter-clockwise and
falls off the ridge's start edge, one pitch deep, once per revolution (the engagement
click); turned clockwise it follows the groove under the first coil and advances one
pitch per revolution.

Coordinates are those of the skill frame S: origin on the surface at the hole axis, z
into the hole (depth), angles about z_S (positive = clockwise seen from above = the
tightening sense of a right-hand thread). A helix coordinate phi >= 0 counts the angle
from the ridge's start edge along the thread; the ridge's upper flank lies at depth
``z_start + pitch * phi / (2 pi)``.

The regrasp itself is the Sim's grasp handle: ``sim.attach_to_ee`` returns it and
``sim.release`` opens it (framework.interfaces.Sim). The Drake Sim cannot release: its
welds are fixed when the plant is built (a SAP weld constraint,
``MultibodyPlant.AddWeldConstraint`` switched by ``SetConstraintActiveStatus``, could).
"""
from __future__ import annotations

import math

import numpy as np

from framework.scene import Box, Cylinder


def _quat_zx(yaw: float, tilt: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of R_z(yaw) R_x(tilt)."""
    cz, sz = math.cos(yaw / 2), math.sin(yaw / 2)
    cx, sx = math.cos(tilt / 2), math.sin(tilt / 2)
    return (cz * sx, sz * sx, sz * cx, cz * cx)


def _quat_zy(yaw: float, tilt: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of R_z(yaw) R_y(tilt)."""
    cz, sz = math.cos(yaw / 2), math.sin(yaw / 2)
    cy, sy = math.cos(tilt / 2), math.sin(tilt / 2)
    return (-sz * sy, cz * sy, sz * cy, cz * cy)


def helix_angle(pitch: float, radius: float) -> float:
    """Lead angle (rad) of a helix of ``pitch`` (m/rev) at ``radius`` (m)."""
    return math.atan2(pitch, 2 * math.pi * radius)


def hole_shapes(*, pitch: float, z_start: float, turns: float, r_ridge: float, r_wall: float,
                ridge_thickness: float, depth: float, countersink: float = 0.0, n_seg: int = 36,
                n_wall: int = 12, start_angle: float = 0.0, r_contact: float | None = None) -> list[Box]:
    """Boxes (S coordinates) of a threaded hole: a plain bore of radius ``r_wall`` from
    just below the surface to ``depth``, entered through a 90 degree countersink that
    widens the bore by ``countersink`` (m, radially; 0: none), and a helical ridge from
    the bore wall in to ``r_ridge`` whose upper flank starts at depth ``z_start`` at
    angle ``start_angle`` and winds ``turns`` revolutions down. ``r_contact`` is the
    radius whose helix angle the facets take (where the tooth touches). The first facet
    is half as thick from below: the lead-in of a real thread start."""
    r_out = r_wall + 0.3e-3  # the ridge roots inside the wall: no gap at its base
    lam = helix_angle(pitch, r_contact or 0.5 * (r_ridge + r_wall))
    dphi = 2 * math.pi / n_seg
    half_rad = 0.5 * (r_out - r_ridge)
    half_tan = 1.02 * r_out * math.tan(dphi / 2)  # overlap a little: no slits between facets
    shapes = []
    for k in range(int(math.ceil(turns * n_seg))):
        phi = (k + 0.5) * dphi
        top = z_start + pitch * phi / (2 * math.pi)
        t = ridge_thickness * (0.5 if k == 0 else 1.0)
        yaw = start_angle + phi
        r_m = r_ridge + half_rad
        shapes.append(Box((half_rad, half_tan, t / 2),
                          (r_m * math.cos(yaw), r_m * math.sin(yaw), top + t / 2) + _quat_zx(yaw, lam)))
    # bore wall: its top (the countersink's upper edge) stays 0.3 mm below the surface,
    # so only the (compliant) seat carries the head, up to a clamp force of seat
    # stiffness * 0.3 mm
    top_cs, wall = 3e-4, 2e-3
    top_wall = top_cs + countersink
    hz = 0.5 * (depth - top_wall)
    w = 1.1 * (r_wall + wall) * math.tan(math.pi / n_wall)
    for k in range(n_wall):
        a = 2 * math.pi * k / n_wall
        r_c = r_wall + wall / 2
        shapes.append(Box((wall / 2, w, hz), (r_c * math.cos(a), r_c * math.sin(a), top_wall + hz) + _quat_zx(a, 0.0)))
    if countersink > 0:
        shapes += _countersink(r_wall, countersink, top_cs, wall, n_wall)
    shapes.append(Box((r_wall + wall, r_wall + wall, 1e-3), (0.0, 0.0, depth + 1e-3, 0.0, 0.0, 0.0, 1.0)))
    return shapes


def _countersink(r_wall: float, width: float, top: float, thickness: float, n: int) -> list[Box]:
    """A 90 degree cone of ``n`` plates (S coordinates) from radius ``r_wall + width`` at
    depth ``top`` down to ``r_wall`` at depth ``top + width``: its inclined faces push a
    screw arriving off-centre towards the axis, instead of the flat wall top catching it."""
    half_slant = 0.5 * width * math.sqrt(2.0)
    w = 1.05 * (r_wall + width + thickness) * math.tan(math.pi / n)  # overlap: no slits between plates
    s = 0.5 * thickness / math.sqrt(2.0)  # the plate's centre lies behind its face
    r_m, z_m = r_wall + 0.5 * width + s, top + 0.5 * width + s
    out = []
    for k in range(n):
        a = 2 * math.pi * k / n
        out.append(Box((thickness / 2, w, half_slant),
                       (r_m * math.cos(a), r_m * math.sin(a), z_m) + _quat_zy(a, -math.pi / 4)))
    return out


def seat_shapes(*, r_hole: float, size: float = 9e-3, thickness: float = 1e-3) -> list[Box]:
    """A square frame of four boxes (S coordinates) around the bore, top face on the
    surface (depth 0): the seat the screw head is tightened against."""
    a = r_hole + 1e-4
    h = 0.5 * (size - a)
    c = a + h
    t = thickness / 2
    q = (0.0, 0.0, 0.0, 1.0)
    return [Box((h, size, t), (c, 0.0, t) + q), Box((h, size, t), (-c, 0.0, t) + q),
            Box((a, h, t), (0.0, c, t) + q), Box((a, h, t), (0.0, -c, t) + q)]


def screw_shapes(*, head_radius: float, head_height: float, shank_radius: float, length: float,
                 thread_length: float, core_radius: float, tooth_radius: float, tooth_width: float,
                 tooth_thickness: float, tooth_angle: float, pitch: float, damaged: bool = False) -> list:
    """Shapes of the screw in its body frame (origin at the head's centre = the grasp
    point, z along the axis towards the tip, like S when it stands in the hole).
    ``length``: head underside to tip. The thread is one tooth at the tip at
    ``tooth_angle`` about z, its underside tilted like the ridge's flank; ``damaged``
    replaces it by a full ring (a flattened lead thread that cannot enter the groove)."""
    z_head = head_height / 2
    z_tip = z_head + length
    shank = length - thread_length
    q0 = (0.0, 0.0, 0.0, 1.0)
    shapes = [Cylinder(head_radius, head_height, (0.0, 0.0, 0.0) + q0),
              Cylinder(shank_radius, shank, (0.0, 0.0, z_head + shank / 2) + q0),
              Cylinder(core_radius, thread_length, (0.0, 0.0, z_tip - thread_length / 2) + q0)]
    r_in = core_radius - 2e-4  # the tooth roots inside the core
    if damaged:
        shapes.append(Cylinder(tooth_radius, tooth_thickness, (0.0, 0.0, z_tip - tooth_thickness / 2) + q0))
    else:
        r_m = 0.5 * (r_in + tooth_radius)
        lam = helix_angle(pitch, 0.5 * (core_radius + tooth_radius))
        shapes.append(Box((0.5 * (tooth_radius - r_in), tooth_width / 2, tooth_thickness / 2),
                          (r_m * math.cos(tooth_angle), r_m * math.sin(tooth_angle), z_tip - tooth_thickness / 2)
                          + _quat_zx(tooth_angle, lam)))
    return shapes


def unwrap(prev: float, wrapped: float) -> float:
    """The angle equal to ``wrapped`` modulo 2 pi that is closest to ``prev``."""
    return prev + (wrapped - prev + math.pi) % (2 * math.pi) - math.pi


def angle_about_z(R: np.ndarray) -> float:
    """Rotation angle (rad, wrapped) of a rotation matrix about its z axis."""
    return math.atan2(R[1, 0], R[0, 0])
