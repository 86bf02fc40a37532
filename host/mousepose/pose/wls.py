"""The machinery the batch and the live estimator share (internal to ``mousepose.pose``).

The weighted least-squares twist fit in closed form (vectorised over reads), the consistency
tolerance, fault detection and exclusion (FDE) over rows of reads, sums over sliding windows,
and the two ends of the pipeline: ``prepare`` (counts -> body motion, availability, weights)
and ``finish`` (the final fit, covariance and flags). ``estimator.estimate`` and
``live.LiveEstimator`` differ only in which windows they test (both sides of a read, or only
the past); everything else is here, once. Import it from inside ``mousepose.pose`` only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _c
from .rig import Rig, counts_to_body_mm
from .types import EstimatorError, EstimatorOptions, FrameFlag, Reads, SensorState

# the hot paths below call ufuncs and their reduce directly (no Python-level wrappers such as
# ndarray.sum, np.linalg.norm or np.einsum): each is run per batch on a few dozen rows, where
# the wrapper, not the arithmetic, is the cost
_sum = np.add.reduce
_USED = int(SensorState.USED)
_HELD, _INCONSISTENT, _GAP, _UNOBSERVED, _DEGRADED, _NH = (
    np.uint8(f) for f in (FrameFlag.HELD, FrameFlag.INCONSISTENT, FrameFlag.GAP_BRIDGED,
                          FrameFlag.UNOBSERVED, FrameFlag.DEGRADED, FrameFlag.NONHOLONOMIC))


def norm2(v: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis (``np.linalg.norm(v, axis=-1)``, without its checks)."""
    return np.sqrt(_sum(v * v, axis=-1))


@dataclass
class TwistFit:
    xi: np.ndarray  # (F, 3) in mm, mm, rad
    ginv: np.ndarray  # (F, 3, 3) inverse normal matrix (mm, mm, rad units)
    solvable: np.ndarray  # (F,) bool
    residual: np.ndarray  # (F, N, 2) mm; zeros where the weight is 0


def _per_row(v, F: int) -> np.ndarray:
    """A scalar or (F,) weight as the (F,) float64 array the kernel takes."""
    return np.full(F, float(v)) if np.ndim(v) == 0 else np.ascontiguousarray(v, float)


