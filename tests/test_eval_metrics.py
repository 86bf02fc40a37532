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
from hypothesis import given, settings
from hypothesis import strategies as st

from mousepose.pose.metrics import Alignment, estimate_time_offset, evaluate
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
    assert set(out) == {"ate_mm", "rpe_mm", "final_yaw_err_deg", "n", "t_offset_s", "overlap_est",
                        "overlap_gt"}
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


def _drive(seed=1, duration_s=12.0):
    """A smooth random drive sampled at 100 Hz: what a TUM ground truth looks like."""
    from mousepose import kinesim

    tr = kinesim.make("random", duration_s=duration_s, seed=seed, read_period_us=10_000)
    xy, yaw = tr.ground_truth()
    return tr.t_us() * 1e-6, xy, yaw


def _shifted(t, xy, yaw, shift_s, step=3, phase_s=0.004):
    """The same motion seen ``shift_s`` late, at every ``step``-th sample, ``phase_s`` off the
    reference's sample times: est(t) = ref(t - shift_s)."""
    te = t[::step] + phase_s
    q = te - shift_s
    return te, np.column_stack([np.interp(q, t, xy[:, 0]), np.interp(q, t, xy[:, 1])]), np.interp(q, t, yaw)


def test_t_offset_and_t_max_diff_associate_as_evo_ape_does(tmp_path, capsys):
    t, xy, yaw = _drive()
    te, xe, ye = _shifted(t, xy, yaw, 0.3)
    write_tum(tmp_path / "gt.tum", t, xy, yaw)
    write_tum(tmp_path / "est.tum", te, xe + [0.0, 1.5], ye)
    args = ["--t-offset", "-0.3", "--t-max-diff", "0.01"]
    assert main(["eval", str(tmp_path / "est.tum"), str(tmp_path / "gt.tum"), "--json", *args]) == 0
    ours = json.loads(capsys.readouterr().out)
    env = dict(os.environ, MPLBACKEND="Agg", HOME=str(tmp_path))
    zpath = tmp_path / "ape.zip"
    res = subprocess.run([_evo_ape(), "tum", str(tmp_path / "gt.tum"), str(tmp_path / "est.tum"),
                          "--t_offset", "-0.3", "--t_max_diff", "0.01", "--save_results", str(zpath)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    with zipfile.ZipFile(zpath) as z:
        evo_rmse_m = json.loads(z.read("stats.json"))["rmse"]
    assert ours["ate_mm"] == pytest.approx(evo_rmse_m * 1000.0, rel=1e-6)
    # the shift is gone; left: the 1.5 mm offset and nearest-pose matching 4 ms apart (<= 0.6 mm)
    assert 1.5 <= ours["ate_mm"] <= 2.1


def test_a_shifted_file_is_warned_and_auto_finds_the_offset(tmp_path, capsys):
    t, xy, yaw = _drive()
    te, xe, ye = _shifted(t, xy, yaw, 0.25)
    write_tum(tmp_path / "gt.tum", t, xy, yaw)
    write_tum(tmp_path / "est.tum", te, xe, ye)
    files = [str(tmp_path / "est.tum"), str(tmp_path / "gt.tum")]
    assert main(["eval", *files, "--json"]) == 0
    cap = capsys.readouterr()
    assert "looks shifted by -0.250 s against the reference" in cap.err
    plain = json.loads(cap.out)["ate_mm"]
    assert main(["eval", *files, "--json", "--t-offset", "auto"]) == 0
    cap = capsys.readouterr()
    auto = json.loads(cap.out)
    assert auto["t_offset_s"] == pytest.approx(-0.25, abs=0.002) and "warning" not in cap.err
    assert auto["ate_mm"] < plain / 20


def test_partial_overlap_is_refused_then_scored_and_said_with_allow_partial(tmp_path, capsys):
    t, xy, yaw = _drive()
    half = t.size // 2
    write_tum(tmp_path / "gt.tum", t[:half], xy[:half], yaw[:half])
    write_tum(tmp_path / "est.tum", t, xy, yaw)

    assert main(["eval", str(tmp_path / "est.tum"), str(tmp_path / "gt.tum")]) == 2
    assert main(["eval", str(tmp_path / "est.tum"), str(tmp_path / "gt.tum"), "--allow-partial"]) == 0
    out = capsys.readouterr()
    assert "--allow-partial scores the overlap anyway" in out.err
    assert "overlap 49.9 % of the estimate, 100.0 % of the reference" in out.out   # 620 of 1241 rows


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(1, 10**6), shift_s=st.floats(-1.0, 1.0))
def test_time_offset_estimate_recovers_any_shift(seed, shift_s):
    t, xy, yaw = _drive(seed)
    te, xe, ye = _shifted(t, xy, yaw, shift_s)
    assert estimate_time_offset(te, xe, ye, t, xy, yaw) == pytest.approx(-shift_s, abs=0.003)


def test_eval_reads_the_estimate_from_a_rosbag2(tmp_path, capsys):
    from mousepose.ros2 import bag, convert

    t, xy, yaw = _drive(duration_s=4.0)
    write_tum(tmp_path / "gt.tum", t, xy, yaw)
    with bag.BagWriter(tmp_path / "run_bag") as w:
        for k in range(t.size):
            s = convert.OdomSample(stamp_ns=int(round(t[k] * 1e9)), x_m=xy[k, 0] / 1e3,
                                   y_m=xy[k, 1] / 1e3 + 0.002, yaw_rad=float(yaw[k]), vx_mps=0.0,
                                   wz_radps=0.0, pose_cov=np.eye(3) * 1e-6, twist_cov=np.eye(3) * 1e-6)
            w.write("/odom", s.stamp_ns, convert.odometry(s))
    assert main(["eval", "--bag", str(tmp_path / "run_bag"), "--topic", "/odom",
                 str(tmp_path / "gt.tum"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ate_mm"] == pytest.approx(2.0, abs=1e-3) and out["n"] == t.size
    assert main(["eval", "--bag", str(tmp_path / "run_bag"), "--topic", "/tf", str(tmp_path / "gt.tum")]) == 2
    assert capsys.readouterr().err.strip().endswith("/tf is tf2_msgs/msg/TFMessage, not nav_msgs/msg/Odometry")
    assert main(["eval", "--bag", str(tmp_path / "nothere"), str(tmp_path / "gt.tum")]) == 2
    assert "not a readable rosbag2" in capsys.readouterr().err
