"""S6.2.4 (1.4): where a device boot begins, from decoded frames alone: the one rule.

One ``BootRule`` per stream follows its decoded frames; the stream decoder (``restart`` on a
SAMPLE), the capture reader (``place_frames``) and the daemon's ``SessionTimeline`` each keep
one and feed it the same frames, so they mark the same boots:

- (a) a boot INFO: a 1.4 INFO with ``info_kind`` 0 begins a boot at the next decoded SAMPLE;
  an INFO of minor 0..3 that is not the next decoded frame after a decoded ACK of GET_INFO
  (1.1's boot INFO) begins one when that SAMPLE has ``seq`` 0 and does not follow the last
  decoded SAMPLE by one;
- (b1) the clock went back: ``d = (t(b) - t(a)) mod 2^32 >= 2^31``;
- (b2) ``seq`` went through its wrap with more SAMPLEs than ticks: ``seq(b) < seq(a)`` and
  ``d`` shorter than ``s`` ticks less 1 µs each (``(d + s) * tick_hz < s * 10^6``: a tick's
  step may be rounded down by under 1 µs when ``tick_hz`` does not divide 10^6), with
  ``tick_hz`` of the latest decoded INFO (none when it says 0);
- (b3) the raw clock went down (``t(b) < t(a)``, ``d < 2^31``: it reads as a 32-bit wrap)
  and the wrap does not fit ``seq``: with ``P`` the boot's frame step (set by the latest
  three decoded SAMPLEs in a row, ``seq`` one apart, with one step; kept across pairs of another
  ``s`` or step until the next such three), ``m = (d + P // 2) // P``
  frame periods, ``e = (m - s) mod 2^16``, a boot unless ``e <= 16`` or ``e == 2^16 - 1``.

``test`` asks, ``advance`` commits (the daemon adds its host-clock test between the two).

``count`` is S6.1.1's count within a boot (the stream decoder's and the capture reader's), with
1.4's outage the clock measures: ``P`` known and ``m >= 2^15`` frame periods since the last
counted SAMPLE, the SAMPLE is counted whatever ``k`` with the number of SAMPLEs congruent to
``k`` nearest ``m``.
"""

from __future__ import annotations

import numpy as np

from .messages import MsgType

WRAP32 = 1 << 32
HALF32 = 1 << 31
SEQ_MOD = 1 << 16
WRAP_LATE = 16          # (b3): frame periods a wrap's step may be long by (overrun ticks)
MINOR_INFO_KIND = 4     # S6.2.1: info_kind is on the wire from 1.4
DUPLICATE, OUT_OF_ORDER = -1, -2     # S6.1.1's classes of a SAMPLE that is not counted


def is_device_frame(mtype: int) -> bool:
    """S6.2.4: a device's frame (SAMPLE .. NAK), one of those "the next decoded frame after an
    ACK of GET_INFO" counts; a MARK, a command or an unknown type is not."""
    return MsgType.SAMPLE <= mtype <= MsgType.NAK


