"""Message declarations of protocol/spec.md v1.4: one `construct` declaration per message.

Each declaration both parses and builds; ``n`` is rebuilt from the sensor list and the CRC is
computed by ``FRAME`` (S3), so no length or checksum is ever written by hand. The streaming
decoder's fast path (``Layout``) and the batch path's numpy dtype are *derived* from these
declarations, so there is one source of truth for every byte.
"""

from __future__ import annotations

import binascii
import enum
import struct
from dataclasses import dataclass

import numpy as np
from construct import (
    Array,
    Check,
    Checksum,
    Construct,
    Default,
    FormatField,
    Int8ul,
    Int16ul,
    Int32sl,
    Int32ul,
    Int64sl,
    Optional,
    RawCopy,
    Rebuild,
    Renamed,
    Select,
    Struct,
    Switch,
    Terminated,
    len_,
    this,
)

# S4: version byte = major << 4 | minor.
VERSION_MAJOR = 1
VERSION_MINOR = 4
VERSION = VERSION_MAJOR << 4 | VERSION_MINOR

# S2.2: largest body; its COBS encoding is one byte longer (S2.5).
MAX_BODY = 254
MAX_ENCODED = MAX_BODY + 1

# S6.1: 1..8 sensors.
N_MIN = 1
N_MAX = 8

# S6.1 SAMPLE status bits.
ST_OK = 0x01
ST_MOTION = 0x02
ST_DXOVF = 0x04
ST_DYOVF = 0x08
ST_FAULT = 0x10
ST_REINIT = 0x20
ST_QFRESH = 0x40
ST_SKIPPED = 0x80  # 1.1: a tick of the interval read no sensor (a resync)

# S6.1.9 (1.4) SAMPLE gyro block `status` bits.
GST_OK = 0x01         # every tick of the interval summed a valid reading
GST_FAULT = 0x02      # at least one tick summed none (no answer, probing, starting up, stuck)
GST_REINIT = 0x04     # the chip was configured again and came back in the interval
GST_SATURATED = 0x08  # a z reading of the interval was at the register's limit
GST_STUCK = 0x10      # the readings had not changed for 100 ms: the chip is re-initialised
GST_MISSING = 0x20    # no chip answered a whole probe round in the interval


class MsgType(enum.IntEnum):
    """S6 (device -> host) and S8 (host -> device) type codes."""

    SAMPLE = 0x01
    INFO = 0x02
    HEALTH = 0x03
    ACK = 0x04
    NAK = 0x05
    GET_INFO = 0x81
    SET_FRAME_RATE = 0x82
    SET_CPI = 0x83
    RESET_COUNTERS = 0x84
    PING = 0x85
    GET_HEALTH = 0x86
    MARK = 0x40          # S11.2: written by the host into a capture file, never on the wire


class NakReason(enum.IntEnum):
    """S8.3 NAK reason codes."""

    BAD_CRC = 1
    FRAMING = 2
    OVERSIZE = 3
    BAD_VERSION = 4
    UNKNOWN_TYPE = 5
    BAD_LENGTH = 6
    OUT_OF_RANGE = 7


class MarkKind(enum.IntEnum):
    """S11.2 MARK.kind."""

    SESSION = 1      # a capture session begins in a new file
    APPEND = 2       # a capture session begins, appended to an existing file (--append)
    REBOOT = 3       # the SAMPLE (seq, t_us) began a new device boot at session time value_us


class ResetCause(enum.IntFlag):
    """S6.2 INFO.reset_cause bits."""

    POWER_ON = 0x01
    EXTERNAL = 0x02
    BROWN_OUT = 0x04
    WATCHDOG = 0x08


class Board(enum.IntEnum):
    """S6.2 INFO.board (1.2; 0 from an INFO of 1.0 or 1.1)."""

    NOT_SAID = 0
    MEGA2560 = 1
    ATMEGA328P = 2


class GyroChip(enum.IntEnum):
    """S6.2 INFO.gyro_chip (1.4)."""

    NONE = 0
    MPU6050 = 1
    LSM6DSO = 2
    LSM6DS3 = 3
    OTHER = 255     # 1.4: a chip of the device's own probe list that is none of these


class Wiring(enum.IntEnum):
    """S6.2 INFO.wiring."""

    SHARED_CLOCK = 0
    SEQUENTIAL = 1
    CLOCK_PER_SENSOR = 2  # 1.3


def board_name(value: int) -> str:
    """INFO ``board`` in words: "MEGA 2560", "ATmega328P", "" (not said), or the number."""
    try:
        return {Board.MEGA2560: "MEGA 2560", Board.ATMEGA328P: "ATmega328P",
                Board.NOT_SAID: ""}[Board(value)]
    except ValueError:
        return f"board {value}"


