"""`mousepose conformance`'s gyro checks (spec S6.1.9) against the virtual rig's gyro build
with its emulated MPU-6050, and against broken gyro devices (the fault-injecting proxy of
tests/faulty_port.py): each broken device fails exactly the check of the clause it breaks."""

import pytest

from faulty_port import GYRO_FAULTS, FaultyPort
from mousepose.device.conformance import Verdict, run_checks
from mousepose.device.link import DeviceLink, open_port

GYRO = "sim://still?rig=paper3&speed=live&imu=mpu6050"
NO_CHIP = GYRO + "&imu_fault=missing"
GYRO_CHECKS = ["S6.1.9"]


def _report(url: str, fault: str | None = None, only=GYRO_CHECKS):
    port = open_port(url)
    try:
        link = DeviceLink(FaultyPort(port, fault) if fault else port)
        return run_checks(link, host_clock=False, only=only)
    finally:
        port.close()


def _verdicts(report) -> dict:
    return {r.id: r.verdict for r in report.results}


def _failed(report) -> set[str]:
    return {r.id for r in report.results if r.verdict is Verdict.FAIL}


def test_gyro_build_passes_every_gyro_check():
    report = _report(GYRO)
    v = _verdicts(report)
    assert not _failed(report), [r.line() for r in report.results]
    assert v["S6.1.9.1.block"] is v["S6.1.9.3.wrap"] is v["S6.1.9.4.ok_fault"] is Verdict.PASS
    assert v["S6.1.9.8.info"] is Verdict.PASS and v["S6.1.9.2.held"] is Verdict.NA
    info = next(r for r in report.results if r.id == "S6.1.9.8.info")
    assert "MPU6050 at 0x68, +-250 dps, 131 LSB/dps, 1000 readings/s" in info.evidence


def test_gyro_build_without_a_chip_holds_its_sums():
    report = _report(NO_CHIP)
    v = _verdicts(report)
    assert not _failed(report), [r.line() for r in report.results]
    assert v["S6.1.9.2.held"] is Verdict.PASS and v["S6.1.9.3.wrap"] is Verdict.NA
    assert "no chip found" in next(r for r in report.results if r.id == "S6.1.9.8.info").evidence


def test_device_without_a_gyro_passes_the_block_and_info_checks():
    report = _report("sim://still?rig=paper3&speed=live")
    v = _verdicts(report)
    assert v["S6.1.9.1.block"] is v["S6.1.9.8.info"] is Verdict.PASS
    assert {v[k] for k in ("S6.1.9.2.held", "S6.1.9.3.wrap", "S6.1.9.4.ok_fault")} == {Verdict.NA}


BROKEN = [
    ("gyro_block_dropped", GYRO, {"S6.1.9.1.block"}),
    ("gyro_sum_16bit", GYRO, {"S6.1.9.3.wrap"}),
    ("gyro_ok_and_fault", GYRO, {"S6.1.9.4.ok_fault"}),
    ("gyro_read_hz_half", GYRO, {"S6.1.9.8.info"}),
    ("gyro_missing_moves", NO_CHIP, {"S6.1.9.2.held"}),
]


def test_every_gyro_fault_of_the_proxy_is_tested():
    assert {f for f, _, _ in BROKEN} == set(GYRO_FAULTS)


def test_a_chip_of_the_device_s_own_list_is_gyro_chip_255():
    # S6.1.9.8 (1.4, review 4's Q10): a device whose chip is none of the three names it 255
    # with its fields as configured; the suite judges those fields, not a datasheet table
    # (the INFO check reads INFO alone: no rig needed)
    from mousepose.device.conformance import Session, _Fail
    from mousepose.device.conformance_gyro import _info

    info = {"tick_hz": 1000, "gyro": 1, "gyro_chip": 255, "gyro_addr": 0x69, "gyro_who_am_i": 0xD1,
            "gyro_range_dps": 500, "gyro_lsb_per_dps_x1000": 65500, "gyro_read_hz": 1000,
            "gyro_odr_hz": 1000, "gyro_lpf_hz": 92}
    assert _info(Session(None, info)) == "another chip (WHO_AM_I 0xd1) at 0x69, +-500 dps, 65.5 LSB/dps"
    with pytest.raises(_Fail, match="gyro_lsb_per_dps_x1000 0"):
        _info(Session(None, dict(info, gyro_lsb_per_dps_x1000=0)))
    with pytest.raises(_Fail, match="not a chip"):
        _info(Session(None, dict(info, gyro_chip=7)))


