"""Bags split into files of bounded length, each closed with its summary and footer; a cut
last file streams (eval --bag, bag info) without recovery; recover on a full disk changes
nothing and says what it needs; the TUM never ends in part of a row (issue 28 items 3, 4)."""

import json
import os
import resource
import shutil
import struct
import signal
import sys

import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.storage_mcap import McapReader

from mousepose.cli import main
from mousepose.io.tum import TumAppender, read_tum
from mousepose.ros2 import bag, convert

T0_NS = 1_700_000_000_000_000_000    # host stamps; session time starts at 0


def _odom(k, rate_hz=50.0):
    return convert.OdomSample(
        stamp_ns=T0_NS + k * int(1e9 / rate_hz), x_m=0.001 * k, y_m=0.0, yaw_rad=0.0,
        vx_mps=0.05, wz_radps=0.0, pose_cov=np.eye(3) * 1e-6, twist_cov=np.eye(3) * 1e-6)


def _write_bag(path, seconds=100.0, split_s=30.0, rate_hz=50.0, **writer):
    """/tf_static once, /odom at rate_hz for ``seconds``; publish_time = session time."""
    with bag.BagWriter(path, split_s=split_s, **writer) as w:
        w.write("/tf_static", T0_NS, convert.static_tf(T0_NS, [(0.1, 0.0, 0.0)]), session_ns=0)
        for k in range(int(seconds * rate_hz)):
            s = _odom(k, rate_hz)
            w.write("/odom", s.stamp_ns, convert.odometry(s), session_ns=k * int(1e9 / rate_hz))
    return int(seconds * rate_hz)


@pytest.fixture(scope="module")
def split_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("split") / "bag"
    return path, _write_bag(path)


def test_a_bag_is_split_into_closed_files_each_with_its_static_tf(split_bag):
    path, n = split_bag
    files = bag.bag_files(path)
    assert [f.name for f in files] == ["bag_0.mcap", "bag_1.mcap", "bag_2.mcap", "bag_3.mcap"]
    for f in files:
        assert f.read_bytes().endswith(bag.MCAP_MAGIC)
        r = McapReader(f)          # the seeking reader: summary and chunk indexes
        r.open()
        stamps = [t for _, t, _ in r.messages(r.connections)]
        topics = {c.topic for c in r.connections if c.msgcount}
        r.close()
        assert "/tf_static" in topics
        odom = [t for t in stamps if t > T0_NS]
        assert max(odom) - min(odom) < 30e9       # at most split_s of stamps each
        with open(f, "rb") as fh:                 # and the mcap project's own seeking reader
            official = [m.log_time for _, _, m in SeekingReader(fh).iter_messages()]
        assert official == stamps
    with Reader(path) as r:                       # metadata.yaml lists every file
        assert r.message_count == n + len(files)


def test_a_cut_last_file_streams_in_eval_and_bag_info_without_recover(split_bag, tmp_path, capsys):
    path, n = split_bag
    last = bag.bag_files(path)[-1]
    data = last.read_bytes()
    intact = McapReader(last)
    intact.open()
    chunks = [(c.chunk_start_offset + c.chunk_length, c.channel_count) for c in intact.chunks]
    intact.close()
    ODOM = 1                    # channel ids follow ROS_TYPES: /odom, /tf, /tf_static, ...
    before = n - sum(cc.get(ODOM, 0) for _, cc in chunks)   # /odom in the earlier files
    rng = np.random.default_rng(28)
    gt = tmp_path / "gt.tum"
    k = np.arange(n)
    from mousepose.io.tum import write_tum
    write_tum(gt, k * 0.02, np.column_stack([k * 1.0, k * 0.0]), k * 0.0)   # session time
    for cut in sorted(rng.integers(chunks[0][0], len(data) - 1, 4)):
        cut_bag = tmp_path / f"cut{cut}" / "bag"
        shutil.copytree(path, cut_bag)
        (cut_bag / last.name).write_bytes(data[:cut])
        want_odom = before + sum(cc.get(ODOM, 0) for end, cc in chunks if end <= cut)

        odo = bag.read_odometry(cut_bag)
        assert len(odo.t_s) == want_odom and odo.cut == [last.name]
        with open(cut_bag / last.name, "rb") as fh:   # the mcap project's streaming reader
            got = 0
            try:
                for _, channel, _ in NonSeekingReader(fh, validate_crcs=True).iter_messages(
                        log_time_order=False):   # as read: a sort would read to the end first
                    got += channel.topic == "/odom"
            except (McapError, struct.error):  # at the cut, after the complete chunks: mcap
                pass                               # 1.6 raises either, by where the cut falls
        assert got == want_odom - before
        assert np.allclose(odo.session_s, k[:want_odom] * 0.02, rtol=0, atol=1e-9)
        assert main(["bag", "info", str(cut_bag)]) == 0
        assert "cut at byte" in capsys.readouterr().out
        # eval compares the bag on the TUM's clock (session time), the cut file read as it is
        assert main(["eval", "--bag", str(cut_bag), str(gt), "--allow-partial", "--json"]) == 0
        out, err = capsys.readouterr()
        assert json.loads(out)["ate_mm"] < 1e-9 and json.loads(out)["n"] == want_odom
        assert "was cut (a crash)" in err and "session time" in err

        assert main(["bag", "recover", str(cut_bag)]) == 0
        capsys.readouterr()
        with Reader(cut_bag) as r:
            assert r.message_count == sum(1 for _ in r.messages())
            assert sum(1 for c, _, _ in r.messages() if c.topic == "/odom") == want_odom
        r = McapReader(cut_bag / last.name)
        r.open()
        assert sum(1 for _ in r.messages(r.connections)) >= 1
        r.close()
        assert bag.read_odometry(cut_bag).cut == []
        assert sorted(p.name for p in cut_bag.iterdir() if not p.name.endswith(".mcap")) == ["metadata.yaml"]


