"""The gyro in files: the rig file's [imu] table, the raw CSV's gz_raw / gyro_ok columns,
simulate --gyro and replay with and without fusion (issue 25 item 5)."""

import numpy as np
import pytest

from mousepose.cli import main
from mousepose.io.rawcsv import RawCsvError, parse_raw_csv, read_raw_csv, write_raw_csv
from mousepose.io.rigfile import RigFileError, format_rig, load_rig, parse_rig
from mousepose.io.tum import read_tum
from mousepose.pose.rig import Imu

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

RIG = "cpi = 800\n[[sensor]]\nx_mm = 0\ny_mm = 50\n[[sensor]]\nx_mm = 50\ny_mm = 0\n"


def test_imu_table_defaults_round_trip_and_refusals():
    assert parse_rig(tomllib.loads(RIG)).imu == Imu(lsb_per_dps=131.0, sign=1, scale=1.0)
    rig = load_rig("paper3").replace(imu=Imu(lsb_per_dps=65.5, sign=-1, scale=1.0123, tick_hz=500.0))
    text = format_rig(rig)
    assert "[imu]" in text and "[imu]" not in format_rig(load_rig("paper3"))
    assert parse_rig(tomllib.loads(text)).imu == rig.imu
    for table, msg in (("sign = 2", "sign must be 1 or -1"), ("lsb_per_dps = 0", "lsb_per_dps"),
                       ("mount = 1", "unknown key"), ('scale = "x"', "scale must be a number"),
                       ("tick_hz = -5", "tick_hz")):
        with pytest.raises(RigFileError, match=msg):
            parse_rig(tomllib.loads(RIG + "[imu]\n" + table + "\n"), "r.toml")


def test_raw_csv_gyro_columns_round_trip(tmp_path):
    t = np.arange(4, dtype=np.int64) * 1000
    dx = np.array([[0, 0], [1, -1], [2, 0], [0, 3]])
    gz = np.array([0, 131, -262, 5])
    gok = np.array([1, 1, 0, 1], bool)
    p = tmp_path / "g.csv"
    write_raw_csv(p, t, dx, dx, gz_raw=gz, gyro_ok=gok)
    r = read_raw_csv(p, 2)
    np.testing.assert_array_equal(r.gz_raw, gz)
    np.testing.assert_array_equal(r.gyro_ok, gok)
    write_raw_csv(p, t, dx, dx, gz_raw=gz)     # gyro_ok optional: every row valid
    assert read_raw_csv(p, 2).gyro_ok.all()
    write_raw_csv(p, t, dx, dx)                # no gyro: nothing new
    r = read_raw_csv(p, 2)
    assert r.gz_raw is None and r.gyro_ok is None and "gz" not in p.read_text()
    with pytest.raises(RawCsvError, match="gyro_ok column without gz_raw"):
        parse_raw_csv("t_us,s0_dx,s0_dy,gyro_ok\n0,0,0,1\n", "x.csv")


def test_simulate_gyro_then_replay_fused_and_not(tmp_path, capsys):
    csv, gt, est, plain, log = (str(tmp_path / n) for n in ("r.csv", "gt.tum", "e.tum", "p.tum", "g.csv"))
    assert main(["simulate", "random", "--rig", "paper3", "--raw-csv", csv, "--tum", gt, "--gyro",
                 "--param", "duration_s=8", "--param", "stop_every_s=4", "--seed", "2"]) == 0
    assert read_raw_csv(csv, 3).gz_raw is not None
    assert main(["replay", "--rig", "paper3", "--raw", csv, "--tum", est, "--gyro-log", log]) == 0
    assert "gyro bias" in capsys.readouterr().err
    rows = np.loadtxt(log, delimiter=",", skiprows=1)
    assert rows.shape[1] == 8 and abs(rows[-1, 1] - 0.6) < 0.1    # the 0.6 dps offset found
    assert main(["replay", "--rig", "paper3", "--raw", csv, "--tum", plain, "--no-fusion"]) == 0
    e, p = read_tum(est), read_tum(plain)
    assert not np.allclose(e.yaw_rad, p.yaw_rad)
    assert main(["replay", "--rig", "paper3", "--raw", csv, "--tum", plain, "--no-fusion",
                 "--gyro-log", log]) == 2
    assert "--gyro-log needs" in capsys.readouterr().err
    assert main(["simulate", "random", "--rig", "paper3", "--raw-csv", csv, "--tum", gt, "--gyro",
                 "--read-period-us", "1500"]) == 2
    assert "multiple of the gyro's 1000 us tick" in capsys.readouterr().err


