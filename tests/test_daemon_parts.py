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


def _drive(clock, arrivals):
    """Feed (session_us, host_s) arrivals; stamp each read as the daemon does, in order."""
    stamps = []
    for t_us, host in arrivals:
        clock.observe(t_us, host)
        stamps.append(clock.stamp(t_us))
    return np.array(stamps)


OFFSET_S, DRIFT = 1_700_000_000.25, 40e-6   # host = dev * (1 + drift) + offset


def _true_host(t_us):
    return np.asarray(t_us) * 1e-6 * (1 + DRIFT) + OFFSET_S


def test_clock_recovers_offset_and_drift_from_delayed_arrivals():
    rng = np.random.default_rng(3)
    clock = DeviceClock(bucket_s=0.5, window_buckets=40)
    t = np.arange(20_000) * 1000 + 5_000_000                  # 20 s at 1 kHz
    host = _true_host(t) + rng.exponential(0.002, t.size) + 0.0003

    stamps = _drive(clock, zip(t.tolist(), host.tolist()))

    assert abs(stamps[-1] - _true_host(t[-1])) < 0.001
    assert clock.drift_ppm == pytest.approx(40, abs=10)
    assert clock.locked


def test_stamps_strictly_increase_through_a_start_up_backlog_and_then_track():
    rng = np.random.default_rng(4)
    clock = DeviceClock()
    t = np.arange(12_000) * 1000                              # 12 s at 1 kHz
    host = _true_host(t) + rng.exponential(0.001, t.size)
    host[:400] = _true_host(t[400])     # 0.4 s of frames queued before the host listened

    stamps = _drive(clock, zip(t.tolist(), host.tolist()))

    assert np.all(np.diff(stamps) > 0)
    # the backlog's 0.4 s bias is gone within the acquisition time; then stamps track
    settled = t >= 4_000_000
    assert np.abs(stamps[settled] - _true_host(t[settled])).max() < 0.003


def test_a_host_clock_step_is_followed_by_slewing_not_by_a_jump():
    clock = DeviceClock()
    t = np.arange(20_000) * 1000
    host = _true_host(t) + 0.0005
    host[t >= 10_000_000] += 0.5       # NTP steps the host clock by +0.5 s at 10 s

    stamps = _drive(clock, zip(t.tolist(), host.tolist()))

    # over every second after acquisition the stamps advance by 1 s (+ the drift) +- 1 ms of
    # slew at most (float64 resolves ~0.3 us at this epoch: per-read rates would be noise)
    k = np.flatnonzero(t >= 4_000_000)[:-1000]
    per_s = stamps[k + 1000] - stamps[k]
    assert np.all(np.abs(per_s - (1 + DRIFT)) < 1e-3 + 1e-5)
    assert np.all(np.diff(stamps) > 0)
    assert abs(stamps[-1] - (_true_host(t[-1]) + 0.5)) < 0.5   # on its way to the new clock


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
            "sensors": [{"product_id1": 0x30, "product_id2": 0x70}], "board": 1}
    port = open_port("loop://")
    port.write(encode_frame(MsgType.ACK, {"tag": 1, "cmd": MsgType.GET_INFO, "value": 0})
               + encode_frame(MsgType.INFO, info) + _sample(5))
    link = DeviceLink(port)

    got = link.handshake(timeout=1.5)

    assert got["frame_hz"] == 500 and got["build_id"] == 7
    assert [e.fields["seq"] for e in link.poll() if e.ok and e.type is MsgType.SAMPLE] == [5]


def test_gap_log_says_the_first_gap_then_sums_the_rest_every_ten_seconds():
    from mousepose.daemon.loop import GapLog

    lines = []
    g = GapLog(lines.append, every_s=10.0)
    g.flush(0.5)
    assert lines == []
    for t in np.arange(1.0, 25.0, 0.1):     # a gap every 0.1 s of session time
        g.note(1, float(t))
        g.flush(float(t))
    assert "gap bridged at t=1.000 s" in lines[0]
    # then one summary per 10 s, counting every gap since the line before
    assert len(lines) == 3 and "100 more in the last 10 s" in lines[1]
    assert "100 more" in lines[2]


def test_step_follows_the_publish_rate_when_live_and_never_overfills_the_port():
    from mousepose.daemon.options import RunOptions, step_period_ms
    from mousepose.io.rigfile import load_rig

    opts = RunOptions(port="x", rig=load_rig("paper3"))
    assert step_period_ms(opts, live=True, n=3, frame_hz=1000) == pytest.approx(20.0)
    opts.publish_hz = 100
    assert step_period_ms(opts, live=True, n=3, frame_hz=1000) == pytest.approx(10.0)
    # files only: as long as 2 KB of SAMPLEs (13 + 10 n bytes each, spec S9) take to arrive
    assert step_period_ms(opts, live=False, n=3, frame_hz=1000) == pytest.approx(2048 / 43)
    assert step_period_ms(opts, live=False, n=1, frame_hz=1000) == pytest.approx(2048 / 23)
    assert step_period_ms(opts, live=False, n=8, frame_hz=100) == pytest.approx(100.0)
    for n, hz in [(n, hz) for n in range(1, 9) for hz in (100, 500, 1000, 4000)]:
        for live in (True, False):
            for pub in (1, 10, 50, 400):
                opts.publish_hz = pub
                ms = step_period_ms(opts, live, n, hz)
                assert 5.0 <= ms <= 100.0
                assert ms == 5.0 or (13 + 10 * n) * hz * ms / 1000 <= 2048 + 1e-9
                if live:
                    assert ms <= max(1000 / pub, 5.0)


