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
    (tmp_path / "bag").mkdir()

    proc = _run("--port", "/dev/ttyMOUSEPOSE_NONE", "--rig", "paper3", "--out", str(tmp_path))

    assert proc.returncode == 2
    assert "bag directory exists already" in proc.stderr
