"""Rethink Robotics Baxter, right arm: 7 revolute joints driven through series elastic
actuators, the electric parallel gripper (two prismatic fingers), a wrist 6-axis
force/torque sensor between the hand and the gripper, and a 4 x 7 taxel pressure array
on each finger pad.

Control rate 500 Hz: the Baxter SDK's joint command and state topics run at 100 Hz by
default and "up to 800 Hz reliably", above a 1 kHz real-time motor loop (Rethink SDK
wiki, "Arm Control Overview"). 100 Hz is too slow for a Cartesian impedance loop
computed outside the robot: the wrist roll carries under 1e-3 kg m^2, so any useful
rotational stiffness or joint damping is unstable at 10 ms steps (checked with the
peg task's controller). The wrist sensor, a Robotiq FT 300, streams at 100 Hz (FT 300
manual, 4.4.2 "Data Stream"): ``ft_E`` holds each reading for 5 cycles.

Model: ``plugins/robots/models/baxter_right_arm.urdf``, derived by
``plugins/robots/reduce_urdf.py`` from example-robot-data's ``baxter.urdf``: the chain
from ``base`` (the base frame B, at the torso) to the gripper, with the package's
masses, centres of mass and arm inertias; the gripper's placeholder inertias
(0.01 kg m^2 on 10-20 g fingers, 2e-8 kg m^2 on the 0.3 kg gripper base) are replaced by
box estimates. The sensor's own thickness and mass are not added (the package's hand
and gripper are kept as they are). The tactile pads replace the package's round
fingertips by flat 16 x 37 mm faces (the tip cylinder's diameter and length), and their
4 x 7 taxel grid spans that whole face (4 x 5.3 mm taxels): the face an object touches
is the face sensed. ``taxels`` turns an engine's contact points on a pad into pressures:
the points of one sample are one contact patch (an engine reports a face-face contact
as the corners of its contact manifold), so a box held flat loads the pad uniformly.
"""
from __future__ import annotations

import math
from functools import lru_cache
from typing import ClassVar

import numpy as np
from scipy.special import erf

from framework.errors import ConfigError
from framework.interfaces import Recording, Robot
from framework.params import non_negative, positive
from plugins.robots.impedance import FT_SENSOR_RULES, IMPEDANCE_RULES, check_cutoff_below_nyquist
from plugins.robots.estimation import wrist_ft_signals
from plugins.robots.reduce_urdf import BAXTER as _BAXTER, BAXTER_TCP_OFFSET
from plugins.robots.urdf_writer import model_path


def taxels(points: np.ndarray, forces: np.ndarray, pad_size=(0.016, 0.037), grid=(4, 7),
           spread: float = 0.0) -> np.ndarray:
    """Pressure (Pa) on each taxel of a pad from the contact points of one sample.

    ``points`` (k, 2 or 3): contact points in the pad frame (x across, y along the
    finger; z, the normal, is ignored), m. ``forces`` (k,): their normal forces, N. The
    pad is ``pad_size`` (m) centred on the origin, divided into ``grid`` = (nx, ny)
    taxels; the result (nx * ny,) is ordered x fastest: index = iy * nx + ix.

    The points of one sample are one contact patch carrying their total (positive) force:
    an engine reports a face-face contact as the corners of its contact manifold with the
    normal force split among them, often all of it on one or two corners, so where the
    force sits among the points is not used. 3 or more points not on a line spread the
    force uniformly over their convex hull in the pad plane (3 corners of a rectangle:
    over the rectangle, see ``_hull``); each taxel's share is the hull's area inside it,
    integrated exactly across the pad and on ``_SUB`` rows per taxel along it. Points on
    a line (a hull narrower than ``_LINE_WIDTH``) spread it uniformly along the segment
    between the two farthest apart; a single point (or a patch finer than the sampling,
    at its centre) puts it where it is. Only the part on the pad is sensed: the force
    inside the pad is the total times the share of the hull's area (the segment's length)
    inside it. On top, the sensor's own blur spreads the load at each place as a
    Gaussian of std ``spread`` (m; 0: none) integrated over each taxel, what would
    spread beyond the pad's edges folded back onto it (``_cell_weights``), so the force
    inside the pad is kept whole and a uniform load stays uniform.
    """
    nx, ny = grid
    sx, sy = float(pad_size[0]), float(pad_size[1])
    out = np.zeros(nx * ny)
    f = np.asarray(forces, float).reshape(-1)
    if f.size == 0:
        return out
    total = float(f[f > 0].sum())
    if total <= 0.0:
        return out
    pts = np.asarray(points, float).reshape(f.size, -1)[:, :2]
    area = (sx / nx) * (sy / ny)
    if f.size >= 3:
        hull = _hull(pts)
        if hull is not None:
            share = _patch_shares(hull, sx, sy, int(nx), int(ny), float(spread))
            if share is not None:
                return share.reshape(-1) * (total / area)
            pts = np.mean(hull[0], axis=0, keepdims=True)
    if len(pts) >= 2:
        share = _line_shares(pts, sx, sy, int(nx), int(ny), float(spread))
        return out if share is None else share.reshape(-1) * (total / area)
    x, y = float(pts[0, 0]), float(pts[0, 1])
    if abs(x) > sx / 2 or abs(y) > sy / 2:
        return out
    ex, ey = _edges(sx, sy, int(nx), int(ny))
    wx = _cell_weights(np.array([x]), ex, spread)[0]
    wy = _cell_weights(np.array([y]), ey, spread)[0]
    return np.outer(wy * (total / (wy.sum() * wx.sum() * area)), wx).reshape(-1)


