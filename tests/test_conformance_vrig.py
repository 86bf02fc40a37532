"""`mousepose conformance` against the virtual rig (the real firmware in simavr, live), on both
boards' firmware (MEGA 2560 and ATmega328P: the suite is unchanged, the spec is the contract),
over clean and realistic links, and against deliberately broken devices: a fault-injecting proxy
breaks one clause each, and the suite must fail exactly that check.

The checks' windows are in device time, so a loaded machine (simavr behind real time) changes
nothing here, with one exception: S7.4.clock compares the device clock with the host's, and a
simulator paced by this host runs behind it when the machine is loaded. The rig runs are made
with ``host_clock=False`` (the suite reports S7.4.clock n/a); the clock check itself is proven
on a link that stretches time by 30 %. Timeouts: each answer waits 500 ms of device time
(20 s of host time without SAMPLEs), each CLI run is given 300 s.
"""

import json
import re
import subprocess
import sys

import pytest

from faulty_link import SlowLink
from faulty_port import FAIR, FAULTS, FaultyPort
from mousepose.device.conformance import (CHECKS, COVERED_ELSEWHERE, NOT_CHECKABLE, Session,
                                          Verdict, _reading_window, run_checks)
from mousepose.device.link import DeviceLink, open_port
from mousepose.protocol import ST_FAULT, ST_OK, ST_REINIT, ST_SKIPPED, MsgType
from mousepose.protocol.stream import Event, Status

STILL = "sim://still?rig=paper3&speed=live"
MOVING = "sim://random?rig=paper3&speed=live&duration_s=120"


def _report(url: str, wrap=None, **kw):
    port = open_port(url)
    try:
        link = DeviceLink(wrap(port) if wrap else port)
        return run_checks(link, host_clock=kw.pop("host_clock", False),
                          byte_exact=kw.pop("byte_exact", False), **kw)
    finally:
        (link.port if wrap else port).close()


def _failed(report) -> set[str]:
    return {r.id for r in report.results if r.verdict is Verdict.FAIL}


def _lines(report, *verdicts) -> list[str]:
    return [r.line() for r in report.results if r.verdict in verdicts]


@pytest.mark.parametrize("board", ["mega", "nano"])
def test_virtual_rig_passes_every_check(board):
    proc = subprocess.run([sys.executable, "-m", "mousepose", "conformance", "--port",
                           f"{MOVING}&board={board}", "--json", "--no-host-clock"],
                          capture_output=True, text=True, timeout=300)

    report = json.loads(proc.stdout)
    bad = [r for r in report["results"] if r["verdict"] != "pass" and r["id"] != "S7.4.clock"]
    assert proc.returncode == 0 and report["passed"], bad
    assert [r["id"] for r in report["results"]] == [c.id for c in CHECKS]
    info = next(r for r in report["results"] if r["id"] == "S6.2.fields")
    assert info["evidence"].endswith({"mega": "MEGA 2560", "nano": "ATmega328P"}[board]), info
    assert "shared clock" in info["evidence"], info
    # only the FAULT clause needs a faulted sensor (the next test)
    # and the gyro's (S6.1.9) need a gyro: n/a on a build without one
    assert {r["id"] for r in bad if not r["id"].startswith("S6.1.9.")} <= {
        "S6.1.4.held", "S6.1.8.resync_rate", "S6.1.6.saturated_added",
        "S6.1.8.clock_per_sensor", "S6.1.8.skipped_seen", "S6.1.8.garbage_resynced",
        "S6.1.status.qfresh", "S6.1.4.reinit", "S6.2.product_id1_fault",   # device 10b
        "S7.2.phase"}, bad   # one tick a frame here (judged at 500 frames/s: device 11's test)
    assert all(r["verdict"] == "n/a" for r in bad if r["id"].startswith("S6.1.9.")), bad
    assert report["link"]["rtt_ms"] and not report["link"]["partial_first_frame"]
    assert set(report["not_checkable"]) == set(NOT_CHECKABLE)


def test_every_clause_of_the_spec_is_checked_or_says_why_not():
    spec = open("protocol/spec.md").read()
    clauses = set(re.findall(r"\*\*\[(S[\d.]+)\]\*\*", spec))
    accounted = ({c.clause for c in CHECKS} | {k.rsplit(".", 1)[0] for k in NOT_CHECKABLE}
                 | set(COVERED_ELSEWHERE))

    assert clauses - accounted == set()


