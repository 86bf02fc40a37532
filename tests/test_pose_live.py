"""Live (frame-at-a-time) estimator: same poses as the batch path without faults, independent
of chunking, and it excludes a faulty sensor causally."""

import numpy as np
import pytest

from mousepose import kinesim
from mousepose.kinesim import Fault, FaultKind
from mousepose.pose import EstimatorOptions, FrameFlag, Reads, SensorState, estimate
from mousepose.pose.live import LiveEstimator
from mousepose.io.rigfile import load_rig


def chunks(reads: Reads, sizes):
    i = 0
    for k in sizes:
        sl = slice(i, min(i + k, reads.n_reads))
        if sl.start >= reads.n_reads:
            return
        yield Reads(t_us=reads.t_us[sl], dx_counts=reads.dx_counts[sl], dy_counts=reads.dy_counts[sl],
                    ok=reads.ok[sl], overflow=reads.overflow[sl], quality=reads.quality[sl])
        i = sl.stop


def feed_all(rig, reads, sizes):
    live = LiveEstimator(rig)
    parts = [live.feed(c) for c in chunks(reads, sizes)]
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    return {k: cat(k) for k in ("xy_mm", "yaw_rad", "sensor_state", "flags", "twist_cov")}


@pytest.fixture(scope="module")
def faulty_run():
    rig = load_rig("rect4")
    tr = kinesim.make("inverted_l")
    run = kinesim.simulate(rig, tr, faults=[Fault(3, FaultKind.FROZEN, 1.0, 3.0),
                                            Fault(1, FaultKind.UNPLUGGED, 6.0, 6.5)], seed=1)
    return rig, tr, run


def test_live_equals_batch_without_faults():
    rig = load_rig("paper3")
    run = kinesim.simulate(rig, kinesim.make("semicircle", radius_mm=100.0), seed=3)
    b = estimate(rig, run.reads())
    live = feed_all(rig, run.reads(), [1] * 300 + [7] * 100 + [10**6])
    np.testing.assert_allclose(live["xy_mm"], b.xy_mm, atol=1e-9)
    np.testing.assert_allclose(live["yaw_rad"], b.yaw_rad, atol=1e-12)
    np.testing.assert_array_equal(live["sensor_state"], b.sensor_state)
    np.testing.assert_allclose(live["twist_cov"], b.twist_cov, rtol=1e-9, atol=1e-15)


def test_chunking_does_not_change_the_result(faulty_run):
    rig, _, run = faulty_run
    rng = np.random.default_rng(0)
    one = feed_all(rig, run.reads(), [1] * run.t_us.size)
    many = feed_all(rig, run.reads(), rng.integers(1, 400, size=run.t_us.size))
    for k in one:
        np.testing.assert_allclose(many[k], one[k], atol=1e-9)


def test_live_excludes_a_frozen_sensor_and_stays_near_the_ideal(faulty_run):
    rig, tr, run = faulty_run
    live = LiveEstimator(rig).feed(run.reads())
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


def _rows(reads: Reads, sl) -> Reads:
    """Reads ``sl`` of ``reads``, every field."""
    return Reads(**{k: None if v is None else v[sl] for k, v in vars(reads).items()})


def _with_unseen_intervals(rig):
    """A semicircle's reads where the device saw nothing for 300 ms before read 400 (a reboot's
    window: UNOBSERVED) and where reads 800..4799 were lost, their counts bridged by read 800
    (a 4 s line cut: GAP_BRIDGED)."""
    r = kinesim.simulate(rig, kinesim.make("semicircle", radius_mm=300.0), seed=3).reads()
    F = r.n_reads
    t = r.t_us.copy()
    t[400:] += 300_000
    dx, dy = r.dx_counts.copy(), r.dy_counts.copy()
    dx[4800], dy[4800] = dx[800:4801].sum(axis=0), dy[800:4801].sum(axis=0)
    keep = np.r_[0:800, 4800:F]
    unobserved = np.zeros(F, bool)
    unobserved[400] = True
    bridged = np.zeros(F, bool)
    bridged[4800] = True
    return _rows(Reads(t_us=t, dx_counts=dx, dy_counts=dy, ok=r.ok, overflow=r.overflow,
                       quality=r.quality, gap_bridged=bridged, unobserved=unobserved), keep)


def test_unseen_intervals_grow_the_covariance_however_the_reads_arrive():
    rig = load_rig("paper3")
    reads = _with_unseen_intervals(rig)
    opts = EstimatorOptions()
    b = estimate(rig, reads, opts)
    # the daemon's way: the reboot's first read and the bridging read each start a batch
    live = LiveEstimator(rig, opts)
    parts = [live.feed(_rows(reads, sl)) for sl in (slice(0, 400), slice(400, 800), slice(800, None))]
    cov = np.concatenate([p.twist_cov for p in parts])
    np.testing.assert_allclose(cov, b.twist_cov, rtol=1e-9, atol=1e-15)
    # the reboot window: as if the robot moved at up to 300 mm/s, 3 rad/s while nobody looked
    assert cov[400, 0, 0] >= (opts.unobserved_speed_mm_s * 0.301) ** 2
    assert cov[400, 2, 2] >= (opts.unobserved_rate_rad_s * 0.301) ** 2
    # the cut: the counts give the 4 s of motion and its rotation, not the path's shape
    k = 800
    path_mm = np.hypot(*b.twists[k, :2])
    assert path_mm > 100 and b.flags[k] & FrameFlag.GAP_BRIDGED
    import dataclasses
    seen = estimate(rig, dataclasses.replace(reads, gap_bridged=None), opts).twist_cov[k]
    np.testing.assert_allclose(np.diag(cov[k]) - np.diag(seen),
                               [(path_mm * np.pi / 2) ** 2] * 2 + [0.0], rtol=1e-9, atol=1e-12)
    ordinary = np.delete(np.arange(cov.shape[0]), [400, k])
    assert np.max(cov[ordinary, 0, 0]) < 1e-2
