"""rosbag2 (MCAP) writer for the daemon's topics, through ``rosbags``.

Messages are the Cyclone DDS structs of ``msgs``; they are stored as their CDR serialisation
(what rmw_cyclonedds puts on the wire and ros2 bag records), with message definitions from
rosbags' ROS 2 Humble typestore so ``ros2 bag info``/``rosbags`` can read them back.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

ROS_TYPES = {
    "/odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def typestore():
    return get_typestore(Stores.ROS2_HUMBLE)


class BagWriter:
    """Append messages to a new rosbag2 directory ``path`` (must not exist)."""

    def __init__(self, path: Path | str, names: Mapping[str, str] | None = None):
        """``names`` maps each role of ``ROS_TYPES`` to the topic it is recorded under
        (default: the role's own name); roles left out get no connection."""
        self.path = Path(path)
        self._writer = Writer(self.path, version=8, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        store = typestore()
        names = {role: role for role in ROS_TYPES} if names is None else names
        self._connections = {
            role: self._writer.add_connection(topic, ROS_TYPES[role], typestore=store)
            for role, topic in names.items()}

    def write(self, role: str, stamp_ns: int, message) -> None:
        self._writer.write(self._connections[role], int(stamp_ns), message.serialize())

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_odometry(path: Path | str, topic: str = "/odom"):
    """(t_s, xy_mm, yaw_rad) of the nav_msgs/Odometry messages on ``topic`` of a rosbag2, in
    header-stamp order (evo reads bags by header stamp too). Bad input: ``UserError``."""
    import math

    import numpy as np
    from rosbags.rosbag2 import Reader, ReaderError

    from ..errors import UserError

    path = Path(path)
    try:
        reader = Reader(path)
        reader.open()
    except (ReaderError, OSError) as exc:
        raise UserError(f"{path}: not a readable rosbag2: {exc}") from None
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            topics = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
            raise UserError(f"{path}: no topic {topic} (topics: {topics})")
        if conns[0].msgtype != ROS_TYPES["/odom"]:
            raise UserError(f"{path}: {topic} is {conns[0].msgtype}, not {ROS_TYPES['/odom']}")
        store = typestore()
        rows = []
        for conn, _, raw in reader.messages(connections=conns):
            m = store.deserialize_cdr(raw, conn.msgtype)
            q, p = m.pose.pose.orientation, m.pose.pose.position
            yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
            rows.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, p.x * 1e3, p.y * 1e3, yaw))
    finally:
        reader.close()
    if not rows:
        raise UserError(f"{path}: no messages on {topic}")
    a = np.array(sorted(rows))
    return a[:, 0], a[:, 1:3], np.unwrap(a[:, 3])
