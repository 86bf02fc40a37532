"""Device 11's findings (issue 26, /work/device11/report.md: a device written from spec.md
alone): legal behaviour the suite failed and broken rules it let through.

Devices are the real firmware on the virtual rig behind ``FaultyPort`` (tests/faulty_port.py),
altered the way the finding says."""

import pytest

from faulty_port import DEVICE11_FAULTS, FaultyPort
from mousepose.device.conformance import Verdict, _Fail
from test_conformance_vrig import STILL, _failed, _lines, _report


def test_a_1_3_device_may_send_a_sample_between_get_infos_ack_and_its_info():
    # S6.2.1 (1.4: "a SAMPLE or periodic HEALTH between an ACK and its INFO (a 1.3 or older
    # device may send one there)"): S8.1.answer_first FAILed it as a 1.4 device
    assert "as_1_3_sample_between" in DEVICE11_FAULTS
    report = _report(STILL, lambda p: FaultyPort(p, "as_1_3_sample_between"), byte_exact=True)

    assert not _failed(report), _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    first = next(r for r in report.results if r.id == "S8.1.answer_first")
    assert first.verdict is Verdict.PASS and "legal at 1.3" in first.evidence, first.evidence
    assert "protocol 1.3" in next(r.evidence for r in report.results if r.id == "S6.2.fields")


def test_a_command_buffer_over_255_bytes_is_legal_before_1_4_only():
    # S8.3 (1.4): a command buffer holds 16 .. 255 bytes; device 11's 600-byte one answered the
    # suite's 300-byte run NAK FRAMING, which no older minor forbade
    old = _report(STILL, lambda p: FaultyPort(p, "as_1_3_big_buffer"), byte_exact=True,
                  only=["S8.3", "S6.2.fields"])
    assert not _failed(old), _lines(old, Verdict.FAIL, Verdict.INCONCLUSIVE)
    assert {r.id: r.verdict for r in old.results}["S8.3.oversize"] is Verdict.NA
    new = _report(STILL, lambda p: FaultyPort(p, "big_buffer"), byte_exact=True, only=["S8.3"])
    assert _failed(new) == {"S8.3.oversize"}, _lines(new, Verdict.FAIL, Verdict.INCONCLUSIVE)


def test_a_health_before_the_boots_first_sample_at_one_frame_a_second():
    # S6.3.2, S7.6 (device 11's b23): at frame_hz 1 the first periodic HEALTH (tick B +
    # tick_hz) may go out before seq 0, produced in the same tick; the pair is judged from the
    # first HEALTH with a SAMPLE of its boot before it, not FAILed for "no SAMPLE before"
    from mousepose.device.conformance import _health
    from test_conformance_device9 import _health as health, _sample, _session
    from mousepose.protocol import ST_OK

    events = []
    for k in range(4):
        events += [health(1_000_000 * (k + 1), 1000 * (k + 1), sent=k),
                   _sample(k, 1_000_000 * (k + 1), (ST_OK, 0))]
    assert "2 from the last stretch" in _health(_session(events, frame_hz=1))
    events[-2] = health(4_000_000, 4000, sent=4)      # one SAMPLE too many in HEALTH's count
    with pytest.raises(_Fail, match="HEALTH says 3 SAMPLEs produced"):
        _health(_session(events, frame_hz=1))


def test_samples_dropped_across_a_health_count_from_the_health_before_the_last_sent_one():
    # S6.3.2 (1.4, review 19's M3): at 10 frames/s seq 0 .. 14 sent, 15 .. 29 dropped and
    # counted, HEALTHs at 1, 2 and 3 s: the last SAMPLE received before the 3 s HEALTH (seq 14)
    # came before the 2 s one, so the drops seq cannot show there (15) run from the 1 s
    # HEALTH, not from the 2 s one (10)
    from mousepose.device.conformance import _health
    from test_conformance_device9 import _health as health, _sample, _session
    from mousepose.protocol import ST_OK

    def stream(sent_at_3s):
        smp = {k: _sample(k, 100_000 * (k + 1), (ST_OK, 0)) for k in range(15)}
        out = [smp[k] for k in range(10)] + [health(1_000_000, 1000, sent=10)]
        out += [smp[k] for k in range(10, 15)] + [health(2_000_000, 2000, sent=15, dropped=5)]
        return out + [health(3_000_000, 3000, sent=sent_at_3s, dropped=15)]

    assert "20 from the last stretch" in _health(_session(stream(15), frame_hz=10))
    with pytest.raises(_Fail, match="HEALTH says 21 SAMPLEs produced"):
        _health(_session(stream(16), frame_hz=10))      # one SAMPLE sent that never came


def test_an_unanswered_ping_in_the_handshake_fails_s8_1_not_s6_2():
    # device 11's drop_ping: the handshake's PINGs (the link's round trip) are the first
    # commands; one never answered stops the run, and the one result names S8.1's rule
    report = _report(STILL, lambda p: FaultyPort(p, "drop_ping"), byte_exact=True)

    assert _failed(report) == {"S8.1.ping"}, _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    assert "no answer to PING" in report.results[0].evidence


def test_a_set_cpi_acked_before_its_configuration_write_fails_cpi_order():
    # S8.4.cpi (device 11's cpi_ack_early): ACKed at once, its CONFIGURATION written later and
    # no SAMPLE closing the old cpi's interval, so every step across the ACK looks like one
    # frame period. The ACK must follow a SAMPLE at least 2 ticks after the newest SAMPLE the
    # host had when it sent the command (the command's tick is no earlier than that one's)
    from mousepose.device.conformance import _cpi_step
    from mousepose.protocol import MsgType, ST_OK, encode_frame
    from test_conformance_device9 import _Scripted, _scripted_session

    class Device(_Scripted):
        def __init__(self, early: bool):
            super().__init__(hold=0, period=10)     # 100 frames/s at 1 kHz: S8.4.cpi's rate
            self.early, self.config_at = early, None

        def send(self, mtype, **args):
            if mtype is not MsgType.SET_CPI:
                return super().send(mtype, **args)
            tag = self.next_tag()
            ack = encode_frame(MsgType.ACK, {"tag": tag, "cmd": int(mtype), "value": args["cpi"]})
            if self.early:
                self.out += ack
            else:            # unlock at T + 1, CONFIGURATION at T + 2: its SAMPLE, then the ACK
                self.config_at, self.ack = self.tick + 2, ack
            return tag

        def poll(self):
            if self.config_at == self.tick + 1:
                self.tick += 1
                self.out += encode_frame(MsgType.SAMPLE, {
                    "seq": self.seq, "t_us": 1000 * self.tick, "sensors": [
                        {"status": ST_OK, "x_counts": 0, "y_counts": 0, "quality": 30}]})
                self.seq += 1
                self.out += self.ack
                self.hold, self.config_at = self.tick, None   # the grid goes on from here
                data, self.out = bytes(self.out), bytearray()
                return self.decoder.feed(data)
            return super().poll()

    right = _scripted_session(Device(early=False))
    right.obs.wait_device_time(50_000)
    step, seqs, _ = _cpi_step(right, 1600)
    assert (step, seqs) == (10_000, 1)
    early = _scripted_session(Device(early=True))
    early.obs.wait_device_time(50_000)
    with pytest.raises(_Fail, match="at least 2 ticks after the command's tick"):
        _cpi_step(early, 1600)


def test_a_boot_at_the_head_of_the_log_without_its_boot_info_is_inconclusive():
    # S6.2.1 (device 11's no_boot_info, a device that boots as the port opens): the log's first
    # SAMPLE is seq 0 a few hundred ms after reset, with no BOOT INFO before it. The virtual
    # rig runs its boot ahead of real time (seq 0 is read within 2 ms of the open), so host
    # time cannot tell it from a port opened between a BOOT INFO and seq 0: INCONCLUSIVE, not
    # NOT APPLICABLE (where host time can tell, it FAILs: the test below)
    report = _report(STILL, lambda p: FaultyPort(p, "no_boot_info"), byte_exact=True,
                     only=["S6.2.1"])
    verdict = {r.id: (r.verdict, r.evidence) for r in report.results}
    assert verdict["S6.2.1.boot_info"][0] is Verdict.INCONCLUSIVE, verdict["S6.2.1.boot_info"]
    assert "a boot's first by its clock" in verdict["S6.2.1.boot_info"][1]
    assert not _failed(report), _lines(report, Verdict.FAIL)


