"""`mousepose flash --port /dev/ttyACM0`: build the firmware if needed (offline PlatformIO, see
firmware/README.md) and upload it to an Arduino MEGA 2560 with Debian's avrdude through the
board's stk500v2 bootloader.

A missing, busy or inaccessible port is a UserError with one clear line, checked before the
build so a typo costs no time.
"""

from __future__ import annotations

import argparse
import errno
import fcntl
import os
import shutil
import subprocess
from pathlib import Path

from ..errors import UserError
from ..vrig.build import DEFAULT_ENV, BuildError, build_firmware

AVRDUDE_PART = "atmega2560"
AVRDUDE_PROGRAMMER = "wiring"  # stk500v2 with the DTR reset the MEGA's bootloader expects
AVRDUDE_BAUD = 115200


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "flash", help="build the firmware if needed and upload it to the MEGA 2560",
        description="Build the firmware (PlatformIO, offline) if its sources changed, then "
                    "upload it with avrdude (stk500v2 bootloader, 115200 baud).")
    p.add_argument("--port", required=True, help="serial device of the board, e.g. /dev/ttyACM0")
    p.add_argument("--sensors", type=int, metavar="N",
                   help="build for N sensors (default: firmware/include/mousepose_config.h)")
    p.add_argument("--env", default=DEFAULT_ENV, help=f"PlatformIO env (default {DEFAULT_ENV})")
    p.set_defaults(func=run)


def _holders(device: Path) -> list[str]:
    """'name (pid N)' of every process with the device open (Linux /proc; best effort)."""
    found = []
    for fd_dir in Path("/proc").glob("[0-9]*/fd"):
        try:
            if any(os.path.realpath(fd) == str(device) for fd in fd_dir.iterdir()):
                pid = fd_dir.parent.name
                name = (fd_dir.parent / "comm").read_text().strip()
                found.append(f"{name} (pid {pid})")
        except OSError:
            continue
    return found


def check_port(port: str) -> Path:
    """The port as a real device path, or a UserError saying what is wrong with it."""
    if "://" in port:
        raise UserError(f"flash needs a local serial device, not a URL: {port}")
    if not os.path.exists(port):
        raise UserError(f"serial port {port} not found: is the MEGA plugged in? "
                        "(see ls /dev/ttyACM* /dev/ttyUSB*)")
    device = Path(os.path.realpath(port))
    holders = _holders(device)
    if holders:
        raise UserError(f"serial port {port} is busy: open in {', '.join(holders)}; "
                        "close it (serial monitor, mousepose run) and retry")
    try:
        fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError as exc:
        if exc.errno == errno.EBUSY:
            raise UserError(f"serial port {port} is busy (opened exclusively elsewhere)") from None
        if exc.errno == errno.EACCES:
            raise UserError(f"no permission to open {port}: add yourself to the dialout group "
                            "(sudo adduser $USER dialout, then log in again)") from None
        raise UserError(f"cannot open serial port {port}: {exc.strerror}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        raise UserError(f"serial port {port} is busy (locked by another program)") from None
    finally:
        os.close(fd)
    return device


def upload(hex_path: Path, port: str) -> None:
    avrdude = shutil.which("avrdude")
    if avrdude is None:
        raise UserError("avrdude not found: sudo apt-get install avrdude")
    cmd = [avrdude, "-p", AVRDUDE_PART, "-c", AVRDUDE_PROGRAMMER, "-P", port,
           "-b", str(AVRDUDE_BAUD), "-D", "-U", f"flash:w:{hex_path}:i"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        raise UserError(f"avrdude failed on {port}: {lines[-1] if lines else 'no output'}")


def run(args: argparse.Namespace) -> int:
    check_port(args.port)
    flags = [f"-DMP_N_SENSORS={args.sensors}"] if args.sensors else []
    if args.sensors is not None and not 1 <= args.sensors <= 8:
        raise UserError(f"--sensors must be 1..8, not {args.sensors}")
    try:
        elf = build_firmware(env=args.env, build_flags=flags)
    except BuildError as exc:
        raise UserError(f"firmware build failed:\n{exc}") from None
    hex_path = elf.with_suffix(".hex")
    upload(hex_path, args.port)
    print(f"flashed {hex_path} to {args.port}")
    return 0
