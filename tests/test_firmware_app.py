"""The firmware's application layer (firmware/src/app.c) compiled for the host with the real
sampler, driver, link and framing behind the fake sensor bus (firmware/test/host/test_app.c);
what it queues for the UART is decoded with the host decoder."""

from __future__ import annotations

import binascii
import subprocess

import pytest
from cobs import cobs

from mousepose.protocol import MsgType, Status, decode_bytes
from mousepose.vrig import HARNESS_DIR
from mousepose.firmware.build import FIRMWARE_DIR, compile_host_program

BOOT_TICKS = 400  # power-up wait (320 ms) + probe + init writes, at 1 kHz
N = 3
# S8.1 (1.4): room the ring keeps for the answers of two commands, a NAK of noise glued to the
# command (9 wire bytes, S2.8), an ACK (12) and the larger of INFO (1.4: 21 + 2 N + 16 gyro +
# 26 timing payload bytes) and HEALTH (29 + 6 N) each, 6 bytes of framing apiece
ANSWER_RESERVE = 2 * (9 + 12 + max(63 + 2 * N, 29 + 6 * N) + 6)


class App:
    def __init__(self, program):
        self.proc = subprocess.Popen([str(program)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True)

    def ask(self, line: str) -> str:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return self.proc.stdout.readline().strip()

    def events(self):
        events, _ = decode_bytes(bytes.fromhex(self.ask("drain")))
        assert all(e.status is Status.OK for e in events), [e.status for e in events]
        return events

    def command(self, mtype: int, tag: int, args: bytes = b""):
        body = bytes([0x10, mtype, tag]) + args
        body += binascii.crc_hqx(body, 0xFFFF).to_bytes(2, "little")
        assert self.ask("rx " + (cobs.encode(body) + b"\x00").hex()) == "ok"

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=10)


@pytest.fixture(scope="module")
def program():
    src, test = FIRMWARE_DIR / "src", FIRMWARE_DIR / "test" / "host"
    return compile_host_program(
        "test_app",
        [test / "test_app.c", test / "fake_bus.c", src / "app.c", src / "sampler.c",
         src / "fct3065.c", src / "link.c", src / "frame.c", src / "messages.c",
         HARNESS_DIR / "fct3065_model.c"],
        defines=["MP_HOST_TEST", f"MP_N_SENSORS={N}"],
        include_dirs=[FIRMWARE_DIR / "include", src, HARNESS_DIR, test],
    )


@pytest.fixture
def app(program):
    a = App(program)
    a.ask(f"cycle {BOOT_TICKS}")
    yield a
    a.close()


def _of(events, mtype):
    return [e for e in events if e.type is mtype]


def test_info_comes_before_the_first_sample(app):
    events = app.events()
    assert events[0].type is MsgType.INFO
    assert events[0].fields["n"] == N and events[0].fields["reset_cause"] == 1
    assert (events[0].fields["info_kind"], events[0].fields["info_tag"]) == (0, 0)  # boot INFO
    samples = events[1:]
    assert samples and all(e.type is MsgType.SAMPLE for e in samples)
    assert samples[0].fields["seq"] == 0


def test_an_unframed_snapshot_is_dropped_whole_and_seq_shows_it(app):
    app.events()
    app.ask("tick 3")  # the main loop is busy: three SAMPLEs due, one snapshot slot
    app.ask("poll")
    app.ask("cycle 1")
    samples = _of(app.events(), MsgType.SAMPLE)
    seqs = [e.fields["seq"] for e in samples]
    assert seqs[1] - seqs[0] == 3  # the two snapshots that found the slot full are gaps
    app.command(0x86, 1)  # GET_HEALTH
    health = _of(app.events(), MsgType.HEALTH)[0].fields
    assert health["frames_dropped"] == 2
    assert health["frames_sent"] + health["frames_dropped"] == seqs[-1] + 1  # S6.3.2
    assert health["tx_bytes_dropped"] == 0     # S6.3 (1.4): they never reached the buffer


def test_a_full_tx_ring_drops_whole_frames_and_counts_them(app):
    app.events()
    app.ask("line 0")  # the line stalls (host not reading)
    app.ask("cycle 60")  # 60 SAMPLEs of 43 wire bytes into a 1024-byte ring
    samples = _of(app.events(), MsgType.SAMPLE)
    assert len(samples) == (1023 - ANSWER_RESERVE) // (13 + 10 * N)  # the reserve stays free
    app.ask("line 100")
    app.ask("cycle 1")
    app.command(0x86, 2)
    events = app.events()
    health = _of(events, MsgType.HEALTH)[0].fields
    dropped = 60 - len(samples)
    assert health["frames_dropped"] == dropped
    assert health["tx_bytes_dropped"] == dropped * (13 + 10 * N)
    gap = _of(events, MsgType.SAMPLE)[0].fields["seq"] - samples[-1].fields["seq"]
    assert gap == dropped + 1


