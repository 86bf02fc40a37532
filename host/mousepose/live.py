"""The daemon's live path: SAMPLE frames in (protocol/spec.md S6.1), pose after each out.

This module is the glue between the wire and ``mousepose.pose.live.LiveEstimator``: it
differences the cumulative counts modulo 2^32, turns status bits into the estimator's
ok/overflow inputs, carries surface quality between QFRESH frames, and restarts the counts
when the device reboots while the pose carries on. Frames are estimated in micro-batches (the
daemon steps every ~20 ms): the estimator is causal, so a batch gives the same poses as frame
by frame, at a fraction of the per-call overhead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pose import EstimatorOptions, Reads, Rig, SensorState
from .pose.live import LiveEstimator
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
    def __init__(self, rig: Rig, options: EstimatorOptions | None = None):
        self.rig = rig
        self.estimator = LiveEstimator(rig, options)
        self._last_counts: np.ndarray | None = None   # (N, 2) int64 cumulative
        self._last_t_us: int | None = None
        self._quality = np.zeros(rig.n_sensors, np.int64)
        self._rows: list[tuple] = []                   # pending frames

    @property
    def xy_mm(self) -> np.ndarray:
        return self.estimator.xy_mm

    @property
    def yaw_rad(self) -> float:
        return self.estimator.yaw_rad

    def rebase(self, counts_zero: bool) -> None:
        """The device rebooted: its counts restart (from 0 when ``counts_zero``) and its
        clock too. The pose carries on from where it is."""
        n = self.rig.n_sensors
        self._last_counts = np.zeros((n, 2), np.int64) if counts_zero else None
        self._last_t_us = None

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
        est = self.estimator.feed(new)
        return [PoseStep(int(new.t_us[j]), est.xy_mm[j], float(est.yaw_rad[j]), est.twists[j],
                         int(rows[j][0] - rows[j][1]), est.twist_cov[j], est.sensor_state[j],
                         int(est.flags[j])) for j in range(new.n_reads)]


INCONSISTENT_REASON = "inconsistent with the rigid-body fit of the others"


def estimator_reasons(step: PoseStep) -> list[str | None]:
    """Why the estimator left each sensor out of this step, for the health monitor (None:
    used). Only inconsistency is passed on: the firmware's flags already tell the other
    reasons (not ok, overflow, re-entry), and low quality comes with its QFRESH value."""
    return [INCONSISTENT_REASON if s == SensorState.INCONSISTENT else None
            for s in step.sensor_state]


__all__ = ["LivePose", "PoseStep", "estimator_reasons"]
