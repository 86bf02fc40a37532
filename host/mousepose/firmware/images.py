"""Prebuilt firmware images, one per variant, for a mousepose installed from a wheel.

A variant is board x sensor count x SCLK wiring x SCLK timing, without or with the I2C gyro
(MP_GYRO=1, protocol/spec.md S6.1.9; the 328P reads at most 4 sensors beside it):
2 x (8 + 6) x 2 x 2 = 56 images without, (8 + 4) x 2 x 2 = 48 with, 104 in all. One image per variant rather than one image that reads N and the wiring from EEPROM:
N and the wiring are compile-time constants of the sampler (the SDIO mask, the SCLK port
writes, the tick's cycle budget and the static asserts on it in ``mousepose_config.h``), so
each image keeps exactly the latch timing its variant was measured with; an EEPROM switch
would put a run-time branch into the bus loop the lock-step guarantee is proven on.

``python -m mousepose.firmware.images DIR`` builds every image from the repository's sources
(PlatformIO, offline, the same flags as ``mousepose flash`` and the virtual rig, so the build
cache is shared) into DIR with an ``index.json``; ``tools/wheel`` puts them into
``mousepose/firmware/images/`` before building the wheel. The Intel HEX carries only the flash
contents (no paths, no timestamps; the build id is the committed firmware tree's), so a fresh
build anywhere gives the same bytes (tests/test_wheel.py checks it).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from ..errors import UserError
from .boards import BOARDS, DEFAULT_WIRING, WIRINGS, Board, wiring_defines

IMAGES_DIR = Path(__file__).resolve().parent / "images"
INDEX = "index.json"
# MP_SCLK_TIMING (mousepose_config.h): slow is safe behind BSS138 shifters (the default), fast
# only with push-pull shifters or 3.3 V wiring (firmware/README.md, "Slow shifters").
SCLK_TIMINGS: dict[str, int] = {"slow": 0, "fast": 1}
DEFAULT_SCLK_TIMING = "slow"


@dataclass(frozen=True)
class Variant:
    board: str
    sensors: int
    wiring: str = DEFAULT_WIRING
    sclk_timing: str = DEFAULT_SCLK_TIMING
    gyro: bool = False

    @property
    def name(self) -> str:
        return f"{self.board}-n{self.sensors}-{self.wiring}-{self.sclk_timing}" + ("-gyro" if self.gyro else "")

    def build_flags(self) -> list[str]:
        """The PlatformIO build flags, in the order ``vrig.rigproc.firmware_for`` gives them
        (the same flags make the same build directory: one build serves both)."""
        flags = [f"-DMP_N_SENSORS={self.sensors}"] + [f"-D{d}" for d in wiring_defines(self.wiring)]
        if self.sclk_timing != DEFAULT_SCLK_TIMING:
            flags.append(f"-DMP_SCLK_TIMING={SCLK_TIMINGS[self.sclk_timing]}")
        if self.gyro:
            flags.append("-DMP_GYRO=1")   # last, as the virtual rig adds it (rigproc)
        return flags


def variants() -> list[Variant]:
    """Every supported variant: each board's 1..max_sensors, both wirings, both timings; and
    with the gyro, each board's 1..gyro_max_sensors."""
    return [Variant(b.name, n, w, t, g) for g in (False, True) for b in BOARDS.values()
            for n in range(1, (b.gyro_max_sensors if g else b.max_sensors) + 1)
            for w in WIRINGS for t in SCLK_TIMINGS]


def check_variant(board: Board, sensors: int, wiring: str, sclk_timing: str,
                  gyro: bool = False) -> Variant:
    """The variant asked for, or a UserError naming what is out of range."""
    wiring_defines(wiring)
    if sclk_timing not in SCLK_TIMINGS:
        raise UserError(f"unknown SCLK timing {sclk_timing!r}: choose one of {', '.join(SCLK_TIMINGS)}")
    if not 1 <= sensors <= board.max_sensors:
        raise UserError(f"--sensors must be 1..{board.max_sensors} on the {board.title}, not {sensors}")
    if gyro and sensors > board.gyro_max_sensors:
        raise UserError(f"with --gyro the {board.title} reads at most {board.gyro_max_sensors} "
                        f"sensors (its TWI pins are sensors 5 and 6's SDIO), not {sensors}")
    return Variant(board.name, sensors, wiring, sclk_timing, gyro)


