"""Line-budget soak (issue 10): the real ELF in simavr at its default settings for N = 1..8,
HEALTH once a second and a command every ~97 ms on the line; zero SAMPLEs may be lost.
``python -m mousepose.bench.soak_line [SECONDS] [BOARD]`` (``tools/soak_line``; BOARD mega or
nano: N = 1..6 on the 328P)."""

from __future__ import annotations

import binascii
import sys

from cobs import cobs

from ..protocol import MsgType, Status, decode_bytes
from ..vrig import smoke
from ..firmware.boards import DEFAULT_BOARD, get_board
from ..firmware.build import build_firmware

BOOT_MS = 330


def _command(mtype: int, tag: int, args: bytes = b"") -> bytes:
    body = bytes([0x11, mtype, tag]) + args
    body += binascii.crc_hqx(body, 0xFFFF).to_bytes(2, "little")
    return cobs.encode(body) + b"\x00"


def soak(n: int, seconds: float, harness=None, board: str = DEFAULT_BOARD) -> dict:
    """Run N sensors for ``seconds`` of device time on ``board``'s firmware (``harness``: built
    for that board); returns what was produced and lost."""
    elf = build_firmware(env=get_board(board).env, build_flags=[f"-DMP_N_SENSORS={n}"])
    start = smoke.ms_to_cycles(BOOT_MS + 20)
    count = int(seconds * 1000 / 97.3)
    send = []
    for k in range(count):
        mtype, args = [(0x81, b""), (0x86, b""), (0x85, k.to_bytes(4, "little"))][k % 3]
        send.append((start + k * 1_556_789, _command(mtype, k & 0xFF, args)))
    run = smoke.run(elf, n, start + smoke.ms_to_cycles(seconds * 1000), harness=harness,
                    send=send, measure_from=start, timeout_s=max(300.0, 20.0 * seconds))
    events, _ = decode_bytes(run.uart)
    events = [e for e in events if e.status is not Status.INCOMPLETE]
    samples = [e for e in events if e.ok and e.type is MsgType.SAMPLE]
    seqs = [e.fields["seq"] for e in samples]
    gaps = sum((b - a - 1) % 65536 for a, b in zip(seqs, seqs[1:]))
    healths = [e.fields for e in events if e.ok and e.type is MsgType.HEALTH]
    answers = sum(1 for e in events if e.ok and e.type in (MsgType.ACK, MsgType.NAK))
    return {
        "n": n, "frame_hz": events[0].fields["frame_hz"], "samples": len(samples),
        "lost": gaps, "frames_dropped": max((h["frames_dropped"] for h in healths), default=0),
        "bad_frames": sum(1 for e in events if not e.ok), "commands": len(send),
        "answers": answers, "busy_cycles_max": int(run.stats["busy_cycles_max"]),
        "tick_overruns": max((h["tick_overruns"] for h in healths), default=0),
    }


def main(argv: list[str]) -> int:
    seconds = float(argv[0]) if argv else 60.0
    board = get_board(argv[1] if len(argv) > 1 else DEFAULT_BOARD)
    harness = smoke.build_harness(board.name)
    bad = 0
    for n in range(1, board.max_sensors + 1):
        r = soak(n, seconds, harness, board.name)
        print(" ".join(f"{k} {v}" for k, v in r.items()), flush=True)
        bad += r["lost"] + r["frames_dropped"] + r["bad_frames"] + (r["answers"] != r["commands"])
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
