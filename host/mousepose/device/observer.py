"""A timed record of a device's stream, for checks that must hold over a real link.

A real link delays commands (a USB bridge, a radio), delivers the device's output in bursts
(a bridge's latency timer) and may be joined mid-frame (a device that does not reset on open).
So the ``Observer`` never matches an answer by its position in the stream and never counts a
window in "frames received":

- every received event is logged in stream order with the host time it arrived and the
  device time (``t_us``, unwrapped) last seen with it;
- an answer is the ACK/NAK carrying the command's ``tag``; for the tag-0 NAKs of untrusted
  frames, a *fence* (a PING with a fresh token, sent right after the probe) bounds the answer:
  whatever the device says between the probe and the fence's ACK is the probe's answer;
- an answer is awaited for ``ANSWER_TIMEOUT_US`` of **device** time after the command reached
  the device (the device clock advances only when its SAMPLEs arrive, so a slow link or a
  simulator behind real time does not make answers late), with a generous host-clock fallback
  for a device whose clock cannot be seen; an answer later than its bound (500 ms, a frame
  period and the link's round trip, by the SAMPLEs before it and by this host's clock) is
  still taken, and noted late for S8.1.answer_time; before each command the observer reads
  what already waits, so the bound runs from the device's now, not from a backlog;
- windows start after a fence's ACK (what was queued before it is old) and are measured in
  ``t_us``;
- the bytes before the first delimiter, when the stream did not begin at one, are a partial
  frame of a stream joined mid-way, reported as such and never as line damage.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field

from .link import DeviceError, DeviceLink
from ..protocol import VERSION, Event, MsgType, Status
from ..protocol.samples import clock_wrapped

ANSWER_TIMEOUT_US = 500_000   # spec S8.1: a device answers within 500 ms of device time
HOST_FALLBACK_S = 20.0        # when no device time arrives at all (host clock)
LINK_CAP_MS = 100.0           # the most a measured PING round trip widens the bound by
LATE_GRACE_US = 1_000_000     # an answer later than its bound is still waited for this long
                              # (device time): it is logged late (S8.1.answer_time), not lost
CLOCK_TOLERANCE = 0.01        # S7.4: the device clock keeps the host's within 1 %
CATCH_UP_S = 0.5              # before a command, read what waits for at most this long
READER_STALL_S = 0.1          # a gap in this host's own reading this long is its stall
WRAP32 = 1 << 32


class NoAnswer(DeviceError):
    """A command got no answer within its timeout."""


@dataclass
class Logged:
    event: Event
    host_s: float          # time.monotonic() when it was read off the port
    dev_us: int | None     # unwrapped device time of the newest SAMPLE so far
    behind: bool = False   # the read that got it left more waiting: its host_s is late
    # the last read before the one that got it which left nothing waiting: its last byte
    # came after this host time (None: no such read yet)
    quiet_s: float | None = None


@dataclass
class LinkFigures:
    """What the suite measured about the link before timing anything."""

    rtt_ms: list[float] = field(default_factory=list)   # PING round trips, host clock
    drained_events: int = 0       # events logged before the first fence's ACK
    lead_bytes: int = 0           # bytes before the first delimiter
    partial_first_frame: bool = False
    declared_latency_ms: float = 0.0
    resent: list[str] = field(default_factory=list)   # commands unanswered, sent again
    # answers that came later than their bound: (what, device us after the last SAMPLE
    # received before sending, bound us); PING answers with another token: (token, value)
    late: list[tuple[str, int, int]] = field(default_factory=list)
    # the least host-clock round trip of any command answered (PINGs' included), ms: a link
    # slower than LINK_CAP_MS allows shows in it (review 71's M4)
    least_rtt_ms: float | None = None
    most_rtt_ms: float = 0.0      # the longest round trip of any answered command
    # (from, to) host times this host's reader did not read (S7.4.clock: its own stalls)
    reader_stalls: list[tuple[float, float]] = field(default_factory=list)
    bad_tokens: list[tuple[int, int]] = field(default_factory=list)
    # every answer awaited on device time and not late by it: (what, log index at sending,
    # the answer's log index, the device-time base at sending, host time at sending, its
    # bound us), for S8.1.answer_time across a seq gap
    answers: list[tuple[str, int, int, int, float, int]] = field(default_factory=list)

    def summary(self) -> str:
        parts = []
        if self.rtt_ms:
            r = sorted(self.rtt_ms)
            parts.append(f"PING round trip min/median/max {r[0]:.1f}/{statistics.median(r):.1f}/"
                         f"{r[-1]:.1f} ms over {len(r)} (host clock)")
        if self.declared_latency_ms:
            parts.append(f"declared latency {self.declared_latency_ms:g} ms")
        parts.append(f"answers awaited {ANSWER_TIMEOUT_US // 1000} ms of device time + "
                     f"{self.allowance_ms:.0f} ms for the link")
        parts.append(f"{self.drained_events} events queued before the first PING's ACK")
        if self.resent:
            parts.append(f"{len(self.resent)} commands unanswered and sent again (lost on the "
                         f"link, or by the device): {self.resent[0]}")
        if self.partial_first_frame:
            parts.append(f"joined mid-stream: the first {self.lead_bytes} bytes were the tail "
                         "of a frame (dropped, not a CRC error)")
        elif self.lead_bytes == 0:
            parts.append("stream began at a delimiter")
        return "; ".join(parts)

    def note_rtt(self, ms: float) -> None:
        self.least_rtt_ms = ms if self.least_rtt_ms is None else min(self.least_rtt_ms, ms)
        self.most_rtt_ms = max(self.most_rtt_ms, ms)

    def slow_link_ms(self) -> float:
        """How much of the link's round trip the allowance leaves out (S10.1, 1.4): twice the
        least round trip of any answered command less the allowance, when no latency is
        declared (0: none left out). A link that slow and a device that answers every command
        that late look the same on the wire."""
        if self.declared_latency_ms or self.least_rtt_ms is None:
            return 0.0
        return max(0.0, 2 * self.least_rtt_ms - self.allowance_ms)

    @property
    def allowance_ms(self) -> float:
        """Beyond the answer timeout: the link's round trip (twice the worst measured, at most
        ``LINK_CAP_MS``, or twice the declared one-way latency, whichever is more; 200 ms
        before any is measured). A PING round trip holds the device's own answer time too: a
        device that answers 700 ms late must not widen its own bound so (device 9's M1), so a
        link slower than the cap is declared (``--link-latency-ms``)."""
        measured = min(2 * max(self.rtt_ms, default=100.0), LINK_CAP_MS)
        return max(measured, 2 * self.declared_latency_ms)

    def to_json(self) -> dict:
        return {"answer_timeout_ms": ANSWER_TIMEOUT_US // 1000,
                "link_allowance_ms": round(self.allowance_ms, 1),
                "rtt_ms": [round(x, 2) for x in self.rtt_ms],
                "declared_latency_ms": self.declared_latency_ms,
                "drained_events": self.drained_events, "resent": self.resent,
                "late": [list(x) for x in self.late], "lead_bytes": self.lead_bytes,
                "least_rtt_ms": None if self.least_rtt_ms is None else round(self.least_rtt_ms, 2),
                "partial_first_frame": self.partial_first_frame}


def is_damage(e: Event) -> bool:
    """A frame that did not decode OK, but for a newer minor's new message type (S5.2: a
    frame of the same major and a minor above this receiver's, CRC valid, whose type this
    receiver does not know, is UNKNOWN_TYPE and no damage, S10.1)."""
    if e.ok:
        return False
    v = e.version or 0
    return not (e.status is Status.UNKNOWN_TYPE and v >> 4 == VERSION >> 4
                and v & 0x0F > VERSION & 0x0F)


class Observer:
    """The link as the checks see it: a log, tags, fences, device-time windows."""

    def __init__(self, link: DeviceLink, latency_ms: float = 0.0):
        self.link = link
        # the port was open by then (S6.2.1.boot_info): open_port's stamp, through wrappers
        port, self.opened_s = getattr(link, "port", None), time.monotonic()
        for _ in range(4):
            if isinstance(getattr(port, "mp_opened_s", None), float):
                self.opened_s = port.mp_opened_s
                break
            port = getattr(port, "inner", None)
        self.log: list[Logged] = []
        self.figures = LinkFigures(declared_latency_ms=latency_ms)
        # S8.1 (1.4): a SET_CPI's answer may take (7 + resync_skip_ticks) tick periods when that
        # is longer than 500 ms (a tick_hz below 14); set from the device's INFO
        self.cpi_answer_us = 0
        self.wrong_answer_info: list[str] = []   # S6.2.1: GET_INFO answers of another kind/tag
        # every tag this host sent: (log index at sending, tag, command type; None for a
        # hand-built frame), so that an answer no command asked for is told apart
        self.sent: list[tuple[int, int, int | None]] = []
        self.written: list[int] = []    # log index at every hand-built write
        self._dev_us: int | None = None
        self._pump_end: float | None = None     # when the last read returned (host clock)
        self._quiet_s: float | None = None      # when a read last left nothing waiting
        # the least (host clock - device clock) a SAMPLE arrived with: its queue was empty
        self._least_offset_s: float | None = None
        self._last_raw: int | None = None
        self._first_delim: int | None = None   # stream offset of the first 0x00
        self._bytes_seen = 0
        self._token = 0x5EED0000
        inner = link.on_bytes

        def on_bytes(data: bytes) -> None:
            if self._first_delim is None:
                at = data.find(0)
                if at >= 0:
                    self._first_delim = self._bytes_seen + at
                    self.figures.lead_bytes = self._first_delim
            self._bytes_seen += len(data)
            if inner is not None:
                inner(data)
        link.on_bytes = on_bytes

    # -- receiving ------------------------------------------------------------------------

    def pump(self) -> None:
        """Log what the port has now (waits at most the port's read timeout)."""
        start = time.monotonic()
        events = self.link.poll()
        now = time.monotonic()   # when they were read (the poll may have waited first)
        # S7.4.clock (1.4, review 123's H2): when this host's own reader stalled, not the
        # stream: a gap between two reads, or a read that took beyond its timeout
        timeout = getattr(getattr(self.link, "port", None), "timeout", None) or 0.05
        end = getattr(self, "_pump_end", None)
        late = max(start - end if end is not None else 0.0, now - start - timeout)
        if late > READER_STALL_S:
            self.figures.reader_stalls.append((now - late, now))
        self._pump_end = now
        waiting = self.link.waiting()
        behind = bool(events) and waiting
        quiet = getattr(self, "_quiet_s", None)
        if not waiting:
            self._quiet_s = now
        for e in events:
            if e.ok and e.type is MsgType.SAMPLE:
                self._advance(e.fields["t_us"])
            elif not e.ok and self._first_delim and e.offset + e.length <= self._first_delim:
                self.figures.partial_first_frame = True
                continue   # the tail of a frame sent before we listened
            self.log.append(Logged(e, now, self._dev_us, behind, quiet))
            if e.ok and e.type is MsgType.SAMPLE and self._dev_us is not None:
                off = now - self._dev_us / 1e6
                if self._least_offset_s is None or off < self._least_offset_s:
                    self._least_offset_s = off

    def queued_us(self, i: int) -> int:
        """How long the decoded SAMPLE before log index ``i`` waited between its production
        and this host (the device's transmit queue, a bridge, this host's reads), beyond the
        least wait any SAMPLE had: what an answer queued behind the same bytes waited too (S8.1,
        1.4: the time bytes queued ahead of an answer take on the line is the link's, not the
        device's; review 61's M3). A device clock slower than this host's makes it grow
        with the run (1 % at most, S7.4), which only widens the bound."""
        if self._least_offset_s is None:
            return 0
        for k in range(i - 1, max(-1, i - 50), -1):
            x = self.log[k]
            if x.event.ok and x.event.type is MsgType.SAMPLE and x.dev_us is not None:
                return max(0, int((x.host_s - x.dev_us / 1e6 - self._least_offset_s) * 1e6))
        return 0

    def _advance(self, t_us: int) -> None:
        """Unwrapped device time: across the 2^32 wrap it goes on; across a reboot (the
        clock went back, not by a wrap) it goes on by the new boot's t_us."""
        if self._dev_us is None:
            self._dev_us = t_us
        elif clock_wrapped(self._last_raw, t_us):
            self._dev_us += (t_us - self._last_raw) % WRAP32
        elif t_us >= self._last_raw:
            self._dev_us += t_us - self._last_raw
        else:
            self._dev_us += t_us
        self._last_raw = t_us

    @property
    def dev_us(self) -> int | None:
        return self._dev_us

    def mark(self) -> int:
        return len(self.log)

    def events(self, start: int = 0, end: int | None = None) -> list[Event]:
        return [x.event for x in self.log[start:end]]

    def ok(self, mtype: MsgType, start: int = 0, end: int | None = None) -> list[Event]:
        """Decoded frames of ``mtype``; SAMPLEs of the stream's ``n`` only (S6.1.5, 1.4: one
        of another ``n`` is as if it were not there, and only the S6.1.5 check reads it)."""
        return [e for e in self.events(start, end) if e.ok and e.type is mtype and not e.other_n]

    def damaged(self, start: int = 0, end: int | None = None) -> list[Event]:
        """Frames from the device that did not decode (line damage or a broken device)."""
        return [e for e in self.events(start, end) if is_damage(e)]

    def wait_device_time(self, us: int, start: int | None = None) -> int:
        """Log until the device clock has advanced ``us`` past its value at ``start``
        (default: now); returns the log index where that happened."""
        start = self.mark() if start is None else start
        base = self._base(start)
        host_end = time.monotonic() + HOST_FALLBACK_S + us / 1e6
        while time.monotonic() < host_end:
            if base is None:
                base = self._base(start)
            elif self._dev_us is not None and self._dev_us - base >= us:
                return self.mark()
            self.pump()
        raise NoAnswer(f"the device clock did not advance {us / 1e6:g} s within "
                       f"{HOST_FALLBACK_S + us / 1e6:g} s of host time (no SAMPLEs?)")

    def find(self, start: int, match, what: str, slow: bool = False,
             answer: bool = False) -> tuple[Event, int]:
        """The first OK event from log index ``start`` on that ``match``es, and its index;
        waited for as long as an answer (device time after ``start``; ``slow``: SET_CPI's).
        ``answer``: a command's answer, sent at ``start``: one later than its bound is noted
        in ``figures.late`` (judged only when device time was known at sending)."""
        allowance = self.answer_deadline_us(slow)
        bound_us = allowance - int(self.figures.allowance_ms * 1000)
        base = self._base(start)
        answer = answer and base is not None
        sent_s = time.monotonic()
        host_end = time.monotonic() + HOST_FALLBACK_S
        scanned = start
        while True:
            for i in range(scanned, len(self.log)):
                e = self.log[i].event
                if e.ok and match(e):
                    # S8.1 (1.4): judged by the SAMPLEs before it in the stream (device time),
                    # however late this host read them
                    took = None if base is None or self.log[i].dev_us is None \
                        else self.log[i].dev_us - base
                    # S8.1 (1.4): + one frame period (the SAMPLE the bound runs from may be
                    # one after the last this host had when sending)
                    bound = self.answer_bound_us(start, slow)
                    # and the wait of the bytes queued ahead of it (the link's, S8.1)
                    bound += self.queued_us(i) if answer else 0
                    # and by this host's clock: the device cannot have taken longer than the
                    # round trip (S7.4: its clock within 1 %), so a device-time span that
                    # is long only because the SAMPLE it runs from waited unread (a reader's
                    # backlog, a bridge's buffer) is not the device's
                    host_us = (self.log[i].host_s - sent_s) * 1e6 * (1 + CLOCK_TOLERANCE)
                    if answer:
                        self.figures.note_rtt((self.log[i].host_s - sent_s) * 1000)
                    if answer and took is not None and min(took, host_us) > bound:
                        self.figures.late.append((what, took, bound))
                    elif answer and took is not None:
                        self.figures.answers.append((what, start, i, base, sent_s, bound))
                    return e, i
            scanned = len(self.log)
            if base is None:
                base = self._base(start)
            late_dev = base is not None and self._dev_us is not None \
                and self._dev_us - base > allowance + LATE_GRACE_US
            if late_dev or time.monotonic() > host_end:
                stray = self.stray_naks(start)
                raise NoAnswer(
                    (f"no {what} within {bound_us // 1000} ms of device time "
                     f"(+{(allowance - bound_us) // 1000} ms link allowance)"
                     if late_dev else f"no {what} within {HOST_FALLBACK_S:g} s of host time, "
                     "and no device time to go by")
                    + (f"; {len(stray)} NAKs of untrusted frames meanwhile" if stray else ""))
            self.pump()

    def answer_bound_us(self, start: int, slow: bool = False) -> int:
        """S8.1's bound on an answer to a command sent at log index ``start``, in device time
        after the last SAMPLE this host had then: the deadline and one frame period (the
        SAMPLE the bound runs from may be one after that one)."""
        return self.answer_deadline_us(slow) + self._period_before(start)

    def _period_before(self, start: int) -> int:
        """The t_us step of the last two SAMPLEs logged before ``start`` (0: fewer seen)."""
        last = None
        for x in reversed(self.log[max(0, start - 400):start]):
            e = x.event
            if e.ok and e.type is MsgType.SAMPLE:
                if last is not None:
                    return min((last - e.fields["t_us"]) % WRAP32, 1_000_000)   # a reboot
                last = e.fields["t_us"]
        return 0

    def stray_naks(self, start: int, end: int | None = None) -> list[Event]:
        """NAKs of frames the device could not trust (tag 0) logged from ``start`` on."""
        return [e for e in self.ok(MsgType.NAK, start, end) if e.fields["tag"] == 0]

    def _base(self, start: int) -> int | None:
        if start < len(self.log) and self.log[start].dev_us is not None:
            return self.log[start].dev_us
        if start and start <= len(self.log) and self.log[start - 1].dev_us is not None:
            return self.log[start - 1].dev_us
        return self._dev_us

    # -- commands -------------------------------------------------------------------------

    def next_tag(self) -> int:
        """A tag for a hand-built frame, from the link's counter."""
        tag = self.link.next_tag()
        self._note_sent(tag, None)
        return tag

    def _note_sent(self, tag: int, cmd: int | None, at: int | None = None) -> None:
        """Record a tag this host sent (``sent``; an observer built without ``__init__``, a
        test's synthetic log, keeps none)."""
        if hasattr(self, "sent"):
            self.sent.append((self.mark() if at is None else at, tag, cmd))

    def write(self, wire: bytes) -> None:
        if hasattr(self, "written"):     # hand-built bytes (garbage, a frame by hand)
            self.written.append(self.mark())
        self.link.port.write(wire)
        self.link.port.flush()

    def answer_deadline_us(self, slow: bool = False) -> int:
        """Device time an answer may take, counted from the last t_us seen when sending
        (``slow``: a SET_CPI's, S8.1: at a slow tick its writes take longer than 500 ms)."""
        bound = max(ANSWER_TIMEOUT_US, self.cpi_answer_us) if slow else ANSWER_TIMEOUT_US
        return bound + int(self.figures.allowance_ms * 1000)

    def wait_answer(self, tag: int, start: int, what: str,
                    slow: bool = False) -> tuple[Event, int]:
        """The ACK/NAK with ``tag`` logged from ``start`` on, and its index."""
        return self.find(start, lambda e: e.type in (MsgType.ACK, MsgType.NAK)
                         and e.fields["tag"] == tag, f"answer to {what} (tag {tag})", slow,
                         answer=True)

    def command(self, mtype: MsgType, **args) -> tuple[Event, int]:
        """Send a command; its answer (matched by tag) and the answer's log index.

        A command that gets no answer is sent once more (every command is idempotent): the
        link may have lost it on its way, which the host cannot see. The resends are in the
        report; a device that ignores a command fails on the second silence."""
        for attempt in (1, 2):
            self.catch_up()
            start = self.mark()
            tag = self.link.send(mtype, **args)
            self._note_sent(tag, int(mtype), start)
            try:
                return self.wait_answer(tag, start, mtype.name, mtype is MsgType.SET_CPI)
            except NoAnswer as exc:
                if attempt == 2:
                    raise
                self.figures.resent.append(f"{mtype.name} (tag {tag}) at device time "
                                           f"{self._dev_us} us: {exc}")
        raise AssertionError("unreachable")

    def fence(self) -> int:
        """PING with a fresh token; returns the log index of its ACK. Everything the device
        sent before that ACK was queued before the PING reached it."""
        self._token = (self._token + 1) % WRAP32
        token = self._token
        ans, i = self.command(MsgType.PING, token=token)
        if ans.type is not MsgType.ACK:
            raise DeviceError(f"fence PING answered {ans.type.name} {ans.fields}")
        if ans.fields["value"] != token:   # still its answer (its tag): S8.1.ping judges it
            self.figures.bad_tokens.append((token, ans.fields["value"]))
        return i

    def catch_up(self) -> None:
        """Read what the port already has (for at most ``CATCH_UP_S``), so that the device
        time a command's answer is judged from (the last SAMPLE received before sending) is
        the device's now, not a backlog this host has not read yet."""
        end = time.monotonic() + CATCH_UP_S
        while self.link.waiting() and time.monotonic() < end:
            self.pump()

    def probe(self, wire: bytes) -> tuple[list[Event], int, int]:
        """Send hand-built bytes, then a fence: (answers in between, probe index, fence
        index). The device answers in the order it receives, so those answers are the
        probe's."""
        start = self.mark()
        self.write(wire)
        end = self.fence()
        answers = [e for e in self.events(start, end) if e.ok and e.type in
                   (MsgType.ACK, MsgType.NAK)]
        return answers, start, end

    def measure_latency(self, pings: int = 5) -> None:
        """PING round trips; the first one drains what was queued before it."""
        for k in range(pings):
            t0 = time.monotonic()
            i = self.fence()
            if k == 0:
                self.figures.drained_events = i
            self.figures.rtt_ms.append((self.log[i].host_s - t0) * 1000)
            self.figures.note_rtt(self.figures.rtt_ms[-1])
