"""A fault-injecting proxy between a device port and the host, for conformance tests.

Wraps any pySerial-like port. Device -> host frames are decoded and re-encoded with one
deliberate protocol violation; host -> device frames can be swallowed and answered by the
proxy instead of the device. Each fault breaks one clause of protocol/spec.md, so a test can
check the suite fails exactly that clause: the proxy is the "broken device".
"""

from __future__ import annotations

from cobs import cobs

from mousepose.protocol import (ST_DXOVF, ST_FAULT, ST_MOTION, ST_OK, ST_QFRESH, ST_REINIT, ST_SKIPPED, MsgType, NakReason, StreamDecoder, crc16,
                                encode_frame)

FAULTS = {
    "seq_skip": "a sequence number skipped every 50 frames",
    "bad_crc_health": "the periodic HEALTH frames carry a bad CRC",
    "ignore_ping_token": "PINGs with token 0xDEADBEEF are never answered",
    "no_boot_delimiter": "no 0x00 before the first frame after power-up",
    "no_boot_info": "the boot INFO is not sent",
    "clock_from_power_on": "t_us counts from power-on, 330 ms before the tick timer starts",
    "clock_slow": "t_us runs 3 % slow: every SAMPLE's and HEALTH's t_us is 0.97 x the true one",
    "health_every_2s": "every other periodic HEALTH is not sent",
    "answers_empty_frames": "an empty frame is answered NAK FRAMING",
    "counts_empty_frames": "every empty frame is counted in bad_commands, unanswered "
                           "(review 129's F3)",
    "refuses_newer_minor": "a command of a newer minor version is answered NAK BAD_LENGTH",
    "loses_burst_nak": "the 7th answer after a burst of commands is lost",
    "motion_flag_cleared": "MOTION is never set",
    "skipped_flag": "every 400th SAMPLE is flagged SKIPPED with every sensor OK",
    "sample_after_rate_ack": "the last SAMPLE before a SET_FRAME_RATE ACK goes out after it",
    "resync_too_often": "with a sensor not OK, every 10th SAMPLE is flagged SKIPPED: resyncs 10 ms "
                        "apart, sooner than INFO's back-off and its fallback period allow",
    "skipped_with_fault": "every 400th SAMPLE with a sensor not OK is flagged SKIPPED (as a "
                          "shared clock's resync would be)",
    "read_errors_grow": "sensor 0's read_errors grows in every periodic HEALTH",
    "false_overflow": "every 500th SAMPLE flags X overflow on sensor 0 without the counts",
    "other_n": "every 500th SAMPLE carries n - 1 sensors (its last block left out)",
    # 1.4 (issue 26): the rules the suite used to miss
    "crc_one_in_500": "every 500th frame, of any type, carries a bad CRC",
    "clock_from_zero": "t_us counts from 0 at the first tick (1.0's epoch), one tick early",
    "board_out_of_range": "INFO board is 7",
    "reset_cause_zero_in_answer": "the INFO answering GET_INFO says reset_cause 0",
    "reinits_count_boot": "HEALTH reinits counts the boot init (one more per sensor)",
    "fault_keeps_id": "a FAULT sensor's INFO product_id1 keeps the valid ID 0x30",
    "skipped_never": "SKIPPED is never set, not even on a resync's tick",
    "no_reboot_info": "a reboot sends no BOOT INFO (the first boot's is kept)",
    "reboot_upper_half": "no BOOT INFO at all, and the first boot's clock reads 3.0e9 us more "
                         "(up for 50 minutes when the host joined): its reboot looks forward "
                         "in the clock (S6.2.4 (b3) must find it)",
    "cpi_ack_early": "SET_CPI's ACK goes out before the SAMPLE that closes the old cpi",
    "cpi_ack_after_sample": "SET_CPI's ACK goes out after the SAMPLE after the closing one (a "
                            "new-cpi SAMPLE before the ACK: review 91's H1)",
    "rate_ack_after_sample": "SET_FRAME_RATE's ACK goes out after the next SAMPLE (a new-rate "
                             "SAMPLE before the ACK: review 97's M1)",
    "info_before_ack": "the INFO answering GET_INFO goes out before its ACK",
    # review 111 (1.4): the rules of every SAMPLE and answer, broken outside the stream window
    "counts_reset_with_counters": "sensor 0's x_counts moves 100 a SAMPLE (MOTION set) and "
                                  "restarts from 0 at RESET_COUNTERS (S6.3.1: it does not "
                                  "touch the counts)",
    "nak_after_ack": "RESET_COUNTERS is ACKed, then NAKed OUT_OF_RANGE with its tag as well",
    "drop_after_reset": "the third SAMPLE after RESET_COUNTERS' ACK is not sent and not counted "
                        "(the two before it were produced after the reset, so the HEALTH after "
                        "must count it from 0)",
    "skipped_after_reset": "the fifth SAMPLE after RESET_COUNTERS' ACK is flagged SKIPPED in "
                           "every status, every sensor OK (outside the stream window)",
    "other_n_after_reset": "the fifth SAMPLE after RESET_COUNTERS' ACK carries n - 1 sensors",
    "boot_info_after_sample": "the first BOOT INFO goes out after the boot's seq 0, not before "
                              "it (review 119's M1: a young boot, no HEALTH before it)",
    "reboot_clock_ahead": "after a reboot the clock reads 5 s more, HEALTH ticks alike, and seq "
                          "starts 5 s of frames on, counted dropped (S6.1.2: the clock starts "
                          "at the reset; review 107's H3)",
    # device 9's mutants (issue 26, /work/device9/report.md) the suite let through
    "late_ping_ack": "every PING's ACK is held until a SAMPLE 700 ms of device time later",
    "late_ack_dropping": "every PING's ACK is held until a SAMPLE 700 ms of device time later; "
                         "the SAMPLEs meanwhile are dropped and counted in HEALTH (S6.3), the "
                         "periodic HEALTHs held behind the ACK (review 125's H1)",
    "tx_bytes_phantom": "every HEALTH's tx_bytes_dropped counts 7 bytes more than the last "
                        "one's, nothing dropped (review 125's M2)",
    "tus_jitter": "every 997th SAMPLE's t_us is one tick late",
    "tus_offset": "every SAMPLE's t_us is 500 us off the tick grid (HEALTH's are on it)",
    "answer_info_kind0": "the INFO answering GET_INFO has info_kind 0",
    "info_tag_wrong": "the INFO answering GET_INFO carries its tag + 1",
    "info_frame_hz_stale": "the INFO answering GET_INFO keeps the first INFO's frame_hz",
    "ping_token_wrong": "a PING's ACK carries its token ^ 1",
    "skipped_one_sensor": "SKIPPED is set in sensor 0's status only",
    "wrong_version": "every frame says version 1.3 (0x13) with 1.4's lengths",
    "health_ticks_off": "from the first BOOT INFO seen on, HEALTH ticks reads 3 too many",
    "no_suffix_search": "no S2.8 search: noise glued to a command is one bad frame, the "
                        "command is lost",
    "no_length_check": "a command of the device's minor longer than S8's length is obeyed",
    # device 10's mutants (issue 26, /work/device10/report.md) the suite let through
    "seq_start_1": "every SAMPLE's seq is one more: each boot's stream starts at seq 1",
    "version_minor_flip": "the periodic HEALTHs say version 1.3 (0x13, the same lengths)",
    "info_cpi_stale": "the INFO answering GET_INFO keeps the first INFO's cpi",
    "reinits_uncounted": "HEALTH reinits stays 0: a return from FAULT (REINIT) is not counted",
    "resync_idle_short": "INFO resync_idle_us is 1000, below S12.2's tSIWTT of 1.7 ms",
    # legal behaviour the suite must not fail
    "as_1_0": "legal: a 1.0 device (version 0x10 on every frame, INFO of 1.0's 20 + 2n bytes)",
    "drops_counted": "legal: every 300th SAMPLE (none while a command waits) and every 2nd "
                     "periodic HEALTH are dropped by the device, counted in HEALTH frames_dropped "
                     "(SAMPLEs only) and tx_bytes_dropped (S6.3, S7.5)",
    "burst_nak_counted": "legal: the 7th answer after a burst of commands (a NAK, beyond the "
                         "reserve of S7.5) is dropped and its 9 bytes counted in "
                         "tx_bytes_dropped",
    "overruns_counted": "legal: two ticks overrun before every 500th SAMPLE (none while a command "
                        "waits): every later t_us 2 ticks on, HEALTH tick_overruns counts them "
                        "(S6.1.2.exact, S6.3)",
}
FAIR = {"as_1_0", "drops_counted", "overruns_counted", "burst_nak_counted"}   # breaking no rule
UPPER_HALF_US = 3_000_000_000   # reboot_upper_half: > 2^31, so a reboot's clock looks forward

