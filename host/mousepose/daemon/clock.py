"""Device time -> host time: unwrap the device's 32-bit microseconds and estimate the offset
and drift between the two clocks, for message stamps.

The device stamps each SAMPLE when it latched the reads (S6.1.2); the host sees it after a
variable delay (UART, USB polling, scheduling). The delay is never negative, so the host time
minus device time is the offset plus a positive delay: a lower envelope of those differences,
fitted as a line over a sliding window, gives offset and drift robustly (a 'convex hull'
filter, simplified to the minimum per bucket).
"""

from __future__ import annotations

from collections import deque

import numpy as np

WRAP_US = 1 << 32


class DeviceClock:
    """Unwraps ``t_us`` and maps it to host seconds (``time.time()`` scale)."""

    def __init__(self, bucket_s: float = 1.0, window_buckets: int = 30):
        self._last_raw: int | None = None
        self._wraps = 0
        self.bucket_s = bucket_s
        self._buckets: deque[tuple[float, float]] = deque(maxlen=window_buckets)  # (dev_s, min diff)
        self._bucket_start: float | None = None
        self._bucket_min = (0.0, float("inf"))
        self.offset_s: float | None = None
        self.drift_ppm = 0.0
        self._ref_dev_s = 0.0

    def reset(self) -> None:
        """The device rebooted: its clock restarted."""
        self._last_raw = None
        self._wraps = 0
        self._buckets.clear()
        self._bucket_start = None
        self._bucket_min = (0.0, float("inf"))
        self.offset_s = None

    def unwrap_us(self, t_us: int) -> int:
        if self._last_raw is not None and t_us < self._last_raw and \
                self._last_raw - t_us > WRAP_US // 2:
            self._wraps += 1
        self._last_raw = t_us
        return self._wraps * WRAP_US + t_us

    def observe(self, t_us: int, host_s: float) -> int:
        """Feed one SAMPLE's device time and its host arrival time; returns unwrapped µs."""
        dev_us = self.unwrap_us(t_us)
        dev_s = dev_us * 1e-6
        diff = host_s - dev_s
        if self._bucket_start is None:
            self._bucket_start = dev_s
        if dev_s - self._bucket_start >= self.bucket_s:
            self._buckets.append(self._bucket_min)
            self._bucket_start = dev_s
            self._bucket_min = (dev_s, diff)
            self._fit()
        elif diff < self._bucket_min[1]:
            self._bucket_min = (dev_s, diff)
        if self.offset_s is None:
            self.offset_s, self._ref_dev_s = diff, dev_s
        return dev_us

    def _fit(self) -> None:
        pts = np.array(self._buckets)
        if len(pts) >= 3:
            slope, icpt = np.polyfit(pts[:, 0] - pts[-1, 0], pts[:, 1], 1)
            self.drift_ppm = slope * 1e6
            self.offset_s, self._ref_dev_s = icpt, pts[-1, 0]
        else:
            self.offset_s, self._ref_dev_s = pts[:, 1].min(), pts[-1, 0]

    def host_time(self, dev_us: int) -> float:
        """Host seconds for an unwrapped device time."""
        dev_s = dev_us * 1e-6
        if self.offset_s is None:
            raise RuntimeError("DeviceClock.host_time before any observe()")
        return dev_s + self.offset_s + (dev_s - self._ref_dev_s) * self.drift_ppm * 1e-6
