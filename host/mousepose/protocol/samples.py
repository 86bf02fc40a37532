"""SAMPLE frames -> the estimator's ``Reads`` (protocol/spec.md S6.1): the one path.

Everything that turns what the device says into what the estimator needs is here, once:

- cumulative counts are differenced modulo 2^32 (S6.1.3), so a lost frame loses no motion;
- a sensor is usable for a frame when OK is set and FAULT and REINIT are clear (a
  re-initialised sensor's first frame covers an interval it did not fully see); DXOVF/DYOVF
  mark motion lost in the chip;
- quality is carried forward between QFRESH frames (before the first: as read, 0 by S6.1);
  a chunk whose quality is 0 everywhere says nothing about quality (``Reads.quality`` None);
- a frame after lost ones is flagged ``gap_bridged``: its counts bridge the gap;
- the gyro (S6.1.9, 1.4): the cumulative raw z sum is differenced modulo 2^32 like the counts
  (``Reads.gz_raw``: the sum of the readings of the ticks of each read, 0 for the baseline),
  ``Reads.gyro_ok`` when the block says OK and not FAULT; both None without a gyro block.

``reads_from_batch`` does it for a whole capture (``SampleBatch``): one read per frame, the
first one with zero motion. A capture is a sequence of sessions (S11.2 MARKs) and device
boots: ``place_frames`` puts every frame on the session timeline the daemon used (S11.3: the
same reboot rule, ``is_reboot``, the daemon's own session times where it marked them), and
the counts restart from zero at each reboot. ``SampleReads`` does it incrementally, as frames
arrive (the daemon): every frame gives the read ``reads_from_batch`` would give it, the first
one (the baseline) a read with zero motion, so a daemon's trajectory and the replay of its
capture have the same rows from the first frame on.
"""

from __future__ import annotations

from dataclasses import dataclass
from operator import itemgetter

import numpy as np

from ..pose.types import Reads
from . import stream as _stream
from .batch import SampleBatch
from .boots import BootRule, count
from .messages import (GST_FAULT, GST_OK, ST_DXOVF, ST_DYOVF, ST_FAULT, ST_OK, ST_QFRESH,
                       ST_REINIT, MarkKind, MsgType)

WRAP32 = 1 << 32
SEQ_MOD = 1 << 16
# 1.3's S11.3 guard (a clock that went back was a reboot only with an INFO or a seq below
# this); S6.2.4 (1.4) withdrew it: a decoded frame's clock that went back is a reboot.
YOUNG_SEQ = 1000


def is_reboot(last_t_us: int | None, t_us: int, seq: int, expect_restart: bool,
              restart: bool, last_seq: int | None = None, tick_us: float | None = None) -> bool:
    """S6.2.4 (1.4) for one pair of SAMPLEs, without the history a ``BootRule`` keeps (so
    without (b3), which needs the boot's frame step): ``restart`` (a boot INFO came since
    the last SAMPLE) or (b1) the clock went back, or (b2) with ``last_seq`` and ``tick_us``
    known, ``seq`` went back through its wrap with more SAMPLEs than ticks between them.
    ``expect_restart`` is 1.3's unsolicited INFO, subsumed by the clock test."""
    if restart:
        return True
    if last_t_us is None:
        return False
    rule = BootRule()
    rule.last_t, rule.last_seq = last_t_us, seq if last_seq is None else last_seq
    if tick_us:
        rule.tick_hz = round(1e6 / tick_us)
    return rule.test(seq, t_us) is not None


def clock_wrapped(last_t_us: int | None, t_us: int) -> bool:
    """S6.1.2: whether the 32-bit ``t_us`` wrapped between two SAMPLEs of one boot (it went
    back by more than half the range). Asked by the daemon and the capture readers alike."""
    return last_t_us is not None and t_us < last_t_us and last_t_us - t_us > WRAP32 // 2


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


