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

from ..protocol import ST_DXOVF, ST_DYOVF, ST_FAULT, ST_MOTION, ST_OK, ST_QFRESH, ST_REINIT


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
        self.last_frame_us = t_us
        moving = [bool(s & ST_MOTION) for s in status]
        out = []
        for i, (trk, st) in enumerate(zip(self.sensors, status)):
            if st & ST_QFRESH:
                trk.quality = quality[i]
            if st & ST_REINIT:
                trk.reinits += 1
            others_moving = sum(moving) - moving[i]
            if moving[i] or st & ST_FAULT:
                trk.still_frames = 0   # a missing sensor is not a frozen one
            elif others_moving >= 2:
                trk.still_frames += 1
            # (no motion anywhere says nothing either way: the count holds)

            cause = None
            if st & (ST_DXOVF | ST_DYOVF):
                cause = "overflow: motion beyond the chip's 8-bit range"
            elif not st & ST_OK and not st & ST_FAULT:
                cause = "read errors in this frame"
            elif st & ST_QFRESH and quality[i] < self.th.quality_min:
                cause = f"surface quality {quality[i]} < {self.th.quality_min}"
            elif estimator_reason and estimator_reason[i]:
                cause = f"estimator: {estimator_reason[i]}"
            if cause:
                trk.degraded_until_us = t_us + int(self.th.hold_ms * 1000)
                trk.degraded_reason = cause

            if st & ST_FAULT:
                new, reason = Health.MISSING, "device reports no answer / wrong product ID"
            elif trk.still_frames >= self.th.frozen_frames:
                new, reason = Health.STALE, (f"frozen: no motion for {trk.still_frames} frames "
                                             "while the others move")
            elif t_us <= trk.degraded_until_us:
                new, reason = Health.DEGRADED, trk.degraded_reason
            else:
                new, reason = Health.OK, ("re-initialised" if st & ST_REINIT else "ok")
            out += self._set(i, new, reason, t_us)
        return out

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
