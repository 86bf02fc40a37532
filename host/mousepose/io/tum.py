"""TUM trajectory files: ``t x y z qx qy qz qw`` per line, t in seconds, position in metres.

mousepose writes planar poses: z = 0 and a yaw-only unit quaternion. Reading accepts any unit
quaternion and keeps its yaw. Comment lines (``#``) and blank lines are skipped.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserError
from .atomic import write_atomic


class TumError(UserError):
    """A TUM file that cannot be read or parsed."""


@dataclass(frozen=True)
class TumTrajectory:
    t_s: np.ndarray  # (F,)
    xy_mm: np.ndarray  # (F, 2)
    yaw_rad: np.ndarray  # (F,)
    skipped: tuple = ()   # "FILE:LINE: why" of each row read over (a reader says so)


def format_rows(t_s, xy_mm, yaw_rad) -> str:
    t = np.asarray(t_s, float)
    xy = np.asarray(xy_mm, float) / 1000.0
    half = np.asarray(yaw_rad, float) / 2.0
    cols = np.column_stack([t, xy[:, 0], xy[:, 1], np.sin(half), np.cos(half)])
    if cols.shape[0] == 0:
        return ""
    # z, qx and qy are 0 for a planar pose: written as text, not formatted (the daemon writes
    # a row per read, 1000 a second)
    fmt = "%.6f %.9f %.9f 0.0 0.0 0.0 %.12f %.12f"
    return ((fmt + "\n") * cols.shape[0]) % tuple(cols.ravel().tolist())   # one format call


class TumAppender:
    """A TUM file written as it goes, each batch of rows whole or not at all: one ``write``
    per batch, straight to the kernel (a SIGKILL keeps every batch written), and on a failure
    (a full disk) the file is cut back to its last whole row before the OSError is raised, so
    it never ends in part of a row. Opens a new file, or takes over an empty one (a run
    killed while it started)."""

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND
        self._fd = os.open(self.path, flags | (os.O_EXCL if not _empty_file(self.path) else 0), 0o644)
        self.size = os.fstat(self._fd).st_size

    def write(self, t_s, xy_mm, yaw_rad) -> None:
        data = format_rows(t_s, xy_mm, yaw_rad).encode()
        view, done = memoryview(data), 0
        try:
            while done < len(data):
                done += os.write(self._fd, view[done:])
        except OSError:
            if done:
                os.ftruncate(self._fd, self.size)   # frees what it took: works on a full disk
            raise
        self.size += len(data)

    def flush(self) -> None:
        """Nothing is buffered here (each batch went to the kernel whole)."""

    def close(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)


def _empty_file(path: Path) -> bool:
    try:
        return path.is_file() and path.stat().st_size == 0
    except OSError:
        return False


def write_tum(path, t_s, xy_mm, yaw_rad) -> None:
    try:
        write_atomic(path, format_rows(t_s, xy_mm, yaw_rad))
    except OSError as exc:
        raise TumError(f"{path}: cannot write: {exc.strerror or exc}") from None


def _check_rows(path, a: np.ndarray, linenos: list[int]) -> None:
    """Refuse what is not a trajectory: a zero quaternion has no orientation; timestamps all
    alike give no time axis."""
    norm = np.linalg.norm(a[:, 4:8], axis=1)
    if np.any(norm < 1e-9):
        row = int(np.argmax(norm < 1e-9))
        raise TumError(f"{path}:{linenos[row]}: zero quaternion (no orientation)")
    if len(a) > 1 and np.all(a[:, 0] == a[0, 0]):
        raise TumError(f"{path}: every pose has the same timestamp ({a[0, 0]:g} s)")


def unique_times(where: str, t_s: np.ndarray, xy_mm: np.ndarray, yaw_rad: np.ndarray,
                 labels=None):
    """(t, xy, yaw) in time order with repeated rows dropped; a TumError for one timestamp
    with two different poses (which of them is the trajectory?). ``labels[i]`` names row i
    in the message (a line number); ``where`` the file."""
    order = np.argsort(t_s, kind="stable")
    t, xy, yaw = t_s[order], xy_mm[order], yaw_rad[order]
    same = np.flatnonzero(np.diff(t) == 0)
    if same.size:
        dpos = np.hypot(*(xy[same + 1] - xy[same]).T)
        dyaw = np.abs(np.angle(np.exp(1j * (yaw[same + 1] - yaw[same]))))
        differ = (dpos > 1e-6) | (dyaw > 1e-9)     # 1 nm, a TUM row's last digit
        if differ.any():
            k = int(np.flatnonzero(differ)[0])
            i, j = order[same[k]], order[same[k] + 1]
            rows = (f"lines {labels[i]} and {labels[j]}" if labels is not None
                    else f"rows {i + 1} and {j + 1}")
            raise TumError(f"{where}: {rows} have the same timestamp ({t[same[k]]:.6f} s) and "
                           f"different poses ({dpos[k]:.3f} mm, {np.degrees(dyaw[k]):.3f} deg "
                           f"apart; {int(differ.sum())} such pairs): which one is the trajectory?")
        keep = np.concatenate([[True], np.diff(t) != 0])
        t, xy, yaw = t[keep], xy[keep], yaw[keep]
    return t, xy, yaw


def read_tum(path) -> TumTrajectory:
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise TumError(f"{path}: cannot read TUM file: {getattr(exc, 'strerror', None) or exc}") from None
    rows, linenos, skipped = [], [], []
    lines = text.splitlines()
    if lines and not text.endswith("\n"):
        lines.pop()   # a stream cut mid-row (a killed writer, a full disk): keep whole rows only
        skipped.append(f"{path}:{len(lines) + 1}: skipped: a row cut short (no end of line; "
                       "a writer killed or a disk full)")
    for lineno, line in enumerate(lines, 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != 8:
            raise TumError(f"{path}:{lineno}: expected 8 columns (t x y z qx qy qz qw), got {len(parts)}")
        try:
            rows.append([float(p) for p in parts])
            linenos.append(lineno)
        except ValueError:
            raise TumError(f"{path}:{lineno}: not a number in {s!r}") from None
    if not rows:
        raise TumError(f"{path}: no poses")
    a = np.asarray(rows)
    if not np.all(np.isfinite(a)):
        raise TumError(f"{path}: non-finite values")
    qx, qy, qz, qw = a[:, 4], a[:, 5], a[:, 6], a[:, 7]
    _check_rows(path, a, linenos)
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    t, xy, yaw = unique_times(str(path), a[:, 0], a[:, 1:3] * 1000.0, yaw, labels=linenos)
    return TumTrajectory(t_s=t, xy_mm=xy, yaw_rad=np.unwrap(yaw), skipped=tuple(skipped))
