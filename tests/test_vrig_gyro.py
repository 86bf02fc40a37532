"""The gyro end to end: the real firmware ELF of a gyro build (MP_GYRO=1) in simavr reads an
MPU-6050 emulated at register level on the TWI (vrig/harness/mpu6050_model.c), which measures
the trajectory's yaw rate through kinesim.gyro.GyroModel; the host decoder turns its SAMPLEs'
gyro blocks (spec S6.1.9) into Reads.gz_raw / gyro_ok. Faults: no chip, a chip whose outputs
freeze, a board unplugged mid-run and plugged back."""

from __future__ import annotations

import math

import numpy as np
import pytest
import serial
from cobs import cobs

import mousepose.device.link  # noqa: F401  (registers sim:// with pySerial)

from mousepose.kinesim.gyro import GyroModel
from mousepose.protocol import MsgType, decode_bytes, decode_samples, reads_from_batch
from mousepose.protocol.messages import (GST_FAULT, GST_MISSING, GST_OK, GST_REINIT,
                                         GST_STUCK)
from mousepose.vrig.protocol_sim import VRIG_GYRO_BANDWIDTH_HZ, parse_url

LEAD_S = 0.4


def _run(url: str):
    port = serial.serial_for_url(url)
    data = bytearray()
    while True:
        try:
            data += port.read(4096)
        except serial.SerialException:
            break
    session = port.session
    port.close()
    return bytes(data), session


def _samples(data):
    events, _ = decode_bytes(data)
    return [e for e in events if e.ok and e.type is MsgType.SAMPLE]


def _timeline(data):
    """The SAMPLEs, their trajectory time (s), gyro status and whether it is OK (S6.1.9)."""
    samples = _samples(data)
    t = np.array([s.fields["t_us"] for s in samples]) / 1e6 - LEAD_S
    st = np.array([s.fields["gyro"]["status"] for s in samples])
    return samples, t, st, ((st & GST_OK) != 0) & ((st & GST_FAULT) == 0)


# imu= -> INFO's (gyro_chip, gyro_addr, gyro_who_am_i, gyro_lsb_per_dps_x1000, odr, low-pass)
CHIPS = {"mpu6050": (1, 0x68, 0x68, 131000, 1000, 98),
         "lsm6dso": (2, 0x6B, 0x6C, 114286, 1666, 400),
         "lsm6ds3": (3, 0x6B, 0x69, 114286, 1666, 400)}


@pytest.mark.parametrize("chip", list(CHIPS))
def test_gyro_sum_of_the_real_firmware_matches_the_turned_angle(chip):
    # A 360 degree spin read by the firmware over the emulated TWI, one reading per tick: the
    # sum of Reads.gz_raw over the run is the turned angle plus what the model adds (its bias
    # over the read time, its noise), within 4 sd of that. The chip layer: the same firmware
    # finds and reads an MPU-6050, an LSM6DSO or an LSM6DS3, each at its own registers.
    bias_dps = 0.6
    url = (f"sim://spin?speed=fast&lead={LEAD_S}&end=close&noise=off&imu={chip}"
           f"&gyro_bias_dps={bias_dps}&gyro_drift_dps_per_sqrt_s=0")
    data, session = _run(url)
    events, _ = decode_bytes(data)
    info = next(e for e in events if e.ok and e.type is MsgType.INFO).fields
    kind, addr, who, lsb_x1000, odr, lpf = CHIPS[chip]
    assert (info["gyro"], info["gyro_chip"], info["gyro_addr"], info["gyro_who_am_i"]) == (
        1, kind, addr, who)
    assert (info["gyro_range_dps"], info["gyro_lsb_per_dps_x1000"], info["gyro_read_hz"],
            info["gyro_odr_hz"], info["gyro_lpf_hz"]) == (250, lsb_x1000, 1000, odr, lpf)
    reads = reads_from_batch(decode_samples(data))
    assert reads.gz_raw is not None and reads.gz_raw[0] == 0
    # from the first frame whose interval is all valid readings to the end
    first = int(np.argmax(reads.gyro_ok))
    assert reads.gyro_ok[first:].all()
    gz = reads.gz_raw[first + 1:]
    seconds = (reads.t_us[-1] - reads.t_us[first]) / 1e6
    turned_deg = math.degrees(session.plan.trajectory.ground_truth()[1][-1])
    assert abs(turned_deg) > 300
    lsb_per_dps = 131.0 if chip == "mpu6050" else 1000 / 8.75
    model = GyroModel(bandwidth_hz=VRIG_GYRO_BANDWIDTH_HZ if chip == "mpu6050" else 400.0,
                      bias_dps=bias_dps)
    got_deg = gz.sum() / lsb_per_dps / 1000.0 - bias_dps * seconds   # one reading per ms
    noise_sd_deg = model.angle_random_walk_dps_per_sqrt_s(1e-3) * math.sqrt(seconds)
    # plus the readings' 0.5 LSB rounding and the one-tick lag (S6.1.9.2) at the ends, where
    # the spin starts and stops: 0.05 deg
    assert abs(got_deg - turned_deg) <= 4 * noise_sd_deg + 0.05, (got_deg, turned_deg)


