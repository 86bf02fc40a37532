"""Building the firmware ELF with PlatformIO (offline, through ``tools/pio``), for
`mousepose flash` and the virtual rig alike, and host C programs with gcc (the rig's simavr
harness, the firmware's host tests).

Everything lands in the repository's ignored ``build/`` folder.
"""

from __future__ import annotations

import fcntl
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


# what a build does not read: PlatformIO's own build area, the firmware's host tests (gcc)
_NOT_BUILD_INPUTS = {".pio", "test", "__pycache__"}
# the digest of the inputs a build directory's ELF was built from, beside it
STAMP = "mousepose-inputs.sha256"
LOCK = ".mousepose-build.lock"


def build_inputs_digest(env: str, build_flags: Sequence[str], firmware_dir: Path | None = None) -> str:
    """A digest of what ``pio run -e env`` with ``build_flags`` reads, as far as SCons itself
    would rebuild on it: every file of the firmware tree (sources, headers, platformio.ini, the
    local platform and its builder) by content, the toolchain's symlinks with the size and time
    of the tools they point at (a Debian upgrade of gcc-avr), the build id (platformio.ini's
    ``!echo`` of the committed tree), PlatformIO's version and the ``PLATFORMIO_*`` variables
    that change what it builds."""
    from importlib.metadata import PackageNotFoundError, version

    fw = FIRMWARE_DIR if firmware_dir is None else Path(firmware_dir)
    h = hashlib.sha256(repr((env, list(build_flags))).encode())
    for path in sorted(fw.rglob("*")):
        rel = path.relative_to(fw)
        if _NOT_BUILD_INPUTS & set(rel.parts) or not (path.is_file() or path.is_symlink()):
            continue
        h.update(f"\0{rel.as_posix()}\0".encode())
        if path.is_symlink():
            st = path.stat() if path.exists() else None
            h.update(f"{os.readlink(path)} {st and (st.st_size, st.st_mtime_ns)}".encode())
        else:
            h.update(path.read_bytes())
    build_id = subprocess.run(["git", "rev-parse", "--short=8", "HEAD:firmware"], cwd=fw.parent,
                              capture_output=True, text=True).stdout.strip()
    try:
        pio = version("platformio")
    except PackageNotFoundError:
        pio = None
    skip = ("PLATFORMIO_BUILD_DIR", "PLATFORMIO_CORE_DIR", "PLATFORMIO_SETTING_")
    pio_env = sorted((k, v) for k, v in os.environ.items()
                     if k.startswith("PLATFORMIO_") and not k.startswith(skip))
    h.update(repr((build_id, pio, pio_env)).encode())
    return h.hexdigest()


def build_firmware(
    *, env: str = DEFAULT_ENV, build_flags: Sequence[str] = (), build_dir: Path | None = None
) -> Path:
    """``pio run`` the firmware (through ``tools/pio``, which bootstraps PlatformIO offline);
    returns the ELF. ``build_flags`` (e.g. ``-DMP_N_SENSORS=8``) go to
    ``PLATFORMIO_BUILD_FLAGS``; each flag set gets its own build directory.

    A build directory whose ELF was built from the same inputs (``build_inputs_digest``, kept
    beside it) is not run through PlatformIO again: a run that compiles nothing still costs
    ~0.8 s of CPU (PlatformIO and SCons starting), paid by every virtual rig process and 104
    times by the wheel's images. One build of a directory at a time (a lock file beside it): a
    process that wanted the same build while another made it finds it made (tools/test
    builds the wheel's images ahead, beside the suite's own builds)."""
    if build_dir is None:
        tag = hashlib.sha256(repr(list(build_flags)).encode()).hexdigest()[:8]
        build_dir = BUILD_DIR / "firmware" / (f"{env}-{tag}" if build_flags else env)
    elf = build_dir / env / "program.elf"
    stamp = elf.parent / STAMP
    digest = build_inputs_digest(env, build_flags)
    build_dir.mkdir(parents=True, exist_ok=True)
    # the lock beside the directory, not in it: PlatformIO removes a build directory whose
    # project.checksum is missing or stale (every first build) with whatever is in it, and a
    # lock file removed while held lets the next process lock a new file and build the same
    # directory at once (one CI run under load: objects and ELFs deleted under a link)
    with open(build_dir.with_name(build_dir.name + LOCK), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)      # released when the file closes, or the process dies
        if elf.is_file() and elf.with_suffix(".hex").is_file() and _read(stamp) == digest:
            return elf
        stamp.unlink(missing_ok=True)     # a build that fails leaves no stamp of the old inputs
        run_env = dict(os.environ)
        run_env["PLATFORMIO_BUILD_DIR"] = str(build_dir)
        run_env["PLATFORMIO_BUILD_FLAGS"] = " ".join(build_flags)
        _run([str(REPO_ROOT / "tools" / "pio"), "run", "-e", env], env=run_env)
        if not elf.exists():
            raise BuildError(f"pio run succeeded but {elf} is missing")
        tmp = stamp.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(digest)
        tmp.replace(stamp)
    return elf


def _read(path: Path) -> str | None:
    try:
        return path.read_text()
    except OSError:
        return None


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
