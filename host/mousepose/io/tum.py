"""TUM trajectory files: ``t x y z qx qy qz qw`` per line, t in seconds, position in metres.

mousepose writes planar poses: z = 0 and a yaw-only unit quaternion. Reading accepts any unit
quaternion and keeps its yaw. Comment lines (``#``) and blank lines are skipped.
"""

from __future__ import annotations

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


def read_tum(path) -> TumTrajectory:
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise TumError(f"{path}: cannot read TUM file: {getattr(exc, 'strerror', None) or exc}") from None
    rows, linenos = [], []
    lines = text.splitlines()
    if lines and not text.endswith("\n"):
        lines.pop()   # a stream cut mid-row (a killed writer, a full disk): keep whole rows only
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
    yaw = np.unwrap(yaw)
    order = np.argsort(a[:, 0], kind="stable")
    return TumTrajectory(t_s=a[order, 0], xy_mm=a[order, 1:3] * 1000.0, yaw_rad=yaw[order])
