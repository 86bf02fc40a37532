"""SET_CPI's answer bound (spec S8.1, S8.4.cpi: 6 + resync_skip_ticks ticks) and a return's
(S6.1.8: OK within 20 ticks that read the bus) on the firmware's own sampler.c, host-compiled:
an exhaustive search of every state it reaches under every line behaviour and every SET_CPI a
host may send (firmware/test/host/test_cpi_bound.c). Each search fails unless its worst case
equals the figure the spec states for the build, so the bounds are both kept and attained.

Builds: 1 Hz with the reference back-off (1, 2 and 3 ticks there: resyncs as dense as any
rate allows, resync_skip_ticks 0), and 1 kHz with the short and the long resync, whose back-off
is shortened to 1/4/3 ms so that the search holds every counter value (shorter periods only let
more resyncs in: the worst case for the reference periods is no larger).
"""

from __future__ import annotations

import re
import subprocess

import pytest

from mousepose.device.conformance import CPI_ANSWER_TICKS
from mousepose.firmware.build import FIRMWARE_DIR, compile_host_program

TEST_DIR = FIRMWARE_DIR / "test" / "host"
SHORT_PERIODS = ["MP_RESYNC_FIRST_MS=1u", "MP_RESYNC_MAX_MS=4u", "MP_RESYNC_SILENT_MS=3u"]

# (name, N, resync_skip_ticks of the build, the searched worst return in ticks that read the
# bus (S6.1.8 states them), defines)
BUILDS = [
    ("1Hz", 2, 0, 14, ["MP_TICK_HZ=1u", "MP_FRAME_HZ=1u"]),
    ("1kHz-short", 2, 1, 13, SHORT_PERIODS),
    ("1kHz-long", 1, 50, 11, ["MP_RESYNC_TIMING=1", *SHORT_PERIODS]),
]


@pytest.mark.parametrize("name,n,skip,back,defines", BUILDS, ids=[b[0] for b in BUILDS])
def test_set_cpi_answer_and_return_bounds_are_exact(name, n, skip, back, defines):
    bound = CPI_ANSWER_TICKS + skip
    program = compile_host_program(
        f"test_cpi_bound_{name}",
        [
            TEST_DIR / "test_cpi_bound.c",
            TEST_DIR / "adversary_bus.c",
            FIRMWARE_DIR / "src" / "sampler.c",
            FIRMWARE_DIR / "src" / "fct3065.c",
        ],
        defines=["MP_HOST_TEST", f"MP_N_SENSORS={n}", f"CPI_BOUND_TICKS={bound}",
                 f"RETURN_BOUND_READS={back}", *defines],
        include_dirs=[FIRMWARE_DIR / "include", FIRMWARE_DIR / "src", TEST_DIR],
    )
    proc = subprocess.run([str(program), "set_cpi_answer_bound_is_exact", "return_to_ok_bound"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    found = re.search(r"resync_skip_ticks = (\d+),.*worst (\d+) ticks", proc.stdout)
    assert found and int(found[1]) == skip and int(found[2]) == bound, proc.stdout
    found = re.search(r"OK within (\d+) ticks that read the bus", proc.stdout)
    assert found and int(found[1]) == back <= 20, proc.stdout
