"""Where the firmware's CPU cycles go (issue 10): the real ELF in simavr with the stream
running, every instruction's cycles counted (exact), summed per function and per source line.
``python -m mousepose.bench.profile_firmware [N] [FRAME_HZ] [FUNCTION...] [-DNAME=VALUE...]``
(``tools/profile_firmware``): FUNCTIONs are printed as disassembly with cycles per
instruction (per tick); ``-D`` arguments go to the firmware build (e.g. ``-DMP_SCLK_TIMING=1``)."""

from __future__ import annotations

import binascii
import bisect
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

from cobs import cobs

from ..firmware.build import build_firmware
from ..protocol import MsgType, decode_bytes
from ..vrig import smoke

BOOT_MS = 330
SPAN_MS = 200


def _command(mtype: int, tag: int, args: bytes = b"") -> bytes:
    body = bytes([0x11, mtype, tag]) + args
    body += binascii.crc_hqx(body, 0xFFFF).to_bytes(2, "little")
    return cobs.encode(body) + b"\x00"


def _symbols(elf: Path) -> tuple[list[int], list[str]]:
    out = subprocess.run(["avr-nm", "-n", "-S", "--defined-only", str(elf)],
                         capture_output=True, text=True, check=True).stdout
    starts, names = [], []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tTwW":
            starts.append(int(parts[0], 16))
            names.append(parts[3])
    return starts, names


def annotate(elf: Path, counts: dict[int, int], function: str, ticks: int) -> str:
    """The function's disassembly, each instruction with its cycles per tick."""
    out = subprocess.run(["avr-objdump", "-d", "--no-show-raw-insn", str(elf)],
                         capture_output=True, text=True, check=True).stdout
    lines, inside = [], False
    for line in out.splitlines():
        if line.endswith(">:"):
            name = line.split("<")[-1][:-2]  # LTO clones: name.part.2.constprop.24
            inside = name == function or name.startswith(function + ".")
        elif inside and ":" in line:
            addr = int(line.split(":")[0], 16)
            lines.append(f"{counts.get(addr, 0) / ticks:8.1f} {line.strip()}")
    return "\n".join(lines)


def profile(n: int, frame_hz: int | None = None, harness=None, build_flags=()) -> dict:
    """Cycles per function and per line over SPAN_MS of the stream, per tick on average."""
    elf = build_firmware(build_flags=[f"-DMP_N_SENSORS={n}", *build_flags])
    start = smoke.ms_to_cycles(BOOT_MS + 20)
    send = []
    if frame_hz:
        send.append((start - smoke.ms_to_cycles(10),
                     _command(0x82, 1, frame_hz.to_bytes(2, "little"))))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "profile.txt"
        run = smoke.run(elf, n, start + smoke.ms_to_cycles(SPAN_MS), harness=harness,
                        send=send, measure_from=start, profile=path)
        counts = {int(a): int(c) for a, c in (line.split() for line in
                                              path.read_text().splitlines())}
    starts, names = _symbols(elf)
    per_fn: Counter = Counter()
    for pc, c in counts.items():
        i = bisect.bisect_right(starts, pc) - 1
        per_fn[names[i] if i >= 0 else "?"] += c
    ticks = SPAN_MS  # 1 kHz
    # frames the main loop framed in the span: SAMPLEs by their tick, the others counted
    # between the first and the last SAMPLE of the span
    events, _ = decode_bytes(run.uart)
    t0 = (BOOT_MS + 20) * 1000
    samples = [e for e in events if e.ok and e.type is MsgType.SAMPLE and e.fields["t_us"] > t0]
    return {"n": n, "stats": run.stats, "ticks": ticks, "elf": elf, "counts": counts,
            "samples": len(samples), "fn": {k: v / ticks for k, v in per_fn.most_common()}}


def main(argv: list[str]) -> int:
    flags = [a for a in argv if a.startswith("-D")]
    argv = [a for a in argv if not a.startswith("-D")]
    n = int(argv[0]) if argv else 8
    frame_hz = int(argv[1]) if len(argv) > 1 and argv[1] else None
    r = profile(n, frame_hz, build_flags=flags)
    st = r["stats"]
    print(f"N = {n}: tick ISR {st['busy_cycles_mean']:.0f} cycles mean, framing "
          f"{st['framing_cycles_min']:.0f} min / {st['framing_cycles_mean']:.0f} mean")
    framer = sum(v for k, v in r["fn"].items() if k.startswith("mp_link_frame"))
    if r["samples"]:
        print(f"{r['samples']} SAMPLEs sent in {r['ticks']} ms: framing (mp_link_frame) "
              f"{framer * r['ticks'] / r['samples']:.0f} cycles per SAMPLE")
    print("cycles per 1 ms tick (16000), by function (main: the idle loop included):")
    for k, v in r["fn"].items():
        if v >= 5:
            print(f"  {v:8.0f}  {k}")
    for fn in argv[2:]:
        print(annotate(r["elf"], r["counts"], fn, r["ticks"]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