def fit_twist(pos_n: np.ndarray, length_mm: float, u: np.ndarray, w: np.ndarray, nh_w) -> TwistFit:
    """Weighted LS for xi with positions normalised by ``length_mm`` (conditioning).

    ``G = sum_i w_i M_i^T M_i (+ nh_w e_b e_b^T)`` is [[a,0,d],[0,b,e],[d,e,c]]: inverted by
    its adjugate, elementwise over reads. In C (``_kernel.fit_rows``, row by row, the same
    formulas) when the kernel is built: the FDE path fits many small sets of rows.
    """
    k = _c.kernel
    if k is not None:
        F, N = np.shape(w)
        xi, ginv = np.empty((F, 3)), np.empty((F, 3, 3))
        solvable, res = np.empty(F, np.uint8), np.empty((F, N, 2))
        k.fit_rows(np.ascontiguousarray(pos_n, float), float(length_mm),
                   np.ascontiguousarray(u, float), np.ascontiguousarray(w, float),
                   _per_row(nh_w, F), xi, ginv, solvable, res)
        return TwistFit(xi=xi, ginv=ginv, solvable=solvable.view(bool), residual=res)
    px, py = pos_n[:, 0], pos_n[:, 1]
    ux, uy = u[..., 0], u[..., 1]
    a = _sum(w, axis=1)
    b = a + nh_w
    c = w @ (px * px + py * py)
    d = -(w @ py)
    e = w @ px
    r0 = _sum(w * ux, axis=1)
    r1 = _sum(w * uy, axis=1)
    r2 = _sum(w * (px * uy - py * ux), axis=1)
    det = a * b * c - a * e * e - b * d * d
    scale = np.maximum(a, 1e-300) * np.maximum(b, 1e-300) * np.maximum(c + a, 1e-300)
    solvable = det > 1e-9 * scale
    inv_det = np.where(solvable, 1.0 / np.where(solvable, det, 1.0), 0.0)
    i00 = (b * c - e * e) * inv_det
    i01 = d * e * inv_det
    i02 = -b * d * inv_det
    i11 = (a * c - d * d) * inv_det
    i12 = -a * e * inv_det
    i22 = a * b * inv_det
    xi = np.empty((u.shape[0], 3))
    xi[:, 0] = i00 * r0 + i01 * r1 + i02 * r2
    xi[:, 1] = i01 * r0 + i11 * r1 + i12 * r2
    xi[:, 2] = (i02 * r0 + i12 * r1 + i22 * r2) / length_mm
    res = np.empty_like(u)
    res[..., 0] = ux - (xi[:, None, 0] - xi[:, None, 2] * length_mm * py[None, :])
    res[..., 1] = uy - (xi[:, None, 1] + xi[:, None, 2] * length_mm * px[None, :])
    res[w <= 0] = 0.0
    ginv = np.empty((u.shape[0], 3, 3))
    L = length_mm
    ginv[:, 0, 0], ginv[:, 0, 1], ginv[:, 0, 2] = i00, i01, i02 / L
    ginv[:, 1, 0], ginv[:, 1, 1], ginv[:, 1, 2] = i01, i11, i12 / L
    ginv[:, 2, 0], ginv[:, 2, 1], ginv[:, 2, 2] = i02 / L, i12 / L, i22 / (L * L)
    return TwistFit(xi=xi, ginv=ginv, solvable=solvable, residual=res)


def redundant(pos_n: np.ndarray, mask: np.ndarray, nh: bool) -> np.ndarray:
    """(F,) whether the sensors in ``mask`` over-determine the twist (a consistency test exists)."""
    n = _sum(mask, axis=1)
    # two distinct points give 4 equations for 3 unknowns; one point plus the nonholonomic
    # equation gives 3 for 3 (no redundancy), so nh adds redundancy only from 2 sensors on.
    return n >= 2


class Tolerance:
    """Consistency tolerance of a sum of W reads, per sensor, in mm.

    Quantisation error of a sum is bounded (carried remainder: at most one count), jitter
    grows as sqrt(W), motion-proportional noise shrinks relative to the sum as 1/sqrt(W);
    ``model_rel_tol`` covers what the noise model does not (rig errors, surface).
    """

    def __init__(self, rig: Rig, opts: "EstimatorOptions", window: int = 1):
        k = rig.counts_per_mm
        noise = np.sqrt(0.5**2 + window * opts.jitter_sigma_counts**2)
        self.abs_mm = (opts.abs_tol_counts + opts.n_sigma * noise) / k  # (N,)
        self.rel = opts.model_rel_tol + opts.n_sigma * opts.rel_sigma / np.sqrt(window)

    def __call__(self, u: np.ndarray, mask: np.ndarray) -> np.ndarray:
        return tolerance_mm(u, mask, self.abs_mm[None, :], self.rel)


def tolerance_mm(u: np.ndarray, mask: np.ndarray, abs_mm: np.ndarray, rel) -> np.ndarray:
    """(F, N) tolerance: ``abs_mm`` (F or 1, N) plus ``rel`` (scalar or (F,)) times the mean
    motion magnitude of the sensors in ``mask``."""
    m = _sum(np.where(mask, norm2(u), 0.0), axis=1) / np.maximum(_sum(mask, axis=1), 1)
    return abs_mm + (rel * m)[:, None]


def inconsistent(pos_n, L, u, w, mask, nh_w, tol: "Tolerance") -> tuple[np.ndarray, "TwistFit"]:
    return inconsistent_rows(pos_n, L, u, w, mask, tol.abs_mm[None, :], tol.rel, nh_w)


