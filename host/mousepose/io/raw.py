"""Every raw recording, one reader: a capture (``capture.bin``), a raw CSV, or a run folder.

What a file is comes from its content, not its name: a raw CSV is text whose first line starts
with ``t_us``; anything else is read as a capture (the bytes as they came off the port) through
``protocol.samples``, the one SAMPLE -> reads path. A directory is a run folder, the ``--out DIR``
of ``mousepose run``: its ``capture.bin`` is the recording (the TUM and bag beside it are
outputs, not inputs).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import UserError
from ..pose.types import Reads
from .capture import capture_reads, open_capture
from .rawcsv import parse_raw_csv

RUN_CAPTURE = "capture.bin"  # what `mousepose run --out DIR` names its raw capture


def recording_path(path: Path | str) -> Path:
    """The file that holds a recording: the path itself, or a run folder's capture."""
    p = Path(path)
    if p.is_dir():
        cap = p / RUN_CAPTURE
        if not cap.is_file():
            raise UserError(f"{path}: a folder, but not a run folder: no {RUN_CAPTURE} in it "
                            "(give the --out DIR of `mousepose run`, a capture or a raw CSV)")
        return cap
    return p


def looks_like_raw_csv(data: bytes) -> bool:
    """A raw CSV's first line starts with t_us (a UTF-8 byte-order mark allowed)."""
    return data.lstrip(b"\xef\xbb\xbf").lstrip()[:4] == b"t_us"


def _is_text(data: bytes) -> bool:
    if b"\x00" in data[:65536]:
        return False
    try:
        data[:65536].decode("utf-8")
    except UnicodeDecodeError as exc:
        return exc.start > 65530  # a multi-byte character cut at the probe's end
    return True


def read_recording(path: Path | str, n_sensors: int | None = None,
                   session: int | None = None) -> Reads:
    """A capture, raw CSV or run folder -> ``Reads``; ``n_sensors`` (the rig's) is checked
    when given; ``session`` (1-based) picks one session of a capture appended to with
    `run --append`. Every failure is one ``UserError`` naming the file."""
    p = recording_path(path)
    with open_capture(p) as fh:
        data = fh.read()
    if session is not None and (looks_like_raw_csv(data) or _is_text(data)):
        raise UserError(f"{p}: --session picks a session of a capture; this is a raw CSV")
    if looks_like_raw_csv(data):
        text = data.decode("utf-8", errors="replace").lstrip("\ufeff")
        return parse_raw_csv(text, p, n_sensors)
    if data and _is_text(data):
        # text, but not our CSV: its header is the likely mistake, say so rather than "no frames"
        return parse_raw_csv(data.decode("utf-8"), p, n_sensors)
    return capture_reads(data, p, n_sensors, session)