def test_check_ids_are_unique_and_name_a_clause_of_the_spec():
    spec = open("protocol/spec.md").read()
    ids = [c.id for c in CHECKS] + list(NOT_CHECKABLE)

    assert len(ids) == len(set(ids))
    for cid in ids:
        clause = cid.rsplit(".", 1)[0]
        assert f"[{clause}]" in spec or f"## {clause}." in spec or f"### {clause} " in spec, cid


def test_every_check_has_its_row_in_s10_2_in_the_order_it_runs():
    # S10.2 (1.4, review 81's M4): a suite built from the spec alone judges the same ids
    spec = open("protocol/spec.md").read()
    table = spec[spec.index("### S10.2"):spec.index("## S11.")]
    rows = re.findall(r"^\| `([^`]+)` \|", table, re.M)

    assert rows == [c.id for c in CHECKS]


@pytest.mark.parametrize("board", ["mega", "nano"])
def test_faulted_sensor_makes_the_fault_clauses_applicable(board):
    report = _report(f"sim://random?rig=paper3&speed=live&duration_s=120&missing=2&board={board}")

    assert not _failed(report), _lines(report, Verdict.FAIL)
    verdict = {r.id: r.verdict for r in report.results}
    assert verdict["S6.1.4.held"] is Verdict.PASS
    assert verdict["S6.1.8.resync_rate"] is Verdict.PASS
    assert verdict["S6.1.3.motion_flag"] is Verdict.PASS


PER_SENSOR_FAULTED = "sim://random?rig=paper3&speed=live&duration_s=120&missing=2&wiring=per_sensor"


def test_one_sclk_per_sensor_with_a_faulted_sensor_passes_and_skips_no_tick():
    # 1.3, wiring 2: the missing sensor's resyncs hold its own clock only (S6.1.8)
    report = _report(PER_SENSOR_FAULTED)

    assert not _failed(report), _lines(report, Verdict.FAIL)
    verdict = {r.id: r.verdict for r in report.results}
    assert verdict["S6.1.8.clock_per_sensor"] is Verdict.PASS
    assert verdict["S6.1.8.resync_rate"] is Verdict.PASS
    assert verdict["S6.2.fields"] is Verdict.PASS


def test_per_sensor_clock_device_that_skips_ticks_fails_that_clause_only():
    # flags SKIPPED as a shared clock's resync would (with a sensor not OK, >= 16 ms apart):
    # fine for wiring 0, a failure for wiring 2
    # (its SKIPPED SAMPLEs keep the reads of their tick, which S6.1.8.resync_rate FAILs too
    # at one tick a frame: a SKIPPED tick read no sensor, S6.1)
    report = _report(PER_SENSOR_FAULTED, lambda p: FaultyPort(p, "skipped_with_fault"))

    assert "S6.1.8.clock_per_sensor" in _failed(report) <= {
        "S6.1.8.clock_per_sensor", "S6.1.8.resync_rate"}, _lines(report, Verdict.FAIL)


def test_rig_passes_over_a_slow_bursty_link_joined_mid_stream():
    # 30 ms host->device, a 16 ms latency timer device->host, the first 5000 bytes lost and
    # the stream joined inside a frame
    report = _report(STILL, lambda p: SlowLink(p, h2d_latency_s=0.030, burst_s=0.016,
                                               join_after=5000))

    assert not _failed(report), _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    assert not _lines(report, Verdict.INCONCLUSIVE)
    assert report.link.partial_first_frame and report.link.lead_bytes > 0
    assert min(report.link.rtt_ms) >= 30.0     # the latency is measured, not assumed
    verdict = {r.id: r.verdict for r in report.results}
    assert verdict["S2.4.boot_delimiter"] is Verdict.NA    # the boot was not seen
    assert verdict["S3.2.crc"] is Verdict.PASS             # the partial frame is no CRC error


def test_device_clock_is_compared_with_the_host_clock():
    # a device whose t_us runs 3 % slow: its clock against this host's FAILs, and a PING
    # sent after the window comes back at once (no backlog holds the delay). A loaded
    # machine may stall this host's reader (> 100 ms between frames one period apart): then
    # the check says INCONCLUSIVE, rightly; measure again, up to three times.
    for _ in range(3):
        report = _report(STILL, lambda p: FaultyPort(p, "clock_slow"), only=["S7.4.clock"],
                         host_clock=True, byte_exact=True)
        if not any(r.id == "S7.4.clock" and r.verdict is Verdict.INCONCLUSIVE
                   for r in report.results):
            break

    assert _failed(report) == {"S7.4.clock"}, _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    assert "no backlog holds it" in next(r.evidence for r in report.results
                                         if r.id == "S7.4.clock")