@lru_cache(maxsize=16)
def _edges(sx: float, sy: float, nx: int, ny: int):
    """The taxels' edges across (nx + 1,) and along (ny + 1,) the pad, m."""
    return np.linspace(-sx / 2, sx / 2, nx + 1), np.linspace(-sy / 2, sy / 2, ny + 1)


#: rows per taxel along the finger (and columns per taxel across it) on which a patch's
#: area is integrated
_SUB = 8
#: m: a hull narrower than this (its area over its longest extent) is a line contact
_LINE_WIDTH = 2e-4
#: |cos| of the angle at a hull's corner below which three points are taken as three
#: corners of a rectangle (within 5 degrees of a right angle)
_RIGHT_ANGLE = math.sin(math.radians(5.0))


def _hull(pts: np.ndarray):
    """(vertices [(x, y), ...] counter-clockwise, area m^2) of the convex hull of ``pts``
    (k >= 3, 2), or None where the points lie on a line (a hull narrower than
    ``_LINE_WIDTH``). A triangle with a right angle (within ``_RIGHT_ANGLE``) is three
    corners of a rectangle and becomes it: pybullet's manifold at times holds only 3 of
    the 4 corners of a box face held flat (measured: the wooden block in kitting).

    Andrew's monotone chain, written here rather than scipy.spatial.ConvexHull: qhull
    took 100-150 us a call here (on two loaded shared cores: 7 us this way), more than
    the whole per-sample budget of a pad at 500 Hz, for the 3-4 points of a manifold."""
    P = sorted(map(tuple, pts.tolist()))

    def half(seq):
        h = []
        for p in seq:
            while len(h) >= 2 and ((h[-1][0] - h[-2][0]) * (p[1] - h[-2][1])
                                   - (h[-1][1] - h[-2][1]) * (p[0] - h[-2][0])) <= 0.0:
                h.pop()
            h.append(p)
        return h[:-1]

    V = half(P) + half(P[::-1])
    if len(V) < 3:
        return None
    if len(V) == 3:  # three corners of a rectangle: the fourth opposite the right angle
        for i in range(3):
            (ax, ay), (bx, by), (cx, cy) = V[i - 1], V[i], V[(i + 1) % 3]
            u, v = (ax - bx, ay - by), (cx - bx, cy - by)
            if abs(u[0] * v[0] + u[1] * v[1]) < _RIGHT_ANGLE * math.hypot(*u) * math.hypot(*v):
                V = [(bx, by), (cx, cy), (ax + cx - bx, ay + cy - by), (ax, ay)]
                break
    area = 0.5 * sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(V, V[1:] + V[:1]))
    xs, ys = [v[0] for v in V], [v[1] for v in V]
    if area < _LINE_WIDTH * math.hypot(max(xs) - min(xs), max(ys) - min(ys)):
        return None
    return V, area