def inconsistent_rows(pos_n, L, u, w, mask, abs_mm, rel, nh_w=None) -> tuple[np.ndarray, "TwistFit"]:
    """Rows whose fit leaves a residual over the tolerance (where a test exists), and the fit.
    Each row may carry its own tolerance: ``abs_mm`` (F or 1, N) and ``rel`` (scalar or
    (F,)), as ``Tolerance`` gives them per window; ``nh_w`` None: no nonholonomic equation."""
    fit = fit_twist(pos_n, L, u, np.where(mask, w, 0.0),
                    np.zeros(u.shape[0]) if nh_w is None else nh_w)
    over = norm2(fit.residual) > tolerance_mm(u, mask, abs_mm, rel)
    return np.logical_or.reduce(over, axis=1) & redundant(pos_n, mask, False), fit


def last_rows(fit: TwistFit, k: int) -> TwistFit:
    """The fit of the last ``k`` rows."""
    return TwistFit(xi=fit.xi[-k:], ginv=fit.ginv[-k:], solvable=fit.solvable[-k:],
                    residual=fit.residual[-k:])


def fde(pos_n, L, u, w, usable, nh_w, tol: "Tolerance", max_excl: int, robust_ok: bool):
    """Fault detection and exclusion over rows of ``u`` (F, N, 2).

    Returns (excluded (F, N) bool, unresolved (F,) bool): ``unresolved`` marks rows that are
    inconsistent and could not be made consistent by excluding sensors.
    """
    F, N = usable.shape
    k = _c.kernel
    if k is not None and np.ndim(tol.rel) == 0:     # the same rounds, row by row, in C
        ex, un = np.zeros((F, N), np.uint8), np.zeros(F, np.uint8)
        w = np.asarray(w, float)
        k.fde_rows(np.ascontiguousarray(pos_n, float), float(L), np.ascontiguousarray(u, float),
                   np.ascontiguousarray(w if w.shape == (F, N) else np.broadcast_to(w, (F, N))),
                   np.ascontiguousarray(usable, bool).view(np.uint8),
                   _per_row(nh_w, F),
                   np.ascontiguousarray(tol.abs_mm, float), float(tol.rel), int(max_excl),
                   bool(robust_ok), ex, un)
        return ex.view(bool), un.view(bool)
    excluded = np.zeros((F, N), dtype=bool)
    mask = usable.copy()
    active, _ = inconsistent(pos_n, L, u, w, mask, nh_w, tol)
    if not robust_ok:
        return excluded, active
    unresolved = np.zeros(F, dtype=bool)
    for round_ in range(max_excl):
        rows = np.flatnonzero(active)
        if rows.size == 0:
            break
        ur, wr, nr = u[rows], w[rows], nh_w[rows]
        if round_ > 0:  # a forced exclusion may already have made the row consistent
            still, _ = inconsistent(pos_n, L, ur, wr, mask[rows], nr, tol)
            active[rows[~still]] = False
            rows, ur, wr, nr = rows[still], ur[still], wr[still], nr[still]
            if rows.size == 0:
                break
        mr = mask[rows]
        best_j = np.full(rows.size, -1)
        best_score = np.full(rows.size, -np.inf)
        for j in range(N):
            cand = mr.copy()
            cand[:, j] = False
            bad, f = inconsistent(pos_n, L, ur, wr, cand, nr, tol)
            ok = mr[:, j] & f.solvable & redundant(pos_n, cand, False) & ~bad
            # under-read of the left-out sensor: predicted minus measured motion magnitude
            px, py = pos_n[j] * L
            pred = np.empty((rows.size, 2))
            np.subtract(f.xi[:, 0], f.xi[:, 2] * py, out=pred[:, 0])
            np.add(f.xi[:, 1], f.xi[:, 2] * px, out=pred[:, 1])
            score = norm2(pred) - norm2(ur[:, j])
            take = ok & (score > best_score)
            best_j[take] = j
            best_score[take] = score[take]
        found = best_j >= 0
        excluded[rows[found], best_j[found]] = True
        mask[rows[found], best_j[found]] = False
        active[rows[found]] = False
        nf = np.flatnonzero(~found)
        if nf.size:
            # no single exclusion helps: drop the worst-fitting sensor and try again next round,
            # while a set that can still be tested (>= 3 sensors) would remain.
            f_all = fit_twist(pos_n, L, ur[nf], np.where(mr[nf], wr[nf], 0.0), nr[nf])
            ratio = norm2(f_all.residual) / tol(ur[nf], mr[nf])
            ratio[~mr[nf]] = -1.0
            worst = np.argmax(ratio, axis=1)
            can = mr[nf].sum(axis=1) - 1 >= 3
            r_can = rows[nf[can]]
            excluded[r_can, worst[can]] = True
            mask[r_can, worst[can]] = False
            r_cannot = rows[nf[~can]]
            unresolved[r_cannot] = True
            active[r_cannot] = False
    unresolved |= active
    return excluded, unresolved


