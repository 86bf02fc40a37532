"""Trajectory metrics (numpy only): ATE as the seed paper's eq. 10, RPE, final yaw error.

ATE: RMS of the position error, the reference linearly interpolated at the estimate's
timestamps (estimate poses outside the reference's time span are left out), no alignment unless
asked (``Alignment.SE2``: the rotation and translation minimising the error, Umeyama/Kabsch
without scale). RPE: for each estimate pose i, the pose j at which the reference has travelled
``delta_mm`` of path further; the RMS of the translation error of the relative pose.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from .se2 import relative, wrap_angle


class MetricsError(ValueError):
    """Trajectories that cannot be compared (no overlap in time, too few poses)."""


class Alignment(str, enum.Enum):
    NONE = "none"
    SE2 = "se2"


@dataclass(frozen=True)
class Result:
    ate_mm: float
    rpe_mm: float
    final_yaw_err_deg: float
    n: int

    def as_dict(self) -> dict:
        return {
            "ate_mm": self.ate_mm,
            "rpe_mm": self.rpe_mm,
            "final_yaw_err_deg": self.final_yaw_err_deg,
            "n": self.n,
        }


def interpolate(t_ref, xy_ref, yaw_ref, t):
    """Reference at times ``t`` (linear; yaw interpolated unwrapped). Returns (xy, yaw, inside)."""
    t_ref = np.asarray(t_ref, float)
    t = np.asarray(t, float)
    inside = (t >= t_ref[0] - 1e-9) & (t <= t_ref[-1] + 1e-9)
    yaw_u = np.unwrap(np.asarray(yaw_ref, float))
    x = np.interp(t, t_ref, xy_ref[:, 0])
    y = np.interp(t, t_ref, xy_ref[:, 1])
    return np.column_stack([x, y]), np.interp(t, t_ref, yaw_u), inside


def align_se2(xy_est, xy_ref):
    """Rotation angle and translation mapping the estimate onto the reference (least squares)."""
    me, mr = xy_est.mean(axis=0), xy_ref.mean(axis=0)
    a, b = xy_est - me, xy_ref - mr
    h = a.T @ b
    ang = np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    c, s = np.cos(ang), np.sin(ang)
    R = np.array([[c, -s], [s, c]])
    return ang, mr - R @ me


def evaluate(t_est, xy_est_mm, yaw_est_rad, t_ref, xy_ref_mm, yaw_ref_rad,
             align: Alignment = Alignment.NONE, delta_mm: float = 100.0) -> Result:
    t_est = np.asarray(t_est, float)
    xy_est = np.asarray(xy_est_mm, float)
    yaw_est = np.asarray(yaw_est_rad, float)
    t_ref = np.asarray(t_ref, float)
    if t_ref.size < 2 and not (t_ref.size == 1 and t_est.size >= 1):
        raise MetricsError("the reference needs at least one pose")
    xy_r, yaw_r, inside = interpolate(t_ref, np.asarray(xy_ref_mm, float), yaw_ref_rad, t_est)
    if not np.any(inside):
        raise MetricsError("the estimate and the reference do not overlap in time")
    xy_e, yaw_e, xy_r, yaw_r = xy_est[inside], yaw_est[inside], xy_r[inside], yaw_r[inside]
    if Alignment(align) is Alignment.SE2:
        ang, tr = align_se2(xy_e, xy_r)
        c, s = np.cos(ang), np.sin(ang)
        xy_e = xy_e @ np.array([[c, s], [-s, c]]) + tr
        yaw_e = yaw_e + ang
    err = np.linalg.norm(xy_e - xy_r, axis=1)
    ate = float(np.sqrt(np.mean(err**2)))
    final_yaw = float(np.degrees(wrap_angle(yaw_e[-1] - yaw_r[-1])))
    return Result(ate_mm=ate, rpe_mm=rpe(xy_e, yaw_e, xy_r, yaw_r, delta_mm),
                  final_yaw_err_deg=final_yaw, n=int(err.size))


def time_overlap(t_est, t_ref) -> tuple[float, float]:
    """The fraction of each trajectory's time span (estimate, reference) that the other's
    covers, each in [0, 1]; a trajectory of one instant counts as covered (1) when the other's
    span contains it."""
    te, tr = np.asarray(t_est, float), np.asarray(t_ref, float)
    lo, hi = max(te.min(), tr.min()), min(te.max(), tr.max())
    common = max(0.0, hi - lo)

    def frac(t):
        span = t.max() - t.min()
        if span <= 0:
            return 1.0 if lo <= t.min() <= hi else 0.0
        return min(1.0, common / span)
    return frac(te), frac(tr)


def rpe(xy_e, yaw_e, xy_r, yaw_r, delta_mm: float = 100.0) -> float:
    """RMS translation error of relative poses over ``delta_mm`` of reference path (nan if the
    reference never travels that far)."""
    seg = np.linalg.norm(np.diff(xy_r, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    j = np.searchsorted(s, s + delta_mm, side="left")
    i = np.flatnonzero(j < s.size)
    if i.size == 0:
        return float("nan")
    j = j[i]
    de, _ = relative(xy_e[i], yaw_e[i], xy_e[j], yaw_e[j])
    dr, _ = relative(xy_r[i], yaw_r[i], xy_r[j], yaw_r[j])
    return float(np.sqrt(np.mean(np.sum((de - dr) ** 2, axis=1))))
