"""The conformance checks of the gyro (protocol/spec.md S6.1.9, 1.4), registered into
``conformance.CHECKS`` after the others (``conformance`` imports this module at its end). A
device without a gyro passes the block check (no SAMPLE carries one) and the INFO check (its
gyro fields are 0); the others are not applicable to it."""

from __future__ import annotations

from ..protocol import (GST_FAULT, GST_MISSING, GST_OK, GST_REINIT, GST_STUCK, GyroChip)
from .conformance import (COVERED_ELSEWHERE, NOT_CHECKABLE, SEQ_MOD, WRAP32, MsgType, NotApplicable,
                          Session, _answer_info, _one_tick, _same_boot_runs, _steps_forward,
                          _stream, check, expect)

READING_MAX = 32768            # S6.1.9.3: a reading is an i16
CHIP_STARTUP_US = 30_000       # the fastest start-up of a known chip (MPU-6050, datasheet 6.1)
# S6.1.9.5 and S6.1.9.8: each chip's addresses, WHO_AM_I, and sensitivity per range (LSB per 1000 dps)
CHIPS = {
    GyroChip.MPU6050: ((0x68, 0x69), 0x68, {250: 131000, 500: 65500, 1000: 32800, 2000: 16400}),
    GyroChip.LSM6DSO: ((0x6A, 0x6B), 0x6C, {125: 228571, 250: 114286, 500: 57143,
                                             1000: 28571, 2000: 14286}),
    GyroChip.LSM6DS3: ((0x6A, 0x6B), 0x69, {125: 228571, 250: 114286, 500: 57143,
                                             1000: 28571, 2000: 14286}),
}
GYRO_INFO = ("gyro_chip", "gyro_addr", "gyro_who_am_i", "gyro_range_dps", "gyro_lsb_per_dps_x1000",
             "gyro_read_hz", "gyro_odr_hz", "gyro_lpf_hz")

NOT_CHECKABLE.update({
    "S6.1.9.6.fault_bounds": "when the gyro was unplugged and plugged back is not on the link "
                             "(the host sees FAULT, REINIT, OK); proven on the virtual rig with "
                             "the emulated MPU-6050 unplugged mid-run (tests/test_vrig_gyro.py)",
    "S6.1.9.7.default_rate": "the reference firmware's defaults, not a device obligation",
})


COVERED_ELSEWHERE.update({
    "S6.1.9.5": "the reference firmware's probe and configuration in numbers; what a device "
                "says of its chip in INFO: S6.1.9.8.info",
})


def _blocks(s: Session, every: bool = False):
    """The SAMPLEs with a gyro block: of the stream window, or (``every``) of the whole log,
    for the rules every SAMPLE keeps (review 97's M5: a block left off the SAMPLEs around
    the suite's commands)."""
    _stream(s)
    smp = [e for e in (s.obs.ok(MsgType.SAMPLE) if every else _stream(s).samples)
           if "gyro" in e.fields]
    if not smp:
        raise NotApplicable("no SAMPLE with a gyro block (INFO gyro "
                            f"{s.info.get('gyro', 0)})")
    return smp


def _d(a, b, key) -> int:
    d = (b.fields["gyro"][key] - a.fields["gyro"][key]) % WRAP32
    return d - WRAP32 if d >= WRAP32 // 2 else d


