"""Closing the daemon's files when something went wrong (a full disk): close every one, even
when an earlier one fails, and say in one line what is safe."""

from __future__ import annotations

import errno
from typing import Callable

from ..errors import UserError


def close_all(closers: list[tuple[str, Callable[[], None] | None]]) -> list[str]:
    """Run each closer; an OSError in one does not stop the others. Returns, per failure,
    ``"NAME: reason"``."""
    failed = []
    for name, close in closers:
        if close is None:
            continue
        try:
            close()
        except OSError as exc:
            failed.append(f"{name}: {exc.strerror or exc}")
    return failed


def is_write_failure(exc: OSError) -> bool:
    """A file write the system refused (full disk, quota, I/O error, read-only), not a port's
    error (pySerial's carry no errno)."""
    return exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO, errno.EROFS)


def output_failure(reason: str, bag: bool) -> UserError:
    """The one line for a write that failed mid-run, saying what was kept."""
    kept = "the capture holds every byte written before it, the TUM every complete row"
    if bag:
        kept += ", the bag its last flush (mousepose bag recover restores it)"
    return UserError(f"cannot write the outputs ({reason}): stopped; {kept}", exit_code=1)