def test_a_link_slower_than_the_device_is_no_slow_clock():
    # review 124's H2: a link that delivers the stream 30 % slower than the device sends it
    # (a bridge slower than the device's line) delays every later SAMPLE as a slow clock
    # would; the PING sent after the window waits behind that backlog: INCONCLUSIVE, never
    # FAIL. (Only S7.4 runs: the queue grows while it runs.)
    report = _report(STILL, lambda p: SlowLink(p, stretch=0.30), only=["S7.4"],
                     host_clock=True)
    (r,) = [r for r in report.results if r.id == "S7.4.clock"]
    assert r.verdict is Verdict.INCONCLUSIVE, r.line()
    assert not _failed(report), _lines(report, Verdict.FAIL)


def test_line_damage_makes_failures_inconclusive_not_failed():
    report = _report(STILL + "&flip=0.0003&line_seed=7")

    assert not _failed(report), _lines(report, Verdict.FAIL)
    assert {r.id for r in report.results if r.verdict is Verdict.INCONCLUSIVE} >= {"S3.2.crc"}


BROKEN = [
    ("seq_skip", {"S6.1.1.seq", "S6.3.2.produced"}),  # seq and frames_sent no longer agree
    ("bad_crc_health", {"S3.2.crc"}),
    ("ignore_ping_token", {"S8.1.ping"}),
    ("clock_from_power_on", {"S6.1.2.epoch"}),
    ("health_every_2s", {"S7.6.health_period"}),
    ("answers_empty_frames", {"S2.3.empty_frames"}),
    ("refuses_newer_minor", {"S5.2.newer_minor"}),
    ("loses_burst_nak", {"S8.1.garbage_naks"}),
    ("skipped_flag", {"S6.1.8.resync_rate"}),
    ("read_errors_grow", {"S6.3.read_errors"}),
    ("false_overflow", {"S6.1.6.saturated_added"}),
    # S6.1.5 (1.4, review 11's M2): the other checks judge the SAMPLEs of INFO's n only
    ("other_n", {"S6.1.5.n"}),
    ("sample_after_rate_ack", {"S8.4.frame_rate"}),
]


MISSING = "sim://still?rig=paper3&speed=live&missing=2"
REBOOT = "sim://still?rig=paper3&speed=live&reboot_at=1.5"   # mid-run: in the stream checks
# 1.4 (issue 26): one rule each that the suite used to let through, on the rig that shows it
BROKEN_14 = [
    ("crc_one_in_500", STILL, {"S3.2.crc"}),      # over a byte-exact link: the device's
    ("clock_from_zero", STILL, {"S6.1.2.epoch"}),
    ("board_out_of_range", STILL, {"S6.2.fields"}),
    ("reset_cause_zero_in_answer", STILL, {"S6.2.1.reset_cause"}),
    ("reinits_count_boot", STILL, {"S6.3.reinits_boot"}),
    ("fault_keeps_id", MISSING, {"S6.2.product_id1"}),
    ("skipped_never", MISSING, {"S6.1.8.skipped_seen"}),
    ("no_boot_info", REBOOT, {"S6.2.1.boot_info"}),
    ("no_reboot_info", REBOOT, {"S6.2.1.boot_info"}),
    ("reboot_upper_half", REBOOT, {"S6.2.1.boot_info"}),   # H1: S6.2.4 (b3) finds it
    ("cpi_ack_early", STILL, {"S8.4.cpi_order"}),
    ("cpi_ack_after_sample", STILL, {"S8.4.cpi_order"}),
    ("rate_ack_after_sample", STILL, {"S8.4.frame_rate"}),
    ("resync_too_often", MISSING, {"S6.1.8.resync_rate"}),   # early runs closer than a fallback
    ("info_before_ack", STILL, {"S8.1.answer_first"}),
    # review 111: judged over the whole log after the last check (S10.1)
    ("counts_reset_with_counters", STILL, {"S6.1.6.bounded"}),
    ("nak_after_ack", STILL, {"S8.1.answered_once"}),
    ("drop_after_reset", STILL, {"S6.1.1.seq"}),
    ("skipped_after_reset", STILL, {"S6.1.8.resync_rate"}),
    ("other_n_after_reset", STILL, {"S6.1.5.n"}),
    ("boot_info_after_sample", STILL, {"S6.2.1.boot_info"}),
]