def test_answers_are_never_dropped_when_samples_fill_the_ring(app):
    # S8.1 (1.4): the line stalls, SAMPLEs fill the ring up to the answer reserve; the
    # answers of two commands (ACK + INFO, ACK + HEALTH: the largest) still go out whole
    app.events()
    app.ask("line 0")
    app.ask("cycle 60")
    app.command(0x81, 21)
    app.command(0x86, 22)
    app.ask("cycle 5")
    events = app.events()
    answers = [e for e in events if e.type is not MsgType.SAMPLE]
    assert [e.type for e in answers] == [MsgType.ACK, MsgType.INFO, MsgType.ACK, MsgType.HEALTH]
    assert [a.fields["tag"] for a in answers[::2]] == [21, 22]
    assert (answers[1].fields["info_kind"], answers[1].fields["info_tag"]) == (1, 21)


def test_set_cpi_ack_comes_after_the_sample_that_closes_the_old_cpi(app):
    # S8.4 (1.4): the tick that writes the new cpi closes the frame (read at the old cpi) and
    # restarts the frame phase: the SAMPLE before the ACK is that one, the next is one frame
    # period later, and every SAMPLE after the ACK reads at the new cpi only
    app.events()
    app.command(0x82, 30, (250).to_bytes(2, "little"))
    app.ask("cycle 9")
    app.command(0x83, 31, (1600).to_bytes(2, "little"))
    app.ask("cycle 22")
    events = app.events()
    kinds = [e.type for e in events]
    ack = next(i for i, e in enumerate(events) if e.type is MsgType.ACK and e.fields["tag"] == 31)
    assert events[ack].fields["value"] == 1600
    before = [e.fields["t_us"] for e in events[:ack] if e.type is MsgType.SAMPLE]
    after = [e.fields["t_us"] for e in events[ack:] if e.type is MsgType.SAMPLE]
    assert kinds[ack - 1] is MsgType.SAMPLE and 0 < before[-1] - before[-2] <= 4000
    assert after[0] - before[-1] == 4000 and {b - a for a, b in zip(after, after[1:])} == {4000}
    assert [app.ask(f"config {i}") for i in range(N)] == ["3"] * N


def test_a_main_loop_a_tick_late_sends_no_new_cpi_sample_before_the_ack(app):
    # S8.4.cpi (a) (1.4, review 91's H1): each pass of the main loop has a tick come in right
    # after it read cpi_done, so the pass that frames the closing SAMPLE cannot see cpi_done
    # and the next pass finds the next tick's SAMPLE (new cpi only) waiting: the ACK goes
    # before it, the closing SAMPLE (the one framed in the pass whose tick wrote the
    # CONFIGURATION) being the last SAMPLE before the ACK
    app.events()
    app.command(0x83, 32, (800).to_bytes(2, "little"))
    events, closing = [], None
    old = app.ask("config 0")
    for _ in range(20):
        app.ask("latepoll 1")
        events += app.events()
        if closing is None and app.ask("config 0") != old:
            closing = [e for e in events if e.type is MsgType.SAMPLE][-1]
    ack = next(i for i, e in enumerate(events) if e.type is MsgType.ACK and e.fields["tag"] == 32)
    before = [e for e in events[:ack] if e.type is MsgType.SAMPLE]
    after = [e for e in events[ack:] if e.type is MsgType.SAMPLE]
    assert closing is not None and before[-1] is closing
    assert after[0].fields["seq"] == (closing.fields["seq"] + 1) % 65536
    assert after[0].fields["t_us"] - closing.fields["t_us"] == 1000      # one frame period


