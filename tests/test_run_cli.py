"""`mousepose run`: every mistake a user can make gives one line and a non-zero exit."""

import subprocess
import sys

import pytest


def _run(*args):
    return subprocess.run([sys.executable, "-m", "mousepose", "run", *args],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("port, message", [
    ("/dev/ttyMOUSEPOSE_NONE", "no such port: /dev/ttyMOUSEPOSE_NONE"),
    ("nope://x", "protocol 'nope' not known"),
    ("loop://", "no INFO from the device"),
])
def test_bad_port_gives_one_clear_line(port, message):
    proc = _run("--port", port, "--rig", "paper3")

    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr


def test_malformed_rig_file_gives_one_clear_line(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text("cpi = 1000\n[[sensor]]\nx_mm = 'left'\ny_mm = 0\n")

    proc = _run("--port", "loop://", "--rig", str(rig))

    assert proc.returncode == 2
    assert proc.stderr.strip() == f"mousepose run: {rig}: sensor 0: x_mm must be a number, not 'left'"


def test_existing_bag_is_refused_before_touching_the_port(tmp_path):
    from mousepose.ros2 import bag, convert

    with bag.BagWriter(tmp_path / "bag") as w:     # a bag holding a message (an empty one,
        w.write("/tf_static", 0, convert.static_tf(0, [(0.1, 0.0, 0.0)]))  # is taken over)

    proc = _run("--port", "/dev/ttyMOUSEPOSE_NONE", "--rig", "paper3", "--out", str(tmp_path))

    assert proc.returncode == 2
    assert "bag directory exists already" in proc.stderr


def test_busy_port_gives_one_clear_line():
    import os

    from mousepose.device.link import open_port

    master, slave = os.openpty()
    name = os.ttyname(slave)
    holder = open_port(name)  # another program has the port
    try:
        proc = _run("--port", name, "--rig", "paper3")
    finally:
        holder.close()
        os.close(master)
        os.close(slave)

    assert proc.returncode == 2
    assert proc.stderr.strip() == f"mousepose run: port busy: {name} (another program has it open)"


def test_permission_denied_gives_one_clear_line(tmp_path, monkeypatch, capsys):
    import errno
    import os

    from mousepose.cli import main

    dev = str(tmp_path / "ttyFAKE")
    real_open = os.open

    def deny(path, *args, **kwargs):
        # the kernel's answer for a tty the user may not open (no 'dialout'): EACCES, whoever
        # runs the test and wherever the checkout is
        if path == dev:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), path)
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", deny)
    code = main(["run", "--port", dev, "--rig", "paper3"])

    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().splitlines() == [
        f"mousepose run: permission denied: {dev} (add yourself to the 'dialout' group, then log in again)"]


def test_device_that_does_not_match_the_rig_file_gives_one_line():
    proc = _run("--port", "sim://still?rig=paper3&speed=fast", "--rig", "ring8")

    assert proc.returncode == 2
    assert proc.stderr.strip() == ("mousepose run: the device reads 3 sensors but the rig file "
                                   "describes 8")


def test_existing_trajectory_is_not_overwritten(tmp_path):
    tum = tmp_path / "pose.tum"
    tum.write_text("1.0 0 0 0 0 0 0 1\n")

    proc = _run("--port", "/dev/ttyMOUSEPOSE_NONE", "--rig", "paper3", "--tum", str(tum))

    assert proc.returncode == 2 and "trajectory file exists already" in proc.stderr
    assert tum.read_text() == "1.0 0 0 0 0 0 0 1\n"


def test_health_thresholds_come_from_options_then_the_rig_file_then_defaults(tmp_path):
    from mousepose.cli import build_parser
    from mousepose.commands.run import options_from_args

    rig = tmp_path / "rig.toml"
    rig.write_text("cpi = 1000\nnonholonomic = true\n[[sensor]]\nx_mm = 50.0\ny_mm = 0.0\n"
                   "[health]\nquality_min = 30\nstale_ms = 400.0\n")
    parse = build_parser().parse_args

    from_file = options_from_args(parse(["run", "--port", "x", "--rig", str(rig)])).thresholds
    from_cli = options_from_args(parse(["run", "--port", "x", "--rig", str(rig),
                                        "--quality-min", "20"])).thresholds

    assert (from_file.quality_min, from_file.stale_ms, from_file.frozen_frames) == (30, 400.0, 50)
    assert (from_cli.quality_min, from_cli.stale_ms) == (20, 400.0)


