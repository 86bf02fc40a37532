"""build_firmware runs PlatformIO only when the build directory's ELF was built from other
inputs: the digest beside the ELF changes with every file of the firmware tree, the flags and
the env, and not with what a build does not read (PlatformIO's .pio, the host tests)."""

from __future__ import annotations

import shutil

from mousepose.firmware import build
from mousepose.firmware.build import FIRMWARE_DIR, STAMP, build_firmware, build_inputs_digest


def test_the_inputs_digest_follows_every_file_the_build_reads(tmp_path):
    fw = tmp_path / "firmware"
    shutil.copytree(FIRMWARE_DIR, fw, symlinks=True, ignore=shutil.ignore_patterns(".pio"))
    base = build_inputs_digest("uno", ["-DMP_N_SENSORS=3"], fw)

    assert build_inputs_digest("uno", ["-DMP_N_SENSORS=3"], fw) == base
    assert build_inputs_digest("uno", ["-DMP_N_SENSORS=4"], fw) != base
    assert build_inputs_digest("megaatmega2560", ["-DMP_N_SENSORS=3"], fw) != base
    (fw / ".pio" / "build").mkdir(parents=True)
    (fw / ".pio" / "build" / "x.o").write_bytes(b"\x00")
    (fw / "test" / "host" / "scratch.c").write_text("int x;\n")
    assert build_inputs_digest("uno", ["-DMP_N_SENSORS=3"], fw) == base
    header = fw / "include" / "mousepose_config.h"
    header.write_text(header.read_text() + "\n")
    changed = build_inputs_digest("uno", ["-DMP_N_SENSORS=3"], fw)
    assert changed != base
    (fw / "src" / "new.c").write_text("")
    assert build_inputs_digest("uno", ["-DMP_N_SENSORS=3"], fw) not in (base, changed)


def test_build_firmware_runs_platformio_only_when_the_inputs_changed(tmp_path, monkeypatch):
    runs = []
    real_run = build._run
    monkeypatch.setattr(build, "_run", lambda cmd, **kw: runs.append(cmd) or real_run(cmd, **kw))
    flags = ["-DMP_N_SENSORS=2"]
    elf = build_firmware(env="uno", build_flags=flags, build_dir=tmp_path / "b")
    hex_bytes = elf.with_suffix(".hex").read_bytes()
    stamp = elf.parent / STAMP
    assert len(runs) == 1 and stamp.read_text() == build_inputs_digest("uno", flags)

    assert build_firmware(env="uno", build_flags=flags, build_dir=tmp_path / "b") == elf
    assert len(runs) == 1                                   # the same inputs: no PlatformIO

    stamp.write_text("0" * 64)                              # built from other inputs
    build_firmware(env="uno", build_flags=flags, build_dir=tmp_path / "b")
    assert len(runs) == 2 and stamp.read_text() == build_inputs_digest("uno", flags)
    elf.with_suffix(".hex").unlink()                        # an output gone
    build_firmware(env="uno", build_flags=flags, build_dir=tmp_path / "b")
    assert len(runs) == 3 and elf.with_suffix(".hex").read_bytes() == hex_bytes


def test_two_builds_of_one_directory_at_once_run_platformio_once(tmp_path, monkeypatch):
    # tools/test's warm-up of the wheel's images and the suite's own builds, side by side
    from concurrent.futures import ThreadPoolExecutor

    runs = []
    real_run = build._run
    monkeypatch.setattr(build, "_run", lambda cmd, **kw: runs.append(cmd) or real_run(cmd, **kw))
    flags = ["-DMP_N_SENSORS=1"]
    with ThreadPoolExecutor(max_workers=2) as pool:
        elves = list(pool.map(lambda _: build_firmware(env="uno", build_flags=flags,
                                                       build_dir=tmp_path / "b"), range(2)))
    assert elves[0] == elves[1] and elves[0].with_suffix(".hex").is_file()
    assert len(runs) == 1


def test_a_build_directory_platformio_cleans_keeps_its_lock(tmp_path, monkeypatch):
    # PlatformIO removes a build directory with no (or a stale) project.checksum, everything
    # in it; a lock file inside went with it, so a third process arriving during that build
    # locked a new file and ran PlatformIO in the same directory at once (a CI run under load:
    # "cannot find twi_avr.o"). The lock lives beside the directory.
    import threading
    import time

    runs, started = [], threading.Event()
    real_run = build._run

    def run(cmd, **kw):
        runs.append(cmd)
        shutil.rmtree(tmp_path / "b")      # what PlatformIO does on a first build
        started.set()
        time.sleep(0.5)                     # the third process arrives meanwhile
        return real_run(cmd, **kw)

    monkeypatch.setattr(build, "_run", run)
    flags = ["-DMP_N_SENSORS=1"]
    first = threading.Thread(target=build_firmware,
                             kwargs=dict(env="uno", build_flags=flags, build_dir=tmp_path / "b"))
    first.start()
    started.wait(60)
    elf = build_firmware(env="uno", build_flags=flags, build_dir=tmp_path / "b")
    first.join()
    assert len(runs) == 1 and elf.with_suffix(".hex").is_file()
