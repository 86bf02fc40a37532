"""Raw captures: every byte received from the device, append-only, replayable.

A capture is the byte stream exactly as it came off the port (COBS frames and any line noise),
so `mousepose decode` and `mousepose replay --capture` read it with the same decoders as a live
port. The writer issues one ``write`` system call per batch of received bytes, straight to the
kernel (no user-space buffer), so a daemon killed with SIGKILL leaves every batch it had
received; ``fsync_every_s`` bounds what a power cut can take. A truncated last frame is
tolerated by both readers (an INCOMPLETE tail, S5.6).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from ..errors import UserError


class CaptureWriter:
    def __init__(self, path: Path | str, fsync_every_s: float = 1.0):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        except OSError as exc:
            raise UserError(f"cannot write capture {self.path}: {exc.strerror}") from None
        self.fsync_every_s = fsync_every_s
        self._last_sync = time.monotonic()
        self.bytes_written = 0

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        self.bytes_written += len(data)
        now = time.monotonic()
        if self.fsync_every_s is not None and now - self._last_sync >= self.fsync_every_s:
            os.fsync(self._fd)
            self._last_sync = now

    def close(self) -> None:
        if self._fd is not None:
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "CaptureWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_capture(path: Path | str):
    """Open a capture file for reading; a missing or unreadable file is one UserError."""
    try:
        return open(path, "rb")
    except FileNotFoundError:
        raise UserError(f"no such file: {path}") from None
    except IsADirectoryError:
        raise UserError(f"is a directory, not a capture file: {path}") from None
    except PermissionError:
        raise UserError(f"permission denied: {path}") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None


def capture_reads(data: bytes, path, n_sensors: int | None):
    """The bytes of a capture -> ``Reads`` (``n_sensors`` None: that of its first SAMPLE)."""
    from ..protocol import decode_samples, reads_from_batch

    batch = decode_samples(data, n_sensors)
    if len(batch) == 0:
        extra = f" ({batch.frames_other_n} SAMPLEs with another sensor count)" if batch.frames_other_n else ""
        want = f" for {n_sensors} sensors" if n_sensors is not None else ""
        raise UserError(f"{path}: no SAMPLE frames{want}{extra}")
    return reads_from_batch(batch)
