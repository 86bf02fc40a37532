"""Gyro fusion (pose.fusion): live = batch whatever the chunking, the heading the gyro holds
where every mouse reads short, the bias from the stops, the disagreements flagged, and the
estimators exactly as before when the reads carry no gyro (or fusion is off)."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mousepose import kinesim
from mousepose.bench import fusion as drive
from mousepose.kinesim import Fault, FaultKind
from mousepose.kinesim.gyro import GyroModel, read_sums
from mousepose.pose import EstimatorOptions, estimate
from mousepose.pose.fusion import GyroFlag, GyroFusion
from mousepose.pose.live import LiveEstimator
from mousepose.pose.rig import Imu, RigError
from mousepose.pose.types import SelfCalMode
from mousepose.io.rigfile import load_rig


def with_gyro(run, model=GyroModel(), seed=7, tick_us=1000):
    gz = read_sums(run.trajectory, model, tick_us=tick_us, seed=seed)
    return dataclasses.replace(run.reads(), gz_raw=gz, gyro_ok=np.ones(gz.size, bool))


@pytest.fixture(scope="module")
def short_drive():
    """12 s of the bench drive (stops every 4 s), every sensor 6 % short from 5 s on."""
    rig = load_rig("paper3")
    tr = kinesim.make("random", duration_s=12.0, seed=4, speed_mm_s=300.0, turn_deg_s=78.0,
                      stop_every_s=4.0, stop_s=1.0)
    faults = [Fault(i, FaultKind.SURFACE, 5.0, 1e9, scale=0.94, surface_quality=100) for i in range(3)]
    run = kinesim.simulate(rig, tr, faults=faults, seed=4)
    return rig, run, with_gyro(run)


def heading_errors_deg(run, yaw):
    d = np.degrees(yaw - run.gt_yaw_rad)
    return float(np.sqrt(np.mean(d * d))), float(abs(d[-1]))


def test_the_gyro_holds_the_heading_the_mice_under_read(short_drive):
    rig, run, reads = short_drive
    on = EstimatorOptions(self_cal=SelfCalMode.ON)
    mice = estimate(rig, drive.without_gyro(reads), on)
    fused = estimate(rig, reads, on)
    rms_m, fin_m = heading_errors_deg(run, mice.yaw_rad)
    rms_f, fin_f = heading_errors_deg(run, fused.yaw_rad)
    assert rms_m > 1.0 and fin_m > 1.0           # every mouse 6 % short: turns 6 % short
    assert rms_f < 0.25 and fin_f < 0.25
    s = fused.gyro.final()
    assert abs(s.mice_scale - 0.94) < 3 * s.mice_scale_sd + 0.002   # the common scale, seen
    # the zero-rate offset, measured at the stops (true: 0.6 dps plus its drift over 12 s)
    assert abs(s.bias_dps - 0.6) < 3 * s.bias_sd_dps + 3 * 0.005 * np.sqrt(12.0)
    assert (fused.gyro_flags & GyroFlag.STILL).any() and (fused.gyro_flags & GyroFlag.FUSED).all()
    ate = lambda e: np.sqrt(np.mean(np.sum((e.xy_mm - run.gt_xy_mm) ** 2, axis=1)))  # noqa: E731
    assert ate(fused) < 0.5 * ate(mice)           # the distance too: the common scale applied


def test_issue_25s_drive_with_stops_meets_the_acceptance():
    """Issue 25's acceptance on its drive as tools/bench_fusion rebuilds it (60 s, ~10 m,
    ~2,400 deg of turning, every sensor 6 % short after 20 s, sensor 1 drifting +4 %, the
    MPU-6050 model with its 0.6 dps offset and the pessimistic drift; a 1 s stop every 10 s),
    the live path as replay and run give it, seed 1 (the worst ATE ratio of seeds 1-6):
    heading RMS and final error <= 0.5 deg, ATE <= 3x the estimator told the true scales."""
    from mousepose.pose.live import replay

    rig, run, reads = drive.drive(1, stops=True)
    e = replay(rig, reads, EstimatorOptions(self_cal=SelfCalMode.ON))
    told = replay(rig, drive.informed(run, reads))
    rms, fin, ate = drive.figures(run, e.xy_mm, e.yaw_rad)
    assert rms <= 0.5 and fin <= 0.5, (rms, fin)
    assert ate <= 3 * drive.figures(run, told.xy_mm, told.yaw_rad)[2]
    mice = replay(rig, drive.without_gyro(reads), EstimatorOptions(self_cal=SelfCalMode.ON))
    assert drive.figures(run, mice.xy_mm, mice.yaw_rad)[1] > 5 * fin    # what the gyro bought


def no_stop_drive(seed, duration_s=20.0):
    """The bench drive for ``duration_s`` with no stop between its start and its end (0.2 s at
    rest before it: the only stillness), every sensor 6 % short from 5 s on."""
    rig = load_rig("paper3")
    tr = kinesim.make("random", duration_s=duration_s, seed=seed, speed_mm_s=300.0, turn_deg_s=78.0)
    faults = [Fault(i, FaultKind.SURFACE, 5.0, 1e9, scale=0.94, surface_quality=100) for i in range(3)]
    run = kinesim.simulate(rig, tr, faults=faults, seed=seed)
    return rig, run, with_gyro(run, seed=seed + 7)


@pytest.mark.parametrize("seed", [1, 3, 6])
def test_without_a_stop_the_heading_holds_from_the_mice_and_the_start(seed):
    """No stop: the bias is known from the start's rest and the mice's turn alone. The live
    path (what replay and run give): heading RMS and final error <= 0.5 deg (issue 25's goal;
    measured over seeds 1..10 of this 20 s drive: at most 0.35 / 0.28 deg), the final one
    within 3 of the filter's own sd, ATE <= 3x the estimator told the true scales."""
    from mousepose.pose.live import replay

    rig, run, reads = no_stop_drive(seed)
    assert not np.any(np.all(np.diff(run.gt_yaw_rad[300:-300]) == 0.0))  # never at rest
    e = replay(rig, reads, EstimatorOptions(self_cal=SelfCalMode.ON))
    rms, fin = heading_errors_deg(run, e.yaw_rad)
    assert rms <= 0.5 and fin <= 0.5
    assert fin <= 3 * e.gyro.final().heading_sd_deg
    told = replay(rig, drive.informed(run, reads))
    ate = lambda x: np.sqrt(np.mean(np.sum((x.xy_mm - run.gt_xy_mm) ** 2, axis=1)))  # noqa: E731
    assert ate(e) <= 3 * ate(told)


