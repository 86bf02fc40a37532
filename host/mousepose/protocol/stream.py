"""Streaming decoder (protocol/spec.md S2, S3, S5): bytes in, frames and error events out.

A byte-driven state machine in the manner of pw_hdlc: every frame comes out as an ``Event``
with a ``Status`` and its raw bytes; corrupt input is data, never an exception. The decoder
resynchronises at the next 0x00 (S2.6), so a bad frame costs only itself, and it gives the
same events and counters however the stream is chunked.
"""

from __future__ import annotations

import enum
import os
from collections.abc import Callable, Iterable, Iterator
from binascii import crc_hqx
from dataclasses import dataclass, field

import numpy as np
from cobs import cobs

from .boots import DUPLICATE, OUT_OF_ORDER, WRAP32, BootRule, count
from .messages import (
    LAYOUTS,
    MAX_ENCODED,
    N_MAX,
    N_MIN,
    VERSION_MAJOR,
    VERSION_MINOR,
    MsgType,
    crc16,
)

SEQ_MOD = 1 << 16

try:    # feed_runs' frame loop in C (_wire.c), when it was built at install
    from . import _wire
except ImportError:     # pragma: no cover - installed without a C compiler
    _wire = None
if os.environ.get("MOUSEPOSE_NUMPY") == "1":     # the pure Python path (pose/_c.py likewise)
    _wire = None


class Status(enum.Enum):
    """What a receiver reports for one frame (S5.6 gives the order of checks)."""

    OK = "OK"
    OVERSIZE = "OVERSIZE"
    FRAMING = "FRAMING"
    TRUNCATED = "TRUNCATED"
    CRC_MISMATCH = "CRC_MISMATCH"
    BAD_VERSION = "BAD_VERSION"
    UNKNOWN_TYPE = "UNKNOWN_TYPE"
    BAD_FIELD = "BAD_FIELD"
    BAD_LENGTH = "BAD_LENGTH"
    INCOMPLETE = "INCOMPLETE"


@dataclass(slots=True)
class Event:
    """One decoded frame or one error.

    ``raw`` is the frame as it came off the wire, COBS-encoded, without its delimiter
    (truncated to the first ``MAX_ENCODED + 1`` bytes for OVERSIZE); ``offset`` is the stream
    offset of its first byte and ``length`` its full length. For OK frames ``type`` and
    ``fields`` hold the message; for SAMPLEs ``lost_before`` is the number of SAMPLEs the
    sequence numbers say were lost just before this one (S6.1.1). ``other_n``: a SAMPLE whose
    ``n`` is not the stream's (S6.1.5, 1.4's review 11 M2): reported with its fields, and no
    part of S6.1.1 or S6.2.4 (no ``lost_before``, never a duplicate, out of order or restart,
    and the SAMPLEs around it are judged as if it were not there).
    """

    status: Status
    offset: int
    length: int
    raw: bytes
    type: MsgType | None = None
    fields: dict | None = None
    version: int | None = None
    newer_minor: bool = False
    lost_before: int = 0
    duplicate: bool = False
    out_of_order: bool = False
    restart: bool = False
    other_n: bool = False

    @property
    def ok(self) -> bool:
        return self.status is Status.OK

    def to_json(self) -> dict:
        out = {"status": self.status.value, "offset": self.offset, "length": self.length}
        if self.ok:
            out["type"] = self.type.name
            out["version"] = f"{self.version >> 4}.{self.version & 0xF}"
            if self.newer_minor:
                out["newer_minor"] = True
            if self.type is MsgType.SAMPLE:
                out["lost_before"] = self.lost_before
                for flag in ("duplicate", "out_of_order", "restart", "other_n"):
                    if getattr(self, flag):
                        out[flag] = True
            out["fields"] = self.fields
        else:
            out["raw"] = self.raw.hex()
        return out