def window_sums(u: np.ndarray, usable: np.ndarray, W: int, cumulative=None):
    """Sums of ``u`` over windows of W reads ending at W-1..F-1, and per-sensor usability.
    ``cumulative``: ``cumulative_sums(u, usable)``, when several windows share it."""
    cu, cm = cumulative_sums(u, usable) if cumulative is None else cumulative
    s = cu[W:] - cu[:-W]
    m = (cm[W:] - cm[:-W]) == W
    return s, m


def cumulative_sums(u: np.ndarray, usable: np.ndarray):
    """Running sums of the usable ``u`` and of the usability, each with a leading zero row."""
    cu = np.cumsum(np.where(usable[..., None], u, 0.0), axis=0)
    cu = np.concatenate([np.zeros((1,) + u.shape[1:]), cu], axis=0)
    cm = np.concatenate([np.zeros((1, usable.shape[1]), int), np.cumsum(usable, axis=0)], axis=0)
    return cu, cm


def _shape(v) -> tuple:
    return v.shape if type(v) is np.ndarray else np.shape(v)


def validate(rig: Rig, reads: Reads):
    F = reads.n_reads
    N = rig.n_sensors
    for v, name in ((reads.dx_counts, "dx_counts"), (reads.dy_counts, "dy_counts"),
                    (reads.ok, "ok"), (reads.overflow, "overflow"), (reads.quality, "quality")):
        if v is not None and _shape(v) != (F, N):
            raise EstimatorError(f"{name} has shape {np.shape(v)}, expected ({F}, {N}) for this rig")
    for v, name in ((reads.gap_bridged, "gap_bridged"), (reads.unobserved, "unobserved")):
        if v is not None and _shape(v) != (F,):
            raise EstimatorError(f"{name} must have one entry per read")


def read_intervals_us(reads: Reads, prev_t_us: int | None) -> np.ndarray:
    """(F,) int64 each read's interval in us (``prev_t_us``: the read before the first; None:
    the first read's interval is 0)."""
    t = np.asarray(reads.t_us, np.int64)
    if not t.size:
        return np.zeros(0, np.int64)
    return t - np.concatenate([[t[0] if prev_t_us is None else prev_t_us], t[:-1]])


def read_intervals_s(reads: Reads, prev_t_us: int | None) -> np.ndarray:
    """``read_intervals_us`` in s."""
    return read_intervals_us(reads, prev_t_us) * 1e-6