def test_a_mice_turn_rate_error_lasting_seconds_is_not_taken_for_the_bias():
    """The mice's slow rate error (a self-calibration moving a sensor's scale for a while)
    has its own state: the mice's twists with 0.2 dps more turn for 2 s (0.4 deg), no stop
    near, move the fused heading by less than a tenth of that and the bias by less than
    0.75x as much as a filter without that state (measured: 0.017 deg; 0.0017 against
    0.0029 dps), the rest goes into that state and the common scale."""
    from mousepose.pose.types import GyroOptions

    rig, run, reads = no_stop_drive(2, duration_s=12.0)
    m = estimate(rig, run.reads())
    t = run.t_us * 1e-6
    tw = m.twists.copy()
    tw[(t >= 8.0) & (t < 10.0), 2] += np.radians(0.2) * 1e-3   # 0.2 dps at 1 kHz reads
    n = 10_600                                # to the error's end and the agreement's lag

    def shifts(options):
        ref, f = GyroFusion(rig, options), GyroFusion(rig, options)
        a = ref.feed(drive.chunk(reads, 0, n), m.twists[:n], m.twist_cov[:n], m.flags[:n])
        b = f.feed(drive.chunk(reads, 0, n), tw[:n], m.twist_cov[:n], m.flags[:n])
        return (abs(f.state().bias_dps - ref.state().bias_dps),
                np.degrees(abs(np.sum(b[0][:, 2]) - np.sum(a[0][:, 2]))),
                f.state().mice_rate_err_dps - ref.state().mice_rate_err_dps)

    bias, heading, c = shifts(GyroOptions())
    bias_without, _, _ = shifts(GyroOptions(mice_rate_sd_dps=1e-6))
    assert heading < 0.04 and bias < 0.75 * bias_without and c > 0.02


