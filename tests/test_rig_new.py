"""`mousepose rig new`: mounts and mirrors from two pushes; refuses pushes that cannot tell."""

import contextlib
import io
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mousepose import kinesim
from mousepose.cli import main
from mousepose.io.rawcsv import write_raw_csv
from mousepose.io.rigfile import load_rig
from mousepose.pose import Rig
from mousepose.pose.mounts import MountError, mounts_from_pushes, positions_from_spin
from mousepose.pose.se2 import wrap_angle


def cli(*args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


def random_rig(seed, n):
    rng = np.random.default_rng(seed)
    return Rig(cpi=1000, positions_mm=rng.uniform(-200, 200, (n, 2)),
               angles_rad=rng.uniform(-math.pi, math.pi, n), flip_y=rng.random(n) < 0.5,
               scale=rng.uniform(0.9, 1.1, n))


def push(rig, seed, **params):
    r = kinesim.simulate(rig, kinesim.make("straight", **params), seed=seed)
    return r.dx_counts, r.dy_counts


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 8), length=st.floats(80, 400))
def test_two_pushes_give_every_mount_and_mirror(seed, n, length):
    rig = random_rig(seed, n)
    m = mounts_from_pushes(rig.cpi, push(rig, seed, length_mm=length),
                           push(rig, seed + 1, length_mm=length, heading_deg=90))

    assert list(m.flip_y) == list(rig.flip_y)
    assert np.max(np.degrees(np.abs(wrap_angle(m.angles_rad - rig.angles_rad)))) < 1.0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 8))
def test_a_spin_gives_the_positions_to_the_scale_error(seed, n):
    rig = random_rig(seed, n).replace(scale=np.ones(n))
    m = mounts_from_pushes(rig.cpi, push(rig, seed, length_mm=200), push(rig, seed + 1, length_mm=200, heading_deg=90))
    r = kinesim.simulate(rig, kinesim.make("spin", turns=1.0), seed=seed)
    pos = positions_from_spin(rig.cpi, m, r.dx_counts, r.dy_counts, 2 * math.pi)

    assert np.max(np.linalg.norm(pos - rig.positions_mm, axis=1)) < 0.01 * 283 + 1.0


@pytest.mark.parametrize("forward, left, message", [
    (dict(length_mm=30), dict(length_mm=200, heading_deg=90), "the forward push moved only 30 mm: too short"),
    (dict(length_mm=200, turn_deg=20), dict(length_mm=200, heading_deg=90), "the pushes were too curved"),
    (dict(length_mm=200), dict(length_mm=200, heading_deg=10), "the second push went"),
])
def test_pushes_that_cannot_tell_the_mounts_are_refused(forward, left, message):
    rig = load_rig("paper3")
    with pytest.raises(MountError, match=message):
        mounts_from_pushes(rig.cpi, push(rig, 1, **forward), push(rig, 2, **left))


def test_rig_new_from_two_recordings_and_a_spin_writes_a_commented_rig(tmp_path):
    true = load_rig("rect4")
    for name, traj, params in (("fwd", "straight", dict(length_mm=200)),
                               ("left", "straight", dict(length_mm=200, heading_deg=90)),
                               ("spin", "spin", dict(turns=1.0))):
        r = kinesim.simulate(true, kinesim.make(traj, **params), seed=3)
        write_raw_csv(tmp_path / f"{name}.csv", r.t_us, r.dx_counts, r.dy_counts, r.ok)

    rc, out, err = cli("rig", "new", "--forward", tmp_path / "fwd.csv", "--left", tmp_path / "left.csv",
                       "--spin", f"{tmp_path}/spin.csv:1", "--out", tmp_path / "rig.toml")

    assert rc == 0, err
    made = load_rig(tmp_path / "rig.toml")
    assert list(made.flip_y) == list(true.flip_y)
    assert np.max(np.degrees(np.abs(wrap_angle(made.angles_rad - true.angles_rad)))) < 0.5
    assert np.max(np.linalg.norm(made.positions_mm - true.positions_mm, axis=1)) < 2.0
    text = (tmp_path / "rig.toml").read_text()
    assert text.startswith("# Made by `mousepose rig new` from pushes recorded in")
    assert text.count("# sensor ") == 4 and "mirrored" in text
    assert out.splitlines()[-1] == f"wrote {tmp_path / 'rig.toml'}"


def test_rig_new_refuses_a_short_push_on_the_device_and_writes_nothing(tmp_path):
    rc, _, err = cli("rig", "new", "--port", "sim://pushes?rig=paper3&speed=fast&length_mm=30",
                     "--positions", "0,75 0,-75 120,0", "--out", tmp_path / "rig.toml", "--yes")

    assert rc == 2 and not (tmp_path / "rig.toml").exists()
    assert err.strip() == ("mousepose rig: the forward push moved only 30 mm: too short to tell the "
                           "mounts, push about 200 mm (at least 50) along a ruler")


def test_rig_new_refuses_a_curved_push_on_the_device(tmp_path):
    rc, _, err = cli("rig", "new", "--port", "sim://pushes?rig=paper3&speed=fast&turn_deg=25",
                     "--positions", "0,75 0,-75 120,0", "--out", tmp_path / "rig.toml", "--yes")

    assert rc == 2 and not (tmp_path / "rig.toml").exists()
    assert err.startswith("mousepose rig: the pushes were too curved: the robot turned during them")


def test_rig_new_wants_one_position_per_sensor(tmp_path):
    rig = load_rig("paper3")
    for name, params in (("f", dict(length_mm=200)), ("l", dict(length_mm=200, heading_deg=90))):
        r = kinesim.simulate(rig, kinesim.make("straight", **params))
        write_raw_csv(tmp_path / f"{name}.csv", r.t_us, r.dx_counts, r.dy_counts)

    rc, _, err = cli("rig", "new", "--forward", tmp_path / "f.csv", "--left", tmp_path / "l.csv",
                     "--positions", "0,75 0,-75", "--out", tmp_path / "rig.toml")

    assert rc == 2 and "--positions gives 2 sensors, the pushes show 3" in err
