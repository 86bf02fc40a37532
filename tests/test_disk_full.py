"""A full disk: one line, a non-zero exit, nothing that looks like a result, and what was
already safe kept (a small tmpfs; mounting one needs root, else these are skipped)."""

import subprocess
import sys

import pytest
from rosbags.rosbag2 import Reader

from mousepose.cli import main
from mousepose.io.tum import read_tum
from mousepose.protocol import decode_samples


@pytest.fixture
def small_disk(tmpfs):
    """A 160 KiB tmpfs (a few runs of a daemon's outputs do not fit)."""
    return tmpfs("160k")


def _fill(disk, leave_bytes=0):
    """Fill the disk, leaving about ``leave_bytes`` free."""
    with open(disk / "filler", "wb", buffering=0) as fh:
        try:
            while True:
                fh.write(b"\0" * 4096)
        except OSError:
            pass
    if leave_bytes:
        size = (disk / "filler").stat().st_size
        with open(disk / "filler", "r+b") as fh:
            fh.truncate(max(0, size - leave_bytes))


def _one_line(err):
    assert "Traceback" not in err
    assert err.count("\n") == 1, err
    return err


def test_file_commands_on_a_full_disk_leave_no_partial_files(small_disk, tmp_path, capsys):
    csv, gt = tmp_path / "run.csv", tmp_path / "gt.tum"
    assert main(["simulate", "straight", "--rig", "paper3", "--raw-csv", str(csv),
                 "--tum", str(gt)]) == 0
    _fill(small_disk, leave_bytes=8192)      # room for a little, not for a trajectory
    capsys.readouterr()

    cases = [
        ["replay", "--rig", "paper3", "--raw-csv", str(csv), "--tum", str(small_disk / "r.tum"),
         "--sensor-log", str(small_disk / "h.csv")],
        ["simulate", "straight", "--rig", "paper3", "--raw-csv", str(small_disk / "s.csv"),
         "--tum", str(small_disk / "s.tum")],
    ]
    for argv in cases:
        assert main(argv) == 2, argv
        assert "No space left on device" in _one_line(capsys.readouterr().err)
        assert sorted(p.name for p in small_disk.iterdir()) == ["filler"]

    _fill(small_disk)                        # nothing at all fits now
    assert main(["urdf", "--rig", "paper3", "-o", str(small_disk / "r.urdf")]) == 2
    _one_line(capsys.readouterr().err)
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler"]


def test_decode_to_a_full_stdout_is_one_line(tmp_path):
    cap = tmp_path / "c.bin"
    from mousepose.protocol import MsgType, encode_frame
    cap.write_bytes(b"".join(encode_frame(MsgType.SAMPLE, {"seq": k, "t_us": k * 1000, "sensors": [
        {"status": 1, "x_counts": k, "y_counts": 0, "quality": 0}]}) for k in range(5000)))
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "mousepose", "decode", str(cap)],
                              stdout=full, stderr=subprocess.PIPE, text=True, timeout=60)
    assert proc.returncode == 1
    assert "No space left on device" in _one_line(proc.stderr)


def test_run_on_a_full_disk_stops_with_one_line_and_keeps_what_is_safe(small_disk):
    out = small_disk / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "mousepose", "run", "--port",
         "sim://inverted_l?rig=paper3&speed=fast&end=close", "--rig", "paper3", "--out", str(out),
         "--no-reconnect", "--quiet"], capture_output=True, text=True, timeout=300)

    assert proc.returncode == 1
    assert "cannot write the outputs" in _one_line(proc.stderr)
    # the capture holds frames and decodes; the TUM reads up to its last whole row
    assert len(decode_samples((out / "capture.bin").read_bytes())) > 0
    assert len(read_tum(out / "pose.tum").t_s) > 0
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]   # no half-written files
    # the bag: recoverable up to its last flush (done where there is room)
    bag = small_disk.parent / "bag"
    subprocess.run(["cp", "-r", str(out / "bag"), str(bag)], check=True)
    assert main(["bag", "recover", str(bag)]) == 0
    with Reader(bag) as r:
        assert len(r.connections) == 4