def test_sample_runs_give_the_daemon_exactly_what_frame_by_frame_decoding_gives(tmp_path):
    """The daemon takes consecutive SAMPLEs as arrays (``feed_runs``); on a stream with lost
    frames, damage, a duplicate and a wrap of the device clock the estimate, the files and
    the counts are those of the frame-by-frame path."""
    import random

    from mousepose import kinesim
    from mousepose.bench.pose import synth_capture
    from mousepose.daemon.loop import Daemon
    from mousepose.daemon.options import RunOptions
    from mousepose.daemon.outputs import Outputs
    from mousepose.io.rigfile import load_rig
    from mousepose.protocol import SampleRun, StreamDecoder

    rig = load_rig("paper3")
    run = kinesim.simulate(rig, kinesim.make("random", duration_s=3), seed=2)
    run.t_us[:] += (1 << 32) - 1_500_000          # the device clock wraps 1.5 s in
    frames = [f + b"\x00" for f in synth_capture(run).split(b"\x00")[:-1]]
    rnd = random.Random(3)
    wire = bytearray()
    for k, f in enumerate(frames):
        if k % 97 == 50:
            continue                               # lost
        if k % 211 == 7:
            wire += f                              # duplicated
        if k % 173 == 90:
            f = bytearray(f)
            f[rnd.randrange(len(f) - 1)] ^= 0x10   # damaged
        wire += f
    cuts = sorted(rnd.sample(range(1, len(wire)), len(wire) // 900)) + [len(wire)]

    def daemon_over(runs: bool):
        out = tmp_path / ("runs" if runs else "frames")
        opts = RunOptions(port="x", rig=rig, capture=None, tum=out / "pose.tum", bag=out / "bag")
        d = Daemon(opts, log=lambda s: None)
        d.outputs = Outputs(opts)
        dec, last, n_runs = StreamDecoder(), 0, 0
        for k, cut in enumerate(cuts):
            events = dec.feed_runs(wire[last:cut]) if runs else dec.feed(wire[last:cut])
            n_runs += sum(isinstance(e, SampleRun) for e in events)
            d._handle(events, 1_700_000_000.0 + k * 0.02, 50.0 + k * 0.02)
            d._step(force=True)
            last = cut
        d.outputs.close()
        s = d.stats
        return (n_runs, (out / "pose.tum").read_text(),
                (s.frames, s.crc_errors, s.other_errors, s.frames_lost, s.gaps_bridged),
                d.clock.offset_s(3.0), [str(t) for t in s.transitions])

    frames_path, runs_path = daemon_over(False), daemon_over(True)

    assert frames_path[0] == 0 and runs_path[0] > len(cuts) // 2
    assert runs_path[1:] == frames_path[1:]
    assert frames_path[2][3] > 0 and frames_path[2][1] > 0   # the stream had losses and damage


def test_odometry_sums_are_the_same_in_c_and_numpy():
    """``Odometry``'s pose and twist covariance sums (held reads infinite, still reads zero)
    from the C kernel and from numpy."""
    from mousepose.daemon.outputs import Odometry
    from mousepose.pose import Estimate, _c

    rng = np.random.default_rng(7)
    F = 60
    a = rng.normal(size=(F, 3, 3))
    cov = a @ a.transpose(0, 2, 1)
    cov[[5, 40]] = np.inf
    est = Estimate(t_us=np.arange(F) * 1000, twists=rng.normal(size=(F, 3)),
                   xy_mm=rng.normal(size=(F, 2)), yaw_rad=np.cumsum(rng.normal(size=F)),
                   sensor_state=np.zeros((F, 3), np.uint8), flags=np.zeros(F, np.uint8),
                   twist_cov=cov, residual_mm=np.zeros((F, 3)), n_used=np.full(F, 3))
    still = rng.random(F) < 0.2
    assert _c.kernel is not None
    out = []
    for kernel in (_c.kernel, None):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(_c, "kernel", kernel)
            odo = Odometry()
            rows = odo.rows(est, est.t_us, still, [3, 20, 59]) + odo.rows(est, est.t_us + F * 1000,
                                                                        still, [10])
        out.append((rows, odo.pose_cov))
    (c_rows, c_pose), (np_rows, np_pose) = out
    np.testing.assert_allclose(c_pose, np_pose, rtol=1e-12)
    for r, s in zip(c_rows, np_rows):
        np.testing.assert_allclose(r.pose_cov, s.pose_cov, rtol=1e-12)
        np.testing.assert_allclose(r.twist_cov, s.twist_cov, rtol=1e-12)