@check("S6.1.9.1", "block", "SAMPLEs carry the gyro block exactly when INFO says gyro 1")
def _block(s: Session) -> str:
    _stream(s)
    smp = s.obs.ok(MsgType.SAMPLE)      # review 97's M5: every SAMPLE of the log
    want = s.info.get("gyro", 0) == 1
    if not want and s.minor > 4:
        # S6.1.9.1: a later minor that appends SAMPLE fields sends the block on every device,
        # a gyro-less one with status exactly 0x02 (FAULT) and sums 0 (device 11's 1.5 build)
        bad = [e.fields["seq"] for e in smp if "gyro" not in e.fields
               or e.fields["gyro"]["status"] != GST_FAULT
               or any(e.fields["gyro"][k] for k in ("x_sum", "y_sum", "z_sum"))]
        expect(not bad, f"a 1.{s.minor} device with INFO gyro 0: {len(bad)} of {len(smp)} "
                        f"SAMPLEs lack the block of status 0x02 and sums 0, e.g. seq {bad[:3]}")
        return (f"a 1.{s.minor} device with INFO gyro 0: {len(smp)} SAMPLEs, each with the "
                f"block of a gyro-less device (status 0x02, sums 0)")
    bad = [e.fields["seq"] for e in smp if ("gyro" in e.fields) != want]
    expect(not bad, f"INFO gyro {int(want)}, but {len(bad)} of {len(smp)} SAMPLEs "
                    f"{'lack' if want else 'carry'} the block, e.g. seq {bad[:3]}")
    return (f"INFO gyro {int(want)}: {len(smp)} SAMPLEs, "
            f"{'each with' if want else 'none with'} the 13-byte block")


