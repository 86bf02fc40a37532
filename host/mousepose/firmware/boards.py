"""The boards the firmware builds for, as the host sees them: PlatformIO env, MCU, the define
that selects the board header (``firmware/include/boards/``), how avrdude reaches its
bootloader, and the INFO ``board`` code (protocol/spec.md S6.2). Pins live in the C headers
only; the virtual rig's harness is compiled with the same define, so it reads them there.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import UserError


@dataclass(frozen=True)
class Board:
    name: str                 # what --board and sim://...&board= take
    env: str                  # platformio.ini env (offline local platform)
    mcu: str                  # avr-gcc -mmcu, avrdude -p, simavr core
    defines: tuple[str, ...]  # selects the board header (MP_BOARD_NANO) for host builds
    max_sensors: int          # one SDIO port: its width
    ram_bytes: int
    avrdude_programmer: str
    avrdude_baud: int
    info_board: int           # INFO `board` (S6.2)
    title: str
    gyro_max_sensors: int     # with the I2C gyro (MP_GYRO=1): the TWI pins the SDIO port leaves


BOARDS: dict[str, Board] = {
    "mega": Board("mega", "megaatmega2560", "atmega2560", (), 8, 8192, "wiring", 115200, 1,
                  "Arduino MEGA 2560", 8),
    # One build for every 16 MHz ATmega328P board with Optiboot (platformio.ini says why the
    # env is `uno`): Nano (new bootloader), Uno, Pro Mini 5 V.
    "nano": Board("nano", "uno", "atmega328p", ("MP_BOARD_NANO",), 6, 2048, "arduino", 115200, 2,
                  "ATmega328P (Nano / Uno / Pro Mini 5 V)", 4),  # A4/A5 are SDIO 4 and 5
}
# The sensor clock wiring a build is for (protocol/spec.md S6.2 `wiring`, the firmware's
# MP_WIRING): one SCLK pin for every sensor (the default), or one per sensor on one port
# (pins: firmware/README.md). The virtual rig's harness is built with the same define.
WIRINGS: dict[str, int] = {"shared": 0, "per_sensor": 2}
DEFAULT_WIRING = "shared"


def wiring_defines(wiring: str) -> tuple[str, ...]:
    """The defines of a build for ``wiring`` (none for the default); a UserError otherwise."""
    if wiring not in WIRINGS:
        raise UserError(f"unknown wiring {wiring!r}: choose one of {', '.join(WIRINGS)}")
    return () if wiring == DEFAULT_WIRING else (f"MP_WIRING={WIRINGS[wiring]}",)


ALIASES = {"uno": "nano", "promini": "nano", "328p": "nano", "mega2560": "mega"}
DEFAULT_BOARD = "mega"


def get_board(name: str) -> Board:
    """The board called ``name`` (or an alias); a UserError listing the choices otherwise."""
    key = ALIASES.get(name.lower(), name.lower())
    if key not in BOARDS:
        raise UserError(f"unknown board {name!r}: choose one of {', '.join(BOARDS)} "
                        f"(or {', '.join(ALIASES)})")
    return BOARDS[key]

