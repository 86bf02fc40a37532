"""Sensor health state machine: each state reached for its reason, transitions reported once."""

from mousepose.daemon.health import Health, HealthMonitor, HealthThresholds
from mousepose.protocol import ST_DXOVF, ST_FAULT, ST_MOTION, ST_OK, ST_QFRESH, ST_REINIT

MOVING = ST_OK | ST_MOTION
TH = HealthThresholds(quality_min=12, stale_ms=100, frozen_frames=5, hold_ms=10)


def _run(mon, frames, t0=0, dt_us=1000):
    out = []
    for k, status in enumerate(frames):
        out += mon.update(t0 + k * dt_us, status, [50] * len(status))
    return out


def test_fault_flag_makes_sensor_missing_then_reinit_brings_it_back():
    mon = HealthMonitor(3, TH)

    trs = _run(mon, [[MOVING] * 3, [MOVING, ST_FAULT, MOVING], [MOVING, ST_FAULT, MOVING],
                     [MOVING, MOVING | ST_REINIT, MOVING]])

    assert [(t.sensor, t.old, t.new) for t in trs] == [
        (1, Health.OK, Health.MISSING), (1, Health.MISSING, Health.OK)]
    assert "product ID" in trs[0].reason and trs[1].reason == "re-initialised"
    assert mon.sensors[1].reinits == 1


def test_frozen_sensor_goes_stale_while_others_move():
    mon = HealthMonitor(3, TH)

    trs = _run(mon, [[MOVING, ST_OK, MOVING]] * 6 + [[MOVING] * 3])

    assert [(t.sensor, t.new) for t in trs] == [(1, Health.STALE), (1, Health.OK)]
    assert "frozen" in trs[0].reason


def test_robot_standing_still_is_not_frozen():
    mon = HealthMonitor(3, TH)

    assert _run(mon, [[ST_OK] * 3] * 20) == []


def test_overflow_low_quality_and_estimator_exclusion_degrade_then_recover():
    mon = HealthMonitor(2, TH)

    trs = mon.update(0, [MOVING | ST_DXOVF, MOVING], [50, 50])
    trs += mon.update(20_000, [MOVING, MOVING | ST_QFRESH], [50, 3])
    trs += mon.update(40_000, [MOVING, MOVING], [50, 50], ["inconsistent with the others", None])
    trs += mon.update(80_000, [MOVING, MOVING], [50, 50])

    reasons = [(t.sensor, t.new, t.reason.split(":")[0]) for t in trs]
    assert reasons == [
        (0, Health.DEGRADED, "overflow"), (0, Health.OK, "ok"),
        (1, Health.DEGRADED, "surface quality 3 < 12"),
        (0, Health.DEGRADED, "estimator"), (1, Health.OK, "ok"), (0, Health.OK, "ok")]


def test_silent_stream_makes_every_sensor_stale():
    mon = HealthMonitor(2, TH)
    mon.update(0, [MOVING, MOVING], [50, 50])

    assert mon.check_silence(50_000) == []
    trs = mon.check_silence(150_000)

    assert [(t.sensor, t.new) for t in trs] == [(0, Health.STALE), (1, Health.STALE)]
    assert mon.check_silence(300_000) == []  # reported once


def test_frozen_sensor_stays_stale_while_the_robot_pauses():
    mon = HealthMonitor(3, TH)

    trs = _run(mon, [[MOVING, ST_OK, MOVING]] * 6 + [[ST_OK] * 3] * 3 + [[MOVING, ST_OK, MOVING]] * 3)

    assert [(t.sensor, t.new) for t in trs] == [(1, Health.STALE)]


def test_replugged_sensor_is_not_mistaken_for_a_frozen_one():
    mon = HealthMonitor(3, TH)

    trs = _run(mon, [[MOVING, ST_FAULT, MOVING]] * 8 + [[MOVING, MOVING | ST_REINIT, MOVING]])

    assert [(t.sensor, t.new) for t in trs] == [(1, Health.MISSING), (1, Health.OK)]