@dataclass(slots=True)
class SampleRun:
    """Consecutive SAMPLEs as arrays (``StreamDecoder.feed_runs``): K >= 1 frames that decoded
    OK, in order, with the same version and ``n``, each one sequence number after the one
    before (no loss, duplicate, reorder or restart anywhere in the run, nor before its first
    frame). ``events()`` gives exactly the ``Event``s that ``feed`` gives for them."""

    offset: int           # the first frame's stream offset
    raw: bytes            # the K encoded frames, each followed by its 0x00 delimiter
    version: int
    seq: np.ndarray       # (K,) int64
    t_us: np.ndarray      # (K,) int64, raw device time
    status: np.ndarray    # (K, n) int64, and likewise the sensor blocks' other fields
    x_counts: np.ndarray
    y_counts: np.ndarray
    quality: np.ndarray

    def __len__(self) -> int:
        return len(self.seq)

    def events(self) -> list[Event]:
        n = self.status.shape[1]
        step = len(self.raw) // len(self)       # every frame of a run has the same length
        sensors = np.stack([self.status, self.x_counts, self.y_counts, self.quality], axis=2)
        out = []
        for i, (seq, t, blocks) in enumerate(zip(self.seq.tolist(), self.t_us.tolist(),
                                                 sensors.tolist())):
            fields = {"seq": seq, "t_us": t, "n": n, "sensors": [
                dict(zip(_SAMPLE.block_names, b)) for b in blocks]}
            out.append(Event(Status.OK, self.offset + i * step, step - 1,
                             self.raw[i * step:(i + 1) * step - 1], MsgType.SAMPLE, fields,
                             self.version, False))
        return out


_SAMPLE = LAYOUTS[int(MsgType.SAMPLE)]
_SAMPLE_TYPE = int(MsgType.SAMPLE)
assert _SAMPLE.head_names == ("seq", "t_us", "n") and _SAMPLE.tail is None  # no tail groups
assert _SAMPLE.block_names == ("status", "x_counts", "y_counts", "quality")     # SampleRun's


@dataclass
class Counters:
    """Totals over a stream. ``bytes_discarded`` counts the bytes (delimiters included) of
    every frame that did not decode OK."""

    bytes_in: int = 0
    frames_ok: int = 0
    bytes_discarded: int = 0
    errors: dict[str, int] = field(default_factory=lambda: {
        s.value: 0 for s in Status if s is not Status.OK})
    by_type: dict[str, int] = field(default_factory=dict)
    newer_minor: int = 0
    seq_gaps: int = 0        # SAMPLEs after which one or more were missing
    frames_lost: int = 0     # sum of lost_before: SAMPLEs S6.1.1's count skipped (review 11's L10)
    duplicates: int = 0
    out_of_order: int = 0
    restarts: int = 0        # device boots S6.2.4 found (SAMPLEs flagged restart)
    other_n: int = 0         # SAMPLEs of another n than the stream's (S6.1.5: skipped)

    def to_json(self) -> dict:
        return {
            "bytes_in": self.bytes_in, "frames_ok": self.frames_ok,
            "bytes_discarded": self.bytes_discarded, "errors": dict(self.errors),
            "by_type": dict(self.by_type), "newer_minor": self.newer_minor,
            "seq_gaps": self.seq_gaps, "frames_lost": self.frames_lost,
            "duplicates": self.duplicates, "out_of_order": self.out_of_order,
            "restarts": self.restarts, "other_n": self.other_n,
        }


def _classify(chunk: bytes) -> tuple[Status, MsgType | None, dict | None, int | None, bool]:
    """S5.6 for one COBS-encoded frame of at most MAX_ENCODED bytes (no delimiter)."""
    try:
        body = cobs.decode(chunk)
    except cobs.DecodeError:
        return Status.FRAMING, None, None, None, False
    return decode_body(body)


def header_status(body: bytes) -> Status | None:
    """The checks of S5.6 that every message shares, in order (TRUNCATED below 4 bytes,
    CRC_MISMATCH, BAD_VERSION, UNKNOWN_TYPE); None when the body passes them all. Both the
    streaming and the batch decoder start here."""
    if len(body) < 4:
        return Status.TRUNCATED
    if crc16(body[:-2]) != body[-2] | body[-1] << 8:
        return Status.CRC_MISMATCH
    if body[0] >> 4 != VERSION_MAJOR:
        return Status.BAD_VERSION
    if body[1] not in LAYOUTS:
        return Status.UNKNOWN_TYPE
    return None


