"""replay: raw CSV and binary capture -> TUM and health; rig file errors."""

import numpy as np
import pytest

from mousepose import kinesim
from mousepose.cli import main
from mousepose.protocol import reads_from_batch
from mousepose.kinesim import Fault, FaultKind
from mousepose.pose import FrameFlag, estimate
from mousepose.io.rawcsv import read_raw_csv, write_raw_csv
from mousepose.io.rigfile import RigFileError, load_rig
from mousepose.io.tum import read_tum


@pytest.fixture(scope="module")
def sim():
    rig = load_rig("paper3")
    run = kinesim.simulate(rig, kinesim.make("inverted_l"), faults=[Fault(1, FaultKind.UNPLUGGED, 2.0, 2.5)], seed=2)
    return rig, run


def test_replay_raw_csv_one_row_per_input_row(tmp_path, sim):
    rig, run = sim
    csv, tum, log = tmp_path / "in.csv", tmp_path / "out.tum", tmp_path / "health.csv"
    write_raw_csv(csv, run.t_us, run.dx_counts, run.dy_counts, run.ok, run.overflow, run.quality)
    assert main(["replay", "--rig", "paper3", "--raw-csv", str(csv), "--tum", str(tum), "--sensor-log", str(log)]) == 0
    rows = tum.read_text().splitlines()
    assert len(rows) == run.t_us.size
    cols = rows[-1].split()
    assert len(cols) == 8 and cols[3] == "0.0"
    est = read_tum(tum)
    np.testing.assert_allclose(est.t_s, run.t_us * 1e-6)
    assert np.linalg.norm(est.xy_mm[-1] - run.gt_xy_mm[-1]) < 3.0
    health = log.read_text().splitlines()
    assert health[0].startswith("t_us,flags,held,inconsistent,gap_bridged,unobserved,n_used,s0_state")
    assert len(health) == run.t_us.size + 1
    t_row = health[1 + int(np.argmax(run.t_us >= 2_200_000))].split(",")
    assert t_row[7:10] == ["used", "not_ok", "used"]


def test_raw_csv_ok_column_is_optional(tmp_path):
    p = tmp_path / "min.csv"
    p.write_text("t_us,s0_dx,s0_dy,s1_dx,s1_dy\n0,0,0,0,0\n1000,5,-3,4,2\n")
    r = read_raw_csv(p, 2)
    assert r.ok.all() and r.dx_counts.tolist() == [[0, 0], [5, 4]]
    with pytest.raises(Exception, match="the log has 2 sensors but the rig has 3"):
        read_raw_csv(p, 3)


