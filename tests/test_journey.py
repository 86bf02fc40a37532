"""From a box of parts to a calibrated rig, as a user runs it, on the virtual rig (issues 11, 27):
the README's own lines ("From parts to a calibrated rig", extracted by ``mousepose.journey``,
as ``./tools/demo journey`` runs them), in one folder, then checked.

The emulated chips sit where the built-in rig ``paper3_true`` says (the drawing ``paper3`` as
built, off by a few mm, degrees and per cent); the tools only ever see the drawing's positions
and what they measure themselves: doctor -> rig new -> two straight and two spin recordings
with `run` -> calibrate on the run folders (and guided) -> replay + eval of a fresh
trajectory. The calibration traps use the same recordings.
"""

import contextlib
import io
import re

import numpy as np
import pytest

from mousepose import journey as readme_journey
from mousepose.cli import main
from mousepose.io.rigfile import load_rig, save_rig
from mousepose.journey import run_line
from mousepose.pose.se2 import wrap_angle

TRUE = load_rig(readme_journey.TRUE_RIG)


def cli(*args):
    """The real CLI in-process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


def test_every_virtual_rig_line_of_the_readme_is_its_device_line_with_the_sim_url():
    text = readme_journey.README.read_text()
    sim, device = readme_journey.lines(text)

    assert readme_journey.drift(text) == []
    assert sorted(readme_journey.as_device(s.text) for s in sim if s.paired) == \
        sorted(readme_journey.as_device(d) for d in device)   # each device line has its twin
    assert all(re.search(r'--port "sim://\w+\?rig=paper3_true&', s.text) for s in sim if "--port" in s.text)


@pytest.fixture(scope="module")
def journey(tmp_path_factory):
    d = tmp_path_factory.mktemp("journey")
    results = readme_journey.run(d)
    by_cmd = {}
    for r in results:
        by_cmd.setdefault(r.line.split()[1] + (" new" if r.line.startswith("mousepose rig new") else ""),
                          []).append((r.rc, r.out, r.err))
    j = {"dir": d, "true": "paper3_true", "results": results}
    j["doctor"] = by_cmd["doctor"][0]
    j["doctor_cal"] = by_cmd["doctor"][1]
    j["rig_new"] = by_cmd["rig new"][0]
    j["calibrate"], j["guided"] = by_cmd["calibrate"]
    j["eval_cal"], j["eval_true"] = by_cmd["eval"]
    return j


def test_the_readme_journey_passes_its_own_check(journey):
    bad, figures = readme_journey.check(journey["dir"], journey["results"])

    assert bad == [], bad
    assert len(figures) == 3


def test_doctor_passes_on_a_healthy_rig(journey):
    rc, out, _ = journey["doctor"]

    assert rc == 0, out
    assert "FAIL" not in out and out.strip().endswith("doctor: all a pose needs is right")
    assert "sensor 2 (SDIO on D24): product ID 30 70" in out
    # with a rig file: what the rig can drive inside the chip's rated 28 in/s (a sensor about
    # 120 mm out: 0.71 m/s over 0.12 m)
    _, out_cal, _ = journey["doctor_cal"]
    assert re.search(r"ok    speed: the rig can drive straight up to 0\.71 m/s, in place up to "
                     r"5\.[5-9] rad/s", out_cal), out_cal


def test_rig_new_finds_every_mount_and_mirror_from_two_pushes(journey):
    rc, out, err = journey["rig_new"]
    assert rc == 0, err
    new = load_rig(journey["dir"] / "rig.toml")

    assert list(new.flip_y) == list(TRUE.flip_y)
    assert np.max(np.degrees(np.abs(wrap_angle(new.angles_rad - TRUE.angles_rad)))) < 0.5
    np.testing.assert_allclose(new.positions_mm, [[0, 75], [0, -75], [120, 0]])
    assert "# sensor 0: the left push turned -90 deg" in (journey["dir"] / "rig.toml").read_text()


def test_calibration_from_run_folders_recovers_the_true_rig(journey):
    rc, out, err = journey["calibrate"]
    assert rc == 0, err
    cal = load_rig(journey["dir"] / "cal.toml")

    assert np.max(np.abs(cal.scale / TRUE.scale - 1)) < 0.002
    assert np.max(np.degrees(np.abs(wrap_angle(cal.angles_rad - TRUE.angles_rad)))) < 0.2
    assert np.max(np.linalg.norm(cal.positions_mm - TRUE.positions_mm, axis=1)) < 1.0
    assert "warning" not in err   # two runs of each kind: the residuals mean something
    # sensors, was, where each run ends; then the speed fit: each sensor's scale and its sd,
    # (runs at one speed) the line saying k stays 0, and each run's speed and residual
    # without -> with k
    assert out.splitlines()[0].startswith("sensor") and len(out.splitlines()) == 1 + 2 * 3 + 1 + 4 + 3 + 1 + 1 + 4


def test_calibrate_shows_where_each_run_ends_under_the_nominal_and_the_calibrated_rig(journey):
    _, out, _ = journey["calibrate"]
    lines = out.splitlines()
    assert lines[7] == "where each run ends against where it should: nominal rig -> calibrated rig"
    ends = [re.match(r" +([\d.]+) mm +([-+\d.]+) deg -> +([\d.]+) mm +([-+\d.]+) deg +(\w+)", ln)
            for ln in lines[8:12]]

    assert [m.group(5) for m in ends] == ["straight", "straight", "spin", "spin"]
    for m in ends:   # the nominal rig (scales 1) ends each run far off; the calibrated one near
        before_mm, before_deg, after_mm, after_deg = (abs(float(m.group(k))) for k in (1, 2, 3, 4))
        assert after_mm < 5 and after_deg < 0.5
        assert after_mm < before_mm / 3 or after_deg < before_deg / 3


def test_calibrated_rig_tracks_a_fresh_trajectory_as_well_as_the_true_one(journey):
    ate = {rig: readme_journey.ate_mm(journey[f"eval_{rig}"][1]) for rig in ("cal", "true")}

    assert ate["cal"] <= 1.25 * ate["true"], ate


# -- the traps: each a clear line, a non-zero exit and no rig written -----------------------

def _calibrate(journey, *runs, rig=None):
    out = journey["dir"] / "trap.toml"
    out.unlink(missing_ok=True)
    rc, _, err = cli("calibrate", "--rig", rig or journey["dir"] / "rig.toml", *runs, "--out", out)
    return rc, err, out.exists()


def test_straight_and_spin_given_the_wrong_way_round_are_refused(journey):
    d = journey["dir"]
    rc, err, written = _calibrate(journey, "--straight", f"{d}/r1:1000", "--spin", f"{d}/s1:2")

    assert rc == 2 and not written
    assert len(err.strip().splitlines()) == 1
    assert f"{d}/r1 looks like a spin, given as --straight" in err
    assert re.search(r"the counts fit a spin of \+2\.0\d turns \(\d+ mm rms off\) better than a push", err)


def test_a_spin_given_as_a_straight_alone_names_the_spin(journey):
    d = journey["dir"]
    rc, err, written = _calibrate(journey, "--straight", f"{d}/s1:1000", "--spin", f"{d}/s2:2")

    assert rc == 2 and not written
    assert f"{d}/s2 looks like a straight push, given as --spin" in err


def test_a_spin_sign_that_contradicts_the_counts_is_refused(journey):
    d = journey["dir"]
    rc, err, written = _calibrate(journey, "--straight", f"{d}/s1:1000", "--spin", f"{d}/r1:-2",
                                  "--spin", f"{d}/r2:-2")

    assert rc == 2 and not written
    assert re.search(rf"{d}/r1: the counts say the robot turned \+2\.0\d turns but TURNS says -2\.00 turns", err)
    assert "give 2" in err


def test_a_flip_y_that_contradicts_the_data_is_refused(journey, tmp_path):
    nominal = load_rig(journey["dir"] / "rig.toml")
    flips = nominal.flip_y.copy()
    flips[2] = not flips[2]
    save_rig(nominal.replace(flip_y=flips), tmp_path / "wrongflip.toml")
    d = journey["dir"]
    rc, err, written = _calibrate(journey, "--straight", f"{d}/s1:1000", "--spin", f"{d}/r1:2",
                                  rig=tmp_path / "wrongflip.toml")

    assert rc == 2 and not written
    assert "sensor 2: flip_y = false contradicts the data" in err
    assert "with flip_y = true they match it" in err


def test_a_parameter_the_runs_cannot_determine_is_refused(journey):
    d = journey["dir"]
    rc, err, written = _calibrate(journey, "--straight", f"{d}/s1:1000", "--straight", f"{d}/s2:800")

    assert rc == 2 and not written
    assert "no spin run: sensor positions cannot be determined" in err


def test_one_run_of_each_kind_warns_that_the_residuals_read_zero(journey):
    d = journey["dir"]
    rc, err, written = _calibrate(journey, "--straight", f"{d}/s1:1000", "--spin", f"{d}/r1:2")

    assert rc == 0 and written
    assert "warning: one straight and one spin run determine the rig exactly" in err
    assert "add a second of each to see the residual" in err


def test_a_folder_that_is_not_a_run_folder_is_one_clear_line(journey, tmp_path):
    d = journey["dir"]
    rc, err, written = _calibrate(journey, "--straight", f"{tmp_path}:1000", "--spin", f"{d}/r1:2")

    assert rc == 2 and not written
    assert err.strip() == (f"mousepose calibrate: {tmp_path}: a folder, but not a run folder: no "
                           "capture.bin in it (give the --out DIR of `mousepose run`, a capture or a raw CSV)")


# -- one reader for every raw format ---------------------------------------------------------

def test_capture_run_folder_and_decoded_csv_calibrate_alike(journey, tmp_path):
    d = journey["dir"]
    rc, table, _ = cli("decode", "--csv", d / "s1")
    assert rc == 0
    (tmp_path / "s1.csv").write_text(table)
    results = []
    for straight in (f"{d}/s1/:1000", f"{d}/s1/capture.bin:1000", f"{tmp_path}/s1.csv:1000"):
        rc, out, _ = cli("calibrate", "--rig", d / "rig.toml", "--straight", straight,
                         "--spin", f"{d}/r1:2", "--out", tmp_path / "c.toml")
        assert rc == 0
        results.append(out.replace(straight.rpartition(":")[0], "RUN"))   # the runs table names it

    assert results[0] == results[1] == results[2]
    assert table.splitlines()[0] == ("t_us,s0_dx,s0_dy,s0_ok,s1_dx,s1_dy,s1_ok,s2_dx,s2_dy,s2_ok,"
                                     "s0_ovf,s1_ovf,s2_ovf,s0_q,s1_q,s2_q")


def test_replay_reads_a_run_folder_and_its_csv_alike(journey, tmp_path):
    d = journey["dir"]
    rc, table, _ = cli("decode", "--csv", d / "fresh")
    (tmp_path / "fresh.csv").write_text(table)
    for src in (d / "fresh", tmp_path / "fresh.csv"):
        assert cli("replay", "--rig", d / "cal.toml", "--raw-csv", src, "--tum", tmp_path / f"{src.name}.tum")[0] == 0

    assert (tmp_path / "fresh.tum").read_text() == (tmp_path / "fresh.csv.tum").read_text()


def test_a_text_file_that_is_not_a_raw_csv_names_its_header(journey, tmp_path):
    bad = tmp_path / "notes.txt"
    bad.write_text("time,x,y\n1,2,3\n")
    rc, _, err = cli("replay", "--rig", "paper3", "--raw", bad, "--tum", tmp_path / "o.tum")

    assert rc == 2 and "the header must start with t_us" in err and "Traceback" not in err


# -- guided: `calibrate --port` asks for each run, records it, checks it as it comes ---------

@pytest.fixture(scope="module")
def guided(journey):
    """The README's guided line: the user gets the first push wrong (spins instead,
    ``mistakes=1``), is asked again, then does the four runs; the nominal rig is the one
    `rig new` made in the journey."""
    return journey["guided"]


def test_guided_calibration_recovers_the_true_rig(guided, journey):
    rc, out, err = guided
    assert rc == 0, err
    cal = load_rig(journey["dir"] / "guided.toml")
    assert "where each run ends against where it should: nominal rig -> calibrated rig" in out

    assert np.max(np.abs(cal.scale / TRUE.scale - 1)) < 0.002
    assert np.max(np.degrees(np.abs(wrap_angle(cal.angles_rad - TRUE.angles_rad)))) < 0.2
    assert np.max(np.linalg.norm(cal.positions_mm - TRUE.positions_mm, axis=1)) < 1.0
    assert "warning" not in err


def test_guided_calibration_refuses_a_run_against_its_instruction_and_asks_again(guided, journey):
    _, out, _ = guided
    runs = "guided-runs"     # as the README's line names it: relative to the journey's folder
    lines = [ln for ln in out.splitlines() if ln.startswith("run ")]

    assert lines[0].startswith(f"run 1/4: refused: {runs}/straight1 looks like a spin, asked for as "
                               "a push: the counts fit a spin of +2.0")
    assert lines[0].endswith(f"; kept in {runs}/straight1, not used; do it again")
    assert re.fullmatch(rf"run 1/4: ok, the counts fit a push of 10\d\d mm along x at "
                        rf"0\.\d\d m/s \(recorded in "
                        rf"{runs}/straight1-try2\)", lines[1])
    assert [ln.split(",")[0] for ln in lines[2:]] == ["run 2/4: ok", "run 3/4: ok", "run 4/4: ok"]
    assert "refused: " in (journey["dir"] / runs / "straight1" / "refused.txt").read_text()


def test_guided_calibration_keeps_every_run_as_a_run_folder_that_calibrates_alike(guided, journey, tmp_path):
    _, out, _ = guided
    d, runs = journey["dir"], journey["dir"] / "guided-runs"
    again = out.splitlines()[-1].split("`")[1].replace("RIG.toml", str(tmp_path / "again.toml"))
    assert again.startswith("mousepose calibrate --rig rig.toml --straight guided-runs/straight1-try2/:1000 ")

    r = run_line(again, d)

    assert r.rc == 0, r.err
    assert load_rig(tmp_path / "again.toml").positions_mm.tolist() == \
        load_rig(d / "guided.toml").positions_mm.tolist()
    assert sorted(p.name for p in runs.iterdir()) == ["spin1", "spin2", "straight1", "straight1-try2", "straight2"]


def test_guided_calibration_wants_a_new_record_folder(journey):
    d = journey["dir"]
    rc, _, err = cli("calibrate", "--port", "sim://still", "--rig", d / "rig.toml",
                     "--out", d / "x.toml", "--record", d / "s1", "--yes")

    assert rc == 2
    assert err.strip() == (f"mousepose calibrate: {d / 's1'} exists already: give --record a new "
                           "folder (the runs are kept there)")


def test_guided_calibration_gives_up_after_three_refused_tries_and_keeps_them(journey, tmp_path):
    port = (f"sim://calibration_runs?rig={journey['true']}&speed=fast&mistakes=3&turns=1"
            "&turn_deg_s=360")
    rc, out, err = cli("calibrate", "--port", port, "--rig", journey["dir"] / "rig.toml", "--turns", "1",
                       "--out", tmp_path / "cal.toml", "--yes")

    assert rc == 2 and not (tmp_path / "cal.toml").exists()
    assert [ln.split(":")[0] for ln in out.splitlines()] == ["run 1/4"] * 3
    assert err.startswith("mousepose calibrate: run 1/4 refused 3 times, no rig written: ")
    assert err.rstrip().endswith(f"(the recordings are in {tmp_path / 'cal-runs'})")
    assert sorted(p.name for p in (tmp_path / "cal-runs").iterdir()) == ["straight1", "straight1-try2",
                                                                         "straight1-try3"]


def test_guided_calibration_shows_progress_while_the_robot_moves(journey, tmp_path):
    """Twice a second of device time during a run: how far the nominal rig says it went."""
    from mousepose.bringup.calruns import asks_for, record_runs

    nominal = load_rig(journey["dir"] / "rig.toml")
    port = (f"sim://calibration_runs?rig={journey['true']}&speed=fast&seed=6"
            "&speed_mm_s=500&turn_deg_s=360")
    said, shown = [], []
    done = record_runs(port, 1_000_000, nominal, asks_for(1000.0, 2.0)[:1], tmp_path / "runs",
                       said.append, lambda text: False, 30.0, progress=shown.append)
    assert len(done) == 1 and "ok" in said[0]
    assert len(shown) >= 3                       # a 1 m push at 0.5 m/s takes over 2 s
    mm = [float(line.split(" s: ")[1].split(" mm")[0]) for line in shown]
    assert mm == sorted(mm) and 900 < mm[-1] <= 1000 * 1.05