def decode_body(body: bytes) -> tuple[Status, MsgType | None, dict | None, int | None, bool]:
    """Classify and decode one COBS-decoded body: (status, type, fields, version, newer_minor).

    S5.6 order after framing: the header checks (``header_status``), then the message's own
    length and range checks.
    """
    status = header_status(body)
    if status is not None:
        version = body[0] if status in (Status.BAD_VERSION, Status.UNKNOWN_TYPE) else None
        return status, None, None, version, False
    version = body[0]
    layout = LAYOUTS[body[1]]
    payload = memoryview(body)[2:-2]
    newer = (version & 0x0F) > VERSION_MINOR
    head = layout.head
    if len(payload) < head.size:
        return Status.TRUNCATED, layout.mtype, None, version, newer
    values = head.unpack_from(payload)
    fields = dict(zip(layout.head_names, values))
    size = head.size
    if layout.block is not None:
        n = values[layout.n_index]
        if not N_MIN <= n <= N_MAX:
            return Status.BAD_FIELD, layout.mtype, None, version, newer
        size += n * layout.block.size
        if len(payload) < size:
            return Status.TRUNCATED, layout.mtype, None, version, newer
        names = layout.block_names
        fields["sensors"] = [
            dict(zip(names, v)) for v in layout.block.iter_unpack(payload[head.size:size])]
    minor = version & 0x0F
    for since, names, st in layout.tail_groups:  # fields later minors appended (S5.2)
        if minor >= since:
            end = size + st.size
            if len(payload) < end:
                return Status.TRUNCATED, layout.mtype, None, version, newer
            fields.update(zip(names, st.unpack_from(payload, size)))
            size = end
        else:
            fields.update(dict.fromkeys(names, 0))    # 0 in older frames
    if layout.opt is not None and minor >= layout.opt_minor and len(payload) > size:
        # S6.1.9: a SAMPLE carries the gyro block or nothing after its sensors (a length in
        # between is BAD_LENGTH); in a frame of a newer minor, fewer bytes than the block are
        # fields of that minor (S5.2)
        end = size + layout.opt.size
        if len(payload) >= end:
            fields[layout.opt_name] = dict(zip(layout.opt_names,
                                               layout.opt.unpack_from(payload, size)))
            size = end
    if len(payload) > size and not newer:
        return Status.BAD_LENGTH, layout.mtype, None, version, newer
    return Status.OK, layout.mtype, fields, version, newer


