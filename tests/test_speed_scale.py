"""Issue 24.2: a sensor's speed-dependent scale (rig file ``speed_scale_per_m_s``, k): it reads
``scale (1 - k v)`` of its motion, v its own floor speed in m/s. The simulator reads that way,
every estimator divides it out (batch = live), the rig file round-trips it and refuses a k that
cannot be a fraction lost per m/s."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mousepose import kinesim
from mousepose.io.rigfile import RigFileError, format_rig, load_rig, parse_rig
from mousepose.kinesim.sensors import NoiseModel
from mousepose.pose import EstimatorOptions, Reads, estimate
from mousepose.pose.live import replay
from mousepose.pose.metrics import evaluate
from mousepose.pose.rig import speed_corrected, speed_fraction

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

K = np.array([0.04, 0.09, 0.06])   # the rig: 4, 9 and 6 % lost per m/s


def test_the_rig_file_round_trips_k_and_refuses_nonsense(tmp_path):
    rig = load_rig("paper3").replace(speed_k=K)
    np.testing.assert_allclose(parse_rig(tomllib.loads(format_rig(rig))).speed_k, K)
    assert "speed_scale_per_m_s" not in format_rig(load_rig("paper3"))   # 0: not written
    data = tomllib.loads(format_rig(rig))
    for bad in (1.0, -1.5, float("nan")):
        data["sensor"][1]["speed_scale_per_m_s"] = bad
        with pytest.raises(RigFileError, match="sensor 1"):
            parse_rig(data)


@settings(max_examples=60, deadline=None)
@given(k=st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3),
       speeds=st.lists(st.floats(0.0, 1.2), min_size=2, max_size=30),
       dt_us=st.integers(200, 20_000), heading=st.floats(-np.pi, np.pi))
def test_the_correction_inverts_the_sensors_loss_exactly(k, speeds, dt_us, heading):
    """Counts that are ``1 - k v`` of the true motion at true speed v come back as the true
    motion (the measured speed solved for v), whatever k and speed."""
    rig = load_rig("paper3").replace(speed_k=np.array(k))
    v = np.repeat(np.asarray(speeds)[:, None], 3, axis=1)
    v[0] = 0.0                                     # row 0: no interval, v = 0
    kpm = rig.counts_per_mm
    mm = v * dt_us * 1e-3                          # floor path per read, mm
    true_dx, true_dy = mm * kpm * np.cos(heading), mm * kpm * np.sin(heading)
    f = speed_fraction(rig.speed_k, v)
    t = np.arange(len(speeds), dtype=np.int64) * dt_us
    reads = Reads(t_us=t, dx_counts=true_dx * f, dy_counts=true_dy * f)
    got = speed_corrected(rig, reads)
    np.testing.assert_allclose(got.dx_counts, true_dx, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got.dy_counts, true_dy, rtol=1e-9, atol=1e-9)


@pytest.fixture(scope="module")
def fast_run():
    """An 8 m-class drive at up to ~0.5 m/s on the issue's speed-dependent rig, and the same
    drive on a rig without the effect (the reference for what the estimator can reach)."""
    tr = kinesim.make("random", duration_s=30.0, speed_mm_s=270.0, turn_deg_s=100.0)
    base = load_rig("paper3")
    return (base, kinesim.simulate(base.replace(speed_k=K), tr, seed=3),
            kinesim.simulate(base, tr, seed=3))


def _ate(run, est):
    t = run.t_us * 1e-6
    return evaluate(t, est.xy_mm, est.yaw_rad, t, run.gt_xy_mm, run.gt_yaw_rad).ate_mm


def test_every_estimator_divides_the_speed_loss_out(fast_run):
    base, run, plain = fast_run
    told = base.replace(speed_k=K)
    batch = estimate(told, run.reads(), EstimatorOptions())
    live = replay(told, run.reads(), EstimatorOptions())
    np.testing.assert_allclose(live.xy_mm, batch.xy_mm, rtol=0, atol=1e-6)   # live = batch
    reference = _ate(plain, estimate(base, plain.reads(), EstimatorOptions()))
    nominal = _ate(run, estimate(base, run.reads(), EstimatorOptions()))
    assert _ate(run, batch) <= 1.5 * reference + 0.5
    assert nominal > 10 * _ate(run, batch)      # the effect is real: ignored, it costs
    # the simulator reads the loss: noise-free, each sensor's path is short by 1 - k v (v up
    # to ~0.8 m/s on this drive), more for the sensor with the larger k
    exact = kinesim.simulate(told, run.trajectory, noise=NoiseModel.off(), seed=0)
    ideal = kinesim.simulate(base, run.trajectory, noise=NoiseModel.off(), seed=0)
    lost = 1.0 - (np.abs(exact.motion_counts).sum(axis=(0, 2))
                  / np.abs(ideal.motion_counts).sum(axis=(0, 2)))
    assert np.all(lost > 0.1 * K) and np.all(lost < 0.8 * K) and np.argmax(lost) == 1


def _calibration_runs(true, push_m_s, spin_rad_s, seed=0, **kw):
    from mousepose.bench.selfcal import speed_calibration_runs

    return speed_calibration_runs(true, push_m_s, spin_rad_s, seed, **kw)


def test_calibrate_fits_k_from_runs_at_several_speeds_and_says_when_it_cannot():
    """The issue's calibration: pushes of 1 m at 0.15, 0.35 and 0.6 m/s and spins of 2 turns at
    1.6 and 4 rad/s on a rig losing 4, 9 and 6 % per m/s: k within 3 of its sd (and 0.005) of
    the truth, the scales right to 0.1 %, the residuals down by 10x; runs at one speed leave k
    at 0 with one line saying why."""
    from mousepose.pose.calibration import calibrate_speed

    base = load_rig("paper3")
    true = base.replace(speed_k=K, scale=np.array([1.02, 0.98, 1.01]))
    fit = calibrate_speed(base, _calibration_runs(true, (0.15, 0.35, 0.6), (1.6, 4.0)))
    assert fit.observable.all() and fit.note == ""
    assert np.all(np.abs(fit.k - K) <= np.maximum(3 * fit.sd, 0.005)) and np.all(fit.sd < 0.005)
    np.testing.assert_allclose(fit.calibration.rig.scale, true.scale, rtol=1e-3)
    assert (np.nanmax(fit.calibration.residual_rel)
            < 0.1 * np.nanmax(fit.plain.residual_rel))
    one = calibrate_speed(base, _calibration_runs(true, (0.35, 0.35), (4.0, 4.0)))
    assert not one.observable.any() and np.all(one.k == 0)
    assert "do not span two speeds" in one.note
    assert one.calibration.rig.speed_k.tolist() == [0.0, 0.0, 0.0]


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 10_000), scale=st.lists(st.floats(0.95, 1.05), min_size=3, max_size=3),
       k=st.lists(st.floats(0.03, 0.1), min_size=3, max_size=3))
def test_calibrates_scale_sd_is_the_runs_least_and_honest(seed, scale, k):
    """calibrate's sd of each sensor's reading where the runs know it best (``best_sd`` at
    ``best_m_s``) is the runs' Cramer-Rao sd under the noise model (what any calibration from
    them is left with: from the true motion here, from the reads as measured there; at least
    0.8x, at most 3x with the residuals' inflation), and the calibrated reading is within 5 of
    it of the truth there."""
    from mousepose.bench.selfcal import calibration_covariance
    from mousepose.pose.calibration import best_known_scale, calibrate_speed

    true = load_rig("paper3").replace(speed_k=np.array(k), scale=np.array(scale))
    runs = ((0.15, 0.6), (1.6, 4.0))
    fit = calibrate_speed(load_rig("paper3"),
                          _calibration_runs(true, *runs, seed=seed, length_mm=300.0, turns=1.0))
    assert np.all(fit.k != 0)
    _, least = best_known_scale(calibration_covariance(true, *runs, length_mm=300.0, turns=1.0),
                                true.scale, true.speed_k)
    assert np.all(fit.best_sd >= 0.8 * least) and np.all(fit.best_sd <= 3 * least)
    rig, v = fit.calibration.rig, fit.best_m_s
    err = rig.scale * (1 - rig.speed_k * v) / (true.scale * (1 - true.speed_k * v)) - 1
    assert np.all(np.abs(err) <= 5 * fit.best_sd)
    assert np.all(fit.scale_sd > fit.best_sd)   # at rest, k's error adds


def test_calibration_given_the_true_k_recovers_the_rig():
    """``calibrate_given_k`` (the speed case's reference: an estimator told the true speed
    dependence) on noise-free runs of the issue's rig: scales, mount angles and positions of
    the true rig (the plain fit, k = 0, is ~2 % low on scale: it folds the loss at the runs'
    speeds into it); the rig it returns carries that k."""
    from mousepose.kinesim.sensors import NoiseModel
    from mousepose.pose.calibration import Run, calibrate, calibrate_given_k

    base = load_rig("paper3")
    true = base.replace(speed_k=K, scale=np.array([1.02, 0.98, 1.01]),
                        angles_rad=base.angles_rad + np.radians([1.0, -2.0, 0.5]))
    runs = []
    for j, v in enumerate((0.15, 0.6)):
        r = kinesim.simulate(true, kinesim.make("straight", length_mm=500.0, speed_mm_s=1e3 * v),
                             noise=NoiseModel.off(), seed=j)
        runs.append(Run("straight", 500.0, r.dx_counts, r.dy_counts, r.ok, "push", r.t_us))
    r = kinesim.simulate(true, kinesim.make("spin", turns=1.0, turn_deg_s=90.0),
                         noise=NoiseModel.off(), seed=5)
    runs.append(Run("spin", 2 * np.pi, r.dx_counts, r.dy_counts, r.ok, "spin", r.t_us))
    cal = calibrate_given_k(base, runs, K).rig
    np.testing.assert_allclose(cal.scale, true.scale, rtol=2e-4)
    np.testing.assert_allclose(cal.angles_rad, true.angles_rad, atol=1e-4)
    np.testing.assert_allclose(cal.positions_mm, true.positions_mm, atol=0.1)
    np.testing.assert_array_equal(cal.speed_k, K)
    plain = calibrate(base, runs).rig
    assert np.all(plain.scale < true.scale * (1 - 0.01))


def test_k_fit_does_not_invent_a_speed_dependence():
    """A rig without the effect, runs at several speeds: every k within 3 sd of 0."""
    from mousepose.pose.calibration import calibrate_speed

    base = load_rig("paper3")
    fit = calibrate_speed(base, _calibration_runs(base, (0.15, 0.6), (1.6, 4.0), seed=4))
    assert np.all(np.abs(fit.k) <= 3 * fit.sd + 1e-12)


def test_health_flags_a_sensor_past_the_chips_rated_speed():
    """Issue 24.3: the PAW3204 family is rated for 28-30 in/s; a sensor whose floor speed (its
    counts over the read's interval, the CPI's counts per mm) passes 0.71 m/s is degraded with
    that reason, and back to ok once it slows down (after hold_ms)."""
    from mousepose.daemon.health import CHIP_MAX_SPEED_M_S, Health, HealthMonitor
    from mousepose.pose.rig import floor_speed_m_s
    from mousepose.protocol import ST_MOTION, ST_OK, ST_QFRESH

    assert abs(CHIP_MAX_SPEED_M_S - 0.7112) < 1e-9
    rig = load_rig("paper3")
    F = 2000
    t = np.arange(F, dtype=np.int64) * 1000
    v = np.full((F, 3), 0.3)
    v[500:900, 2] = 0.8                                  # sensor 2 past the limit for 0.4 s
    counts = v * 1e-3 * 1e3 * rig.counts_per_mm          # mm per 1 ms read, in counts
    speed = floor_speed_m_s(rig, Reads(t_us=t, dx_counts=counts, dy_counts=np.zeros((F, 3))))
    np.testing.assert_allclose(speed[1:], v[1:], rtol=1e-12)
    mon = HealthMonitor(3)
    st = np.full((F, 3), ST_OK | ST_MOTION | ST_QFRESH)
    trs = mon.update_batch(t, st, np.full((F, 3), 100), speed_m_s=speed)
    assert [(tr.sensor, tr.new, tr.t_us) for tr in trs] == [
        (2, Health.DEGRADED, 500_000), (2, Health.OK, 899_000 + 500_000 + 1000)]
    assert trs[0].reason.startswith("too fast: 0.80 m/s over the chip's rated 0.71 m/s")


def test_a_daemon_driven_past_the_chips_speed_says_so(tmp_path, capfd):
    """On the virtual rig: a 0.9 m/s push is logged as too fast for each sensor."""
    from mousepose.cli import main

    url = ("sim://straight?length_mm=450&speed_mm_s=900&rig=paper3&speed=fast&end=close")
    assert main(["run", "--port", url, "--rig", "paper3", "--out", str(tmp_path / "D"),
                 "--no-reconnect"]) == 0
    out = capfd.readouterr()
    text = out.out + out.err
    for i in range(3):   # (crossed while it speeds up to 0.9 m/s)
        assert f"sensor {i}: ok -> degraded (too fast: 0." in text
        assert f"sensor {i}: degraded -> ok" in text


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10_000), bend=st.floats(-3.0, 3.0), which=st.integers(0, 2))
def test_a_push_that_turns_is_seen_against_the_others(seed, bend, which):
    """Three 300 mm pushes, one of them turning by ``bend`` deg over its length: ``push_turns``
    finds each push's turn less the pushes' mean (the common part is in the fitted scales and
    angles) within 4 of its sd, and calibrate warns when one is past 0.25 deg and 4 sd (a bend
    of 0.2 deg or less: never; past 2 deg: always)."""
    from mousepose.pose.calibration import Run, calibrate, push_turn_warnings, push_turns

    base = load_rig("paper3")
    true = base.replace(scale=np.array([1.02, 0.98, 1.01]))
    runs = []
    for j in range(3):
        r = kinesim.simulate(true, kinesim.make("straight", length_mm=300.0, speed_mm_s=200.0,
                                                turn_deg=bend if j == which else 0.0), seed=seed + j)
        runs.append(Run("straight", 300.0, r.dx_counts, r.dy_counts, r.ok, f"push {j}", r.t_us))
    for j, w in enumerate((90.0, 180.0)):
        r = kinesim.simulate(true, kinesim.make("spin", turns=1.0, turn_deg_s=w), seed=seed + 5 + j)
        runs.append(Run("spin", 2 * np.pi, r.dx_counts, r.dy_counts, r.ok, f"spin {j}", r.t_us))
    rig = calibrate(base, runs).rig
    turns = push_turns(rig, runs)
    want = np.where(np.arange(3) == which, bend, 0.0) - bend / 3
    assert [j for j, _, _ in turns] == [0, 1, 2]
    for (_, t, sd), w in zip(turns, want):
        assert abs(t - w) <= 4 * sd + 0.05
    warned = push_turn_warnings(rig, runs)
    if abs(bend) <= 0.2:
        assert warned == []
    if abs(bend) > 2.0:
        assert len(warned) == 1 and "push straighter" in warned[0]
