"""Estimator: rigid-motion identities (hypothesis) and the robustness cases of the pose issue."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mousepose.pose import EstimatorOptions, FrameFlag, Reads, Rig, SensorState, estimate, se2
from mousepose.pose.rig import sensor_displacements_mm


def random_rig(seed: int, n: int, nonholonomic=False) -> Rig:
    rng = np.random.default_rng(seed)
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(-0.3, 0.3, n)
    rad = rng.uniform(40, 150, n)
    pos = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    return Rig(cpi=1000, positions_mm=pos, angles_rad=rng.uniform(-np.pi, np.pi, n),
               flip_y=rng.random(n) < 0.5, scale=rng.uniform(0.9, 1.1, n), nonholonomic=nonholonomic)


def exact_reads(rig: Rig, twists: np.ndarray, **kw) -> Reads:
    """Float counts of the measurement model with no quantisation or noise."""
    u = sensor_displacements_mm(rig.positions_mm, twists)
    c = np.einsum("nij,fnj->fni", rig.body_to_counts_matrices(), u)
    t = np.arange(len(twists), dtype=np.int64) * 1000
    return Reads(t_us=t, dx_counts=c[..., 0], dy_counts=c[..., 1], **kw)


def random_twists(seed: int, f: int, scale_mm=0.3, scale_rad=0.004) -> np.ndarray:
    rng = np.random.default_rng(seed)
    tw = rng.normal(size=(f, 3)) * [scale_mm, scale_mm, scale_rad]
    return tw


def se2_matrix(xy, yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.zeros(np.shape(yaw) + (3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1] = c, -s, s, c
    m[..., 0, 2], m[..., 1, 2], m[..., 2, 2] = xy[..., 0], xy[..., 1], 1.0
    return m


seeds = st.integers(0, 2**31 - 1)


@settings(max_examples=40, deadline=None)
@given(seed=seeds, n=st.integers(2, 8), kind=st.sampled_from(["translation", "rotation", "general"]))
def test_exact_for_piecewise_constant_twists_with_noise_off(seed, n, kind):
    rig = random_rig(seed, n)
    tw = random_twists(seed + 1, 50, scale_rad=0.05)
    if kind == "translation":
        tw[:, 2] = 0
    elif kind == "rotation":
        tw[:, :2] = 0
    est = estimate(rig, exact_reads(rig, tw))
    np.testing.assert_allclose(est.twists, tw, atol=1e-9)
    xy, yaw = se2.integrate(tw)
    np.testing.assert_allclose(est.xy_mm, xy, atol=1e-8)
    np.testing.assert_allclose(est.yaw_rad, yaw, atol=1e-10)
    assert not np.any(est.flags & (FrameFlag.HELD | FrameFlag.INCONSISTENT))


@settings(max_examples=30, deadline=None)
@given(seed=seeds, n=st.integers(2, 6), ox=st.floats(-200, 200), oy=st.floats(-200, 200))
def test_result_invariant_to_choice_of_body_origin(seed, n, ox, oy):
    """Moving the origin to body point o: the same motion seen as T' = O^-1 T O."""
    rig = random_rig(seed, n)
    tw = random_twists(seed, 40, scale_rad=0.03)
    reads = exact_reads(rig, tw)
    a = estimate(rig, reads)
    o = np.array([ox, oy])
    b = estimate(rig.replace(positions_mm=rig.positions_mm - o), reads)
    O = se2_matrix(o[None], np.zeros(1))[0]
    want = np.linalg.inv(O) @ se2_matrix(a.xy_mm, a.yaw_rad) @ O
    np.testing.assert_allclose(b.xy_mm, want[:, :2, 2], atol=1e-6)
    np.testing.assert_allclose(b.yaw_rad, a.yaw_rad, atol=1e-10)


@settings(max_examples=30, deadline=None)
@given(seed=seeds, n=st.integers(2, 6), phi=st.floats(-np.pi, np.pi))
def test_result_invariant_to_rotating_the_whole_rig(seed, n, phi):
    """Rotating sensor positions and mounts by phi about the origin (same counts): T' = P^-1 T P."""
    rig = random_rig(seed, n)
    reads = exact_reads(rig, random_twists(seed, 40, scale_rad=0.03))
    a = estimate(rig, reads)
    c, s = np.cos(phi), np.sin(phi)
    rot = rig.replace(positions_mm=rig.positions_mm @ np.array([[c, s], [-s, c]]),
                      angles_rad=rig.angles_rad + phi)
    b = estimate(rot, reads)
    P = se2_matrix(np.zeros((1, 2)), np.array([-phi]))[0]  # the new body axes: old turned by -phi
    want = np.linalg.inv(P) @ se2_matrix(a.xy_mm, a.yaw_rad) @ P
    np.testing.assert_allclose(b.xy_mm, want[:, :2, 2], atol=1e-6)
    np.testing.assert_allclose(b.yaw_rad, a.yaw_rad, atol=1e-10)