def test_every_fault_of_the_proxy_is_tested():
    from test_conformance_device9 import DEVICE9   # device 9's mutants (issue 26)
    from test_conformance_device10 import DEVICE10   # device 10's

    # no_boot_delimiter: S2.4 is a SHOULD (tests/test_conformance_device10.py)
    assert ({f for f, _ in BROKEN} | {f for f, _, _ in BROKEN_14} | FAIR
            | {f for f, *_ in DEVICE9} | {f for f, *_ in DEVICE10}
            | {"health_ticks_off", "no_boot_delimiter", "reboot_clock_ahead"}
            | {"motion_flag_cleared", "skipped_with_fault"}
            | {"clock_slow"}) == set(FAULTS)   # test_device_clock_is_compared_with_the_host_clock


@pytest.mark.parametrize("fault, url, checks", BROKEN_14, ids=[f for f, _, _ in BROKEN_14])
def test_broken_1_4_device_fails_exactly_the_check_it_breaks(fault, url, checks):
    report = _report(url, lambda p: FaultyPort(p, fault), byte_exact=True)

    assert _failed(report) == checks, _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)


def test_a_reboot_whose_clock_starts_before_the_reset_fails_the_epoch():
    # S6.1.2 (1.4, review 107's H3): the new boot's t_us 0 lies after the old boot's last
    # SAMPLE was sent (host time, lower envelopes); a clock 5 s ahead, HEALTH ticks, seq and
    # frames_dropped alike (so every count agrees), is caught by the host clock alone. The
    # rig is paced to real time and its clock anchored to the wall, so a stall of this
    # loaded machine only makes an honest boot look later
    only = ["S6.1.1", "S6.1.2"]
    legal = _report(REBOOT, byte_exact=True, host_clock=True, only=only)
    (epoch,) = [r for r in legal.results if r.id == "S6.1.2.epoch"]
    assert epoch.verdict is Verdict.PASS and "1 reboot(s)" in epoch.evidence, epoch.line()
    report = _report(REBOOT, lambda p: FaultyPort(p, "reboot_clock_ahead"), byte_exact=True,
                     host_clock=True, only=only)
    assert _failed(report) == {"S6.1.2.epoch"}, _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    assert "before the old boot's last SAMPLE was sent" in next(
        r.evidence for r in report.results if r.id == "S6.1.2.epoch")


def test_a_reboot_mid_run_with_its_boot_info_is_followed_without_a_fail():
    # S6.2.4: the real firmware rebooted by the rig (external reset) sends its BOOT INFO; the
    # stream checks judge each boot on its own (seq and t_us restart)
    report = _report(REBOOT, byte_exact=True)

    assert not _failed(report), _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    (boot,) = [r for r in report.results if r.id == "S6.2.1.boot_info"]
    assert boot.verdict is Verdict.PASS and "1 during the run" in boot.evidence, boot.line()


def test_a_fallback_resync_right_after_a_garbage_one_is_legal():
    # S6.1.8 (1.4): the fallback waits only for its own period, so with one garbage line and
    # one all-ones line the real firmware sends one 9 ms after a garbage resync (review 4's Q1:
    # the suite failed it for coming sooner than resync_first_ms)
    report = _report("sim://random?rig=paper3&speed=live&duration_s=120&missing=2"
                     "&pid=1:0x12:0x34")

    assert not _failed(report), _lines(report, Verdict.FAIL)
    verdict = {r.id: r.verdict for r in report.results}
    assert verdict["S6.1.8.resync_rate"] is Verdict.PASS
    assert verdict["S6.1.8.skipped_seen"] is Verdict.PASS



GARBAGE = "sim://still?rig=paper3&speed=live&pid=1:0x12:0x34"   # another chip's ID on line 1


