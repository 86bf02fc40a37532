"""Self-calibration (``mousepose.pose.selfcal``): a drifting or stepping sensor scale is
tracked to within 2x of the estimator told the true scale, a surface boundary is reported,
faults are not tracked, a calibrated rig is left alone, the live path does not depend on
chunking, and (hypothesis) exact data converge from a wrong start when the motion excites the
scales and stay put when it does not."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mousepose import kinesim
from mousepose.bench import pose as bench
from mousepose.kinesim import Fault, FaultKind
from mousepose.pose import EstimatorOptions, Reads, Rig, counts_to_body_mm, estimate
from mousepose.pose.live import LiveEstimator
from mousepose.pose.metrics import evaluate
from mousepose.pose.se2 import relative
from mousepose.pose.selfcal import SelfCal
from mousepose.pose.types import SelfCalMode, SelfCalOptions
from mousepose.io.rigfile import load_rig

SEEDS = (1, 2, 3)
BOUNDARY_S = 10.0
SETTLE_MM = 300.0  # the stated settling distance of a scale step (SelfCalOptions.settle_mm)


def informed(run) -> Reads:
    """The run's reads with the true (changing) scale divided out: the estimator told the truth."""
    r = run.reads()
    return Reads(t_us=r.t_us, dx_counts=r.dx_counts / run.scale_factor,
                 dy_counts=r.dy_counts / run.scale_factor, ok=r.ok, overflow=r.overflow,
                 quality=r.quality)


def errors(run, est, t0_s=None):
    """(ATE mm, |final yaw| deg); from ``t0_s`` on, both trajectories restarted at that pose."""
    t = run.t_us * 1e-6
    gxy, gyaw, exy, eyaw = run.gt_xy_mm, run.gt_yaw_rad, est.xy_mm, est.yaw_rad
    if t0_s is not None:
        k = int(np.searchsorted(t, t0_s))
        gxy, gyaw = relative(gxy[k], gyaw[k], gxy[k:], gyaw[k:])
        exy, eyaw = relative(exy[k], eyaw[k], exy[k:], eyaw[k:])
        t = t[k:]
    r = evaluate(t, exy, eyaw, t, gxy, gyaw)
    return r.ate_mm, abs(r.final_yaw_err_deg)


def run_case(faults, seeds=SEEDS):
    rig = load_rig("paper3")
    tr = kinesim.make("random", duration_s=20.0)
    out = []
    for seed in seeds:
        run = kinesim.simulate(rig, tr, faults=faults, seed=seed)
        ests = {"informed": estimate(rig, informed(run))}
        for mode in SelfCalMode:
            ests[mode.value] = estimate(rig, run.reads(), EstimatorOptions(self_cal=mode))
        out.append((run, ests))
    return out


@pytest.fixture(scope="module")
def drift():
    return run_case([Fault(0, FaultKind.SCALE_DRIFT, 0.0, 20.0, scale=1.08)])


@pytest.fixture(scope="module")
def step():
    return run_case([Fault(0, FaultKind.SURFACE, BOUNDARY_S, 30.0, scale=0.95, surface_quality=60)])


def mean_errors(cases, mode, t0_s=None):
    e = np.array([errors(run, ests[mode], t0_s) for run, ests in cases])
    return e.mean(axis=0)


def test_drifting_scale_is_tracked_within_2x_of_the_informed_estimator(drift):
    ate_ref, yaw_ref = mean_errors(drift, "informed")
    ate_on, yaw_on = mean_errors(drift, "on")
    ate_off, yaw_off = mean_errors(drift, "off")
    assert ate_on <= 2 * ate_ref and yaw_on <= 2 * yaw_ref
    assert ate_off > 10 * ate_ref  # the effect is real: uncorrected, the drift bends the path


