"""The live path: the batch estimator's fit and tests, causally, as frames arrive (numpy only).

``LiveEstimator.feed(reads)`` takes the reads that arrived since the last call (one frame or a
chunk) and returns their poses, continuing from the previous call; ``step(...)`` is the
one-read convenience for it. Weights, fit and consistency tests are the batch path's
(``mousepose.pose.estimator``), but a window test only looks at the last W reads, so an
exclusion applies from the read where a fault becomes visible (the batch path also reaches
back to the reads before it). On data without faults both paths give the same poses, and the
result does not depend on how the reads are chunked. Feeding a chunk costs about as much as
one read, so a daemon that hands over whatever arrived keeps up at any frame rate.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from . import _c, fusion, se2, selfcal
from .types import Estimate, EstimatorOptions, Reads, SelfCalMode, SensorState
from .wls import (_GAP, _UNOBSERVED, _USED, Prepared, Tolerance, cumulative_sums, fde, finish, inconsistent_rows,
                  last_rows, max_exclusions, prepare, unobserved_variance, validate,
                  window_sums, windows,
                  bridged_heading_sd, read_intervals_s, read_intervals_us)
from .rig import Rig, speed_corrected

_REENTRY = int(SensorState.REENTRY)    # plain ints: an IntEnum in a numpy op costs lookups


@dataclass(frozen=True)
class _KernelRig:
    """What ``_kernel.consistent_step`` takes of the rig and the tolerances, as C arrays."""

    pos_n: np.ndarray
    windows: np.ndarray
    win_abs: np.ndarray
    win_rel: np.ndarray
    abs1: np.ndarray
    rel1: float
    B: np.ndarray       # (N, 2, 2) counts -> body mm
    sq: np.ndarray      # (N,) quantisation variance, mm^2
    untested: tuple     # no window, and a single-read tolerance no residual exceeds


@dataclass(frozen=True)
class LiveStep:
    """The pose after one read and what went into it."""

    t_us: int
    xy_mm: np.ndarray  # (2,) pose after this read, odom frame
    yaw_rad: float
    twist: np.ndarray  # (3,) (a_mm, b_mm, theta_rad) of this read
    twist_cov: np.ndarray  # (3, 3)
    sensor_state: np.ndarray  # (N,) SensorState
    flags: int  # FrameFlag
    n_used: int
    dt_us: int = 0  # interval this read covers: since the previous read fed (0 for the first)


class LiveEstimator:
    def __init__(self, rig: Rig, options: EstimatorOptions | None = None,
                 self_cal_log: bool = False):
        """``self_cal_log``: keep the self-calibration's per-block log (``self_cal_report``;
        a replay's ``--self-cal-log``) and the gyro fusion's (``gyro_report().states``, a
        replay's ``--gyro-log``); a daemon that runs for days keeps only their state."""
        self.rig = rig
        self.opts = options or EstimatorOptions()
        self._self_cal_log = self_cal_log
        n = rig.n_sensors
        self._windows = windows(self.opts)
        self._tols = {W: Tolerance(rig, self.opts, W) for W in self._windows}
        self._tol1 = Tolerance(rig, self.opts, 1)
        self._keep = max(self._windows, default=1) - 1  # reads of history the windows need
        self._test_rows: dict[tuple, tuple] = {}   # _all_consistent's tolerance rows per shape
        self._zeros: dict[int, tuple] = {}         # _plain's inputs per batch size
        self._hist_u = np.zeros((0, n, 2))
        self._hist_usable = np.zeros((0, n), bool)
        self._prev_ok = np.ones(n, bool)
        self._L = rig.size_mm
        self._pos_n = rig.positions_mm / self._L
        self._max_excl = max_exclusions(self.opts, n)
        self.xy_mm = np.zeros(2)
        self.yaw_rad = 0.0
        self._fed_t_us: int | None = None      # the last read ``feed`` saw (its intervals)
        self._speed_t_us: int | None = None    # ... for the speed-dependent scale's speed
        self._fusion: "fusion.GyroFusion | None" = None  # made when a read carries a gyro
        self._self_cal = (None if SelfCalMode(self.opts.self_cal) is SelfCalMode.OFF
                          else selfcal.SelfCal(rig, self.opts, log=self_cal_log))
        self._k = _KernelRig(
            pos_n=np.ascontiguousarray(self._pos_n, float),
            windows=np.array(self._windows, np.int64),
            win_abs=np.ascontiguousarray(
                np.array([self._tols[W].abs_mm for W in self._windows], float).reshape(-1, n)),
            win_rel=np.array([self._tols[W].rel for W in self._windows], float),
            abs1=np.ascontiguousarray(self._tol1.abs_mm, float), rel1=float(self._tol1.rel),
            B=np.ascontiguousarray(rig.counts_to_body_matrices(), float),
            sq=np.ascontiguousarray((self.opts.quant_sigma_counts / rig.counts_per_mm) ** 2, float),
            untested=(np.zeros(0, np.int64), np.zeros((0, n)), np.zeros(0), np.full(n, np.inf)))

    def self_cal_estimates(self) -> "selfcal.SelfCalEstimate | None":
        """The current per-sensor scale estimates (None when self-calibration is off)."""
        return None if self._self_cal is None else self._self_cal.estimates()

    def self_cal_events(self) -> "list[selfcal.SurfaceEvent]":
        """Surface events reported since the previous call (a daemon calls this per batch)."""
        return [] if self._self_cal is None else self._self_cal.take_events()

    def self_cal_report(self) -> "selfcal.SelfCalReport | None":
        """Per block, the causal estimates (``self_cal_log=True``; None when off)."""
        if self._self_cal is None:
            return None
        return self._self_cal.report(SelfCalMode(self.opts.self_cal) is SelfCalMode.ON)

    def reset(self) -> None:
        """Back to the origin; the consistency history is cleared."""
        self.__init__(self.rig, self.opts, self._self_cal_log)

    def gyro_state(self) -> "fusion.GyroState | None":
        """The gyro fusion's current state (bias, scales and their sd; None: no gyro fused)."""
        return None if self._fusion is None else self._fusion.state()

    def gyro_report(self) -> "fusion.GyroReport | None":
        """The disagreement counts so far (None: no gyro fused)."""
        return None if self._fusion is None else self._fusion.report

    def feed(self, reads: Reads) -> Estimate:
        """Poses after each of ``reads`` (the reads since the previous call); the heading
        fused with the gyro when the reads carry one (``pose.fusion``, live = batch)."""
        reads = speed_corrected(self.rig, reads, self._speed_t_us)   # (as the batch path)
        if reads.n_reads:
            self._speed_t_us = int(reads.t_us[-1])
        if not fusion.wanted(self.opts, reads):
            return self._feed_mice(reads)
        if self._fusion is None:
            self._fusion = fusion.GyroFusion.from_options(self.rig, self.opts, log=self._self_cal_log)
        xy0, yaw0 = self.xy_mm.copy(), self.yaw_rad
        e = self._feed_mice(reads)
        tw, cov, gflags = self._fusion.feed(reads, e.twists, e.twist_cov, e.flags)
        fusion.count_flags(self._fusion.report, gflags, np.asarray(reads.t_us))
        xy, yaw = se2.integrate(tw, start_xy_mm=xy0, start_yaw_rad=yaw0)
        if reads.n_reads:
            self.xy_mm, self.yaw_rad = xy[-1].copy(), float(yaw[-1])
        return dataclasses.replace(e, twists=tw, xy_mm=xy, yaw_rad=yaw, twist_cov=cov,
                                   gyro_flags=gflags)

    def _feed_mice(self, reads: Reads) -> Estimate:
        """``feed`` of the mice alone."""
        F, n = reads.n_reads, self.rig.n_sensors
        p = self._prepare(reads)
        state = p.state
        ok = np.ones((F, n), bool) if reads.ok is None else np.asarray(reads.ok, bool)
        if F:
            state[0, ok[0] & ~self._prev_ok & (state[0] == _USED)] = _REENTRY
            self._prev_ok = ok[-1].copy()
        usable = state == _USED
        pre_usable = usable.copy()
        if self._self_cal is not None:
            p.u = selfcal.apply(self._self_cal, self.opts.self_cal, p.u, usable, reads.quality,
                                reads.t_us)
        unresolved = np.zeros(F, bool)
        fit1 = None         # the fit of the usable sensors, if FDE left them as they were
        opts = self.opts
        if _c.kernel is not None and F and not (opts.robust and n >= 2):
            # no consistency test to run (one sensor, or robust off): the final fit only
            est = self._kernel_step(reads, p, p.u, pre_usable, usable, tests=False)
            if est is not None:
                return est
        if opts.robust and n >= 2:
            robust_ok = n >= 3
            H = self._hist_u.shape[0]
            U = np.concatenate([self._hist_u, p.u])
            M = np.concatenate([self._hist_usable, pre_usable])
            if _c.kernel is not None and F:
                est = self._kernel_step(reads, p, U, M, usable)
                if est is not None:
                    return est
            tests = []      # (W, rows, window sums, window usability) of each window test
            cum = cumulative_sums(U, M) if U.shape[0] >= min(self._windows, default=1) else None
            for W in self._windows:
                if U.shape[0] < W:
                    continue
                s, m = window_sums(U, M, W, cum)
                win = H + np.arange(F) - (W - 1)  # the window ending at each new read
                rows = np.flatnonzero(win >= 0)
                tests.append((W, rows, s[win[rows]], m[win[rows]]))
            # nothing to exclude anywhere (the common case): FDE would change nothing
            consistent, fit1 = self._all_consistent(tests, p.u, p.w, usable)
            fde_needed = not consistent
            if not fde_needed:
                tests = []
            for W, rows, s_rows, m_rows in tests:
                ex, un = fde(self._pos_n, self._L, s_rows, np.ones((rows.size, n)),
                              m_rows, np.zeros(rows.size), self._tols[W],
                              self._max_excl, robust_ok)
                ex &= usable[rows]
                starved = usable[rows].sum(axis=1) - ex.sum(axis=1) < 2
                unresolved[rows[starved & ex.any(axis=1)]] = True
                ex[starved] = False
                r, c = np.nonzero(ex)
                state[rows[r], c] = SensorState.INCONSISTENT
                usable = state == SensorState.USED
                unresolved[rows] |= un
            if fde_needed:
                fit1 = None
                ex, un = fde(self._pos_n, self._L, p.u, p.w, usable, np.zeros(F), self._tol1,
                              self._max_excl, robust_ok)
                state[ex & usable] = SensorState.INCONSISTENT
                unresolved |= un
            keep = min(self._keep, U.shape[0])
            self._hist_u = U[U.shape[0] - keep:]
            self._hist_usable = M[M.shape[0] - keep:]
        p.state = state
        dt_s = read_intervals_s(reads, self._fed_t_us)
        fin = finish(self.rig, p, unresolved, reads.gap_bridged, reads.unobserved,
                     unobserved_variance(reads, self.opts, dt_s),
                     fit=None if p.use_nh or not F else fit1,
                     bridged_sd_rad=bridged_heading_sd(reads, self.opts, dt_s))
        if F:
            self._fed_t_us = int(reads.t_us[-1])
        xy, yaw = se2.integrate(fin.twists, start_xy_mm=self.xy_mm, start_yaw_rad=self.yaw_rad)
        if F:
            self.xy_mm, self.yaw_rad = xy[-1].copy(), float(yaw[-1])
        return Estimate(t_us=np.asarray(reads.t_us), twists=fin.twists, xy_mm=xy, yaw_rad=yaw,
                        sensor_state=state, flags=fin.flags, twist_cov=fin.cov,
                        residual_mm=fin.residual_mm, n_used=fin.n_used)

    def _plain(self, F: int) -> tuple:
        """The kernel's inputs for a batch of F reads without a gap or an unobserved read
        (zeros: no added variance, no bridged heading, no flag), kept per F (read only)."""
        z = self._zeros.get(F)
        if z is None:
            if len(self._zeros) >= 16:
                self._zeros.clear()
            z = self._zeros[F] = (np.zeros((F, 3)), np.zeros(F), np.zeros(F, np.uint8))
        return z

    def _prepare(self, reads: Reads) -> Prepared:
        """``wls.prepare``, in C when the kernel is built."""
        if _c.kernel is None:
            return prepare(self.rig, reads, self.opts)
        validate(self.rig, reads)
        F, n, o = reads.n_reads, self.rig.n_sensors, self.opts
        use_nh = self.rig.nonholonomic if o.nonholonomic is None else bool(o.nonholonomic)
        u, state = np.empty((F, n, 2)), np.empty((F, n), np.uint8)
        w, nh_w = np.empty((F, n)), np.empty(F)
        flags = [None if a is None else np.ascontiguousarray(a, bool).view(np.uint8)
                 for a in (reads.ok, reads.overflow)]
        _c.kernel.prepare(np.ascontiguousarray(reads.dx_counts, float),
                        np.ascontiguousarray(reads.dy_counts, float), *flags,
                        None if reads.quality is None else np.ascontiguousarray(reads.quality, float),
                        self._k.B, self._k.sq, o.quality_good, o.quality_min, o.rel_sigma,
                        o.nonholonomic_weight, use_nh, u, state, w, nh_w)
        return Prepared(u=u, state=state, w=w, nh_w=nh_w, use_nh=use_nh)

    def _kernel_step(self, reads: Reads, p, U, M, usable, tests: bool = True) -> Estimate | None:
        """``feed``'s tests, final fit and integration in C (``_kernel``) for a batch in
        which every test passes (the common case); None when some test fails (FDE has work:
        the numpy path takes the batch from its tests on; nothing has been changed).
        ``tests`` False: none to run (``U`` and ``M`` are then this batch's own)."""
        F, n = reads.n_reads, self.rig.n_sensors
        gap = None if reads.gap_bridged is None else np.asarray(reads.gap_bridged, bool)
        unob = None if reads.unobserved is None else np.asarray(reads.unobserved, bool)
        if (gap is None or not gap.any()) and (unob is None or not unob.any()):
            uvar, bridged, flags_in = self._plain(F)    # nothing lost, nothing unobserved
        else:
            dt_s = read_intervals_s(reads, self._fed_t_us)
            bridged = bridged_heading_sd(reads, self.opts, dt_s)
            uvar = unobserved_variance(reads, self.opts, dt_s)
            flags_in = np.zeros(F, np.uint8)
            if gap is not None:
                flags_in |= gap.view(np.uint8) * _GAP
            if unob is not None:
                flags_in |= unob.view(np.uint8) * _UNOBSERVED
        tw, cov, flags = np.empty((F, 3)), np.empty((F, 3, 3)), np.empty(F, np.uint8)
        res, n_used, xy, yaw = np.empty((F, n)), np.empty(F, np.int64), np.empty((F, 2)), np.empty(F)
        k = self._k
        if not _c.kernel.consistent_step(
                U, M.view(np.uint8), p.u, np.ascontiguousarray(p.w, float),
                usable.view(np.uint8), np.ascontiguousarray(p.nh_w, float), k.pos_n, self._L,
                *((k.windows, k.win_abs, k.win_rel, k.abs1) if tests else k.untested), k.rel1,
                p.use_nh,
                uvar, np.zeros(F) if bridged is None else bridged, flags_in,
                np.array([self.xy_mm[0], self.xy_mm[1], self.yaw_rad]),
                tw, cov, flags, res, n_used, xy, yaw):
            return None
        if tests:
            keep = min(self._keep, U.shape[0])
            self._hist_u = U[U.shape[0] - keep:]
            self._hist_usable = M[M.shape[0] - keep:]
        self._fed_t_us = int(reads.t_us[-1])
        self.xy_mm, self.yaw_rad = xy[-1].copy(), float(yaw[-1])
        return Estimate(t_us=np.asarray(reads.t_us), twists=tw, xy_mm=xy, yaw_rad=yaw,
                        sensor_state=p.state, flags=flags, twist_cov=cov, residual_mm=res,
                        n_used=n_used)

    def _all_consistent(self, tests, u, w, usable) -> bool:
        """Whether every row of every window test and of the single-read test passes its
        consistency test: one fit over all their rows at once (the common case, where FDE
        has nothing to do, costs one fit instead of one per test); and the single-read rows'
        fit (the final fit too, when nothing is excluded and no nonholonomic row is added)."""
        key = tuple((W, s.shape[0]) for W, _, s, _ in tests) + (u.shape[0],)
        const = self._test_rows.get(key)
        if const is None:     # the tolerance rows, the same for every batch of this shape
            tols = [self._tols[W] for W, _, _, _ in tests] + [self._tol1]
            sizes = [k[1] for k in key[:-1]] + [u.shape[0]]
            const = (np.repeat(np.stack([t.abs_mm for t in tols]), sizes, axis=0),
                     np.repeat([t.rel for t in tols], sizes), np.ones((sum(sizes[:-1]), u.shape[1])))
            if len(self._test_rows) >= 16:     # start-up shapes, a reboot's short batches
                self._test_rows.clear()
            self._test_rows[key] = const
        abs_mm, rel, ones = const
        uu = np.concatenate([x[2] for x in tests] + [u])
        ww = np.concatenate([ones, w])
        mm = np.concatenate([x[3] for x in tests] + [usable])
        bad, fit = inconsistent_rows(self._pos_n, self._L, uu, ww, mm, abs_mm, rel)
        return not bad.any(), last_rows(fit, u.shape[0])

    def steps(self, reads: Reads) -> list[LiveStep]:
        """``feed``, one ``LiveStep`` per read."""
        dt_us = read_intervals_us(reads, self._fed_t_us)
        e = self.feed(reads)
        t = np.asarray(reads.t_us, np.int64)
        return [LiveStep(t_us=int(t[j]), xy_mm=e.xy_mm[j], yaw_rad=float(e.yaw_rad[j]),
                         twist=e.twists[j], twist_cov=e.twist_cov[j],
                         sensor_state=e.sensor_state[j], flags=int(e.flags[j]),
                         n_used=int(e.n_used[j]), dt_us=int(dt_us[j]))
                for j in range(t.size)]

    def step(self, dx_counts, dy_counts, ok=None, overflow=None, quality=None,
             gap_bridged: bool = False, t_us: int = 0, unobserved: bool = False) -> LiveStep:
        """One read: counts (N,) since the previous read, and its flags."""
        n = self.rig.n_sensors

        def row(a, dt):
            return None if a is None else np.asarray(a, dt).reshape(1, n)

        return self.steps(Reads(t_us=np.array([t_us], np.int64), dx_counts=row(dx_counts, float),
                                dy_counts=row(dy_counts, float), ok=row(ok, bool),
                                overflow=row(overflow, bool), quality=row(quality, float),
                                gap_bridged=np.array([bool(gap_bridged)]),
                                unobserved=np.array([bool(unobserved)])))[0]


def replay(rig: Rig, reads: Reads, options: EstimatorOptions | None = None,
           chunk: int = 8192) -> Estimate:
    """The live estimator over a whole recording: what a daemon fed these reads published
    (``feed`` does not depend on how the reads are chunked, so any ``chunk`` gives the same
    poses), with the self-calibration's per-block log as ``Estimate.self_cal``."""
    live = LiveEstimator(rig, options, self_cal_log=True)
    parts = [live.feed(reads_slice(reads, slice(i, i + chunk)))
             for i in range(0, reads.n_reads, chunk)] or [live.feed(reads)]
    def cat(name):
        return (getattr(parts[0], name) if len(parts) == 1
                else np.concatenate([getattr(p, name) for p in parts]))

    return Estimate(t_us=cat("t_us"), twists=cat("twists"), xy_mm=cat("xy_mm"),
                    yaw_rad=cat("yaw_rad"), sensor_state=cat("sensor_state"), flags=cat("flags"),
                    twist_cov=cat("twist_cov"), residual_mm=cat("residual_mm"),
                    n_used=cat("n_used"), self_cal=live.self_cal_report(),
                    gyro_flags=None if parts[0].gyro_flags is None else cat("gyro_flags"),
                    gyro=live.gyro_report())


def reads_slice(reads: Reads, sl: slice) -> Reads:
    """Reads ``sl`` of ``reads`` (every per-read field, None kept None)."""
    def cut(a):
        return None if a is None else a[sl]
    return Reads(t_us=reads.t_us[sl], dx_counts=reads.dx_counts[sl],
                 dy_counts=reads.dy_counts[sl], ok=cut(reads.ok), overflow=cut(reads.overflow),
                 quality=cut(reads.quality), gap_bridged=cut(reads.gap_bridged),
                 unobserved=cut(reads.unobserved), gz_raw=cut(reads.gz_raw),
                 gyro_ok=cut(reads.gyro_ok))
