"""Virtual rig, end to end: the real firmware ELF in simavr, emulated FCT3065 chips moved by the
kinematic simulator, the real host decoder. The harness reports, per tick, the counts the
chips latched (``Truth.reported``) and the motion they were fed (``Truth.fed``); the decoded
cumulative counts must equal them exactly, frame by frame. Timing comes from cycles and the
device clock, never from the wall clock. Every test runs on both boards' firmware (MEGA 2560,
and the ATmega328P build on a simulated 328P: N <= 6)."""

from __future__ import annotations

import numpy as np
import pytest

from mousepose.firmware.boards import get_board
from mousepose.kinesim import Fault, FaultKind, NoiseModel
from mousepose.protocol import MsgType, Status, decode_bytes
from mousepose.vrig import motion, rigproc
from mousepose.vrig.protocol_sim import _rig_for

LEAD_US = 400_000  # the firmware streams from ~330 ms
TICK_US = 1000
F_CPU = 16_000_000
FAULT_BOUND_US = 100_000  # protocol/spec.md S6.1.8


@pytest.fixture(scope="module", params=["mega", "nano"])
def board(request):
    return get_board(request.param)


def _run(board, n, trajectory="semicircle", run_us=1_000_000, faults=(), missing=(),
         pids=None, wiring="shared", build_flags=(), **params):
    if n > board.max_sensors:
        pytest.skip(f"the {board.title} reads at most {board.max_sensors} sensors")
    plan = motion.plan(trajectory, _rig_for(n), seed=7, faults=faults, lead_us=LEAD_US,
                       **params)
    return rigproc.run_batch(plan, stop_us=LEAD_US + run_us, missing=missing, pids=pids,
                             board=board.name, wiring=wiring, build_flags=tuple(build_flags))


def _decode(rp):
    events, _ = decode_bytes(bytes(rp.uart))
    return [e for e in events if e.status is not Status.INCOMPLETE]  # the run stops mid-frame


def _samples(events):
    return [e for e in events if e.ok and e.type is MsgType.SAMPLE]


def _counts(e) -> np.ndarray:
    return np.array([[s["x_counts"], s["y_counts"]] for s in e.fields["sensors"]])


def _status(e) -> list[int]:
    return [s["status"] for s in e.fields["sensors"]]


@pytest.mark.parametrize("n", [1, 3, 6, 8])
def test_decoded_counts_equal_the_chips_counts_at_every_frame(board, n):
    _assert_counts_exact(_run(board, n, speed_mm_s=400.0), n)


@pytest.mark.parametrize("n", [3, 8])
def test_fast_sclk_timing_counts_equal_the_chips_counts_at_every_frame(board, n):
    # MP_SCLK_TIMING=1 (push-pull shifters or direct wiring): the same exactness, the
    # chips checking SCLK halves >= 50 ns, tHOLD and write recovery. The 328P: N = 6.
    n = min(n, board.max_sensors)
    rp = _run(board, n, speed_mm_s=400.0, build_flags=["-DMP_SCLK_TIMING=1"])
    _assert_counts_exact(rp, n)
    assert rp.stats["sclk_violations"] == 0


def _assert_counts_exact(rp, n):
    events = _decode(rp)
    truth = rp.truth()
    assert [e.status for e in events if not e.ok] == []  # zero CRC errors on a clean line
    info = events[0]
    assert info.type is MsgType.INFO and info.fields["n"] == n
    samples = _samples(events)
    assert len(samples) > 0.9 * info.fields["frame_hz"]  # 1 s of the stream (default per N)
    for e in samples:
        k = truth.at(e.fields["t_us"])
        np.testing.assert_array_equal(_counts(e), truth.reported[k], err_msg=f"t_us {e.fields['t_us']}")
        np.testing.assert_array_equal(truth.reported[k], truth.fed[k])  # nothing saturated
        assert all(s & 0x11 == 0x01 for s in _status(e))
    assert np.abs(truth.fed[-1]).max() > 1000  # the robot really moved every sensor
    assert rp.stats["thold_violations"] == rp.stats["recovery_violations"] == 0
    assert rp.stats["contention"] == 0


