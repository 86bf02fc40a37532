"""Daemon building blocks that need no device: clock sync, crash-safe capture, port errors."""

import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mousepose.io.capture import CaptureWriter
from mousepose.daemon.clock import DeviceClock
from mousepose.device.link import DeviceError, DeviceLink, PortError, open_port
from mousepose.errors import UserError
from mousepose.protocol import MarkKind, MsgType, decode_samples, encode_frame
from mousepose.protocol.samples import place_frames


def test_clock_recovers_offset_and_drift_from_delayed_arrivals():
    rng = np.random.default_rng(3)
    clock = DeviceClock(bucket_s=0.5, window_buckets=40)
    offset_s, drift = 1_700_000_000.25, 40e-6   # host = dev * (1 + drift) + offset
    t0_us = 2**32 - 3_000_000                    # wraps 3 s in
    for k in range(20_000):                      # 20 s at 1 kHz
        dev_us = t0_us + k * 1000
        host = dev_us * 1e-6 * (1 + drift) + offset_s + rng.exponential(0.002) + 0.0003
        got_us = clock.observe(dev_us % 2**32, host)
        assert got_us == dev_us                  # unwrapped across the 32-bit wrap
    true_host = dev_us * 1e-6 * (1 + drift) + offset_s
    assert abs(clock.host_time(dev_us) - true_host) < 0.001
    assert clock.drift_ppm == pytest.approx(40, abs=10)


def _sample(seq):
    return encode_frame(MsgType.SAMPLE, {"seq": seq, "t_us": seq * 1000, "sensors": [
        {"status": 3, "x_counts": seq, "y_counts": -seq, "quality": 40}]})


def test_capture_survives_sigkill_and_replays_to_the_last_write(tmp_path):
    path = tmp_path / "run.bin"
    child = textwrap.dedent(f"""
        import os, signal, sys
        from mousepose.io.capture import CaptureWriter
        from mousepose.protocol import MsgType, encode_frame
        w = CaptureWriter({str(path)!r}, fsync_every_s=None)
        for seq in range(500):
            frame = encode_frame(MsgType.SAMPLE, {{"seq": seq, "t_us": seq * 1000, "sensors": [
                {{"status": 3, "x_counts": seq, "y_counts": -seq, "quality": 40}}]}})
            w.write(frame[:10]); w.write(frame[10:])
        w.write(encode_frame(MsgType.SAMPLE, {{"seq": 500, "t_us": 0, "sensors": [
            {{"status": 3, "x_counts": 0, "y_counts": 0, "quality": 0}}]}})[:7])  # torn frame
        os.kill(os.getpid(), signal.SIGKILL)
    """)

    proc = subprocess.run([sys.executable, "-c", child], timeout=60)

    assert proc.returncode == -signal.SIGKILL
    batch = decode_samples(path.read_bytes())
    assert batch.seq.tolist() == list(range(500))
    assert batch.x_counts[:, 0].tolist() == list(range(500))


def test_capture_refuses_an_existing_file_and_appends_only_when_asked(tmp_path):
    path = tmp_path / "run.bin"
    with CaptureWriter(path) as w:
        w.write(_sample(0))
    with pytest.raises(UserError, match="capture file exists already"):
        CaptureWriter(path)
    with CaptureWriter(path, append=True) as w:
        w.write(_sample(1)[:5])       # a frame torn across two reads: the mark waits for it
        w.write(_sample(1)[5:])

    batch = decode_samples(path.read_bytes())
    assert batch.seq.tolist() == [0, 1]
    assert [(before, m["kind"]) for before, m in batch.marks] == [
        (0, MarkKind.SESSION), (1, MarkKind.APPEND)]
    assert place_frames(batch).session.tolist() == [0, 1]


def test_capture_of_a_run_that_received_nothing_is_not_left_behind(tmp_path):
    fresh, old = tmp_path / "fresh.bin", tmp_path / "old.bin"
    with CaptureWriter(old) as w:
        w.write(_sample(0))
    before = old.read_bytes()

    CaptureWriter(fresh).close(keep=False)
    w = CaptureWriter(old, append=True)
    w.write(_sample(1))
    w.close(keep=False)

    assert not fresh.exists()
    assert old.read_bytes() == before


def test_missing_port_is_one_clear_error():
    with pytest.raises(PortError, match="no such port: /dev/ttyMOUSEPOSE_NONE"):
        open_port("/dev/ttyMOUSEPOSE_NONE")


def test_unknown_url_scheme_is_one_clear_error():
    with pytest.raises(PortError, match="protocol 'nope' not known"):
        open_port("nope://x")


def test_handshake_with_something_that_is_not_a_device_fails_clearly():
    link = DeviceLink(open_port("loop://"))  # echoes our own commands back

    with pytest.raises(DeviceError, match="no INFO from the device"):
        link.handshake(timeout=0.6)


def test_handshake_refuses_a_device_of_another_major_version():
    from cobs import cobs

    from mousepose.protocol import build_body

    port = open_port("loop://")
    body = bytearray(build_body(MsgType.PING, {"tag": 1, "token": 0}))
    body[0] = 0x20  # a protocol 2.0 device (CRC no longer matters: major is checked after it)
    from mousepose.protocol import crc16
    body[-2:] = crc16(bytes(body[:-2])).to_bytes(2, "little")
    port.write(cobs.encode(bytes(body)) + b"\x00")
    link = DeviceLink(port)

    with pytest.raises(DeviceError, match=r"protocol version 2\.x; this host speaks 1\.x"):
        link.handshake(timeout=0.6)


def test_handshake_keeps_the_info_that_arrives_in_the_same_read_as_the_ack():
    """ACK and INFO in one USB packet: the INFO must not be lost (seen through a pty)."""
    info = {"fw_major": 1, "fw_minor": 0, "fw_patch": 0, "tick_hz": 1000, "frame_hz": 500,
            "cpi": 1000, "baud": 1000000, "wiring": 0, "reset_cause": 0, "build_id": 7,
            "sensors": [{"product_id1": 0x30, "product_id2": 0x70}]}
    port = open_port("loop://")
    port.write(encode_frame(MsgType.ACK, {"tag": 1, "cmd": MsgType.GET_INFO, "value": 0})
               + encode_frame(MsgType.INFO, info) + _sample(5))
    link = DeviceLink(port)

    got = link.handshake(timeout=1.5)

    assert got["frame_hz"] == 500 and got["build_id"] == 7
    assert [e.fields["seq"] for e in link.poll() if e.ok and e.type is MsgType.SAMPLE] == [5]
