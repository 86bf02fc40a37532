"""A gyro build of the real firmware (MP_GYRO=1) in simavr with the emulated MPU-6050 on its
TWI (smoke harness --imu: 10 dps about z plus a small deterministic noise): the gyro is read on
every tick while the mice's MOTION_STATUS latch stays where it was (spread <= 1 us, measured
in exact cycles with HEALTH and commands on the line), no tick is SKIPPED, and the SAMPLEs'
gyro sums are what the chip put out. MEGA N = 1..8; the 328P N = 1..4 (its TWI pins are the
SDIO port's PC4/PC5)."""

from __future__ import annotations

import json

import pytest

from mousepose.firmware.boards import get_board
from mousepose.firmware.build import BUILD_DIR, build_firmware
from mousepose.protocol import MsgType, Status, decode_bytes
from mousepose.protocol.messages import GST_FAULT, GST_OK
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
