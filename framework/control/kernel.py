"""The per-cycle arithmetic of the Cartesian impedance controller and of the rollout's
recording, compiled with numba: the law of framework.control.impedance (see its
docstring for the equations, frames and units) on 6 x dof matrices and short vectors,
and the fused control cycle of framework.control.rollout (``measure``: the state and the
chain model's pose, J and bias; ``act``: the law and the recorded row).

Why compiled: at 1 kHz the law is ~30 small-array numpy operations and a 6 x 6 solve per
cycle, each costing 0.5-2 µs of numpy call overhead for a few dozen flops (measured with
benchmarks/bench_speed.py: the law took 33 µs of a 1 ms pybullet cycle in numpy, as
much as the engine's dynamics queries). Written as loops, the same arithmetic costs ~1-2 µs
and builds no Python object. The loops run in the order of the equations; results
differ from numpy's (BLAS, LAPACK) by rounding only.

``cache=True``: the compiled code is kept next to this file (``__pycache__``), so a new
process loads it instead of compiling (~1-2 s once per numba version).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from framework.control.chain import jacobian_and_bias


@njit(cache=True)
def shift_point(pose, J, offset, out_pose, out_J):
    """The control point P at ``offset`` (m, in E) from E: ``out_pose`` (7,) = (p_E +
    R_BE offset, E's orientation) and ``out_J`` (6, dof) = J_E with v_P = v_E + w x r,
    r = R_BE offset (m, B)."""
    x, y, z, w = pose[3], pose[4], pose[5], pose[6]
    ox, oy, oz = offset[0], offset[1], offset[2]
    rx = (1 - 2 * (y * y + z * z)) * ox + 2 * (x * y - z * w) * oy + 2 * (x * z + y * w) * oz
    ry = 2 * (x * y + z * w) * ox + (1 - 2 * (x * x + z * z)) * oy + 2 * (y * z - x * w) * oz
    rz = 2 * (x * z - y * w) * ox + 2 * (y * z + x * w) * oy + (1 - 2 * (x * x + y * y)) * oz
    out_pose[0] = pose[0] + rx
    out_pose[1] = pose[1] + ry
    out_pose[2] = pose[2] + rz
    for i in range(3, 7):
        out_pose[i] = pose[i]
    for c in range(J.shape[1]):
        wx, wy, wz = J[3, c], J[4, c], J[5, c]
        out_J[0, c] = J[0, c] - (-rz * wy + ry * wz)
        out_J[1, c] = J[1, c] - (rz * wx - rx * wz)
        out_J[2, c] = J[2, c] - (-ry * wx + rx * wy)
        out_J[3, c] = wx
        out_J[4, c] = wy
        out_J[5, c] = wz


@njit(cache=True)
def _solve6(A, y):
    """x with A x = y (A (6, 6) overwritten): Gaussian elimination, partial pivoting."""
    n = 6
    for col in range(n):
        piv = col
        for r in range(col + 1, n):
            if abs(A[r, col]) > abs(A[piv, col]):
                piv = r
        if A[piv, col] == 0.0:
            raise ValueError("singular Jacobian: J J^T has no inverse")
        if piv != col:
            for c in range(n):
                A[col, c], A[piv, c] = A[piv, c], A[col, c]
            y[col], y[piv] = y[piv], y[col]
        for r in range(col + 1, n):
            f = A[r, col] / A[col, col]
            for c in range(col, n):
                A[r, c] -= f * A[col, c]
            y[r] -= f * y[col]
    for r in range(n - 1, -1, -1):
        s = y[r]
        for c in range(r + 1, n):
            s -= A[r, c] * y[c]
        y[r] = s / A[r, r]
    return y


@njit(cache=True)
def impedance_torque(q, dq, pose, J, b, p_des, q_des, v_ff, use_vff, posture, K, D, kn, dn, tau_max,
                     e_max, axis, m_max, integ, dt, tau):
    """The impedance law of one cycle into ``tau`` (dof,) N m, clipped to ``tau_max``.
    ``e_max`` < 0: no force limit; ``m_max`` < 0: no moment limit; ``integ`` (n, 4)
    rows [axis, gain 1/s, limit m s, value m s] of the integral action (value updated in
    place). Returns whether the force limit capped the spring."""
    e = np.empty(6)
    for i in range(3):
        e[i] = p_des[i] - pose[i]
    for r in range(integ.shape[0]):
        i = int(integ[r, 0])
        v = min(max(integ[r, 3] + e[i] * dt, -integ[r, 2]), integ[r, 2])
        integ[r, 3] = v
        e[i] += integ[r, 1] * v
    saturated = False
    if e_max >= 0.0:
        nrm = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        saturated = nrm > e_max
        if saturated:
            s = e_max / nrm
            for i in range(3):
                e[i] *= s
    # rotation error: 2 vec(q_des conj(q_E)), the shorter way round
    ax, ay, az, aw = q_des[0], q_des[1], q_des[2], q_des[3]
    bx, by, bz, bw = -pose[3], -pose[4], -pose[5], pose[6]
    ex = aw * bx + ax * bw + ay * bz - az * by
    ey = aw * by - ax * bz + ay * bw + az * bx
    ez = aw * bz + ax * by - ay * bx + az * bw
    ew = aw * bw - ax * bx - ay * by - az * bz
    sgn = -2.0 if ew < 0 else 2.0
    e[3], e[4], e[5] = sgn * ex, sgn * ey, sgn * ez
    n = q.shape[0]
    F = np.empty(6)
    for r in range(6):
        v = 0.0
        for c in range(n):
            v += J[r, c] * dq[c]
        F[r] = K[r] * e[r] - D[r] * v
        if use_vff:
            F[r] += D[r] * v_ff[r]
    if m_max >= 0.0:
        m = F[3] * axis[0] + F[4] * axis[1] + F[5] * axis[2]
        if abs(m) > m_max:
            d = m - math.copysign(m_max, m)
            for i in range(3):
                F[3 + i] -= d * axis[i]
    tau0 = np.empty(n)
    for c in range(n):
        tau0[c] = kn * (posture[c] - q[c]) - dn * dq[c]
    A = np.empty((6, 6))
    y = np.empty(6)
    for r in range(6):
        for s in range(6):
            v = 0.0
            for c in range(n):
                v += J[r, c] * J[s, c]
            A[r, s] = v
        v = 0.0
        for c in range(n):
            v += J[r, c] * tau0[c]
        y[r] = v
    x = _solve6(A, y)
    for c in range(n):
        v = 0.0
        for r in range(6):
            v += J[r, c] * (F[r] - x[r])
        t = v + tau0[c] + b[c]
        tau[c] = min(max(t, -tau_max[c]), tau_max[c])
    return saturated


def row_width(dof: int) -> int:
    """Columns of one recorded row (``record_row``): q, dq, tau (dof each), pose (7),
    J (6 dof, row-major)."""
    return 9 * dof + 7


@njit(cache=True)
def record_row(k, q, dq, tau, pose, J, ROWS):
    """Row ``k`` of the rollout's buffer ``ROWS`` (N, ``row_width``): joint state,
    commanded torque, control-point pose and Jacobian of one cycle."""
    n = q.shape[0]
    for c in range(n):
        ROWS[k, c] = q[c]
        ROWS[k, n + c] = dq[c]
        ROWS[k, 2 * n + c] = tau[c]
    for i in range(7):
        ROWS[k, 3 * n + i] = pose[i]
    o = 3 * n + 7
    for r in range(6):
        for c in range(n):
            ROWS[k, o + r * n + c] = J[r, c]


# -- the fused control cycle ---------------------------------------------------------------
# One cycle in two compiled calls around the skill's ``command``: ``measure`` (the arm state
# copied in, the chain model's pose, J and bias, the shift to the control point) and ``act``
# (the impedance law and the recorded row). Each numba call costs ~0.1 µs per argument, so
# the controller's constants travel packed in one array (``CartesianImpedance.packed``,
# layout ``_cfg``) and the cycle's state in another (layout ``state_views``).

def state_size(dof: int) -> int:
    """Length of the fused cycle's state array: q, dq (dof), pose (7), J (6 dof), b (dof),
    then E's pose (7) and J (6 dof) before the shift to the control point."""
    return 15 * dof + 14


@njit(cache=True)
def state_views(S, n):
    """Views (q, dq, pose, J (6, n), b, pose_E, J_E (6, n)) of a state array ``S``."""
    o = 2 * n
    J = S[o + 7:o + 7 + 6 * n].reshape((6, n))
    o2 = 9 * n + 7
    return (S[0:n], S[n:o], S[o:o + 7], J, S[8 * n + 7:o2], S[o2:o2 + 7],
            S[o2 + 7:o2 + 7 + 6 * n].reshape((6, n)))


@njit(cache=True)
def _cfg(cfg, n):
    """Views of a packed controller: (offset flag, offset (3,) m in E, K (6,), D (6,),
    k_n, d_n, e_max, moment axis (3,), m_max, dt, tau_max (n,))."""
    return (cfg[0], cfg[1:4], cfg[4:10], cfg[10:16], cfg[16], cfg[17], cfg[18], cfg[19:22], cfg[22], cfg[23],
            cfg[24:24 + n])


@njit(cache=True)
def _measure(q_src, dq_src, fb, ib, cfg, S, p_src, quat_src, engine_pose):
    n = q_src.shape[0]
    q, dq, pose, J, b, pose_E, J_E = state_views(S, n)
    for c in range(n):
        q[c] = q_src[c]
        dq[c] = dq_src[c]
    jacobian_and_bias(q, dq, fb, ib, pose_E, J_E, b)
    if engine_pose:  # (x, y, z, w) from the scalar-first quaternion, w >= 0
        s = -1.0 if quat_src[0] < 0.0 else 1.0
        for i in range(3):
            pose_E[i] = p_src[i]
            pose_E[3 + i] = s * quat_src[1 + i]
        pose_E[6] = s * quat_src[0]
    if cfg[0] != 0.0:
        shift_point(pose_E, J_E, cfg[1:4], pose, J)
    else:
        pose[:] = pose_E
        J[:, :] = J_E


@njit(cache=True)
def measure(q_src, dq_src, fb, ib, cfg, S):
    """The measured state of one cycle into ``S``: q, dq copied from the engine's
    ``q_src``, ``dq_src`` (rad, rad/s), the pose, J and bias of the chain model (``fb``,
    ``ib``: ``ChainModel.fb``, ``.ib``) at E, then moved to the control point."""
    _measure(q_src, dq_src, fb, ib, cfg, S, q_src, q_src, False)


@njit(cache=True)
def measure_at(q_src, dq_src, fb, ib, cfg, S, p_src, quat_src):
    """``measure`` with E's pose from the engine: position ``p_src`` (3,) m and the
    scalar-first quaternion ``quat_src`` (w, x, y, z) in B, stored as (x, y, z, w) with
    w >= 0 (q and -q are the same rotation; the law's rotation error is sign-free)."""
    _measure(q_src, dq_src, fb, ib, cfg, S, p_src, quat_src, True)


@njit(cache=True)
def act(k, S, cfg, integ, p_des, q_des, v_ff, use_vff, posture, tau, ROWS):
    """The impedance law on the state ``S`` (``measure``) into ``tau`` and row ``k`` of
    ``ROWS``; returns whether the force limit capped the spring (``impedance_torque``)."""
    n = tau.shape[0]
    q, dq, pose, J, b = state_views(S, n)[:5]
    _, _, K, D, kn, dn, e_max, axis, m_max, dt, tau_max = _cfg(cfg, n)
    saturated = impedance_torque(q, dq, pose, J, b, p_des, q_des, v_ff, use_vff, posture, K, D, kn, dn, tau_max,
                                 e_max, axis, m_max, integ, dt, tau)
    record_row(k, q, dq, tau, pose, J, ROWS)
    return saturated


# -- the joint-space servo (framework.control.servo) ----------------------------------------
@njit(cache=True)
def servo_torque(q, dq, b, q_des, dq_des, kp, kd, tau_max, tau):
    """The joint servo of one cycle into ``tau`` (dof,) N m: kp (q_des - q) +
    kd (dq_des - dq) + b, clipped to ``tau_max``."""
    for c in range(q.shape[0]):
        t = kp[c] * (q_des[c] - q[c]) + kd[c] * (dq_des[c] - dq[c]) + b[c]
        tau[c] = min(max(t, -tau_max[c]), tau_max[c])


@njit(cache=True)
def act_servo(k, S, gains, q_des, dq_des, tau, ROWS):
    """The joint servo on the state ``S`` (``measure``; ``gains`` rows kp, kd, tau_max)
    into ``tau`` and row ``k`` of ``ROWS``."""
    n = tau.shape[0]
    q, dq, pose, J, b = state_views(S, n)[:5]
    servo_torque(q, dq, b, q_des, dq_des, gains[0], gains[1], gains[2], tau)
    record_row(k, q, dq, tau, pose, J, ROWS)
