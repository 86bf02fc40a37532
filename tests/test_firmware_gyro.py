"""A gyro build of the real firmware (MP_GYRO=1) in simavr with the emulated MPU-6050 on its
TWI (smoke harness --imu: 10 dps about z plus a small deterministic noise): the gyro is read on
every tick while the mice's MOTION_STATUS latch stays where it was (spread <= 1 us, measured
in exact cycles with HEALTH and commands on the line), no tick is SKIPPED, and the SAMPLEs'
gyro sums are what the chip put out. MEGA N = 1..8; the 328P N = 1..4 (its TWI pins are the
SDIO port's PC4/PC5)."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from mousepose.firmware.boards import get_board
from mousepose.firmware.build import BUILD_DIR, build_firmware
from mousepose.protocol import MsgType, Status, decode_bytes
from mousepose.protocol.messages import GST_FAULT, GST_OK, GST_REINIT
from mousepose.vrig import smoke

BOOT_MS = 330
LATCH_SPREAD_NS = 1000
MAX_WITH_GYRO = {"mega": 8, "nano": 4}  # MP_BOARD_MAX_SENSORS_WITH_GYRO


def _cases():
    return [(b, n) for b in ("mega", "nano") for n in range(1, MAX_WITH_GYRO[b] + 1)]




def _command(mtype: int, tag: int, args: bytes = b"") -> bytes:
    import binascii
    from cobs import cobs
    body = bytes([0x14, mtype, tag]) + args
    body += binascii.crc_hqx(body, 0xFFFF).to_bytes(2, "little")
    return cobs.encode(body) + b"\x00"


@pytest.mark.parametrize("board_name, n", _cases(), ids=lambda v: str(v))
def test_gyro_read_every_tick_leaves_the_latch_and_the_ticks_alone(board_name, n):
    board = get_board(board_name)
    elf = build_firmware(env=board.env, build_flags=[f"-DMP_N_SENSORS={n}", "-DMP_GYRO=1"])
    start = smoke.ms_to_cycles(BOOT_MS + 60)   # the gyro's probe, init and start-up are over
    span_ms = 2000
    send = [(start + k * 1_556_789, _command([0x81, 0x86, 0x85][k % 3], k & 0xFF,
                                             b"" if k % 3 < 2 else k.to_bytes(4, "little")))
            for k in range(20)]
    run = smoke.run(elf, n, start + smoke.ms_to_cycles(span_ms), harness=smoke.build_harness(
        board_name), send=send, measure_from=start, imu=True)
    st = run.stats
    delays = [d for _, d, _ in run.ticks if d]
    assert len(delays) >= span_ms - 2
    spread = max(delays) - min(delays)
    assert spread <= LATCH_SPREAD_NS, sorted(delays)[-5:]
    assert st["idle_ticks"] == 0 and st["healthy_latch_gaps_over"] == 0
    assert st["thold_violations"] == st["recovery_violations"] == st["sclk_violations"] == 0
    # one transaction per tick (probe, 4 init writes, then a rate read each tick)
    assert st["imu_transactions"] >= st["ticks_total"] - 2
    events, _ = decode_bytes(run.uart)
    events = [e for e in events if e.status is not Status.INCOMPLETE]
    assert all(e.ok for e in events)
    samples = [e for e in events if e.type is MsgType.SAMPLE]
    late = [s for s in samples if s.fields["t_us"] > (BOOT_MS + 80) * 1000]
    assert late and all(s.fields["gyro"]["status"] & GST_OK
                        and not s.fields["gyro"]["status"] & GST_FAULT for s in late)
    assert all(not b["status"] & 0x80 for s in samples for b in s.fields["sensors"])
    # z: 1310 LSB a reading (+-15 of noise), one reading per tick
    a, b = late[0].fields, late[-1].fields
    ticks = (b["t_us"] - a["t_us"]) // 1000
    per_tick = (b["gyro"]["z_sum"] - a["gyro"]["z_sum"]) / ticks
    assert abs(per_tick - 1310) < 3, per_tick
    figures = BUILD_DIR / "firmware-figures.json"
    data = json.loads(figures.read_text()) if figures.exists() else {}
    data.setdefault(board_name, {}).setdefault("gyro", {})[str(n)] = {
        "latch_delay_ns": min(delays), "latch_spread_ns": spread,
        "busy_cycles_mean": st["busy_cycles_mean"], "busy_cycles_max": st["busy_cycles_max"],
        "frame_hz": events[0].fields["frame_hz"] if events[0].type is MsgType.INFO else None}
    figures.write_text(json.dumps(data, indent=1, sort_keys=True))


TICK_CYCLES = smoke.F_CPU_HZ // 1000


@pytest.fixture(scope="module")
def unplug_runs():
    """Per board, N = 3: a clean run and the same run with the gyro unplugged and replugged
    (at three phases of a tick), in exact cycles."""
    cache = {}

    def get(board_name, phase):
        if board_name not in cache:
            elf = build_firmware(env=get_board(board_name).env,
                                 build_flags=["-DMP_N_SENSORS=3", "-DMP_GYRO=1"])
            cache[board_name] = (elf, smoke.build_harness(board_name), {})
        elf, harness, runs = cache[board_name]
        if phase not in runs:
            start = smoke.ms_to_cycles(BOOT_MS + 60)
            plug = () if phase is None else (
                (start + smoke.ms_to_cycles(300) + phase, False),
                (start + smoke.ms_to_cycles(700) + phase, True))
            runs[phase] = (plug, smoke.run(elf, 3, start + smoke.ms_to_cycles(1000),
                                           harness=harness, measure_from=start, imu=True,
                                           imu_plug=plug))
        return runs[phase]
    return get


@pytest.mark.parametrize("board_name", ["mega", "nano"])
@pytest.mark.parametrize("phase", [0, 5_000, 12_000])
def test_unplug_and_replug_are_seen_within_a_frame_and_leave_the_mice_alone(
        unplug_runs, board_name, phase):
    """Issue 25's acceptance in simavr cycles: the gyro unplugged at a cycle (three phases of
    the 16,000-cycle tick) is FAULT in every SAMPLE from the second tick after it (a
    transaction started before the unplug may still land in the next), the sums hold; after
    the replug OK again within 100 ms (REINIT on the way); the mice's latch stays within its
    1 us spread through it all, no tick is SKIPPED, and every sensor block of every SAMPLE
    is the clean run's, field for field."""
    (unplug_at, _), (replug_at, _) = unplug_runs(board_name, phase)[0]
    run = unplug_runs(board_name, phase)[1]
    clean = unplug_runs(board_name, None)[1]
    # device time of a cycle: tick k's compare is at c0 + k * TICK_CYCLES, its t_us k * 1000
    c0 = run.ticks[0][0] % TICK_CYCLES

    def dev_us(cycle):
        return (cycle - c0) * 1000 / TICK_CYCLES

    def samples(r):
        return [e.fields for e in decode_bytes(r.uart)[0] if e.ok and e.type is MsgType.SAMPLE]

    got, ref = samples(run), samples(clean)
    assert [s["t_us"] for s in got] == [s["t_us"] for s in ref]
    assert [s["sensors"] for s in got] == [s["sensors"] for s in ref]
    t_u, t_r = dev_us(unplug_at), dev_us(replug_at)
    st = {s["t_us"]: s["gyro"]["status"] for s in got}
    z = {s["t_us"]: s["gyro"]["z_sum"] for s in got}
    ok = {t: v & GST_OK and not v & GST_FAULT for t, v in st.items()}
    assert all(ok[t] for t in st if t_u - 100_000 < t < t_u)
    down = [t for t in st if t_u + 1000 < t < t_r]
    assert down and not any(ok[t] for t in down)
    assert len({z[t] for t in down}) == 1                      # the sums hold
    back = min(t for t in st if t > t_r and ok[t])
    assert back - t_r <= 100_000, back - t_r
    assert all(ok[t] for t in st if t >= back)
    assert any(st[t] & GST_REINIT for t in st if t_r < t <= back)
    delays = [d for _, d, _ in run.ticks if d]
    assert len(delays) >= 998 and max(delays) - min(delays) <= LATCH_SPREAD_NS
    assert run.stats["idle_ticks"] == 0 and run.stats["imu_nacked"] > 0
    assert all(not b["status"] & 0x80 for s in got for b in s["sensors"])