def test_a_garbage_line_is_resynced_as_often_as_the_back_off_cap_says():
    # S6.1.8 (6) (1.4, device 11's Q-M5): the real firmware, sensor 1 answering 0x12 from the
    # power-on: a resync every 1024 + 1 + 1 ticks once the back-off is at its cap, so none of
    # the suite's 8 GET_INFOs over 2.25 s finds the line garbage past the cap after a resync
    report = _report(GARBAGE, byte_exact=True)

    assert not _failed(report), _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    (r,) = [r for r in report.results if r.id == "S6.1.8.garbage_resynced"]
    assert r.verdict is Verdict.PASS, r.line()
    assert "sensor(s) [1] answering garbage; no INFO saw the line garbage beyond the back-off " \
           "cap (1024 ms)" in r.evidence, r.line()
    assert int(r.evidence.split()[0]) >= 2, r.line()   # resyncs seen in the window


def test_a_device_that_never_resyncs_a_garbage_line_fails_the_back_off_cap():
    # the same rig with every SKIPPED flag cleared: as a device that never resyncs (or skips no
    # tick for it); before S6.1.8 (6)'s upper bound no check saw it without an all-ones line
    report = _report(GARBAGE, lambda p: FaultyPort(p, "skipped_never"), byte_exact=True)

    assert _failed(report) == {"S6.1.8.garbage_resynced"}, _lines(report, Verdict.FAIL)
    assert "wants a resync in the next tick" in next(
        r.evidence for r in report.results if r.id == "S6.1.8.garbage_resynced")


def test_a_long_resync_is_counted_once_however_many_ticks_it_skips():
    # the real firmware built with the FCT3065 SDK's long resync (INFO: 10 + 40 ms, 50 SKIPPED
    # ticks per resync, the fallback every 8.192 s): 50 SKIPPED SAMPLEs in a row at frame_hz
    # 1000 are one resync, not 50 of them 1 ms apart (S6.1.8); its held ticks lengthen
    # product_id1's window (S6.1.8's 20 ticks that read the bus, review 4's Q2)
    report = _report(MISSING + "&resync=long", byte_exact=True)

    assert not _failed(report), _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    verdict = {r.id: r.verdict for r in report.results}
    assert verdict["S6.1.8.resync_rate"] is verdict["S6.2.product_id1"] is Verdict.PASS
    assert verdict["S6.1.8.skipped_seen"] is Verdict.PASS
    seen = next(r.evidence for r in report.results if r.id == "S6.1.8.skipped_seen")
    assert int(seen.split()[0]) in (2, 3) and "every 8192 ms" in seen, seen   # 18 s: 2 or 3 runs


def test_a_device_that_drops_samples_and_counts_them_gets_no_fail():
    # S7.5, S6.1.1 (1.4): a device may drop SAMPLEs and periodic HEALTHs when its buffer is
    # full, counted in HEALTH; over a link that cannot damage bytes the seq gaps are its legal
    # drops, S6.3.2
    # is judged with its bound, the spacing across a gap is k frame periods
    report = _report(STILL, lambda p: FaultyPort(p, "drops_counted"), byte_exact=True)

    assert not _failed(report), _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    evidence = {r.id: r.evidence for r in report.results}
    assert "dropped by the device" in evidence["S6.1.1.seq"], evidence["S6.1.1.seq"]
    # S7.6 (1.4, review 5's M5): a periodic HEALTH dropped and counted leaves a 2 s gap
    assert "dropped and counted" in evidence["S7.6.health_period"], evidence["S7.6.health_period"]


def test_a_device_whose_ticks_overrun_and_says_so_gets_no_fail():
    # S6.1.2.exact, S6.3 (1.4): an overrun tick is not run, the clock still advances, every
    # later SAMPLE moves by one tick; HEALTH counts it: no spacing or epoch FAIL for that
    report = _report(STILL, lambda p: FaultyPort(p, "overruns_counted"), byte_exact=True)

    assert not _failed(report), _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    verdict = {r.id: r.verdict for r in report.results}
    assert verdict["S7.4.spacing"] is verdict["S6.1.2.epoch"] is Verdict.PASS


def test_a_1_0_device_is_judged_by_1_0s_rules():
    # the rig's stream as a 1.0 device would send it: no FAIL from rules 1.0 did not have
    # (epoch, reinits, cpi order, product_id1 of a FAULT sensor, INFO timing)
    report = _report(STILL, lambda p: FaultyPort(p, "as_1_0"), byte_exact=True)

    assert not _failed(report), _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    verdict = {r.id: r.verdict for r in report.results}
    assert verdict["S6.1.2.epoch"] is verdict["S8.4.cpi_order"] is Verdict.NA
    assert "protocol 1.0" in next(r.evidence for r in report.results if r.id == "S6.2.fields")


