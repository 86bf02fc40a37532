"""Watching a live device while the user pushes the robot: frames -> ``Reads`` of one push.

The SAMPLEs go through ``protocol.samples.SampleReads`` (the one SAMPLE -> reads path). A push
starts when any sensor has moved ``START_COUNTS`` since the watch began and ends once every
sensor has been still for ``STILL_S`` of device time after it; the device clock, not the wall
clock, times it, so a loaded machine or the virtual rig's fast mode see the same push.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..device.link import DeviceLink, LinkLost
from ..errors import UserError
from ..pose.types import Reads
from ..protocol import ST_SKIPPED, MsgType, SampleReads

START_COUNTS = 40  # about 1 mm at 1000 CPI: a push has begun
STILL_S = 0.5  # no counts on any sensor for this long after moving: the push is over


@dataclass
class Watched:
    """What one watch saw: the reads (None if no SAMPLE came) and line figures."""

    reads: Reads | None
    frames: int = 0
    lost: int = 0  # SAMPLEs the sequence numbers say never arrived
    moved: bool = False  # a push began
    ended: bool = False  # ... and the robot came to rest again
    status_or: np.ndarray | None = None  # (N,) OR of every status byte seen
    skipped_t_us: list[int] = field(default_factory=list)  # SAMPLEs flagged SKIPPED (a resync, S6.1.8)
    notes: list[str] = field(default_factory=list)


def _concat(parts: list[Reads]) -> Reads | None:
    parts = [p for p in parts if p.n_reads]
    if not parts:
        return None
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    quality = None if any(p.quality is None for p in parts) else cat("quality")
    gyro = not any(p.gz_raw is None for p in parts)     # the gyro's block (S6.1.9) throughout
    return Reads(t_us=cat("t_us"), dx_counts=cat("dx_counts"), dy_counts=cat("dy_counts"),
                 ok=cat("ok"), overflow=cat("overflow"), quality=quality,
                 gap_bridged=cat("gap_bridged"), gz_raw=cat("gz_raw") if gyro else None,
                 gyro_ok=cat("gyro_ok") if gyro else None)


SILENT_S = 10.0  # wall seconds without a SAMPLE: the device stopped sending (a loaded host is slower)


def watch(link: DeviceLink, n: int, max_s: float, until_push: bool = True,
          still_s: float = STILL_S, progress=None, progress_s: float = 0.5) -> Watched:
    """Read SAMPLEs for up to ``max_s`` of device time: the whole span (``until_push`` False)
    or until a push has begun and ended (``still_s`` without counts); or until no SAMPLE came
    for ``SILENT_S``. ``progress(reads)`` is called every ``progress_s`` of device time once a
    push has begun, with the reads since its previous call (the first: all so far)."""
    sr = SampleReads(n)
    parts: list[Reads] = []
    w = Watched(reads=None)
    t0 = t_last_motion = t_shown = None
    n_shown = 0     # parts already handed to progress
    seq_prev = t_prev = None
    wraps = 0
    motion = 0
    last_frame = time.monotonic()
    while time.monotonic() - last_frame < SILENT_S:
        try:
            events = link.poll()
        except LinkLost as exc:
            w.notes.append(f"the link went away: {exc}")
            break
        for e in events:
            if not (e.ok and e.type is MsgType.SAMPLE):
                continue
            f = e.fields
            seq = f["seq"]
            if seq_prev is not None:
                w.lost += (seq - seq_prev - 1) % 65536
            seq_prev = seq
            st = np.array([s["status"] for s in f["sensors"]], np.int64)
            w.status_or = st if w.status_or is None else w.status_or | st
            w.frames += 1
            last_frame = time.monotonic()
            if t_prev is not None and f["t_us"] < t_prev:
                wraps += 1  # the 32-bit device clock wrapped (S6.1.2)
            t_prev = f["t_us"]
            t = f["t_us"] + (wraps << 32)
            if np.any(st & ST_SKIPPED):   # a tick that read no sensor: a bus resync (S6.1.8)
                w.skipped_t_us.append(t)
            t0 = t if t0 is None else t0
            sr.add(t, f["sensors"], gyro=f.get("gyro"))
        r = sr.take()
        if r.n_reads:
            parts.append(r)
            step = np.abs(r.dx_counts) + np.abs(r.dy_counts)
            moving = step.max(axis=1) > 0
            motion += int(step.max(axis=1).sum())
            if motion >= START_COUNTS:
                w.moved = True
            if moving.any():
                t_last_motion = int(r.t_us[np.flatnonzero(moving)[-1]])
            t_now = int(r.t_us[-1])
            if progress is not None and w.moved and (t_shown is None or
                                                     (t_now - t_shown) * 1e-6 >= progress_s):
                progress(_concat(parts[n_shown:]))
                t_shown, n_shown = t_now, len(parts)
            if until_push and w.moved and t_last_motion is not None and \
                    (t_now - t_last_motion) * 1e-6 >= still_s:
                w.ended = True
                break
            if (t_now - t0) * 1e-6 >= max_s:
                break
    else:
        w.notes.append(f"no SAMPLE for {SILENT_S:g} s: the device stopped sending")
    w.reads = _concat(parts)
    return w


def require_reads(w: Watched, what: str) -> Reads:
    """The reads of a watch, or one UserError saying nothing came."""
    if w.reads is None:
        raise UserError(f"{what}: no SAMPLE frames from the device" +
                        (f" ({w.notes[0]})" if w.notes else ""))
    return w.reads