def test_track_mode_reports_without_changing_the_pose(drift):
    run, ests = drift[0]
    np.testing.assert_array_equal(ests["track"].xy_mm, ests["off"].xy_mm)
    final = ests["track"].self_cal.scale_rel[-1]
    assert abs(final[0] - run.scale_factor[-1, 0]) < 0.01 and np.all(abs(final[1:] - 1) < 0.01)
    assert not ests["track"].self_cal.applied and ests["on"].self_cal.applied


def path_after(run, sensor, t0_s, path_mm):
    """The time at which ``sensor`` has travelled ``path_mm`` on the floor after ``t0_s``."""
    u = kinesim.sensors.sensor_displacements_mm(run.true_rig.positions_mm, run.trajectory.read_twists())
    s = np.cumsum(np.linalg.norm(u[:, sensor], axis=1))
    k0 = int(np.searchsorted(run.t_us * 1e-6, t0_s))
    return float(run.t_us[np.searchsorted(s, s[k0] + path_mm)] * 1e-6)


def test_scale_step_settles_within_the_stated_distance_and_is_reported(step):
    t_settle = [path_after(run, 0, BOUNDARY_S, SETTLE_MM) for run, _ in step]
    e_on = np.mean([errors(run, ests["on"], t) for (run, ests), t in zip(step, t_settle)], axis=0)
    e_ref = np.mean([errors(run, ests["informed"], t) for (run, ests), t in zip(step, t_settle)], axis=0)
    assert e_on[0] <= 2 * e_ref[0] and e_on[1] <= 2 * e_ref[1]
    for run, ests in step:
        (ev,) = ests["on"].self_cal.events
        assert ev.sensor == 0 and abs(ev.t_us * 1e-6 - BOUNDARY_S) <= 0.05
        assert ev.path_mm <= SETTLE_MM and abs(ev.scale_change - (-0.05)) < 0.01
        assert "sensor 0 crossed onto a different surface at 10.0 s" in ev.message()


def test_a_slipping_sensor_is_a_fault_not_a_scale():
    rig = load_rig("paper3")
    run = kinesim.simulate(rig, kinesim.make("random", duration_s=10.0),
                           faults=[Fault(1, FaultKind.SLIPPING, 3.0, 6.0)], seed=4)
    rep = estimate(rig, run.reads(), EstimatorOptions(self_cal=SelfCalMode.TRACK)).self_cal
    assert np.count_nonzero(rep.status == 2) > 0  # its blocks were rejected by the innovation test
    assert np.max(np.abs(rep.scale_rel - 1.0)) < 0.01


def test_self_cal_on_leaves_a_calibrated_rig_alone():
    off = bench.accuracy(seeds=(1,))
    on = bench.accuracy(seeds=(1,), options=EstimatorOptions(self_cal=SelfCalMode.ON))
    for a, b in zip(off, on):
        assert b["ours"] <= 1.02 * a["ours"], (a["case"], a["faults"])


def live_parts(rig, reads, sizes, opts):
    live = LiveEstimator(rig, opts)
    i, parts = 0, []
    for k in sizes:
        if i >= reads.n_reads:
            break
        sl = slice(i, i + k)
        parts.append(live.feed(Reads(t_us=reads.t_us[sl], dx_counts=reads.dx_counts[sl],
                                     dy_counts=reads.dy_counts[sl], ok=reads.ok[sl],
                                     overflow=reads.overflow[sl], quality=reads.quality[sl])))
        i += k
    return np.concatenate([p.xy_mm for p in parts]), live


def test_live_self_cal_does_not_depend_on_chunking():
    rig = load_rig("paper3")
    run = kinesim.simulate(rig, kinesim.make("random", duration_s=6.0),
                           faults=[Fault(0, FaultKind.SURFACE, 2.0, 9.0, scale=0.95)], seed=2)
    opts = EstimatorOptions(self_cal=SelfCalMode.ON)
    rng = np.random.default_rng(1)
    whole, a = live_parts(rig, run.reads(), [10**6], opts)
    pieces, b = live_parts(rig, run.reads(), [1] * 120 + list(rng.integers(1, 300, 400)), opts)
    np.testing.assert_allclose(pieces, whole, atol=1e-9)
    np.testing.assert_allclose(b.self_cal_estimates().scale_rel, a.self_cal_estimates().scale_rel)
    assert [e.message() for e in b.self_cal_events()] == [e.message() for e in a.self_cal_events()]
    d = a.self_cal_estimates().as_dict()
    assert abs(d["scale_rel"][0] - 0.95) < 0.01 and d["blocks_used"] > 0 and len(d["sigma_rel"]) == 3
    assert LiveEstimator(rig).self_cal_estimates() is None  # off: nothing to report


