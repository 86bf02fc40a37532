"""Device 10's findings (issue 26, a second independent device written from spec.md alone, run
over socket://): the suite's false FAILs on legal behaviour and the broken rules it let
through.

As device 9's (tests/test_conformance_device9.py): broken devices are the real firmware on the
virtual rig behind ``FaultyPort``, one rule broken each, run with ``only`` the checks that
judge it; the checks whose verdict is a matter of the stream alone on synthetic streams.
"""

import pytest

from faulty_port import FaultyPort
from mousepose.device.conformance import (Verdict, _boot_delimiter, _Inconclusive,
                                          _garbage_stream, _motion_flag, _saturated)
from mousepose.protocol import (ST_DYOVF, ST_FAULT, ST_MOTION, ST_OK, ST_SKIPPED, MsgType,
                                StreamDecoder, encode_frame)
from mousepose.protocol.stream import Event, Status
from test_conformance_device9 import _Scripted, _scripted_session, _session
from test_conformance_vrig import REBOOT, STILL, _failed, _lines, _report

RETURN = "sim://random?rig=paper3&speed=live&duration_s=120&fault=1:unplugged:1.0-1.3"
# fault, rig, the checks run (``only``), the checks that must fail
DEVICE10 = [
    ("seq_start_1", REBOOT, ["S6.1.1"], {"S6.1.1.seq"}),      # a boot's first SAMPLE: seq 0
    ("version_minor_flip", STILL, ["S4.1"], {"S4.1.version"}),  # every frame the device's
    ("info_cpi_stale", STILL, ["S8.3.cpi"], {"S8.3.cpi"}),    # INFO's cpi: the one in effect
    ("resync_idle_short", STILL, ["S6.2.fields"], {"S6.2.fields"}),  # review 12's L3
    ("reinits_uncounted", RETURN, ["S6.1.1", "S6.3.reinits_boot"],   # the stream window,
     {"S6.3.reinits_boot"}),                                        # then its HEALTHs
]


@pytest.mark.parametrize("fault, url, only, checks", DEVICE10, ids=[f for f, *_ in DEVICE10])
def test_device10_mutant_fails_the_check_of_its_rule(fault, url, only, checks):
    report = _report(url, lambda p: FaultyPort(p, fault), only=only, byte_exact=True,
                     seconds=3.0)

    assert _failed(report) == checks, _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)


def test_a_return_counted_in_reinits_passes_the_lower_bound():
    # the rig's sensor 1 unplugged 1.0-1.3 s: one REINIT SAMPLE, reinits +1 (S6.3)
    report = _report(RETURN, only=["S6.1.1", "S6.3.reinits_boot"], byte_exact=True, seconds=3.0)

    assert not _failed(report), _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    (r,) = [r for r in report.results if r.id == "S6.3.reinits_boot"]
    assert "nor less than the 1 REINIT intervals" in r.evidence, r.line()


# ---- 2.1: S2.4's delimiter, before the first byte this host read -------------------------

def test_a_boot_frame_at_the_first_byte_read_is_inconclusive_not_failed():
    # device 10's 2.1: a device that boots as the socket is accepted sends 0x00 first, and
    # pySerial's open discards it when it comes within the open; the suite cannot tell that
    # from a device without it, and S2.4 is a SHOULD: never a FAIL, whatever the timing
    boot = _Scripted(hold=0, period=1)._info(0, 0)
    frames = encode_frame(MsgType.INFO, boot) + b"".join(
        encode_frame(MsgType.SAMPLE, {"seq": k, "t_us": 1000 * (k + 1), "sensors": [
            {"status": ST_OK, "x_counts": 0, "y_counts": 0, "quality": 30}]}) for k in range(5))
    with pytest.raises(_Inconclusive, match="first byte this host read.*SHOULD"):
        _boot_delimiter(_session(StreamDecoder().feed(frames)))
    assert "at stream offset 1, after a delimiter" in _boot_delimiter(
        _session(StreamDecoder().feed(b"\x00" + frames)))


def test_the_real_firmware_without_its_boot_delimiter_gets_no_fail():
    # the rig's stream with the boot's 0x00 taken out (the proxy's no_boot_delimiter)
    report = _report(STILL, lambda p: FaultyPort(p, "no_boot_delimiter"), only=["S2.4"],
                     byte_exact=True)

    (r,) = report.results
    assert r.verdict is Verdict.INCONCLUSIVE and "SHOULD" in r.evidence, r.line()


def test_a_nak_dropped_beyond_the_reserve_and_counted_is_legal():
    # S7.5 (1.4, device 10's Q7): the 20 garbage frames go beyond the reserve of two
    # commands' answers; a NAK dropped whole and counted in tx_bytes_dropped (9 bytes) is
    # legal, bad_commands counts the frame. The proxy's loses_burst_nak (not counted) FAILs
    report = _report(STILL, lambda p: FaultyPort(p, "burst_nak_counted"),
                     only=["S8.1.garbage_naks"], byte_exact=True)

    (r,) = report.results
    assert r.verdict is Verdict.PASS and "1 dropped and counted (tx_bytes_dropped +9)" in \
        r.evidence, r.line()