def test_a_frame_rate_change_behind_a_set_cpi_takes_effect_at_its_turn(app):
    # S8.4 (1.4, review 4's Q11): a command waiting behind a SET_CPI is applied when its turn
    # comes, right after that ACK: a SET_FRAME_RATE sent with the SET_CPI still orders its own
    # SAMPLEs (every one after its ACK at the new rate, one new period from the last before)
    app.events()
    app.command(0x83, 50, (1600).to_bytes(2, "little"))
    app.command(0x82, 51, (250).to_bytes(2, "little"))   # arrives while the ACK of 50 waits
    app.ask("cycle 30")
    events = app.events()
    acks = [i for i, e in enumerate(events) if e.type is MsgType.ACK]
    assert [events[i].fields["tag"] for i in acks] == [50, 51]
    t = [(i, e.fields["t_us"]) for i, e in enumerate(events) if e.type is MsgType.SAMPLE]
    before = [x for i, x in t if i < acks[1]]
    after = [x for i, x in t if i > acks[1]]
    assert {b - a for a, b in zip(before, before[1:])} <= {1000}     # the old rate up to it
    assert 4000 <= after[0] - before[-1] < 4000 + 1000 and {b - a for a, b in zip(after, after[1:])} == {4000}


def test_commands_behind_a_set_cpi_are_answered_in_order(app):
    app.events()
    app.command(0x83, 40, (800).to_bytes(2, "little"))
    app.command(0x85, 41, (7).to_bytes(4, "little"))
    app.command(0x86, 42)
    app.ask("cycle 6")
    answers = [e for e in app.events() if e.type is not MsgType.SAMPLE]
    assert [(e.type, e.fields.get("tag")) for e in answers] == [
        (MsgType.ACK, 40), (MsgType.ACK, 41), (MsgType.ACK, 42), (MsgType.HEALTH, None)]


def test_set_frame_rate_and_out_of_range_values(app):
    app.events()
    app.command(0x82, 3, (0).to_bytes(2, "little"))
    app.command(0x82, 4, (3).to_bytes(2, "little"))  # does not divide 1000
    app.command(0x82, 5, (250).to_bytes(2, "little"))
    app.ask("cycle 20")
    events = app.events()
    answers = [(e.type, e.fields) for e in events if e.type in (MsgType.ACK, MsgType.NAK)]
    assert answers == [
        (MsgType.NAK, {"tag": 3, "cmd": 0x82, "reason": 7}),
        (MsgType.NAK, {"tag": 4, "cmd": 0x82, "reason": 7}),
        (MsgType.ACK, {"tag": 5, "cmd": 0x82, "value": 250}),
    ]
    t = [e.fields["t_us"] for e in _of(events, MsgType.SAMPLE)]
    assert len(t) == 5 and {b - a for a, b in zip(t, t[1:])} == {4000}


def test_set_cpi_reaches_the_chips_and_info(app):
    app.events()
    app.command(0x83, 6, (1200).to_bytes(2, "little"))
    app.command(0x83, 7, (1600).to_bytes(2, "little"))
    app.ask("cycle 4")
    assert [app.ask(f"config {i}") for i in range(N)] == ["3"] * N
    app.command(0x81, 8)  # GET_INFO: ACK, then INFO
    events = app.events()
    answers = [e for e in events if e.type in (MsgType.ACK, MsgType.NAK, MsgType.INFO)]
    assert [e.type for e in answers] == [MsgType.NAK, MsgType.ACK, MsgType.ACK, MsgType.INFO]
    assert answers[0].fields["reason"] == 7 and answers[1].fields["value"] == 1600
    assert answers[3].fields["cpi"] == 1600


def test_reset_counters_and_reinit_count_after_a_replug(app):
    app.ask("unplug 1")
    app.ask("cycle 50")
    app.ask("plug 1")
    app.ask("cycle 1100")
    app.command(0x86, 9)
    health = _of(app.events(), MsgType.HEALTH)[-1].fields
    assert health["sensors"][1]["reinits"] == 1 and health["sensors"][1]["read_errors"] > 0
    assert health["sensors"][0] == {"reinits": 0, "read_errors": 0}
    app.command(0x84, 10)  # RESET_COUNTERS
    app.command(0x86, 11)
    app.ask("cycle 2")
    events = app.events()
    health = _of(events, MsgType.HEALTH)[-1].fields
    assert health["ticks"] == 0 and health["frames_sent"] == 0 and health["bad_commands"] == 0
    assert health["sensors"][1] == {"reinits": 0, "read_errors": 0}
    assert _of(events, MsgType.SAMPLE)[-1].fields["sensors"][1]["status"] & 0x01


