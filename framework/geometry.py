"""Rigid-body geometry that controllers and tasks share, in plain numpy because it runs
every control cycle: quaternions (x, y, z, w), scalar last as everywhere in the framework,
rotation matrices, and the minimum-jerk profile of point-to-point moves.

Frames: a quaternion or matrix maps vectors of the frame it describes into the frame it
is given in (``R_BE`` turns E coordinates into B coordinates). Angles in rad.
"""
from __future__ import annotations

import math

import numpy as np

#: tool pointing down: x along x_B, z along -z_B (a rotation of pi about x)
Q_DOWN = np.array([1.0, 0.0, 0.0, 0.0])

#: the robot base's orientation R_WB in the world W for each mounting (columns: B's axes
#: in W; gravity is -z of W): upright on a table; on a wall (z_B horizontal, out of the
#: wall, x_B pointing down); hanging from a ceiling (z_B down, x_B as on the table)
MOUNTINGS = {
    "table": np.eye(3),
    "wall": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
    "ceiling": np.diag([1.0, -1.0, -1.0]),
}


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product a b of two quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def quat_conj(a) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    return np.array([-a[0], -a[1], -a[2], a[3]])


def quat_about_z(angle: float) -> np.ndarray:
    """Rotation by ``angle`` (rad) about z."""
    return np.array([0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)])


def rot_z(angle: float) -> np.ndarray:
    """(3, 3) rotation matrix by ``angle`` (rad) about z."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_error(q_des, q) -> np.ndarray:
    """Rotation vector (rad, in the axes both orientations are given in) taking
    orientation ``q`` to ``q_des``, the shorter way round."""
    e = quat_mul(q_des, quat_conj(q))
    if e[3] < 0:
        e = -e
    return 2.0 * e[:3]


def rpy_matrix(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw (rad) as a rotation matrix: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def quat_to_matrix(q) -> np.ndarray:
    """(3, 3) rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a (3, 3) rotation matrix (scipy's conversion)."""
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(R).as_quat()


def slerp(qa, qb, s: float) -> np.ndarray:
    """Spherical linear interpolation from ``qa`` (s = 0) to ``qb`` (s = 1)."""
    from scipy.spatial.transform import Rotation, Slerp
    return Slerp([0.0, 1.0], Rotation.from_quat([qa, qb]))([s]).as_quat()[0]


def min_jerk(s):
    """Fraction of a minimum-jerk move done at the fraction ``s`` of its duration (clipped
    to [0, 1]): 10 s^3 - 15 s^4 + 6 s^5, at rest at both ends (Flash & Hogan 1985).
    ``s`` a float or an array (elementwise, the same operations)."""
    s = np.clip(s, 0.0, 1.0) if isinstance(s, np.ndarray) else min(max(s, 0.0), 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)
