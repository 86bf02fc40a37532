"""Per-sensor health: ok / degraded / stale / missing, from what the device says and what the
host sees, with every transition reported with its reason.

Inputs per SAMPLE: the firmware's status bits and quality (protocol/spec.md S6.1), the
estimator's verdict on each sensor (used, inconsistent, low quality...), and the stream itself
(a silent stream makes every sensor stale). A cause of degradation holds the state for
``hold_ms`` after it last appeared, so a flickering sensor does not flood the log.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from ..pose.rig import CHIP_MAX_SPEED_M_S  # the health default (tests import it from here)
from ..protocol import ST_DXOVF, ST_DYOVF, ST_FAULT, ST_MOTION, ST_OK, ST_QFRESH, ST_REINIT


INCONSISTENT_REASON = "inconsistent with the rigid-body fit of the others"
# why a sample degrades its sensor, in order of precedence (one per sample)
CAUSE_NONE, CAUSE_OVERFLOW, CAUSE_READ_ERRORS, CAUSE_QUALITY, CAUSE_ESTIMATOR, CAUSE_FAST = range(6)


class Health(enum.IntEnum):
    OK = 0
    DEGRADED = 1
    STALE = 2
    MISSING = 3

    @property
    def diagnostic_level(self) -> int:
        """diagnostic_msgs/DiagnosticStatus level: OK, WARN, ERROR, STALE."""
        return {Health.OK: 0, Health.DEGRADED: 1, Health.MISSING: 2, Health.STALE: 3}[self]


@dataclass(frozen=True)
class HealthThresholds:
    quality_min: int = 12          # IMAGE_QUALITY below this: the chip is not tracking well
    stale_ms: float = 250.0  # no SAMPLE for this long: every sensor is stale
    frozen_frames: int = 50        # no MOTION while >= 2 others move, this many frames: stale
    hold_ms: float = 500.0         # a degradation cause holds the state this long
    max_speed_m_s: float = CHIP_MAX_SPEED_M_S  # a sensor's floor speed above it: degraded


@dataclass
class Transition:
    sensor: int
    old: Health
    new: Health
    reason: str
    t_us: int

    def __str__(self) -> str:
        return (f"sensor {self.sensor}: {self.old.name.lower()} -> {self.new.name.lower()}"
                f" ({self.reason})")


@dataclass
class _SensorTrack:
    state: Health = Health.OK
    reason: str = "ok"
    degraded_until_us: int = -1
    degraded_reason: str = ""
    still_frames: int = 0
    reinits: int = 0
    quality: int = 0


class HealthMonitor:
    def __init__(self, n: int, thresholds: HealthThresholds | None = None):
        self.th = thresholds or HealthThresholds()
        self.sensors = [_SensorTrack() for _ in range(n)]
        self.last_frame_us: int | None = None

    @property
    def states(self) -> list[Health]:
        return [s.state for s in self.sensors]

    def update(self, t_us: int, status: list[int], quality: list[int],
               estimator_reason: list[str | None] | None = None) -> list[Transition]:
        """One SAMPLE: ``t_us`` unwrapped device time; ``estimator_reason[i]`` is why the
        estimator did not use sensor i in this frame (None: used)."""
        n = len(self.sensors)
        reasons = estimator_reason or [None] * n
        return self.update_batch(np.array([t_us], np.int64), np.array([status], np.int64),
                                 np.array([quality], np.int64),
                                 np.array([[r is not None for r in reasons]]),
                                 lambda k, i: reasons[i])

    def update_batch(self, t_us: np.ndarray, status: np.ndarray, quality: np.ndarray,
                     excluded: np.ndarray | None = None,
                     excluded_reason=lambda k, i: INCONSISTENT_REASON,
                     speed_m_s: np.ndarray | None = None) -> list[Transition]:
        """F SAMPLEs at once, exactly as F calls of ``update``: ``t_us`` (F,), ``status`` and
        ``quality`` (F, N), ``excluded`` (F, N) where the estimator left a sensor out (its
        reason from ``excluded_reason(k, i)``), ``speed_m_s`` (F, N) each sensor's floor
        speed (``pose.rig.floor_speed_m_s``; above ``max_speed_m_s`` it is degraded: past the
        chip's rated speed). Vectorised over frames: the per-frame state
        is derived with cumulative operations, and words are built only at transitions."""
        t = np.asarray(t_us, np.int64)
        st = np.asarray(status, np.int64)
        q = np.asarray(quality, np.int64)
        F, n = st.shape
        if F == 0:
            return []
        ex = np.zeros((F, n), bool) if excluded is None else np.asarray(excluded, bool)
        self.last_frame_us = int(t[-1])
        th, tracks = self.th, self.sensors
        moving = (st & ST_MOTION) != 0
        fault = (st & ST_FAULT) != 0
        fresh = (st & ST_QFRESH) != 0
        # the cause of each sample, by precedence (the first that applies wins)
        cause = np.where(ex, CAUSE_ESTIMATOR, CAUSE_NONE)
        if speed_m_s is not None:
            speed = np.asarray(speed_m_s, float)
            cause[speed > th.max_speed_m_s] = CAUSE_FAST
        cause[fresh & (q < th.quality_min)] = CAUSE_QUALITY
        cause[((st & ST_OK) == 0) & ~fault] = CAUSE_READ_ERRORS
        cause[(st & (ST_DXOVF | ST_DYOVF)) != 0] = CAUSE_OVERFLOW
        rows = np.arange(F)[:, None]
        # frames without motion while >= 2 others move, counted since the last reset (motion
        # or FAULT); no motion anywhere says nothing either way: the count holds
        reset = moving | fault
        others = moving.sum(axis=1, keepdims=True) - moving
        inc = np.cumsum(~reset & (others >= 2), axis=0)
        last_reset = np.maximum.accumulate(np.where(reset, rows, -1), axis=0)
        prev_still = np.array([trk.still_frames for trk in tracks])
        still = np.where(last_reset >= 0,
                         inc - np.take_along_axis(inc, np.maximum(last_reset, 0), axis=0),
                         prev_still + inc)
        # a cause holds the state for hold_ms after it last appeared
        last_cause = np.maximum.accumulate(np.where(cause != CAUSE_NONE, rows, -1), axis=0)
        prev_until = np.array([trk.degraded_until_us for trk in tracks])
        until = np.where(last_cause >= 0, t[np.maximum(last_cause, 0)] + int(th.hold_ms * 1000),
                         prev_until)
        state = np.where(fault, Health.MISSING,
                         np.where(still >= th.frozen_frames, Health.STALE,
                                  np.where(t[:, None] <= until, Health.DEGRADED, Health.OK)))

        def reason(k: int, i: int) -> str:
            if state[k, i] == Health.MISSING:
                return "device reports no answer / wrong product ID"
            if state[k, i] == Health.STALE:
                return f"frozen: no motion for {still[k, i]} frames while the others move"
            if state[k, i] == Health.DEGRADED:
                if last_cause[k, i] < 0:
                    return tracks[i].degraded_reason
                c = int(last_cause[k, i])
                return self._cause_text(cause[c, i], int(q[c, i]), excluded_reason, c, i,
                                        speed[c, i] if speed_m_s is not None else 0.0)
            return "re-initialised" if st[k, i] & ST_REINIT else "ok"

        prev = np.concatenate([[[trk.state for trk in tracks]], state[:-1]])
        # row-major: in frame order, sensors in order within a frame
        out = [Transition(int(i), Health(int(prev[k, i])), Health(int(state[k, i])),
                          reason(int(k), int(i)), int(t[k]))
               for k, i in zip(*np.nonzero(state != prev))]
        last_fresh = F - 1 - np.argmax(fresh[::-1], axis=0)
        has_fresh = fresh.any(axis=0)
        reinits = np.count_nonzero(st & ST_REINIT, axis=0)
        last_tr = {tr.sensor: tr for tr in out}
        for i, trk in enumerate(tracks):
            if has_fresh[i]:
                trk.quality = int(q[last_fresh[i], i])
            trk.reinits += int(reinits[i])
            trk.still_frames = int(still[-1, i])
            if last_cause[-1, i] >= 0:
                c = int(last_cause[-1, i])
                trk.degraded_until_us = int(until[-1, i])
                trk.degraded_reason = self._cause_text(
                    cause[c, i], int(q[c, i]), excluded_reason, c, i,
                    speed[c, i] if speed_m_s is not None else 0.0)
            trk.state = Health(int(state[-1, i]))
            if trk.state != Health.OK:
                trk.reason = reason(F - 1, i)
            elif i in last_tr:
                trk.reason = last_tr[i].reason
        return out

    def _cause_text(self, code: int, quality: int, excluded_reason, k: int, i: int,
                    speed_m_s: float = 0.0) -> str:
        if code == CAUSE_FAST:
            return (f"too fast: {speed_m_s:.2f} m/s over the chip's rated "
                    f"{self.th.max_speed_m_s:.2f} m/s (28 in/s): its counts may lose motion")
        if code == CAUSE_OVERFLOW:
            return "overflow: motion beyond the chip's 8-bit range"
        if code == CAUSE_READ_ERRORS:
            return "read errors in this frame"
        if code == CAUSE_QUALITY:
            return f"surface quality {quality} < {self.th.quality_min}"
        return f"estimator: {excluded_reason(k, i)}"

    def check_silence(self, now_dev_us: int) -> list[Transition]:
        """Call when no SAMPLE arrived for a while: past ``stale_ms`` all go stale."""
        if self.last_frame_us is None:
            return []
        silent_ms = (now_dev_us - self.last_frame_us) / 1000
        if silent_ms < self.th.stale_ms:
            return []
        out = []
        for i in range(len(self.sensors)):
            out += self._set(i, Health.STALE, f"no SAMPLE for {silent_ms:.0f} ms", now_dev_us)
        return out

    def _set(self, i: int, new: Health, reason: str, t_us: int) -> list[Transition]:
        trk = self.sensors[i]
        if new == trk.state:
            trk.reason = reason if new != Health.OK else trk.reason
            return []
        tr = Transition(i, trk.state, new, reason, t_us)
        trk.state, trk.reason = new, reason
        return [tr]