TWI_VECTOR = {"mega": "__vector_39", "nano": "__vector_24"}  # TWI_vect_num: ATmega2560, 328P


@pytest.mark.skipif(shutil.which("avr-nm") is None, reason="avr-nm (binutils-avr) not installed")
@pytest.mark.parametrize("board_name", ["mega", "nano"])
def test_a_build_without_a_gyro_links_none_of_its_code(board_name):
    """Issue 25's "without a gyro everything as today": the image built without MP_GYRO holds
    no TWI interrupt (its vector stays the default handler's weak alias) and none of the
    gyro layer (the chip tables), so its tick is the one the latch figures were measured on;
    the gyro build has both."""
    env = get_board(board_name).env
    syms = {}
    for gyro in (False, True):
        elf = build_firmware(env=env, build_flags=["-DMP_N_SENSORS=3"] + (["-DMP_GYRO=1"] if gyro else []))
        out = subprocess.run(["avr-nm", str(elf)], capture_output=True, text=True, check=True).stdout
        syms[gyro] = {ln.split()[-1]: ln.split()[-2] for ln in out.splitlines() if len(ln.split()) >= 2}
    vec = TWI_VECTOR[board_name]
    assert syms[False].get(vec) == "W" and syms[True].get(vec) == "T"
    assert not [s for s in syms[False] if "gyro" in s.lower() or "mpu6050" in s.lower()]
    assert {"gyro_chip_mpu6050", "gyro_chip_lsm6dso", "gyro_chip_lsm6ds3"} <= set(syms[True])
