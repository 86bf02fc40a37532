"""A second decoder of the mousepose wire protocol, written from protocol/spec.md alone.

It shares no code with ``mousepose.protocol`` (and imports nothing of mousepose): COBS, the
CRC, the framing rules S2.3-S2.8, the classification order of S5.6 and the layouts of S6, S8
and S11.2 are transcribed here from the spec's text, so where the text leaves a choice this
file and the real decoder can disagree, and a test fails (tests/test_spec_decoder.py).

    dec = SpecDecoder()
    events = dec.feed(chunk) + ... + dec.flush()
    # each event: {"status": ..., "type": ..., "fields": ..., "newer_minor": ...}, and on a
    # SAMPLE what S6.1.1 / S6.2.4 / S6.1.5 made of it (lost_before, restart, duplicate,
    # out_of_order, other_n; absent: 0 / false), as S10's vectors list them

    boots = SpecBoots()          # S6.2.4's boots and S6.1.1's count, over the OK events
    told = boots.feed(event, version)   # for a SAMPLE: {"boot": rule or None, "lost": ...}
"""

from __future__ import annotations

import struct

MAX_ENCODED = 255   # S2.2: a body of at most 254 bytes encodes to at most 255
MY_MINOR = 4        # S4: this decoder is 1.4

# S6 / S8 / S11.2: type -> (name, head fields before the sensor block, block, tail groups).
# A field is (name, struct code). Tail groups: (minor that appended them, fields).
SAMPLE_HEAD = [("seq", "H"), ("t_us", "I"), ("n", "B")]
SAMPLE_BLOCK = [("status", "B"), ("x_counts", "i"), ("y_counts", "i"), ("quality", "B")]
SAMPLE_GYRO = [("status", "B"), ("x_sum", "i"), ("y_sum", "i"), ("z_sum", "i")]   # S6.1.9
INFO_HEAD = [("fw_major", "B"), ("fw_minor", "B"), ("fw_patch", "B"), ("n", "B"),
             ("tick_hz", "H"), ("frame_hz", "H"), ("cpi", "H"), ("baud", "I"), ("wiring", "B"),
             ("reset_cause", "B"), ("build_id", "I")]
INFO_BLOCK = [("product_id1", "B"), ("product_id2", "B")]
INFO_TAILS = [
    (2, [("board", "B")]),                                                  # S6.2, 1.2
    (4, [("gyro", "B"), ("gyro_chip", "B"), ("gyro_addr", "B"), ("gyro_who_am_i", "B"),
         ("gyro_range_dps", "H"), ("gyro_lsb_per_dps_x1000", "I"), ("gyro_read_hz", "H"),
         ("gyro_odr_hz", "H"), ("gyro_lpf_hz", "H"),                        # the gyro section
         ("info_kind", "B"), ("info_tag", "B"), ("latch_delay_ns", "H"),
         ("latch_jitter_ns", "H"), ("latch_step_ns", "H"), ("sclk_period_ns", "H"),
         ("hold_ns", "H"), ("burst_us", "H"), ("resync_low_us", "H"), ("resync_idle_us", "H"),
         ("resync_skip_ticks", "H"), ("resync_first_ms", "H"), ("resync_max_ms", "H"),
         ("fallback_resync_ms", "H")]),                                      # S6.2.3, 1.4
]
# S6.1.9.1 (1.4): a SAMPLE carries this block after its sensors, or nothing
SAMPLE_GYRO = [("status", "B"), ("x_sum", "i"), ("y_sum", "i"), ("z_sum", "i")]
GYRO_MINOR = 4
HEALTH_HEAD = [("t_us", "I"), ("ticks", "I"), ("tick_overruns", "I"), ("frames_sent", "I"),
               ("frames_dropped", "I"), ("tx_bytes_dropped", "I"), ("bad_commands", "I"),
               ("n", "B")]
HEALTH_BLOCK = [("reinits", "H"), ("read_errors", "I")]