def test_a_boot_at_the_head_without_its_boot_info_is_judged_by_host_time_since_the_open():
    # review 123's M3: the BOOT INFO goes out a frame period before seq 0 (S7.2), on the same
    # link: seq 0 within that (and the link's allowance, 100 ms) of the open, no BOOT INFO
    # before it, the port may have opened after it; seq 0 2 s after the open, it would have
    # come
    from mousepose.device.conformance import _boot_first, _Inconclusive
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _sample, _session
    s = _session([_sample(k, 330_000 + 1000 * k, (ST_OK, 0)) for k in range(50)], frame_hz=1000)
    s.obs.opened_s = -0.05              # the log's host times are 0.0: 50 ms after the open
    with pytest.raises(_Inconclusive, match="the port opened between the BOOT INFO and seq 0"):
        _boot_first(s)
    s.obs.opened_s = -2.0               # 2 s after it: the BOOT INFO would have come
    with pytest.raises(_Fail, match="after this host opened the port"):
        _boot_first(s)


# 6 sensors: the firmware's default frame_hz is 500 at 1 kHz, two ticks a frame
TWO_TICKS = "sim://still?rig=ring8&speed=live"


def test_samples_and_healths_share_the_boot_ticks_phase():
    # S7.2, S7.6 (1.4, device 11's sample_tus_early): both count from the boot tick B, so in a
    # boot seen from its BOOT INFO, before any SET_FRAME_RATE or SET_CPI, every SAMPLE's t_us
    # and every periodic HEALTH's agree mod the frame period
    right = _report(TWO_TICKS, byte_exact=True, only=["S7.2", "S6.2.fields"])
    phase = next(r for r in right.results if r.id == "S7.2.phase")
    assert phase.verdict is Verdict.PASS and "2000 us frames" in phase.evidence, phase.evidence
    early = _report(TWO_TICKS, lambda p: FaultyPort(p, "sample_tus_early"), byte_exact=True,
                    only=["S7.2", "S7.4.spacing"])
    assert _failed(early) == {"S7.2.phase"}, _lines(early, Verdict.FAIL, Verdict.INCONCLUSIVE)


def test_a_100_hz_gyro_build_with_s6_1_9_5s_own_filter_passes_the_info_check():
    # S6.1.9.5, S6.1.9.8 (device 11's b30): at tick_hz 100 an MPU-6050 runs at SMPLRT_DIV
    # 1000 / 100 - 1 = 9 (a 100 Hz output rate) with DLPF_CFG 2 (98 Hz); no rule bounds the
    # bandwidth by the output rate, so the INFO is in range
    from mousepose.device.conformance import Session
    from mousepose.device.conformance_gyro import _info

    info = {"tick_hz": 100, "gyro": 1, "gyro_chip": 1, "gyro_addr": 0x68, "gyro_who_am_i": 0x68,
            "gyro_range_dps": 500, "gyro_lsb_per_dps_x1000": 65500, "gyro_read_hz": 100,
            "gyro_odr_hz": 100, "gyro_lpf_hz": 98}
    assert "ODR 100 Hz, low-pass 98 Hz" in _info(Session(None, info))
    with pytest.raises(_Fail, match="low-pass 0 Hz"):
        _info(Session(None, dict(info, gyro_lpf_hz=0)))


def test_samples_dropped_and_counted_while_garbage_naks_fill_a_slow_line_keep_sampling():
    # S8.2, S7.5 (device 11's 9600-baud b33): the NAKs of the suite's garbage burst leave no
    # room for SAMPLEs on a slow line, so the device drops two and counts them; it never stopped
    # sampling: the check counts SAMPLEs produced, by seq
    from types import SimpleNamespace

    from mousepose.device.conformance import _garbage_stream, _seq
    from mousepose.protocol import MsgType, NakReason, encode_frame
    from test_conformance_device9 import _Scripted, _scripted_session

    class SlowLine(_Scripted):
        def __init__(self, counted: bool):
            super().__init__(hold=0, period=100)          # 10 frames/s at 1 kHz
            self.drop, self.dropped, self.counted = 0, 0, counted
            self.port = SimpleNamespace(write=self.write, flush=lambda: None)

        def send(self, mtype, **args):
            if mtype is not MsgType.GET_HEALTH:
                return super().send(mtype, **args)
            tag = self.next_tag()
            self.out += encode_frame(MsgType.ACK, {"tag": tag, "cmd": int(mtype), "value": 0})
            counted = self.dropped if self.counted else 0
            self.out += encode_frame(MsgType.HEALTH, {
                "t_us": 1000 * self.tick, "ticks": self.tick, "tick_overruns": 0,
                "frames_sent": self.seq - self.dropped, "frames_dropped": counted,
                "tx_bytes_dropped": 23 * counted, "bad_commands": 0,
                "sensors": [{"read_errors": 0, "reinits": 0}]})
            return tag

        def write(self, data):
            for _ in range(data.count(b"\x00")):         # every garbage frame: NAK FRAMING
                self.out += encode_frame(MsgType.NAK, {"tag": 0, "cmd": 0,
                                                       "reason": int(NakReason.FRAMING)})
            self.drop = 2

        def poll(self):
            events = super().poll()
            if self.drop and any(e.ok and e.type is MsgType.SAMPLE for e in events):
                self.drop -= 1                            # dropped whole (counted: S7.5)
                self.dropped += 1
                return [e for e in events if not (e.ok and e.type is MsgType.SAMPLE)]
            return events

    s = _scripted_session(SlowLine(counted=True))
    s.obs.wait_device_time(300_000)
    assert "while 20 garbage frames went in" in _garbage_stream(s)
    # the same gap with HEALTH counting no drop (dropped uncounted, or seq went on while
    # sampling paused): sampling went on, so S8.2 passes; S6.1.1.seq, which judges every
    # SAMPLE of the log, FAILs the gap
    s = _scripted_session(SlowLine(counted=False))
    s.obs.wait_device_time(300_000)
    assert "while 20 garbage frames went in" in _garbage_stream(s)
    with pytest.raises(_Fail, match=r"saw 3 -> 6"):
        _seq(s)


def test_a_later_minor_device_without_a_gyro_sends_the_block_of_a_gyro_less_device():
    # S6.1.9.1 (1.4's rule for later minors, device 11's 1.5 build): the block on every SAMPLE,
    # status 0x02 and sums 0; the suite applied 1.4's "never" to it
    report = _report(STILL, lambda p: FaultyPort(p, "as_1_5_gyroless"), byte_exact=True)

    assert not _failed(report), _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    block = next(r for r in report.results if r.id == "S6.1.9.1.block")
    assert block.verdict is Verdict.PASS and "a 1.5 device" in block.evidence, block.evidence


def test_a_boot_whose_hold_answered_this_host_must_send_its_boot_info():
    # S6.2.1 (device 11's Q-L9): the device answered GET_INFO in its boot hold (product_id1 0,
    # before its probe, S8.4.cpi), so the port was open when the BOOT INFO was due: its
    # absence is certain, not a port opened too late
    from mousepose.device.conformance import _boot_first, _Certain
    from mousepose.protocol import MsgType
    from test_conformance_device9 import _Scripted, _scripted_session

    class NoBootInfo(_Scripted):
        def poll(self):
            events = super().poll()
            return [e for e in events if not (e.ok and e.type is MsgType.INFO
                                              and e.fields["info_kind"] == 0)]

    for dev, fails in ((_Scripted(hold=320, period=2), False),
                       (NoBootInfo(hold=320, period=2), True)):
        s = _scripted_session(dev)
        s.command(MsgType.GET_INFO)                   # answered at once, in the boot hold
        s.obs.wait_device_time(400_000)
        if fails:
            with pytest.raises(_Certain, match="yet no BOOT INFO came before seq 0"):
                _boot_first(s)
        else:
            assert "1 boot(s) seen (the first at the head of the log" in _boot_first(s)


