"""The firmware's gyro layer (src/gyro.c, mpu6050.c, lsm6ds.c) compiled for the host against a
fake TWI with a register-level MPU-6050 (firmware/test/host/test_gyro.c): spec S6.1.9's
numbers, tick by tick, including the 32-bit wrap no simavr run reaches (70 s at full scale)."""

from __future__ import annotations

import subprocess

import pytest

from mousepose.firmware.build import FIRMWARE_DIR, compile_host_program
from mousepose.protocol.messages import GST_FAULT, GST_MISSING, GST_OK


@pytest.fixture(scope="module")
def run():
    src, test = FIRMWARE_DIR / "src", FIRMWARE_DIR / "test" / "host"
    prog = compile_host_program(
        "test_gyro", [test / "test_gyro.c", src / "gyro.c", src / "mpu6050.c", src / "lsm6ds.c"],
        defines=["MP_HOST_TEST", "MP_GYRO=1", "MP_N_SENSORS=3"],
        include_dirs=[FIRMWARE_DIR / "include", src, test])
    out = subprocess.run([str(prog)], capture_output=True, text=True, check=True,
                         timeout=60).stdout
    return {k: v for k, v in (line.split(" ", 1) for line in out.splitlines())}


def test_probe_configure_and_start_up(run):
    # S6.1.9.5: the first candidate (0x68) answers at once; four writes; 35 readings discarded
    assert (run["chip"], run["addr"]) == ("1", str(0x68))
    assert run["writes"] == "1 0 2 0"   # PWR_MGMT_1, SMPLRT_DIV, CONFIG, GYRO_CONFIG
    assert int(run["first_ok_tick"]) <= 45


def test_sums_are_cumulative_across_dropped_samples(run):
    # S6.1.9.2: one reading per tick, a dropped SAMPLE loses none
    assert int(run["z_sum_1000_ticks"]) == 1000 * 1310
    assert int(run["status_steady"]) == GST_OK


def test_sums_wrap_mod_2_32(run):
    # S6.1.9.3: 70000 readings at 32767 exceed 2^31; the difference mod 2^32 read as i32 is the
    # sum mod 2^32 (the first of them, read a tick before, is the last at 1310: S6.1.9.2's lag),
    # and SATURATED says the rate was at the limit
    assert run["wrap_diff"] == run["wrap_expect"]
    assert run["saturated"] == "1"


def test_unplug_flags_fault_holds_the_sums_and_replug_comes_back(run):
    # S6.1.9.6: the tick after the unplug still collects the last transaction made while
    # plugged (OK); the next, the first failed one: FAULT. MISSING once a whole probe round is
    # unanswered; the sums hold; back within 45 ticks of the first answered probe, REINIT
    assert int(run["last_status"]) == GST_OK
    assert int(run["unplug_status"]) & GST_FAULT and not int(run["unplug_status"]) & GST_OK
    assert int(run["gone_status"]) == GST_FAULT | GST_MISSING
    assert run["held"] == "1"
    # the probe reaches the chip's address within a round (6 ticks), then 45 ticks at most
    assert 0 < int(run["back_ticks"]) <= 6 + 45
    assert run["reinit"] == "1" and run["reinits"] == "1"


def test_stuck_outputs_are_found_after_100_readings(run):
    assert 100 <= int(run["stuck_after"]) <= 102


def test_a_hung_bus_is_reset_and_flagged(run):
    assert int(run["hang_status"]) & GST_FAULT and int(run["aborts"]) >= 1


def test_no_chip_and_a_wrong_chip(run):
    assert int(run["absent_status"]) == GST_FAULT | GST_MISSING and run["absent_who"] == "0"
    assert int(run["wrong_status"]) == GST_FAULT | GST_MISSING
    assert (run["wrong_who"], run["wrong_chip"]) == (str(0x12), "0")