def count(k: int, d: int, period: int | None) -> int:
    """S6.1.1 (1.4) within a boot: ``k`` = (seq(b) - seq(c)) mod 2^16 and ``d`` = (t(b) -
    t(c)) mod 2^32 after the last counted SAMPLE c, ``period`` the boot's P before b (or
    None). The SAMPLE's ``lost_before`` (>= 0, it is counted and becomes c), or DUPLICATE /
    OUT_OF_ORDER (not counted)."""
    if period and d < HALF32:
        m = (d + period // 2) // period
        if m >= SEQ_MOD // 2:       # an outage the clock measures: n = k mod 2^16 nearest m
            return k + SEQ_MOD * ((m - k + SEQ_MOD // 2) // SEQ_MOD) - 1
    if k == 0:
        return DUPLICATE
    return k - 1 if k < SEQ_MOD // 2 else OUT_OF_ORDER


class BootRule:
    """S6.2.4 over one stream of decoded frames (see the module's docstring)."""

    __slots__ = ("last_t", "last_seq", "tick_hz", "period", "_step", "_info", "_after_get_info",
                 "_rate_changed", "_early")

    def __init__(self) -> None:
        self.last_t: int | None = None       # the latest decoded SAMPLE's raw t_us and seq
        self.last_seq: int | None = None
        self.tick_hz: int | None = None      # of the latest decoded INFO
        self.period: int | None = None       # P (µs), None until three SAMPLEs in a row agree
        self._step: int | None = None        # the latest one-seq step (µs)
        self._info: str | None = None        # "boot" (1.4) / "old" (1.1's rule) since a SAMPLE
        self._after_get_info = False         # the last decoded frame was an ACK of GET_INFO
        self._rate_changed = False   # (b3): an ACK of SET_FRAME_RATE since a (not asked)
        self._early = 0     # (b3): frame periods the step may be early by beyond one (SET_CPIs)

    # ---- frames other than SAMPLE -------------------------------------------------------
    def info(self, fields: dict, version: int) -> None:
        """A decoded INFO (S6.2.1)."""
        self.tick_hz = fields.get("tick_hz") or None
        if version & 0x0F >= MINOR_INFO_KIND:
            if fields.get("info_kind") == 0:
                self._info = "boot"
        elif not self._after_get_info and self._info is None:
            self._info = "old"
        self._after_get_info = False

    def other(self, mtype: int, fields: dict | None = None) -> None:
        """Any other decoded frame (not SAMPLE or INFO), by its type byte and fields. S6.2.4:
        only a device's frames are frames of "the next decoded frame after an ACK of
        GET_INFO" (SAMPLE, INFO, HEALTH, ACK, NAK: 0x01..0x05); a MARK (a capture's host
        record), a host->device command decoded off a loop-back link, and any other type are
        skipped, as a live host never sees its own MARKs. (b3): an ACK of SET_FRAME_RATE sets
        P to the new rate's period at once, and the pair across it (which fits no one P when
        SAMPLEs are lost on either side) is not asked; an ACK of SET_CPI lets the next step be
        one more period early and breaks the row (its closing SAMPLE's early pair and the next
        SET_CPI's are no triple)."""
        if not is_device_frame(mtype):
            return
        cmd = fields.get("cmd") if mtype == MsgType.ACK and fields else None
        self._after_get_info = cmd == MsgType.GET_INFO
        if cmd == MsgType.SET_FRAME_RATE and fields.get("value"):
            if self.period:
                self.period = 1_000_000 // fields["value"] or None
            self._step = None
            self._rate_changed = True
        elif cmd == MsgType.SET_CPI:
            self._early += 1
            self._step = None   # breaks the row: two early closing pairs set no P (S6.2.4)

    @property
    def pending(self) -> bool:
        """A boot INFO came since the last SAMPLE (the next SAMPLE must be asked alone)."""
        return self._info is not None

    # ---- SAMPLEs ------------------------------------------------------------------------
    def test(self, seq: int, t_us: int) -> str | None:
        """Whether the SAMPLE (raw ``seq``, ``t_us``) begins a boot: the rule that says so
        ("info", "clock", "seq", "wrap") or None. Changes nothing."""
        last_t, last_seq = self.last_t, self.last_seq
        if self._info == "boot" and last_t is not None:
            return "info"
        if last_t is None:
            return None
        if self._info == "old" and seq == 0 and (seq - last_seq) % SEQ_MOD != 1:
            return "info"
        d = (t_us - last_t) % WRAP32
        if d >= HALF32:
            return "clock"
        s = (seq - last_seq) % SEQ_MOD
        if self.tick_hz and seq < last_seq and (d + s) * self.tick_hz < s * 1_000_000:
            return "seq"
        p = self.period
        if p and t_us < last_t and not self._rate_changed:
            e = ((d + p // 2) // p - s) % SEQ_MOD
            if not (e <= WRAP_LATE or e >= SEQ_MOD - 1 - self._early):
                return "wrap"
        return None

    def advance(self, seq: int, t_us: int, boot: bool) -> None:
        """Commit the SAMPLE; ``boot``: it begins a boot (P is the old boot's no longer)."""
        if boot or self.last_seq is None:
            self.period = self._step = None
        elif (seq - self.last_seq) % SEQ_MOD == 1:
            step = (t_us - self.last_t) % WRAP32
            if step == self._step:
                self.period = step
            self._step = step
        else:
            self._step = None
        self.last_t, self.last_seq = t_us, seq
        self._info = None
        self._after_get_info = False
        self._rate_changed, self._early = False, 0

    def sample(self, seq: int, t_us: int) -> str | None:
        """``test`` then ``advance``."""
        why = self.test(seq, t_us)
        self.advance(seq, t_us, why is not None)
        return why

    # ---- runs of SAMPLEs (the fast paths) -----------------------------------------------
    def plain_prefix(self, seq: np.ndarray, t_us: np.ndarray) -> int:
        """How many of these SAMPLEs, each one ``seq`` after the one before (and the first
        one after ``last_seq``), can begin no boot: the raw clock strictly up by less than
        2^31 and by at least a tick less 1 µs each (then no test fires: (b2) with s = 1),
        and by less than 2^15 µs (no outage ``count`` measures by the clock, whatever P).
        Needs a predecessor and no boot INFO pending (else 0)."""
        if self.last_t is None or self._info is not None or not len(t_us):
            return 0
        t = np.asarray(t_us, np.int64)
        d = np.diff(t, prepend=self.last_t)
        bad = (d <= 0) | (d >= SEQ_MOD // 2)
        if self.tick_hz:
            bad |= (d + 1) * self.tick_hz < 1_000_000
        return int(np.argmax(bad)) if bad.any() else len(t)

    def advance_run(self, seq: np.ndarray, t_us: np.ndarray) -> None:
        """``advance`` for a plain run (``plain_prefix`` said all of it), in one go."""
        if not len(t_us):
            return
        t = np.asarray(t_us, np.int64)
        steps = np.diff(t, prepend=self.last_t)          # all one seq apart, all > 0
        prev = np.empty_like(steps)
        prev[0] = -1 if self._step is None else self._step
        prev[1:] = steps[:-1]
        same = np.flatnonzero(steps == prev)
        if same.size:
            self.period = int(steps[same[-1]])
        self._step = int(steps[-1])
        self.last_t, self.last_seq = int(t[-1]), int(seq[-1])
        self._after_get_info = False
        self._rate_changed, self._early = False, 0


__all__ = ["BootRule", "DUPLICATE", "OUT_OF_ORDER", "WRAP_LATE", "count", "is_device_frame"]