class StreamDecoder:
    """Feed bytes, get events. Keeps ``counters``; never raises on wire data.

        dec = StreamDecoder()           # or StreamDecoder(n=3): a host configured for 3 sensors
        for chunk in chunks:
            for ev in dec.feed(chunk): ...
        for ev in dec.flush(): ...      # at end of stream: INCOMPLETE tail, if any

    ``n`` is the stream's sensor count (S6.1.5, 1.4): the one the host is configured for, or,
    None, the ``n`` of the first decoded SAMPLE (then ``self.n`` holds it). A SAMPLE of another
    ``n`` is flagged ``other_n`` and counted (``counters.other_n``) and takes no part in S6.1.1
    or S6.2.4.
    """

    def __init__(self, n: int | None = None) -> None:
        self.n = n
        self.counters = Counters()
        self._buf = bytearray()
        self._buf_offset = 0            # stream offset of _buf[0]
        self._oversize_len = 0          # >0 while discarding an oversize run (S2.5)
        self._oversize_head = b""
        self._oversize_tail = b""       # its last MAX_ENCODED bytes, for S2.8
        self._last_seq: int | None = None
        self._last_t = 0             # S6.1.1: t_us of the last counted SAMPLE (with _last_seq)
        self._boots = BootRule()    # S6.2.4: where a boot begins (``restart``)
        # feed_runs: (encoded length, body length, version byte, n) of the SAMPLEs it batches
        self._run_key: tuple[int, int, int, int] | None = None
        self._run_id: tuple[int, int, int] | None = None    # the last SAMPLE's (length, version, n)
        self._run_dtype: np.dtype | None = None

    def _learn_run(self, enc_len: int, version: int, n: int) -> None:
        self._run_id = (enc_len, version, n)
        body_len = 4 + _SAMPLE.payload_size(n)
        if body_len + 1 != enc_len:     # COBS adds one byte below 254 bytes of body
            self._run_key = None
            return
        self._run_key = (enc_len, body_len, version, n)
        dt = self._run_dtype = np.dtype([("h", "u1", (2,)), ("p", _SAMPLE.dtype(n)),
                                         ("crc", "<u2")])
        # _wire.sample_run's layout: (offset, size, signed) in the body, from the same dtype
        p0, pdt = dt.fields["p"][1], dt.fields["p"][0]

        def spec(d: np.dtype, off: int) -> tuple[int, int, bool]:
            return (off, d.itemsize, d.kind == "i")

        head = tuple(spec(pdt.fields[k][0], p0 + pdt.fields[k][1]) for k in ("seq", "t_us", "n"))
        bdt, boff = pdt.fields["sensors"]
        block = bdt.base
        self._run_layout = (head, p0 + boff, block.itemsize,
                            tuple(spec(block.fields[k][0], block.fields[k][1])
                                  for k in _SAMPLE.block_names))

    def feed(self, data: bytes) -> list[Event]:
        return self._feed(data, runs=False)

    def feed_runs(self, data: bytes) -> list["Event | SampleRun"]:
        """``feed``, with consecutive SAMPLEs as ``SampleRun``s (a reader that wants arrays:
        the daemon). Same counters, same frames in the same order: expanding every run with
        ``events()`` gives what ``feed`` gives.

        A SAMPLE joins a run when its encoded length, version byte and type are those of the
        last SAMPLE decoded one by one and its CRC holds; the run is then checked as a whole
        (``n``, sequence numbers one apart) and decoded with one ``numpy`` view. Anything
        else, and a run that fails its check, goes the way ``feed`` takes, frame by frame."""
        return self._feed(data, runs=True)

    def _feed(self, data: bytes, runs: bool) -> list:
        self.counters.bytes_in += len(data)
        events: list = []
        buf = self._buf
        buf += data
        start = 0
        bodies: list[bytes] = []
        starts: list[int] = []
        decode = cobs.decode
        wire = _wire if runs else None
        while True:
            if (wire is not None and self._run_key is not None and not self._oversize_len
                    and not self._boots.pending and self._last_seq is not None):
                key = self._run_key
                stop, k, last, cols = wire.sample_run(buf, start, key[0], key[2], _SAMPLE_TYPE,
                                                      key[3], self._last_seq, *self._run_layout)
                if k:
                    stop, k, last, cols = self._plain_columns(start, k, cols)
                if k:
                    self._run_columns(start, stop, k, last, cols, events)
                    start = stop
            end = buf.find(0, start)
            if end < 0:
                break
            chunk = bytes(buf[start:end])
            if (runs and wire is None and self._run_key is not None
                    and len(chunk) == self._run_key[0] and not self._oversize_len):
                try:
                    body = decode(chunk)
                except cobs.DecodeError:
                    body = b""
                if (len(body) == self._run_key[1] and body[0] == self._run_key[2]
                        and body[1] == _SAMPLE_TYPE
                        and crc_hqx(body[:-2], 0xFFFF) == body[-2] | body[-1] << 8):
                    bodies.append(body)
                    starts.append(start)
                    start = end + 1
                    continue
            if bodies:
                self._run(bodies, starts, events)
                bodies, starts = [], []
            self._frame(chunk, self._buf_offset + start, events)
            start = end + 1
        if bodies:
            self._run(bodies, starts, events)
        self._consumed(start)
        return events

    def _consumed(self, start: int) -> None:
        """Drop the ``start`` bytes the frames took from the buffer."""
        buf = self._buf
        if start:
            del buf[:start]
            self._buf_offset += start
        if len(buf) > MAX_ENCODED:
            # S2.5: stop buffering; remember the run and report it when it ends.
            if not self._oversize_len:
                self._oversize_head = bytes(buf[: MAX_ENCODED + 1])
            self._oversize_tail = (self._oversize_tail + bytes(buf))[-MAX_ENCODED:]
            self._oversize_len += len(buf)
            self._buf_offset += len(buf)
            buf.clear()

    def _run(self, bodies: list[bytes], starts: list[int], events: list) -> None:
        """Candidate SAMPLEs (CRC checked; ``starts``: their places in the buffer, one after
        the other): one ``SampleRun`` if they continue the sequence without a gap and all
        carry the run's ``n``; else each the way ``feed`` takes it."""
        n = self._run_key[3]
        last = self._last_seq
        a = np.frombuffer(b"".join(bodies), dtype=self._run_dtype)
        p = a["p"]
        seq = p["seq"].astype(np.int64)
        t = p["t_us"].astype(np.int64)
        if (last is not None and np.all(p["n"] == n)
                and np.all(np.diff(np.concatenate([[last], seq])) % SEQ_MOD == 1)
                and self._boots.plain_prefix(seq, t) == len(seq)):
            self._boots.advance_run(seq, t)
            self._taken(len(bodies), int(seq[-1]))
            b = p["sensors"]
            stop = starts[-1] + self._run_key[0] + 1
            events.append(SampleRun(
                self._buf_offset + starts[0], bytes(self._buf[starts[0]:stop]),
                self._run_key[2], seq, t,
                b["status"].astype(np.int64), b["x_counts"].astype(np.int64),
                b["y_counts"].astype(np.int64), b["quality"].astype(np.int64)))
            return
        L = self._run_key[0]
        for s in starts:
            self._frame(bytes(self._buf[s:s + L]), self._buf_offset + s, events)

    def _plain_columns(self, start: int, k: int, cols: bytes) -> tuple:
        """``_wire.sample_run``'s k frames cut before the first one that S6.2.4 must ask
        about (the clock not plainly forward): (stop, k, last seq, columns) of the rest."""
        n = self._run_key[3]
        c = np.frombuffer(cols, np.int64)
        j = self._boots.plain_prefix(c[:k], c[k:2 * k])
        if j == k:
            return start + k * (self._run_key[0] + 1), k, int(c[k - 1]), c
        per = [c[:j], c[k:k + j]] + [c[2 * k + f * k * n:2 * k + f * k * n + j * n]
                                     for f in range((len(c) - 2 * k) // (k * n))]
        return (start + j * (self._run_key[0] + 1), j, int(c[j - 1]) if j else None,
                np.concatenate(per))

    def _run_columns(self, start: int, stop: int, k: int, last: int, cols,
                     events: list) -> None:
        """``_wire.sample_run``'s k frames (buffer ``start``:``stop``) as a ``SampleRun``."""
        c = np.frombuffer(cols, np.int64) if isinstance(cols, bytes) else cols
        self._boots.advance_run(c[:k], c[k:2 * k])
        self._taken(k, last)
        n = self._run_key[3]
        kn = k * n
        events.append(SampleRun(
            self._buf_offset + start, bytes(self._buf[start:stop]), self._run_key[2], c[:k],
            c[k:2 * k], c[2 * k:2 * k + kn].reshape(k, n),
            c[2 * k + kn:2 * k + 2 * kn].reshape(k, n),
            c[2 * k + 2 * kn:2 * k + 3 * kn].reshape(k, n), c[2 * k + 3 * kn:].reshape(k, n)))

    def _taken(self, k: int, last_seq: int) -> None:
        """The counters of k SAMPLEs that came as a run ending at ``last_seq``."""
        c = self.counters
        c.frames_ok += k
        c.by_type["SAMPLE"] = c.by_type.get("SAMPLE", 0) + k
        self._last_seq = last_seq
        self._last_t = self._boots.last_t       # a run is counted whole (after advance_run)

    def flush(self) -> list[Event]:
        """End of stream: report bytes left without a delimiter as one event."""
        events: list[Event] = []
        offset = self._buf_offset - self._oversize_len
        if self._oversize_len:
            self._finish_oversize(bytes(self._buf), offset, events, delimited=False)
        elif self._buf:
            self._error(Status.INCOMPLETE, offset, len(self._buf), bytes(self._buf), events,
                        delimited=False)
        self._buf_offset += len(self._buf)
        self._buf.clear()
        return events

    # ---- internals ---------------------------------------------------------------------

    def _error(self, status: Status, offset: int, length: int, raw: bytes, events: list,
               delimited: bool = True) -> None:
        c = self.counters
        c.errors[status.value] += 1
        c.bytes_discarded += length + delimited
        events.append(Event(status, offset, length, raw))

    def _finish_oversize(self, rest: bytes, offset: int, events: list, delimited: bool) -> None:
        length = self._oversize_len + len(rest)
        tail = (self._oversize_tail + rest)[-MAX_ENCODED:]
        head = self._oversize_head
        self._oversize_len = 0
        self._oversize_head = self._oversize_tail = b""
        if delimited:
            self._bad(Status.OVERSIZE, offset, length, head, tail, events)
        else:
            self._error(Status.OVERSIZE, offset, length, head, events, delimited=False)

    def _frame(self, chunk: bytes, offset: int, events: list) -> None:
        if self._oversize_len:
            self._finish_oversize(chunk, offset - self._oversize_len, events, delimited=True)
            return
        if not chunk:
            return  # S2.3: empty frames are not errors
        if len(chunk) > MAX_ENCODED:
            self._bad(Status.OVERSIZE, offset, len(chunk), chunk[: MAX_ENCODED + 1],
                      chunk[-MAX_ENCODED:], events)
            return
        result = _classify(chunk)
        if result[0] is Status.OK:
            self._ok(chunk, offset, result, events)
        else:
            self._bad(result[0], offset, len(chunk), chunk, chunk, events)

    def _bad(self, status: Status, offset: int, length: int, raw: bytes, tail: bytes,
             events: list) -> None:
        """A failed frame of ``length`` bytes ending at a delimiter; ``tail`` is its last
        (up to MAX_ENCODED) bytes, ``raw`` its first. S2.8: recover a frame glued to noise."""
        base = offset + length - len(tail)      # stream offset of tail[0]
        first = 1 if base == offset else 0      # only proper suffixes of the whole frame
        for i in range(first, len(tail) - 4):
            if tail[i] < 2 or tail[i + 1] >> 4 != VERSION_MAJOR:
                continue
            result = _classify(tail[i:])
            if result[0] is not Status.OK:
                continue
            prefix_len = base + i - offset
            if prefix_len > MAX_ENCODED:
                self._error(Status.OVERSIZE, offset, prefix_len, raw, events, delimited=False)
            else:
                prefix = raw[:prefix_len]
                pre = _classify(prefix)
                if pre[0] is Status.OK:
                    self._ok(prefix, offset, pre, events, delimited=False)
                else:
                    self._error(pre[0], offset, prefix_len, prefix, events, delimited=False)
            self._ok(tail[i:], base + i, result, events)
            return
        self._error(status, offset, length, raw, events)

    def _ok(self, chunk: bytes, offset: int, result: tuple, events: list,
            delimited: bool = True) -> None:
        _, mtype, fields, version, newer = result
        c = self.counters
        c.frames_ok += 1
        c.by_type[mtype.name] = c.by_type.get(mtype.name, 0) + 1
        c.newer_minor += newer
        ev = Event(Status.OK, offset, len(chunk), chunk, mtype, fields, version, newer)
        if mtype is MsgType.SAMPLE:
            if self.n is None:
                self.n = fields["n"]     # S6.1.5: the stream's n, from its first SAMPLE
            if fields["n"] != self.n:
                # S6.1.5 (1.4, review 11's M2): reported and counted, and as if absent for
                # S6.1.1 and S6.2.4 (nor does a run of the fast paths learn its length)
                ev.other_n = True
                c.other_n += 1
            else:
                self._account_seq(ev)
                if not newer and (len(chunk), version, fields["n"]) != self._run_id:
                    self._learn_run(len(chunk), version, fields["n"])
        elif mtype is MsgType.INFO:
            self._boots.info(fields, version)    # S6.2.1: a boot INFO begins a boot (S6.2.4)
        else:
            self._boots.other(mtype, fields)
        events.append(ev)

    def _account_seq(self, ev: Event) -> None:
        """S6.1.1: classify the SAMPLE's seq against the newest one seen."""
        seq = ev.fields["seq"]
        last = self._last_seq
        c = self.counters
        t = ev.fields["t_us"]
        period = self._boots.period
        boot = self._boots.sample(seq, t) is not None
        if last is not None and boot:
            ev.restart = True      # S6.2.4: a new boot; seq is counted afresh from here
            c.restarts += 1
            self._last_seq, self._last_t = seq, t
        elif last is None:
            self._last_seq, self._last_t = seq, t
        else:
            lost = count((seq - last) % SEQ_MOD, (t - self._last_t) % WRAP32, period)
            if lost == DUPLICATE:
                ev.duplicate = True
                c.duplicates += 1
            elif lost == OUT_OF_ORDER:
                ev.out_of_order = True
                c.out_of_order += 1
            else:
                if lost:
                    ev.lost_before = lost
                    c.seq_gaps += 1
                    c.frames_lost += lost
                self._last_seq, self._last_t = seq, t


def decode_bytes(data: bytes) -> tuple[list[Event], Counters]:
    """Decode a whole stream at once (flushing the tail)."""
    dec = StreamDecoder()
    events = dec.feed(data)
    events += dec.flush()
    return events, dec.counters


def iter_events(read: Callable[[int], bytes], chunk_size: int = 4096,
                decoder: StreamDecoder | None = None) -> Iterator[Event]:
    """Events from any ``read(n)`` source (a file, a pySerial port) until it returns b''.

    A serial port with a timeout returns b'' when idle: pass a wrapper that loops if you want
    to wait forever.
    """
    dec = decoder or StreamDecoder()
    while True:
        data = read(chunk_size)
        if not data:
            break
        yield from dec.feed(data)
    yield from dec.flush()


def iter_chunks(chunks: Iterable[bytes], decoder: StreamDecoder | None = None) -> Iterator[Event]:
    """Events from an iterable of byte chunks."""
    dec = decoder or StreamDecoder()
    for chunk in chunks:
        yield from dec.feed(chunk)
    yield from dec.flush()
