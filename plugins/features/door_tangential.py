"""Feature ``door_tangential``: the door haptics paper's *haptic interaction vector*.

From a simulated opening (``pose_B_E``: handle contact point in B, ``wrench_B``: force
the hook measures, on the tool, B axes) it fits a circle to the handle's path, which
gives the hinge axis and the radius; from them the opening angle and the component of
the force the operator applies to the handle (the negative of the force on the tool)
along the path's tangent, positive in the opening direction. The vector is the mean
tangential force (N) per ``bin_deg`` bin of opening angle over [0, max_deg) degrees,
NaN where a bin was not reached.

Two estimates of the circle, as in the paper:

- ``online=false``: one least-squares fit to the whole path, after the fact (hinge
  axis from the plane of the path).
- ``online=true``: the paper's eq. 14, the MAP circle under a Gaussian prior on the
  radius from perception (mean ``meta['perceived_radius']``, ``sigma_r``) and Gaussian
  position noise ``sigma_pos``, solved with scipy's BFGS and re-solved as the door opens
  with the samples seen so far; each sample's angle and tangential force use the
  estimate of its own time. Simplification: the hinge axis is taken as the base's z
  axis (vertical hinges, as for every mechanism in the paper), since a short arc does
  not determine its plane. Where the trial's meta gives ``perceived_hinge`` (point and
  direction of the hinge the robot believes in before it moves), the estimate starts
  there, each re-fit starts from the last, and the opening sense is that direction's
  (not the path's turn, which is noise while the door hardly moves).

Recorded trials that already hold ``angle`` (rad) and ``force_tangential`` (N) per
sample (the ``door_haptics`` dataset) are passed through and re-binned.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np
from scipy.optimize import minimize

from framework.errors import ConfigError
from framework.interfaces import Feature, FeatureGives, FeatureSeq, FeatureVec
from framework.params import one_of, positive
from framework.trial import Trial

RECORDED = ("angle", "force_tangential")
_REFIT_STEP = 0.003  # m of handle travel between online re-fits: well below sigma_pos, so little is lost
_MAX_FIT_POINTS = 150  # points per fit; subsampled evenly beyond this (the fit is smooth in them)


# ---------------------------------------------------------------------------------------
# Circle fits
# ---------------------------------------------------------------------------------------
def _plane(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid and unit normal of the best-fit plane (smallest singular direction)."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    return c, vt[-1]


def _basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``axis`` to a right-handed frame."""
    helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(axis, u)


