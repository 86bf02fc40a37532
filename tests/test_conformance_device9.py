"""Device 9's findings (issue 26, an independent device written from spec.md alone): the
suite's false FAILs on legal behaviour and the broken rules it let through.

Broken devices are the real firmware on the virtual rig behind ``FaultyPort`` (one rule broken
each, run with ``only`` the checks that judge it: a fraction of the full suite's time); the
check functions whose verdict is a matter of the stream alone are judged on synthetic streams.
"""

import socket
import threading

import pytest

from faulty_port import FaultyPort
from mousepose.device.conformance import (Session, Verdict, Window, _held, _rate, _skipped,
                                          _t_us)
from mousepose.device.link import DeviceLink, LinkLost, open_port
from mousepose.device.observer import LinkFigures, Logged, Observer
from mousepose.protocol import (ST_FAULT, ST_MOTION, ST_OK, ST_REINIT, ST_SKIPPED, MsgType,
                                StreamDecoder, encode_frame)
from mousepose.protocol.stream import Event, Status
from test_conformance_vrig import MISSING, REBOOT, STILL, _failed, _lines, _report

# fault, rig, the checks run (``only``), the checks that must fail
DEVICE9 = [
    ("late_ping_ack", STILL, ["S8.1"], {"S8.1.answer_time"}),                      # M1
    ("late_ack_dropping", STILL, ["S8.1"], {"S8.1.answer_time"}),                # 125's H1
    ("tx_bytes_phantom", STILL, ["S6.3"], {"S6.3.frames_dropped"}),              # 125's M2
    ("counts_empty_frames", STILL, ["S2.3"], {"S2.3.empty_frames"}),             # 129's F3
    ("tus_jitter", STILL, ["S7.4.spacing"], {"S7.4.spacing"}),                     # M2
    ("tus_offset", STILL, ["S7.4.spacing"], {"S7.4.spacing"}),                     # M2
    ("answer_info_kind0", STILL, ["S6.2.fields", "S6.2.1"], {"S6.2.1.answer_info"}),  # M4
    ("info_tag_wrong", STILL, ["S6.2.fields", "S6.2.1"], {"S6.2.1.answer_info"}),     # M4
    ("info_frame_hz_stale", STILL, ["S8.4.frame_rate"], {"S8.4.frame_rate"}),      # M9
    ("ping_token_wrong", STILL, ["S6.2.fields", "S8.1.ping", "S5.2", "S2.8"], {"S8.1.ping"}),  # M10
    ("skipped_one_sensor", MISSING, ["S6.1.8.skipped_seen"], {"S6.1.8.skipped_seen"}),  # M7
    ("wrong_version", STILL, ["S6.2.fields"], {"S6.2.fields"}),                    # M8
    ("no_suffix_search", STILL, ["S2.8"], {"S2.8.glued"}),                         # M5
    ("no_length_check", STILL, ["S8.3.bad_length"], {"S8.3.bad_length"}),          # M6
]


@pytest.mark.parametrize("fault, url, only, checks", DEVICE9, ids=[f for f, *_ in DEVICE9])
def test_device9_mutant_fails_the_check_of_its_rule(fault, url, only, checks):
    # late_ack_dropping: the SAMPLEs around its answer dropped, host time judges it
    clock = fault == "late_ack_dropping"
    report = _report(url, lambda p: FaultyPort(p, fault), only=only, byte_exact=True,
                     host_clock=clock)
    for _ in range(2 if fault == "late_ping_ack" else 0):
        # S8.1's allowance for the bytes queued ahead of an answer is how late the SAMPLE
        # before it reached this host: a loaded machine that stalls the reader widens it
        # (a late answer then passes, never a punctual one FAILs; the CI run of d810143,
        # with four reviews beside it): measure again, up to three times
        if _failed(report) == checks:
            break
        report = _report(url, lambda p: FaultyPort(p, fault), only=only, byte_exact=True)

    assert _failed(report) == checks, _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    if fault == "ping_token_wrong":      # judged in its place; the run goes on
        assert [r.id for r in report.results] == ["S6.2.fields", "S8.1.ping", "S5.2.newer_minor",
                                                  "S2.8.glued"]
    if fault == "wrong_version":
        (r,) = report.results
        assert "BAD_LENGTH" in r.evidence and "S5.3" in r.evidence, r.line()


