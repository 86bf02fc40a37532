"""Live (frame-at-a-time) estimator: same poses as the batch path without faults, and it
excludes a faulty sensor causally."""

import numpy as np

from mousepose import kinesim
from mousepose.kinesim import Fault, FaultKind
from mousepose.pose import EstimatorOptions, SensorState, estimate
from mousepose.pose.live import LiveEstimator
from mousepose.rig import load_rig


def test_live_equals_batch_without_faults():
    rig = load_rig("paper3")
    run = kinesim.simulate(rig, kinesim.make("semicircle", radius_mm=100.0), seed=3)
    b = estimate(rig, run.reads())
    live = LiveEstimator(rig).run(run.reads())
    np.testing.assert_allclose(live.xy_mm, b.xy_mm, atol=1e-9)
    np.testing.assert_allclose(live.yaw_rad, b.yaw_rad, atol=1e-12)
    np.testing.assert_array_equal(live.sensor_state, b.sensor_state)
    np.testing.assert_allclose(live.twist_cov, b.twist_cov, rtol=1e-9, atol=1e-15)


def test_live_excludes_a_frozen_sensor_and_stays_near_the_ideal():
    rig = load_rig("rect4")
    tr = kinesim.make("inverted_l")
    run = kinesim.simulate(rig, tr, faults=[Fault(3, FaultKind.FROZEN, 1.0, 3.0)], seed=1)
    live = LiveEstimator(rig).run(run.reads())
    moving = np.linalg.norm(tr.read_twists()[:, :2], axis=1) > 0.05
    during = run.faulty[:, 3] & moving
    assert np.mean(live.sensor_state[during, 3] == SensorState.INCONSISTENT) > 0.95
    ideal = estimate(rig, run.reads(), EstimatorOptions(robust=False), exclude=run.faulty)
    err = lambda e: np.sqrt(np.mean(np.sum((e.xy_mm - run.gt_xy_mm) ** 2, axis=1)))  # noqa: E731
    assert err(live) < 1.5 * err(ideal) + 0.2


def test_live_reentry_and_reset():
    rig = load_rig("paper3")
    est = LiveEstimator(rig)
    est.step([5, 5, 5], [0, 0, 0], ok=[True, False, True])
    s = est.step([5, 5, 5], [0, 0, 0], ok=[True, True, True])
    assert s.sensor_state[1] == SensorState.REENTRY
    est.reset()
    assert est.yaw_rad == 0.0 and not est.xy_mm.any()
