"""Calibration recovers the simulator's hidden parameters (noise on) and refuses bad run sets."""

import math

import numpy as np
import pytest

from mousepose import kinesim
from mousepose.cli import main
from mousepose.pose.calibration import CalibrationError, Run, calibrate
from mousepose.pose.se2 import wrap_angle
from mousepose.io.rawcsv import write_raw_csv
from mousepose.io.rigfile import load_rig


def hidden(nominal, seed):
    rng = np.random.default_rng(seed)
    n = nominal.n_sensors
    return nominal.replace(scale=nominal.scale * (1 + rng.uniform(-0.06, 0.06, n)),
                           angles_rad=nominal.angles_rad + np.radians(rng.uniform(-4, 4, n)),
                           positions_mm=nominal.positions_mm + rng.uniform(-6, 6, (n, 2)))


def sim_runs(true, seed):
    runs = []
    for k, L in enumerate((2000.0, 2000.0)):
        r = kinesim.simulate(true, kinesim.make("straight", length_mm=L), seed=seed + k)
        runs.append(("straight", L, r))
    for k, turns in enumerate((2.0, -2.0)):
        r = kinesim.simulate(true, kinesim.make("spin", turns=turns), seed=seed + 10 + k)
        runs.append(("spin", turns, r))
    return runs


@pytest.mark.parametrize("rig_name, seed", [("paper3", 1), ("ring8", 2)])
def test_recovers_hidden_parameters_with_noise_on(rig_name, seed):
    nominal = load_rig(rig_name)
    true = hidden(nominal, seed)
    runs = [Run(k, a if k == "straight" else 2 * math.pi * a, r.dx_counts, r.dy_counts, r.ok)
            for k, a, r in sim_runs(true, seed)]
    cal = calibrate(nominal, runs)
    assert np.max(np.abs(cal.rig.scale / true.scale - 1)) < 0.002
    assert np.max(np.degrees(np.abs(wrap_angle(cal.rig.angles_rad - true.angles_rad)))) < 0.2
    assert np.max(np.linalg.norm(cal.rig.positions_mm - true.positions_mm, axis=1)) < 1.0
    assert np.nanmax(cal.residual_rel) < 0.005


def test_cli_writes_a_rig_that_loads(tmp_path, capsys):
    nominal = load_rig("paper3")
    true = hidden(nominal, 7)
    args = ["calibrate", "--rig", "paper3", "--out", str(tmp_path / "cal.toml")]
    for k, a, r in sim_runs(true, 7):
        p = tmp_path / f"{k}{a}.csv"
        write_raw_csv(p, r.t_us, r.dx_counts, r.dy_counts, r.ok)
        args += [f"--{k}", f"{p}:{a:g}"]
    assert main(args) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    # sensors, was, runs; each sensor's scale and its sd; then (all runs at one speed) the
    # line saying k stays 0, each run
    assert lines[0].startswith("sensor") and len(lines) == 1 + 2 * 3 + 1 + 4 + 3 + 1 + 1 + 4
    assert all(lines[12 + i].startswith(f"sensor {i}: scale ") and " +- " in lines[12 + i]
               for i in range(3))
    assert "speed_scale_per_m_s stays 0" in lines[15] and "do not span two speeds" in lines[15]
    assert "speed_scale_per_m_s" not in (tmp_path / "cal.toml").read_text()
    cal = load_rig(tmp_path / "cal.toml")
    assert np.max(np.abs(cal.scale / true.scale - 1)) < 0.002
    assert np.max(np.linalg.norm(cal.positions_mm - true.positions_mm, axis=1)) < 1.0


def test_refuses_when_runs_cannot_determine_a_parameter(tmp_path, capsys):
    nominal = load_rig("paper3")
    r = kinesim.simulate(nominal, kinesim.make("straight", length_mm=500.0))
    with pytest.raises(CalibrationError, match="no spin run: sensor positions cannot be determined"):
        calibrate(nominal, [Run("straight", 500.0, r.dx_counts, r.dy_counts)])
    with pytest.raises(CalibrationError, match="no straight run"):
        calibrate(nominal, [Run("spin", 1.0, r.dx_counts, r.dy_counts)])
    ok = np.ones_like(r.ok)
    ok[10, 1] = False
    s = kinesim.simulate(nominal, kinesim.make("spin", turns=1.0))
    with pytest.raises(CalibrationError, match="sensor 1: not-ok in every straight run"):
        calibrate(nominal, [Run("straight", 500.0, r.dx_counts, r.dy_counts, ok),
                            Run("spin", 2 * math.pi, s.dx_counts, s.dy_counts)])
    p = tmp_path / "s.csv"
    write_raw_csv(p, r.t_us, r.dx_counts, r.dy_counts)
    assert main(["calibrate", "--rig", "paper3", "--straight", f"{p}:500", "--out", str(tmp_path / "o.toml")]) == 2
    assert "no spin run" in capsys.readouterr().err


def test_from_run_writes_the_tracked_scales(tmp_path, capsys):
    from mousepose.bench import pose as bench
    from mousepose.kinesim import Fault, FaultKind

    rig = load_rig("paper3")
    run = kinesim.simulate(rig, kinesim.make("random", duration_s=8.0),
                           faults=[Fault(0, FaultKind.SURFACE, 3.0, 99.0, scale=0.96)], seed=5)
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "capture.bin").write_bytes(bench.synth_capture(run))
    out = tmp_path / "tracked.toml"
    assert main(["calibrate", "--rig", "paper3", "--from-run", str(tmp_path / "run"), "--out", str(out)]) == 0
    assert "sensor 0 crossed onto a different surface at 3.0 s" in capsys.readouterr().out
    got = load_rig(out)
    assert abs(got.scale[0] - 0.96) < 0.005 and np.all(abs(got.scale[1:] - 1.0) < 0.005)
    np.testing.assert_array_equal(got.positions_mm, rig.positions_mm)


def test_from_run_refuses_a_run_that_never_moves(tmp_path, capsys):
    p = tmp_path / "still.csv"
    p.write_text("t_us,s0_dx,s0_dy,s1_dx,s1_dy,s2_dx,s2_dy\n" +
                 "".join(f"{k * 1000},0,0,0,0,0,0\n" for k in range(200)))
    code = main(["calibrate", "--rig", "paper3", "--from-run", str(p), "--out", str(tmp_path / "o.toml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "never moved three sensors together" in err[0]
