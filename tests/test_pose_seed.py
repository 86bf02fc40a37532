"""The seed paper's model (eq. 1-6), kept for comparison: checked against the equations
written out by hand, and against motions where its approximations are exact."""

import math

import numpy as np

from mousepose.pose import Rig
from mousepose.pose.seed import seed_estimate
from mousepose.pose.rig import sensor_displacements_mm


def pair_rig():
    # the paper's figure 2: two sensors a distance D apart across the forward axis,
    # chips aligned with the body (no mount angle, no mirror)
    return Rig(cpi=1000, positions_mm=[[0.0, 50.0], [0.0, -50.0]], angles_rad=[0.0, 0.0],
               flip_y=[False, False], scale=[1.0, 1.0])


def test_matches_equations_1_to_6_written_out():
    rig = pair_rig()
    rng = np.random.default_rng(0)
    tw = rng.normal(size=(200, 3)) * [0.3, 0.05, 0.003]
    u = sensor_displacements_mm(rig.positions_mm, tw)
    c = u * rig.counts_per_mm[0]
    xy, yaw, _ = seed_estimate(rig, c[..., 0], c[..., 1])
    D = 100.0
    x = y = th = 0.0
    for k in range(200):
        # the paper's y is our x (forward) and its x is our -y; write it in our axes:
        d1, d2 = u[k, 1], u[k, 0]  # sensor 1 on the right (y = -50), sensor 2 on the left
        dx_r = (d1[0] + d2[0]) / 2  # eq. 1
        dy_r = (d1[1] + d2[1]) / 2
        dth = 2 * math.atan((d1[0] - d2[0]) / (2 * D))  # eq. 3 across the baseline
        x, y = x + dx_r * math.cos(th) - dy_r * math.sin(th), y + dx_r * math.sin(th) + dy_r * math.cos(th)
        th += dth  # eq. 4, after eq. 5-6 used the previous heading
        assert abs(xy[k, 0] - x) < 1e-9 and abs(xy[k, 1] - y) < 1e-9 and abs(yaw[k] - th) < 1e-12


def test_exact_for_pure_translation_and_biased_for_big_rotation_steps():
    rig = pair_rig()
    tw = np.tile([1.0, 0.5, 0.0], (50, 1))
    c = sensor_displacements_mm(rig.positions_mm, tw) * rig.counts_per_mm[0]
    xy, yaw, _ = seed_estimate(rig, c[..., 0], c[..., 1])
    np.testing.assert_allclose(xy[-1], [50.0, 25.0], atol=1e-9)
    assert np.all(yaw == 0)
    # a 90 deg turn in 10 steps: eq. 3's arc approximation under-reads the angle
    tw = np.tile([0.0, 0.0, math.radians(9.0)], (10, 1))
    c = sensor_displacements_mm(rig.positions_mm, tw) * rig.counts_per_mm[0]
    _, yaw, _ = seed_estimate(rig, c[..., 0], c[..., 1])
    assert math.degrees(yaw[-1]) < 89.9
