"""Building the firmware ELF with PlatformIO (offline, through ``tools/pio``), for
`mousepose flash` and the virtual rig alike, and host C programs with gcc (the rig's simavr
harness, the firmware's host tests).

Everything lands in the repository's ignored ``build/`` folder.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
from pathlib import Path
from typing import Iterable, Sequence

REPO_ROOT = Path(__file__).resolve().parents[3]
FIRMWARE_DIR = REPO_ROOT / "firmware"
BUILD_DIR = REPO_ROOT / "build"
DEFAULT_ENV = "megaatmega2560"


class BuildError(RuntimeError):
    """A compiler or PlatformIO run failed; the message carries its output."""


def build_problem(firmware_dir: Path | None = None) -> str | None:
    """Why the firmware cannot be built here, in one line (None: it can). The build needs the
    repository's firmware sources and tools/pio; a mousepose installed from a wheel has neither."""
    fw = FIRMWARE_DIR if firmware_dir is None else firmware_dir
    if not (fw / "platformio.ini").is_file() or not (fw.parent / "tools" / "pio").is_file():
        return ("this mousepose has no firmware sources to build (installed from a wheel?): "
                "flash a built program.hex with --hex, or build from a clone of the repository "
                "with PlatformIO: pip install -e '.[firmware]' there")
    return None


def vrig_problem() -> str | None:
    """Why the virtual rig cannot start here, in one line (None: it can): it builds the firmware
    ELF and its simavr harness from the repository's sources, which a wheel does not carry."""
    if build_problem() is None:
        return None
    return (f"it builds the firmware and its simavr harness from the repository's "
            f"sources, and this mousepose ({Path(__file__).resolve().parents[1]}) has none beside "
            "it (installed from a wheel?): run sim:// from a clone of the repository "
            "(./tools/demo there installs what it needs)")


def _run(cmd: Sequence[str], env: dict[str, str] | None = None, cwd: Path | None = None) -> str:
    proc = subprocess.run(
        list(cmd), cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    if proc.returncode != 0:
        raise BuildError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}")
    return proc.stdout


def compile_host_program(
    name: str,
    sources: Iterable[Path],
    *,
    defines: Iterable[str] = (),
    include_dirs: Iterable[Path] = (),
    libs: Iterable[str] = (),
) -> Path:
    """Compile C sources with the machine's gcc into ``build/host/<name>-<hash>``.

    The hash covers the arguments and the text of the sources and of every header in the
    include directories, so an unchanged program is not rebuilt.
    """
    sources = [Path(s) for s in sources]
    include_dirs = [Path(d) for d in include_dirs]
    defines = list(defines)
    libs = list(libs)
    digest = hashlib.sha256(repr((defines, libs, [str(s) for s in sources])).encode())
    for path in sources + sorted(p for d in include_dirs for p in d.rglob("*.h")):
        digest.update(path.read_bytes())
    out = BUILD_DIR / "host" / f"{name}-{digest.hexdigest()[:12]}"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(f".tmp{os.getpid()}")  # concurrent test runs build side by side
    cmd = ["gcc", "-std=gnu11", "-O2", "-g", "-Wall", "-Wextra", "-Werror"]
    cmd += [f"-D{d}" for d in defines]
    cmd += [f"-I{d}" for d in include_dirs]
    cmd += [str(s) for s in sources] + ["-o", str(tmp)] + [f"-l{lib}" for lib in libs]
    _run(cmd)
    tmp.replace(out)
    return out


def build_firmware(
    *, env: str = DEFAULT_ENV, build_flags: Sequence[str] = (), build_dir: Path | None = None
) -> Path:
    """``pio run`` the firmware (through ``tools/pio``, which bootstraps PlatformIO offline);
    returns the ELF. ``build_flags`` (e.g. ``-DMP_N_SENSORS=8``) go to
    ``PLATFORMIO_BUILD_FLAGS``; each flag set gets its own build directory."""
    if build_dir is None:
        tag = hashlib.sha256(repr(list(build_flags)).encode()).hexdigest()[:8]
        build_dir = BUILD_DIR / "firmware" / (f"{env}-{tag}" if build_flags else env)
    run_env = dict(os.environ)
    run_env["PLATFORMIO_BUILD_DIR"] = str(build_dir)
    run_env["PLATFORMIO_BUILD_FLAGS"] = " ".join(build_flags)
    _run([str(REPO_ROOT / "tools" / "pio"), "run", "-e", env], env=run_env)
    elf = build_dir / env / "program.elf"
    if not elf.exists():
        raise BuildError(f"pio run succeeded but {elf} is missing")
    return elf


def firmware_size(elf: Path) -> dict[str, int]:
    """Flash (text + data) and static RAM (data + bss) of an AVR ELF, in bytes."""
    out = _run(["avr-size", "-A", "-d", str(elf)])
    sections: dict[str, int] = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sections[parts[0]] = int(parts[1])
    data = sections.get(".data", 0)
    return {
        "flash": sections.get(".text", 0) + data,
        "ram": data + sections.get(".bss", 0) + sections.get(".noinit", 0),
    }
