"""The firmware's sensor-bus driver and sampler, compiled for the host with gcc against the
virtual rig's FCT3065 model behind a fake port (firmware/test/host/), for N = 1, 3 and 8.

Cases (overflow, a sensor missing at boot, unplug and re-plug mid-run, datasheet timing, zero
skew, ...) are the C functions listed in test_sampler.c; each runs in its own process.
"""

from __future__ import annotations

import re
import subprocess

import pytest

from mousepose.vrig import HARNESS_DIR
from mousepose.firmware.build import FIRMWARE_DIR, compile_host_program

TEST_DIR = FIRMWARE_DIR / "test" / "host"
SOURCE = TEST_DIR / "test_sampler.c"
CASES = re.findall(r"\{\"(\w+)\",\s*test_\w+\}", SOURCE.read_text())
SENSOR_COUNTS = [1, 3, 8]


# N, and the serial-port resync timing (MP_RESYNC_TIMING: 0 short, 1 the vendor SDK's long one)
BUILDS = [(n, 0) for n in SENSOR_COUNTS] + [(3, 1), (8, 1)]


@pytest.fixture(scope="module")
def programs():
    built = {}
    for n, timing in BUILDS:
        built[n, timing] = compile_host_program(
            f"test_sampler_n{n}_r{timing}",
            [
                SOURCE,
                TEST_DIR / "fake_bus.c",
                FIRMWARE_DIR / "src" / "sampler.c",
                FIRMWARE_DIR / "src" / "fct3065.c",
                HARNESS_DIR / "fct3065_model.c",
            ],
            defines=["MP_HOST_TEST", f"MP_N_SENSORS={n}", f"MP_RESYNC_TIMING={timing}"],
            include_dirs=[FIRMWARE_DIR / "include", FIRMWARE_DIR / "src", HARNESS_DIR, TEST_DIR],
        )
    return built


def test_case_list_is_complete():
    # Every test function in the C file is registered (a forgotten one would never run).
    defined = re.findall(r"^static void (test_\w+)\(void\)", SOURCE.read_text(), re.M)
    assert len(CASES) == len(defined) >= 10


@pytest.mark.parametrize("n,timing", BUILDS, ids=[f"{n}-{'long' if t else 'short'}"
                                                  for n, t in BUILDS])
@pytest.mark.parametrize("case", CASES)
def test_sampler(programs, case, n, timing):
    proc = subprocess.run(
        [str(programs[n, timing]), case], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
