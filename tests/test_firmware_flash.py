"""`mousepose flash`: port problems are one-line UserErrors before any build; a good port gets
the offline build uploaded by avrdude with the MEGA bootloader's settings."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from mousepose.cli import main


def _run(capsys, *argv):
    code = main(["flash", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


def test_missing_port_is_one_clear_line(capsys):
    code, err = _run(capsys, "--port", "/dev/ttyACM_nonexistent")
    assert code == 2
    assert len(err) == 1
    assert "/dev/ttyACM_nonexistent not found" in err[0] and "plugged in" in err[0]


def test_url_port_is_rejected(capsys):
    code, err = _run(capsys, "--port", "vrig://3")
    assert code == 2 and "not a URL" in err[0]


def _fake_avrdude(tmp_path, monkeypatch, body: str):
    """An `avrdude` first on PATH running ``body``; returns where the recording one writes its
    arguments (tmp_path/args)."""
    fake = tmp_path / "avrdude"
    fake.write_text(f"#!/bin/sh\n{body}\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{tmp_path}:{os.environ['PATH']}")
    return tmp_path / "args"


@pytest.fixture
def pty_port():
    master, slave = os.openpty()
    path = os.ttyname(slave)
    yield path, slave
    os.close(master)
    try:
        os.close(slave)
    except OSError:
        pass


def test_busy_port_names_the_holder(capsys, pty_port):
    path, _slave = pty_port  # this process holds the device open
    code, err = _run(capsys, "--port", path)
    assert code == 2 and len(err) == 1
    assert "is busy" in err[0] and f"pid {os.getpid()}" in err[0]


def test_free_port_builds_and_uploads_with_avrdude(capsys, pty_port, tmp_path, monkeypatch):
    path, slave = pty_port
    os.close(slave)  # free, but the device stays while the master side is open
    record = _fake_avrdude(tmp_path, monkeypatch, f"printf '%s\\n' \"$@\" > {tmp_path / 'args'}")
    code = main(["flash", "--port", path, "--no-verify"])
    assert code == 0, capsys.readouterr().err
    args = record.read_text().split("\n")
    assert args[:8] == ["-p", "atmega2560", "-c", "wiring", "-P", path, "-b", "115200"]
    hex_arg = next(a for a in args if a.startswith("flash:w:"))
    hex_path = hex_arg[len("flash:w:"):-len(":i")]
    assert hex_path.endswith(".hex") and os.path.getsize(hex_path) > 1000
    assert open(hex_path).read().startswith(":")  # Intel HEX


def test_nano_board_builds_the_328p_and_uploads_through_optiboot(capsys, pty_port, tmp_path,
                                                                 monkeypatch):
    path, slave = pty_port
    os.close(slave)
    record = _fake_avrdude(tmp_path, monkeypatch, f"printf '%s\\n' \"$@\" > {tmp_path / 'args'}")
    code = main(["flash", "--board", "nano", "--port", path, "--no-verify"])
    assert code == 0, capsys.readouterr().err
    args = record.read_text().split("\n")
    assert args[:8] == ["-p", "atmega328p", "-c", "arduino", "-P", path, "-b", "115200"]
    hex_arg = next(a for a in args if a.startswith("flash:w:"))
    assert "/uno/" in hex_arg and hex_arg.endswith(".hex:i")


def test_nano_board_refuses_more_sensors_than_its_port_has(capsys, pty_port):
    path, slave = pty_port
    os.close(slave)
    code, err = _run(capsys, "--board", "nano", "--sensors", "7", "--port", path)
    assert code == 2 and len(err) == 1 and "1..6" in err[0]


def test_unknown_board_is_one_clear_line(capsys):
    code, err = _run(capsys, "--board", "teensy", "--port", "/dev/null")
    assert code == 2 and len(err) == 1 and "mega, nano" in err[0]


def test_failed_upload_reports_avrdudes_last_line(capsys, pty_port, tmp_path, monkeypatch):
    path, slave = pty_port
    os.close(slave)
    _fake_avrdude(tmp_path, monkeypatch,
                  "echo 'avrdude: stk500v2_getsync(): timeout communicating' >&2\nexit 1")
    code, err = _run(capsys, "--port", path)
    assert code == 2 and len(err) == 1 and "getsync" in err[0]


def test_without_firmware_sources_flash_says_what_to_do_in_one_line(tmp_path):
    from mousepose.firmware.build import FIRMWARE_DIR, build_problem

    assert build_problem(FIRMWARE_DIR) is None   # this checkout can build
    problem = build_problem(tmp_path / "firmware")   # a wheel install: no sources beside it

    assert "\n" not in problem
    assert "--hex" in problem and "pip install -e '.[firmware]'" in problem


def test_a_missing_hex_file_is_one_clear_line(capsys, pty_port, tmp_path):
    path, slave = pty_port
    os.close(slave)   # nobody holds the port: it passes the port check
    code, err = _run(capsys, "--port", path, "--hex", str(tmp_path / "none.hex"))

    assert code == 2 and err == [f"mousepose flash: no such firmware file: {tmp_path / 'none.hex'}"]


def test_per_sensor_wiring_builds_firmware_that_says_so_in_info(capsys, pty_port, tmp_path,
                                                                monkeypatch):
    from mousepose.protocol import MsgType, StreamDecoder, Wiring
    from mousepose.vrig import smoke

    path, slave = pty_port
    os.close(slave)
    record = _fake_avrdude(tmp_path, monkeypatch, f"printf '%s\\n' \"$@\" > {tmp_path / 'args'}")
    code = main(["flash", "--wiring", "per_sensor", "--sensors", "2", "--port", path, "--no-verify"])
    assert code == 0, capsys.readouterr().err
    hex_arg = next(a for a in record.read_text().split("\n") if a.startswith("flash:w:"))
    elf = hex_arg[len("flash:w:"):-len(":i")].removesuffix(".hex") + ".elf"
    # the uploaded build, booted in simavr with chips on their own SCLK pins
    run = smoke.run(elf, 2, smoke.ms_to_cycles(400),
                    harness=smoke.build_harness(wiring="per_sensor"))
    info = next(e for e in StreamDecoder().feed(run.uart) if e.ok and e.type is MsgType.INFO)
    assert info.fields["n"] == 2 and info.fields["wiring"] == Wiring.CLOCK_PER_SENSOR


def test_gyro_builds_firmware_whose_info_says_it_reads_one(capsys, pty_port, tmp_path,
                                                            monkeypatch):
    from mousepose.protocol import MsgType, StreamDecoder
    from mousepose.vrig import smoke

    path, slave = pty_port
    os.close(slave)
    record = _fake_avrdude(tmp_path, monkeypatch, f"printf '%s\\n' \"$@\" > {tmp_path / 'args'}")
    code = main(["flash", "--gyro", "--sensors", "2", "--port", path, "--no-verify"])
    assert code == 0, capsys.readouterr().err
    hex_arg = next(a for a in record.read_text().split("\n") if a.startswith("flash:w:"))
    elf = hex_arg[len("flash:w:"):-len(":i")].removesuffix(".hex") + ".elf"
    # the uploaded build in simavr with no chip on its TWI: a gyro build (S6.1.9.8) found none
    run = smoke.run(elf, 2, smoke.ms_to_cycles(400))
    info = next(e for e in StreamDecoder().feed(run.uart) if e.ok and e.type is MsgType.INFO)
    assert info.fields["n"] == 2 and info.fields["gyro"] == 1 and info.fields["gyro_chip"] == 0


def test_a_328p_with_the_gyro_refuses_a_fifth_sensor_in_one_line(capsys, pty_port):
    path, slave = pty_port
    os.close(slave)
    code, err = _run(capsys, "--board", "nano", "--gyro", "--sensors", "5", "--port", path)
    assert code == 2 and len(err) == 1 and "at most 4" in err[0]
    code, err = _run(capsys, "--gyro", "--hex", str(Path(__file__)), "--port", path)
    assert code == 2 and len(err) == 1 and "--gyro" in err[0]


def test_unknown_wiring_is_one_clear_line(capsys):
    code, err = _run(capsys, "--wiring", "star", "--port", "/dev/null")
    assert code == 2 and len(err) == 1 and "shared, per_sensor" in err[0]


def _vrig_on_a_pty(url: str):
    """The virtual rig behind a pseudo-terminal (``mousepose.vrig.pty``): a board on a tty
    path that answers as the firmware built from this checkout."""
    import subprocess
    import sys

    bridge = subprocess.Popen([sys.executable, "-m", "mousepose.vrig.pty", url],
                              stdout=subprocess.PIPE, text=True)
    return bridge, bridge.stdout.readline().strip()


def test_verify_reads_the_build_id_the_board_answers_and_refuses_another():
    """verify() (flash's last step) against the firmware built from this checkout, on a tty path
    (the bridge holds the pty open, so flash's own port check would call it busy)."""
    from mousepose.errors import UserError
    from mousepose.firmware.flash import verify
    from mousepose.firmware.images import source_build_id

    bridge, path = _vrig_on_a_pty("sim://still?rig=paper3&speed=live")
    try:
        got = verify(path, source_build_id())
        with pytest.raises(UserError) as exc:
            verify(path, source_build_id() ^ 1)
    finally:
        bridge.terminate()
        bridge.wait(timeout=30)

    assert got == source_build_id() != 0
    assert str(exc.value) == (f"uploaded, but {path} answers build 0x{got:08x}, not the image's "
                              f"0x{got ^ 1:08x}: flash again")


def test_a_board_that_does_not_answer_after_the_upload_is_one_clear_line(capsys, pty_port, tmp_path,
                                                                       monkeypatch):
    path, slave = pty_port
    os.close(slave)
    _fake_avrdude(tmp_path, monkeypatch, "exit 0")
    code, err = _run(capsys, "--port", path)

    assert code == 2 and len(err) == 1
    assert err[0].startswith(f"mousepose flash: uploaded, but {path} did not answer as the new firmware")
    assert "--no-verify" in err[0]
