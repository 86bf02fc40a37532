"""The exact N-sensor estimator: per read, the body twist from all usable sensors by weighted
least squares, integrated with the SE(2) exponential map (numpy only, vectorised over reads).

Pipeline (``estimate``):

1. Counts -> floor displacement of each sensor point in body axes (``rig.counts_to_body_mm``).
2. Availability: a sample is unusable when the device flagged it not-ok, when it overflowed
   (motion was lost), or when it is the first good sample after a not-ok one (its interval does
   not match the other sensors').
3. Fault detection and exclusion (FDE), for N >= 3: the rigid-body fit of all usable sensors is
   checked against a tolerance (quantisation + relative noise); when it fails, each sensor is
   left out in turn and the candidate whose remaining set is consistent is excluded. Among
   several consistent candidates the one that *under-reads* most is taken: a mouse fails by
   losing track (frozen, slipping), not by inventing motion. The test runs on every read and on
   sliding windows of reads: the measurement is linear in the twist, so the sum of a window's
   reads must be consistent with the sum of its twists exactly, and a window makes a slow fault
   visible above the quantisation. With N = 2 nothing can be isolated: the frame is flagged.
4. The final fit. With ``nonholonomic`` the base origin's sideways velocity is an extra
   equation (weight of one sensor), so one sensor off the axle line still gives odometry.
   Reads whose usable sensors cannot determine the twist hold the pose (zero twist, flagged).
5. Integration ``T_k = T_{k-1} exp(xi_k)``, exact for piecewise-constant twists.

Per-read covariance of the twist: ``s^2 G^-1`` with ``G`` the weighted normal matrix (weights
from quantisation, motion-proportional noise and surface quality) and ``s^2`` the residual
variance factor (at least 1) when the fit has redundancy.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from . import se2
from .rig import Rig, counts_to_body_mm


class EstimatorError(ValueError):
    """Inputs of the wrong shape or type for the estimator."""


class SensorState(enum.IntEnum):
    """Why a sensor's sample was or was not used for a read (``Estimate.sensor_state``)."""

    USED = 0
    NOT_OK = 1  # the device could not read the sensor
    OVERFLOW = 2  # the chip's DXOVF/DYOVF: more motion than 8 bits, motion lost
    REENTRY = 3  # first sample after a not-ok one: its interval differs from the others'
    INCONSISTENT = 4  # answered, but disagrees with the rigid-body fit of the others
    EXCLUDED = 5  # excluded by the caller (e.g. the ideal estimator's known faults)
    LOW_QUALITY = 6  # IMAGE_QUALITY below ``EstimatorOptions.quality_min``: the chip is not tracking


class FrameFlag(enum.IntFlag):
    """Per-read health of the pose (``Estimate.flags``)."""

    NONE = 0
    HELD = 1  # too few usable sensors for the motion: the pose held (zero twist)
    INCONSISTENT = 2  # the sensors disagree and the culprit could not be isolated (N = 2)
    GAP_BRIDGED = 4  # reads were lost (sequence gap): the twist over the gap is not constant
    DEGRADED = 8  # some sensor was excluded for this read
    NONHOLONOMIC = 16  # the twist needed the nonholonomic equation (fewer than 2 sensors)


@dataclass(frozen=True)
class Reads:
    """A batch of synchronous reads of N sensors (one row per read)."""

    t_us: np.ndarray  # (F,) int64, device time of each read, monotonic
    dx_counts: np.ndarray  # (F, N) counts since the previous read, as the chip reports them
    dy_counts: np.ndarray  # (F, N)
    ok: np.ndarray | None = None  # (F, N) bool, False: the device could not read the sensor
    overflow: np.ndarray | None = None  # (F, N) bool, DXOVF or DYOVF
    quality: np.ndarray | None = None  # (F, N) surface quality (IMAGE_QUALITY), None: unknown
    gap_bridged: np.ndarray | None = None  # (F,) bool, reads were lost before this one

    @property
    def n_reads(self) -> int:
        return int(np.shape(self.t_us)[0])