def test_a_set_cpi_s_closing_sample_is_not_judged_for_the_boot_phase():
    # S7.2.phase (review 29's H1): a SET_CPI's closing SAMPLE comes before its ACK in the
    # CONFIGURATION tick, off the frame grid; the phase is judged up to the SAMPLE before it
    from mousepose.device.conformance import _phase
    from mousepose.protocol import MsgType, ST_OK
    from mousepose.protocol.stream import Event, Status
    from test_conformance_device9 import _health as health, _sample, _session

    info = Event(Status.OK, 0, 0, b"", MsgType.INFO, dict(frame_hz=500, tick_hz=1000,
                 info_kind=0, n=1), version=0x14)
    ack = Event(Status.OK, 0, 0, b"", MsgType.ACK, {"tag": 1, "cmd": int(MsgType.SET_CPI),
                                                   "value": 1600}, version=0x14)
    # boot tick B = 326: seq k at tick 328 + 2k, the HEALTH at 1326; a SET_CPI closing at 1329
    smp = [_sample(k, (328 + 2 * k) * 1000, (ST_OK, 0)) for k in range(600)]
    events = [info] + smp[:499] + [health(1_326_000, 1326)] + smp[499:501]
    events += [_sample(501, 1_329_000, (ST_OK, 0)), ack]
    assert "2000 us frames, 1 stretch(es) between HEALTHs" in _phase(_session(events, frame_hz=500))


def _boot_info_at(frame_hz: int):
    """A 1.4 BOOT INFO (info_kind 0) at 1 kHz, n = 1."""
    from mousepose.protocol import MsgType
    from mousepose.protocol.stream import Event, Status
    return Event(Status.OK, 0, 0, b"", MsgType.INFO, dict(frame_hz=frame_hz, tick_hz=1000,
                 info_kind=0, n=1), version=0x14)


def _overrun_health(tick: int, overruns: int):
    """A periodic HEALTH due at clock tick ``tick`` (1 kHz) after ``overruns`` overrun ticks."""
    from test_conformance_device9 import _health
    h = _health(tick * 1000, tick - overruns)
    h.fields["tick_overruns"] = overruns
    return h


def test_an_overrun_tick_moves_the_phase_of_samples_and_healths_alike():
    # S7.2.phase (review 31's H1): an overrun tick moves every later SAMPLE and periodic HEALTH
    # by a tick period (S6.1.2.exact); the wire does not say where it fell, so the phase is
    # judged only between periodic HEALTHs with equal tick_overruns. 10 ticks a frame, B = 326
    from mousepose.device.conformance import _Fail, _phase
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _sample, _session

    info, health = _boot_info_at(100), _overrun_health

    def boot(early: bool):
        # SAMPLE k at tick 336 + 10k; one overrun tick at 1500 moves seq 118 on by one tick;
        # HEALTHs due at 1326, 2326 (+1), 3326 (+1)
        events = [info]
        for k in range(300):
            t = 336 + 10 * k + (k >= 117) - early
            events.append(_sample(k, t * 1000, (ST_OK, 0)))
            if t + early == 1326:
                events.append(health(1326, 0))
            if t + early == 2327:
                events.append(health(2327, 1))
        return events

    got = _phase(_session(boot(False), frame_hz=100))    # the old check: 6000 and 7000 us, FAIL
    assert "10000 us frames, 1 stretch(es) between HEALTHs" in got, got
    with pytest.raises(_Fail, match="both count from the boot tick B|seconds after B"):
        _phase(_session(boot(True), frame_hz=100))    # device 11's sample_tus_early


def test_a_sample_queued_before_a_late_health_belongs_to_the_stretch_of_its_t_us():
    # S7.2.phase (review 74's H2): a late main loop may queue a SAMPLE of a later tick before
    # a periodic HEALTH (S7.6). frame_hz 500, B = 326: SAMPLEs on even ms; the HEALTH due at
    # 1326 (tick_overruns 0); tick 1327 overruns, so seq 500 comes at 1329 ms, odd, and is
    # queued before that HEALTH. By t_us it opens the next stretch (tick_overruns 1), which
    # is not judged against the first; by stream order it would FAIL the first
    from mousepose.device.conformance import _Fail, _phase
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _sample, _session

    info, health = _boot_info_at(500), _overrun_health

    def boot(odd: int | None):
        # seq k at 328 + 2k ms up to seq 499 (1326 ms), then 1329 + 2(k - 500) ms
        t = [328 + 2 * k if k < 500 else 1329 + 2 * (k - 500) for k in range(1600)]
        if odd is not None:
            t[odd] += 1         # a SAMPLE off the phase, no overrun
        smp = [_sample(k, x * 1000, (ST_OK, 0)) for k, x in enumerate(t)]
        return ([info] + smp[:501] + [health(1326, 0)] + smp[501:999]
                + [health(2327, 1)] + smp[999:1500] + [health(3327, 1)] + smp[1500:])

    got = _phase(_session(boot(None), frame_hz=500))
    assert "2000 us frames, 2 stretch(es) between HEALTHs" in got, got
    with pytest.raises(_Fail, match="both count from the boot tick B"):
        _phase(_session(boot(300), frame_hz=500))    # seq 300 at an odd ms: still caught


def test_a_long_run_is_answered_at_its_delimiter_not_at_the_overflow():
    # S2.8 (1.4, device 11's nak_at_overflow, which passed): "answered NAK OVERSIZE ... at its
    # delimiter (not when the buffer overflows)": S8.3.oversize sends the 300-byte run, waits
    # 200 ms of device time, then its 0x00
    right = _report(STILL, byte_exact=True, only=["S8.3"])
    (r,) = [r for r in right.results if r.id == "S8.3.oversize"]
    assert r.verdict is Verdict.PASS and "at the run's delimiter" in r.evidence, r.line()
    early = _report(STILL, lambda p: FaultyPort(p, "nak_at_overflow"), byte_exact=True,
                    only=["S8.3"])
    assert _failed(early) == {"S8.3.oversize"}, _lines(early, Verdict.FAIL, Verdict.INCONCLUSIVE)
    assert "before its delimiter was sent" in next(
        x.evidence for x in early.results if x.id == "S8.3.oversize")


def test_read_errors_count_the_ticks_of_a_fault_between_two_healths():
    # S6.3 (1.4, device 11's read_errors_frozen, which passed in short fault windows): a FAULT
    # SAMPLE after a FAULT SAMPLE covers ticks the sensor was not OK throughout, each counted
    # in read_errors; 1 kHz, a SAMPLE a tick, sensor 0 FAULT for SAMPLEs 300 .. 599
    from mousepose.device.conformance import _read_errors
    from mousepose.protocol import ST_FAULT, ST_OK, ST_REINIT
    from test_conformance_device9 import _health, _sample, _session

    def run(counted: int):
        events = [_health(1_000_000, 1000)]
        for k in range(1000):
            st = ST_FAULT if 300 <= k < 600 else ST_OK | (ST_REINIT if k == 600 else 0)
            events.append(_sample(k, 1_001_000 + 1000 * k, (st, 0)))
        h2 = _health(2_000_000, 2000)
        h2.fields["sensors"] = [{"read_errors": counted, "reinits": 1}]
        # two SAMPLEs after the last HEALTH: the log holds its queuing bound (Q, S10.1)
        after = [_sample(k, 1_001_000 + 1000 * k, (ST_OK, 0)) for k in (1000, 1001)]
        return _read_errors(_session(events + [h2] + after, frame_hz=1000))

    assert "0: FAULT in part, +300 >= 297" in run(300)
    with pytest.raises(_Fail, match="FAULT through 297 ticks or more .* yet read_errors \\+0"):
        run(0)