# ---- properties on exact data (no noise, no quantisation) ----

def rig_from(seed, n):
    rng = np.random.default_rng(seed)
    while True:
        pos = rng.uniform(-150, 150, (n, 2))
        c = pos - pos.mean(axis=0)
        if np.linalg.svd(c, compute_uv=False)[-1] > 20.0:  # well away from collinear
            break
    return Rig(cpi=1000.0, positions_mm=pos, angles_rad=rng.uniform(-math.pi, math.pi, n),
               flip_y=rng.random(n) < 0.5, scale=rng.uniform(0.9, 1.1, n))


def exact_feed(true_rig, nominal, twists, opts):
    """SelfCal fed the exact counts of ``true_rig`` read through the ``nominal`` rig."""
    u_true = kinesim.sensors.sensor_displacements_mm(true_rig.positions_mm, twists)
    c = np.einsum("nij,fnj->fni", true_rig.body_to_counts_matrices(), u_true)
    u = counts_to_body_mm(nominal, c[..., 0], c[..., 1])
    sc = SelfCal(nominal, opts)
    F = twists.shape[0]
    sc.feed(u, np.ones((F, true_rig.n_sensors), bool), None, np.arange(F, dtype=np.int64) * 1000)
    return sc


def exciting_twists(seed, segments=12, reads=300):
    """Straight moves in random directions and turns about random points (mm, rad per read)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(segments):
        v = rng.uniform(0.08, 0.15) * np.array([math.cos(a := rng.uniform(0, 2 * math.pi)), math.sin(a)])
        w = rng.uniform(-0.002, 0.002)
        out.append(np.tile([v[0], v[1], w], (reads, 1)))
    return np.concatenate(out)


WIDE = EstimatorOptions(self_cal_options=SelfCalOptions(sigma0=0.05))  # a rig known to +-5 %


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(3, 6), wrong=st.floats(-0.04, 0.04),
       which=st.integers(0, 5))
def test_exact_data_converge_from_a_wrong_scale_under_exciting_motion(seed, n, wrong, which):
    true_rig = rig_from(seed, n)
    j = which % n
    nominal = true_rig.replace(scale=true_rig.scale * np.where(np.arange(n) == j, 1 + wrong, 1.0))
    sc = exact_feed(true_rig, nominal, exciting_twists(seed), WIDE)
    # the relative scale true / nominal, up to the common scale redundancy cannot see
    ratio = sc.estimates().scale_rel * nominal.scale / true_rig.scale
    assert np.ptp(ratio) / ratio.mean() < 2e-3
    assert abs(sc.estimates().scale_rel[j] * (1 + wrong) - 1.0) < 2e-3  # one sensor off: attributed to it


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(3, 6), wrong=st.floats(-0.04, 0.04),
       which=st.integers(0, 5))
def test_a_scale_the_motion_does_not_excite_stays_put(seed, n, wrong, which):
    true_rig = rig_from(seed, n)
    j = which % n
    nominal = true_rig.replace(scale=true_rig.scale * np.where(np.arange(n) == j, 1 + wrong, 1.0))
    # a spin about sensor j: it does not move, so nothing can be said about its scale
    p = true_rig.positions_mm[j]
    w = np.full(3000, 0.003)
    spin = np.column_stack([w * p[1], -w * p[0], w])  # body-point velocity 0 at p
    sc = exact_feed(true_rig, nominal, spin, WIDE)
    assert sc.estimates().scale_rel[j] == 1.0
    still = exact_feed(true_rig, nominal, np.zeros((3000, 3)), WIDE)
    np.testing.assert_array_equal(still.estimates().scale_rel, np.ones(n))


def _chunked(reads, cuts, drop_quality):
    """``reads`` cut at ``cuts``; the chunks at indices in ``drop_quality`` without quality (a
    daemon's poll whose frames carried none)."""
    from mousepose.pose.live import reads_slice

    edges = [0] + sorted(set(c for c in cuts if 0 < c < reads.n_reads)) + [reads.n_reads]
    out = []
    for k, (a, b) in enumerate(zip(edges, edges[1:])):
        r = reads_slice(reads, slice(a, b))
        if k in drop_quality:
            r = Reads(t_us=r.t_us, dx_counts=r.dx_counts, dy_counts=r.dy_counts, ok=r.ok,
                      overflow=r.overflow, quality=None, gap_bridged=r.gap_bridged,
                      unobserved=r.unobserved)
        out.append(r)
    return out


@pytest.fixture(scope="module")
def chunk_run():
    """6 s with a surface step, a frozen sensor and a sequence of unplugged reads: every path
    of the live estimator (self-calibration's C and numpy blocks, FDE, re-entry)."""
    rig = load_rig("paper3")
    run = kinesim.simulate(rig, kinesim.make("random", duration_s=6.0),
                           faults=[Fault(0, FaultKind.SURFACE, 2.0, 9.0, scale=0.95),
                                   Fault(1, FaultKind.FROZEN, 3.0, 3.4),
                                   Fault(2, FaultKind.UNPLUGGED, 4.5, 4.6)], seed=5)
    from mousepose.pose.live import replay

    return rig, run.reads(), replay(rig, run.reads(), EstimatorOptions(self_cal=SelfCalMode.ON))


@settings(max_examples=30, deadline=None)
@given(cuts=st.lists(st.integers(0, 6000), max_size=60),
       drop=st.sets(st.integers(0, 60), max_size=5))
def test_live_defaults_do_not_depend_on_how_the_reads_arrive(chunk_run, cuts, drop):
    """Issue 28.1: the live estimator with every default (self-calibration on) gives the same
    pose at every read however the reads are cut into feeds, a chunk without quality
    included (the numpy block then takes over from C, with the same arithmetic)."""
    rig, reads, whole = chunk_run
    live = LiveEstimator(rig, EstimatorOptions(self_cal=SelfCalMode.ON))
    parts = [live.feed(r) for r in _chunked(reads, cuts, drop if drop else set())]
    xy = np.concatenate([p.xy_mm for p in parts])
    yaw = np.concatenate([p.yaw_rad for p in parts])
    if not drop:
        np.testing.assert_allclose(xy, whole.xy_mm, rtol=0, atol=1e-6)
        np.testing.assert_allclose(yaw, whole.yaw_rad, rtol=0, atol=1e-9)
        np.testing.assert_allclose(live.self_cal_estimates().scale_rel,
                                   whole.self_cal.scale_rel[-1], rtol=0, atol=1e-12)
    else:   # some chunks without quality: each cut again in two gives the same poses
        from mousepose.pose.live import reads_slice

        again = LiveEstimator(rig, EstimatorOptions(self_cal=SelfCalMode.ON))
        halves = []
        for r in _chunked(reads, cuts, drop):
            h = r.n_reads // 2
            halves += [reads_slice(r, slice(0, h)), reads_slice(r, slice(h, None))]
        got = np.concatenate([again.feed(r).xy_mm for r in halves if r.n_reads])
        np.testing.assert_allclose(got, xy, rtol=0, atol=1e-6)


_SHORT = ("inverted_l", "zigzag", "pivot", "semicircle", "spin")   # (spin: one turn)


@settings(max_examples=15, deadline=None)
@given(path=st.sampled_from(sorted(_SHORT) + ["random"]),
       duration_s=st.floats(2.0, 12.0), seed=st.integers(0, 10_000),
       speed=st.floats(60.0, 400.0), turn=st.floats(30.0, 180.0),
       noisier=st.sampled_from([1.0, 2.0]),
       mount_deg=st.lists(st.floats(-20.0, 20.0), min_size=3, max_size=3),
       scales=st.lists(st.floats(0.9, 1.1), min_size=3, max_size=3),
       mirrored=st.integers(-1, 2))
def test_the_default_never_hurts_an_exact_rig(path, duration_s, seed, speed, turn, noisier,
                                              mount_deg, scales, mirrored):
    """Issue 24.1: on a rig whose file is exact, random paths (the short ones of the seed
    paper included) and a floor up to twice as noisy as the estimator's noise model, the
    default (ON, live, as the daemon and replay run it) has an ATE within 5 % of OFF's and a
    path within OFF's ATE of OFF's, and every scale it ends with is within 5 of its reported sd of the truth (1)
    (the sd as reported: the noise model's, inflated where the floor is noisier than that)."""
    from mousepose.bench.selfcal import exact_case
    from mousepose.pose.live import replay

    rig, run = exact_case(dict(path=path, duration_s=duration_s, seed=seed, speed=speed,
                               turn=turn, noisier=noisier, mount_deg=mount_deg, scales=scales,
                               mirrored=mirrored))
    off = replay(rig, run.reads(), EstimatorOptions(self_cal=SelfCalMode.OFF))
    on = replay(rig, run.reads(), EstimatorOptions(self_cal=SelfCalMode.ON))
    t = run.t_us * 1e-6
    ate_off = evaluate(t, off.xy_mm, off.yaw_rad, t, run.gt_xy_mm, run.gt_yaw_rad).ate_mm
    ate_on = evaluate(t, on.xy_mm, on.yaw_rad, t, run.gt_xy_mm, run.gt_yaw_rad).ate_mm
    assert ate_on <= 1.05 * ate_off + 1e-9
    # and its path within OFF's own error of OFF's (a rare false alarm at twice the modelled
    # noise applies a scale: inverted L, seed 1143, 0.25 mm apart at ATE 0.33 / 0.33 mm)
    assert np.abs(on.xy_mm - off.xy_mm).max() <= max(ate_off, 0.05)
    rep = on.self_cal   # the state at the end (what the daemon reports last)
    assert np.all(np.abs(rep.scale_rel[-1] - 1.0) <= 5 * rep.sigma_rel[-1] + 1e-12)


@settings(max_examples=50, deadline=None)
@given(info=st.lists(st.floats(1e2, 1e9), min_size=1, max_size=3),
       z=st.lists(st.floats(0.0, 8.0), min_size=3, max_size=3),
       infl=st.floats(1.0, 4.0), odds=st.floats(0.01, 10.0))
def test_evidence_weight_is_the_posterior_of_a_wrong_rig_file(info, z, infl, odds):
    """``evidence_weight`` is P(H1 | data) for a normal mean per direction: with no
    information it is the prior P(H1) = odds / (1 + odds); it grows with the evidence (the
    estimate in sd) in every direction; and it equals the ratio of the two hypotheses'
    marginal densities of the estimate, computed here directly (N(0, s^2 + p^2) against
    N(0, s^2))."""
    from mousepose.pose.selfcal import evidence_weight

    info = np.asarray(info)
    zz = np.asarray(z[:info.size])
    s = np.sqrt(infl / info)                 # each direction's sd
    proj = zz * s * info                     # V^T b of an estimate zz sd away
    p = 0.03
    w = evidence_weight(proj, info, infl, p, odds)
    y = zz * s

    def logpdf(x, var):
        return -0.5 * np.log(2 * np.pi * var) - 0.5 * x * x / var

    log_bf = float(np.sum(logpdf(y, s * s + p * p) - logpdf(y, s * s)))
    x = log_bf + np.log(odds)
    want = 1.0 / (1.0 + np.exp(-x)) if x > -700 else 0.0
    assert w == pytest.approx(want, rel=1e-9, abs=1e-12)
    assert evidence_weight(proj * 0, info * 1e-12, infl, p, odds) == pytest.approx(
        odds / (1 + odds), rel=1e-6)
    assert evidence_weight(proj * 1.5, info, infl, p, odds) >= w - 1e-12


@pytest.mark.parametrize("true_k, file_k", [((0.04, 0.09, 0.06), (0.04, 0.09, 0.06)),
                                            ((0.0, 0.1, 0.0), (0.0, 0.0, 0.0))])
def test_self_cal_reports_a_wrong_relative_k_and_leaves_an_exact_one(true_k, file_k):
    """Issue 24.2: a sensor whose k the rig file has 0.1 per m/s too low is reported so, and
    an exact-k rig's k errors near 0 (within 3 of their sd, relative to the sensors nearest
    the median); the pose with the k used too (``apply_speed_k``) stays within 5 % of OFF's
    on the exact rig; the self-cal log carries the k."""
    from mousepose.io.sensorlog import self_cal_csv
    from mousepose.pose.live import replay

    base = load_rig("paper3")
    rig, true = base.replace(speed_k=np.array(file_k)), base.replace(speed_k=np.array(true_k))
    run = kinesim.simulate(true, kinesim.make("random", duration_s=10.0, speed_mm_s=500.0,
                                              turn_deg_s=100.0, seed=2), seed=1)
    t = run.t_us * 1e-6

    def ate_and_report(mode, **kw):
        e = replay(rig, run.reads(), EstimatorOptions(self_cal=mode,
                                                      self_cal_options=SelfCalOptions(**kw)))
        return evaluate(t, e.xy_mm, e.yaw_rad, t, run.gt_xy_mm, run.gt_yaw_rad).ate_mm, e.self_cal

    off, _ = ate_and_report(SelfCalMode.OFF)
    on, rep = ate_and_report(SelfCalMode.ON)
    k, sd = rep.speed_k_rel[-1], rep.speed_k_sigma[-1]
    want = np.asarray(true_k) - np.asarray(file_k)
    want -= want[[0, 2]].mean()      # sensors 0 and 2 are nearest the median in both cases
    assert np.all(np.abs(k - want) <= 3 * sd) and np.all(sd < 0.015)   # per m/s, over 10 s
    if true_k == file_k:
        assert on <= 1.05 * off and ate_and_report(SelfCalMode.ON, apply_speed_k=True)[0] <= 1.05 * off
    header = self_cal_csv(rep, 3).splitlines()[0].split(",")
    assert header[3:9] == ["s0_scale", "s0_sigma", "s1_scale", "s1_sigma", "s2_scale", "s2_sigma"]
    assert header[9:11] == ["s0_speed_k_rel", "s0_speed_k_sigma"]


def test_a_floor_twice_as_noisy_is_measured_before_the_evidence_opens():
    """The hypothesis property's failure found by sampling its distribution (zig-zag, seed 640,
    twice the modelled noise): a tracker that weighed its first blocks with the noise model
    followed the noise into a 2 % scale by the first corner, just as the evidence test
    opened (1.37x OFF's ATE on this rig); with the inflation measured from the first blocks
    ON stays at OFF."""
    from mousepose.kinesim.sensors import NoiseModel
    from mousepose.pose.live import replay

    rig = load_rig("paper3").replace(flip_y=np.zeros(3, bool))
    run = kinesim.simulate(rig, kinesim.make("zigzag"), seed=640,
                           noise=NoiseModel(rel_sigma=0.02, jitter_counts=0.4))
    t = run.t_us * 1e-6
    ate = [evaluate(t, e.xy_mm, e.yaw_rad, t, run.gt_xy_mm, run.gt_yaw_rad).ate_mm
           for e in (replay(rig, run.reads(), EstimatorOptions(self_cal=m))
                     for m in (SelfCalMode.OFF, SelfCalMode.ON))]
    assert ate[1] <= 1.05 * ate[0]