def test_without_a_gyro_or_with_fusion_off_nothing_changes(short_drive):
    rig, run, reads = short_drive
    plain = estimate(rig, run.reads())
    off = estimate(rig, reads, EstimatorOptions(fusion=False))
    assert plain.gyro_flags is None and plain.gyro is None and off.gyro_flags is None
    for k in ("twists", "xy_mm", "yaw_rad", "twist_cov", "flags", "sensor_state"):
        np.testing.assert_array_equal(getattr(off, k), getattr(plain, k))
    live = LiveEstimator(rig, EstimatorOptions(fusion=False)).feed(reads)
    np.testing.assert_array_equal(live.xy_mm, LiveEstimator(rig).feed(run.reads()).xy_mm)


@settings(max_examples=12, deadline=None)
@given(sizes=st.lists(st.integers(1, 180), min_size=1, max_size=40))
def test_live_equals_batch_whatever_the_chunking(short_drive, sizes):
    rig, run, reads = short_drive
    o = EstimatorOptions()
    b = estimate(rig, reads, o)
    live = LiveEstimator(rig, o)
    parts, i, k = [], 0, 0
    while i < reads.n_reads:
        j = min(reads.n_reads, i + sizes[k % len(sizes)])
        parts.append(live.feed(drive.chunk(reads, i, j)))
        i, k = j, k + 1
    cat = lambda n: np.concatenate([getattr(p, n) for p in parts])  # noqa: E731
    np.testing.assert_allclose(cat("yaw_rad"), b.yaw_rad, atol=1e-9)
    np.testing.assert_allclose(cat("xy_mm"), b.xy_mm, atol=1e-6)
    np.testing.assert_array_equal(cat("gyro_flags"), b.gyro_flags)
    s, sb = live.gyro_state(), b.gyro.final()
    assert s.bias_dps == pytest.approx(sb.bias_dps, abs=1e-9)
    assert s.mice_scale == pytest.approx(sb.mice_scale, abs=1e-9)


def test_the_mount_sign_and_the_scale_are_the_rig_files(short_drive):
    rig, run, reads = short_drive
    ref = estimate(rig, reads)
    flipped = dataclasses.replace(reads, gz_raw=-reads.gz_raw)
    e = estimate(rig.replace(imu=Imu(sign=-1)), flipped)
    np.testing.assert_allclose(e.yaw_rad, ref.yaw_rad, atol=1e-9)
    # a gyro reading 2 % more (at 65.5 LSB/dps, FS_SEL 1) told by the rig file reads the same
    gz = read_sums(run.trajectory, GyroModel(lsb_per_dps=65.5, scale_error=0.02), seed=7)
    e2 = estimate(rig.replace(imu=Imu(lsb_per_dps=65.5, scale=1.02)),
                  dataclasses.replace(reads, gz_raw=gz))
    assert heading_errors_deg(run, e2.yaw_rad)[0] < 0.25
    with pytest.raises(RigError, match="lsb_per_dps"):
        Imu(lsb_per_dps=0.0)
    with pytest.raises(RigError, match="sign"):
        Imu(sign=2)


