"""The gyro error model (kinesim/gyro.py) the host simulator and the virtual rig's MPU-6050 share:
sums of readings integrate the turn, the sign is REP-103's, and each error term has the size
its parameter says."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mousepose.kinesim import gyro, trajectories

IDEAL = gyro.GyroModel.ideal()


def _turned_deg(sums, model=IDEAL, tick_s=1e-3):
    """A sum of readings (LSB, one per tick) times the tick is the angle turned."""
    return float(np.sum(sums)) / model.lsb_per_dps * tick_s


def test_an_ideal_gyro_sums_a_spin_to_its_angle():
    traj = trajectories.make("spin", turns=1.0, turn_deg_s=90.0)
    sums = gyro.read_sums(traj, IDEAL)
    assert sums.shape == (traj.n_reads,) and sums.dtype == np.int64
    assert sums[0] == 0
    # one rounding of at most half an LSB per tick: far below 0.01 deg over the whole turn here
    assert _turned_deg(sums) == pytest.approx(360.0, abs=0.01)


@settings(max_examples=25, deadline=None)
@given(turns=st.floats(-1.5, 1.5).filter(lambda t: abs(t) > 0.01),
       rate=st.floats(20.0, 240.0))
def test_sums_integrate_any_spin_within_the_rounding_bound(turns, rate):
    traj = trajectories.make("spin", turns=turns, turn_deg_s=rate)
    sums = gyro.read_sums(traj, IDEAL)
    ticks = traj.n_reads - 1  # 1 kHz reads: one tick per read
    bound = 0.5 * ticks / IDEAL.lsb_per_dps * 1e-3  # half an LSB per tick, in degrees
    assert abs(_turned_deg(sums) - 360.0 * turns) <= bound
    # counter-clockwise (positive turns) reads positive: REP-103, z up
    assert math.copysign(1.0, _turned_deg(sums)) == math.copysign(1.0, turns)


def test_the_chips_sign_follows_the_turn_at_every_tick():
    traj = trajectories.make("spin", turns=-0.5, turn_deg_s=90.0)
    rates = gyro.tick_rates_rad_s(traj, 1000)
    raw = IDEAL.readings(rates, 1e-3)
    turning = np.abs(rates) > math.radians(10.0)
    assert turning.any()
    assert np.all(np.sign(raw[turning]) == np.sign(rates[turning])) and np.all(raw[turning] < 0)


def test_bias_and_noise_have_their_stated_size_at_stillness():
    model = gyro.GyroModel(bias_dps=0.6, bias_rw_dps_per_sqrt_s=0.0,
                           noise_density_dps_per_sqrt_hz=0.005, bandwidth_hz=188.0)
    raw = model.readings(np.zeros(200_000), 1e-3, seed=3).astype(float)
    assert raw.mean() / model.lsb_per_dps == pytest.approx(0.6, abs=0.002)
    # a reading: white noise of 0.005 dps/sqrt(Hz) over the 500 Hz the readings resolve,
    # through a first-order low-pass at 188 Hz sampled every ms: a = exp(-2 pi 188 / 1000),
    # RMS 0.005 sqrt(500) sqrt((1 - a) / (1 + a)) = 0.081 dps (10.7 LSB)
    a = math.exp(-2 * math.pi * 188.0 / 1000)
    sd_dps = 0.005 * math.sqrt(500.0) * math.sqrt((1 - a) / (1 + a))
    assert raw.std() / model.lsb_per_dps == pytest.approx(sd_dps, rel=0.05)
    # the sum of a second's readings (its angle, deg): the density's DC level integrated,
    # 0.005 / sqrt(2) deg (one-sided density), not the 0.0022 of independent readings
    angle = (raw - raw.mean()).reshape(-1, 1000).sum(axis=1) / model.lsb_per_dps / 1000
    assert angle.std() == pytest.approx(0.005 / math.sqrt(2), rel=0.12)
    assert model.angle_random_walk_dps_per_sqrt_s(1e-3) == pytest.approx(0.005 / math.sqrt(2))


def test_bias_drift_is_a_random_walk_of_the_stated_density():
    model = gyro.GyroModel(bias_dps=0.0, bias_rw_dps_per_sqrt_s=0.05,
                           noise_density_dps_per_sqrt_hz=0.0)
    # 200 independent 100 s walks at 1 kHz: the bias after 100 s has sd 0.05 * sqrt(100) dps
    ends = [model.readings(np.zeros(100_000), 1e-3, seed=s)[-1] / model.lsb_per_dps
            for s in range(200)]
    assert np.std(ends) == pytest.approx(0.5, rel=0.15)


def test_scale_error_reads_that_much_more_turn():
    traj = trajectories.make("spin", turns=1.0, turn_deg_s=90.0)
    model = gyro.GyroModel(bias_dps=0.0, bias_rw_dps_per_sqrt_s=0.0,
                           noise_density_dps_per_sqrt_hz=0.0, scale_error=0.01)
    assert _turned_deg(gyro.read_sums(traj, model)) == pytest.approx(363.6, abs=0.02)


def test_readings_saturate_at_the_16_bit_register():
    raw = IDEAL.readings(np.radians([300.0, -300.0, 200.0]), 1e-3)
    assert raw.dtype == np.int16
    assert raw.tolist() == [32767, -32768, 26200]  # 200 dps * 131 LSB/dps fits


def test_same_seed_same_readings_other_seed_other_noise():
    traj = trajectories.make("spin", turns=0.25)
    a = gyro.read_sums(traj, gyro.GyroModel(), seed=7)
    b = gyro.read_sums(traj, gyro.GyroModel(), seed=7)
    c = gyro.read_sums(traj, gyro.GyroModel(), seed=8)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_a_read_spanning_several_ticks_sums_them():
    traj = trajectories.make("spin", read_period_us=4000, turns=0.5, turn_deg_s=90.0)
    sums = gyro.read_sums(traj, IDEAL, tick_us=1000)
    assert sums.shape == (traj.n_reads,)
    assert _turned_deg(sums) == pytest.approx(180.0, abs=0.01)
    with pytest.raises(ValueError):
        gyro.read_sums(trajectories.make("spin", read_period_us=1500, turns=0.1), IDEAL, tick_us=1000)


@settings(max_examples=20, deadline=None)
@given(cuts=st.lists(st.integers(0, 3000), max_size=6))
def test_a_stream_in_pieces_reads_the_whole(cuts):
    # GyroStream (the virtual rig streams its chip's readings): the bias walk and the
    # low-pass's history carried over any split
    model = gyro.GyroModel(bias_rw_dps_per_sqrt_s=0.01)
    rates = np.radians(30.0) * np.sin(np.arange(3000) / 200.0)
    whole = model.measured_lsb(rates, 1e-3, seed=9)
    stream = gyro.GyroStream(model, 1e-3, 9, rates.size)
    edges = [0, *sorted(cuts), rates.size]
    parts = [stream(rates[a:b]) for a, b in zip(edges, edges[1:])]
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-9)
