"""`mousepose flash --port /dev/ttyACM0`: build the firmware if needed (offline PlatformIO, see
firmware/README.md) and upload it with Debian's avrdude through the board's bootloader:
``--board mega`` (default, MEGA 2560, stk500v2) or ``--board nano`` (any 16 MHz ATmega328P
with Optiboot: Nano, Uno, Pro Mini 5 V).

A missing, busy or inaccessible port is a UserError with one clear line, checked before the
build so a typo costs no time.
"""

from __future__ import annotations

import argparse

from ..errors import UserError
from ..validate import Number
from pathlib import Path

from ..firmware.boards import BOARDS, DEFAULT_BOARD, DEFAULT_WIRING, WIRINGS, get_board, wiring_defines
from ..firmware.build import BuildError, build_firmware, build_problem
from ..firmware.flash import check_port, upload


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "flash", help="build the firmware if needed and upload it to the board",
        description="Build the firmware (PlatformIO, offline) if its sources changed, then "
                    "upload it with avrdude through the board's bootloader (115200 baud).")
    p.add_argument("--port", required=True, help="serial device of the board, e.g. /dev/ttyACM0")
    p.add_argument("--sensors", type=Number("sensors", 1, 8, integer=True), metavar="N",
                   help="build for N sensors (default: firmware/include/mousepose_config.h)")
    p.add_argument("--board", default=DEFAULT_BOARD,
                   help=f"{' or '.join(BOARDS)} (default {DEFAULT_BOARD}); nano is every 16 MHz "
                        "ATmega328P board with Optiboot (Nano, Uno, Pro Mini 5 V)")
    p.add_argument("--wiring", default=DEFAULT_WIRING,
                   help=f"sensor clock wiring: {' or '.join(WIRINGS)} (default {DEFAULT_WIRING}); "
                        "per_sensor is one SCLK pin per sensor (pins: firmware/README.md)")
    p.add_argument("--env", help="PlatformIO env (default: the board's)")
    p.add_argument("--hex", metavar="PROGRAM.hex",
                   help="upload this built firmware instead of building (no PlatformIO needed)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    board = get_board(args.board)
    wiring = wiring_defines(args.wiring)
    check_port(args.port)
    if args.hex:
        hex_path = Path(args.hex)
        if not hex_path.is_file():
            raise UserError(f"no such firmware file: {hex_path}")
        if args.sensors is not None or args.wiring != DEFAULT_WIRING:
            raise UserError("--sensors and --wiring need a build; a --hex file has them built in")
        upload(hex_path, args.port, board)
        print(f"flashed {hex_path} to {args.port}")
        return 0
    problem = build_problem()
    if problem:
        raise UserError(problem)
    flags = ([f"-DMP_N_SENSORS={args.sensors}"] if args.sensors else []) + [f"-D{d}" for d in wiring]
    if args.sensors is not None and not 1 <= args.sensors <= board.max_sensors:
        raise UserError(f"--sensors must be 1..{board.max_sensors} on the {board.title}, "
                        f"not {args.sensors}")
    try:
        elf = build_firmware(env=args.env or board.env, build_flags=flags)
    except BuildError as exc:
        raise UserError(f"firmware build failed:\n{exc}") from None
    hex_path = elf.with_suffix(".hex")
    upload(hex_path, args.port, board)
    print(f"flashed {hex_path} to {args.port}")
    return 0