@pytest.mark.parametrize("fault, url, checks", BROKEN, ids=[f for f, _, _ in BROKEN])
def test_broken_gyro_device_fails_exactly_the_check_it_breaks(fault, url, checks):
    report = _report(url, fault)
    assert _failed(report) == checks, [r.line() for r in report.results]


def _gyro_stream(rows, frame_hz=1000):
    """SAMPLEs at ``frame_hz`` (1 kHz ticks), with gyro blocks (status, z_sum) per row."""
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _sample, _session

    out = []
    for k, (st, z) in enumerate(rows):
        e = _sample(k, 1_000_000 // frame_hz * (k + 5), (ST_OK, 0))
        e.fields["gyro"] = {"status": st, "x_sum": 0, "y_sum": 0, "z_sum": z}
        out.append(e)
    s = _session(out, frame_hz=frame_hz, gyro=1)
    return s


def test_sums_hold_through_a_fault_without_a_chip_missing():
    # S6.1.9.2 (1.4, review 97's H1): FAULT without REINIT after FAULT without REINIT, once
    # the chip had summed, summed nothing (a summed reading there would be a REINIT), and at
    # one tick a frame any FAULT interval summed nothing: the sums hold, MISSING or not
    from mousepose.device.conformance import _Fail
    from mousepose.device.conformance_gyro import _held
    from mousepose.protocol import GST_FAULT, GST_OK, GST_REINIT

    ok, f, back = GST_OK, GST_FAULT, GST_OK | GST_REINIT
    legal = [(ok, 10), (ok, 20), (f, 20), (f, 20), (f, 20), (back, 25), (ok, 30)]
    assert "3 intervals that summed no reading" in _held(_gyro_stream(legal))
    broken = [(ok, 10), (ok, 20), (f, 20), (f, 2020), (f, 4020), (back, 4025)]
    with pytest.raises(_Fail, match="z_sum moved by .2000. at seq 3"):
        _held(_gyro_stream(broken))
    # at 500 frames/s a FAULT interval after an OK one may hold summed readings (the fault
    # came in its second tick); after a FAULT one it may not
    slow = [(ok, 10), (f, 15), (f, 15), (back, 20)]
    assert "1 intervals" in _held(_gyro_stream(slow, frame_hz=500))


def test_fault_with_reinit_needs_two_ticks():
    # S6.1.9.4 (1.4, review 97's M3): REINIT with FAULT: a tick that summed none and a later
    # one that summed, so never at one tick a frame
    from mousepose.device.conformance import _Fail
    from mousepose.device.conformance_gyro import _ok_fault
    from mousepose.protocol import GST_FAULT, GST_OK, GST_REINIT

    rows = [(GST_OK, 0), (GST_FAULT, 0), (GST_FAULT | GST_REINIT, 5), (GST_OK, 9)]
    assert "0x06" in _ok_fault(_gyro_stream(rows, frame_hz=500))
    with pytest.raises(_Fail, match="FAULT with REINIT in an interval of one tick"):
        _ok_fault(_gyro_stream(rows))


def test_every_info_s_gyro_fields_are_judged_the_boot_info_too():
    # S6.1.9.8 (1.4, review 97's M2): a BOOT INFO naming a reserved chip FAILs, though the
    # INFO the suite judged is right
    from mousepose.device.conformance import _Fail
    from mousepose.device.conformance_gyro import _info
    from mousepose.protocol import MsgType
    from mousepose.protocol.stream import Event, Status
    from test_conformance_device9 import _session

    good = {"tick_hz": 1000, "gyro": 1, "gyro_chip": 1, "gyro_addr": 0x68, "gyro_who_am_i": 0x68,
            "gyro_range_dps": 250, "gyro_lsb_per_dps_x1000": 131000, "gyro_read_hz": 1000,
            "gyro_odr_hz": 1000, "gyro_lpf_hz": 98}
    boot = Event(Status.OK, 0, 0, b"", MsgType.INFO, dict(good, gyro_chip=7, info_kind=0),
                 version=0x14)
    s = _session([boot], **good)
    with pytest.raises(_Fail, match="1 INFOs with wrong gyro fields, e.g. at log index 0: "
                                    "gyro_chip 7"):
        _info(s)
    s = _session([Event(Status.OK, 0, 0, b"", MsgType.INFO, dict(good, info_kind=0),
                        version=0x14)], **good)
    assert "MPU6050 at 0x68" in _info(s)


def test_a_chip_found_sums_nothing_for_its_30_ms_start_up():
    # S6.1.9.2.held (1.4, review 115's H2): MISSING clears at the tick p that collects the
    # chip's answer, and no reading is summed before p + 30 ms; a device that sums at once
    # after a MISSING SAMPLE breaks it, one that waits 30 ms does not
    from mousepose.device.conformance import _Fail
    from mousepose.device.conformance_gyro import _held
    from mousepose.protocol import GST_FAULT, GST_MISSING, GST_OK, GST_REINIT

    gone, found = GST_FAULT | GST_MISSING, GST_FAULT
    back = GST_OK | GST_REINIT
    broken = [(gone, 0)] * 5 + [(found, 0), (back, 7), (GST_OK, 14)]
    with pytest.raises(_Fail, match="z_sum moved .* within 30 ms of a MISSING SAMPLE"):
        _held(_gyro_stream(broken))
    legal = [(gone, 0)] * 5 + [(found, 0)] * 30 + [(back, 7), (GST_OK, 14)]
    assert "intervals that summed no reading" in _held(_gyro_stream(legal))
    # review 118's H1: at 100 frames/s a SAMPLE that turns MISSING may hold readings summed
    # in its first ticks, before the fault: the pair into it is not judged by this rule
    lost = [(GST_OK, 0), (GST_OK, 10), (gone, 12), (gone, 12)]
    assert "intervals that summed no reading" in _held(_gyro_stream(lost, frame_hz=100))


def test_an_answer_info_names_no_chip_while_every_sample_is_missing():
    # S6.1.9.8.info (1.4, review 115's M4): the chip fields are 0 while no known chip is
    # found; at one tick a frame every SAMPLE around the answer MISSING proves none was
    from mousepose.device.conformance import _Fail
    from mousepose.device.conformance_gyro import _chip_while_missing
    from mousepose.device.observer import Logged
    from mousepose.protocol import GST_FAULT, GST_MISSING, MsgType
    from mousepose.protocol.stream import Event, Status

    s = _gyro_stream([(GST_FAULT | GST_MISSING, 0)] * 10)
    info = {"info_kind": 1, "gyro": 1, "tick_hz": 1000, "frame_hz": 1000, "gyro_chip": 1,
            "gyro_addr": 0x68, "gyro_range_dps": 250, "gyro_lsb_per_dps_x1000": 131000,
            "gyro_odr_hz": 1000, "gyro_lpf_hz": 188}
    ack = Event(Status.OK, 0, 0, b"", MsgType.ACK, {"tag": 9, "cmd": 0x81, "value": 0})
    ans = Event(Status.OK, 0, 0, b"", MsgType.INFO, info)
    s.obs.log[5:5] = [Logged(ack, 0.0, None), Logged(ans, 0.0, None)]
    with pytest.raises(_Fail, match="names a chip .* is MISSING"):
        _chip_while_missing(s)
    for k in info:
        if k.startswith("gyro_") and k != "gyro_read_hz":
            info[k] = 0
    _chip_while_missing(s)
