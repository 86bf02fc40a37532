"""ROS 2 outputs: rosbag2 (MCAP) read back by rosbags; DDS received by a second process.

DDS runs on the loopback configuration (127.0.0.1 only, multicast off) on a test-only domain.
"""

import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from mousepose.ros2 import bag, common, convert
from mousepose.ros2.dds import Ros2Publisher, loopback_config

TEST_DOMAIN = 200 + os.getpid() % 30  # own domain: concurrent test runs do not mix


def _sample(i, rate_hz=50.0):
    return convert.OdomSample(
        stamp_ns=1_700_000_000_000_000_000 + i * int(1e9 / rate_hz), x_m=0.01 * i, y_m=-0.002 * i,
        yaw_rad=0.01 * i, vx_mps=0.5, wz_radps=0.5, pose_cov=np.diag([1e-6, 2e-6, 3e-6]),
        twist_cov=np.diag([1e-4, 1e-4, 1e-3]))


def test_loopback_config_pins_dds_to_localhost():
    xml = loopback_config(5)

    assert '<NetworkInterface address="127.0.0.1"/>' in xml
    assert "<AllowMulticast>false</AllowMulticast>" in xml
    assert '<Peer address="127.0.0.1"/>' in xml


def test_odometry_message_carries_pose_twist_and_planar_covariance():
    s = _sample(10)

    m = convert.odometry(s)

    assert (m.header.frame_id, m.child_frame_id) == ("odom", "base_link")
    assert m.pose.pose.position.x == pytest.approx(0.1)
    q = m.pose.pose.orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(0.1)
    cov = np.array(m.pose.covariance).reshape(6, 6)
    assert cov[0, 0] == 1e-6 and cov[1, 1] == 2e-6 and cov[5, 5] == 3e-6
    assert cov[2, 2] == cov[3, 3] == cov[4, 4] == common.UNMEASURED_VARIANCE
    assert m.twist.twist.angular.z == 0.5


def test_bag_reads_back_with_rosbags(tmp_path):
    path = tmp_path / "run_bag"
    diag = convert.SensorDiagnostic("mousepose sensor 0", 1, "degraded: low quality",
                                    values={"quality": 12})
    with bag.BagWriter(path) as w:
        for i in range(5):
            s = _sample(i)
            w.write("/odom", s.stamp_ns, convert.odometry(s))
            w.write("/tf", s.stamp_ns, convert.odom_tf(s))
        w.write("/tf_static", 0, convert.static_tf(0, [(0.1, 0.075, 0.0), (0.1, -0.075, math.pi)]))
        w.write("/diagnostics", s.stamp_ns, convert.diagnostics(s.stamp_ns, [diag]))

    store = bag.typestore()
    got = {}
    with Reader(path) as r:
        assert r.message_count == 12
        for conn, t, raw in r.messages():
            got.setdefault(conn.topic, []).append((t, store.deserialize_cdr(raw, conn.msgtype)))

    odom = got["/odom"]
    assert [t for t, _ in odom] == [_sample(i).stamp_ns for i in range(5)]
    assert odom[4][1].pose.pose.position.x == pytest.approx(0.04)
    assert got["/tf"][2][1].transforms[0].child_frame_id == "base_link"
    static = got["/tf_static"][0][1].transforms
    assert [t.child_frame_id for t in static] == ["mouse_0", "mouse_1"]
    assert static[1].transform.rotation.z == pytest.approx(1.0)
    status = got["/diagnostics"][0][1].status[0]
    assert (status.level, status.values[0].key, status.values[0].value) == (1, "quality", "12")