def test_per_sensor_clock_with_every_sensor_faulted_may_skip_ticks():
    # 1.3: with wiring 2 a tick is SKIPPED only when every sensor is resynced at once
    report = _report("sim://still?rig=paper3&speed=live&missing=0,1,2&wiring=per_sensor",
                     byte_exact=True)

    assert not _failed(report), _lines(report, Verdict.FAIL)
    verdict = {r.id: r.verdict for r in report.results}
    assert verdict["S6.1.8.clock_per_sensor"] is Verdict.PASS


@pytest.mark.parametrize("fault, checks", BROKEN, ids=[f for f, _ in BROKEN])
def test_broken_device_fails_exactly_the_check_it_breaks(fault, checks):
    # answers_empty_frames: on a link that can damage bytes a NAK with tag 0 to the empty
    # frames may answer the suite's own bytes damaged on the way (review 140's F4), so it is
    # judged on the rig as the byte-exact link it is
    report = _report(STILL, lambda p: FaultyPort(p, fault),
                     byte_exact=fault == "answers_empty_frames")

    assert _failed(report) == checks, _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)


def test_device_that_never_flags_motion_fails_the_motion_clause():
    report = _report(MOVING, lambda p: FaultyPort(p, "motion_flag_cleared"))

    assert _failed(report) == {"S6.1.3.motion_flag"}, _lines(report, Verdict.FAIL)


def test_failure_evidence_names_what_was_seen():
    report = _report(STILL, lambda p: FaultyPort(p, "seq_skip"))

    (seq,) = [r for r in report.results if r.id == "S6.1.1.seq"]
    assert seq.clause == "S6.1.1" and "SAMPLE seq increments by 1 mod 2^16" in seq.title
    assert "saw" in seq.evidence and "->" in seq.evidence


def test_host_clock_check_is_inconclusive_when_the_host_stalls_not_failed():
    # the stream delivered 30 % slower than sent (the device clock seems fast) to a host that
    # stalls (150 ms bursts, as a loaded machine reads): the host cannot keep time (S7.4)
    report = _report(STILL, lambda p: SlowLink(p, stretch=0.30, burst_s=0.15), only=["S7.4"],
                     host_clock=True)
    verdict = {r.id: r.verdict for r in report.results}
    assert verdict["S7.4.clock"] is Verdict.INCONCLUSIVE, _lines(report, *Verdict)
    assert not _failed(report), _lines(report, Verdict.FAIL)


class _Logged:
    """The observer's log as a check reads it (the frames are all there already)."""

    def __init__(self, events):
        self.events = events

    def wait_device_time(self, us, start):
        return len(self.events)

    def ok(self, mtype, start, end):
        return [e for e in self.events[start:end] if e.type is mtype]


def test_the_return_window_counts_only_ticks_that_read_the_bus():
    # S6.1.8 (1.4, review 4's Q2): sensor 1 answered its ID in the tick before the INFO, but
    # sensor 0's long resync (50 held ticks) came first: it is OK 57 tick periods later, 7
    # ticks that read the bus. The window of 30 such ticks holds its REINIT (30 ms would not)
    status = [(ST_OK, ST_FAULT)] + [(ST_SKIPPED | ST_FAULT, ST_SKIPPED | ST_FAULT)] * 50 \
        + [(ST_FAULT, ST_FAULT)] * 6 + [(ST_FAULT, ST_OK | ST_REINIT)] + [(ST_FAULT, ST_OK)] * 40
    samples = [Event(Status.OK, 0, 0, b"", MsgType.SAMPLE,
                     {"seq": k, "t_us": 1000 * k, "sensors": [{"status": a}, {"status": b}]})
               for k, (a, b) in enumerate([(ST_OK, ST_FAULT)] + status)]
    s = Session(_Logged(samples[1:]), {"tick_hz": 1000, "frame_hz": 1000, "resync_skip_ticks": 50})

    window = _reading_window(s, samples[0], 0, 30)

    assert len(window) == 50 + 30 and window[57].fields["sensors"][1]["status"] & ST_REINIT
    assert not any(e.fields["sensors"][1]["status"] & ST_OK for e in window[:30])


