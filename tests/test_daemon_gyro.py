"""The daemon with a gyro, end to end: the real firmware's gyro build in simavr, its emulated
MPU-6050 (0.6 dps offset) on the TWI, the live daemon: the heading fused, the offset found,
/imu and the gyro's figures in /diagnostics (the bag), replay of the capture the same way."""

import numpy as np
from rosbags.rosbag2 import Reader

from mousepose.cli import main
from mousepose.daemon.loop import Daemon
from mousepose.daemon.options import RunOptions
from mousepose.io.rigfile import load_rig
from mousepose.io.tum import read_tum
from mousepose.ros2.bag import typestore

RIG = load_rig("paper3")


def _heading_err_deg(est, gt):
    yaw = np.interp(est.t_s, gt.t_s, gt.yaw_rad)
    return np.degrees(np.abs(est.yaw_rad - yaw))


def test_live_daemon_fuses_the_gyro_publishes_imu_and_replay_agrees(tmp_path):
    gt = tmp_path / "gt.tum"
    url = (f"sim://random?rig=paper3&speed=fast&imu=mpu6050&duration_s=6&stop_every_s=3"
           f"&gt={gt}")
    logs = []
    d = Daemon(RunOptions(port=url, rig=RIG, capture=tmp_path / "capture.bin",
                          tum=tmp_path / "pose.tum", bag=tmp_path / "bag", duration_s=4.0,
                          link_timeout_s=10.0), log=logs.append)
    d.run()
    state = d.estimator.gyro_state()
    assert state is not None and abs(state.bias_dps - 0.6) < 0.1    # found at the first stop
    est, ref = read_tum(tmp_path / "pose.tum"), read_tum(gt)
    assert _heading_err_deg(est, ref).max() < 0.5
    assert not [ln for ln in logs if ln.startswith("gyro/mice")]     # nothing disagreed
    store = typestore()
    with Reader(tmp_path / "bag") as r:
        conns = {c.topic: c for c in r.connections}
        imu = [store.deserialize_cdr(raw, c.msgtype)
               for c, _, raw in r.messages(connections=[conns["/imu"]])]
        diag = [store.deserialize_cdr(raw, c.msgtype)
                for c, _, raw in r.messages(connections=[conns["/diagnostics"]])]
    assert len(imu) >= 0.9 * conns["/odom"].msgcount
    assert all(m.header.frame_id == "base_link" and m.orientation_covariance[0] == -1 for m in imu)
    values = {kv.key: kv.value for s in diag[-1].status for kv in s.values}
    assert abs(float(values["gyro_bias_dps"].split(" +- ")[0]) - 0.6) < 0.1
    assert values["gyro_lifted_reads"] == "0"
    # replay of the capture: the gyro comes back from the SAMPLEs, fused the same way
    out = tmp_path / "replay.tum"
    assert main(["replay", "--rig", "paper3", "--raw", str(tmp_path / "capture.bin"),
                 "--tum", str(out), "--gyro-log", str(tmp_path / "g.csv")]) == 0
    assert _heading_err_deg(read_tum(out), ref).max() < 0.5
    rows = np.loadtxt(tmp_path / "g.csv", delimiter=",", skiprows=1)
    assert abs(rows[-1, 1] - 0.6) < 0.1


def test_run_no_fusion_leaves_the_heading_to_the_mice_and_publishes_the_raw_rate(tmp_path, capsys):
    """`run --no-fusion` (issue 25: the switch for users who fuse /imu themselves): the status
    line says nothing of the gyro, /imu carries the raw rate (the emulated chip's 0.6 dps
    offset left in); fused, the status line shows the offset found and /imu has it out."""
    url = "sim://spin?rig=paper3&speed=fast&imu=mpu6050&end=close&noise=off&turns=0.25"
    store = typestore()
    rest_rate, lines = {}, {}
    for fused in (True, False):
        out = tmp_path / f"run{fused}"
        args = ["run", "--port", url, "--rig", "paper3", "--out", str(out), "--no-reconnect",
                "--quiet"] + ([] if fused else ["--no-fusion"])
        assert main(args) == 0
        lines[fused] = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("stopped:")][-1]
        with Reader(out / "bag") as r:
            conns = {c.topic: c for c in r.connections}
            msgs = [(t, store.deserialize_cdr(raw, c.msgtype).angular_velocity.z)
                    for c, t, raw in r.messages(connections=[conns["/imu"]])]
        tum = read_tum(out / "pose.tum")
        # the spin's end at rest (0.2 s, one /imu per /odom period): the last 5 messages,
        # while the pose no longer turns (their median, whatever the host's batching)
        rest_rate[fused] = np.degrees(np.median([w for _, w in msgs[-5:]]))
        assert abs(np.degrees(tum.yaw_rad[-1] - tum.yaw_rad[-20])) < 0.05
    assert "| gyro bias +0.6" in lines[True] and "gyro" not in lines[False]
    assert abs(rest_rate[True]) < 0.05 and abs(rest_rate[False] - 0.6) < 0.05, rest_rate
