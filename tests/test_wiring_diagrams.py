"""docs/hardware.md's wiring diagrams (docs/wiring/*.svg) are drawn from the firmware's pin
tables (firmware/include/boards/*.h) and cannot disagree with them: the committed files are what
the generator draws from the headers now, and every signal's pin is the one the firmware and
its README use."""

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from mousepose.bringup.doctor import SDIO_FIRST_PIN
from mousepose.firmware.boards import BOARDS, WIRINGS
from mousepose.firmware.build import FIRMWARE_DIR
from mousepose.firmware.pins import board_pins, diagram_svg

DOCS = FIRMWARE_DIR.parent / "docs"
INCLUDE = FIRMWARE_DIR / "include"


def _wires(svg: str) -> dict[str, str]:
    root = ET.fromstring(svg)
    return {g.get("data-signal"): g.get("data-pin") for g in root.iter("{http://www.w3.org/2000/svg}g")
            if g.get("data-pin")}


@pytest.mark.parametrize("board", list(BOARDS))
@pytest.mark.parametrize("wiring", list(WIRINGS))
def test_the_committed_diagram_is_what_the_pin_tables_draw(board, wiring):
    committed = (DOCS / "wiring" / f"{board}-{wiring}.svg").read_text()

    assert committed == diagram_svg(board, wiring, INCLUDE), "run tools/wiring-diagrams"
    n = BOARDS[board].max_sensors
    want = {p.signal: p.label for p in board_pins(board, wiring, n, INCLUDE) if p.signal != "BUSY"}
    assert _wires(committed) == want


def test_the_pins_are_the_ones_the_firmware_readme_and_doctor_name():
    mega = {p.signal: p.label for p in board_pins("mega", "per_sensor", 8, INCLUDE)}
    nano = {p.signal: p.label for p in board_pins("nano", "per_sensor", 6, INCLUDE)}
    shared = {p.signal: p.label for p in board_pins("mega", "shared", 3, INCLUDE)}

    assert [mega[f"SDIO{i}"] for i in range(8)] == [f"D{SDIO_FIRST_PIN + i}" for i in range(8)]
    assert [mega[f"SCLK{i}"] for i in range(8)] == [f"D{37 - i}" for i in range(8)]   # D37 - i
    assert [nano[f"SDIO{i}"] for i in range(6)] == [f"A{i}" for i in range(6)]
    assert [nano[f"SCLK{i}"] for i in range(6)] == [f"D{2 + i}" for i in range(6)]    # D2 + i
    assert shared["SCLK"] == "D30" and mega["BUSY"] == "D13"
    readme = (FIRMWARE_DIR / "README.md").read_text()
    assert "D22" in readme and "D30" in readme and "D37" in readme


def test_every_diagram_is_linked_from_the_hardware_guide():
    guide = (DOCS / "hardware.md").read_text()

    for board in BOARDS:
        for wiring in WIRINGS:
            assert f"wiring/{board}-{wiring}.svg" in guide
