"""Raw CSV logs: one row per read, the counts each chip reported since the previous row.

Header ``t_us,s0_dx,s0_dy,s0_ok,s1_dx,s1_dy,s1_ok,...`` (pose issue); ``s{i}_ok`` is optional
(default 1; 0: the device could not read sensor i for that row). Counts are as the chip
reports them (before flip, scale and rotation). Columns are found by name, so extra columns
are allowed; mousepose writes two optional ones after the standard ones: ``s{i}_ovf``
(1: the chip's DXOVF or DYOVF was set) and ``s{i}_q`` (IMAGE_QUALITY); with a gyro (issue 25)
two more: ``gz_raw`` (the sum over the row's ticks of the gyro's raw z-rate readings, one
reading per tick, in LSB; positive for a counter-clockwise turn seen from above, REP-103's z
up; the rig file's ``[imu]`` says LSB per dps and the tick rate) and ``gyro_ok`` (optional,
default 1; 0: some tick of the row had no valid reading).
"""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np

from ..errors import UserError
from .atomic import write_atomic
from ..pose.types import Reads

_COL = re.compile(r"^s(\d+)_(dx|dy|ok|ovf|q)$")


class RawCsvError(UserError):
    """A raw CSV log that cannot be read or does not match the rig."""


def write_raw_csv(path_or_file, t_us, dx_counts, dy_counts, ok=None, overflow=None, quality=None,
                  gz_raw=None, gyro_ok=None):
    dx = np.asarray(dx_counts, np.int64)
    dy = np.asarray(dy_counts, np.int64)
    F, N = dx.shape
    ok = np.ones((F, N), np.int64) if ok is None else np.asarray(ok, np.int64)
    names = ["t_us"]
    cols = [np.asarray(t_us, np.int64)[:, None]]
    block = np.empty((F, 3 * N), np.int64)
    block[:, 0::3], block[:, 1::3], block[:, 2::3] = dx, dy, ok
    for i in range(N):
        names += [f"s{i}_dx", f"s{i}_dy", f"s{i}_ok"]
    cols.append(block)
    if overflow is not None:
        names += [f"s{i}_ovf" for i in range(N)]
        cols.append(np.asarray(overflow, np.int64))
    if quality is not None:
        names += [f"s{i}_q" for i in range(N)]
        cols.append(np.asarray(quality, np.int64))
    if gz_raw is not None:
        names.append("gz_raw")
        cols.append(np.asarray(gz_raw, np.int64)[:, None])
        if gyro_ok is not None:
            names.append("gyro_ok")
            cols.append(np.asarray(gyro_ok, np.int64)[:, None])
    data = np.concatenate(cols, axis=1)
    buf = io.StringIO()
    np.savetxt(buf, data, fmt="%d", delimiter=",", header=",".join(names), comments="")
    if isinstance(path_or_file, (str, Path)):
        try:
            write_atomic(path_or_file, buf.getvalue())
        except OSError as exc:
            raise RawCsvError(f"{path_or_file}: cannot write: {exc.strerror or exc}") from None
    else:
        path_or_file.write(buf.getvalue())


HEADER_LINES = 1


def _bad_row(path, exc: ValueError) -> RawCsvError:
    """numpy's parse error, with its 0-based data row turned into the file's line number."""
    text = str(exc)
    m = re.search(r"\s*at row (\d+)(, column (\d+))?", text)
    if not m:
        return RawCsvError(f"{path}: bad row: {text}")
    line = int(m.group(1)) + HEADER_LINES + 1
    what = (text[:m.start()] + text[m.end():]).strip().rstrip(".;")
    cols = re.match(r"the number of columns changed from (\d+) to (\d+)", text)
    if cols:   # numpy counts this row from 1, the conversion errors from 0
        line -= 1
        what = f"{cols.group(2)} columns, the rows before it {cols.group(1)}"
    col = f" (column {m.group(3)})" if m.group(3) else ""
    return RawCsvError(f"{path}:{line}: {what}{col}")


def read_raw_csv(path, n_sensors: int | None = None) -> Reads:
    """Read a raw CSV log into ``Reads``; ``n_sensors`` (the rig's) is checked when given."""
    try:
        with open(path, "r", newline="") as fh:
            text = fh.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise RawCsvError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    return parse_raw_csv(text, path, n_sensors)


def parse_raw_csv(text: str, path, n_sensors: int | None = None) -> Reads:
    """The text of a raw CSV log -> ``Reads``; ``path`` names it in errors."""
    header, _, body = text.partition("\n")
    names = [h.strip() for h in header.strip().split(",")]
    if not names or names[0] != "t_us":
        raise RawCsvError(f"{path}: the header must start with t_us (got {header.strip()[:40]!r})")
    where: dict[tuple[int, str], int] = {}
    for j, name in enumerate(names[1:], 1):
        m = _COL.match(name)
        if m:
            where[(int(m.group(1)), m.group(2))] = j
    gyro_cols = {name: j for j, name in enumerate(names) if name in ("gz_raw", "gyro_ok")}
    if "gyro_ok" in gyro_cols and "gz_raw" not in gyro_cols:
        raise RawCsvError(f"{path}: a gyro_ok column without gz_raw")
    sensors = sorted({i for i, _ in where})
    n = (max(sensors) + 1) if sensors else 0
    if n == 0:
        raise RawCsvError(f"{path}: no sensor columns (s0_dx, s0_dy, ...) in the header")
    for i in range(n):
        for kind in ("dx", "dy"):
            if (i, kind) not in where:
                raise RawCsvError(f"{path}: missing column s{i}_{kind}")
    if n_sensors is not None and n != n_sensors:
        raise RawCsvError(f"{path}: the log has {n} sensors but the rig has {n_sensors}")
    if not body.strip():
        raise RawCsvError(f"{path}: no rows after the header")
    try:
        data = np.loadtxt(io.StringIO(body), delimiter=",", dtype=np.int64, ndmin=2)
    except ValueError as exc:
        raise _bad_row(path, exc) from None
    if data.shape[1] != len(names):
        raise RawCsvError(f"{path}: rows have {data.shape[1]} columns, the header {len(names)}")

    def col(i, kind, default=None):
        j = where.get((i, kind))
        return None if j is None else data[:, j]

    dx = np.column_stack([col(i, "dx") for i in range(n)])
    dy = np.column_stack([col(i, "dy") for i in range(n)])
    ok = np.column_stack([col(i, "ok") if (i, "ok") in where else np.ones(len(data), np.int64) for i in range(n)])
    ovf = None
    if any((i, "ovf") in where for i in range(n)):
        ovf = np.column_stack([col(i, "ovf") if (i, "ovf") in where else np.zeros(len(data), np.int64) for i in range(n)]) != 0
    q = None
    if all((i, "q") in where for i in range(n)):
        q = np.column_stack([col(i, "q") for i in range(n)])
    t = data[:, 0]
    if np.any(np.diff(t) < 0):
        k = int(np.argmax(np.diff(t) < 0)) + 1
        raise RawCsvError(f"{path}:{k + HEADER_LINES + 1}: t_us goes backwards ({t[k - 1]} -> {t[k]})")
    gz = gok = None
    if "gz_raw" in gyro_cols:
        gz = data[:, gyro_cols["gz_raw"]].copy()
        gok = (data[:, gyro_cols["gyro_ok"]] != 0 if "gyro_ok" in gyro_cols
               else np.ones(len(data), bool))
    return Reads(t_us=t, dx_counts=dx, dy_counts=dy, ok=ok != 0, overflow=ovf, quality=q,
                 gz_raw=gz, gyro_ok=gok)