def gyro_usable(status: np.ndarray) -> np.ndarray:
    """S6.1.9: whether each gyro block's interval summed a valid reading on every tick."""
    st = np.asarray(status)
    return ((st & GST_OK) != 0) & ((st & GST_FAULT) == 0)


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


def _carry_across(q: np.ndarray, fresh: np.ndarray, last: np.ndarray):
    """``carry_quality`` for frames that follow earlier ones, ``last`` (N,) each sensor's last
    fresh quality before them (-1: none yet): (carried q, the new ``last``)."""
    if np.logical_and.reduce(fresh, axis=None):
        return q, (q[-1].copy() if len(q) else last)    # every value fresh: nothing to carry
    seen = last >= 0
    out = carry_quality(np.vstack([last, q]), np.vstack([seen, fresh]))[1:]
    return out, np.where(seen | np.logical_or.reduce(fresh, axis=0), out[-1], -1)


def _reads(t_us, status, x_counts, y_counts, quality, gap, prev_counts=None,
           unobserved=None, gz_raw=None, gyro_ok=None) -> Reads:
    """The shared core: frames (arrays with F rows) -> F reads. ``prev_counts`` (N, 2): the
    cumulative counts of the frame before the first (None: the first row is a baseline with
    zero motion). ``quality`` is already carried."""
    x, y = np.asarray(x_counts, np.int64), np.asarray(y_counts, np.int64)
    if prev_counts is None:
        dx, dy = _deltas(x, x[:1]), _deltas(y, y[:1])
    else:
        prev = np.asarray(prev_counts, np.int64)
        dx, dy = _deltas(x, prev[:, 0]), _deltas(y, prev[:, 1])
    return Reads(t_us=np.asarray(t_us, np.int64), dx_counts=dx, dy_counts=dy,
                 ok=usable(status), overflow=overflowed(status),
                 quality=quality if (quality > 0).any() else None,
                 gap_bridged=np.asarray(gap, bool),
                 unobserved=None if unobserved is None else np.asarray(unobserved, bool),
                 gz_raw=gz_raw, gyro_ok=gyro_ok)