def default_sensors(config_h: Path) -> int:
    """MP_N_SENSORS's default in ``mousepose_config.h``."""
    m = re.search(r"#define\s+MP_N_SENSORS\s+(\d+)", config_h.read_text())
    if not m:
        raise RuntimeError(f"{config_h}: no MP_N_SENSORS default")
    return int(m.group(1))


def load_index(images_dir: Path = IMAGES_DIR) -> dict | None:
    """The index of the images shipped with this mousepose (None: none are)."""
    try:
        return json.loads((images_dir / INDEX).read_text())
    except (OSError, ValueError):
        return None


def find_image(variant: Variant, images_dir: Path = IMAGES_DIR) -> Path:
    """The prebuilt image of ``variant``, checked against its index entry; a UserError if this
    mousepose carries none (or a damaged one)."""
    index = load_index(images_dir)
    if index is None:
        raise UserError(f"this mousepose carries no prebuilt firmware ({images_dir / INDEX} is "
                        "missing) and has no sources to build from: install a wheel built with "
                        "tools/wheel, or flash a program.hex with --hex")
    entry = index["images"].get(variant.name)
    path = images_dir / f"{variant.name}.hex"
    if entry is None or not path.is_file():
        raise UserError(f"no prebuilt firmware image {variant.name} in {images_dir}")
    if hashlib.sha256(path.read_bytes()).hexdigest() != entry["sha256"]:
        raise UserError(f"{path} does not match its checksum in {INDEX}: reinstall mousepose")
    return path


def source_build_id() -> int:
    """The build id a build from this checkout carries (INFO ``build_id``: platformio.ini's
    32 bits of the committed firmware/ tree's git object id)."""
    from .build import REPO_ROOT

    out = subprocess.run(["git", "rev-parse", "--short=8", "HEAD:firmware"], cwd=REPO_ROOT,
                         capture_output=True, text=True).stdout.strip()
    return int(out[:8] or "0", 16)


def build_images(out_dir: Path, jobs: int = 2) -> dict:
    """Build every variant's image from the repository's sources into ``out_dir`` (and its
    index), ``jobs`` PlatformIO runs side by side (at most the cores); returns the index."""
    from .build import FIRMWARE_DIR, build_firmware, build_problem

    problem = build_problem()
    if problem:
        raise UserError(problem)
    out_dir.mkdir(parents=True, exist_ok=True)
    index: dict = {"build_id": f"0x{source_build_id():08x}",
                   "default_sensors": default_sensors(FIRMWARE_DIR / "include" / "mousepose_config.h"),
                   "images": {}}
    # two PlatformIO runs side by side: each is mostly its own start-up (~4 s of Python even
    # when nothing is recompiled), so two cores halve the 104 runs' time
    with ThreadPoolExecutor(max_workers=max(1, min(jobs, os.cpu_count() or 1))) as pool:
        elves = list(pool.map(lambda v: build_firmware(env=BOARDS[v.board].env,
                                                       build_flags=v.build_flags()), variants()))
    for v, elf in zip(variants(), elves):
        dest = out_dir / f"{v.name}.hex"
        shutil.copyfile(elf.with_suffix(".hex"), dest)
        data = dest.read_bytes()
        index["images"][v.name] = {"board": v.board, "sensors": v.sensors, "wiring": v.wiring,
                                   "sclk_timing": v.sclk_timing, "gyro": v.gyro, "bytes": len(data),
                                   "sha256": hashlib.sha256(data).hexdigest()}
    (out_dir / INDEX).write_text(json.dumps(index, indent=1, sort_keys=True) + "\n")
    return index


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m mousepose.firmware.images",
                                description="Build every firmware variant's image and its index.")
    p.add_argument("dir", nargs="?", type=Path, default=IMAGES_DIR,
                   help="where the images go (default: the package's images/, for tools/wheel)")
    p.add_argument("--jobs", type=int, default=2, help="PlatformIO runs side by side (default 2)")
    args = p.parse_args(argv)
    try:
        index = build_images(args.dir, args.jobs)
    except UserError as exc:
        print(f"mousepose.firmware.images: {exc}", file=sys.stderr)
        return 2
    total = sum(e["bytes"] for e in index["images"].values())
    print(f"{len(index['images'])} firmware images ({total // 1024} KiB of HEX, build "
          f"{index['build_id']}) in {args.dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
