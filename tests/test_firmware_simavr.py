"""The real firmware ELF (built offline with `pio run`) booted in simavr with modelled
FCT3065 sensors on its pins (host/mousepose/vrig/harness): the UART stream is decoded with the
host decoder, and the tick timing and inter-sensor skew are measured from pin edges in exact
CPU cycles. Every test runs on both boards (MEGA 2560, and the ATmega328P build: N <= 6 on
its PORTC0..5); the figures for N = 1, 3, 8 (MEGA) and 1, 3, 6 (328P) are written to
build/firmware-figures.json."""

from __future__ import annotations

import binascii
import functools
import json

import pytest
from cobs import cobs

from mousepose.protocol import MsgType, Status, decode_bytes
from mousepose.firmware.boards import get_board
from mousepose.firmware.build import BUILD_DIR, build_firmware, firmware_size
from mousepose.bench import soak_line as soak
from mousepose.vrig import smoke

BOOT_MS = 330  # power-up wait (tSIWTT from sleep, 320 ms) + probe + init writes
TICK_CYCLES = 16_000  # 1 kHz at 16 MHz
SENSOR_COUNTS = (1, 3, 6, 8)  # 6: the 328P's full port (on the MEGA only for the tick figures)


@pytest.fixture(scope="module", params=["mega", "nano"])
def board(request):
    return get_board(request.param)


@pytest.fixture(scope="module")
def harness(board):
    return smoke.build_harness(board.name)


class _Elves(dict):
    """The board's ELF per N, built on first use; N beyond the board's port is skipped."""

    def __init__(self, board, flags=()):
        super().__init__()
        self.board, self.flags = board, list(flags)

    def __missing__(self, n):
        if n > self.board.max_sensors:
            pytest.skip(f"the {self.board.title} reads at most {self.board.max_sensors} sensors")
        self[n] = build_firmware(env=self.board.env,
                                 build_flags=[f"-DMP_N_SENSORS={n}", *self.flags])
        return self[n]


@pytest.fixture(scope="module")
def elves(board):
    return _Elves(board)


def _events(run):
    events, _ = decode_bytes(run.uart)
    return [e for e in events if e.status is not Status.INCOMPLETE]  # the run stops mid-frame


def _command(mtype: int, tag: int, args: bytes = b"") -> bytes:
    body = bytes([0x10, mtype, tag]) + args
    body += binascii.crc_hqx(body, 0xFFFF).to_bytes(2, "little")
    return cobs.encode(body) + b"\x00"