# S6.1.9 (1.4): broken gyro devices (tests/test_conformance_gyro.py)
GYRO_FAULTS = {
    "gyro_block_dropped": "SAMPLEs without the gyro block while INFO says gyro 1",
    "gyro_sum_16bit": "the z sum kept in 16 bits (it wraps at +-32768)",
    "gyro_ok_and_fault": "every 300th gyro block has OK and FAULT both set",
    "gyro_read_hz_half": "INFO says half as many readings a second as ticks",
    "gyro_missing_moves": "the z sum moves by 1 a SAMPLE while no chip answers",
}
GYRO_BLOCK = 13

# device 10's mutants (issue 26, /work/device10/report.md sections 3.1-3.2) the suite let
# through or caught under another clause (tests/test_conformance_device10b.py)
DEVICE10B_FAULTS = {
    "qfresh_never": "QFRESH is never set, though quality changes",
    "gyro_reinit_dropped": "the gyro's REINIT is never set (a chip back after a fault is OK at once)",
    "gyro_info_chip0": "the INFO answering GET_INFO says gyro_chip 0 and its fields 0, keeping "
                       "the chip's own WHO_AM_I, while the gyro sums",
    "no_reinit_bit": "a sensor back from FAULT is OK at once: REINIT never set",
    "boot_info_twice": "the BOOT INFO is sent again before the 1500th SAMPLE, the stream going on",
    "fallback_fast": "with a sensor not OK, a SAMPLE half a fallback period after each SKIPPED "
                     "run is flagged SKIPPED too: the fallback resync twice as often as INFO says",
}