def test_a_gyro_without_valid_readings_leaves_the_mice(short_drive):
    rig, run, reads = short_drive
    bad = np.ones(reads.n_reads, bool)
    bad[3000:3500] = False                       # unplugged for 0.5 s
    gz = reads.gz_raw.copy()
    gz[~bad] = 0
    e = estimate(rig, dataclasses.replace(reads, gz_raw=gz, gyro_ok=bad))
    mice = estimate(rig, run.reads())
    assert np.all(e.gyro_flags[~bad] & GyroFlag.GYRO_BAD)
    assert not np.any(e.gyro_flags[~bad] & GyroFlag.FUSED)
    # the reads without the gyro turn as the mice say (at the mice's common scale then)
    np.testing.assert_allclose(np.sum(e.twists[~bad, 2]), np.sum(mice.twists[~bad, 2]), rtol=0.08)


def test_lifted_and_saturated_are_flagged():
    rig = load_rig("paper3")
    tr = kinesim.make("spin", turns=1.0, turn_deg_s=90.0)
    # every mouse frozen (the robot lifted) while it turns: the gyro turns, the mice read 0
    faults = [Fault(i, FaultKind.FROZEN, 1.0, 2.5) for i in range(3)]
    run = kinesim.simulate(rig, tr, faults=faults, seed=2)
    e = estimate(rig, with_gyro(run), EstimatorOptions())
    t = run.t_us * 1e-6
    lifted = (e.gyro_flags & GyroFlag.LIFTED) != 0
    assert lifted.any() and np.all((t[lifted] > 1.0) & (t[lifted] < 2.8))
    assert e.gyro.counts["lifted"] >= 1 and 1.0 < e.gyro.first_s["lifted"] < 1.3
    assert any("lifted" in line for line in e.gyro.lines())
    # a 400 dps spin: past the +-250 dps range, the register saturates
    fast = kinesim.simulate(rig, kinesim.make("spin", turns=2.0, turn_deg_s=400.0), seed=2)
    e = estimate(rig, with_gyro(fast), EstimatorOptions())
    sat = (e.gyro_flags & GyroFlag.SATURATED) != 0
    assert sat.any() and not np.any(e.gyro_flags[sat] & GyroFlag.FUSED)
    mice = estimate(rig, fast.reads())
    np.testing.assert_allclose(e.yaw_rad[-1], mice.yaw_rad[-1], atol=np.radians(2.0))


DISAGREE = GyroFlag.LIFTED | GyroFlag.SLIPPING | GyroFlag.BUMPED | GyroFlag.SATURATED | GyroFlag.GYRO_BAD


@pytest.fixture(scope="module")
def flag_drive():
    """12 s of the bench drive (a stop every 4 s) and its faults' runs: none; another floor
    6 % short from 5 s (a scale, not a disagreement); every mouse slipping (reading 60 % of
    the motion, quality normal) over 5.5-6.0 s; a knock at 6.0 s: every mouse reads the
    counts of a 2 deg turn in 20 ms that the robot did not make (the gyro saw none)."""
    from mousepose.kinesim.sensors import NoiseModel

    rig = load_rig("paper3")
    tr = kinesim.make("random", duration_s=12.0, seed=5, speed_mm_s=300.0, turn_deg_s=78.0,
                      stop_every_s=4.0, stop_s=1.0)
    runs = {"clean": kinesim.simulate(rig, tr, seed=5),
            "floor": kinesim.simulate(rig, tr, seed=5, faults=[
                Fault(i, FaultKind.SURFACE, 5.0, 1e9, scale=0.94, surface_quality=100) for i in range(3)]),
            "slip": kinesim.simulate(rig, tr, seed=5, faults=[
                Fault(i, FaultKind.SLIPPING, 5.5, 6.0, slip=0.6) for i in range(3)])}
    out = {k: (r, with_gyro(r)) for k, r in runs.items()}
    knock = kinesim.simulate(rig, kinesim.make("spin", turns=2.0 / 360, turn_deg_s=100.0),
                             noise=NoiseModel.off())
    moving = np.flatnonzero(np.any(knock.dx_counts != 0, axis=1) | np.any(knock.dy_counts != 0, axis=1))
    k0, k1 = moving[0], moving[-1] + 1
    r, reads = out["clean"]
    i0 = int(np.searchsorted(r.t_us, 6_000_000))
    dx, dy = reads.dx_counts.copy(), reads.dy_counts.copy()
    dx[i0:i0 + k1 - k0] += knock.dx_counts[k0:k1]
    dy[i0:i0 + k1 - k0] += knock.dy_counts[k0:k1]
    out["knock"] = (r, dataclasses.replace(reads, dx_counts=dx, dy_counts=dy))
    return rig, out


