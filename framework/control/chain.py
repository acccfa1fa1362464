"""A compiled rigid-body model of a robot arm, built once from its URDF: forward
kinematics, the geometric Jacobian, bias torques, inverse dynamics (recursive
Newton-Euler) and the joint-space inertia, for the controller's and the estimators'
*model* of the robot on every engine.

What is modelled: the URDF's kinematic tree with the fixed base (the root link) at
``base`` in the world W (the robot's mounting, ``Robot.base_pose``; default the origin
with identity orientation, W = B), gravity (0, 0, -9.81) m/s^2 in W (as every engine
here sets it); poses and Jacobians are in W. The arm joints (revolute, continuous or prismatic; their order is
the order of q) move; every other joint is held: the ones named in ``frozen`` at the
value given (the fingers at their commanded opening, m or rad), the other movable ones
at 0 (as the engines hold joints they do not command in the robot-only queries), fixed
joints as they are. Links rigidly attached to an arm joint's child link (by held or
fixed joints) are merged into that body: one composite mass, centre of mass and inertia
per arm joint. Each link's mass and inertia are multiplied by its ``mass_scale`` factor
(the model error the engines draw, ``plugins/backends/common.mass_factor``); links the
URDF declares massless keep their rotational inertia (as pybullet and MuJoCo do). Units
SI; poses (7,) = position m + quaternion (x, y, z, w); Jacobians (6, dof) at a frame's
origin, linear rows first, B axes, as ``Sim.control_inputs`` gives them.

Why hand-written: the engines answer these queries through their Python bindings (a
few µs per query plus the state to set: the model's J and bias took 19 µs of a pybullet
cycle, 42 µs on Drake, benchmarks/bench_speed.py), and no library on the package lists is
callable from inside a numba-compiled loop: Pinocchio (``pin``) has the same algorithms
in C++ but is reached through its Python bindings, one call per query per cycle and one
per sample of a recording (not measured here), and would need the engines' mass factors
and frozen fingers applied to its model all the same. Written as loops over the 6-7
joints of an arm, one cycle's pose, J and bias are one compiled call of ~2 µs and a
recording's inverse dynamics ~1 µs per sample. The results agree with the engines' to
rounding (tests/test_chain.py: every robot, every engine). ``cache=True`` as in
``kernel.py``.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Mapping, Sequence

import numpy as np
from numba import njit

from framework.errors import ConfigError
from framework.geometry import quat_to_matrix, rpy_matrix
from framework.interfaces import Dynamics

#: gravity in B, m/s^2 (the engines' setting)
GRAVITY = np.array((0.0, 0.0, -9.81))
_REVOLUTE, _PRISMATIC = 0, 1


# -- the compiled kernels ------------------------------------------------------------------
@njit(cache=True)
def _kinematics(q, parent, jtype, XR, Xp, axis, R, p, z, Rj, Q):
    """World (B) rotation R (n, 3, 3) and origin p (n, 3) of each arm body and its joint
    axis z (n, 3) at q; body i's frame is its joint frame moved by q[i]. Rj, Q: (3, 3)
    workspaces."""
    n = parent.shape[0]
    for i in range(n):
        par = parent[i]
        if par < 0:
            for r in range(3):
                p[i, r] = Xp[i, r]
                for c in range(3):
                    Rj[r, c] = XR[i, r, c]
        else:
            for r in range(3):
                v = p[par, r]
                for c in range(3):
                    v += R[par, r, c] * Xp[i, c]
                    s = 0.0
                    for k in range(3):
                        s += R[par, r, k] * XR[i, k, c]
                    Rj[r, c] = s
                p[i, r] = v
        ax, ay, az = axis[i, 0], axis[i, 1], axis[i, 2]
        for r in range(3):
            z[i, r] = Rj[r, 0] * ax + Rj[r, 1] * ay + Rj[r, 2] * az
        if jtype[i] == _REVOLUTE:
            # Rodrigues: rotation by q about the (unit) axis, in the joint frame
            cq, sq = math.cos(q[i]), math.sin(q[i])
            t = 1.0 - cq
            Q[0, 0] = cq + ax * ax * t
            Q[0, 1] = ax * ay * t - az * sq
            Q[0, 2] = ax * az * t + ay * sq
            Q[1, 0] = ay * ax * t + az * sq
            Q[1, 1] = cq + ay * ay * t
            Q[1, 2] = ay * az * t - ax * sq
            Q[2, 0] = az * ax * t - ay * sq
            Q[2, 1] = az * ay * t + ax * sq
            Q[2, 2] = cq + az * az * t
            for r in range(3):
                for c in range(3):
                    R[i, r, c] = Rj[r, 0] * Q[0, c] + Rj[r, 1] * Q[1, c] + Rj[r, 2] * Q[2, c]
        else:
            for r in range(3):
                p[i, r] += z[i, r] * q[i]
                for c in range(3):
                    R[i, r, c] = Rj[r, c]


@njit(cache=True)
def _frame(R, p, body, FR, Fp, out_R, out_p):
    """A frame fixed in ``body`` (rotation FR, origin Fp in the body frame): its rotation
    and origin in B (body < 0: the base)."""
    for r in range(3):
        if body < 0:
            out_p[r] = Fp[r]
            for c in range(3):
                out_R[r, c] = FR[r, c]
        else:
            v = p[body, r]
            for c in range(3):
                v += R[body, r, c] * Fp[c]
                out_R[r, c] = R[body, r, 0] * FR[0, c] + R[body, r, 1] * FR[1, c] + R[body, r, 2] * FR[2, c]
            out_p[r] = v


@njit(cache=True)
def _jacobian(parent, jtype, p, z, body, pf, J):
    """J (6, n) of the point ``pf`` (B) moving with ``body``: columns of the joints on the
    path from the base to ``body``, zero elsewhere."""
    for c in range(J.shape[1]):
        for r in range(6):
            J[r, c] = 0.0
    i = body
    while i >= 0:
        zx, zy, zz = z[i, 0], z[i, 1], z[i, 2]
        if jtype[i] == _REVOLUTE:
            dx, dy, dz = pf[0] - p[i, 0], pf[1] - p[i, 1], pf[2] - p[i, 2]
            J[0, i] = zy * dz - zz * dy
            J[1, i] = zz * dx - zx * dz
            J[2, i] = zx * dy - zy * dx
            J[3, i], J[4, i], J[5, i] = zx, zy, zz
        else:
            J[0, i], J[1, i], J[2, i] = zx, zy, zz
        i = parent[i]


@njit(cache=True)
def _rnea(dq, ddq, g, parent, jtype, mass, com, inertia, R, p, z, tau, W):
    """Recursive Newton-Euler in B axes after ``_kinematics``: the joint torques (N m, or
    N for a prismatic joint) that give ``ddq`` at velocities ``dq`` under gravity ``g``
    (B, m/s^2) into ``tau``. ``com`` (n, 3) and ``inertia`` (n, 3, 3, about the centre of
    mass) are in each body's frame. W: (5 n, 3) workspace (rows by body: angular
    velocity, angular acceleration, origin acceleration, force, moment about the origin;
    the bodies' inertia enters as I_B = R I R^T, applied as R (I (R^T v)))."""
    n = parent.shape[0]
    for i in range(n):
        par = parent[i]
        if par < 0:
            rx, ry, rz = p[i, 0], p[i, 1], p[i, 2]
            wx = wy = wz = dwx = dwy = dwz = 0.0
            ax, ay, az = -g[0], -g[1], -g[2]
        else:
            rx, ry, rz = p[i, 0] - p[par, 0], p[i, 1] - p[par, 1], p[i, 2] - p[par, 2]
            wx, wy, wz = W[par, 0], W[par, 1], W[par, 2]
            dwx, dwy, dwz = W[n + par, 0], W[n + par, 1], W[n + par, 2]
            ax, ay, az = W[2 * n + par, 0], W[2 * n + par, 1], W[2 * n + par, 2]
        # the origin's acceleration carried from the parent: dw_p x r + w_p x (w_p x r)
        ux, uy, uz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        ax += dwy * rz - dwz * ry + wy * uz - wz * uy
        ay += dwz * rx - dwx * rz + wz * ux - wx * uz
        az += dwx * ry - dwy * rx + wx * uy - wy * ux
        zx, zy, zz = z[i, 0], z[i, 1], z[i, 2]
        v, acc = dq[i], ddq[i]
        cx, cy, cz = wy * zz - wz * zy, wz * zx - wx * zz, wx * zy - wy * zx  # w_p x z
        if jtype[i] == _REVOLUTE:
            dwx += cx * v + zx * acc
            dwy += cy * v + zy * acc
            dwz += cz * v + zz * acc
            wx += zx * v
            wy += zy * v
            wz += zz * v
        else:
            ax += 2.0 * v * cx + zx * acc
            ay += 2.0 * v * cy + zy * acc
            az += 2.0 * v * cz + zz * acc
        W[i, 0], W[i, 1], W[i, 2] = wx, wy, wz
        W[n + i, 0], W[n + i, 1], W[n + i, 2] = dwx, dwy, dwz
        W[2 * n + i, 0], W[2 * n + i, 1], W[2 * n + i, 2] = ax, ay, az
        # centre of mass offset c (B) and its acceleration a + dw x c + w x (w x c)
        c0, c1, c2 = com[i, 0], com[i, 1], com[i, 2]
        cx = R[i, 0, 0] * c0 + R[i, 0, 1] * c1 + R[i, 0, 2] * c2
        cy = R[i, 1, 0] * c0 + R[i, 1, 1] * c1 + R[i, 1, 2] * c2
        cz = R[i, 2, 0] * c0 + R[i, 2, 1] * c1 + R[i, 2, 2] * c2
        ux, uy, uz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
        mi = mass[i]
        fx = mi * (ax + dwy * cz - dwz * cy + wy * uz - wz * uy)
        fy = mi * (ay + dwz * cx - dwx * cz + wz * ux - wx * uz)
        fz = mi * (az + dwx * cy - dwy * cx + wx * uy - wy * ux)
        # moment about the centre of mass in body axes: I dw_b + w_b x I w_b
        bwx = R[i, 0, 0] * wx + R[i, 1, 0] * wy + R[i, 2, 0] * wz
        bwy = R[i, 0, 1] * wx + R[i, 1, 1] * wy + R[i, 2, 1] * wz
        bwz = R[i, 0, 2] * wx + R[i, 1, 2] * wy + R[i, 2, 2] * wz
        bdx = R[i, 0, 0] * dwx + R[i, 1, 0] * dwy + R[i, 2, 0] * dwz
        bdy = R[i, 0, 1] * dwx + R[i, 1, 1] * dwy + R[i, 2, 1] * dwz
        bdz = R[i, 0, 2] * dwx + R[i, 1, 2] * dwy + R[i, 2, 2] * dwz
        I = inertia[i]
        Iwx = I[0, 0] * bwx + I[0, 1] * bwy + I[0, 2] * bwz
        Iwy = I[1, 0] * bwx + I[1, 1] * bwy + I[1, 2] * bwz
        Iwz = I[2, 0] * bwx + I[2, 1] * bwy + I[2, 2] * bwz
        hx = I[0, 0] * bdx + I[0, 1] * bdy + I[0, 2] * bdz + bwy * Iwz - bwz * Iwy
        hy = I[1, 0] * bdx + I[1, 1] * bdy + I[1, 2] * bdz + bwz * Iwx - bwx * Iwz
        hz = I[2, 0] * bdx + I[2, 1] * bdy + I[2, 2] * bdz + bwx * Iwy - bwy * Iwx
        # in B, plus c x f: the moment about the body origin
        W[3 * n + i, 0], W[3 * n + i, 1], W[3 * n + i, 2] = fx, fy, fz
        W[4 * n + i, 0] = R[i, 0, 0] * hx + R[i, 0, 1] * hy + R[i, 0, 2] * hz + cy * fz - cz * fy
        W[4 * n + i, 1] = R[i, 1, 0] * hx + R[i, 1, 1] * hy + R[i, 1, 2] * hz + cz * fx - cx * fz
        W[4 * n + i, 2] = R[i, 2, 0] * hx + R[i, 2, 1] * hy + R[i, 2, 2] * hz + cx * fy - cy * fx
    for i in range(n - 1, -1, -1):
        fx, fy, fz = W[3 * n + i, 0], W[3 * n + i, 1], W[3 * n + i, 2]
        mx, my, mz = W[4 * n + i, 0], W[4 * n + i, 1], W[4 * n + i, 2]
        if jtype[i] == _REVOLUTE:
            tau[i] = z[i, 0] * mx + z[i, 1] * my + z[i, 2] * mz
        else:
            tau[i] = z[i, 0] * fx + z[i, 1] * fy + z[i, 2] * fz
        par = parent[i]
        if par >= 0:
            rx, ry, rz = p[i, 0] - p[par, 0], p[i, 1] - p[par, 1], p[i, 2] - p[par, 2]
            W[3 * n + par, 0] += fx
            W[3 * n + par, 1] += fy
            W[3 * n + par, 2] += fz
            W[4 * n + par, 0] += mx + ry * fz - rz * fy
            W[4 * n + par, 1] += my + rz * fx - rx * fz
            W[4 * n + par, 2] += mz + rx * fy - ry * fx


