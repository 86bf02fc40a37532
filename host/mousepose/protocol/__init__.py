"""The wire protocol of protocol/spec.md (v1.1): declarations, framing, decoders, builders,
and the one path from SAMPLE frames to the estimator's reads (``samples``)."""

from __future__ import annotations

from cobs import cobs

from .batch import SampleBatch, decode_samples
from .messages import (
    DECLARATIONS,
    GST_FAULT,
    GST_MISSING,
    GST_OK,
    GST_REINIT,
    GST_SATURATED,
    GST_STUCK,
    LAYOUTS,
    MAX_BODY,
    MAX_ENCODED,
    N_MAX,
    N_MIN,
    ST_DXOVF,
    ST_DYOVF,
    ST_FAULT,
    ST_MOTION,
    ST_OK,
    ST_QFRESH,
    ST_SKIPPED,
    ST_REINIT,
    VERSION,
    VERSION_MAJOR,
    VERSION_MINOR,
    MarkKind,
    MsgType,
    NakReason,
    ResetCause,
    Board,
    GyroChip,
    Wiring,
    board_name,
    build_body,
    crc16,
    parse_body,
    wiring_name,
)
from .samples import SampleReads, reads_from_batch, unwrap_counts
from .stream import Counters, Event, SampleRun, Status, StreamDecoder, decode_body, decode_bytes, iter_chunks, iter_events


def encode_frame(mtype: MsgType | int, fields: dict, version: int = VERSION) -> bytes:
    """One frame as it goes on the wire: COBS(body) + 0x00 (S2.1)."""
    return cobs.encode(build_body(mtype, fields, version)) + b"\x00"


__all__ = [
    "SampleRun",
    "DECLARATIONS", "LAYOUTS", "MAX_BODY", "MAX_ENCODED", "N_MAX", "N_MIN",
    "ST_DXOVF", "ST_DYOVF", "ST_FAULT", "ST_MOTION", "ST_OK", "ST_QFRESH", "ST_REINIT", "ST_SKIPPED",
    "VERSION", "VERSION_MAJOR", "VERSION_MINOR",
    "GST_FAULT", "GST_MISSING", "GST_OK", "GST_REINIT", "GST_SATURATED", "GST_STUCK", "GyroChip",
    "Board", "MarkKind", "MsgType", "NakReason", "ResetCause", "Wiring", "Status", "Event", "Counters",
    "StreamDecoder", "SampleBatch", "SampleReads", "reads_from_batch",
    "board_name", "build_body", "crc16", "wiring_name", "parse_body", "encode_frame", "decode_body", "decode_bytes",
    "decode_samples", "unwrap_counts", "iter_chunks", "iter_events",
]