# device 11's findings (issue 26, /work/device11/report.md): legal behaviour the suite failed
# and broken rules it let through (tests/test_conformance_device11.py)
DEVICE11_FAULTS = {
    "as_1_3_sample_between": "legal: a 1.3 device (version 0x13 on every frame, INFO of 1.3's "
                             "21 + 2n bytes) that sends a SAMPLE between GET_INFO's ACK and its "
                             "INFO (S6.2.1: a 1.3 or older device may)",
    "as_1_3_big_buffer": "legal: a 1.3 device (as above, no SAMPLE between) whose command "
                         "buffer holds 600 bytes: a 300-byte run is one frame, NAK FRAMING",
    "big_buffer": "a 1.4 device whose command buffer holds 600 bytes (S8.3: at most 255): a "
                  "300-byte run is one frame, NAK FRAMING",
    "drop_ping": "a PING whose token is 1 mod 3 is never answered",
    "read_errors_never": "every HEALTH's read_errors is 0: the ticks a sensor is not OK are "
                         "never counted (S6.3)",
    "nak_at_overflow": "a run longer than 255 bytes is answered NAK OVERSIZE when its 256th byte "
                       "comes, not at its delimiter (S2.8)",
    "sample_tus_early": "every SAMPLE's t_us is the start of the tick before its newest (HEALTH's "
                        "are right)",
    "drop_uncounted": "the first SAMPLE after a NAK is not sent and not counted (frames_sent "
                      "counts it): SAMPLEs lost uncounted only where NAKs fill the line",
    "as_1_5_gyroless": "legal: a 1.5 device without a gyro (version 0x15; S6.1.9.1: every SAMPLE "
                       "with the block, status 0x02 and sums 0, then a later-minor byte; INFO "
                       "and HEALTH with a byte more)",
}

SENSOR0 = 9   # body offset of sensor 0's status in a SAMPLE (header 2, seq 2, t_us 4, n 1)


