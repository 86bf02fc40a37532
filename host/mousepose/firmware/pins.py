"""Which board pin each sensor signal is on, read from the firmware's own pin tables
(``firmware/include/boards/*.h``: the SDIO port, the shared SCLK's port and bit, the per-sensor
SCLK port and shift), and the wiring diagrams of docs/hardware.md drawn from that (SVG, no
dependency). The headers are the one description of the pins; the only other fact here is the
Arduino boards' own silkscreen (which port bit is which labelled pin).

    python -m mousepose.firmware.pins docs/wiring      (tools/wiring-diagrams)
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

from .boards import BOARDS, WIRINGS

HEADERS = {"mega": "mega2560.h", "nano": "nano328p.h"}

# Arduino silkscreen names of the port bits (MEGA 2560 and Nano/Uno schematics).
_SILK = {
    "mega": {**{("A", b): f"D{22 + b}" for b in range(8)}, **{("C", b): f"D{37 - b}" for b in range(8)},
             ("B", 7): "D13", ("B", 6): "D12", ("D", 0): "D21", ("D", 1): "D20"},
    "nano": {**{("C", b): f"A{b}" for b in range(6)}, **{("B", b): f"D{8 + b}" for b in range(6)},
             **{("D", b): f"D{b}" for b in range(8)}},
}


@dataclass(frozen=True)
class Pin:
    signal: str     # SDIO0, SCLK, SCLK3, BUSY...
    port: str       # A, B, C, D
    bit: int
    label: str      # the board's silkscreen: D22, A0


def _defines(header: Path) -> dict[str, str]:
    return dict(re.findall(r"^#define\s+(MP_\w+)\s+(\S+)", header.read_text(), re.M))


def board_pins(board: str, wiring: str, n: int, include_dir: Path) -> list[Pin]:
    """The pins of an ``n``-sensor ``board`` build with ``wiring``, from its header."""
    d = _defines(include_dir / "boards" / HEADERS[board])
    silk = _SILK[board]

    def pin(signal: str, port: str, bit: int) -> Pin:
        return Pin(signal, port, bit, silk[(port, bit)])

    pins = [pin(f"SDIO{i}", d["MP_SDIO_PORT_ID"], i) for i in range(n)]
    if WIRINGS[wiring] == 0:
        pins.append(pin("SCLK", d["MP_SCLK_PORT_ID"], int(d["MP_SCLK_BIT"])))
    else:
        shift = int(d["MP_SCLKS_SHIFT"])
        pins += [pin(f"SCLK{i}", d["MP_SCLKS_PORT_ID"], shift + i) for i in range(n)]
    pins.append(pin("BUSY", d["MP_BUSY_PORT_ID"], int(d["MP_BUSY_BIT"])))
    return pins


def diagram_svg(board: str, wiring: str, include_dir: Path) -> str:
    """The wiring of a ``board`` with its most sensors in ``wiring``: board pins -> level
    shifter (5 V | 3.3 V) -> sensor boards, the 3.3 V regulator on the supply. Every wire is
    a ``<g>`` with data-signal and data-pin (tests/test_wiring_diagrams.py reads them)."""
    b = BOARDS[board]
    n = b.max_sensors
    pins = [p for p in board_pins(board, wiring, n, include_dir) if p.signal != "BUSY"]
    row, top = 26, 90
    h = top + row * (len(pins) + 1) + 70
    w = 760
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="monospace" '
           f'font-size="12">',
           f'<text x="10" y="20" font-size="15">{escape(b.title)}: {n} sensors, '
           f'{"shared SCLK" if WIRINGS[wiring] == 0 else "one SCLK per sensor"} '
           f'(generated from firmware/include/boards/{HEADERS[board]})</text>',
           f'<rect x="10" y="40" width="150" height="{h - 60}" fill="#dfe9f5" stroke="black"/>',
           f'<text x="20" y="60">{escape(b.title.split(" (")[0])}</text>',
           f'<rect x="300" y="40" width="120" height="{top - 40 + row * len(pins) - 10}" '
           'fill="#f5efdc" stroke="black"/>',
           '<text x="308" y="60">level shifter</text><text x="308" y="76">5 V | 3.3 V</text>',
           '<text x="180" y="60">5 V side</text><text x="440" y="60">3.3 V side</text>']
    for k, p in enumerate(pins):
        y = top + row * k
        sensor = re.sub(r"\D", "", p.signal)
        target = f"sensor {sensor} {p.signal.rstrip('0123456789')}" if sensor else f"SCLK of sensors 0..{n - 1}"
        out.append(f'<g data-signal="{p.signal}" data-pin="{p.label}" data-port="P{p.port}{p.bit}">'
                   f'<text x="20" y="{y + 4}">{p.label} (P{p.port}{p.bit})</text>'
                   f'<line x1="160" y1="{y}" x2="300" y2="{y}" stroke="black"/>'
                   f'<line x1="420" y1="{y}" x2="560" y2="{y}" stroke="black"/>'
                   f'<text x="570" y="{y + 4}">{escape(target)}</text></g>')
    y = top + row * len(pins) + 20
    out += [f'<g data-signal="VDD"><text x="20" y="{y + 4}">5V</text>'
            f'<line x1="160" y1="{y}" x2="300" y2="{y}" stroke="red"/>'
            f'<rect x="300" y="{y - 12}" width="120" height="24" fill="#fbe3e3" stroke="black"/>'
            f'<text x="306" y="{y + 4}">3.3 V LDO</text>'
            f'<line x1="420" y1="{y}" x2="560" y2="{y}" stroke="red"/>'
            f'<text x="570" y="{y + 4}">VDD of every sensor (3.3 V)</text></g>',
            f'<g data-signal="GND"><text x="20" y="{y + 34}">GND</text>'
            f'<line x1="160" y1="{y + 30}" x2="560" y2="{y + 30}" stroke="blue"/>'
            f'<text x="570" y="{y + 34}">GND of shifter, LDO, every sensor</text></g>',
            '</svg>']
    return "\n".join(out) + "\n"


def write_diagrams(out_dir: Path, include_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for board in BOARDS:
        for wiring in WIRINGS:
            path = out_dir / f"{board}-{wiring}.svg"
            path.write_text(diagram_svg(board, wiring, include_dir))
            written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    from .build import FIRMWARE_DIR

    args = sys.argv[1:] if argv is None else argv
    out = Path(args[0]) if args else FIRMWARE_DIR.parent / "docs" / "wiring"
    for path in write_diagrams(out, FIRMWARE_DIR / "include"):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
