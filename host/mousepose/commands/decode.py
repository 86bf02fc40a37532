"""`mousepose decode FILE`: one JSON object per frame or error event, then the counters.

Garbage is data: the exit status is 0 whatever the bytes are; only a missing/unreadable file
or bad arguments are errors.
"""

from __future__ import annotations

import argparse
import json
import sys

from ..io.capture import open_capture
from ..protocol import StreamDecoder, iter_events


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "decode", help="decode a raw byte capture to JSON lines",
        description="Decode a raw capture (the bytes as received from the device) to one JSON "
                    "object per frame or error event, then one object with the counters.")
    p.add_argument("file", help="capture file, or - for standard input")
    p.add_argument("--summary", action="store_true", help="print only the counters")
    p.set_defaults(func=run)


def _open(path: str):
    return sys.stdin.buffer if path == "-" else open_capture(path)


def run(args: argparse.Namespace) -> int:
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