def test_samples_lost_uncounted_where_naks_fill_the_line_fail_s6_1_1_seq():
    # S6.1.1, S7.5 (device 11's drop_uncounted, which only S8.2.sampling_on saw, INCONCLUSIVE):
    # the SAMPLE after each NAK is lost and counted nowhere (frames_sent counts it), over a
    # link that cannot lose bytes; S6.1.1.seq judges every SAMPLE of the log, the garbage's
    # stretch included
    # (when the lost SAMPLE is the last before a HEALTH, that HEALTH's frames_sent counts one
    # the host never got, which S6.3.2.produced FAILs too: the same broken count; and
    # S6.3.frames_dropped, which sums the seqs missing between two HEALTHs against the drops
    # counted)
    report = _report(STILL, lambda p: FaultyPort(p, "drop_uncounted"), byte_exact=True)
    failed = _failed(report)
    assert "S6.1.1.seq" in failed and failed <= {"S6.1.1.seq", "S6.3.2.produced",
                                                 "S6.3.frames_dropped"}, _lines(
        report, Verdict.FAIL, Verdict.INCONCLUSIVE)
    assert not _lines(report, Verdict.INCONCLUSIVE), _lines(report, Verdict.INCONCLUSIVE)
    (seq,) = [x for x in report.results if x.id == "S6.1.1.seq"]
    assert "saw " in seq.evidence, seq.line()


def test_a_false_boot_of_legal_overruns_across_a_clock_wrap_is_not_a_missing_boot_info():
    # S6.2.4 (b3), S6.1.2.exact (a spec review's M2): an outage of 2000 SAMPLEs across the
    # 32-bit clock wrap holding 20 legal overrun ticks (1 %) makes e = 20 > 16: the host rule
    # finds a boot. HEALTH's ticks + tick_overruns go on across it, so no reset came and the
    # missing BOOT INFO is not judged; a real reboot there (ticks restarted) still FAILs
    from mousepose.device.conformance import _boot_first, _boots, _Certain
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _health, _sample, _session

    t0 = 4_294_940        # ticks: 27.3 ms before t_us wraps at 2^32 us
    def stream(reboot: bool):
        def health(ticks, overruns=0):
            h = _health((ticks + overruns) * 1000 % 2 ** 32, ticks, sent=0)
            h.fields["tick_overruns"] = overruns
            return h
        events = [health(t0 - 5)]
        events += [_sample(k, (t0 + k) * 1000 % 2 ** 32, (ST_OK, 0)) for k in range(10)]
        if reboot:      # a reboot whose BOOT INFO was lost, its clock from 0
            b = [_sample(k, (300 + k) * 1000, (ST_OK, 0)) for k in range(2020, 2030)]
            return events + b + [health(340)]
        # SAMPLEs 10 .. 2009 lost, 20 overrun ticks among their ticks
        b = [_sample(k, (t0 + k + 20) * 1000 % 2 ** 32, (ST_OK, 0)) for k in range(2010, 2020)]
        return events + b + [health(t0 + 2030, 20)]

    s = _session(stream(False))
    assert [how for _, how, _ in _boots(s).starts] == ["wrap"]
    assert "1 found by (b3) at a clock wrap with HEALTH's ticks going on" in _boot_first(s)
    s = _session(stream(True))
    with pytest.raises(_Certain, match=r"\(b3\): a clock wrap that does not fit seq"):
        _boot_first(s)


def test_a_reboot_whose_boot_info_a_flooded_hold_dropped_is_inconclusive_not_fail():
    # S6.2.1, S7.5 (1.4, review 71's L2): beyond S8.1's two unanswered commands the boot
    # hold's answers may fill the buffer and the BOOT INFO is dropped, counted in
    # tx_bytes_dropped. A reboot with no BOOT INFO FAILs unless the new boot's first HEALTH
    # counts room for it (1.4 INFO at n = 1: 65 + 6 = 71 wire bytes); 70 is too few
    from mousepose.device.conformance import _boot_first, _Certain, _Inconclusive
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _health, _sample, _session

    from mousepose.protocol import MsgType
    from mousepose.protocol.stream import Event, Status

    def stream(dropped, answers=14):
        old = [_sample(k, (5000 + k) * 1000, (ST_OK, 0)) for k in range(40, 50)]
        new = [_sample(k, (330 + k) * 1000, (ST_OK, 0)) for k in range(10)]
        h = _health(1_330_000, 1330)
        h.fields["tx_bytes_dropped"] = dropped
        # the hold's answers (review 123's M2: on any link they must fill S7.5's reserve,
        # 2 * (9 + 12 + 71) = 184 wire bytes, for the BOOT INFO not to fit): 14 ACKs of 14
        hold = [Event(Status.OK, 0, 13, b"", MsgType.ACK, {"tag": 1 + k, "cmd": 0x85,
                                                          "value": 0}, version=0x14)
                for k in range(answers)]
        return [_health(4_990_000, 4990)] + old + hold + new + [h]

    with pytest.raises(_Inconclusive, match="counts 71 tx_bytes_dropped, room for its BOOT "
                                            "INFO's 71 wire bytes"):
        _boot_first(_session(stream(71)))
    for dropped, answers in ((0, 14), (70, 14), (71, 13)):   # 13 ACKs: 182 bytes, too few
        with pytest.raises(_Certain, match=r"\(b1\): the clock went back\) with no BOOT INFO"):
            _boot_first(_session(stream(dropped, answers)))