@pytest.mark.parametrize("drive_name, expect", [("clean", 0), ("floor", 0),
                                                ("slip", GyroFlag.SLIPPING), ("knock", GyroFlag.BUMPED)])
def test_each_disagreement_is_raised_by_the_drive_that_causes_it_and_no_other(flag_drive, drive_name, expect):
    """The flags a block's rejection raises (issue 25's "a disagreement tells which source is
    wrong"): none on a clean drive or where the floor changes (a common scale: absorbed, not
    flagged; the floor's first blocks may be REJECTED before its step is taken, the clean
    drive's never); the slip only SLIPPING, on the reads of its blocks (flagged ``lag_blocks`` =
    0.5 s late, when the agreement is used) and nowhere else, the scale left as it was; the
    knock only BUMPED, once. Lifted and saturated: the test below."""
    rig, runs = flag_drive
    run, reads = runs[drive_name]
    e = estimate(rig, reads, EstimatorOptions(self_cal=SelfCalMode.ON))
    got = e.gyro_flags & np.uint8(DISAGREE)
    t = run.t_us * 1e-6
    if not expect:
        assert not got.any(), {f.name: int(np.sum(e.gyro_flags & f != 0)) for f in GyroFlag if f}
        assert drive_name == "floor" or not np.any(e.gyro_flags & GyroFlag.REJECTED)
        return
    assert set(np.unique(got).tolist()) == {0, int(expect)}
    assert np.all(e.gyro_flags[got != 0] & GyroFlag.REJECTED)
    hit = t[got != 0]
    lag_s = 10 * 50 * 1e-3
    t0, t1 = (5.5, 6.0) if drive_name == "slip" else (6.0, 6.05)
    assert t0 < hit.min() and hit.max() <= t1 + lag_s + 0.05
    if drive_name == "slip":
        assert len(hit) >= 8                           # every slipping block, near enough
        s = [st for st in e.gyro.states if st.t_us > 6.6e6][0]
        assert abs(s.mice_scale - 1.0) < 0.01          # the slip's 0.6 is not taken for a floor
    else:
        assert len(hit) == 1
    lines = []
    from mousepose.pose.fusion import DisagreementLog
    DisagreementLog(lines.append).note(e.gyro_flags, run.t_us)
    assert len(lines) == 1 and ("slipping" if drive_name == "slip" else "bumped") in lines[0]


def test_the_filter_is_chunking_invariant_on_its_own(short_drive):
    """GyroFusion.feed alone, given the same mice twists: one call or many, the same."""
    rig, run, reads = short_drive
    m = estimate(rig, run.reads())
    one = GyroFusion(rig).feed(reads, m.twists, m.twist_cov, m.flags)
    f = GyroFusion(rig)
    parts = [f.feed(drive.chunk(reads, i, i + 37), m.twists[i:i + 37], m.twist_cov[i:i + 37],
                    m.flags[i:i + 37]) for i in range(0, reads.n_reads, 37)]
    for k in range(3):
        np.testing.assert_allclose(np.concatenate([p[k] for p in parts]), one[k], atol=1e-12)