def wiring_name(value: int) -> str:
    """INFO ``wiring`` in words ("shared clock", ...; a value this version does not know:
    "unknown wiring N")."""
    try:
        return Wiring(value).name.lower().replace("_", " ")
    except ValueError:
        return f"unknown wiring {value}"


def crc16(data: bytes) -> int:
    """S3.1 CRC-16/CCITT-FALSE (binascii's C implementation)."""
    return binascii.crc_hqx(data, 0xFFFF)


_N_IN_RANGE = (this.n >= N_MIN) & (this.n <= N_MAX)

# S6.1 SAMPLE: per-sensor block.
SAMPLE_SENSOR = Struct(
    "status" / Int8ul,
    "x_counts" / Int32sl,
    "y_counts" / Int32sl,
    "quality" / Int8ul,
)
# S6.1.9 (1.4) SAMPLE gyro block, after the sensors of a device with a gyro.
SAMPLE_GYRO = Struct(
    "status" / Int8ul,
    "x_sum" / Int32sl,
    "y_sum" / Int32sl,
    "z_sum" / Int32sl,
)
GYRO_SINCE_MINOR = 4
# S6.1 SAMPLE. ``gyro`` is there or not (S6.1.9: the payload's length says which); a build
# without it gives today's bytes.
SAMPLE = Struct(
    "seq" / Int16ul,
    "t_us" / Int32ul,
    "n" / Rebuild(Int8ul, len_(this.sensors)),
    Check(_N_IN_RANGE),
    "sensors" / Array(this.n, SAMPLE_SENSOR),
    "gyro" / Optional(SAMPLE_GYRO),
)
SAMPLE.subcons[-1].flagbuildnone = True   # built from fields without a "gyro": no block

# S6.2 INFO.
INFO = Struct(
    "fw_major" / Int8ul,
    "fw_minor" / Int8ul,
    "fw_patch" / Int8ul,
    "n" / Rebuild(Int8ul, len_(this.sensors)),
    Check(_N_IN_RANGE),
    "tick_hz" / Int16ul,
    "frame_hz" / Int16ul,
    "cpi" / Int16ul,
    "baud" / Int32ul,
    "wiring" / Int8ul,
    "reset_cause" / Int8ul,
    "build_id" / Int32ul,
    "sensors" / Array(this.n, Struct("product_id1" / Int8ul, "product_id2" / Int8ul)),
    "board" / Int8ul,  # 1.2
    # 1.4: the gyro fields (the gyro section of the spec), 16 bytes; 1.4's fields build as 0
    # when not given (a BOOT INFO of a build without a gyro and with no timing stated)
    "gyro" / Default(Int8ul, 0),
    "gyro_chip" / Default(Int8ul, 0),
    "gyro_addr" / Default(Int8ul, 0),
    "gyro_who_am_i" / Default(Int8ul, 0),
    "gyro_range_dps" / Default(Int16ul, 0),
    "gyro_lsb_per_dps_x1000" / Default(Int32ul, 0),
    "gyro_read_hz" / Default(Int16ul, 0),
    "gyro_odr_hz" / Default(Int16ul, 0),
    "gyro_lpf_hz" / Default(Int16ul, 0),
    # 1.4: which INFO this is, and the build's timing (S6.2.3), 26 bytes
    "info_kind" / Default(Int8ul, 0),
    "info_tag" / Default(Int8ul, 0),
    "latch_delay_ns" / Default(Int16ul, 0),
    "latch_jitter_ns" / Default(Int16ul, 0),
    "latch_step_ns" / Default(Int16ul, 0),
    "sclk_period_ns" / Default(Int16ul, 0),
    "hold_ns" / Default(Int16ul, 0),
    "burst_us" / Default(Int16ul, 0),
    "resync_low_us" / Default(Int16ul, 0),
    "resync_idle_us" / Default(Int16ul, 0),
    "resync_skip_ticks" / Default(Int16ul, 0),
    "resync_first_ms" / Default(Int16ul, 0),
    "resync_max_ms" / Default(Int16ul, 0),
    "fallback_resync_ms" / Default(Int16ul, 0),
)

# S6.3 HEALTH.
HEALTH = Struct(
    "t_us" / Int32ul,
    "ticks" / Int32ul,
    "tick_overruns" / Int32ul,
    "frames_sent" / Int32ul,
    "frames_dropped" / Int32ul,
    "tx_bytes_dropped" / Int32ul,
    "bad_commands" / Int32ul,
    "n" / Rebuild(Int8ul, len_(this.sensors)),
    Check(_N_IN_RANGE),
    "sensors" / Array(this.n, Struct("reinits" / Int16ul, "read_errors" / Int32ul)),
)