# ---- 2.2: a line that answers garbage while its sensor is still OK ------------------------

OK_MOT = ST_OK | ST_MOTION
GARBAGE = ST_OK | ST_DYOVF          # MOTION_STATUS 0x12: MOT clear, DYOVF set


def _smp(seq, *sensors):
    """A SAMPLE at 1 kHz, frame_hz 1000: (status, x, y) per sensor."""
    return Event(Status.OK, 0, 0, b"", MsgType.SAMPLE, {
        "seq": seq, "t_us": 1000 * (seq + 1), "n": len(sensors),
        "sensors": [dict(status=st, x_counts=x, y_counts=y) for st, x, y in sensors]},
        version=0x14)


def _out_of_step(fault_after: int, n: int = 60):
    """Sensor 0 moves 1 count a read with MOT; from seq 20 its line answers 0x12 to every
    register (S6.1.4 (2), S12.1: counted, +18 +18 a read, DYOVF copied) until the ID check
    finds the wrong ID ``fault_after`` reads later: FAULT, counts held. Sensor 1 moves."""
    out, x, y = [], 0, 0
    for k in range(n):
        if k < 20:
            x, st = x + 1, OK_MOT
        elif k < 20 + fault_after:
            x, y, st = x + 18, y + 18, GARBAGE
        else:
            st = ST_FAULT
        out.append(_smp(k, (st, x, y), (OK_MOT, k, 0)))
    return out


def _s(events):
    return _session(events, frame_hz=1000, n=2, sensors=[{}, {}])


def test_reads_of_a_line_before_the_id_check_finds_it_may_carry_motion_without_mot():
    # device 10's 2.2: the 7 ticks S6.1.8 gives the ID check (the PRODUCT_ID1 read of the
    # 7th slot finds 0x12), the SAMPLEs before the FAULT one carry MOT-less motion and DYOVF
    # with +18: neither S6.1.3 nor S6.1.6 FAILs them
    smp = _out_of_step(fault_after=7)
    assert "7 not judged: reads in the 8 ticks before their sensor's FAULT" in _motion_flag(_s(smp))
    with pytest.raises(Exception, match="no overflow during the check but in 7 intervals"):
        _saturated(_s(smp))


def test_motion_without_mot_far_from_any_fault_still_fails():
    # the same line caught 20 reads later (beyond S6.1.8's bound): the first reads are
    # judged, S6.1.3 and S6.1.6 FAIL them
    smp = _out_of_step(fault_after=20, n=80)
    with pytest.raises(Exception, match="sensor 0 moved 18,18 at seq 20 with MOTION clear"):
        _motion_flag(_s(smp))
    with pytest.raises(Exception, match="sensor 0 flagged Y overflow at seq 20 but moved 18"):
        _saturated(_s(smp))


def _late_fault(skipped=(), late=0, fault=32):
    """One garbage read (seq 20, +18 with MOT clear) and the FAULT from seq ``fault`` (32: 12
    ms later at 1 kHz, beyond 8 ticks + a frame period): SKIPPED on ``skipped``, the SAMPLEs
    from seq 25 ``late`` us later (overrun ticks)."""
    out = []
    for k in range(50):
        st = GARBAGE if k == 20 else ST_FAULT if k >= fault else OK_MOT if k < 20 else ST_OK
        st |= ST_SKIPPED if k in skipped else 0
        e = _smp(k, (st, min(k, 20) + (17 if k >= 20 else 0), 0), (OK_MOT, k, 0))
        e.fields["t_us"] += late if k >= 25 else 0
        out.append(e)
    return out


def test_the_window_before_a_fault_grows_by_a_resync_and_overrun_ticks():
    # S6.1.4 (3) (1.4, device 10's Q1): 8 + resync_skip_ticks per SKIPPED run tick periods,
    # one frame period and the overrun ticks between: a SKIPPED run of 5 held ticks brings a
    # FAULT 12 ms later within reach of the garbage read, 3 overrun ticks one 8 SAMPLEs later
    with pytest.raises(Exception, match="moved 18,0 at seq 20 with MOTION clear"):
        _motion_flag(_s(_late_fault()))
    s = _session(_late_fault(skipped=range(22, 27)), frame_hz=1000, n=2, sensors=[{}, {}],
                 resync_skip_ticks=5)
    assert "1 not judged" in _motion_flag(s)
    # review 15's M1: a run of 12 SKIPPED SAMPLEs can hold two resyncs (min(12, 5 * ceil(12 /
    # 6)) = 10 held ticks), so a FAULT 18 ms after the garbage read is within reach, 20 not
    for fault, ok in ((38, True), (40, False)):
        s = _session(_late_fault(skipped=range(22, 34), fault=fault), frame_hz=1000, n=2,
                     sensors=[{}, {}], resync_skip_ticks=5)
        if ok:
            assert "1 not judged" in _motion_flag(s)
        else:
            with pytest.raises(Exception, match="moved 18,0 at seq 20"):
                _motion_flag(s)
    assert "1 not judged" in _motion_flag(_s(_late_fault(fault=28, late=3000)))
    with pytest.raises(Exception, match="moved 18,0 at seq 20"):
        _motion_flag(_s(_late_fault(fault=30, late=3000)))


