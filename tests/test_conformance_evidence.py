"""S10.1 (1.4, review 107's H1): line damage excuses only what it could have caused.

A broken device on a link that can damage bytes (a tty) drops SAMPLEs without counting them
and plants one bad-CRC frame in the gap, or anywhere in the stream window: the suite used to
call every such failure INCONCLUSIVE ("line damage?"). Now a gap is excused by the damaged
frames inside it only, as many SAMPLEs as their bytes could hold, and damage elsewhere in the
window excuses nothing. Judged on synthetic streams (the check functions and the verdict rule).
"""

import pytest

from mousepose.device.conformance import (Verdict, _Certain, _Fail, _frames_dropped, _health,
                                          _seq, _verdict_on_fail)
from mousepose.protocol import ST_OK, MsgType
from mousepose.protocol.stream import Event, Status
from test_conformance_device9 import _health as health, _sample, _session

SIZE = 15          # a 1-sensor SAMPLE's encoded bytes here, delimiter included (synthetic)


def _smp(seq, t_us):
    e = _sample(seq, t_us, (ST_OK, 0))
    e.length = SIZE - 1
    return e


def _damaged(length):
    return Event(Status.CRC_MISMATCH, 0, length, b"\x01" * min(length, 8))


def _gap_stream(damage=None, dropped=0, at=5, lost=10, n=30):
    """SAMPLEs seq 0 .. n - 1 at 250 frames/s, ``lost`` of them after seq ``at`` missing,
    ``damage`` (a damaged frame) where they would have been, HEALTHs at both ends."""
    out = [health(0, 0)]
    for k in range(n):
        if at < k <= at + lost:
            if k == at + 1 and damage is not None:
                out.append(damage)
            continue
        out.append(_smp(k, 4000 * (k + 1)))
    sent = n - lost
    return out + [health(4000 * (n + 1), 4 * (n + 1), dropped=dropped, sent=sent)]


def test_one_small_damaged_frame_does_not_excuse_a_gap_of_ten_samples():
    s = _session(_gap_stream(_damaged(SIZE - 2)))
    with pytest.raises(_Certain, match=r"saw 5 -> 16, 10 SAMPLE\(s\) missing .* could hold 1"):
        _seq(s)


def test_damaged_bytes_that_could_hold_the_gap_excuse_it():
    # ten SAMPLEs run together by damaged delimiters: 10 * SIZE - 1 encoded bytes
    assert "no gap" in _seq(_session(_gap_stream(_damaged(10 * SIZE - 1))))
    # damage the size of nine, the tenth counted dropped by the HEALTH after
    assert "1 dropped" in _seq(_session(_gap_stream(_damaged(9 * SIZE - 1), dropped=1)))
    with pytest.raises(_Certain):
        _seq(_session(_gap_stream(_damaged(8 * SIZE - 1), dropped=1)))


def test_a_step_back_is_never_damage():
    # a duplicate seq with a big damaged frame before it: a step of 0, 65535 "missing"
    events = _gap_stream(_damaged(10 * SIZE - 1))
    events[12:12] = [_damaged(100 * SIZE), _smp(19, 4000 * 20)]
    with pytest.raises(_Certain, match="saw 19 -> 19"):
        _seq(_session(events))


def test_damage_outside_the_failures_span_excuses_nothing():
    events = [_damaged(SIZE - 1)] + _gap_stream()
    s = _session(events)
    # a failure with no span: any damage in the check's window makes it inconclusive
    assert _verdict_on_fail(s, 0, "e")[0] is Verdict.INCONCLUSIVE
    # a failure judged from log indices 10 .. 20: the damage at 0 is not in it
    assert _verdict_on_fail(s, 0, "e", span=(10, 20))[0] is Verdict.FAIL
    assert _verdict_on_fail(s, 0, "e", span=(0, 20))[0] is Verdict.INCONCLUSIVE


def test_frames_dropped_grown_past_the_missing_seqs_fails_whatever_the_damage():
    # S6.3.frames_dropped: HEALTHs count 5 dropped, 1 seq missing, a big damaged frame beside
    events = [health(0, 0)] + [_smp(k, 4000 * (k + 1)) for k in range(10)]
    events += [health(44_000, 44, sent=10), _damaged(10 * SIZE)]
    events += [_smp(k, 4000 * (k + 1)) for k in range(10, 20) if k != 12]
    events += [health(84_000, 84, sent=19, dropped=5)]
    events += [_smp(k, 4000 * (k + 1)) for k in range(20, 23)]
    with pytest.raises(_Certain, match="frames_dropped grew by 5"):
        _frames_dropped(_session(events))