def test_no_chip_is_missing_and_the_mice_are_untouched():
    data, session = _run(f"sim://spin?speed=fast&lead={LEAD_S}&end=close&noise=off"
                         f"&imu=mpu6050&imu_fault=missing")
    events, _ = decode_bytes(data)
    info = next(e for e in events if e.ok and e.type is MsgType.INFO).fields
    assert info["gyro"] == 1 and info["gyro_chip"] == 0
    samples = _samples(data)
    assert all(s.fields["gyro"]["status"] & GST_FAULT and not s.fields["gyro"]["status"] & GST_OK
               for s in samples)
    assert all(s.fields["gyro"]["status"] & GST_MISSING for s in samples[5:])
    assert all(b["status"] & 0x01 for s in samples for b in s.fields["sensors"])


@pytest.mark.parametrize("board", ["mega", "nano"])
def test_unplugged_then_replugged_is_flagged_within_a_frame_and_back_within_100_ms(board):
    t0, t1 = 1.0, 1.5
    data, session = _run(f"sim://spin?speed=fast&lead={LEAD_S}&end=close&noise=off"
                         f"&imu=mpu6050&imu_fault=unplugged:{t0}-{t1}&board={board}")
    samples, t, st, ok = _timeline(data)
    # before: OK; the first frame that ends more than one tick after the unplug is FAULT
    assert ok[(t > 0.2) & (t < t0)].all()
    assert not ok[np.argmax(t >= t0 + 0.002)]
    assert not ok[(t >= t0 + 0.002) & (t < t1)].any()
    back = t[(t > t1) & ok][0]
    assert back - t1 <= 0.100, back - t1
    assert ok[t >= back].all() and (st[(t > t1) & (t <= back)] & GST_REINIT).any()
    # the mice never noticed: every sensor OK and not SKIPPED in every frame
    assert all(b["status"] & 0x01 and not b["status"] & 0x80
               for s in samples for b in s.fields["sensors"])


def test_stuck_outputs_are_flagged_and_recover():
    t0, t1 = 1.0, 1.4
    data, _ = _run(f"sim://spin?speed=fast&lead={LEAD_S}&end=close&noise=off"
                   f"&imu=mpu6050&imu_fault=stuck:{t0}-{t1}")
    samples, t, st, ok = _timeline(data)
    stuck = t[(st & GST_STUCK) != 0]
    assert stuck.size and t0 < stuck[0] <= t0 + 0.12     # 100 ms without a change
    assert ok[t > t1 + 0.1].all()


def test_imu_parameters_are_checked():
    o = parse_url("sim://spin?imu=mpu6050&imu_fault=unplugged:1-2&imu_fault=stuck:3-4"
                  "&gyro_bias_dps=1.5")
    assert o.imu == "mpu6050" and o.imu_faults == [("unplugged", 1.0, 2.0), ("stuck", 3.0, 4.0)]
    assert o.gyro == {"bias_dps": 1.5}
    with pytest.raises(ValueError, match="mpu6050"):
        parse_url("sim://spin?imu=bmi088")
    with pytest.raises(ValueError, match="need imu"):
        parse_url("sim://spin?imu_fault=missing")
    with pytest.raises(ValueError, match="imu_fault"):
        parse_url("sim://spin?imu=mpu6050&imu_fault=melted:1-2")


def test_without_a_gyro_the_samples_have_no_gyro_block():
    data, _ = _run(f"sim://spin?speed=fast&lead={LEAD_S}&duration=0.6&noise=off")
    samples = _samples(data)
    assert samples and all("gyro" not in s.fields for s in samples)
    # byte for byte 1.3's SAMPLE payload (7 + 10 n) under the 1.4 version byte
    bodies = [cobs.decode(s.raw) for s in samples]
    assert {len(b) - 4 for b in bodies} == {7 + 10 * 3} and {b[0] for b in bodies} == {0x14}
    assert reads_from_batch(decode_samples(data)).gz_raw is None
    info = next(e for e in decode_bytes(data)[0] if e.ok and e.type is MsgType.INFO).fields
    assert all(info[k] == 0 for k in ("gyro", "gyro_chip", "gyro_addr", "gyro_who_am_i",
                                      "gyro_range_dps", "gyro_lsb_per_dps_x1000",
                                      "gyro_read_hz", "gyro_odr_hz", "gyro_lpf_hz"))


def test_a_missing_sensors_resyncs_cost_the_gyro_no_reading():
    # sensor 2 unplugged from power-up: the shared clock's fallback resyncs SKIP ticks of the
    # mice (S6.1.8), the TWI is unmasked at the end of every tick all the same
    data, _ = _run(f"sim://spin?speed=fast&lead={LEAD_S}&end=close&noise=off&imu=mpu6050"
                   f"&missing=2")
    samples, t, st, ok = _timeline(data)
    skipped = [s for s in samples if any(b["status"] & 0x80 for b in s.fields["sensors"])]
    assert skipped                      # the resyncs happened
    assert ok[t > 0.1].all() and set(st[t > 0.1].tolist()) == {GST_OK}