def test_boots_with_info_then_a_valid_sample_stream(board, elves, harness):
    run = smoke.run(elves[3], 3, smoke.ms_to_cycles(BOOT_MS + 170), harness=harness)
    events = _events(run)
    assert all(e.status is Status.OK for e in events), [e.status for e in events][:5]
    info, samples = events[0], events[1:]
    assert info.type is MsgType.INFO
    f = info.fields
    assert (f["n"], f["tick_hz"], f["frame_hz"], f["cpi"], f["baud"], f["wiring"]) == (
        3, 1000, 1000, 1000, 1_000_000, 0)
    assert f["reset_cause"] & 0x01  # simavr starts like a power-on
    assert f["board"] == board.info_board  # 1.2: which board (S6.2)
    assert [(s["product_id1"], s["product_id2"]) for s in f["sensors"]] == [(0x30, 0x70)] * 3
    assert len(samples) >= 150 and all(e.type is MsgType.SAMPLE for e in samples)
    assert [e.fields["seq"] for e in samples] == list(range(len(samples)))
    t = [e.fields["t_us"] for e in samples]
    assert {b - a for a, b in zip(t, t[1:])} == {1000}
    for e in samples[1:]:
        assert all(s["status"] & 0x11 == 0x01 for s in e.fields["sensors"])  # OK, no FAULT
    # The rig moves sensor i by (i+1, -(i+1)) counts every millisecond: cumulative counts
    # follow exactly, with at most one step of phase between the rig's clock and the tick.
    last = samples[-1].fields["sensors"]
    for i, s in enumerate(last):
        assert s["x_counts"] == -s["y_counts"]
        assert s["x_counts"] % (i + 1) == 0
        assert abs(s["x_counts"] // (i + 1) - len(samples)) <= 2
        assert s["quality"] == 0x40
    assert run.stats["thold_violations"] == run.stats["recovery_violations"] == 0
    assert run.stats["contention"] == 0


def test_long_resync_build_boots_and_streams(board, harness):
    # MP_RESYNC_TIMING=1: the FCT3065 vendor SDK's resync (SCLK low 10 ms, high 40 ms) is a
    # buildable choice; its boot holds SCLK low 11 ticks before the power-up wait.
    elf = _Elves(board, ["-DMP_RESYNC_TIMING=1"])[3]
    run = smoke.run(elf, 3, smoke.ms_to_cycles(BOOT_MS + 11 + 60), harness=harness)
    events = _events(run)
    assert events[0].type is MsgType.INFO
    samples = [e for e in events[1:] if e.type is MsgType.SAMPLE]
    assert len(samples) >= 40
    assert all(s["status"] & 0x91 == 0x01 for e in samples[1:] for s in e.fields["sensors"])
    assert run.stats["thold_violations"] == run.stats["recovery_violations"] == 0


def test_missing_sensor_does_not_hang_boot_and_is_flagged(elves, harness):
    run = smoke.run(elves[3], 3, smoke.ms_to_cycles(BOOT_MS + 60), missing=[1],
                    harness=harness)
    events = _events(run)
    info = events[0]
    assert info.type is MsgType.INFO
    assert [s["product_id1"] for s in info.fields["sensors"]] == [0x30, 0xFF, 0x30]  # S6.2, 1.3
    last = events[-1].fields["sensors"]
    assert [s["status"] & 0x11 for s in last] == [0x01, 0x10, 0x01]  # OK, FAULT, OK
    assert last[0]["x_counts"] > 0 and last[1]["x_counts"] == 0


def test_commands_are_answered_and_bad_input_is_nakked(elves, harness):
    at = smoke.ms_to_cycles(BOOT_MS + 20)
    send = [
        (at, _command(0x85, 7, (0xCAFEF00D).to_bytes(4, "little"))),  # PING
        (at + 20_000, b"\x03\x10\x85\x01\x02\x00"),  # garbage: NAK, stream goes on
        (at + 40_000, _command(0x82, 8, (250).to_bytes(2, "little"))),  # SET_FRAME_RATE 250
        (at + 60_000, _command(0x82, 9, (300).to_bytes(2, "little"))),  # not a divisor
        (at + 80_000, _command(0x86, 10)),  # GET_HEALTH
    ]
    run = smoke.run(elves[3], 3, at + smoke.ms_to_cycles(60), send=send, harness=harness)
    events = _events(run)
    assert all(e.status is Status.OK for e in events)
    answers = [(e.type, e.fields) for e in events if e.type in (MsgType.ACK, MsgType.NAK)]
    assert answers == [
        (MsgType.ACK, {"tag": 7, "cmd": 0x85, "value": 0xCAFEF00D}),
        (MsgType.NAK, {"tag": 0, "cmd": 0, "reason": 2}),
        (MsgType.ACK, {"tag": 8, "cmd": 0x82, "value": 250}),
        (MsgType.NAK, {"tag": 9, "cmd": 0x82, "reason": 7}),
        (MsgType.ACK, {"tag": 10, "cmd": 0x86, "value": 0}),
    ]
    at_health = next(i for i, e in enumerate(events) if e.type is MsgType.HEALTH)
    health = events[at_health].fields
    assert health["bad_commands"] == 2
    assert health["tick_overruns"] == 0 and health["frames_dropped"] == 0
    produced = max(e.fields["seq"] for e in events[:at_health] if e.type is MsgType.SAMPLE) + 1
    assert health["frames_sent"] + health["frames_dropped"] == produced  # S6.3.2
    # After SET_FRAME_RATE 250 the SAMPLEs come every 4 ms.
    samples = [e for e in events if e.type is MsgType.SAMPLE]
    t = [e.fields["t_us"] for e in samples[-5:]]
    assert {b - a for a, b in zip(t, t[1:])} == {4000}


@pytest.mark.parametrize("n", SENSOR_COUNTS)
def test_tick_budget_and_zero_skew(board, elves, harness, n):
    # Two steady states, from 20 ms into the stream on: the full 1 kHz SAMPLE stream (UART
    # interrupts nest into the tick and stretch it), and a quiet line (SET_FRAME_RATE 1) for
    # the cost of the tick alone.
    start = smoke.ms_to_cycles(BOOT_MS + 20)
    loaded = smoke.run(elves[n], n, start + smoke.ms_to_cycles(150), harness=harness,
                       measure_from=start)
    quiet = smoke.run(elves[n], n, start + smoke.ms_to_cycles(150), harness=harness,
                      send=[(start - smoke.ms_to_cycles(10), _command(0x82, 1, b"\x01\x00"))],
                      measure_from=start)
    for st in (loaded.stats, quiet.stats):
        assert st["ran_ok"] == 1 and st["ticks_measured"] >= 140
        assert st["edges_per_tick_min"] == st["edges_per_tick_max"] == 4 * 16 * 2  # flat
        # Every sensor latches MOTION_STATUS on the same SCLK edge (spec S7.3).
        assert st["latch_skew_ns_max"] == 0
        assert st["thold_violations"] == st["recovery_violations"] == st["contention"] == 0
        assert st["sclk_violations"] == 0  # SCLK halves >= 50 ns (10 MHz)
        assert st["tick_period_cycles_max"] - st["tick_period_cycles_min"] < 200  # never late
    # All sensors' motion registers read in <= 150 us (issue 3's goal).
    assert quiet.stats["motion_read_cycles_max"] <= 150 * 16
    assert loaded.stats["busy_cycles_max"] < TICK_CYCLES
    # the stack's deepest point with the stream running fits the RAM above the static data
    size = firmware_size(elves[n])
    assert size["ram"] + loaded.stats["stack_bytes"] < board.ram_bytes
    figures = BUILD_DIR / "firmware-figures.json"
    data = json.loads(figures.read_text()) if figures.exists() else {}
    pick = ("busy_cycles", "bus_cycles", "motion_read_cycles", "framing_cycles", "latch_skew_ns",
            "stack_bytes")
    data.setdefault(board.name, {})[str(n)] = {
        "loaded": {k: v for k, v in loaded.stats.items() if k.startswith(pick)},
        "quiet": {k: v for k, v in quiet.stats.items() if k.startswith(pick)},
        **size,
    }
    figures.write_text(json.dumps(data, indent=1, sort_keys=True))


FAST_SCLK = ["-DMP_SCLK_TIMING=1"]
BSS138_HALF_NS = 500  # a BSS138 shifter's 10 kOhm pull-up rises in about 0.5 us (README)


def test_default_sclk_timing_is_safe_behind_bss138_shifters_and_fast_is_not(board, elves,
                                                                           harness):
    # The emulated chips behind BSS138 modules: every SCLK half period must be >= 0.5 us.
    # The default (SLOW) timing keeps that; the FAST one (push-pull shifters or direct 3.3 V
    # wiring only) does not, and the rig says so.
    start = smoke.ms_to_cycles(BOOT_MS + 5)
    slow = smoke.run(elves[3], 3, start + smoke.ms_to_cycles(20), harness=harness,
                     measure_from=start, sclk_min_ns=BSS138_HALF_NS)
    assert slow.stats["sclk_violations"] == 0
    fast = smoke.run(_Elves(board, FAST_SCLK)[3], 3, start + smoke.ms_to_cycles(20),
                     harness=harness, measure_from=start, sclk_min_ns=BSS138_HALF_NS)
    assert fast.stats["sclk_violations"] > 1000


@pytest.mark.parametrize("n", [1, 3, 8])
def test_fast_sclk_timing_keeps_the_datasheet_limits_and_meets_the_cpu_budget(board, harness,
                                                                             n):
    # MP_SCLK_TIMING=1 (FAST): no delay beyond the port access, tHOLD 3.25 us. 2 s of the
    # default stream with HEALTH and commands: the chips see SCLK halves >= 50 ns, tHOLD and
    # write recovery kept; the burst flat and short, zero skew, the latch fixed within 1 us;
    # issue 10's budget: tick + framing <= 25 % of the tick. Counts: test_vrig_exact. The
    # 328P: its full port, N = 6.
    n = min(n, board.max_sensors)
    elf = _Elves(board, FAST_SCLK)[n]
    start = smoke.ms_to_cycles(BOOT_MS + 20)
    send = _commands_every(start, 1_556_789, 20)
    run = smoke.run(elf, n, start + smoke.ms_to_cycles(2_000), harness=harness,
                    measure_from=start, send=send)
    st = run.stats
    assert st["ran_ok"] == 1 and st["ticks_measured"] >= 1_990 and st["idle_ticks"] == 0
    assert st["edges_per_tick_min"] == st["edges_per_tick_max"] == 4 * 16 * 2
    assert st["latch_skew_ns_max"] == 0
    assert st["thold_violations"] == st["recovery_violations"] == st["contention"] == 0
    assert st["sclk_violations"] == 0
    # 44 us (SLOW: 133 us); a command's bytes nest their receive interrupts into some bursts
    assert st["bus_cycles_mean"] <= 50 * 16 and st["bus_cycles_max"] <= 140 * 16
    delays = [d for _, d, _ in run.ticks if d]
    assert max(delays) - min(delays) <= LATCH_SPREAD_NS and max(delays) < 100_000
    events = _events(run)
    _info_latch_window_holds(events, delays)
    assert sum(1 for e in events if e.type in (MsgType.ACK, MsgType.NAK)) == len(send)
    frames_per_tick = events[0].fields["frame_hz"] / 1000
    per_tick = st["busy_cycles_mean"] + st["framing_cycles_mean"] * frames_per_tick
    assert per_tick <= 0.25 * TICK_CYCLES
    figures = BUILD_DIR / "firmware-figures.json"
    data = json.loads(figures.read_text()) if figures.exists() else {}
    data.setdefault(board.name, {}).setdefault("fast_sclk", {})[str(n)] = {
        "busy_cycles_mean": st["busy_cycles_mean"], "bus_cycles_max": st["bus_cycles_max"],
        "framing_cycles_mean": st["framing_cycles_mean"], "per_tick_cycles": per_tick,
        "latch_delay_ns": min(delays), "latch_spread_ns": max(delays) - min(delays)}
    figures.write_text(json.dumps(data, indent=1, sort_keys=True))


def test_eight_sensors_at_a_2khz_tick_keep_time(board, harness):
    # Issue 3: the tick goes to >= 2 kHz with N = 8 (SAMPLEs at 500/s: the line carries that
    # next to HEALTH with margin, spec S9). In the steady stream no tick is late: each fits
    # its 8000 cycles, UART interrupts included. (A once-a-second HEALTH burst on top can make
    # one tick late; it is counted in tick_overruns: see firmware/README.md.) The 328P: its
    # full port, N = 6.
    n = board.max_sensors
    elf = _Elves(board, ["-DMP_TICK_HZ=2000u", "-DMP_FRAME_HZ=500u"])[n]
    run = smoke.run(elf, n, smoke.ms_to_cycles(BOOT_MS + 200), harness=harness,
                    measure_from=smoke.ms_to_cycles(BOOT_MS + 10))
    assert run.stats["busy_cycles_max"] < TICK_CYCLES // 2
    events = _events(run)
    assert events[0].type is MsgType.INFO and events[0].fields["tick_hz"] == 2000
    samples = events[1:]
    assert len(samples) >= 90 and all(e.type is MsgType.SAMPLE for e in samples)
    assert [e.fields["seq"] for e in samples] == list(range(len(samples)))
    t = [e.fields["t_us"] for e in samples]
    assert {b - a for a, b in zip(t, t[1:])} == {2000}  # a late tick would show as 2500
    assert all(s["status"] & 0x01 for s in samples[-1].fields["sensors"])


def _commands_every(start_cycle: int, period_cycles: int, count: int):
    """GET_INFO, GET_HEALTH and PING in turn, at phases that walk across the tick."""
    out = []
    for k in range(count):
        mtype, args = [(0x81, b""), (0x86, b""), (0x85, (k).to_bytes(4, "little"))][k % 3]
        out.append((start_cycle + k * period_cycles, _command(mtype, k & 0xFF, args)))
    return out


LATCH_SPREAD_NS = 1000  # issue 10: within 1 us on every tick


def _info_latch_window_holds(events, delays) -> None:
    """S6.2.3 (1.4): the BOOT INFO's latch window holds every latch the run measured."""
    info = events[0].fields
    assert events[0].type is MsgType.INFO and info["info_kind"] == 0
    lo, hi = info["latch_delay_ns"], info["latch_delay_ns"] + info["latch_jitter_ns"]
    assert lo <= min(delays) and max(delays) <= hi, (lo, hi, min(delays), max(delays))


@pytest.mark.parametrize("n", range(1, 9))
def test_latch_delay_is_constant_on_every_tick_with_health_and_commands(board, elves, harness,
                                                                       n):
    # 10 s of the stream at its defaults, HEALTH every second, a command every 97.3 ms at a
    # phase that walks across the tick. The MOTION_STATUS latch is aligned on the tick's
    # timer (MP_LATCH_ALIGN_CYCLES), entered with interrupts off, so its delay after the
    # compare is the same on every tick whatever the UART was doing (issue 10: within 1 us).
    start = smoke.ms_to_cycles(BOOT_MS + 20)
    send = _commands_every(start, 1_556_789, 100)
    elf = elves[n]
    run = smoke.run(elf, n, start + smoke.ms_to_cycles(10_000), harness=harness,
                    send=send, measure_from=start)
    delays = [d for _, d, _ in run.ticks if d]
    assert len(delays) >= 9_990
    base, spread = min(delays), max(delays) - min(delays)
    assert spread <= LATCH_SPREAD_NS, sorted(delays)[-5:]
    assert base < 100_000  # S6.1.2
    events = _events(run)
    _info_latch_window_holds(events, delays)
    assert sum(1 for e in events if e.type is MsgType.HEALTH) >= 9
    assert sum(1 for e in events if e.type in (MsgType.ACK, MsgType.NAK)) == len(send)
    assert firmware_size(elf)["ram"] + run.stats["stack_bytes"] < board.ram_bytes  # commands too
    figures = BUILD_DIR / "firmware-figures.json"
    data = json.loads(figures.read_text()) if figures.exists() else {}
    data.setdefault(board.name, {}).setdefault(str(n), {})["latch"] = {
        "delay_ns": base, "spread_ns": spread, "ticks": len(delays)}
    figures.write_text(json.dumps(data, indent=1, sort_keys=True))


LATCH_ALIGN_CYCLES = 360  # firmware/include/mousepose_config.h


@functools.lru_cache(maxsize=None)
def _tick_compare_phase(elf, n, harness) -> int:
    """Cycle of the tick timer's compares modulo the tick period (it depends on N: init)."""
    run = smoke.run(elf, n, smoke.ms_to_cycles(BOOT_MS + 5), harness=harness,
                    measure_from=smoke.ms_to_cycles(BOOT_MS))
    return run.ticks[0][0] % TICK_CYCLES


@pytest.mark.parametrize("n", [3, 8])
@pytest.mark.parametrize("case", ["in_step", "out_of_step", "never_present", "stuck_low"])
def test_faulted_sensor_costs_the_healthy_ones_nothing(elves, harness, n, case):
    # The last sensor is unplugged 100 ms into the stream and plugged back 200 ms later
    # (between bursts: the chip comes up in step; or inside the first transfer: out of step),
    # or is never there, or answers 0x00 (a line stuck low).
    # The healthy sensors' MOTION_STATUS latches, seen by the emulated chips, are never more
    # than 1.1 ms apart except around a resync, whose skipped tick every SAMPLE flags.
    ms = smoke.ms_to_cycles
    v = n - 1
    start = ms(335)  # the stream starts at ~327 ms; the boot's own resync is before 324 ms
    # Out of step: plugged 7 us into the tick's first transfer (it starts MP_LATCH_ALIGN_CYCLES
    # after a compare, whose phase a short run finds), where the model's chip then answers
    # garbage (a scan: 4..13 us in). Plugged 16..31 us in it comes up silent instead, and only
    # the 2 s fallback brings it back: see test_sampler.c.
    compare = _tick_compare_phase(elves[n], n, harness)
    tick0 = ms(BOOT_MS + 320) // TICK_CYCLES * TICK_CYCLES + compare
    # In step: half a tick after a compare, far from the burst (its first 160 us).
    plug_at = {"in_step": tick0 + ms(0.5),
               "out_of_step": tick0 + LATCH_ALIGN_CYCLES + 7 * 16}
    plug = [(tick0 - ms(200), v, False), (plug_at[case], v, True)] \
        if case in plug_at else []
    run = smoke.run(elves[n], n, ms(BOOT_MS + 700), harness=harness, measure_from=start,
                    plug=plug, missing=[v] if case == "never_present" else [],
                    pids={v: 0x00} if case == "stuck_low" else None)
    st = run.stats
    assert st["ran_ok"] == 1
    samples = [e for e in _events(run) if e.type is MsgType.SAMPLE]
    skipped = sum(1 for e in samples
                  if e.fields["sensors"][0]["status"] & 0x80 and e.fields["t_us"] > 336_000)
    assert skipped == st["idle_ticks"]  # every skipped tick is flagged (one per SAMPLE here)
    for e in samples:
        for s in e.fields["sensors"][:v]:
            assert s["status"] & 0x11 == 0x01
    if case == "in_step":
        assert st["idle_ticks"] == 0 and st["healthy_latch_gap_ns_max"] <= 1_100_000
    else:
        # one resync at most per real re-init; a stuck line backs off (once, then 16 ms
        # doubling: 5 in the 380 ms it is faulted here)
        assert st["idle_ticks"] <= (1 if case == "out_of_step" else 5 if case == "stuck_low" else 0)
        assert st["healthy_latch_gaps_over"] == st["idle_ticks"] * v  # per healthy sensor
        assert st["healthy_latch_gap_ns_max"] <= (2_100_000 if st["idle_ticks"] else 1_100_000)
    if case in plug_at:
        # back within 20 ms of the plug (it answers at once, in step or after its resync)
        ok_again = [e for e in samples if e.fields["sensors"][v]["status"] & 0x01
                    and e.fields["sensors"][v]["status"] & 0x20]
        assert len(ok_again) == 1
        faulted = [e for e in samples if e.fields["sensors"][v]["status"] & 0x10]
        assert faulted
        last_fault = max(e.fields["t_us"] for e in faulted)
        first_fault = min(e.fields["t_us"] for e in faulted)
        frame_us = 1_000_000 // _events(run)[0].fields["frame_hz"]
        assert ok_again[0].fields["t_us"] - last_fault == frame_us
        # FAULT lasted from the unplug to at most 20 ms after the plug
        assert last_fault - first_fault <= 200_000 + 20_000 + 3_000
        qualities = {e.fields["sensors"][v]["quality"] for e in faulted}
        assert qualities == {0x40}  # held at its last good value, not the floating 0xFF
    assert st["thold_violations"] == st["recovery_violations"] == 0


@pytest.mark.parametrize("n", [1, 8])
def test_one_sclk_per_sensor_keeps_the_burst_flat_the_skew_zero_and_the_latch_fixed(board, n):
    # One SCLK per sensor (MP_WIRING 2): every edge is one write of the SCLK port, so all
    # chips latch on the same edge (S7.3) at a fixed delay after the tick start (S6.1.2),
    # 2 s of the default stream with HEALTH. The 328P: its full port, N = 6.
    n = min(n, board.max_sensors)
    harness = smoke.build_harness(board.name, "per_sensor")
    elf = _Elves(board, ["-DMP_WIRING=2"])[n]
    start = smoke.ms_to_cycles(BOOT_MS + 20)
    run = smoke.run(elf, n, start + smoke.ms_to_cycles(2_000), harness=harness,
                    measure_from=start)
    st = run.stats
    assert st["ran_ok"] == 1 and st["ticks_measured"] >= 1_990
    assert st["edges_per_tick_min"] == st["edges_per_tick_max"] == 4 * 16 * 2
    assert st["latch_skew_ns_max"] == 0 and st["idle_ticks"] == 0
    delays = [d for _, d, _ in run.ticks if d]
    assert max(delays) - min(delays) <= LATCH_SPREAD_NS and max(delays) < 100_000
    assert st["busy_cycles_max"] < TICK_CYCLES
    assert st["thold_violations"] == st["recovery_violations"] == st["contention"] == 0
    events = _events(run)
    _info_latch_window_holds(events, delays)
    assert events[0].fields["wiring"] == 2
    assert sum(1 for e in events if e.type is MsgType.HEALTH) >= 2


def test_set_frame_rate_ack_follows_every_sample_of_the_old_rate(board, elves, harness):
    # Spec S8.4: every SAMPLE produced at the old rate goes out before the ACK, every one after
    # it is at the new rate. 40 SET_FRAME_RATE (500 and 1000 Hz in turn), 30 ms apart, each
    # ending (its delimiter) 100 cycles later in the tick than the one before: 0..3900 cycles
    # after the compare, across the whole tick interrupt, where a SAMPLE the tick produced while
    # the main loop was about to execute the command used to go out after its ACK.
    ms = smoke.ms_to_cycles
    n = 3
    compare = _tick_compare_phase(elves[n], n, harness)
    start = ms(BOOT_MS + 20) // TICK_CYCLES * TICK_CYCLES + compare
    send = []
    for k in range(40):
        cmd = _command(0x82, k + 1, (500 if k % 2 == 0 else 1000).to_bytes(2, "little"))
        delimiter_at = start + k * ms(30) + 100 * k
        send.append((delimiter_at - (len(cmd) - 1) * 160, cmd))  # one byte per 10 bit times
    run = smoke.run(elves[n], n, start + ms(40 * 30 + 10), harness=harness, send=send)
    events = _events(run)
    assert events[0].type is MsgType.INFO and events[0].fields["frame_hz"] == 1000
    period, acks, prev_t, first_after = 1000, 0, None, False
    for e in events[1:]:
        if e.type is MsgType.ACK:
            assert e.fields["cmd"] == 0x82
            old, period, first_after = period, 1_000_000 // e.fields["value"], True
            acks += 1
        elif e.type is MsgType.SAMPLE:
            t = e.fields["t_us"]
            if prev_t is not None:
                gap = t - prev_t
                if first_after:  # the new phase starts at the tick after the command
                    assert period <= gap <= period + old - 1000, (acks, prev_t, t)
                else:
                    assert gap == period, (acks, prev_t, t)
            prev_t, first_after = t, False
    assert acks == 40


@pytest.mark.parametrize("timing", [0, 1])  # MP_RESYNC_TIMING: short, the vendor's 10 + 40 ms
@pytest.mark.parametrize("case", ["out_of_step", "stuck_low"])
def test_one_sclk_per_sensor_resyncs_a_sensor_and_skips_no_tick_of_the_others(board, case,
                                                                             timing):
    # One SCLK per sensor (MP_WIRING 2, spec 1.3 S6.1.8): the last sensor is plugged back 7 us
    # into a tick's first transfer (it comes up out of step and answers garbage) or answers
    # 0x00 all along (stuck low, resynced at its backoff). Each resync holds its clock alone:
    # the healthy sensors' latches, seen by their emulated chips on their own SCLK pins, stay
    # one tick apart, and no tick is skipped or flagged SKIPPED.
    ms = smoke.ms_to_cycles
    n, v = 3, 2
    harness = smoke.build_harness(board.name, "per_sensor")
    elf = _Elves(board, ["-DMP_WIRING=2", f"-DMP_RESYNC_TIMING={timing}"])[n]
    compare = _tick_compare_phase(elf, n, harness)
    tick0 = ms(BOOT_MS + 320) // TICK_CYCLES * TICK_CYCLES + compare
    plug_at = tick0 + LATCH_ALIGN_CYCLES + 7 * 16
    plug = [(tick0 - ms(200), v, False), (plug_at, v, True)] if case == "out_of_step" else []
    run = smoke.run(elf, n, ms(BOOT_MS + 700), harness=harness, measure_from=ms(335),
                    plug=plug, pids={v: 0x00} if case == "stuck_low" else None)
    st = run.stats
    assert st["ran_ok"] == 1
    events = _events(run)
    assert events[0].type is MsgType.INFO and events[0].fields["wiring"] == 2
    samples = [e for e in events if e.type is MsgType.SAMPLE]
    assert not [e.fields["seq"] for e in samples if any(s["status"] & 0x80
                                                        for s in e.fields["sensors"])]
    for e in samples:
        assert all(s["status"] & 0x11 == 0x01 for s in e.fields["sensors"][:v])
    assert st["idle_ticks"] == 0 and st["healthy_latch_gaps_over"] == 0
    assert st["healthy_latch_gap_ns_max"] <= 1_100_000
    assert st["latch_skew_ns_max"] == 0
    if case == "out_of_step":
        ok_again = [e for e in samples if e.fields["sensors"][v]["status"] & 0x21 == 0x21]
        assert len(ok_again) == 1
        back_us = ok_again[0].fields["t_us"] - plug_at * 1_000_000 // 16_000_000
        # it answered garbage, was resynced (the long resync: 50 ms of its own clock), then OK
        # within 20 ms of answering its ID
        assert (50_000 if timing else 0) <= back_us <= (50_000 if timing else 0) + 20_000
    else:
        assert all(e.fields["sensors"][v]["status"] & 0x11 == 0x10 for e in samples)
    assert st["thold_violations"] == st["recovery_violations"] == 0


@pytest.mark.parametrize("n", [3, 8])
def test_oversize_command_at_line_rate_costs_no_sample(elves, harness, n):
    # 300 non-zero bytes and a delimiter at 51 bytes/ms (the rate that used to cost 6 SAMPLEs
    # and the NAK), then a PING and a GET_HEALTH: one NAK OVERSIZE, both answered, no SAMPLE
    # lost (spec S2.5, S8.2, S8.3). At the full 100 bytes/ms for 3 ms the main loop does not
    # keep up with N = 3 and a later command can be lost in the 64-byte RX ring
    # (firmware/README.md).
    at = smoke.ms_to_cycles(BOOT_MS + 20)
    data = b"\x55" * 300 + b"\x00" + _command(0x85, 9, (77).to_bytes(4, "little")) \
        + _command(0x86, 10)
    send = [(at, data[i:i + 200]) for i in range(0, len(data), 200)]  # queued back to back
    run = smoke.run(elves[n], n, at + smoke.ms_to_cycles(30), harness=harness, send=send,
                    rx_bytes_per_ms=51)
    events = _events(run)
    assert all(e.status is Status.OK for e in events)
    answers = [(e.type, e.fields) for e in events if e.type in (MsgType.ACK, MsgType.NAK)]
    assert answers == [
        (MsgType.NAK, {"tag": 0, "cmd": 0, "reason": 3}),
        (MsgType.ACK, {"tag": 9, "cmd": 0x85, "value": 77}),
        (MsgType.ACK, {"tag": 10, "cmd": 0x86, "value": 0}),
    ]
    samples = [e for e in events if e.type is MsgType.SAMPLE]
    assert [e.fields["seq"] for e in samples] == list(range(len(samples)))
    health = next(e.fields for e in events if e.type is MsgType.HEALTH)
    assert health["frames_dropped"] == 0 and health["tick_overruns"] == 0


@pytest.mark.parametrize("n", range(1, 9))
def test_default_settings_lose_no_sample_with_health_and_commands(board, harness, n):
    # Issue 10's line budget at the default frame_hz for N (S9): 2 s here, 60 s per N in
    # tools/soak_line (too slow for the suite: 1.5-5 min of simavr per N on this machine).
    if n > board.max_sensors:
        pytest.skip(f"the {board.title} reads at most {board.max_sensors} sensors")
    r = soak.soak(n, 2.0, harness, board.name)
    assert r["frame_hz"] == (1000 if n <= 5 else 500)
    assert r["samples"] >= 2 * r["frame_hz"]
    assert r["lost"] == r["frames_dropped"] == r["bad_frames"] == r["tick_overruns"] == 0
    assert r["answers"] == r["commands"]
