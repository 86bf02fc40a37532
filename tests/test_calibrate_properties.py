"""Calibration properties (hypothesis): exact recovery from noise-free runs of any rig, and
independence from run lengths, spin directions and the nominal values it starts from."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mousepose.pose import Rig
from mousepose.pose.calibration import Run, calibrate
from mousepose.pose.se2 import wrap_angle


def rig_from(seed, n):
    rng = np.random.default_rng(seed)
    return Rig(cpi=float(rng.choice([800, 1000, 1300, 1600])),
               positions_mm=rng.uniform(-200, 200, (n, 2)),
               angles_rad=rng.uniform(-math.pi, math.pi, n), flip_y=rng.random(n) < 0.5,
               scale=rng.uniform(0.85, 1.15, n))


def total_counts(rig, u_total):
    """Counts over a run whose sensor displacement sums are u_total (N, 2), split into reads
    (the split does not matter: the model is linear)."""
    c = np.einsum("nij,nj->ni", rig.body_to_counts_matrices(), u_total)
    parts = np.array([0.2, 0.5, 0.3])[:, None]
    return parts * c[None, :, 0], parts * c[None, :, 1]


def runs_for(rig, lengths, turns):
    runs = []
    for L in lengths:
        dx, dy = total_counts(rig, np.tile([L, 0.0], (rig.n_sensors, 1)))
        runs.append(Run("straight", L, dx, dy))
    for t in turns:
        th = 2 * math.pi * t
        u = th * np.column_stack([-rig.positions_mm[:, 1], rig.positions_mm[:, 0]])
        dx, dy = total_counts(rig, u)
        runs.append(Run("spin", th, dx, dy))
    return runs


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 8),
       lengths=st.lists(st.floats(100, 3000), min_size=1, max_size=3),
       turns=st.lists(st.sampled_from([-3.0, -1.0, -0.5, 0.5, 1.0, 2.0]), min_size=1, max_size=3))
def test_exact_recovery_without_noise(seed, n, lengths, turns):
    true = rig_from(seed, n)
    # the nominal rig only contributes cpi and flips: start it far from the truth
    nominal = true.replace(positions_mm=np.zeros((n, 2)), angles_rad=np.zeros(n), scale=np.ones(n))
    cal = calibrate(nominal, runs_for(true, lengths, turns))
    np.testing.assert_allclose(cal.rig.scale, true.scale, rtol=1e-9)
    np.testing.assert_allclose(wrap_angle(cal.rig.angles_rad - true.angles_rad), 0, atol=1e-9)
    np.testing.assert_allclose(cal.rig.positions_mm, true.positions_mm, atol=1e-7)
    assert np.nanmax(cal.residual_rel) < 1e-9


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), phi=st.floats(-math.pi, math.pi))
def test_rotating_the_rig_rotates_the_calibrated_mounts(seed, phi):
    """The same sensors turned by phi on the body: angles +phi, positions turned by phi."""
    true = rig_from(seed, 4)
    c, s = math.cos(phi), math.sin(phi)
    turned = true.replace(positions_mm=true.positions_mm @ np.array([[c, s], [-s, c]]),
                          angles_rad=true.angles_rad + phi)
    a = calibrate(true, runs_for(true, [1000.0], [1.0])).rig
    b = calibrate(turned, runs_for(turned, [1000.0], [1.0])).rig
    np.testing.assert_allclose(wrap_angle(b.angles_rad - a.angles_rad - phi), 0, atol=1e-9)
    np.testing.assert_allclose(b.positions_mm, a.positions_mm @ np.array([[c, s], [-s, c]]), atol=1e-7)
    np.testing.assert_allclose(b.scale, a.scale, rtol=1e-12)
