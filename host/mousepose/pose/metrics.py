"""Trajectory metrics (numpy only): ATE as the seed paper's eq. 10, RPE, final yaw error.

ATE: RMS of the position error, the reference linearly interpolated at the estimate's
timestamps (estimate poses outside the reference's time span are left out), no alignment unless
asked (``Alignment.SE2``: the rotation and translation minimising the error, Umeyama/Kabsch
without scale). With ``t_max_diff_s`` poses are associated as evo does instead (nearest
timestamp, pairs further apart than that dropped); ``t_offset_s`` is added to the estimate's
timestamps first (evo's ``--t_offset``). ``estimate_time_offset`` finds that offset from the
motion itself. RPE: for each estimate pose i, the pose j at which the reference has travelled
``delta_mm`` of path further; the RMS of the translation error of the relative pose.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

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
    t_s: np.ndarray = field(default=None, repr=False)  # (n,) estimate times used (offset applied)
    err_mm: np.ndarray = field(default=None, repr=False)  # (n,) position error at each
    xy_mm: np.ndarray = field(default=None, repr=False)  # (n, 2) estimate as compared (aligned)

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


def associate(t_est, t_ref, t_max_diff_s: float):
    """evo's association: each pose of the shorter trajectory paired with the nearest in time
    of the longer; pairs more than ``t_max_diff_s`` apart dropped. Returns index arrays."""
    t_est, t_ref = np.asarray(t_est, float), np.asarray(t_ref, float)
    swap = t_est.size > t_ref.size
    short, long_ = (t_ref, t_est) if swap else (t_est, t_ref)
    order = np.argsort(long_, kind="stable")
    ls = long_[order]
    j = np.clip(np.searchsorted(ls, short), 1, max(ls.size - 1, 1))
    j = np.where(np.abs(ls[j - 1] - short) <= np.abs(ls[np.minimum(j, ls.size - 1)] - short), j - 1, j)
    j = np.minimum(j, ls.size - 1)
    keep = np.abs(ls[j] - short) <= t_max_diff_s
    i_short, i_long = np.flatnonzero(keep), order[j[keep]]
    return (i_long, i_short) if swap else (i_short, i_long)


def _pairs(t_est, xy_est, yaw_est, t_ref, xy_ref, yaw_ref, t_max_diff_s):
    """Matched (t, xy_e, yaw_e, xy_r, yaw_r): interpolated reference, or evo association."""
    if t_max_diff_s is None:
        xy_r, yaw_r, inside = interpolate(t_ref, xy_ref, yaw_ref, t_est)
        return t_est[inside], xy_est[inside], yaw_est[inside], xy_r[inside], yaw_r[inside]
    ie, ir = associate(t_est, t_ref, t_max_diff_s)
    yaw_ru = np.unwrap(np.asarray(yaw_ref, float))
    return t_est[ie], xy_est[ie], yaw_est[ie], xy_ref[ir], yaw_ru[ir]


def evaluate(t_est, xy_est_mm, yaw_est_rad, t_ref, xy_ref_mm, yaw_ref_rad,
             align: Alignment = Alignment.NONE, delta_mm: float = 100.0,
             t_offset_s: float = 0.0, t_max_diff_s: float | None = None) -> Result:
    t_est = np.asarray(t_est, float) + float(t_offset_s)
    xy_est = np.asarray(xy_est_mm, float)
    yaw_est = np.asarray(yaw_est_rad, float)
    t_ref = np.asarray(t_ref, float)
    if t_ref.size < 2 and not (t_ref.size == 1 and t_est.size >= 1):
        raise MetricsError("the reference needs at least one pose")
    t_m, xy_e, yaw_e, xy_r, yaw_r = _pairs(t_est, xy_est, yaw_est, t_ref,
                                           np.asarray(xy_ref_mm, float), yaw_ref_rad, t_max_diff_s)
    if t_m.size == 0:
        raise MetricsError("the estimate and the reference do not overlap in time"
                           + ("" if t_max_diff_s is None else f" (within {t_max_diff_s:g} s)"))
    if Alignment(align) is Alignment.SE2:
        ang, tr = align_se2(xy_e, xy_r)
        c, s = np.cos(ang), np.sin(ang)
        xy_e = xy_e @ np.array([[c, s], [-s, c]]) + tr
        yaw_e = yaw_e + ang
    err = np.linalg.norm(xy_e - xy_r, axis=1)
    ate = float(np.sqrt(np.mean(err**2)))
    final_yaw = float(np.degrees(wrap_angle(yaw_e[-1] - yaw_r[-1])))
    return Result(ate_mm=ate, rpe_mm=rpe(xy_e, yaw_e, xy_r, yaw_r, delta_mm),
                  final_yaw_err_deg=final_yaw, n=int(err.size), t_s=t_m, err_mm=err, xy_mm=xy_e)


def overlap(t_est, t_ref) -> float:
    """Fraction of the longer of the two time spans that both cover (1: full overlap)."""
    a0, a1 = float(np.min(t_est)), float(np.max(t_est))
    b0, b1 = float(np.min(t_ref)), float(np.max(t_ref))
    both = max(0.0, min(a1, b1) - max(a0, b0))
    span = max(a1 - a0, b1 - b0)
    return 1.0 if span <= 0 else both / span


def _motion_signal(t, xy, yaw, grid):
    """Speed and yaw rate on ``grid``, each scaled to unit RMS: what a time shift must match
    (independent of the frames, alignment and scale of the two trajectories)."""
    xy_g = np.column_stack([np.interp(grid, t, xy[:, 0]), np.interp(grid, t, xy[:, 1])])
    yaw_g = np.interp(grid, t, np.unwrap(yaw))
    dt = grid[1] - grid[0]
    sig = [np.linalg.norm(np.diff(xy_g, axis=0), axis=1) / dt, np.diff(yaw_g) / dt]
    out = []
    for x in sig:
        x = x - x.mean()
        rms = np.sqrt(np.mean(x**2))
        out.append(x / rms if rms > 0 else x)
    return np.concatenate(out)


def estimate_time_offset(t_est, xy_est_mm, yaw_est_rad, t_ref, xy_ref_mm, yaw_ref_rad,
                         max_offset_s: float = 2.0, step_s: float = 0.005) -> float:
    """The offset (s) to add to the estimate's timestamps that best lines its motion up with
    the reference's: the lag maximising the correlation of speed and yaw rate, refined by a
    parabola through the peak. Raises MetricsError when the motion cannot tell."""
    t_est, t_ref = np.asarray(t_est, float), np.asarray(t_ref, float)
    lo, hi = max(t_est[0], t_ref[0] - max_offset_s), min(t_est[-1], t_ref[-1] + max_offset_s)
    if hi - lo < 4 * max_offset_s:
        raise MetricsError("too little common time to estimate a time offset")
    grid = np.arange(lo + max_offset_s, hi - max_offset_s, step_s)
    if grid.size < 20:
        raise MetricsError("too little common time to estimate a time offset")
    e = _motion_signal(t_est, np.asarray(xy_est_mm, float), np.asarray(yaw_est_rad, float), grid)
    lags = np.arange(-max_offset_s, max_offset_s + step_s / 2, step_s)
    score = np.array([np.mean(e * _motion_signal(t_ref, np.asarray(xy_ref_mm, float),
                                                 np.asarray(yaw_ref_rad, float), grid + lag))
                      for lag in lags])
    k = int(np.argmax(score))
    if score[k] < 0.3:
        raise MetricsError("the motion does not determine a time offset (no clear correlation)")
    frac = 0.0
    if 0 < k < lags.size - 1:
        a, b, c = score[k - 1], score[k], score[k + 1]
        den = a - 2 * b + c
        frac = 0.5 * (a - c) / den if den < 0 else 0.0
    return float(lags[k] + frac * step_s)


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
