"""`mousepose doctor` on the virtual rig: one plain line per finding, exit 0 only when all a
pose needs is right (the healthy rig passes in test_journey.py)."""

import contextlib
import json
import io
from pathlib import Path

import pytest

from mousepose.bringup.doctor import line_read
from mousepose.bringup.watch import Watched
from mousepose.cli import main
from mousepose.io.rigfile import load_rig, save_rig
from mousepose.pose.rig import Imu


def doctor(*args):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(["doctor", *map(str, args)])
    return rc, out.getvalue().splitlines()


def line_for(lines, start):
    found = [ln for ln in lines if ln[6:].startswith(start)]
    assert len(found) == 1, (start, lines)
    return found[0]


@pytest.fixture(scope="module")
def faulty_rig():
    """rect4 with sensor 1 not fitted and sensor 3 frozen: the robot is pushed forward 100 mm
    once doctor has listened to the bus for the missing sensor (lead: 4 s of standing)."""
    return doctor("--port", "sim://straight?rig=rect4&speed=fast&length_mm=100&missing=1"
                  "&fault=3:frozen:0-100&lead=4", "--rig", "rect4", "--yes")


def test_a_missing_sensor_is_named_with_its_pin_and_what_to_check(faulty_rig):
    rc, lines = faulty_rig

    assert rc == 1
    assert line_for(lines, "sensor 1 ") == (
        "FAIL  sensor 1 (SDIO on D23) does not answer: no chip drives its SDIO line (it reads all "
        "ones): check its wiring, 3.3 V supply and that the mouse's own controller is cut off")


def test_a_chip_with_another_product_id_is_named():
    """A 1.3 device's INFO carries what a FAULT sensor's probe reads (S6.2): the wrong chip's
    own ID."""
    rc, lines = doctor("--port", "sim://still?rig=rect4&speed=fast&pid=2:12:34", "--yes", "--push-s", "0.5")

    assert rc == 1
    assert line_for(lines, "sensor 2") == (
        "FAIL  sensor 2 (SDIO on D24) answers PRODUCT_ID1 12, not a PAW3204-family ID (30 or 31): "
        "another chip (PMW3360/ADNS SPI sensors do not work: docs/hardware.md) or the mouse's own "
        "controller still on the lines; check its wiring, 3.3 V supply and that the mouse's own "
        "controller is cut off")


def test_with_a_missing_sensor_and_a_wrong_chip_doctor_tells_which_is_which():
    rc, lines = doctor("--port", "sim://still?rig=rect4&speed=fast&missing=1&pid=2:12:34", "--yes",
                       "--push-s", "0.5")

    assert rc == 1
    assert "does not answer: no chip drives its SDIO line (it reads all ones)" in \
        line_for(lines, "sensor 1 ")
    assert "answers PRODUCT_ID1 12" in line_for(lines, "sensor 2 ")


def test_a_line_stuck_low_is_told_by_the_bus_pattern():
    """0x00 is what a stuck line reads and what a 1.2 device said for any FAULT sensor: the
    resync pattern (garbage: once per 1.024 s) decides."""
    rc, lines = doctor("--port", "sim://still?rig=rect4&speed=fast&pid=2:00:00", "--yes", "--push-s", "0.5")

    assert rc == 1
    assert "something answers, but not with a PAW3204-family product ID" in line_for(lines, "sensor 2")


def test_a_frozen_sensor_is_caught_by_the_push(faulty_rig):
    _, lines = faulty_rig

    assert "ok    sensor 3 (SDIO on D25): product ID 30 70, surface quality 100" in lines
    assert ("FAIL  sensor 3 (SDIO on D25) saw 0 mm while the others moved about 100 mm: frozen? "
            "check its lens, LED and height above the floor") in lines


def test_the_healthy_sensors_of_a_faulty_rig_pass_and_the_verdict_is_fail(faulty_rig):
    _, lines = faulty_rig

    assert "ok    sensor 0 (SDIO on D22): product ID 30 70, surface quality 100" in lines
    assert lines[-1] == "doctor: FAIL: fix the lines marked FAIL, then run doctor again"
    assert sum(ln.startswith("FAIL") for ln in lines) == 2


def test_a_mount_180_deg_off_in_the_rig_file_is_named(tmp_path):
    rig = load_rig("paper3")
    angles = rig.angles_rad.copy()
    angles[2] += 3.141592653589793
    save_rig(rig.replace(angles_rad=angles), tmp_path / "rig.toml")

    rc, lines = doctor("--port", "sim://straight?rig=paper3&speed=fast&length_mm=100",
                       "--rig", tmp_path / "rig.toml", "--yes")

    assert rc == 1
    assert [ln for ln in lines if ln.startswith("FAIL")] == [
        "FAIL  sensor 2 (SDIO on D24) moves backwards when the robot goes forward: its angle_deg is "
        "probably 180 deg off (or its flip_y is wrong: `mousepose rig new` tells them apart)"]