def _patch_shares(hull, sx: float, sy: float, nx: int, ny: int, spread: float) -> np.ndarray | None:
    """(ny, nx) shares of a force spread uniformly over the convex polygon ``hull``
    (``_hull``'s vertices and area) that the taxels sense, after the blur; None where
    the polygon misses every row of the sampling."""
    V, area = hull
    cy, ex, _, wx, wy = _subgrid(sx, sy, nx, ny, spread)
    cl, cr = ex[:-1], ex[1:]
    # each row's chord [xl, xr]: the polygon is the intersection of the half-planes left
    # of its edges; an edge rising (dy > 0) bounds x from above, a falling one from below,
    # level edges only bound y, which the rows' range does
    up, down = [], []
    for (x0, y0), (x1, y1) in zip(V, V[1:] + V[:1]):
        if y1 != y0:
            (up if y1 > y0 else down).append((x0, y0, (x1 - x0) / (y1 - y0)))
    U, D = np.array(up).T, np.array(down).T
    xr = (U[0][:, None] + U[2][:, None] * (cy[None, :] - U[1][:, None])).min(axis=0)
    xl = (D[0][:, None] + D[2][:, None] * (cy[None, :] - D[1][:, None])).max(axis=0)
    ys = [v[1] for v in V]
    xr[(cy < min(ys)) | (cy > max(ys))] = -np.inf  # rows beyond the polygon
    cover = np.maximum(np.minimum(xr[:, None], cr) - np.maximum(xl[:, None], cl), 0.0)
    c = float(cover.sum())
    if c <= 0.0:
        return None
    xs = [v[0] for v in V]
    on_pad = max(xs) <= sx / 2 and min(xs) >= -sx / 2 and max(ys) <= sy / 2 and min(ys) >= -sy / 2
    kept = 1.0 if on_pad else min(1.0, c * (sy / (ny * _SUB)) / area)  # the hull's area on the pad
    return wy.T @ (cover * (kept / c)) @ wx


@lru_cache(maxsize=16)
def _subgrid(sx: float, sy: float, nx: int, ny: int, spread: float):
    """The pad's sampling: row centres along it (ny * _SUB,), column edges across it
    (nx * _SUB + 1,) and row edges along it (ny * _SUB + 1,), m, and the blur's weights
    from the columns onto the taxel columns (nx * _SUB, nx) and from the rows onto the
    taxel rows (ny * _SUB, ny), each row of them summing to 1."""
    cy = (np.arange(ny * _SUB) + 0.5) * sy / (ny * _SUB) - sy / 2
    edges = np.linspace(-sx / 2, sx / 2, nx * _SUB + 1)
    cx = 0.5 * (edges[:-1] + edges[1:])
    rows = np.linspace(-sy / 2, sy / 2, ny * _SUB + 1)
    ex, ey = _edges(sx, sy, nx, ny)
    wx, wy = _cell_weights(cx, ex, spread), _cell_weights(cy, ey, spread)
    return cy, edges, rows, wx / wx.sum(axis=1, keepdims=True), wy / wy.sum(axis=1, keepdims=True)