def test_run_health_logs_each_disagreement_once_per_episode_and_diagnostics_count_them():
    from mousepose.pose.fusion import DisagreementLog, GyroReport, count_flags, diagnostic_values

    lines = []
    log = DisagreementLog(lines.append, quiet_s=1.0)
    t = np.arange(0, 5_000_000, 10_000, dtype=np.int64)          # 5 s at 100 reads/s
    g = np.zeros(t.size, np.uint8)
    g[100:150] |= int(GyroFlag.LIFTED)                            # 1.0-1.5 s
    g[400:420] |= int(GyroFlag.LIFTED | GyroFlag.SATURATED)      # 4.0-4.2 s
    for i in range(0, t.size, 33):                                # however the batches come
        log.note(g[i:i + 33], t[i:i + 33])
    assert lines == ["gyro/mice: lifted (the gyro turns, the mice see no floor) at 1.000 s",
                     "gyro/mice: lifted (the gyro turns, the mice see no floor) at 4.000 s",
                     "gyro/mice: gyro saturated (past its range: heading from the mice) at 4.000 s"]
    rep = GyroReport()
    count_flags(rep, g, t)
    rig = load_rig("paper3")
    v = diagnostic_values(GyroFusion(rig).state(), rep)
    assert v["gyro_lifted_reads"] == 70 and v["gyro_saturated_reads"] == 20
    assert v["gyro_bias_dps"].startswith("+0.0000 +- ") and "mice_common_scale" in v
    assert diagnostic_values(None, None) == {}


def test_imu_rates_are_the_gyros_mean_rate_whatever_the_batches(short_drive):
    from mousepose.pose.fusion import GyroRates

    rig, run, reads = short_drive
    ideal = with_gyro(run, GyroModel.ideal())
    due = np.arange(9, ideal.n_reads, 20)             # one /imu message every 20 reads
    rows = []
    g = GyroRates(rig)
    for i in range(0, ideal.n_reads, 77):
        part = drive.chunk(ideal, i, i + 77)
        d = due[(due >= i) & (due < i + 77)] - i
        rows += [(j + i, w, v) for j, w, v in g.rows(part, d, None)]
    one = GyroRates(rig).rows(ideal, due, None)
    np.testing.assert_allclose(np.array(rows), np.array(one), rtol=1e-9, atol=1e-9)
    yaw = run.gt_yaw_rad
    j = np.array([r[0] for r in one])
    true = (yaw[j[1:]] - yaw[j[:-1]]) / ((run.t_us[j[1:]] - run.t_us[j[:-1]]) * 1e-6)
    w = np.array([r[1] for r in one])[1:]
    assert np.max(np.abs(w - true)) < np.radians(1.0 / 131 / 0.02 + 0.01)   # an LSB per window
    # with the fusion's state: its bias and scale out, its sd in the variance
    from mousepose.pose.fusion import GyroState
    st = GyroState(0, 0.6, 0.01, 1.0, 0.0, 1.0, 0.0, 0.0)
    fused = GyroRates(rig).rows(reads, due, st)
    raw = GyroRates(rig).rows(reads, due, None)
    assert np.mean([r[1] for r in raw]) - np.mean([r[1] for r in fused]) == pytest.approx(np.radians(0.6), rel=0.05)
    assert fused[5][2] < raw[5][2]


def test_imu_is_in_the_bag_only_for_a_device_with_a_gyro(tmp_path):
    from rosbags.rosbag2 import Reader
    from mousepose.daemon.options import RunOptions
    from mousepose.daemon.outputs import Outputs
    from mousepose.ros2.bag import typestore

    for imu in (True, False):
        bag = tmp_path / f"bag{imu}"
        out = Outputs(RunOptions(port="x", rig=load_rig("paper3"), capture=None, bag=bag), imu=imu)
        out.imu(1_000_000_000, 0.25, 1e-6)
        out.close()
        with Reader(bag) as r:
            topics = {c.topic: c for c in r.connections}
            assert ("/imu" in topics) is imu
            if imu:
                (conn, t, raw), = list(r.messages(connections=[topics["/imu"]]))
                m = typestore().deserialize_cdr(raw, conn.msgtype)
                assert conn.msgtype == "sensor_msgs/msg/Imu" and t == 1_000_000_000
                assert m.angular_velocity.z == 0.25 and m.angular_velocity_covariance[8] == 1e-6
                assert m.orientation_covariance[0] == -1 and m.header.frame_id == "base_link"
