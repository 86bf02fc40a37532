"""The two messages published at the publish rate, nav_msgs/Odometry and tf2_msgs/TFMessage
(one transform), serialised straight to CDR with one ``struct`` call each.

Why by hand: Cyclone DDS's Python serialiser walks the nested IDL structs field by field, and
building those structs first costs as much again; at 50 Hz, with the bag and DDS each
serialising, that was about a sixth of the daemon's time per batch. The frame names are fixed
for a run, so each layout (strings, padding) is compiled once into a ``struct.Struct`` and a
message is its numbers. ``tests/test_ros2_cdr.py`` checks these bytes against both Cyclone DDS's
serialisation and rosbags' ROS 2 Humble and Jazzy typestores for random contents.

CDR as ROS 2 uses it (XCDR1, little endian): a 4-byte encapsulation header ``00 01 00 00``,
then the fields in order, each aligned to its own size relative to the end of that header;
a string is a uint32 length counting its terminating NUL, then the bytes and the NUL.
"""

from __future__ import annotations

import math
import struct

from .common import OdomSample, covariance36

ENCAPSULATION = b"\x00\x01\x00\x00"     # CDR_LE


class _Layout:
    """Builds a ``struct`` format field by field, tracking the CDR alignment."""

    def __init__(self):
        self.fmt = ["<4s"]
        self.pos = 0                    # offset after the encapsulation header

    def _align(self, n: int) -> None:
        pad = -self.pos % n
        if pad:
            self.fmt.append(f"{pad}x")
            self.pos += pad

    def prim(self, code: str, count: int = 1) -> None:
        size = struct.calcsize("<" + code)
        self._align(size)
        self.fmt.append(f"{count}{code}")
        self.pos += size * count

    def string(self, text: str) -> bytes:
        """A fixed string: its length word and bytes become constants of the layout."""
        data = text.encode() + b"\x00"
        self._align(4)
        self.fmt.append(f"{4 + len(data)}s")
        self.pos += 4 + len(data)
        return struct.pack("<I", len(data)) + data

    def compile(self) -> struct.Struct:
        return struct.Struct("".join(self.fmt))


def _stamp(stamp_ns: int) -> tuple[int, int]:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return sec, nsec


class OdomPacker:
    """CDR of /odom and /tf for one pair of frame names (``convert.odometry`` and
    ``convert.odom_tf`` say what the fields hold)."""

    def __init__(self, frame_id: str, child_frame_id: str):
        lay = _Layout()
        lay.prim("i")                               # header.stamp.sec
        lay.prim("I")                               # header.stamp.nanosec
        self._frame = lay.string(frame_id)          # header.frame_id
        self._child = lay.string(child_frame_id)    # child_frame_id
        lay.prim("d", 3 + 4 + 36 + 6 + 36)          # pose, covariance, twist, covariance
        self._odom = lay.compile()
        lay = _Layout()
        lay.prim("I")                               # transforms: a sequence of one
        lay.prim("i")
        lay.prim("I")
        lay.string(frame_id)
        lay.string(child_frame_id)
        lay.prim("d", 3 + 4)                        # translation, rotation
        self._tf = lay.compile()

    def odometry(self, s: OdomSample) -> bytes:
        sec, nsec = _stamp(s.stamp_ns)
        h = s.yaw_rad / 2
        return self._odom.pack(
            ENCAPSULATION, sec, nsec, self._frame, self._child,
            s.x_m, s.y_m, 0.0, 0.0, 0.0, math.sin(h), math.cos(h), *covariance36(s.pose_cov),
            s.vx_mps, s.vy_mps, 0.0, 0.0, 0.0, s.wz_radps, *covariance36(s.twist_cov))

    def odom_tf(self, s: OdomSample) -> bytes:
        sec, nsec = _stamp(s.stamp_ns)
        h = s.yaw_rad / 2
        return self._tf.pack(ENCAPSULATION, 1, sec, nsec, self._frame, self._child,
                             s.x_m, s.y_m, 0.0, 0.0, 0.0, math.sin(h), math.cos(h))
