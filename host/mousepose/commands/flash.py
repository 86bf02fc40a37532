"""`mousepose flash --port /dev/ttyACM0`: build the firmware if needed (offline PlatformIO, see
firmware/README.md) in a clone, or take the wheel's prebuilt image of the variant
(``firmware/images.py``) when installed from a wheel, and upload it with Debian's avrdude through the board's bootloader:
``--board mega`` (default, MEGA 2560, stk500v2) or ``--board nano`` (any 16 MHz ATmega328P
with Optiboot: Nano, Uno, Pro Mini 5 V).

A missing, busy or inaccessible port is a UserError with one clear line, checked before the
build so a typo costs no time.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import UserError
from ..firmware import images
from ..firmware.boards import BOARDS, DEFAULT_BOARD, DEFAULT_WIRING, WIRINGS, get_board
from ..firmware.build import BuildError, build_firmware, build_problem
from ..firmware.flash import check_port, upload, verify
from ..validate import Number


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
    p.add_argument("--sclk-timing", default=images.DEFAULT_SCLK_TIMING, choices=list(images.SCLK_TIMINGS),
                   help="SCLK timing: slow (default, safe behind BSS138 shifters) or fast (only "
                        "push-pull shifters or 3.3 V wiring: firmware/README.md)")
    p.add_argument("--gyro", action="store_true",
                   help="the build with an I2C gyro on the TWI (MPU-6050, LSM6DSO/DS3: MEGA "
                        "D20/D21, 328P A4/A5, at most 4 sensors there; docs/hardware.md)")
    p.add_argument("--env", help="PlatformIO env (default: the board's; a clone only)")
    p.add_argument("--no-verify", action="store_true",
                   help="do not check the board's INFO build id after the upload")
    p.add_argument("--hex", metavar="PROGRAM.hex",
                   help="upload this built firmware instead of building (no PlatformIO needed)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    board = get_board(args.board)
    images.check_variant(board, args.sensors or 1, args.wiring, args.sclk_timing, args.gyro)
    check_port(args.port)
    if args.hex:
        hex_path = Path(args.hex)
        if not hex_path.is_file():
            raise UserError(f"no such firmware file: {hex_path}")
        if args.sensors is not None or args.wiring != DEFAULT_WIRING or \
                args.sclk_timing != images.DEFAULT_SCLK_TIMING or args.gyro:
            raise UserError("--sensors, --wiring, --sclk-timing and --gyro need a build; a --hex "
                            "file has them built in")
        upload(hex_path, args.port, board)
        print(f"flashed {hex_path} to {args.port}")
        return 0
    hex_path = _image(args, board)
    upload(hex_path, args.port, board)
    print(f"flashed {hex_path} to {args.port}")
    if not args.no_verify:
        index = images.load_index() if build_problem() else None
        want = int(index["build_id"], 16) if index else images.source_build_id()
        print(f"verified: {args.port} answers as build 0x{verify(args.port, want):08x}")
    return 0


def _image(args: argparse.Namespace, board) -> Path:
    """In a clone: the variant built from the sources (rebuilt when they changed). Installed
    from a wheel (no sources): the wheel's prebuilt image of the variant."""
    if build_problem():
        index = images.load_index() or {}
        sensors = args.sensors or index.get("default_sensors", 3)
        return images.find_image(images.check_variant(board, sensors, args.wiring,
                                                      args.sclk_timing, args.gyro))
    flags = [] if args.sensors is None else [f"-DMP_N_SENSORS={args.sensors}"]
    variant = images.Variant(board.name, args.sensors or 1, args.wiring, args.sclk_timing, args.gyro)
    flags += variant.build_flags()[1:]   # the wiring, timing and gyro defines
    try:
        elf = build_firmware(env=args.env or board.env, build_flags=flags)
    except BuildError as exc:
        raise UserError(f"firmware build failed:\n{exc}") from None
    return elf.with_suffix(".hex")