def _line_shares(pts: np.ndarray, sx: float, sy: float, nx: int, ny: int, spread: float) -> np.ndarray | None:
    """(ny, nx) shares of a force spread uniformly along the segment between the two of
    ``pts`` (k >= 2, 2) farthest apart that the taxels sense, after the blur: the
    segment's length in each cell of the sampling, exactly (cut where it crosses their
    edges); coincident points: the cell holding them. None where it lies off the pad."""
    if len(pts) == 2:
        i, j = 0, 1
    else:
        d = ((pts[:, None] - pts[None, :]) ** 2).sum(axis=2)
        i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    (px, py), (qx, qy) = pts[i].tolist(), pts[j].tolist()
    # the part of the segment p + s (q - p) on the pad, s in [s0, s1] (Liang-Barsky)
    s0, s1 = 0.0, 1.0
    for dp, lo, hi in ((qx - px, -sx / 2 - px, sx / 2 - px), (qy - py, -sy / 2 - py, sy / 2 - py)):
        if dp == 0.0:
            if lo > 0.0 or hi < 0.0:
                return None
        else:
            a_, b_ = sorted((lo / dp, hi / dp))
            s0, s1 = max(s0, a_), min(s1, b_)
    if s0 >= s1:  # off the pad, or touching its edge at one point
        return None
    cy, ex, ey, wx, wy = _subgrid(sx, sy, nx, ny, spread)
    mx, my = len(ex) - 1, len(ey) - 1
    # where it crosses a column or row edge of the sampling
    cuts = [np.array([s0, s1])]
    if qx != px:
        cuts.append((ex - px) * (1.0 / (qx - px)))
    if qy != py:
        cuts.append((ey - py) * (1.0 / (qy - py)))
    s = np.concatenate(cuts)
    s = np.sort(s[(s >= s0) & (s <= s1)])
    ds, mid = np.diff(s), 0.5 * (s[:-1] + s[1:])  # s holds s0 and s1: one piece at least
    ix = np.minimum(((px + sx / 2) * (mx / sx) + mid * ((qx - px) * (mx / sx))).astype(int), mx - 1)
    iy = np.minimum(((py + sy / 2) * (my / sy) + mid * ((qy - py) * (my / sy))).astype(int), my - 1)
    M = np.bincount(iy * mx + ix, ds, minlength=my * mx).reshape(my, mx)  # shares of the whole length
    return wy.T @ M @ wx


def _cell_weights(x: np.ndarray, edges: np.ndarray, spread: float) -> np.ndarray:
    """(k, n) share of a Gaussian (mean x, std spread) in each of the n cells, the part
    beyond the outer edges folded back at them (the blur of the pad's cover does not
    carry load off the pad: a uniform load stays uniform); callers scale each row to sum
    to 1 (the folds beyond a second edge are left out here)."""
    if spread <= 0:
        idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
        w = np.zeros((len(x), len(edges) - 1))
        w[np.arange(len(x)), idx] = 1.0
        return w
    src = np.stack((x, 2 * edges[0] - x, 2 * edges[-1] - x))  # the source and its mirror images
    cdf = 0.5 * (1.0 + erf((edges[None, None, :] - src[:, :, None]) / (spread * math.sqrt(2.0))))
    w = np.diff(cdf, axis=2).sum(axis=0)
    return np.maximum(w, 1e-300)  # a contact far into a corner keeps a non-zero share



