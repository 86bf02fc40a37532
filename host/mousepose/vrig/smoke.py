"""Run the firmware ELF in simavr through the C harness (``harness/smoke.c``) and collect what
came out of UART0 plus the harness's cycle-exact timing figures."""

from __future__ import annotations

import re
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from . import HARNESS_DIR
from ..firmware.boards import DEFAULT_BOARD, DEFAULT_WIRING, get_board, wiring_defines
from ..firmware.build import FIRMWARE_DIR, compile_host_program

F_CPU_HZ = 16_000_000


def build_harness(board: str = DEFAULT_BOARD, wiring: str = DEFAULT_WIRING) -> Path:
    """The smoke harness for ``board``'s pins and MCU and the firmware's ``wiring`` (one SCLK
    pin, or one per sensor), linked with Debian's libsimavr."""
    return compile_host_program(
        f"vrig_smoke_{board}_{wiring}",
        [HARNESS_DIR / "smoke.c", HARNESS_DIR / "sim_rig.c", HARNESS_DIR / "fct3065_model.c",
         HARNESS_DIR / "mpu6050_model.c"],
        defines=get_board(board).defines + wiring_defines(wiring),
        include_dirs=[HARNESS_DIR, FIRMWARE_DIR / "include"],
        libs=["simavr"],
    )


@dataclass
class SmokeRun:
    stats: dict[str, float]
    uart: bytes
    # per measured tick: (compare cycle, MOTION_STATUS latch delay in ns or 0, SCLK edges)
    ticks: list[tuple[int, int, int]] | None = None

    def cycles_to_us(self, cycles: float) -> float:
        return cycles * 1e6 / self.stats.get("f_cpu", F_CPU_HZ)


def ms_to_cycles(ms: float) -> int:
    return int(ms * F_CPU_HZ / 1000)


def run(
    elf: Path,
    n_sensors: int,
    cycles: int,
    *,
    missing: Iterable[int] = (),
    send: Iterable[tuple[int, bytes]] = (),
    measure_from: int | None = None,
    plug: Iterable[tuple[int, int, bool]] = (),
    pids: dict[int, int] | None = None,
    rx_bytes_per_ms: int | None = None,
    harness: Path | None = None,
    timeout_s: float = 300,
    profile: Path | None = None,
    sclk_min_ns: int | None = None,
    imu: bool = False,
    imu_plug: Iterable[tuple[int, bool]] = (),
) -> SmokeRun:
    """Boot ``elf`` with ``n_sensors`` modelled sensors (those in ``missing`` unplugged), feed
    each ``(cycle, bytes)`` of ``send`` into UART0 at that cycle, run ``cycles`` cycles; the
    timing figures cover the ticks from cycle ``measure_from`` (default: the second half).
    ``plug``: ``(cycle, sensor, present)`` events; ``pids``: sensor -> PRODUCT_ID1 it answers
    (e.g. 0x00: a line stuck low). Sensors in neither are "healthy" in the latch-gap figures.
    ``send`` bytes arrive one per byte time of the line, or ``rx_bytes_per_ms``. ``profile``:
    a file for the CPU cycles per instruction address over the measured span. ``sclk_min_ns``:
    the shortest SCLK half period the modelled chips take (default the datasheet's 50 ns;
    more models slow level shifters), counted in ``sclk_violations``. ``imu``: an emulated
    MPU-6050 on the TWI (a gyro build's bus), turning at 10 dps with a small noise;
    ``imu_plug``: ``(cycle, present)`` events for it."""
    harness = harness or build_harness()
    with tempfile.TemporaryDirectory() as tmp:
        uart_path = Path(tmp) / "uart.bin"
        cmd = [str(harness), str(elf), str(n_sensors), str(cycles), str(uart_path)]
        for i in missing:
            cmd += ["--missing", str(i)]
        for at, data in send:
            cmd += ["--send", str(at), data.hex()]
        for at, i, present in plug:
            cmd += ["--plug", str(at), str(i), str(int(present))]
        for i, pid in (pids or {}).items():
            cmd += ["--pid", str(i), str(pid)]
        if measure_from is not None:
            cmd += ["--measure-from", str(measure_from)]
        if rx_bytes_per_ms:
            cmd += ["--rx-bytes-per-ms", str(rx_bytes_per_ms)]
        if profile is not None:
            cmd += ["--profile", str(profile)]
        if sclk_min_ns is not None:
            cmd += ["--sclk-min-ns", str(sclk_min_ns)]
        if imu:
            cmd += ["--imu"]
            for at, present in imu_plug:
                cmd += ["--imu-plug", str(at), str(int(present))]
        ticks_path = Path(tmp) / "ticks.txt"
        cmd += ["--ticks", str(ticks_path)]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        if proc.returncode != 0:
            raise RuntimeError(f"harness failed ({proc.returncode}): {proc.stderr}")
        uart = uart_path.read_bytes()
        ticks = [tuple(int(x) for x in line.split()) for line in
                 ticks_path.read_text().splitlines()]
    stats = {
        m.group(1): float(m.group(2))
        for m in re.finditer(r"^(\w+) (-?[\d.]+)$", proc.stdout, re.M)
    }
    return SmokeRun(stats=stats, uart=uart, ticks=ticks)