@check("S6.1.9.2", "held", "the sums hold while no reading is summed")
def _held(s: Session) -> str:
    held = 0
    # review 115's H2: a chip found at tick p sums no reading before p + 30 ms, and p lies
    # after the first tick of the last MISSING SAMPLE's interval
    frame_t = max(1, s.info["tick_hz"] // s.info["frame_hz"])
    for run in _same_boot_runs(s, _blocks(s)):
        found = False       # a summed reading earlier in the boot (S6.1.9 REINIT)
        # the SAMPLE before the last MISSING SAMPLE before b (review 118's H1: not b itself,
        # whose interval may sum readings before its MISSING ticks; M2: the MISSING one's
        # interval starts a tick after it, overrun ticks or not), None when not logged
        since = None
        for k in range(1, len(run)):
            z, a, b = (run[k - 2] if k >= 2 else None), run[k - 1], run[k]
            if a.fields["gyro"]["status"] & GST_MISSING:
                since = z if z is not None and (a.fields["seq"] - z.fields["seq"]) % SEQ_MOD == 1 \
                    else None
            if (b.fields["seq"] - a.fields["seq"]) % SEQ_MOD != 1:
                continue
            ga, gb = a.fields["gyro"]["status"], b.fields["gyro"]["status"]
            starting = (since is not None and (
                (b.fields["t_us"] - since.fields["t_us"]) % WRAP32
                < CHIP_STARTUP_US + s.tick_us)) or (
                frame_t == 1 and bool(gb & GST_MISSING))     # its one tick had no chip
            found |= bool(ga & (GST_OK | GST_REINIT))
            # review 104's H2: a chip found in a's interval may sum in b's; found before a's
            # interval and lost again (a's MISSING) it needs a new find there: so the span
            # from the SAMPLE before a to b must be short of the 30 ms start-up
            before = z if z is not None and (a.fields["seq"] - z.fields["seq"]) % SEQ_MOD == 1 \
                else None
            span_us = ((b.fields["t_us"] - before.fields["t_us"]) % WRAP32 if before is not None
                       else WRAP32)
            # no chip answered at the end of a's interval, none is summing in b's: a chip
            # found in it could not have started up (CHIP_STARTUP_US) before it ended
            missing = (ga & GST_MISSING and gb & GST_MISSING and not gb & (GST_OK | GST_REINIT)
                       and span_us < CHIP_STARTUP_US)
            # review 97's H1: b FAULT without REINIT summed nothing when its interval is one
            # tick (FAULT: a tick summed none), or when a ended FAULT without REINIT after
            # the chip had summed in this boot (any summed reading after that fault would
            # be a REINIT, S6.1.9's "exactly")
            fault = gb & GST_FAULT and not gb & (GST_OK | GST_REINIT) and (
                _one_tick(s, a, b) or (found and ga & GST_FAULT
                                       and not ga & (GST_OK | GST_REINIT)))
            if not (missing or fault or starting):
                continue
            moved = [k for k in ("x_sum", "y_sum", "z_sum") if _d(a, b, k)]
            expect(not moved, f"{', '.join(moved)} moved by "
                              f"{[_d(a, b, k) for k in moved]} at seq {b.fields['seq']} with "
                              f"no reading summed (status {gb:#04x} after {ga:#04x}"
                              + ("; within 30 ms of a MISSING SAMPLE's interval: a chip found "
                                 "since sums nothing for 30 ms, S6.1.9.4"
                                 if starting and not (missing or fault) else "") + ")")
            held += 1
    if not held:
        raise NotApplicable("no interval that summed no reading (MISSING, or FAULT without "
                            "REINIT after FAULT) during the check")
    return f"{held} intervals that summed no reading, the sums held"


@check("S6.1.9.3", "wrap", "per interval, each sum moves by at most one i16 reading per tick")
def _wrap(s: Session) -> str:
    n, worst = 0, 0.0
    # review 105's H1: across lost SAMPLEs too, and whatever the status says: at most one
    # i16 reading a tick of the t_us step
    for a, b, ticks in _steps_forward(s, _blocks(s)):
        for k in ("x_sum", "y_sum", "z_sum"):
            d = _d(a, b, k)
            expect(abs(d) <= READING_MAX * ticks,
                   f"{k} moved by {d} in {ticks} ticks at seq {b.fields['seq']}: more than "
                   f"{READING_MAX} a reading (a sum narrower than 32 bits wrapped?)")
            if b.fields["gyro"]["status"] & GST_OK:
                worst = max(worst, abs(d) / max(ticks, 1))
        n += bool(b.fields["gyro"]["status"] & GST_OK)
    if not n:
        raise NotApplicable("no interval with the gyro OK during the check")
    return f"{n} OK intervals, at most {worst:.0f} LSB a reading (limit {READING_MAX})"


@check("S6.1.9.4", "ok_fault", "gyro status: exactly one of OK and FAULT, reserved bits 0")
def _ok_fault(s: Session) -> str:
    seen = set()
    prev = None
    for e in _blocks(s, every=True):
        st = e.fields["gyro"]["status"]
        seq = e.fields["seq"]
        # review 97's M3: REINIT with FAULT needs a tick that summed none and a later one
        # that summed (S6.1.9.4): two ticks, so never in an interval of one (review 100's
        # M2: by the SAMPLEs' own step)
        one = prev is not None and _one_tick(s, prev, e)
        prev = e
        expect(not (one and st & GST_FAULT and st & GST_REINIT),
               f"status {st:#04x} at seq {seq}: FAULT with REINIT in an interval of one tick")
        expect(bool(st & GST_OK) != bool(st & GST_FAULT), f"status {st:#04x} at seq {seq}: "
                                                          "OK and FAULT both set or both clear")
        # review 136's L2: reserved at minor 4; a newer minor may define them
        expect(not st & 0xC0 or s.minor > 4, f"status {st:#04x} at seq {seq}: reserved bits "
                                            "6-7 set")
        expect(not st & (GST_MISSING | GST_STUCK) or st & GST_FAULT,
               f"status {st:#04x} at seq {seq}: MISSING/STUCK without FAULT")
        seen.add(st)
    return "gyro statuses seen: " + ", ".join(f"{x:#04x}" for x in sorted(seen))


@check("S6.1.9.6", "reinit", "a chip back after a fault is flagged REINIT (after the boot's first)")
def _reinit(s: Session) -> str:
    returns = 0
    for run in _same_boot_runs(s, _blocks(s)):
        found = False   # S6.1.9 status: the first chip found after boot is not a REINIT
        down = None     # the SAMPLE that began the fault not yet ended by a REINIT
        for a, b in zip(run, run[1:]):
            ga, gb = a.fields["gyro"]["status"], b.fields["gyro"]["status"]
            found |= bool(ga & GST_OK)
            if (b.fields["seq"] - a.fields["seq"]) % SEQ_MOD != 1:
                down = None     # lost SAMPLEs may have held the REINIT
                continue
            # a block with OK and FAULT both is S6.1.9.4's to judge, not a fault begun here
            if found and ga & GST_FAULT and not ga & (GST_OK | GST_REINIT) and down is None:
                down = a
            if gb & GST_REINIT:
                down = None
                returns += 1
            elif gb & GST_OK and down is not None:
                # S6.1.9.6: a fault starts the probe again, so the chip sums again only once
                # configured again, its first OK SAMPLE flagged REINIT (S6.1.9.4: REINIT with
                # OK, or with FAULT when an earlier tick of the interval summed nothing)
                expect(False, f"gyro FAULT from seq {down.fields['seq']} (status "
                              f"{down.fields['gyro']['status']:#04x}), OK again at seq "
                              f"{b.fields['seq']} (status {gb:#04x}) with no REINIT between")
    if not returns:
        raise NotApplicable("no gyro fault after a chip was found, and no return from one")
    return f"{returns} returns of the chip after a fault, each flagged REINIT"


def _summing_without_chip(s: Session) -> None:
    """S6.1.9.8: the chip's fields are its own from the probe that found it until a fault, 0
    only while no known chip is found; an INFO saying ``gyro_chip`` 0 with the gyro OK
    (summing a chip's readings, S6.1.9 status) in the SAMPLE before it and in every SAMPLE
    after it up to S8.1's answer bound contradicts it (device 10's gyro_info_chip0). The
    fields are those of the instant the INFO is built, which may come after the tick of a
    SAMPLE still queued behind it (review 62's M2), but not after the answer bound: a fault
    that made them 0 shows FAULT in one of those SAMPLEs. Asks GET_INFO once more, with the
    stream running, to see both sides."""
    _, i, ev, j = _answer_info(s)
    before = [e for e in s.obs.ok(MsgType.SAMPLE, 0, j) if "gyro" in e.fields]
    if ev.fields["gyro_chip"] or not before:
        return
    sent = s.obs.ok(MsgType.SAMPLE, 0, i)     # the device time at the command
    if not sent:
        return
    # S8.1: the answer is queued within its bound of the SAMPLE before the command (the
    # observer's: 500 ms, a frame period and the link's allowance)
    until = (sent[-1].fields["t_us"] + s.obs.answer_bound_us(i)) % WRAP32
    after = []
    k = j + 1
    while True:
        e, k = s.obs.find(k, lambda e: e.type is MsgType.SAMPLE, "a SAMPLE after the INFO")
        if "gyro" not in e.fields:
            return
        after.append(e)
        k += 1
        if (e.fields["t_us"] - until) % WRAP32 < WRAP32 // 2:
            break    # past the bound (mod 2^32)
    seen = [before[-1]] + after
    if any((b.fields["seq"] - a.fields["seq"]) % SEQ_MOD != 1 for a, b in zip(seen, seen[1:])):
        return      # review 118's M1: a lost SAMPLE may have held the fault
    st = [e.fields["gyro"]["status"] for e in seen]
    expect(not all(x & GST_OK for x in st),
           f"INFO says gyro_chip 0 (none found; WHO_AM_I {ev.fields['gyro_who_am_i']:#04x}) while "
           f"the gyro summed a chip's readings: status OK at seq {before[-1].fields['seq']} "
           f"before it and in all {len(after)} SAMPLEs after it up to seq "
           f"{after[-1].fields['seq']}, past S8.1's answer bound (a fault before the INFO was "
           "built would show FAULT in one of them)")


def _gyro_field_errors(f: dict, minor: int = 4) -> list[str]:
    """S6.1.9.8: what is wrong with one INFO's gyro fields (none: []); an INFO of a newer
    ``minor`` may name a chip 4 .. 254 (review 118's M5: reserved for later minors), not
    judged then."""
    if f.get("gyro", 0) == 0:
        bad = [k for k in GYRO_INFO if f.get(k, 0)]
        return [f"INFO gyro 0 but {', '.join(f'{k} {f[k]}' for k in bad)}"] if bad else []
    if f["gyro"] != 1:
        return [f"INFO gyro {f['gyro']}: want 0 or 1"]
    out = []
    if f["gyro_read_hz"] != f["tick_hz"]:
        out.append(f"gyro_read_hz {f['gyro_read_hz']}, tick_hz {f['tick_hz']}: one reading per tick")
    chip = f["gyro_chip"]
    if chip == 0:
        bad = [k for k in ("gyro_addr", "gyro_range_dps", "gyro_lsb_per_dps_x1000",
                           "gyro_odr_hz", "gyro_lpf_hz") if f[k]]   # S6.1.9.8: 0 while none
        if bad:
            out.append(f"no chip found, but {', '.join(f'{k} {f[k]}' for k in bad)}")
        return out
    if chip not in CHIPS and chip != GyroChip.OTHER:
        if minor > 4:
            return out      # a later minor's chip: what the newer minor adds is ignored
        return out + [f"gyro_chip {chip}: not a chip of S6.1.9.8"]
    if chip == GyroChip.OTHER:   # S6.1.9.8 (1.4): its own chip, the fields as configured
        bad = [k for k in ("gyro_addr", "gyro_range_dps", "gyro_lsb_per_dps_x1000",
                           "gyro_odr_hz", "gyro_lpf_hz") if not f[k]]
        if bad or f["gyro_addr"] >= 128:
            out.append(f"gyro_chip 255 (another chip) with "
                       f"{', '.join(f'{k} {f[k]}' for k in bad) or 'gyro_addr ' + str(f['gyro_addr'])}")
        return out
    addrs, who, lsb = CHIPS[GyroChip(chip)]
    name = GyroChip(chip).name
    if f["gyro_addr"] not in addrs:
        out.append(f"{name} at address {f['gyro_addr']:#04x}: want one of {[hex(a) for a in addrs]}")
    if f["gyro_who_am_i"] != who:
        out.append(f"{name} with WHO_AM_I {f['gyro_who_am_i']:#04x}, want {who:#04x}")
    if lsb.get(f["gyro_range_dps"]) != f["gyro_lsb_per_dps_x1000"]:
        out.append(f"{name} at +-{f['gyro_range_dps']} dps with {f['gyro_lsb_per_dps_x1000']} LSB "
                   f"per 1000 dps: want {lsb.get(f['gyro_range_dps'], 'a range of ' + str(sorted(lsb)))}")
    # S6.1.9.8 states the bandwidth the chip is configured with and sets no rule against its
    # output rate (device 11's 100 Hz MPU-6050 build: 98 Hz at 100 Hz, S6.1.9.5's own values)
    if f["gyro_lpf_hz"] <= 0:
        out.append(f"{name} with low-pass 0 Hz: a found chip states its bandwidth")
    if f["gyro_odr_hz"] <= 0:      # review 133's M2: 0 is "none", a found chip has one
        out.append(f"{name} with output data rate 0 Hz: a found chip states its ODR")
    return out


CHIP_FIELDS = ("gyro_chip", "gyro_addr", "gyro_range_dps", "gyro_lsb_per_dps_x1000",
               "gyro_odr_hz", "gyro_lpf_hz")


def _chip_while_missing(s: Session) -> None:
    """S6.1.9.8 (1.4, review 115's M4): the chip fields are 0 while no known chip is found.
    An INFO answering GET_INFO is built between the production of the SAMPLE before its ACK
    and of the second SAMPLE after it (S6.1.9.8's instant, at most one SAMPLE queued behind
    it); at one tick a frame (the INFO's own rates) with every SAMPLE of that stretch `seq`
    one apart and MISSING, no chip was found at any of its ticks, so a chip field not 0
    breaks it."""
    log = s.obs.log
    for k, x in enumerate(log):
        e = x.event
        if not (e.ok and e.type is MsgType.INFO and e.fields.get("info_kind") == 1
                and e.fields.get("gyro") and e.fields.get("tick_hz")
                and e.fields.get("frame_hz") == e.fields["tick_hz"]):
            continue
        before = next((j for j in range(k - 1, max(-1, k - 20), -1) if log[j].event.ok
                       and log[j].event.type is MsgType.SAMPLE and not log[j].event.other_n), None)
        after = [j for j in range(k + 1, min(len(log), k + 40)) if log[j].event.ok
                 and log[j].event.type is MsgType.SAMPLE and not log[j].event.other_n][:2]
        if before is None or len(after) < 2:
            continue
        smp = [y.event for y in log[before:after[1] + 1] if y.event.ok
               and y.event.type is MsgType.SAMPLE and not y.event.other_n]
        if not all("gyro" in y.fields and y.fields["gyro"]["status"] & GST_MISSING for y in smp):
            continue
        if any((b.fields["seq"] - a.fields["seq"]) % SEQ_MOD != 1 for a, b in zip(smp, smp[1:])):
            continue
        wrong = [name for name in CHIP_FIELDS if e.fields[name]]
        expect(not wrong, f"the INFO at log index {k} names a chip ({', '.join(wrong)} not 0: "
                          f"gyro_chip {e.fields['gyro_chip']}) while every SAMPLE from seq "
                          f"{smp[0].fields['seq']} to {smp[-1].fields['seq']}, one tick each, "
                          "is MISSING: no chip was found (S6.1.9.8: 0 while no known chip is "
                          "found)")


@check("S6.1.9.8", "info", "INFO's gyro fields name a known chip, its range and read rate")
def _info(s: Session) -> str:
    f = s.info
    bad = _gyro_field_errors(f, s.minor)
    expect(not bad, "; ".join(bad))
    # review 97's M2: every INFO of the log (a BOOT INFO too), not only the one judged
    if s.obs is not None:
        others = [(k, x.event) for k, x in enumerate(s.obs.log) if x.event.ok
                  and x.event.type is MsgType.INFO and "gyro_chip" in x.event.fields]
        wrong = [(k, _gyro_field_errors(e.fields, (e.version or 0x14) & 0x0F)) for k, e in others]
        wrong = [(k, w) for k, w in wrong if w]
        expect(not wrong, f"{len(wrong)} INFOs with wrong gyro fields, e.g. at log index "
                          f"{wrong[0][0] if wrong else 0}: {'; '.join(wrong[0][1]) if wrong else ''}")
    if s.obs is not None:
        _chip_while_missing(s)
    if f.get("gyro", 0) == 0:
        return "no gyro: every gyro field 0"
    if f["gyro_chip"] == 0:
        if s.obs is not None:
            _summing_without_chip(s)
        return f"gyro build, no chip found (last WHO_AM_I {f['gyro_who_am_i']:#04x})"
    if f["gyro_chip"] == GyroChip.OTHER:
        return (f"another chip (WHO_AM_I {f['gyro_who_am_i']:#04x}) at {f['gyro_addr']:#04x}, "
                f"+-{f['gyro_range_dps']} dps, {f['gyro_lsb_per_dps_x1000'] / 1000:g} LSB/dps")
    name = GyroChip(f["gyro_chip"]).name
    return (f"{name} at {f['gyro_addr']:#04x}, +-{f['gyro_range_dps']} dps, "
            f"{f['gyro_lsb_per_dps_x1000'] / 1000:g} LSB/dps, {f['gyro_read_hz']} readings/s, "
            f"ODR {f['gyro_odr_hz']} Hz, low-pass {f['gyro_lpf_hz']} Hz")