def _kasa(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic circle fit in 2-D (a closed-form start for the iterative fits)."""
    A = np.column_stack([2 * xy, np.ones(len(xy))])
    b = (xy ** 2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    centre = sol[:2]
    r2 = sol[2] + centre @ centre
    return centre, float(np.sqrt(max(r2, 1e-12)))


def _map_circle(xy: np.ndarray, start_centre: np.ndarray, prior_radius: float | None,
                sigma_r: float, sigma_pos: float, start_radius: float | None = None) -> tuple[np.ndarray, float]:
    """Eq. 14: argmin over (centre, r) of sum_i (|p_i - c| - r)^2 / sigma_pos^2
    + (r - r_prior)^2 / sigma_r^2 (no prior term without a prior), by BFGS."""
    # solved in units of sigma_pos: the cost is then well scaled for BFGS's unit first step
    q = xy / sigma_pos
    prior = None if prior_radius is None else prior_radius / sigma_pos
    w = (sigma_pos / sigma_r) ** 2

    def cost(z):
        c, r = z[:2], z[2]
        d = q - c
        dist = np.sqrt((d ** 2).sum(axis=1)) + 1e-12
        res = dist - r
        f = res @ res
        g_c = -2 * ((res / dist)[:, None] * d).sum(axis=0)
        g_r = -2 * res.sum()
        if prior is not None:
            f += w * (r - prior) ** 2
            g_r += 2 * w * (r - prior)
        return f, np.array([g_c[0], g_c[1], g_r])

    c0 = start_centre / sigma_pos
    r0 = float(np.mean(np.linalg.norm(q - c0, axis=1))) if start_radius is None else start_radius / sigma_pos
    res = minimize(cost, np.array([*c0, r0]), jac=True, method="BFGS")
    return res.x[:2] * sigma_pos, float(res.x[2]) * sigma_pos


def _oriented(axis: np.ndarray, centre: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Flip ``axis`` so that the path turns positively about it (angles then increase)."""
    r = points - centre
    turn = np.cross(r[:-1], np.diff(points, axis=0)).sum(axis=0) if len(points) > 1 else axis
    return axis if turn @ axis >= 0 else -axis


def fit_circle(points, prior_radius: float | None = None, sigma_r: float = 0.10,
               sigma_pos: float = 0.01, axis=None, start=None,
               orient: bool = True) -> tuple[np.ndarray, np.ndarray, float]:
    """Circle through 3-D ``points`` (N, 3) in m: (centre (3,), unit axis (3,), radius m).

    The axis is the normal of the path's plane unless ``axis`` is given; it is oriented
    so the path turns positively about it. Without ``prior_radius`` the fit is least
    squares in the plane; with it, the eq. 14 MAP estimate under the radius prior
    N(prior_radius, sigma_r^2) and position noise sigma_pos (m), solved by BFGS. With
    fewer than 3 points only a prior can give a circle (its radius, centre behind the
    first point along the path's normal). ``start`` (centre (3,), radius) warm-starts
    the iteration, e.g. from the previous online estimate. ``orient=False`` keeps the
    given ``axis`` as it is (its sense known from elsewhere: a short or unmoving path's
    turn is noise)."""
    p = np.asarray(points, float).reshape(-1, 3)
    warm = start
    if len(p) < 3 and prior_radius is None:
        raise ValueError("fit_circle needs at least 3 points without a radius prior")
    if axis is None:
        origin, n = _plane(p)
    else:
        origin, n = p.mean(axis=0), np.asarray(axis, float) / np.linalg.norm(axis)
    u, v = _basis(n)
    xy = np.column_stack([(p - origin) @ u, (p - origin) @ v])
    spread = np.ptp(xy, axis=0).max() if len(xy) > 1 else 0.0
    if len(xy) >= 3 and spread > 1e-6:
        start, _ = _kasa(xy)
        if prior_radius is not None:
            # an almost straight arc puts the algebraic centre far away: start on the prior
            # radius, on the side of the path's chord where the path bends (or the first side)
            chord = xy[-1] - xy[0]
            normal = np.array([-chord[1], chord[0]]) / (np.linalg.norm(chord) + 1e-12)
            mid = xy.mean(axis=0)
            side = np.sign((start - mid) @ normal) or 1.0
            start = mid + side * prior_radius * normal
    elif prior_radius is None:
        raise ValueError("fit_circle: the points do not spread out into an arc; give a radius prior")
    else:
        start = xy[0] + np.array([prior_radius, 0.0])
    start_radius = None
    if warm is not None:
        c_prev, start_radius = np.asarray(warm[0], float), float(warm[1])
        start = np.array([(c_prev - origin) @ u, (c_prev - origin) @ v])
    centre2, radius = _map_circle(xy, start, prior_radius, sigma_r, sigma_pos, start_radius)
    centre = origin + centre2[0] * u + centre2[1] * v
    return centre, (_oriented(n, centre, p) if orient or axis is None else n), abs(radius)


# ---------------------------------------------------------------------------------------
# Angle, tangential force, binning
# ---------------------------------------------------------------------------------------
def angle_and_tangential(points: np.ndarray, force_on_tool: np.ndarray, centre: np.ndarray,
                         axis: np.ndarray, start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Opening angle (rad, 0 at ``start``, default the first point) and the tangential
    component (N) of the force applied *to the handle* (-force_on_tool), positive in the
    opening direction (positive rotation about ``axis``)."""
    p = np.asarray(points, float).reshape(-1, 3)
    f_applied = -np.asarray(force_on_tool, float).reshape(-1, 3)
    u0 = (p[0] if start is None else np.asarray(start, float)) - centre
    u0 -= (u0 @ axis) * axis
    u0 /= np.linalg.norm(u0) + 1e-12
    v0 = np.cross(axis, u0)
    r = p - centre
    angle = np.arctan2(r @ v0, r @ u0)
    tangent = np.cross(axis, r)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True) + 1e-12
    return angle, (f_applied * tangent).sum(axis=1)


def bin_forces(angle_rad, force, bin_deg: float = 1.0, max_deg: float = 36) -> np.ndarray:
    """Mean force per bin [k bin_deg, (k+1) bin_deg) deg over [0, max_deg); NaN where no
    sample fell (angles outside the range are ignored)."""
    n_bins = int(np.ceil(max_deg / bin_deg - 1e-9))
    deg = np.degrees(np.asarray(angle_rad, float).ravel())
    f = np.asarray(force, float).ravel()
    ok = np.isfinite(deg) & np.isfinite(f)
    # a hair of tolerance: bin starts stored in radians convert back to k - 1e-15 degrees
    idx = np.floor(deg[ok] / bin_deg + 1e-9).astype(int)
    keep = (idx >= 0) & (idx < n_bins)
    sums = np.bincount(idx[keep], weights=f[ok][keep], minlength=n_bins)
    counts = np.bincount(idx[keep], minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def bin_columns(bin_deg: float, max_deg: float) -> tuple[str, ...]:
    n_bins = int(np.ceil(max_deg / bin_deg - 1e-9))
    return tuple(f"force_deg_{k * bin_deg:g}" for k in range(n_bins))


class DoorTangential(Feature):
    """Haptic interaction vector (mean tangential force in N per angle bin); see the
    module docstring. ``transform`` gives a FeatureVec with columns ``force_deg_<start>``
    and meta (mechanism, mechanism_class, operator, operation, bin_deg, radius_est,
    ...); ``sequence`` gives the per-sample (angle rad, force N) FeatureSeq the detectors
    monitor online."""

    requires: ClassVar[tuple[str, ...]] = ("pose_B_E", "wrench_B")
    param_rules = {
        "bin_deg": positive,
        "max_deg": positive,
        "online": one_of(True, False),
        "sigma_r": positive,
        "sigma_pos": positive,
    }

    def __init__(self, bin_deg: float = 1.0, max_deg: float = 36, online: bool = False,
                 sigma_r: float = 0.10, sigma_pos: float = 0.01):
        self._store_params(locals())

    def gives(self) -> FeatureGives:
        """One haptic vector per trial (``transform``): tangential force per angle bin."""
        return FeatureGives("vector", contents={"door_haptics"}, columns=bin_columns(self.bin_deg, self.max_deg))

    def check_trial(self, trial: Trial) -> None:
        if all(s in trial.signals for s in RECORDED):
            return
        super().check_trial(trial)

    # -- per sample -------------------------------------------------------------------
    def _offline(self, p, f):
        centre, axis, radius = fit_circle(_even(p), sigma_r=self.sigma_r, sigma_pos=self.sigma_pos)
        angle, tang = angle_and_tangential(p, f, centre, axis)
        return angle, tang, radius

    def _online(self, p, f, prior, perceived=None):
        axis = np.array([0.0, 0.0, 1.0])  # vertical hinge (see the module docstring)
        # the perceived hinge (point, direction) starts the estimate and fixes the opening
        # sense: a door that hardly moves (locked) has a path too short to tell either, and
        # a circle guessed from it flipped the tangent (the rising force read as negative)
        start = None
        if perceived is not None:
            perceived = np.asarray(perceived, float)
            axis = perceived[3:] / np.linalg.norm(perceived[3:])
            start = (perceived[:3], prior)
        angle = np.zeros(len(p))
        tang = np.zeros(len(p))
        moved = np.linalg.norm(p - p[0], axis=1)  # displacement, not path length: noise does not add up
        # re-fit every few mm early on, where each sample tells most, then every 10 % of the way;
        # each sample uses the estimate fitted on the samples up to the last re-fit at or before it
        # with a perceived hinge, the path is not fitted before it has moved more than its
        # noise (sigma_pos): a smaller cluster of points says nothing about where the centre is
        first = self.sigma_pos if perceived is not None else 0.0
        fits, last = [0], 0.0
        for i in range(1, len(p)):
            if moved[i] >= first and abs(moved[i] - last) >= max(_REFIT_STEP, 0.1 * last):
                fits.append(i)
                last = moved[i]
        radius = prior
        for k, i in enumerate(fits):
            centre, ax, radius = fit_circle(_even(p[: i + 1]), prior_radius=prior, sigma_r=self.sigma_r,
                                            sigma_pos=self.sigma_pos, axis=axis, start=start,
                                            orient=perceived is None)
            if perceived is not None:
                start = (centre, radius)
            seg = slice(i, fits[k + 1] if k + 1 < len(fits) else len(p))
            angle[seg], tang[seg] = angle_and_tangential(p[seg], f[seg], centre, ax, start=p[0])
        return angle, tang, radius

    def samples(self, trial: Trial) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """(t, angle rad, tangential force N, info) per sample of ``trial``."""
        self.check_trial(trial)
        if all(s in trial.signals for s in RECORDED):
            return (np.asarray(trial.t, float), trial["angle"][:, 0].astype(float),
                    trial["force_tangential"][:, 0].astype(float), {})
        p = np.asarray(trial["pose_B_E"][:, :3], float)
        f = np.asarray(trial["wrench_B"][:, :3], float)
        if len(p) < 3:
            raise ConfigError(f"feature {self.plugin_name or 'door_tangential'!r} needs at least 3 samples; the trial has {len(p)}")
        if self.online:
            prior = trial.meta.get("perceived_radius")
            if prior is None:
                raise ConfigError("door_tangential online=true needs meta['perceived_radius'] (the radius prior, m)")
            angle, tang, radius = self._online(p, f, float(prior), trial.meta.get("perceived_hinge"))
        else:
            angle, tang, radius = self._offline(p, f)
        return np.asarray(trial.t, float), angle, tang, {"radius_est": float(radius)}

    def _meta(self, trial: Trial, info: dict) -> dict:
        keep = ("mechanism", "mechanism_class", "operator", "operation", "condition", "source", "trial",
                "radius", "perceived_radius", "robot", "seed")
        meta = {k: trial.meta[k] for k in keep if k in trial.meta}
        meta.update(info, bin_deg=float(self.bin_deg), onset=trial.onset)
        return meta

    def sequence(self, trial: Trial) -> FeatureSeq:
        """Per sample: columns ``angle`` (rad) and ``force_tangential`` (N) at the trial's
        times (bin indices for recorded vectors); samples with a NaN force are dropped."""
        t, angle, tang, info = self.samples(trial)
        ok = np.isfinite(angle) & np.isfinite(tang)
        return FeatureSeq(t=t[ok], values=np.column_stack([angle[ok], tang[ok]]),
                          columns=("angle", "force_tangential"), label=trial.label, onset=trial.onset,
                          meta=self._meta(trial, info))

    def transform(self, trial: Trial) -> FeatureVec:
        _, angle, tang, info = self.samples(trial)
        values = bin_forces(angle, tang, self.bin_deg, self.max_deg)
        return FeatureVec(values=values, columns=bin_columns(self.bin_deg, self.max_deg), label=trial.label,
                          meta=self._meta(trial, info))


def _even(points: np.ndarray) -> np.ndarray:
    if len(points) <= _MAX_FIT_POINTS:
        return points
    return points[np.linspace(0, len(points) - 1, _MAX_FIT_POINTS).round().astype(int)]
