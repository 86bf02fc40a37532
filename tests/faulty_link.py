"""A link that behaves like a real one, between a device port and the host, for conformance
tests: commands arrive late (``h2d_latency_s``, e.g. a radio or a loaded bridge), the device's
output arrives in bursts on a fixed grid (``burst_s``: a USB bridge's latency timer, 16 ms by
default on FTDI parts), and the host may join the stream mid-frame (``join_after`` bytes are
lost first, and the cut falls inside a frame). ``stretch`` delivers the stream slower than it
came, as if the device clock ran fast.

Wall-clock delays shape the link only; no test asserts anything about wall time.
"""

from __future__ import annotations

import collections
import math
import threading
import time


class SlowLink:
    def __init__(self, inner, h2d_latency_s: float = 0.0, burst_s: float = 0.0,
                 join_after: int = 0, stretch: float = 0.0):
        self.inner = inner
        self.stretch = stretch     # deliver the stream (1 + stretch) x slower than it came
        self._t0 = time.monotonic()
        self.h2d_latency_s = h2d_latency_s
        self.burst_s = burst_s
        self._skip = join_after
        self._prev = None          # last byte seen while joining
        self._cond = threading.Condition()
        self._arrived: collections.deque[tuple[float, bytes]] = collections.deque()
        self._ready = bytearray()
        self._writes: collections.deque[tuple[float, bytes]] = collections.deque()
        self._error: Exception | None = None
        self._stop = False
        self._threads = [threading.Thread(target=self._reader, daemon=True),
                         threading.Thread(target=self._writer, daemon=True)]
        for t in self._threads:
            t.start()

    # -- device -> host ----------------------------------------------------------------
    def _join(self, data: bytes) -> bytes:
        """Drop the first bytes; resume inside a frame (not right after a delimiter)."""
        for k, b in enumerate(data):
            if self._skip > 0:
                self._skip -= 1
            elif b != 0 and self._prev not in (None, 0):
                self._skip = -1
                return data[k:]
            self._prev = b
        return b""

    def _reader(self) -> None:
        while not self._stop:
            try:
                data = self.inner.read(max(1, self.inner.in_waiting))
            except Exception as exc:  # the port went away: tell the host on its next read
                with self._cond:
                    self._error = exc
                    self._cond.notify_all()
                return
            if self._skip >= 0 and data:
                data = self._join(data)
            if data:
                with self._cond:
                    self._arrived.append((time.monotonic(), data))
                    self._cond.notify_all()

    def _release(self) -> None:
        """Move what the latency timer has flushed by now into the readable buffer."""
        now = time.monotonic()
        while self._arrived:
            t, data = self._arrived[0]
            t = self._t0 + (t - self._t0) * (1 + self.stretch)
            due = math.ceil(t / self.burst_s) * self.burst_s if self.burst_s else t
            if due > now:
                break
            self._ready += data
            self._arrived.popleft()

    def read(self, n: int = 1) -> bytes:
        end = time.monotonic() + (self.timeout or 0)
        with self._cond:
            while True:
                self._release()
                if self._ready or self._error or time.monotonic() >= end:
                    break
                self._cond.wait(min(0.002, max(0.0, end - time.monotonic())) or 0.002)
            if not self._ready and self._error:
                raise self._error
            out = bytes(self._ready[:n])
            del self._ready[:n]
            return out

    @property
    def in_waiting(self) -> int:
        with self._cond:
            self._release()
            return len(self._ready)

    # -- host -> device ----------------------------------------------------------------
    def _writer(self) -> None:
        while not self._stop:
            with self._cond:
                while not self._writes and not self._stop:
                    self._cond.wait(0.05)
                if self._stop:
                    return
                due, data = self._writes[0]
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            with self._cond:
                self._writes.popleft()
            self.inner.write(data)

    def write(self, data: bytes) -> int:
        with self._cond:
            self._writes.append((time.monotonic() + self.h2d_latency_s, bytes(data)))
            self._cond.notify_all()
        return len(data)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._stop = True
        with self._cond:
            self._cond.notify_all()
        for t in self._threads:
            t.join(timeout=2)
        self.inner.close()

    @property
    def timeout(self):
        return self.inner.timeout
