"""Output files that are either whole or absent.

``write_atomic`` and ``atomic_target`` write to a temporary file beside the destination, fsync
it and rename it into place, so a reader (or a user after a crash or a full disk) sees the old
file or the complete new one, never part of one; on failure the temporary is removed.
``Rollback`` is for a command with several outputs: if a later one fails, the ones it already
wrote are removed, so a failed command leaves nothing that looks like a result.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_target(path: Path | str):
    """Yield a temporary path with the destination's suffix (plot writers pick the format by
    it); on success it replaces ``path``, on any exception it is removed."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}",
                               dir=path.parent if str(path.parent) else ".")
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_atomic(path: Path | str, data: str | bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all (raises OSError, leaving no file)."""
    with atomic_target(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)


class Rollback:
    """``with Rollback() as written: ... written.add(path)``: on an exception every path
    added (each written whole) is removed again."""

    def __init__(self):
        self.paths: list[Path] = []

    def add(self, path: Path | str | None) -> None:
        if path is not None:
            self.paths.append(Path(path))

    def __enter__(self) -> "Rollback":
        return self

    def __exit__(self, exc_type, *_) -> None:
        if exc_type is not None:
            for p in self.paths:
                with contextlib.suppress(OSError):
                    p.unlink()