def test_malformed_health_table_gives_one_line(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text("cpi = 1000\nnonholonomic = true\n[[sensor]]\nx_mm = 50.0\ny_mm = 0.0\n"
                   "[health]\nquality_min = 'low'\n")

    proc = _run("--port", "/dev/ttyMOUSEPOSE_NONE", "--rig", str(rig))

    assert proc.returncode == 2
    assert proc.stderr.strip() == (f"mousepose run: {rig}: [health]: quality_min = 'low': "
                                   "want an integer in 0..255 (IMAGE_QUALITY)")


def test_health_table_survives_a_rig_round_trip():
    from mousepose.io import rigfile
    from mousepose.io.rigfile import format_rig, load_rig, parse_health, parse_rig

    health = {"quality_min": 30, "stale_ms": 400.0}
    data = rigfile.tomllib.loads(format_rig(load_rig("paper3"), "calibrated", health))

    assert parse_health(data) == health
    assert parse_rig(data).n_sensors == 3


def test_each_health_setting_has_one_name_from_rig_file_to_code():
    from dataclasses import fields

    from mousepose.commands.run import HEALTH_OPTIONS
    from mousepose.daemon import HealthThresholds
    from mousepose.io.rigfile import HEALTH_KEYS

    names = {f.name for f in fields(HealthThresholds)}
    assert set(HEALTH_KEYS) == names
    assert set(HEALTH_OPTIONS) <= names


def test_ros2_settings_come_from_options_then_the_rig_file_then_ros_defaults(tmp_path):
    from mousepose.cli import build_parser
    from mousepose.commands.run import options_from_args

    rig = tmp_path / "rig.toml"
    rig.write_text("cpi = 1000\nnonholonomic = true\n[[sensor]]\nx_mm = 50.0\ny_mm = 0.0\n"
                   "[ros2]\nnamespace = \"robot1\"\ntf = false\npublish_rate = 20\n")
    parse = build_parser().parse_args

    plain = options_from_args(parse(["run", "--port", "x", "--rig", "paper3"]))
    from_file = options_from_args(parse(["run", "--port", "x", "--rig", str(rig)]))
    from_cli = options_from_args(parse(["run", "--port", "x", "--rig", str(rig),
                                        "--odom-topic", "/wheel/odom", "--publish-rate", "10"]))

    assert (plain.names.topic("/odom"), plain.tf, plain.publish_hz, plain.stamp) == \
        ("/odom", True, 50.0, "host")
    assert (from_file.names.topic("/odom"), from_file.tf, from_file.publish_hz) == \
        ("/robot1/odom", False, 20.0)
    assert (from_cli.names.topic("/odom"), from_cli.publish_hz) == ("/wheel/odom", 10.0)


@pytest.mark.parametrize("table, words", [
    ("frame_id = \"/odom\"", "not a valid frame id"),
    ("odom_topic = \"my odom\"", "not a valid ROS 2 name"),
    ("tf = \"no\"", "tf must be a bool"),
    ("colour = 1", "unknown key"),
])
def test_a_bad_ros2_table_gives_one_line(tmp_path, table, words):
    rig = tmp_path / "rig.toml"
    rig.write_text(f"cpi = 1000\nnonholonomic = true\n[[sensor]]\nx_mm = 50.0\ny_mm = 0.0\n[ros2]\n{table}\n")

    proc = _run("--port", "/dev/ttyMOUSEPOSE_NONE", "--rig", str(rig))

    assert proc.returncode == 2 and words in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_the_status_line_shows_each_sensors_tracked_scale(capsys):
    from mousepose.cli import main

    code = main(["run", "--port", "sim://straight?rig=paper3&speed=fast&length_mm=300&end=close",
                 "--rig", "paper3", "--no-reconnect", "--quiet"])
    off = main(["run", "--port", "sim://straight?rig=paper3&speed=fast&length_mm=300&end=close",
                "--rig", "paper3", "--no-reconnect", "--quiet", "--self-cal", "off"])

    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("stopped:")]
    assert code == off == 0 and len(lines) == 2
    # the rig file is the sim's own rig: every relative scale is 1 within 3 sd
    import re

    found = re.findall(r"s(\d) (\d\.\d+)\+-(\d\.\d+)", lines[0].split("| scale")[1])
    assert [int(i) for i, _, _ in found] == [0, 1, 2]
    assert all(abs(float(v) - 1) < 3 * float(sd) for _, v, sd in found)
    assert "scale" not in lines[1]
