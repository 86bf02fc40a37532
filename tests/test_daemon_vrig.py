"""`mousepose run` end to end against the virtual rig: the real firmware in simavr, emulated
sensors, the real protocol, through the sim:// pySerial URL (fast mode: as fast as simavr runs).
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from killed_daemon import run_then_sigkill
from mousepose.cli import main
from mousepose.daemon import Daemon, RunOptions
from mousepose.daemon.health import Health
from mousepose.pose.metrics import evaluate
from mousepose.protocol import decode_samples
from mousepose.io.rigfile import load_rig
from mousepose.ros2 import bag
from mousepose.io.tum import read_tum

RIG = load_rig("paper3")


def _run(tmp_path, url_params: str, trajectory="inverted_l", speed="fast", **opts):
    gt = tmp_path / "gt.tum"
    url = f"sim://{trajectory}?rig=paper3&speed={speed}&gt={gt}&{url_params}"
    logs = []
    # a loaded machine must not turn a slow patch into a lost link
    opts.setdefault("link_timeout_s", 10.0)
    d = Daemon(RunOptions(port=url, rig=RIG, capture=tmp_path / "capture.bin",
                          tum=tmp_path / "pose.tum", **opts), log=logs.append)
    stats = d.run()
    return d, stats, logs, read_tum(tmp_path / "pose.tum"), read_tum(gt)


def _ate(est, gt):
    return evaluate(est.t_s, est.xy_mm, est.yaw_rad, gt.t_s, gt.xy_mm, gt.yaw_rad).ate_mm


def _max_jump_mm(est):
    return float(np.max(np.linalg.norm(np.diff(est.xy_mm, axis=0), axis=1)))


def test_pose_matches_ground_truth_and_every_output_is_readable(tmp_path):
    d, stats, logs, est, gt = _run(tmp_path, "end=close", bag=tmp_path / "bag",
                                   reconnect=False)

    assert stats.crc_errors == 0 and stats.frames_lost == 0
    assert _ate(est, gt) < 5.0
    assert np.linalg.norm(est.xy_mm[-1] - [300.0, -300.0]) < 10.0
    # the capture replays to the frames the daemon saw
    assert len(decode_samples((tmp_path / "capture.bin").read_bytes())) == stats.frames
    with Reader(tmp_path / "bag") as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        store = bag.typestore()
        last = None
        for conn, _, raw in r.messages():
            if conn.topic == "/odom":
                last = store.deserialize_cdr(raw, conn.msgtype)
    assert counts["/odom"] > 100 and counts["/tf_static"] == 1 and counts["/diagnostics"] >= 1
    assert last.pose.pose.position.x == pytest.approx(0.3, abs=0.01)
    assert last.pose.covariance[0] > 0


def test_device_reboot_mid_run_keeps_the_pose_without_a_jump(tmp_path):
    d, stats, logs, est, gt = _run(tmp_path, "end=close&reboot_at=1.5&length_mm=500",
                                   trajectory="straight", reconnect=False)

    assert stats.reboots == 1
    assert any("device rebooted" in line for line in logs)
    # the boot window is said to be unobserved: once, in the log and in /diagnostics' link entry
    assert stats.unobserved == 1 and 0 < stats.unobserved_s < 1.0
    assert sum("unobserved:" in line for line in logs) == 1
    assert float(d._link_values()["unobserved_s"]) == pytest.approx(stats.unobserved_s, abs=1e-3)
    assert _max_jump_mm(est) < 2.0            # no jump across the reboot
    assert np.all(np.diff(est.t_s) > 0)       # session time stays monotonic
    # an MCU-only reset: the chips keep the motion through the boot and the new boot's first
    # SAMPLE carries it, so nothing is lost (a 1 s boot at the 150 mm/s peak would be 150 mm)
    assert abs(gt.xy_mm[-1, 0] - est.xy_mm[-1, 0]) < 2.0
    assert abs(est.xy_mm[-1, 1]) < 3.0 and abs(est.yaw_rad[-1]) < np.radians(0.5)


def test_link_outage_reconnects_and_cumulative_counts_bridge_it(tmp_path):
    # live: the outage passes in real time while nobody reads (6 s of trajectory); the rig
    # streams on after the trajectory (end=still), so stop after a known frame count. The
    # outage makes the port raise, which is how the daemon notices it: the silence timeout
    # stays at the suite's 10 s, so a loaded machine cannot add a reconnect of its own.
    d, stats, logs, est, gt = _run(tmp_path, "outage=2.0-2.6&session=outage-test",
                                   speed="live", reconnect=True, max_frames=5_000)

    assert stats.reconnects == 1 and stats.reboots == 0
    assert any("link lost" in line for line in logs)
    assert stats.frames_lost > 400             # ~600 frames sent while nobody listened
    # the device kept counting while nobody listened: no motion lost, no time shift. The jump
    # across the gap is the motion of the time nobody listened (outage + reconnect, which a
    # loaded machine lengthens): at most the trajectory's 150 mm/s peak over that time.
    k = int(np.argmax(np.linalg.norm(np.diff(est.xy_mm, axis=0), axis=1)))
    gap_s = est.t_s[k + 1] - est.t_s[k]
    assert gap_s > 0.5 and _max_jump_mm(est) <= 150.0 * gap_s * 1.05
    assert _ate(est, gt) < 5.0


def test_sensor_unplugged_mid_run_goes_missing_then_recovers(tmp_path):
    d, stats, logs, est, gt = _run(tmp_path, "end=close&fault=1:unplugged:1.5-3.0",
                                   reconnect=False)

    trs = [(t.sensor, t.new) for t in stats.transitions if t.sensor == 1]
    assert (1, Health.MISSING) in trs
    assert trs.index((1, Health.MISSING)) < len(trs) - 1       # and it came back
    assert d.health.states[1] is not Health.MISSING
    assert _ate(est, gt) < 10.0


def test_line_noise_costs_frames_not_motion(tmp_path):
    d, stats, logs, est, gt = _run(tmp_path, "end=close&flip=2e-4&drop=1e-4&seed=3",
                                   reconnect=False)

    assert stats.crc_errors + stats.other_errors > 0
    assert stats.frames_lost > 0
    assert _ate(est, gt) < 5.0


def test_sigkill_mid_run_leaves_a_capture_that_replays(tmp_path):
    out = tmp_path / "out"
    capture = out / "capture.bin"
    code = run_then_sigkill(out, "sim://random?rig=paper3&speed=live&duration_s=30",
                            lambda: capture.exists() and capture.stat().st_size > 40_000)

    assert code == -signal.SIGKILL
    replay = subprocess.run([sys.executable, "-m", "mousepose", "replay", "--rig", "paper3",
                             "--capture", str(capture), "--tum", str(tmp_path / "r.tum")],
                            capture_output=True, text=True, timeout=120)
    assert replay.returncode == 0, replay.stderr
    assert len(read_tum(tmp_path / "r.tum").t_s) > 900


def test_odometry_reaches_a_second_process_over_loopback_dds(tmp_path):
    domain = 100 + os.getpid() % 100   # own domain: concurrent test runs do not mix
    echo = subprocess.Popen([sys.executable, "-m", "mousepose.ros2.echo", "--topic", "/odom",
                             "--topic", "/diagnostics", "--count", "40", "--domain-id", str(domain),
                             "--timeout", "90"], stdout=subprocess.PIPE, text=True)
    try:
        assert json.loads(echo.stdout.readline()) == {"ready": True}
        run = subprocess.run(
            [sys.executable, "-m", "mousepose", "run", "--port",
             "sim://straight?rig=paper3&speed=live&length_mm=300&end=close", "--rig", "paper3",
             "--ros2", "--domain-id", str(domain), "--publish-rate", "20", "--no-reconnect",
             "--quiet", "--stamp", "device"], capture_output=True, text=True, timeout=120)
        out, _ = echo.communicate(timeout=60)
    finally:
        if echo.poll() is None:
            echo.kill()

    assert run.returncode == 0, run.stderr
    msgs = [json.loads(line) for line in out.splitlines()]
    odom = [m["msg"] for m in msgs if m["topic"] == "/odom"]
    diag = [m["msg"] for m in msgs if m["topic"] == "/diagnostics"]
    assert len(odom) >= 30 and diag
    assert {o["header"]["frame_id"] for o in odom} == {"odom"}
    assert {o["child_frame_id"] for o in odom} == {"base_link"}
    xs = [o["pose"]["pose"]["position"]["x"] for o in odom]
    assert np.all(np.diff(xs) > -1e-4) and xs[-1] > 0.05       # moving forward
    stamps = np.array([o["header"]["stamp"]["sec"] + o["header"]["stamp"]["nanosec"] * 1e-9
                       for o in odom])
    # decimated to --publish-rate (20 Hz) in device time (--stamp device): 50 ms apart exactly
    # (host stamps slew while they acquire the clock; their monotonicity is tested below)
    assert np.median(np.diff(stamps)) == pytest.approx(0.05, abs=1e-6)
    assert np.all(np.diff(stamps) > 0)                        # never back, never equal
    diag_stamps = [d["header"]["stamp"]["sec"] + d["header"]["stamp"]["nanosec"] * 1e-9 for d in diag]
    assert np.all(np.diff(diag_stamps) > 0)
    assert [s["name"] for s in diag[0]["status"]] == [
        *(f"mousepose: sensor {i}" for i in range(3)), "mousepose: link", "mousepose: clock"]


def _bag_messages(path):
    out = {}
    with Reader(path) as r:
        store = bag.typestore()
        for conn, t, raw in r.messages():
            out.setdefault(conn.topic, []).append((t, store.deserialize_cdr(raw, conn.msgtype)))
    return out


def _stamp_s(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_stamps_increase_on_every_topic_across_a_reboot_and_an_outage(tmp_path):
    d, stats, logs, est, gt = _run(
        tmp_path, "reboot_at=1.0&outage=2.0-2.4&session=stamps-test",
        trajectory="random", speed="live", bag=tmp_path / "bag", reconnect=True,
        max_frames=3_500)

    assert stats.reboots == 1 and stats.reconnects == 1
    got = _bag_messages(tmp_path / "bag")
    for topic in ("/odom", "/tf", "/diagnostics"):
        stamps = np.array([_stamp_s(m) if topic != "/tf" else _stamp_s(m.transforms[0])
                           for _, m in got[topic]])
        assert len(stamps) >= 3 and np.all(np.diff(stamps) > 0), topic


def test_frames_and_topics_are_renamed_and_tf_can_be_left_to_an_ekf(tmp_path):
    gt = tmp_path / "gt.tum"
    code = main(["run", "--port", f"sim://straight?rig=paper3&speed=fast&length_mm=300&end=close&gt={gt}",
                 "--rig", "paper3", "--bag", str(tmp_path / "bag"), "--no-reconnect", "--quiet",
                 "--no-tf", "--frame-id", "world", "--child-frame-id", "robot",
                 "--sensor-frame-prefix", "optical_", "--namespace", "r1", "--stamp", "device"])

    assert code == 0
    got = _bag_messages(tmp_path / "bag")
    assert set(got) == {"/r1/odom", "/tf_static", "/diagnostics"}      # no /tf
    odom = [m for _, m in got["/r1/odom"]]
    assert {(m.header.frame_id, m.child_frame_id) for m in odom} == {("world", "robot")}
    static = got["/tf_static"][0][1].transforms
    assert [(t.header.frame_id, t.child_frame_id) for t in static] == [
        ("robot", f"optical_{i}") for i in range(3)]
    # the twist is the motion over each publish interval (device stamps: ground-truth time)
    truth = read_tum(gt)
    t = np.array([_stamp_s(m) for m in odom])
    vx = np.array([m.twist.twist.linear.x for m in odom])
    x_gt = np.interp(t, truth.t_s, truth.xy_mm[:, 0]) * 1e-3
    v_gt = np.diff(x_gt) / np.diff(t)
    moving = v_gt > 0.02
    assert moving.sum() > 20
    assert np.abs(vx[1:][moving] - v_gt[moving]).max() < 0.01     # m/s, within the noise model


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_cleanly_and_every_file_is_complete(tmp_path, sig):
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "mousepose", "run", "--port",
                             "sim://random?rig=paper3&speed=live&duration_s=30", "--rig",
                             "paper3", "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        capture = out / "capture.bin"
        for _ in range(600):   # bounded wait for ~1 s of frames
            if capture.exists() and capture.stat().st_size > 40_000:
                break
            time.sleep(0.1)
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()

    assert proc.returncode == 0, stderr
    assert "stopped:" in stdout and "Traceback" not in stderr
    frames = len(decode_samples(capture.read_bytes()))
    rows = len(read_tum(out / "pose.tum").t_s)
    assert rows >= frames - 1          # every frame has its pose written (the baseline's too)
    with Reader(out / "bag") as r:     # the bag was closed properly (metadata written)
        assert r.message_count > 0


class _LineBackAfterTheLastTry:
    """The rig's line, cut until our third GET_INFO went out and for 3000 bytes after it
    (its ACK and INFO are lost), then whole again: a line that comes back after a cut."""

    def __init__(self, port):
        self.port, self.writes, self.drop, self.passed = port, 0, 3000, bytearray()

    @property
    def in_waiting(self):
        return self.port.in_waiting

    def read(self, n):
        data = self.port.read(n)
        if self.writes < 3:
            return b""
        cut = min(self.drop, len(data))
        self.drop -= cut
        self.passed += data[cut:]
        return data[cut:]

    def write(self, data):
        self.writes += 1
        return self.port.write(data)

    def flush(self):
        self.port.flush()

    def close(self):
        self.port.close()


def test_handshake_on_a_line_that_comes_back_keeps_the_frames_of_the_failed_try():
    from mousepose.device.link import DeviceLink, open_port
    from mousepose.protocol import MsgType, StreamDecoder

    line = _LineBackAfterTheLastTry(open_port("sim://still?rig=paper3&speed=fast"))
    link = DeviceLink(line)
    try:
        # Act: three tries of 0.5 s; the third one's answer is lost, its SAMPLEs are not
        info = link.handshake(timeout=1.5)
        got = [e.fields["seq"] for e in link.poll() if e.ok and e.type is MsgType.SAMPLE]
    finally:
        line.close()

    # Assert: the link asked again rather than failing, and nothing that came through is lost
    assert info["n"] == 3 and line.writes == 4
    first = next(e.fields["seq"] for e in StreamDecoder().feed(bytes(line.passed))
                 if e.ok and e.type is MsgType.SAMPLE)
    assert got[0] == first and got == list(range(first, first + len(got)))
