"""Session time -> host time for message stamps: estimated offset and drift, and a stamp
mapping that never steps.

The device stamps each SAMPLE when it latched the reads (S6.1.2); the host sees it after a
variable delay (UART, USB polling, scheduling). The delay is never negative, so host time minus
device time is the offset plus a positive delay: the lower envelope of those differences,
fitted as a line over a sliding window (the minimum per bucket), gives offset and drift.

Stamps come from that fit through a slew-limited offset: the offset the stamps use moves
towards the fit by at most ``slew_acquire`` (500 ms per s) during the first ``acquire_s``
(3 s) after the first SAMPLE, which removes a start-up backlog's bias within about a second,
and by at most ``slew_track`` (1 ms per s) after that. Both rates are below one second per
second, so stamps strictly increase with session time, across reconnects and reboots (session
time is continuous across reboots, see ``timeline``) and through an NTP step of the host clock,
which the stamps follow at the tracking rate instead of jumping.
"""

from __future__ import annotations

from collections import deque

import numpy as np

SLEW_ACQUIRE = 0.5      # s per s, while acquiring
SLEW_TRACK = 1e-3       # s per s, afterwards
ACQUIRE_S = 3.0


class DeviceClock:
    """Maps session microseconds to host seconds (``time.time()`` scale)."""

    def __init__(self, bucket_s: float = 1.0, window_buckets: int = 30,
                 slew_acquire: float = SLEW_ACQUIRE, slew_track: float = SLEW_TRACK,
                 acquire_s: float = ACQUIRE_S):
        if not 0 <= slew_track < 1 or not 0 <= slew_acquire < 1:
            raise ValueError("slew rates must be below 1 s per s, or stamps could go back")
        self.bucket_s = bucket_s
        self.slew_acquire, self.slew_track, self.acquire_s = slew_acquire, slew_track, acquire_s
        self._buckets: deque[tuple[float, float]] = deque(maxlen=window_buckets)  # (dev_s, min diff)
        self._bucket_start: float | None = None
        self._bucket_min = (0.0, float("inf"))
        self._first_s: float | None = None
        self._fit_offset: float | None = None    # offset of the fit at _ref_s
        self._ref_s = 0.0
        self.drift_ppm = 0.0
        self.jitter_s = 0.0                      # RMS of the bucket minima about the fit
        self._out: tuple[float, float] | None = None   # (session s, offset) of the last stamp

    def observe(self, session_us: int, host_s: float) -> None:
        """One SAMPLE's session time and its host arrival time."""
        dev_s = session_us * 1e-6
        diff = host_s - dev_s
        if self._first_s is None:
            self._first_s = self._bucket_start = dev_s
        if dev_s - self._bucket_start >= self.bucket_s:
            self._buckets.append(self._bucket_min)
            self._bucket_start = dev_s
            self._bucket_min = (dev_s, diff)
            self._fit()
        elif diff < self._bucket_min[1]:
            self._bucket_min = (dev_s, diff)

    def observe_many(self, session_us: np.ndarray, host_s: float) -> None:
        """``observe`` for increasing session times (a ``SampleRun``) that arrived together."""
        dev = session_us * 1e-6
        if self._first_s is None or dev[-1] - self._bucket_start >= self.bucket_s:
            for t in session_us.tolist():
                self.observe(t, host_s)
            return
        diff = host_s - dev
        i = int(np.argmin(diff))
        if diff[i] < self._bucket_min[1]:
            self._bucket_min = (float(dev[i]), float(diff[i]))

    def _fit(self) -> None:
        pts = np.array(self._buckets)
        if len(pts) >= 3:
            slope, icpt = np.polyfit(pts[:, 0] - pts[-1, 0], pts[:, 1], 1)
            self.drift_ppm = slope * 1e6
            self._fit_offset, self._ref_s = icpt, pts[-1, 0]
            resid = pts[:, 1] - (icpt + slope * (pts[:, 0] - pts[-1, 0]))
            self.jitter_s = float(np.sqrt(np.mean(resid ** 2)))
        else:
            self._fit_offset, self._ref_s = pts[:, 1].min(), pts[-1, 0]

    @property
    def locked(self) -> bool:
        """Whether the offset comes from a fitted line (three buckets of SAMPLEs) and the
        stamps have caught up with it to within a millisecond."""
        return len(self._buckets) >= 3 and abs(self.slewing_s) < 1e-3

    def offset_s(self, dev_s: float) -> float:
        """The fitted offset (host - device) at ``dev_s``: the line through the lower
        envelope, or while there is none yet, the least difference seen so far."""
        if self._first_s is None:
            raise RuntimeError("DeviceClock used before any observe()")
        seen = self._bucket_min[1]
        if self._fit_offset is None:
            return seen
        fit = self._fit_offset + (dev_s - self._ref_s) * self.drift_ppm * 1e-6
        return fit if len(self._buckets) >= 3 else min(fit, seen)

    def stamp(self, session_us: int) -> float:
        """Host seconds for a session time; call in session-time order. Strictly increasing
        for increasing session times; the same time gives the same stamp."""
        dev_s = session_us * 1e-6
        target = self.offset_s(dev_s)
        if self._out is None:
            off = target
        else:
            last_s, last_off = self._out
            dt = dev_s - last_s
            if dt <= 0:
                return last_s + last_off
            rate = self.slew_acquire if dev_s - self._first_s < self.acquire_s else self.slew_track
            off = min(max(target, last_off - rate * dt), last_off + rate * dt)
        self._out = (dev_s, off)
        return dev_s + off

    @property
    def slewing_s(self) -> float:
        """How far the stamps' offset still is from the fit (0 once converged)."""
        if self._out is None:
            return 0.0
        return self._out[1] - self.offset_s(self._out[0])
