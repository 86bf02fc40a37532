"""Device 10's findings (issue 26, /work/device10/report.md, sections 3 and 4: a device written
from spec.md alone): the broken rules the suite let through, or caught under another clause.

Broken devices are the real firmware on the virtual rig behind ``FaultyPort`` (one rule broken
each, run with ``only`` the checks that judge it); checks whose verdict is a matter of the
stream alone are judged on synthetic streams too. tests/test_conformance_device10.py holds the
other half of device 10's findings (false FAILs and four other missed mutants)."""

import pytest

from faulty_port import DEVICE10B_FAULTS, FAULTS, FaultyPort
from mousepose.device.conformance import Verdict, _legal_step, _skipped
from mousepose.protocol import ST_FAULT, ST_OK, ST_SKIPPED
from test_conformance_device9 import INFO, _health, _sample, _session
from test_conformance_gyro import GYRO
from test_conformance_vrig import MISSING, MOVING, STILL, _failed, _lines, _report

POOR = MOVING + "&fault=0:poor_quality:1.0-1.6"   # sensor 0 on a poor surface: its quality drops
UNPLUG = MOVING + "&fault=1:unplugged:1.0-1.3"    # sensor 1 off its connector, then back
# product_id1_fault needs a GET_INFO asked and answered while the sensor stays FAULT: 1.5 s of
# it in a 4 s window, so a loaded host that reads the stream late still asks in time (a 0.3 s
# unplug made the check not applicable at load 5)
UNPLUG_ID = MOVING + "&fault=1:unplugged:1.5-3.0"
ID_SECONDS = 4.0
GYRO_BACK = GYRO + "&imu_fault=unplugged:0.9-1.1"    # the chip off the bus, back powered up

# fault, rig, the checks run (``only``), the checks that must fail
DEVICE10B = [
    ("qfresh_never", POOR, ["S6.1.status"], {"S6.1.status.qfresh"}),
    ("gyro_reinit_dropped", GYRO_BACK, ["S6.1.9"], {"S6.1.9.6.reinit"}),
    ("gyro_info_chip0", GYRO, ["S6.1.9.8"], {"S6.1.9.8.info"}),
    ("no_reinit_bit", UNPLUG, ["S6.1.4"], {"S6.1.4.reinit"}),
    ("boot_info_twice", STILL, ["S6.1.1", "S6.2.1", "S6.3"], {"S6.2.1.boot_info"}),
    # fault_pid_kept: the sensor faults after the suite's first GET_INFOs; FaultyPort's
    # fault_keeps_id (tests/test_conformance_vrig.py) on a rig where it does
    ("fault_keeps_id", UNPLUG_ID, ["S6.2"], {"S6.2.product_id1_fault"}),
    ("fallback_fast", MISSING, ["S6.1.8.skipped_seen"], {"S6.1.8.skipped_seen"}),
]


def test_every_device10b_fault_of_the_proxy_is_tested():
    assert {f for f, *_ in DEVICE10B} - set(FAULTS) == set(DEVICE10B_FAULTS)


@pytest.mark.parametrize("fault, url, only, checks", DEVICE10B, ids=[f for f, *_ in DEVICE10B])
def test_device10_mutant_fails_the_check_of_its_rule(fault, url, only, checks):
    report = _report(url, lambda p: FaultyPort(p, fault), only=only, byte_exact=True,
                     seconds=ID_SECONDS if url == UNPLUG_ID else 2.0)

    assert _failed(report) == checks, _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)


@pytest.mark.parametrize("url, only, judged", [
    (POOR, ["S6.1.status"], "S6.1.status.qfresh"),
    (GYRO_BACK, ["S6.1.9"], "S6.1.9.6.reinit"),
    (MISSING, ["S6.1.8.skipped_seen"], "S6.1.8.skipped_seen"),
    (UNPLUG, ["S6.1.4"], "S6.1.4.reinit"),
    (UNPLUG_ID, ["S6.2"], "S6.2.product_id1_fault"),
], ids=["qfresh", "gyro_reinit", "fallback", "reinit", "product_id1_fault"])
def test_the_real_firmware_passes_the_new_checks(url, only, judged):
    # the legal device: the same rig without the fault, each new check judged (PASS, not N/A)
    report = _report(url, only=only, byte_exact=True,
                     seconds=ID_SECONDS if url == UNPLUG_ID else 2.0)

    assert not _failed(report), _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    assert {r.id: r.verdict for r in report.results}[judged] is Verdict.PASS, \
        [r.line() for r in report.results]


