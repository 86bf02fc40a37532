"""Kinematic simulator: trajectories' ground truth and the documented sensor model."""

import numpy as np
import pytest

from mousepose import kinesim
from mousepose.kinesim import Fault, FaultKind, NoiseModel
from mousepose.kinesim.sensors import COUNT_LIMIT
from mousepose.pose import Rig
from mousepose.io.rigfile import load_rig


@pytest.fixture(scope="module")
def paper3():
    return load_rig("paper3")


@pytest.mark.parametrize("name, end_xy, end_yaw_deg", [
    ("inverted_l", (300.0, -300.0), -90.0),
    ("semicircle", (0.0, 400.0), 180.0),
    ("zigzag", (4 * 200 * np.cos(np.radians(45)), 0.0), -45.0),
])
def test_paper_trajectories_end_where_the_paper_says(name, end_xy, end_yaw_deg):
    xy, yaw = kinesim.make(name).ground_truth()
    np.testing.assert_allclose(xy[0], 0, atol=1e-12)
    np.testing.assert_allclose(xy[-1], end_xy, atol=1e-6)
    assert np.degrees(yaw[-1]) == pytest.approx(end_yaw_deg, abs=1e-9)


def test_semicircle_keeps_its_radius():
    xy, _ = kinesim.make("semicircle").ground_truth()
    r = np.linalg.norm(xy - [0.0, 200.0], axis=1)
    np.testing.assert_allclose(r, 200.0, atol=1e-6)


def test_pivot_keeps_the_pivot_sensor_in_place(paper3):
    tr = kinesim.make("pivot", about_mm=tuple(paper3.positions_mm[0]))
    xy, yaw = tr.ground_truth()
    turning = np.abs(yaw - yaw[-1]) > 1e-9  # before the final straight
    p = paper3.positions_mm[0]
    c, s = np.cos(yaw), np.sin(yaw)
    world = xy + np.column_stack([c * p[0] - s * p[1], s * p[0] + c * p[1]])
    np.testing.assert_allclose(world[turning], np.broadcast_to(p, world[turning].shape), atol=1e-6)
    assert np.degrees(yaw[-1]) == pytest.approx(-180.0)


def test_random_drive_is_nonholonomic_and_seeded():
    a = kinesim.make("random", duration_s=5.0, seed=3)
    b = kinesim.make("random", duration_s=5.0, seed=3)
    np.testing.assert_array_equal(a.twists_sub, b.twists_sub)
    assert np.all(a.twists_sub[:, 1] == 0)
    assert np.linalg.norm(a.ground_truth()[0][-1]) > 100


def test_unknown_trajectory_is_a_clear_error():
    with pytest.raises(kinesim.TrajectoryError, match="unknown trajectory 'loop'"):
        kinesim.make("loop")


def test_noise_off_counts_are_the_carried_remainder_rounding_of_the_model(paper3):
    tr = kinesim.make("semicircle")
    run = kinesim.simulate(paper3, tr, NoiseModel.off())
    from mousepose.pose.rig import sensor_displacements_mm

    u = sensor_displacements_mm(paper3.positions_mm, tr.read_twists())
    c = np.einsum("nij,rnj->rni", paper3.body_to_counts_matrices(), u)
    cum = np.cumsum(np.stack([run.dx_counts, run.dy_counts], axis=2), axis=0)
    # never more than half a count behind the true cumulative motion
    assert np.max(np.abs(cum - np.cumsum(c, axis=0))) <= 0.5 + 1e-9
    assert not run.overflow.any() and run.ok.all()


def test_mirror_and_mount_angle_follow_the_rig_convention():
    rig = Rig(cpi=1000, positions_mm=[[0.0, 0.0]], angles_rad=[-np.pi / 2], flip_y=[True], scale=[1.0])
    run = kinesim.simulate(rig, kinesim.make("straight", length_mm=254.0), NoiseModel.off())
    # a mouse-mounted chip (x right, y backwards) pushed forward: chip y negative... flipped:
    # R(+90deg) u = (0, L) in sensor axes, then y negated -> dy = -10000 counts for 254 mm
    assert run.dx_counts.sum() == 0
    assert run.dy_counts.sum() == -10000


def test_saturation_sets_overflow_and_loses_the_excess():
    rig = Rig(cpi=1000, positions_mm=[[0.0, 0.0]], angles_rad=[0.0], flip_y=[False], scale=[1.0])
    tr = kinesim.make("straight", length_mm=2000.0, speed_mm_s=5000.0)  # 5 m/s > 3.2 m/s
    run = kinesim.simulate(rig, tr, NoiseModel.off())
    assert run.dx_overflow.any()
    assert np.abs(run.dx_counts).max() == COUNT_LIMIT
    assert run.dx_counts.sum() < 2000 / 0.0254 - 100  # motion was lost
    assert run.motion_counts[..., 0].sum() == pytest.approx(2000 / 0.0254, abs=1)
    assert run.faulty[run.dx_overflow[:, 0], 0].all()


def test_fault_schedule(paper3):
    tr = kinesim.make("inverted_l")
    faults = [Fault(0, FaultKind.UNPLUGGED, 1.0, 2.0), Fault(1, FaultKind.FROZEN, 3.0, 4.0),
              Fault(2, FaultKind.POOR_QUALITY, 5.0, 6.0, quality=5)]
    run = kinesim.simulate(paper3, tr, faults=faults, seed=1)
    t = run.t_us * 1e-6
    un = (t >= 1.0) & (t < 2.0)
    assert not run.ok[un, 0].any() and run.ok[~un, 0].all()
    assert (run.dx_counts[un, 0] == 0).all() and (run.quality[un, 0] == 0).all()
    fr = (t >= 3.0) & (t < 4.0)
    assert run.ok[fr, 1].all() and (run.dx_counts[fr, 1] == 0).all() and (run.dy_counts[fr, 1] == 0).all()
    pq = (t >= 5.0) & (t < 6.0)
    assert (run.quality[pq, 2] == 5).all() and (run.quality[~pq & ~un, 2] > 80).all()
    np.testing.assert_array_equal(run.faulty[:, 0], un)
    with pytest.raises(kinesim.SensorModelError, match="sensor 5"):
        kinesim.simulate(paper3, tr, faults=[Fault(5, FaultKind.FROZEN, 0, 1)])


def test_noise_is_proportional_to_motion_and_seeded(paper3):
    tr = kinesim.make("straight", length_mm=500.0)
    a = kinesim.simulate(paper3, tr, seed=4)
    b = kinesim.simulate(paper3, tr, seed=4)
    np.testing.assert_array_equal(a.dx_counts, b.dx_counts)
    still = np.all(np.abs(tr.read_twists()) == 0, axis=1)
    assert np.all(a.dx_counts[still] == 0) and np.all(a.dy_counts[still] == 0)
    off = kinesim.simulate(paper3, tr, NoiseModel.off())
    assert not np.array_equal(a.dy_counts, off.dy_counts)
