"""``doctor``'s gyro checks (issue 25): the chip (INFO's WHO_AM_I, range, read rate against the
rig file's [imu]), its zero-rate offset and noise while the robot stands, and the sign of its
rotation during a turn the user makes (against the mice's turn, by the rig file)."""

from __future__ import annotations

import math
import numpy as np

from ..pose import EstimatorOptions, Reads, Rig, estimate
from ..pose.rig import Imu
from ..protocol.messages import GyroChip
from .findings import Finding

# WHO_AM_I each chip answers (datasheets: MPU-6050 register 0x75 = 0x68 whatever AD0 says;
# LSM6DSO 0x0F = 0x6C; LSM6DS3 0x0F = 0x69)
WHO_AM_I = {GyroChip.MPU6050: 0x68, GyroChip.LSM6DSO: 0x6C, GyroChip.LSM6DS3: 0x69}
BIAS_WARN_DPS = 5.0  # a zero-rate offset above this: the fusion learns it, but say so
NOISE_FAIL_FACTOR = 5.0  # rate noise this many times the datasheet's: vibration, a loose board
TURN_MIN_DEG = 20.0  # a turn smaller than this says nothing about the sign
SCALE_TOL = 0.15  # the gyro's turn within this of the mice's: its range / LSB per dps agree


def has_gyro(info: dict) -> bool:
    return bool(info.get("gyro"))


def device_findings(info: dict, imu: Imu | None) -> list[Finding]:
    """The chip from INFO: present, WHO_AM_I as its datasheet says, its LSB per dps against
    the rig file's [imu]. Nothing for a device without a gyro."""
    if not has_gyro(info):
        return []
    try:
        chip = GyroChip(info.get("gyro_chip", 0))
    except ValueError:
        chip = None
    who = info.get("gyro_who_am_i", 0)
    lsb = info.get("gyro_lsb_per_dps_x1000", 0) / 1000.0   # S6.2 (1.4)
    name = chip.name if chip is not None else f"chip {info.get('gyro_chip')}"
    text = (f"gyro: {name} at I2C 0x{info.get('gyro_addr', 0):02x}, WHO_AM_I 0x{who:02x}, "
            f"+-{info.get('gyro_range_dps', 0)} dps ({lsb:g} LSB/dps), read at "
            f"{info.get('gyro_read_hz', 0)} Hz")
    want = WHO_AM_I.get(chip)
    if chip is GyroChip.OTHER:   # S6.1.9.8 (1.4): a chip of the device's own list, not one of ours
        want = who
    if want is None or who != want:
        return [Finding("FAIL", text + (f": WHO_AM_I should be 0x{want:02x} (a clone or another "
                                        "chip: check the module)" if want else ": unknown chip"))]
    out = [Finding("ok", text)]
    if imu is not None and lsb and abs(imu.lsb_per_dps - lsb) > 1e-6 * lsb:
        out.append(Finding("FAIL", f"gyro: the rig file's [imu] lsb_per_dps {imu.lsb_per_dps:g} is "
                                   f"not the device's {lsb:g}: set lsb_per_dps = {lsb:g}"))
    return out


def _rate_dps(reads: Reads, imu: Imu) -> tuple[np.ndarray, np.ndarray]:
    """Per read (valid readings only): the gyro's mean rate, dps, and the read's interval, s."""
    t = np.asarray(reads.t_us, np.int64)
    dt = np.diff(t) * 1e-6
    ok = np.asarray(reads.gyro_ok, bool)[1:] & (dt > 0)
    deg = imu.sign * np.asarray(reads.gz_raw, float)[1:] / (imu.tick_hz * imu.lsb_per_dps * imu.scale)
    return deg[ok] / dt[ok], dt[ok]


def standing_bias_dps(reads: Reads | None, imu: Imu) -> float | None:
    """The gyro's mean rate while the robot stood (None: fewer than 10 valid readings)."""
    if reads is None or reads.gz_raw is None:
        return None
    rate, dt = _rate_dps(reads, imu)
    return float(np.sum(rate * dt) / np.sum(dt)) if rate.size >= 10 else None


