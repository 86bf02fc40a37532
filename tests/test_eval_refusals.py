"""eval refuses what cannot be scored (issue 28 item 5): path lengths a units factor apart,
one timestamp with two poses, a reference that does not move; the usage line says what it
takes."""

import numpy as np
import pytest

from mousepose import kinesim
from mousepose.cli import main
from mousepose.io.tum import format_rows, write_tum


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    d = tmp_path_factory.mktemp("drive")
    tr = kinesim.make("random", duration_s=12.0, seed=3, read_period_us=10_000)
    xy, yaw = tr.ground_truth()
    t = tr.t_us() * 1e-6
    write_tum(d / "gt.tum", t, xy, yaw)
    return d, t, xy, yaw


@pytest.mark.parametrize("factor,words", [(1000.0, "mm against m"), (1e-3, "mm against m"),
                                          (25.4, "inches against mm"), (1 / 39.37, "inches against m")])
def test_path_lengths_a_units_factor_apart_are_refused_unless_allowed(drive, tmp_path, capsys,
                                                                      factor, words):
    d, t, xy, yaw = drive
    est = tmp_path / "est.tum"
    write_tum(est, t, xy * factor, yaw)
    assert main(["eval", str(est), str(d / "gt.tum")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err and "--allow-units" in err
    assert f"{factor:.4g} times" in err
    assert main(["eval", str(est), str(d / "gt.tum"), "--allow-units"]) == 0


def test_a_scale_error_that_is_no_units_factor_is_scored(drive, tmp_path, capsys):
    d, t, xy, yaw = drive
    for factor in (1.05, 3.0, 100.0):          # a bad calibration, not a unit
        est = tmp_path / f"est{factor}.tum"
        write_tum(est, t, xy * factor, yaw)
        assert main(["eval", str(est), str(d / "gt.tum")]) == 0
    capsys.readouterr()


def test_one_timestamp_with_two_poses_is_refused_naming_the_lines(drive, tmp_path, capsys):
    d, t, xy, yaw = drive
    rows = format_rows(t, xy, yaw).splitlines(keepends=True)
    dup = rows[:500] + [rows[499].replace(rows[499].split()[1], "9.999")] + rows[500:]
    (tmp_path / "dup.tum").write_text("".join(dup))
    assert main(["eval", str(tmp_path / "dup.tum"), str(d / "gt.tum")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lines 500 and 501 have the same timestamp" in err
    # a row written twice (the same pose) is one row
    (tmp_path / "twice.tum").write_text("".join(rows[:500] + rows[499:]))
    assert main(["eval", str(tmp_path / "twice.tum"), str(d / "gt.tum"), "--json"]) == 0
    assert '"n": %d' % t.size in capsys.readouterr().out


def test_a_reference_that_does_not_move_is_refused(drive, tmp_path, capsys):
    d, t, xy, yaw = drive
    still = tmp_path / "still.tum"
    write_tum(still, t[:200], np.zeros((200, 2)) + 0.0004, np.zeros(200))
    assert main(["eval", str(still), str(still), "--allow-partial"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the reference does not move" in err


def test_the_usage_line_says_what_eval_takes(capsys):
    with pytest.raises(SystemExit):
        from mousepose.cli import build_parser
        build_parser().parse_args(["eval", "--help"])
    out = capsys.readouterr().out
    assert "mousepose eval [options] EST.tum GT.tum" in out
    assert "mousepose eval [options] --bag BAG GT.tum" in out
    assert "GT.tum ..." not in out and "EST.tum GT.tum ..." not in out
