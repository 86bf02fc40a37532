"""SAMPLE frames -> the estimator's ``Reads`` (protocol/spec.md S6.1): the one path.

Everything that turns what the device says into what the estimator needs is here, once:

- cumulative counts are differenced modulo 2^32 (S6.1.3), so a lost frame loses no motion;
- a sensor is usable for a frame when OK is set and FAULT and REINIT are clear (a
  re-initialised sensor's first frame covers an interval it did not fully see); DXOVF/DYOVF
  mark motion lost in the chip;
- quality is carried forward between QFRESH frames (before the first: as read, 0 by S6.1);
  a chunk whose quality is 0 everywhere says nothing about quality (``Reads.quality`` None);
- a frame after lost ones is flagged ``gap_bridged``: its counts bridge the gap.

``reads_from_batch`` does it for a whole capture (``SampleBatch``), vectorised: one read per
frame, the first one with zero motion. ``SampleReads`` does it incrementally, as frames
arrive (the daemon): the first frame is the baseline and gives no read, every later frame
gives the read ``reads_from_batch`` would give it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..pose.types import Reads
from .batch import SampleBatch
from .messages import ST_DXOVF, ST_DYOVF, ST_FAULT, ST_OK, ST_QFRESH, ST_REINIT

WRAP32 = 1 << 32


def wrap_i32(d: np.ndarray) -> np.ndarray:
    """Differences of wrapping int32 counters, as int64 in [-2^31, 2^31)."""
    return (d + (1 << 31)) % WRAP32 - (1 << 31)


def unwrap_counts(cumulative: np.ndarray) -> np.ndarray:
    """Per-frame deltas of wrapped int32 cumulative counts (S6.1.3), as int64; row 0 is 0."""
    c = np.asarray(cumulative).astype(np.int64)
    return wrap_i32(np.diff(c, axis=0, prepend=c[:1]))


def usable(status: np.ndarray) -> np.ndarray:
    """Whether each sample can be used: OK set, FAULT and REINIT clear."""
    st = np.asarray(status)
    return ((st & ST_OK) != 0) & ((st & (ST_FAULT | ST_REINIT)) == 0)


def overflowed(status: np.ndarray) -> np.ndarray:
    """Whether each sample lost motion in the chip (DXOVF or DYOVF)."""
    return (np.asarray(status) & (ST_DXOVF | ST_DYOVF)) != 0


def carry_quality(quality: np.ndarray, fresh: np.ndarray) -> np.ndarray:
    """(F, N) quality with every non-fresh sample replaced by the last fresh one before it
    (samples before a sensor's first fresh one: as read)."""
    q = np.asarray(quality, np.int64)
    fresh = np.asarray(fresh, bool)
    if not fresh.any():
        return q
    idx = np.where(fresh, np.arange(q.shape[0])[:, None], 0)
    np.maximum.accumulate(idx, axis=0, out=idx)
    seen = np.maximum.accumulate(fresh, axis=0)
    return np.where(seen, np.take_along_axis(q, idx, axis=0), q)


def _reads(t_us, status, x_counts, y_counts, quality, gap, prev_counts=None) -> Reads:
    """The shared core: frames (arrays with F rows) -> F reads. ``prev_counts`` (N, 2): the
    cumulative counts of the frame before the first (None: the first row is a baseline with
    zero motion). ``quality`` is already carried."""
    counts = np.stack([np.asarray(x_counts, np.int64), np.asarray(y_counts, np.int64)], axis=2)
    if prev_counts is None:
        d = unwrap_counts(counts)
    else:
        d = wrap_i32(np.diff(counts, axis=0, prepend=np.asarray(prev_counts, np.int64)[None]))
    return Reads(t_us=np.asarray(t_us, np.int64), dx_counts=d[..., 0], dy_counts=d[..., 1],
                 ok=usable(status), overflow=overflowed(status),
                 quality=quality if np.any(quality > 0) else None,
                 gap_bridged=np.asarray(gap, bool))


def reads_from_batch(batch: SampleBatch) -> Reads:
    """A capture's SAMPLE frames -> one read per frame. Device time is unwrapped across the
    32-bit wrap (S6.1.2) from the first frame's ``t_us`` on; a ``seq`` step other than 1
    flags the frame ``gap_bridged``."""
    seq = np.asarray(batch.seq, np.int64)
    gap = np.zeros(seq.size, bool)
    gap[1:] = ((seq[1:] - seq[:-1]) % 65536) != 1
    t = np.asarray(batch.t_us, np.int64)
    t_us = np.concatenate([[0], np.cumsum(np.diff(t) % WRAP32)]) + (t[0] if t.size else 0)
    st = np.asarray(batch.status)
    q = carry_quality(batch.quality, (st & ST_QFRESH) != 0)
    return _reads(t_us, st, batch.x_counts, batch.y_counts, q, gap)


@dataclass
class _Frame:
    t_us: int
    status: list[int]
    x_counts: list[int]
    y_counts: list[int]
    quality: list[int]
    gap: bool


class SampleReads:
    """Incremental: ``add`` each SAMPLE as it arrives, ``take`` the reads of those added since
    the last ``take``. The first frame (and the first after ``rebase(counts_zero=False)``) is a
    baseline: it gives no read."""

    def __init__(self, n_sensors: int):
        self.n = n_sensors
        self._prev_counts: np.ndarray | None = None   # (N, 2) cumulative of the last frame
        self._quality: np.ndarray | None = None       # (N,) carried quality of the last frame
        self._frames: list[_Frame] = []

    def rebase(self, counts_zero: bool) -> None:
        """The device rebooted: its counts restart (from 0 when ``counts_zero``, so the first
        frame's counts are motion since the reboot; else the next frame is a baseline)."""
        if self._frames:
            raise RuntimeError("SampleReads.rebase with frames pending: take() them first")
        self._prev_counts = np.zeros((self.n, 2), np.int64) if counts_zero else None

    def add(self, t_us: int, sensors: list[dict], lost_before: int = 0) -> None:
        """One SAMPLE: ``t_us`` unwrapped device time, ``sensors`` as decoded (S6.1),
        ``lost_before`` frames lost just before it."""
        self._frames.append(_Frame(
            t_us, [s["status"] for s in sensors], [s["x_counts"] for s in sensors],
            [s["y_counts"] for s in sensors], [s["quality"] for s in sensors], lost_before > 0))

    def take(self) -> Reads:
        """The reads of the frames added since the last call, in order (possibly none)."""
        return self.take_frames()[0]

    def take_frames(self) -> tuple[Reads, np.ndarray, np.ndarray]:
        """``take``, plus the raw status bits and quality (F, N) of the frames behind the
        reads (for the health monitor, which reads the flags the estimator does not)."""
        frames, self._frames = self._frames, []
        st = np.array([f.status for f in frames], np.int64).reshape(-1, self.n)
        q = np.array([f.quality for f in frames], np.int64).reshape(-1, self.n)
        fresh = (st & ST_QFRESH) != 0
        if self._quality is not None:   # carry across calls: the last frame's value is fresh
            q = carry_quality(np.vstack([self._quality, q]), np.vstack([np.ones(self.n, bool), fresh]))[1:]
        else:
            q = carry_quality(q, fresh)
        if len(frames):
            self._quality = q[-1].copy()
        x = np.array([f.x_counts for f in frames], np.int64).reshape(-1, self.n)
        y = np.array([f.y_counts for f in frames], np.int64).reshape(-1, self.n)
        t = np.array([f.t_us for f in frames], np.int64)
        gap = np.array([f.gap for f in frames], bool)
        prev, skip = self._prev_counts, 0
        if prev is None and len(frames):
            prev, skip = np.stack([x[0], y[0]], axis=1), 1     # the baseline
        if len(frames):
            self._prev_counts = np.stack([x[-1], y[-1]], axis=1)
        if prev is None:   # nothing added
            prev = np.zeros((self.n, 2), np.int64)
        raw_q = np.array([f.quality for f in frames], np.int64).reshape(-1, self.n)
        return (_reads(t[skip:], st[skip:], x[skip:], y[skip:], q[skip:], gap[skip:], prev),
                st[skip:], raw_q[skip:])


__all__ = ["SampleReads", "carry_quality", "overflowed", "reads_from_batch", "unwrap_counts",
           "usable", "wrap_i32"]
