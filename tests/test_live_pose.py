"""The live path gives the batch estimator's pose, frame by frame, however frames arrive."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mousepose import kinesim
from mousepose.commands.replay import reads_from_batch
from mousepose.live import LivePose
from mousepose.pose import estimate
from mousepose.protocol import ST_OK, ST_QFRESH, decode_samples
from mousepose.kinesim.bench import synth_capture
from mousepose.rig import load_rig


def _frames(run):
    cx = np.cumsum(run.dx_counts, axis=0)
    cy = np.cumsum(run.dy_counts, axis=0)
    for k in range(run.t_us.size):
        yield int(run.t_us[k]), [
            {"status": (ST_OK | ST_QFRESH) if run.ok[k, i] else 0, "x_counts": int(cx[k, i]),
             "y_counts": int(cy[k, i]), "quality": int(run.quality[k, i])}
            for i in range(cx.shape[1])]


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
    # frame 0 is the baseline in both; compare the poses after every later frame
    assert np.abs(xy - ref.xy_mm[1:]).max() < 0.5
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
