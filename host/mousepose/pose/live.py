"""The live path: the same estimator one frame at a time (numpy only), for the daemon.

``LiveEstimator.step`` takes one read (or one frame's counts) and returns the pose after it.
It runs the same fit, weights, per-read and window consistency tests as the batch path
(``mousepose.pose.estimator``), but causally: a window test looks at the last W reads only, so
an exclusion applies from the read where the fault becomes visible (the batch path also
reaches back). On data without faults both paths give the same poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import se2
from .estimator import (
    EstimatorOptions,
    Reads,
    SensorState,
    _fde,
    _finish,
    _max_exclusions,
    _prepare,
    _Tol,
    _windows,
    Estimate,
)
from .rig import Rig


@dataclass(frozen=True)
class LiveStep:
    t_us: int
    xy_mm: np.ndarray  # (2,) pose after this read, odom frame
    yaw_rad: float
    twist: np.ndarray  # (3,) (a_mm, b_mm, theta_rad) of this read
    twist_cov: np.ndarray  # (3, 3)
    sensor_state: np.ndarray  # (N,) SensorState
    flags: int  # FrameFlag
    n_used: int


class LiveEstimator:
    def __init__(self, rig: Rig, options: EstimatorOptions | None = None):
        self.rig = rig
        self.opts = options or EstimatorOptions()
        n = rig.n_sensors
        self._windows = _windows(self.opts)
        self._tols = {W: _Tol(rig, self.opts, W) for W in self._windows}
        self._tol1 = _Tol(rig, self.opts, 1)
        h = max(self._windows, default=1)
        self._u = np.zeros((h, n, 2))
        self._usable = np.zeros((h, n), bool)
        self._count = 0
        self._prev_ok = np.ones(n, bool)
        self._L = rig.size_mm
        self._pos_n = rig.positions_mm / self._L
        self._max_excl = _max_exclusions(self.opts, n)
        self.xy_mm = np.zeros(2)
        self.yaw_rad = 0.0

    def reset(self) -> None:
        """Back to the origin; the consistency history is cleared."""
        self.__init__(self.rig, self.opts)

    def step(self, dx_counts, dy_counts, ok=None, overflow=None, quality=None,
             gap_bridged: bool = False, t_us: int = 0) -> LiveStep:
        n = self.rig.n_sensors
        row = lambda a, dt=None: None if a is None else np.asarray(a, dt).reshape(1, n)  # noqa: E731
        okr = np.ones((1, n), bool) if ok is None else row(ok, bool)
        reads = Reads(t_us=np.array([t_us], np.int64), dx_counts=row(dx_counts, float),
                      dy_counts=row(dy_counts, float), ok=okr, overflow=row(overflow, bool),
                      quality=row(quality, float), gap_bridged=np.array([bool(gap_bridged)]))
        p = _prepare(self.rig, reads, self.opts)
        state = p.state
        reentry = okr[0] & ~self._prev_ok & (state[0] == SensorState.USED)
        state[0, reentry] = SensorState.REENTRY
        self._prev_ok = okr[0].copy()
        usable = state == SensorState.USED

        h = self._u.shape[0]
        k = self._count % h
        self._u[k] = p.u[0]
        self._usable[k] = usable[0]
        self._count += 1
        unresolved = np.zeros(1, bool)
        opts = self.opts
        if opts.robust and n >= 2:
            robust_ok = n >= 3
            for W in self._windows:
                if self._count < W:
                    continue
                idx = (k - np.arange(W)) % h
                m = self._usable[idx].all(axis=0)[None]
                s = self._u[idx].sum(axis=0)[None]
                ex, un = _fde(self._pos_n, self._L, s, np.ones((1, n)), m, np.zeros(1),
                              self._tols[W], self._max_excl, robust_ok)
                ex &= usable
                if usable.sum() - ex.sum() >= 2:
                    state[ex] = SensorState.INCONSISTENT
                    usable = state == SensorState.USED
                elif ex.any():
                    unresolved |= True
                unresolved |= un
            ex, un = _fde(self._pos_n, self._L, p.u, p.w, usable, np.zeros(1), self._tol1,
                          self._max_excl, robust_ok)
            state[ex & usable] = SensorState.INCONSISTENT
            unresolved |= un
        p.state = state
        fin = _finish(self.rig, p, unresolved, reads.gap_bridged)
        xi = fin.twists[0]
        t = se2.exp_translation(fin.twists)[0]
        c, s_ = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        self.xy_mm = self.xy_mm + np.array([c * t[0] - s_ * t[1], s_ * t[0] + c * t[1]])
        self.yaw_rad = self.yaw_rad + float(xi[2])
        return LiveStep(t_us=int(t_us), xy_mm=self.xy_mm.copy(), yaw_rad=self.yaw_rad, twist=xi,
                        twist_cov=fin.cov[0], sensor_state=state[0].copy(), flags=int(fin.flags[0]),
                        n_used=int(fin.n_used[0]))

    def run(self, reads: Reads) -> Estimate:
        """Step through a batch of reads (for comparisons with the batch path)."""
        F = reads.n_reads
        get = lambda a, i: None if a is None else a[i]  # noqa: E731
        steps = [self.step(reads.dx_counts[i], reads.dy_counts[i], get(reads.ok, i),
                           get(reads.overflow, i), get(reads.quality, i),
                           bool(get(reads.gap_bridged, i)) if reads.gap_bridged is not None else False,
                           int(reads.t_us[i])) for i in range(F)]
        return Estimate(
            t_us=np.asarray(reads.t_us),
            twists=np.array([s.twist for s in steps]),
            xy_mm=np.array([s.xy_mm for s in steps]),
            yaw_rad=np.array([s.yaw_rad for s in steps]),
            sensor_state=np.array([s.sensor_state for s in steps]),
            flags=np.array([s.flags for s in steps], np.uint8),
            twist_cov=np.array([s.twist_cov for s in steps]),
            residual_mm=np.zeros((F, self.rig.n_sensors)),
            n_used=np.array([s.n_used for s in steps]),
        )
