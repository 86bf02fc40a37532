"""Raw captures: every byte received from the device, append-only, replayable.

A capture is the byte stream exactly as it came off the port (COBS frames and any line noise,
up to the last frame delimiter received: a frame cut off by the end of the link is not kept),
so `mousepose decode` and `mousepose replay --capture` read it with the same decoders as a live
port. The writer issues one ``write`` system call per batch of received bytes, straight to the
kernel (no user-space buffer), so a daemon killed with SIGKILL leaves every batch it had
received; ``fsync_every_s`` bounds what a power cut can take. A truncated last frame is
tolerated by both readers (an INCOMPLETE tail, S5.6).

A capture is a sequence of sessions (protocol/spec.md S11): the writer starts each with a
MARK frame (SESSION in a new file, APPEND when ``append`` adds one to an existing file; a file
that exists is refused otherwise), and the daemon marks each device reboot with the session
time it gave it, so a reader places every frame exactly where the daemon did. Marks go in at
frame boundaries only: the writer holds back the bytes after the last delimiter of a batch
(at most one partial frame) until the rest arrives. A capture that never received a byte is
removed on close: a failed run leaves nothing that looks like a result.
"""

from __future__ import annotations

import itertools
import os
import time
from pathlib import Path

from ..errors import UserError
from ..protocol import MarkKind, MsgType, encode_frame


def mark_frame(kind: MarkKind, seq: int = 0, t_us: int = 0, value_us: int = 0) -> bytes:
    """One S11.2 MARK frame, delimited at both ends (S2.3: the leading 0x00 ends whatever a
    cut-off earlier session left unterminated, and is ignored otherwise)."""
    return b"\x00" + encode_frame(MsgType.MARK, {"kind": int(kind), "seq": seq,
                                                  "t_us": t_us, "value_us": value_us})