@dataclass(frozen=True)
class EstimatorOptions:
    robust: bool = True  # fault detection and exclusion (needs N >= 3 to exclude)
    window_reads: tuple[int, ...] = (16, 128)  # windows of the sliding consistency tests
    quality_min: float = 12.0  # IMAGE_QUALITY below this: the sample is not used
    n_sigma: float = 4.0  # consistency tolerance in standard deviations of the noise model
    abs_tol_counts: float = 1.0  # ... plus this many counts
    model_rel_tol: float = 0.02  # ... plus this fraction of the mean sensor motion
    quant_sigma_counts: float = 0.41  # per-read count noise of carried-remainder quantisation
    jitter_sigma_counts: float = 0.2  # per-read count jitter while moving
    rel_sigma: float = 0.01  # noise proportional to motion, per read
    quality_good: float = 32.0  # IMAGE_QUALITY at and above which a sensor gets full weight
    nonholonomic: bool | None = None  # None: as the rig says
    nonholonomic_weight: float = 1.0  # in units of one sensor's weight
    max_exclusions: int | None = None  # None: as many as leave a redundant set
    hold_reads: int = 256  # a sensor found wrong twice within this many reads stays excluded between


@dataclass
class Estimate:
    t_us: np.ndarray  # (F,)
    twists: np.ndarray  # (F, 3) per read (a_mm, b_mm, theta_rad), body frame at read start
    xy_mm: np.ndarray  # (F, 2) pose after each read, odom frame
    yaw_rad: np.ndarray  # (F,) continuous (not wrapped)
    sensor_state: np.ndarray  # (F, N) uint8, SensorState
    flags: np.ndarray  # (F,) uint8, FrameFlag
    twist_cov: np.ndarray  # (F, 3, 3) covariance of each read's twist (mm, mm, rad)
    residual_mm: np.ndarray  # (F, N) norm of each sensor's residual against the final fit
    n_used: np.ndarray = field(default=None)  # (F,) sensors used per read

    def __post_init__(self):
        if self.n_used is None:
            self.n_used = np.count_nonzero(self.sensor_state == SensorState.USED, axis=1)


# --------------------------------------------------------------------------------------------
# the weighted least-squares fit, closed form, vectorised over reads


@dataclass
class _Fit:
    xi: np.ndarray  # (F, 3) in mm, mm, rad
    ginv: np.ndarray  # (F, 3, 3) inverse normal matrix (mm, mm, rad units)
    solvable: np.ndarray  # (F,) bool
    residual: np.ndarray  # (F, N, 2) mm; zeros where the weight is 0


def _fit(pos_n: np.ndarray, length_mm: float, u: np.ndarray, w: np.ndarray, nh_w) -> _Fit:
    """Weighted LS for xi with positions normalised by ``length_mm`` (conditioning).

    ``G = sum_i w_i M_i^T M_i (+ nh_w e_b e_b^T)`` is [[a,0,d],[0,b,e],[d,e,c]]: inverted by
    its adjugate, elementwise over reads.
    """
    px, py = pos_n[:, 0], pos_n[:, 1]
    ux, uy = u[..., 0], u[..., 1]
    a = w.sum(axis=1)
    b = a + nh_w
    c = w @ (px * px + py * py)
    d = -(w @ py)
    e = w @ px
    r0 = np.einsum("fn,fn->f", w, ux)
    r1 = np.einsum("fn,fn->f", w, uy)
    r2 = np.einsum("fn,fn->f", w, px * uy - py * ux)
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
    return _Fit(xi=xi, ginv=ginv, solvable=solvable, residual=res)


def _redundant(pos_n: np.ndarray, mask: np.ndarray, nh: bool) -> np.ndarray:
    """(F,) whether the sensors in ``mask`` over-determine the twist (a consistency test exists)."""
    n = mask.sum(axis=1)
    # two distinct points give 4 equations for 3 unknowns; one point plus the nonholonomic
    # equation gives 3 for 3 (no redundancy), so nh adds redundancy only from 2 sensors on.
    return n >= 2