def test_a_set_cpi_s_answer_is_waited_for_by_its_own_bound_at_a_slow_tick():
    # S8.1 (1.4, review 8's M1, review 11's L6): max(500 ms, (7 + resync_skip_ticks) tick
    # periods) for SET_CPI's answer (700 ms at 10 Hz: its CONFIGURATION tick at most 6 ticks
    # after the command's, the ACK in that tick's period), 500 ms for every other
    from mousepose.device.conformance import CPI_ANSWER_TICKS, cpi_answer_us
    from mousepose.device.observer import LinkFigures, Observer

    assert CPI_ANSWER_TICKS == 6   # firmware/test/host/test_cpi_bound.c: the searched worst
    obs = Observer.__new__(Observer)
    obs.figures = LinkFigures()
    obs.figures.rtt_ms = [10.0]
    obs.cpi_answer_us = cpi_answer_us({"tick_hz": 10, "resync_skip_ticks": 0})
    assert obs.answer_deadline_us(slow=True) == 700_000 + 20_000
    assert obs.answer_deadline_us() == 500_000 + 20_000
    obs.cpi_answer_us = cpi_answer_us({"tick_hz": 1000, "resync_skip_ticks": 1})   # 8 ms
    assert obs.cpi_answer_us == 8_000
    assert obs.answer_deadline_us(slow=True) == 500_000 + 20_000
    assert cpi_answer_us({"tick_hz": 1, "resync_skip_ticks": 0}) == 7_000_000
    # S8.1: SET_CPI's bound also grows by a tick per overrun tick between, as many as
    # S6.1.2.exact allows (1 % rounded up + max(tick_hz, 100) / 100): run_checks adds it
    from mousepose.device.conformance import cpi_overrun_us
    assert cpi_overrun_us({"tick_hz": 10, "resync_skip_ticks": 0}) == 200_000
    assert cpi_overrun_us({"tick_hz": 1000, "resync_skip_ticks": 1}) == 11_000


def test_bytes_queued_ahead_of_an_answer_widen_its_bound_by_their_wait():
    # S8.1 (1.4, review 61's M3): the line time of what the device queued ahead of an answer
    # is the link's. The SAMPLE before the answer shows it: it reached this host later, for
    # its t_us, than the least any SAMPLE of the run did
    from mousepose.device.observer import Logged, Observer
    from mousepose.protocol import MsgType
    from mousepose.protocol.stream import Event, Status

    def sample(dev_us):
        return Event(Status.OK, 0, 0, b"", MsgType.SAMPLE, {"seq": 0, "t_us": dev_us}, version=0x14)

    obs = Observer.__new__(Observer)
    # host clock 10 s ahead of the device's; the third SAMPLE came 150 ms late (a backlog)
    obs.log = [Logged(sample(t), 10.0 + t / 1e6 + late, t)
               for t, late in ((1_000_000, 0.002), (2_000_000, 0.0), (3_000_000, 0.150))]
    obs._least_offset_s = 10.0
    assert obs.queued_us(2) == 0
    assert abs(obs.queued_us(3) - 150_000) <= 1
    obs._least_offset_s = None      # nothing seen yet: no widening
    assert obs.queued_us(3) == 0


def test_a_dropped_health_is_judged_by_its_exact_share_of_the_dropped_bytes():
    # S10.1 (review 6's M5, review 7's H2), n = 3: a SAMPLE is 43 wire bytes, a periodic
    # HEALTH 53; a SAMPLE dropped before it reached the buffer is in frames_dropped only
    from mousepose.device.conformance import _healths_in_dropped

    def judged(grew, samples, want=1):
        return _healths_in_dropped(grew, samples, 43, 53, want)

    assert judged(53, 1)                 # one HEALTH and one SAMPLE that never reached it
    assert judged(53 + 43, 1)            # one HEALTH and one SAMPLE dropped at a full buffer
    assert judged(2 * 53 + 3 * 43, 5, want=2)
    assert not judged(43, 1)             # one SAMPLE's bytes only: the HEALTH was never sent
    assert not judged(0, 0)
    assert not judged(53, 0, want=2)     # 3 s apart needs two HEALTHs' bytes
    assert not judged(53 + 42, 1)        # bytes no frame has
    # review 17's M1: a NAK of S8.1.garbage_naks' burst dropped beyond S7.5's reserve adds its
    # 9 bytes, at most as many as bad_commands grew
    assert _healths_in_dropped(53 + 2 * 9, 0, 43, 53, 1, naks=20)
    assert not _healths_in_dropped(53 + 2 * 9, 0, 43, 53, 1, naks=1)
    assert not judged(53 + 9, 0)