def _deltas(c: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """(F, N) int64 cumulative counts -> their deltas mod 2^32 (``wrap_i32``), row 0 from
    ``prev`` (N,): in place, a few ufunc calls (the daemon does this every step)."""
    d = np.empty_like(c)
    np.subtract(c[:1], prev, out=d[:1])
    np.subtract(c[1:], c[:-1], out=d[1:])
    d += 1 << 31
    d %= WRAP32
    d -= 1 << 31
    return d


@dataclass
class Placement:
    """Where each frame of a capture sits (S11.3); arrays have F rows."""

    session: np.ndarray      # (F,) int: capture session (0-based; a new one at each SESSION/APPEND mark)
    session_us: np.ndarray   # (F,) int64: session time, continuous across reboots
    reboot: np.ndarray       # (F,) bool: the frame starts a new device boot (counts from 0)
    lost: np.ndarray         # (F,) int64: frames lost just before it (S6.1.1)
    reboot_marked: int = 0   # reboots whose session time the daemon marked (the rest estimated)

    @property
    def n_sessions(self) -> int:
        return int(self.session[-1]) + 1 if self.session.size else 0


def _session_starts(batch: SampleBatch, seq: list[int], t: list[int]
                    ) -> tuple[set[int], dict[int, int]]:
    """Frame indices at which a new capture session starts (after the first), and the
    daemon's session time of each marked reboot by the index of the SAMPLE it names (S11.2:
    the last SAMPLE before the mark with the mark's ``seq`` and ``t_us``; the pair recurs
    across boots, after every MCU-only reset a fast resume's first SAMPLE is seq 0 at the
    same t_us, so a mark is matched by position too)."""
    starts, named, seen, session0 = set(), {}, False, 0
    where: dict[tuple[int, int], list[int]] | None = None
    for before, m in batch.marks:
        if m["kind"] in (MarkKind.SESSION, MarkKind.APPEND):
            if seen or before > 0:
                starts.add(before)
            seen, session0 = True, before
        elif m["kind"] == MarkKind.REBOOT:
            if where is None:
                where = {}
                for i, pair in enumerate(zip(seq, t)):
                    where.setdefault(pair, []).append(i)
            # S11.3: a SAMPLE of the mark's own session; a mark naming none is ignored
            idx = [i for i in where.get((m["seq"], m["t_us"]), ()) if session0 <= i < before]
            if idx:
                named[idx[-1]] = m["value_us"]
    starts.discard(0)
    return starts, named


def place_frames(batch: SampleBatch) -> Placement:
    """Put every SAMPLE of a capture on the session timeline, as the daemon did (S11.3).

    Per session: device time is unwrapped across the 32-bit wrap (S6.1.2) and restarts at a
    reboot (``is_reboot``); session time carries on across a reboot by the daemon's own
    figure (a REBOOT mark) or, in a capture without one, by an estimate (the new boot's clock
    plus one frame period). ``lost`` is the sequence gap before each frame, as a decoder
    counts it (duplicates and out-of-order frames lose nothing)."""
    f = len(batch)
    seq = np.asarray(batch.seq, np.int64).tolist()
    t = np.asarray(batch.t_us, np.int64).tolist()
    starts, marked = _session_starts(batch, seq, t)
    others = batch.others
    period = int(np.median(np.diff(t)) % WRAP32) if f > 1 else 0
    session = np.zeros(f, np.int64)
    session_us = np.zeros(f, np.int64)
    reboot = np.zeros(f, bool)
    lost = np.zeros(f, np.int64)
    k = n_marked = j = 0
    rule = BootRule()
    last_seq = None
    counted_t = 0           # S6.1.1: t_us of the last counted SAMPLE
    wraps = base = last_session = 0
    for i in range(f):
        if i in starts:    # a new daemon: new decoder, new timeline
            k += 1
            rule, last_seq = BootRule(), None
            wraps = base = 0
        while j < len(others) and others[j][0] <= i:     # S6.2.4 (a): boot INFOs
            _, typ, fields, version = others[j]
            j += 1
            if typ == MsgType.INFO:
                rule.info(fields, version)
            else:
                rule.other(typ, fields)
        last_t, step = rule.last_t, rule.period
        value = marked.get(i)
        # S6.2.4, and S11.3: a REBOOT mark makes its SAMPLE a boot (the live host's own clock
        # may have found it)
        rb = (rule.test(seq[i], t[i]) is not None or value is not None) and last_t is not None
        rule.advance(seq[i], t[i], rb)
        if rb:
            wraps = 0
        elif clock_wrapped(last_t, t[i]):
            wraps += 1
        dev_us = wraps * WRAP32 + t[i]
        if rb:
            if value is not None:
                n_marked += 1
                base = value - dev_us
            else:
                base = last_session + period + t[i] - dev_us
        if rb or last_seq is None:
            last_seq, counted_t = seq[i], t[i]
        else:
            n = count((seq[i] - last_seq) % SEQ_MOD, (t[i] - counted_t) % WRAP32, step)
            if n >= 0:
                lost[i] = n
                last_seq, counted_t = seq[i], t[i]
        session[i], reboot[i] = k, rb
        session_us[i] = last_session = dev_us + base
    return Placement(session, session_us, reboot, lost, n_marked)


def reads_from_batch(batch: SampleBatch, session: int | None = None) -> Reads:
    """A capture's SAMPLE frames -> one read per frame, on the session timeline
    (``place_frames``): counts differenced from zero at each reboot, a frame after lost ones
    flagged ``gap_bridged``. ``session``: which capture session (0-based); None for a capture
    of one session (a ValueError otherwise: the caller says which)."""
    place = place_frames(batch)
    if session is None:
        if place.n_sessions > 1:
            raise ValueError(f"the capture holds {place.n_sessions} sessions: choose one")
        session = 0
    sel = place.session == session
    st = np.asarray(batch.status)[sel]
    q = carry_quality(np.asarray(batch.quality)[sel], (st & ST_QFRESH) != 0)
    counts = np.stack([np.asarray(batch.x_counts, np.int64)[sel],
                       np.asarray(batch.y_counts, np.int64)[sel]], axis=2)
    prev = np.concatenate([counts[:1], counts[:-1]])
    prev[place.reboot[sel]] = 0          # the counts restart with the device (S6.2.1)
    d = wrap_i32(counts - prev)          # row 0: a baseline, zero motion
    gz = gyro_ok = None
    if batch.gyro_sums is not None:      # S6.1.9: the z sum restarts with the device too
        z = np.asarray(batch.gyro_sums, np.int64)[sel, 2]
        zprev = np.concatenate([z[:1], z[:-1]])
        zprev[place.reboot[sel]] = 0
        gz = wrap_i32(z - zprev)
        gyro_ok = gyro_usable(np.asarray(batch.gyro_status)[sel])
    return Reads(t_us=place.session_us[sel], dx_counts=d[..., 0], dy_counts=d[..., 1],
                 ok=usable(st), overflow=overflowed(st),
                 quality=q if np.any(q > 0) else None, gap_bridged=place.lost[sel] > 0,
                 unobserved=place.reboot[sel], gz_raw=gz, gyro_ok=gyro_ok)


# the fields of a SAMPLE's sensor block a read needs, in the order SampleReads keeps them
_BLOCK = itemgetter("status", "x_counts", "y_counts", "quality")


class SampleReads:
    """Incremental: ``add`` each SAMPLE as it arrives, ``take`` the reads of those added since
    the last ``take``. The first frame (and the first after ``rebase(counts_zero=False)``) is a
    baseline: its read has zero motion (as ``reads_from_batch``'s row 0)."""

    def __init__(self, n_sensors: int):
        self.n = n_sensors
        self._prev_counts: np.ndarray | None = None   # (N, 2) cumulative of the last frame
        self._prev_z: int | None = None   # the gyro's cumulative z sum in the last frame
        # (N,) each sensor's last fresh quality (-1: none yet, so values before its first
        # fresh one stay as read, as carry_quality over the whole capture leaves them)
        self._quality = np.full(n_sensors, -1, np.int64)
        # one flat row per frame: t_us, gap, unobserved, the gyro block's status (-1: no block)
        # and z sum, then status, x, y, quality per sensor
        # (one array conversion per batch instead of one per field)
        self._rows: list[list[int]] = []
        self._blocks: list[tuple] = []   # earlier rows and runs, as fields (``_rows_block``)

    def rebase(self, counts_zero: bool) -> None:
        """The device rebooted: its counts restart (from 0 when ``counts_zero``, so the first
        frame's counts are motion since the reboot; else the next frame is a baseline, a read
        of zero motion)."""
        if self._rows or self._blocks:
            raise RuntimeError("SampleReads.rebase with frames pending: take() them first")
        self._prev_counts = np.zeros((self.n, 2), np.int64) if counts_zero else None
        self._prev_z = 0 if counts_zero else None

    def add(self, t_us: int, sensors: list[dict], lost_before: int = 0,
            unobserved: bool = False, gyro: dict | None = None) -> None:
        """One SAMPLE: ``t_us`` unwrapped device time, ``sensors`` as decoded (S6.1),
        ``lost_before`` frames lost just before it; ``unobserved``: the device did not see all
        of the interval before it (the first SAMPLE of a new boot); ``gyro``: its gyro block
        as decoded (S6.1.9), None without one."""
        if len(sensors) != self.n:
            raise ValueError(f"a SAMPLE of {len(sensors)} sensors, expected {self.n}")
        row = [t_us, lost_before > 0, unobserved]
        row += (gyro["status"], gyro["z_sum"]) if gyro is not None else (-1, 0)
        for block in map(_BLOCK, sensors):
            row += block
        self._rows.append(row)

    def add_run(self, t_us: np.ndarray, status: np.ndarray, x_counts: np.ndarray,
                y_counts: np.ndarray, quality: np.ndarray) -> None:
        """K SAMPLEs at once (a ``SampleRun``'s arrays, (K,) and (K, N)), none after lost
        frames nor unobserved: as K calls of ``add``."""
        if status.shape[1] != self.n:
            raise ValueError(f"a SAMPLE of {status.shape[1]} sensors, expected {self.n}")
        if self._rows:
            self._blocks.append(self._rows_block(self._rows))
            self._rows = []
        k = len(t_us)
        self._blocks.append((t_us, np.zeros(k, bool), np.zeros(k, bool), status, x_counts,
                             y_counts, quality, np.full(k, -1, np.int64), np.zeros(k, np.int64)))

    def _rows_block(self, rows: list[list[int]]) -> tuple:
        """``add``'s rows as the fields of a block: t, gap, unobserved (F,), status, x, y,
        quality (F, N), then the gyro's status and z sum (F,)."""
        a = np.array(rows, np.int64).reshape(len(rows), 5 + 4 * self.n)
        return (a[:, 0], a[:, 1] != 0, a[:, 2] != 0, a[:, 5::4], a[:, 6::4], a[:, 7::4],
                a[:, 8::4], a[:, 3], a[:, 4])

    def take(self) -> Reads:
        """The reads of the frames added since the last call, in order (possibly none)."""
        return self.take_frames()[0]

    def take_frames(self) -> tuple[Reads, np.ndarray, np.ndarray]:
        """``take``, plus the raw status bits and quality (F, N) of the frames behind the
        reads (for the health monitor, which reads the flags the estimator does not)."""
        rows, self._rows = self._rows, []
        blocks, self._blocks = self._blocks, []
        if rows or not blocks:
            blocks.append(self._rows_block(rows))
        t, gap, unobserved, st, x, y, raw_q, gst, gz_sum = (
            blocks[0] if len(blocks) == 1 else [np.concatenate(f) for f in zip(*blocks)])
        F = t.shape[0]
        wire = _stream._wire
        if wire is not None:    # _carry_across in C; self._quality updated in place
            q = np.array(raw_q, np.int64)
            wire.carry_quality(F, self.n, q, np.ascontiguousarray(st, np.int64), ST_QFRESH,
                               self._quality)
        else:
            q, self._quality = _carry_across(raw_q, (st & ST_QFRESH) != 0, self._quality)
        prev = self._prev_counts
        if prev is None and F:
            prev = np.array([x[0], y[0]]).T     # the baseline: a read of zero motion
        if F:
            self._prev_counts = np.array([x[-1], y[-1]]).T
        if prev is None:   # nothing added
            prev = np.zeros((self.n, 2), np.int64)
        gz = gyro_ok = None
        if F and (gst >= 0).any():   # S6.1.9: differenced like the counts
            z = np.asarray(gz_sum, np.int64)
            z0 = self._prev_z if self._prev_z is not None else int(z[0])
            gz = wrap_i32(np.diff(z, prepend=z0))
            gyro_ok = gyro_usable(np.where(gst < 0, 0, gst))
        if F:
            self._prev_z = int(gz_sum[-1])
        return (_reads(t, st, x, y, q, gap, prev, unobserved, gz, gyro_ok), st, raw_q)


__all__ = ["Placement", "SampleReads", "YOUNG_SEQ", "carry_quality", "gyro_usable", "is_reboot", "place_frames", "overflowed", "reads_from_batch", "unwrap_counts",
           "usable", "wrap_i32"]
