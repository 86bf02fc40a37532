"""Protocol conformance: check a live device against protocol/spec.md, clause by clause.

Each check has its own id (``S3.3.bad_crc``: the clause it proves, then a name) and reports
pass / fail / not applicable / inconclusive with evidence, e.g. ``S6.1.1.seq SAMPLE seq
increments by 1 mod 2^16: saw 17 -> 19 on a clean line``. The checks drive the device only
through the protocol (any implementation, any port URL), restore the settings they change,
and hold over a real link (``observer``): answers matched by tag, windows in device time or
after an ACK, a stream joined mid-frame. A check that fails while frames were damaged on the
line in its window is *inconclusive* (the line, not the device, may be at fault).

Clauses a device must meet that cannot be checked from its link are in ``NOT_CHECKABLE``
with the reason; the report lists them.
"""

from __future__ import annotations

import binascii
import enum
import math
import time
from dataclasses import dataclass, field
from typing import Callable

from cobs import cobs

from ..protocol.boots import BootRule, is_device_frame
from .link import DeviceError, DeviceLink, LinkLost
from .observer import CLOCK_TOLERANCE, LINK_CAP_MS, LinkFigures, NoAnswer, Observer, is_damage
from ..protocol import (
    N_MAX,
    N_MIN,
    ST_DXOVF,
    ST_DYOVF,
    ST_FAULT,
    ST_MOTION,
    ST_OK,
    ST_QFRESH,
    ST_REINIT,
    ST_SKIPPED,
    Event,
    MsgType,
    NakReason,
    Status,
    Wiring,
    board_name,
    build_body,
    crc16,
    wiring_name,
)

SEQ_MOD = 1 << 16
WRAP32 = 1 << 32
VALID_CPI = (800, 1000, 1300, 1600)
RATE_TOLERANCE = 0.01        # S7.4: mean SAMPLE rate within 1 % (device clock accuracy)
HEALTH_PERIOD_US = 1_000_000  # S7.6
HEALTH_TOLERANCE = 0.10       # S7.6: "about once per second", 1.1 states +-10 %
HOST_STALL_S = 0.1            # S7.4.clock: a host that did not read for this long stalled
RESYNC_MIN_US = 16_000        # S6.1.8: at most one resync (SKIPPED tick) per 16 ms
RESYNC_IDLE_MIN_US = 1700     # S6.2.3, S12.2: a resync's idle is at least tSIWTT
VALID_ID1 = (0x30, 0x31)      # S6.2, S12.1: the PRODUCT_ID1 an FCT3065 answers
WRITE_RECOVERY_US = 100       # S12.2, S6.2.3: a write's recovery before the next tick's reads
CPI_ANSWER_TICKS = 6          # S8.4.cpi: SET_CPI's CONFIGURATION within 6 + resync_skip_ticks ticks
MAX_DELTA = 128               # S12.1: a chip's DELTA_X/Y is 8 bits (-128..127) per read
ID_SETTLE_TICKS = 30          # S6.1.8: a sensor is OK again within 20 ticks that read the bus

NOT_CHECKABLE = {
    "S6.1.8.detect_100ms": "when a sensor stopped answering is not on the link (the host only "
                           "sees the FAULT flag); proven by the firmware's sampler tests",
    "S6.1.8.reinit_20ms": "when a faulted sensor answers again is not on the link",
    "S6.1.3.power_on": "which motion a chip reported before its init is not on the link",
    "S6.2.1.reboot": "a reboot cannot be caused over the link (no reset command); every reboot "
                     "that happens during the run is checked (S6.2.1.boot_info, by S6.2.4's rule)",
    "S7.3.skew": "the latch instants are inside the device; proven by the virtual rig's tick "
                 "probes",
    "S7.1.every_tick": "whether counts accumulate on ticks without a SAMPLE needs the true "
                       "motion; proven against the virtual rig's chip truth",
    "S7.5.whole_frames": "a full transmit buffer cannot be caused over the link at the default "
                         "rate; a seq jump without damaged frames would show it (S6.1.1)",
}

# Clauses with no check of their own, and why that is enough.
COVERED_ELSEWHERE = {
    "S1.1": "every frame the suite decodes relies on it; a device that breaks it fails S3.2.crc",
    "S1.2": "as S1.1", "S1.3": "naming, nothing on the wire",
    "S1.4": "a device frame of a command type decodes as UNKNOWN_TYPE: S3.2.crc",
    "S2.1": "as S1.1 (a body of at most 91 bytes never meets the 254-byte rule)",
    "S2.2": "an oversize device frame is a damaged frame: S3.2.crc",
    "S2.5": "receiver side (the decoder's vectors); the device's buffer: S8.3.oversize",
    "S2.6": "receiver side (vectors); the device's: every NAK probe is followed by a PING that "
            "must be answered",
    "S3.1": "as S1.1", "S3.5": "the NAK reason checks (S3.3, S2.7, S3.4, S5.1, S5.4, S8.3)",
    "S5.3": "receiver side (vectors); the device's: S8.3.bad_length",
    "S5.5": "receiver side (vectors); the device's ranges: S6.2.fields, S6.1.7.ok_fault",
    "S5.6": "receiver side (vectors); the device's order: the NAK reason checks",
    "S7.2": "S7.4.spacing (one SAMPLE every tick_hz / frame_hz ticks)",
    "S1.5": "which figures bind a device: the suite judges only normative bounds and INFO's "
            "values (S10.1), never a reference-only figure (B, H, 327000, the HEALTH phase)",
    "S11.1": "host side (captures)", "S11.2": "host side (captures)",
    "S11.3": "host side (captures)",
    "S9.1": "arithmetic on S2, nothing a device does",
    "S6.2.4": "host side (the reboot rule); the suite follows reboots by it",
    "S12.1": "the sensor side; proven by the firmware's sampler tests and the virtual rig",
    "S12.2": "as S12.1", "S12.3": "as S12.1", "S12.4": "as S12.1",
    "S6.1.2.exact": "S6.1.2.epoch (t_us = ticks x tick exactly) and S7.4.spacing",
    "S6.1.status": "S6.1.7.ok_fault, S6.1.8.*, S6.1.3.motion_flag",
    "S6.1.layout": "every SAMPLE the suite decodes", "S6.2.layout": "S6.2.fields",
    "S6.3.layout": "every HEALTH the suite decodes", "S6.4.layout": "every ACK",
    "S6.5.layout": "every NAK", "S8.layout": "the command checks",
    "S6.2.3": "S6.2.fields (the ranges of the timing fields)",
    "S6.1.9.8": "INFO's gyro fields: S6.1.9.5's check (a known chip, its range and read rate)",
    "S6.1.9": "the gyro block's lengths are the decoder's (vectors); a device's gyro readings "
              "need the true rotation (the virtual rig's gyro tests)",
}


class Verdict(enum.Enum):
    PASS = "pass"
    FAIL = "fail"
    NA = "n/a"
    INCONCLUSIVE = "inconclusive"


@dataclass
class Result:
    id: str
    clause: str
    title: str
    verdict: Verdict
    evidence: str

    def to_json(self) -> dict:
        return {"id": self.id, "clause": self.clause, "title": self.title,
                "verdict": self.verdict.value, "evidence": self.evidence}

    def line(self) -> str:
        return f"{self.verdict.value.upper():12} {self.id:22} {self.title}: {self.evidence}"


class _Fail(Exception):
    """A check's failure; ``span``: the log indices [a, b) its evidence lies in (S10.1, 1.4:
    only damage there can make it inconclusive), None for the check's whole window."""

    def __init__(self, evidence: str, span: tuple[int, int] | None = None):
        super().__init__(evidence)
        self.span = span


class _Certain(_Fail):
    """A failure that damaged frames cannot explain (they are the device's on this link)."""


class NotApplicable(Exception):
    pass


@dataclass
class Check:
    id: str
    clause: str
    title: str
    fn: Callable[["Session"], str]


CHECKS: list[Check] = []


def check(clause: str, name: str, title: str):
    def deco(fn):
        cid = f"{clause}.{name}"
        assert all(c.id != cid for c in CHECKS), cid
        CHECKS.append(Check(cid, clause, title, fn))
        return fn
    return deco


def selected(cid: str, only: list[str] | None) -> bool:
    return not only or any(cid == o or cid.startswith(o + ".") for o in only)


def expect(cond: bool, evidence: str, span: tuple[int, int] | None = None) -> None:
    if not cond:
        raise _Fail(evidence, span)


@dataclass
class Window:
    """A stretch of the log: SAMPLEs and the rest between two indices."""
    start: int
    end: int
    samples: list[Event]


@dataclass
class Session:
    """What the checks share: the observer, the INFO, the stream window."""

    obs: Observer
    info: dict = field(default_factory=dict)
    seconds: float = 2.0          # device-time length of the stream window
    host_clock: bool = True       # S7.4.clock compares the device clock with ours
    stream: Window | None = None
    used: list[tuple[int, int]] = field(default_factory=list)  # log ranges a check read
    counters_reset_at: int | None = None  # log index of the first RESET_COUNTERS ACK
    health_waited: bool = False   # the stream window was made long enough for two HEALTHs
    minor: int = 4                # the minor version the device announces (its INFO's header)
    byte_exact: bool = False      # a link that cannot damage bytes (socket, pty, virtual rig)
    # what is derived from the whole log, keyed by the log's length (the log only grows)
    cache: dict = field(default_factory=dict)

    def derived(self, key: str, make):
        """``make(self)`` over the log as it is now, computed once per log length."""
        n = len(self.obs.log)
        got = self.cache.get(key)
        if got is None or got[0] != n:
            got = self.cache[key] = (n, make(self))
        return got[1]

    @property
    def tick_us(self) -> float:
        return 1e6 / self.info["tick_hz"]

    @property
    def period_us(self) -> float:
        return 1e6 / self.info["frame_hz"]

    def window(self, us: float) -> Window:
        """SAMPLEs over ``us`` of device time, starting after a fence's ACK."""
        start = self.obs.fence() + 1
        end = self.obs.wait_device_time(int(us), start)
        self.used.append((start, end))
        return Window(start, end, self.obs.ok(MsgType.SAMPLE, start, end))

    def command(self, mtype: MsgType, **args) -> tuple[Event, int]:
        ans, i = self.obs.command(mtype, **args)
        if mtype is MsgType.RESET_COUNTERS and self.counters_reset_at is None:
            self.counters_reset_at = i
        # S6.4, S6.5 (review 81's H3): an answer names its command's type, whichever check
        # sent it (the answer's `value` each check judges)
        expect(ans.fields["cmd"] == mtype, f"{mtype.name} (tag {ans.fields['tag']}) answered "
                                           f"{ans.type.name} with cmd {ans.fields['cmd']:#04x} "
                                           "(S6.4, S6.5: the command's type)")
        if ans.type is MsgType.ACK and mtype in (MsgType.GET_INFO, MsgType.GET_HEALTH,
                                                 MsgType.RESET_COUNTERS):
            expect(ans.fields["value"] == 0, f"{mtype.name}'s ACK with value "
                                             f"{ans.fields['value']} (S6.4: 0)")
        return ans, i

    def health(self) -> tuple[dict, int]:
        """GET_HEALTH; the HEALTH that follows its ACK (S8.1: ACK first) and its index."""
        ans, i = self.command(MsgType.GET_HEALTH)
        expect(ans.type is MsgType.ACK, f"GET_HEALTH answered {ans.type.name} {ans.fields}")
        h, j = self.obs.find(i + 1, lambda e: e.type is MsgType.HEALTH,
                             "HEALTH after the GET_HEALTH ACK")
        return h.fields, j


def _steps(samples: list[Event]) -> list[int]:
    return [(b.fields["t_us"] - a.fields["t_us"]) % WRAP32 for a, b in zip(samples, samples[1:])]


def _minor(e: Event) -> int:
    """The minor version a frame's header carries (S4.1; 0 when it has none)."""
    return (e.version or 0) & 0x0F


def _is_ack(e: Event | None, cmd: MsgType) -> bool:
    """``e`` is a decoded ACK of command ``cmd``."""
    return e is not None and e.ok and e.type is MsgType.ACK and e.fields["cmd"] == cmd


def _is_boot_info(e: Event, prev: Event | None) -> bool:
    """S6.2.1: a BOOT INFO (1.4: `info_kind` 0; older minors: not the next message after the
    ACK of a GET_INFO)."""
    if _minor(e) >= 4:
        return e.fields.get("info_kind") == 0
    return not _is_ack(prev, MsgType.GET_INFO)


@dataclass
class Boots:
    """S6.2.4 over the log: the boot of every logged frame (0: the boot the log began in),
    and where each later boot began: (log index, the rule that found it: "info", "clock",
    "seq" or "wrap", index of the SAMPLE before it or None). A BOOT INFO before the log's first SAMPLE is boot 0 seen."""
    of: list[int]
    starts: list[tuple[int, str, int | None]]
    head_seen: bool
    # a BOOT INFO whose next SAMPLE continues the boot before it (seq + 1, t_us on within a
    # second): (log index of the INFO, of that SAMPLE, of the SAMPLE before); no boot began
    twice: list[tuple[int, int, int]] = field(default_factory=list)


def _boots(s: Session) -> Boots:
    """S6.2.4 by the one rule (``BootRule``, as the reference decoder and capture reader):
    the rule's name for each boot (once per log length)."""
    return s.derived("boots", _find_boots)


def _find_boots(s: Session) -> Boots:
    rule = BootRule()
    boot, last, info_at = 0, None, None     # last: log index of the last SAMPLE
    of, starts, head_seen, head_info = [], [], False, False
    twice: list[tuple[int, int, int]] = []
    for i, x in enumerate(s.obs.log):
        e = x.event
        if e.ok and e.type is MsgType.INFO:
            if last is None and _is_boot_info(e, None if i == 0 else _prev_ok(s, i)):
                head_info = True
            was = rule.pending
            rule.info(e.fields, e.version or 0)
            if rule.pending and not was:
                info_at = i
        elif e.ok and e.type is MsgType.SAMPLE and e.other_n:
            pass    # S6.1.5 (1.4): not in the stream for S6.2.4 (the S6.1.5 check FAILs it)
        elif e.ok and e.type is MsgType.SAMPLE:
            # S6.1.1: a boot's stream starts at seq 0 (an INFO of kind 0 that answered a
            # command, device 9's answer_info_kind0, begins no boot)
            if last is None:
                head_seen = head_info and e.fields["seq"] == 0
            why = rule.sample(e.fields["seq"], e.fields["t_us"])
            if why == "info" and last is not None and s.minor >= 4 \
                    and _continues(s.obs.log[last].event, e) \
                    and not _answers_get_info(s, info_at) \
                    and (_clock_went_on(s, last, i) or _young_and_whole(s, starts, last, i)) \
                    and _not_a_fresh_boot(s, i, e.fields["seq"]):
                # (S6.2.1, reviews 61's M5 and 71's H3: a reboot's first SAMPLE goes on alike
                # after an old seq 65535 less than 2 s before a t_us wrap, or when the new
                # boot's first SAMPLEs were dropped, e.g. old seq 1 then new seq 2; a second
                # BOOT INFO only when HEALTH shows ticks going on across it, no reset)
                # S6.1.1: a boot's stream starts at seq 0; this one goes on, so no reset came
                # and the INFO was a second BOOT INFO of one boot (device 10's boot_info_twice)
                twice.append((info_at, i, last))
                why = None
            if why is not None:
                boot += 1
                # a boot INFO belongs to the boot it begins (its reset_cause, S6.2.1)
                at = info_at if why == "info" else i
                of[at:] = [boot] * (len(of) - at)
                if last is not None:
                    # review 82's M1 and 86's M2: a HEALTH or INFO between the old boot's
                    # last SAMPLE and the new boot's start (its BOOT INFO, or its first SAMPLE)
                    # may be either boot's (an answer in the new boot's hold, the old boot's
                    # last periodic HEALTH): of neither, so no pair takes a difference across
                    for k in range(last + 1, at if why == "info" else i):
                        x = s.obs.log[k].event
                        if x.ok and x.type in (MsgType.HEALTH, MsgType.INFO):
                            of[k] = -boot
                starts.append((at, why, last))
            last, info_at = i, None
        elif e.ok:
            rule.other(e.type, e.fields)
        of.append(boot)
    return Boots(of, starts, head_seen, twice)


def _clock_ticks(f: dict) -> int:
    """The ticks a HEALTH's `t_us` is made of (S6.1.2.exact, 1.4): `ticks` + `tick_overruns`,
    so that a boot's clock reads t_us = that x tick, mod 2^32, until its counters are reset."""
    return f["ticks"] + f["tick_overruns"]


def _health_after(s: Session, i: int) -> tuple[int, Event] | None:
    """The first HEALTH after log index ``i`` and its index, or None when none is logged yet
    or a RESET_COUNTERS ACK lies between (its counters are then not the ones that went on)."""
    log = s.obs.log
    healths = s.derived("log_index", _log_index)[1]
    k, h = next(((k, h) for k, h in healths if k > i), (None, None))
    if h is None or any(_is_ack(x.event, MsgType.RESET_COUNTERS) for x in log[i + 1:k]):
        return None
    return k, h


def _young_and_whole(s: Session, starts: list, last: int, i: int) -> bool:
    """Review 119's M1: the old boot has no HEALTH up to its last SAMPLE at ``last`` (a
    young boot: no HEALTH on that side to show the clock going on) and no frame between it
    and the new boot's first SAMPLE at ``i`` was damaged; then the HEALTH after alone
    (``_not_a_fresh_boot``'s `frames_dropped` below the first `seq`) shows no boot began."""
    log = s.obs.log
    begin = starts[-1][0] if starts else 0
    # review 124's H3: and no RESET_COUNTERS between (its HEALTH then looks like no fresh
    # boot's); _health_after excludes one after the SAMPLE
    return (not any(x.event.ok and x.event.type is MsgType.HEALTH for x in log[begin:last])
            and not s.obs.damaged(last + 1, i)
            and not any(_is_ack(x.event, MsgType.RESET_COUNTERS) for x in log[last:i]))


def _not_a_fresh_boot(s: Session, i: int, seq: int) -> bool:
    """The first HEALTH after log index ``i`` (the first SAMPLE after a BOOT INFO, `seq`
    ``seq``), no RESET_COUNTERS between, cannot be a boot's that began just before: a fresh
    boot's counters and clock start together, so (`ticks` + `tick_overruns`) * tick = `t_us`
    exactly (S6.1.2.exact, no wrap yet), and it dropped its SAMPLEs 0 .. seq - 1, each counted
    in `frames_dropped` (S6.1.1). Review 80's H2: with a fresh epoch a young boot's HEALTHs
    look like the old boot's going on, so going on alone is no evidence."""
    after = _health_after(s, i)
    if after is None:
        return False
    f = after[1].fields
    hz = s.info.get("tick_hz")
    fresh_clock = not hz or round(_clock_ticks(f) * 1e6 / hz) == f["t_us"]    # no wrap yet
    return not fresh_clock or f["frames_dropped"] < seq


def _answers_get_info(s: Session, k: int) -> bool:
    """The INFO at log index ``k`` answers a GET_INFO, whatever its `info_kind` says: an ACK
    of GET_INFO with its `info_tag` shortly before it (a wrong kind is S6.2.1.answer_info's,
    device 9's answer_info_kind0), or right before it."""
    tag = s.obs.log[k].event.fields.get("info_tag")
    for x in s.obs.log[max(0, k - 64):k]:
        e = x.event
        if e.ok and e.type is MsgType.ACK and e.fields["cmd"] == MsgType.GET_INFO \
                and (e.fields["tag"] == tag or x is s.obs.log[k - 1]):
            return True
    return False


def _continues(a: Event, b: Event) -> bool:
    """SAMPLE ``b`` is the one after ``a`` in the same boot: seq + 1 and t_us on by at most
    2 s (S6.2.1: one frame period at the least frame_hz, 1, S5.5, plus up to 1 s of overrun
    ticks, S6.1.2.exact)."""
    return ((b.fields["seq"] - a.fields["seq"]) % SEQ_MOD == 1
            and 0 < (b.fields["t_us"] - a.fields["t_us"]) % WRAP32 <= 2_000_000)


def _prev_ok(s: Session, i: int) -> Event | None:
    """The decoded device frame before log index ``i`` (None: none)."""
    for x in reversed(s.obs.log[:i]):
        if x.event.ok and is_device_frame(x.event.type):   # S6.2.4 (a)
            return x.event
    return None


def _same_boot_runs(s: Session, samples: list[Event]) -> list[list[Event]]:
    """``samples`` (log order) cut where a boot began between two of them (S6.2.4)."""
    boots = _boots(s)
    where = s.derived("log_index", _log_index)[0]
    runs: list[list[Event]] = []
    last = None
    for e in samples:
        b = boots.of[where[id(e)]]
        if runs and b == last:
            runs[-1].append(e)
        else:
            runs.append([e])
        last = b
    return runs


def _steps_forward(s: Session, samples: list[Event]):
    """(a, b, ticks) for every two of ``samples`` next to each other in one boot whose `seq`
    steps forward (by 1 .. 2^15 - 1: across lost SAMPLEs too; a step back or a duplicate is
    S6.1.1.seq's), no damaged frame between them when the step is more than 1 (a reboot
    missed behind line damage restarts the counts, S6.2.4) unless the HEALTHs around them
    show the clock going on (``_clock_went_on``: no reset came), ``ticks`` the `t_us` step in tick
    periods (S6.1.6.bounded's and S6.1.9.3.wrap's intervals: at most one read a tick whatever
    the lost ones held)."""
    where = s.derived("log_index", _log_index)[0]
    for run in _same_boot_runs(s, samples):
        for a, b in zip(run, run[1:]):
            step = (b.fields["seq"] - a.fields["seq"]) % SEQ_MOD
            if step >= SEQ_MOD // 2:
                continue
            ia, ib = where[id(a)], where[id(b)]
            if step > 1 and s.obs.damaged(ia + 1, ib) and not _clock_went_on(s, ia, ib):
                # review 114's M4: a reboot S6.2.4 missed behind the damage; unless the
                # HEALTHs around the gap show the clock going on (review 119's H1: no reset
                # came, so counts zeroed there are the device's)
                continue
            yield a, b, round(((b.fields["t_us"] - a.fields["t_us"]) % WRAP32) / s.tick_us)