def test_flush_puts_every_message_written_before_it_on_disk(tmp_path):
    """What a SIGKILL keeps: the file as the kernel has it after each flush, read by a second
    reader while the writer is open."""
    path = tmp_path / "bag"
    w = bag.BagWriter(path, flush_s=1e9)      # only explicit flushes
    for k in range(1, 60):
        s = _odom(k)
        w.write("/odom", s.stamp_ns, convert.odometry(s), session_ns=k)
        if k % 7 == 0:
            w.flush()
            assert len(bag.read_odometry(path).t_s) == k
    w.close()
    assert len(bag.read_odometry(path).t_s) == 59


def test_an_empty_bag_or_tum_left_by_a_startup_kill_is_taken_over(tmp_path):
    from mousepose.daemon.outputs import refuse_existing
    from mousepose.errors import UserError

    b = tmp_path / "bag"
    w = bag.BagWriter(b)          # opened, never written, never closed: a kill at start-up
    w._writer.storage.bio.flush()
    (tmp_path / "pose.tum").write_bytes(b"")
    refuse_existing(tmp_path / "pose.tum", b)
    assert not b.exists()
    (tmp_path / "pose.tum").write_text("0 0 0 0 0 0 0 1\n")
    with pytest.raises(UserError, match="trajectory file exists already"):
        refuse_existing(tmp_path / "pose.tum", None)
    _write_bag(b, seconds=1.0)
    with pytest.raises(UserError, match="bag directory exists already"):
        refuse_existing(None, b)
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("a user's file")
    with pytest.raises(UserError):
        refuse_existing(None, other)          # never removes what a bag writer did not write


def _child_tum_on_a_full_file_limit(path, limit):
    """In a child: RLIMIT_FSIZE (the kernel's short write, then EFBIG: a full disk as a
    writer sees it), rows appended in batches until one fails."""
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
            tum = TumAppender(path)
            k = 0
            try:
                while True:
                    t = np.arange(k, k + 37) * 1e-3
                    tum.write(t, np.column_stack([t * 1e3, t]), t * 0.1)
                    k += 37
            except OSError:
                code = 0
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


@pytest.mark.parametrize("limit", [4096, 24 * 1024 + 17, 100_003])
def test_a_full_disk_leaves_only_whole_tum_rows(tmp_path, limit, capsys):
    path = tmp_path / "pose.tum"
    assert _child_tum_on_a_full_file_limit(path, limit) == 0
    data = path.read_bytes()
    assert 0 < len(data) <= limit and data.endswith(b"\n")
    rows = data.count(b"\n")
    assert rows % 37 == 0                      # whole batches: a row, or nothing
    assert len(read_tum(path).t_s) == rows


def test_eval_names_a_row_it_skips(tmp_path, capsys):
    k = np.arange(100)
    from mousepose.io.tum import format_rows
    text = format_rows(k * 0.01, np.column_stack([k * 1.0, k * 0.0]), k * 0.0)
    (tmp_path / "gt.tum").write_text(text)
    (tmp_path / "torn.tum").write_text(text[:-20])
    assert main(["eval", str(tmp_path / "torn.tum"), str(tmp_path / "gt.tum")]) == 0
    err = capsys.readouterr().err
    assert "torn.tum:100: skipped: a row cut short" in err