class Baxter(Robot):
    """Baxter right arm with a wrist F/T sensor, finger tactile pads and a Cartesian
    impedance controller.

    Parameters (SI units):
        force_noise_std: std of the white noise on each force axis of the wrist sensor,
            N. Robotiq FT 300 (a 6-axis sensor made for such arms): signal noise 0.1 N
            (Robotiq's specification as listed by a sensor selection guide; the datasheet
            itself was not checked offline).
        torque_noise_std: the same for each moment axis, N m (FT 300 specification
            0.005 N m, quoted from memory: an estimate).
        force_bias_std: std of the per-trial offset of each force axis, N (estimate);
            removed from ``wrench_B`` by the unloaded baseline, not from ``ft_E``.
        torque_bias_std: the same for moments, N m (estimate).
        tactile_noise_std: std of the white noise of each taxel, Pa (estimate: about
            10 mN on a 4 x 5.3 mm taxel).
        tactile_spread: std of the spatial spread of a contact's pressure over the pad,
            m (estimate: the elastomer cover spreads a point load over about its
            thickness; what would spread beyond the pad's edge folds back onto it).
        model_error: relative std of the link mass/inertia perturbation of the model used
            for control (drawn per trial). 0.1: the gripper inertias are estimates.
        cart_stiffness_trans, cart_stiffness_rot: Cartesian impedance stiffness, N/m and
            N m/rad (3000 and 100, as for the UR arms: with a softer 600 and 20 the peg
            task's 15 N push held the peg on the plate by friction, which needs about
            10 mm of set-point lag at 600 N/m to slide, and the model error tilted it by
            1.5-4.5 degrees; the arm's series elasticity is not modelled).
        cart_damping_ratio: damping ratio of each Cartesian axis (1 = critical).
        nullspace_stiffness: joint stiffness towards the start posture in the null space,
            N m/rad; low, because the light wrist roll makes larger values (and their
            damping) unstable at 500 Hz.
        calibration_time: unloaded standstill averaged for the sensor baseline, s.
        estimate_cutoff: cut-off of the first-order low-pass on ``wrench_B``, Hz (below
            the 50 Hz Nyquist frequency of the sensor's 100 Hz stream).

    Signals: q, dq, pose_B_E (the grasp point between the pads), ft_E (raw sensor
    reading in the sensor frame, which has the grasp point's axes; quantised to the FT
    300's 0.01 N and 0.001 N m: its stream sends force x 100 and moment x 1000 as
    integers, manual 4.4.2), wrench_B (see ``plugins.robots.estimation.wrist_ft_signals``),
    twist_B (the grasp point's linear then angular velocity in B, m/s and rad/s, J dq: the
    end-point velocity Baxter's ``EndpointState`` reports) and,
    when the recording carries the pads' contacts, tactile_left and tactile_right
    (N, 28) pressures, Pa, ordered as ``taxels`` orders them. Without contact data
    (``rec.extra["contacts"]``, see ``tactile``) the tactile signals are omitted.
    """

    plugin_name: ClassVar[str] = "baxter"
    dof: ClassVar[int] = 7
    control_rate: ClassVar[float] = 500.0  # Hz, see the module docstring
    #: Hz, the FT 300's stream rate
    ft_rate: ClassVar[float] = 100.0
    capabilities: ClassVar[tuple[str, ...]] = ("gripper", "wrist_ft", "flange_ft", "tactile")
    provides: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "twist_B", "ft_E", "wrench_B", "tactile_left",
                                            "tactile_right")

    arm_joints: ClassVar[tuple[str, ...]] = _BAXTER["arm_joints"]
    #: both open with positive values (the right finger's package axis is flipped)
    finger_joints: ClassVar[tuple[str, ...]] = ("r_gripper_l_finger_joint", "r_gripper_r_finger_joint")
    #: "ee": between the pad centres, gripper-base axes (z out of the hand, fingers
    #: moving along y); "flange": the sensor frame (gripper base); "endpoint": the
    #: package's right_gripper frame, 15 mm beyond the pad centres
    frames: ClassVar[dict[str, str]] = {
        "ee": "right_grasp_point", "flange": "right_gripper_base_link", "hand": "right_hand_link",
        "endpoint": "right_gripper", "pad_left": "r_gripper_l_pad", "pad_right": "r_gripper_r_pad",
    }
    ee_frame: ClassVar[str] = "ee"
    contact_links: ClassVar[tuple[str, ...]] = (
        "right_gripper_base_link", "r_gripper_l_finger", "r_gripper_r_finger", "r_gripper_l_pad", "r_gripper_r_pad")
    #: the package's hand -> gripper joint: the sensor sits between hand and gripper
    ft_joint: ClassVar[str | None] = "right_gripper_base_joint"
    tcp_offset: ClassVar[float] = BAXTER_TCP_OFFSET
    #: pad links and their tactile signal names
    pads: ClassVar[dict[str, str]] = {"tactile_left": "r_gripper_l_pad", "tactile_right": "r_gripper_r_pad"}
    #: signal-model version, part of the trial cache key: 1, contact patches over the whole pad face
    version: ClassVar[int] = 1
    pad_size: ClassVar[tuple[float, float]] = _BAXTER["pad_size"]
    #: N/m and N s/m: contact stiffness and damping of the pads' elastomer cover
    #: (estimates: the 20 N grip compresses it by 0.4 mm); a grasp closes the fingers
    #: on the held body with ``grasp_force`` and these contacts carry the grip
    pad_contact_stiffness: ClassVar[float] = 5e4
    pad_contact_damping: ClassVar[float] = 50.0
    pad_grid: ClassVar[tuple[int, int]] = _BAXTER["pad_grid"]
    #: N m: the package's effort limits (shoulder and elbow 50, wrist 15); s1 adds the
    #: largest gravity torque of this model over the joint ranges (56.4 N m in 2000
    #: samples, rounded up), which the real arm's shoulder springs carry (not modelled:
    #: the controller's gravity term stands in for them)
    tau_max: ClassVar[tuple[float, ...]] = (50.0, 107.0, 50.0, 50.0, 15.0, 15.0, 15.0)
    #: m per finger, the package's prismatic range (0.020833 m)
    finger_max: ClassVar[float] = 0.020833
    #: N, the package's finger effort limit
    grasp_force: ClassVar[float] = 20.0
    #: rad: grasp point 0.05 m above work_point, pointing down (E axes: x along x_B,
    #: z along -z_B)
    #: (damped least squares within the joint limits, most margin; 0.02 mm from exact)
    home: ClassVar[tuple[float, ...]] = (0.1445, -0.3338, 0.8844, 1.4938, 2.0424, -0.9621, 0.582)
    #: m in B: in front of the right arm, 0.15 m below the torso origin
    work_point: ClassVar[tuple[float, float, float]] = (0.7, -0.3, -0.15)

    param_rules = {**FT_SENSOR_RULES, "tactile_noise_std": non_negative, "tactile_spread": non_negative,
                   **IMPEDANCE_RULES, "estimate_cutoff": positive}

    def __init__(self, force_noise_std: float = 0.1, torque_noise_std: float = 0.005, force_bias_std: float = 1.0,
                 torque_bias_std: float = 0.05, tactile_noise_std: float = 500.0, tactile_spread: float = 0.002,
                 model_error: float = 0.1, cart_stiffness_trans: float = 3000.0, cart_stiffness_rot: float = 100.0,
                 cart_damping_ratio: float = 1.0, nullspace_stiffness: float = 0.3, calibration_time: float = 0.2,
                 estimate_cutoff: float = 20.0):
        self._store_params(locals())

    def _validate_extra(self) -> None:
        check_cutoff_below_nyquist(self, self.ft_rate, " of the wrist sensor's stream")
        if self.calibration_time * self.control_rate < 2:
            raise ConfigError(f"baxter: calibration_time={self.calibration_time!r} s gives fewer than 2 samples "
                              f"at {self.control_rate} Hz")

    def urdf_path(self) -> str:
        return model_path("baxter_right_arm")

    def tactile(self, contacts, rng: np.random.Generator) -> np.ndarray:
        """(N, 28) pressures, Pa, of one pad from its per-sample contacts: a sequence of
        N pairs (points (k, 3) in the pad frame, m; normal forces (k,), N), each one
        contact patch (``taxels``). Noise is white, readings are clipped at zero (a
        pressure taxel reads no suction). Cost: about 75-95 us per pad-sample on two
        shared, loaded cores (``benchmarks/bench_tactile.py``)."""
        clean = np.array([taxels(pts, f, self.pad_size, self.pad_grid, self.tactile_spread) for pts, f in contacts])
        clean = clean.reshape(len(contacts), self.pad_grid[0] * self.pad_grid[1])
        return np.maximum(clean + rng.normal(0.0, self.tactile_noise_std, clean.shape), 0.0)

    def signals(self, rec: Recording, model, rng: np.random.Generator) -> dict[str, np.ndarray]:
        out = wrist_ft_signals(self, rec, rng, cutoff=self.estimate_cutoff, step=np.array([0.01] * 3 + [0.001] * 3),
                               hold=max(1, round(self.control_rate / self.ft_rate)))
        r = rec.record
        out["twist_B"] = np.einsum("nij,nj->ni", rec.jacobian[r], rec.dq[r])
        contacts = (getattr(rec, "extra", None) or {}).get("contacts", {})
        if all(link in contacts for link in self.pads.values()):
            for name, link in self.pads.items():
                out[name] = self.tactile(contacts[link], rng)[rec.record]
        return out
