"""`mousepose doctor`: a robot's bring-up check, one finding per line.

In order: the port, the device (handshake and what INFO says, the line's capacity), each
sensor while the robot stands (product ID, surface quality, read errors), each sensor while
the user pushes the robot forward (motion seen, overflow), and, given a rig file, the rig
against the device (N, CPI) and against the push (does each sensor's motion agree with its
mount). A finding is ``ok``, ``warn`` (worth knowing, a pose still works) or ``FAIL``; the
check passes when nothing fails.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..device.link import DeviceError, DeviceLink, PortError, open_port
from ..pose.rig import Imu, Rig, counts_to_body_mm
from ..pose.types import EstimatorOptions
from ..protocol import (VERSION_MAJOR, VERSION_MINOR, MsgType, ResetCause, Wiring, board_name,
                        wiring_name)
from ..protocol import ST_FAULT, ST_OK
from . import gyrocheck
from .findings import Finding
from .watch import Watched, watch

# PRODUCT_ID1 / PRODUCT_ID2 a PAW3204-family chip answers with (fct3065.md).
VALID_ID1 = (0x30, 0x31)
VALID_ID2 = (0x70, 0x00)
SDIO_FIRST_PIN = 22  # sensor i's SDIO is MEGA pin D22 + i (firmware/README.md)
STAND_S = 0.3  # device time watched while the robot stands
PUSH_MIN_MM = 20.0  # a push shorter than this says nothing about mounts
MOUNT_TOL_DEG = 20.0  # a sensor's motion within this of the push agrees with its mount
SCALE_TOL = 0.25  # a sensor seeing this much more or less motion than the others
FROZEN_FRACTION = 0.1  # ... and this little: frozen
# A faulted line tells what it reads only through the device's bus resyncs (S6.1.8, shared
# clock, protocol 1.1): a line answering garbage (neither all ones nor a valid ID) is resynced
# at least once per 1.024 s, one reading all ones once per 2.048 s. Listening this long shows
# either; resyncs closer than GARBAGE_GAP_S apart mean garbage.
LISTEN_S = 2.5
GARBAGE_GAP_S = 1.5




def _sensor(i: int) -> str:
    return f"sensor {i} (SDIO on D{SDIO_FIRST_PIN + i})"


def _device_findings(info: dict) -> list[Finding]:
    n, fhz, baud = info["n"], info["frame_hz"], info["baud"]
    cause = ResetCause(info["reset_cause"])
    causes = ", ".join(c.name.lower().replace("_", "-") for c in ResetCause if c in cause) or "unknown"
    wiring = wiring_name(info["wiring"])
    board = board_name(info.get("board", 0))   # 1.2 (S6.2); 0 from older firmware: not said
    on = {"": "", "MEGA 2560": " on a MEGA 2560", "ATmega328P": " on an ATmega328P"}.get(
        board, f" on {board}")
    out = [Finding("ok", f"device: mousepose firmware {info['fw_major']}.{info['fw_minor']}."
                         f"{info['fw_patch']}{on}, protocol {VERSION_MAJOR}.{VERSION_MINOR}, {n} sensors, "
                         f"tick {info['tick_hz']} Hz, {fhz} SAMPLE/s, cpi {info['cpi']}, {baud} baud, "
                         f"{wiring}, last reset: {causes}, build {info['build_id']:08x}")]
    need = (13 + 10 * n) * fhz * 10  # bits per second of SAMPLEs (spec S9), 10 bits per byte
    if baud == 0:   # S6.2 (1.4): a link with no bit rate (USB-native, TCP): nothing to budget
        out.append(Finding("ok", f"line: no UART rate (INFO baud 0), {fhz} SAMPLE/s of {n} sensors "
                                 f"need {need} bit/s of the link"))
    elif need > baud:
        out.append(Finding("FAIL", f"line: {n} sensors at {fhz} SAMPLE/s need {need} bit/s, more "
                                   f"than {baud} baud carries: lower the frame rate (`run --frame-rate`)"))
    else:
        out.append(Finding("ok", f"line: {fhz} SAMPLE/s of {n} sensors use {100 * need / baud:.0f} % of {baud} baud"))
    return out


def _id_ok(s: dict) -> bool:
    return s["product_id1"] in VALID_ID1


class LineRead:
    """What the faulted sensors' lines read, as far as the device's resyncs tell (S6.1.8)."""

    ALL_ONES = "all ones"   # every faulted line: no chip drives SDIO
    GARBAGE = "garbage"     # at least one faulted line: driven, but not with a PAW3204 ID
    UNKNOWN = "unknown"     # no resync seen: not a shared clock (a per-sensor clock skips no
    #                         tick, S6.1.8), a 1.0 device, or too short a look


def line_read(info: dict, listen: Watched | None) -> str:
    if listen is None or info.get("wiring") != Wiring.SHARED_CLOCK or not listen.skipped_t_us:
        return LineRead.UNKNOWN
    gaps = np.diff(listen.skipped_t_us) * 1e-6
    return LineRead.GARBAGE if np.any(gaps < GARBAGE_GAP_S) else LineRead.ALL_ONES


_CHECK = "check its wiring, 3.3 V supply and that the mouse's own controller is cut off"


def _not_answering(i: int, faulted: list[int], read: str, id1: int) -> Finding:
    """The finding for a sensor that does not answer with a valid ID: as much as the wire
    tells. A 1.3 device's INFO says what a FAULT sensor's probe read (0xFF: all ones, else the
    answer); a 1.2 device's keeps the last valid ID or 0, so the bus pattern (``read``) is all
    there is."""
    if id1 == 0xFF:
        read = LineRead.ALL_ONES
    elif id1 not in VALID_ID1 and id1 != 0x00:
        return Finding("FAIL", f"{_sensor(i)} answers PRODUCT_ID1 {id1:02x}, not a PAW3204-family ID "
                               "(30 or 31): another chip (PMW3360/ADNS SPI sensors do not work: "
                               "docs/hardware.md) or the mouse's own controller still on the lines; "
                               f"{_CHECK}")
    if read == LineRead.ALL_ONES:
        return Finding("FAIL", f"{_sensor(i)} does not answer: no chip drives its SDIO line (it reads "
                               f"all ones): {_CHECK}")
    if read == LineRead.GARBAGE and len(faulted) == 1:
        return Finding("FAIL", f"{_sensor(i)}: something answers, but not with a PAW3204-family product "
                               "ID (30 or 31): another chip (PMW3360/ADNS SPI sensors do not work: "
                               "docs/hardware.md), the mouse's own controller still on the lines, or SDIO "
                               "stuck low (it reads 00; firmware before protocol 1.3 does not report the ID it read)")
    if read == LineRead.GARBAGE:
        others = ", ".join(str(j) for j in faulted)
        return Finding("FAIL", f"{_sensor(i)} does not answer with a PAW3204-family product ID (30 or 31); "
                               f"at least one of sensors {others} answers something else (another chip, "
                               "the mouse's controller, or SDIO stuck low), the others may read nothing: "
                               f"the device does not say which; {_CHECK}")
    return Finding("FAIL", f"{_sensor(i)} does not answer with a PAW3204-family product ID (30 or 31): "
                           f"{_CHECK} (other chip families: docs/hardware.md; the device does not say "
                           "whether the line reads nothing or another ID)")


def not_answering(info: dict, w: Watched) -> list[int]:
    """Sensors without a valid product ID, or never OK while watched."""
    out = []
    for i, s in enumerate(info["sensors"]):
        never_ok = w.status_or is not None and not (w.status_or[i] & ST_OK)
        if not _id_ok(s) or never_ok:
            out.append(i)
    return out


def _standing_findings(info: dict, w: Watched, health0: dict | None,
                       health1: dict | None, listen: Watched | None = None) -> tuple[list[Finding], list[int]]:
    """Per sensor, robot standing: answers, quality, read errors (``listen``: a longer look
    at the bus when some sensor does not answer). Returns the findings and the sensors that
    answer."""
    out, alive = [], []
    r = w.reads
    q_min = EstimatorOptions().quality_min
    faulted = not_answering(info, w)
    read = line_read(info, listen)
    for i, s in enumerate(info["sensors"]):
        if i in faulted:
            out.append(_not_answering(i, faulted, read, s["product_id1"]))
            continue
        if s["product_id2"] not in VALID_ID2:
            out.append(Finding("warn", f"{_sensor(i)}: PRODUCT_ID2 {s['product_id2']:02x}, not one seen on "
                                       "FCT3065 boards (70 or 00): it tracks, but watch it"))
        alive.append(i)
        extra = []
        if w.status_or is not None and bool(w.status_or[i] & ST_FAULT):
            extra.append("it faulted during the check (loose wire?)")
        if health0 and health1:
            errs = (health1["sensors"][i]["read_errors"] - health0["sensors"][i]["read_errors"]) % (1 << 32)
            if errs:
                extra.append(f"{errs} read errors during the check (wiring, level shifter timing?)")
        q = None if r is None or r.quality is None else int(r.quality[-1, i])
        if q is not None and q < q_min:
            out.append(Finding("FAIL", f"{_sensor(i)}: surface quality {q} (< {q_min:g}): it does not "
                                       "see the floor: lens, LED, height above the floor (docs/hardware.md)"))
        qtext = f"surface quality {q}" if q is not None else "no quality read yet"
        pid = f"{s['product_id1']:02x} {s['product_id2']:02x}"
        if extra:
            out.append(Finding("FAIL", f"{_sensor(i)}: product ID {pid}, {qtext}; " + "; ".join(extra)))
        else:
            out.append(Finding("ok", f"{_sensor(i)}: product ID {pid}, {qtext}"))
    return out, alive


def _push_findings(w: Watched, alive: list[int], rig: Rig | None, cpi: float,
                   push_mm: float) -> list[Finding]:
    r = w.reads
    if r is None or not w.moved:
        return [Finding("FAIL", "push: no motion seen: push the robot forward about "
                                f"{push_mm / 10:.0f} cm while doctor watches")]
    out = []
    if w.lost:
        out.append(Finding("warn", f"push: {w.lost} of {w.frames + w.lost} SAMPLEs lost on the way "
                                   "(USB cable, a busy host?)"))
    dx, dy = r.dx_counts.sum(axis=0), r.dy_counts.sum(axis=0)
    k = cpi / 25.4
    mm = np.hypot(dx, dy) / k
    moved = [i for i in alive if mm[i] > 0]
    # the others' motion: the median of the sensors that saw something (a frozen one did not)
    most = float(np.max(mm[alive])) if alive else 0.0
    seeing = [i for i in alive if mm[i] >= FROZEN_FRACTION * most]
    ref = float(np.median(mm[seeing])) if seeing else 0.0
    if ref < PUSH_MIN_MM:
        return out + [Finding("FAIL", f"push: the sensors moved only about {ref:.0f} mm: push the robot "
                                      f"forward about {push_mm / 10:.0f} cm")]
    for i in alive:
        if r.overflow is not None and r.overflow[:, i].any():
            out.append(Finding("FAIL", f"{_sensor(i)} overflowed during the push (motion lost): push slower"))
        if mm[i] < FROZEN_FRACTION * ref:
            out.append(Finding("FAIL", f"{_sensor(i)} saw {mm[i]:.0f} mm while the others moved about "
                                       f"{ref:.0f} mm: frozen? check its lens, LED and height above the floor"))
        elif abs(mm[i] / ref - 1) > SCALE_TOL:
            out.append(Finding("warn", f"{_sensor(i)} saw {mm[i]:.0f} mm, the others about {ref:.0f} mm: "
                                       "its height above the floor or its scale is off"))
    if rig is None:
        out.append(Finding("ok", f"push: about {ref:.0f} mm seen by {len(moved)} of {len(alive)} "
                                 "answering sensors (give --rig to check the mounts)"))
        return out
    return out + _mount_findings(rig, dx, dy, mm, ref, alive)


def _mount_findings(rig: Rig, dx, dy, mm, ref, alive) -> list[Finding]:
    """Each moving sensor's motion in body axes (by the rig file) against the forward push."""
    out = []
    u = counts_to_body_mm(rig, dx[None], dy[None])[0]
    toggled = rig.replace(flip_y=~rig.flip_y)
    uf = counts_to_body_mm(toggled, dx[None], dy[None])[0]
    good = 0
    for i in alive:
        if mm[i] < FROZEN_FRACTION * ref:
            continue
        off = math.degrees(math.atan2(u[i, 1], u[i, 0]))
        off_flip = math.degrees(math.atan2(uf[i, 1], uf[i, 0]))
        if abs(off) <= MOUNT_TOL_DEG:
            good += 1
            continue
        if abs(off) >= 180 - MOUNT_TOL_DEG:
            how = "moves backwards when the robot goes forward: its angle_deg is probably 180 deg off"
        elif off > 0:
            how = f"moves to the left when the robot goes forward: its angle_deg is probably {off:.0f} deg too small"
        else:
            how = f"moves to the right when the robot goes forward: its angle_deg is probably {-off:.0f} deg too large"
        if abs(off_flip) <= MOUNT_TOL_DEG:
            how += " (or its flip_y is wrong: `mousepose rig new` tells them apart)"
        out.append(Finding("FAIL", f"{_sensor(i)} {how}"))
    if good and not out:
        out.append(Finding("ok", f"push: about {ref:.0f} mm forward; the motion of each sensor that moved agrees with "
                                 f"its mount in the rig file (within {MOUNT_TOL_DEG:g} deg)"))
    return out


