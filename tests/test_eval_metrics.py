"""ATE/RPE/final yaw, the eval command, and ATE checked against evo's evo_ape."""

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from mousepose.cli import main
from mousepose.pose.metrics import Alignment, evaluate
from mousepose.io.tum import read_tum, write_tum


def _line(n=200):
    t = np.linspace(0, 2, n)
    xy = np.column_stack([t * 100, np.sin(t) * 50])
    yaw = 0.3 * t
    return t, xy, yaw


def test_constant_offset_gives_that_ate_and_se2_alignment_removes_it():
    t, xy, yaw = _line()
    r = evaluate(t, xy + [3.0, 4.0], yaw, t, xy, yaw)
    assert r.ate_mm == pytest.approx(5.0)
    assert r.rpe_mm == pytest.approx(0.0, abs=1e-9)
    c, s = np.cos(0.2), np.sin(0.2)
    moved = xy @ np.array([[c, s], [-s, c]]) + [10.0, -7.0]
    r2 = evaluate(t, moved, yaw + 0.2, t, xy, yaw, align=Alignment.SE2)
    assert r2.ate_mm == pytest.approx(0.0, abs=1e-9)
    assert r2.final_yaw_err_deg == pytest.approx(0.0, abs=1e-9)


def test_reference_is_interpolated_at_the_estimate_timestamps():
    t, xy, yaw = _line(11)
    tm = (t[:-1] + t[1:]) / 2
    r = evaluate(tm, (xy[:-1] + xy[1:]) / 2, (yaw[:-1] + yaw[1:]) / 2, t, xy, yaw)
    assert r.ate_mm == pytest.approx(0.0, abs=1e-9)
    assert r.n == 10


def test_final_yaw_error_is_wrapped():
    t, xy, yaw = _line()
    r = evaluate(t, xy, yaw + np.radians(350), t, xy, yaw)
    assert r.final_yaw_err_deg == pytest.approx(-10.0)


def test_eval_json_keys(tmp_path, capsys):
    t, xy, yaw = _line()
    write_tum(tmp_path / "gt.tum", t, xy, yaw)
    write_tum(tmp_path / "est.tum", t, xy + [0.0, 2.0], yaw)
    assert main(["eval", str(tmp_path / "est.tum"), str(tmp_path / "gt.tum"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"ate_mm", "rpe_mm", "final_yaw_err_deg", "n", "overlap_est", "overlap_gt"}
    assert out["ate_mm"] == pytest.approx(2.0, abs=1e-6) and out["n"] == 200
    assert out["overlap_est"] == out["overlap_gt"] == 1.0


def test_eval_plot_writes_a_png(tmp_path):
    t, xy, yaw = _line()
    write_tum(tmp_path / "gt.tum", t, xy, yaw)
    write_tum(tmp_path / "est.tum", t, xy * 1.01, yaw)
    out = tmp_path / "fig.png"
    assert main(["eval", str(tmp_path / "est.tum"), str(tmp_path / "gt.tum"), "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_tum_is_a_one_line_user_error(tmp_path, capsys):
    (tmp_path / "bad.tum").write_text("0 1 2\n")
    assert main(["eval", str(tmp_path / "bad.tum"), str(tmp_path / "bad.tum")]) == 2
    err = capsys.readouterr().err
    assert "bad.tum:1: expected 8 columns" in err and err.count("\n") == 1


def test_tum_round_trip(tmp_path):
    t, xy, yaw = _line()
    write_tum(tmp_path / "a.tum", t, xy, yaw)
    back = read_tum(tmp_path / "a.tum")
    np.testing.assert_allclose(back.xy_mm, xy, atol=1e-6)
    np.testing.assert_allclose(back.yaw_rad, yaw, atol=1e-9)


def _evo_ape():
    exe = Path(sys.executable).with_name("evo_ape")
    found = str(exe) if exe.exists() else shutil.which("evo_ape")
    assert found, "evo_ape not found: evo is a dev dependency, ./tools/test installs it"
    return found


def test_ate_matches_evo_ape_on_a_simulated_replay(tmp_path, capsys):
    csv, gt, est = tmp_path / "run.csv", tmp_path / "gt.tum", tmp_path / "est.tum"
    assert main(["simulate", "semicircle", "--rig", "paper3", "--raw-csv", str(csv), "--tum", str(gt),
                 "--fault", "2:frozen:1.0:2.0", "--seed", "3"]) == 0
    # the nominal rig differs from the simulated one by 2 % scale: a visible ATE
    rig = tmp_path / "rig.toml"
    rig.write_text(Path(__file__).parent.joinpath("..", "host", "mousepose", "rigs", "paper3.toml")
                   .read_text().replace("scale = 1.0", "scale = 1.02"))
    assert main(["replay", "--rig", str(rig), "--raw-csv", str(csv), "--tum", str(est)]) == 0
    capsys.readouterr()
    assert main(["eval", str(est), str(gt), "--json"]) == 0
    ours = json.loads(capsys.readouterr().out)["ate_mm"]
    env = dict(os.environ, MPLBACKEND="Agg", HOME=str(tmp_path))
    zpath = tmp_path / "ape.zip"
    res = subprocess.run([_evo_ape(), "tum", str(gt), str(est), "--save_results", str(zpath)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    with zipfile.ZipFile(zpath) as z:
        evo_rmse_m = json.loads(z.read("stats.json"))["rmse"]
    assert ours > 1.0
    assert ours == pytest.approx(evo_rmse_m * 1000.0, rel=1e-6)
