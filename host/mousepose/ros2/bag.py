"""rosbag2 (MCAP) writer for the daemon's topics, through ``rosbags``.

Messages are the Cyclone DDS structs of ``msgs``; they are stored as their CDR serialisation
(what rmw_cyclonedds puts on the wire and ros2 bag records), with message definitions from
rosbags' ROS 2 Humble typestore so ``ros2 bag info``/``rosbags`` can read them back.

Crash safety: a bag survives SIGKILL and power loss up to its last flush, at most
``flush_s`` (1 s) of messages before the cut. The writer closes the MCAP chunk in progress on
that timer (and at open, so the schemas and channels are on disk first), flushes and fsyncs
the file, and rewrites ``metadata.yaml`` (atomically) with the counts so far. A bag cut before
``close`` has complete chunks and then, perhaps, part of one, and no MCAP summary or footer:
``recover_bag`` (``mousepose bag recover DIR``) cuts it back to its last complete record and
ends it with a footer that tells readers to scan (MCAP's summary-less form), then rewrites
``metadata.yaml`` from what is there.
"""

from __future__ import annotations

import os
import shutil
import struct
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v8
from rosbags.typesys import Stores, get_typestore
import yaml

MCAP_MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_CHUNK, OP_DATA_END = 0x01, 0x02, 0x06, 0x0F

ROS_TYPES = {
    "/odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/imu": "sensor_msgs/msg/Imu",    # a device with a gyro only (issue 25)
}


def typestore():
    return get_typestore(Stores.ROS2_HUMBLE)


def metadata_yaml(connections, counts: dict[int, int], start_ns: int, end_ns: int,
                  file_name: str) -> str:
    """rosbag2 ``metadata.yaml`` (version 8, MCAP) for these connections and message counts."""
    count = sum(counts.values())
    start = start_ns if count else 0
    duration = max(0, end_ns - start_ns) if count else 0
    info = {
        "version": 8, "storage_identifier": "mcap", "relative_file_paths": [file_name],
        "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [{
            "topic_metadata": {"name": c.topic, "type": c.msgtype,
                               "serialization_format": c.ext.serialization_format,
                               "offered_qos_profiles": dump_qos_v8(c.ext.offered_qos_profiles),
                               "type_description_hash": c.digest},
            "message_count": counts.get(c.id, 0)} for c in connections],
        "compression_format": "", "compression_mode": "",
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": None, "ros_distro": "rosbags",
    }
    return yaml.dump({"rosbag2_bagfile_information": info}, Dumper=_Dumper,
                     default_flow_style=False, sort_keys=False)


