"""`mousepose decode FILE`: one JSON object per frame or error event, then the counters;
`--csv`: the recording's reads as a raw CSV table instead.

Garbage is data: the exit status is 0 whatever the bytes are; only a missing/unreadable file
or bad arguments are errors (and, for --csv, a recording without SAMPLE frames).
"""

from __future__ import annotations

import argparse
import json
import sys

from ..errors import UserError
from ..io.capture import open_capture
from ..io.raw import read_recording
from ..io.rawcsv import write_raw_csv
from ..protocol import StreamDecoder, iter_events


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "decode", help="decode a raw byte capture to JSON lines",
        description="Decode a raw capture (the bytes as received from the device) to one JSON "
                    "object per frame or error event, then one object with the counters.")
    p.add_argument("file", help="capture file (or a run folder with --csv), or - for standard input")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--summary", action="store_true", help="print only the counters")
    mode.add_argument("--csv", action="store_true",
                      help="print the reads as a raw CSV table (t_us,s0_dx,s0_dy,s0_ok,...,s0_ovf,...,s0_q,...), "
                           "one row per SAMPLE, counts differenced")
    p.set_defaults(func=run)


def _open(path: str):
    return sys.stdin.buffer if path == "-" else open_capture(path)


def run(args: argparse.Namespace) -> int:
    if args.csv:
        if args.file == "-":
            raise UserError("--csv reads a file or run folder, not standard input")
        r = read_recording(args.file)
        quality = r.quality if r.quality is not None else None
        write_raw_csv(sys.stdout, r.t_us, r.dx_counts, r.dy_counts, r.ok, r.overflow, quality)
        return 0
    source = _open(args.file)
    decoder = StreamDecoder()
    out = sys.stdout
    try:
        for event in iter_events(source.read, 65536, decoder):
            if not args.summary:
                out.write(json.dumps(event.to_json(), separators=(",", ":")) + "\n")
    finally:
        if source is not sys.stdin.buffer:
            source.close()
    out.write(json.dumps({"counters": decoder.counters.to_json()}) + "\n")
    return 0