def test_health_ticks_wrong_after_a_mid_run_reboot_fails_the_epoch():
    # M3: the boot that began during the run is judged too, not only one at the log's head
    report = _report(REBOOT, lambda p: FaultyPort(p, "health_ticks_off"),
                     only=["S6.1.1", "S6.1.2"], seconds=3.5, byte_exact=True)

    assert _failed(report) == {"S6.1.2.epoch"}, _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)


def test_a_late_ping_answer_does_not_widen_its_own_bound():
    # M1: the measured round trip (which holds the device's own answer time) widens the
    # bound by at most LINK_CAP_MS; a declared latency widens it
    figures = LinkFigures(rtt_ms=[700.0, 710.0])
    assert figures.allowance_ms == 100.0
    assert LinkFigures(rtt_ms=[700.0], declared_latency_ms=400.0).allowance_ms == 800.0
    assert LinkFigures(rtt_ms=[20.0]).allowance_ms == 40.0


# ---- F5: the reader keeps up ------------------------------------------------------------

def test_a_socket_port_is_read_in_whole_chunks_not_byte_by_byte():
    # F5: pySerial's socket:// says 1 byte waiting whenever any does, so reading in_waiting
    # bytes took one byte per call; 200 SAMPLE frames (8600 bytes) now take a few reads
    frames = b"".join(encode_frame(MsgType.SAMPLE, {"seq": k, "t_us": 1000 * k, "sensors": [
        {"status": ST_OK, "x_counts": 0, "y_counts": 0, "quality": 0}] * 3})
        for k in range(200))
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)

    def serve():
        conn, _ = server.accept()
        conn.recv(1)     # the port is open (pySerial's open discards what came before)
        conn.sendall(frames)
        conn.close()
    threading.Thread(target=serve, daemon=True).start()
    link = DeviceLink(open_port(f"socket://127.0.0.1:{server.getsockname()[1]}"))
    link.port.write(b"\x00")
    got, reads = [], 0
    try:
        while True:
            events = link.poll()
            reads += 1
            got += events
    except LinkLost:
        pass
    finally:
        link.port.close()
        server.close()

    assert [e.fields["seq"] for e in got] == list(range(200))
    assert reads < 50, reads     # byte by byte: 8600 reads


# ---- false FAILs judged on synthetic streams --------------------------------------------

INFO = {"n": 1, "tick_hz": 1000, "frame_hz": 250, "resync_skip_ticks": 1,
        "resync_first_ms": 16, "fallback_resync_ms": 2048, "wiring": 0, "sensors": [{}]}


def _sample(seq, t_us, *sensors):
    return Event(Status.OK, 0, 0, b"", MsgType.SAMPLE, {"seq": seq, "t_us": t_us, "n": len(sensors),
                 "sensors": [dict(status=st, x_counts=x, y_counts=0) for st, x in sensors]},
                 version=0x14)


def _health(t_us, ticks, dropped=0, sent=0):
    return Event(Status.OK, 0, 0, b"", MsgType.HEALTH, {
        "t_us": t_us, "ticks": ticks, "tick_overruns": 0, "frames_sent": sent,
        "frames_dropped": dropped, "tx_bytes_dropped": 0, "bad_commands": 0, "n": 1,
        "sensors": [{"read_errors": 0, "reinits": 0}]}, version=0x14)


def _session(events, **info):
    obs = Observer.__new__(Observer)
    obs.log = [Logged(e, 0.0, None) for e in events]
    obs.figures = LinkFigures()
    s = Session(obs, dict(INFO, **info))
    s.stream = Window(0, len(events), [e for e in events if e.type is MsgType.SAMPLE])
    s.health_waited = True
    return s


