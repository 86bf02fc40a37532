"""The daemon's live path: SAMPLE frames in, pose after each out, with the batch estimator's
full fault detection.

Frames are buffered and estimated in micro-batches (the daemon steps every ~20 ms) together
with the last ``context`` reads, so the sliding-window consistency tests see the past, and only
the new reads' twists are integrated onto the running pose: the same maths as `mousepose
replay`, and nothing is published before its batch is estimated. Measured here: 81 us/frame
(N = 3) and 101 us/frame (N = 8) at 20-frame batches, a tenth of a 1 kHz frame period; the
per-frame ``mousepose.pose.live.LiveEstimator`` gives the same poses on clean data but costs
~530 us/frame, too close to the frame period for a 1 kHz stream on a small computer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pose import EstimatorOptions, FrameFlag, Reads, Rig, SensorState, estimate
from .pose import se2
from .protocol import ST_DXOVF, ST_DYOVF, ST_FAULT, ST_OK, ST_QFRESH, ST_REINIT

WRAP32 = 1 << 32


def _wrap_i32(d: np.ndarray) -> np.ndarray:
    return (d + (1 << 31)) % WRAP32 - (1 << 31)


@dataclass
class PoseStep:
    """Pose after one frame (odom frame, mm / rad) and what went into it."""

    t_us: int
    xy_mm: np.ndarray            # (2,)
    yaw_rad: float
    twist: np.ndarray            # (3,) body twist over the frame: a_mm, b_mm, theta_rad
    dt_us: int
    twist_cov: np.ndarray        # (3, 3)
    sensor_state: np.ndarray     # (N,) SensorState
    flags: int                   # FrameFlag


class LivePose:
    def __init__(self, rig: Rig, options: EstimatorOptions | None = None, context: int = 256):
        self.rig = rig
        self.opts = options or EstimatorOptions()
        self.context = context
        n = rig.n_sensors
        self.xy_mm = np.zeros(2)
        self.yaw_rad = 0.0
        self._last_counts: np.ndarray | None = None   # (N, 2) int64 cumulative
        self._last_t_us: int | None = None
        self._quality = np.zeros(n, np.int64)
        self._rows: list[tuple] = []                   # pending frames
        self._ctx: Reads | None = None                 # last `context` reads already used

    def rebase(self, counts_zero: bool) -> None:
        """The device rebooted: its counts restart (from 0 when ``counts_zero``) and its
        clock too. The pose carries on from where it is."""
        n = self.rig.n_sensors
        self._last_counts = np.zeros((n, 2), np.int64) if counts_zero else None
        self._last_t_us = None
        self._ctx = None

    def add(self, t_us: int, sensors: list[dict], lost_before: int = 0) -> None:
        """One SAMPLE (``t_us`` unwrapped device time, ``sensors`` as decoded)."""
        counts = np.array([[s["x_counts"], s["y_counts"]] for s in sensors], np.int64)
        status = np.array([s["status"] for s in sensors], np.int64)
        fresh = (status & ST_QFRESH) != 0
        self._quality[fresh] = [s["quality"] for s, f in zip(sensors, fresh) if f]
        if self._last_counts is None:   # first frame: a baseline, no motion yet
            self._last_counts, self._last_t_us = counts, t_us
            return
        d = _wrap_i32(counts - self._last_counts)
        self._last_counts = counts
        t_prev = self._last_t_us if self._last_t_us is not None else t_us
        self._last_t_us = t_us
        ok = ((status & ST_OK) != 0) & ((status & (ST_FAULT | ST_REINIT)) == 0)
        ovf = (status & (ST_DXOVF | ST_DYOVF)) != 0
        self._rows.append((t_us, t_prev, d[:, 0], d[:, 1], ok, ovf, self._quality.copy(),
                           lost_before > 0))

    def step(self) -> list[PoseStep]:
        """Estimate the pending frames; returns one PoseStep per frame, in order."""
        if not self._rows:
            return []
        rows, self._rows = self._rows, []
        new = Reads(
            t_us=np.array([r[0] for r in rows], np.int64),
            dx_counts=np.array([r[2] for r in rows]),
            dy_counts=np.array([r[3] for r in rows]),
            ok=np.array([r[4] for r in rows]),
            overflow=np.array([r[5] for r in rows]),
            quality=np.array([r[6] for r in rows]) if self._quality.any() else None,
            gap_bridged=np.array([r[7] for r in rows]),
        )
        ctx = self._ctx
        reads = new if ctx is None or (ctx.quality is None) != (new.quality is None) \
            else _concat(ctx, new)
        est = estimate(self.rig, reads, self.opts)
        k = new.n_reads
        twists = est.twists[-k:]
        xy, yaw = se2.integrate(twists, self.xy_mm, self.yaw_rad)
        self.xy_mm, self.yaw_rad = xy[-1].copy(), float(yaw[-1])
        self._ctx = _tail(reads, self.context)
        return [PoseStep(int(new.t_us[j]), xy[j], float(yaw[j]), twists[j],
                         int(rows[j][0] - rows[j][1]), est.twist_cov[-k + j],
                         est.sensor_state[-k + j], int(est.flags[-k + j])) for j in range(k)]


def _concat(a: Reads, b: Reads) -> Reads:
    def cat(x, y):
        return None if x is None or y is None else np.concatenate([x, y])
    return Reads(t_us=cat(a.t_us, b.t_us), dx_counts=cat(a.dx_counts, b.dx_counts),
                 dy_counts=cat(a.dy_counts, b.dy_counts), ok=cat(a.ok, b.ok),
                 overflow=cat(a.overflow, b.overflow), quality=cat(a.quality, b.quality),
                 gap_bridged=cat(a.gap_bridged, b.gap_bridged))


def _tail(r: Reads, n: int) -> Reads:
    def t(x):
        return None if x is None else x[-n:]
    return Reads(t_us=t(r.t_us), dx_counts=t(r.dx_counts), dy_counts=t(r.dy_counts), ok=t(r.ok),
                 overflow=t(r.overflow), quality=t(r.quality), gap_bridged=t(r.gap_bridged))


REASONS = {
    SensorState.NOT_OK: "device could not read it",
    SensorState.OVERFLOW: "overflow",
    SensorState.REENTRY: "re-entry after a fault",
    SensorState.INCONSISTENT: "inconsistent with the rigid-body fit of the others",
    SensorState.EXCLUDED: "excluded",
    SensorState.LOW_QUALITY: "low surface quality",
}


def estimator_reasons(step: PoseStep) -> list[str | None]:
    """Why each sensor was not used in this step (None: used) for the health monitor; only
    the verdicts the firmware flags cannot tell (inconsistency) are passed on."""
    return [REASONS[SensorState.INCONSISTENT] if s == SensorState.INCONSISTENT else None
            for s in step.sensor_state]


__all__ = ["LivePose", "PoseStep", "FrameFlag", "estimator_reasons"]