@pytest.mark.parametrize("text, message", [
    ("cpi = 1000\n", "no [[sensor]] tables"),
    ("cpi = \n", "not valid TOML"),
    ("[[sensor]]\nx_mm = 0\ny_mm = 0\n", "missing top-level cpi"),
    ("cpi = 1000\n[[sensor]]\nx_mm = 0\n", "sensor 0: missing y_mm"),
    ("cpi = 1000\n[[sensor]]\nx_mm = 0\ny_mm = 'a'\n", "sensor 0: y_mm must be a number"),
    ("cpi = 1000\n[[sensor]]\nx_mm = 0\ny_mm = 0\nscale = -1\n", "scale must be positive"),
    ("cpi = 1000\n[[sensor]]\nx_mm = 0\ny_mm = 0\nflip = true\n", "unknown key(s): flip"),
])
def test_malformed_rig_is_one_clear_user_error(tmp_path, capsys, text, message):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(RigFileError) as exc:
        load_rig(p)
    assert str(p) in str(exc.value) and message in str(exc.value)
    assert main(["replay", "--rig", str(p), "--raw-csv", "x.csv", "--tum", "y.tum"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def _capture_bytes(run, drop=()):
    from mousepose.protocol import (ST_DXOVF, ST_DYOVF, ST_FAULT, ST_MOTION, ST_OK, ST_QFRESH,
                                    MsgType, encode_frame)

    cx = np.cumsum(run.dx_counts, axis=0)
    cy = np.cumsum(run.dy_counts, axis=0)
    out = bytearray()
    for k in range(run.t_us.size):
        if k in drop:
            continue
        sensors = []
        for i in range(run.ok.shape[1]):
            st = (ST_OK if run.ok[k, i] else ST_FAULT) | ST_QFRESH
            st |= ST_MOTION if (run.dx_counts[k, i] or run.dy_counts[k, i]) else 0
            st |= ST_DXOVF if run.dx_overflow[k, i] else 0
            st |= ST_DYOVF if run.dy_overflow[k, i] else 0
            sensors.append(dict(status=st, x_counts=int(cx[k, i]), y_counts=int(cy[k, i]),
                                quality=int(run.quality[k, i])))
        out += encode_frame(MsgType.SAMPLE, dict(seq=k % 65536, t_us=int(run.t_us[k]) % (1 << 32), sensors=sensors))
    return bytes(out)


def test_capture_replay_matches_csv_and_bridges_gaps(tmp_path):
    from mousepose.protocol import decode_samples

    rig = load_rig("paper3")
    run = kinesim.simulate(rig, kinesim.make("zigzag", legs=2), seed=5)
    cap = tmp_path / "in.bin"
    drop = set(range(1500, 1520))
    cap.write_bytes(_capture_bytes(run, drop))
    tum = tmp_path / "out.tum"
    assert main(["replay", "--rig", "paper3", "--capture", str(cap), "--tum", str(tum)]) == 0
    est = read_tum(tum)
    assert len(est.t_s) == run.t_us.size - len(drop)
    # cumulative counts: the 20 lost frames lose no motion, the end pose matches the CSV path
    full = estimate(rig, run.reads())
    assert np.linalg.norm(est.xy_mm[-1] - full.xy_mm[-1]) < 0.5
    reads = reads_from_batch(decode_samples(cap.read_bytes(), 3))
    e = estimate(rig, reads)
    assert np.flatnonzero(e.flags & FrameFlag.GAP_BRIDGED).tolist() == [1500]


def test_capture_wrapping_counts_and_time(tmp_path):
    rig = load_rig("paper3")
    run = kinesim.simulate(rig, kinesim.make("straight", length_mm=300.0), seed=1)
    from mousepose.protocol import decode_samples

    b = decode_samples(_capture_bytes(run), 3)
    # shift the device's clock and counters to just before their wrap
    b.t_us[:] = (b.t_us.astype(np.int64) + (1 << 32) - 1_000_000) % (1 << 32)
    b.x_counts[:] = (b.x_counts.astype(np.int64) + (1 << 31) - 3000 + (1 << 31)) % (1 << 32) - (1 << 31)
    r = reads_from_batch(b)
    assert np.all(np.diff(r.t_us) == 1000)
    np.testing.assert_array_equal(r.dx_counts[1:], run.dx_counts[1:])


def test_replay_plot_with_sensor_tracks_and_health(tmp_path, sim):
    rig, run = sim
    csv, tum, gt, png = tmp_path / "in.csv", tmp_path / "o.tum", tmp_path / "gt.tum", tmp_path / "o.png"
    write_raw_csv(csv, run.t_us, run.dx_counts, run.dy_counts, run.ok)
    from mousepose.io.tum import write_tum

    write_tum(gt, run.t_us * 1e-6, run.gt_xy_mm, run.gt_yaw_rad)
    args = ["replay", "--rig", "paper3", "--raw-csv", str(csv), "--tum", str(tum), "--plot", str(png)]
    assert main(args + ["--gt", str(gt)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    png.unlink()
    assert main(args) == 0 and png.exists()  # without a reference


def test_raw_csv_optional_columns_round_trip(tmp_path, sim):
    _, run = sim
    p = tmp_path / "x.csv"
    write_raw_csv(p, run.t_us, run.dx_counts, run.dy_counts, run.ok, run.overflow, run.quality)
    header = p.read_text().splitlines()[0]
    assert header.startswith("t_us,s0_dx,s0_dy,s0_ok,s1_dx,s1_dy,s1_ok,s2_dx,s2_dy,s2_ok,s0_ovf")
    r = read_raw_csv(p, 3)
    np.testing.assert_array_equal(r.dx_counts, run.dx_counts)
    np.testing.assert_array_equal(r.ok, run.ok)
    np.testing.assert_array_equal(r.quality, run.quality)
    np.testing.assert_array_equal(r.overflow, run.overflow)


def test_simulate_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["simulate", "pivot", "--rig", "paper3"]) == 2
    assert "nothing to write" in capsys.readouterr().err
    assert main(["simulate", "pivot", "--rig", "paper3", "--tum", str(tmp_path / "g.tum"),
                 "--fault", "7:frozen:0:1"]) == 2
    assert "rig has 3 sensors" in capsys.readouterr().err
    assert main(["simulate", "pivot", "--rig", "paper3", "--fault", "1:melted:0:1"]) == 2
    assert "melted" in capsys.readouterr().err


def test_replay_self_cal_logs_the_scales_and_a_surface_change(tmp_path, capsys):
    csv, tum, log = tmp_path / "in.csv", tmp_path / "out.tum", tmp_path / "selfcal.csv"
    assert main(["simulate", "random", "--rig", "paper3", "--raw-csv", str(csv), "--param", "duration_s=8",
                 "--fault", "0:surface:4:99:scale=0.95,surface_quality=60", "--seed", "3"]) == 0
    assert main(["replay", "--rig", "paper3", "--raw-csv", str(csv), "--tum", str(tum),
                 "--self-cal", "track", "--self-cal-log", str(log)]) == 0
    assert "replay: sensor 0 crossed onto a different surface at 4.0 s" in capsys.readouterr().err
    rows = [r.split(",") for r in log.read_text().splitlines()]
    assert rows[0][:5] == ["t_us", "kind", "status", "s0_scale", "s0_sigma"]
    last = [r for r in rows if r[1] == "estimate"][-1]
    assert abs(float(last[3]) - 0.95) < 0.01 and abs(float(last[5]) - 1.0) < 0.01
    (event,) = [r for r in rows if r[1] == "event"]
    assert int(event[0]) == 4_000_000 and abs(float(event[3]) - 0.95) < 0.01


def test_self_cal_log_without_self_cal_is_one_clear_user_error(tmp_path, capsys, sim):
    rig, run = sim
    csv = tmp_path / "in.csv"
    write_raw_csv(csv, run.t_us, run.dx_counts, run.dy_counts, run.ok, run.overflow, run.quality)
    code = main(["replay", "--rig", "paper3", "--raw-csv", str(csv), "--tum", str(tmp_path / "o.tum"),
                 "--self-cal", "off", "--self-cal-log", str(tmp_path / "s.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err == ["mousepose replay: --self-cal-log needs --self-cal track or on"]


def test_simulate_rejects_an_unknown_fault_parameter(tmp_path, capsys):
    assert main(["simulate", "random", "--rig", "paper3", "--tum", str(tmp_path / "g.tum"),
                 "--fault", "0:surface:1:2:scael=0.9"]) == 2
    assert "expected NAME=VALUE, NAME one of" in capsys.readouterr().err