def test_a_return_s_fault_reinit_sample_may_carry_counts():
    # F3, S6.1.4 (1.4): an interval holding not-OK ticks, the first OK tick, then counted
    # reads is FAULT|REINIT with moved counts; a FAULT interval that stays faulted holds them
    ok, fault = ST_OK | ST_MOTION, ST_FAULT
    smp = [_sample(0, 4000, (ok, 100)), _sample(1, 8000, (fault, 100)),
           _sample(2, 12000, (fault, 100)), _sample(3, 16000, (fault | ST_REINIT | ST_MOTION, 96)),
           _sample(4, 20000, (ok, 90))]
    assert "1 frame pairs" in _held(_session(smp)) and "2 that begin or end" in _held(
        _session(smp))

    smp[2] = _sample(2, 12000, (fault, 101))
    with pytest.raises(Exception, match="in FAULT moved 100,0 -> 101,0 at seq 2"):
        _held(_session(smp))
    # but not by more than its counted reads (3 of at most 128 here): device 9's
    # counts_jump_on_reinit (+1000 at a return) and counts_reset_on_fault (to 0 at a fault)
    smp[2] = _sample(2, 12000, (fault, 100))
    smp[3] = _sample(3, 16000, (fault | ST_REINIT | ST_MOTION, 1100))
    with pytest.raises(Exception, match="moved 1000 on x at seq 3 in a FAULT|REINIT interval"):
        _held(_session(smp))
    smp[0], smp[3] = _sample(0, 4000, (ok, 5000)), _sample(3, 16000, (fault | ST_REINIT, 100))
    with pytest.raises(Exception, match="moved -4900 on x at seq 1 in a FAULT interval"):
        _held(_session(smp))


def _stream(step_us=4000, every=None, n=300):
    """SAMPLEs at 250 frames/s, every ``every``-th one dropped by the device (counted)."""
    return [_sample(k, step_us * (k + 1), (ST_OK, 0)) for k in range(n)
            if every is None or k % every != every - 1]


def test_a_rate_with_counted_drops_is_judged_by_seq():
    # F4, S10.1: 2 % of the SAMPLEs dropped and counted in HEALTH frames_dropped: the rate of
    # SAMPLEs produced (seq) is 250/s
    smp = _stream(every=50)
    s = _session([_health(0, 0)] + smp + [_health(1_300_000, 1300, dropped=6)])
    assert "= 250.00/s" in _rate(s) and "5 not received" in _rate(s)

    s = _session(_stream(step_us=4100))            # a device clock 2.5 % slow
    with pytest.raises(Exception, match="243.90/s, declared 250"):
        _rate(s)


def test_skipped_in_one_sensor_only_fails_and_in_every_sensor_passes():
    # M7, S6.1.status (1.4): SKIPPED in every sensor's status of a SAMPLE, or in none
    base = [_sample(k, 1000 * (k + 1), (ST_OK, 0), (ST_FAULT, 0)) for k in range(40)]
    every = list(base)
    every[20] = _sample(20, 21000, (ST_OK | ST_SKIPPED, 0), (ST_FAULT | ST_SKIPPED, 0))
    assert "1 resyncs" in _skipped(_session(every, n=2, frame_hz=1000, sensors=[{}, {}]))

    one = list(base)
    one[20] = _sample(20, 21000, (ST_OK | ST_SKIPPED, 0), (ST_FAULT, 0))
    with pytest.raises(Exception, match="some sensors' status only, e.g. seq 20"):
        _skipped(_session(one, n=2, frame_hz=1000, sensors=[{}, {}]))


def test_spacing_is_exact_at_1_4_and_on_the_healths_tick_grid():
    # M2, S6.1.2.exact: a SAMPLE one tick late (5000 then 3000 us) and SAMPLEs 500 us off the
    # HEALTH's grid fail; within a tick was 1.1's rule
    smp = _stream(n=20)
    assert "exact and on the tick grid" in _t_us(_session(smp + [_health(84000, 84)]))

    jitter = list(smp)
    jitter[10] = _sample(10, 45000, (ST_OK, 0))
    with pytest.raises(Exception, match="5000 us over 1 seq step"):
        _t_us(_session(jitter + [_health(84000, 84)]))
    s = _session(jitter + [_health(84000, 84)])
    s.minor = 1
    assert "spacings" in _t_us(s)

    off = [_sample(e.fields["seq"], e.fields["t_us"] + 500, (ST_OK, 0)) for e in smp]
    with pytest.raises(Exception, match="off the HEALTHs' tick grid"):
        _t_us(_session(off + [_health(84000, 84)]))