def test_recover_on_a_full_disk_changes_nothing_and_says_what_it_needs(tmpfs, capsys):
    small_disk = tmpfs("2m")
    path = small_disk / "bag"
    # a chunk closed after every message (the writer flushes by wall time: a fast loop could
    # put all 1000 into one chunk, and cutting it would leave nothing to recover)
    _write_bag(path, seconds=20.0, split_s=30.0, flush_s=0.0)
    f = bag.bag_files(path)[-1]
    data = f.read_bytes()
    f.write_bytes(data[:len(data) * 2 // 3])
    before = {p.name: p.read_bytes() for p in path.iterdir()}
    fd = os.open(small_disk / "filler", os.O_WRONLY | os.O_CREAT)    # the disk full
    try:
        while os.write(fd, b"\0" * 4096):
            pass
    except OSError:
        pass
    finally:
        os.close(fd)
    assert main(["bag", "recover", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "bytes free" in err
    assert {p.name: p.read_bytes() for p in path.iterdir()} == before     # nothing left behind
    os.unlink(small_disk / "filler")
    assert main(["bag", "recover", str(path)]) == 0
    with Reader(path) as r:
        assert r.message_count > 0


def test_an_empty_capture_is_taken_over_and_append_wants_a_capture(tmp_path):
    from mousepose.errors import UserError
    from mousepose.io.capture import CaptureWriter

    cap = tmp_path / "capture.bin"
    cap.write_bytes(b"")                       # a run killed before its first byte
    with CaptureWriter(cap) as w:
        w.write(b"\x01\x02\x00")
    data = cap.read_bytes()
    assert data.endswith(b"\x01\x02\x00") and data.startswith(b"\x00")   # its SESSION mark
    with pytest.raises(UserError, match="exists already"):
        CaptureWriter(cap)
    with CaptureWriter(cap, append=True) as w:      # a capture: a session is added
        w.write(b"\x03\x00")
    assert cap.read_bytes().startswith(data) and cap.read_bytes().endswith(b"\x03\x00")
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"\xff" * 100)
    with pytest.raises(UserError, match="not a mousepose capture"):
        CaptureWriter(junk, append=True)
    assert junk.read_bytes() == b"\xff" * 100


def test_append_refuses_a_capture_of_another_sensor_count(tmp_path):
    # S11.3: one n a capture (a reader takes its first SAMPLE's n and skips the others, so a
    # session of another n appended would replay as nothing); the daemon passes its rig's n
    from mousepose.errors import UserError
    from mousepose.io.capture import CaptureWriter
    from mousepose.protocol import ST_OK, MsgType, encode_frame

    def sample(n):
        return encode_frame(MsgType.SAMPLE, {"seq": 0, "t_us": 327_000, "sensors": [
            {"status": ST_OK, "x_counts": 0, "y_counts": 0, "quality": 30}] * n})
    cap = tmp_path / "capture.bin"
    with CaptureWriter(cap, n_sensors=3) as w:
        w.write(b"\x00" + sample(3))
    data = cap.read_bytes()
    with pytest.raises(UserError, match="holds SAMPLEs of 3 sensors and this rig has 2: a "
                                        "capture holds one rig"):
        CaptureWriter(cap, append=True, n_sensors=2)
    assert cap.read_bytes() == data
    with CaptureWriter(cap, append=True, n_sensors=3) as w:
        w.write(sample(3))
    assert cap.read_bytes().startswith(data) and len(cap.read_bytes()) > len(data)
    # the first SAMPLE past the first read (64 KiB) behind line noise: still found, in the
    # same pass that saw the MARK; a MARK past the head (256 bytes) is no capture's beginning
    late = tmp_path / "late.bin"
    late.write_bytes(data[:data.index(b"\x00", 1) + 1] + b"\xff\x01\x00" * 30_000 + b"\x00" + sample(3))
    with pytest.raises(UserError, match="holds SAMPLEs of 3 sensors and this rig has 2"):
        CaptureWriter(late, append=True, n_sensors=2)
    padded = tmp_path / "padded.bin"
    padded.write_bytes(b"\x00" * 256 + data)
    with pytest.raises(UserError, match="not a mousepose capture"):
        CaptureWriter(padded, append=True, n_sensors=3)