class _Tol:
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
        mag = np.linalg.norm(u, axis=2)
        m = np.where(mask, mag, 0.0).sum(axis=1) / np.maximum(mask.sum(axis=1), 1)
        return self.abs_mm[None, :] + self.rel * m[:, None]


def _inconsistent(pos_n, L, u, w, mask, nh_w, tol: "_Tol") -> tuple[np.ndarray, "_Fit"]:
    fit = _fit(pos_n, L, u, np.where(mask, w, 0.0), nh_w)
    over = np.linalg.norm(fit.residual, axis=2) > tol(u, mask)
    return np.any(over, axis=1) & _redundant(pos_n, mask, False), fit


def _fde(pos_n, L, u, w, usable, nh_w, tol: "_Tol", max_excl: int, robust_ok: bool):
    """Fault detection and exclusion over rows of ``u`` (F, N, 2).

    Returns (excluded (F, N) bool, unresolved (F,) bool): ``unresolved`` marks rows that are
    inconsistent and could not be made consistent by excluding sensors.
    """
    F, N = usable.shape
    excluded = np.zeros((F, N), dtype=bool)
    mask = usable.copy()
    active, _ = _inconsistent(pos_n, L, u, w, mask, nh_w, tol)
    if not robust_ok:
        return excluded, active
    unresolved = np.zeros(F, dtype=bool)
    for round_ in range(max_excl):
        rows = np.flatnonzero(active)
        if rows.size == 0:
            break
        ur, wr, nr = u[rows], w[rows], nh_w[rows]
        if round_ > 0:  # a forced exclusion may already have made the row consistent
            still, _ = _inconsistent(pos_n, L, ur, wr, mask[rows], nr, tol)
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
            bad, f = _inconsistent(pos_n, L, ur, wr, cand, nr, tol)
            ok = mr[:, j] & f.solvable & _redundant(pos_n, cand, False) & ~bad
            # under-read of the left-out sensor: predicted minus measured motion magnitude
            px, py = pos_n[j] * L
            pred = np.stack([f.xi[:, 0] - f.xi[:, 2] * py, f.xi[:, 1] + f.xi[:, 2] * px], axis=1)
            score = np.linalg.norm(pred, axis=1) - np.linalg.norm(ur[:, j], axis=1)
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
            f_all = _fit(pos_n, L, ur[nf], np.where(mr[nf], wr[nf], 0.0), nr[nf])
            ratio = np.linalg.norm(f_all.residual, axis=2) / tol(ur[nf], mr[nf])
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


def _window_sums(u: np.ndarray, usable: np.ndarray, W: int):
    """Sums of ``u`` over windows of W reads ending at W-1..F-1, and per-sensor usability."""
    cu = np.cumsum(np.where(usable[..., None], u, 0.0), axis=0)
    cu = np.concatenate([np.zeros((1,) + u.shape[1:]), cu], axis=0)
    cm = np.concatenate([np.zeros((1, usable.shape[1]), int), np.cumsum(usable, axis=0)], axis=0)
    s = cu[W:] - cu[:-W]
    m = (cm[W:] - cm[:-W]) == W
    return s, m


def _spread_to_reads(flag_w: np.ndarray, W: int, F: int) -> np.ndarray:
    """Window k (ending at read k+W-1) flagged -> every read in it flagged; (F, ...) bool."""
    c = np.cumsum(flag_w.astype(np.int64), axis=0)
    c = np.concatenate([np.zeros((1,) + flag_w.shape[1:], np.int64), c], axis=0)
    nwin = flag_w.shape[0]
    f = np.arange(F)
    hi = np.minimum(f, nwin - 1)  # last window containing read f starts at f (index f)
    lo = np.maximum(f - W + 1, 0)  # first window containing read f
    valid = hi >= lo
    out = (c[hi + 1] - c[lo]) > 0
    out[~valid] = False
    return out