# after tick 100 (the boot hold: the writes go before the probe), 322 (merged into the init
# writes of ticks 323..326), 325 (after its CONFIGURATION write: unlock and CONFIGURATION
# again, then the lock)
@pytest.mark.parametrize("at_tick, late", [(100, 3), (322, 0), (325, 2)])
def test_set_cpi_during_the_boot_init_is_acked_at_once_and_the_boot_info_states_it(
        program, at_tick, late):
    # S8.4.cpi (1.4): a SET_CPI before the BOOT INFO is ACKed at once (no SAMPLE to order);
    # its three writes take the next maintenance slots (before the probe, in the boot hold;
    # merged into the boot init's four, during them), so the boot tick B = H + 6 = 326 comes
    # up to 3 ticks later, and the BOOT INFO and every chip hold the new cpi
    a = App(program)
    try:
        a.ask(f"cycle {at_tick}")
        a.command(0x83, 5, (1600).to_bytes(2, "little"))
        a.ask(f"cycle {BOOT_TICKS - at_tick}")
        events = a.events()
        assert events[0].type is MsgType.ACK and events[0].fields["value"] == 1600
        info = events[1].fields
        assert events[1].type is MsgType.INFO and (info["cpi"], info["info_kind"]) == (1600, 0)
        first = events[2].fields
        assert (first["seq"], first["t_us"]) == (0, (326 + late + 1) * 1000)
        assert {a.ask(f"config {i}") for i in range(N)} == {"3"}   # CPI code 3 = 1600
    finally:
        a.close()


def test_set_cpi_is_three_writes_configuration_the_second(app):
    # S8.4.cpi (1.4): unlock, CONFIGURATION, lock, one a tick: the chips hold the new code
    # from the second tick after the command (unlock first)
    app.events()
    app.command(0x83, 7, (1600).to_bytes(2, "little"))
    got = []
    for _ in range(4):
        app.ask("cycle 1")
        got.append(app.ask("config 0"))
    assert got == ["1", "3", "3", "3"]
    acks = [e for e in app.events() if e.type is MsgType.ACK]
    assert [(e.fields["tag"], e.fields["value"]) for e in acks] == [(7, 1600)]


def test_one_set_cpi_after_another_starves_neither_the_id_check_nor_a_return(app):
    # S6.1.8, S8.4.cpi (1.4, review 4's Q3): a host that always keeps a SET_CPI waiting behind
    # the one in progress (S8.1 allows two unanswered) has the next applied right after each
    # ACK; the writes never stop, yet PRODUCT_ID1 is read in one of every 7 slots (a wrong ID
    # is FAULT within 8 ticks) and each SET_CPI waits for the lock before it (a returning
    # sensor's init, merged into the writes, ends: OK within 20 ticks that read the bus)
    app.events()
    tags = iter(range(40, 256))
    samples, acks = [], []

    def run(ticks):
        for _ in range(ticks):
            app.ask("cycle 1")
            events = app.events()
            for e in _of(events, MsgType.ACK):
                acks.append(e.fields["value"])
                app.command(0x83, next(tags), (800 if len(acks) % 2 else 1600).to_bytes(2, "little"))
            samples.extend(_of(events, MsgType.SAMPLE))

    app.command(0x83, next(tags), (1600).to_bytes(2, "little"))
    app.command(0x83, next(tags), (800).to_bytes(2, "little"))
    run(20)
    start = len(samples)
    app.ask("id1 2 0x12")        # sensor 2's chip answers a wrong ID from the next tick on
    run(12)
    status = [e.fields["sensors"][2]["status"] for e in samples[start:]]
    fault = next(k for k, st in enumerate(status) if st & 0x10)
    assert fault < 8, status     # the SAMPLE of the 8th tick at the latest
    start = len(samples)
    app.ask("id1 2 0x30")        # the right chip again
    run(40)
    status = [e.fields["sensors"][2]["status"] for e in samples[start:]]
    back = next(k for k, st in enumerate(status) if st & 0x20)   # REINIT
    reading = sum(1 for st in status[:back + 1] if not st & 0x80)
    assert reading <= 20 and status[-1] & 0x01, status
    assert len(acks) >= 15 and set(acks) == {800, 1600}


