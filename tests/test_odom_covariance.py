"""/odom's twist covariance has a floor from the counts' quantisation: never 0, not even while the
robot stands still (an EKF would take a zero as an exact measurement), and the floor is what
whole counts really leave unresolved (a Monte Carlo of the remainders agrees with it)."""

import numpy as np
import pytest

from mousepose.daemon.outputs import Odometry, quantisation_floor
from mousepose.io.rigfile import load_rig
from mousepose.pose import Estimate
from mousepose.pose.rig import rigid_matrix


def _still_estimate(F: int, n: int = 3) -> Estimate:
    return Estimate(t_us=np.arange(F) * 1000, twists=np.zeros((F, 3)), xy_mm=np.zeros((F, 2)),
                    yaw_rad=np.zeros(F), sensor_state=np.zeros((F, n), np.uint8),
                    flags=np.zeros(F, np.uint8), twist_cov=np.zeros((F, 3, 3)),
                    residual_mm=np.zeros((F, n)), n_used=np.full(F, n))


@pytest.mark.parametrize("rig_name", ["paper3", "rect4", "ring8"])
def test_standing_still_the_twist_covariance_is_the_floor_and_the_pose_does_not_grow(rig_name):
    rig = load_rig(rig_name)
    est = _still_estimate(100, rig.n_sensors)
    odo = Odometry(rig)

    rows = odo.rows(est, est.t_us, np.ones(100, bool), [0, 20, 40])

    for r, dt in zip(rows[1:], (0.02, 0.02)):
        np.testing.assert_allclose(r.twist_cov, quantisation_floor(rig) / dt**2, rtol=1e-12)
        assert np.all(np.linalg.eigvalsh(r.twist_cov) > 0)
        np.testing.assert_array_equal(r.pose_cov, np.zeros((3, 3)))


def test_paper3_floor_at_50_hz_in_the_units_of_a_ros_message():
    sd = np.sqrt(np.diag(quantisation_floor(load_rig("paper3")))) / 0.02

    np.testing.assert_allclose(sd, [0.30e-3, 0.33e-3, 0.0036], rtol=0.02)   # m/s, m/s, rad/s


def test_the_floor_is_the_spread_whole_counts_leave_over_an_interval():
    """Sensor points move by a random rigid motion from random sub-count starting offsets; the
    counts seen are differences of floor()ed cumulative positions; the rigid fit of those
    differences scatters about the truth with the floor's covariance."""
    rig = load_rig("paper3")
    q = 1.0 / rig.counts_per_mm                              # mm per count, per sensor
    a = rigid_matrix(rig.positions_mm)
    rng = np.random.default_rng(3)
    T = 40_000
    xi = rng.normal(0.0, [2.0, 2.0, 0.02], size=(T, 3))     # mm, mm, rad over the interval
    moved = (a @ xi.T).T                                     # (T, 2N) x, y of each point
    qq = np.repeat(q, 2)
    start = rng.random((T, a.shape[0])) * qq
    counts = np.floor((start + moved) / qq) - np.floor(start / qq)
    fit = np.linalg.lstsq(a.T @ a, a.T @ (counts * qq).T, rcond=None)[0].T   # equal weights
    err = fit - xi
    err[:, :2] *= 1e-3                                       # to m

    floor = quantisation_floor(rig)
    sd = np.sqrt(np.diag(floor))
    np.testing.assert_allclose(np.cov(err.T) / np.outer(sd, sd), floor / np.outer(sd, sd), atol=0.03)


def test_without_a_rig_there_is_no_floor_and_an_undetermined_rig_is_unmeasured():
    from mousepose.ros2.common import UNMEASURED_VARIANCE

    assert not Odometry().floor.any()
    one = load_rig("paper3").subset([0])
    np.testing.assert_array_equal(quantisation_floor(one), np.eye(3) * UNMEASURED_VARIANCE)
