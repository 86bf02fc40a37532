"""mousepose from a wheel, the way a robot installs it without the repository: tools/wheel
builds every firmware variant from source into the wheel; the images are the bytes a fresh
build gives; in a fresh venv outside the clone `mousepose flash` finds the image of every
variant (a fake avrdude first on PATH records what it is given), shows avrdude's real error
against a port that is no board, and says what is missing instead of failing obscurely
(avrdude, the virtual rig's sources, rclpy).

The venv gets the wheel with --no-deps and finds mousepose's dependencies through a .pth line
to this .venv's site-packages (a .pth in an added directory is not run, so the clone's
editable mousepose stays invisible: the test checks which mousepose it runs)."""

from __future__ import annotations

import hashlib
import json
import os
import stat
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from mousepose.firmware import images
from mousepose.firmware.boards import BOARDS
from mousepose.firmware.build import REPO_ROOT, build_firmware

IMAGE_PREFIX = "mousepose/firmware/images/"

# The first test pays for the module's wheel: tools/wheel builds every firmware variant (115 s
# alone here, over 600 s with four other jobs on the 2 cores), so the suite's 600 s per test
# would fail a correct build on a loaded machine; the build's own 3600 s bound governs.
pytestmark = pytest.mark.timeout(3600)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([str(REPO_ROOT / "tools" / "wheel"), str(out)], capture_output=True,
                          text=True, timeout=3600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return Path(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh venv (outside the clone) with the wheel installed, by this .venv's pip into the
    venv's interpreter (``pip --python``: the same files and scripts as the venv's own pip
    would write; ensurepip's copy of pip, 4 s, is never run by the tests)."""
    v = tmp_path_factory.mktemp("robot") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(v)], check=True, timeout=600)
    site = Path(sysconfig.get_path("purelib", vars={"base": str(v), "platbase": str(v)}))
    (site / "clone-deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(v / "bin" / "python"), "install",
                           "-q", "--no-deps", "--disable-pip-version-check", str(wheel)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return v


def _run(venv: Path, *argv, path_dirs=(), cwd=None):
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    env["PATH"] = os.pathsep.join([*map(str, path_dirs), str(venv / "bin")])
    return subprocess.run([str(venv / "bin" / argv[0]), *map(str, argv[1:])], env=env, cwd=cwd or venv,
                          capture_output=True, text=True, timeout=300)


def test_the_wheel_carries_one_image_per_variant_and_its_index(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = {n[len(IMAGE_PREFIX):] for n in z.namelist() if n.startswith(IMAGE_PREFIX)}
        index = json.loads(z.read(IMAGE_PREFIX + images.INDEX))
        metadata = next(z.read(n).decode() for n in z.namelist() if n.endswith(".dist-info/METADATA"))

    want = {f"{v.name}.hex" for v in images.variants()}
    assert len(want) == (8 + 6) * 2 * 2 + (8 + 4) * 2 * 2   # N per board x wiring x timing, and with the gyro
    assert names == want | {images.INDEX}
    assert set(index["images"]) == {v.name for v in images.variants()}
    assert "License-Expression: MIT" in metadata and "Requires-Python: >=3.10" in metadata
    assert "# mousepose" in metadata   # the README is the long description


def test_the_images_in_the_wheel_are_the_bytes_a_fresh_build_gives(wheel, tmp_path):
    """Fresh builds in directories of their own (other paths, other times) of one variant per
    board, timing and wiring corner: byte for byte the wheel's (no paths, no timestamps)."""
    picks = [images.Variant("mega", 8, "per_sensor", "fast"), images.Variant("nano", 3),
             images.Variant("nano", 6, "per_sensor", "slow")]
    with zipfile.ZipFile(wheel) as z:
        for v in picks:
            elf = build_firmware(env=BOARDS[v.board].env, build_flags=v.build_flags(),
                                 build_dir=tmp_path / v.name)
            assert z.read(f"{IMAGE_PREFIX}{v.name}.hex") == elf.with_suffix(".hex").read_bytes(), v


def _fake_avrdude(tmp_path: Path) -> Path:
    bin_dir = tmp_path / "fakebin"
    bin_dir.mkdir(exist_ok=True)
    fake = bin_dir / "avrdude"
    fake.write_text(f"#!/bin/sh\nprintf '%s\\n' \"$@\" > {tmp_path / 'args'}\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    return bin_dir


@pytest.fixture
def free_pty():
    master, slave = os.openpty()
    path = os.ttyname(slave)
    os.close(slave)     # free, but the device stays while the master side is open
    yield path
    os.close(master)


# `mousepose flash` for each variant in one interpreter of the venv (the installed CLI's main,
# fresh per call): 104 interpreters, each importing every command to build the parser, took
# 49 s of the module's 185. The console script itself runs in the tests after this one.
_FLASH_EACH = """
import contextlib, io, json, sys
from pathlib import Path
import mousepose
from mousepose.cli import main

argvs, args_file = json.loads(Path(sys.argv[1]).read_text()), Path(sys.argv[2])
out = []
for argv in argvs:
    args_file.unlink(missing_ok=True)
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(argv)
    out.append([code, err.getvalue(), args_file.read_text() if args_file.exists() else ""])
print(json.dumps({"mousepose": mousepose.__file__, "runs": out}))
"""


def test_flash_from_the_wheel_finds_the_image_of_every_variant(venv, tmp_path, free_pty):
    fakebin = _fake_avrdude(tmp_path)
    argvs = [["flash", "--no-verify", "--port", free_pty, "--board", v.board, "--sensors", str(v.sensors),
              "--wiring", v.wiring, "--sclk-timing", v.sclk_timing, *(["--gyro"] if v.gyro else [])]
             for v in images.variants()]
    (tmp_path / "argvs.json").write_text(json.dumps(argvs))
    proc = _run(venv, "python", "-c", _FLASH_EACH, tmp_path / "argvs.json", tmp_path / "args",
                path_dirs=[fakebin])
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    installed = Path(got["mousepose"])
    assert venv in installed.parents       # the wheel's mousepose, not the clone's
    index = images.load_index(installed.parent / "firmware" / "images")
    assert len(got["runs"]) == len(images.variants())
    for v, (code, err, args) in zip(images.variants(), got["runs"]):
        board = BOARDS[v.board]
        assert code == 0, (v, err)
        args = args.splitlines()
        assert args[:8] == ["-p", board.mcu, "-c", board.avrdude_programmer, "-P", free_pty,
                            "-b", str(board.avrdude_baud)]
        hex_path = Path(next(a for a in args if a.startswith("flash:w:"))[len("flash:w:"):-len(":i")])
        assert hex_path == installed.parent / "firmware" / "images" / f"{v.name}.hex"
        assert hashlib.sha256(hex_path.read_bytes()).hexdigest() == index["images"][v.name]["sha256"]


def test_flash_from_the_wheel_without_sensors_takes_the_firmwares_default(venv, tmp_path, free_pty):
    fakebin = _fake_avrdude(tmp_path)
    proc = _run(venv, "mousepose", "flash", "--no-verify", "--port", free_pty, "--board", "nano",
                path_dirs=[fakebin])

    assert proc.returncode == 0, proc.stderr
    assert "nano-n3-shared-slow.hex" in (tmp_path / "args").read_text()


def test_flash_without_avrdude_says_how_to_install_it(venv, free_pty):
    proc = _run(venv, "mousepose", "flash", "--port", free_pty)

    assert proc.returncode == 2
    assert proc.stderr.strip() == "mousepose flash: avrdude not found: sudo apt install avrdude"


def test_flash_hex_against_a_port_that_is_no_board_shows_avrdudes_own_error(venv, tmp_path):
    """The real avrdude (Debian's) on a file that is no serial line: its error line, not its
    'Thank you' banner."""
    hex_path, port = tmp_path / "p.hex", tmp_path / "notaboard"
    hex_path.write_text(":00000001FF\n")
    port.write_bytes(b"")
    proc = _run(venv, "mousepose", "flash", "--port", port, "--hex", hex_path, path_dirs=["/usr/bin"])

    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert f"unable to open programmer wiring on port {port}" in proc.stderr
    assert "Thank you" not in proc.stderr and "Traceback" not in proc.stderr


def test_the_virtual_rig_from_a_wheel_says_in_one_line_what_it_needs(venv):
    proc = _run(venv, "mousepose", "run", "--port", "sim://straight", "--rig", "paper3", "--quiet")

    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "virtual rig: it builds the firmware and its simavr harness from the repository's sources" in proc.stderr
    assert "no such port" not in proc.stderr


def test_mousepose_node_help_lists_its_parameters_without_rclpy(venv):
    proc = _run(venv, "mousepose_node", "--help")

    assert proc.returncode == 0, proc.stderr
    for name in ("port", "rig", "sensor_frame_prefix", "self_cal", "quality_min", "bag"):
        assert f"\n  {name} (" in proc.stdout
    assert "rclpy" in proc.stdout