def _hold_exclusions(state: np.ndarray, hold_reads: int) -> np.ndarray:
    """Faults persist: between two INCONSISTENT reads of a sensor less than ``hold_reads`` apart,
    its USED reads are excluded too (where the read keeps two other usable sensors)."""
    if hold_reads <= 1:
        return state
    out = state.copy()
    for i in range(state.shape[1]):
        bad = np.flatnonzero(state[:, i] == SensorState.INCONSISTENT)
        if bad.size < 2:
            continue
        gaps = np.flatnonzero((np.diff(bad) > 1) & (np.diff(bad) < hold_reads))
        for g in gaps:
            seg = slice(bad[g] + 1, bad[g + 1])
            others = np.count_nonzero(out[seg] == SensorState.USED, axis=1) - (out[seg, i] == SensorState.USED)
            fill = (out[seg, i] == SensorState.USED) & (others >= 2)
            out[seg, i][fill] = SensorState.INCONSISTENT
    return out


def _validate(rig: Rig, reads: Reads):
    F = reads.n_reads
    N = rig.n_sensors
    for name in ("dx_counts", "dy_counts", "ok", "overflow", "quality"):
        v = getattr(reads, name)
        if v is not None and np.shape(v) != (F, N):
            raise EstimatorError(f"{name} has shape {np.shape(v)}, expected ({F}, {N}) for this rig")
    if reads.gap_bridged is not None and np.shape(reads.gap_bridged) != (F,):
        raise EstimatorError("gap_bridged must have one entry per read")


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
class _Prepared:
    u: np.ndarray  # (F, N, 2) mm, body axes
    state: np.ndarray  # (F, N) uint8
    w: np.ndarray  # (F, N) weights before masking
    nh_w: np.ndarray  # (F,) weight of the nonholonomic equation (0: not used)
    use_nh: bool


def _prepare(rig: Rig, reads: Reads, opts: EstimatorOptions, exclude=None) -> _Prepared:
    """Counts -> body motion, availability, weights (shared by batch and live paths)."""
    _validate(rig, reads)
    F, N = reads.n_reads, rig.n_sensors
    u = counts_to_body_mm(rig, reads.dx_counts, reads.dy_counts)
    state = usability(reads, N)
    if exclude is not None:
        state[np.asarray(exclude, bool) & (state == SensorState.USED)] = SensorState.EXCLUDED
    sq = (opts.quant_sigma_counts / rig.counts_per_mm) ** 2  # (N,) mm^2
    if reads.quality is not None:
        q = np.asarray(reads.quality, float)
        qw = np.clip(q / opts.quality_good, 0.05, 1.0) ** 2
        state[(q < opts.quality_min) & (state == SensorState.USED)] = SensorState.LOW_QUALITY
    else:
        qw = np.ones((F, N))
    usable = state == SensorState.USED
    mag = np.linalg.norm(u, axis=2)
    mean_mag = np.where(usable, mag, 0).sum(1) / np.maximum(usable.sum(1), 1)
    var = sq[None, :] + (opts.rel_sigma * mean_mag[:, None]) ** 2
    use_nh = rig.nonholonomic if opts.nonholonomic is None else bool(opts.nonholonomic)
    nh_w = (opts.nonholonomic_weight / var.mean(axis=1)) if use_nh else np.zeros(F)
    return _Prepared(u=u, state=state, w=qw / var, nh_w=nh_w, use_nh=use_nh)


def _max_exclusions(opts: EstimatorOptions, n: int) -> int:
    return opts.max_exclusions if opts.max_exclusions is not None else max(n - 2, 0)


def _windows(opts: EstimatorOptions) -> list[int]:
    ws = (opts.window_reads,) if np.isscalar(opts.window_reads) else opts.window_reads
    return sorted(int(x) for x in ws if int(x) > 1)


@dataclass
class _Final:
    twists: np.ndarray
    cov: np.ndarray
    flags: np.ndarray
    residual_mm: np.ndarray
    n_used: np.ndarray