# ---- 2.3: S8.2 at a low frame rate ---------------------------------------------------------

class _Deaf(_Scripted):
    """The scripted device, deaf to what is not a command (the garbage goes nowhere)."""

    @property
    def port(self):
        return self

    def write(self, data):
        return len(data)

    def flush(self):
        pass


@pytest.mark.parametrize("frame_hz", [1, 5, 10, 20, 1000])
def test_sampling_on_holds_at_any_frame_rate(frame_hz):
    # device 10's 2.3: 0.3 s held exactly 3 SAMPLEs at 10 frames/s; the window is 5 frame
    # periods at a low frame_hz
    s = _scripted_session(_Deaf(hold=0, period=1000 // frame_hz))
    s.obs.wait_device_time(2_000_000 // frame_hz)
    got = _garbage_stream(s)
    assert f"in {max(0.3, 5 / frame_hz):g} s of device time" in got, got


def test_a_host_type_from_the_device_fails_s1_4_not_s3_2():
    # S1.4 (review 77's F7): 0x40..0x7F are capture records, 0x80..0xFF commands; a device
    # that sends a CRC-valid MARK or a type 0x41 FAILs S1.4.device_types on a link that
    # cannot damage bytes (inconclusive on others), and S3.2.crc does not count it as damage
    from mousepose.device.conformance import _crc_whole_run, _device_types, _Fail, _frame
    from mousepose.protocol import StreamDecoder

    ack = _frame(0x14, 0x04, bytes([1, 0x85]) + (7).to_bytes(4, "little"))
    odd = _frame(0x14, 0x41, b"\x01\x02")
    s = _session(StreamDecoder().feed(b"\x00" + ack + odd + ack))
    s.byte_exact = True
    with pytest.raises(_Fail, match="type 0x41"):
        _device_types(s)
    assert "none damaged" in _crc_whole_run(s)
    # on a link that may damage bytes, one such frame alone is the device's too (review
    # 119's L1: line damage makes a CRC-valid frame once in 65536 damaged ones); among a
    # hundred damaged frames it may be the line's
    s.byte_exact = False
    with pytest.raises(_Fail, match="type 0x41"):
        _device_types(s)
    cut = bytearray(ack)
    cut[3] ^= 0x40
    noisy = _session(StreamDecoder().feed(b"\x00" + ack + bytes(cut) * 100 + odd + ack))
    with pytest.raises(_Inconclusive):
        _device_types(noisy)
    clean = _session(StreamDecoder().feed(b"\x00" + ack + ack))
    assert "none of a host's type" in _device_types(clean)


def test_frames_with_a_valid_crc_that_do_not_decode_fail_s3_2_on_any_link():
    # S3.2, S5.3 (review 89's M9): every HEALTH one byte long (BAD_LENGTH, CRC right) is the
    # device's on a tty too, where line damage alone is INCONCLUSIVE
    from mousepose.device.conformance import _Certain, _crc_whole_run, _frame
    from mousepose.protocol import StreamDecoder

    ack = _frame(0x14, 0x04, bytes([1, 0x85]) + (7).to_bytes(4, "little"))
    bad_health = _frame(0x14, 0x03, bytes(36))      # 29 + 6 n at n = 1 is 35
    s = _session(StreamDecoder().feed(b"\x00" + ack + bad_health * 3 + ack))
    s.byte_exact = False
    with pytest.raises(_Certain, match="3 of the 3 damaged frames carry a valid CRC"):
        _crc_whole_run(s)
    cut = bytearray(bad_health)
    cut[3] ^= 0x40                                  # a CRC error: line damage on a tty
    s = _session(StreamDecoder().feed(b"\x00" + ack + bytes(cut) + ack))
    s.byte_exact = False
    with pytest.raises(_Inconclusive):
        _crc_whole_run(s)
    # review 119's L1: one CRC-valid frame that does not decode is the device's when few
    # frames are damaged (line damage: once in 65536), the line's among thousands
    s = _session(StreamDecoder().feed(b"\x00" + ack + bad_health + ack))
    s.byte_exact = False
    with pytest.raises(_Certain, match="1 of the 1 damaged frames carry a valid CRC"):
        _crc_whole_run(s)
