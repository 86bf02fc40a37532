"""Decoder throughput: frames/s of the streaming decoder and the batch path, N = 3 and 8.

    ./tools/bench_decode [--frames 100000]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ..protocol import MsgType, StreamDecoder, decode_samples, encode_frame


def make_stream(n: int, frames: int, seed: int = 1) -> bytes:
    """A realistic stream: cumulative counts of n sensors moving, statuses OK|MOTION."""
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.integers(-60, 60, size=(frames, n)), axis=0)
    y = np.cumsum(rng.integers(-60, 60, size=(frames, n)), axis=0)
    out = bytearray(b"\x00")
    for i in range(frames):
        out += encode_frame(MsgType.SAMPLE, {
            "seq": i & 0xFFFF, "t_us": (i * 1000) & 0xFFFFFFFF,
            "sensors": [{"status": 0x03, "x_counts": int(x[i, k]), "y_counts": int(y[i, k]),
                         "quality": 80} for k in range(n)]})
    return bytes(out)


def _best_of(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def run(frames: int, repeat: int) -> dict:
    results = {}
    for n in (3, 8):
        data = make_stream(n, frames)

        def stream():
            dec = StreamDecoder()
            for i in range(0, len(data), 4096):  # as a serial port delivers it
                dec.feed(data[i:i + 4096])
            assert dec.counters.frames_ok == frames

        def batch():
            assert len(decode_samples(data)) == frames

        t_stream = _best_of(stream, repeat)
        t_batch = _best_of(batch, repeat)
        results[f"n{n}"] = {
            "frames": frames, "bytes": len(data),
            "stream_frames_per_s": round(frames / t_stream),
            "batch_frames_per_s": round(frames / t_batch),
        }
    return results


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=100_000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    res = run(args.frames, args.repeat)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"{'N':>2} {'frames':>8} {'stream frames/s':>16} {'batch frames/s':>15}")
        for key, r in res.items():
            print(f"{key[1:]:>2} {r['frames']:>8} {r['stream_frames_per_s']:>16,} "
                  f"{r['batch_frames_per_s']:>15,}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
