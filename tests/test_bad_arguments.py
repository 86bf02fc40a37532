"""Every subcommand's bad arguments: one line on stderr naming the problem, exit 2, no
traceback, and no output file left behind (issue 15's list is the minimum)."""

import json

import pytest

from mousepose.cli import main
from mousepose.io.tum import write_tum

SIM = "sim://straight?rig=paper3&speed=fast&length_mm=50&end=close"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Inputs the cases refer to by name: trajectories, rigs, raw CSVs."""
    d = tmp_path_factory.mktemp("inputs")
    assert main(["simulate", "straight", "--rig", "paper3", "--param", "length_mm=300",
                 "--raw-csv", str(d / "run.csv"), "--tum", str(d / "gt.tum")]) == 0
    t = [0.1 * k for k in range(50)]
    write_tum(d / "line.tum", t, [[10.0 * k, 0.0] for k in range(50)], [0.0] * 50)
    write_tum(d / "line_us.tum", [k * 1e5 for k in range(50)], [[10.0 * k, 0.0] for k in range(50)],
              [0.0] * 50)
    (d / "same_t.tum").write_text("".join(f"1.0 {k * 0.01} 0 0 0 0 0 1\n" for k in range(5)))
    (d / "zero_q.tum").write_text("0.0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0 0\n")
    lines = ["t_us,s0_dx,s0_dy,s1_dx,s1_dy,s2_dx,s2_dy"] + [f"{k * 1000},1,0,1,0,1,0" for k in range(120)]
    lines[100] = "99000,1,0,x,0,1,0"
    (d / "bad.csv").write_text("\n".join(lines) + "\n")
    (d / "point3.toml").write_text("cpi = 1000\n" + "[[sensor]]\nx_mm = 10\ny_mm = 5\n" * 3)
    (d / "one.toml").write_text("cpi = 1000\n[[sensor]]\nx_mm = 40\ny_mm = 0\n")
    (d / "nine.toml").write_text("cpi = 1000\n" + "".join(
        f"[[sensor]]\nx_mm = {k}\ny_mm = {k * k}\n" for k in range(9)))
    return d


CASES = {
    # eval
    "eval_plot_no_dir": (["eval", "{d}/line.tum", "{d}/line.tum", "--plot", "{o}/nodir/p.png"],
                         "no such directory"),
    "eval_plot_bad_format": (["eval", "{d}/line.tum", "{d}/line.tum", "--plot", "{o}/p.txtx"],
                             "cannot write a figure as '.txtx'"),
    "eval_units_mismatch": (["eval", "{d}/line_us.tum", "{d}/line.tum"], "overlap in time"),
    "tum_same_timestamps": (["eval", "{d}/same_t.tum", "{d}/line.tum"], "same timestamp"),
    "tum_zero_quaternion": (["eval", "{d}/zero_q.tum", "{d}/line.tum"], "zero_q.tum:2: zero quaternion"),
    # sim:// URL values that parse but mean nothing
    "sim_reboot_negative": (["run", "--port", SIM + "&reboot_at=-1", "--rig", "paper3"], "reboot_at"),
    "sim_lead_negative": (["run", "--port", SIM + "&lead=-5", "--rig", "paper3"], "lead"),
    "sim_step_zero": (["run", "--port", SIM + "&step_us=0", "--rig", "paper3"], "step_us"),
    "sim_speed_zero": (["run", "--port", SIM + "&speed_mm_s=0", "--rig", "paper3"], "speed_mm_s must be positive"),
    "sim_rate_negative": (["run", "--port", SIM + "&speed=-1", "--rig", "paper3"], "speed=-1"),
    "sim_unknown_param": (["run", "--port", SIM + "&nope_mm=1", "--rig", "paper3"], "no parameter 'nope_mm'"),
    "run_publish_rate_zero": (["run", "--port", SIM, "--rig", "paper3", "--publish-rate", "0"],
                              "publish rate must be above 0"),
    "run_publish_rate_negative": (["run", "--port", SIM, "--rig", "paper3", "--publish-rate", "-5"],
                                  "not -5"),
    "run_publish_rate_nan": (["run", "--port", SIM, "--rig", "paper3", "--publish-rate", "nan"],
                             "not nan"),
    # simulate
    "simulate_speed_zero": (["simulate", "straight", "--rig", "paper3", "--param", "speed_mm_s=0",
                             "--tum", "{o}/g.tum"], "speed_mm_s must be positive"),
    "simulate_speed_nan": (["simulate", "straight", "--rig", "paper3", "--param", "speed_mm_s=nan",
                            "--tum", "{o}/g.tum"], "finite"),
    "simulate_unknown_param": (["simulate", "straight", "--rig", "paper3", "--param", "nope=1",
                                "--tum", "{o}/g.tum"], "no parameter 'nope'"),
    "simulate_seed_negative": (["simulate", "straight", "--rig", "paper3", "--seed", "-1",
                                "--tum", "{o}/g.tum"], "--seed -1"),
    # rigs that cannot determine the twist, or that the firmware cannot read
    "rig_three_at_one_point": (["replay", "--rig", "{d}/point3.toml", "--raw-csv", "{d}/run.csv",
                                "--tum", "{o}/r.tum"], "all 3 sensors are at one point"),
    "rig_one_sensor_holonomic": (["replay", "--rig", "{d}/one.toml", "--raw-csv", "{d}/run.csv",
                                  "--tum", "{o}/r.tum"], "nonholonomic"),
    "rig_nine_sensors": (["run", "--port", SIM, "--rig", "{d}/nine.toml"], "9 sensors; the firmware"),
    "calibrate_straight_as_spin": (["calibrate", "--rig", "paper3", "--straight", "{d}/run.csv:300",
                                    "--spin", "{d}/run.csv:1", "--out", "{o}/cal.toml"],
                                   "looks like a straight push, given as --spin"),
    "calibrate_port_and_runs": (["calibrate", "--rig", "paper3", "--port", SIM, "--straight",
                                 "{d}/run.csv:300", "--out", "{o}/cal.toml"], "give either --port (guided)"),
    "calibrate_guided_length_zero": (["calibrate", "--rig", "paper3", "--port", SIM, "--length-mm", "0",
                                      "--out", "{o}/cal.toml"], "--length-mm 0: must be a positive number"),
    "calibrate_guided_wrong_n": (["calibrate", "--rig", "rect4", "--port", SIM, "--yes",
                                  "--out", "{o}/cal.toml"], "the rig file has 4 sensors, the device reads 3"),
    # replay
    "replay_plot_bad_format": (["replay", "--rig", "paper3", "--raw-csv", "{d}/run.csv",
                                "--tum", "{o}/r.tum", "--plot", "{o}/p.txtx"], "cannot write a figure"),
    "csv_error_names_the_file_line": (["replay", "--rig", "paper3", "--raw-csv", "{d}/bad.csv",
                                       "--tum", "{o}/r.tum"], "bad.csv:101:"),
    # conformance: refused before the port is opened
    "conformance_seconds_zero": (["conformance", "--port", "loop://", "--seconds", "0"], "--seconds 0"),
    "conformance_seconds_nan": (["conformance", "--port", "loop://", "--seconds", "nan"], "--seconds nan"),
    "conformance_unknown_clause": (["conformance", "--port", "loop://", "--only", "S99"],
                                   "--only S99: no check id"),
    "conformance_latency_negative": (["conformance", "--port", "loop://", "--link-latency-ms",
                                      "-1"], "--link-latency-ms -1"),
    # bag
    "bag_recover_not_a_bag": (["bag", "recover", "{o}"], "no o.mcap"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_argument_gives_one_line_and_exit_2(name, files, tmp_path, capsys):
    argv, message = CASES[name]
    out = tmp_path / "o"
    out.mkdir()
    argv = [a.format(d=files, o=out) for a in argv]

    code = main(argv)

    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert message in err, err
    assert list(out.iterdir()) == []      # nothing that looks like a result


def test_eval_partial_overlap_is_refused_unless_allowed_and_json_has_no_nan(files, tmp_path, capsys):
    half = tmp_path / "half.tum"
    write_tum(half, [0.1 * k for k in range(20)], [[10.0 * k, 0.0] for k in range(20)], [0.0] * 20)

    assert main(["eval", str(half), str(files / "line.tum"), "--json"]) == 2
    assert f"{100 * 1.9 / 4.9:.1f} % of the reference" in capsys.readouterr().err

    assert main(["eval", str(half), str(files / "line.tum"), "--json", "--allow-partial"]) == 0
    out = json.loads(capsys.readouterr().out)   # strict JSON: NaN would not parse as null
    assert out["n"] == 20 and out["overlap_est"] == 1.0 and out["overlap_gt"] == pytest.approx(1.9 / 4.9)
    short = tmp_path / "short.tum"                  # 40 mm of path: no RPE over 100 mm
    write_tum(short, [0.1 * k for k in range(5)], [[10.0 * k, 0.0] for k in range(5)], [0.0] * 5)
    assert main(["eval", str(short), str(short), "--json"]) == 0
    text = capsys.readouterr().out
    assert json.loads(text)["rpe_mm"] is None and "NaN" not in text