def unobserved_variance(reads: Reads, opts: EstimatorOptions, dt_s: np.ndarray) -> np.ndarray:
    """(F, 3) twist variance (mm^2, mm^2, rad^2) each read's unobserved interval adds: the
    motion the robot could have made in it (``opts.unobserved_*``), 0 for observed reads.
    The interval is the read's whole ``dt_s`` (``read_intervals_s``)."""
    F = reads.n_reads
    var = np.zeros((F, 3))
    if reads.unobserved is None or not np.any(reads.unobserved):
        return var
    dt = np.where(np.asarray(reads.unobserved, bool), dt_s, 0.0)
    var[:, 0] = var[:, 1] = (opts.unobserved_speed_mm_s * dt) ** 2
    var[:, 2] = (opts.unobserved_rate_rad_s * dt) ** 2
    return var


def bridged_heading_sd(reads: Reads, opts: EstimatorOptions, dt_s: np.ndarray) -> np.ndarray | None:
    """(F,) for reads that bridge lost frames (GAP_BRIDGED), the sd of the heading along the
    unseen path, rad; None when no read bridges. The counts give the interval's motion in the
    body frame and its rotation exactly, but not the path: a constant twist is assumed, and the
    heading may have strayed from that by up to half the turn the robot could make in the gap
    (``opts.unobserved_rate_rad_s``), at most pi/2. ``finish`` turns it into position variance
    (the read's translation times this, per axis): ~0 for the few-ms gaps of a noisy line,
    the read's whole length for a cut of seconds."""
    if reads.gap_bridged is None or not np.any(reads.gap_bridged):
        return None
    return np.where(np.asarray(reads.gap_bridged, bool),
                    np.minimum(opts.unobserved_rate_rad_s * dt_s / 2, np.pi / 2), 0.0)


def usability(reads: Reads, n_sensors: int) -> np.ndarray:
    """(F, N) SensorState before consistency checks: NOT_OK, OVERFLOW, REENTRY or USED."""
    F = reads.n_reads
    state = np.zeros((F, n_sensors), dtype=np.uint8)
    ok = np.ones((F, n_sensors), bool) if reads.ok is None else np.asarray(reads.ok, bool)
    if reads.overflow is not None:
        state[np.asarray(reads.overflow, bool)] = SensorState.OVERFLOW
    reentry = np.zeros_like(ok)
    reentry[1:] = ok[1:] & ~ok[:-1]
    state[reentry] = SensorState.REENTRY
    state[~ok] = SensorState.NOT_OK
    return state


@dataclass
class Prepared:
    u: np.ndarray  # (F, N, 2) mm, body axes
    state: np.ndarray  # (F, N) uint8
    w: np.ndarray  # (F, N) weights before masking
    nh_w: np.ndarray  # (F,) weight of the nonholonomic equation (0: not used)
    use_nh: bool


def prepare(rig: Rig, reads: Reads, opts: EstimatorOptions, exclude=None) -> Prepared:
    """Counts -> body motion, availability, weights (shared by batch and live paths)."""
    validate(rig, reads)
    F, N = reads.n_reads, rig.n_sensors
    u = counts_to_body_mm(rig, reads.dx_counts, reads.dy_counts)
    state = usability(reads, N)
    if exclude is not None:
        state[np.asarray(exclude, bool) & (state == SensorState.USED)] = SensorState.EXCLUDED
    sq = (opts.quant_sigma_counts / rig.counts_per_mm) ** 2  # (N,) mm^2
    if reads.quality is not None:
        q = np.asarray(reads.quality, float)
        qw = np.clip(q / opts.quality_good, 0.05, 1.0) ** 2
        state[(q < opts.quality_min) & (state == _USED)] = SensorState.LOW_QUALITY
    else:
        qw = 1.0
    var = var_mm2(u, state == _USED, sq, opts.rel_sigma)
    use_nh = rig.nonholonomic if opts.nonholonomic is None else bool(opts.nonholonomic)
    nh_w = (opts.nonholonomic_weight / var.mean(axis=1)) if use_nh else np.zeros(F)
    return Prepared(u=u, state=state, w=qw / var, nh_w=nh_w, use_nh=use_nh)