def test_health_counts_against_seq_are_excused_by_damage_only_as_far_as_its_bytes_go():
    # S6.3.2.produced: the HEALTH counts 4 SAMPLEs more than seq shows; the damaged frame
    # before it could be the last SAMPLE before the HEALTH, not four of them
    def stream(d):
        events = [_smp(k, 4000 * (k + 1)) for k in range(10)] + [health(44_000, 44, sent=10)]
        events += [_smp(k, 4000 * (k + 1)) for k in range(10, 20)] + [d]
        return events + [health(84_000, 84, sent=24)] + [_smp(20, 84_000), _smp(21, 88_000)]

    with pytest.raises(_Certain, match="HEALTH says 14 SAMPLEs produced"):
        _health(_session(stream(_damaged(SIZE - 1))))
    with pytest.raises(Exception, match="could hold 4"):
        _health(_session(stream(_damaged(4 * SIZE - 1))))
    assert issubclass(_Certain, _Fail)


def test_two_returns_in_one_interval_of_twenty_ticks_are_legal():
    # S6.3.reinits_boot (1.4, review 110's H1): at 50 frames/s of a 1 kHz tick a sensor on a
    # loose connector may fault and return twice in one interval, one REINIT flag and
    # reinits + 2; an interval of k ticks holds at most ceil(k / 2) returns
    from mousepose.device.conformance import _reinits_boot
    from mousepose.protocol import ST_FAULT, ST_REINIT

    def hlt(t_us, reinits):
        h = health(t_us, t_us // 1000)
        h.fields["sensors"] = [{"read_errors": 0, "reinits": reinits}]
        return h

    def stream(grew, step_ticks=20):
        smp = [_smp(k, step_ticks * 1000 * (k + 1)) for k in range(12)]
        smp[5] = _sample(5, step_ticks * 6000, (ST_FAULT | ST_REINIT, 0))
        tail = [_smp(k, step_ticks * 1000 * (k + 1)) for k in (12, 13)]
        return [hlt(0, 0)] + smp + [hlt(step_ticks * 12_000, grew)] + tail

    assert "reinits" in _reinits_boot(_session(stream(2), frame_hz=50))
    with pytest.raises(_Fail, match="for 10 returns at most"):
        _reinits_boot(_session(stream(11), frame_hz=50))
    with pytest.raises(_Fail, match="for 1 returns at most"):       # one tick: one return
        _reinits_boot(_session(stream(2, step_ticks=1), frame_hz=1000))


def test_damage_in_a_burst_of_answers_is_weighed_by_the_bytes_around_it():
    # S3.2.crc (1.4, review 106's M3): on a tty, noise during the garbage's 20 NAKs damages
    # NAKs as the line then carried them; by the whole run's bytes (NAKs ~1 %) three damaged
    # NAKs looked like the device's, by the bytes around each they are the line's
    from cobs import cobs
    from mousepose.device.conformance import _crc_whole_run, _Inconclusive
    from mousepose.protocol import MsgType, decode_bytes, encode_frame

    def nak(tag, bad=False):
        frame = encode_frame(MsgType.NAK, {"tag": tag, "cmd": 0, "reason": 1})
        if not bad:
            return frame
        body = bytearray(cobs.decode(frame[:-1]))
        body[-1] ^= 0x40
        return cobs.encode(bytes(body)) + b"\x00"

    def sample(k):
        return encode_frame(MsgType.SAMPLE, {"seq": k, "t_us": 1000 * (k + 5), "n": 1,
                                             "sensors": [{"status": ST_OK, "x_counts": 0,
                                                          "y_counts": 0, "quality": 40}]})
    wire = b"".join(sample(k) for k in range(1000))
    wire += b"".join(nak(0, bad=k in (3, 9, 15)) + (sample(1000 + k) if k % 2 else b"")
                     for k in range(20))
    wire += b"".join(sample(k) for k in range(1020, 2000))
    events, _ = decode_bytes(wire)
    with pytest.raises(_Inconclusive, match="line damage"):
        _crc_whole_run(_session(events, frame_hz=1000))


def test_skipped_with_a_sensor_back_in_the_interval_is_legal():
    # S6.1.8.resync_rate (1.4, review 114's H1): a resync, its held tick and the sensor's
    # return inside one interval of 10 ticks: SKIPPED, sensor 1 OK|REINIT; every sensor OK
    # without REINIT is what no resync can show
    from mousepose.device.conformance import _skipped_all_ok
    from mousepose.protocol import ST_REINIT, ST_SKIPPED

    def stream(st1):
        smp = [_sample(k, 10_000 * (k + 1), (ST_OK, 0), (ST_OK, 0)) for k in range(6)]
        smp[3] = _sample(3, 40_000, (ST_OK | ST_SKIPPED, 0), (st1 | ST_SKIPPED, 0))
        return smp

    assert "none SKIPPED" in _skipped_all_ok(_session(stream(ST_OK | ST_REINIT), n=2,
                                                      frame_hz=100, sensors=[{}, {}]))
    with pytest.raises(_Fail, match="every sensor OK"):
        _skipped_all_ok(_session(stream(ST_OK), n=2, frame_hz=100, sensors=[{}, {}]))


def test_a_gap_behind_damage_is_no_interval_for_the_counts_bound():
    # S6.1.6.bounded (1.4, review 114's M4): a reboot S6.2.4 missed behind line damage
    # (t_us and seq still forward) restarts the counts: the pair across the damage is not
    # judged; without the damage the jump is no sum of deltas
    from mousepose.device.conformance import _bounded

    def stream(damage):
        a = _sample(5, 332_000, (ST_OK, 700))
        b = _sample(11, 338_000, (ST_OK, -1400))
        return [_sample(4, 331_000, (ST_OK, 600)), a] + ([_damaged(200)] if damage else []) + [
            b, _sample(12, 339_000, (ST_OK, -1400))]

    assert "intervals" in _bounded(_session(stream(True)))
    with pytest.raises(_Fail, match="moved -2100"):
        _bounded(_session(stream(False)))


def test_overrun_ticks_claimed_beyond_what_the_steps_show_fail():
    # S7.4.spacing (1.4, review 115's H1): tick_overruns that grew by 600 between two HEALTHs
    # whose SAMPLE steps are all exact: clock ticks moved into tick_overruns (t_us = (ticks
    # + tick_overruns) x tick still holds), which would widen every bound allowing overruns
    from mousepose.device.conformance import _t_us

    def hlt(t_us, overruns):
        h = health(t_us, t_us // 1000 - overruns)
        h.fields["tick_overruns"] = overruns
        return h

    def stream(overruns):
        smp = [_smp(k, 4000 * (k + 1)) for k in range(300)]
        return smp[:10] + [hlt(40_000, 0)] + smp[10:260] + [hlt(1_040_000, overruns)] + smp[260:]

    assert "exact" in _t_us(_session(stream(0)))
    with pytest.raises(_Fail, match="tick_overruns grew by 600 .* long by 0 ticks only"):
        _t_us(_session(stream(600)))


def test_a_gap_behind_damage_with_the_clock_going_on_is_judged():
    # S6.1.6.bounded (1.4, review 119's H1): the HEALTHs around the gap show ticks going on
    # with t_us, so no reset came: counts zeroed there are the device's, judged
    from mousepose.device.conformance import _bounded

    a = _sample(5, 332_000, (ST_OK, 700))
    b = _sample(11, 338_000, (ST_OK, -1400))
    events = [health(330_000, 330), _sample(4, 331_000, (ST_OK, 600)), a, _damaged(200), b,
              _sample(12, 339_000, (ST_OK, -1400)), health(340_000, 340)]
    with pytest.raises(_Fail, match="moved -2100"):
        _bounded(_session(events))


def test_a_return_hidden_in_a_counted_drop_is_still_owed_to_reinits():
    # S6.3.reinits_boot (1.4, review 119's M2): FAULT, a SAMPLE lost (dropped, counted), then
    # OK without REINIT: the lost one held the return, which reinits must count
    from mousepose.device.conformance import _reinits_boot
    from mousepose.protocol import ST_FAULT

    def hlt(t_us, reinits, dropped=0):
        h = health(t_us, t_us // 1000, dropped=dropped)
        h.fields["sensors"] = [{"read_errors": 0, "reinits": reinits}]
        return h

    def stream(grew):
        smp = [_sample(k, 1000 * (k + 1), (ST_FAULT if 5 <= k < 10 else ST_OK, 0))
               for k in range(30) if k != 10]
        tail = [_sample(k, 1000 * (k + 1), (ST_OK, 0)) for k in (30, 31)]
        return [hlt(0, 0)] + smp + [hlt(30_000, grew, dropped=1)] + tail

    assert "reinits" in _reinits_boot(_session(stream(1)))
    with pytest.raises(_Fail, match="but 1 SAMPLEs between"):
        _reinits_boot(_session(stream(0)))


def test_which_links_are_taken_as_unable_to_damage_bytes():
    # S10.1 (1.4, review 123's H3): rfc2217:// is a serial line behind a network port, so it
    # may damage bytes; a socket bridged to a UART is declared with --noisy-link
    from mousepose.commands.conformance import byte_exact

    assert byte_exact("socket://127.0.0.1:5000") and byte_exact("loop://")
    assert byte_exact("sim://still?rig=paper3") and not byte_exact("sim://still?flip=0.001")
    assert byte_exact("/dev/pts/3") and not byte_exact("/dev/ttyACM0")
    assert not byte_exact("rfc2217://bridge:2217")


def test_a_slow_clock_is_excused_by_a_backlog_only_on_a_full_line():
    # S7.4.clock (1.4, review 123's H2): a growing transmit backlog delays SAMPLEs as a slow
    # clock would, but only while the line is full: the bytes received over the window's
    # last quarter at 90 % of baud / 10 or more
    from mousepose.device.conformance import _line_busy
    from mousepose.device.observer import Logged

    events = [_smp(k, 1000 * (k + 1)) for k in range(100)]
    s = _session(events, baud=115200)
    s.obs.log = [Logged(e, 0.001 * k, 1000 * (k + 1)) for k, e in enumerate(events)]
    part = s.obs.log[50:]
    assert _line_busy(s, part)             # 15 bytes a ms: 15 000 B/s >= 0.9 * 11 520
    s.info["baud"] = 115200 * 20            # a line 15 times faster than what came
    assert not _line_busy(s, part)
    s.info["baud"] = 150_000                # 15 000 B/s is the whole line
    assert _line_busy(s, part)
    s.info["baud"] = 0                      # no bit rate on the wire: taken as busy
    assert _line_busy(s, part)


def test_a_reboot_excuses_a_new_boots_answer_not_the_old_boots_wrong_one():
    # S10.1's reboot rule (1.4, reviews 123's M4 and 124's H1): a wrong NAK wholly before the
    # old boot's last SAMPLE is the old boot's (FAIL); one after it may be the new boot's
    # answer in its hold (the check is run again)
    from mousepose.device.conformance import _verdict_on_fail

    info = Event(Status.OK, 0, 0, b"", MsgType.INFO, {
        "info_kind": 0, "info_tag": 0, "tick_hz": 1000, "frame_hz": 1000, "n": 1,
        "sensors": [{}]}, version=0x14)
    nak = Event(Status.OK, 0, 0, b"", MsgType.NAK, {"tag": 7, "cmd": 0x80, "reason": 1})
    old = [_smp(k, 1000 * (k + 1)) for k in range(5)]
    new = [_smp(k, 1000 * (k + 5)) for k in range(3)]

    early = _session(old[:2] + [nak] + old[2:] + [info] + new)
    verdict, _, rebooted = _verdict_on_fail(early, 0, "wrong NAK", "S3.3", "S3.3.bad_crc",
                                            span=(2, 3))
    assert verdict is Verdict.FAIL and not rebooted
    late = _session(old + [nak, info] + new)
    verdict, _, rebooted = _verdict_on_fail(late, 0, "wrong NAK", "S3.3", "S3.3.bad_crc",
                                            span=(5, 6))
    assert verdict is Verdict.INCONCLUSIVE and rebooted


def _fault_window(counted: int, reinits: int = 0, lost: tuple[int, ...] = (400, 401)):
    """1 kHz, a SAMPLE a tick, sensor 0 FAULT in every SAMPLE between two HEALTHs 1000 ticks
    apart; the SAMPLEs of seq ``lost`` missing and counted dropped, the later HEALTH counting
    ``counted`` read errors and ``reinits`` returns."""
    from mousepose.protocol import ST_FAULT
    events = [health(1_000_000, 1000)]
    for k in range(1000):
        if k not in lost:
            events.append(_sample(k, 1_001_000 + 1000 * k, (ST_FAULT, 0)))
    h2 = health(2_000_000, 2000, dropped=len(lost), sent=1000 - len(lost))
    h2.fields["sensors"] = [{"read_errors": counted, "reinits": reinits}]
    from mousepose.protocol import ST_OK as OK
    back = OK if reinits else ST_FAULT      # the two SAMPLEs after it: back when it returned
    after = [_sample(k, 1_001_000 + 1000 * k, (back, 0)) for k in (1000, 1001)]
    return _session(events + [h2] + after, frame_hz=1000)


def test_a_sensor_faulted_throughout_counts_every_tick_across_counted_drops():
    # review 125's H2: a counted drop in every HEALTH interval left a FAULT sensor's
    # read_errors unjudged; with reinits not grown it never left FAULT, so every tick counts
    from mousepose.device.conformance import _read_errors
    assert "0: FAULT, +1000 = ticks" in _read_errors(_fault_window(1000))
    with pytest.raises(_Fail, match="in FAULT throughout: read_errors \\+500"):
        _read_errors(_fault_window(500))
    # a return counted: the lost SAMPLEs may have held its OK ticks, the lower bound judges
    assert "FAULT in part" in _read_errors(_fault_window(997, reinits=1))


def test_read_errors_never_grow_by_more_than_the_ticks_run():
    # review 125's M1: at most one read error a tick run (S6.3), whatever the SAMPLEs show
    from mousepose.device.conformance import _read_errors
    with pytest.raises(_Fail, match="at most one a tick run"):
        _read_errors(_fault_window(5000, reinits=1))


def test_periodic_healths_are_spaced_over_the_whole_log_not_only_the_window():
    # review 125's M3: a device that loses a periodic HEALTH (uncounted) while the suite's
    # commands run, outside the stream window, PASSed S7.6.health_period; the whole-log
    # judging after the last check (S10.1) now finds the 2 s step
    from mousepose.device.conformance import CHECKS, Result, Window, _judge_whole_log
    events = []
    for k in range(5000):                     # 5 s at 1 kHz, HEALTHs at 1, 3 (2 lost), 4, 5 s
        events.append(_smp(k, 1000 * (k + 1)))
        if (k + 1) % 1000 == 0 and (k + 1) // 1000 != 2:
            events.append(health(1000 * (k + 1), k + 1, sent=k + 1))
    s = _session(events, frame_hz=1000)
    start = len(events) - 2003                                # the window: the last 2 s
    s.stream = Window(start, len(events), [e for e in events[start:]
                                           if e.type is MsgType.SAMPLE])
    check = next(c for c in CHECKS if c.id == "S7.6.health_period")
    assert "steps [1000000, 1000000]" in check.fn(s)
    results = [Result(check.id, check.clause, check.title, Verdict.PASS, "in the window")]
    _judge_whole_log(s, results)
    assert results[0].verdict is Verdict.FAIL and "[2000000]" in results[0].evidence, results[0]


def test_a_periodic_health_queued_long_after_its_due_tick_fails():
    # review 125's M4 (S7.6, 1.4): SAMPLEs of later ticks may come before a periodic HEALTH,
    # a late main loop's, but none more than 100 ms + a tick after its t_us
    from mousepose.device.conformance import _health_after_sample

    def stream(delay_ticks: int):
        events = []
        for k in range(1500):
            events.append(_smp(k, 1000 * (k + 1)))
            if k + 1 == 1000 + delay_ticks:
                events.append(health(1_000_000, 1000, sent=k + 1))
        s = _session(events, frame_hz=1000)
        return _health_after_sample(s)

    assert "before any more than 101 ms after it" in stream(2)
    assert "before any more than" in stream(101)
    with pytest.raises(_Fail, match="more than 101 ms after their due tick"):
        stream(150)


def test_a_boot_info_cut_by_a_reset_is_known_by_its_first_bytes():
    # review 124's M1 (S3.2.crc, S2.4): several watchdog resets in one boot hold each cut
    # their BOOT INFO; a damaged frame whose first bytes are an INFO's is such a cut frame
    from mousepose.device.conformance import _cut_info
    from mousepose.protocol import StreamDecoder, encode_frame
    from test_boot_rule import _INFO
    wire = encode_frame(MsgType.INFO, _INFO)
    (cut,) = StreamDecoder().feed(wire[:30] + b"\x00")
    assert not cut.ok and _cut_info(cut)
    (sample_cut,) = StreamDecoder().feed(encode_frame(MsgType.SAMPLE, {
        "seq": 1, "t_us": 1000, "n": 1,
        "sensors": [dict(status=ST_OK, x_counts=0, y_counts=0, quality=0)]})[:10] + b"\x00")
    assert not sample_cut.ok and not _cut_info(sample_cut)


def test_a_reset_that_moves_the_health_phase_fails():
    # review 129's F1 (S7.6, 1.4): RESET_COUNTERS does not move the HEALTH phase; across its
    # ACK the SAMPLE steps (none overran here) say the spacing is exactly 1 s
    from mousepose.device.conformance import _health_period

    def stream(third_us: int):
        events = []
        for k in range(3600):                       # 1 kHz, SAMPLE a tick
            t = 1000 * (k + 1)
            events.append(_smp(k, t))
            if t in (1_000_000, 2_000_000, third_us):
                events.append(health(t, t // 1000, sent=k + 1))
            if t == 2_400_000:
                events.append(Event(Status.OK, 0, 0, b"", MsgType.ACK, {
                    "tag": 9, "cmd": int(MsgType.RESET_COUNTERS), "value": 0}, version=0x14))
        s = _session(events, frame_hz=1000)
        return _health_period(s)

    assert "steps" in stream(3_000_000)
    with pytest.raises(_Fail, match="1400000"):
        stream(3_400_000)


def test_another_crc_is_the_devices_on_any_link():
    # review 129's F2 (S3.1, S3.2.crc): a CRC byte-swapped, or CRC-16/XMODEM's, is known by its
    # value; line damage makes either once in 65536 damaged frames
    import binascii

    from cobs import cobs

    from mousepose.device.conformance import _crc_variant
    from mousepose.protocol import StreamDecoder, crc16, encode_frame
    body = bytearray(cobs.decode(encode_frame(MsgType.PING, {"tag": 1, "token": 7})[:-1]))
    good = crc16(bytes(body[:-2]))
    for crc in ((good >> 8) | (good & 0xFF) << 8, binascii.crc_hqx(bytes(body[:-2]), 0),
                good ^ 0x0101):
        body[-2:] = crc.to_bytes(2, "little")
        (e,) = StreamDecoder().feed(cobs.encode(bytes(body)) + b"\x00")
        assert not e.ok and _crc_variant(e) == (crc != good ^ 0x0101)


def test_damage_only_on_a_set_of_rare_kinds_is_the_devices():
    # review 129's F2: a device whose CRC is wrong for its longer frames (every HEALTH and
    # INFO, no SAMPLE) on a link that can damage bytes: the set {HEALTH, INFO} holds a few
    # per cent of the bytes around each damaged frame, so line damage would not pick it
    from cobs import cobs

    from mousepose.device.conformance import _crc_whole_run
    from mousepose.protocol import StreamDecoder, encode_frame
    from test_boot_rule import _INFO

    def broken(wire: bytes) -> Event:
        body = bytearray(cobs.decode(wire[:-1]))
        body[-1] ^= 0x5A
        (e,) = StreamDecoder().feed(cobs.encode(bytes(body)) + b"\x00")
        return e
    h = encode_frame(MsgType.HEALTH, {
        "t_us": 0, "ticks": 0, "tick_overruns": 0, "frames_sent": 0, "frames_dropped": 0,
        "tx_bytes_dropped": 0, "bad_commands": 0, "n": 1,
        "sensors": [{"read_errors": 0, "reinits": 0}]})
    events = []
    for k in range(600):
        events.append(_smp(k, 4000 * (k + 1)))
        if k % 100 == 50:
            events.append(broken(encode_frame(MsgType.INFO, _INFO) if k % 200 == 50 else h))
    with pytest.raises(_Fail, match="HEALTH/INFOs|INFO/HEALTHs"):
        _crc_whole_run(_session(events))


def test_a_flapping_sensor_is_no_fault_throughout():
    # review 132's H1 (S6.3, S6.1.4): FAULT, FAULT|REINIT (it returned: 3 ticks not OK),
    # FAULT (7 OK ticks, then a fault found late) over and over at 10 ticks a frame: 16 read
    # errors and one return every 3 SAMPLEs. A FAULT|REINIT SAMPLE ends OK, so neither the
    # "FAULT throughout" rule nor the lower bound may count the interval after it
    from mousepose.device.conformance import _read_errors
    from mousepose.protocol import ST_FAULT, ST_REINIT

    pattern = (ST_FAULT, ST_FAULT | ST_REINIT, ST_FAULT)
    events = [health(1_000_000, 1000)]
    for k in range(150):
        events.append(_sample(k, 1_010_000 + 10_000 * k, (pattern[k % 3], 0)))
    h2 = health(2_500_000, 2500, sent=150)
    h2.fields["sensors"] = [{"read_errors": 800, "reinits": 50}]
    after = [_sample(k, 1_010_000 + 10_000 * k, (ST_OK, 0)) for k in (150, 151)]
    got = _read_errors(_session(events + [h2] + after, frame_hz=100))
    assert "FAULT in part, +800 >=" in got, got


def test_fallback_resyncs_later_than_info_says_fail_pair_by_pair():
    # review 137's M1 (S6.1.8 (7)): the upper bound per pair of runs next to each other, not
    # only the count over 2.2 periods: n = 2, sensor 0 all ones (FAULT), sensor 1 OK, 1 kHz,
    # 250 frames/s, r = 1, fallback 100 ms; runs every `spacing_ms`
    from mousepose.device.conformance import Window, _Inconclusive, _skipped_seen
    from mousepose.protocol import ST_FAULT, ST_SKIPPED

    def run(spacing_ms: int, runs: int):
        events = [health(0, 0)]
        t, seq, starts = 4000, 0, {40 + k * spacing_ms for k in range(runs)}
        while t <= (40 + runs * spacing_ms + 20) * 1000:
            skip = ST_SKIPPED if t // 1000 in starts else 0
            events.append(_sample(seq, t, (ST_FAULT | skip, 0), (ST_OK | skip, 0)))
            t, seq = t + 4000, seq + 1
        events.append(health(t, t // 1000, sent=seq))
        s = _session(events, n=2, fallback_resync_ms=100, resync_first_ms=16, resync_max_ms=64,
                     sensors=[{"product_id1": 0xFF}, {"product_id1": 0x30}])
        s.window = lambda us: Window(0, len(events), [e for e in events if e.type is MsgType.SAMPLE])
        return _skipped_seen(s)

    assert "resyncs in" in run(100, 4)                   # on time: 100 ms apart
    with pytest.raises(_Inconclusive, match="one pair of fallback resyncs later"):
        run(120, 2)                                       # one pair 120 ms apart: unsure
    with pytest.raises(_Fail, match="2 pairs of fallback resyncs later"):
        run(120, 3)                                       # two such pairs: the device's


def test_an_info_answered_in_a_new_boots_hold_is_of_neither_boot():
    # review 136's M1 (S6.3.1, S6.2.1.reset_cause): an ANSWER INFO between the old boot's
    # last SAMPLE and the new boot's BOOT INFO may be the new boot's (its hold answers at
    # once): no "one boot" rule compares it
    from mousepose.device.conformance import _reset_cause
    from test_boot_rule import _INFO

    def info(cause, kind, tag=0):
        return Event(Status.OK, 0, 0, b"", MsgType.INFO, {**_INFO, "reset_cause": cause,
                                                         "info_kind": kind, "info_tag": tag,
                                                         "n": 1}, version=0x14)
    old = [_smp(k, 4000 * (k + 1)) for k in range(10)]
    new = [_smp(k, 330_000 + 4000 * k) for k in range(10)]
    events = [info(0x01, 0)] + old + [info(0x08, 1, 5), info(0x08, 0)] + new
    assert "one reset_cause per boot" in _reset_cause(_session(events, frame_hz=250))
    # the same answer before the old boot's last SAMPLE is the old boot's: two causes
    events = [info(0x01, 0)] + old[:5] + [info(0x08, 1, 5)] + old[5:] + [info(0x08, 0)] + new
    with pytest.raises(_Fail, match="reset_cause 0x01, 0x08"):
        _reset_cause(_session(events, frame_hz=250))
