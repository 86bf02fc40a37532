"""S6.2.3's ranges of INFO's timing fields as conformance judges them (protocol/spec.md), on
INFOs taken from the vectors (written from the spec) and altered one field at a time."""

import json

from mousepose.device.conformance import _timing_ranges
from mousepose.firmware.build import REPO_ROOT

VECTORS = json.loads((REPO_ROOT / "protocol" / "vectors" / "vectors.json").read_text())
INFO_N3 = next(v for v in VECTORS["vectors"] if v["name"] == "info_n3")["events"][0]["fields"]


def test_the_vectors_info_is_in_range():
    assert _timing_ranges(INFO_N3) == []


def test_every_latch_of_a_sequential_build_lies_inside_its_tick():
    # S6.2.3 (1.4, review 16's L9): latch_delay_ns + (n - 1) latch_step_ns + latch_jitter_ns
    # < one tick; with wiring 1 the step is the sensor-to-sensor read time
    tick_ns = 10 ** 9 // INFO_N3["tick_hz"]
    fits = dict(INFO_N3, wiring=1, latch_delay_ns=38_300, latch_jitter_ns=1200)
    fits["latch_step_ns"] = (tick_ns - 38_300 - 1200 - 1) // (fits["n"] - 1)
    assert _timing_ranges(fits) == []
    late = dict(fits, latch_step_ns=fits["latch_step_ns"] + 1)
    assert [b for b in _timing_ranges(late) if "latch window ends" in b], _timing_ranges(late)


def test_a_resync_holds_the_bus_at_most_100_ms():
    # S6.2.3 (1.4, review 20's M2): resync_skip_ticks <= tick_hz / 10, so SET_CPI's bound,
    # max(500 ms, (7 + resync_skip_ticks) tick periods), is at most 7 s at every rate
    at_1khz = dict(INFO_N3, tick_hz=1000, resync_skip_ticks=100)
    assert _timing_ranges(at_1khz) == []
    assert [b for b in _timing_ranges(dict(at_1khz, resync_skip_ticks=101))
            if "at most 100 ms" in b]
    assert [b for b in _timing_ranges(dict(at_1khz, tick_hz=1, resync_skip_ticks=1))
            if "want <= tick_hz / 10 = 0" in b]


def test_the_held_ticks_cover_the_resync_after_the_tick_s_burst():
    # S6.2.3 (1.4, reviews 34's M1 and 38's M1): h = ceil((burst_us + resync_low_us +
    # resync_idle_us) tick_hz / 10^6) - 1 held ticks at least on a shared clock, and h <=
    # tick_hz / 10 at every wiring. 500 Hz, low 250 + idle 1700 after a 150 us burst: the idle
    # ends 2100 us into the tick, past the next tick's first read, so one tick must be held
    info = dict(INFO_N3, tick_hz=500, frame_hz=500, burst_us=150, resync_low_us=250,
                resync_idle_us=1700, resync_first_ms=16, resync_max_ms=1024,
                fallback_resync_ms=2048, wiring=0)
    assert _timing_ranges(dict(info, resync_skip_ticks=1)) == []
    assert [b for b in _timing_ranges(dict(info, resync_skip_ticks=0)) if "want >= 1" in b]
    long = dict(info, resync_low_us=10_000, resync_idle_us=190_000, resync_skip_ticks=50)
    assert [b for b in _timing_ranges(long) if "want <= tick_hz / 10 = 50" in b], \
        _timing_ranges(long)
    assert [b for b in _timing_ranges(dict(long, wiring=2, resync_skip_ticks=0))
            if "want <= tick_hz / 10 = 50" in b]
    # the fallback is off, or no more often than the back-off's cap
    assert [b for b in _timing_ranges(dict(info, resync_skip_ticks=1, fallback_resync_ms=512))
            if "fallback_resync_ms 512" in b]
    assert _timing_ranges(dict(info, resync_skip_ticks=1, fallback_resync_ms=0)) == []


def test_a_gyro_build_ticks_at_100_to_2000_hz():
    # S6.2.3 (1.4): with gyro 1, 100 <= tick_hz <= 2000 (STUCK's K = ceil(100 ms tick_hz /
    # 1000) >= 10 readings; a 6-byte rate read per tick); without a gyro the range is wider
    gyro = next(v for v in VECTORS["vectors"] if v["name"] == "info_n3_gyro_mpu6050")["events"][0]["fields"]
    assert gyro["gyro"] == 1 and _timing_ranges(gyro) == []
    slow = dict(gyro, tick_hz=50, frame_hz=50, latch_delay_ns=38_000, burst_us=300)
    assert [b for b in _timing_ranges(slow) if "tick_hz 50 with a gyro" in b], _timing_ranges(slow)
    assert not [b for b in _timing_ranges(dict(slow, gyro=0)) if "with a gyro" in b]
    assert not [b for b in _timing_ranges(dict(slow, tick_hz=100, frame_hz=100))
                if "with a gyro" in b]
    fast = dict(gyro, tick_hz=2500, frame_hz=500, burst_us=150)
    assert [b for b in _timing_ranges(fast) if "tick_hz 2500 with a gyro" in b]
    assert not [b for b in _timing_ranges(dict(fast, tick_hz=2000)) if "with a gyro" in b]