# S6.4 ACK.
ACK = Struct("tag" / Int8ul, "cmd" / Int8ul, "value" / Int32ul)
# S6.5 NAK.
NAK = Struct("tag" / Int8ul, "cmd" / Int8ul, "reason" / Int8ul)

# S11.2 MARK (capture files only).
MARK = Struct("kind" / Int8ul, "seq" / Int16ul, "t_us" / Int32ul, "value_us" / Int64sl)

# S8 commands: tag first, then the arguments.
GET_INFO = Struct("tag" / Int8ul)
SET_FRAME_RATE = Struct("tag" / Int8ul, "frame_hz" / Int16ul)
SET_CPI = Struct("tag" / Int8ul, "cpi" / Int16ul)
RESET_COUNTERS = Struct("tag" / Int8ul)
PING = Struct("tag" / Int8ul, "token" / Int32ul)
GET_HEALTH = Struct("tag" / Int8ul)

# Fields after the per-sensor block, in groups: the first field of each group and the minor
# version that appended the group (S5.2). A frame of an older minor has none of a group; the
# decoder reports its fields as 0 (S6.2 `board`, 1.4's gyro and timing fields).
TAIL_SINCE_MINOR: dict[MsgType, dict[str, int]] = {
    MsgType.INFO: {"board": 2, "gyro": 4},
}

DECLARATIONS: dict[MsgType, Construct] = {
    MsgType.SAMPLE: SAMPLE,
    MsgType.INFO: INFO,
    MsgType.HEALTH: HEALTH,
    MsgType.ACK: ACK,
    MsgType.NAK: NAK,
    MsgType.GET_INFO: GET_INFO,
    MsgType.SET_FRAME_RATE: SET_FRAME_RATE,
    MsgType.SET_CPI: SET_CPI,
    MsgType.RESET_COUNTERS: RESET_COUNTERS,
    MsgType.PING: PING,
    MsgType.GET_HEALTH: GET_HEALTH,
    MsgType.MARK: MARK,
}

# S2-S4: the whole body: header, payload, CRC over both.
FRAME = Struct(
    "data" / RawCopy(Struct(
        "version" / Int8ul,
        "type" / Int8ul,
        "payload" / Switch(this.type, {int(k): v for k, v in DECLARATIONS.items()}),
    )),
    "crc" / Checksum(Int16ul, crc16, this.data.data),
    Terminated,
)


def build_body(mtype: MsgType | int, fields: dict, version: int = VERSION) -> bytes:
    """Build one body (header, payload, CRC) from a message's fields (``n`` may be omitted)."""
    mtype = MsgType(mtype)
    return FRAME.build({"data": {"value": {"version": version, "type": int(mtype), "payload": fields}}})


def parse_body(body: bytes) -> tuple[MsgType, dict]:
    """Parse a body of this minor version with the declaration itself (slow, exact).

    Raises construct errors on any mismatch; the stream decoder uses ``LAYOUTS`` instead and
    never raises. Kept for tests and tools that want construct's strictness.
    """
    parsed = FRAME.parse(body)
    value = parsed.data.value
    fields = _plain(value.payload)
    if isinstance(fields, dict) and fields.get("gyro", 0) is None:
        del fields["gyro"]      # SAMPLE without the gyro block (S6.1.9)
    return MsgType(value.type), fields