@pytest.mark.parametrize("at_tick, ids", [(100, (0, 0)), (321, (0x30, 0)), (322, (0x30, 0x70))])
def test_get_info_in_the_boot_hold_is_answered_at_once_before_the_boot_info(program, at_tick, ids):
    # S8.4.cpi, S6.2 (1.4, review 4's Q4): not held until the BOOT INFO: its ACK and ANSWER
    # INFO come at once; a sensor whose probe (tick H + 1 = 321) was not yet collected reads
    # product_id1 0, one whose PRODUCT_ID2 (tick 322) was not read product_id2 0; the BOOT INFO
    # after it carries what was read
    a = App(program)
    try:
        a.ask(f"cycle {at_tick}")
        a.command(0x81, 9)
        a.ask(f"cycle {BOOT_TICKS - at_tick}")
        events = a.events()
        assert [e.type for e in events[:3]] == [MsgType.ACK, MsgType.INFO, MsgType.INFO]
        answer, boot = events[1].fields, events[2].fields
        assert (answer["info_kind"], answer["info_tag"], boot["info_kind"]) == (1, 9, 0)
        assert {(p["product_id1"], p["product_id2"]) for p in answer["sensors"]} == {ids}
        assert {(p["product_id1"], p["product_id2"]) for p in boot["sensors"]} == {(0x30, 0x70)}
        assert events[3].type is MsgType.SAMPLE and events[3].fields["seq"] == 0
    finally:
        a.close()


def test_a_command_applied_after_the_boot_tick_comes_after_the_boot_info(program):
    # S8.4.cpi, S7.2 (1.4, review 13's M1): a SET_CPI whose bytes are handled after tick B's
    # interrupt (B = 326: its tick T is B) but before the main loop queued the BOOT INFO is
    # applied after it: the BOOT INFO (old cpi) first, then the SAMPLEs up to the one that
    # closes the old cpi's interval, then the ACK, and every SAMPLE after the ACK at the new
    # cpi. Were it taken as "ahead of the stream" (ACKed at once, the BOOT INFO saying 1600)
    # its CONFIGURATION would come after B and seq 0's reads would be at the old cpi, which
    # the host could not tell
    a = App(program)
    try:
        a.ask("cycle 325")
        a.ask("tick 1")                                       # tick B, no main-loop pass yet
        a.command(0x83, 5, (1600).to_bytes(2, "little"))
        a.ask("cycle 20")
        events = a.events()
        assert events[0].type is MsgType.INFO
        assert (events[0].fields["info_kind"], events[0].fields["cpi"]) == (0, 1000)
        ack = next(k for k, e in enumerate(events) if e.type is MsgType.ACK)
        assert events[ack].fields["value"] == 1600
        # the SAMPLEs before the ACK close at the CONFIGURATION write's tick, B + 3 here (the
        # ID check's PRODUCT_ID1 read, unlock, CONFIGURATION), within S8.4.cpi's 6 + r
        assert [e.fields["t_us"] for e in events[1:ack]] == [327_000, 328_000, 329_000]
        assert {a.ask(f"config {i}") for i in range(N)} == {"3"}
    finally:
        a.close()


# (the SET_CPI's tick or None, the tick after which sensor 1 answers its ID, B, joined)
@pytest.mark.parametrize("cpi_at, valid_after, boot_tick, joined", [
    (None, 321, 328, True),     # valid at the resync's own read (H + 2): B = H + 7 + r
    (None, 322, 329, True),     # valid at the PRODUCT_ID2 read after the hold: B = H + 8 + r
    (None, 324, 328, False),    # valid only once the boot init's writes began: a return
    (100, 325, 332, True),      # and with a SET_CPI in the boot hold: B = H + 11 + r
    (100, 327, 331, False)])
def test_a_garbage_line_that_answers_its_id_during_the_boot_init(program, cpi_at, valid_after,
                                                                  boot_tick, joined):
    # S7.2 (1.4, device 10's Q2): a line answering garbage (0x12) at the probe of tick H + 1 =
    # 321 is resynced at once (its read at 322, one held tick); found valid at a read before
    # the boot init's writes begin it joins the boot init (OK at the end of tick B, no REINIT,
    # not in reinits), found valid later it is a return (REINIT, reinits 1)
    a = App(program)
    try:
        a.ask("id1 1 0x12")
        if cpi_at is not None:
            a.ask(f"cycle {cpi_at}")
            a.command(0x83, 5, (1600).to_bytes(2, "little"))
        a.ask(f"cycle {valid_after - (cpi_at or 0)}")
        a.ask("id1 1 0x30")
        a.ask("cycle 1200")
        a.command(0x86, 9)
        a.ask("cycle 2")
        events = a.events()
        smp = _of(events, MsgType.SAMPLE)
        assert smp[0].fields["t_us"] == (boot_tick + 1) * 1000
        first = smp[0].fields["sensors"][1]["status"]
        reinits = _of(events, MsgType.HEALTH)[-1].fields["sensors"][1]["reinits"]
        assert (first & 0x01, reinits) == ((1, 0) if joined else (0, 1))
        reinit = any(e.fields["sensors"][1]["status"] & 0x20 for e in smp)   # REINIT
        assert reinit is not joined
    finally:
        a.close()


