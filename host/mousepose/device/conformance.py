"""Protocol conformance: check a live device against protocol/spec.md, clause by clause.

Each check names the clause it tests and reports pass / fail / not applicable with evidence,
e.g. ``S6.1.1 SAMPLE seq increments by 1 mod 2^16: saw 17 -> 19 with frames_dropped
unchanged``. The checks drive the device only through the protocol (any implementation, any
port URL), restore the settings they change, and never need more than a few seconds each.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field
from typing import Callable

from cobs import cobs

from .link import DeviceError, DeviceLink, LinkLost
from ..protocol import (
    N_MAX,
    N_MIN,
    ST_FAULT,
    ST_OK,
    Event,
    MsgType,
    NakReason,
    build_body,
    crc16,
)

SEQ_MOD = 1 << 16
VALID_CPI = (800, 1000, 1300, 1600)


class Verdict(enum.Enum):
    PASS = "pass"
    FAIL = "fail"
    NA = "n/a"


@dataclass
class Result:
    clause: str
    title: str
    verdict: Verdict
    evidence: str

    def to_json(self) -> dict:
        return {"clause": self.clause, "title": self.title, "verdict": self.verdict.value,
                "evidence": self.evidence}

    def line(self) -> str:
        return f"{self.verdict.value.upper():4} {self.clause:8} {self.title}: {self.evidence}"


class _Fail(Exception):
    pass


@dataclass
class Check:
    clause: str
    title: str
    fn: Callable[["Session"], str]


CHECKS: list[Check] = []


def check(clause: str, title: str):
    def deco(fn):
        CHECKS.append(Check(clause, title, fn))
        return fn
    return deco


def expect(cond: bool, evidence: str) -> None:
    if not cond:
        raise _Fail(evidence)


class NotApplicable(Exception):
    pass


@dataclass
class Session:
    """What the checks share: the link, the INFO, and a stream recorder."""

    link: DeviceLink
    info: dict = field(default_factory=dict)
    seconds: float = 1.0   # how long the stream checks watch
    stream_cache: list | None = None

    def record(self, seconds: float) -> list[Event]:
        """Every event for ``seconds`` of host time."""
        out: list[Event] = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            out += self.link.poll()
        return out

    def samples(self, seconds: float) -> list[Event]:
        return [e for e in self.record(seconds) if e.ok and e.type is MsgType.SAMPLE]

    def raw_command(self, wire: bytes, timeout: float = 1.0) -> list[Event]:
        """Send raw bytes; return what came back within ``timeout`` (ACK/NAK first)."""
        self.link.port.write(wire)
        self.link.port.flush()
        got: list[Event] = []
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            got += self.link.poll()
            if any(e.ok and e.type in (MsgType.ACK, MsgType.NAK) for e in got):
                break
        return got

    def answer(self, events: list[Event]) -> Event | None:
        for e in events:
            if e.ok and e.type in (MsgType.ACK, MsgType.NAK):
                return e
        return None


def _nak(s: Session, wire: bytes, reason: NakReason, tag: int, cmd: int) -> str:
    got = s.answer(s.raw_command(wire))
    expect(got is not None, "no answer within 1 s")
    f = got.fields
    expect(got.type is MsgType.NAK, f"got ACK {f}, expected NAK {reason.name}")
    expect(f["reason"] == reason, f"NAK reason {f['reason']}, expected {int(reason)} ({reason.name})")
    expect((f["tag"], f["cmd"]) == (tag, cmd),
           f"NAK tag/cmd {f['tag']}/{f['cmd']:#04x}, expected {tag}/{cmd:#04x}")
    return f"NAK {reason.name} (tag {tag}, cmd {cmd:#04x})"


def _frame(version: int, mtype: int, payload: bytes) -> bytes:
    head = bytes([version, mtype]) + payload
    return cobs.encode(head + crc16(head).to_bytes(2, "little")) + b"\x00"


# ---- INFO and commands -----------------------------------------------------------------------

@check("S6.2", "INFO on request, after its ACK, with fields in range")
def _info(s: Session) -> str:
    tag = s.link.send(MsgType.GET_INFO)
    evs = s.record(1.0)
    order = [(e.type, e.fields.get("tag")) for e in evs if e.ok and e.type in
             (MsgType.ACK, MsgType.NAK, MsgType.INFO)]
    expect((MsgType.ACK, tag) in order, f"no ACK with tag {tag}; saw {order}")
    ack_at = order.index((MsgType.ACK, tag))
    infos = [i for i, (t, _) in enumerate(order) if t is MsgType.INFO and i > ack_at]
    expect(infos, "no INFO after the ACK (S8.1: ACK first, then INFO)")
    info = next(e for e in evs if e.ok and e.type is MsgType.INFO).fields
    s.info = info
    expect(N_MIN <= info["n"] <= N_MAX, f"n = {info['n']}")
    expect(info["wiring"] in (0, 1), f"wiring = {info['wiring']}")
    expect(1 <= info["frame_hz"] <= info["tick_hz"], f"frame_hz {info['frame_hz']} vs tick_hz {info['tick_hz']}")
    return (f"n {info['n']}, tick {info['tick_hz']} Hz, frames {info['frame_hz']} Hz, cpi "
            f"{info['cpi']}, wiring {info['wiring']}, fw {info['fw_major']}.{info['fw_minor']}.{info['fw_patch']}")


@check("S6.2.2", "tick_hz is a multiple of frame_hz")
def _divides(s: Session) -> str:
    i = s.info
    expect(i["tick_hz"] % i["frame_hz"] == 0, f"{i['tick_hz']} % {i['frame_hz']} != 0")
    return f"{i['tick_hz']} = {i['tick_hz'] // i['frame_hz']} x {i['frame_hz']}"


@check("S8.1", "every command answered once, tag echoed")
def _ping(s: Session) -> str:
    for token in (0, 0xDEADBEEF, 0xFFFFFFFF):
        ans = s.link.command(MsgType.PING, token=token)
        expect(ans.type is MsgType.ACK and ans.fields["cmd"] == MsgType.PING,
               f"PING answered with {ans.type.name} {ans.fields}")
        expect(ans.fields["value"] == token, f"PING token {token:#x} echoed as {ans.fields['value']:#x}")
    extra = [e for e in s.record(0.3) if e.ok and e.type in (MsgType.ACK, MsgType.NAK)]
    expect(not extra, f"{len(extra)} extra answers after the PINGs")
    return "3 PINGs, 3 ACKs with their tokens, no extra answer"


@check("S8.4", "SET_FRAME_RATE takes effect and is acknowledged; bad values refused")
def _frame_rate(s: Session) -> str:
    tick, old = s.info["tick_hz"], s.info["frame_hz"]
    divisors = [d for d in range(1, tick + 1) if tick % d == 0]
    new = max(d for d in divisors if d <= max(1, old // 2)) if old > 1 else divisors[1]
    try:
        ans = s.link.command(MsgType.SET_FRAME_RATE, frame_hz=new)
        expect(ans.type is MsgType.ACK and ans.fields["value"] == new, f"SET_FRAME_RATE {new}: {ans.fields}")
        samples = s.samples(max(0.5, 12 / new))[1:]
        gaps = {(b.fields["t_us"] - a.fields["t_us"]) % (1 << 32) for a, b in zip(samples, samples[1:])}
        want = 1_000_000 // new
        tick_us = 1_000_000 / tick
        expect(samples and all(abs(g - want) <= tick_us for g in gaps),
               f"t_us spacing {sorted(gaps)} after SET_FRAME_RATE {new}, expected {want}")
        bad = [0, tick + 1] + [d for d in range(2, tick) if tick % d][:1]
        for value in bad:
            ans = s.link.command(MsgType.SET_FRAME_RATE, frame_hz=value)
            expect(ans.type is MsgType.NAK and ans.fields["reason"] == NakReason.OUT_OF_RANGE,
                   f"frame_hz {value} answered {ans.type.name} {ans.fields}")
    finally:
        s.link.command(MsgType.SET_FRAME_RATE, frame_hz=old)
    return f"{new} Hz applied (spacing {want} us); {bad} refused OUT_OF_RANGE; {old} Hz restored"


@check("S8.3", "SET_CPI accepts 800/1000/1300/1600 only")
def _cpi(s: Session) -> str:
    old = s.info["cpi"]
    try:
        for value in VALID_CPI:
            ans = s.link.command(MsgType.SET_CPI, cpi=value)
            expect(ans.type is MsgType.ACK and ans.fields["value"] == value, f"cpi {value}: {ans.fields}")
        ans = s.link.command(MsgType.SET_CPI, cpi=999)
        expect(ans.type is MsgType.NAK and ans.fields["reason"] == NakReason.OUT_OF_RANGE,
               f"cpi 999 answered {ans.type.name} {ans.fields}")
    finally:
        if old in VALID_CPI:
            s.link.command(MsgType.SET_CPI, cpi=old)
    return f"{VALID_CPI} acknowledged, 999 refused; {old} restored"


@check("S3.3", "a command with a bad CRC gets NAK BAD_CRC")
def _bad_crc(s: Session) -> str:
    body = bytearray(build_body(MsgType.PING, {"tag": 9, "token": 1}))
    body[-1] ^= 0x01
    return _nak(s, cobs.encode(bytes(body)) + b"\x00", NakReason.BAD_CRC, 0, 0)


@check("S2.7", "invalid COBS gets NAK FRAMING")
def _framing(s: Session) -> str:
    return _nak(s, bytes.fromhex("0a112233") + b"\x00", NakReason.FRAMING, 0, 0)


@check("S5.1", "a command of another major version gets NAK BAD_VERSION")
def _bad_version(s: Session) -> str:
    return _nak(s, _frame(0x20, MsgType.PING, bytes([11]) + b"\0\0\0\0"),
                NakReason.BAD_VERSION, 11, MsgType.PING)


@check("S5.4", "an unknown command type gets NAK UNKNOWN_TYPE")
def _unknown(s: Session) -> str:
    return _nak(s, _frame(0x10, 0xF0, bytes([12])), NakReason.UNKNOWN_TYPE, 12, 0xF0)


@check("S8.3", "a command of the wrong length gets NAK BAD_LENGTH")
def _bad_length(s: Session) -> str:
    return _nak(s, _frame(0x10, MsgType.PING, bytes([13, 1, 2])), NakReason.BAD_LENGTH, 13,
                MsgType.PING)


@check("S8.3", "a frame longer than the command buffer gets NAK OVERSIZE")
def _oversize(s: Session) -> str:
    return _nak(s, b"\x55" * 300 + b"\x00", NakReason.OVERSIZE, 0, 0)


# ---- the stream ------------------------------------------------------------------------------

def _stream(s: Session) -> list[Event]:
    cache = s.stream_cache
    if cache is None:
        cache = s.stream_cache = s.samples(s.seconds)
    if len(cache) < 3:
        raise _Fail(f"only {len(cache)} SAMPLEs in {s.seconds:g} s")
    return cache


@check("S6.1.1", "SAMPLE seq increments by 1 mod 2^16")
def _seq(s: Session) -> str:
    smp = _stream(s)
    for a, b in zip(smp, smp[1:]):
        sa, sb = a.fields["seq"], b.fields["seq"]
        expect((sb - sa) % SEQ_MOD == 1, f"saw {sa} -> {sb} on a clean line")
    return f"{len(smp)} SAMPLEs, seq {smp[0].fields['seq']} -> {smp[-1].fields['seq']}, no gap"


@check("S7.4", "t_us advances by 10^6/frame_hz within one tick")
def _t_us(s: Session) -> str:
    smp = _stream(s)
    want = 1_000_000 / s.info["frame_hz"]
    tick_us = 1_000_000 / s.info["tick_hz"]
    gaps = [(b.fields["t_us"] - a.fields["t_us"]) % (1 << 32) for a, b in zip(smp, smp[1:])]
    bad = [g for g in gaps if abs(g - want) > tick_us]
    expect(not bad, f"{len(bad)} spacings off by more than a tick, e.g. {bad[:3]} (want {want:g})")
    return f"{len(gaps)} spacings in [{min(gaps)}, {max(gaps)}] us, declared {want:g} us"


@check("S7.4", "stream rate on the host matches frame_hz within 5 %")
def _host_rate(s: Session) -> str:
    start = time.monotonic()
    smp = s.samples(max(1.0, s.seconds))
    elapsed = time.monotonic() - start
    rate = len(smp) / elapsed
    want = s.info["frame_hz"]
    expect(abs(rate - want) <= 0.05 * want + 2 / elapsed,
           f"{len(smp)} SAMPLEs in {elapsed:.2f} s = {rate:.1f}/s, declared {want}")
    return f"{rate:.1f} frames/s over {elapsed:.2f} s, declared {want}"


@check("S6.1.5", "n in every SAMPLE equals n in INFO")
def _n(s: Session) -> str:
    ns = {e.fields["n"] for e in _stream(s)}
    expect(ns == {s.info["n"]}, f"SAMPLE n {sorted(ns)}, INFO n {s.info['n']}")
    return f"n = {s.info['n']}"


@check("S6.1.7", "status: OK and FAULT never both set")
def _status(s: Session) -> str:
    seen = set()
    for e in _stream(s):
        for i, x in enumerate(e.fields["sensors"]):
            st = x["status"]
            expect(not (st & ST_OK and st & ST_FAULT), f"sensor {i} status {st:#04x} at seq {e.fields['seq']}")
            seen.add(st)
    return "statuses seen: " + ", ".join(f"{x:#04x}" for x in sorted(seen))


@check("S6.1.4", "a sensor in FAULT holds its counts")
def _held(s: Session) -> str:
    smp = _stream(s)
    held = 0
    for a, b in zip(smp, smp[1:]):
        for i, (x, y) in enumerate(zip(a.fields["sensors"], b.fields["sensors"])):
            if y["status"] & ST_FAULT and x["status"] & ST_FAULT:
                expect((x["x_counts"], x["y_counts"]) == (y["x_counts"], y["y_counts"]),
                       f"sensor {i} in FAULT moved {x['x_counts']},{x['y_counts']} -> "
                       f"{y['x_counts']},{y['y_counts']}")
                held += 1
    if not held:
        raise NotApplicable("no sensor in FAULT during the check")
    return f"{held} frame pairs with a faulted sensor, counts held"


@check("S8.2", "sampling never stops while the device rejects garbage")
def _garbage(s: Session) -> str:
    before = s.samples(0.3)
    for k in range(20):
        s.link.port.write(bytes((0x5A + 7 * k + j) % 255 + 1 for j in range(10)) + b"\x00")
    s.link.port.flush()
    during = s.samples(0.5)
    expect(before and during, f"{len(before)} SAMPLEs before, {len(during)} during the garbage")
    period = 1_000_000 / s.info["frame_hz"]
    tick_us = 1_000_000 / s.info["tick_hz"]
    smp = before[-1:] + during
    gaps = [(b.fields["t_us"] - a.fields["t_us"]) % (1 << 32) for a, b in zip(smp, smp[1:])]
    late = [g for g in gaps if g > period + tick_us]
    expect(not late, f"the stream paused while garbage came in: t_us steps {late[:3]} "
                     f"(frame period {period:g} us)")
    return (f"{len(during)} SAMPLEs in 0.5 s while 20 garbage frames went in, t_us steps "
            f"<= {max(gaps)} us")


@check("S6.3.2", "HEALTH frames_sent + frames_dropped moves like seq")
def _health(s: Session) -> str:
    def snap() -> dict:
        s.link.command(MsgType.GET_HEALTH)
        h = s.link.expect(MsgType.HEALTH).fields
        s.link.poll()  # drop what arrived before this HEALTH: the window starts here
        return h
    h1 = snap()
    smp = s.samples(0.5)
    h2 = snap()
    produced = (h2["frames_sent"] + h2["frames_dropped"]) - (h1["frames_sent"] + h1["frames_dropped"])
    expect(smp, "no SAMPLEs between the HEALTH frames")
    seq_span = (smp[-1].fields["seq"] - smp[0].fields["seq"]) % SEQ_MOD + 1
    expect(abs(produced - seq_span) <= 0.1 * seq_span + 3 * max(1, s.info["frame_hz"] // 100),
           f"HEALTH says {produced} SAMPLEs produced, seq says {seq_span}")
    expect(h2["n"] == s.info["n"], f"HEALTH n {h2['n']}")
    return f"{produced} produced per HEALTH, {seq_span} per seq, frames_dropped {h2['frames_dropped']}"


@check("S6.3.1", "RESET_COUNTERS zeroes the HEALTH counters, not seq")
def _reset(s: Session) -> str:
    seq_before = _stream(s)[-1].fields["seq"]
    ans = s.link.command(MsgType.RESET_COUNTERS)
    expect(ans.type is MsgType.ACK, f"RESET_COUNTERS answered {ans.type.name} {ans.fields}")
    s.link.command(MsgType.GET_HEALTH)
    h = s.link.expect(MsgType.HEALTH).fields
    expect(h["bad_commands"] == 0, f"bad_commands {h['bad_commands']} after reset")
    expect(h["ticks"] <= s.info["tick_hz"], f"ticks {h['ticks']} within a second of the reset")
    later = s.samples(0.2)
    expect(later and (later[0].fields["seq"] - seq_before) % SEQ_MOD < SEQ_MOD // 2,
           "seq restarted after RESET_COUNTERS")
    return f"ticks {h['ticks']}, bad_commands 0, seq went on"


@check("S3.2", "every frame from the device carries a valid CRC (clean line)")
def _crc_whole_run(s: Session) -> str:
    c = s.link.decoder.counters
    bad = c.errors["CRC_MISMATCH"]
    expect(bad == 0, f"{bad} frames with a bad CRC among {c.frames_ok + bad} on a clean line")
    return f"{c.frames_ok} frames received during the checks, none with a bad CRC"


# ---- running ---------------------------------------------------------------------------------

def run_checks(link: DeviceLink, only: list[str] | None = None, seconds: float = 1.0) -> list[Result]:
    try:
        info = link.handshake()
    except DeviceError as exc:
        return [Result("S6.2", "INFO on request", Verdict.FAIL, str(exc))]
    session = Session(link, dict(info), seconds)
    results = []
    for c in CHECKS:
        if only and not any(c.clause == o or c.clause.startswith(o + ".") for o in only):
            continue
        try:
            evidence = c.fn(session)
            results.append(Result(c.clause, c.title, Verdict.PASS, evidence))
        except NotApplicable as exc:
            results.append(Result(c.clause, c.title, Verdict.NA, str(exc)))
        except (_Fail, DeviceError) as exc:
            results.append(Result(c.clause, c.title, Verdict.FAIL, str(exc)))
        except LinkLost as exc:
            results.append(Result(c.clause, c.title, Verdict.FAIL, f"link lost: {exc}"))
            break
        if c.clause == "S8.4":
            session.stream_cache = None  # recorded before the frame rate changed
    return results