def var_mm2(u: np.ndarray, usable: np.ndarray, sq: np.ndarray, rel_sigma: float) -> np.ndarray:
    """(F, N) variance of each sensor's read, mm^2: quantisation ``sq`` (N,) plus the motion
    proportional part of the usable sensors' mean motion."""
    mean_mag = _sum(np.where(usable, norm2(u), 0.0), axis=1) / np.maximum(_sum(usable, axis=1), 1)
    return sq[None, :] + (rel_sigma * mean_mag[:, None]) ** 2


def max_exclusions(opts: EstimatorOptions, n: int) -> int:
    return opts.max_exclusions if opts.max_exclusions is not None else max(n - 2, 0)


def windows(opts: EstimatorOptions) -> list[int]:
    ws = (opts.window_reads,) if np.isscalar(opts.window_reads) else opts.window_reads
    return sorted(int(x) for x in ws if int(x) > 1)


@dataclass
class Final:
    twists: np.ndarray
    cov: np.ndarray
    flags: np.ndarray
    residual_mm: np.ndarray
    n_used: np.ndarray


def finish(rig: Rig, p: Prepared, unresolved: np.ndarray, gap_bridged, unobserved=None,
           unobserved_var=None, fit: TwistFit | None = None, bridged_sd_rad=None) -> Final:
    """The final fit of the usable sensors, covariance and flags; ``unobserved`` reads get
    their flag and ``unobserved_var`` (F, 3) on the covariance's diagonal; bridging reads
    (``bridged_sd_rad``, ``bridged_heading_sd``) get their translation times that sd as
    position sd. ``fit``: that fit, when the caller has it already (same u, weights, usable
    sensors and nonholonomic weight)."""
    L = rig.size_mm
    usable = p.state == _USED
    wm = np.where(usable, p.w, 0.0)
    if fit is None:
        fit = fit_twist(rig.positions_mm / L, L, p.u, wm, p.nh_w)
    solvable = fit.solvable
    xi = np.where(solvable[:, None], fit.xi, 0.0)
    n_used = _sum(usable, axis=1)
    dof = 2 * n_used + (1 if p.use_nh else 0) - 3
    res2 = fit.residual * fit.residual
    rss = _sum(wm * _sum(res2, axis=2), axis=1)
    s2 = np.where(dof > 0, np.maximum(1.0, rss / np.maximum(dof, 1)), 1.0)
    cov = fit.ginv * s2[:, None, None]
    cov[~solvable] = np.inf
    # flags from the boolean rows (a bool's bytes are 0/1), no masked writes
    flags = (~solvable).view(np.uint8) * _HELD
    flags |= np.asarray(unresolved, bool).view(np.uint8) * _INCONSISTENT
    flags |= (~np.logical_and.reduce(usable, axis=1)).view(np.uint8) * _DEGRADED
    if gap_bridged is not None:
        flags |= np.asarray(gap_bridged, bool).view(np.uint8) * _GAP
    if unobserved is not None:
        unob = np.asarray(unobserved, bool)
        flags |= unob.view(np.uint8) * _UNOBSERVED
        if unobserved_var is not None and unob.any():
            diag = np.arange(3)
            cov[:, diag, diag] += unobserved_var
    elif unobserved_var is not None:
        diag = np.arange(3)
        cov[:, diag, diag] += unobserved_var
    if bridged_sd_rad is not None:   # cov is this function's own array
        path_var = (np.hypot(xi[:, 0], xi[:, 1]) * bridged_sd_rad) ** 2
        cov[:, 0, 0] += path_var
        cov[:, 1, 1] += path_var
    if p.use_nh:
        flags |= ((n_used < 2) & solvable).view(np.uint8) * _NH
    return Final(twists=xi, cov=cov, flags=flags,
                  residual_mm=np.sqrt(_sum(res2, axis=2)), n_used=n_used)