# (the SET_CPI's command tick after the MCU-only reset, the ticks that write sensor 0, the
# CONFIGURATION write's tick)
@pytest.mark.parametrize("cpi_at, write_ticks, config_tick", [
    # joins the reset's four writes (more than their lock left): the unlock already written at
    # B + 1 is written again, then OPERATION_MODE, CONFIGURATION with the new code, a tick
    # later than the reset's own; tick 9 is the ID check's PRODUCT_ID1 read (slots 3 .. 8 held
    # none), then the set's one lock
    (5, [5, 6, 7, 8, 10], 8),
    # only their lock left: it waits for that lock, then its own three writes (after the ID
    # check's read at 9)
    (7, [5, 6, 7, 8, 10, 11, 12], 11)], ids=["joins", "waits_for_the_lock"])
def test_set_cpi_during_an_mcu_only_resets_writes(program, cpi_at, write_ticks, config_tick):
    # S6.1.3, S8.4.cpi (1.4, review 17's M3): after an MCU-only reset (reset_cause 0x02:
    # H = 2, B = 4, seq 0 at 5000) the device redoes the four init writes in ticks B + 1 ..
    # B + 4 with the build's cpi, one set of writes like any for a SET_CPI; its ACK comes
    # after the SAMPLE of the CONFIGURATION write's tick, within 6 + resync_skip_ticks of
    # the command's tick
    a = App(program)
    try:
        a.ask(f"cycle {BOOT_TICKS}")
        a.command(0x83, 4, (800).to_bytes(2, "little"))    # the previous life's cpi
        a.ask("cycle 20")
        assert a.ask("config 0") == "0"                      # CPI code 0 = 800
        a.events()
        a.ask("reset 0x02")
        writes, configs = [], []
        for tick in range(1, 20):
            before = int(a.ask("writes 0"))
            if tick == cpi_at:
                a.ask("tick 1")                  # the command's tick T: applied after it
                a.command(0x83, 5, (1600).to_bytes(2, "little"))
                a.ask("poll")
            else:
                a.ask("cycle 1")
            if int(a.ask("writes 0")) > before:
                writes.append(tick)
            configs.append(a.ask("config 0"))
        assert writes == write_ticks
        # the reset's writes restore the build's cpi (code 1 = 1000) at B + 3 unless the
        # SET_CPI's code (3 = 1600) goes in first
        assert configs[:4] == ["0"] * 4
        assert configs.index("3") + 1 == config_tick <= cpi_at + 6 + 1
        # joined, the one CONFIGURATION write has the new code; waiting, the reset's own
        # (tick 7, code 1) came first
        assert ("1" in configs) is (config_tick > 8)
        events = a.events()
        assert (events[0].type, events[0].fields["info_kind"], events[0].fields["cpi"]) == (
            MsgType.INFO, 0, 1000)                # the build's cpi, not the previous life's
        ack = next(k for k, e in enumerate(events) if e.type is MsgType.ACK)
        assert events[ack].fields["value"] == 1600
        assert [e.fields["t_us"] for e in events[1:ack]] == [
            1000 * t for t in range(5, config_tick + 1)]
    finally:
        a.close()


def test_a_periodic_health_queued_late_keeps_its_due_ticks_clock(app):
    # S7.6 (1.4, review 25's H1): a periodic HEALTH's t_us and tick counters are those at the
    # end of the tick it is due in, whenever the main loop queues it: ticks run without a
    # main-loop pass across the due tick, then one pass queues it
    app.events()
    for _ in range(1100):
        app.ask("cycle 1")
        events = app.events()
        if any(e.type is MsgType.HEALTH for e in events):
            break
    due = next(e for e in events if e.type is MsgType.HEALTH).fields["t_us"]
    app.ask("cycle 997")                      # one tick before the next HEALTH is due
    app.events()
    app.ask("tick 4")                          # the due tick and three more, no pass
    app.ask("poll")
    health = next(e for e in app.events() if e.type is MsgType.HEALTH).fields
    assert health["t_us"] == due + 1_000_000
    assert health["t_us"] == (health["ticks"] + health["tick_overruns"]) * 1000