def _damage_holds(s: Session, ia: int, ib: int, size: int) -> int:
    """S10.1 (1.4, review 107's H1): how many SAMPLEs of ``size`` encoded bytes, delimiter
    included, the damaged frames strictly between log indices ``ia`` and ``ib`` could have
    been: a damaged frame of D encoded bytes floor(D / size) + 1 (m SAMPLEs run together
    when line damage ate the delimiters between them are m * size - 1 bytes; a byte lost
    from one still leaves it one)."""
    return sum(e.length // size + 1 for e in s.obs.damaged(ia + 1, ib))


def _gap_hidden(s: Session, a: Event, b: Event) -> tuple[int, int]:
    """A seq step a -> b of one boot: (SAMPLEs missing, how many of them damage could have
    been, ``_damage_holds`` with the size of ``a``)."""
    where = s.derived("log_index", _log_index)[0]
    missing = (b.fields["seq"] - a.fields["seq"] - 1) % SEQ_MOD
    return missing, _damage_holds(s, where[id(a)], where[id(b)], a.length + 1)


def _gap_accounted(s: Session, a: Event, b: Event) -> bool:
    """S6.1.1.seq's rule: the SAMPLEs missing between a and b were lost to damage, as many as
    its bytes held, or dropped by the device and counted in HEALTH (S7.5)."""
    missing, hidden = _gap_hidden(s, a, b)
    return missing <= hidden or _dropped_between(s, a, b) >= missing - hidden


def _nak(s: Session, wire: bytes, reason: NakReason, tag: int, cmd: int) -> str:
    answers, at, fence = s.obs.probe(wire)
    expect(answers, "no answer before the PING sent after it was answered")
    span = (at, fence + 1)      # review 123's M4: a wrong answer before a reboot is no loss
    expect(len(answers) == 1, f"{len(answers)} answers to one frame: "
                              f"{[(a.type.name, a.fields) for a in answers]}", span)
    got = answers[0]
    f = got.fields
    expect(got.type is MsgType.NAK, f"got ACK {f}, expected NAK {reason.name}", span)
    expect(f["reason"] == reason, f"NAK reason {f['reason']}, expected {int(reason)} "
                                  f"({reason.name})", span)
    expect((f["tag"], f["cmd"]) == (tag, cmd),
           f"NAK tag/cmd {f['tag']}/{f['cmd']:#04x}, expected {tag}/{cmd:#04x}", span)
    return f"NAK {reason.name} (tag {tag}, cmd {cmd:#04x}), the only answer"


def _echoed(s: Session, ack: Event, token: int) -> bool:
    """A PING's ACK echoes ``token``; or the device gets every PING's token wrong, its fences'
    too: S8.1.ping's failure, judged there once (device 9's ping_token_wrong failed three
    checks)."""
    return ack.fields["value"] == token or bool(s.obs.figures.bad_tokens)


def _frame(version: int, mtype: int, payload: bytes) -> bytes:
    head = bytes([version, mtype]) + payload
    return cobs.encode(head + crc16(head).to_bytes(2, "little")) + b"\x00"


# ---- the boot, as far as the log saw it ------------------------------------------------------

def _boot_info(s: Session) -> Event:
    """The first frame of the log when the log holds its boot's BOOT INFO before any SAMPLE
    (answers to commands sent during the boot may come first, S8.4.cpi: device 9's F1 runs),
    or NotApplicable (joined a running device)."""
    if not s.obs.ok(MsgType.SAMPLE):   # the stream has not begun: a boot's hold (S8.4.cpi)
        s.obs.find(0, lambda e: e.type is MsgType.SAMPLE, "first SAMPLE of the stream")
    first = next((e for e in s.obs.events() if e.ok), None)
    if first is not None and _boots(s).head_seen:
        return first
    if first is None or first.type is not MsgType.INFO:
        what = "nothing" if first is None else first.type.name + (
            f" seq {first.fields['seq']}" if first.type is MsgType.SAMPLE else "")
        raise NotApplicable(f"joined a running device (first frame: {what}); the boot was "
                            "not seen")
    return first


@check("S2.4", "boot_delimiter", "one 0x00 before the first frame after power-up")
def _boot_delimiter(s: Session) -> str:
    first = _boot_info(s)
    if first.offset == 0:
        # device 10's 2.1: bytes that came before this host's reader started are not in the
        # stream (pySerial's open of a socket:// or tty port discards what is waiting), so a
        # first frame at offset 0 may have had its 0x00: the suite cannot know. And S2.4 is
        # a SHOULD: a device without it breaks no MUST, never a FAIL
        raise _Inconclusive(f"the boot's first frame ({first.type.name}) is the first byte "
                            "this host read: a 0x00 sent before it may have come before the "
                            "port was open (its open discards waiting input); S2.4 is a "
                            "SHOULD, not judged as a FAIL")
    return f"the boot's first frame ({first.type.name}) at stream offset {first.offset}, after a delimiter"


def _boot_first(s: Session) -> str:
    boots = _boots(s)
    log = s.obs.log
    told, went_on = [], 0
    for i, how, before in boots.starts:
        if how == "info":
            continue
        if any(x.event.ok and x.event.type is MsgType.INFO
               and _is_boot_info(x.event, _prev_ok(s, k))
               for k, x in enumerate(log[before:i], start=before)):
            continue    # minors 0..3: a boot INFO came, its first SAMPLE (seq 0) was lost
        e, a = log[i].event, log[before].event
        if how == "wrap" and _clock_went_on(s, before, i) \
                and _not_a_fresh_boot(s, i, e.fields["seq"]):
            went_on += 1
            continue    # S6.2.4's false boot by overruns: HEALTH shows no reset came
        what = (f"SAMPLE seq {e.fields['seq']} t_us {e.fields['t_us']} after seq "
                f"{a.fields['seq']} t_us {a.fields['t_us']} begins a new boot (S6.2.4 "
                + {"clock": "(b1): the clock went back", "seq": "(b2): more SAMPLEs than ticks",
                   "wrap": "(b3): a clock wrap that does not fit seq"}[how]
                + ") with no BOOT INFO before it")
        damaged = len(s.obs.damaged(before, i))
        if damaged and not s.byte_exact:
            raise _Inconclusive(f"{what}, but {damaged} frames between them were damaged on "
                                "the line (the BOOT INFO among them?)")
        dropped = _boot_info_dropped(s, i)
        if dropped:
            raise _Inconclusive(f"{what}, but {dropped}")
        told.append(what + (f" ({damaged} damaged frames between them, on a link that "
                            "cannot damage bytes)" if damaged else ""))
    for _, i, before in boots.twice:
        e, a = log[i].event, log[before].event
        told.append(f"a second BOOT INFO in one boot: a BOOT INFO between SAMPLE seq "
                    f"{a.fields['seq']} (t_us {a.fields['t_us']}) and seq {e.fields['seq']} (t_us "
                    f"{e.fields['t_us']}), which goes on from it (no reset came: a boot's stream "
                    "starts at seq 0, S6.1.1); exactly one BOOT INFO per boot")
    if told:
        raise _Certain("; ".join(told[:2]))
    n = len(boots.starts) + boots.head_seen
    if not n:
        at = next((k for k, x in enumerate(log) if x.event.ok
                   and x.event.type is MsgType.SAMPLE and not x.event.other_n), None)
        first = None if at is None else log[at].event
        earlier = [x.event for x in log[:at or 0]]
        fresh = (first is not None and first.fields["seq"] == 0
                 and first.fields["t_us"] <= _boot_first_max_us(s))
        if fresh and _answered_before_probe(earlier, first) \
                and (s.byte_exact or not any(not e.ok for e in earlier)):
            # device 11's Q-L9: an ANSWER INFO before that boot's first SAMPLE says product_id1
            # 0 for a sensor the boot init made OK: built before that sensor's valid read, so
            # before tick B, and the port was open when the BOOT INFO was due
            raise _Certain(f"the log's first SAMPLE is seq 0 at t_us {first.fields['t_us']}, a "
                           "boot's first by its clock; an INFO answered before it says "
                           "product_id1 0 for a sensor OK (no REINIT) in that SAMPLE, so it was "
                           "sent before the boot tick B with the port open, yet no BOOT INFO "
                           "came before seq 0")
        opened = getattr(s.obs, "opened_s", None)
        if fresh and opened is not None and not any(not e.ok for e in earlier) \
                and not s.obs.figures.partial_first_frame:
            # review 123's M3: the BOOT INFO goes out one frame period before seq 0 (S7.2: at
            # B, seq 0 at B + tick_hz / frame_hz), on the same link: when seq 0 came later than
            # that, the INFO's line time, the link's allowance and 100 ms after this host
            # opened the port, the BOOT INFO came after the open, and none did
            baud = s.info.get("baud", 0)
            # review 141's H1: the line time of the BOOT INFO, of seq 0 and of every frame
            # before seq 0 (the suite's own answers at the open), and a tick more (S7.6's)
            wire = (_info_payload(s.minor, s.info["n"]) + 6 + first.length + 1
                    + sum(e.length + 1 for e in earlier))
            line = wire * 10 / baud + s.tick_us / 1e6 if baud else s.tick_us / 1e6
            # review 140's F3: + the overrun ticks those ticks may hold (S7.2's o) and a
            # frame period of the main loop's lateness (S7.5: seq 0 waits at most that, or
            # it is dropped and the log's first SAMPLE is no seq 0)
            frame_ticks = max(1, s.info["tick_hz"] // max(1, s.info["frame_hz"]))
            o_s = _overrun_allowance(frame_ticks, s.info["tick_hz"]) * s.tick_us / 1e6
            slack = 2 * s.period_us / 1e6 + o_s + line + s.obs.figures.allowance_ms / 1e3 + 0.1
            took = s.obs.log[at].host_s - opened
            if took > slack and not _boot_info_dropped(s, at):
                raise _Certain(f"the log's first SAMPLE is seq 0 at t_us {first.fields['t_us']}, a "
                               f"boot's first by its clock, {took:.2f} s after this host opened "
                               f"the port, with no BOOT INFO before it: the BOOT INFO goes out a "
                               f"frame period before seq 0 (S7.2), so within {slack:.2f} s (a "
                               "frame period of lateness, overrun ticks, its line time, the "
                               "link's allowance and 100 ms) it would have come")
        if fresh:
            # device 11's no_boot_info: a boot's first SAMPLE by its clock (S7.2: t_us(seq 0)
            # = (B + tick_hz / frame_hz) ticks), no BOOT INFO before it. A link opened between
            # the BOOT INFO and seq 0 looks the same, so not a FAIL
            raise _Inconclusive(f"the log's first SAMPLE is seq 0 at t_us {first.fields['t_us']}, "
                                "a boot's first by its clock, with no BOOT INFO before it: the "
                                "port opened between the BOOT INFO and seq 0, or the device sent "
                                "none (reset the device with the port open to judge it)")
        raise NotApplicable("no boot seen (the log began in a running boot, none began since)")
    return (f"{n} boot(s) seen ({'the first at the head of the log, ' if boots.head_seen else ''}"
            f"{len(boots.starts)} during the run), each with its BOOT INFO before its first SAMPLE"
            + (f"; {went_on} found by (b3) at a clock wrap with HEALTH's ticks going on across "
               "it, no reset (S6.2.4's false boot by overrun ticks), not judged" if went_on
               else ""))


def _boot_info_dropped(s: Session, b: int) -> str:
    """S6.2.1 (1.4, review 71's L2): a BOOT INFO is dropped, counted in `tx_bytes_dropped`, only
    when the boot hold's answers fill the buffer beyond S8.1's two commands. The first HEALTH
    of the boot whose first SAMPLE is at log index ``b`` (counters restart at a boot, S6.2.4),
    no RESET_COUNTERS between, tells whether that can have happened: '' when it cannot."""
    after = _health_after(s, b)
    if after is None:
        return ""
    h = after[1]
    n = s.info.get("n", 1)
    wire = _info_payload(s.minor, n) + 6
    got = h.fields["tx_bytes_dropped"]
    # review 101's M5: a reset empties the buffer, so a BOOT INFO is dropped only behind the
    # hold's answers, which then filled at least S7.5's reserve (the least buffer is that plus
    # the largest frame) and are on the wire before the boot's first SAMPLE
    log = s.obs.log
    lo = _near_sample(s, b, -1, reach=b)
    hold = log[(-1 if lo is None else lo) + 1:b]
    reserve = 2 * (9 + 12 + max(_info_payload(s.minor, n), 29 + 6 * n) + 6)
    # review 123's M2: on every link, and only the answers the suite asked for (an ACK or
    # NAK of a tag it sent, the INFO or HEALTH right after an ACK of GET_INFO / GET_HEALTH);
    # a damaged frame may have been one
    answered, prev = 0, None
    for x in hold:
        e = x.event
        if not e.ok:
            answered += e.length + 1     # one of them it may have been (S3.2.crc's else)
        elif e.type in (MsgType.ACK, MsgType.NAK) and (
                getattr(s.obs, "sent", None) is None or _sent_for(s, e) is not False):
            answered += e.length + 1
        elif e.type in (MsgType.INFO, MsgType.HEALTH) and (
                _asked(s, prev, MsgType.GET_INFO) or _asked(s, prev, MsgType.GET_HEALTH)):
            answered += e.length + 1
        prev = e if e.ok else None
    if answered < reserve:
        return ""
    return (f"the boot's first HEALTH counts {got} tx_bytes_dropped, room for its BOOT INFO's "
            f"{wire} wire bytes (S7.5: a BOOT INFO that does not fit is dropped, counted; "
            "beyond S8.1's two unanswered commands it may not fit)") if got >= wire else ""


def _info_payload(minor: int, n: int) -> int:
    """S6.2's INFO payload length at ``minor``."""
    return 63 + 2 * n if minor >= 4 else 21 + 2 * n if minor >= 2 else 20 + 2 * n


def _clock_went_on(s: Session, a: int, b: int) -> bool:
    """S6.2.4 (b3)'s false boot (1.4): more than 16 frame periods of legal overrun ticks in an
    outage across a 32-bit clock wrap. HEALTH tells it from a reset, which restarts `ticks`
    (S6.2.4: at a boot the counters restart): the last HEALTH before log index ``a`` and the
    first after ``b``, no RESET_COUNTERS between, whose ticks + tick_overruns grew by the
    tick periods their t_us moved (S6.1.2.exact, mod 2^32)."""
    log = s.obs.log
    healths = s.derived("log_index", _log_index)[1]
    k1, h1 = next(((k, h) for k, h in reversed(healths) if k < a), (None, None))
    after = _health_after(s, b)
    if h1 is None or after is None or any(_is_ack(x.event, MsgType.RESET_COUNTERS)
                                          for x in log[k1:b + 1]):
        return False
    f1, f2 = h1.fields, after[1].fields
    grew = (_clock_ticks(f2) - _clock_ticks(f1)) % WRAP32
    moved = (f2["t_us"] - f1["t_us"]) % WRAP32
    return 0 < grew < WRAP32 // 2 and abs(moved - round(grew * s.tick_us) % WRAP32) <= 1


def _answered_before_probe(earlier: list[Event], first: Event) -> bool:
    """S6.2 product_id1 (1.4: 0 only before the sensor's first read, in an ANSWER INFO before
    the BOOT INFO): an ANSWER INFO among ``earlier`` says 0 for a sensor that is OK without
    REINIT in ``first``, the boot's seq 0, so it was built before that sensor's valid read in
    the boot init, before tick B."""
    states = [x["status"] for x in first.fields["sensors"]]
    return any(e.ok and e.type is MsgType.INFO and e.fields.get("info_kind") == 1
               and any(p["product_id1"] == 0 and st & ST_OK and not st & ST_REINIT
                       for p, st in zip(e.fields["sensors"], states))
               for e in earlier)


def _answer_info(s: Session) -> tuple[Event, int, Event, int]:
    """GET_INFO: its ACK and index, and the INFO that answers it and its index (1.4: the INFO
    with `info_kind` 1 and the command's tag, wherever it is; older: the first INFO after the
    ACK)."""
    start = s.obs.mark()
    ans, i = s.command(MsgType.GET_INFO)
    expect(ans.type is MsgType.ACK, f"GET_INFO answered {ans.type.name} {ans.fields}")
    info, j = _info_answering(s.obs, start, i, ans)
    return ans, i, info, j


# S6.2.3 (1.4): ranges of the timing fields, given tick_hz
def _timing_ranges(f: dict) -> list[str]:
    tick_ns = 1e9 / f["tick_hz"]
    bad = []
    if not 1 <= f["latch_delay_ns"] < tick_ns:     # S6.2.3: inside its tick
        bad.append(f"latch_delay_ns {f['latch_delay_ns']} (want 1..{tick_ns:g} - 1)")
    last = f["latch_delay_ns"] + (f["n"] - 1) * f["latch_step_ns"] + f["latch_jitter_ns"]
    if f["n"] >= 1 and last >= tick_ns:   # S6.2.3 (1.4): every latch inside its tick, S6.1.2
        bad.append(f"latch window ends {last} ns after the tick start for sensor {f['n'] - 1} "
                   f"(latch_delay_ns + (n - 1) latch_step_ns + latch_jitter_ns; want < {tick_ns:g})")
    if f["sclk_period_ns"] < 100:
        bad.append(f"sclk_period_ns {f['sclk_period_ns']} (want >= 100)")
    if f["hold_ns"] < 3000:
        bad.append(f"hold_ns {f['hold_ns']} (want >= 3000)")
    if (f["burst_us"] + WRITE_RECOVERY_US) * 1000 >= tick_ns:
        bad.append(f"burst_us {f['burst_us']} (want < one tick less a write's "
                   f"{WRITE_RECOVERY_US} us recovery: {tick_ns / 1000 - WRITE_RECOVERY_US:g})")
    if f["resync_low_us"] < 1:
        bad.append("resync_low_us 0 (want >= 1)")
    if f["resync_idle_us"] < RESYNC_IDLE_MIN_US:   # 1.4, review 12's L3: S12.2's tSIWTT
        bad.append(f"resync_idle_us {f['resync_idle_us']} (want >= {RESYNC_IDLE_MIN_US}: "
                   "S12.2's tSIWTT)")
    if f["resync_first_ms"] < 1:
        bad.append("resync_first_ms 0 (want >= 1)")
    if f["resync_first_ms"] > f["resync_max_ms"]:
        bad.append(f"resync_first_ms {f['resync_first_ms']} > resync_max_ms {f['resync_max_ms']}")
    if f["fallback_resync_ms"] and f["fallback_resync_ms"] < f["resync_max_ms"]:
        # S6.2.3 (1.4, review 31's L): the fallback's cost no more than the back-off cap's
        bad.append(f"fallback_resync_ms {f['fallback_resync_ms']} (want 0, or >= resync_max_ms "
                   f"{f['resync_max_ms']})")
    # S6.2.3 (1.4, reviews 34's M1 and 35's M2): the hold covers the resync, and fits 100 ms
    # (review 38's M1: after a mean burst, where the resync starts, right after the transfers)
    least = -(-(f["burst_us"] + f["resync_low_us"] + f["resync_idle_us"]) * f["tick_hz"]
              // 1_000_000) - 1
    if least > f["tick_hz"] // 10:
        bad.append(f"resync_low_us + resync_idle_us {f['resync_low_us'] + f['resync_idle_us']}: "
                   f"at least {least} held ticks (want <= tick_hz / 10 = {f['tick_hz'] // 10})")
    if f["wiring"] != Wiring.CLOCK_PER_SENSOR and f["resync_skip_ticks"] < least:
        bad.append(f"resync_skip_ticks {f['resync_skip_ticks']} (want >= {least}: the ticks "
                   "that start within burst_us + resync_low_us + resync_idle_us of the tick)")
    if f["resync_skip_ticks"] > f["tick_hz"] // 10:   # S6.2.3 (1.4): a hold of at most 100 ms
        bad.append(f"resync_skip_ticks {f['resync_skip_ticks']} (want <= tick_hz / 10 = "
                   f"{f['tick_hz'] // 10}: a resync holds the bus at most 100 ms)")
    if f["wiring"] == Wiring.CLOCK_PER_SENSOR and f["resync_skip_ticks"]:
        bad.append(f"resync_skip_ticks {f['resync_skip_ticks']} with wiring 2 (want 0)")
    if f.get("gyro") and not 100 <= f["tick_hz"] <= 2000:
        # S6.2.3 (1.4, review 57's M3): STUCK's K readings at least 10, a rate read per tick
        bad.append(f"tick_hz {f['tick_hz']} with a gyro (want 100..2000)")
    if f["wiring"] != Wiring.SEQUENTIAL and f["latch_step_ns"]:
        bad.append(f"latch_step_ns {f['latch_step_ns']} with wiring {f['wiring']} (one edge "
                   "latches every sensor: want 0)")
    return bad


def _info_range_errors(info: dict, m: int) -> list[str]:
    """S6.2's bounds on an INFO's fields at minor ``m``: what is out of range."""
    bad = []
    if not N_MIN <= info["n"] <= N_MAX:
        bad.append(f"n = {info['n']}")
    wmax = 2 if m >= 3 else 1
    if not 0 <= info["wiring"] <= wmax:
        bad.append(f"wiring = {info['wiring']} (1.{m}: 0..{wmax})")
    if not 1 <= info["frame_hz"] <= info["tick_hz"]:
        bad.append(f"frame_hz {info['frame_hz']} vs tick_hz {info['tick_hz']}")
    if info["reset_cause"] & 0xF0 and m <= 4:   # review 136's L2: a newer minor may define them
        bad.append(f"reset_cause {info['reset_cause']:#04x}: bits 4..7 are sent as 0 (S5.5)")
    if m >= 2 and info["board"] > 2:
        bad.append(f"board = {info['board']} (1.{m}: 0..2, S6.2)")
    if info.get("cpi") not in VALID_CPI:
        bad.append(f"cpi {info.get('cpi')} (S6.2, S12.1: 800, 1000, 1300 or 1600)")
    if m >= 4 and info.get("info_kind", 0) > 1:
        bad.append(f"info_kind {info['info_kind']} (S6.2: 0..1)")
    if m >= 4:
        if 1_000_000 % info["tick_hz"]:
            bad.append(f"tick_hz {info['tick_hz']} does not divide 10^6 (S6.1.2.exact)")
        timing = _timing_ranges(info)
        if timing:
            bad.append("timing fields out of range (S6.2.3): " + "; ".join(timing))
    return bad


@check("S6.2", "fields", "INFO on request, every field in its range")
def _info(s: Session) -> str:
    _, _, ev, j = _answer_info(s)
    info = ev.fields
    s.info = info
    m = s.minor
    bad = _info_range_errors(info, m)
    # and every INFO logged before it (a BOOT INFO: review 81's H4); later boots' first
    # INFOs are S6.2.1.same_info's
    s.cache["fields_judged_to"] = j
    for k, x in enumerate(s.obs.log[:j]):
        e = x.event
        if e.ok and e.type is MsgType.INFO:
            bad += [f"the INFO at log index {k}: {b}" for b in
                    _info_range_errors(e.fields, (e.version or 0x10) & 0x0F) if b not in bad]
    expect(not bad, "; ".join(bad))
    board = board_name(info.get("board", 0))
    return (f"n {info['n']}, tick {info['tick_hz']} Hz, frames {info['frame_hz']} Hz, cpi "
            f"{info['cpi']}, {wiring_name(info['wiring'])}, fw {info['fw_major']}.{info['fw_minor']}."
            f"{info['fw_patch']}, protocol 1.{m}{', ' + board if board else ''}")


@check("S8.1", "answer_first", "the ACK first, then the INFO / HEALTH it announces, nothing between")
def _answer_first(s: Session) -> str:
    told = []
    for mtype, what in ((MsgType.GET_INFO, MsgType.INFO), (MsgType.GET_HEALTH, MsgType.HEALTH)):
        start = s.obs.mark()
        ans, i = s.command(mtype)
        expect(ans.type is MsgType.ACK, f"{mtype.name} answered {ans.type.name} {ans.fields}")
        after, j = s.obs.find(i + 1, lambda e: True, f"message after the {mtype.name} ACK")
        # a periodic HEALTH (S7.6) or a BOOT INFO may legally come while the command travels;
        # one before the ACK is its answer when it names the tag (1.4 INFO) or when none
        # follows the ACK
        tag = ans.fields["tag"]
        early = [e for e in s.obs.events(start, i) if e.ok and e.type is what
                 and (after.type is not what
                      or (what is MsgType.INFO and _minor(e) >= 4
                          and e.fields.get("info_kind") == 1
                          and e.fields.get("info_tag") == tag))]
        expect(not early, f"a {what.name} came before the ACK of {mtype.name} (S8.1: the ACK "
                          "first)")
        if after.type is not what and _between_allowed(s, what, after):
            # S6.2.1: before 1.4 a SAMPLE or periodic HEALTH may come between GET_INFO's ACK
            # and its INFO (1.0 set no order for GET_HEALTH's either): the first one after
            info, j2 = s.obs.find(i + 1, lambda e: e.type is what, f"{what.name} after the "
                                  f"{mtype.name} ACK")
            between = [e.type.name for e in s.obs.events(i + 1, j2) if e.ok]
            expect(all(_between_allowed(s, what, e) for e in s.obs.events(i + 1, j2) if e.ok),
                   f"the {what.name} after the {mtype.name} ACK follows {between}")
            told.append(f"{mtype.name}: ACK, {len(between)} SAMPLE/HEALTH (legal at 1.{s.minor}), "
                        f"then {what.name}")
            continue
        damaged = len(s.obs.damaged(i + 1, j))
        if after.type is not what and damaged:
            raise _Inconclusive(f"the message after the {mtype.name} ACK is {after.type.name}, "
                                f"after {damaged} damaged frames")
        expect(after.type is what, f"the message after the {mtype.name} ACK is "
                                   f"{after.type.name}, not {what.name} (S6.2.1, S7.6: the very "
                                   "next frame)")
        told.append(f"{mtype.name}: ACK then {what.name}")
    return "; ".join(told)


def _between_allowed(s: Session, what: MsgType, e: Event) -> bool:
    """S6.2.1 (1.4: "a SAMPLE or periodic HEALTH between an ACK and its INFO: a 1.3 or older
    device may send one there"): frame ``e`` may sit between the ACK of a GET_INFO (``what``
    INFO) or GET_HEALTH (``what`` HEALTH) and its answer at the device's minor. From 1.1 the
    answering HEALTH is the next message after its ACK (S7.6); at 1.4 both are (S8.1)."""
    if s.minor >= 4:
        return False
    if what is MsgType.INFO:
        return e.type in (MsgType.SAMPLE, MsgType.HEALTH)
    return s.minor == 0 and e.type is MsgType.SAMPLE


def _between_boots(s: Session) -> set[int]:
    """S6.3.1 (1.4, review 136's M1): the log indices between a boot's last SAMPLE and the
    next boot's start (its BOOT INFO, or the first SAMPLE S6.2.4 finds it by): a HEALTH or
    INFO there is of either boot (an answer in the new boot's hold, or the old boot's last),
    so no "one boot" rule compares it."""
    out: set[int] = set()
    for at, _why, last in _boots(s).starts:
        out.update(range((-1 if last is None else last) + 1, at))
    return out


def _reset_cause(s: Session) -> str:
    boots = _boots(s)
    between = s.derived("between_boots", _between_boots)
    by_boot: dict[int, set[int]] = {}
    count = 0
    for k, x in enumerate(s.obs.log):
        e = x.event
        if e.ok and e.type is MsgType.INFO and k not in between:
            by_boot.setdefault(boots.of[k], set()).add(e.fields["reset_cause"])
            count += 1
    mixed = {b: v for b, v in by_boot.items() if len(v) > 1}
    expect(not mixed, "; ".join(f"boot {b}: INFOs with reset_cause "
                                f"{', '.join(f'{c:#04x}' for c in sorted(v))}"
                                for b, v in mixed.items()))
    if count < 2:
        raise NotApplicable(f"{count} INFO seen")
    return (f"{count} INFOs in {len(by_boot)} boot(s), one reset_cause per boot: "
            + ", ".join(f"{min(v):#04x}" for v in by_boot.values()))


# S6.2 (1.4): what an INFO states of its device and build, the same in every INFO of a boot
INFO_CONSTANTS = ("fw_major", "fw_minor", "fw_patch", "n", "tick_hz", "baud", "wiring",
                  "build_id", "board", "gyro", "latch_delay_ns",
                  "latch_jitter_ns", "latch_step_ns", "sclk_period_ns", "hold_ns", "burst_us",
                  "resync_low_us", "resync_idle_us", "resync_skip_ticks", "resync_first_ms",
                  "resync_max_ms", "fallback_resync_ms")


def _same_info(s: Session) -> str:
    """S6.2, S6.2.1 (1.4, review 81's H4): every INFO of a boot, its BOOT INFO included,
    states the same device constants (`reset_cause`: S6.2.1.reset_cause), and the same
    `frame_hz` and `cpi` as the INFO before it of that boot unless a SET_FRAME_RATE or
    SET_CPI ACK (or, on a link that may damage bytes, a damaged frame: such an ACK?) lies
    between (the settings the commands change: S8.4.frame_rate and S8.3.cpi judge the INFO
    after their ACK); the first INFO of each boot after those S6.2.fields judged is in
    S6.2's ranges (the others equal it, or differ and FAIL here)."""
    boots, log = _boots(s), s.obs.log
    # an ANSWER INFO in a boot hold, before its BOOT INFO and that boot's first SAMPLE, is
    # logged with the boot before (S6.2.4 starts the boot at its BOOT INFO): not compared
    hold, pending = set(), []
    for k, x in enumerate(log):
        e = x.event
        if e.ok and e.type is MsgType.SAMPLE:
            pending = []
        elif e.ok and e.type is MsgType.INFO:
            if e.fields.get("info_kind") == 0:
                hold.update(pending)
                pending = []
            else:
                pending.append(k)
    hold |= s.derived("between_boots", _between_boots)   # review 136's M1
    last: dict[int, tuple[int, Event]] = {}
    builds: dict[tuple, tuple[int, Event]] = {}   # (build_id, fw): its first INFO
    bad, count = [], 0
    for k, x in enumerate(log):
        e = x.event
        if not (e.ok and e.type is MsgType.INFO):
            continue
        count += 1
        # S6.2.3, S6.1.5 (review 89's M4): one build states the same constants in every boot
        key = tuple(e.fields.get(f) for f in ("build_id", "fw_major", "fw_minor", "fw_patch"))
        if key in builds:
            j0, e0 = builds[key]
            diff = [f for f in INFO_CONSTANTS if f in e0.fields and f in e.fields
                    and f != "baud" and e0.fields[f] != e.fields[f]]
            if diff:
                bad.append(f"INFOs at log index {j0} and {k} of one build (build_id "
                           f"{key[0]:#x}) differ in " + ", ".join(
                               f"{f} {e0.fields[f]} -> {e.fields[f]}" for f in diff))
        else:
            builds[key] = (k, e)
        b = boots.of[k]
        if (e.version or 0) & 0x0F >= 4 and e.fields.get("info_kind") == 0 \
                and e.fields.get("info_tag") and not _answers_get_info(s, k):
            # S6.2 (review 85's 10): a BOOT INFO's info_tag is 0 (one that answers a GET_INFO
            # with info_kind 0 is S6.2.1.answer_info's)
            bad.append(f"INFO at log index {k}: a BOOT INFO with info_tag "
                       f"{e.fields['info_tag']} (S6.2: 0)")
        if b not in last and k not in hold and k > s.cache.get("fields_judged_to", -1):
            minor = (e.version or 0x10) & 0x0F
            bad += [f"INFO at log index {k}: {x}" for x in _info_range_errors(e.fields, minor)]
        if (e.version or 0) & 0x0F >= 4 and e.fields.get("info_kind") == 0:
            over = _default_rate_over(s, k, e.fields)
            if over:
                bad.append(f"BOOT INFO at log index {k}: {over}")
        if k in hold:
            continue
        if b in last:
            j, first = last[b]
            f0, f1 = first.fields, e.fields
            diff = [key for key in INFO_CONSTANTS if key in f0 and key in f1 and f0[key] != f1[key]]
            # review 123's H1 and M8: an ACK the suite asked for, or (a link that may damage
            # bytes) a damaged frame while such a command was out: that ACK, perhaps
            moved = any(_asked(s, x2.event, MsgType.SET_FRAME_RATE)
                        or _asked(s, x2.event, MsgType.SET_CPI) for x2 in log[j:k]) or (
                not s.byte_exact and any(not x2.event.ok for x2 in log[j:k])
                and _rate_or_cpi_sent(s, j, k))
            if not moved:
                diff += [key for key in ("frame_hz", "cpi") if f0[key] != f1[key]]
            if diff:
                bad.append(f"INFOs at log index {j} and {k} of one boot differ in "
                           + ", ".join(f"{key} {f0[key]} -> {f1[key]}" for key in diff))
        last[b] = (k, e)
    expect(not bad, f"{len(bad)} INFO faults, e.g. " + "; ".join(bad[:2])
                    + " (S6.2: a device's constants are the same in every INFO of a boot, its "
                      "settings change only by SET_FRAME_RATE and SET_CPI)")
    if count < 2:
        raise NotApplicable(f"{count} INFO seen")
    return f"{count} INFOs, each in range, one boot's constants and settings the same in each"


def _rate_or_cpi_sent(s: Session, j: int, k: int) -> bool:
    """The suite sent a SET_FRAME_RATE or SET_CPI between log indices ``j`` and ``k`` (a
    synthetic log with no record: taken as sent)."""
    sent = getattr(s.obs, "sent", None)
    return sent is None or any(j <= at < k and c in (int(MsgType.SET_FRAME_RATE),
                                                      int(MsgType.SET_CPI))
                               for at, _tag, c in sent)


def _default_rate_over(s: Session, k: int, f: dict) -> str:
    """S9.1 (1.4, review 119's M6): a device's default frame_hz, which a BOOT INFO states
    (S6.1.3) unless a SET_FRAME_RATE was ACKed in its boot hold, MUST leave room on its line:
    its SAMPLE wire bytes a second plus one periodic HEALTH's plus S7.5's reserve at most
    `baud` / 10 (the bound with no transmit hold: the wire does not show whether a device
    holds its transmitter through its bus burst, so the burst's share is not taken off).
    Not judged with `baud` 0. '' when it fits."""
    baud, hz, n = f.get("baud", 0), f.get("frame_hz", 0), f.get("n", 0)
    if not baud or not hz or not n:
        return ""
    log = s.obs.log
    lo = _near_sample(s, k, -1, reach=k)
    if any(_is_ack(x.event, MsgType.SET_FRAME_RATE)
           for x in log[(-1 if lo is None else lo) + 1:k]):
        return ""      # a rate set in the boot hold: not the default
    # review 124's L1: a later minor sends the gyro block on every device (S6.1.9.1)
    minor = (s.obs.log[k].event.version or 0x14) & 0x0F
    sample = 13 + 10 * n + (13 if f.get("gyro") or minor > 4 else 0)
    health = 35 + 6 * n
    reserve = 2 * (9 + 12 + max(_info_payload(4, n), 29 + 6 * n) + 6)
    need = hz * sample + health + reserve
    if need <= baud / 10:
        return ""
    return (f"default frame_hz {hz} needs {need} bytes a second ({hz} SAMPLEs of {sample}, a "
            f"HEALTH of {health}, S7.5's reserve of {reserve}), more than the {baud // 10} of "
            f"its {baud} baud (S9.1: the default rate leaves room on the line)")


def _all_skipped(s: Session, smp: list[Event]) -> None:
    """S6.1.status (1.4): SKIPPED in every sensor's status of a SAMPLE, or in none (device 9's
    M7: a host reads any sensor's bit, which let a device that sets one pass)."""
    if s.minor < 4:
        return
    part = [e for e in smp if _is_skipped(e)
            and not all(x["status"] & ST_SKIPPED for x in e.fields["sensors"])]
    expect(not part, f"{len(part)} SAMPLEs with SKIPPED in some sensors' status only, e.g. "
           f"seq {part[0].fields['seq'] if part else 0}: statuses "
           f"{[hex(x['status']) for x in part[0].fields['sensors']] if part else []} "
           "(S6.1.status 1.4: in every sensor's status)")


def _skipped_all_ok(s: Session) -> str:
    """S6.1, S6.1.8 (1.4, review 111's F5): a tick is SKIPPED only around the resync of a
    faulted line, and that sensor is not OK in the tick, so no SAMPLE of the log carries
    SKIPPED with every sensor OK (any wiring: with one SCLK per sensor a hold of every line
    comes only while none is OK), nor SKIPPED in some statuses only. Every SAMPLE of the
    stream's n logged so far; the SAMPLEs judged."""
    if s.minor < 4:
        raise NotApplicable(f"a 1.{s.minor} device")
    smp = s.obs.ok(MsgType.SAMPLE)
    _all_skipped(s, smp)
    # review 114's H1: a sensor resynced, then back within the interval, is OK|REINIT
    bad = [e for e in smp if _is_skipped(e) and all(
        x["status"] & ST_OK and not x["status"] & ST_REINIT for x in e.fields["sensors"])]
    expect(not bad, f"{len(bad)} SAMPLEs flagged SKIPPED with every sensor OK (none REINIT), "
                    f"e.g. seq "
                    f"{bad[0].fields['seq'] if bad else 0} at t_us "
                    f"{bad[0].fields['t_us'] if bad else 0} (S6.1.8: a tick is SKIPPED only "
                    "around the resync of a faulted line)")
    return f"{len(smp)} SAMPLEs, none SKIPPED with every sensor OK"


def _is_skipped(e: Event) -> bool:
    """S6.1 (1.4): a SAMPLE with SKIPPED in any sensor's status (a host's reading)."""
    return any(x["status"] & ST_SKIPPED for x in e.fields["sensors"])


def _reading_ticks(s: Session, prev: Event, e: Event) -> int:
    """S6.1.8 (1.4): ticks of SAMPLE ``e``'s interval (after ``prev``) that surely read the
    bus: none when it has SKIPPED (a resync's held ticks, however many), else its ticks, at most
    ``tick_hz / frame_hz`` (an overrun tick is not run and reads nothing)."""
    if _is_skipped(e):
        return 0
    dt = ((e.fields["t_us"] - prev.fields["t_us"]) % WRAP32) / s.tick_us
    return int(min(round(dt), s.info["tick_hz"] // s.info["frame_hz"]))


def _reading_window(s: Session, prev: Event, j: int, ticks: int) -> list[Event]:
    """The SAMPLEs from log index ``j`` on until they cover ``ticks`` ticks that read the bus
    after SAMPLE ``prev`` (S6.1.8's bounds count those: a resync's held ticks and overrun ticks
    lengthen the window in device time); waits for them."""
    got: list[Event] = []
    read, start, us = 0, j, (ticks + 2) * s.tick_us + 2 * s.period_us
    for _ in range(16):
        end = s.obs.wait_device_time(int(us), start)
        for e in s.obs.ok(MsgType.SAMPLE, start, end):
            got.append(e)
            read += _reading_ticks(s, prev, e)
            prev = e
            if read >= ticks:
                return got
        start = end
        us = (ticks - read + s.info.get("resync_skip_ticks", 0) + 1) * s.tick_us + s.period_us
    raise NotApplicable(f"{read} ticks that read the bus in {len(got)} SAMPLEs after the INFO "
                        f"(want {ticks}): the bus was held throughout")


@check("S6.2", "product_id1", "INFO product_id1: a valid ID while OK, what the line read once FAULT")
def _product_id1(s: Session) -> str:
    if s.minor < 3:
        raise NotApplicable(f"a 1.{s.minor} device (1.3 defined a FAULT sensor's product_id1)")
    _, _, ev, j = _answer_info(s)
    before = s.obs.ok(MsgType.SAMPLE, 0, j)
    if not before:
        # S8.4.cpi (1.4): a GET_INFO ahead of the stream's start (a device that boots as the
        # port opens) is answered at once, product_id1 0 for a sensor not yet probed: that
        # INFO tells nothing here (device 9's F1). Ask again once the stream runs
        s.obs.find(j, lambda e: e.type is MsgType.SAMPLE, "first SAMPLE of the stream")
        _, _, ev, j = _answer_info(s)
        before = s.obs.ok(MsgType.SAMPLE, 0, j)
    expect(before, "no SAMPLE before the INFO, though the stream had begun before GET_INFO")
    told = _judge_product_id1(s, ev, j, before)
    if not told:
        raise NotApplicable("no sensor kept one state around the INFO")
    return "sensor " + "; ".join(told)


def _judge_product_id1(s: Session, ev: Event, j: int, before: list[Event]) -> list[str]:
    """S6.2 product_id1 of INFO ``ev`` (log index ``j``, ``before``: the SAMPLEs before it)
    for each sensor that kept one state around it: what was judged."""
    t0 = before[-1].fields["t_us"]
    span = ID_SETTLE_TICKS * s.tick_us
    # S6.1.8 (1.4): a sensor that answered a valid ID is OK within 20 ticks that read the bus
    # (another line's resync may hold the bus between: the long resync's 50 ticks), so one
    # FAULT for 30 such ticks after the INFO had not answered one when the INFO was sent
    near = ([e for e in before[-int(span / s.period_us) - 2:]
             if abs(((e.fields["t_us"] - t0 + WRAP32 // 2) % WRAP32) - WRAP32 // 2) <= span]
            + _reading_window(s, before[-1], j, ID_SETTLE_TICKS))
    told = []
    for i, pid in enumerate(ev.fields["sensors"]):
        st = [e.fields["sensors"][i]["status"] for e in near]
        if st and all(x & ST_OK for x in st):
            expect(pid["product_id1"] in VALID_ID1, f"sensor {i} OK, yet INFO product_id1 "
                   f"{pid['product_id1']:#04x} (want 0x30 or 0x31)")
            told.append(f"{i}: OK {pid['product_id1']:#04x}")
        elif st and all(x & ST_FAULT and not x & ST_REINIT for x in st):
            expect(pid["product_id1"] not in VALID_ID1,
                   f"sensor {i} FAULT from {ID_SETTLE_TICKS} ticks before the INFO to "
                   f"{ID_SETTLE_TICKS} ticks that read the bus after it, yet its product_id1 is "
                   f"the valid ID {pid['product_id1']:#04x} (1.3: what its probe read, e.g. "
                   "0xFF for an empty socket)")
            told.append(f"{i}: FAULT {pid['product_id1']:#04x}")
    return told


def _ask_on_fault(s: Session, start: int, end: int, seen_ok: set[int], asked: set[int]) -> bool:
    """While the stream window runs (S6.2 product_id1, device 10's fault_pid_kept): GET_INFO
    once per sensor that was OK in the window and has been FAULT for ID_SETTLE_TICKS since,
    so a FAULT sensor's product_id1 is judged whenever it faults, not only before the
    stream. The INFOs go to ``s.cache["fault_infos"]`` for S6.2.product_id1_fault. ``start``
    .. ``end``: the log not yet looked at; ``seen_ok``: sensors seen OK before it."""
    smp = s.obs.ok(MsgType.SAMPLE, start, end)
    if s.minor < 3 or not smp:
        return False
    t_last = smp[-1].fields["t_us"]
    recent = [e for e in smp if (t_last - e.fields["t_us"]) % WRAP32 <= ID_SETTLE_TICKS * s.tick_us]
    ok_before = set(seen_ok)
    for e in smp[:len(smp) - len(recent)]:
        ok_before |= {i for i, x in enumerate(e.fields["sensors"]) if x["status"] & ST_OK}
    new = [i for i in sorted(ok_before - asked)
           if all(e.fields["sensors"][i]["status"] & ST_FAULT
                  and not e.fields["sensors"][i]["status"] & ST_REINIT for e in recent)]
    for e in recent:
        ok_before |= {i for i, x in enumerate(e.fields["sensors"]) if x["status"] & ST_OK}
    seen_ok |= ok_before
    if not new:
        return False
    asked.update(new)
    _, _, ev, j = _answer_info(s)
    s.cache.setdefault("fault_infos", []).append((ev, j, new))
    return True


@check("S6.2.2", "divides", "tick_hz is a multiple of frame_hz")
def _divides(s: Session) -> str:
    i = s.info
    expect(i["tick_hz"] % i["frame_hz"] == 0, f"{i['tick_hz']} % {i['frame_hz']} != 0")
    return f"{i['tick_hz']} = {i['tick_hz'] // i['frame_hz']} x {i['frame_hz']}"


@check("S8.1", "ping", "every command answered once, tag and token echoed")
def _ping(s: Session) -> str:
    start = s.obs.mark()
    tags = []
    for token in (0, 0xDEADBEEF, 0xFFFFFFFF):
        ans, _ = s.command(MsgType.PING, token=token)
        tags.append(ans.fields["tag"])
        expect(ans.type is MsgType.ACK and ans.fields["cmd"] == MsgType.PING,
               f"PING answered with {ans.type.name} {ans.fields}")
        expect(ans.fields["value"] == token, f"PING token {token:#x} echoed as {ans.fields['value']:#x}")
    end = s.obs.fence()
    answers = [e.fields["tag"] for e in s.obs.events(start, end)
               if e.ok and e.type in (MsgType.ACK, MsgType.NAK) and e.fields["tag"] in tags]
    expect(sorted(answers) == sorted(tags), f"answers by tag {answers} to PINGs {tags}")
    # the suite's own PINGs (fences) are judged here too (device 9's M10: a wrong token
    # stopped the run under S6.2.fields)
    bad = s.obs.figures.bad_tokens
    expect(not bad, f"{len(bad)} fence PINGs answered with another token, e.g. token "
                    f"{bad[0][0]:#x} echoed as {bad[0][1]:#x}" if bad else "")
    return f"3 PINGs (tags {tags}), one ACK each with its token; every fence PING's too"


@check("S2.3", "empty_frames", "empty frames get no answer")
def _empty(s: Session) -> str:
    # review 129's F3 (S2.3, S6.3): ignored silently, so not counted in bad_commands either
    h1, _ = s.health()
    answers, _, _ = s.obs.probe(b"\x00\x00\x00")
    h2, _ = s.health()
    grew = (h2["bad_commands"] - h1["bad_commands"]) % WRAP32
    if not s.byte_exact and (grew or answers) and all(
            a.type is MsgType.NAK and a.fields["tag"] == 0 for a in answers):
        # review 140's F4: on a link that can damage bytes a flipped bit makes 00 00 00 a
        # one-byte frame, rightly NAKed (tag 0) and counted: the wire cannot tell
        raise _Inconclusive(f"{len(answers)} NAKs with tag 0 to 3 empty frames, bad_commands "
                            f"+{grew}, on a link that can damage bytes: the suite's own bytes "
                            "damaged on the way look the same (judge it on a link that cannot)")
    expect(not answers, f"{len(answers)} answers to 3 empty frames: "
                        f"{[(a.type.name, a.fields) for a in answers]}")
    expect(grew == 0, f"bad_commands {h1['bad_commands']} -> {h2['bad_commands']} across 3 "
                      "empty frames and a PING (S2.3: an empty frame is ignored silently, "
                      "counted nowhere; S6.3's bad_commands counts frames NAKed)")
    return ("3 delimiters in a row: no answer before the next PING's ACK, bad_commands "
            f"{h1['bad_commands']} -> {h2['bad_commands']}")


@check("S5.2", "newer_minor", "a command of a newer minor version, with extra bytes, is obeyed")
def _newer_minor(s: Session) -> str:
    tag = s.obs.next_tag()
    token = 0x1F2E3D4C
    # review 93's M5: 6 extra bytes make the frame 16 encoded bytes, the least command buffer
    # S8.3 allows, so a device whose buffer is smaller answers NAK OVERSIZE here
    wire = _frame(0x1F, MsgType.PING, bytes([tag]) + token.to_bytes(4, "little")
                  + b"\x01\x02\x03\x04\x05\x06")
    answers, _, _ = s.obs.probe(wire)
    mine = [a for a in answers if a.fields["tag"] == tag]
    expect(len(mine) == 1, f"{len(mine)} answers with tag {tag} to a 1.15 PING with 6 extra "
                           f"bytes ({len(wire) - 1} encoded bytes): "
                           f"{[(a.type.name, a.fields) for a in answers]}")
    a = mine[0]
    expect(a.type is MsgType.ACK and _echoed(s, a, token),
           f"a 1.15 PING with 6 extra bytes ({len(wire) - 1} encoded bytes: S8.3's command "
           f"buffer holds at least 16) answered {a.type.name} {a.fields}")
    return f"PING of version 1.15 with 6 trailing bytes ({len(wire) - 1} encoded): ACK with its token"


@check("S8.4", "frame_rate", "SET_FRAME_RATE takes effect after its ACK; bad values refused")
def _frame_rate(s: Session) -> str:
    tick, old = s.info["tick_hz"], s.info["frame_hz"]
    divisors = [d for d in range(1, tick + 1) if tick % d == 0]
    if len(divisors) < 2:
        raise NotApplicable(f"tick_hz {tick}: no other frame rate divides it")
    new = max(d for d in divisors if d <= max(1, old // 2)) if old > 1 else divisors[1]
    want = 1_000_000 / new
    try:
        ans, i = s.command(MsgType.SET_FRAME_RATE, frame_hz=new)
        expect(ans.type is MsgType.ACK and ans.fields["value"] == new,
               f"SET_FRAME_RATE {new}: {ans.type.name} {ans.fields}")
        end = s.obs.wait_device_time(int(max(12 * want, 200_000)), i + 1)
        s.used.append((i + 1, end))
        # 1.3: every SAMPLE after the ACK is at the new rate; the first one's phase starts
        # at the change, so it follows the last one before the ACK by one new period plus at
        # most one old period less a tick (t_us counts whole ticks: no jitter here)
        before = s.obs.ok(MsgType.SAMPLE, max(0, i - 200), i)
        samples = s.obs.ok(MsgType.SAMPLE, i + 1, end)
        gaps = _steps(samples)
        expect(len(gaps) >= 3, f"only {len(samples)} SAMPLEs after the ACK")

        if s.minor < 3 and samples:   # 1.2 devices could send one old-rate SAMPLE after it
            samples = samples[1:]
            gaps = _steps(samples)
        else:
            _first_rate_step(s, new, want, before, samples, old)
        off = _off_steps(s, samples, want)   # counted drops are legal (S7.5)
        expect(not off, f"t_us steps {sorted(set(gaps))} after the ACK of SET_FRAME_RATE {new}, "
                        f"expected {want:g} us within a tick")
        # S6.2: INFO's frame_hz is the rate in effect (device 9's M9: it kept the boot's)
        _, _, now, _ = _answer_info(s)
        expect(now.fields["frame_hz"] == new, f"after SET_FRAME_RATE {new} was ACKed and applied, "
               f"INFO says frame_hz {now.fields['frame_hz']} (S6.2: the SAMPLE rate in effect)")
        bad = [0, tick + 1] + [d for d in range(2, tick) if tick % d][:1]
        for value in bad:
            ans, _ = s.command(MsgType.SET_FRAME_RATE, frame_hz=value)
            expect(ans.type is MsgType.NAK and ans.fields["reason"] == NakReason.OUT_OF_RANGE,
                   f"frame_hz {value} answered {ans.type.name} {ans.fields}")
        j = s.obs.mark()
        end = s.obs.wait_device_time(int(max(6 * want, 100_000)), j)
        s.used.append((j, end))
        kept = s.obs.ok(MsgType.SAMPLE, j, end)
        gaps = _steps(kept)
        expect(gaps and not _off_steps(s, kept, want),
               f"after the refused values the spacing is {sorted(set(gaps))}, not {want:g} us "
               f"(nor k of it across k - 1 dropped and counted SAMPLEs)")
        # S8.4 (1.4, review 93's M4): the rate already in effect is ACKed, its phase afresh
        again = []
        if s.minor >= 4:
            again = _frame_rate_again(s, new, want)
    finally:
        s.command(MsgType.SET_FRAME_RATE, frame_hz=old)
    return (f"{new} Hz applied after its ACK ({len(gaps)} steps of {want:g} us); {bad} refused "
            f"OUT_OF_RANGE and {new} Hz kept; "
            + (f"{new} Hz again ACKed ({len(again)} SAMPLEs after); " if again else "")
            + f"{old} Hz restored")


def _first_rate_step(s: Session, new: int, want: float, before: list[Event],
                     samples: list[Event], old: int) -> None:
    """S8.4: around SET_FRAME_RATE ``new``'s ACK (``want`` us frames after it, ``old`` Hz
    before), the last SAMPLE before it of the old rate and the first after it at the new
    rate (``before``: the SAMPLEs before the ACK, ``samples``: those after)."""
    k = (before[-1].fields["seq"] - before[-2].fields["seq"]) % SEQ_MOD if len(before) >= 2 \
        else 0
    if s.minor >= 4 and 1 <= k < SEQ_MOD // 2:
        # S8.4 (1.4, review 97's M1): no SAMPLE at the new rate before the ACK: the
        # last one before it is one old period after the one before it; review 129's F4:
        # k old periods across k - 1 lost (old-rate SAMPLEs too, being before it)
        last = (before[-1].fields["t_us"] - before[-2].fields["t_us"]) % WRAP32
        old_us = 1_000_000 / old
        expect(abs(last - k * old_us) < 0.5 or _overran(s, before[-2], before[-1],
                                                         last - k * old_us),
               f"the last SAMPLE before the ACK of SET_FRAME_RATE {new} is {last} us after "
               f"the one before it ({k} seq on), off the old rate's {k} x {old_us:g} us: a "
               "SAMPLE of the new rate before the ACK (S8.4: every SAMPLE before it is of the "
               "old rate)")
    if not (before and samples and (samples[0].fields["seq"]
                                    - before[-1].fields["seq"]) % SEQ_MOD == 1):
        return
    # review 77's F4: judged only with no SAMPLE lost across the ACK (a full buffer
    # may drop the last old-rate one, counted, S7.5: of which rate it was is unknown)
    first = (samples[0].fields["t_us"] - before[-1].fields["t_us"]) % WRAP32
    old_us = 1_000_000 / old
    slack = old_us - s.tick_us
    if first > want + slack and s.minor >= 4:   # S8.4 (1.4): + the overrun ticks
        slack += _overrun_us(s, before[-1], samples[0])
    expect(want <= first <= want + slack,
           f"the first SAMPLE after the ACK of SET_FRAME_RATE {new} is {first} us after "
           f"the last one before it: not at the new rate ({want:g} us + the old phase, "
           f"at most {old_us:g} us)")


def _frame_rate_again(s: Session, new: int, want: float) -> list[Event]:
    """S8.4 (1.4): SET_FRAME_RATE ``new``, the rate in effect, once more: its ACK, the first
    step after it and the steps after; the SAMPLEs after the ACK."""
    ans, i = s.command(MsgType.SET_FRAME_RATE, frame_hz=new)
    expect(ans.type is MsgType.ACK and ans.fields["value"] == new,
           f"SET_FRAME_RATE {new}, the rate in effect, answered {ans.type.name} {ans.fields} "
           "(S8.4: handled like any other rate: ACKed)")
    end = s.obs.wait_device_time(int(max(6 * want, 100_000)), i + 1)
    s.used.append((i + 1, end))
    again = s.obs.ok(MsgType.SAMPLE, i + 1, end)
    _first_rate_step(s, new, want, s.obs.ok(MsgType.SAMPLE, max(0, i - 200), i), again, new)
    expect(not _off_steps(s, again, want),
           f"after SET_FRAME_RATE {new} again the spacing is {sorted(set(_steps(again)))}, "
           f"not {want:g} us")
    return again


@check("S8.3", "cpi", "SET_CPI accepts 800/1000/1300/1600 only")
def _cpi(s: Session) -> str:
    old = s.info["cpi"]
    told = ""
    try:
        for value in VALID_CPI:
            ans, _ = s.command(MsgType.SET_CPI, cpi=value)
            expect(ans.type is MsgType.ACK and ans.fields["value"] == value, f"cpi {value}: {ans.fields}")
            if value != old and not told and s.minor >= 4:
                # S6.2: INFO's cpi is the resolution configured in every sensor, and at 1.4
                # SET_CPI's ACK follows its CONFIGURATION write (S8.4.cpi): an INFO asked
                # after it states the new cpi (device 10's info_cpi_stale kept the boot's;
                # S8.4.frame_rate judges the frame_hz twin)
                _, _, now, _ = _answer_info(s)
                expect(now.fields["cpi"] == value,
                       f"after SET_CPI {value} was ACKed, INFO says cpi {now.fields['cpi']} "
                       "(S6.2: the resolution configured in every sensor; S8.4.cpi: applied "
                       "before its ACK)")
                told = f"; INFO after the ACK of {value} says {value}"
        ans, _ = s.command(MsgType.SET_CPI, cpi=999)
        expect(ans.type is MsgType.NAK and ans.fields["reason"] == NakReason.OUT_OF_RANGE,
               f"cpi 999 answered {ans.type.name} {ans.fields}")
        if s.minor >= 4:
            # S8.4 (review 85's 1): a refused value leaves the setting as it was
            _, _, now, _ = _answer_info(s)
            expect(now.fields["cpi"] == VALID_CPI[-1],
                   f"after SET_CPI 999 was refused, INFO says cpi {now.fields['cpi']}, not "
                   f"{VALID_CPI[-1]} (S8.4: a rejected value leaves the setting unchanged)")
    finally:
        if old in VALID_CPI:
            s.command(MsgType.SET_CPI, cpi=old)
    return f"{VALID_CPI} acknowledged, 999 refused; {old} restored" + told


CPI_TRIES = 3
# S7.2: a boot's first SAMPLE is (B + tick_hz / frame_hz) ticks after reset; B is the boot
# hold (at most 320 ms + the long resync's 10.25 ms from sleep, rounded up to ticks) plus
# the boot init's ticks (at most 12 + resync_skip_ticks: a garbage line, a SET_CPI)
BOOT_FIRST_MAX_US = 1_000_000


def _boot_first_max_us(s: Session) -> float:
    """The latest t_us a boot's seq 0 can have (S7.2), with room to spare."""
    return (BOOT_FIRST_MAX_US + (12 + hold_ticks(s.info)) * s.tick_us   # S7.2's r
            + s.period_us)
CPI_DIV = 10    # S8.4.cpi is judged at tick_hz / 10: the closing SAMPLE comes early, visibly


def _where_of(s: Session, e: Event) -> int:
    """The log index of logged event ``e``."""
    return s.derived("log_index", _log_index)[0][id(e)]


def _cpi_step(s: Session, cpi: int) -> tuple[int, int, tuple[Event, Event]]:
    """SET_CPI; (t_us step, seq step, the two SAMPLEs) from the last SAMPLE before its ACK to
    the first after."""
    sent = s.obs.mark()
    had = s.obs.ok(MsgType.SAMPLE, max(0, sent - 200), sent)   # this host's newest, at sending
    ans, i = s.command(MsgType.SET_CPI, cpi=cpi)
    expect(ans.type is MsgType.ACK and ans.fields["value"] == cpi,
           f"SET_CPI {cpi}: {ans.type.name} {ans.fields}")
    end = s.obs.wait_device_time(int(4 * s.period_us), i + 1)
    after = s.obs.ok(MsgType.SAMPLE, i + 1, end)
    if len(after) < 2:
        # a slow line's device may drop the SAMPLEs after the answers and count them (S7.5,
        # device 11's 9600-baud b33 under load: 1 SAMPLE in 4 frame periods): wait longer
        end = s.obs.wait_device_time(int(40 * s.period_us), i + 1)
        after = s.obs.ok(MsgType.SAMPLE, i + 1, end)
    s.used.append((max(0, i - 50), end))
    before = s.obs.ok(MsgType.SAMPLE, max(0, i - 200), i)
    expect(before and len(after) >= 2, f"{len(before)} SAMPLEs before and {len(after)} after "
                                       "the ACK")
    a, b = before[-1], after[0]
    where, boot_of = s.derived("log_index", _log_index)[0], _boots(s).of
    if had and (b.fields["seq"] - a.fields["seq"]) % SEQ_MOD == 1 \
            and boot_of[where[id(had[-1])]] == boot_of[where[id(a)]] == boot_of[where[id(b)]]:
        # (review 71's H4: not across a reboot, which may answer the command in its hold)
        # S8.4.cpi: the ACK follows the SAMPLE that closes the old cpi's interval, produced in
        # the CONFIGURATION write's tick, 2 .. 6 + r ticks after the command's tick, which is
        # no earlier than the tick of the newest SAMPLE this host had when it sent (device 11's
        # cpi_ack_early: ACKed at once, so the SAMPLE before the ACK was that one)
        ahead = (a.fields["t_us"] - had[-1].fields["t_us"]) % WRAP32
        expect(ahead >= 2 * s.tick_us - 0.5 and ahead < WRAP32 // 2,
               f"the ACK of SET_CPI {cpi} follows the SAMPLE at t_us {a.fields['t_us']}, "
               f"{ahead} us after the newest SAMPLE this host had when it sent the command "
               f"(t_us {had[-1].fields['t_us']}): the CONFIGURATION write, whose SAMPLE the ACK "
               "follows, is at least 2 ticks after the command's tick")
    # S8.4.cpi (a) (1.4, review 91's H1): only the closing SAMPLE is early, and it is the
    # last before the ACK: an early step before that one is a closing SAMPLE with a later
    # SAMPLE (new cpi only) between it and the ACK
    if had:
        since = [e for e in before if _where_of(s, e) > _where_of(s, had[-1])]
        # a SET_FRAME_RATE's ACK just before restarts the phase (S8.4: its first step is
        # long, never short); a SAMPLE before that ACK is S8.4.frame_rate's to judge
        rate = max((k for k in range(max(0, i - 200), i) if _is_ack(s.obs.log[k].event,
                                                                     MsgType.SET_FRAME_RATE)),
                   default=-1)
        seg = [e for e in [had[-1]] + since if _where_of(s, e) > rate]
        for x, y in zip(seg, seg[1:-1]):
            step = (y.fields["t_us"] - x.fields["t_us"]) % WRAP32
            expect((y.fields["seq"] - x.fields["seq"]) % SEQ_MOD != 1
                   or step > s.period_us - 0.5 or step >= WRAP32 // 2,
                   f"SET_CPI {cpi}: the SAMPLE at t_us {y.fields['t_us']} came early ({step} us "
                   f"after the one before it, the frame period {s.period_us:g} us), so it "
                   "closed the old cpi, yet another SAMPLE came after it before the ACK "
                   "(S8.4.cpi (a): the closing SAMPLE is the last SAMPLE before the ACK)")
    off = _off_steps(s, after, tol_us=0.5)   # exact: t_us counts whole ticks
    expect(not off, f"t_us steps {sorted(set(off))} after the ACK of SET_CPI, want "
                    f"{s.period_us:g} us")
    return ((b.fields["t_us"] - a.fields["t_us"]) % WRAP32,
            (b.fields["seq"] - a.fields["seq"]) % SEQ_MOD, (a, b))


def _legal_step(s: Session, x: Event, y: Event, dt: int, period_us: float | None = None,
                tol_us: float = 0.5) -> bool:
    """One frame period (``period_us``, the session's by default) from SAMPLE x to y within
    ``tol_us``, or k periods across k - 1 SAMPLEs the device dropped and counted in HEALTH
    (S7.5, S6.1.1)."""
    period = s.period_us if period_us is None else period_us
    k = (y.fields["seq"] - x.fields["seq"]) % SEQ_MOD
    if abs(dt - period) <= tol_us:
        return True
    if k > 1 and _dropped_between(s, x, y) < k - 1:
        return False
    return abs(dt - k * period) <= tol_us or _overran(s, x, y, dt - k * period, tol_us)


def _overrun_us(s: Session, x: Event, y: Event) -> float:
    """S6.1.2.exact: what the overrun ticks HEALTH counts between SAMPLEs x and y may add to
    the step from x to y (an overrun tick is not run and not counted towards the frame
    period; the clock still advances). The one allowance every step check uses."""
    return _dropped_between(s, x, y, "tick_overruns") * s.tick_us


def _overran(s: Session, x: Event, y: Event, extra: float, tol_us: float = 0.5) -> bool:
    """S6.1.2.exact: a step from SAMPLE x to y long by ``extra`` µs is legal when that is a
    whole number of ticks within the overrun allowance (device 10's recheck, a SET_CPI's next
    step 11 ticks at 10 a frame)."""
    ticks = round(extra / s.tick_us)
    return (ticks >= 1 and abs(extra - ticks * s.tick_us) <= tol_us
            and ticks * s.tick_us <= _overrun_us(s, x, y) + tol_us)


def _off_steps(s: Session, samples: list[Event], period_us: float | None = None,
               tol_us: float | None = None) -> list[int]:
    """The t_us steps of consecutive ``samples`` that are neither one ``period_us`` (the
    session's by default) within ``tol_us`` (a tick by default) nor k of them across k - 1
    dropped and counted SAMPLEs (S7.5)."""
    tol = s.tick_us if tol_us is None else tol_us
    return [dt for dt, a, b in zip(_steps(samples), samples, samples[1:])
            if not _legal_step(s, a, b, dt, period_us, tol)]


@check("S8.4", "cpi_order", "SET_CPI: the old cpi's SAMPLEs before its ACK, one frame period to the next")
def _cpi_order(s: Session) -> str:
    if s.minor < 4:
        raise NotApplicable(f"a 1.{s.minor} device (1.4 ordered SAMPLEs around SET_CPI's ACK)")
    old, old_hz, tick = s.info["cpi"], s.info["frame_hz"], s.info["tick_hz"]
    slow = tick // CPI_DIV if tick % CPI_DIV == 0 else old_hz
    steps = []
    try:
        if slow != old_hz:
            ans, _ = s.command(MsgType.SET_FRAME_RATE, frame_hz=slow)
            expect(ans.type is MsgType.ACK, f"SET_FRAME_RATE {slow}: {ans.type.name} {ans.fields}")
            s.info = dict(s.info, frame_hz=slow)
        values = [c for c in VALID_CPI if c != old][:CPI_TRIES - 1] + [old]
        dropped = 0
        for cpi in values:
            step, seqs, (a, b) = _cpi_step(s, cpi)
            if seqs != 1 and _gap_accounted(s, a, b):
                # the closing SAMPLE may be one the device dropped (S7.5) or the line damaged
                dropped += 1
                continue
            # the order is in the clock: a closing SAMPLE after the ACK leaves a short step
            # before it, a missing one a long step. A seq that skips while t_us steps one
            # period is S6.1.1.seq's failure, not this rule's (judged there once)
            expect(abs(step - s.period_us) < 0.5 or _overran(s, a, b, step - s.period_us),
                   f"across the ACK of SET_CPI {cpi}: seq step {seqs}, t_us step {step} us; 1.4: "
                   "the SAMPLE that closes the old cpi's interval comes right before the ACK "
                   f"and the next one frame period ({s.period_us:g} us) after it")
            steps.append(step)
    finally:
        s.info = dict(s.info, frame_hz=old_hz)
        s.command(MsgType.SET_FRAME_RATE, frame_hz=old_hz)
        s.command(MsgType.SET_CPI, cpi=old)
    if not steps:
        raise _Inconclusive(f"a SAMPLE the device dropped (counted in HEALTH) across each of "
                            f"the {dropped} ACKs")
    return (f"{len(steps)} SET_CPIs at {slow} frames/s: each ACK after the old cpi's last "
            f"SAMPLE, the next one frame period later ({sorted(set(steps))} us); {old} cpi, "
            f"{old_hz} Hz restored")


@check("S3.3", "bad_crc", "a command with a bad CRC gets NAK BAD_CRC")
def _bad_crc(s: Session) -> str:
    body = bytearray(build_body(MsgType.PING, {"tag": s.obs.next_tag(), "token": 1}))
    body[-1] ^= 0x01
    return _nak(s, cobs.encode(bytes(body)) + b"\x00", NakReason.BAD_CRC, 0, 0)


@check("S3.4", "truncated", "a body shorter than 4 bytes gets NAK FRAMING")
def _truncated(s: Session) -> str:
    return _nak(s, cobs.encode(bytes([0x11, MsgType.PING, 5])) + b"\x00", NakReason.FRAMING, 0, 0)


@check("S2.7", "framing", "invalid COBS gets NAK FRAMING")
def _framing(s: Session) -> str:
    return _nak(s, bytes.fromhex("0a112233") + b"\x00", NakReason.FRAMING, 0, 0)


@check("S5.1", "bad_version", "a command of another major version gets NAK BAD_VERSION")
def _bad_version(s: Session) -> str:
    tag = s.obs.next_tag()
    return _nak(s, _frame(0x20, MsgType.PING, bytes([tag]) + b"\0\0\0\0"),
                NakReason.BAD_VERSION, tag, MsgType.PING)


@check("S5.4", "unknown_type", "an unknown command type gets NAK UNKNOWN_TYPE")
def _unknown(s: Session) -> str:
    tag = s.obs.next_tag()
    return _nak(s, _frame(0x10, 0xF0, bytes([tag])), NakReason.UNKNOWN_TYPE, tag, 0xF0)


@check("S8.3", "bad_length", "a command of the wrong length gets NAK BAD_LENGTH")
def _bad_length(s: Session) -> str:
    tag = s.obs.next_tag()
    told = _nak(s, _frame(0x10, MsgType.PING, bytes([tag, 1, 2])), NakReason.BAD_LENGTH, tag,
                MsgType.PING)
    if s.minor < 4:
        return told
    # S5.3 (1.4): a command of the device's own minor longer than S8's length is BAD_LENGTH
    # too (device 9's M6: a device that obeyed it passed)
    # review 118's M5: a newer minor may lengthen PING (S5.3), so a device of a minor
    # newer than this document's is sent 1.4's PING, an older minor's, one byte long
    minor = min(s.minor, 4)
    tag = s.obs.next_tag()
    long = _nak(s, _frame(0x10 | minor, MsgType.PING,
                          bytes([tag]) + (0x11223344).to_bytes(4, "little") + b"\x01"),
                NakReason.BAD_LENGTH, tag, MsgType.PING)
    # review 119's M4: a well-formed command of an older minor is obeyed (S5.3): a 1.0 PING
    tag = s.obs.next_tag()
    answers, _, _ = s.obs.probe(_frame(0x10, MsgType.PING, bytes([tag])
                                       + (0x55667788).to_bytes(4, "little")))
    mine = [a for a in answers if a.fields["tag"] == tag]
    expect(len(mine) == 1 and mine[0].type is MsgType.ACK and _echoed(s, mine[0], 0x55667788),
           f"a well-formed 1.0 PING (tag {tag}): answers {[(a.type.name, a.fields) for a in answers]}"
           "; S5.3: a command of an older minor with S8's length is obeyed, its ACK echoing "
           "the token")
    return (f"1.0 PING of 3 bytes: {told}; 1.{minor} PING of 6 bytes: {long}; a 1.0 PING of "
            "S8's length ACKed")


@check("S2.8", "glued", "a command glued to noise is answered after the noise's NAK")
def _glued(s: Session) -> str:
    if s.minor < 4:
        raise NotApplicable(f"a 1.{s.minor} device (1.4 made the device's search exact)")
    tag = s.obs.next_tag()
    token = 0x11223344       # no zero byte: the frame's COBS code byte is >= 2 (S2.8's filter)
    noise = b"\x55\x66\x77"
    answers, _, _ = s.obs.probe(noise + _frame(0x10 | min(s.minor, 4), MsgType.PING, bytes([tag])
                                               + token.to_bytes(4, "little")))
    mine = [a for a in answers if a.fields["tag"] == tag]
    expect(len(mine) == 1 and mine[0].type is MsgType.ACK and _echoed(s, mine[0], token),
           f"a PING (tag {tag}) glued to 3 bytes of noise: answers "
           f"{[(a.type.name, a.fields) for a in answers]}; S2.8: the noise gets its NAK, the "
           "PING its ACK (no command glued to noise is lost)")
    first = answers.index(mine[0])
    expect(first == 1 and answers[0].type is MsgType.NAK,
           f"answers {[(a.type.name, a.fields) for a in answers]}: S2.8 wants the noise's NAK, "
           "then the PING's ACK")
    return (f"3 noise bytes glued to a PING: NAK {NakReason(answers[0].fields['reason']).name}, "
            "then the PING's ACK with its token")


@check("S8.3", "oversize", "a frame longer than the command buffer gets NAK OVERSIZE")
def _oversize(s: Session) -> str:
    # S8.3 (1.4): a command buffer holds 16 .. 255 bytes, so 300 are OVERSIZE at every 1.4
    # device; an older minor set no upper bound (device 11's 600-byte buffer answered FRAMING)
    if s.minor < 4:
        answers, _, _ = s.obs.probe(b"\x55" * 300 + b"\x00")
        expect(len(answers) == 1 and answers[0].type is MsgType.NAK,
               f"{[(a.type.name, a.fields) for a in answers]} to one 300-byte run (want one NAK)")
        if answers[0].fields["reason"] != NakReason.OVERSIZE:
            raise NotApplicable(f"NAK reason {answers[0].fields['reason']} to a 300-byte run: a "
                                f"1.{s.minor} device's command buffer may hold it")
        return "NAK OVERSIZE, the only answer"
    # S2.8 (1.4, device 11's nak_at_overflow): answered "at its delimiter (not when the buffer
    # overflows)": the run first, then a wait, then its 0x00
    start = s.obs.mark()
    s.obs.write(b"\x55" * 300)
    s.obs.wait_device_time(max(OVERSIZE_WAIT_US, 2 * s.period_us))
    early = [e for e in s.obs.events(start) if e.ok and e.type in (MsgType.ACK, MsgType.NAK)]
    expect(not early, f"{[(a.type.name, a.fields) for a in early]} to a 300-byte run before "
                      "its delimiter was sent (S2.8: a run is answered at its delimiter)")
    return _nak(s, b"\x00", NakReason.OVERSIZE, 0, 0) + ", at the run's delimiter"


GARBAGE_POLLS = 8            # S6.1.8.garbage_resynced: GET_INFOs over its window
OVERSIZE_WAIT_US = 200_000   # S8.3.oversize: device time between a long run and its 0x00
GARBAGE_FRAMES = 20
NAK_WIRE_BYTES = 9    # S7.5: a NAK's 7 body bytes, its COBS byte and delimiter


def _garbage() -> bytes:
    return b"".join(bytes((0x5A + 7 * k + j) % 255 + 1 for j in range(10)) + b"\x00"
                    for k in range(GARBAGE_FRAMES))


@check("S8.1", "garbage_naks", "one NAK per garbage frame; every NAK counted in bad_commands")
def _garbage_naks(s: Session) -> str:
    h1, _ = s.health()
    answers, start, end = s.obs.probe(_garbage())
    h2, j = s.health()
    naks = [a for a in answers if a.type is MsgType.NAK]
    # S7.5 (1.4, device 10's Q7): 20 frames at once are beyond the reserve of two commands'
    # answers, so a NAK may be dropped whole, its 9 wire bytes counted in tx_bytes_dropped
    missing = GARBAGE_FRAMES - len(naks)
    dropped = (h2.get("tx_bytes_dropped", 0) - h1.get("tx_bytes_dropped", 0)) % WRAP32
    # S8.1 (1.4): no SET_CPI waits here, so every rejected frame is answered: its NAK queued,
    # or dropped whole where it does not fit, its bytes counted (review 69's Q2: leaving a
    # frame unanswered is legal only while the device cannot hold it behind a SET_CPI)
    expect(len(answers) == len(naks) and 0 <= missing and missing * NAK_WIRE_BYTES <= dropped,
           f"{len(naks)} NAKs and {len(answers) - len(naks)} ACKs to {GARBAGE_FRAMES} garbage "
           f"frames before the next PING's ACK, tx_bytes_dropped +{dropped} (a dropped NAK: "
           f"{NAK_WIRE_BYTES} bytes, S7.5)")
    if missing and s.minor >= 4:
        # review 141's M5: the growth split exactly (S10.1), x >= the NAKs missing: a SAMPLE's
        # or HEALTH's bytes dropped meanwhile cannot stand for them
        sample_wire, health_wire = _wire_sizes(s)
        samples = (h2["frames_dropped"] - h1["frames_dropped"]) % WRAP32
        healths = int(((h2["t_us"] - h1["t_us"]) % WRAP32) / HEALTH_PERIOD_US) + 2
        fits = _split_exists(dropped, samples,
                             range(missing, min(dropped // NAK_WIRE_BYTES, missing + 2) + 1),
                             range(healths + 1), sample_wire, health_wire)
        expect(fits, f"{missing} NAKs to the {GARBAGE_FRAMES} garbage frames missing, but "
                     f"tx_bytes_dropped +{dropped} is no sum of x >= {missing} NAKs' "
                     f"{NAK_WIRE_BYTES} bytes, a <= {samples} SAMPLEs' {sample_wire} and the "
                     f"periodic HEALTHs' {health_wire} (S6.3: the wire bytes of the frames "
                     "dropped)")
    # S8.4: every rejected frame increments bad_commands, its NAK queued or dropped; between
    # the two HEALTHs only these NAKs
    all_naks = len(s.obs.ok(MsgType.NAK, start, j))
    moved = (h2["bad_commands"] - h1["bad_commands"]) % WRAP32
    expect(moved == all_naks + missing,
           f"bad_commands moved by {moved} while {all_naks + missing} frames were rejected "
           f"({all_naks} NAKs seen" + (f", {missing} dropped" if missing else "") + ")")
    reasons = sorted({NakReason(a.fields["reason"]).name for a in naks})
    return (f"{GARBAGE_FRAMES} garbage frames: {len(naks)} NAKs ({', '.join(reasons)})"
            + (f", {missing} dropped and counted (tx_bytes_dropped +{dropped})" if missing else "")
            + f", bad_commands +{moved}")


@check("S8.2", "sampling_on", "sampling never stops while the device rejects garbage")
def _garbage_stream(s: Session) -> str:
    start = s.obs.fence() + 1
    s.obs.write(_garbage())
    # 0.3 s, or 5 frame periods at a low frame_hz: the window holds its 5 or more SAMPLEs
    # after the SAMPLE it counts from, of which 4 (3 steps) must come (at 10 frames/s, 0.3 s
    # held exactly 3: device 10's 2.3)
    window_us = max(300_000, 5 * s.period_us)
    end = s.obs.wait_device_time(int(window_us), start)
    s.used.append((start - 1, end))
    smp = s.obs.ok(MsgType.SAMPLE, start - 1, end)
    base = s.obs.ok(MsgType.SAMPLE, max(0, start - 200), start - 1)[-1:]
    if base and smp and (smp[0].fields["seq"] - base[0].fields["seq"]) % SEQ_MOD < SEQ_MOD // 2:
        smp = base + smp     # counted from the newest SAMPLE before the garbage
    if len(_same_boot_runs(s, smp)) > 1:
        # a reboot in the window (the CI run of 7298548 under load: the virtual rig's reset
        # fell in it): seq and t_us restart, so steps across it say nothing of sampling;
        # the boot is S6.2.1.boot_info's to judge
        raise _Inconclusive("a reboot in the window (S6.2.4): the SAMPLE steps across it are "
                            "not sampling's; rerun to judge it")
    gaps = _steps(smp)
    # the SAMPLEs produced, by seq: the garbage's NAKs may make a device on a slow line drop
    # SAMPLEs and count them (S7.5, device 11's 9600-baud b33; a gap no counter accounts for
    # is S6.1.1.seq's to judge)
    produced = sum((b.fields["seq"] - a.fields["seq"]) % SEQ_MOD for a, b in zip(smp, smp[1:]))
    # S8.2 (review 16's M3): ticks that overran (counted in HEALTH) shorten the window's grid
    over = (round(_overrun_us(s, smp[0], smp[-1]) / s.tick_us)
            if produced < 3 and len(smp) >= 2 else 0)
    need = min(3, max(0, int((window_us - over * s.tick_us) // s.period_us) - 1))
    expect(produced >= need, f"{len(smp)} SAMPLEs ({produced} seq steps) in "
                             f"{window_us / 1e6:g} s of device time after "
                              f"the garbage (frame period {s.period_us:g} us"
                              + (f", {over} ticks overran" if over else "") + ")")
    # a step longer than its seq step's frame periods (plus a tick, plus the overrun ticks
    # HEALTH counted: S6.1.2.exact) is a pause
    late = [g for g, a, b in zip(gaps, smp, smp[1:])
            if g > ((b.fields["seq"] - a.fields["seq"]) % SEQ_MOD) * s.period_us
            + max(s.tick_us, _overrun_us(s, a, b))]
    expect(not late, f"the stream paused while garbage came in: t_us steps {late[:3]} "
                     f"(frame period {s.period_us:g} us)")
    # the seq steps stand for SAMPLEs produced: a gap that neither HEALTH's frames_dropped
    # nor damage on the line accounts for (a SAMPLE lost uncounted, or a seq that went on
    # while sampling paused) breaks S6.1.1 / S7.5, and S6.1.1.seq judges every SAMPLE of the
    # log, these included (device 11's drop_uncounted)
    s.obs.fence()   # the NAKs are not left for the next check
    return (f"{len(smp)} SAMPLEs in {window_us / 1e6:g} s of device time while "
            f"{GARBAGE_FRAMES} garbage frames "
            f"went in, t_us steps <= {max(gaps)} us")


# ---- the stream ------------------------------------------------------------------------------

FAULT_WATCH_US = 100_000    # the stream window is waited for in steps of this device time


def _watched_window(s: Session, us: float) -> Window:
    """``Session.window`` over ``us`` of device time, in steps, asking GET_INFO when a sensor
    faults (``_ask_on_fault``)."""
    start = s.obs.fence() + 1
    end, waited, seen_ok, asked = start, 0.0, set(), set()
    while waited < us:
        step = min(FAULT_WATCH_US, us - waited)
        was, end = end, s.obs.wait_device_time(int(step), end)
        waited += step
        if _ask_on_fault(s, was, end, seen_ok, asked):
            end = s.obs.mark()      # the answer's wait is in the window too
    s.used.append((start, end))
    return Window(start, end, s.obs.ok(MsgType.SAMPLE, start, end))


def _stream(s: Session) -> Window:
    if s.stream is None:
        s.stream = _watched_window(s, s.seconds * 1e6)
    else:
        s.used.append((s.stream.start, s.stream.end))
    w = s.stream
    if len(w.samples) < 3:
        raise _Fail(f"only {len(w.samples)} SAMPLEs in {s.seconds:g} s of device time")
    return w


def _every_sample(s: Session, w: Window) -> list[Event]:
    """The window's SAMPLEs, those of another ``n`` too (S6.1.5: the device numbered and
    sent them; ``Window.samples`` holds only the stream's n)."""
    return [e for e in s.obs.events(w.start, w.end) if e.ok and e.type is MsgType.SAMPLE]


@check("S6.1.1", "seq", "SAMPLE seq increments by 1 mod 2^16")
def _seq(s: Session) -> str:
    # every SAMPLE the log holds up to the stream window's end, not the window's alone: the
    # commands' and the garbage's stretches too, where a device's transmit buffer fills
    # (device 11's drop_uncounted lost SAMPLEs uncounted only while the garbage's NAKs filled
    # its line); the device's seq counts a SAMPLE of another n
    smp = _every_sample(s, Window(0, _stream(s).end, []))
    runs = _same_boot_runs(s, smp)
    where = s.derived("log_index", _log_index)[0]
    dropped = 0
    for run in runs:   # a reboot restarts seq (S6.2.4): judged within each boot
        for a, b in zip(run, run[1:]):
            sa, sb = a.fields["seq"], b.fields["seq"]
            if (sb - sa) % SEQ_MOD == 1:
                continue
            # a duplicate or a step back: 65535 missing or more; frames lost to damage
            # (S3.2.crc judges the damage), as many as its bytes held
            missing, hidden = _gap_hidden(s, a, b)
            if _gap_accounted(s, a, b):
                # S6.1.1, S7.5: the rest the device dropped, counted in HEALTH
                dropped += max(0, missing - hidden)
                continue
            ia, ib = where[id(a)], where[id(b)]
            why = (f"; the {len(s.obs.damaged(ia + 1, ib))} damaged frame(s) between could "
                   f"hold {hidden} SAMPLE(s) of {a.length + 1} bytes at most (S10.1)"
                   if hidden else "")
            raise _Certain(f"saw {sa} -> {sb}, {missing} SAMPLE(s) missing that no HEALTH "
                           f"counts as dropped{why}")
    starts = _seq_starts(s)
    return (f"{len(smp)} SAMPLEs, seq {smp[0].fields['seq']} -> {smp[-1].fields['seq']}, "
            + (f"{dropped} dropped by the device (HEALTH frames_dropped)" if dropped else "no gap")
            + (f", {len(runs)} boots" if len(runs) > 1 else "")
            + (f"; {starts} boot(s) after their BOOT INFO from seq 0" if starts else ""))


def _boot_infos(s: Session) -> list[tuple[int, int]]:
    """(log index of a 1.4 BOOT INFO, log index of the first SAMPLE of the stream's n after
    it) for each BOOT INFO with such a SAMPLE and no other BOOT INFO between (judged from
    that one): an INFO of `info_kind` 0 that is not the next frame after a GET_INFO's ACK
    (an answer with the wrong kind is S6.2.1.answer_info's)."""
    log = s.obs.log
    out = []
    for k, x in enumerate(log):
        e = x.event
        if not (e.ok and e.type is MsgType.INFO and e.fields.get("info_kind") == 0
                and _minor(e) >= 4) or _is_ack(_prev_ok(s, k), MsgType.GET_INFO):
            continue
        j = next((j for j in range(k + 1, len(log)) if log[j].event.ok
                  and log[j].event.type is MsgType.SAMPLE and not log[j].event.other_n), None)
        if j is not None and not any(y.event.ok and y.event.type is MsgType.INFO
                                     and y.event.fields.get("info_kind") == 0
                                     for y in log[k + 1:j]):
            out.append((k, j))
    return out


def _seq_starts(s: Session) -> int:
    """S6.1.1: "seq starts at 0 after a device reset" (device 10's seq_start_1: every boot
    from seq 1, over a link that cannot lose bytes). Judged at 1.4 (an INFO of info_kind 0
    is a BOOT INFO whatever the seq after it; before 1.4 a boot INFO is found by that seq 0):
    the first SAMPLE after each BOOT INFO in the log has seq 0, unless frames between were
    damaged or the boot's HEALTH counts that many SAMPLEs dropped (S7.5). The boots seen."""
    if s.minor < 4:
        return 0
    log = s.obs.log
    seen = 0
    for k, j in s.derived("boot_infos", _boot_infos):
        e, f = log[k].event, log[j].event
        seq = f.fields["seq"]
        last = next((y.event for y in reversed(log[:k]) if y.event.ok
                     and y.event.type is MsgType.SAMPLE and not y.event.other_n), None)
        if seq and last is not None and _continues(last, f):
            continue     # no reset came (the stream goes on): S6.2.1.boot_info's, not a seq start
        # review 107's H1: damage accounts for as many SAMPLEs as its bytes held
        hidden = _damage_holds(s, k, j, f.length + 1)
        if seq > hidden and _dropped_between(s, e, f) < seq - hidden:
            raise _Certain(f"the first SAMPLE after a BOOT INFO has seq {seq} (t_us "
                           f"{f.fields['t_us']}): seq starts at 0 after a device reset, and "
                           f"the damaged frames between could hold {hidden} SAMPLE(s), the "
                           "rest not counted dropped")
        seen += 1
    return seen


def _log_index(s: Session) -> tuple[dict[int, int], list[tuple[int, Event]]]:
    """Each logged event's log index (by identity), and the logged HEALTHs with theirs."""
    log = s.obs.log
    return ({id(x.event): k for k, x in enumerate(log)},
            [(k, x.event) for k, x in enumerate(log) if x.event.ok and x.event.type is MsgType.HEALTH])


def _dropped_between(s: Session, a: Event, b: Event, counter: str = "frames_dropped",
                     ask: bool = True) -> int:
    """SAMPLEs the device says it dropped around the gap a -> b: the ``counter`` increase
    from the last HEALTH before ``a`` to the first after ``b`` of the same boot (for
    tick_overruns by t_us, S7.6), asking GET_HEALTH when none came after (``ask``; else 0:
    nothing shown); WRAP32 (taken as accounted for) when a RESET_COUNTERS lies between."""
    where, healths = s.derived("log_index", _log_index)
    ia, ib = where[id(a)], where[id(b)]
    boots = _boots(s).of
    hs = [(k, h) for k, h in healths if boots[k] == boots[ia]]
    if counter != "tick_overruns":
        # review 80's H1: a late HEALTH queued before ``a`` may already count a SAMPLE of the
        # gap (dropped while ``a`` waited to be queued, S7.5); one before the SAMPLE before
        # ``a`` cannot (at most one SAMPLE waits), so the base is taken before that one
        log = s.obs.log
        pa = next((k for k in range(ia - 1, -1, -1) if boots[k] == boots[ia]
                   and log[k].event.ok and log[k].event.type is MsgType.SAMPLE), -1)
        before = [(k, h.fields[counter]) for k, h in hs if k < max(pa, 0)] if pa >= 0 else []
        after = [(k, h.fields[counter]) for k, h in hs if k > ib]
    else:
        # S7.6 (review 69's Q1): a periodic HEALTH's ticks and tick_overruns are its due
        # tick's, and a late main loop may queue a SAMPLE of a later tick before it: bracket
        # by t_us (the due tick), not by stream order, for this counter
        ta, tb = a.fields["t_us"], b.fields["t_us"]
        before = sorted(((k, h) for k, h in hs if (ta - h.fields["t_us"]) % WRAP32 < WRAP32 // 2),
                        key=lambda kh: (kh[1].fields["t_us"] - ta) % WRAP32)
        after = sorted(((k, h) for k, h in hs if (h.fields["t_us"] - tb) % WRAP32 < WRAP32 // 2),
                       key=lambda kh: (kh[1].fields["t_us"] - tb) % WRAP32)
        before = [(k, h.fields[counter]) for k, h in before]
        after = [(k, h.fields[counter]) for k, h in after]
    if not after:       # none yet: ask (its HEALTH counts the same, S6.3)
        if not ask:
            return 0
        fields, j = s.health()
        after = [(j, fields[counter])]
    # none before: the count since the boot (or the reset) bounds the gap's
    (k0, c0), (k1, c1) = before[-1] if before else (-1, 0), after[0]
    reset = s.counters_reset_at
    if (counter != "tick_overruns" and reset is not None and k0 < reset < pa
            and not any(_is_ack(x.event, MsgType.RESET_COUNTERS) for x in log[reset + 1:k1])):
        # review 111's F2: RESET_COUNTERS (its ACK) before the SAMPLE before ``a``: every
        # SAMPLE of the gap was dropped after it, so counted from 0 in the HEALTH after
        k0, c0 = reset, 0
    if reset is not None and k0 < reset < k1:
        # review 69's Q6: the counters restarted between, so no HEALTH shows the gap's
        # count: not judged (taken as accounted for), where 0 would FAIL a legal drop
        return WRAP32
    return (c1 - c0) % WRAP32


@check("S7.4", "spacing", "t_us of consecutive SAMPLEs differs by 10^6/frame_hz within a tick")
def _t_us(s: Session) -> str:
    gaps, bad = [], []
    # 1.4: exactly (S6.1.2.exact: t_us = ticks x tick); older minors: within a tick
    tol = 0.5 if s.minor >= 4 else s.tick_us
    long_steps = []     # (a, b, overrun ticks) of steps seq one apart
    every_step = []     # (a, b, overrun ticks or None: a gap not judged) of every step
    for run in _same_boot_runs(s, _stream(s).samples):
        for a, b in zip(run, run[1:]):
            g = (b.fields["t_us"] - a.fields["t_us"]) % WRAP32
            k = (b.fields["seq"] - a.fields["seq"]) % SEQ_MOD   # SAMPLEs lost between: k > 1
            gaps.append(g)
            if k > 1 and not _gap_accounted(s, a, b):
                every_step.append((a, b, None))
                continue   # a seq gap no counter or damage accounts for: S6.1.1.seq's, once
            late = g - k * s.period_us
            every_step.append((a, b, max(0, round(late / s.tick_us))))
            if k == 1 and late >= s.tick_us - 0.5:
                long_steps.append((a, b, round(late / s.tick_us)))
            # S6.1.2.exact: an overrun tick moves the SAMPLEs after it, by whole ticks at 1.4
            if abs(late) > tol and not (_overran(s, a, b, late) if s.minor >= 4
                                        else 0 < late <= _overrun_us(s, a, b) + 0.5):
                bad.append((g, k))
    expect(gaps, "no two SAMPLEs of one boot")
    expect(not bad, f"{len(bad)} t_us steps off by more than {tol:g} us, e.g. "
                    + ", ".join(f"{g} us over {k} seq step(s)" for g, k in bad[:3])
                    + f" (want {s.period_us:g} us a seq step"
                    + (", exactly: S6.1.2.exact)" if s.minor >= 4 else ")"))
    if s.minor >= 4:
        over = (_overruns_summed(s, long_steps) or _overrun_burst(s, long_steps)
                or _overruns_claimed(s, every_step))
        expect(not over, over)
    off = _off_grid(s, _stream(s)) if s.minor >= 4 else []
    expect(not off, f"{len(off)} SAMPLEs off the HEALTHs' tick grid, e.g. " + ", ".join(off[:2])
                    + " (S6.1.2.exact: every t_us is a whole number of ticks)")
    return f"{len(gaps)} spacings in [{min(gaps)}, {max(gaps)}] us, declared {s.period_us:g} us" \
        + (", each exact and on the tick grid" if s.minor >= 4 else "")


def _overruns_summed(s: Session, steps: list[tuple[Event, Event, int]]) -> str:
    """S6.1.2.exact (1.4, review 93's M6): the overrun ticks of the SAMPLE steps (seq one
    apart) that lie between two HEALTHs' `t_us` of one boot, no RESET_COUNTERS between,
    summed, are at most those HEALTHs' `tick_overruns` growth (a HEALTH's counters are its
    tick's, S7.6, and a step's overrun ticks lie between its SAMPLEs' ticks). '' when they
    are, else what is wrong."""
    if not steps:
        return ""
    where = s.derived("log_index", _log_index)[0]
    boots = _boots(s).of
    runs = s.derived("health_runs", _health_runs)[0]
    for run in runs:
        for (j1, h1), (j2, h2) in zip(run, run[1:]):
            t1, t2 = h1.fields["t_us"], h2.fields["t_us"]
            span = (t2 - t1) % WRAP32
            if span >= WRAP32 // 2:
                continue
            inside = [o for a, b, o in steps if boots[where[id(a)]] == boots[j1]
                      and (a.fields["t_us"] - t1) % WRAP32 <= span
                      and (b.fields["t_us"] - t1) % WRAP32 <= span
                      and (a.fields["t_us"] - t1) % WRAP32 <= (b.fields["t_us"] - t1) % WRAP32]
            grew = (h2.fields["tick_overruns"] - h1.fields["tick_overruns"]) % WRAP32
            if sum(inside) > grew:
                return (f"{len(inside)} SAMPLE steps between two HEALTHs (t_us {t1} -> {t2}) "
                        f"are long by {sum(inside)} ticks together, but tick_overruns grew by "
                        f"{grew} (S6.1.2.exact: a step is long only by the overrun ticks HEALTH "
                        "counts; the steps summed)")
    return ""


def _overruns_claimed(s: Session, steps: list[tuple[Event, Event, int | None]]) -> str:
    """S6.3 `tick_overruns`, S6.1.2.exact (1.4, review 115's H1): an overrun tick moves the
    SAMPLEs after it, so the `tick_overruns` growth between two HEALTHs of one boot (no
    RESET_COUNTERS between) is at most the overrun ticks of the SAMPLE steps that overlap
    their span (every overrun tick they count lies between the first's tick and the
    second's, inside a step), when logged steps cover the span; and a HEALTH of a boot seen
    from its start, no RESET_COUNTERS before it, counts at most S6.1.2.exact's
    ceil(T / W) floor(W / 100) in its T = ticks + tick_overruns. A device that moves clock
    ticks from `ticks` to `tick_overruns` (t_us = (ticks + tick_overruns) x tick still
    holds) would widen every bound that allows for overruns. '' when none breaks it."""
    where = s.derived("log_index", _log_index)[0]
    boots = _boots(s).of
    runs = s.derived("health_runs", _health_runs)[0]

    def rel(t: int, t1: int) -> int:
        return (t - t1 + (1 << 31)) % WRAP32 - (1 << 31)
    for run in runs:
        for (j1, h1), (j2, h2) in zip(run, run[1:]):
            t1, t2 = h1.fields["t_us"], h2.fields["t_us"]
            span = rel(t2, t1)
            if span <= 0:
                continue
            over = [(a, b, o) for a, b, o in steps if boots[where[id(a)]] == boots[j1]
                    and rel(a.fields["t_us"], t1) < span and rel(b.fields["t_us"], t1) > 0]
            if (not over or any(o is None for _a, _b, o in over)
                    or rel(over[0][0].fields["t_us"], t1) > 0
                    or rel(over[-1][1].fields["t_us"], t1) < span):
                continue    # the span is not covered by judged steps
            shown = sum(o for _a, _b, o in over)
            grew = (h2.fields["tick_overruns"] - h1.fields["tick_overruns"]) % WRAP32
            if grew > shown:
                return (f"tick_overruns grew by {grew} between two HEALTHs (t_us {t1} -> {t2}), "
                        f"but the {len(over)} SAMPLE steps over them are long by {shown} ticks "
                        "only (S6.3: an overrun tick is a tick not run, and it moves every later "
                        "SAMPLE by a tick, S6.1.2.exact)")
    w = max(s.info["tick_hz"], 100)
    began = {b for _at, k0 in s.derived("boot_infos", _boot_infos) for b in [boots[k0]]}
    reset = s.counters_reset_at
    for j, h in s.derived("log_index", _log_index)[1]:
        if boots[j] not in began or (reset is not None and reset < j):
            continue
        f = h.fields
        most = -(-(f["ticks"] + f["tick_overruns"]) // w) * (w // 100)
        if f["tick_overruns"] > most:
            return (f"a HEALTH at t_us {f['t_us']} counts {f['tick_overruns']} overrun ticks "
                    f"in the {f['ticks'] + f['tick_overruns']} ticks since its boot: more than "
                    f"S6.1.2.exact's {w // 100} in every {w} ({most})")
    return ""


def _overrun_burst(s: Session, steps: list[tuple[Event, Event, int]]) -> str:
    """S6.1.2.exact (1.4, review 105's M8): at most floor(W / 100) overrun ticks in every
    stretch of W = max(tick_hz, 100) consecutive ticks; the overrun ticks of the steps (seq
    one apart) that lie inside one such stretch, summed, show a burst the mean hides. ''
    when none breaks it, else what does."""
    hz = s.info["tick_hz"]
    w = max(hz, 100)
    allowed = w // 100
    w_us = w * s.tick_us
    for a, _b, _o in steps:
        t0 = a.fields["t_us"]
        inside = [o for x, y, o in steps if (x.fields["t_us"] - t0) % WRAP32 < WRAP32 // 2
                  and (y.fields["t_us"] - t0) % WRAP32 <= w_us]
        if sum(inside) > allowed:
            return (f"{sum(inside)} overrun ticks in the {len(inside)} long SAMPLE steps within "
                    f"{w} ticks from t_us {t0}: more than the {allowed} S6.1.2.exact allows in "
                    f"any {w} consecutive ticks")
    return ""


def _off_grid(s: Session, w: Window) -> list[str]:
    """S6.1.2.exact (1.4): the SAMPLE before each HEALTH of the window, and the one after it,
    of the same boot, lie a whole number of ticks from it (both count whole ticks; a
    difference needs no epoch, so a joined stream is judged too: device 9's M2)."""
    boots = _boots(s).of
    log = s.obs.log
    told = []
    for j in range(w.start, w.end):
        h = log[j].event
        if not (h.ok and h.type is MsgType.HEALTH):
            continue
        near = [k for k in (_near_sample(s, j, -1), _near_sample(s, j, 1))
                if k is not None and boots[k] == boots[j]]
        for k in near:
            e = log[k].event
            d = (e.fields["t_us"] - h.fields["t_us"] + WRAP32 // 2) % WRAP32 - WRAP32 // 2
            if abs(d / s.tick_us - round(d / s.tick_us)) * s.tick_us >= 0.5:
                told.append(f"SAMPLE seq {e.fields['seq']} t_us {e.fields['t_us']}, HEALTH t_us "
                            f"{h.fields['t_us']}: {d} us apart, not k x {s.tick_us:g}")
    return told


def _near_sample(s: Session, j: int, way: int, reach: int = 50) -> int | None:
    """Log index of the nearest decoded SAMPLE before (``way`` -1) or after (1) index ``j``."""
    log = s.obs.log
    k = j + way
    while 0 <= k < len(log) and abs(k - j) <= reach:
        if log[k].event.ok and log[k].event.type is MsgType.SAMPLE:
            return k
        k += way
    return None


def _overrun_allowance(ticks: int, tick_hz: int) -> int:
    """Overrun ticks allowed among ``ticks`` ticks when no HEALTH counts them: S6.1.2.exact's
    1 % in every max(tick_hz, 100) ticks, taken as 1 % of them rounded up plus
    max(tick_hz, 100) / 100 (S7.2.boot_tick's o, SET_CPI's bound in cpi_overrun_us)."""
    return -(-ticks // 100) + max(tick_hz, 100) // 100


@check("S7.2", "boot_tick", "a boot's seq 0 comes by tick tick_hz + 12 + r + a frame period")
def _boot_tick(s: Session) -> str:
    """S7.2 (1.4, a spec review's M5: nothing bounded the boot hold): B <= tick_hz + 12 +
    resync_skip_ticks, plus 3 per SET_CPI applied before B, so seq 0's t_us is at most
    (that + tick_hz / frame_hz) tick periods; judged on every BOOT INFO of 1.4 or later
    whose next SAMPLE is seq 0, with the BOOT INFO's own rates (a SET_FRAME_RATE ACKed
    between: the slower rate's frame period)."""
    if s.minor < 4:
        raise NotApplicable(f"protocol 1.{s.minor}: no bound on the boot tick before 1.4")
    log = s.obs.log
    judged, latest = 0, 0.0
    for k, j in s.derived("boot_infos", _boot_infos):
        e, f = log[k].event, log[j].event
        if f.fields["seq"] or any(y.event.ok and y.event.type is MsgType.INFO
                                  for y in log[k + 1:j]):
            continue     # seq 0 lost, or an (answer) INFO before the stream: not judged
        info = e.fields
        tick_hz, frames = info["tick_hz"], [info["frame_hz"]]
        if not tick_hz or not info["frame_hz"]:
            continue     # S6.2.fields judges these
        frames += [y.event.fields["value"] for y in log[k + 1:j]
                   if _asked(s, y.event, MsgType.SET_FRAME_RATE) and y.event.fields["value"]]
        # SET_CPIs applied in the boot init are ACKed at once, before the BOOT INFO
        back = next((i for i in range(k - 1, -1, -1) if log[i].event.ok
                     and log[i].event.type is MsgType.SAMPLE), -1)
        cpis = sum(1 for y in log[back + 1:k] if _asked(s, y.event, MsgType.SET_CPI))
        r = info.get("resync_skip_ticks", 0)
        if info.get("wiring") == Wiring.CLOCK_PER_SENSOR:
            # S7.2 (1.4, review 99's L2): with wiring 2 a resync at the boot probe may hold
            # every line, up to floor(tick_hz / 10) ticks (S6.1.8 (5)), where INFO says 0
            r = info["tick_hz"] // 10
        # seq 0 a frame period after B, or (a SET_FRAME_RATE applied between, review 66's M2)
        # a new period after its command tick, which is less than the old period after B:
        # every period of the rates in effect before seq 0, summed
        bound_ticks = tick_hz + 12 + r + 3 * cpis + sum(-(-tick_hz // v) for v in frames)
        # o, the overrun ticks before seq 0 (each moves the clock a tick): the boot's first
        # HEALTH counts them and more (its counters start at 0 at the boot); with none seen
        # before a RESET_COUNTERS, S6.1.2.exact's 1 % in every max(tick_hz, 100) ticks
        # review 115's H1: never more than S6.1.2.exact allows in those ticks, whatever the
        # HEALTH claims (a device that moves clock ticks into tick_overruns)
        most = over = _overrun_allowance(bound_ticks, tick_hz)
        for y in log[j + 1:]:
            g = y.event
            if not g.ok:
                continue
            if g.type is MsgType.HEALTH:
                over = min(most, g.fields["tick_overruns"])
            if g.type is MsgType.HEALTH or (g.type is MsgType.INFO and g.fields.get(
                    "info_kind") == 0) or _is_ack(g, MsgType.RESET_COUNTERS):
                break   # the boot's first HEALTH, or the next boot / a reset before one
        bound_ticks += over
        bound_us = bound_ticks * 1e6 / tick_hz
        judged += 1
        latest = max(latest, f.fields["t_us"] / 1e6)
        if f.fields["t_us"] > bound_us + 0.5:
            s.used.append((k, j + 1))
            raise _Fail(f"seq 0 after a BOOT INFO at t_us {f.fields['t_us']}, later than "
                        f"{bound_us:.0f} us: the boot tick B is at most tick_hz + 12 + "
                        f"resync_skip_ticks ({tick_hz} + 12 + {r})"
                        + (f" + 3 x {cpis} SET_CPIs" if cpis else "")
                        + f" ticks that run after the reset, seq 0 a frame period after it, "
                        f"{over} overrun ticks allowed)")
    if not judged:
        raise NotApplicable("no BOOT INFO followed by its seq 0 in the log")
    return f"{judged} boot(s): seq 0 at t_us <= {latest:.3f} s, within B's bound"


def _boot_tick_by_ticks(s: Session, k0: int) -> str | None:
    """S7.2, S7.6 (1.4, review 93's M1 and M2): in the boot of the BOOT INFO at log index
    ``k0``, `seq` 0 is at run tick *B* + F (F = tick_hz / frame_hz) and the first periodic
    HEALTH (one dropped: a later one) at run tick *B* + m tick_hz; on the clock (t_us /
    tick, every tick counted) the HEALTH is later than `seq` 0 by m tick_hz - F plus the
    overrun ticks between them, at most its `tick_overruns`. So (the HEALTH's clock tick -
    seq 0's + F) mod tick_hz lies in 0 .. `tick_overruns` (one clock on both sides: an error
    of the epoch, t_us against `ticks`, is S6.1.2.epoch's alone). '' when it does, what is
    wrong when not, None when it cannot be judged (no `seq` 0 or HEALTH logged, a
    RESET_COUNTERS or SET_CPI ACK before that HEALTH, a SET_FRAME_RATE ACK before `seq` 0,
    `seq` 0 not the boot's first SAMPLE, a damaged frame on a link that may damage bytes)."""
    log, boots = s.obs.log, _boots(s)
    info = log[k0].event.fields
    hz, frame_hz = info["tick_hz"], info["frame_hz"]
    seq0 = health = prev = None
    for k in range(k0 + 1, len(log)):
        e = log[k].event
        if boots.of[k] != boots.of[k0]:
            break
        if not e.ok:
            if s.byte_exact:
                continue
            return None     # a damaged frame: an ACK it may have been
        if _is_ack(e, MsgType.RESET_COUNTERS) and health is None:
            return None
        if _asked(s, e, MsgType.SET_CPI) and health is None:
            return None     # its closing SAMPLE may be seq 0, early (S8.4.cpi (c))
        if _asked(s, e, MsgType.SET_FRAME_RATE) and seq0 is None:
            # review 96's H1: applied at any tick from B to seq 0's, its phase from there
            # (S8.4), which the wire does not show
            return None
        if e.type is MsgType.SAMPLE and not e.other_n and seq0 is None:
            if e.fields["seq"] != 0:
                return None
            seq0 = e
        if e.type is MsgType.HEALTH and health is None and not _acks_get_health(prev, s):
            health = e
        if is_device_frame(e.type) and not e.other_n:
            prev = e
        if seq0 is not None and health is not None:
            break
    if seq0 is None or health is None or not frame_hz or hz % frame_hz:
        return None
    f = health.fields
    if f["tick_overruns"] >= hz - 1:
        return None
    ahead = (f["t_us"] - seq0.fields["t_us"]) % WRAP32
    if ahead >= WRAP32 // 2:
        return None     # the HEALTH before seq 0 on the clock: not this rule's to judge
    r = (round(ahead * hz / 1_000_000) + hz // frame_hz) % hz
    if r <= f["tick_overruns"]:
        return ""
    return (f"in the boot of the BOOT INFO at log index {k0}: seq 0 at t_us {seq0.fields['t_us']}"
            f" ({hz // frame_hz} ticks a frame after B), the first periodic HEALTH at t_us "
            f"{f['t_us']} with tick_overruns {f['tick_overruns']}: {r} ticks off a whole number "
            "of seconds after B (S7.2: seq 0 at B + tick_hz / frame_hz; S7.6: HEALTHs at B + "
            "tick_hz, every tick_hz ticks that run)")


@check("S7.2", "phase", "SAMPLEs and periodic HEALTHs keep the boot tick's phase until a "
       "SET_FRAME_RATE or SET_CPI")
def _phase(s: Session) -> str:
    """S7.2 and S7.6 (1.4): seq 0 is tick_hz / frame_hz ticks after the boot tick B and every
    SAMPLE a frame period after the one before, the first periodic HEALTH tick_hz ticks after
    B and the next ones tick_hz apart (overrun ticks delay both alike): in a boot seen from its
    BOOT INFO, until the first ACK of SET_FRAME_RATE or SET_CPI moves the SAMPLEs' phase,
    every SAMPLE's t_us and every periodic HEALTH's are congruent mod the frame period
    (device 11's sample_tus_early: every SAMPLE one tick early)."""
    if s.minor < 4:
        raise NotApplicable(f"a 1.{s.minor} device (1.4 set HEALTH's phase)")
    _stream(s)       # the stream window watched: a boot's HEALTHs in the log
    log, boots = s.obs.log, _boots(s)
    infos = [at for at, why, _ in boots.starts if why == "info"]   # the boots seen begin
    if boots.head_seen:
        infos.insert(0, next(k for k, x in enumerate(log) if x.event.ok and x.event.type
                             is MsgType.INFO and x.event.fields.get("info_kind") == 0))
    told = []
    for k0 in infos:
        # review 93's M1 and M2: by ticks, at any frame rate (one tick a frame included)
        wrong = _boot_tick_by_ticks(s, k0)
        expect(not wrong, wrong or "")
        if wrong is not None:
            told.append("seq 0 and the first periodic HEALTH's ticks from one B")
        period = 1_000_000 // max(1, log[k0].event.fields["frame_hz"])
        if period <= 1_000_000 // max(1, log[k0].event.fields["tick_hz"]):
            continue     # one tick a frame: every t_us is in phase
        # judged between periodic HEALTHs whose tick_overruns are equal (review 31's H1: an
        # overrun tick moves every later SAMPLE and HEALTH by a tick period, S6.1.2.exact, and
        # the wire does not say where it fell), the boot's start counting as a HEALTH with 0
        # (S6.3: counters start at 0 at boot), a RESET_COUNTERS between leaving a stretch out
        # review 74's H2: a stretch's SAMPLEs by t_us, from its opening HEALTH's to its
        # closing one's (a late main loop may queue a SAMPLE of a later tick before a
        # HEALTH, S7.6), not by stream order
        samples: list[int] = []
        healths: list[tuple[int, int, bool]] = []   # (t_us, tick_overruns, reset before it)
        prev, last_t, reset = None, None, False
        for k in range(k0 + 1, len(log)):
            e = log[k].event
            if boots.of[k] != boots.of[k0] or (not e.ok and not s.byte_exact):
                break    # the next boot; or a damaged frame: an ACK it may have been
            if not e.ok:
                continue
            if _asked(s, e, MsgType.SET_FRAME_RATE) or _asked(s, e, MsgType.SET_CPI):
                break    # the phase moves (S8.4, S8.4.cpi); SET_CPI's closing SAMPLE with it
            if _is_ack(e, MsgType.RESET_COUNTERS):
                reset = True
            answer = _acks_get_health(prev, s)
            if is_device_frame(e.type) and not e.other_n:   # S7.6: as S6.2.4 (a) counts
                prev = e
            sample = e.type is MsgType.SAMPLE and not e.other_n
            if not (sample or (e.type is MsgType.HEALTH and not answer)):
                continue
            t = e.fields["t_us"]
            if last_t is not None and last_t - t > WRAP32 // 2:
                break    # the 32-bit wrap: 2^32 is no multiple of the frame period
            last_t = t if last_t is None else max(last_t, t)
            if sample:
                samples.append(t)
            else:
                healths.append((t, e.fields["tick_overruns"], reset))
                reset = False
        judged = 0
        # the boot's start counts as a HEALTH with 0 overruns (S6.3: counters start at 0 at
        # boot); a RESET_COUNTERS between two HEALTHs leaves their stretch out
        opening: tuple[int, int | None, int] = (-1, None, 0)   # (t_us, phase, overruns)
        for t, over, after_reset in healths:
            t0, phase0, over0 = opening
            seg = [x % period for x in samples if t0 < x <= t]
            if not after_reset and over0 == over and seg:
                got = set(seg) | {t % period} | ({phase0} if phase0 is not None else set())
                expect(len(got) == 1,
                       f"in the boot of the BOOT INFO at log index {k0}, before any "
                       f"SET_FRAME_RATE or SET_CPI, with no tick overrun between (HEALTH "
                       f"tick_overruns {over}): SAMPLE t_us mod {period} us in "
                       f"{sorted(set(seg))}, periodic HEALTH t_us at {t % period}: both count "
                       "from the boot tick B (S7.2: seq 0 at B + tick_hz / frame_hz; S7.6: "
                       "HEALTH at B + tick_hz)")
                judged += 1
            opening = (t, t % period, over)
        if judged:
            told.append(f"{period} us frames, {judged} stretch(es) between HEALTHs")
    if not told:
        raise NotApplicable("no boot seen from its BOOT INFO with a SAMPLE and a periodic HEALTH "
                            "before a SET_FRAME_RATE or SET_CPI, at more than one tick a frame")
    return f"{len(told)} boot(s): SAMPLEs and periodic HEALTHs in one phase ({'; '.join(told)})"


@check("S7.4", "rate", "mean SAMPLE rate (device clock) equals frame_hz within 1 %")
def _rate(s: Session) -> str:
    smp = max(_same_boot_runs(s, _stream(s).samples), key=len)   # the longest boot
    expect(len(smp) >= 3, f"only {len(smp)} SAMPLEs in one boot")
    span = sum(_steps(smp))
    # SAMPLEs produced, by seq (S7.4 1.4, S10.1: a gap the device's counters account for is
    # its legal drop, judged by S6.1.1.seq; device 9's F4 failed 2 % counted drops here)
    # (a gap that neither damage nor the counters account for is S6.1.1.seq's: one period)
    produced = sum(k if k == 1 or _gap_accounted(s, a, b) else 1
                   for a, b, k in ((a, b, (b.fields["seq"] - a.fields["seq"]) % SEQ_MOD)
                                   for a, b in zip(smp, smp[1:])))
    rate = produced / span * 1e6
    want = s.info["frame_hz"]
    lost = produced - (len(smp) - 1)
    told = f" ({lost} not received)" if lost else ""
    # S6.1.2.exact (review 71's H1): floor(W / 100) overrun ticks in every W = max(tick_hz,
    # 100) ticks; a window of N ticks is covered by ceil(N / W) such stretches from its first
    # tick, so below the declared rate it may lose that many ticks, more than 1 % of a short
    # window (1 of 20 ticks at 10 Hz over 2 s)
    n_ticks = span / s.tick_us
    w_ticks = max(s.info["tick_hz"], 100)
    slow = max(RATE_TOLERANCE, -(-n_ticks // w_ticks) * (w_ticks // 100) / max(1.0, n_ticks))
    expect(-slow * want <= rate - want <= RATE_TOLERANCE * want,
           f"{produced} SAMPLE periods by seq{told} over {span} us of device time = "
           f"{rate:.2f}/s, declared {want}")
    return (f"{produced} SAMPLE periods by seq{told} over {span / 1e6:.3f} s of device time = "
            f"{rate:.2f}/s, declared {want}")


@check("S7.4", "clock", "the device clock keeps the host's time within 1 %")
def _clock(s: Session) -> str:
    if not s.host_clock:
        raise NotApplicable("not asked for (--no-host-clock: a device paced by this host, such "
                            "as the virtual rig on a loaded machine)")
    w = _stream(s)
    logged = [x for x in s.obs.log[w.start:w.end] if x.event.ok
              and x.event.type is MsgType.SAMPLE and x.dev_us is not None]
    span_us = logged[-1].dev_us - logged[0].dev_us if logged else 0
    if span_us < 1_000_000:
        raise NotApplicable(f"window of {span_us / 1e6:.2f} s of device time: want >= 1 s")
    if len(logged) < 16:
        # review 88's M2: a lower envelope needs SAMPLEs to choose from in every quarter and
        # in each of the 8 parts (at 1 frame/s a 2 s window holds 3)
        raise NotApplicable(f"{len(logged)} SAMPLEs in the window: want 16 or more (a longer "
                            "--seconds at a low frame_hz)")
    # the least-delayed SAMPLE in the first and in the last quarter: bursts and queueing
    # only ever add delay, so the lower envelope follows the clocks (NTP's trick)
    q = max(1, len(logged) // 4)

    def least(part):
        # only frames of reads that emptied the port: one read while more waited is late
        # by this host's backlog, not the link's (device 9's F5: a backlog made the device
        # clock look 1.3 x the host's)
        prompt = [x for x in part if not x.behind]
        if not prompt:
            raise _Inconclusive(f"this host's reader was behind the stream for a whole quarter "
                                f"of the window ({len(part)} SAMPLEs, every read left more "
                                "waiting): it cannot keep time (S7.4)")
        x = min(prompt, key=lambda x: x.host_s - x.dev_us / 1e6)
        return x.dev_us, x.host_s - x.dev_us / 1e6
    (d1, o1), (d2, o2) = least(logged[:q]), least(logged[-q:])
    # device time over host time between the two (a delay that grows, as a slow clock's
    # would, makes it less than 1)
    ratio = ((d2 - d1) / 1e6) / ((d2 - d1) / 1e6 + (o2 - o1))
    # A host that cannot keep time (a loaded machine pacing a simulator, a starved reader)
    # sees the device's frames stall: frames one frame period apart in device time arriving
    # far apart in host time. Then a device clock that seems off says nothing (S7.4, 1.4).
    own = getattr(s.obs.figures, "reader_stalls", None)
    stalls = [(b.host_s - a.host_s) * 1e3 for a, b in zip(logged, logged[1:])
              if b.host_s - a.host_s > HOST_STALL_S
              and (b.dev_us - a.dev_us) < 2 * s.period_us + s.tick_us
              # review 123's H2: on a link that cannot damage bytes, which delivers what the
              # device sent as sent, a gap is the device's unless this host's reader stalled
              and (not s.byte_exact or own is None
                   or any(t0 < b.host_s and t1 > a.host_s for t0, t1 in own))]
    if abs(ratio - 1) > RATE_TOLERANCE and stalls:
        raise _Inconclusive(f"device clock / host clock = {ratio:.4f} over {(d2 - d1) / 1e6:.2f} s, "
                            f"but the host stalled {len(stalls)} times (up to {max(stalls):.0f} ms "
                            "between frames one period apart): this host cannot keep time")
    if abs(ratio - 1) > RATE_TOLERANCE:
        # review 84's M1: the lower envelope follows the clocks only while the link's least
        # delay stays put; in 8 parts of the window it must lie on one line, within a quarter
        # of the 1 % over the span, or the link's floor moved (Wi-Fi power save, a bridge)
        parts = [logged[k * len(logged) // 8:(k + 1) * len(logged) // 8] for k in range(8)]
        pts = []
        for part in parts:
            prompt = [x for x in part if not x.behind]
            if prompt:
                x = min(prompt, key=lambda x: x.host_s - x.dev_us / 1e6)
                pts.append((x.dev_us / 1e6, x.host_s - x.dev_us / 1e6))
        if len(pts) >= 4:
            mx = sum(p[0] for p in pts) / len(pts)
            my = sum(p[1] for p in pts) / len(pts)
            slope = (sum((p[0] - mx) * (p[1] - my) for p in pts)
                     / max(1e-12, sum((p[0] - mx) ** 2 for p in pts)))
            worst = max(abs(p[1] - my - slope * (p[0] - mx)) for p in pts)
            if worst > RATE_TOLERANCE * (d2 - d1) / 1e6 / 4:
                raise _Inconclusive(f"device clock / host clock = {ratio:.4f} over "
                                    f"{(d2 - d1) / 1e6:.2f} s, but the link's least delay did "
                                    f"not keep to one line ({worst * 1e3:.1f} ms off it): its "
                                    "floor moved, which a clock error does not do")
    if ratio < 1 - RATE_TOLERANCE:
        # review 124's H2, review 125's M6: a delay that grew by o2 - o1 over the window is a
        # backlog (a link slower than the device's line, a full transmit buffer) only if it
        # is still there: an answer queued now waits behind it. A PING sent now that comes
        # back within half that growth of the least round trip of the run finds none, so
        # the clock is slow; later, INCONCLUSIVE
        least_rtt = s.obs.figures.least_rtt_ms
        backlog = None
        if least_rtt is not None and hasattr(s.obs, "link"):
            t0 = time.monotonic()
            k = s.obs.fence()
            backlog = s.obs.log[k].host_s - t0 - least_rtt / 1e3
        if backlog is not None and backlog >= (o2 - o1) / 2:
            raise _Inconclusive(f"device clock / host clock = {ratio:.4f} over "
                                f"{(d2 - d1) / 1e6:.2f} s, the delay grown by "
                                f"{(o2 - o1) * 1e3:.0f} ms, and a PING sent after the window "
                                f"came back {backlog * 1e3:.0f} ms later than the run's least "
                                "round trip: a backlog on the link (a bridge slower than the "
                                "device's line, a full buffer) delays as a slow clock would")
        if backlog is not None:
            expect(False, f"device clock runs at {ratio:.4f} x the host clock over "
                          f"{(d2 - d1) / 1e6:.2f} s (the delay grew by {(o2 - o1) * 1e3:.0f} "
                          f"ms, yet a PING sent after the window came back within "
                          f"{max(0.0, backlog) * 1e3:.0f} ms of the run's least round trip: "
                          "no backlog holds it)")
    gap = any((b.event.fields["seq"] - a.event.fields["seq"]) % SEQ_MOD != 1
              for a, b in zip(logged, logged[1:]))
    if ratio < 1 - RATE_TOLERANCE and gap and _dropped_between(s, logged[0].event,
                                                               logged[-1].event, ask=False) \
            and _line_busy(s, logged[-q:]):
        # review 77's F5: SAMPLEs dropped in the window: the device's buffer was full, and a
        # backlog growing towards its size delays every later SAMPLE as a slow clock would
        raise _Inconclusive(f"device clock / host clock = {ratio:.4f} over {(d2 - d1) / 1e6:.2f} "
                            "s, but the device dropped SAMPLEs in the window (HEALTH "
                            "frames_dropped): its transmit backlog may have grown meanwhile")
    expect(abs(ratio - 1) <= RATE_TOLERANCE,
           f"device clock runs at {ratio:.4f} x the host clock over {(d2 - d1) / 1e6:.2f} s "
           "(the mean SAMPLE rate is off by as much)")
    return f"device clock / host clock = {ratio:.4f} over {(d2 - d1) / 1e6:.2f} s"


def _line_busy(s: Session, part: list) -> bool:
    """S7.4.clock (1.4, review 123's H2): a transmit backlog grows only while the device's line
    is full: over ``part`` (logged SAMPLEs, host times) this host received at least 90 % of
    what S9.1 lets the device send, `baud` / 10 times 1 - `burst_us` * `tick_hz` / 10^6
    bytes a second; with `baud` 0 (no bit rate on the wire) taken as busy."""
    baud = s.info.get("baud", 0)
    if not baud or len(part) < 2:
        return True
    # review 124's H2: of what the device can carry, S9.1's line less its burst's share
    line = baud / 10 * max(0.0, 1 - s.info.get("burst_us", 0) * s.info["tick_hz"] / 1e6)
    log, where = s.obs.log, s.derived("log_index", _log_index)[0]
    i, j = where[id(part[0].event)], where[id(part[-1].event)]
    span = part[-1].host_s - part[0].host_s
    got = sum(x.event.length + 1 for x in log[i + 1:j + 1])
    return span <= 0 or got / span >= 0.9 * line


@check("S6.1.5", "n", "n in every SAMPLE equals n in INFO")
def _n(s: Session) -> str:
    try:
        w = _stream(s)
    except _Fail:       # fewer than 3 SAMPLEs of INFO's n: judge every SAMPLE that came
        w = s.stream
    smp = _every_sample(s, w)
    ns = {e.fields["n"] for e in smp}
    expect(ns == {s.info["n"]}, f"SAMPLE n {sorted(ns)}, INFO n {s.info['n']} "
                                f"({sum(e.other_n for e in smp)} of {len(smp)} of another n)")
    # S6.3 (1.4, review 85's 12): HEALTH's n is the sensor count too
    hn = {e.fields["n"] for e in s.obs.ok(MsgType.HEALTH)}
    expect(hn <= {s.info["n"]}, f"HEALTH n {sorted(hn)}, INFO n {s.info['n']}")
    return f"n = {s.info['n']}"


@check("S6.1.7", "ok_fault", "status: OK and FAULT never both set")
def _status(s: Session) -> str:
    seen = set()
    _stream(s)
    prev = None
    for e in s.obs.ok(MsgType.SAMPLE):   # review 97's M5: every SAMPLE of the log
        one = prev is not None and s.minor >= 4 and _one_tick(s, prev, e)
        prev = e
        for i, x in enumerate(e.fields["sensors"]):
            st = x["status"]
            # review 101's H1: FAULT with REINIT needs a not-OK tick and a later first OK tick
            # (S6.1.4): two ticks, never an interval of one
            expect(not (one and st & ST_FAULT and st & ST_REINIT),
                   f"sensor {i} status {st:#04x} at seq {e.fields['seq']}: FAULT with REINIT "
                   "in an interval of one tick (S6.1.4)")
            expect(not (st & ST_OK and st & ST_FAULT), f"sensor {i} status {st:#04x} at seq {e.fields['seq']}")
            # S6.1.status (1.4, review 85's 2): OK when OK in every tick, FAULT when not in
            # one: exactly one of the two
            expect(st & (ST_OK | ST_FAULT), f"sensor {i} status {st:#04x} at seq "
                                            f"{e.fields['seq']}: neither OK nor FAULT")
            seen.add(st)
    return "statuses seen: " + ", ".join(f"{x:#04x}" for x in sorted(seen))


def _one_tick(s: Session, a: Event, b: Event) -> bool:
    """SAMPLE ``b``'s interval after ``a`` is one tick: `seq` one apart and `t_us` one tick
    period apart (review 100's M2: by the SAMPLEs, not by INFO's rates, since the first
    SAMPLE after a SET_FRAME_RATE spans up to one new and one old period)."""
    return ((b.fields["seq"] - a.fields["seq"]) % SEQ_MOD == 1
            and abs((b.fields["t_us"] - a.fields["t_us"]) % WRAP32 - s.tick_us) < 0.5)


def _pairs(smp: list[Event], s: Session | None = None):
    """Consecutive SAMPLEs with consecutive seq (of one boot, S6.2.4, when ``s`` is given),
    per sensor: (seq, i, a, b)."""
    runs = _same_boot_runs(s, smp) if s is not None else [smp]
    for a, b in ((a, b) for run in runs for a, b in zip(run, run[1:])):
        if (b.fields["seq"] - a.fields["seq"]) % SEQ_MOD != 1:
            continue
        for i, (x, y) in enumerate(zip(a.fields["sensors"], b.fields["sensors"])):
            yield b.fields["seq"], i, x, y


@check("S6.1.status", "qfresh", "quality changes only in an interval flagged QFRESH")
def _qfresh(s: Session) -> str:
    changed = fresh = 0
    if s.minor >= 4:
        # review 111's F5: `quality` is 0 before the first read stored (S6.1), so a boot's
        # seq 0 after its BOOT INFO holds a quality only with QFRESH (its interval stored it)
        for _k, j in s.derived("boot_infos", _boot_infos):
            e = s.obs.log[j].event
            if e.fields["seq"]:
                continue    # seq 0 lost: the first SAMPLE's interval is not the boot's first
            for i, x in enumerate(e.fields["sensors"]):
                expect(not x["quality"] or x["status"] & ST_QFRESH,
                       f"sensor {i} quality {x['quality']} with QFRESH clear in a boot's seq 0 "
                       f"(t_us {e.fields['t_us']}): 0 before the first IMAGE_QUALITY read "
                       "stored (S6.1)")
                changed += bool(x["quality"])
    for seq, i, x, y in _pairs(_stream(s).samples, s):
        fresh += bool(y["status"] & ST_QFRESH)
        # S6.1.status: QFRESH = quality was read in the interval; S6.1.4 (4): a sensor not OK
        # keeps (or takes back) the quality last confirmed, so a new value needs a stored read.
        # An interval with FAULT may take a reading back: not judged (device 10's qfresh_never)
        if _fault_throughout(x, y):
            # S6.1.4 (4) (1.4, review 81's M2): a not-OK sensor keeps a value stored while
            # it was OK, taken back, if at all, in the SAMPLE that finds the fault
            expect(y["quality"] == x["quality"],
                   f"sensor {i} FAULT throughout the interval of seq {seq}, yet quality "
                   f"{x['quality']} -> {y['quality']} (S6.1.4 (4): a not-OK sensor holds the "
                   "value chosen when it was found not OK)")
            expect(not y["status"] & ST_QFRESH,
                   f"sensor {i} FAULT throughout the interval of seq {seq} with QFRESH (S6.1.4 "
                   "(4): QFRESH says a read was stored, and a not-OK sensor stores none)")
        if y["quality"] != x["quality"] and not y["status"] & ST_FAULT:
            expect(y["status"] & ST_QFRESH, f"sensor {i} quality {x['quality']} -> "
                   f"{y['quality']} at seq {seq} with QFRESH clear (status {y['status']:#04x}): "
                   "a new quality is a read stored in the interval, flagged QFRESH")
            changed += 1
    if not changed:
        raise NotApplicable(f"no quality changed in an interval without FAULT ({fresh} "
                            "intervals flagged QFRESH)")
    return f"{changed} intervals with a new quality, each flagged QFRESH ({fresh} with QFRESH)"


def _product_id1_fault(s: Session) -> str:
    _stream(s)
    got = s.cache.get("fault_infos", [])
    if not got:
        raise NotApplicable("no sensor faulted (after being OK) for "
                            f"{ID_SETTLE_TICKS} ticks in the stream window")
    told = []
    for ev, j, new in got:
        told += [t for t in _judge_product_id1(s, ev, j, s.obs.ok(MsgType.SAMPLE, 0, j))
                 if int(t.split(":")[0]) in new]
    if not told:
        raise NotApplicable("no faulted sensor kept one state around the INFO asked for it")
    return "GET_INFO after a fault, sensor " + "; ".join(told)


check("S6.2", "product_id1_fault", "INFO product_id1 of a sensor that faulted during the stream: "
      "what the line read")(_product_id1_fault)


@check("S6.1.4", "reinit", "a sensor back from FAULT is flagged REINIT")
def _reinit(s: Session) -> str:
    returns = 0
    for seq, i, x, y in _pairs(_stream(s).samples, s):
        if y["status"] & ST_REINIT:
            returns += 1
            # S6.1.4 (1.4, review 85's 3): REINIT marks the first OK tick after a not-OK one;
            # with FAULT clear that not-OK tick was in the interval before, which is FAULT
            expect(y["status"] & ST_FAULT or x["status"] & ST_FAULT,
                   f"sensor {i} OK|REINIT at seq {seq} (status {y['status']:#04x}) after an "
                   f"interval without FAULT (status {x['status']:#04x}): a return follows a "
                   "tick the sensor was not OK")
        # S6.1.4: the tick whose last init write completes is the first OK tick and sets
        # REINIT, so an interval that ends a fault carries REINIT (FAULT|REINIT or OK|REINIT)
        # (device 10's no_reinit_bit). An interval with OK and FAULT both is S6.1.7's
        elif x["status"] & ST_FAULT and not x["status"] & (ST_OK | ST_REINIT) \
                and y["status"] & ST_OK and not y["status"] & ST_FAULT:
            raise _Fail(f"sensor {i} FAULT at seq {(seq - 1) % SEQ_MOD} (status "
                        f"{x['status']:#04x}), OK at seq {seq} (status {y['status']:#04x}) with "
                        "no REINIT: the first OK tick of a return sets REINIT")
    if not returns:
        raise NotApplicable("no sensor came back from FAULT during the check")
    return f"{returns} intervals flagged REINIT, every return from FAULT among them"


@check("S6.1.4", "held", "a sensor in FAULT holds its counts")
def _held(s: Session) -> str:
    held = moved = 0
    ticks = s.info["tick_hz"] // s.info["frame_hz"]    # ticks of one interval, each <= 1 read
    for seq, i, x, y in _pairs(_stream(s).samples, s):
        if not y["status"] & (ST_FAULT | ST_REINIT):
            continue
        if x["status"] & ST_FAULT and y["status"] & ST_FAULT and not y["status"] & ST_REINIT:
            expect((x["x_counts"], x["y_counts"]) == (y["x_counts"], y["y_counts"]),
                   f"sensor {i} in FAULT moved {x['x_counts']},{x['y_counts']} -> "
                   f"{y['x_counts']},{y['y_counts']} at seq {seq}")
            held += 1
            continue
        # S6.1.4 (1.4): an interval that holds a return (REINIT, with FAULT too when it began
        # not OK) counts the reads after its first OK tick (device 9's F3), one that begins a
        # fault the reads before the failing one: at most that many reads of one chip delta
        # (S12.1: 8 bits) each (device 9's counts_jump_on_reinit: +1000 at a return)
        reads = ticks - 1 if y["status"] & ST_REINIT else ticks
        for axis in ("x_counts", "y_counts"):
            d = (y[axis] - x[axis] + (1 << 31)) % WRAP32 - (1 << 31)
            expect(abs(d) <= MAX_DELTA * reads,
                   f"sensor {i} moved {d} on {axis[0]} at seq {seq} in a "
                   + "|".join(n for n, b in (("FAULT", ST_FAULT), ("OK", ST_OK), ("REINIT", ST_REINIT))
                              if y["status"] & b) + f" interval: at most "
                   f"{reads} counted reads of at most {MAX_DELTA} there (S6.1.4: held otherwise)")
        moved += 1
    if not held + moved:
        raise NotApplicable("no sensor in FAULT during the check")
    return (f"{held} frame pairs with a faulted sensor, counts held"
            + (f"; {moved} that begin or end a fault, within their counted reads" if moved else ""))


ID_CHECK_TICKS = 8   # S6.1.8: a sensor answering a wrong ID is not OK within 8 reading ticks


def _before_fault(s: Session) -> set[int]:
    """The sensor blocks (``id`` of a SAMPLE's sensor dict) whose interval may hold reads of a
    line the ID check then found wrong: S6.1.4 (2) counts the reads before the PRODUCT_ID1
    read that finds the fault, S12.1 never filters on the status byte, and S6.1.8 finds a
    wrong ID within 8 ticks that read the bus, so those reads are whatever the line answered
    (device 10's 2.2: 0x12 to every register, MOT clear, DYOVF set, deltas +18). A block is
    in it when a SAMPLE of its boot flagging the sensor FAULT (it, too) ends at most (8 +
    min(L, r * ceil(L / (r + 1))) per run of SKIPPED SAMPLEs between, L = its m * F ticks,
    r = resync_skip_ticks) ticks + one frame period + the overrun ticks
    between (each step beyond its seq steps' frame periods) later (S6.1.4 (3), 1.4: device
    10's Q1); the blocks that near the end of a boot's SAMPLEs in the log, or a SAMPLE lost
    (seq gap), are in it too (the suite cannot know)."""
    def make(s: Session) -> set[int]:
        marked: set[int] = set()
        skip = s.info.get("resync_skip_ticks", 0)
        per = s.info["tick_hz"] // s.info["frame_hz"]
        reach = s.period_us + ID_CHECK_TICKS * s.tick_us

        def held(m: int) -> int:
            """S6.1.4 (3): the held ticks L = m * F ticks of a SKIPPED run can hold."""
            return min(m * per, skip * -(-m * per // (skip + 1))) if skip else 0
        for run in _same_boot_runs(s, s.obs.ok(MsgType.SAMPLE)):
            for i in range(len(run[-1].fields["sensors"])):
                # the boot's last: unknown; widen: held ticks and overruns since fault_t
                fault_t, widen, nxt, m = run[-1].fields["t_us"], 0.0, None, 0
                for e in reversed(run):
                    x, t = e.fields["sensors"][i], e.fields["t_us"]
                    if nxt is not None:
                        k = (nxt.fields["seq"] - e.fields["seq"]) % SEQ_MOD
                        if k != 1:      # SAMPLEs lost between: one of them may be the FAULT
                            fault_t, widen, m = nxt.fields["t_us"], 0.0, 0
                        widen += max(0.0, (nxt.fields["t_us"] - t) % WRAP32 - k * s.period_us)
                        # a run of m SKIPPED SAMPLEs after e: held(m) ticks (review 15's M1)
                        m = m + 1 if _is_skipped(nxt) else 0
                        if m:
                            widen += (held(m) - held(m - 1)) * s.tick_us
                    if x["status"] & ST_FAULT:
                        fault_t, widen, m = t, 0.0, 0
                    if (fault_t - t) % WRAP32 <= reach + widen:
                        marked.add(id(x))
                    nxt = e
        return marked
    return s.derived("before_fault", make)


@check("S6.1.3", "motion_flag", "counts move only in intervals flagged MOTION")
def _motion_flag(s: Session) -> str:
    moved = exempt = 0
    before = _before_fault(s)
    for seq, i, x, y in _pairs(_stream(s).samples, s):
        if _fault_throughout(x, y):
            # S6.1.4 (3) (1.4, review 81's M1): no read of an interval FAULT throughout
            # counts, and MOTION, DXOVF, DYOVF come only from reads that count
            expect(not y["status"] & (ST_MOTION | ST_DXOVF | ST_DYOVF),
                   f"sensor {i} FAULT throughout the interval of seq {seq} (FAULT without "
                   f"REINIT after FAULT) with status {y['status']:#04x}: MOTION, DXOVF and "
                   "DYOVF are set only from reads that count (S6.1.4 (3))")
        if (x["x_counts"], x["y_counts"]) != (y["x_counts"], y["y_counts"]):
            if id(y) in before and not y["status"] & ST_MOTION:
                exempt += 1
                continue
            expect(y["status"] & ST_MOTION, f"sensor {i} moved {y['x_counts'] - x['x_counts']},"
                   f"{y['y_counts'] - x['y_counts']} at seq {seq} with MOTION clear "
                   f"(status {y['status']:#04x}): counts are DELTAs the chip reported, and it "
                   "reports them with MOT set")
            moved += 1
    if not moved:
        raise NotApplicable("no sensor moved during the check"
                            + (f" but in {exempt} intervals before a FAULT" if exempt else ""))
    return f"{moved} intervals with motion, each flagged MOTION" + _exempt_note(exempt)


def _fault_throughout(x: dict, y: dict) -> bool:
    """Sensor blocks of SAMPLEs `seq` one apart: ``y``'s interval FAULT throughout (FAULT
    without REINIT after a FAULT without REINIT, S6.1.4: no read of it counts, nothing
    stored)."""
    return all(b["status"] & ST_FAULT and not b["status"] & ST_REINIT for b in (x, y))


@check("S6.1.6", "bounded", "each axis moves at most one 8-bit delta per read")
def _bounded(s: Session) -> str:
    """S6.1.6, S12.1 (1.4, review 81's H2): a counted read adds DELTA_X / DELTA_Y, 8 bits
    (-128..127, S6.1.6's saturation at +-127), and an interval of *k* ticks holds at most *k*
    reads (its `t_us` step over the tick period, overrun ticks, which read nothing, included
    as room): an axis moving more between SAMPLEs `seq` one apart, or a boot's `seq` 0 after
    its BOOT INFO holding more than its `tick_hz / frame_hz` reads from 0 (S6.1.3: the counts
    start at 0 at boot), is no sum of the chip's deltas."""
    judged = 0
    worst = 0.0
    # review 105's H1: across lost SAMPLEs too (seq any step forward)
    for a, b, ticks in _steps_forward(s, _stream(s).samples):
        seq, reads = b.fields["seq"], max(1, ticks)
        for i, (x, y) in enumerate(zip(a.fields["sensors"], b.fields["sensors"])):
            if y["status"] & (ST_FAULT | ST_REINIT):
                continue    # S6.1.4.held judges those intervals
            for axis in ("x_counts", "y_counts"):
                d = (y[axis] - x[axis] + (1 << 31)) % WRAP32 - (1 << 31)
                expect(abs(d) <= MAX_DELTA * reads,
                       f"sensor {i} moved {d} on {axis[0]} at seq {seq}, in an interval of "
                       f"{reads} ticks: at most {reads} reads of at most {MAX_DELTA} "
                       "(S6.1.6, S12.1)")
                worst = max(worst, abs(d) / reads)
            judged += 1
    log = s.obs.log
    # every BOOT INFO and the first SAMPLE after it (1.4: by its info_kind; before, the boots
    # S6.2.4 found at a BOOT INFO)
    firsts = ([k0 for _at, k0 in s.derived("boot_infos", _boot_infos)] if s.minor >= 4 else [
        next((k for k in range(at + 1, len(log)) if log[k].event.ok and log[k].event.type
              is MsgType.SAMPLE and not log[k].event.other_n), None)
        for at, why, _ in _boots(s).starts if why == "info"] if s.minor >= 1 else [])
    for k0 in firsts:
        if k0 is None:
            continue
        # review 101's H2 and M1: the boot's first SAMPLE after its BOOT INFO, whatever its
        # seq (seq 0 may be dropped), holds at most one read a tick of every tick since the
        # reset, its t_us / tick (S6.1.2.exact, 1.1's epoch; a late BOOT INFO's counted
        # ticks before B and a SET_FRAME_RATE from B + 1 included)
        first = log[k0].event
        reads = max(1, round(first.fields["t_us"] / s.tick_us))
        for i, b in enumerate(first.fields["sensors"]):
            for axis in ("x_counts", "y_counts"):
                d = (b[axis] + (1 << 31)) % WRAP32 - (1 << 31)
                expect(abs(d) <= MAX_DELTA * reads,
                       f"sensor {i} at {d} on {axis[0]} in a boot's first SAMPLE (seq "
                       f"{first.fields['seq']}, t_us {first.fields['t_us']}): more than "
                       f"{reads} reads, one a tick since the reset, of at most {MAX_DELTA} from "
                       "0 (S6.1.3: counts start at 0 at boot)")
        judged += 1
    if not judged:
        raise NotApplicable("no two SAMPLEs seq one apart with a sensor not FAULT")
    return f"{judged} intervals, at most {worst:.0f} counts a read (limit {MAX_DELTA})"


def _exempt_note(exempt: int) -> str:
    return (f"; {exempt} not judged: reads in the 8 ticks before their sensor's FAULT, counted "
            "whatever the line answered (S6.1.4 (2), S12.1)" if exempt else "")


@check("S6.1.6", "saturated_added", "an overflowing read still adds its saturated delta")
def _saturated(s: Session) -> str:
    if s.info["frame_hz"] != s.info["tick_hz"]:
        raise NotApplicable(f"{s.info['tick_hz'] // s.info['frame_hz']} reads per SAMPLE: the "
                            "other reads may cancel the saturated one")
    seen = exempt = 0
    before = _before_fault(s)
    for seq, i, x, y in _pairs(_stream(s).samples, s):
        for flag, axis in ((ST_DXOVF, "x_counts"), (ST_DYOVF, "y_counts")):
            if y["status"] & flag:
                d = (y[axis] - x[axis] + (1 << 31)) % WRAP32 - (1 << 31)
                if id(y) in before and abs(d) < 127:
                    exempt += 1
                    continue
                expect(abs(d) >= 127, f"sensor {i} flagged {axis[0].upper()} overflow at seq "
                       f"{seq} but moved {d} (one read: a saturated delta is +-127 or more)")
                seen += 1
    if not seen:
        raise NotApplicable("no overflow during the check"
                            + (f" but in {exempt} intervals before a FAULT" if exempt else ""))
    return f"{seen} overflowing reads, each added at least 127 counts" + _exempt_note(exempt)


def _skipped_runs(s: Session, smp: list[Event], whole: list | None = None) -> list[list[Event]]:
    """Runs of SAMPLEs flagged SKIPPED in one boot, no decoded SAMPLE without SKIPPED between
    them (lost SAMPLEs do not end a run): at least one resync each (S6.1.8, 1.4: a resync is
    counted once however many ticks, and SAMPLEs, it skips). ``whole`` (if given) gets the
    runs no lost SAMPLE touches (consecutive seq inside, and the decoded SAMPLEs just before
    and after them one seq away): only those show a resync's length."""
    runs: list[list[Event]] = []
    for boot in _same_boot_runs(s, smp):
        prev = None
        cut = []       # per run: lost SAMPLEs inside or at either end
        for e in boot:
            step = None if prev is None else (e.fields["seq"] - prev.fields["seq"]) % SEQ_MOD
            if _is_skipped(e):
                if runs and prev is not None and runs[-1][-1] is prev:
                    runs[-1].append(e)
                    cut[-1] |= step != 1
                else:
                    runs.append([e])
                    cut.append(step != 1)
            elif runs and prev is not None and runs[-1][-1] is prev:
                cut[-1] |= step != 1
            prev = e
        if runs and runs[-1][-1] is prev and cut:
            cut[-1] = True          # the boot's (or the window's) end cuts it
        if whole is not None:
            whole += [r for r, c in zip(runs[len(runs) - len(cut):], cut) if not c]
    return runs


@check("S6.1.8", "resync_rate", "SKIPPED ticks only with a sensor not OK; resyncs spaced as stated")
def _skipped(s: Session) -> str:
    smp = _stream(s).samples
    whole: list[list[Event]] = []
    runs = _skipped_runs(s, smp, whole)
    first_ms = s.info.get("resync_first_ms") if s.minor >= 4 else None
    min_gap = (first_ms or RESYNC_MIN_US // 1000) * 1000
    fb_us = (s.info.get("fallback_resync_ms", 0) if s.minor >= 4 else 0) * 1000
    least_us, fb_least_us = _resync_least(s)
    # S6.1.8 (1.4): a garbage resync waits for the back-off any resync set; a fallback resync
    # waits only for its own period, so it may follow a garbage one at once. The wire does
    # not say which kind a run is: a resync sooner than the back-off must be a fallback, and
    # those early ones, being fallbacks, lie at least fallback_resync_ms apart
    early = None
    for a, b in _spaced_runs(s, smp, runs):
        gap = (b[0].fields["t_us"] - a[0].fields["t_us"]) % WRAP32
        if gap >= least_us:
            continue
        expect(fb_us > 0, f"resyncs (SKIPPED runs) at seq {a[0].fields['seq']} and "
                          f"{b[0].fields['seq']}, {gap} us apart (at most one per "
                          f"{min_gap // 1000} ms; INFO: no fallback resync)")
        if early is not None:
            since = (b[0].fields["t_us"] - early[1][0].fields["t_us"]) % WRAP32
            # device 10's skip_no_resync: say which runs were seen, in stream order
            expect(since >= fb_least_us,
                   f"SKIPPED runs at seq {early[1][0].fields['seq']} ({early[2]} us after the run "
                   f"at seq {early[0][0].fields['seq']}) and at seq {b[0].fields['seq']} ({gap} us "
                   f"after the run at seq {a[0].fields['seq']}): each sooner than the "
                   f"{min_gap // 1000} ms back-off, so both fallback resyncs, yet {since} us apart; "
                   f"INFO: a fallback every {fb_us // 1000} ms (runs of "
                   f"{len(early[1])} and {len(b)} SKIPPED SAMPLEs)")
        early = (a, b, gap)
    _all_skipped(s, smp)
    if s.minor >= 4:
        _skipped_all_ok(s)
    if s.minor >= 4:
        # review 97's M4: a SKIPPED SAMPLE of one tick covers a tick that read no sensor
        # (S6.1's SKIPPED): its counts are the last ones, no motion, overflow or quality read
        for run in _same_boot_runs(s, smp):
            for a, b in zip(run, run[1:]):
                if not _is_skipped(b) or not _one_tick(s, a, b):
                    continue
                for i, (x, y) in enumerate(zip(a.fields["sensors"], b.fields["sensors"])):
                    moved = (x["x_counts"], x["y_counts"]) != (y["x_counts"], y["y_counts"])
                    flags = y["status"] & (ST_MOTION | ST_DXOVF | ST_DYOVF | ST_QFRESH)
                    expect(not moved and not flags,
                           f"sensor {i} at seq {b.fields['seq']}, SKIPPED at one tick a frame "
                           f"(a tick that read no sensor): counts {x['x_counts']},"
                           f"{x['y_counts']} -> {y['x_counts']},{y['y_counts']}, status "
                           f"{y['status']:#04x} (S6.1: SKIPPED marks a tick that read no sensor)")
    skip_ticks = s.info.get("resync_skip_ticks") if s.minor >= 4 else None
    # S6.1.8, S6.2.3 (1.4, review 16's L8): a resync costs exactly resync_skip_ticks SKIPPED
    # ticks, so a shared-clock device that states 0 skips none (wiring 2: S6.1.8's own check)
    expect(not (skip_ticks == 0 and runs and s.info.get("wiring") != Wiring.CLOCK_PER_SENSOR),
           f"{len(runs)} SKIPPED runs (first at seq {runs[0][0].fields['seq'] if runs else 0}) "
           "though INFO says resync_skip_ticks 0: a resync that holds no tick skips none")
    if skip_ticks and s.info["frame_hz"] == s.info["tick_hz"]:
        off = [r for r in whole if len(r) != skip_ticks]   # S6.1.8 (1.4): not cut by loss
        expect(not off, f"a resync of {len(off[0]) if off else 0} SKIPPED ticks at seq "
                        f"{off[0][0].fields['seq'] if off else 0}; INFO says "
                        f"{skip_ticks} per resync (S6.2.3)")
        # review 97's M6: a run a loss touches is at least its longest stretch of SAMPLEs seq
        # one apart, which already shows a resync longer than INFO says
        for r in runs:
            longest = cur = 1
            for a, b in zip(r, r[1:]):
                cur = cur + 1 if (b.fields["seq"] - a.fields["seq"]) % SEQ_MOD == 1 else 1
                longest = max(longest, cur)
            expect(longest <= skip_ticks, f"{longest} SKIPPED SAMPLEs seq one apart from seq "
                                          f"{r[0].fields['seq']}, one tick each: a resync longer "
                                          f"than the {skip_ticks} ticks INFO says (S6.2.3)")
        # review 123's M6: a run a loss touches inside but not at its ends (the SAMPLEs just
        # before and after it seq one apart from it, not SKIPPED) holds one whole resync at
        # least: its t_us span covers skip_ticks ticks or more
        at = {id(e): k for k, e in enumerate(smp)}
        kept = {id(r[0]) for r in whole}
        for r in runs:
            i, j = at.get(id(r[0])), at.get(id(r[-1]))
            if id(r[0]) in kept or i is None or j is None or i == 0 or j + 1 >= len(smp):
                continue
            a, b = smp[i - 1], smp[j + 1]
            if (r[0].fields["seq"] - a.fields["seq"]) % SEQ_MOD != 1 or \
                    (b.fields["seq"] - r[-1].fields["seq"]) % SEQ_MOD != 1:
                continue
            # its span's ticks, first and last included: never fewer than it held
            ticks = round(((r[-1].fields["t_us"] - r[0].fields["t_us"]) % WRAP32)
                          / s.tick_us) + 1
            expect(ticks >= skip_ticks, f"a SKIPPED run from seq {r[0].fields['seq']} to "
                                        f"{r[-1].fields['seq']}, SAMPLEs lost inside it only, "
                                        f"spans {ticks} ticks: a resync shorter than the "
                                        f"{skip_ticks} ticks INFO says (S6.2.3)")
    faulted = any(not x["status"] & ST_OK for e in smp for x in e.fields["sensors"])
    if runs and not faulted:
        raise _Fail(f"{len(runs)} resyncs (SKIPPED SAMPLEs) while every sensor was OK "
                    f"(first at seq {runs[0][0].fields['seq']})")
    if not faulted:
        raise NotApplicable("every sensor OK during the check: no resync, none SKIPPED")
    return (f"{len(runs)} resyncs ({sum(map(len, runs))} SKIPPED SAMPLEs) in {len(smp)}, at "
            f"least {min_gap // 1000} ms apart" + (", or later than a fallback period after an "
                                                    "earlier fallback" if early else ""))


@check("S6.1.8", "clock_per_sensor", "one SCLK per sensor (wiring 2): no tick SKIPPED while a sensor is OK")
def _clock_per_sensor(s: Session) -> str:
    if s.info.get("wiring") != Wiring.CLOCK_PER_SENSOR:
        raise NotApplicable(f"wiring {s.info.get('wiring')}: a resync may skip ticks (shared clock)")
    smp = _stream(s).samples
    # 1.3: "unless every sensor is being resynced at once (then none is OK)"
    # review 114's H1: a sensor held, then back within the interval, is OK|REINIT
    skipped = [e for e in smp if _is_skipped(e) and any(
        x["status"] & ST_OK and not x["status"] & ST_REINIT for x in e.fields["sensors"])]
    expect(not skipped, f"{len(skipped)} SAMPLEs flagged SKIPPED with one SCLK per sensor "
           f"while a sensor was OK (first at seq {skipped[0].fields['seq'] if skipped else 0}): "
           "a resync must hold only the resynced sensor's clock")
    if s.minor >= 4 and s.info["frame_hz"] == s.info["tick_hz"]:
        # S6.1.8 (5) (1.4, review 32's M1): a hold of every line at most tick_hz / 10 ticks,
        # judged where a SAMPLE is a tick, on runs no loss touches
        whole: list[list[Event]] = []
        _skipped_runs(s, smp, whole)
        most = hold_ticks(s.info)
        long = [r for r in whole if len(r) > most]
        expect(not long, f"a hold of every line {len(long[0]) if long else 0} SKIPPED ticks long "
                         f"at seq {long[0][0].fields['seq'] if long else 0}: with wiring 2 at most "
                         f"tick_hz / 10 = {most}")
    faulted = sum(1 for e in smp if any(not x["status"] & ST_OK for x in e.fields["sensors"]))
    return f"no SKIPPED SAMPLE with a sensor OK in {len(smp)} ({faulted} with a sensor not OK)"


@check("S6.1.8", "skipped_seen", "the fallback resync of an all-ones line shows as SKIPPED, as INFO states")
def _skipped_seen(s: Session) -> str:
    if s.minor < 4:
        raise NotApplicable(f"a 1.{s.minor} device does not state its resync timing in INFO")
    fb = s.info.get("fallback_resync_ms", 0)
    if s.info.get("wiring") == Wiring.CLOCK_PER_SENSOR or not fb or not s.info.get(
            "resync_skip_ticks"):
        raise NotApplicable("INFO: no fallback resync, or one that skips no tick")
    ones = [i for i, p in enumerate(s.info["sensors"]) if p["product_id1"] == 0xFF]
    if not ones:
        raise NotApplicable("no sensor whose line reads all ones (INFO product_id1 0xFF)")
    w = s.window(2.2 * fb * 1000 + 2 * s.period_us)
    smp = w.samples
    if not all(e.fields["sensors"][i]["status"] & ST_FAULT for e in smp for i in ones):
        raise NotApplicable(f"sensor(s) {ones} did not stay FAULT through the window")
    others = [i for i in range(s.info["n"]) if i not in ones and any(
        not e.fields["sensors"][i]["status"] & ST_OK for e in smp)]
    runs = _skipped_runs(s, smp)
    _all_skipped(s, smp)
    span = (smp[-1].fields["t_us"] - smp[0].fields["t_us"]) % WRAP32 if smp else 0
    # S6.1.8 (7): a fallback at most f_t + r + 1 ticks after the one before, later by r + 1 per
    # other (garbage) resync between (review 6's H2: a floor of span / fallback_resync_ms
    # failed a legal device on a long window); every run found may be such a resync, which
    # only lowers the floor. f_t = ceil(fallback_resync_ms * tick_hz / 1000) (review 27's M1:
    # the unrounded ms asked for too many runs over a long enough window)
    r_us = (s.info.get("resync_skip_ticks", 0) + 1) * s.tick_us
    f_us = -(-fb * s.info["tick_hz"] // 1000) * s.tick_us
    # review 66's H3: two fallbacks make two runs only when a whole interval of no held tick
    # lies between them, sure when f_t >= 2 F - 1 (F = tick_hz / frame_hz); below it runs
    # may merge (at 1 frame/s every SAMPLE SKIPPED, one run) and the count says nothing
    frame_t = s.info["tick_hz"] // s.info["frame_hz"]
    if f_us / s.tick_us < 2 * frame_t - 1:
        raise NotApplicable(f"fallback period {f_us / s.tick_us:.0f} ticks under two frame periods "
                            f"({frame_t} ticks each): resyncs' SKIPPED runs may merge")
    def want(part: list[Event]) -> tuple[int, int, int]:
        """(runs, the least number of them, span us) over SAMPLEs ``part``, seq one apart."""
        if len(part) < 2:
            return 0, 0, 0
        got = _skipped_runs(s, part)
        length = (part[-1].fields["t_us"] - part[0].fields["t_us"]) % WRAP32
        # the overrun ticks HEALTH counts across it are not run (review 45's M3)
        over_us = _overrun_us(s, part[0], part[-1])
        # S6.1.8 (8) (review 53's M2): a fallback that falls due while init writes hold the
        # slot may wait up to 6 + r ticks per init; each REINIT SAMPLE is one such init
        inits = _inits_in(s, part)
        defer_us = inits * (CPI_ANSWER_TICKS + s.info.get("resync_skip_ticks", 0)) * s.tick_us
        # review 115's M2: in a span of L, fallbacks at most P = f_t + r + 1 ticks apart start
        # floor((L - F) / P) times or more (the first within P of the span's start, each seen
        # by its first SKIPPED SAMPLE, up to F ticks after it): no whole period of slack
        least = int((length - over_us - defer_us - len(got) * r_us - s.period_us)
                    // (f_us + r_us))
        return len(got), least, length
    # review 69's Q8: a lost SAMPLE between two runs makes them one, so (review 123's M6)
    # each stretch of SAMPLEs seq one apart is judged on its own, and the whole by one run
    parts, cur = [], smp[:1]
    for a, b in zip(smp, smp[1:]):
        if (b.fields["seq"] - a.fields["seq"]) % SEQ_MOD != 1:
            parts.append(cur)
            cur = []
        cur.append(b)
    parts.append(cur)
    # review 132's H2: another line not OK may answer garbage, whose resyncs (every few
    # ticks) merge the fallbacks' runs into one: then only one run is owed
    for part in ([] if others else parts if len(parts) > 1 else [smp]):
        got, least, length = want(part)
        expect(got >= least, f"{got} resyncs (SKIPPED runs) in {length / 1e6:.2f} s "
               + ("" if len(parts) == 1 else "of SAMPLEs seq one apart ")
               + f"with sensor(s) {ones} reading all ones; INFO says a fallback resync every "
               f"{fb} ms, each {s.info['resync_skip_ticks']} SKIPPED tick(s): every tick that "
               "read no sensor is flagged")
    expect(len(runs) >= 1, f"no resync (SKIPPED run) in {span / 1e6:.2f} s with sensor(s) "
           f"{ones} reading all ones; INFO says a fallback resync every {fb} ms")
    # S6.1.8 (7): the bound from below too (device 10's fallback_fast). With every other sensor
    # OK throughout no probe finds a garbage line, so every run is a fallback resync, and two
    # lie at least f_t + r ticks apart: at least fallback_resync_ms less one frame period (S10.1's
    # allowance for a run's start within its SAMPLE). Runs sooner than the back-off after the
    # one before are S6.1.8.resync_rate's to judge (its early runs), so not here
    early_us, fb_least_us = _resync_least(s)
    if all(x["status"] & ST_OK for e in smp for i, x in enumerate(e.fields["sensors"])
           if i not in ones):
        early = [(a, b) for a, b in _spaced_runs(s, smp, runs)
                 if early_us <= (b[0].fields["t_us"] - a[0].fields["t_us"]) % WRAP32
                 < fb_least_us]
        if len(early) == 1:
            # review 71's M2: a line the INFO saw all ones may answer garbage at a probe
            # between (S6.1.8 (6)), whose resync may come resync_first_ms after a fallback
            raise _Inconclusive("one pair of resyncs sooner than the fallback period: a garbage "
                                "answer of the line between (a loose connector)? rerun")
        at = {id(e): k for k, e in enumerate(smp)}
        frame_ticks = max(1, s.info["tick_hz"] // s.info["frame_hz"])
        late: list[str] = []
        for a, b in _spaced_runs(s, smp, runs):
            gap = (b[0].fields["t_us"] - a[0].fields["t_us"]) % WRAP32
            expect(gap < early_us or gap >= fb_least_us,
                   f"resyncs (SKIPPED runs) at seq {a[0].fields['seq']} and {b[0].fields['seq']}, "
                   f"{gap} us apart with only sensor(s) {ones} faulted, reading all ones (so both "
                   f"fallback resyncs); INFO says a fallback every {fb} ms")
            # review 137's M1: and from above, each pair of runs next to each other: the
            # fallback at most f_t + r + 1 ticks that run after the one before, each run's
            # first SKIPPED SAMPLE up to F - 1 ticks after its resync's tick, later by the
            # overrun ticks and (8)'s waits; judged where no SAMPLE between was lost (a run
            # may hide in it)
            between = smp[at[id(a[0])]:at[id(b[0])] + 1]
            if any((y.fields["seq"] - x.fields["seq"]) % SEQ_MOD != 1
                   for x, y in zip(between, between[1:])):
                continue
            most = (f_us + r_us + (frame_ticks - 1) * s.tick_us + _overrun_us(s, a[0], b[0])
                    + _inits_in(s, between) * (CPI_ANSWER_TICKS + s.info.get("resync_skip_ticks", 0))
                    * s.tick_us)
            if gap > most + 0.5:
                late.append(f"resyncs (SKIPPED runs) at seq {a[0].fields['seq']} and "
                            f"{b[0].fields['seq']}, {gap} us apart with no SAMPLE lost and no "
                            f"run between (at most {most:.0f} us: f_t + r + 1 ticks, a frame "
                            "less a tick, overruns, (8)'s waits)")
        # as from below: a line the INFO saw all ones may answer garbage at one probe within
        # the back-off, which ends the fallback's stretch with no resync to show it
        if len(late) == 1:
            raise _Inconclusive(f"one pair of fallback resyncs later than INFO's {fb} ms allow: "
                                f"{late[0]}; a garbage answer of the line between (a loose "
                                "connector) restarts the stretch unseen: rerun")
        expect(not late, f"{len(late)} pairs of fallback resyncs later than INFO's {fb} ms "
                         f"allow, with only sensor(s) {ones} faulted, reading all ones, e.g. "
                         f"{late[0] if late else ''}")
    return (f"{len(runs)} resyncs in {span / 1e6:.2f} s with sensor(s) {ones} reading all ones "
            f"(fallback every {fb} ms)")


def _inits_in(s: Session, smp: list[Event]) -> int:
    """S6.1.8 (8) (1.4, review 132's H3): the inits whose writes a resync may wait for, each
    6 + r ticks, that SAMPLEs ``smp`` can hold: per SAMPLE, per sensor REINIT in it, as many
    as its interval of F = tick_hz / frame_hz ticks holds returns, ceil(F / 2) (a return
    needs a tick not OK before its first OK one)."""
    per = -(-max(1, s.info["tick_hz"] // max(1, s.info["frame_hz"])) // 2)
    return per * sum(1 for e in smp for x in e.fields["sensors"] if x["status"] & ST_REINIT)


def _spaced_runs(s: Session, smp: list[Event], runs: list[list[Event]]):
    """Two SKIPPED runs next to each other, of one boot, whose spacing the SAMPLEs show
    (review 118's H2): not from a run at the window's first SAMPLE or a boot's first one,
    which may have begun before it (its first SKIPPED SAMPLE is then no start)."""
    firsts = {id(r[0]) for r in _same_boot_runs(s, smp) if r}
    boots, where = _boots(s).of, s.derived("log_index", _log_index)[0]
    for a, b in zip(runs, runs[1:]):
        if id(a[0]) in firsts or boots[where[id(a[0])]] != boots[where[id(b[0])]]:
            continue
        yield a, b


def _resync_least(s: Session) -> tuple[float, float]:
    """S6.1.8 (6), (7): the least spacing of two SKIPPED runs, first SAMPLE to first SAMPLE,
    after any resync and of a fallback after a fallback, in us. 1.4 (review 115's M1): in
    ticks, resync to resync, resync_first_t + r + 1 and f_t + r, the held ticks included
    (the back-off counts only ticks that read the bus), less F - 1 (a run's first SKIPPED
    SAMPLE closes the interval of its resync's next tick, anywhere in a frame of F ticks);
    older minors: the ms less one frame period."""
    first = (s.info.get("resync_first_ms") if s.minor >= 4 else None) or RESYNC_MIN_US // 1000
    fb = s.info.get("fallback_resync_ms", 0) if s.minor >= 4 else 0
    if s.minor < 4 or not s.info.get("resync_first_ms"):
        return first * 1000 - s.period_us, fb * 1000 - s.period_us
    hz, r = s.info["tick_hz"], s.info.get("resync_skip_ticks", 0)
    frame_t = max(1, hz // s.info["frame_hz"])

    def ticks(ms: int) -> int:
        return -(-ms * hz // 1000)
    return ((ticks(first) + r + 1 - (frame_t - 1)) * s.tick_us - 0.5,
            (ticks(fb) + r - (frame_t - 1)) * s.tick_us - 0.5)


def _answers_garbage(pid: int) -> bool:
    """S6.2, S6.1.8 (6): a FAULT sensor's INFO product_id1 (its latest probe's answer) that is
    neither a valid ID nor the all-ones 0xFF of an empty line: the line answers garbage."""
    return pid not in VALID_ID1 and pid != 0xFF


@check("S6.1.8", "garbage_resynced", "a line answering garbage is resynced at least as often as "
       "INFO's back-off cap says")
def _garbage_resynced(s: Session) -> str:
    # S6.1.8 (6), 1.4 (device 11's Q-M5): a probe that finds a garbage line past the back-off
    # cap makes a resync come in the next tick. Only that upper bound: the lower one
    # (resync_first_ms) is S6.1.8.resync_rate's
    if s.minor < 4:
        raise NotApplicable(f"a 1.{s.minor} device does not state its resync timing in INFO")
    skip = s.info.get("resync_skip_ticks", 0)
    if s.info.get("wiring") == Wiring.CLOCK_PER_SENSOR or not skip:
        raise NotApplicable("INFO: a resync that skips no tick (wiring 2 or resync_skip_ticks 0)")
    bad = [i for i, p in enumerate(s.info["sensors"]) if _answers_garbage(p["product_id1"])]
    if not bad:
        raise NotApplicable("no sensor whose line answers garbage (INFO product_id1 neither a "
                            "valid ID nor 0xFF)")
    cap = s.info["resync_max_ms"]
    # S6.1.8 (6): a probe that finds a garbage line when resync_max_t + r + 1 ticks that run
    # have passed since the resync before makes a resync come in the next tick. The wire shows
    # a probe's answer only in INFO (product_id1 of a FAULT sensor: its latest probe's), so
    # the suite asks GET_INFO every GARBAGE_POLLS-th of the window and judges each answer that
    # shows garbage: a line whose answers change between probes (review 36's M3) can then be
    # late legally only where no INFO saw it answer garbage
    cap_t = -(-cap * s.info["tick_hz"] // 1000)
    start = s.obs.fence() + 1
    asked = []
    for _ in range(GARBAGE_POLLS):
        s.obs.wait_device_time(int(2.2 * cap * 1000 / GARBAGE_POLLS) + s.period_us)
        _, _, info, j = _answer_info(s)
        asked.append((j, info))
    end = s.obs.mark()
    s.used.append((start, end))
    smp = s.obs.ok(MsgType.SAMPLE, start, end)
    if not all(e.fields["sensors"][i]["status"] & ST_FAULT for e in smp for i in bad):
        raise NotApplicable(f"sensor(s) {bad} did not stay FAULT through the window")
    where = {id(x.event): k for k, x in enumerate(s.obs.log[start:end], start)}
    runs = _skipped_runs(s, smp)
    judged, told = 0, []
    for j, info in asked:
        if not any(_answers_garbage(info.fields["sensors"][i]["product_id1"]) for i in bad):
            continue
        before = [e for e in smp if where[id(e)] < j]
        after = [e for e in smp if where[id(e)] > j]
        if not before or not after:
            continue
        # the newest resync before: the newest SKIPPED SAMPLE before this INFO (review 66's
        # H2: below frame_hz = tick_hz one run may hold several resyncs, the last of them
        # late in it; each resync's tick is no later than the t_us of a SKIPPED SAMPLE of
        # its run), or (none in the window) the window's first SAMPLE
        ref = next((e for e in reversed(before) if _is_skipped(e)), before[0])
        # the probe the INFO reports came at most 7 ticks before the tick of the SAMPLE just
        # before it (S6.1.8 (2)); the resync it made due comes in the tick after it, and shows
        # in a SAMPLE at most 2 ticks and a frame period after the SAMPLE just after the INFO
        last, nxt = before[-1], after[0]
        since_us = ((last.fields["t_us"] - ref.fields["t_us"]) % WRAP32 - 7 * s.tick_us
                    - _overrun_us(s, ref, last))
        if since_us < (cap_t + skip + 1) * s.tick_us:
            continue
        judged += 1
        inits = _inits_in(s, [e for e in smp if where[id(ref)] <= where[id(e)] <= where[id(nxt)]])
        # + 2 frame periods: the SAMPLE just after the INFO may have been produced up to a
        # frame period before the INFO was queued (S7.5: at most one SAMPLE waits to be
        # queued; review 69's Q4), and the run shows in the SAMPLE after the resync's ticks
        due_us = (nxt.fields["t_us"] + (2 + inits * (CPI_ANSWER_TICKS + skip)) * s.tick_us
                  + 2 * s.period_us)
        came = [e for e in smp if where[id(e)] > j and _is_skipped(e)]
        # review 123's M6: only a loss before the due SAMPLE can hide the run
        upto = [e for e in smp if where[id(last)] <= where[id(e)]]
        reach = (due_us - nxt.fields["t_us"]) + _overrun_us(s, nxt, upto[-1])
        cut = next((k for k, e in enumerate(upto) if where[id(e)] > where[id(nxt)] and
                    (e.fields["t_us"] - nxt.fields["t_us"]) % WRAP32 > reach), None)
        seqs = [e.fields["seq"] for e in upto[:None if cut is None else cut + 1]]
        lost = any((y - x) % SEQ_MOD != 1 for x, y in zip(seqs, seqs[1:]))
        ok = bool(came) and (came[0].fields["t_us"] - nxt.fields["t_us"]) % WRAP32 <= (
            due_us - nxt.fields["t_us"]) + _overrun_us(s, nxt, came[0])
        if not ok and lost:
            continue    # a run may hide in the lost SAMPLEs
        expect(ok, f"the INFO at log index {j} says sensor(s) {bad} answered garbage "
                   f"(product_id1 {[hex(info.fields['sensors'][i]['product_id1']) for i in bad]})"
                   f" {since_us / 1e3:.0f} ms or more after the last resync (SKIPPED run at seq "
                   f"{ref.fields['seq']}), beyond the back-off cap resync_max_ms {cap} + "
                   f"resync_skip_ticks {skip}: S6.1.8 (6) wants a resync in the next tick, yet no "
                   f"SKIPPED SAMPLE came by t_us {due_us}")
        told.append(f"{since_us / 1e3:.0f} ms")
    if not judged:
        return (f"{len(runs)} resyncs with sensor(s) {bad} answering garbage; no INFO saw the "
                f"line garbage beyond the back-off cap ({cap} ms) after a resync")
    return (f"{len(runs)} resyncs with sensor(s) {bad} answering garbage; {judged} INFO(s) saw "
            f"it garbage past the back-off cap ({', '.join(told)} after a resync), each "
            "followed by one")


def _acks_get_health(e: Event | None, s: Session | None = None) -> bool:
    """``e`` (the decoded frame before a HEALTH) is GET_HEALTH's ACK: that HEALTH answers it
    (S7.6: the very next frame), it is not periodic; with ``s``, only an ACK of a GET_HEALTH
    the suite sent (``_asked``)."""
    if s is not None:
        return _asked(s, e, MsgType.GET_HEALTH)
    return e is not None and e.type is MsgType.ACK and e.fields["cmd"] == MsgType.GET_HEALTH


def _asked(s: Session, e: Event | None, cmd: MsgType) -> bool:
    """``e`` is an ACK of ``cmd`` that the suite asked for: its `tag` one the suite sent with
    that command (S10.1, 1.4, review 123's H1: an answer no command asked for, which no row
    judges, widens no bound and ends no judged stretch); a log with no record of what was
    sent (a synthetic one) takes every such ACK."""
    if not _is_ack(e, cmd):
        return False
    sent = getattr(s.obs, "sent", None)
    if sent is None:
        return True
    return _sent_for(s, e) in (int(cmd), None)


def _sent_for(s: Session, e: Event) -> int | None | bool:
    """The command (None: a hand-built frame) of the latest sending of answer ``e``'s `tag`
    before it in the log, or False when the suite sent that tag never before it (review 125's
    note on `_asked`: the tag counter runs 1 .. 255, so an old tag is tied to its latest
    sending, not to any)."""
    k = s.derived("log_index", _log_index)[0].get(id(e), len(s.obs.log))
    latest = False
    for a, tag, c in s.obs.sent:
        if a > k:
            break
        if tag == e.fields["tag"]:
            latest = c
    return latest


def _unsolicited_healths(s: Session, w: Window) -> list[tuple[int, Event]]:
    out = []
    prev = None
    for j in range(w.start, w.end):
        e = s.obs.log[j].event
        if e.ok and e.type is MsgType.HEALTH and not _acks_get_health(prev, s):
            out.append((j, e))
        if e.ok and is_device_frame(e.type) and not e.other_n:   # S7.6: as S6.2.4 (a) counts
            prev = e
    return out


def _one_boot(s: Session, hs: list[tuple[int, Event]]) -> list[tuple[int, Event]]:
    """The HEALTHs of the boot with the most of them (S6.2.4: a reboot restarts t_us and the
    counters, so HEALTHs are compared within a boot)."""
    boots = _boots(s)
    by: dict[int, list[tuple[int, Event]]] = {}
    for j, h in hs:
        by.setdefault(boots.of[j], []).append((j, h))
    return max(by.values(), key=len) if by else []


def _periodic_healths(s: Session) -> tuple[Window, list[tuple[int, Event]]]:
    """A stream window with at least two unsolicited HEALTHs (S7.6: one a second) of one boot,
    and them."""
    w = _stream(s)
    for periods in (2.2, 4.4):   # a device late with its HEALTHs still gets two, to be judged
        if len(_one_boot(s, _unsolicited_healths(s, w))) >= 2 or s.health_waited:
            break
        s.stream = w = s.window(periods * HEALTH_PERIOD_US)
    s.health_waited = True       # once: the next checks judge the same window
    hs = _one_boot(s, _unsolicited_healths(s, w))
    if len(hs) < 2:
        # review 106's H2: a reboot in the window, or periodic HEALTHs dropped and counted
        # (tx_bytes_dropped grew by one's wire bytes or more since the window's first HEALTH
        # or the boot), leaves fewer than two to see without breaking S7.6
        if any(w.start <= at < w.end for at, _why, _last in _boots(s).starts):
            raise _Inconclusive(f"{len(hs)} unsolicited HEALTH of one boot in the window, and "
                                "the device rebooted in it (S6.2.4)")
        h, _ = s.health()
        was = hs[0][1].fields["tx_bytes_dropped"] if hs else 0
        if (h["tx_bytes_dropped"] - was) % WRAP32 >= 35 + 6 * s.info["n"]:
            raise _Inconclusive(f"{len(hs)} unsolicited HEALTH of one boot in the window, and "
                                f"tx_bytes_dropped grew by {(h['tx_bytes_dropped'] - was) % WRAP32} "
                                "bytes meanwhile: periodic HEALTHs dropped and counted (S7.5)?")
    expect(len(hs) >= 2, f"{len(hs)} unsolicited HEALTH of one boot in {len(w.samples)} SAMPLEs")
    return w, hs


def _wire_sizes(s: Session) -> tuple[int, int]:
    """S6.3's wire bytes (payload + 6) of a SAMPLE (13 + 10 n, 13 more with the gyro block)
    and of a periodic HEALTH (35 + 6 n)."""
    n = s.info["n"]
    return 13 + 10 * n + (13 if s.info.get("gyro") else 0), 35 + 6 * n


def _split_exists(total: int, samples: int, xs: range, hs: range, sample_wire: int,
                  health_wire: int) -> bool:
    """S10.1's split of a `tx_bytes_dropped` growth: ``total`` = a SAMPLEs' + x NAKs' + h
    periodic HEALTHs' wire bytes exactly, for some a <= ``samples`` (the frames_dropped
    growth: a SAMPLE dropped before it reached the buffer adds no byte), x in ``xs``, h in
    ``hs``. The one search `S7.6.health_period`, `S6.3.frames_dropped` and
    `S8.1.garbage_naks` share, each with its own bounds."""
    for x in xs:
        for h in hs:
            rest = total - x * NAK_WIRE_BYTES - h * health_wire
            if rest >= 0 and rest % sample_wire == 0 and rest // sample_wire <= samples:
                return True
    return False


def _healths_in_dropped(grew: int, samples: int, sample_wire: int, health_wire: int,
                        want: int, naks: int = 0) -> bool:
    """S10.1 (review 6's M5, review 7's H2): ``grew`` bytes of tx_bytes_dropped are a SAMPLEs',
    x NAKs' and h periodic HEALTHs' wire bytes exactly, a <= ``samples``, x <= ``naks`` (the
    bad_commands growth: S8.1.garbage_naks' burst may lose NAKs beyond S7.5's reserve, review
    17's M1), h == ``want`` (review 141's M3: exactly the k - 1 due between, S6.3.frames_dropped's
    bound from above, one split for both rows)."""
    return _split_exists(grew, samples, range(min(naks, grew // NAK_WIRE_BYTES) + 1),
                         range(want, want + 1), sample_wire, health_wire)


@check("S7.6", "health_period", "HEALTH about once per second (device time, 1 s +-10 %)")
def _health_period(s: Session) -> str:
    # S7.6: a HEALTH right after a damaged frame may answer a GET_HEALTH whose ACK that was:
    # not judged as periodic (the spacing across it then has that damaged frame between)
    at = [(j, e) for j, e in _periodic_healths(s)[1] if s.obs.log[j - 1].event.ok or not j]
    hs = [e for _, e in at]
    gaps = [(b.fields["t_us"] - a.fields["t_us"]) % WRAP32 for a, b in zip(hs, hs[1:])]
    # S7.6, S7.5 (1.4): k s apart when the k - 1 between were dropped and counted (their wire
    # bytes, 35 + 6 n each, in tx_bytes_dropped)
    sample_wire, wire = _wire_sizes(s)
    # 1.4 (review 93's M1): exactly 1 s plus the overrun ticks (S7.6); 10 % before
    tol = 0.5 if s.minor >= 4 else HEALTH_TOLERANCE * HEALTH_PERIOD_US
    off, dropped, hidden = [], 0, []
    for (ja, a), (jb, b), g0 in zip(at, at[1:], gaps):
        if any(_is_ack(x.event, MsgType.RESET_COUNTERS) for x in s.obs.log[ja:jb]):
            # review 80's H5: the counters restarted between: tick_overruns says nothing;
            # review 129's F1 (1.4): the SAMPLE steps between show the overrun ticks
            wrong = _spacing_across_reset(s, ja, jb, a, b) if s.minor >= 4 else None
            if wrong is not None:
                off.append(g0)
            continue
        # S7.6: exactly k s plus a tick period per overrun tick between (review 69's Q7: over
        # k s with dropped HEALTHs the legal 1 % of overruns outgrows the 10 % of one second);
        # a RESET_COUNTERS between (tick_overruns back to 0) allows none
        over = (b.fields["tick_overruns"] - a.fields["tick_overruns"]) % WRAP32
        g = g0 - (over * s.tick_us if over < WRAP32 // 2 else 0)
        k = round(g / HEALTH_PERIOD_US)
        if abs(g - HEALTH_PERIOD_US) <= tol:
            continue
        if s.minor == 0 and any(_is_ack(x.event, MsgType.GET_HEALTH) for x in s.obs.log[ja:jb]):
            continue    # S7.6 (review 70's M1): 1.0 stated no order, its answer is not known
        grew = (b.fields["tx_bytes_dropped"] - a.fields["tx_bytes_dropped"]) % WRAP32
        samples = (b.fields["frames_dropped"] - a.fields["frames_dropped"]) % WRAP32
        naks = (b.fields["bad_commands"] - a.fields["bad_commands"]) % WRAP32
        if k >= 2 and abs(g - k * HEALTH_PERIOD_US) <= tol and _healths_in_dropped(
                grew, samples, sample_wire, wire, k - 1, naks):
            dropped += k - 1
            continue
        if s.obs.damaged(ja, jb):
            # S7.6: a damaged frame between may be GET_HEALTH's ACK, so the HEALTH after it an
            # answer that looks periodic (a CRC error on a link that cannot damage bytes is
            # S3's to FAIL, not this check's)
            hidden.append(g0)
            continue
        off.append(g0)
    if hidden and not off:
        raise _Inconclusive(f"unsolicited-looking HEALTHs {hidden} us apart with a damaged frame "
                            "between (an answer to GET_HEALTH whose ACK was damaged?)")
    expect(not off, f"unsolicited HEALTHs {off} us apart (want 1 s "
                    + ("exactly, plus a tick per overrun tick" if s.minor >= 4 else "+-10 %")
                    + f", or k s with the k - 1 between counted in tx_bytes_dropped, {wire} "
                    "bytes each)")
    return (f"{len(hs)} unsolicited HEALTHs, t_us steps {gaps}"
            + (f" ({dropped} dropped and counted)" if dropped else ""))


def _spacing_across_reset(s: Session, ja: int, jb: int, a: Event, b: Event) -> float | None:
    """S7.6 (1.4, review 129's F1): RESET_COUNTERS does not move the HEALTH phase, so two
    periodic HEALTHs with its ACK between are k s apart plus the overrun ticks between, which
    the SAMPLE steps show (each step one frame period plus a tick per overrun tick): with
    the SAMPLEs from the last at or before the first HEALTH's t_us to the first at or after
    the second's `seq` one apart, no SET_FRAME_RATE or SET_CPI ACK between, the spacing less
    k s (k - 1 HEALTHs between dropped: the reset hides whether they were counted, not their
    grid) must lie within the overrun ticks of the steps inside and of those that cover the
    two. None when it fits or cannot be judged, else the spacing's excess in us."""
    log, boots = s.obs.log, _boots(s).of
    ta, tb = a.fields["t_us"], b.fields["t_us"]
    span = (tb - ta) % WRAP32
    smp = []
    lo = ja
    while lo > 0 and not (log[lo].event.ok and log[lo].event.type is MsgType.SAMPLE
                          and not log[lo].event.other_n
                          and (ta - log[lo].event.fields["t_us"]) % WRAP32 < WRAP32 // 2):
        lo -= 1
    for k in range(lo, len(log)):
        e = log[k].event
        if boots[k] != boots[ja]:
            return None
        if _asked(s, e, MsgType.SET_FRAME_RATE) or _asked(s, e, MsgType.SET_CPI):
            return None
        if e.ok and e.type is MsgType.SAMPLE and not e.other_n:
            smp.append(e)
            if k > jb and (e.fields["t_us"] - tb) % WRAP32 < WRAP32 // 2:
                break
    else:
        return None
    if len(smp) < 2 or any((y.fields["seq"] - x.fields["seq"]) % SEQ_MOD != 1
                           for x, y in zip(smp, smp[1:])):
        return None
    inner = outer = 0
    for x, y in zip(smp, smp[1:]):
        extra = round(((y.fields["t_us"] - x.fields["t_us"]) % WRAP32 - s.period_us) / s.tick_us)
        if extra < 0:
            return None      # S7.4.spacing's to judge
        outer += extra
        if (x.fields["t_us"] - ta) % WRAP32 < WRAP32 // 2 and \
                (tb - y.fields["t_us"]) % WRAP32 < WRAP32 // 2:
            inner += extra
    # review 133's M1: at any k (k - 1 HEALTHs between dropped: whole seconds still)
    k = max(1, round((span - inner * s.tick_us) / HEALTH_PERIOD_US))
    excess = span - k * HEALTH_PERIOD_US
    if inner * s.tick_us - 0.5 <= excess <= outer * s.tick_us + 0.5:
        return None
    return excess


AFTER_SAMPLE_REACH_US = 2_000_000   # S7.6.after_sample: SAMPLEs within 2 s before a HEALTH
HEALTH_LATE_US = 100_000   # S7.6 (1.4): a periodic HEALTH queued within 100 ms + a tick


@check("S7.6", "after_sample", "a periodic HEALTH comes after the SAMPLEs of its due tick")
def _health_after_sample(s: Session) -> str:
    """S7.6 (1.4, review 74's M4): when a SAMPLE is due in a periodic HEALTH's tick the SAMPLE
    goes first, and the SAMPLEs of earlier ticks are queued before it (at most one waits,
    S7.5): no SAMPLE of its boot whose `t_us` is at or before the HEALTH's comes after it. An
    answering HEALTH (its `t_us` the newest tick counted when it answers) is not judged, nor
    one after a damaged frame (the ACK of a GET_HEALTH it may answer)."""
    if s.minor < 4:
        raise NotApplicable(f"a 1.{s.minor} device (1.4 ordered a HEALTH after its tick's SAMPLE)")
    _stream(s)
    log, boots = s.obs.log, _boots(s)
    judged, bad, late = 0, [], []
    reach = HEALTH_LATE_US + s.tick_us
    for j, h in _unsolicited_healths(s, Window(0, len(log), [])):
        if j and not log[j - 1].event.ok:
            continue
        t = h.fields["t_us"]
        # S7.6 (1.4, review 125's M4): queued before any SAMPLE more than 100 ms and a tick
        # after its due tick (a late main loop's SAMPLEs of later ticks, only so late)
        for k in range(j - 1, -1, -1):
            e = log[k].event
            if boots.of[k] != boots.of[j]:
                break
            if not (e.ok and e.type is MsgType.SAMPLE) or e.other_n:
                continue
            ahead = (e.fields["t_us"] - t) % WRAP32
            if ahead >= WRAP32 // 2:
                break       # at or before its tick: the SAMPLEs before are older still
            if ahead > reach:
                late.append(f"HEALTH t_us {t} after SAMPLE seq {e.fields['seq']} t_us "
                            f"{e.fields['t_us']}")
                break
        for k in range(j + 1, len(log)):
            e = log[k].event
            if boots.of[k] != boots.of[j]:
                break
            if not (e.ok and e.type is MsgType.SAMPLE) or e.other_n:
                continue
            back = (t - e.fields["t_us"]) % WRAP32
            if back < WRAP32 // 2 and back > AFTER_SAMPLE_REACH_US:
                break       # review 80's H4: no SAMPLE of its tick, a clock far away
            if back < WRAP32 // 2:
                bad.append(f"HEALTH t_us {t} before SAMPLE seq {e.fields['seq']} t_us "
                           f"{e.fields['t_us']}")
            else:
                judged += 1
                break
    expect(not bad, f"{len(bad)} periodic HEALTHs queued before a SAMPLE of their due tick or "
                    f"an earlier one, e.g. {bad[0] if bad else ''} (S7.6: the SAMPLE goes first)")
    expect(not late, f"{len(late)} periodic HEALTHs queued after a SAMPLE more than "
                     f"{reach / 1000:g} ms after their due tick, e.g. {late[0] if late else ''} "
                     "(S7.6: 100 ms and one tick period at most)")
    if not judged:
        raise NotApplicable("no periodic HEALTH with a SAMPLE after it")
    return (f"{judged} periodic HEALTHs, each after every SAMPLE of its due tick and before "
            f"any more than {reach / 1000:g} ms after it")


def _newest(s: Session, mtype: MsgType, j: int, boot: int) -> int | None:
    """Log index of the newest decoded ``mtype`` (SAMPLEs of the stream's n) before log index
    ``j`` in boot ``boot``, or None."""
    log, of = s.obs.log, _boots(s).of
    for k in range(j - 1, -1, -1):
        if of[k] != boot:
            return None
        e = log[k].event
        if e.ok and e.type is mtype and not e.other_n:
            return k
    return None


def _health_runs(s: Session) -> tuple[list[list[tuple[int, Event]]], dict[int, int | None]]:
    """The logged HEALTHs in runs of one boot with no RESET_COUNTERS between (S6.3.2), and
    for every HEALTH the log index of the newest SAMPLE of its boot before it (None: none)."""
    boots = _boots(s)
    log = s.obs.log
    # S6.3.2 holds "between two HEALTHs of one boot with no RESET_COUNTERS between", answers
    # to GET_HEALTH included (S7.6: their counters are those at the instant they are
    # queued), so every such pair in the log is judged: a count that goes wrong only around
    # the commands shows between their GET_HEALTHs, where no periodic pair looks. A pair is
    # judged from
    # the first HEALTH with a SAMPLE of its boot before it (at frame_hz 1 a boot's first
    # periodic HEALTH may come before its first SAMPLE, device 11's b23); a RESET_COUNTERS'
    # ACK between ends it, and the HEALTH before that ACK is left out too (the reset may
    # come into force before an answer queued ahead of its ACK)
    resets = [k for k, x in enumerate(log) if _is_ack(x.event, MsgType.RESET_COUNTERS)]
    last = {j: _newest(s, MsgType.SAMPLE, j, boots.of[j])
            for j, _h in s.derived("log_index", _log_index)[1]}
    # review 136's L1: a HEALTH between a boot's last SAMPLE and the next boot's start is of
    # either boot (S6.3.1): in no run
    between = s.derived("between_boots", _between_boots)
    hs = [(j, h) for j, h in s.derived("log_index", _log_index)[1] if last[j] is not None
          and j not in between]
    runs: list[list[tuple[int, Event]]] = []     # HEALTHs of one boot, no reset between
    for (j, h), nxt in zip(hs, hs[1:] + [(len(log), None)]):
        if any(j < r <= nxt[0] for r in resets):
            runs.append([])         # the HEALTH before a reset's ACK: left out
        elif runs and runs[-1] and boots.of[runs[-1][-1][0]] == boots.of[j]:
            runs[-1].append((j, h))
        else:
            runs.append([(j, h)])
    return runs, last


@check("S6.3.2", "produced", "frames_sent + frames_dropped moves exactly like seq")
def _health(s: Session) -> str:
    periodic = _periodic_healths(s)[1]
    boots = _boots(s)
    log = s.obs.log
    runs, last = s.derived("health_runs", _health_runs)
    # each HEALTH against the one before it and against the run's first: the bounds d1, d2
    # do not add up over consecutive pairs, so the long pair catches what short ones allow
    pairs = [(a, b) for run in runs for k, b in enumerate(run[1:], start=1)
             for a in ([run[0]] if k == 1 else [run[0], run[k - 1]])]
    if not pairs:
        raise NotApplicable("no two HEALTHs of one boot with a SAMPLE of their boot before "
                            "them and no RESET_COUNTERS between")

    def last_seq(j):
        return log[last[j]].event.fields["seq"]

    # S6.3.2 (1.4): SAMPLEs the device dropped after the last one it sent before a HEALTH are
    # in that HEALTH's count but not in seq: at most its frames_dropped less that of the last
    # HEALTH before that SAMPLE (none: since the counters' reset; review 19's M3: not the
    # HEALTH right before it when every SAMPLE between the two was dropped)
    def dropped(j: int, h: Event) -> int:
        k = _newest(s, MsgType.HEALTH, last[j], boots.of[j])
        was = 0 if k is None else log[k].event.fields["frames_dropped"]
        return (h.fields["frames_dropped"] - was) % WRAP32

    def others(j: int) -> int:
        """SAMPLEs of another n between HEALTH j and the stream's SAMPLE before it."""
        return sum(1 for x in log[last[j] + 1:j] if x.event.ok
                   and x.event.type is MsgType.SAMPLE and x.event.other_n)

    def made(h1: Event, h2: Event) -> int:
        """SAMPLEs produced from HEALTH h1 to h2 by their counters."""
        f1, f2 = h1.fields, h2.fields
        return ((f2["frames_sent"] + f2["frames_dropped"])
                - (f1["frames_sent"] + f1["frames_dropped"])) % WRAP32

    unsure = []
    for (j1, h1), (j2, h2) in pairs:
        f1, f2 = h1.fields, h2.fields
        produced = made(h1, h2)
        by_seq = (last_seq(j2) - last_seq(j1)) % SEQ_MOD
        # a SAMPLE of another n (S6.1.5's, judged there) between a HEALTH and the stream's
        # SAMPLE before it was produced and counted, and its seq is not the stream's
        if (by_seq - dropped(j1, h1) - others(j1) <= produced
                <= by_seq + dropped(j2, h2) + others(j2)):
            by_seq = produced
        # the last SAMPLE before a HEALTH may be among the damaged frames from the SAMPLE
        # before the first HEALTH on, as many as their bytes held (S10.1, review 107's H1)
        hidden = _damage_holds(s, last[j1], j2, log[last[j1]].event.length + 1)
        if produced != by_seq and abs(produced - by_seq) <= hidden:
            unsure.append(f"HEALTH says {produced} produced, seq says {by_seq}, with damaged "
                          f"frames between that could hold {hidden} SAMPLE(s) (the last SAMPLE "
                          "before a HEALTH among them?)")
            continue
        if produced != by_seq:
            raise _Certain(f"HEALTH says {produced} SAMPLEs produced between two HEALTHs "
                           f"(t_us {f1['t_us']} -> {f2['t_us']}), seq of the SAMPLEs before "
                           f"them says {by_seq}" + (f"; the damaged frames between could hold "
                                                    f"{hidden} SAMPLE(s) at most (S10.1)"
                                                    if hidden else ""))
    if unsure:
        raise _Inconclusive(unsure[0])
    _first_counts(s, runs, last)
    expect(periodic[-1][1].fields["n"] == s.info["n"], f"HEALTH n {periodic[-1][1].fields['n']}")
    judged = [r for r in runs if len(r) >= 2]
    return (f"{len(pairs)} pairs of {sum(map(len, judged))} HEALTHs in {len(judged)} "
            f"stretch(es) of one boot: frames_sent + frames_dropped moved like seq in each, "
            f"{made(judged[-1][0][1], judged[-1][-1][1])} from the last stretch's first HEALTH "
            "to its last")


@check("S6.3", "frames_dropped", "frames_dropped grows by SAMPLEs missing from the stream only, "
                                 "tx_bytes_dropped by the frames dropped")
def _frames_dropped(s: Session) -> str:
    """S6.3 `frames_dropped` (1.4, review 93's H2 and M6): every SAMPLE the device drops
    takes a `seq` (S6.1.1), so its growth between two HEALTHs is at most the `seq`s missing
    from the stream that can have been dropped in between (after the last SAMPLE before the
    first HEALTH, before the second HEALTH's Q: the second SAMPLE after it) on any link, and
    on a link that cannot damage bytes at least the ones missing that must have been (from
    the first HEALTH's Q to the last SAMPLE before the second), the gaps summed."""
    if s.minor < 4:
        raise NotApplicable(f"a 1.{s.minor} device (1.4 said exactly what frames_dropped counts)")
    log = s.obs.log
    runs, last = s.derived("health_runs", _health_runs)
    judged = 0
    for run in runs:
        for (j1, h1), (j2, h2) in zip(run, run[1:]):
            q1, q2 = _q_at(s, j1), _q_at(s, j2)
            lo = last[j1]
            if q2 is None or lo is None or _boots(s).of[q2] != _boots(s).of[j1]:
                continue    # the SAMPLE that bounds the second HEALTH is not logged yet
            window = [x.event for x in log[lo:q2 + 1] if x.event.ok
                      and x.event.type is MsgType.SAMPLE]
            if any(e.other_n for e in window):
                continue    # another n's SAMPLEs (S6.1.5's): their seq is not judged here
            p1, top = window[0].fields["seq"], window[-1].fields["seq"]
            span = (top - p1) % SEQ_MOD
            if span >= SEQ_MOD // 2:
                continue
            absent = _missing_seqs(log, lo, q2, p1, range(1, span))
            grew = (h2.fields["frames_dropped"] - h1.fields["frames_dropped"]) % WRAP32
            judged += 1
            # damage cannot explain it: a damaged SAMPLE's seq is among the missing ones
            if grew > absent:
                raise _Certain(f"frames_dropped grew by {grew} between two HEALTHs (t_us "
                               f"{h1.fields['t_us']} -> {h2.fields['t_us']}), but only {absent} "
                               f"seq(s) are missing from the stream between seq {p1} and {top} "
                               "(S6.3: a dropped SAMPLE takes a seq, S6.1.1)")
            if s.byte_exact and q1 is not None and q1 < last[j2]:
                a, b = log[q1].event.fields["seq"], log[last[j2]].event.fields["seq"]
                inner = (b - a) % SEQ_MOD
                lost = _missing_seqs(log, q1, last[j2], a, range(inner))
                # a damaged frame there may have been one of them: S3.2.crc's to FAIL
                lost -= _damage_holds(s, q1, last[j2], log[q1].event.length + 1)
                expect(lost <= grew, f"{lost} seq(s) missing from the stream between seq {a} and "
                                     f"{b} on a link that loses nothing, but frames_dropped grew "
                                     f"by {grew} between the HEALTHs around them (t_us "
                                     f"{h1.fields['t_us']} -> {h2.fields['t_us']}; S6.3: every "
                                     "SAMPLE not queued is counted)")
            wrong = _tx_unexplained(s, (j1, h1), (j2, h2), lo, q2, grew)
            if wrong:
                raise _Certain(wrong)
    if not judged:
        raise NotApplicable("no two HEALTHs of one boot, no RESET_COUNTERS between, with the "
                            "SAMPLEs that bound them logged")
    return (f"{judged} pairs of HEALTHs: frames_dropped's growth within the seqs missing "
            + ("and at least those that must have been dropped (a link that loses nothing)"
               if s.byte_exact else "(a link that may lose frames: its upper bound only)"))


def _tx_unexplained(s: Session, at1: tuple[int, Event], at2: tuple[int, Event], lo: int,
                    q2: int, grew: int) -> str | None:
    """S6.3 `tx_bytes_dropped` (1.4, review 125's M2): while the host keeps within S8.1's
    two commands only SAMPLEs and periodic HEALTHs are dropped, answers not: so between two
    HEALTHs with every command sent from 1 s of device time before the last SAMPLE before the
    first (an answer still due then) to the second's Q answered, and no hand-built bytes
    sent then, its growth is exactly a SAMPLEs' and h HEALTHs' wire bytes (and
    x NAKs' of garbage the line made, x <= the `bad_commands` growth), a <= the
    `frames_dropped` growth ``grew``, h <= the periodic HEALTHs missing between (their
    spacing k s, less the overrun ticks: k - 1; review 128's M2: with an answering HEALTH at
    an end, off the 1 s grid, the whole seconds of the spacing, one more when both answer);
    the message when it is not."""
    (j1, h1), (j2, h2) = at1, at2
    log = s.obs.log
    d0 = log[lo].dev_us
    if d0 is None:
        return None
    m = lo
    while m > 0 and log[m - 1].dev_us is not None and d0 - log[m - 1].dev_us < 1_000_000:
        m -= 1
    if m == 0 and lo > 0 and (log[0].dev_us is None or d0 - log[0].dev_us < 1_000_000):
        return None      # the log's head: what was asked before is not known
    if not hasattr(s.obs, "sent") or any(m <= a <= q2 for a in getattr(s.obs, "written", [])):
        return None      # hand-built bytes: what they made the device answer is not known
    for a, tag, _c in s.obs.sent:
        if m <= a <= q2 and not any(
                x.event.ok and x.event.type in (MsgType.ACK, MsgType.NAK)
                and x.event.fields["tag"] == tag for x in log[a:]):
            return None  # an answer not received may be one dropped (S7.5)
    f1, f2 = h1.fields, h2.fields
    tx = (f2["tx_bytes_dropped"] - f1["tx_bytes_dropped"]) % WRAP32
    if not tx:
        return None
    sample_wire, health_wire = _wire_sizes(s)
    over = (f2["tick_overruns"] - f1["tick_overruns"]) % WRAP32
    spacing = ((f2["t_us"] - f1["t_us"]) % WRAP32 - over * s.tick_us) / HEALTH_PERIOD_US
    answers = sum(_acks_get_health(_prev_ok(s, j), s) for j in (j1, j2))
    # the periodic HEALTHs due strictly between the two; review 140's F1: one more per
    # answering HEALTH at an end (a periodic HEALTH due at or before an answer's t_us may be
    # queued, or dropped and counted, after it: a main loop a tick or two late)
    due = max(0, round(spacing) - 1) if not answers else int(spacing) + answers
    k = due + 1
    naks = (f2["bad_commands"] - f1["bad_commands"]) % WRAP32
    if _split_exists(tx, grew, range(min(naks, tx // NAK_WIRE_BYTES) + 1),
                     range(min(due, tx // health_wire) + 1), sample_wire, health_wire):
        return None
    return (f"tx_bytes_dropped grew by {tx} between two HEALTHs (t_us {f1['t_us']} -> "
            f"{f2['t_us']}) with every command answered, but the frames dropped then make only "
            f"a SAMPLEs' {sample_wire} and h HEALTHs' {health_wire} wire bytes, a <= {grew} "
            f"(frames_dropped's growth), h <= {k - 1} (the periodic HEALTHs due between)"
            + (f", and {NAK_WIRE_BYTES} for each of {naks} NAKs" if naks else "")
            + " (S6.3: wire bytes of the frames refused, S7.5)")


def _missing_seqs(log, lo: int, hi: int, base: int, offsets: range) -> int:
    """How many of the seqs ``base`` + d (d in ``offsets``, mod 2^16) no good SAMPLE in
    ``log[lo:hi + 1]`` holds."""
    held = {(x.event.fields["seq"] - base) % SEQ_MOD for x in log[lo:hi + 1]
            if x.event.ok and x.event.type is MsgType.SAMPLE}
    return sum(1 for d in offsets if d not in held)


def _first_counts(s: Session, runs, last: dict[int, int | None]) -> None:
    """S6.3.2 (1.4, review 101's M4): the counters start at 0 at a boot (S6.2.4), so in a boot
    seen from its BOOT INFO the first HEALTH, no RESET_COUNTERS before it, counts
    `frames_sent` + `frames_dropped` = the SAMPLEs handled since the reset: at least the last
    SAMPLE before it `seq` + 1, at most its *Q*'s `seq` (S7.6: none produced at or after that
    one was handled when it was queued), and at most one a tick of the ticks since the reset
    (its `t_us` / tick, S6.1.2.exact): a device that keeps `seq` across a reset, or counts
    drops it never had, breaks it."""
    if s.minor < 4:
        return
    log, boots = s.obs.log, _boots(s)
    # the boots seen from their BOOT INFO (1.4: by its info_kind), by the boot of the first
    # SAMPLE after it
    began = {boots.of[k0]: k for k, k0 in s.derived("boot_infos", _boot_infos)}
    for run in runs:
        if not run:
            continue
        j, h = run[0]
        b = boots.of[j]
        start = began.get(b)
        if start is None or last[j] is None or any(
                _is_ack(x.event, MsgType.RESET_COUNTERS) for x in log[start:j]):
            continue
        if any(x.event.ok and x.event.type is MsgType.HEALTH and boots.of[k] == b
               for k, x in enumerate(log[start:j], start=start)):
            continue    # not the boot's first HEALTH (an earlier one left out of the runs)
        made = h.fields["frames_sent"] + h.fields["frames_dropped"]
        least = log[last[j]].event.fields["seq"] + 1
        q = _q_at(s, j)
        if q is None:
            continue    # the SAMPLE that bounds its queuing instant is not logged yet
        # review 104's H1: its counters are those when it is queued, after its t_us when the
        # main loop is late, but before Q was produced: at most Q's seq, and one a tick of
        # the ticks before Q's
        ticks_q = round(log[q].event.fields["t_us"] / s.tick_us)
        # review 106's M1: Q's seq is u16; past 65536 frames it has wrapped: ticks alone
        most = min(log[q].event.fields["seq"], ticks_q) if ticks_q < SEQ_MOD else ticks_q
        expect(least <= made <= most,
               f"the boot's first HEALTH (t_us {h.fields['t_us']}) counts frames_sent + "
               f"frames_dropped {made}, but the counters start at 0 at the boot: at least "
               f"{least} (the seq of the SAMPLE before it, + 1) and at most {most} (its Q's seq, "
               "or one a tick since the reset) (S6.3.2, S6.2.4)")


def _late_us(s: Session, j: int) -> int | None:
    """How much later than its `t_us` the HEALTH at log index ``j`` can have been queued, its
    counters then newer than its tick (S7.6: a late main loop queues it late). S7.5 (1.4,
    normative): at most one SAMPLE waits to be queued, so the first SAMPLE after it in the
    stream was queued after it and before the next SAMPLE was produced, by the tick of the
    second SAMPLE after it: the HEALTH's queuing instant is before that (review 74's H3: no
    fixed allowance holds for a loop late by more ticks), two frame periods at the least;
    None while the log holds no second SAMPLE after it (review 84's M4: not judged yet)."""
    q = _q_at(s, j)
    if q is None:
        return None     # review 84's M4: the SAMPLE that bounds it is not logged yet
    # review 79's M1: the first SAMPLE after it is queued before the next one is produced,
    # at the second's tick (overruns and a new rate included)
    step = (s.obs.log[q].event.fields["t_us"] - s.obs.log[j].event.fields["t_us"]) % WRAP32
    return int(max(2 * s.period_us, step))


def _q_at(s: Session, j: int) -> int | None:
    """Q of the HEALTH at log index ``j`` (S7.6): the log index of the second SAMPLE after it
    on its clock, or None while the log holds none (or a reboot's clock comes first)."""
    t, seen = s.obs.log[j].event.fields["t_us"], 0
    for k in range(j + 1, len(s.obs.log)):
        e = s.obs.log[k].event
        if e.ok and e.type is MsgType.SAMPLE and not e.other_n:
            if (e.fields["t_us"] - t) % WRAP32 >= WRAP32 // 2:
                return None     # a reboot's clock
            seen += 1
            if seen == 2:
                return k
    return None


def _late_or(s: Session, j: int, default: int) -> int:
    """``_late_us``, or ``default`` (a bound that owes nothing more) while it is unknown."""
    late = _late_us(s, j)
    return default if late is None else late


@check("S6.3", "read_errors", "read_errors and reinits move only for sensors that were not OK")
def _read_errors(s: Session) -> str:
    hs = _periodic_healths(s)[1]
    (j1, h1), (j2, h2) = hs[0], hs[-1]
    smp = s.obs.ok(MsgType.SAMPLE, j1, min(len(s.obs.log), j2 + 3))
    # review 88's H2: the second HEALTH's counters are its queuing instant's, up to Q, the
    # second SAMPLE after it: "OK throughout" looks at the SAMPLEs up to there
    q = _q_at(s, j2)
    to_q = s.obs.ok(MsgType.SAMPLE, j1, len(s.obs.log) if q is None else q + 1)
    ticks = (h2.fields["ticks"] - h1.fields["ticks"]) % WRAP32
    told = []
    # S7.6 (review 53's M1): a late periodic HEALTH's ticks are its due tick's, its
    # read_errors those when it is queued, later by up to _late_us (in ticks here)
    l1, l2 = _late_us(s, j1), _late_us(s, j2)
    late = None if l1 is None or l2 is None else int(max(l1, l2) // s.tick_us)
    # review 84's H3: a lost SAMPLE may have held a fault or a return: "throughout" is
    # judged only over SAMPLEs seq one apart; review 119's M3: across lost SAMPLEs a sensor
    # OK in every SAMPLE seen counts at most the lost intervals' ticks (each step's ticks
    # less one, its own last tick read OK) and returns in them
    whole = all((b.fields["seq"] - a.fields["seq"]) % SEQ_MOD == 1 for a, b in zip(smp, smp[1:]))
    lost_ticks = sum(max(0, round(((b.fields["t_us"] - a.fields["t_us"]) % WRAP32) / s.tick_us) - 1)
                     for a, b in zip(to_q, to_q[1:])
                     if (b.fields["seq"] - a.fields["seq"]) % SEQ_MOD != 1)
    for i in range(s.info["n"]):
        st = [e.fields["sensors"][i]["status"] for e in smp]
        st_q = [e.fields["sensors"][i]["status"] for e in to_q]
        a, b = h1.fields["sensors"][i], h2.fields["sensors"][i]
        dr = (b["read_errors"] - a["read_errors"]) % WRAP32
        dre = (b["reinits"] - a["reinits"]) % SEQ_MOD
        returned = dre if s.minor >= 1 else None   # 1.0: reinits may count attempts
        if s.minor < 1:
            dre = 0   # 1.0 left open what reinits counts (1.1: successful ones only)
        if late is not None:
            # review 125's M1: one read error a tick run at most, whatever the SAMPLEs
            # showed (S6.3: ticks counts the ticks run; a late HEALTH's counters newer)
            expect(dr <= ticks + late,
                   f"sensor {i}: read_errors +{dr} between two HEALTHs {ticks} ticks apart "
                   f"(S6.3: at most one a tick run; a late HEALTH's counters up to {late} "
                   "ticks newer)")
        # review 132's M1: OK without REINIT (an OK|REINIT interval holds a return)
        if st and all(x & ST_OK and not x & ST_REINIT for x in st_q):
            back = (lost_ticks + 1) // 2
            expect(dr <= lost_ticks and dre <= back,
                   f"sensor {i} OK in every SAMPLE between two HEALTHs, yet read_errors +{dr}, "
                   f"reinits +{dre}" + (f" (the lost SAMPLEs' {lost_ticks} ticks allow as many "
                                        f"read errors and {back} returns)" if lost_ticks else ""))
            told.append(f"{i}: OK, +{dr}" + (f" within {lost_ticks} lost ticks" if lost_ticks
                                             else ""))
        elif late is None:
            continue    # review 84's M4: the later HEALTH's queuing bound not logged yet
        elif st and all(x & ST_FAULT and not x & ST_REINIT for x in st) \
                and (whole or returned == 0):
            # review 125's H2: across lost SAMPLEs too when reinits did not grow: a FAULT
            # sensor leaves it only by a re-init that succeeds, counted (S6.1.4, S6.3), so
            # with none it was not OK in any tick between
            expect(abs(dr - ticks) <= late and dre == 0,
                   f"sensor {i} in FAULT throughout: read_errors +{dr}, reinits +{dre} over "
                   f"{ticks} ticks (a late HEALTH's counters may be up to {late} ticks newer)")
            told.append(f"{i}: FAULT, +{dr} = ticks" if dr == ticks
                        else f"{i}: FAULT, +{dr} ~ {ticks} ticks")
        elif s.minor >= 4:
            # S6.3 (1.4, device 11's read_errors_frozen): a FAULT SAMPLE (no REINIT) after a
            # FAULT SAMPLE covers ticks the sensor was not OK throughout, each counted; the
            # first of a run may hold OK ticks before the fault was found. Less the ticks
            # a HEALTH queued late may add (its counters then newer, S7.6)
            least = 0
            for a_, b_ in zip(smp, smp[1:]):
                x, y = a_.fields["sensors"][i]["status"], b_.fields["sensors"][i]["status"]
                # review 132's H1: after a FAULT SAMPLE without REINIT (a FAULT|REINIT one
                # ends OK: the next interval may hold OK ticks before a fault found late)
                if (x & ST_FAULT and not x & ST_REINIT and y & ST_FAULT and not y & ST_REINIT
                        and (b_.fields["seq"] - a_.fields["seq"]) % SEQ_MOD == 1):
                    step = (b_.fields["t_us"] - a_.fields["t_us"]) % WRAP32
                    least += round((step - _overrun_us(s, a_, b_)) / s.tick_us)
            least -= late
            if least > 0:
                expect(dr >= least, f"sensor {i} FAULT through {least} ticks or more between two "
                                    f"HEALTHs (consecutive FAULT SAMPLEs), yet read_errors +{dr} "
                                    "(S6.3: every tick a sensor is not OK)")
                told.append(f"{i}: FAULT in part, +{dr} >= {least}")
    return "sensor " + "; ".join(told) if told else "no sensor kept one state"


@check("S6.3", "reinits_boot", "reinits counts returns from FAULT only, not the boot init")
def _reinits_boot(s: Session) -> str:
    if s.minor < 1:
        raise NotApplicable("a 1.0 device (1.1 defined reinits: successful re-inits only)")
    boots = _boots(s)
    first = {0: 0} if boots.head_seen else {}
    for b, (i, _, _) in enumerate(boots.starts, start=1):
        first[b] = i
    reset = s.counters_reset_at
    log = s.obs.log
    judged = since_boot = 0
    grown = 0     # the REINITs the judged HEALTHs had to count (the lower bound)
    last: dict[int, int] = {}     # boot -> log index of its last HEALTH (since the reset)
    # boot -> its stretch's base (log index to count from, reinits, latest queuing instant):
    # the boot's or the reset's start, or a joined boot's first HEALTH. Review 74's H3: a
    # late HEALTH may or may not count a return after its tick, so a return between two
    # HEALTHs' windows is owed only to the pair's span: the lower bound is judged against
    # the stretch's base too, not only the HEALTH before
    stretch: dict[int, tuple[int, list[int], int | None]] = {}
    owed_from: dict[int, _ReinitsOwed] = {}     # boot -> the count from its stretch's base
    for j in range(len(log)):
        h = log[j].event
        if not (h.ok and h.type is MsgType.HEALTH):
            continue
        b = boots.of[j]
        # the growth since: the boot (from 0), the counters' reset (from 0), or (a boot the
        # log joined: device 9's no_reinit_flag) the HEALTH before it in that boot
        prev = last.get(b)
        last[b] = j
        base_t = None     # the base HEALTH's latest queuing instant (None: the boot's or
                          # the reset's start)
        zeros = [0] * len(h.fields["sensors"])
        if prev is not None and not (reset is not None and prev < reset < j):
            start, base = prev + 1, [x["reinits"] for x in log[prev].event.fields["sensors"]]
            base_t = (log[prev].event.fields["t_us"]
                      + _late_or(s, prev, (h.fields["t_us"] - log[prev].event.fields["t_us"])
                                 % WRAP32)) % WRAP32
        elif b in first and (reset is None or j < reset or first[b] > reset):
            start, base = first[b], None
            since_boot += 1
            stretch[b] = (start, zeros, None)
        elif reset is not None and j > reset and boots.of[reset] == b:
            start, base = reset, None
            stretch[b] = (start, zeros, None)
        else:
            stretch[b] = (j + 1, [x["reinits"] for x in h.fields["sensors"]],
                          (h.fields["t_us"] + _late_or(s, j, WRAP32 // 4)) % WRAP32)
            continue
        base = base or zeros
        # the REINITs up to the SAMPLE that covers the HEALTH's tick (it may come after it)
        flags = [0] * len(h.fields["sensors"])
        late = _late_us(s, j)
        if late is None:
            continue    # review 84's M4: its queuing bound is not in the log yet
        lost, last_seq = 0, None     # review 84's H3: a lost SAMPLE may have held a REINIT
        for k in range(start, len(log)):
            e = log[k].event
            if boots.of[k] != b:
                break
            if e.ok and e.type is MsgType.SAMPLE and not e.other_n:
                # review 110's H1: a return needs a tick not OK before its first OK tick, so an
                # interval of k ticks (its t_us step) holds up to ceil(k / 2) returns under one
                # REINIT flag; a step across lost SAMPLEs as many, whatever b's flag says
                most = 1
                if last_seq is not None:
                    ticks = round(((e.fields["t_us"] - last_t) % WRAP32) / s.tick_us)
                    most = max(1, (ticks + 1) // 2)
                    if (e.fields["seq"] - last_seq) % SEQ_MOD > 1:
                        lost += most
                        most = 0
                last_seq, last_t = e.fields["seq"], e.fields["t_us"]
                for i, x in enumerate(e.fields["sensors"][:len(flags)]):
                    flags[i] += most * bool(x["status"] & ST_REINIT)
                # S7.6 (review 71's H2): a late HEALTH's reinits are its queuing instant's,
                # up to _late_us after its tick (as S6.3.read_errors allows)
                if k > j and (e.fields["t_us"] - h.fields["t_us"] - late) % WRAP32 < WRAP32 // 2:
                    break
        least = _reinits_least(s, start, b, h.fields["t_us"], base_t, len(flags))
        flags = [f + lost for f in flags]
        for i, x in enumerate(h.fields["sensors"]):
            grew = (x["reinits"] - base[i]) % SEQ_MOD
            expect(grew <= flags[i], f"HEALTH at t_us {h.fields['t_us']}: sensor {i} reinits "
                   f"{x['reinits']}, {grew} more than "
                   + ("at its boot" if start == first.get(b) else "in the HEALTH before")
                   + f", but the SAMPLEs between flag REINIT for {flags[i]} returns at most "
                   "(S6.3: returns from FAULT only, the boot init not counted; ceil(k / 2) in "
                   "an interval of k ticks, S10.1)")
            expect(grew >= least[i], f"HEALTH at t_us {h.fields['t_us']}: sensor {i} reinits "
                   f"{x['reinits']}, {grew} more than "
                   + ("at its boot" if start == first.get(b) else "in the HEALTH before")
                   + f", but {least[i]} SAMPLEs between (each interval wholly after that and "
                   "before this HEALTH's tick) flag REINIT (S6.3: every return from FAULT to OK "
                   "counts once)")
            grown += least[i]
        far = stretch.get(b)
        if base_t is not None and far is not None and far[0] < start:
            counter = owed_from.get(b)
            if counter is None or counter.base_t != far[2] or counter.start != far[0]:
                counter = owed_from[b] = _ReinitsOwed(s, far[0], b, far[2], len(flags))
            owed = counter.upto(h.fields["t_us"])
            for i, x in enumerate(h.fields["sensors"]):
                grew = (x["reinits"] - far[1][i]) % SEQ_MOD
                expect(grew >= owed[i], f"HEALTH at t_us {h.fields['t_us']}: sensor {i} reinits "
                       f"{x['reinits']}, {grew} more than at the start of its stretch (t_us "
                       + ("of the boot or the counters' reset" if far[2] is None else
                          f"{log[far[0] - 1].event.fields['t_us']}")
                       + f"), but {owed[i]} SAMPLEs between (each interval wholly after that "
                       "and before this HEALTH's tick) flag REINIT (S6.3: every return from "
                       "FAULT to OK counts once)")
        judged += 1
    if not judged:
        raise NotApplicable("no HEALTH after a boot, a RESET_COUNTERS or another HEALTH of its "
                            "boot")
    return (f"{judged} HEALTHs ({since_boot} since a boot seen): reinits never grew more than "
            "the REINITs flagged" + (f", nor less than the {grown} REINIT intervals before "
                                     "them" if grown else ""))


def _reinits_least(s: Session, start: int, boot: int, h_t: int, base_t: int | None,
                   n: int) -> list[int]:
    """The returns a HEALTH at tick ``h_t`` must have counted (device 10's reinits_uncounted:
    REINIT flagged, reinits never grew): per sensor, the SAMPLEs of ``boot`` from log index
    ``start`` flagging REINIT whose whole interval lies after ``base_t`` (the base HEALTH's
    latest queuing instant; None: the boot's or the counters' reset start, ``start``) and
    before ``h_t``: a SAMPLE before it in the log (so its interval begins at or after that
    one's t_us) at or after ``base_t``, and its own t_us before ``h_t`` (a return in the
    HEALTH's own tick may be counted after it)."""
    return _ReinitsOwed(s, start, boot, base_t, n).upto(h_t)


class _ReinitsOwed:
    """``_reinits_least`` resumable: one base, HEALTH ticks ``h_t`` in increasing order (a
    stretch's HEALTHs judged from its base, review 74's H3, in one pass over the log)."""

    def __init__(self, s: Session, start: int, boot: int, base_t: int | None, n: int):
        self.s, self.k, self.boot, self.base_t = s, start, boot, base_t
        self.start = start
        self.least = [0] * n
        self.before: Event | None = None

    def upto(self, h_t: int) -> list[int]:
        log, of = self.s.obs.log, _boots(self.s).of
        while self.k < len(log):
            e = log[self.k].event
            if of[self.k] != self.boot:
                break
            if e.ok and e.type is MsgType.SAMPLE:
                t = e.fields["t_us"]
                if not 0 < (h_t - t) % WRAP32 < WRAP32 // 2:
                    break     # at or after the HEALTH's tick (a boot's SAMPLEs: tick order)
                if self.before is not None and (
                        self.base_t is None
                        or (self.before.fields["t_us"] - self.base_t) % WRAP32 < WRAP32 // 2):
                    was = self.before.fields["sensors"]
                    for i, x in enumerate(e.fields["sensors"][:len(self.least)]):
                        # review 119's M2: FAULT, then OK without REINIT (across lost
                        # SAMPLEs: the lost one held the REINIT) owes a return too
                        back = (i < len(was) and was[i]["status"] & ST_FAULT
                                and not was[i]["status"] & ST_REINIT and x["status"] & ST_OK)
                        self.least[i] += bool(x["status"] & ST_REINIT or back)
                self.before = e
            self.k += 1
        return list(self.least)


EPOCH_SLACK_S = 0.1     # S6.1.2.epoch after a reboot: the link's delay jitter allowed
LOCAL_FRAMES = 20       # S3.2.crc's one-kind rule: the frames either side it weighs


def _reboot_epochs(s: Session) -> int:
    """S6.1.2 (1.4, review 107's H3): a reboot seen mid-log restarts the clock at the reset,
    after the old boot's last SAMPLE was sent, so the new boot's epoch (the host time of its
    t_us 0) is no earlier than that SAMPLE's sending. Both by the lower envelope of host time
    less device time (S7.4.clock's: delay only adds), over the old boot's last second and
    the new boot's first, the 1 % of each clock and EPOCH_SLACK_S allowed; a clock started
    early, e.g. from a count of ticks its HEALTHs inflate alike, breaks it. Judged with the
    host clock (``--no-host-clock``: not), on 8 promptly read SAMPLEs each side or more. The
    reboots judged."""
    if not s.host_clock or s.minor < 4:
        return 0
    log, boots = s.obs.log, _boots(s)
    judged = 0
    for b, (at, _why, _last) in enumerate(boots.starts, start=1):
        old = [x for k, x in enumerate(log[:at]) if boots.of[k] == b - 1 and x.event.ok
               and x.event.type is MsgType.SAMPLE and not x.event.other_n]
        new = [x for k, x in enumerate(log[at:], start=at) if boots.of[k] == b
               and x.event.ok and x.event.type is MsgType.SAMPLE and not x.event.other_n]
        if not old or not new:
            continue
        t_last, t_first = old[-1].event.fields["t_us"], new[0].event.fields["t_us"]
        # device time relative to the old boot's last SAMPLE; the new boot's from its epoch
        before = [(x.host_s + ((t_last - x.event.fields["t_us"]) % WRAP32) / 1e6)
                  for x in old if (t_last - x.event.fields["t_us"]) % WRAP32 <= 1_000_000
                  and not x.behind]
        after = [(x.host_s - x.event.fields["t_us"] / 1e6) for x in new
                 if (x.event.fields["t_us"] - t_first) % WRAP32 <= 1_000_000 and not x.behind]
        if len(before) < 8 or len(after) < 8:
            continue
        sent, epoch = min(before), min(after)
        # each clock within 1 % of the host's over the second it spans, the new one over
        # its whole t_us too
        slack = EPOCH_SLACK_S + RATE_TOLERANCE * (2 + t_first / 1e6)
        judged += 1
        if sent - slack > epoch >= sent - slack - s.obs.figures.most_rtt_ms / 1000:
            # review 118's M3: a backlog on the link (a bridge's buffer) that drained while
            # the device reset moves the delay floor by up to what a round trip shows
            raise _Inconclusive(f"the boot at log index {at} has its t_us 0 {sent - epoch:.3f} s "
                                "of host time before the old boot's last SAMPLE was sent, "
                                "within the longest round trip of the run "
                                f"({s.obs.figures.most_rtt_ms:.0f} ms): a link backlog that "
                                "drained during the reset looks the same")
        if epoch < sent - slack:
            s.used.append((at, at + 1))
            raise _Certain(f"the boot at log index {at} has its t_us 0 {sent - epoch:.3f} s "
                           "of host time before the old boot's last SAMPLE was sent (first "
                           f"SAMPLE seq {new[0].event.fields['seq']} at t_us {t_first}): its "
                           "clock did not start at the reset (S6.1.2; allowed: "
                           f"{slack:.3f} s for the link and the clocks' 1 %)")
    return judged


@check("S6.1.2", "epoch", "the device clock starts with the tick timer: t_us = ticks x tick")
def _epoch(s: Session) -> str:
    if s.minor < 1:
        raise NotApplicable("a 1.0 device (1.1 defined the clock's epoch)")
    reboots = _reboot_epochs(s)
    # every boot the log saw begin (the head's, and each reboot's: device 9's M3), its HEALTHs
    # until a RESET_COUNTERS of that boot
    boots = _boots(s)
    began = {b: i for b, (i, _, _) in enumerate(boots.starts, start=1)}
    if boots.head_seen:
        began[0] = 0
    if not began:
        _boot_info(s)   # NotApplicable: joined a running device
    reset = s.counters_reset_at

    def judged(k: int) -> bool:
        b = boots.of[k]
        return b in began and (reset is None or k < reset or began[b] > reset)
    hs = [x.event for k, x in enumerate(s.obs.log)
          if x.event.ok and x.event.type is MsgType.HEALTH and judged(k)]
    if not hs and reset is None and boots.of[-1] in began:
        hs = [s.obs.log[s.health()[1]].event]
    if not hs:
        raise NotApplicable("no HEALTH of a boot the log saw begin, before the counters were "
                            "reset")
    worst = 0.0
    exact = s.minor >= 4   # 1.4: t_us of tick k is k x tick exactly (S6.1.2.exact)
    for h in hs:
        f = h.fields
        ticks = _clock_ticks(f) if exact else f["ticks"]
        off = (f["t_us"] - ticks * s.tick_us + WRAP32 / 2) % WRAP32 - WRAP32 / 2
        expect(abs(off) < 0.5 if exact else abs(off) <= s.tick_us,
               f"HEALTH t_us {f['t_us']} but {ticks} ticks of {s.tick_us:g} us since boot "
               f"({off:+.0f} us; {'1.4: exactly' if exact else 'within a tick'}: the first tick "
               f"has t_us = {s.tick_us:g})")
        worst = max(worst, abs(off))
    return (f"{len(hs)} HEALTHs of {len(began)} boot(s) seen, t_us = ticks x {s.tick_us:g} us "
            f"within {worst:.0f} us" + (f"; {reboots} reboot(s): the clock began after the old "
                                        "boot's last SAMPLE (host time)" if reboots else ""))


@check("S6.3.1", "reset", "RESET_COUNTERS zeroes the HEALTH counters, not seq")
def _reset(s: Session) -> str:
    before = s.obs.ok(MsgType.SAMPLE)
    expect(before, "no SAMPLE seen yet")
    seq_before, t_before = before[-1].fields["seq"], before[-1].fields["t_us"]
    ans, i = s.command(MsgType.RESET_COUNTERS)
    expect(ans.type is MsgType.ACK, f"RESET_COUNTERS answered {ans.type.name} {ans.fields}")
    h, j = s.health()
    expect(h["bad_commands"] == 0, f"bad_commands {h['bad_commands']} in the HEALTH after "
                                   "the reset")
    # the reset came after t_before's tick: ticks since then bound the counter, in the
    # answer and (S7.6, 1.4: a HEALTH due before the reset goes out before the ACK) in every
    # periodic HEALTH between the ACK and it (review 75's M1)
    boots = _boots(s).of
    for k in range(i + 1, j + 1):
        g = s.obs.log[k].event
        if not (g.ok and g.type is MsgType.HEALTH) or boots[k] != boots[i]:
            continue
        f = g.fields
        elapsed = ((f["t_us"] - t_before) % WRAP32) / s.tick_us
        expect(f["ticks"] <= elapsed + 1,
               f"ticks {f['ticks']} in the HEALTH at t_us {f['t_us']} after the ACK, but only "
               f"{elapsed:.0f} ticks of device time since the command was sent"
               + ("" if f is h else " (S7.6: a HEALTH due before the reset goes before its ACK)"))
    elapsed = ((h["t_us"] - t_before) % WRAP32) / s.tick_us
    # S6.3.1 (review 89's M2): every counter restarted, so none counts more than the device
    # time since the command holds: SAMPLEs, ticks that overran, ticks a sensor was not OK
    frames = elapsed * s.info["frame_hz"] / s.info["tick_hz"] + 2
    expect(h["frames_sent"] + h["frames_dropped"] <= frames
           and h["tick_overruns"] <= elapsed + 1
           and all(x["read_errors"] <= elapsed + 1 and x["reinits"] <= (elapsed + 2) // 2
                   for x in h["sensors"]),     # review 119's L2: a return needs two ticks
           f"the HEALTH after RESET_COUNTERS counts frames_sent {h['frames_sent']}, "
           f"frames_dropped {h['frames_dropped']}, tick_overruns {h['tick_overruns']}, "
           f"read_errors {[x['read_errors'] for x in h['sensors']]}, reinits "
           f"{[x['reinits'] for x in h['sensors']]} in {elapsed:.0f} ticks since the command "
           "(S6.3.1: it sets them all to 0)")
    # review 101's M3: tx_bytes_dropped counts only frames built since the reset: SAMPLEs,
    # periodic HEALTHs and the answers of the two commands, each at most the largest frame
    n = s.info["n"]
    largest = max(_info_payload(s.minor, n), 20 + 10 * n, 29 + 6 * n) + 6
    frames_made = frames + elapsed / s.info["tick_hz"] + 1 + 4
    expect(h["tx_bytes_dropped"] <= frames_made * largest,
           f"tx_bytes_dropped {h['tx_bytes_dropped']} in the HEALTH after RESET_COUNTERS, more "
           f"than the {frames_made:.0f} frames of at most {largest} wire bytes built in the "
           f"{elapsed:.0f} ticks since the command (S6.3.1: it sets it to 0)")
    # the first SAMPLE after the ACK (at a low frame_hz it may come after the HEALTH: its
    # frames_sent 0 is then right, device 9's F2)
    later, _ = s.obs.find(i + 1, lambda e: e.type is MsgType.SAMPLE, "SAMPLE after the ACK")
    step = (later.fields["seq"] - seq_before) % SEQ_MOD
    expect(step < SEQ_MOD // 2, f"seq {seq_before} before RESET_COUNTERS, {later.fields['seq']} "
                                "after it: seq restarted (S6.3.1: it does not touch seq)")
    return f"ticks {h['ticks']} (<= {elapsed:.0f} since sending), bad_commands 0, seq went on"


def _late_by_host(s: Session) -> tuple[list[tuple[str, int, int]], list[str]]:
    """S8.1.answer_time (1.4, review 125's H1): an answer between two SAMPLEs whose `seq`
    step is more than 1 has a device time anywhere between theirs, so the SAMPLE before it
    clears it only while the one after it is within the bound too; otherwise the host's own
    round trip, times 0.99 (S7.4: the least device time it can hold at a device clock 1 %
    slow), judges it, up to the last read before the answer that left nothing waiting: (late
    answers: what, host-time us, bound us; the doubtful ones, where this host did not keep
    time: --no-host-clock, or SAMPLEs one frame period apart came more than 100 ms apart
    meanwhile, as from a simulator behind real time)."""
    log, fig = s.obs.log, s.obs.figures
    boots = _boots(s).of

    def sample(k):
        e = log[k].event
        return e.ok and e.type is MsgType.SAMPLE and not e.other_n and log[k].dev_us is not None

    late, doubt = [], []
    for what, start, i, base, sent_s, bound in getattr(fig, "answers", []):
        prev = next((k for k in range(i - 1, max(-1, start - 2), -1) if sample(k)), None)
        nxt = next((k for k in range(i + 1, len(log)) if sample(k)), None)
        if prev is None or nxt is None or not boots[max(0, start - 1)] == boots[prev] == boots[nxt]:
            continue
        step = (log[nxt].event.fields["seq"] - log[prev].event.fields["seq"]) % SEQ_MOD
        if step <= 1 or log[nxt].dev_us - base <= bound:
            continue      # no SAMPLE unseen around it, or on time whatever the gap hid
        # after the last read that left nothing waiting (this host's own backlog is not
        # the device's lateness; a frame read late in a burst came no sooner than that)
        quiet = getattr(log[i], "quiet_s", None)
        host_us = int(((quiet or sent_s) - sent_s) * 1e6 * (1 - CLOCK_TOLERANCE))
        if host_us <= bound:
            continue
        seen = [log[k] for k in range(max(0, start - 1), nxt + 1) if sample(k)]
        own = getattr(fig, "reader_stalls", None)
        paused = any(b.host_s - a.host_s > HOST_STALL_S
                     and b.dev_us - a.dev_us < 2 * s.period_us + s.tick_us
                     # review 141's M6: on a link that cannot damage bytes a gap in the
                     # stream alone is the device's, as S7.4.clock takes it
                     and (not s.byte_exact or own is None
                          or any(t0 < b.host_s and t1 > a.host_s for t0, t1 in own))
                     for a, b in zip(seen, seen[1:]))   # a simulator behind real time
        if not s.host_clock or paused:
            doubt.append(what)
        else:
            late.append((f"{what} (by host time, {step - 1} SAMPLEs unseen around it)",
                         host_us, bound))
    return late, doubt


def _answer_time(s: Session) -> str:
    fig = s.obs.figures
    by_host, doubt = _late_by_host(s)
    late = fig.late + by_host
    if not late and doubt:
        raise _Inconclusive(
            f"{len(doubt)} answers, e.g. {doubt[0]}, between SAMPLEs with a seq gap (their "
            "device time unknown) came later than S8.1's bound by host time, but this host did "
            "not keep time meanwhile (--no-host-clock, or SAMPLEs one frame period apart came more "
            "than 100 ms apart: a simulator behind real time)")
    if late:
        what, took, bound = max(late, key=lambda x: x[1] - x[2])
        slow = fig.slow_link_ms() * 1000
        if took - bound <= max(0.0, (LINK_CAP_MS - fig.allowance_ms) * 1000):
            # review 84's M3: within the 100 ms the suite trusts a link to keep, a host->device
            # latency spike of this one command (invisible on the wire) may be all of it
            raise _Inconclusive(
                f"{len(late)} answers later than S8.1's bound, the latest {what} by "
                f"{(took - bound) / 1000:.0f} ms, within the {LINK_CAP_MS:.0f} ms a link's "
                f"latency may reach beyond the {fig.allowance_ms:.0f} ms measured (a spike on "
                "the way to the device is not on the wire)")
        if took - bound <= slow:
            # S10.1 (1.4, review 71's M4): no answer came back sooner than this: the link may
            # be slower than the allowance trusts, and a late device looks the same
            raise _Inconclusive(
                f"{len(late)} answers later than S8.1's bound, the latest {what} by "
                f"{(took - bound) / 1000:.0f} ms, but no command of the run was answered within "
                f"{fig.least_rtt_ms:.0f} ms of host time: a link that slow (beyond the "
                f"{fig.allowance_ms:.0f} ms allowed for it) and a device that answers late look "
                "the same; declare the link's one-way latency (--link-latency-ms) to judge it")
        raise _Certain(f"{len(late)} answers later than S8.1's bound, e.g. {what} "
                       + (f"{took / 1000:.0f} ms of host time (x 0.99) after sending it"
                          if "by host time" in what else
                          f"after SAMPLEs {took / 1000:.0f} ms of device time past the last one "
                          "this host had received when sending it")
                       + f" (bound {bound / 1000:.0f} ms: 500 ms, one frame period and the "
                       "link's round trip)")
    n = sum(1 for e in s.obs.events() if e.ok and e.type in (MsgType.ACK, MsgType.NAK))
    return (f"{n} answers, each before any SAMPLE more than 500 ms of device time (+ one frame "
            f"period + {s.obs.figures.allowance_ms:.0f} ms for the link) after the command")


def _answer_info_kind(s: Session) -> str:
    if s.minor < 4:
        raise NotApplicable(f"a 1.{s.minor} device (1.4 named the INFO's kind and tag)")
    _answer_info(s)
    bad = s.obs.wrong_answer_info
    expect(not bad, f"{len(bad)} GET_INFOs answered by an INFO of another kind or tag, e.g. "
                    f"{bad[0] if bad else ''} (S6.2.1: info_kind 1 and the command's tag)")
    n = sum(1 for e in s.obs.events() if e.ok and e.type is MsgType.ACK
            and e.fields["cmd"] == MsgType.GET_INFO)
    return f"{n} GET_INFOs, each answered by an INFO with info_kind 1 and its tag"


def _answered_once(s: Session) -> str:
    """S8.1 (1.4, review 105's M5): exactly one ACK or NAK per command: two answers with one
    tag (not 0) and one `cmd`, no other tagged answer between them, at least one of them an
    ACK (review 111's F4: an ACK then a NAK of one command too), answer one command twice (the
    suite gives every command it sends, a resend too, its own tag; two NAKs are left out: a
    suite may send alike garbage frames, each rightly NAKed alike, review 106's M2)."""
    last = None
    twice = []
    sent = getattr(s.obs, "sent", None)
    answered: dict[tuple[int, int], list[MsgType]] = {}   # (tag, its sending) -> answers
    for k, x in enumerate(s.obs.log):
        e = x.event
        if not (e.ok and e.type in (MsgType.ACK, MsgType.NAK)) or e.fields["tag"] == 0:
            continue
        key = (e.fields["tag"], e.fields["cmd"])
        if sent is not None:
            # review 123's M7: by what was sent, so an answer put between two does not
            # hide them: two answers to one sending of a tag, one an ACK, answer it twice
            at = max((a for a, tag, _c in sent if tag == key[0] and a <= k), default=None)
            if at is not None:
                got = answered.setdefault((key[0], at), [])
                got.append(e.type)
                if len(got) >= 2 and MsgType.ACK in got:
                    twice.append((k, key))
            continue
        if last is not None and last[0] == key and MsgType.ACK in (last[1], e.type):
            twice.append((k, key))
        last = (key, e.type)
    expect(not twice, f"{len(twice)} commands answered twice, e.g. tag {twice[0][1][0] if twice else 0} "
                      f"cmd {twice[0][1][1] if twice else 0:#04x} again at log index "
                      f"{twice[0][0] if twice else 0} (S8.1: exactly one ACK or NAK)")
    if sent is not None:
        # review 124's M3: an answer with a tag this suite never sent before it is another
        # program's command (a shared link, which S10.1 rules out) or a device answering
        # nothing asked: the wire does not say which
        head = s.obs.figures.drained_events     # queued before the suite's first fence
        foreign = [(k, x.event) for k, x in enumerate(s.obs.log) if k >= head and x.event.ok
                   and x.event.type in (MsgType.ACK, MsgType.NAK) and x.event.fields["tag"]
                   and _sent_for(s, x.event) is False]
        if foreign:
            k, e = foreign[0]
            raise _Inconclusive(f"{len(foreign)} answers to a tag this suite never sent, e.g. "
                                f"{e.type.name} tag {e.fields['tag']} cmd {e.fields['cmd']:#04x} "
                                f"at log index {k}: another program's command on the link "
                                "(S10.1: the suite needs the device to itself), or an answer "
                                "nothing asked for")
    n = sum(1 for x in s.obs.log if x.event.ok and x.event.type in (MsgType.ACK, MsgType.NAK))
    return f"{n} answers, none a second answer to one command"


# Judged over the whole log, so they run last: every boot and INFO of the run is in it.
check("S6.2.1", "boot_info", "a BOOT INFO before the first SAMPLE of every boot (S6.2.4)")(
    _boot_first)
check("S6.2.1", "reset_cause", "reset_cause is the same in every INFO of one boot")(
    _reset_cause)
check("S6.2.1", "same_info", "every INFO of a boot in range, with its constants and settings")(
    _same_info)
check("S6.2.1", "answer_info", "the INFO answering GET_INFO has info_kind 1 and the command's tag")(
    _answer_info_kind)
check("S8.1", "answer_time", "every answer within 500 ms of device time (by the SAMPLEs before it)")(
    _answer_time)
check("S8.1", "answered_once", "every command answered by one ACK or NAK, not two")(
    _answered_once)


def _host_type(e: Event) -> str:
    """S1.4: the type of a frame the device must never send, a host's (a MARK, 0x40..0x7F,
    or a command, 0x80..0xFF) with a valid CRC, else ''."""
    if e.ok:
        # a command (0x80..0xFF) may be the suite's own, echoed by a loop-back link (review
        # 84's L1): only a MARK is judged among decoded frames
        return e.type.name if e.type is MsgType.MARK else ""
    if e.status is not Status.UNKNOWN_TYPE:
        return ""
    try:
        body = cobs.decode(e.raw)
    except cobs.DecodeError:
        return ""
    return f"type {body[1]:#04x}" if len(body) > 1 and 0x40 <= body[1] < 0x80 else ""


LINE_ODDS = 1e-3    # S3.2.crc: below this chance of line damage, CRC-valid frames are the device's


def _past_line_odds(valid: int, damaged: int) -> bool:
    """S3.2.crc's count (1.4, review 119's L1): line damage passes a CRC-16 once in 65536
    damaged frames, so ``valid`` or more CRC-valid frames among ``damaged`` come by chance
    with the Poisson tail P[X >= valid], lambda = damaged / 65536; below LINE_ODDS (one in a
    thousand runs) they are the device's (one among 65 damaged frames, two among 2 975)."""
    if valid <= 0:
        return False
    lam = damaged / 65536
    tail = math.exp(-lam) * sum(lam ** k / math.factorial(k) for k in range(valid, valid + 40))
    return tail < LINE_ODDS


@check("S1.4", "device_types", "the device sends device message types only")
def _device_types(s: Session) -> str:
    if s.minor < 4:
        # review 96's L6: the host-record range 0x40..0x7F is 1.4's (S1.4, S5.2)
        raise NotApplicable(f"a 1.{s.minor} device (1.4 reserved 0x40..0x7F for host records)")
    bad = [(k, what) for k, x in enumerate(s.obs.log) if (what := _host_type(x.event))]
    # S3.2.crc's count (review 93's H1): line damage passes a CRC-16 once in 65536 damaged
    # frames, so CRC-valid frames of a host's type that line damage would make that often
    # less than once in a thousand runs are the device's on any link
    damaged = sum(1 for x in s.obs.log if is_damage(x.event) or _host_type(x.event))
    if bad and not s.byte_exact and not _past_line_odds(len(bad), damaged):
        raise _Inconclusive(f"{len(bad)} frames with a valid CRC of a host's type (e.g. "
                            f"{bad[0][1]} at log index {bad[0][0]}) on a link that may damage "
                            "bytes (noise passes a CRC-16 once in 65536 damaged frames)")
    expect(not bad, f"{len(bad)} frames of a host's type from the device, e.g. {bad[0][1] if bad else ''} "
                    f"at log index {bad[0][0] if bad else 0} (S1.4: 0x40..0x7F are capture "
                    "records, 0x80..0xFF commands; a device never sends them)")
    return f"{len(s.obs.log)} frames logged, none of a host's type (0x40..0xFF)"


def _crc_variant(e: Event) -> bool:
    """A CRC_MISMATCH frame, whole in COBS, whose CRC is the right one byte-swapped or
    CRC-16/XMODEM's (init 0x0000): another CRC the device computes (S3.1)."""
    if e.ok or e.status is not Status.CRC_MISMATCH:
        return False
    try:
        body = cobs.decode(e.raw)
    except cobs.DecodeError:
        return False
    if len(body) < 4:
        return False
    got, want = body[-2] | body[-1] << 8, crc16(body[:-2])
    return got == ((want >> 8) | (want & 0xFF) << 8) or got == binascii.crc_hqx(body[:-2], 0)


def _cut_info(e: Event) -> bool:
    """A damaged frame whose first bytes are an INFO's (S2.4: a BOOT INFO a reset cut): its
    COBS code byte covers the version and type, and the type is INFO."""
    raw = e.raw or b""
    return len(raw) >= 3 and raw[0] >= 3 and raw[2] == int(MsgType.INFO)


def _crc_valid(e: Event) -> bool:
    """A frame that did not decode but whose COBS and CRC are right (S5.6's checks after
    the CRC failed: its version, type, length or a field)."""
    if e.ok or e.status in (Status.OVERSIZE, Status.FRAMING, Status.CRC_MISMATCH,
                            Status.INCOMPLETE):
        return False
    try:
        body = cobs.decode(e.raw)
    except cobs.DecodeError:
        return False
    return len(body) >= 4 and crc16(body[:-2]) == body[-2] | body[-1] << 8


@check("S3.2", "crc", "every frame from the device carries a valid CRC")
def _crc_whole_run(s: Session) -> str:
    cut = _reset_cuts(s)
    # a CRC-valid frame of a host's type is S1.4.device_types', not damage (review 77's F7)
    bad = [x.event for i, x in enumerate(s.obs.log) if is_damage(x.event) and i not in cut
           and not _host_type(x.event)]
    ok = [e for e in s.obs.events() if e.ok]
    if not bad:
        return (f"{len(ok)} frames received during the checks, none damaged"
                + (f" but {len(cut)} cut by a reset (S2.4)" if cut else ""))
    # review 89's M9: a frame whose CRC is right but that does not decode (a length, a
    # field, a version of this device's own) is the device's on any link: line damage
    # passes a CRC-16 once in 65536 damaged frames, so more than a few in 1 % of them is not
    # review 129's F2: a CRC byte-swapped, or CRC-16/XMODEM's (init 0), is a device that
    # built it wrong: line damage makes either once in 65536 damaged frames
    variant = [e for e in bad if _crc_variant(e)]
    if _past_line_odds(len(variant), 2 * len(bad)):
        raise _Certain(f"{len(variant)} of the {len(bad)} damaged frames carry the CRC "
                       "byte-swapped or CRC-16/XMODEM's (init 0) (e.g. at stream offset "
                       f"{variant[0].offset}): the device computes another CRC (S3.1: "
                       "CRC-16/CCITT-FALSE, low byte first)")
    valid = [e for e in bad if _crc_valid(e)]
    if _past_line_odds(len(valid), len(bad)):
        raise _Certain(f"{len(valid)} of the {len(bad)} damaged frames carry a valid CRC (e.g. "
                       f"{valid[0].status.name} at stream offset {valid[0].offset}): frames the "
                       "device built wrong, not line damage (S3.2, S5.3)")
    if s.byte_exact:
        # review 66's M1: a reset may cut a BOOT INFO too (a watchdog in the boot hold), so
        # a damaged frame between a boot's last SAMPLE and the next boot's start beyond the
        # one excused per decoded BOOT INFO may be a reset's: not certain there
        log = s.obs.log
        windows = [(-1 if last is None else last, at) for at, _, last in _boots(s).starts]
        left = [i for i, x in enumerate(log) if is_damage(x.event) and i not in cut]
        # review 123's M1: one such frame a window at most (a cut BOOT INFO leaves one more);
        # review 124's M1: besides those whose first bytes are an INFO's (several watchdog
        # resets in one hold, each cutting its boot's BOOT INFO)
        if all(any(lo < i < hi for lo, hi in windows) for i in left) and all(
                sum(1 for i in left if lo < i < hi and not _cut_info(log[i].event)) <= 1
                for lo, hi in windows):
            raise _Inconclusive(f"{len(bad)} damaged frame(s) beyond the one per reset S2.4 "
                                "excuses, each between a boot's last SAMPLE and the next boot's "
                                "start: a reset that cut a BOOT INFO leaves one more (S2.4)")
        raise _Certain(f"{len(bad)} of {len(bad) + len(ok)} frames damaged on a link that cannot "
                       "damage bytes: the device's CRC or framing (S3.2)")
    # line damage hits bytes at random, so frames of a kind in proportion to their bytes; a
    # device that gets a CRC wrong gets it wrong for the frames of one kind. Review 106's
    # M3: by the kind's share of the bytes around each damaged frame (LOCAL_FRAMES either
    # side, damaged ones included), not of the whole run's: damage in a burst of answers
    # (the garbage's 20 NAKs) hits answers as the line then carried them
    log = s.obs.log

    def kind_of(e: Event) -> int | None:
        if e.ok:
            return int(e.type)
        try:
            return cobs.decode(e.raw)[1]
        except (cobs.DecodeError, IndexError):
            return None
    at = [i for i, x in enumerate(log) if is_damage(x.event) and i not in cut
          and not _host_type(x.event) and kind_of(x.event) is not None]
    kinds = [kind_of(log[i].event) for i in at]
    whole = {int(e.type) for e in ok}
    # review 129's F2: of one kind, or (1.4) of a set of kinds: the odds that line damage
    # hits only the kinds K is the product, over the damaged frames, of K's share of the
    # bytes around each
    kset = set(kinds)
    if len(kinds) >= 3 and all(k in whole or is_device_frame(k) for k in kset):
        odds, shares = 1.0, []
        for i in at:
            near = [x.event for x in log[max(0, i - LOCAL_FRAMES):i + LOCAL_FRAMES + 1]
                    if x.event.ok or is_damage(x.event)]
            total = sum(e.length + 1 for e in near) or 1
            share = sum(e.length + 1 for e in near if kind_of(e) in kset) / total
            # review 105's M6: every frame of the kind damaged leaves it the damaged bytes'
            # share only; none of the kind ever whole in the run: the device's
            if len(kset) == 1 and kinds[0] not in whole:
                share = 0.0
            odds *= share
            shares.append(share)
        names = "/".join(MsgType(k).name if k in MsgType._value2member_map_ else f"type {k:#04x}"
                         for k in sorted(kset))
        expect(odds > 1e-6,
               f"all {len(bad)} damaged frames are {names}s, {min(shares):.0%} to "
               f"{max(shares):.0%} of the bytes around each: the device, not the line")
    raise _Inconclusive(f"{len(bad)} of {len(bad) + len(ok)} frames damaged, spread over the "
                        "stream: line damage? rerun on a clean line")


def _reset_cuts(s: Session) -> set[int]:
    """S2.4 (1.4, device 9's Q1): a reset may cut the frame being sent, legally on any link:
    the first damaged frame between the last SAMPLE of a boot and the start of the next one
    (log indices; the suite's boot rule, S6.2.4) is the reset's, not line damage or the
    device's CRC."""
    log = s.obs.log
    cuts = set()

    def first_bad(lo: int, hi: int) -> None:
        # review 119's M5: a frame with a valid CRC is no cut one (a cut frame passes CRC-16
        # once in 65536): one that does not decode is the device's, never excused here
        cuts.update(next(([j] for j in range(lo + 1, hi) if is_damage(log[j].event)
                          and not _crc_valid(log[j].event)), []))

    boots = _boots(s)
    for at, _why, last in boots.starts:
        first_bad(-1 if last is None else last, at)
    if boots.head_seen:      # review 64's M2: the boot the log saw begin (any minor)
        first = next((k for k, x in enumerate(log) if x.event.ok
                      and x.event.type is MsgType.SAMPLE and not x.event.other_n), len(log))
        first_bad(-1, first)
    # S2.4 (1.4): one per reset, so also before every 1.4 BOOT INFO, from the SAMPLE or the
    # BOOT INFO before it (two BOOT INFOs with no SAMPLE between begin one boot, S6.2.4, but
    # are two resets, each of which may cut a frame; a log's first boot counts from its start)
    lo = -1
    for k, x in enumerate(log):
        e = x.event
        if not e.ok:
            continue
        if e.type is MsgType.SAMPLE and not e.other_n:
            lo = k
        elif e.type is MsgType.INFO and _minor(e) >= 4 and _is_boot_info(e, None):
            first_bad(lo, k)
            lo = k
    return cuts


@check("S4.1", "version", "every frame of a boot carries the version its device announces")
def _version(s: Session) -> str:
    """S4.1 (1.4): "a device sends `version` = its protocol version in every frame" (device
    10's version_minor_flip: periodic HEALTHs of 0x13 from a device whose INFO says 1.4;
    frames of an older minor with the same lengths decode). Over the whole log, after the
    stream window (periodic HEALTHs in it), one version per boot (S6.2.4: a reboot may bring
    another firmware)."""
    _stream(s)
    boots = _boots(s).of
    per_boot: dict[int, dict[int, dict[str, int]]] = {}
    for k, x in enumerate(s.obs.log):
        e = x.event
        if e.ok and is_device_frame(e.type):
            kinds = per_boot.setdefault(boots[k], {}).setdefault(e.version, {})
            kinds[e.type.name] = kinds.get(e.type.name, 0) + 1
    for boot, versions in sorted(per_boot.items()):
        if len(versions) > 1:
            # the device's: its INFO's (this boot's when it sent one), else the most frames'
            own = next((x.event.version for k, x in enumerate(s.obs.log) if boots[k] == boot
                        and x.event.ok and x.event.type is MsgType.INFO),
                       max(versions, key=lambda v: sum(versions[v].values())))
            other = {v: kinds for v, kinds in versions.items() if v != own}
            raise _Certain(f"a device of version {own:#04x} (its INFO's) sent " + "; ".join(
                f"{', '.join(f'{c} {t}' for t, c in sorted(kinds.items()))} of version {v:#04x}"
                for v, kinds in sorted(other.items())) + " in the same boot (S4.1: its "
                "protocol version in every frame)")
    frames = sum(c for versions in per_boot.values() for kinds in versions.values()
                 for c in kinds.values())
    return (f"{frames} frames, each of its boot's version ("
            + ", ".join(sorted({f"{v:#04x}" for versions in per_boot.values() for v in versions}))
            + ")")


class _Inconclusive(Exception):
    pass


# ---- running ---------------------------------------------------------------------------------

@dataclass
class Report:
    results: list[Result]
    link: LinkFigures
    not_checkable: dict[str, str]

    @property
    def failed(self) -> int:
        return sum(r.verdict is Verdict.FAIL for r in self.results)


REBOOT_TRIES = 3   # S10.1: a command check a reboot cut runs this many times in all
# the clauses whose checks judge a command's answer or effect, which a reboot during them cuts
COMMAND_CLAUSES = frozenset({"S2.3", "S2.7", "S2.8", "S3.3", "S3.4", "S5.1", "S5.2", "S5.4",
                             "S6.3.1", "S8.1", "S8.2", "S8.3", "S8.4"})
# review 106's H4: the checks of other clauses whose verdict rests on a GET_INFO's answer
COMMAND_IDS = frozenset({"S6.2.fields", "S6.2.1.answer_info", "S6.2.product_id1",
                         "S6.2.product_id1_fault", "S6.1.9.8.info", "S6.1.8.garbage_resynced"})


def _verdict_on_fail(s: Session, start: int, evidence: str, clause: str = "",
                     cid: str = "", span: tuple[int, int] | None = None
                     ) -> tuple[Verdict, str, bool]:
    """A failure seen while the line damaged frames in the check's window is inconclusive,
    and (1.4) one that the device's reboot during the check's own commands cut."""
    # 1.4 (review 107's H1): a failure whose evidence is a span of the log (a gap's two
    # SAMPLEs, two HEALTHs and the SAMPLEs that bound them) is excused by damage in that
    # span only: a damaged frame elsewhere in the window explains nothing about it
    damaged = set()
    for a, b in [span] if span is not None else [(start, len(s.obs.log))] + s.used:
        damaged |= {id(e) for e in s.obs.damaged(a, b)}
    if damaged:
        return Verdict.INCONCLUSIVE, (f"{evidence} -- but {len(damaged)} frames were damaged on "
                                      "the line in the check's window (line fault?)"), False
    # S10.1 (1.4): a reboot during the check (the CI run of 7298548 under load: the virtual
    # rig's reset fell in S8.2.sampling_on's window, then in S8.3.oversize's) loses what the
    # device held, a command or a stream's phase: the boot is S6.2.1.boot_info's to judge
    starts = [(at, last) for at, _why, last in _boots(s).starts if start <= at < len(s.obs.log)]
    reboot = [at for at, _last in starts]
    # (the stream checks judge each boot apart); review 123's M4: an answer decoded wrong
    # wholly before the old boot's last SAMPLE (the failure's span ends there) is the old
    # boot's, no loss a reset made; review 124's H1: not one before the new boot's BOOT
    # INFO only, which may be the new boot's answer in its hold
    if starts and span is not None and starts[0][1] is not None \
            and span[1] <= starts[0][1] + 1:
        reboot = []
    if reboot and (clause in COMMAND_CLAUSES or cid in COMMAND_IDS):
        return Verdict.INCONCLUSIVE, (f"{evidence} -- but the device rebooted during the check "
                                      f"(a boot begins at log index {reboot[0]}, S6.2.4): a reset "
                                      "loses what it held"), True
    return Verdict.FAIL, evidence, False


def _handshake(obs: Observer, attempts: int = 3) -> Event:
    """GET_INFO until its INFO arrives (a damaged answer costs an attempt): the INFO after
    the ACK, or (1.4) the one that names the command's tag."""
    for attempt in range(attempts):
        try:
            start = obs.mark()
            ans, i = obs.command(MsgType.GET_INFO)
            if ans.type is MsgType.NAK:
                raise DeviceError("device refused GET_INFO: "
                                  f"{NakReason(ans.fields['reason']).name}")
            return _info_answering(obs, start, i, ans)[0]
        except NoAnswer:
            if attempt == attempts - 1:
                raise
    raise AssertionError("unreachable")


def _answers(e: Event, tag: int) -> bool:
    """S6.2.1 (1.4): the INFO answering GET_INFO ``tag`` has `info_kind` 1 and that tag."""
    return e.fields.get("info_kind") == 1 and e.fields.get("info_tag") == tag


def _info_answering(obs: Observer, start: int, i: int, ack: Event) -> tuple[Event, int]:
    """The INFO answering the GET_INFO sent at log index ``start`` and ACKed (``ack``) at
    ``i``: (1.4) the one naming its tag wherever it is, else the very next INFO after the ACK,
    whose wrong `info_kind`/`info_tag` is noted for S6.2.1.answer_info (wire garbage is data:
    device 9's M4 crashed the suite here); older minors: the first INFO after the ACK."""
    tag = ack.fields["tag"]
    if (ack.version or 0) & 0x0F < 4:
        return obs.find(i + 1, lambda e: e.type is MsgType.INFO, "INFO after the GET_INFO ACK")
    try:
        return obs.find(start, lambda e: e.type is MsgType.INFO and _answers(e, tag),
                        f"INFO answering GET_INFO tag {tag} (info_kind 1, info_tag {tag})")
    except NoAnswer:
        e, j = obs.find(i + 1, lambda e: e.type is MsgType.INFO, "INFO after the GET_INFO ACK")
        if _answers(e, tag):
            return e, j     # late (on a loaded host's slow link), not wrong: S8.1's to judge
        obs.wrong_answer_info.append(f"GET_INFO tag {tag} answered by an INFO with info_kind "
                                     f"{e.fields.get('info_kind')}, info_tag "
                                     f"{e.fields.get('info_tag')}")
        return e, j


def hold_ticks(info: dict) -> int:
    """S8.4.cpi's r (1.4): INFO's resync_skip_ticks, or with wiring 2 (where that is 0) the
    most ticks a resync holding every line may take, S6.1.8 (5): tick_hz / 10, rounded down,
    as resync_skip_ticks' own bound (review 32's M1)."""
    if info.get("wiring") == Wiring.CLOCK_PER_SENSOR:
        return max(1, info["tick_hz"]) // 10
    return int(info.get("resync_skip_ticks", 0))


def cpi_answer_us(info: dict) -> int:
    """S8.1 (1.4, review 11's L6): device time a SET_CPI's ACK may take after its delimiter
    beyond 500 ms: (7 + r) tick periods, r = hold_ticks (resync_skip_ticks on a shared clock),
    the CONFIGURATION write's tick being at most CPI_ANSWER_TICKS + r ticks after the
    command's tick (S8.4.cpi) and the ACK queued in that tick's period (the + 1: a delimiter
    at the start of its tick)."""
    ticks = CPI_ANSWER_TICKS + 1 + hold_ticks(info)
    return ticks * 1_000_000 // max(1, info["tick_hz"])


def cpi_overrun_us(info: dict) -> int:
    """S8.1 (1.4): SET_CPI's bound grows by a tick period per overrun tick between (its 6 + r
    count ticks that run): as many as S6.1.2.exact allows in cpi_answer_us's ticks, 1 % of
    them rounded up plus max(tick_hz, 100) / 100 (S7.2.boot_tick's allowance)."""
    ticks = -(-cpi_answer_us(info) * info["tick_hz"] // 1_000_000)
    return _overrun_allowance(ticks, info["tick_hz"]) * 1_000_000 // max(1, info["tick_hz"])


def run_checks(link: DeviceLink, only: list[str] | None = None, seconds: float = 2.0,
               latency_ms: float = 0.0, host_clock: bool = True,
               byte_exact: bool = False) -> Report:
    """``byte_exact``: the link cannot damage bytes (socket://, a pty, the virtual rig without
    line noise): a damaged frame is the device's (S3.2.crc fails)."""
    obs = Observer(link, latency_ms)
    try:
        info_ev = _handshake(obs)
        info = info_ev.fields
        obs.measure_latency()
        obs.figures.drained_events = obs.mark()
    except (DeviceError, LinkLost) as exc:
        damaged = obs.damaged()
        verdict = Verdict.INCONCLUSIVE if damaged or isinstance(exc, LinkLost) \
            else Verdict.FAIL
        evidence = str(exc)
        if damaged and byte_exact and not isinstance(exc, LinkLost):
            # a link that cannot damage bytes: frames that do not decode are the device's
            # (device 9's M8: every frame of a wrong version, INCONCLUSIVE and exit 0)
            why: dict[str, int] = {}
            for e in damaged:
                why[e.status.name] = why.get(e.status.name, 0) + 1
            verdict = Verdict.FAIL
            evidence += (f"; {len(damaged)} frames from the device did not decode ("
                         + ", ".join(f"{k} {v}" for k, v in sorted(why.items()))
                         + ") on a link that cannot damage bytes: the device's framing, CRC, "
                         "version or lengths (S3.2, S4.1, S5.3)")
        if evidence.startswith("no answer to PING"):
            # S8.1: every command answered (device 11's drop_ping: cited S6.2.fields)
            ping = next(c for c in CHECKS if c.id == "S8.1.ping")
            return Report([Result(ping.id, ping.clause, ping.title, verdict,
                                  evidence + " during the handshake: the device answers every "
                                  "command frame with exactly one ACK or NAK")],
                          obs.figures, NOT_CHECKABLE)
        return Report([Result("S6.2.fields", "S6.2", "INFO on request", verdict, evidence)],
                      obs.figures, NOT_CHECKABLE)
    session = Session(obs, dict(info), seconds, host_clock)
    # S6.1.5 (1.4): the stream's n is the INFO's from here on (a host configured for it);
    # the checks judge SAMPLEs of that n, S6.1.5's check every SAMPLE
    link.decoder.n = info["n"]
    session.minor = info_ev.version & 0x0F   # judged by the minor it announces
    obs.cpi_answer_us = cpi_answer_us(info) + cpi_overrun_us(info)
    session.byte_exact = byte_exact
    results = []
    lost = False
    for c in CHECKS:
        if not selected(c.id, only):
            continue
        # S10.1 (1.4, review 107's H2): a command check a reboot cut is run again, up to
        # REBOOT_TRIES in all; a device that reboots in every try FAILs it (a command that
        # resets the device, or a reset to dodge the check, is no answer)
        for attempt in range(1, REBOOT_TRIES + 1):
            start = obs.mark()
            session.used = []
            rebooted = False
            try:
                verdict, evidence = Verdict.PASS, c.fn(session)
            except NotApplicable as exc:
                verdict, evidence = Verdict.NA, str(exc)
            except _Certain as exc:
                verdict, evidence = Verdict.FAIL, str(exc)
            except _Inconclusive as exc:
                verdict, evidence = Verdict.INCONCLUSIVE, str(exc)
            except (_Fail, DeviceError) as exc:
                verdict, evidence, rebooted = _verdict_on_fail(
                    session, start, str(exc), c.clause, c.id, getattr(exc, "span", None))
            except LinkLost as exc:
                verdict, evidence, lost = Verdict.INCONCLUSIVE, f"link lost: {exc}", True
            if not rebooted or lost:
                break
        if rebooted:
            verdict = Verdict.FAIL
            evidence += (f"; it rebooted during each of the {REBOOT_TRIES} tries (S10.1: a check "
                         "a reboot cut is run again; a device that resets every time FAILs it)")
        results.append(Result(c.id, c.clause, c.title, verdict, evidence))
        if lost:
            break
        if c.clause == "S8.4":
            session.stream = None  # recorded before the frame rate changed
            session.health_waited = False
    if not lost:
        _judge_whole_log(session, results)
    return Report(results, obs.figures, NOT_CHECKABLE)


# S10.1 (1.4, review 111's F1-F3): the rules every SAMPLE keeps, judged in the stream window
# when they run and once more after the last check over every SAMPLE of the log: the
# commands' stretches too (a RESET_COUNTERS that zeroes the counts, a duplicate after the
# window, a SAMPLE of another n beside an ACK)
WHOLE_LOG = {"S6.1.1.seq": None, "S6.1.5.n": None, "S6.1.6.bounded": None,
             "S6.1.9.3.wrap": None, "S6.1.7.ok_fault": None, "S6.1.9.4.ok_fault": None,
             # review 125's M3: the periodic HEALTHs keep their spacing under commands too
             "S7.6.health_period": None,
             # the every-SAMPLE rules of the row only (its resync spacing is the window's)
             "S6.1.8.resync_rate": _skipped_all_ok}


def _judge_whole_log(s: Session, results: list[Result]) -> None:
    """Each WHOLE_LOG check that did not FAIL, run again with the whole log as its window; a
    FAIL there replaces its verdict (1.4, review 123's M5: an INCONCLUSIVE one's too, e.g. a
    reboot in the window that left fewer than two periodic HEALTHs of one boot)."""
    log = s.obs.log
    s.stream = Window(0, len(log), s.obs.ok(MsgType.SAMPLE))
    for k, r in enumerate(results):
        if r.id not in WHOLE_LOG or r.verdict not in (Verdict.PASS, Verdict.NA,
                                                      Verdict.INCONCLUSIVE):
            continue
        c = next(c for c in CHECKS if c.id == r.id)
        s.used = []
        try:
            (WHOLE_LOG[r.id] or c.fn)(s)
            continue
        except (NotApplicable, _Inconclusive, DeviceError):
            continue     # nothing more to judge than the window held, or not certain
        except _Fail as exc:
            # the fields of a frame that decoded, or a gap its damage could not hold (the
            # check allows for damage itself): certain on any link
            evidence = str(exc)
            if r.verdict is Verdict.INCONCLUSIVE and not isinstance(exc, _Certain):
                # what the window left INCONCLUSIVE FAILs only where no damage in the
                # failure's span may explain it (an absence, e.g. of periodic HEALTHs)
                v, _, _ = _verdict_on_fail(s, 0, evidence, span=getattr(exc, "span", None))
                if v is not Verdict.FAIL:
                    continue
        except LinkLost:
            return
        results[k] = Result(r.id, r.clause, r.title, Verdict.FAIL, "over the whole log, after "
                            f"the last check (S10.1): {evidence}; in the stream window: "
                            f"{r.evidence}")


from . import conformance_gyro  # noqa: E402,F401  (S6.1.9's checks, after these)