def test_frame_and_tick_rate_as_configured_from_device_time_and_cycles(board):
    rp = _run(board, 3)
    samples = _samples(_decode(rp))
    info = _decode(rp)[0].fields
    assert (info["tick_hz"], info["frame_hz"]) == (1000, 1000)
    t = np.array([e.fields["t_us"] for e in samples])
    assert set(np.diff(t)) == {1_000_000 // info["frame_hz"]}
    assert [e.fields["seq"] for e in samples] == list(range(len(samples)))
    truth = rp.truth()
    # The device clock is the tick ISRs counted in cycles: one tick is 16000 cycles exactly,
    # and each tick's work ends a bounded time after its tick (no drift over the run).
    assert set(np.diff(truth.t_us)) == {TICK_US}
    lag = truth.cycle - (rp.dev0_cycle + truth.t_us * (F_CPU // 1_000_000))
    assert lag.min() > 0 and lag.max() < F_CPU // info["tick_hz"]


def test_info_reports_the_emulated_product_ids(board):
    plan = motion.plan("straight", _rig_for(3), lead_us=LEAD_US)
    rp = rigproc.run_batch(plan, stop_us=LEAD_US, pids={1: (0x31, 0x00), 2: (0x30, 0x42)},
                           board=board.name)
    info = _decode(rp)[0]
    assert info.type is MsgType.INFO
    assert [(s["product_id1"], s["product_id2"]) for s in info.fields["sensors"]] == [
        (0x30, 0x70), (0x31, 0x00), (0x30, 0x42)]


def test_overflow_is_flagged_and_the_saturated_deltas_still_add_up(board):
    rp = _run(board, 1, trajectory="straight", run_us=800_000, length_mm=1000.0,
              speed_mm_s=4000.0)
    samples = _samples(_decode(rp))
    truth = rp.truth()
    for e in samples:
        np.testing.assert_array_equal(_counts(e), truth.reported[truth.at(e.fields["t_us"])])
    assert any(_status(e)[0] & 0x0C for e in samples)  # DXOVF / DYOVF seen
    assert np.abs(truth.fed[-1]).sum() > np.abs(truth.reported[-1]).sum()  # the chip lost some


def test_unplugged_sensor_is_flagged_within_the_bound_and_resumes_without_a_jump(board):
    t0_s, t1_s = 0.2, 0.35
    rp = _run(board, 3, trajectory="inverted_l", run_us=1_200_000, speed_mm_s=300.0,
              faults=[Fault(1, FaultKind.UNPLUGGED, t0_s, t1_s)])
    samples = _samples(_decode(rp))
    truth = rp.truth()
    unplug_us = LEAD_US + int(t0_s * 1e6)
    plug_us = LEAD_US + int(t1_s * 1e6)
    faulted = [e for e in samples if _status(e)[1] & 0x10]
    assert faulted and faulted[0].fields["t_us"] - unplug_us <= FAULT_BOUND_US
    assert faulted[0].fields["t_us"] >= unplug_us
    held = _counts(faulted[0])[1]
    for e in faulted:
        np.testing.assert_array_equal(_counts(e)[1], held)  # counts held while in FAULT
    reinit = [e for e in samples if _status(e)[1] & 0x20 and e.fields["t_us"] > plug_us]
    assert reinit, "sensor 1 was not re-initialised after it came back"
    r = reinit[0]
    k0 = truth.at(r.fields["t_us"])
    np.testing.assert_array_equal(_counts(r)[1], held)  # no jump at the re-init
    after = [e for e in samples if e.fields["t_us"] > r.fields["t_us"]]
    assert len(after) > 200
    for e in after:
        k = truth.at(e.fields["t_us"])
        assert _status(e)[1] & 0x11 == 0x01
        np.testing.assert_array_equal(_counts(e)[1] - held,
                                      truth.reported[k, 1] - truth.reported[k0, 1])
    moved = truth.reported[-1, 1] - truth.reported[k0, 1]
    assert np.abs(moved).max() > 100  # it resumed counting real motion
    for e in samples:  # the other sensors never noticed
        k = truth.at(e.fields["t_us"])
        np.testing.assert_array_equal(_counts(e)[[0, 2]], truth.reported[k, [0, 2]])


@pytest.mark.parametrize("timing", [0, 1])  # MP_RESYNC_TIMING: short, the vendor's long one
def test_one_sclk_per_sensor_resyncs_a_garbage_sensor_at_no_cost_to_the_others(board, timing):
    # One SCLK per sensor (MP_WIRING 2, INFO wiring 2): sensor 1 answers 0x00 to every read (a
    # line stuck low: garbage), so it is resynced at once, then at its backoff, and sensor 2 is
    # unplugged and plugged back in between. A resync holds only sensor 1's clock (the long
    # one: 10 ms low, 40 ms high), so the others are read on every tick (spec S6.1.8): no
    # SKIPPED tick, read-to-read <= 1.1 ms seen by the chips, counts exact at every frame.
    rp = _run(board, 3, run_us=1_200_000, pids={1: (0x00, 0x00)}, wiring="per_sensor",
              build_flags=[f"-DMP_RESYNC_TIMING={timing}"], speed_mm_s=300.0,
              faults=[Fault(2, FaultKind.UNPLUGGED, 0.3, 0.5)])
    events = _decode(rp)
    assert events[0].type is MsgType.INFO and events[0].fields["wiring"] == 2
    samples = _samples(events)
    truth = rp.truth()
    assert len(samples) > 1000
    for e in samples:
        k = truth.at(e.fields["t_us"])
        st = _status(e)
        assert not any(s & 0x80 for s in st), e.fields  # SKIPPED never set
        assert st[1] & 0x11 == 0x10  # garbage all along: FAULT
        np.testing.assert_array_equal(_counts(e)[0], truth.reported[k, 0])
        np.testing.assert_array_equal(_counts(e)[1], [0, 0])
    assert rp.stats["latch_gap_ns_max_0"] <= 1_100_000
    # sensor 2: FAULT while unplugged, then OK again within 20 ms of the plug, no jump, exact
    plug_us = LEAD_US + 500_000
    reinit = [e for e in samples if _status(e)[2] & 0x20]
    assert len(reinit) == 1 and reinit[0].fields["t_us"] - plug_us <= 20_000
    k0 = truth.at(reinit[0].fields["t_us"])
    held = _counts(reinit[0])[2]
    for e in samples:
        if e.fields["t_us"] > reinit[0].fields["t_us"]:
            k = truth.at(e.fields["t_us"])
            np.testing.assert_array_equal(_counts(e)[2] - held,
                                          truth.reported[k, 2] - truth.reported[k0, 2])
    assert rp.stats["thold_violations"] == rp.stats["recovery_violations"] == 0


def test_missing_sensor_at_boot_does_not_stop_the_others(board):
    rp = _run(board, 3, run_us=600_000, missing=[2])
    events = _decode(rp)
    assert [s["product_id1"] for s in events[0].fields["sensors"]] == [0x30, 0x30, 0xFF]  # S6.2, 1.3
    samples = _samples(events)
    truth = rp.truth()
    assert len(samples) > 500
    for e in samples:
        assert [s & 0x11 for s in _status(e)] == [0x01, 0x01, 0x10]
        k = truth.at(e.fields["t_us"])
        np.testing.assert_array_equal(_counts(e)[:2], truth.reported[k, :2])
        assert list(_counts(e)[2]) == [0, 0]


def test_a_run_is_deterministic(board):
    plan = motion.plan("zigzag", _rig_for(3), seed=3, lead_us=LEAD_US,
                       noise=NoiseModel(rel_sigma=0.05))
    a = rigproc.run_batch(plan, stop_us=LEAD_US + 200_000, board=board.name)
    b = rigproc.run_batch(plan, stop_us=LEAD_US + 200_000, board=board.name)
    assert a.uart == b.uart and len(a.uart) > 5000


def test_frozen_and_poor_quality_sensors_as_scheduled(board):
    rp = _run(board, 3, trajectory="inverted_l", run_us=900_000, speed_mm_s=300.0,
              faults=[Fault(0, FaultKind.FROZEN, 0.2, 0.5),
                      Fault(2, FaultKind.POOR_QUALITY, 0.2, 0.5, quality=6)])
    samples = _samples(_decode(rp))
    truth = rp.truth()
    during = [e for e in samples
              if LEAD_US + 250_000 <= e.fields["t_us"] < LEAD_US + 500_000]
    assert len(during) > 200
    frozen = np.array([_counts(e)[0] for e in during])
    moving = np.array([_counts(e)[1] for e in during])
    assert (frozen == frozen[0]).all() and np.abs(moving[-1] - moving[0]).max() > 50
    assert all(_status(e)[0] & 0x11 == 0x01 for e in during)  # a frozen chip answers: OK
    assert {e.fields["sensors"][2]["quality"] for e in during} == {6}
    after = [e for e in samples if e.fields["t_us"] > LEAD_US + 520_000]
    assert {e.fields["sensors"][2]["quality"] for e in after} == {100}
    for e in samples:
        np.testing.assert_array_equal(_counts(e), truth.reported[truth.at(e.fields["t_us"])])


def test_mcu_only_reset_streams_again_within_10ms_and_keeps_the_chips_motion(board):
    # An external reset mid-run (the sensors stay powered): the firmware skips the 320 ms
    # power-up wait, resyncs once, and does not read the chips' motion before its first
    # SAMPLE, so the new life's counts pick up every count the chips latched after the
    # previous life's last read (spec S6.1.3).
    reboot_us = LEAD_US + 300_000
    plan = motion.plan("straight", _rig_for(3), seed=7, lead_us=LEAD_US,
                       reboot_at_us=[reboot_us], speed_mm_s=300.0, length_mm=400.0)
    rp = rigproc.run_batch(plan, stop_us=reboot_us + 100_000, board=board.name)
    events = _decode(rp)
    truth = rp.truth()
    infos = [i for i, e in enumerate(events) if e.ok and e.type is MsgType.INFO]
    assert len(infos) == 2
    cause = events[infos[1]].fields["reset_cause"]
    assert cause & 0x02 and not cause & 0x05  # external, not power-on / brown-out
    after = _samples(events[infos[1]:])
    first = after[0]
    assert first.fields["seq"] == 0
    k_first = truth.at(first.fields["t_us"], resets=1)
    reboot_cycle = next(e.cycle for e in rp.events if e.kind == 4)
    assert truth.cycle[k_first] - reboot_cycle <= 10 * F_CPU // 1000  # first SAMPLE <= 10 ms
    k_last = int(np.flatnonzero(truth.resets == 0)[-1])  # the previous life's last tick
    moved = truth.reported[k_first] - truth.reported[k_last]
    assert np.abs(moved).max() > 0  # the chips held motion across the reset
    for e in after:
        k = truth.at(e.fields["t_us"], resets=1)
        np.testing.assert_array_equal(_counts(e), truth.reported[k] - truth.reported[k_last])
        assert all(s & 0x11 == 0x01 for s in _status(e))
    assert rp.stats["thold_violations"] == rp.stats["recovery_violations"] == 0


def test_power_on_keeps_the_datasheet_wait(board):
    rp = _run(board, 3, run_us=0)
    boot = next(e for e in rp.events if e.kind == 16)  # EV_BOOT: device time 0
    info_at = 0
    truth = rp.truth()
    events = _decode(rp)
    first = _samples(events)[0]
    k = truth.at(first.fields["t_us"])
    info_at = truth.cycle[k] - boot.cycle
    assert info_at >= 320 * F_CPU // 1000  # tSIWTT from sleep (fct3065.md), not skipped
