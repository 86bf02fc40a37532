"""Calibration properties (hypothesis): exact recovery from noise-free runs of any rig, and
independence from run lengths, spin directions and the nominal values it starts from."""

import math

import numpy as np
from hypothesis import assume, example, given, settings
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


# -- the sanity checks (issue 11): they accept honest runs and catch each contradiction -----

import pytest  # noqa: E402

from mousepose.pose.calibration import CalibrationError, calibrate_checked, check_runs  # noqa: E402


def nominal_near(true, seed):
    """What a user's nominal rig is: the truth within a few mm, degrees and per cent."""
    rng = np.random.default_rng(seed + 1)
    n = true.n_sensors
    return true.replace(positions_mm=true.positions_mm + rng.uniform(-5, 5, (n, 2)),
                        angles_rad=true.angles_rad + np.radians(rng.uniform(-3, 3, n)),
                        scale=true.scale * (1 + rng.uniform(-0.05, 0.05, n)))


def spread_rig(seed, n):
    """A rig whose sensors are not all near one point (a spin must be told from a push)."""
    rig = rig_from(seed, n)
    return rig.replace(positions_mm=rig.positions_mm + np.sign(rig.positions_mm) * 40)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 8),
       lengths=st.lists(st.floats(100, 3000), min_size=2, max_size=3),
       turns=st.lists(st.sampled_from([-3.0, -1.0, 1.0, 2.0]), min_size=2, max_size=3))
def test_honest_runs_pass_the_checks_without_warnings(seed, n, lengths, turns):
    true = spread_rig(seed, n)
    cal, warnings = calibrate_checked(nominal_near(true, seed), runs_for(true, lengths, turns))

    assert warnings == []
    np.testing.assert_allclose(cal.rig.scale, true.scale, rtol=1e-9)


KIND_MESSAGE = {"straight": "looks like a spin, given as --straight",
                "spin": "looks like a straight push, given as --spin"}


# rigs where a free rigid fit of the net motion called the spin a push backwards (88, 2), took
# it as a push (926, 3 and 75, 3) or the push as a spin (689, 3): found by HYPOTHESIS_PROFILE=explore
@example(seed=88, n=2, swap="straight")
@example(seed=926, n=3, swap="straight")
@example(seed=75, n=3, swap="straight")
@example(seed=689, n=3, swap="spin")
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 8), swap=st.sampled_from(["straight", "spin"]))
def test_a_run_given_as_the_other_kind_is_refused(seed, n, swap):
    true = spread_rig(seed, n)
    straight, spin = runs_for(true, [1000.0], [1.0])
    if swap == "straight":   # the spin's counts given as a straight push
        runs = [Run("straight", 1000.0, spin.dx_counts, spin.dy_counts), straight]
    else:
        runs = [spin, Run("spin", 2 * math.pi, straight.dx_counts, straight.dy_counts)]
    with pytest.raises(CalibrationError, match=f"^{runs[0 if swap == 'straight' else 1].label or swap} "
                                               f"{KIND_MESSAGE[swap]}: the counts fit"):
        check_runs(nominal_near(true, seed), runs)


@example(seed=1885, n=2)   # two sensors close together on the y axis: a spin moves them along -x
@example(seed=173, n=2)
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 8))
def test_a_spin_given_as_a_straight_is_never_blamed_on_the_direction_alone(seed, n):
    """Any rig, sensors anywhere: a spin given as --straight is refused as a spin, or, where
    the sensors sit so that a spin and a push move them alike, whatever is said names that."""
    true = rig_from(seed, n)
    straight, spin = runs_for(true, [1000.0], [1.0])
    runs = [Run("straight", 1000.0, spin.dx_counts, spin.dy_counts), straight]
    try:
        said = check_runs(nominal_near(true, seed), runs)[0]
    except CalibrationError as exc:
        said = str(exc)

    assert said.startswith("straight looks like a spin, given as --straight") or \
        "with this rig's sensors the counts fit a push" in said, said


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 8), turns=st.sampled_from([-2.0, 1.0, 3.0]))
def test_a_spin_sign_against_the_counts_is_refused(seed, n, turns):
    true = spread_rig(seed, n)
    straight, spin = runs_for(true, [1000.0], [turns])
    lying = Run("spin", -spin.amount, spin.dx_counts, spin.dy_counts)
    with pytest.raises(CalibrationError, match=f"give {turns:g}$"):
        check_runs(nominal_near(true, seed), [straight, lying])


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(3, 8), data=st.data())
def test_a_wrong_flip_y_is_refused_unless_the_runs_cannot_see_it(seed, n, data):
    """Straights along x and spins see a mirror only through the nominal mount: a sensor at
    x = 0 mounted at 0 or 180 deg looks the same either way (then nothing can be said)."""
    true = spread_rig(seed, n)
    j = data.draw(st.integers(0, n - 1))
    flips = true.flip_y.copy()
    flips[j] = not flips[j]
    nominal = nominal_near(true, seed).replace(flip_y=flips)
    runs = runs_for(true, [1000.0, 1500.0], [1.0, -2.0])
    mirror_angle_deg = abs(math.degrees(float(wrap_angle(2 * true.angles_rad[j]))))
    visible = mirror_angle_deg > 20 + 6 or 2 * abs(true.positions_mm[j, 0]) > 20 + 10
    assume(visible)
    with pytest.raises(CalibrationError, match=f"sensor {j}: flip_y = {str(bool(flips[j])).lower()} contradicts"):
        calibrate_checked(nominal, runs)