def test_two_fallback_runs_too_close_are_named_in_stream_order():
    # device 10's skip_no_resync (SKIPPED on SAMPLEs no resync held): two runs each sooner
    # than the 16 ms back-off after the one before are both fallbacks, and the message said
    # "at seq 11899 and 9120 both sooner than 16 ms ... 1389500 us apart": now each run, the
    # run before it, and their gaps
    smp = [_sample(k, 4000 * (k + 1), (ST_OK, 0), (ST_FAULT, 0)) for k in range(300)]
    for k in (25, 27, 250, 252):
        smp[k] = _sample(k, 4000 * (k + 1), (ST_OK | ST_SKIPPED, 0), (ST_FAULT | ST_SKIPPED, 0))
    with pytest.raises(Exception, match=r"SKIPPED runs at seq 27 \(8000 us after the run at seq "
                                        r"25\) and at seq 252 \(8000 us after the run at seq 250\): "
                                        r"each sooner than the 16 ms back-off, so both fallback "
                                        r"resyncs, yet 900000 us apart; INFO: a fallback every 2048 ms"):
        _skipped(_session(smp, n=2, sensors=[{}, {}]))
    smp[252] = _sample(252, 4000 * 253, (ST_OK, 0), (ST_FAULT, 0))   # 3 runs, one early
    assert "3 resyncs" in _skipped(_session(smp, n=2, sensors=[{}, {}]))


def _health_overruns(t_us, ticks, overruns):
    h = _health(t_us, ticks)
    h.fields["tick_overruns"] = overruns
    return h


def test_a_step_long_by_the_overrun_ticks_health_counts_is_legal():
    # device 10's recheck (S6.1.2.exact, S8.4.cpi): at 10 ticks a frame one overrun tick made a
    # step 11 ticks long; the step is legal only for as many ticks as HEALTH counts overran
    tick = 1_000_000 // INFO["tick_hz"]
    period = 10 * tick
    a, b = _sample(1, 10 * period, (ST_OK, 0)), _sample(2, 11 * period + tick, (ST_OK, 0))
    for overruns, legal in ((0, False), (1, True)):
        s = _session([_health_overruns(0, 0, 0), a, b,
                      _health_overruns(12 * period, 12 * 10, overruns)],
                     frame_hz=INFO["tick_hz"] // 10)
        assert _legal_step(s, a, b, period + tick) is legal
    # two ticks long with one counted overrun is still the device's
    assert not _legal_step(s, a, b, period + 2 * tick)


def test_a_health_spacing_off_with_a_damaged_frame_between_is_inconclusive():
    # S7.6 (review 17's L6): a damaged frame between two HEALTHs may be GET_HEALTH's ACK, so
    # the HEALTH after it an answer that looks periodic: the spacing is not judged there
    from mousepose.device.conformance import _Fail, _health_period, _Inconclusive
    from mousepose.protocol.stream import Event, Status
    damaged = Event(Status.CRC_MISMATCH, 0, 9, b"\x01" * 9)

    smp = [_sample(k, 4000 * (k + 1), (ST_OK, 0)) for k in range(750)]
    # periodic HEALTHs at 1 s and 2 s, and one 0.5 s after the first
    at = {249: _health(1_000_000, 1000), 374: _health(1_500_000, 1500),
          499: _health(2_000_000, 2000)}

    def stream(between):
        out = []
        for k, e in enumerate(smp):
            out.append(e)
            out += between.get(k, [])
            if k in at:
                out.append(at[k])
        return out

    # the frame right before the 1.5 s HEALTH damaged: maybe GET_HEALTH's ACK, so not judged
    assert "2 unsolicited HEALTHs" in _health_period(_session(stream({374: [damaged]})))
    with pytest.raises(_Fail, match=r"unsolicited HEALTHs \[500000, 500000\] us apart"):
        _health_period(_session(stream({})))
    # 2 s apart with a damaged frame between, the periodic HEALTH between damaged (sent, so not
    # in tx_bytes_dropped): not judged either way
    del at[374], at[499]
    at[749] = _health(3_000_000, 3000)
    smp.extend(_sample(k, 4000 * (k + 1), (ST_OK, 0)) for k in range(750, 1000))
    with pytest.raises(_Inconclusive, match="damaged frame between"):
        _health_period(_session(stream({498: [damaged]})))
    with pytest.raises(_Fail, match=r"unsolicited HEALTHs \[2000000\] us apart"):
        _health_period(_session(stream({})))