class FaultyPort:
    def __init__(self, inner, fault: str):
        assert fault in FAULTS or fault in GYRO_FAULTS or fault in DEVICE10B_FAULTS \
            or fault in DEVICE11_FAULTS, fault
        self.inner = inner
        self.fault = fault
        self._dec = StreamDecoder()
        self._out = bytearray()
        self._host_dec = StreamDecoder()
        self._after_get_health = False  # the last frame was the ACK of a GET_HEALTH
        self._empties = 0               # counts_empty_frames: empty frames received
        self._started = False
        self._after_get_info = False    # the last frame was the ACK of a GET_INFO
        self._healths = 0
        self._samples = 0
        self._after_burst: int | None = None
        self._nak_bytes = 0     # burst_nak_counted: wire bytes of the NAKs dropped
        self._held = b""  # sample_after_rate_ack: the last SAMPLE, out with the next frame
        self._frames = 0
        self._tick_us = 1000
        self._hz = 1000                   # INFO's frame_hz (reboot_clock_ahead)
        self._boot_infos = 0
        self._faulted: set[int] = set()   # sensors FAULT in the last SAMPLE
        self._held_ack = b""              # info_before_ack: the ACK, out after the INFO
        self._waiting = 0                 # drops_counted: commands not yet answered
        self._dropped = [0, 0]            # drops_counted: SAMPLEs, wire bytes since a reset
        self._late: list[tuple[int, bytes]] = []   # late_ping_ack: (release t_us, frame)
        self._frame_hz: int | None = None          # info_frame_hz_stale: the first INFO's
        self._last_t: int | None = None            # late_ping_ack: the last SAMPLE's t_us
        self._fallback_us = 0                      # fallback_fast: INFO's fallback period
        self._extra_at: int | None = None          # fallback_fast: t_us of the added run
        self._in_run = False                       # fallback_fast: the last SAMPLE SKIPPED
        self._boot_info = b""                      # boot_info_twice: the first BOOT INFO
        self._held_for_sample = b""  # a frame held to go out after the next SAMPLE (the
        #                              answer INFO of as_1_3_sample_between, the ACK of
        #                              cpi_ack_after_sample and rate_ack_after_sample)
        self._ack_of_get_info = False   # as_1_3_sample_between: the last frame was its ACK
        self._run = 0                   # nak_at_overflow: host bytes since the last 0x00
        self._eat_oversize = 0          # nak_at_overflow: the device's NAKs already sent early
        self._after_nak = False         # drop_uncounted: a NAK since the last SAMPLE
        self._moved = 0                 # counts_reset_with_counters: x added since a reset
        self._after_reset = 0           # drop_after_reset: SAMPLEs to go to the one dropped
        self._since_reset: int | None = None   # SAMPLEs since RESET_COUNTERS' ACK

    # -- host -> device -----------------------------------------------------------------
    def write(self, data: bytes) -> int:
        events = self._host_dec.feed(data)
        ok = [e for e in events if e.ok]
        self._waiting += len(events)
        if self.fault == "as_1_5_gyroless":
            data = self._as_own_minor(data)
        if self.fault == "nak_at_overflow":
            parts = data.split(b"\x00")
            for k, part in enumerate(parts):
                if self._run <= 255 < self._run + len(part):
                    self._answer(0, 0, NakReason.OVERSIZE)   # at the overflow, not the 0x00
                    self._eat_oversize += 1
                self._run = 0 if k < len(parts) - 1 else self._run + len(part)
        if self.fault == "drop_ping" and any(
                e.type is MsgType.PING and e.fields["token"] % 3 == 1 for e in ok):
            return len(data)
        if self.fault == "ignore_ping_token" and any(
                e.type is MsgType.PING and e.fields["token"] == 0xDEADBEEF for e in ok):
            return len(data)
        if self.fault == "counts_empty_frames":
            self._empties += data.count(b"\x00\x00")
        if self.fault == "answers_empty_frames" and b"\x00\x00" in data:
            self._answer(0, 0, NakReason.FRAMING)
        if self.fault == "refuses_newer_minor":
            newer = [e for e in ok if e.newer_minor]
            if newer:
                for e in newer:
                    self._answer(e.fields["tag"], int(e.type), NakReason.BAD_LENGTH)
                return len(data)
        if self.fault in ("loses_burst_nak", "burst_nak_counted") and len(events) > 3:
            self._after_burst = 0
        if self.fault == "no_suffix_search" and len(events) == 2 and not events[0].ok \
                and events[1].ok and data.endswith(b"\x00"):
            # the glued run's last code byte changed: the real firmware's search finds nothing
            b = data[-2]
            data = data[:-2] + bytes([b ^ 1 or b ^ 2]) + b"\x00"
        if self.fault in ("as_1_3_big_buffer", "big_buffer") and any(
                len(run) > 255 for run in data.split(b"\x00")):
            # the whole run fits the buffer: decoded as one frame, 0x55... is no COBS frame
            self._answer(0, 0, NakReason.FRAMING)
            return len(data)
        if self.fault == "no_length_check":
            long = [e for e in events if e.status.name == "BAD_LENGTH"]
            for e in long:
                body = cobs.decode(e.raw)
                if body[1] == MsgType.PING and len(body) > 2 + 5 + 2:
                    self._out += encode_frame(MsgType.ACK, {"tag": body[2], "cmd": body[1],
                                                            "value": int.from_bytes(body[3:7], "little")})
            if long:
                return len(data)
        return self.inner.write(data)

    @staticmethod
    def _as_own_minor(data: bytes) -> bytes:
        """as_1_5_gyroless: the host's 1.5 commands as the 1.4 firmware inside takes its own
        minor's (a 1.5 device judges their lengths at 1.5, S5.3)."""
        out = []
        for chunk in data.split(b"\x00"):
            try:
                body = bytearray(cobs.decode(chunk)) if chunk else None
            except cobs.DecodeError:
                body = None
            if body and len(body) >= 4 and body[0] == 0x15 \
                    and crc16(bytes(body[:-2])) == int.from_bytes(body[-2:], "little"):
                body[0] = 0x14
                body[-2:] = crc16(bytes(body[:-2])).to_bytes(2, "little")
                chunk = cobs.encode(bytes(body))
            out.append(chunk)
        return b"\x00".join(out)

    def _answer(self, tag: int, cmd: int, reason: NakReason) -> None:
        self._out += encode_frame(MsgType.NAK, {"tag": tag, "cmd": cmd, "reason": int(reason)})

    # -- device -> host -----------------------------------------------------------------
    def _pump(self) -> None:
        data = self.inner.read(max(1, self.inner.in_waiting))
        if data and not self._started:
            self._started = True
            if data[0] == 0 and self.fault != "no_boot_delimiter":
                self._out += b"\x00"   # the decoder below drops empty frames: keep this one
        for e in self._dec.feed(data):
            if not e.ok:
                self._out += e.raw + b"\x00"
                continue
            if (self._eat_oversize and e.type is MsgType.NAK
                    and e.fields["reason"] == NakReason.OVERSIZE):
                self._eat_oversize -= 1   # nak_at_overflow: its NAK went out at the overflow
                continue
            body = bytearray(cobs.decode(e.raw))
            if self._rewrite(e, body):
                body[-2:] = crc16(bytes(body[:-2])).to_bytes(2, "little")
                frame = cobs.encode(bytes(body)) + b"\x00"
                if self.fault == "crc_one_in_500":
                    self._frames += 1
                    if self._frames % 500 == 0:
                        body[-1] ^= 0x01
                        frame = cobs.encode(bytes(body)) + b"\x00"
                if self.fault in ("sample_after_rate_ack", "cpi_ack_early"):
                    frame = self._reorder(e, frame)
                if self.fault == "info_before_ack":
                    frame = self._swap_info(e, frame)
                if self.fault in ("cpi_ack_after_sample", "rate_ack_after_sample"):
                    frame = self._ack_after_sample(e, frame)
                if self.fault == "as_1_3_sample_between":
                    frame = self._sample_between(e, frame)
                if self.fault == "late_ping_ack":
                    frame = self._hold_late(e, frame)
                if self.fault == "late_ack_dropping":
                    frame = self._hold_dropping(e, frame)
                if self.fault == "boot_info_after_sample":
                    frame = self._after_next_sample(
                        e.type is MsgType.INFO and self._boot_infos == 1 and not self._samples
                        and body[2 + 37 + 2 * body[2 + 3]] == 0, e, frame)
                self._out += frame

    def _hold_late(self, e, frame: bytes) -> bytes:
        """late_ping_ack: a PING's ACK waits for the first SAMPLE 700 ms (device time) after
        the last SAMPLE before it, and follows that SAMPLE."""
        if e.type is MsgType.ACK and e.fields["cmd"] == MsgType.PING:
            self._late.append(((self._last_t or 0) + 700_000, frame))
            return b""
        if e.type is not MsgType.SAMPLE:
            return frame
        self._last_t = e.fields["t_us"]
        due = [f for t, f in self._late if t <= self._last_t]
        self._late = [(t, f) for t, f in self._late if t > self._last_t]
        return frame + b"".join(due)

    def _hold_dropping(self, e, frame: bytes) -> bytes:
        """late_ack_dropping: a PING's ACK waits for the first SAMPLE 700 ms (device time)
        after the last SAMPLE sent and goes out before it; the SAMPLEs before then are
        dropped (``_dropped``: counted in the next HEALTHs), the HEALTHs held behind the ACK."""
        if e.type is MsgType.ACK and e.fields["cmd"] == MsgType.PING and not self._late:
            self._late.append(((self._last_t or 0) + 700_000, frame))
            return b""
        if not self._late:
            if e.type is MsgType.SAMPLE:
                self._last_t = e.fields["t_us"]
            return frame
        if e.type is MsgType.SAMPLE and e.fields["t_us"] < self._late[0][0]:
            self._dropped[0] += 1
            self._dropped[1] += len(frame)        # S6.3: its wire bytes, COBS and 0x00 too
            return b""
        if e.type is not MsgType.SAMPLE:
            self._late.append((self._late[0][0], frame))
            return b""
        self._last_t = e.fields["t_us"]
        held, self._late = b"".join(f for _t, f in self._late), []
        return held + frame

    def _reorder(self, e, frame: bytes) -> bytes:
        """The bytes to send for this frame: each SAMPLE waits for the next frame, and goes
        after it if that is the ACK of a SET_FRAME_RATE (an old-rate SAMPLE after the ACK)."""
        held = self._held
        if e.type is MsgType.SAMPLE:
            self._held = frame
            return held
        self._held = b""
        cmd = MsgType.SET_FRAME_RATE if self.fault == "sample_after_rate_ack" else MsgType.SET_CPI
        if e.type is MsgType.ACK and e.fields["cmd"] == cmd:
            return frame + held
        return held + frame

    def _after_next_sample(self, hold: bool, e, frame: bytes) -> bytes:
        """The bytes to send for this frame: held when ``hold``; what is held goes right
        after the next SAMPLE."""
        if hold:
            self._held_for_sample = frame
            return b""
        if e.type is MsgType.SAMPLE and self._held_for_sample:
            held, self._held_for_sample = self._held_for_sample, b""
            return frame + held
        return frame

    def _ack_after_sample(self, e, frame: bytes) -> bytes:
        """cpi_ack_after_sample, rate_ack_after_sample: the ACK of a SET_CPI (SET_FRAME_RATE)
        waits for the next SAMPLE and follows it."""
        cmd = MsgType.SET_CPI if self.fault == "cpi_ack_after_sample" else MsgType.SET_FRAME_RATE
        return self._after_next_sample(e.type is MsgType.ACK and e.fields["cmd"] == cmd, e, frame)

    def _swap_info(self, e, frame: bytes) -> bytes:
        """info_before_ack: a GET_INFO's ACK waits for the next frame (its INFO) and follows it."""
        if e.type is MsgType.ACK and e.fields["cmd"] == MsgType.GET_INFO:
            self._held_ack = frame
            return b""
        held, self._held_ack = self._held_ack, b""
        return frame + held

    def _sample_between(self, e, frame: bytes) -> bytes:
        """as_1_3_sample_between: the INFO right after a GET_INFO's ACK waits for the next
        SAMPLE and follows it."""
        after_ack = self._ack_of_get_info
        self._ack_of_get_info = e.type is MsgType.ACK and e.fields["cmd"] == MsgType.GET_INFO
        return self._after_next_sample(e.type is MsgType.INFO and after_ack, e, frame)

    def _rewrite(self, e, body: bytearray) -> bool:
        """Apply the fault to one good frame; False drops it."""
        f, t = self.fault, e.type
        after_get_health, self._after_get_health = self._after_get_health, (
            t is MsgType.ACK and e.fields["cmd"] == MsgType.GET_HEALTH)
        if t is MsgType.ACK and e.fields["cmd"] == MsgType.RESET_COUNTERS:
            self._moved, self._after_reset = 0, 3
            self._since_reset = 0
            if f == "nak_after_ack":
                self._out += cobs.encode(bytes(body)) + b"\x00"   # the ACK, then the NAK
                self._answer(e.fields["tag"], e.fields["cmd"], NakReason.OUT_OF_RANGE)
                return False
        if f == "drop_after_reset" and t is MsgType.SAMPLE and self._after_reset:
            self._after_reset -= 1
            if not self._after_reset:
                return False
        if f == "drop_uncounted":
            if t is MsgType.NAK:
                self._after_nak = True
            elif t is MsgType.SAMPLE and self._after_nak:
                self._after_nak = False
                return False
        if t is MsgType.HEALTH:
            periodic = not after_get_health   # an answer comes right after its ACK
            if f == "read_errors_never":
                for i in range(body[2 + 28]):
                    body[2 + 31 + 6 * i:2 + 35 + 6 * i] = bytes(4)
            if periodic:
                self._healths += 1
                if f == "health_every_2s" and self._healths % 2 == 0:
                    return False
                if f == "version_minor_flip":
                    body[0] = 0x13
                if f == "read_errors_grow":
                    at = 2 + 29 + 2   # sensor 0's read_errors
                    v = int.from_bytes(body[at:at + 4], "little") + self._healths
                    body[at:at + 4] = v.to_bytes(4, "little")
        if f == "bad_crc_health" and t is MsgType.HEALTH and periodic:
            body[-1] ^= 0x01
            self._out += cobs.encode(bytes(body)) + b"\x00"
            return False
        after_get_info, self._after_get_info = self._after_get_info, (
            t is MsgType.ACK and e.fields["cmd"] == MsgType.GET_INFO)
        if f == "no_boot_info" and t is MsgType.INFO and not after_get_info:
            return False
        if t is MsgType.INFO:
            n = body[2 + 3]
            self._tick_us = 1_000_000 // int.from_bytes(body[2 + 4:2 + 6], "little")
            self._hz = int.from_bytes(body[2 + 6:2 + 8], "little")     # frame_hz
            boot = body[2 + 37 + 2 * n] == 0       # 1.4: info_kind 0 = BOOT (S6.2.1)
            if boot:
                self._boot_infos += 1
                if f == "boot_info_twice" and not self._boot_info:
                    self._boot_info = cobs.encode(bytes(body)) + b"\x00"   # its CRC as sent
                if f == "no_reboot_info" and self._boot_infos > 1:
                    return False
                if f == "reboot_upper_half":
                    return False
            if f == "board_out_of_range":
                body[2 + 20 + 2 * n] = 7
            if f == "resync_idle_short":
                body[2 + 53 + 2 * n:2 + 55 + 2 * n] = (1000).to_bytes(2, "little")
            if f == "reset_cause_zero_in_answer" and not boot:
                body[2 + 15] = 0
            if f == "fallback_fast":
                at = 2 + 61 + 2 * n
                self._fallback_us = 1000 * int.from_bytes(body[at:at + 2], "little")
            if f == "gyro_info_chip0" and not boot:
                g = 2 + 21 + 2 * n     # S6.1.9.8: gyro_chip, gyro_addr, then range .. lpf
                for a, b in ((1, 3), (4, 10), (12, 16)):
                    body[g + a:g + b] = bytes(b - a)
            if f == "fault_keeps_id" and not boot:
                for i in self._faulted:
                    body[2 + 20 + 2 * i] = 0x30
        if t is MsgType.INFO and f in ("answer_info_kind0", "info_tag_wrong",
                                       "info_frame_hz_stale", "info_cpi_stale") and not boot:
            at = 2 + 37 + 2 * n
            if f == "answer_info_kind0":
                body[at] = 0
            elif f == "info_tag_wrong":
                body[at + 1] = (body[at + 1] + 1) % 256
            elif self._frame_hz is None:   # frame_hz (cpi: the u16 after it, S6.2)
                at = 2 + 6 if f == "info_frame_hz_stale" else 2 + 8
                self._frame_hz = int.from_bytes(body[at:at + 2], "little")
            else:
                at = 2 + 6 if f == "info_frame_hz_stale" else 2 + 8
                body[at:at + 2] = self._frame_hz.to_bytes(2, "little")
        if f == "ping_token_wrong" and t is MsgType.ACK and e.fields["cmd"] == MsgType.PING:
            body[2 + 2] ^= 0x01
        if f == "wrong_version":
            body[0] = 0x13
        if f == "health_ticks_off" and t is MsgType.HEALTH and self._boot_infos:
            v = int.from_bytes(body[2 + 4:2 + 8], "little") + 3
            body[2 + 4:2 + 8] = (v % (1 << 32)).to_bytes(4, "little")
        if f == "sample_tus_early" and t is MsgType.SAMPLE:
            v = int.from_bytes(body[4:8], "little") - self._tick_us
            body[4:8] = (v % (1 << 32)).to_bytes(4, "little")
        if f in ("tus_jitter", "tus_offset") and t is MsgType.SAMPLE:
            self._jitter = getattr(self, "_jitter", 0) + 1
            if f == "tus_offset" or self._jitter % 997 == 0:
                v = int.from_bytes(body[4:8], "little") + (
                    500 if f == "tus_offset" else self._tick_us)
                body[4:8] = (v % (1 << 32)).to_bytes(4, "little")
        if f == "as_1_0":
            body[0] = 0x10
            if t is MsgType.INFO:
                del body[2 + 20 + 2 * body[2 + 3]:-2]   # 1.0's INFO ends with the sensors
        if f == "as_1_5_gyroless":
            body[0] = 0x15
            if t is MsgType.SAMPLE:
                body[-2:-2] = bytes([0x02]) + bytes(12) + b"\x5a"   # the block, one new byte
            elif t in (MsgType.INFO, MsgType.HEALTH):
                body[-2:-2] = b"\x5a"
        if f in ("as_1_3_sample_between", "as_1_3_big_buffer"):
            body[0] = 0x13
            if t is MsgType.INFO:
                del body[2 + 21 + 2 * body[2 + 3]:-2]   # 1.3's INFO ends with board
        if f == "clock_from_zero" and t in (MsgType.SAMPLE, MsgType.HEALTH):
            at = 4 if t is MsgType.SAMPLE else 2
            v = (int.from_bytes(body[at:at + 4], "little") - self._tick_us) % (1 << 32)
            body[at:at + 4] = v.to_bytes(4, "little")
        if f in ("reinits_count_boot", "reinits_uncounted") and t is MsgType.HEALTH:
            for i in range(body[2 + 28]):
                at = 2 + 29 + 6 * i
                v = int.from_bytes(body[at:at + 2], "little") + 1
                v = v if f == "reinits_count_boot" else 0
                body[at:at + 2] = (v % 65536).to_bytes(2, "little")
        if f == "reboot_upper_half" and t in (MsgType.SAMPLE, MsgType.HEALTH) \
                and self._boot_infos <= 1:
            at = 4 if t is MsgType.SAMPLE else 2
            v = (int.from_bytes(body[at:at + 4], "little") + UPPER_HALF_US) % (1 << 32)
            body[at:at + 4] = v.to_bytes(4, "little")
        if f == "reboot_clock_ahead" and t in (MsgType.SAMPLE, MsgType.HEALTH) \
                and self._boot_infos > 1:
            ahead = 5_000_000 // self._tick_us          # ticks; SAMPLEs at INFO's frame rate
            frames = 5 * self._hz
            at = 4 if t is MsgType.SAMPLE else 2
            v = (int.from_bytes(body[at:at + 4], "little") + 5_000_000) % (1 << 32)
            body[at:at + 4] = v.to_bytes(4, "little")
            if t is MsgType.SAMPLE:
                seq = (int.from_bytes(body[2:4], "little") + frames) % 65536
                body[2:4] = seq.to_bytes(2, "little")
            else:
                for off, add in ((6, ahead), (18, frames)):     # ticks, frames_dropped
                    v = (int.from_bytes(body[off:off + 4], "little") + add) % (1 << 32)
                    body[off:off + 4] = v.to_bytes(4, "little")
        if f == "clock_slow" and t in (MsgType.SAMPLE, MsgType.HEALTH):
            at = 4 if t is MsgType.SAMPLE else 2
            v = int(int.from_bytes(body[at:at + 4], "little") * 0.97)
            body[at:at + 4] = v.to_bytes(4, "little")
        if f == "clock_from_power_on" and t in (MsgType.SAMPLE, MsgType.HEALTH):
            at = 4 if t is MsgType.SAMPLE else 2
            v = (int.from_bytes(body[at:at + 4], "little") + 330_000) % (1 << 32)
            body[at:at + 4] = v.to_bytes(4, "little")
        if f in ("loses_burst_nak", "burst_nak_counted") and t in (MsgType.ACK, MsgType.NAK) \
                and self._after_burst is not None:
            self._after_burst += 1
            if self._after_burst == 7:
                self._after_burst = None
                self._nak_bytes += (len(body) + 2) if f == "burst_nak_counted" else 0
                return False
        if f == "counts_empty_frames" and t is MsgType.HEALTH:
            v = (int.from_bytes(body[2 + 24:2 + 28], "little") + self._empties) % (1 << 32)
            body[2 + 24:2 + 28] = v.to_bytes(4, "little")
        if f == "tx_bytes_phantom" and t is MsgType.HEALTH:
            self._nak_bytes += 7
            v = (int.from_bytes(body[2 + 20:2 + 24], "little") + self._nak_bytes) % (1 << 32)
            body[2 + 20:2 + 24] = v.to_bytes(4, "little")
        if f == "burst_nak_counted" and t is MsgType.HEALTH:   # tx_bytes_dropped (S6.3)
            v = (int.from_bytes(body[2 + 20:2 + 24], "little") + self._nak_bytes) % (1 << 32)
            body[2 + 20:2 + 24] = v.to_bytes(4, "little")
        if f in ("drops_counted", "overruns_counted", "late_ack_dropping"):
            if not self._drop_counted(t, e, body, t is MsgType.HEALTH and not after_get_health):
                return False
        if t is MsgType.SAMPLE:
            self._samples += 1
            n = body[8]
            if f in ("seq_skip", "seq_start_1"):
                seq = int.from_bytes(body[2:4], "little")
                seq = (seq + (seq // 50 if f == "seq_skip" else 1)) % 65536
                body[2:4] = seq.to_bytes(2, "little")
            for i in range(n):
                if f == "motion_flag_cleared":
                    body[SENSOR0 + 10 * i] &= ~ST_MOTION & 0xFF
                if f == "skipped_flag" and self._samples % 400 == 0:
                    body[SENSOR0 + 10 * i] |= ST_SKIPPED
            if f == "resync_too_often" and self._samples % 10 == 0 and any(
                    not body[SENSOR0 + 10 * i] & ST_OK for i in range(n)):
                for i in range(n):
                    body[SENSOR0 + 10 * i] |= ST_SKIPPED
            if f == "skipped_with_fault" and self._samples % 400 == 0 and any(
                    not body[SENSOR0 + 10 * i] & ST_OK for i in range(n)):
                for i in range(n):
                    body[SENSOR0 + 10 * i] |= ST_SKIPPED
            if f == "skipped_one_sensor":
                for i in range(1, n):
                    body[SENSOR0 + 10 * i] &= ~ST_SKIPPED & 0xFF
            if f == "counts_reset_with_counters":
                self._moved += 100
                v = int.from_bytes(body[SENSOR0 + 1:SENSOR0 + 5], "little") + self._moved
                body[SENSOR0 + 1:SENSOR0 + 5] = (v % (1 << 32)).to_bytes(4, "little")
                body[SENSOR0] |= ST_MOTION
            if self._since_reset is not None:
                self._since_reset += 1
                if self._since_reset == 5 and f == "skipped_after_reset":
                    for i in range(n):
                        body[SENSOR0 + 10 * i] |= ST_SKIPPED
                if self._since_reset == 5 and f == "other_n_after_reset" and n > 1:
                    del body[2 + 7 + 10 * (n - 1):2 + 7 + 10 * n]
                    body[8] = n - 1
                    n -= 1
            if f == "false_overflow" and self._samples % 500 == 0:
                body[SENSOR0] |= ST_DXOVF
            if f == "other_n" and self._samples % 500 == 0 and n > 1:
                del body[2 + 7 + 10 * (n - 1):2 + 7 + 10 * n]     # its last sensor block
                body[8] = n - 1
                n -= 1
            if f.startswith("gyro_") and len(body) == 2 + 7 + 10 * n + GYRO_BLOCK + 2:
                self._gyro(body, 2 + 7 + 10 * n)
            if f == "boot_info_twice" and self._samples == 1500:
                self._out += self._boot_info
            if f == "no_reinit_bit":
                for i in range(n):
                    body[SENSOR0 + 10 * i] &= ~ST_REINIT & 0xFF
            if f == "qfresh_never":
                for i in range(n):
                    body[SENSOR0 + 10 * i] &= ~ST_QFRESH & 0xFF
            if f == "fallback_fast":
                self._fallback_fast(body, n)
            self._faulted = {i for i in range(n) if body[SENSOR0 + 10 * i] & ST_FAULT}
            if f == "skipped_never":
                for i in range(n):
                    body[SENSOR0 + 10 * i] &= ~ST_SKIPPED & 0xFF
        if f == "gyro_read_hz_half" and t is MsgType.INFO:
            at = 2 + 31 + 2 * body[5]   # gyro_read_hz after board (S6.2)
            v = int.from_bytes(body[at:at + 2], "little") // 2
            body[at:at + 2] = v.to_bytes(2, "little")
        return True

    def _drop_counted(self, t, e, body: bytearray, periodic: bool = False) -> bool:
        """drops_counted: False drops this SAMPLE (or every 2nd periodic HEALTH) as the device
        would (S7.5); a HEALTH then counts it (a SAMPLE: frames_sent -> frames_dropped; its
        wire bytes in tx_bytes_dropped)."""
        if t in (MsgType.ACK, MsgType.NAK):
            self._waiting = max(0, self._waiting - 1)
            if t is MsgType.ACK and e.fields["cmd"] == MsgType.RESET_COUNTERS:
                # the counters restart; the clock's overrun ticks stay in it
                self._dropped = [0 if self.fault != "overruns_counted" else self._dropped[0], 0]
        if self.fault == "overruns_counted":
            return self._overrun(t, body)
        if self.fault == "late_ack_dropping":
            if t is MsgType.HEALTH:      # frames_sent -> frames_dropped, tx_bytes_dropped
                k, nbytes = self._dropped
                for at, v in ((2 + 12, -k), (2 + 16, k), (2 + 20, nbytes)):
                    x = (int.from_bytes(body[at:at + 4], "little") + v) % (1 << 32)
                    body[at:at + 4] = x.to_bytes(4, "little")
            return True
        if t is MsgType.HEALTH and periodic and self.fault == "drops_counted" \
                and self._healths % 2 == 0:    # not an answer: dropped whatever waits
            self._dropped[1] += len(body) + 2          # 35 + 6 n wire bytes (S6.3)
            return False
        if t is MsgType.HEALTH:
            k, nbytes = self._dropped
            for at, v in ((2 + 12, -k), (2 + 16, k), (2 + 20, nbytes)):
                x = (int.from_bytes(body[at:at + 4], "little") + v) % (1 << 32)
                body[at:at + 4] = x.to_bytes(4, "little")
        if t is MsgType.SAMPLE:
            self._drop_seen = getattr(self, "_drop_seen", 0) + 1
            if self._drop_seen % 300 == 0 and not self._waiting:
                self._dropped[0] += 1
                self._dropped[1] += len(body) + 2      # S6.3: COBS byte and delimiter too
                return False
        return True

    def _overrun(self, t, body: bytearray) -> bool:
        """overruns_counted: 2 overrun ticks before every 500th SAMPLE; the clock of every
        frame after them moves on by 2 ticks (``_dropped``: [ticks moved, overruns since a
        reset])."""
        if t is MsgType.SAMPLE:
            self._drop_seen = getattr(self, "_drop_seen", 0) + 1
            if self._drop_seen % 500 == 0 and not self._waiting:
                self._dropped = [self._dropped[0] + 2, self._dropped[1] + 2]
        if t in (MsgType.SAMPLE, MsgType.HEALTH):
            at = 4 if t is MsgType.SAMPLE else 2
            v = (int.from_bytes(body[at:at + 4], "little") + self._dropped[0] * self._tick_us)
            body[at:at + 4] = (v % (1 << 32)).to_bytes(4, "little")
        if t is MsgType.HEALTH:
            v = int.from_bytes(body[2 + 8:2 + 12], "little") + self._dropped[1]
            body[2 + 8:2 + 12] = (v % (1 << 32)).to_bytes(4, "little")
        return True

    def _fallback_fast(self, body: bytearray, n: int) -> None:
        """A SKIPPED SAMPLE half a fallback period after the start of each SKIPPED run."""
        t = int.from_bytes(body[4:8], "little")
        skipped = bool(body[SENSOR0] & ST_SKIPPED)
        if skipped and not self._in_run and self._fallback_us:
            self._extra_at = (t + self._fallback_us // 2) % (1 << 32)
        elif (self._extra_at is not None and (t - self._extra_at) % (1 << 32) < (1 << 31)
              and any(not body[SENSOR0 + 10 * i] & ST_OK for i in range(n))):
            self._extra_at = None
            for i in range(n):
                body[SENSOR0 + 10 * i] |= ST_SKIPPED
        self._in_run = skipped

    def _gyro(self, body: bytearray, at: int) -> None:
        """The gyro faults on a SAMPLE whose block starts at body offset ``at``."""
        f = self.fault
        z = int.from_bytes(body[at + 9:at + 13], "little", signed=True)
        if f == "gyro_block_dropped":
            del body[at:at + GYRO_BLOCK]
        elif f == "gyro_sum_16bit":
            z = (z + 0x8000) % 0x10000 - 0x8000
        elif f == "gyro_ok_and_fault" and self._samples % 300 == 0 and body[at] & 0x01:
            body[at] |= 0x02
        elif f == "gyro_reinit_dropped":
            body[at] &= ~0x04 & 0xFF     # GST_REINIT
        elif f == "gyro_missing_moves" and body[at] & 0x20:
            z = (z + self._samples + (1 << 31)) % (1 << 32) - (1 << 31)
        if f != "gyro_block_dropped":
            body[at + 9:at + 13] = z.to_bytes(4, "little", signed=True)

    def read(self, n: int = 1) -> bytes:
        if not self._out:
            self._pump()
        out = bytes(self._out[:n])
        del self._out[:n]
        return out

    @property
    def in_waiting(self) -> int:
        return len(self._out) or self.inner.in_waiting

    def flush(self) -> None:
        self.inner.flush()

    def close(self) -> None:
        self.inner.close()

    @property
    def timeout(self):
        return self.inner.timeout