@settings(max_examples=50, deadline=None)
@given(seed=seeds, k=st.integers(1, 29))
def test_composition_of_steps(seed, k):
    tw = random_twists(seed, 30, scale_mm=5, scale_rad=0.5)
    xy, yaw = se2.integrate(tw)
    xy1, yaw1 = se2.integrate(tw[:k])
    xy2, yaw2 = se2.integrate(tw[k:], start_xy_mm=xy1[-1], start_yaw_rad=yaw1[-1])
    np.testing.assert_allclose(np.vstack([xy1, xy2]), xy, atol=1e-9)
    np.testing.assert_allclose(np.concatenate([yaw1, yaw2]), yaw, atol=1e-12)
    # the matrix product of exponentials is what integrate computes
    T = np.eye(3)
    for step in tw:
        sxy, syaw = se2.integrate(step[None])
        T = T @ se2_matrix(sxy, syaw)[0]
    np.testing.assert_allclose(T[:2, 2], xy[-1], atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(seed=seeds)
def test_log_inverts_exp(seed):
    tw = random_twists(seed, 20, scale_mm=10, scale_rad=1.0)
    tw[0, 2] = 0.0  # the series branch
    t = se2.exp_translation(tw)
    np.testing.assert_allclose(se2.log_step(t[:, 0], t[:, 1], tw[:, 2]), tw, atol=1e-9)


def test_not_ok_samples_are_excluded_and_the_rest_fit_exactly():
    rig = random_rig(3, 4)
    tw = random_twists(4, 200)
    reads = exact_reads(rig, tw)
    ok = np.ones((200, 4), bool)
    ok[50:120, 1] = False
    dx = reads.dx_counts.copy()
    dx[50:120, 1] = 9999.0  # garbage in not-ok samples must not matter
    est = estimate(rig, Reads(reads.t_us, dx, reads.dy_counts, ok=ok))
    assert np.all(est.sensor_state[50:120, 1] == SensorState.NOT_OK)
    assert est.sensor_state[120, 1] == SensorState.REENTRY
    np.testing.assert_allclose(est.twists, tw, atol=1e-9)


@pytest.mark.parametrize("n", [3, 4, 8])
@pytest.mark.parametrize("fault", ["frozen", "slipping"])
def test_wrong_sensor_is_detected_and_excluded(n, fault):
    rig = random_rig(10 + n, n)
    rng = np.random.default_rng(n)
    tw = np.tile([0.25, 0.05, 0.001], (600, 1)) + rng.normal(size=(600, 3)) * [0.02, 0.02, 0.0002]
    reads = exact_reads(rig, tw)
    bad = 1
    dx, dy = reads.dx_counts.copy(), reads.dy_counts.copy()
    f = 0.0 if fault == "frozen" else 0.6
    dx[200:400, bad] *= f
    dy[200:400, bad] *= f
    est = estimate(rig, Reads(reads.t_us, np.round(dx), np.round(dy)))
    excluded = est.sensor_state[:, bad] == SensorState.INCONSISTENT
    assert excluded[210:390].all()
    assert not np.any(est.sensor_state[:, [i for i in range(n) if i != bad]] == SensorState.INCONSISTENT)
    xy, yaw = se2.integrate(tw)
    assert np.max(np.linalg.norm(est.xy_mm - xy, axis=1)) < 1.0  # mm, quantisation only


def test_two_sensors_inconsistency_is_flagged_not_isolated():
    rig = random_rig(5, 2)
    tw = np.tile([0.3, 0.0, 0.0005], (700, 1))
    reads = exact_reads(rig, tw)
    dx, dy = reads.dx_counts.copy(), reads.dy_counts.copy()
    dx[300:400, 0] = 0
    dy[300:400, 0] = 0
    est = estimate(rig, Reads(reads.t_us, dx, dy))
    flagged = (est.flags & FrameFlag.INCONSISTENT) != 0
    assert flagged[300:400].all()
    # flags cover the consistency windows (up to 128 reads) around the fault, no further
    assert not flagged[:300 - 128].any() and not flagged[400 + 128:].any()
    assert not np.any(est.sensor_state == SensorState.INCONSISTENT)


def test_too_few_sensors_hold_the_pose_flagged_without_jump():
    rig = random_rig(6, 3)
    tw = np.tile([0.3, 0.0, 0.001], (300, 1))
    reads = exact_reads(rig, tw)
    ok = np.ones((300, 3), bool)
    ok[100:150, :2] = False  # one sensor left: the twist (3 unknowns) is not determined
    est = estimate(rig, Reads(reads.t_us, reads.dx_counts, reads.dy_counts, ok=ok))
    held = (est.flags & FrameFlag.HELD) != 0
    assert held[100:151].all() and not held[:100].any() and not held[152:].any()
    np.testing.assert_array_equal(est.xy_mm[100:151], np.repeat(est.xy_mm[99:100], 51, axis=0))
    steps = np.linalg.norm(np.diff(est.xy_mm, axis=0), axis=1)
    assert steps.max() < 0.35  # never jumps: at most one read's motion per read


def test_nonholonomic_single_sensor_off_the_axle_still_gives_odometry():
    rig = Rig(cpi=1000, positions_mm=[[120.0, 30.0], [0.0, 75.0]], angles_rad=[0.3, -1.0],
              flip_y=[True, False], scale=[1.0, 1.05], nonholonomic=True)
    rng = np.random.default_rng(1)
    tw = np.column_stack([0.2 + 0.05 * rng.random(400), np.zeros(400), 0.002 * rng.normal(size=400)])
    reads = exact_reads(rig, tw)
    ok = np.ones((400, 2), bool)
    ok[:, 1] = False
    est = estimate(rig, Reads(reads.t_us, reads.dx_counts, reads.dy_counts, ok=ok))
    assert not np.any(est.flags & FrameFlag.HELD)
    assert np.all(est.flags & FrameFlag.NONHOLONOMIC)
    np.testing.assert_allclose(est.twists, tw, atol=1e-9)
    # without the nonholonomic equation the same data cannot give a twist
    est2 = estimate(rig.replace(nonholonomic=False), Reads(reads.t_us, reads.dx_counts, reads.dy_counts, ok=ok))
    assert np.all(est2.flags & FrameFlag.HELD)


def test_covariance_is_positive_definite_and_grows_with_poor_quality():
    rig = random_rig(8, 4)
    tw = random_twists(9, 200)
    noisy = exact_reads(rig, tw)  # residual-free: the covariance is the model's alone
    good = estimate(rig, Reads(noisy.t_us, noisy.dx_counts, noisy.dy_counts, quality=np.full((200, 4), 100)))
    q = np.full((200, 4), 100)
    q[:, 0] = 15  # poor, but above quality_min: down-weighted
    poor = estimate(rig, Reads(noisy.t_us, noisy.dx_counts, noisy.dy_counts, quality=q))
    assert np.all(np.linalg.eigvalsh(good.twist_cov) > 0)
    assert np.all(np.trace(poor.twist_cov, axis1=1, axis2=2) > np.trace(good.twist_cov, axis1=1, axis2=2))
    q[:, 0] = 3  # below quality_min: not used at all
    bad = estimate(rig, Reads(noisy.t_us, noisy.dx_counts, noisy.dy_counts, quality=q))
    assert np.all(bad.sensor_state[:, 0] == SensorState.LOW_QUALITY)
    # residuals beyond the model's noise inflate the covariance
    rng = np.random.default_rng(2)
    rough = estimate(rig, Reads(noisy.t_us, noisy.dx_counts + 3 * rng.normal(size=(200, 4)),
                                noisy.dy_counts + 3 * rng.normal(size=(200, 4))),
                     EstimatorOptions(robust=False))
    assert np.median(np.trace(rough.twist_cov, axis1=1, axis2=2)) > np.median(np.trace(good.twist_cov, axis1=1, axis2=2))


def test_overflowed_samples_are_not_used():
    rig = random_rig(11, 3)
    tw = random_twists(12, 100)
    reads = exact_reads(rig, tw)
    ovf = np.zeros((100, 3), bool)
    ovf[40:45, 2] = True
    dx = reads.dx_counts.copy()
    dx[40:45, 2] = 127
    est = estimate(rig, Reads(reads.t_us, dx, reads.dy_counts, overflow=ovf))
    assert np.all(est.sensor_state[40:45, 2] == SensorState.OVERFLOW)
    np.testing.assert_allclose(est.twists, tw, atol=1e-9)


def test_gap_flag_is_reported():
    rig = random_rig(13, 3)
    tw = random_twists(14, 50)
    reads = exact_reads(rig, tw)
    gap = np.zeros(50, bool)
    gap[20] = True
    est = estimate(rig, Reads(reads.t_us, reads.dx_counts, reads.dy_counts, gap_bridged=gap))
    assert np.flatnonzero(est.flags & FrameFlag.GAP_BRIDGED).tolist() == [20]


def test_non_robust_option_uses_everything():
    rig = random_rig(15, 3)
    reads = exact_reads(rig, np.tile([0.3, 0, 0], (100, 1)))
    dx = reads.dx_counts.copy()
    dx[:, 0] = 0
    est = estimate(rig, Reads(reads.t_us, dx, reads.dy_counts), EstimatorOptions(robust=False))
    assert np.all(est.sensor_state == SensorState.USED)
