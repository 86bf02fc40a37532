"""The live path (SAMPLE frames -> ``SampleReads`` -> ``LiveEstimator``, as the daemon runs it)
gives the batch path's reads and pose, however the frames arrive."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mousepose import kinesim
from mousepose.protocol import reads_from_batch
from mousepose.pose.live import LiveEstimator
from mousepose.pose import estimate
from mousepose.protocol import ST_OK, ST_QFRESH, SampleReads, decode_samples
from mousepose.bench.pose import synth_capture
from mousepose.io.rigfile import load_rig


def _frames(run):
    cx = np.cumsum(run.dx_counts, axis=0)
    cy = np.cumsum(run.dy_counts, axis=0)
    for k in range(run.t_us.size):
        yield int(run.t_us[k]), [
            {"status": (ST_OK | ST_QFRESH) if run.ok[k, i] else 0, "x_counts": int(cx[k, i]),
             "y_counts": int(cy[k, i]), "quality": int(run.quality[k, i])}
            for i in range(cx.shape[1])]


class LivePose:
    """The daemon's composition: frames in, one step per read out."""

    def __init__(self, rig):
        self.reads = SampleReads(rig.n_sensors)
        self.estimator = LiveEstimator(rig)

    def add(self, t_us, sensors):
        self.reads.add(t_us, sensors)

    def rebase(self, counts_zero):
        self.reads.rebase(counts_zero)

    def step(self):
        return self.estimator.steps(self.reads.take())


@pytest.fixture(scope="module")
def run():
    rig = load_rig("paper3")
    return rig, kinesim.simulate(rig, kinesim.make("inverted_l"), seed=4)


@settings(max_examples=4, deadline=None)
@given(st.integers(1, 60))
def test_live_pose_matches_batch_replay_for_any_batch_size(run, batch):
    rig, sim = run
    ref = estimate(rig, reads_from_batch(decode_samples(synth_capture(sim))))
    live = LivePose(rig)

    steps = []
    for k, (t_us, sensors) in enumerate(_frames(sim)):
        live.add(t_us, sensors)
        if k % batch == 0:
            steps += live.step()
    steps += live.step()

    xy = np.array([s.xy_mm for s in steps])
    # frame 0 is the baseline in both (a read of zero motion); compare the poses after each
    assert np.abs(xy - ref.xy_mm).max() < 0.5
    assert abs(steps[-1].yaw_rad - ref.yaw_rad[-1]) < 1e-3


def test_reboot_keeps_the_pose_and_restarts_counts_from_zero(run):
    rig, _ = run
    live = LivePose(rig)
    moving = lambda c: [{"status": ST_OK, "x_counts": c, "y_counts": 0, "quality": 0}] * 3  # noqa: E731
    for k in range(5):
        live.add(k * 1000, moving(100 * k))
    before = live.step()[-1].xy_mm.copy()

    live.rebase(counts_zero=True)
    live.add(10_000, moving(100))   # 100 counts since the reboot
    after = live.step()

    assert len(after) == 1
    gained = np.linalg.norm(after[0].xy_mm - before)
    assert gained == pytest.approx(100 * 25.4 / rig.cpi / rig.scale[0], rel=0.05)


@settings(max_examples=20, deadline=None)
@given(st.lists(st.integers(1, 40), min_size=1, max_size=30))
def test_incremental_reads_equal_the_batch_reads_for_any_chunking(run, cuts):
    rig, sim = run
    ref = reads_from_batch(decode_samples(synth_capture(sim)))
    inc = SampleReads(rig.n_sensors)
    got, k = [], 0
    frames = list(_frames(sim))
    for size in cuts * (len(frames) // sum(cuts) + 1):
        for t_us, sensors in frames[k:k + size]:
            inc.add(t_us, sensors)
        got.append(inc.take())
        k += size
        if k >= len(frames):
            break

    dx = np.concatenate([r.dx_counts for r in got])
    ok = np.concatenate([r.ok for r in got])
    q = np.concatenate([r.quality for r in got if r.quality is not None])
    # every frame gives the same read, the first (the baseline) one of zero motion in both
    np.testing.assert_array_equal(dx, ref.dx_counts)
    np.testing.assert_array_equal(ok, ref.ok)
    np.testing.assert_array_equal(q, ref.quality)