def test_calibrate_fits_the_gyros_scale_from_the_spins(tmp_path, capsys):
    """Spins recorded with a gyro reading 2.5 % more turn than there was (and its 0.6 dps
    offset): calibrate writes [imu] scale 1.025 within its sd, and the straights change nothing."""
    from mousepose import kinesim
    from mousepose.kinesim.gyro import GyroModel, read_sums

    rig = load_rig("paper3")
    gyro = GyroModel(scale_error=0.025)
    args = ["calibrate", "--rig", "paper3", "--out", str(tmp_path / "cal.toml")]
    for k, (name, params, arg) in enumerate((("straight", {"length_mm": 1000.0}, "--straight"),
                                             ("spin", {"turns": 2.0}, "--spin"),
                                             ("spin", {"turns": -2.0, "turn_deg_s": 120.0}, "--spin"))):
        tr = kinesim.make(name, **params)
        run = kinesim.simulate(rig, tr, seed=k)
        p = tmp_path / f"run{k}.csv"
        write_raw_csv(p, run.t_us, run.dx_counts, run.dy_counts, run.ok,
                      gz_raw=read_sums(tr, gyro, seed=k))
        args += [arg, f"{p}:{params.get('length_mm', params.get('turns'))}"]
    assert main(args) == 0
    assert "gyro: scale 1.02" in capsys.readouterr().out
    imu = load_rig(str(tmp_path / "cal.toml")).imu
    assert abs(imu.scale - 1.025) < max(3 * imu.scale_sd, 5e-4) and imu.scale_sd < 0.002


# A log from another tool, written here from the documented format (io/rawcsv.py's docstring,
# the README's `gz_raw` / `[imu]`), not by mousepose's writer: rows every 10 ms (ten 1 kHz
# ticks each), columns in its own order, no s{i}_ok, no gyro_ok, an extra column of its own.
HAND_RIG = """# another robot: three sensors, chip axes = body axes, the gyro upside down at +-500 dps
cpi = 1000
[[sensor]]
x_mm = 0.0
y_mm = 75.0
[[sensor]]
x_mm = 0.0
y_mm = -75.0
[[sensor]]
x_mm = 120.0
y_mm = 0.0
[imu]
lsb_per_dps = 65.5
sign = -1
"""


def hand_spin_csv(rest_rows=50, spin_rows=100, rest_after=50):
    """0.5 s still, a counter-clockwise spin in place, 0.5 s still. The mice: per row s0 dx
    -45, s1 dx +45, s2 dy +72 counts: a rigid turn of 45 / (75 mm * 1000 / 25.4 counts/mm) =
    0.01524 rad (0.873195 deg) a row about the origin (72 / 120 mm gives the same), 87.3195
    deg in all: the floor reads 3 % short. The gyro: the true 90 dps (0.9 deg a row, 90 deg
    in all): 90 * 65.5 = 5895 LSB a tick, 58950 a row; upside down (sign -1) the chip reads
    -58950, plus its zero-rate offset of +1 dps (65.5 LSB a tick, +655 a row) at rest and
    turning alike: -58295 a row turning, +655 still."""
    lines = ["time_us,gz_raw,s0_dx,s0_dy,s1_dx,s1_dy,s2_dx,s2_dy,battery_mv"]
    t = 0
    for k in range(rest_rows + spin_rows + rest_after + 1):
        turning = rest_rows < k <= rest_rows + spin_rows
        gz = 0 if k == 0 else (-58950 + 655 if turning else 655)
        m = (-45, 0, 45, 0, 0, 72) if turning else (0,) * 6
        lines.append(",".join(str(v) for v in (t, gz, *m, 7400 - k)))
        t += 10_000
    return "\n".join(lines).replace("time_us", "t_us") + "\n"


def test_a_log_of_another_tool_replays_with_its_imu_table(tmp_path, capsys):
    rig, csv = tmp_path / "rig.toml", tmp_path / "log.csv"
    rig.write_text(HAND_RIG)
    csv.write_text(hand_spin_csv())
    r = read_raw_csv(csv, 3)
    assert r.gz_raw[51] == -58295 and r.gyro_ok.all() and r.t_us[1] == 10_000
    fused, mice = tmp_path / "f.tum", tmp_path / "m.tum"
    assert main(["replay", "--rig", str(rig), "--raw", str(csv), "--tum", str(fused)]) == 0
    assert main(["replay", "--rig", str(rig), "--raw", str(csv), "--tum", str(mice),
                 "--no-fusion"]) == 0
    f, m = np.degrees(read_tum(fused).yaw_rad), np.degrees(read_tum(mice).yaw_rad)
    assert abs(m[-1] - 87.3195) < 0.01                   # the mice alone: 3 % short
    # fused: the gyro's 90 deg, its +1 dps offset (body frame -1 dps) measured in the rest
    # before the spin; a sign, scale or tick rate read wrong would give -90, 45 or 900
    assert abs(f[-1] - 90.0) < 0.05, f[-1]
    assert abs(f[50]) < 0.01 and abs(f[100] - 45.0) < 0.3
    assert "gyro bias -1.00" in capsys.readouterr().err