# libyaml's emitter where PyYAML has it (every wheel does): rewritten once a second, the
# pure-Python emitters (ruamel's, PyYAML's own) cost ~8 ms each time, libyaml's ~1 ms
_Dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def _replace_text(path: Path, text: str) -> None:
    """Write ``path`` atomically: a reader sees the old file or the new one, never part."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w", encoding="utf8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


class BagWriter:
    """Append messages to a new rosbag2 directory ``path`` (must not exist); crash-safe up to
    the last flush, every ``flush_s`` seconds (module docstring)."""

    def __init__(self, path: Path | str, flush_s: float = 1.0,
                 names: Mapping[str, str] | None = None):
        """``names`` maps each role of ``ROS_TYPES`` to the topic it is recorded under
        (default: the role's own name); roles left out get no connection."""
        self.path = Path(path)
        self.flush_s = flush_s
        self._writer = Writer(self.path, version=8, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        store = typestore()
        names = ({role: role for role in ROS_TYPES if role != "/imu"}   # /imu: a gyro's, asked for
                 if names is None else names)
        self._connections = {
            role: self._writer.add_connection(topic, ROS_TYPES[role], typestore=store)
            for role, topic in names.items()}
        self._dirty = True          # the schemas and channels are in the pending chunk
        self.flush()

    def write(self, role: str, stamp_ns: int, message) -> None:
        self.write_cdr(role, stamp_ns, message.serialize())

    def write_cdr(self, role: str, stamp_ns: int, data: bytes) -> None:
        """A message already serialised to CDR (``ros2.cdr``, or a struct's ``serialize``)."""
        self._writer.write(self._connections[role], int(stamp_ns), data)
        self._dirty = True
        if time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    def tick(self) -> None:
        """Flush if the timer is due (for a caller whose writes have stopped for a while)."""
        if self._dirty and time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress, put the file on disk, bring metadata.yaml up to date."""
        storage = self._writer.storage    # rosbags' McapWriter: its chunk and file
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        os.fsync(storage.bio.fileno())
        w = self._writer
        _replace_text(w.metapath, metadata_yaml(w.connections, w.counts, w.min_timestamp,
                                                w.max_timestamp, storage.path.name))
        self._dirty = False
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class Recovered:
    """What ``recover_bag`` did: bytes cut off the end, messages kept."""

    was_intact: bool
    bytes_cut: int
    messages: int


def _complete_records_end(data: bytes) -> int:
    """Offset after the last complete MCAP record before the summary (the header included);
    a record cut short, a zeroed tail (power loss) or a footer ends the scan."""
    pos = len(MCAP_MAGIC)
    good = pos
    while pos + 9 <= len(data):
        op, size = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if op == 0 or op in (OP_DATA_END, OP_FOOTER) or pos + 9 + size > len(data):
            break
        pos += 9 + size
        good = pos
    return good


def _summaryless_end() -> bytes:
    """DataEnd (crc 0) and a footer with no summary: readers scan the records (MCAP spec)."""
    return (bytes([OP_DATA_END]) + struct.pack("<QI", 4, 0)
            + bytes([OP_FOOTER]) + struct.pack("<QQQI", 20, 0, 0, 0) + MCAP_MAGIC)


def _opens(path: Path) -> int | None:
    """Message count if rosbags reads the bag directory, else None."""
    try:
        with Reader(path) as r:
            return r.message_count
    except Exception:  # noqa: BLE001 - any reader failure means "not intact"
        return None


def recover_bag(path: Path | str) -> Recovered:
    """Make a bag cut by a crash readable again: keep every complete record, and rewrite the
    bag from them, indexed, with its metadata.yaml (each file replaced atomically; the cut
    file stays until its replacement is complete). An intact bag is left as it is. Raises
    ValueError for a directory that holds no MCAP bag."""
    from rosbags.rosbag2.storage_mcap import McapReader

    path = Path(path)
    mcap = path / f"{path.name}.mcap"
    if not mcap.is_file():
        raise ValueError(f"no {mcap.name} in it")
    data = mcap.read_bytes()
    if not data.startswith(MCAP_MAGIC) or len(data) < len(MCAP_MAGIC) + 9 \
            or data[len(MCAP_MAGIC)] != OP_HEADER:
        raise ValueError(f"{mcap.name} is not an MCAP file (or was cut before its header)")
    if data.endswith(MCAP_MAGIC) and (path / "metadata.yaml").is_file():
        count = _opens(path)
        if count is not None:
            return Recovered(True, 0, count)
    end = _complete_records_end(data)
    work = path.with_name(path.name + ".recover")
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    scanned = work / "scan.mcap"
    scanned.write_bytes(data[:end] + _summaryless_end())
    reader = McapReader(scanned)
    reader.open()
    new = work / path.name
    count = 0
    try:
        store = typestore()
        writer = Writer(new, version=8, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store)
                 for c in reader.connections}
        for conn, stamp, raw in reader.messages_scan(reader.connections):
            writer.write(conns[conn.id], stamp, raw)
            count += 1
        writer.close()
    finally:
        reader.close()
    os.replace(new / mcap.name, mcap)
    os.replace(new / "metadata.yaml", path / "metadata.yaml")
    shutil.rmtree(work, ignore_errors=True)
    return Recovered(False, len(data) - end, count)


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