def _finish(rig: Rig, p: _Prepared, unresolved: np.ndarray, gap_bridged) -> _Final:
    """The final fit of the usable sensors, covariance and flags."""
    L = rig.size_mm
    usable = p.state == SensorState.USED
    wm = np.where(usable, p.w, 0.0)
    fit = _fit(rig.positions_mm / L, L, p.u, wm, p.nh_w)
    xi = np.where(fit.solvable[:, None], fit.xi, 0.0)
    n_used = usable.sum(axis=1)
    dof = 2 * n_used + (1 if p.use_nh else 0) - 3
    rss = np.einsum("fn,fn->f", wm, np.sum(fit.residual**2, axis=2))
    s2 = np.where(dof > 0, np.maximum(1.0, rss / np.maximum(dof, 1)), 1.0)
    cov = fit.ginv * s2[:, None, None]
    cov[~fit.solvable] = np.inf
    flags = np.zeros(xi.shape[0], dtype=np.uint8)
    flags[~fit.solvable] |= np.uint8(FrameFlag.HELD)
    flags[unresolved] |= np.uint8(FrameFlag.INCONSISTENT)
    if gap_bridged is not None:
        flags[np.asarray(gap_bridged, bool)] |= np.uint8(FrameFlag.GAP_BRIDGED)
    flags[np.any(p.state != SensorState.USED, axis=1)] |= np.uint8(FrameFlag.DEGRADED)
    if p.use_nh:
        flags[(n_used < 2) & fit.solvable] |= np.uint8(FrameFlag.NONHOLONOMIC)
    return _Final(twists=xi, cov=cov, flags=flags,
                  residual_mm=np.linalg.norm(fit.residual, axis=2), n_used=n_used)


def estimate(
    rig: Rig,
    reads: Reads,
    options: EstimatorOptions | None = None,
    exclude: np.ndarray | None = None,
) -> Estimate:
    """Pose after every read. ``exclude`` (F, N) bool: samples the caller knows to be bad.

    Batch path: the window tests look at reads on both sides of each read (the live path,
    ``mousepose.pose.live``, only at past ones).
    """
    opts = options or EstimatorOptions()
    p = _prepare(rig, reads, opts, exclude)
    F, N = reads.n_reads, rig.n_sensors
    state, u, w = p.state, p.u, p.w
    usable = state == SensorState.USED
    L = rig.size_mm
    pos_n = rig.positions_mm / L
    unresolved = np.zeros(F, dtype=bool)
    robust_ok = opts.robust and N >= 3
    max_excl = _max_exclusions(opts, N)
    if opts.robust and N >= 2:
        for W in _windows(opts):
            if F < W:
                continue
            s, m = _window_sums(u, usable, W)
            ws = np.ones_like(m, dtype=float)  # a window's sensors weigh alike
            tol_w = _Tol(rig, opts, W)
            ex_w, un_w = _fde(pos_n, L, s, ws, m, np.zeros(s.shape[0]), tol_w, max_excl, robust_ok)
            ex_r = _spread_to_reads(ex_w, W, F) & usable
            # overlapping windows may blame different sensors: never leave a read unsolvable
            starved = (usable.sum(axis=1) - ex_r.sum(axis=1)) < 2
            ex_r[starved] = False
            unresolved |= starved & np.any(_spread_to_reads(ex_w, W, F), axis=1)
            state[ex_r] = SensorState.INCONSISTENT
            usable = state == SensorState.USED
            unresolved |= _spread_to_reads(un_w, W, F)
        state = _hold_exclusions(state, opts.hold_reads)
        usable = state == SensorState.USED
        ex_f, un_f = _fde(pos_n, L, u, w, usable, np.zeros(F), _Tol(rig, opts, 1), max_excl, robust_ok)
        state[ex_f & usable] = SensorState.INCONSISTENT
        unresolved |= un_f
    p.state = state
    fin = _finish(rig, p, unresolved, reads.gap_bridged)
    xy, yaw = se2.integrate(fin.twists)
    return Estimate(
        t_us=np.asarray(reads.t_us),
        twists=fin.twists,
        xy_mm=xy,
        yaw_rad=yaw,
        sensor_state=state,
        flags=fin.flags,
        twist_cov=fin.cov,
        residual_mm=fin.residual_mm,
        n_used=fin.n_used,
    )