def test_a_boots_seq_0_comes_by_tick_hz_plus_12_plus_r_ticks_and_a_frame_period():
    # S7.2 (1.4, spec reviews' M5 and H1: the boot hold was informative, so nothing bounded
    # B; overrun ticks before seq 0 move the clock): B is at most the (tick_hz + 12 + r)-th
    # tick that runs; at 1 kHz, frame_hz 250, r 1 seq 0 may come at t_us (1000 + 12 + 1 + 4
    # + o) ms, o the overrun ticks the boot's first HEALTH counts (none seen: 1 % of the
    # bound's ticks, 11, plus 10)
    from mousepose.device.conformance import _boot_tick
    from mousepose.protocol import MsgType, ST_OK
    from mousepose.protocol.stream import Event, Status
    from test_conformance_device9 import _health, _sample, _session

    def boot(t0: int, overruns: int | None = 0):
        info = Event(Status.OK, 0, 0, b"", MsgType.INFO, dict(
            frame_hz=250, tick_hz=1000, resync_skip_ticks=1, info_kind=0, n=1,
            sensors=[{"product_id1": 0x30}]), version=0x14)
        events = [info] + [_sample(k, t0 + 4000 * k, (ST_OK, 0)) for k in range(5)]
        if overruns is not None:
            h = _health(t0 + 20_000, (t0 + 20_000) // 1000 - overruns)
            h.fields["tick_overruns"] = overruns
            events.append(h)
        return events

    assert "1 boot(s): seq 0 at t_us <= 0.327 s" in _boot_tick(_session(boot(327_000)))
    assert "1 boot(s)" in _boot_tick(_session(boot(1_017_000)))
    with pytest.raises(_Fail, match="at most tick_hz \\+ 12 \\+ resync_skip_ticks"):
        _boot_tick(_session(boot(1_018_000)))
    assert "1 boot(s)" in _boot_tick(_session(boot(1_019_000, overruns=2)))
    assert "1 boot(s)" in _boot_tick(_session(boot(1_038_000, overruns=None)))
    with pytest.raises(_Fail, match="21 overrun ticks allowed"):
        _boot_tick(_session(boot(1_039_000, overruns=None)))
    # review 66's M2: a SET_FRAME_RATE 1 (a 1 s period) applied after B and before seq 0
    # makes seq 0 come a new period after its command tick, up to an old period (4 ms) after
    # B: 1000 + 12 + 1 + 4 + 1000 ms, with no HEALTH seen 1 % + 10 overrun ticks (31)
    def slowed(t0: int):
        events = boot(t0)
        ack = Event(Status.OK, 0, 0, b"", MsgType.ACK, {"tag": 1, "cmd": int(MsgType.SET_FRAME_RATE),
                                                       "value": 1}, version=0x14)
        return events[:1] + [ack] + [_sample(k, t0 + 1_000_000 * k, (ST_OK, 0)) for k in range(2)]
    assert "1 boot(s)" in _boot_tick(_session(slowed(2_048_000)))   # + 31 overrun ticks allowed
    with pytest.raises(_Fail, match="at most tick_hz"):
        _boot_tick(_session(slowed(2_049_000)))


def test_a_newer_minors_new_message_type_is_no_damage_on_a_clean_link():
    # S5.2, S10.1 (a spec review's M2): a 1.5 device may add a message type, which a 1.4
    # receiver reports UNKNOWN_TYPE (CRC valid); over a link that cannot damage bytes
    # S3.2.crc FAILed it as the device's damage. A 1.4 frame of an unknown type still is
    from mousepose.device.conformance import _crc_whole_run
    from mousepose.protocol import ST_OK
    from mousepose.protocol.stream import Event, Status
    from test_conformance_device9 import _sample, _session

    def log(version: int):
        new = Event(Status.UNKNOWN_TYPE, 0, 0, b"", None, {}, version=version)
        return [_sample(0, 1000, (ST_OK, 0)), new, _sample(1, 2000, (ST_OK, 0))]

    s = _session(log(0x15))
    s.byte_exact = True
    assert "none damaged" in _crc_whole_run(s)
    s = _session(log(0x14))
    s.byte_exact = True
    with pytest.raises(Exception, match="damaged on a link that cannot damage bytes"):
        _crc_whole_run(s)


def test_a_sample_of_another_n_right_before_a_health_is_s6_1_5s_not_s6_3_2s():
    # S6.3.2 against S6.1.5 (the virtual rig's other_n device FAILed S6.3.2.produced once, by
    # chance): a SAMPLE of another n that the device produced and counted, the last frame
    # before a HEALTH, holds the seq the stream's SAMPLE before it does not; it is judged by
    # S6.1.5.n, and S6.3.2 allows for it on either HEALTH of a pair, not for one more
    from mousepose.device.conformance import _health
    from test_conformance_device9 import _health as health, _sample, _session
    from mousepose.protocol import ST_OK

    def stream(sent_at_2s, other_at):
        smp = [_sample(k, 100_000 * (k + 1), (ST_OK, 0)) for k in range(30)]
        for k in other_at:
            smp[k] = _sample(k, 100_000 * (k + 1), (ST_OK, 0), (ST_OK, 0))
            smp[k].other_n = True
        return (smp[:10] + [health(1_000_000, 1000, sent=10)] + smp[10:20]
                + [health(2_000_000, 2000, sent=sent_at_2s)] + smp[20:]
                + [health(3_000_000, 3000, sent=30)])

    for other in ((9,), (19,), (9, 19)):
        assert "from the last stretch" in _health(_session(stream(20, other), frame_hz=10))
    with pytest.raises(_Fail, match="HEALTH says 11 SAMPLEs produced"):
        _health(_session(stream(21, ()), frame_hz=10))


def test_a_reboot_at_seq_65535_just_before_a_clock_wrap_is_no_second_boot_info():
    # S6.2.1 (1.4, review 61's M5): a reboot's seq 0, 327 ms after its reset, goes on from an
    # old seq 65535 sent less than 2 s before t_us wraps (seq + 1, t_us forward by 1.3 s), as
    # a second BOOT INFO of one boot would; HEALTH's ticks restarted across it tell the
    # reboot, so only a stream whose HEALTH goes on across the BOOT INFO FAILs
    from mousepose.device.conformance import _boot_first, _Certain
    from mousepose.protocol import MsgType, ST_OK
    from mousepose.protocol.stream import Event, Status
    from test_conformance_device9 import _health, _sample, _session

    t0 = 2 ** 32 // 1000 - 1000      # ticks: the old boot's seq 65530 1 s before the wrap
    def stream(reboot: bool):
        info = Event(Status.OK, 0, 0, b"", MsgType.INFO, dict(frame_hz=1000, tick_hz=1000,
                     info_kind=0, n=1), version=0x14)
        old = [_sample(65530 + k, (t0 + k) * 1000, (ST_OK, 0)) for k in range(6)]
        new = [_sample(k, (327 + k) * 1000, (ST_OK, 0)) for k in range(6)]
        # after it: ticks restarted at the reset, or (no reset) going on by the t_us moved
        after = _health(1_327_000, 1327) if reboot else \
            _health((t0 + 1327) * 1000 % 2 ** 32, t0 + 1327)
        return [_health(t0 * 1000 - 1000, t0 - 1)] + old + [info] + new + [after]

    assert "no BOOT INFO" not in _boot_first(_session(stream(True), frame_hz=1000))
    with pytest.raises(_Certain, match="a second BOOT INFO in one boot"):
        _boot_first(_session(stream(False), frame_hz=1000))


def test_a_reset_that_cuts_a_boot_info_is_inconclusive_not_a_crc_fail():
    # S2.4, S10.1 (review 66's M1): a reset cuts a SAMPLE (one damaged frame), the next boot's
    # BOOT INFO is cut by a watchdog in its hold (a second), the third boot's BOOT INFO
    # decodes: one excuse per decoded BOOT INFO leaves one damaged frame that a reset made.
    # On a link that cannot damage bytes that is INCONCLUSIVE; the same frame amid a boot's
    # stream still FAILs. A 1.3 device seen from its power-up (review 64's M2): the damaged
    # frame before its boot INFO and seq 0 is the reset's
    from mousepose.device.conformance import _Certain, _crc_whole_run, _Inconclusive
    from mousepose.protocol import MsgType, ST_OK
    from mousepose.protocol.stream import Event, Status
    from test_conformance_device9 import _sample, _session

    def info(version=0x14):
        return Event(Status.OK, 0, 0, b"", MsgType.INFO, dict(frame_hz=1000, tick_hz=1000,
                     info_kind=0, n=1), version=version)

    def cut():
        return Event(Status.FRAMING, 0, 0, b"", None, {}, version=None)

    old = [_sample(k, 1_000_000 + 1000 * k, (ST_OK, 0)) for k in range(5)]
    new = [_sample(k, 5000 + 1000 * k, (ST_OK, 0)) for k in range(5)]
    s = _session(old + [cut(), cut(), info()] + new)
    s.byte_exact = True
    with pytest.raises(_Inconclusive, match="a reset that cut a BOOT INFO"):
        _crc_whole_run(s)
    s = _session(old + [cut(), info()] + new[:2] + [cut()] + new[2:])
    s.byte_exact = True
    with pytest.raises(_Certain, match="damaged on a link that cannot damage bytes"):
        _crc_whole_run(s)
    s = _session([cut(), info(0x13)] + new)
    s.byte_exact = True
    assert "cut by a reset" in _crc_whole_run(s)


def test_a_reboot_whose_first_samples_were_dropped_is_no_second_boot_info():
    # S6.2.1 (1.4, review 71's H3): a boot that reset 2 ms in (seq 0, 1 at 327, 328 ms), the
    # next boot's seq 0 and 1 dropped and counted: its seq 2 at 329 ms goes on from the old
    # seq 1 (seq + 1, 1 ms forward) as a second BOOT INFO of one boot would. No HEALTH shows
    # ticks going on across it, so it is judged a reboot, not a FAIL
    from mousepose.device.conformance import _boot_first
    from mousepose.protocol import MsgType, ST_OK
    from mousepose.protocol.stream import Event, Status
    from test_conformance_device9 import _health, _sample, _session

    def info():
        return Event(Status.OK, 0, 0, b"", MsgType.INFO, dict(frame_hz=1000, tick_hz=1000,
                     info_kind=0, n=1), version=0x14)
    events = [info(), _sample(0, 327_000, (ST_OK, 0)), _sample(1, 328_000, (ST_OK, 0)), info()]
    events += [_sample(k, (327 + k) * 1000, (ST_OK, 0)) for k in range(2, 8)]
    events += [_health(1_326_000, 1326, dropped=2, sent=999)]
    assert "second BOOT INFO" not in _boot_first(_session(events, frame_hz=1000))


def test_a_periodic_health_comes_after_the_sample_of_its_due_tick():
    # S7.6 (1.4, review 74's M4): frame_hz = tick_hz = 1000; the HEALTH due at tick 1326
    # after the SAMPLE of tick 1326 passes, also when a late loop queues the SAMPLE of tick
    # 1327 first; before the SAMPLE of its own tick it FAILs; an answering HEALTH is not judged
    from mousepose.device.conformance import _Fail, _health_after_sample
    from mousepose.protocol import MsgType, ST_OK
    from mousepose.protocol.stream import Event, Status
    from test_conformance_device9 import _health, _sample, _session

    smp = {t: _sample(t - 327, t * 1000, (ST_OK, 0)) for t in range(1300, 1400)}
    ack = Event(Status.OK, 0, 0, b"", MsgType.ACK, {"tag": 1, "cmd": int(MsgType.GET_HEALTH),
                                                   "value": 0}, version=0x14)

    def stream(order):
        return [smp[t] if isinstance(t, int) else t for t in order]
    h = _health(1_326_000, 999)
    ticks = list(range(1300, 1400))
    for order in (ticks[:27] + [h] + ticks[27:], ticks[:28] + [h] + ticks[28:]):
        assert "1 periodic HEALTHs" in _health_after_sample(_session(stream(order),
                                                                     frame_hz=1000))
    with pytest.raises(_Fail, match="HEALTH t_us 1326000 before SAMPLE seq 999 t_us 1326000"):
        _health_after_sample(_session(stream(ticks[:26] + [h] + ticks[26:]), frame_hz=1000))
    answered = ticks[:26] + [ack, h] + ticks[26:]
    with pytest.raises(Exception, match="no periodic HEALTH"):
        _health_after_sample(_session(stream(answered), frame_hz=1000))


def test_a_young_reboot_that_dropped_its_first_samples_is_no_second_boot_info():
    # S6.2.1 (review 80's H2): boot 1 lives 83 ms (seq 78 its last); its reboot drops seq
    # 0..78 while the BOOT INFO drains, so its seq 79 goes on from the old seq 78, and with a
    # fresh epoch its HEALTH looks like the old boot's going on. Its frames_dropped 79 leaves
    # room for a reboot: no FAIL. The same stream with frames_dropped 0 is a second BOOT INFO
    from mousepose.device.conformance import _boot_first, _Certain
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _health, _sample, _session

    def stream(dropped):
        h_old = _health(3000, 3)
        old = [_sample(78, 83_000, (ST_OK, 0))]
        new = [_sample(79 + k, (84 + k) * 1000, (ST_OK, 0)) for k in range(5)]
        h_new = _health(1_004_000, 1004, dropped=dropped)
        return [_boot_info_at(1000), h_old] + old + [_boot_info_at(1000)] + new + [h_new]

    assert "no BOOT INFO" not in _boot_first(_session(stream(79), frame_hz=1000))
    with pytest.raises(_Certain, match="a second BOOT INFO in one boot"):
        _boot_first(_session(stream(0), frame_hz=1000))


def test_a_seq_gap_is_counted_from_a_health_before_the_sample_before_it():
    # S6.1.1.seq, S7.5, S7.6 (review 80's H1): seq 1000 waits to be queued, so seq 1001 is
    # dropped and counted; a late HEALTH due at seq 999's tick is queued then, before seq
    # 1000, already counting it. The gap 1000 -> 1002 is counted from the HEALTH before seq
    # 999: accounted for
    from mousepose.device.conformance import _dropped_between
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _health, _sample, _session

    smp = {k: _sample(k, (4 + k + 1) * 1000, (ST_OK, 0)) for k in range(990, 1010)}
    h0, ha, hb = _health(4_000, 4), _health(1_004_000, 1004, dropped=1), \
        _health(2_004_000, 2004, dropped=1)
    events = [h0] + [smp[k] for k in range(990, 1000)] + [ha, smp[1000]] \
        + [smp[k] for k in range(1002, 1010)] + [hb]
    s = _session(events, frame_hz=1000)
    assert _dropped_between(s, smp[1000], smp[1002]) == 1


def test_the_status_rules_of_reviews_81_and_85_fail_their_breaches_and_pass_legal_streams():
    # S6.1.status, S6.1.4, S6.1.6 (1.4): neither OK nor FAULT; OK|REINIT after an OK
    # interval; QFRESH, MOTION or a new quality in an interval FAULT throughout; an axis
    # moving more than 128 a read. Each breach FAILs its check, the legal stream passes all
    from mousepose.device.conformance import (_bounded, _Fail, _motion_flag, _qfresh, _reinit,
                                              _status)
    from mousepose.protocol import ST_FAULT, ST_MOTION, ST_OK, ST_QFRESH, ST_REINIT
    from test_conformance_device9 import _sample, _session

    def stream(*rows):       # (status, x, quality) per SAMPLE, 1 kHz, a SAMPLE a tick
        out = []
        for k, (st, x, q) in enumerate(rows):
            e = _sample(k, 1000 * (k + 1), (st, x))
            e.fields["sensors"][0]["quality"] = q
            out.append(e)
        return _session(out, frame_hz=1000)

    ok, mot, f = ST_OK, ST_OK | ST_MOTION, ST_FAULT
    legal = stream((mot | ST_QFRESH, 10, 40), (mot, 20, 40), (f, 20, 40), (f, 20, 40),
                   (ok | ST_REINIT | ST_MOTION, 25, 40), (mot | ST_QFRESH, 30, 41))
    for judge in (_status, _reinit, _qfresh, _motion_flag, _bounded):
        judge(legal)
    breaches = [
        (_status, stream((mot, 10, 0), (ST_MOTION, 20, 0), (mot, 30, 0)), "neither OK nor FAULT"),
        (_reinit, stream((mot, 10, 0), (mot, 10, 0), (mot | ST_REINIT, 20, 0)),
         "after an interval without FAULT"),
        (_qfresh, stream((f, 0, 40), (f, 0, 40), (f | ST_QFRESH, 0, 40)), "with QFRESH"),
        (_qfresh, stream((f, 0, 40), (f, 0, 40), (f, 0, 7)), "yet quality 40 -> 7"),
        (_motion_flag, stream((f, 0, 0), (f, 0, 0), (f | ST_MOTION, 0, 0)),
         "MOTION, DXOVF and DYOVF"),
        (_bounded, stream((mot, 10, 0), (mot, 10, 0), (mot, 1_000_010, 0)),
         "at most 1 reads of at most 128"),
    ]
    for judge, s, words in breaches:
        with pytest.raises(_Fail, match=words):
            judge(s)


def test_frames_dropped_grows_only_by_seqs_missing_and_on_a_clean_link_by_all_of_them():
    # S6.3 frames_dropped (1.4, review 93's H2 and M6): a dropped SAMPLE takes a seq, so the
    # counter's growth between two HEALTHs is at most the seqs missing around them, and on a
    # link that loses nothing at least those that must have been dropped between them
    from mousepose.device.conformance import _frames_dropped
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _health, _sample, _session

    def stream(gone, d1, d2, exact=True):
        smp = [_sample(k, (4 + k + 1) * 1000, (ST_OK, 0)) for k in range(0, 2020) if k not in gone]
        out = []
        for e in smp:
            out.append(e)
            k = e.fields["seq"]
            if k == 995:
                out.append(_health(1_000_000, 996, dropped=d1))
            if k == 1995:
                out.append(_health(2_000_000, 1996, dropped=d2))
        s = _session(out, frame_hz=1000)
        s.byte_exact = exact
        return s

    # two SAMPLEs dropped between the HEALTHs and counted, one of them next to the second:
    # legal on any link; the seq right after the first HEALTH (dropped before it was queued,
    # counted in it) too
    assert "1 pairs" in _frames_dropped(stream({996, 1500, 1994}, 1, 3))
    assert "1 pairs" in _frames_dropped(stream({1500}, 0, 1, exact=False))
    # a phantom drop: nothing missing, yet the counter grew (a slow clock's excuse)
    with pytest.raises(_Fail, match="grew by 1 between two HEALTHs .* only 0 seq"):
        _frames_dropped(stream(set(), 0, 1, exact=False))
    # a SAMPLE lost uncounted, hidden beside a counted one, on a link that loses nothing
    with pytest.raises(_Fail, match="2 seq.s. missing .* grew by 1"):
        _frames_dropped(stream({1200, 1500}, 0, 1))
    # the same on a link that may lose frames: the line's, not judged
    assert "upper bound only" in _frames_dropped(stream({1200, 1500}, 0, 1, exact=False))


def test_overrun_steps_between_two_healths_are_summed_against_tick_overruns():
    # S6.1.2.exact (1.4, review 93's M6): two steps each long by one overrun tick between
    # HEALTHs whose tick_overruns grew by 1 pass each step's own bound but not their sum
    from mousepose.device.conformance import _t_us
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _health, _sample, _session

    def stream(grew):
        out, t = [], 5000
        for k in range(2400):
            if k in (1200, 1600):
                t += 1000       # an overrun tick: the step is one tick long
            out.append(_sample(k, t, (ST_OK, 0)))
            for at, over in ((1_000_000, 0), (2_000_000, grew), (2_300_000, grew)):
                if t == at or (t < at < t + 1000):
                    h = _health(at, at // 1000 - over)
                    h.fields["tick_overruns"] = over
                    out.append(h)
            t += 1000
        s = _session(out, frame_hz=1000)
        s.byte_exact = True
        return s

    assert "exact and on the tick grid" in _t_us(stream(2))
    with pytest.raises(_Fail, match="long by 2 ticks together, but tick_overruns grew by 1"):
        _t_us(stream(1))


def test_seq_0_and_the_first_health_count_from_one_boot_tick_at_one_tick_a_frame():
    # S7.2, S7.6 (1.4, review 93's M1 and M2): at one tick a frame every t_us is in phase,
    # yet seq 0's clock tick less a frame period and the first periodic HEALTH's ticks less
    # tick_hz are both B (less the overrun ticks before seq 0): SAMPLEs stamped a tick late,
    # or HEALTHs every 1050 ticks, are off it
    from mousepose.device.conformance import _phase
    from mousepose.protocol import ST_OK

    def boot(first_tick, health_tick, overruns=0):
        from test_conformance_device9 import _sample, _session
        smp = [_sample(k, (first_tick + k) * 1000, (ST_OK, 0)) for k in range(1200)]
        at = health_tick + overruns - first_tick      # the SAMPLE of the HEALTH's clock tick
        events = [_boot_info_at(1000)] + smp[:at + 1] + [_overrun_health(health_tick + overruns,
                                                                         overruns)] + smp[at + 1:]
        return _session(events, frame_hz=1000)

    assert "from one B" in _phase(boot(327, 1326))          # B = 326
    assert "from one B" in _phase(boot(328, 1326, overruns=1))
    with pytest.raises(_Fail, match="999 ticks off a whole number of seconds after B"):
        _phase(boot(328, 1326))                             # every SAMPLE stamped a tick late
    with pytest.raises(_Fail, match="ticks off a whole number of seconds after B"):
        _phase(boot(327, 1376))                             # a HEALTH 1050 ticks after B


def test_periodic_healths_of_a_1_4_device_are_exactly_a_second_apart():
    # S7.6 (1.4, review 93's M1): 1 s plus a tick per overrun tick between, exactly; 1050
    # ticks apart passed the 10 % of older minors
    from mousepose.device.conformance import _health_period
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _sample, _session

    def stream(every, overrun_at=None):
        out, t, over = [], 0, 0
        for k in range(3200):
            t += 1000
            if k == overrun_at:
                t, over = t + 1000, over + 1
            out.append(_sample(k, t, (ST_OK, 0)))
            if (t // 1000 - over) % every == 0:
                out.append(_overrun_health(t // 1000, over))
        return _session(out, frame_hz=1000)

    assert "steps [1000000, 1000000]" in _health_period(stream(1000))
    assert "1001000" in _health_period(stream(1000, overrun_at=1500))
    with pytest.raises(_Fail, match="want 1 s exactly"):
        _health_period(stream(1050))


def test_a_one_tick_skipped_sample_reads_nothing_and_a_long_stretch_shows_through_a_loss():
    # S6.1's SKIPPED, S6.1.8 (1.4, review 97's M4 and M6): at one tick a frame a SKIPPED
    # SAMPLE covers a tick that read no sensor, so its counts and flags stay; and SKIPPED
    # SAMPLEs seq one apart beyond resync_skip_ticks show a resync too long even when a
    # lost SAMPLE elsewhere cuts the run
    from mousepose.device.conformance import _skipped
    from mousepose.protocol import ST_FAULT, ST_MOTION, ST_OK, ST_SKIPPED
    from test_conformance_device9 import _sample, _session

    def stream(rows, gone=()):     # (status, x) per tick, 1 kHz, one a tick; r = 1
        out = [_sample(k, 1000 * (k + 5), (st, x), (ST_FAULT, 0))
               for k, (st, x) in enumerate(rows) if k not in gone]
        for e in out:
            if e.fields["sensors"][0]["status"] & ST_SKIPPED:
                e.fields["sensors"][1]["status"] |= ST_SKIPPED
        return _session(out, frame_hz=1000, resync_first_ms=16, n=2)

    ok, sk = ST_OK, ST_OK | ST_SKIPPED
    rows = [(ok, 0)] * 5 + [(sk, 0)] + [(ok, 0)] * 30 + [(sk, 0)] + [(ok, 0)] * 5
    assert "2 resyncs" in _skipped(stream(rows))
    moved = list(rows)
    moved[5] = (sk | ST_MOTION, 3)
    with pytest.raises(_Fail, match="SKIPPED at one tick a frame"):
        _skipped(stream(moved))
    long = [(ok, 0)] * 5 + [(sk, 0)] * 5 + [(ok, 0)] * 5    # its last SKIPPED one lost
    with pytest.raises(_Fail, match="4 SKIPPED SAMPLEs seq one apart"):
        _skipped(stream(long, gone={9}))


def test_a_frame_rate_set_before_seq_0_leaves_the_boot_tick_unjudged():
    # S7.2.phase (1.4, review 96's H1): a SET_FRAME_RATE applied at any tick from B to seq 0's
    # starts its phase there (S8.4), which the wire does not show: seq 0 at B + 5 with the
    # HEALTH at B + 1000 is legal then, and not judged by seq 0's tick
    from mousepose.device.conformance import NotApplicable, _boot_tick_by_ticks, _phase
    from mousepose.protocol import MsgType, ST_OK
    from mousepose.protocol.stream import Event, Status
    from test_conformance_device9 import _sample, _session

    ack = Event(Status.OK, 0, 0, b"", MsgType.ACK, {"tag": 1, "cmd": int(MsgType.SET_FRAME_RATE),
                                                   "value": 1000}, version=0x14)
    smp = [_sample(k, (331 + k) * 1000, (ST_OK, 0)) for k in range(1200)]
    events = [_boot_info_at(100), ack] + smp[:996] + [_overrun_health(1326, 0)] + smp[996:]
    s = _session(events, frame_hz=1000)
    assert _boot_tick_by_ticks(s, 0) is None
    with pytest.raises(NotApplicable):
        _phase(s)


def test_a_sensor_is_not_fault_and_reinit_in_an_interval_of_one_tick():
    # S6.1.4 (1.4, review 101's H1): FAULT|REINIT needs a not-OK tick and a later first OK
    # tick, so it FAILs in an interval of one tick (it would switch every "FAULT throughout"
    # check off) and passes in one of two
    from mousepose.device.conformance import _status
    from mousepose.protocol import ST_FAULT, ST_OK, ST_REINIT
    from test_conformance_device9 import _sample, _session

    def stream(step):
        rows = [ST_OK, ST_FAULT, ST_FAULT | ST_REINIT, ST_OK]
        return _session([_sample(k, step * (k + 5), (st, 0)) for k, st in enumerate(rows)],
                        frame_hz=1_000_000 // step)

    assert "0x30" in _status(stream(2000)) or "0x32" in _status(stream(2000))
    with pytest.raises(_Fail, match="FAULT with REINIT in an interval of one tick"):
        _status(stream(1000))


def test_a_boots_first_counts_and_counters_start_at_0():
    # S6.1.3, S6.3.2 (1.4, review 101's H2 and M4): a boot's first SAMPLE after its BOOT INFO
    # holds at most one read a tick since the reset, whatever its seq; the boot's first
    # HEALTH counts the SAMPLEs handled since the reset, no more than one a tick
    from mousepose.device.conformance import _bounded, _health
    from mousepose.protocol import ST_MOTION, ST_OK
    from test_conformance_device9 import _health as health, _sample, _session

    def boot(first_x, seq0=0, dropped=0):
        smp = [_sample(seq0 + k, (328 + k) * 1000, (ST_OK | ST_MOTION, first_x + k))
               for k in range(2100)]
        events = ([_boot_info_at(1000)] + smp[:999]
                  + [health(1_326_000, 1326, dropped=dropped, sent=999)] + smp[999:1999]
                  + [health(2_326_000, 2326, dropped=dropped, sent=1999)] + smp[1999:])
        return _session(events, frame_hz=1000)

    assert "intervals" in _bounded(boot(300))
    with pytest.raises(_Fail, match="in a boot's first SAMPLE .seq 1, t_us 328000.: more than 328"):
        _bounded(boot(123_456, seq0=1))
    assert "pairs" in _health(boot(0))
    with pytest.raises(_Fail, match="the boot's first HEALTH .* counts frames_sent \\+ frames_dropped 3999"):
        _health(boot(0, seq0=3000, dropped=3000))


def test_counts_and_sums_are_bounded_across_a_lost_sample_and_answers_come_once():
    # S6.1.6, S6.1.9.3, S8.1 (1.4, review 105's H1 and M5): a SAMPLE after a counted drop
    # moves at most 128 counts a tick of its t_us step; two ACKs of one tag and cmd in a
    # row answer one command twice
    from mousepose.device.conformance import _answered_once, _bounded
    from mousepose.protocol import MsgType, ST_MOTION, ST_OK
    from mousepose.protocol.stream import Event, Status
    from test_conformance_device9 import _sample, _session

    smp = [_sample(k, 1000 * (k + 5), (ST_OK | ST_MOTION, 10 * k)) for k in range(20)]
    assert "intervals" in _bounded(_session(smp[:10] + smp[11:], frame_hz=1000))
    jump = [_sample(k, 1000 * (k + 5), (ST_OK | ST_MOTION, 10 * k + (1_000_000 if k > 10 else 0)))
            for k in range(20)]
    with pytest.raises(_Fail, match="moved 1000020 on x at seq 11, in an interval of 2 ticks"):
        _bounded(_session(jump[:10] + jump[11:], frame_hz=1000))

    def ack(tag):
        return Event(Status.OK, 0, 0, b"", MsgType.ACK, {"tag": tag, "cmd": int(MsgType.PING),
                                                         "value": 0}, version=0x14)
    assert "none a second" in _answered_once(_session(smp[:3] + [ack(5), ack(6)] + smp[3:]))
    with pytest.raises(_Fail, match="1 commands answered twice, e.g. tag 5"):
        _answered_once(_session(smp[:3] + [ack(5)] + smp[3:5] + [ack(5)] + smp[5:]))


def test_an_overrun_burst_in_one_second_fails_though_the_mean_is_low():
    # S6.1.2.exact (1.4, review 105's M8): at most 10 overrun ticks in any 1000 consecutive
    # ticks at 1 kHz, each counted: 12 in one second FAIL, the same 12 spread over 3 s pass
    from mousepose.device.conformance import _t_us
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _health, _sample, _session

    def stream(every):
        out, t, over = [], 5000, 0
        for k in range(3600):
            if k % every == 0 and 0 < k and over < 12:
                t, over = t + 1000, over + 1
            out.append(_sample(k, t, (ST_OK, 0)))
            if k == 3599:
                h = _health(t, t // 1000 - over)
                h.fields["tick_overruns"] = over
                out.append(h)
            t += 1000
        h0 = _health(4000, 4)
        return _session([h0] + out, frame_hz=1000)

    assert "exact and on the tick grid" in _t_us(stream(250))
    with pytest.raises(_Fail, match="12 overrun ticks .* more than the 10"):
        _t_us(stream(50))


def test_damaged_frames_all_of_one_kind_none_whole_are_the_devices():
    # S3.2.crc (1.4, review 105's M6): on a link that may damage bytes, every HEALTH with a
    # wrong CRC and no HEALTH whole: line damage does not pick one kind of frame
    from cobs import cobs
    from mousepose.device.conformance import _crc_whole_run
    from mousepose.protocol import MsgType, ST_OK, decode_bytes, encode_frame
    from test_conformance_device9 import _health, _sample, _session

    wire = b""
    for k in range(300):
        wire += encode_frame(MsgType.SAMPLE, {"seq": k, "t_us": 1000 * (k + 5), "n": 1,
                                              "sensors": [{"status": ST_OK, "x_counts": 0,
                                                           "y_counts": 0, "quality": 40}]})
        if k % 100 == 99:
            h = _health(1000 * (k + 5), k + 5).fields
            body = bytearray(cobs.decode(encode_frame(MsgType.HEALTH, h)[:-1]))
            body[-1] ^= 0x40
            wire += cobs.encode(bytes(body)) + b"\x00"
    events, _ = decode_bytes(wire)
    s = _session(events, frame_hz=1000)
    with pytest.raises(_Fail, match="all 3 damaged frames are HEALTHs, 0% to 0%"):
        _crc_whole_run(s)


def test_a_command_check_a_reboot_cut_is_inconclusive_and_run_again():
    # S10.1 (1.4, the CI run of 7298548 and review 107's H2): a FAIL of a command clause
    # whose own span holds a boot's start is INCONCLUSIVE and flagged for another try; a
    # stream clause's FAIL stands (it judges each boot apart)
    from mousepose.device.conformance import REBOOT_TRIES, Verdict, _verdict_on_fail
    from mousepose.protocol import ST_OK
    from test_conformance_device9 import _sample, _session

    old = [_sample(k, 1000 * (k + 5), (ST_OK, 0)) for k in range(50)]
    new = [_sample(k, 1000 * (k + 5), (ST_OK, 0)) for k in range(50)]
    s = _session(old + [_boot_info_at(1000)] + new, frame_hz=1000)
    s.byte_exact = True
    verdict, evidence, again = _verdict_on_fail(s, 40, "no answer", "S8.3")
    assert (verdict, again) == (Verdict.INCONCLUSIVE, True) and "rebooted during" in evidence
    assert _verdict_on_fail(s, 40, "gap", "S6.1.1")[::2] == (Verdict.FAIL, False)
    assert _verdict_on_fail(s, 60, "no answer", "S8.3")[::2] == (Verdict.FAIL, False)
    assert REBOOT_TRIES == 3
