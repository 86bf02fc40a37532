"""Uploading the firmware with Debian's avrdude through the board's bootloader (MEGA 2560:
stk500v2; 328P boards: Optiboot, ``boards.py``); ``check_port`` first, so a typo or a busy
port costs no build time.

A missing, busy or inaccessible port is a UserError with one clear line.
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import shutil
import subprocess
from pathlib import Path

from ..errors import UserError
from .boards import DEFAULT_BOARD, Board, get_board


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
        raise UserError(f"serial port {port} not found: is the board plugged in? "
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


def avrdude_error(stderr: str) -> str:
    """avrdude's own error from its stderr, in one line: its last two distinct ``error`` lines
    (the cause, then "unable to open programmer ..."), without the banner it ends with ("avrdude
    done.  Thank you.") or the repeated retries; else its last line that is not that banner."""
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith("avrdude done")]
    errors: list[str] = []
    for ln in lines:
        if "error" in ln.lower():
            text = re.sub(r"^avrdude(:| OS error:| error:)\s*", "", ln)
            if text in errors:
                errors.remove(text)
            errors.append(text)
    if errors:
        return "; ".join(errors[-2:])
    return lines[-1] if lines else "no output"


def upload(hex_path: Path, port: str, board: Board | None = None) -> None:
    board = board or get_board(DEFAULT_BOARD)
    avrdude = shutil.which("avrdude")
    if avrdude is None:
        raise UserError("avrdude not found: sudo apt install avrdude")
    cmd = [avrdude, "-p", board.mcu, "-c", board.avrdude_programmer, "-P", port,
           "-b", str(board.avrdude_baud), "-D", "-U", f"flash:w:{hex_path}:i"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise UserError(f"avrdude failed on {port} (is it a {board.title} with its bootloader?): "
                        f"{avrdude_error(proc.stderr)}")


def verify(port: str, want_build_id: int, wait_s: float = 6.0) -> int:
    """After an upload the board resets into the new firmware: its INFO ``build_id`` must be
    the image's. Returns it; a UserError if the board answers another build or nothing."""
    import time

    from ..device.link import DeviceLink, PortError, open_port

    deadline = time.monotonic() + wait_s   # the bootloader waits ~1 s before it starts the firmware
    last = "no INFO"
    while time.monotonic() < deadline:
        try:
            ser = open_port(port)
        except PortError as exc:           # the USB bridge re-enumerating after the reset
            last = str(exc)
            time.sleep(0.2)
            continue
        try:
            info = DeviceLink(ser).handshake(timeout=1.5)
        except UserError as exc:
            last = str(exc)
            continue
        finally:
            ser.close()
        got = int(info["build_id"])
        if got != want_build_id:
            raise UserError(f"uploaded, but {port} answers build 0x{got:08x}, not the image's "
                            f"0x{want_build_id:08x}: flash again")
        return got
    raise UserError(f"uploaded, but {port} did not answer as the new firmware within "
                    f"{wait_s:g} s ({last}); --no-verify skips this check")