# ---- false FAILs that take commands: a scripted device -----------------------------------

class _Scripted:
    """A device told tick by tick (one tick of 1 ms per read): it boots after ``hold`` ticks
    (a BOOT INFO, then SAMPLEs every ``period`` ticks from seq 0), answers every command in
    the tick it arrives, and before its boot answers GET_INFO with product_id1 0 (S8.4.cpi:
    commands ahead of the stream's start are answered at once). Only what the checks below
    ask for; the frames go through the real encoder and decoder."""

    def __init__(self, hold: int, period: int):
        self.hold, self.period, self.tick = hold, period, 0
        self.seq, self.reset_at = 0, 0
        self.decoder = StreamDecoder()
        self.out = bytearray(b"\x00")         # S2.4: a delimiter at reset
        self.on_bytes = None
        self._tag = 0

    def next_tag(self):
        self._tag = self._tag % 255 + 1
        return self._tag

    def waiting(self):
        return False

    def _info(self, kind, tag):
        booted = self.tick >= self.hold
        return {"fw_major": 1, "fw_minor": 4, "fw_patch": 0, "n": 1, "tick_hz": 1000,
                "frame_hz": 1000 // self.period, "cpi": 1000, "baud": 1_000_000, "wiring": 0,
                "reset_cause": 1, "build_id": 0, "board": 0,
                "sensors": [{"product_id1": 0x30 if booted else 0, "product_id2": 0x70}],
                "info_kind": kind, "info_tag": tag}

    def send(self, mtype, **args):
        tag = self.next_tag()
        ack = {"tag": tag, "cmd": int(mtype), "value": args.get("token", 0)}
        self.out += encode_frame(MsgType.ACK, ack)
        if mtype is MsgType.GET_INFO:
            self.out += encode_frame(MsgType.INFO, self._info(1, tag))
        if mtype is MsgType.RESET_COUNTERS:
            self.reset_at = self.tick
        if mtype is MsgType.GET_HEALTH:
            sent = self.seq if not self.reset_at else self.seq - (self.reset_at + self.period
                                                                   - 1 - self.hold) // self.period
            self.out += encode_frame(MsgType.HEALTH, {
                "t_us": 1000 * self.tick, "ticks": self.tick - self.reset_at, "tick_overruns": 0,
                "frames_sent": max(0, sent), "frames_dropped": 0, "tx_bytes_dropped": 0,
                "bad_commands": 0, "sensors": [{"read_errors": 0, "reinits": 0}]})
        return tag

    def poll(self):
        self.tick += 1
        if self.tick == self.hold:
            self.out += encode_frame(MsgType.INFO, self._info(0, 0))
        if self.tick >= self.hold and (self.tick - self.hold) % self.period == 0:
            self.out += encode_frame(MsgType.SAMPLE, {"seq": self.seq, "t_us": 1000 * self.tick,
                                     "sensors": [{"status": ST_OK, "x_counts": 0,
                                                  "y_counts": 0, "quality": 30}]})
            self.seq += 1
        data, self.out = bytes(self.out), bytearray()
        return self.decoder.feed(data)


def _scripted_session(dev: _Scripted) -> Session:
    obs = Observer(dev)
    s = Session(obs, dev._info(1, 0))
    s.info["frame_hz"] = 1000 // dev.period
    return s


def test_an_info_answered_during_the_boot_hold_is_not_a_product_id1_fail():
    # F1, S8.4.cpi: a device that boots as the port opens answers GET_INFO during its 320 ms
    # hold, product_id1 0 (not yet probed), before its BOOT INFO; the check asks again once
    # the stream runs. S2.4 sees the boot though an ACK is its first frame
    from mousepose.device.conformance import _boot_delimiter, _product_id1

    s = _scripted_session(_Scripted(hold=320, period=1))
    assert _product_id1(s) == "sensor 0: OK 0x30"
    assert s.obs.log[0].event.type is MsgType.ACK
    assert "the boot's first frame (ACK) at stream offset 1" in _boot_delimiter(s)