@njit(cache=True)
def _workspace(n):
    """R (n, 3, 3), p, z (n, 3), two (3, 3) and the RNEA's (5 n, 3) workspaces."""
    return (np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((3, 3)), np.empty((3, 3)),
            np.empty((5 * n, 3)))


def pack(parent, jtype, XR, Xp, axis, mass, com, inertia, g, body, FR, Fp) -> tuple[np.ndarray, np.ndarray]:
    """The model as two flat arrays (float, int) for the compiled entry points: a numba
    call costs ~0.1 µs per array argument, so one cycle's call takes four instead of
    sixteen. Layout: ``_unpack``."""
    fb = np.concatenate([np.ravel(x) for x in (XR, Xp, axis, mass, com, inertia, g, FR, Fp)]).astype(float)
    ib = np.concatenate((parent, jtype, [body])).astype(np.int64)
    return fb, ib


@njit(cache=True)
def _unpack(fb, ib):
    """Views of ``pack``'s arrays: (parent, jtype, XR, Xp, axis, mass, com, inertia, g,
    body, FR, Fp)."""
    n = (ib.shape[0] - 1) // 2
    o = 0
    XR = fb[o:o + 9 * n].reshape((n, 3, 3))
    o += 9 * n
    Xp = fb[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    axis = fb[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    mass = fb[o:o + n]
    o += n
    com = fb[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    inertia = fb[o:o + 9 * n].reshape((n, 3, 3))
    o += 9 * n
    g = fb[o:o + 3]
    FR = fb[o + 3:o + 12].reshape((3, 3))
    Fp = fb[o + 12:o + 15]
    return ib[:n], ib[n:2 * n], XR, Xp, axis, mass, com, inertia, g, ib[2 * n], FR, Fp


@njit(cache=True)
def _pose(Rf, pf, pose):
    """pose (7,) = (pf, the quaternion (x, y, z, w) of Rf with w >= 0, Drake's sign)."""
    t = Rf[0, 0] + Rf[1, 1] + Rf[2, 2]
    if t > 0.0:
        s = 2.0 * math.sqrt(1.0 + t)
        w, x, y, z = 0.25 * s, (Rf[2, 1] - Rf[1, 2]) / s, (Rf[0, 2] - Rf[2, 0]) / s, (Rf[1, 0] - Rf[0, 1]) / s
    elif Rf[0, 0] > Rf[1, 1] and Rf[0, 0] > Rf[2, 2]:
        s = 2.0 * math.sqrt(1.0 + Rf[0, 0] - Rf[1, 1] - Rf[2, 2])
        w, x, y, z = (Rf[2, 1] - Rf[1, 2]) / s, 0.25 * s, (Rf[0, 1] + Rf[1, 0]) / s, (Rf[0, 2] + Rf[2, 0]) / s
    elif Rf[1, 1] > Rf[2, 2]:
        s = 2.0 * math.sqrt(1.0 + Rf[1, 1] - Rf[0, 0] - Rf[2, 2])
        w, x, y, z = (Rf[0, 2] - Rf[2, 0]) / s, (Rf[0, 1] + Rf[1, 0]) / s, 0.25 * s, (Rf[1, 2] + Rf[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + Rf[2, 2] - Rf[0, 0] - Rf[1, 1])
        w, x, y, z = (Rf[1, 0] - Rf[0, 1]) / s, (Rf[0, 2] + Rf[2, 0]) / s, (Rf[1, 2] + Rf[2, 1]) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    nrm = math.sqrt(w * w + x * x + y * y + z * z)
    pose[0], pose[1], pose[2] = pf[0], pf[1], pf[2]
    pose[3], pose[4], pose[5], pose[6] = x / nrm, y / nrm, z / nrm, w / nrm


@njit(cache=True)
def jacobian_and_bias(q, dq, fb, ib, pose, J, b):
    """The controller's model queries of one cycle on the packed model (``pack``): the
    pose (7,) of its frame, J (6, n) there and the bias torques C(q, dq) dq + g(q) (n,)
    into ``pose``, ``J`` and ``b``."""
    parent, jtype, XR, Xp, axis, mass, com, inertia, g, body, FR, Fp = _unpack(fb, ib)
    n = parent.shape[0]
    R, p, z, Rj, Q, W = _workspace(n)
    _kinematics(q, parent, jtype, XR, Xp, axis, R, p, z, Rj, Q)
    pf = W[0]  # the frame's origin; W is free until the RNEA
    _frame(R, p, body, FR, Fp, Rj, pf)
    _pose(Rj, pf, pose)
    _jacobian(parent, jtype, p, z, body, pf, J)
    b[:] = 0.0  # the accelerations: none
    _rnea(dq, b, g, parent, jtype, mass, com, inertia, R, p, z, b, W)


@njit(cache=True)
def frame_state(q, fb, ib, body, FR, Fp, pose, J):
    """The pose (7,) of the frame (``body``, FR, Fp) at q and its Jacobian ``J`` (6, n)."""
    parent, jtype, XR, Xp, axis = _unpack(fb, ib)[:5]
    R, p, z, Rj, Q, W = _workspace(parent.shape[0])
    _kinematics(q, parent, jtype, XR, Xp, axis, R, p, z, Rj, Q)
    pf = W[0]
    _frame(R, p, body, FR, Fp, Rj, pf)
    _pose(Rj, pf, pose)
    _jacobian(parent, jtype, p, z, body, pf, J)


@njit(cache=True)
def inverse_dynamics_batch(Q, DQ, DDQ, fb, ib, out):
    """Row k of ``out`` (N, n): M(q_k) ddq_k + C(q_k, dq_k) dq_k + g(q_k)."""
    parent, jtype, XR, Xp, axis, mass, com, inertia, g = _unpack(fb, ib)[:9]
    R, p, z, Rj, Qw, W = _workspace(parent.shape[0])
    for k in range(Q.shape[0]):
        _kinematics(Q[k], parent, jtype, XR, Xp, axis, R, p, z, Rj, Qw)
        _rnea(DQ[k], DDQ[k], g, parent, jtype, mass, com, inertia, R, p, z, out[k], W)


@njit(cache=True)
def mass_matrix(q, fb, ib, M):
    """M(q) (n, n) into ``M``: column j is the inverse dynamics of a unit acceleration
    of joint j at rest without gravity."""
    parent, jtype, XR, Xp, axis, mass, com, inertia = _unpack(fb, ib)[:8]
    n = parent.shape[0]
    R, p, z, Rj, Q, W = _workspace(n)
    _kinematics(q, parent, jtype, XR, Xp, axis, R, p, z, Rj, Q)
    zero, e, col, g0 = np.zeros(n), np.zeros(n), np.empty(n), np.zeros(3)
    for j in range(n):
        e[:] = 0.0
        e[j] = 1.0
        _rnea(zero, e, g0, parent, jtype, mass, com, inertia, R, p, z, col, W)
        for i in range(n):
            M[i, j] = col[i]


# -- the URDF and the composite bodies -----------------------------------------------------
def _origin(el) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), p (3,)) of an element's ``<origin>`` (identity where there is none)."""
    o = None if el is None else el.find("origin")
    if o is None:
        return np.eye(3), np.zeros(3)
    xyz = [float(x) for x in o.get("xyz", "0 0 0").split()]
    rpy = [float(x) for x in o.get("rpy", "0 0 0").split()]
    return rpy_matrix(rpy), np.array(xyz)


def _axis_motion(axis, jtype: str, value: float) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of a joint's motion by ``value`` (rad or m) about / along ``axis`` (unit)."""
    if jtype in ("revolute", "continuous"):
        x, y, z = axis
        c, s = math.cos(value), math.sin(value)
        t = 1.0 - c
        R = np.array([[c + x * x * t, x * y * t - z * s, x * z * t + y * s],
                      [y * x * t + z * s, c + y * y * t, y * z * t - x * s],
                      [z * x * t - y * s, z * y * t + x * s, c + z * z * t]])
        return R, np.zeros(3)
    if jtype == "prismatic":
        return np.eye(3), np.asarray(axis) * value
    return np.eye(3), np.zeros(3)


def _link_inertia(link) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass kg, centre of mass m, inertia about it kg m^2, both in the link frame)."""
    inertial = link.find("inertial")
    if inertial is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    R, c = _origin(inertial)
    m_el, i_el = inertial.find("mass"), inertial.find("inertia")
    mass = float(m_el.get("value", "0")) if m_el is not None else 0.0
    v = {k: float(i_el.get(k, "0")) if i_el is not None else 0.0 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    I = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]])
    return max(mass, 0.0), c, R @ I @ R.T


class _Urdf:
    """The URDF's tree: links (name -> element), joints by child link (name -> (element,
    parent link, type, R, p of the origin, unit axis)) and the root link."""

    def __init__(self, path: str):
        try:
            root = ET.parse(path).getroot()
        except (OSError, ET.ParseError) as e:
            raise ConfigError(f"chain model: cannot read the URDF {path!r}: {e}") from None
        self.links = {link.get("name"): link for link in root.findall("link")}
        self.joints, self.by_name = {}, {}
        for j in root.findall("joint"):
            R, p = _origin(j)
            ax = j.find("axis")
            axis = np.array([float(x) for x in (ax.get("xyz") if ax is not None else "1 0 0").split()])
            axis = axis / max(np.linalg.norm(axis), 1e-300)  # fixed joints may give none
            rec = (j.find("parent").get("link"), j.get("type"), R, p, axis, j.get("name"))
            self.joints[j.find("child").get("link")] = rec
            self.by_name[j.get("name")] = j.find("child").get("link")
        roots = [n for n in self.links if n not in self.joints]
        if len(roots) != 1:
            raise ConfigError(f"chain model: the URDF {path!r} has {len(roots)} root links, needs one")
        self.root = roots[0]


class ChainModel(Dynamics):
    """The rigid-body model of a robot arm from its URDF (see the module docstring):
    ``framework.interfaces.Dynamics`` plus the compiled per-cycle ``jacobian_and_bias``
    and the batched ``inverse_dynamics_batch``; ``fb``, ``ib``: the packed model for
    compiled callers (framework.control.kernel's fused control cycle).

    urdf_path: the robot's URDF (its true parameters). arm_joints: the joints of q, in
    order. frames: frame name -> link name (``robot.frames``); ee_frame: the default
    frame. mass_scale: link name -> factor on its mass and inertia (missing: 1).
    frozen: joint name -> value (rad or m) the joint is held at (``set_frozen`` moves it).
    base: the pose (7,) of the root link in the world W (None: W = B)."""

    def __init__(self, urdf_path: str, arm_joints: Sequence[str], *, frames: Mapping[str, str] | None = None,
                 ee_frame: str | None = None, mass_scale: Mapping[str, float] | None = None,
                 frozen: Mapping[str, float] | None = None, base: Sequence[float] | None = None):
        self._u = u = _Urdf(urdf_path)
        self._base = None if base is None else (quat_to_matrix(np.asarray(base[3:], float)),
                                                np.asarray(base[:3], float))
        for name in arm_joints:
            child = u.by_name.get(name)
            if child is None or u.joints[child][1] not in ("revolute", "continuous", "prismatic"):
                raise ConfigError(f"chain model: arm joint {name!r} is not a revolute, continuous or prismatic "
                                  f"joint of {urdf_path!r}")
        self._arm = {u.by_name[n]: i for i, n in enumerate(arm_joints)}  # child link -> body index
        self.dof = len(arm_joints)
        self._frames = dict(frames or {})
        self._ee = ee_frame
        self._scale = {str(k): float(v) for k, v in (mass_scale or {}).items()}
        unknown = sorted(set(self._scale) - set(u.links))
        if unknown:
            raise ConfigError(f"chain model: mass_scale names links {unknown} that {urdf_path!r} does not have")
        self._frozen: dict[str, float] = {}
        self.g = GRAVITY.copy()
        self.set_frozen(frozen or {})

    @property
    def frozen(self) -> dict[str, float]:
        """Joint name -> the value (rad or m) the model holds it at."""
        return dict(self._frozen)

    def set_frozen(self, values: Mapping[str, float]) -> None:
        """Hold the named non-arm joints at these values (rad or m) from now on."""
        for name in values:
            child = self._u.by_name.get(name)
            if child is None or child in self._arm:
                raise ConfigError(f"chain model: {name!r} is not a non-arm joint of the URDF")
        self._frozen.update({k: float(v) for k, v in values.items()})
        self._build()

    def _owner(self, link: str) -> tuple[int, np.ndarray, np.ndarray]:
        """(arm body, R, p): the body ``link`` moves with (-1: the base) and the link's
        frame in that body's frame, through the held joints."""
        u, R, p = self._u, np.eye(3), np.zeros(3)
        while link != u.root and link not in self._arm:
            parent, jtype, R0, p0, axis, name = u.joints[link]
            Rm, pm = _axis_motion(axis, jtype, self._frozen.get(name, 0.0))
            # T_parent_link = T_origin T_motion; T_parent_x = T_parent_link T_link_x
            R_pl, p_pl = R0 @ Rm, p0 + R0 @ pm
            R, p = R_pl @ R, p_pl + R_pl @ p
            link = parent
        if link in self._arm:
            return self._arm[link], R, p
        if self._base is not None:  # the root link's pose in W
            R_WB, p_WB = self._base
            R, p = R_WB @ R, p_WB + R_WB @ p
        return -1, R, p

    def _build(self) -> None:
        u, n = self._u, self.dof
        self.parent, self.jtype = np.empty(n, np.int64), np.empty(n, np.int64)
        self.XR, self.Xp, self.axis = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 3))
        for child, i in self._arm.items():
            parent, jtype, R0, p0, axis, name = u.joints[child]
            b, R, p = self._owner(parent)
            if b >= i:
                raise ConfigError(f"chain model: arm joint {name!r} comes before the joint that carries it; "
                                  "list the arm joints from the base out")
            self.parent[i], self.jtype[i] = b, _PRISMATIC if jtype == "prismatic" else _REVOLUTE
            self.XR[i], self.Xp[i], self.axis[i] = R @ R0, p + R @ p0, axis
        mass, mc, I_o = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3))  # mass, first moment, inertia about origin
        parts = []
        for name, link in u.links.items():
            b, R, p = self._owner(name)
            if b < 0:
                continue
            m, c, Ic = _link_inertia(link)
            s = self._scale.get(name, 1.0)
            m, Ic, c = m * s, R @ Ic @ R.T * s, p + R @ c
            parts.append((b, m, c, Ic))
            mass[b] += m
            mc[b] += m * c
        self.mass = mass
        self.com = np.where(mass[:, None] > 0, mc / np.where(mass > 0, mass, 1.0)[:, None], 0.0)
        for b, m, c, Ic in parts:
            d = c - self.com[b]
            I_o[b] += Ic + m * (d @ d * np.eye(3) - np.outer(d, d))
        self.inertia = I_o  # about each body's centre of mass, body axes
        self._frame_cache: dict = {}
        #: the packed model (``pack``) of the compiled entry points, end-effector frame;
        #: new arrays after ``set_frozen`` (read them each cycle, not once)
        self.fb, self.ib = pack(self.parent, self.jtype, self.XR, self.Xp, self.axis, self.mass, self.com,
                                  self.inertia, self.g, *self.frame(None))

    def frame(self, frame: str | None) -> tuple[int, np.ndarray, np.ndarray]:
        """(arm body, R, p) of a frame name of ``frames`` or a link name (None: the end
        effector): the body it moves with (-1: the base) and its pose in that body."""
        frame = frame or self._ee
        f = self._frame_cache.get(frame)
        if f is None:
            name = self._frames.get(frame, frame)
            if name not in self._u.links:
                raise KeyError(f"unknown frame {frame!r}; known: {', '.join(self._frames)} or a link name")
            f = self._frame_cache[frame] = self._owner(name)
        return f

    # -- Dynamics ----------------------------------------------------------------------
    def _frame_state(self, q, frame):
        b, FR, Fp = self.frame(frame)
        pose, J = np.empty(7), np.empty((6, self.dof))
        frame_state(np.asarray(q, float), self.fb, self.ib, b, FR, Fp, pose, J)
        return pose, J

    def fk(self, q, frame=None) -> np.ndarray:
        """The quaternion with w >= 0 (Drake's sign; pybullet's and MuJoCo's may be the other)."""
        return self._frame_state(q, frame)[0]

    def jacobian(self, q, frame=None) -> np.ndarray:
        return self._frame_state(q, frame)[1]

    def mass_matrix(self, q) -> np.ndarray:
        M = np.empty((self.dof, self.dof))
        mass_matrix(np.asarray(q, float), self.fb, self.ib, M)
        return M

    def bias_torques(self, q, dq) -> np.ndarray:
        return self.inverse_dynamics(q, dq, np.zeros(self.dof))

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        rows = [np.asarray(x, float).reshape(1, self.dof) for x in (q, dq, ddq)]
        return self.inverse_dynamics_batch(*rows)[0]

    def inverse_dynamics_batch(self, Q, DQ, DDQ) -> np.ndarray:
        """(N, dof) joint torques M(q) ddq + C(q, dq) dq + g(q) (N m), one row per row of
        Q, DQ, DDQ (N, dof) (rad, rad/s, rad/s^2)."""
        Q, DQ, DDQ = (np.ascontiguousarray(x, dtype=float) for x in (Q, DQ, DDQ))
        out = np.empty(Q.shape)
        inverse_dynamics_batch(Q, DQ, DDQ, self.fb, self.ib, out)
        return out

    def jacobian_and_bias(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J (6, dof) at the end effector, bias C(q, dq) dq + g(q) (dof,) N m), new
        arrays: the controller's two model queries of one cycle, one compiled call."""
        return self.control_queries(q, dq)[1:]

    def control_queries(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pose (7,) of the end effector as ``fk``, J (6, dof) there, bias (dof,) N m) at
        (q, dq) (rad, rad/s; float arrays), new arrays, one compiled call."""
        pose, J, b = np.empty(7), np.empty((6, self.dof)), np.empty(self.dof)
        jacobian_and_bias(q, dq, self.fb, self.ib, pose, J, b)
        return pose, J, b