def standing_findings(reads: Reads | None, imu: Imu) -> list[Finding]:
    """While the robot stands: the zero-rate offset (the fusion measures it at every stop;
    doctor says how big) and the noise against the datasheet's density."""
    if reads is None or reads.gz_raw is None:
        return [Finding("FAIL", "gyro: INFO says there is one, but no SAMPLE carried its readings")]
    rate, dt = _rate_dps(reads, imu)
    bias = standing_bias_dps(reads, imu)
    if bias is None:
        return [Finding("FAIL", "gyro: no valid reading while the robot stood (unplugged? "
                                "SDA/SCL, pull-ups, 3.3 V: docs/hardware.md)")]
    sd = float(np.std(rate))
    nd = EstimatorOptions().gyro_options.noise_density_dps_per_sqrt_hz
    expect = nd / math.sqrt(float(np.median(dt)))     # per read: density / sqrt(interval)
    text = f"gyro: standing, zero-rate offset {bias:+.3f} dps, noise {sd:.4f} dps per read"
    if sd > NOISE_FAIL_FACTOR * expect + 1.0 / imu.lsb_per_dps:
        return [Finding("FAIL", text + f" ({sd / expect:.0f}x the datasheet's: the robot moving, "
                                       "motors running, or the module loose: mount it firmly)")]
    if abs(bias) > BIAS_WARN_DPS:
        return [Finding("warn", text + f" (above {BIAS_WARN_DPS:g} dps: the fusion learns it at the "
                                       "first stop, but a chip this far off may be damaged)")]
    return [Finding("ok", text + " (the fusion measures it at every stop)")]


def turn_findings(reads: Reads | None, imu: Imu, rig: Rig | None,
                  bias_dps: float | None = None) -> list[Finding]:
    """During the turn: the gyro's angle against the mice's (by the rig file): the sign (a
    chip mounted upside down reads clockwise as counter-clockwise: [imu] sign = -1) and, with
    both, the scale (range or LSB per dps wrong); ``bias_dps`` (the standing offset) is
    taken out."""
    if reads is None or reads.gz_raw is None:
        return [Finding("FAIL", "gyro: no readings during the turn")]
    rate, dt = _rate_dps(reads, imu)
    gyro_deg = float(np.sum((rate - (bias_dps or 0.0)) * dt))
    if rig is None:
        if abs(gyro_deg) < TURN_MIN_DEG:
            return [Finding("FAIL", f"gyro: turned only {gyro_deg:+.0f} deg: turn the robot about "
                                    "90 deg to the left (counter-clockwise seen from above)")]
        if gyro_deg < 0:
            return [Finding("FAIL", f"gyro: a left turn read {gyro_deg:+.0f} deg (clockwise): the chip "
                                    "is upside down: set [imu] sign = -1 in the rig file")]
        return [Finding("ok", f"gyro: the left turn read {gyro_deg:+.0f} deg (counter-clockwise positive)")]
    mice_deg = math.degrees(float(estimate(rig, Reads(
        t_us=reads.t_us, dx_counts=reads.dx_counts, dy_counts=reads.dy_counts, ok=reads.ok,
        overflow=reads.overflow, quality=reads.quality)).yaw_rad[-1]))
    if abs(mice_deg) < TURN_MIN_DEG:
        return [Finding("FAIL", f"gyro: the mice saw a turn of only {mice_deg:+.0f} deg: turn the "
                                "robot about 90 deg to the left (counter-clockwise seen from above)")]
    text = f"gyro: turned {gyro_deg:+.1f} deg, the mice {mice_deg:+.1f} deg"
    if gyro_deg * mice_deg < 0:
        return [Finding("FAIL", text + ": opposite signs: the chip is upside down (set [imu] sign "
                                       f"= {-imu.sign}) or the rig file's mounts are wrong")]
    if abs(gyro_deg / mice_deg - 1) > SCALE_TOL:
        return [Finding("FAIL", text + f": {100 * (gyro_deg / mice_deg - 1):+.0f} %: the gyro's range "
                                       "or [imu] lsb_per_dps is wrong (or the rig file's scale)")]
    return [Finding("ok", text + " (same sign; `calibrate` fits the scale from its spins)")]