def _rig_vs_device(rig: Rig, info: dict) -> list[Finding]:
    out = []
    if rig.n_sensors != info["n"]:
        out.append(Finding("FAIL", f"rig file: {rig.n_sensors} sensors, the device reads {info['n']}: "
                                   "flash the firmware for this N (`mousepose flash --sensors N`) or fix the rig file"))
    if abs(rig.cpi - info["cpi"]) > 0.5:
        out.append(Finding("FAIL", f"rig file: cpi = {rig.cpi:g}, the device runs at {info['cpi']}: "
                                   "set cpi in the rig file (or `run --cpi`)"))
    if not out:
        out.append(Finding("ok", f"rig file: {rig.n_sensors} sensors at cpi {rig.cpi:g}, as the device"))
        out.append(speed_finding(rig))
    return out


def speed_finding(rig: Rig) -> Finding:
    """What the rig can drive with every sensor inside the chip's rated floor speed (PAW3204
    family: 28 in/s): straight at that speed, in place at that over the farthest sensor's
    distance from the base origin."""
    from ..pose.rig import CHIP_MAX_SPEED_M_S

    r_m = float(np.max(np.linalg.norm(rig.positions_mm, axis=1))) / 1000.0
    turn = f", in place up to {CHIP_MAX_SPEED_M_S / r_m:.1f} rad/s" if r_m > 0 else ""
    return Finding("ok", f"speed: the rig can drive straight up to {CHIP_MAX_SPEED_M_S:.2f} m/s"
                         f"{turn} (each sensor within the chip's rated 28 in/s; faster, its counts "
                         "are flagged too fast in health)")


