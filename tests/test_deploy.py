"""deploy/: the udev rule (a stable /dev/mousepose) and the systemd unit (the daemon at boot),
checked as far as this machine allows: the unit with systemd-analyze verify and its command
line by mousepose's own parser; the rule line by line (udevadm, which would run `udevadm test`,
is not installed here: each line is checked for udev's KEY op "value" syntax and the keys a
tty match needs)."""

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mousepose.cli import build_parser

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"
_PAIR = re.compile(r'^\s*([A-Z_]+(?:\{[A-Za-z_]+\})?)\s*(==|!=|\+=|=|:=)\s*"([^"]*)"\s*$')


def _exec_start() -> list[str]:
    line = next(ln for ln in (DEPLOY / "mousepose.service").read_text().splitlines()
                if ln.startswith("ExecStart="))
    return shlex.split(line[len("ExecStart="):])


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed")
def test_the_systemd_unit_verifies(tmp_path):
    exe = Path(sys.executable).parent / "mousepose"
    unit = tmp_path / "mousepose.service"
    unit.write_text((DEPLOY / "mousepose.service").read_text().replace(
        "/opt/mousepose/venv/bin/mousepose", str(exe)))
    proc = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True,
                          timeout=120)

    assert proc.returncode == 0, proc.stderr


def test_the_units_command_line_is_one_mousepose_accepts():
    argv = _exec_start()
    assert argv[0].endswith("/bin/mousepose")

    args = build_parser().parse_args(argv[1:])

    assert args.port == "/dev/mousepose" and args.ros2 and args.append
    assert args.capture == "/var/lib/mousepose/capture.bin"   # appends a session per boot


def test_every_udev_rule_line_is_key_op_value_and_names_the_symlink():
    rules = [ln for ln in (DEPLOY / "99-mousepose.rules").read_text().splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
    assert len(rules) >= 3
    for line in rules:
        pairs = [_PAIR.match(p) for p in line.split(",")]
        assert all(pairs), line
        keys = {m.group(1): (m.group(2), m.group(3)) for m in pairs}
        assert keys["SUBSYSTEM"] == ("==", "tty")
        assert keys["ATTRS{idVendor}"][0] == "==" and re.fullmatch(r"[0-9a-f]{4}", keys["ATTRS{idVendor}"][1])
        assert keys["ATTRS{idProduct}"][0] == "==" and re.fullmatch(r"[0-9a-f]{4}", keys["ATTRS{idProduct}"][1])
        assert keys["SYMLINK"] == ("+=", "mousepose") and keys["GROUP"] == ("=", "dialout")
    # the MEGA 2560 Rev3's bridge is Arduino SA's 2341:0042
    assert any('ATTRS{idVendor}=="2341", ATTRS{idProduct}=="0042"' in ln for ln in rules)