def test_a_rig_file_for_another_sensor_count_fails(tmp_path):
    rc, lines = doctor("--port", "sim://still?rig=rect4&speed=fast", "--rig", "paper3", "--yes",
                       "--push-s", "0.5")

    assert rc == 1
    assert ("FAIL  rig file: 3 sensors, the device reads 4: flash the firmware for this N "
            "(`mousepose flash --sensors N`) or fix the rig file") in lines
    assert "FAIL  push: no motion seen: push the robot forward about 10 cm while doctor watches" in lines


@pytest.mark.parametrize("port, finding", [
    ("/dev/ttyMOUSEPOSE_NONE", "FAIL  port: no such port: /dev/ttyMOUSEPOSE_NONE"),
    ("loop://", "FAIL  device: no INFO from the device"),
])
def test_a_port_or_device_that_is_not_there_is_one_finding(port, finding):
    rc, lines = doctor("--port", port, "--yes")

    assert rc == 1
    assert any(ln.startswith(finding) for ln in lines), lines


@pytest.mark.parametrize("wiring, skipped_s, read", [
    (0, [0.3, 1.326, 2.352], "garbage"),     # resynced once per 1.024 s: the line answers garbage
    (0, [0.2, 2.249], "all ones"),          # once per 2.048 s: nobody drives the line
    (0, [1.1], "all ones"),                 # one resync in 2.5 s: a garbage line would have had two
    (0, [], "unknown"),                     # none: a 1.0 device (SKIPPED sent as 0)
    (1, [0.3, 1.326, 2.352], "unknown"),    # sequential wiring: S6.1.8's resyncs are the shared bus's
    (2, [], "unknown"),                     # one SCLK per sensor (1.3): its resyncs skip no tick
])
def test_what_a_faulted_line_reads_comes_from_the_resync_period(wiring, skipped_s, read):
    listened = Watched(reads=None, skipped_t_us=[int(t * 1e6) for t in skipped_s])

    assert line_read({"wiring": wiring}, listened) == read


def test_the_gyro_is_checked_on_the_real_firmware_chip_offset_and_turn_sign(tmp_path):
    # the firmware's gyro build in simavr, an emulated MPU-6050 on its TWI (0.6 dps offset)
    url = "sim://push_turn?rig=paper3&speed=fast&imu=mpu6050"
    rc, lines = doctor("--port", url, "--rig", "paper3", "--yes")
    assert rc == 0, lines
    assert line_for(lines, "gyro: MPU6050 at I2C 0x68, WHO_AM_I 0x68, +-250 dps (131 LSB/dps)")
    stand = line_for(lines, "gyro: standing, zero-rate offset")
    assert abs(float(stand.split("offset ")[1].split(" dps")[0]) - 0.6) < 0.05
    turn = line_for(lines, "gyro: turned ")
    g, m = (float(turn.split(w)[1].split(" deg")[0]) for w in ("turned ", "the mice "))
    assert abs(m - 90) < 3 and abs(g - m) < 1.5
    # a rig file saying the chip is upside down: the signs disagree, and doctor says so
    rig = load_rig("paper3")
    save_rig(rig.replace(imu=Imu(sign=-1)), tmp_path / "rig.toml")
    rc, lines = doctor("--port", url, "--rig", tmp_path / "rig.toml", "--yes")
    assert rc == 1
    assert [ln for ln in lines if ln.startswith("FAIL")] == [line_for(lines, "gyro: turned ")]
    assert "opposite signs: the chip is upside down (set [imu] sign = 1)" in line_for(lines, "gyro: turned ")
    # and a device without a gyro: not a word about one
    rc, lines = doctor("--port", "sim://push_turn?rig=paper3&speed=fast", "--rig", "paper3", "--yes")
    assert rc == 0 and not [ln for ln in lines if "gyro" in ln]


def test_a_device_with_no_uart_rate_is_not_told_its_line_is_too_slow():
    """S6.2 (1.4, review 15's L10): INFO `baud` 0 is a link with no bit rate (USB-native,
    TCP); the line budget of S9 has nothing to compare with, so it is no FAIL. The INFO is
    the spec's own vector info_n3 with its baud set to 0."""
    from mousepose.bringup.doctor import _device_findings
    from mousepose.protocol import StreamDecoder

    vectors = json.loads((Path(__file__).parents[1] / "protocol" / "vectors" / "vectors.json")
                         .read_text())
    vector = next(v for v in vectors["vectors"] if v["name"] == "info_n3")
    info = dict(next(e for e in StreamDecoder().feed(bytes.fromhex(vector["wire"]))).fields)
    assert info["baud"] == 1_000_000
    info["baud"] = 0

    line = [f for f in _device_findings(info) if f.text.startswith("line:")]

    assert [f.level for f in line] == ["ok"]
    assert line[0].text == "line: no UART rate (INFO baud 0), 500 SAMPLE/s of 3 sensors need 215000 bit/s of the link"