def test_reset_counters_at_a_low_frame_rate_is_not_a_seq_restart():
    # F2, S6.3.1: at 50 frames/s the HEALTH asked right after RESET_COUNTERS comes before any
    # SAMPLE after it (frames_sent 0, rightly); seq is judged on the SAMPLE after the ACK
    from mousepose.device.conformance import _reset

    dev = _Scripted(hold=0, period=20)
    s = _scripted_session(dev)
    s.obs.wait_device_time(100_000)
    assert "seq went on" in _reset(s)
    assert dev.seq > 6


def test_reinits_are_judged_between_two_healths_of_a_joined_boot():
    # no_reinit_flag (device 9): a return counted in reinits with no REINIT flag, on a stream
    # the suite joined (no boot seen): judged from the HEALTH before
    from mousepose.device.conformance import _reinits_boot

    def health(t_us, reinits):
        h = _health(t_us, t_us // 1000)
        h.fields["sensors"] = [{"read_errors": 0, "reinits": reinits}]
        return h
    smp = [_sample(k, 1000 * (k + 1), (ST_OK, 0)) for k in range(30)]
    flagged = list(smp)
    flagged[12] = _sample(12, 13000, (ST_OK | ST_REINIT, 0))
    tail = [_sample(k, 1000 * (k + 1), (ST_OK, 0)) for k in (30, 31)]   # Q in the log
    assert "reinits never grew" in _reinits_boot(
        _session([health(0, 4)] + flagged + [health(20000, 5)] + tail))
    with pytest.raises(Exception, match="1 more than in the HEALTH before, but the SAMPLEs between flag REINIT for 0 returns"):
        _reinits_boot(_session([health(0, 4)] + smp + [health(20000, 5)] + tail))


def test_the_host_clock_check_is_inconclusive_when_this_host_reads_behind():
    # F5, S7.4: a backlog growing over the window (the last quarter read 1.3 s late, every
    # read leaving more waiting) looks like a slow device clock; reads that emptied the port
    # show the clocks. The same offsets from prompt reads are the device's: FAIL
    from mousepose.device.conformance import _clock, _Fail, _Inconclusive

    def session(behind, drift=None):
        smp = _stream(step_us=1000, n=2000)
        s = _session(smp, frame_hz=1000)
        s.obs.log = [Logged(e, (10.0 + k / 1000 * drift) if drift else
                            10.0 + k / 1000 * (1.3 if k >= 1500 else 1.0)
                            - (0.5 if k >= 1500 else 0), e.fields["t_us"], behind and k >= 1500)
                     for k, e in enumerate(smp)]
        return s
    with pytest.raises(_Inconclusive, match="reader was behind the stream"):
        _clock(session(True))
    # review 84's M1: prompt reads whose least delay bends within the window: the link's
    # floor moved, not the clock; a steady 3 % drift is the clock's: FAIL
    with pytest.raises(_Inconclusive, match="did not keep to one line"):
        _clock(session(False))
    with pytest.raises(_Fail, match="device clock runs at"):
        _clock(session(False, drift=1.03))


def test_the_boot_delimiter_is_judged_after_a_boot_hold_that_answers_commands():
    # F1's runs: S2.4 ran during the hold (only answers logged yet) and said "joined"
    from mousepose.device.conformance import _boot_delimiter

    s = _scripted_session(_Scripted(hold=320, period=1))
    s.command(MsgType.PING, token=7)
    assert "the boot's first frame (ACK) at stream offset 1" in _boot_delimiter(s)


def test_a_frame_cut_by_a_reset_is_the_resets_not_a_crc_fail():
    # device 9's Q1, S2.4 (1.4): a reset cuts the SAMPLE being sent; the cut bytes and the new
    # boot's delimiter are one damaged frame, legal on a link that cannot damage bytes. A
    # damaged frame anywhere else on such a link is the device's
    from mousepose.device.conformance import _crc_whole_run

    def smp(seq, t_us):
        return encode_frame(MsgType.SAMPLE, {"seq": seq, "t_us": t_us, "sensors": [
            {"status": ST_OK, "x_counts": 0, "y_counts": 0, "quality": 30}]})
    boot_info = dict(_Scripted(hold=0, period=1)._info(0, 0), reset_cause=2)
    old = b"".join(smp(k, 1000 * (k + 400)) for k in range(20))
    new = encode_frame(MsgType.INFO, boot_info) + b"".join(
        smp(k, 1000 * (k + 5)) for k in range(20))
    cut = smp(20, 420_000)[:9] + b"\x00"

    def session(stream):
        s = _session(StreamDecoder().feed(stream))
        s.byte_exact = True
        return s
    assert "none damaged but 1 cut by a reset (S2.4)" in _crc_whole_run(session(old + cut + new))
    with pytest.raises(Exception, match="1 of 42 frames damaged on a link that cannot"):
        _crc_whole_run(session(old[:len(old) // 2] + cut + old[len(old) // 2:] + new))


def test_answers_late_on_a_link_no_command_crossed_quickly_are_inconclusive():
    # S10.1 (1.4, review 71's M4): the allowance trusts at most 100 ms of measured round trip
    # (a device late on PING must not widen its own bound: late_ping_ack). When no command of
    # the run came back sooner than 150 ms (a radio link), an answer late by no more than
    # twice that less the 100 ms allowed is INCONCLUSIVE; later, or when any command came
    # back quickly (late_ping_ack's prompt NAKs), it FAILs
    from mousepose.device.conformance import _answer_time, _Certain, _Inconclusive

    def judged(least_ms, late_by_ms, declared=0.0):
        s = _session([_sample(0, 4000, (ST_OK, 0))])
        s.obs.figures = LinkFigures(rtt_ms=[150.0] * 5, declared_latency_ms=declared)
        s.obs.figures.note_rtt(least_ms)
        bound = 700_000
        s.obs.figures.late.append(("PING (tag 3)", bound + int(late_by_ms * 1000), bound))
        return _answer_time(s)

    with pytest.raises(_Inconclusive, match="no command of the run was answered within 150 ms"):
        judged(150, 200)                 # 2 * 150 - 100 = 200 ms the cap left out
    with pytest.raises(_Certain, match="1 answers later than S8.1's bound"):
        judged(150, 201)
    with pytest.raises(_Certain):
        judged(20, 50)                   # a command came back in 20 ms: the link is fast
    with pytest.raises(_Certain):
        judged(150, 150, declared=20.0)  # a declared latency is the link's: judged by it


def test_a_health_queued_three_ticks_late_counts_the_return_of_its_queuing_instant():
    # S6.3 reinits, S7.6 (review 74's H3): frame_hz = tick_hz = 1000, a joined boot. The
    # HEALTH due at tick 1326 is queued behind the SAMPLEs of ticks 1327..1329 (a main loop
    # three ticks behind) and counts the return flagged REINIT at tick 1329: its queuing
    # instant comes before the next SAMPLE's (tick 1330) queuing, within a frame period of
    # it (S7.5: one SAMPLE waits at most), not within two frame periods of its tick
    from mousepose.device.conformance import _reinits_boot

    def health(t_us, reinits):
        h = _health(t_us, t_us // 1000)
        h.fields["sensors"] = [{"read_errors": 0, "reinits": reinits}]
        return h

    def status(tick):
        return ST_FAULT if 1320 <= tick < 1329 else ST_OK | ST_REINIT if tick == 1329 else ST_OK
    smp = [_sample(k - 327, 1000 * k, (status(k), 0)) for k in range(1300, 2400)]
    at = {e.fields["t_us"] // 1000: i for i, e in enumerate(smp)}
    events = ([health(1_300_000 - 1000, 0)] + smp[:at[1329] + 1] + [health(1_326_000, 1)]
              + smp[at[1329] + 1:at[2326] + 1] + [health(2_326_000, 1)] + smp[at[2326] + 1:])
    assert "reinits never grew" in _reinits_boot(_session(events, frame_hz=1000))
    # the return not counted by then, nor by the next HEALTH: still caught
    late = [health(1_300_000 - 1000, 0)] + smp[:at[1329] + 1] + [health(1_326_000, 0)] \
        + smp[at[1329] + 1:at[2326] + 1] + [health(2_326_000, 0)] + smp[at[2326] + 1:]
    with pytest.raises(Exception, match="but 1 SAMPLEs between"):
        _reinits_boot(_session(late, frame_hz=1000))
