"""Sensor health state machine: each state reached for its reason, transitions reported once."""

from mousepose.daemon.health import Health, HealthMonitor, HealthThresholds
from mousepose.protocol import ST_DXOVF, ST_DYOVF, ST_FAULT, ST_MOTION, ST_OK, ST_QFRESH, ST_REINIT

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


# -- the batch update is the frame-at-a-time rules, exactly ------------------------------------

import numpy as np  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as hst  # noqa: E402

from mousepose.daemon.health import Transition  # noqa: E402


def _oracle(th, n, frames):
    """The health rules one frame at a time, written out plainly (the daemon's first version):
    what ``update_batch`` must reproduce for any batch."""
    tracks = [dict(state=Health.OK, reason="ok", until=-1, dreason="", still=0, reinits=0,
                   quality=0) for _ in range(n)]
    out = []
    for t, status, quality, excl in frames:
        moving = [bool(s & ST_MOTION) for s in status]
        for i, (trk, st) in enumerate(zip(tracks, status)):
            if st & ST_QFRESH:
                trk["quality"] = quality[i]
            if st & ST_REINIT:
                trk["reinits"] += 1
            if moving[i] or st & ST_FAULT:
                trk["still"] = 0
            elif sum(moving) - moving[i] >= 2:
                trk["still"] += 1
            cause = None
            if st & (ST_DXOVF | ST_DYOVF):
                cause = "overflow: motion beyond the chip's 8-bit range"
            elif not st & ST_OK and not st & ST_FAULT:
                cause = "read errors in this frame"
            elif st & ST_QFRESH and quality[i] < th.quality_min:
                cause = f"surface quality {quality[i]} < {th.quality_min}"
            elif excl[i]:
                cause = "estimator: inconsistent with the rigid-body fit of the others"
            if cause:
                trk["until"], trk["dreason"] = t + int(th.hold_ms * 1000), cause
            if st & ST_FAULT:
                new, reason = Health.MISSING, "device reports no answer / wrong product ID"
            elif trk["still"] >= th.frozen_frames:
                new, reason = Health.STALE, (f"frozen: no motion for {trk['still']} frames "
                                             "while the others move")
            elif t <= trk["until"]:
                new, reason = Health.DEGRADED, trk["dreason"]
            else:
                new, reason = Health.OK, ("re-initialised" if st & ST_REINIT else "ok")
            if new == trk["state"]:
                trk["reason"] = reason if new != Health.OK else trk["reason"]
            else:
                out.append(Transition(i, trk["state"], new, reason, t))
                trk["state"], trk["reason"] = new, reason
    return out, tracks


_bits = hst.sampled_from([ST_OK | ST_MOTION, ST_OK, ST_OK | ST_MOTION | ST_QFRESH, ST_FAULT,
                          ST_OK | ST_MOTION | ST_REINIT, ST_OK | ST_DXOVF, 0, ST_OK | ST_QFRESH])


@settings(max_examples=150, deadline=None)
@given(hst.lists(hst.tuples(hst.lists(_bits, min_size=3, max_size=3),
                            hst.lists(hst.integers(0, 40), min_size=3, max_size=3),
                            hst.lists(hst.booleans(), min_size=3, max_size=3)),
                 min_size=1, max_size=60),
       hst.lists(hst.integers(1, 25), min_size=1, max_size=8))
def test_batch_update_equals_the_rules_frame_by_frame(frames, cuts):
    th = HealthThresholds(quality_min=12, stale_ms=100, frozen_frames=4, hold_ms=3)
    frames = [(k * 1000, s, q, e) for k, (s, q, e) in enumerate(frames)]
    want, tracks = _oracle(th, 3, frames)

    mon = HealthMonitor(3, th)
    got, k = [], 0
    for size in cuts * len(frames):
        chunk = frames[k:k + size]
        if not chunk:
            break
        got += mon.update_batch(np.array([f[0] for f in chunk]), np.array([f[1] for f in chunk]),
                                np.array([f[2] for f in chunk]), np.array([f[3] for f in chunk]))
        k += size

    assert [(t.sensor, t.old, t.new, t.reason, t.t_us) for t in got] == \
        [(t.sensor, t.old, t.new, t.reason, t.t_us) for t in want]
    assert [(s.state, s.reason, s.still_frames, s.reinits, s.quality) for s in mon.sensors] == \
        [(d["state"], d["reason"], d["still"], d["reinits"], d["quality"]) for d in tracks]