def test_second_process_receives_odometry_over_loopback_dds():
    rate_hz, count = 50.0, 25
    echo = subprocess.Popen(
        [sys.executable, "-m", "mousepose.ros2.echo", "--topic", "/odom", "--count", str(count),
         "--domain-id", str(TEST_DOMAIN), "--timeout", "60"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert json.loads(echo.stdout.readline()) == {"ready": True}
        pub = Ros2Publisher(domain_id=TEST_DOMAIN)
        i = 0
        while echo.poll() is None and i < 3000:  # bounded: ~60 s at most
            pub.write("/odom", convert.odometry(_sample(i, rate_hz)))
            i += 1
            time.sleep(1 / rate_hz)
        out, _ = echo.communicate(timeout=30)
    finally:
        if echo.poll() is None:
            echo.kill()

    assert echo.returncode == 0
    msgs = [json.loads(line)["msg"] for line in out.splitlines()]
    assert len(msgs) == count
    stamps = [m["header"]["stamp"]["sec"] * 10**9 + m["header"]["stamp"]["nanosec"] for m in msgs]
    # Reliable, keep-last-10: consecutive messages, at the publisher's rate.
    assert np.all(np.diff(stamps) == int(1e9 / rate_hz))
    first = (stamps[0] - _sample(0).stamp_ns) * rate_hz // 10**9
    assert msgs[-1]["pose"]["pose"]["position"]["x"] == pytest.approx(0.01 * (first + count - 1))
    assert msgs[0]["child_frame_id"] == "base_link"



def _own_udp_sockets():
    inodes = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            link = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    out = []
    for fam in ("udp", "udp6"):
        for line in open(f"/proc/net/{fam}").read().splitlines()[1:]:
            f = line.split()
            if f[9] in inodes:
                addr, port = f[1].split(":")
                out.append((fam, addr, int(port, 16)))
    return out


def test_loopback_mode_binds_nothing_but_loopback_and_the_documented_rtps_ports():
    # What is exposed, exactly (README, ROS 2): Cyclone DDS binds its unicast receive sockets
    # to the any-address when one interface is configured; those are the domain's two RTPS
    # unicast ports (discovery, user data; RTPS 9.6.1.1 port mapping). Every other socket of
    # ours is on 127.0.0.1, and nothing is bound to another interface's address.
    domain = 150 + os.getpid() % 50
    before = set(_own_udp_sockets())
    pub = Ros2Publisher(domain_id=domain)
    try:
        ours = set(_own_udp_sockets()) - before
    finally:
        pub.close()

    base = 7400 + 250 * domain
    rtps_unicast = {base + d + 2 * pid for d in (10, 11) for pid in range(120)}
    assert ours
    for fam, addr, port in ours:
        assert fam == "udp"
        assert addr == "0100007F" or (addr == "00000000" and port in rtps_unicast), (addr, port)


def test_the_publisher_is_a_node_in_the_ros2_graph():
    # An independent reader of rmw_dds_common's graph topic, its types written here from the
    # ROS 2 Jazzy message definitions (Gid: uint8[16]), not taken from mousepose.ros2.msgs.
    from dataclasses import dataclass, field

    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.annotations import final
    from cyclonedds.idl.types import array, sequence, uint8
    from cyclonedds.sub import DataReader, Subscriber
    from cyclonedds.topic import Topic

    @final
    @dataclass
    class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
        data: array[uint8, 16] = field(default_factory=lambda: [0] * 16)

    @final
    @dataclass
    class NodeInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
        node_namespace: str = ""
        node_name: str = ""
        reader_gid_seq: sequence[Gid] = field(default_factory=list)
        writer_gid_seq: sequence[Gid] = field(default_factory=list)

    @final
    @dataclass
    class ParticipantInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
        gid: Gid = field(default_factory=Gid)
        node_entities_info_seq: sequence[NodeInfo] = field(default_factory=list)

    from mousepose.ros2.dds import QOS_DISCOVERY, participant

    domain = 200 + os.getpid() % 30
    _dom, p = participant(domain)
    reader = DataReader(Subscriber(p), Topic(p, "ros_discovery_info", ParticipantInfo,
                                             qos=QOS_DISCOVERY), qos=QOS_DISCOVERY)
    pub = Ros2Publisher(domain_id=domain, node_namespace="/robot1")
    try:
        got = []
        for _ in range(400):   # bounded wait for discovery (transient local: it arrives)
            got += [s for s in reader.take(N=10) if s.node_entities_info_seq]
            if got:
                break
            time.sleep(0.025)
        ours = bytes(pub.participant.guid.bytes)
        writers = {bytes(w.guid.bytes) for w in pub._writers.values()}
    finally:
        pub.close()

    info = next(s for s in got if bytes(s.gid.data) == ours)
    (node,) = info.node_entities_info_seq
    assert (node.node_namespace, node.node_name) == ("/robot1", "mousepose")
    assert {bytes(g.data) for g in node.writer_gid_seq} == writers and len(writers) == 4
