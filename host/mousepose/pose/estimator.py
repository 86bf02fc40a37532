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

import numpy as np

from . import fusion, se2, selfcal
from .rig import Rig, speed_corrected
from .types import (Estimate, EstimatorError, EstimatorOptions, FrameFlag, Reads, SelfCalMode,
                    SensorState)
from .wls import (Tolerance, bridged_heading_sd, fde, finish, max_exclusions, prepare,
                  read_intervals_s, unobserved_variance,
                  window_sums, windows)

__all__ = ["Estimate", "EstimatorError", "EstimatorOptions", "FrameFlag", "Reads",
           "SensorState", "estimate"]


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
    reads = speed_corrected(rig, reads)
    p = prepare(rig, reads, opts, exclude)
    report = None
    if SelfCalMode(opts.self_cal) is not SelfCalMode.OFF:
        # block by block, before fault detection (which then sees corrected motion)
        p.u, report = selfcal.apply_batch(rig, opts, p.u, p.state == SensorState.USED,
                                          reads.quality, reads.t_us)
    F, N = reads.n_reads, rig.n_sensors
    state, u, w = p.state, p.u, p.w
    usable = state == SensorState.USED
    L = rig.size_mm
    pos_n = rig.positions_mm / L
    unresolved = np.zeros(F, dtype=bool)
    robust_ok = opts.robust and N >= 3
    max_excl = max_exclusions(opts, N)
    if opts.robust and N >= 2:
        for W in windows(opts):
            if F < W:
                continue
            s, m = window_sums(u, usable, W)
            ws = np.ones_like(m, dtype=float)  # a window's sensors weigh alike
            tol_w = Tolerance(rig, opts, W)
            ex_w, un_w = fde(pos_n, L, s, ws, m, np.zeros(s.shape[0]), tol_w, max_excl, robust_ok)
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
        ex_f, un_f = fde(pos_n, L, u, w, usable, np.zeros(F), Tolerance(rig, opts, 1), max_excl, robust_ok)
        state[ex_f & usable] = SensorState.INCONSISTENT
        unresolved |= un_f
    p.state = state
    dt_s = read_intervals_s(reads, None)
    fin = finish(rig, p, unresolved, reads.gap_bridged, reads.unobserved,
                 unobserved_variance(reads, opts, dt_s),
                 bridged_sd_rad=bridged_heading_sd(reads, opts, dt_s))
    twists, cov, gflags, greport = fin.twists, fin.cov, None, None
    if fusion.wanted(opts, reads):
        f = fusion.GyroFusion.from_options(rig, opts)
        twists, cov, gflags = f.feed(reads, twists, cov, fin.flags)
        greport = f.report
        fusion.count_flags(greport, gflags, np.asarray(reads.t_us))
    xy, yaw = se2.integrate(twists)
    return Estimate(
        t_us=np.asarray(reads.t_us),
        twists=twists,
        xy_mm=xy,
        yaw_rad=yaw,
        sensor_state=state,
        flags=fin.flags,
        twist_cov=cov,
        residual_mm=fin.residual_mm,
        n_used=fin.n_used,
        self_cal=report,
        gyro_flags=gflags,
        gyro=greport,
    )