def _health(link: DeviceLink) -> dict | None:
    try:
        ack = link.command(MsgType.GET_HEALTH)
        if ack.type is MsgType.NAK:
            return None
        return link.expect(MsgType.HEALTH).fields
    except DeviceError:
        return None


def run_doctor(url: str, rig: Rig | None, say: Callable[[Finding], None],
               prompt: Callable[[str], None], baud: int, push_mm: float = 100.0,
               push_s: float = 20.0) -> bool:
    """Every check, each finding passed to ``say`` as soon as it is known; ``prompt`` tells
    the user what to do. True when nothing failed."""
    failed = False

    def report(fs: list[Finding]) -> None:
        nonlocal failed
        for f in fs:
            failed |= f.level == "FAIL"
            say(f)

    try:
        port = open_port(url, baud)
    except PortError as exc:
        report([Finding("FAIL", f"port: {exc}")])
        return False
    try:
        report([Finding("ok", f"port: {url} opened")])
        link = DeviceLink(port)
        try:
            info = link.handshake()
        except DeviceError as exc:
            report([Finding("FAIL", f"device: {exc}")])
            return False
        report(_device_findings(info))
        imu = rig.imu if rig is not None else Imu()
        report(gyrocheck.device_findings(info, imu if rig is not None else None))
        if rig is not None:
            report(_rig_vs_device(rig, info))
        n = info["n"]
        health0 = _health(link)
        stand = watch(link, n, STAND_S, until_push=False)
        health1 = _health(link)
        # a sensor that does not answer: listen to the bus resyncs to tell what its line reads
        listen = watch(link, n, LISTEN_S, until_push=False) if not_answering(info, stand) else None
        findings, alive = _standing_findings(info, stand, health0, health1, listen)
        report(findings)
        if gyrocheck.has_gyro(info):
            report(gyrocheck.standing_findings(stand.reads, imu))
        prompt(f"push the robot forward about {push_mm / 10:.0f} cm (straight, along its x axis), then hold it still")
        push = watch(link, n, push_s)
        report([Finding("FAIL", f"device: {note}") for note in stand.notes + push.notes])
        rig_ok = rig if rig is not None and rig.n_sensors == n else None
        report(_push_findings(push, alive, rig_ok, info["cpi"], push_mm))
        if gyrocheck.has_gyro(info):      # the gyro's sign: a turn the user makes
            prompt("now turn the robot about 90 degrees to the left (counter-clockwise seen "
                   "from above), then hold it still")
            turn = watch(link, n, push_s)
            report(gyrocheck.turn_findings(turn.reads, imu, rig_ok,
                                           gyrocheck.standing_bias_dps(stand.reads, imu)))
    finally:
        port.close()
    return not failed
