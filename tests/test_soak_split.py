"""The soak's pose split: the estimate as if its unobserved windows had been observed."""

import numpy as np

from mousepose.bench.soak import patched
from mousepose.io.tum import TumTrajectory
from mousepose.pose.se2 import integrate


def _path(twists, t_s):
    xy, yaw = integrate(np.asarray(twists, float))   # the pose after each read, from the origin
    return TumTrajectory(t_s=t_s, xy_mm=np.vstack([[0.0, 0.0], xy]), yaw_rad=np.r_[0.0, yaw])


def test_a_window_patched_with_the_truth_leaves_only_the_error_outside_it():
    # Fixture: 1 mm forward and 0.01 rad per read; the estimate missed the turn of read 50
    # (a window it did not observe) and is right everywhere else, so it drifts off after it
    t_s = np.arange(101) * 1e-3
    truth_tw = np.tile([1.0, 0.0, 0.01], (100, 1))
    est_tw = truth_tw.copy()
    est_tw[49] = [1.0, 0.0, 0.0]
    gt, est = _path(truth_tw, t_s), _path(est_tw, t_s)
    assert np.linalg.norm(est.xy_mm[-1] - gt.xy_mm[-1]) > 0.3

    # Act
    xy, yaw = patched(est.t_s, est.xy_mm, est.yaw_rad, gt, [(t_s[49], t_s[50])])

    # Assert
    assert np.allclose(xy, gt.xy_mm, atol=1e-9) and np.allclose(yaw, gt.yaw_rad, atol=1e-12)