TYPES = {
    0x01: ("SAMPLE", SAMPLE_HEAD, SAMPLE_BLOCK, []),
    0x02: ("INFO", INFO_HEAD, INFO_BLOCK, INFO_TAILS),
    0x03: ("HEALTH", HEALTH_HEAD, HEALTH_BLOCK, []),
    0x04: ("ACK", [("tag", "B"), ("cmd", "B"), ("value", "I")], None, []),
    0x05: ("NAK", [("tag", "B"), ("cmd", "B"), ("reason", "B")], None, []),
    0x40: ("MARK", [("kind", "B"), ("seq", "H"), ("t_us", "I"), ("value_us", "q")], None, []),
    0x81: ("GET_INFO", [("tag", "B")], None, []),
    0x82: ("SET_FRAME_RATE", [("tag", "B"), ("frame_hz", "H")], None, []),
    0x83: ("SET_CPI", [("tag", "B"), ("cpi", "H")], None, []),
    0x84: ("RESET_COUNTERS", [("tag", "B")], None, []),
    0x85: ("PING", [("tag", "B"), ("token", "I")], None, []),
    0x86: ("GET_HEALTH", [("tag", "B")], None, []),
}


def crc16(data: bytes) -> int:
    """S3.1: CRC-16/CCITT-FALSE, bit by bit as the spec states it."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = (crc << 1) ^ 0x1021 if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def cobs_decode(enc: bytes) -> bytes | None:
    """S2.1/S2.7: basic COBS; None for a code byte that points past the end (FRAMING).
    Blocks are read as the spec words them: code k, then k - 1 data bytes, then a zero unless
    k is 0xFF or the block ends the frame."""
    blocks = []
    pos = 0
    while pos < len(enc):
        k = enc[pos]
        end = pos + k
        if k == 0 or end > len(enc):
            return None
        zero = b"" if k == 0xFF or end == len(enc) else b"\x00"
        blocks.append(enc[pos + 1:end] + zero)
        pos = end
    return b"".join(blocks)


def _size(fields) -> int:
    return struct.calcsize("<" + "".join(c for _, c in fields))


def _unpack(fields, data: bytes, at: int) -> dict:
    values = struct.unpack_from("<" + "".join(c for _, c in fields), data, at)
    return dict(zip((k for k, _ in fields), values))


def classify(chunk: bytes) -> dict:
    """S5.6 for one delimited frame (COBS-encoded, no delimiter, at most 255 bytes)."""
    body = cobs_decode(chunk)
    if body is None:
        return {"status": "FRAMING"}
    if len(body) < 4:                                           # S3.4
        return {"status": "TRUNCATED"}
    if crc16(body[:-2]) != body[-2] | body[-1] << 8:            # S3.2, S3.3
        return {"status": "CRC_MISMATCH"}
    version, mtype, payload = body[0], body[1], body[2:-2]
    if version >> 4 != 1:                                       # S5.1
        return {"status": "BAD_VERSION"}
    if mtype not in TYPES:                                      # S5.4
        return {"status": "UNKNOWN_TYPE"}
    minor = version & 0x0F
    newer = minor > MY_MINOR
    name, head, block, tails = TYPES[mtype]
    if len(payload) < _size(head):
        return {"status": "TRUNCATED"}
    fields = _unpack(head, payload, 0)
    at = _size(head)
    if block is not None:
        n = fields["n"]
        if not 1 <= n <= 8:                                     # S5.5
            return {"status": "BAD_FIELD"}
        if len(payload) < at + n * _size(block):
            return {"status": "TRUNCATED"}
        fields["sensors"] = [_unpack(block, payload, at + i * _size(block)) for i in range(n)]
        at += n * _size(block)
    for since, group in tails:                                  # S5.2, S5.3: per minor
        if minor >= since:
            if len(payload) < at + _size(group):
                return {"status": "TRUNCATED"}
            fields.update(_unpack(group, payload, at))
            at += _size(group)
        else:
            fields.update({k: 0 for k, _ in group})
    # S6.1.9.1: 7 + 10n or 20 + 10n; in a newer minor, at least 20 + 10n carries the block
    if name == "SAMPLE" and minor >= GYRO_MINOR and len(payload) >= at + _size(SAMPLE_GYRO):
        fields["gyro"] = _unpack(SAMPLE_GYRO, payload, at)
        at += _size(SAMPLE_GYRO)
    if len(payload) > at and not newer:                         # S5.3
        return {"status": "BAD_LENGTH"}
    event = {"status": "OK", "type": name, "fields": fields}
    if newer:
        event["newer_minor"] = True
    event["_version"] = version     # for S6.2.4 (a); SpecDecoder takes it off
    return event


def _frame_events(run: bytes, head: bytes, length: int) -> list[dict]:
    """Events of one delimited run of ``length`` bytes (``run``: its last 255 bytes, ``head``:
    its first 255), by S2.5 and S2.8."""
    oversize = length > MAX_ENCODED
    if not oversize:
        first = classify(run)
        if first["status"] == "OK":
            return [first]
    # S2.8: the suffixes of the last 255 bytes, longest first, whose first byte is a code byte
    # >= 2 and second a major-1 version byte; the first that decodes OK is recovered
    for i in range(0 if oversize else 1, len(run) - 4):
        if run[i] < 2 or run[i + 1] >> 4 != 1:
            continue
        got = classify(run[i:])
        if got["status"] != "OK":
            continue
        prefix = length - (len(run) - i)
        if prefix > MAX_ENCODED:                                # S2.5: one OVERSIZE
            return [{"status": "OVERSIZE"}, got]
        before = head[:prefix] if oversize else run[:i]
        return [classify(before), got]                          # no further search
    return [{"status": "OVERSIZE"}] if oversize else [first]


class SpecDecoder:
    """Feed bytes in any chunks; events come out frame by frame (S2.3: at every 0x00)."""

    def __init__(self, n: int | None = None):
        self.boots = SpecBoots(n)   # S6.2.4, S6.1.1 over the OK events (n: S6.1.5's)
        self._head = bytearray()    # the current run's first 255 bytes
        self._tail = bytearray()    # and its last 255
        self._length = 0

    def feed(self, data: bytes) -> list[dict]:
        events = self._feed(data)
        for ev in events:
            self._count(ev)
        return events

    def _count(self, ev: dict) -> None:
        """S10 (1.4): an OK SAMPLE event also says what S6.1.1, S6.2.4 and S6.1.5 made of it
        (``lost_before`` when not 0; ``restart``, ``duplicate``, ``out_of_order``,
        ``other_n`` when true)."""
        version = ev.pop("_version", None)
        if ev["status"] != "OK":
            return
        told = self.boots.feed(ev, version)
        if told is None:
            return
        lost = told["lost"]
        if told["boot"] is not None:
            ev["restart"] = True
        if isinstance(lost, int) and lost:
            ev["lost_before"] = lost
        elif isinstance(lost, str):
            ev[{"duplicate": "duplicate", "out of order": "out_of_order",
                "other n": "other_n"}[lost]] = True

    def _feed(self, data: bytes) -> list[dict]:
        events = []
        for byte in data:
            if byte == 0:
                if self._length:                               # S2.3: empty frames ignored
                    events += _frame_events(bytes(self._tail), bytes(self._head), self._length)
                self._head.clear()
                self._tail.clear()
                self._length = 0
                continue
            if len(self._head) < MAX_ENCODED:
                self._head.append(byte)
            self._tail.append(byte)
            if len(self._tail) > MAX_ENCODED:
                del self._tail[0]
            self._length += 1
        return events

    def flush(self) -> list[dict]:
        """S5.6: bytes left without a delimiter: INCOMPLETE once (OVERSIZE inside a run)."""
        if not self._length:
            return []
        status = "OVERSIZE" if self._length > MAX_ENCODED else "INCOMPLETE"
        self._head.clear()
        self._tail.clear()
        self._length = 0
        return [{"status": status}]


def decode(data: bytes) -> list[dict]:
    dec = SpecDecoder()
    return dec.feed(data) + dec.flush()


# ---- S6.2.4 and S6.1.1: where a boot begins, how SAMPLEs are counted ----------------------

class SpecBoots:
    """S6.2.4's rule and S6.1.1's count over decoded events (``feed`` each OK event in stream
    order; damaged frames are not fed). ``feed`` returns, for a SAMPLE, a dict: ``boot`` (it
    begins a boot: the rule's name, or None) and ``lost`` (S6.1.1's k - 1, or "duplicate",
    "out of order", or "other n": S6.1.5's SAMPLE of another n than the stream's, which
    takes no part in either rule); None for other events. Written from the text of S6.2.4,
    S6.1.1 and S6.1.5. ``n``: the stream's n (None: the first decoded SAMPLE's)."""

    def __init__(self, n: int | None = None):
        self.n = n               # S6.1.5: the stream's n
        self.a = None            # the latest decoded SAMPLE: (seq, t_us)
        self.c = None            # S6.1.1: the last counted SAMPLE: (seq, t_us)
        self.tick_hz = None      # (b2): the latest decoded INFO's
        self.steps = []          # d of the latest pairs with s = 1, in a row
        self.P = None            # (b3): the boot's frame step
        self.boot_info = None    # (a): "1.4" or "old" since a
        self.prev = None         # the previous decoded event
        self.rate_changed = False  # (b3): an ACK of SET_FRAME_RATE since a: (b3) not asked
        self.early = 0           # (b3): ACKs of SET_CPI since a: periods early allowed

    def feed(self, ev: dict, version: int = 0x14):
        """One OK event (``version``: its frame's header byte, S4)."""
        kind, f = ev["type"], ev["fields"]
        if kind not in ("SAMPLE", "INFO", "HEALTH", "ACK", "NAK"):
            return None      # S6.2.4: a MARK or a command is no device frame: skipped
        if kind == "SAMPLE":
            if self.n is None:
                self.n = f["n"]
            if f["n"] != self.n:     # S6.1.5: as if it were not in the stream
                return {"boot": None, "lost": "other n"}
        prev, self.prev = self.prev, ev
        if kind == "INFO":
            self.tick_hz = f["tick_hz"] or None
            minor = version & 0x0F
            if minor >= 4:
                if f["info_kind"] == 0:
                    self.boot_info = "1.4"
            elif not (prev is not None and prev["type"] == "ACK"
                      and prev["fields"]["cmd"] == 0x81) and self.boot_info is None:
                self.boot_info = "old"
            return None
        if kind == "ACK" and f["cmd"] == 0x82 and f["value"]:
            # (b3): P is the new rate's at once; the pair across the change is not asked
            if self.P:
                self.P = 10**6 // f["value"] or None
            self.steps = []
            self.rate_changed = True
        elif kind == "ACK" and f["cmd"] == 0x83:
            self.early += 1      # (b3): each SET_CPI's closing SAMPLE comes early
            self.steps = []      # and its early pair starts no triple with the next one's
        if kind != "SAMPLE":
            return None
        seq, t = f["seq"], f["t_us"]
        boot, P, d = None, self.P, None
        if self.a is not None:
            sa, ta = self.a
            d = (t - ta) % 2**32
            s = (seq - sa) % 2**16
            if self.boot_info == "1.4" or self.boot_info == "old" and seq == 0 and s != 1:
                boot = "a"
            elif d >= 2**31:
                boot = "b1"
            elif self.tick_hz and seq < sa and (d + s) * self.tick_hz < s * 10**6:
                boot = "b2"
            elif t < ta and self.P and not self.rate_changed:
                m = (d + self.P // 2) // self.P
                e = (m - s) % 2**16
                if not (e <= 16 or e >= 65535 - self.early):
                    boot = "b3"
            # P: the d of the latest two pairs in a row with s = 1 that had the same d
            if boot is None and s == 1:
                self.steps = (self.steps + [d])[-2:]
                if len(self.steps) == 2 and self.steps[0] == self.steps[1]:
                    self.P = d
            elif boot is None:
                self.steps = []
        if boot is not None:
            self.steps, self.P = [], None
        self.boot_info = None
        self.rate_changed, self.early = False, 0
        self.a = (seq, t)
        if boot is not None or self.c is None:
            self.c = (seq, t)
            return {"boot": boot, "lost": 0}
        k = (seq - self.c[0]) % 2**16
        # S6.1.1, an outage the clock measures: P known, m >= 2^15 frame periods since c
        dc = (t - self.c[1]) % 2**32
        m = (dc + P // 2) // P if P and dc < 2**31 else 0
        if m >= 2**15:
            n = k + 2**16 * ((m - k + 2**15) // 2**16)
            self.c = (seq, t)
            return {"boot": None, "lost": n - 1}
        if k == 0:
            return {"boot": None, "lost": "duplicate"}
        if k >= 2**15:
            return {"boot": None, "lost": "out of order"}
        self.c = (seq, t)
        return {"boot": None, "lost": k - 1}