def _plain(obj):
    """construct Containers/ListContainers -> plain dicts/lists (no ``_io`` keys)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items() if not k.startswith("_")}
    if isinstance(obj, list):
        return [_plain(v) for v in obj]
    return obj


# ---- fast paths derived from the declarations ------------------------------------------------

def _leaf(sub: Construct) -> tuple[str, FormatField]:
    """Name and FormatField of a declared scalar field (looking through Renamed/Rebuild)."""
    name = sub.name
    while not isinstance(sub, FormatField):
        if isinstance(sub, (Renamed, Rebuild, Default)):
            sub = sub.subcon
        else:
            raise TypeError(f"field {name!r}: {type(sub).__name__} has no fixed layout")
    return name, sub


def _fields(decl: Struct) -> tuple[list[str], str, Struct | None, list[str], str, Struct | None]:
    """(names, struct format) of the fixed part of a declaration, its per-sensor block, (names,
    format) of the fixed fields after the block (the tail), and its optional block (S6.1.9)."""
    names, fmt, block, opt = [], "", None, None
    tail_names, tail_fmt = [], ""
    for sub in decl.subcons:
        if isinstance(sub, Check):
            continue
        inner = sub.subcon if isinstance(sub, Renamed) else sub
        if isinstance(inner, Array):
            if block is not None:
                raise TypeError("only one per-sensor Array is supported")
            block = inner.subcon
            continue
        if isinstance(inner, Select):    # Optional(block): there or not, at the very end
            opt = inner.subcons[0]
            continue
        name, leaf = _leaf(sub)
        if block is None:
            names.append(name)
            fmt += leaf.fmtstr.lstrip("<>=!")
        else:
            tail_names.append(name)
            tail_fmt += leaf.fmtstr.lstrip("<>=!")
    return names, fmt, block, tail_names, tail_fmt, opt


# struct format codes (standard sizes, little-endian) -> numpy dtypes.
_NUMPY_CODE = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4", "L": "<u4", "l": "<i4",
               "Q": "<u8", "q": "<i8"}


@dataclass(frozen=True)
class Layout:
    """Fixed byte layout of one message type, derived from its declaration.

    ``head`` is everything before the per-sensor block (including ``n``); ``block`` repeats
    ``n`` times; ``tail`` follows it, in groups each appended by a minor version
    (``tail_groups``: (minor, names, struct), S5.2); ``opt`` is a block a frame of minor
    ``opt_minor`` on may carry at its end or not (SAMPLE's gyro, S6.1.9). Messages without
    sensors have an empty block and a fixed length.
    """

    mtype: MsgType
    head_names: tuple[str, ...]
    head: struct.Struct
    block_names: tuple[str, ...]
    block: struct.Struct | None
    n_index: int | None  # position of ``n`` in head_names
    tail_names: tuple[str, ...] = ()
    tail: struct.Struct | None = None
    tail_groups: tuple[tuple[int, tuple[str, ...], struct.Struct], ...] = ()
    opt_name: str = ""
    opt_names: tuple[str, ...] = ()
    opt: struct.Struct | None = None
    opt_minor: int = 0

    @classmethod
    def from_declaration(cls, mtype: MsgType, decl: Struct) -> "Layout":
        names, fmt, block_decl, tail_names, tail_fmt, opt_decl = _fields(decl)
        block = block_names = None
        if block_decl is not None:
            block_names, block_fmt, nested, _, _, _ = _fields(block_decl)
            assert nested is None
            block = struct.Struct("<" + block_fmt)
        groups = []
        since = TAIL_SINCE_MINOR.get(mtype, {})
        for i, name in enumerate(tail_names):
            if i == 0 or name in since:
                groups.append([since.get(name, 0), [], ""])
            groups[-1][1].append(name)
            groups[-1][2] += tail_fmt[i]
        opt = opt_names = None
        opt_name = ""
        if opt_decl is not None:
            opt_name = next(sub.name for sub in decl.subcons
                            if isinstance(getattr(sub, "subcon", None), Select))
            opt_names, opt_fmt, _, _, _, _ = _fields(opt_decl)
            opt = struct.Struct("<" + opt_fmt)
        return cls(
            mtype=mtype,
            head_names=tuple(names),
            head=struct.Struct("<" + fmt),
            block_names=tuple(block_names or ()),
            block=block,
            n_index=names.index("n") if block is not None else None,
            tail_names=tuple(tail_names),
            tail=struct.Struct("<" + tail_fmt) if tail_names else None,
            tail_groups=tuple((m, tuple(ns), struct.Struct("<" + f)) for m, ns, f in groups),
            opt_name=opt_name,
            opt_names=tuple(opt_names or ()),
            opt=opt,
            opt_minor=GYRO_SINCE_MINOR if opt is not None else 0,
        )

    def payload_size(self, n: int, minor: int = VERSION_MINOR, opt: bool = False) -> int:
        """Payload bytes for ``n`` sensors in a frame of minor version ``minor`` (S5.3), with
        the optional block when ``opt``."""
        size = self.head.size + (n * self.block.size if self.block is not None else 0)
        size += sum(st.size for m, _, st in self.tail_groups if minor >= m)
        if opt and self.opt is not None:
            size += self.opt.size
        return size

    def dtype(self, n: int, opt: bool = False) -> np.dtype:
        """numpy structured dtype of the payload for ``n`` sensors (batch path), with the
        optional block when ``opt``."""
        def fields(names, st):
            codes = st.format.lstrip("<")
            return [(name, _NUMPY_CODE[code]) for name, code in zip(names, codes)]
        spec = fields(self.head_names, self.head)
        if self.block is not None:
            spec.append(("sensors", np.dtype(fields(self.block_names, self.block)), (n,)))
        if self.tail is not None:
            spec += fields(self.tail_names, self.tail)
        if opt and self.opt is not None:
            spec.append((self.opt_name, np.dtype(fields(self.opt_names, self.opt))))
        return np.dtype(spec)


LAYOUTS: dict[int, Layout] = {
    int(t): Layout.from_declaration(t, d) for t, d in DECLARATIONS.items()
}