class CaptureWriter:
    def __init__(self, path: Path | str, fsync_every_s: float = 1.0, append: bool = False,
                 n_sensors: int | None = None):
        """``n_sensors``: the rig's sensor count; a session is appended only to a capture whose
        SAMPLEs have that ``n`` (S11.3: one ``n`` a capture, so a replay places every SAMPLE
        where the live host did)."""
        self.path = Path(path)
        if append and self.path.is_dir():
            raise UserError(f"is a directory, not a capture file: {self.path}")
        # an empty file (a run killed before its first byte) is taken over, not refused
        empty = self.path.is_file() and self.path.stat().st_size == 0
        if self.path.exists() and not append and not empty:
            raise UserError(f"capture file exists already: {self.path} (--append adds a session to it)")
        if append and self.path.exists() and not empty:
            held = _capture_sample_n(self.path)
            if n_sensors is not None and held is not None and held != n_sensors:
                raise UserError(f"{self.path} holds SAMPLEs of {held} sensors and this rig has "
                                f"{n_sensors}: a capture holds one rig (protocol S11.3); "
                                "write this run to a new capture")
        self.append = append and self.path.exists() and not empty
        self._created = not self.path.exists() or empty
        self._size0 = 0 if self._created else self.path.stat().st_size
        self._fd = None
        self.fsync_every_s = fsync_every_s
        self._last_sync = time.monotonic()
        self.bytes_written = 0
        self._tail = b""            # bytes after the last delimiter, held for the frame's rest
        self._made_dirs: list[Path] = []
        try:
            self._made_dirs = [d for d in [self.path.parent, *self.path.parent.parents]
                               if not d.exists()]      # removed again if nothing is kept
            self.path.parent.mkdir(parents=True, exist_ok=True)
            flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND | (0 if append or empty else os.O_EXCL)
            self._fd = os.open(self.path, flags, 0o644)
        except OSError as exc:
            raise UserError(f"cannot write capture {self.path}: {exc.strerror}") from None

    def _put(self, data: bytes) -> None:
        if self.bytes_written == 0 and data:   # the session's first bytes: its mark first
            data = mark_frame(MarkKind.APPEND if self.append else MarkKind.SESSION,
                              value_us=time.time_ns() // 1000) + data
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        self.bytes_written += len(data)

    def write(self, data: bytes) -> None:
        """Bytes as received from the port; written through to the last delimiter."""
        buf = self._tail + data
        cut = buf.rfind(b"\x00") + 1
        self._tail = buf[cut:]
        if cut:
            self._put(buf[:cut])
        now = time.monotonic()
        if self.fsync_every_s is not None and now - self._last_sync >= self.fsync_every_s:
            os.fsync(self._fd)
            self._last_sync = now

    def new_link(self) -> None:
        """The link was lost and is opened again within this session (S11.1): the bytes after
        the old link's last delimiter are a frame the daemon never saw end; glued to the new
        link's first bytes, S2.8 could recover it in the file, a read the live run did not
        have (replay = live, S11.3). Not written, as at ``close``."""
        self._tail = b""

    def mark_reboot(self, seq: int, t_us: int, session_us: int) -> None:
        """S11.2: the SAMPLE (``seq``, raw ``t_us``), already written, began a new device boot
        and was placed at ``session_us``."""
        self._put(mark_frame(MarkKind.REBOOT, seq, t_us, session_us)[1:])

    def close(self, keep: bool = True) -> None:
        """Flush and close. ``keep=False`` (the session recorded nothing worth keeping, e.g.
        no SAMPLE ever arrived): a file this writer created is removed, an appended one is cut
        back to what it held before."""
        if self._fd is None:
            return
        try:
            # the bytes after the last delimiter are a frame the daemon never saw end (the
            # link closed mid-frame): not written, as a kill would not have written them. An
            # appended session's MARK would otherwise give it the delimiter it never had, and
            # its replay a read the live run did not have (replay = live, S11.3).
            self._tail = b""
            if not keep and not self._created:
                os.ftruncate(self._fd, self._size0)
            os.fsync(self._fd)
        finally:
            os.close(self._fd)
            self._fd = None
            if self._created and (not keep or self.bytes_written == 0):
                self.path.unlink(missing_ok=True)
                for d in self._made_dirs:      # an --out made for this run, still empty
                    try:
                        d.rmdir()
                    except OSError:
                        break

    def __enter__(self) -> "CaptureWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# a capture begins with its session's MARK frame (S11.2): it ends within these bytes
_HEAD = 256


def _capture_sample_n(path: Path, chunk: int = 1 << 16) -> int | None:
    """The ``n`` of a capture's first decoded SAMPLE (None: it has none), read up to it in one
    pass; a UserError unless ``path`` begins as a capture does: its first frame a MARK, ending
    within its first ``_HEAD`` bytes (S11.2), so a file that is no capture is refused from its
    first read."""
    from ..protocol import StreamDecoder
    from ..protocol.stream import Status

    decoder = StreamDecoder()
    try:
        with open(path, "rb") as fh:
            frames = [e for e in decoder.feed(fh.read(max(chunk, _HEAD))) if e.length]
            first = frames[0] if frames else None
            if (first is None or first.status is not Status.OK or first.type is not MsgType.MARK
                    or first.offset + first.length >= _HEAD):     # its delimiter past the head
                raise UserError(f"{path}: not a mousepose capture (it does not begin with a "
                                "session MARK frame): --append adds sessions only to a capture")
            rest = (e for data in iter(lambda: fh.read(chunk), b"") for e in decoder.feed(data))
            return next((len(e.fields["sensors"]) for e in itertools.chain(frames, rest)
                         if e.ok and e.type is MsgType.SAMPLE), None)
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None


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


def capture_reads(data: bytes, path, n_sensors: int | None, session: int | None = None):
    """The bytes of a capture -> ``Reads`` of its SAMPLE frames (protocol.samples), on the
    daemon's session timeline (``n_sensors`` None: that of its first SAMPLE); ``session``
    (1-based) picks one of an appended capture's sessions. A capture with no such frames, or
    with several sessions and no choice, is a UserError saying what it has instead."""
    from ..protocol import decode_samples, reads_from_batch
    from ..protocol.samples import place_frames

    batch = decode_samples(data, n_sensors)
    if len(batch) == 0:
        extra = f" ({batch.frames_other_n} SAMPLEs with another sensor count)" if batch.frames_other_n else ""
        want = f" for {n_sensors} sensors" if n_sensors is not None else ""
        raise UserError(f"{path}: no SAMPLE frames{want}{extra}")
    n = place_frames(batch).n_sessions
    if session is None and n > 1:
        raise UserError(f"{path} holds {n} capture sessions (appended with --append): "
                        f"choose one with --session 1..{n}")
    if session is not None and not 1 <= session <= n:
        raise UserError(f"{path}: no session {session} (it holds {n})")
    return reads_from_batch(batch, None if session is None else session - 1)
