"""rosbag2 (MCAP) writer for the daemon's topics, through ``rosbags``; a streaming reader.

Messages are the Cyclone DDS structs of ``msgs``; they are stored as their CDR serialisation
(what rmw_cyclonedds puts on the wire and ros2 bag records), with message definitions from
rosbags' ROS 2 Humble typestore so ``ros2 bag info``/``rosbags`` can read them back.

Files: a bag directory ``DIR`` holds ``DIR_0.mcap``, ``DIR_1.mcap``, ... (ros2 bag's names for
a split bag), each covering at most ``split_s`` (30 s) of message stamps, as ros2 bag's
``--max-bag-duration`` does, and each closed with its summary and footer when the next one
starts. ``metadata.yaml`` lists them. Only the last file can be cut by a crash.

Crash safety: every ``flush`` (the daemon's files step, 100 ms; else at least every
``flush_s``, 0.1 s) closes the MCAP chunk in progress and hands the file to the kernel, so a
SIGKILL loses at most what arrived since (the daemon's held batch included: <= 0.2 s);
``sync_s`` (1 s) bounds what a power cut takes (fsync), and rewrites ``metadata.yaml``
(atomically) with the counts so far. A cut file has complete chunks and then, perhaps, part
of one, and no summary or footer: ``scan_mcap`` streams its complete records (``mousepose
eval --bag`` and ``mousepose bag info`` read a cut bag that way, no recovery needed), and
``recover_bag`` (``mousepose bag recover DIR``) rewrites it from them, indexed and with its
footer, so that seeking readers (``mcap``, ``rosbags``, ``ros2 bag``) open it too.

Clocks: a message's MCAP ``log_time`` and its header stamp follow ``run --stamp`` (host time
by default); its MCAP ``publish_time`` is the session (device) time of the read it
describes, the TUM's clock, so that the bag and the TUM one run wrote compare
(``eval --bag`` uses it when the reference is in session time).
"""

from __future__ import annotations

import functools
import os
import re
import shutil
import struct
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_typestore
import yaml

MCAP_MAGIC = b"\x89MCAP0\r\n"
(OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK,
 OP_DATA_END) = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x0F
SPLIT_S = 30.0          # message-stamp span of one file (ros2 bag's --max-bag-duration)
_CHUNK_MAX = 1 << 20
LATCHED = ("/tf_static",)   # transient-local topics: their last message opens each file    # rosbags closes a chunk beyond this; the writer closes it first

ROS_TYPES = {
    "/odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/imu": "sensor_msgs/msg/Imu",    # a device with a gyro only (issue 25)
}


def typestore():
    return get_typestore(Stores.ROS2_HUMBLE)


@functools.lru_cache(maxsize=None)
def _type_hash(msgtype: str) -> str:
    return typestore().hash_rihs01(msgtype)


@dataclass
class FileStats:
    """One file of a bag: its name, message count and stamp span (ns)."""

    name: str
    count: int = 0
    start_ns: int = 2**63 - 1
    end_ns: int = 0
    per_topic: dict = field(default_factory=dict)   # (topic, msgtype) -> count

    def add(self, topic: str, msgtype: str, stamp_ns: int) -> None:
        self.count += 1
        self.start_ns, self.end_ns = min(self.start_ns, stamp_ns), max(self.end_ns, stamp_ns)
        key = (topic, msgtype)
        self.per_topic[key] = self.per_topic.get(key, 0) + 1


def metadata_yaml(topics: list[tuple[str, str]], files: list[FileStats]) -> str:
    """rosbag2 ``metadata.yaml`` (version 8, MCAP) for these topics (topic, type) and files."""
    count = sum(f.count for f in files)
    used = [f for f in files if f.count]
    start = min(f.start_ns for f in used) if used else 0
    end = max(f.end_ns for f in used) if used else 0
    per_topic = {}
    for f in files:
        for key, n in f.per_topic.items():
            per_topic[key] = per_topic.get(key, 0) + n
    info = {
        "version": 8, "storage_identifier": "mcap",
        "relative_file_paths": [f.name for f in files],
        "duration": {"nanoseconds": end - start}, "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [{
            "topic_metadata": {"name": topic, "type": msgtype, "serialization_format": "cdr",
                               "offered_qos_profiles": "", "type_description_hash": _type_hash(msgtype)},
            "message_count": per_topic.get((topic, msgtype), 0)} for topic, msgtype in topics],
        "compression_format": "", "compression_mode": "",
        "files": [{"path": f.name,
                   "starting_time": {"nanoseconds_since_epoch": f.start_ns if f.count else 0},
                   "duration": {"nanoseconds": f.end_ns - f.start_ns if f.count else 0},
                   "message_count": f.count} for f in files],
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


def split_name(bag: Path, k: int) -> str:
    return f"{bag.name}_{k}.mcap"


def bag_files(path: Path) -> list[Path]:
    """The MCAP files of a bag directory in order: DIR_0.mcap, DIR_1.mcap, ... (or the one
    DIR.mcap of an unsplit bag)."""
    pat = re.compile(re.escape(path.name) + r"_(\d+)\.mcap$")
    split = sorted((int(m.group(1)), p) for p in path.glob("*.mcap")
                   if (m := pat.match(p.name)))
    single = path / f"{path.name}.mcap"
    return [p for _, p in split] or ([single] if single.is_file() else [])


class BagWriter:
    """Append messages to a new rosbag2 directory ``path`` (must not exist), split into
    files of ``split_s`` seconds of stamps; crash-safe up to the last flush (module
    docstring)."""

    def __init__(self, path: Path | str, flush_s: float = 0.1,
                 names: Mapping[str, str] | None = None, split_s: float = SPLIT_S,
                 sync_s: float = 1.0):
        """``names`` maps each role of ``ROS_TYPES`` to the topic it is recorded under
        (default: the role's own name); roles left out get no connection."""
        self.path = Path(path)
        self.flush_s, self.split_s, self.sync_s = flush_s, split_s, sync_s
        self._writer = Writer(self.path, version=8, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        store = typestore()
        names = ({role: role for role in ROS_TYPES if role != "/imu"}   # /imu: a gyro's, asked for
                 if names is None else names)
        self._connections = {
            role: self._writer.add_connection(topic, ROS_TYPES[role], typestore=store)
            for role, topic in names.items()}
        self._topics = [(c.topic, c.msgtype) for c in self._writer.connections]
        self._files: list[FileStats] = []
        self._latched: dict[str, tuple] = {}     # role -> its last message (LATCHED)
        self._file_t0: int | None = None          # the current file's first stamp
        self._adopt(self._writer.storage)
        self._dirty = True          # the schemas and channels are in the pending chunk
        self._last_sync = -float("inf")
        self.flush()

    def _adopt(self, storage: McapWriter) -> None:
        """rosbags' writer made ``DIR/DIR.mcap``; it becomes the next split file (renamed
        while its header is still in the buffer, so the split name is all a crash leaves)."""
        f = FileStats(split_name(self.path, len(self._files)))
        os.replace(storage.path, self.path / f.name)
        storage.path = self.path / f.name
        self._files.append(f)

    def _split(self) -> None:
        """Close the current file with its summary and footer, start the next one with the
        same schemas and channels."""
        w = self._writer
        w.storage.close(8, metadata_yaml(self._topics, self._files[-1:]))
        new = McapWriter(self.path, CompressionMode.NONE)
        seen = set()
        for c in w.connections:
            if c.msgtype not in seen:
                new.add_msgtype(c)
                seen.add(c.msgtype)
            new.add_connection(c, "")
        w.storage = new
        self._adopt(new)
        self._write_metadata()
        for role, (stamp_ns, data, session_ns) in self._latched.items():
            self._put(role, stamp_ns, data, session_ns)   # each file has its /tf_static

    def write(self, role: str, stamp_ns: int, message, session_ns: int | None = None) -> None:
        self.write_cdr(role, stamp_ns, message.serialize(), session_ns)

    def write_cdr(self, role: str, stamp_ns: int, data: bytes, session_ns: int | None = None) -> None:
        """A message already serialised to CDR (``ros2.cdr``, or a struct's ``serialize``);
        ``session_ns``: the session time it describes (its MCAP publish_time), else the stamp."""
        stamp_ns = int(stamp_ns)
        if self._file_t0 is None:
            self._file_t0 = stamp_ns
        elif stamp_ns - self._file_t0 >= self.split_s * 1e9:
            self._split()
            self._file_t0 = stamp_ns
        if role in LATCHED:
            self._latched[role] = (stamp_ns, data, session_ns)
        self._put(role, stamp_ns, data, session_ns)
        if time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    def _put(self, role: str, stamp_ns: int, data: bytes, session_ns: int | None) -> None:
        conn = self._connections[role]
        _write_message(self._writer, conn, stamp_ns, data, session_ns)
        self._files[-1].add(conn.topic, conn.msgtype, stamp_ns)
        self._dirty = True

    def tick(self) -> None:
        """Flush if the timer is due (for a caller whose writes have stopped for a while)."""
        if self._dirty and time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress and hand the file to the kernel (a SIGKILL keeps it);
        every ``sync_s``: fsync, and metadata.yaml brought up to date."""
        storage = self._writer.storage    # rosbags' McapWriter: its chunk and file
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        now = time.monotonic()
        if now - self._last_sync >= self.sync_s:
            os.fsync(storage.bio.fileno())
            self._write_metadata()
            self._last_sync = now
        self._dirty = False
        self._last_flush = now

    def _write_metadata(self) -> None:
        _replace_text(self.path / "metadata.yaml", metadata_yaml(self._topics, self._files))

    def close(self) -> None:
        if self._writer is not None:
            w, self._writer = self._writer, None
            w.storage.close(8, metadata_yaml(self._topics, self._files[-1:]))
            self._write_metadata()

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# -- reading: a streaming scan of an MCAP file's records ----------------------------------

@dataclass
class McapScan:
    """What the complete records of one MCAP file hold."""

    path: Path
    channels: dict = field(default_factory=dict)   # id -> (topic, msgtype)
    messages: list = field(default_factory=list)   # (channel id, log_ns, publish_ns, data)
    complete: bool = False      # ended by its footer and magic
    good_end: int = 0           # offset after the last complete record (data section)
    size: int = 0


def _string(buf, pos: int) -> tuple[str, int]:
    n = struct.unpack_from("<I", buf, pos)[0]
    return bytes(buf[pos + 4:pos + 4 + n]).decode("utf8", "replace"), pos + 4 + n


def _records(buf, pos: int, end: int):
    """(op, body start, body end) of each complete record in buf[pos:end]."""
    while pos + 9 <= end:
        op, size = buf[pos], struct.unpack_from("<Q", buf, pos + 1)[0]
        if op == 0 or pos + 9 + size > end:
            return
        yield op, pos + 9, pos + 9 + size
        pos += 9 + size


def scan_mcap(path: Path | str) -> McapScan:
    """Every complete record of an MCAP file, read front to back (no summary needed): what a
    file cut by a crash still holds. ValueError if it is not an MCAP file."""
    path = Path(path)
    data = path.read_bytes()
    scan = McapScan(path, size=len(data))
    if not data.startswith(MCAP_MAGIC) or len(data) < len(MCAP_MAGIC) + 9 \
            or data[len(MCAP_MAGIC)] != OP_HEADER:
        raise ValueError(f"{path.name} is not an MCAP file (or was cut before its header)")
    schemas = {}

    def take(buf, op: int, a: int, b: int) -> None:
        if op == OP_SCHEMA:
            schemas[struct.unpack_from("<H", buf, a)[0]] = _string(buf, a + 2)[0]
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", buf, a)
            scan.channels[cid] = (_string(buf, a + 4)[0], schemas.get(sid, ""))
        elif op == OP_MESSAGE:
            cid, _, log_ns, pub_ns = struct.unpack_from("<HIQQ", buf, a)
            scan.messages.append((cid, log_ns, pub_ns, bytes(buf[a + 22:b])))
        elif op == OP_CHUNK:
            compression, pos = _string(buf, a + 28)
            n = struct.unpack_from("<Q", buf, pos)[0]
            body = buf[pos + 8:pos + 8 + n]
            if compression == "zstd":
                from rosbags.rosbag2.storage_mcap import zstd
                body = zstd.decompress(bytes(body))
            elif compression:
                raise ValueError(f"{path.name}: chunks compressed with {compression}")
            for rec in _records(body, 0, len(body)):
                take(body, *rec)

    view = memoryview(data)
    scan.good_end = len(MCAP_MAGIC)
    for op, a, b in _records(view, len(MCAP_MAGIC), len(data)):
        if op in (OP_DATA_END, OP_FOOTER):
            scan.complete = data.endswith(MCAP_MAGIC)
            break
        take(view, op, a, b)
        scan.good_end = b
    return scan


def read_bag(path: Path | str) -> list[McapScan]:
    """Every file of a bag directory, streamed (a cut last file as far as it is whole).
    ValueError for a directory that holds no MCAP bag."""
    path = Path(path)
    files = bag_files(path)
    if not files:
        raise ValueError(f"no {path.name}_0.mcap (nor {path.name}.mcap) in it")
    return [scan_mcap(f) for f in files]


def _stats(scan: McapScan) -> FileStats:
    f = FileStats(scan.path.name)
    for cid, log_ns, _, _ in scan.messages:
        f.add(*scan.channels[cid], log_ns)
    return f


def _topics(scans: list[McapScan]) -> list[tuple[str, str]]:
    out = []
    for s in scans:
        out += [tc for _, tc in sorted(s.channels.items()) if tc not in out]
    return out


def bag_is_empty(path: Path | str) -> bool:
    """Whether a directory holds only what a BagWriter writes and not one message (a run
    killed while it started), or nothing at all."""
    path = Path(path)
    ours = re.compile(re.escape(path.name) + r"(_\d+)?\.mcap$|metadata\.yaml(\.tmp)?$")
    entries = list(path.iterdir())
    if not all(ours.match(p.name) and p.is_file() for p in entries):
        return False
    for p in entries:
        if p.suffix == ".mcap" and p.stat().st_size > len(MCAP_MAGIC) + 9:
            try:
                if scan_mcap(p).messages:
                    return False
            except ValueError:
                return False
    return True


@dataclass
class Recovered:
    """What ``recover_bag`` did: bytes cut off the end, messages kept, files rewritten."""

    was_intact: bool
    bytes_cut: int
    messages: int
    files: list[str] = field(default_factory=list)


def recover_bag(path: Path | str) -> Recovered:
    """Make a bag cut by a crash readable by seeking readers again: each cut file (the last)
    is rewritten from its complete records, indexed and with its footer, then metadata.yaml
    from every file (each replaced atomically; a cut file stays until its replacement is
    complete). An intact bag is left as it is. ValueError for a directory that holds no MCAP
    bag; OSError (all work removed) when the disk cannot hold the rewritten file."""
    path = Path(path)
    scans = read_bag(path)
    total = sum(len(s.messages) for s in scans)
    cut = [s for s in scans if not s.complete]
    meta = path / "metadata.yaml"
    if not cut and meta.is_file():
        return Recovered(True, 0, total)
    for s in cut:
        _rewrite(s)
    _replace_text_checked(meta, metadata_yaml(_topics(scans), [_stats(s) for s in scans]))
    return Recovered(False, sum(s.size - s.good_end for s in cut), total,
                     [s.path.name for s in cut])


def _replace_text_checked(path: Path, text: str) -> None:
    try:
        _replace_text(path, text)
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write {path.name} ({exc.strerror}): it needs "
                      f"{len(text.encode())} bytes free") from None


def _rewrite(scan: McapScan) -> None:
    """``scan``'s messages as a closed, indexed MCAP file in its place."""
    work = scan.path.parent / ".recover"
    need = scan.good_end + 65536     # the kept records, their index and summary
    free = shutil.disk_usage(scan.path.parent).free
    if free < need:
        raise OSError(28, f"{scan.path.name}: rewriting it needs about {need} bytes free on its "
                          f"disk, {free} are; make room and run it again (nothing was changed)")
    shutil.rmtree(work, ignore_errors=True)
    try:
        store = typestore()
        writer = Writer(work, version=8, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        conns = {cid: writer.add_connection(topic, msgtype, typestore=store)
                 for cid, (topic, msgtype) in sorted(scan.channels.items())}
        for cid, log_ns, pub_ns, data in scan.messages:
            _write_message(writer, conns[cid], log_ns, data, pub_ns)
        writer.close()
        os.replace(work / f"{work.name}.mcap", scan.path)
    except OSError as exc:
        raise OSError(exc.errno, f"{scan.path.name}: cannot rewrite it ({exc.strerror}): it "
                      f"needs about {need} bytes free on its disk (nothing was changed)") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _write_message(writer: Writer, conn, stamp_ns: int, data: bytes, publish_ns: int | None) -> None:
    """One message through rosbags' writer, with its MCAP publish_time if given (rosbags
    writes the stamp in both fields; the record is patched in the pending chunk)."""
    storage = writer.storage
    if storage.chunk.bio.tell() + len(data) + 40 > _CHUNK_MAX:
        storage.close_chunk()      # not inside rosbags' write: its record is patched below
    writer.write(conn, stamp_ns, data)
    if publish_ns is not None and publish_ns != stamp_ns:
        # the Message record: op u8, length u64, channel u16, sequence u32, log_time u64,
        # then publish_time u64
        at = storage.chunk.msgs[conn.id][-1][1] + 23
        storage.chunk.bio.getbuffer()[at:at + 8] = struct.pack("<Q", int(publish_ns))


@dataclass
class BagOdometry:
    """The /odom of a bag: header stamps, poses, session times (None: not recorded), and the
    names of files that were cut (read as far as they are whole)."""

    t_s: "object"
    xy_mm: "object"
    yaw_rad: "object"
    session_s: "object"
    cut: list


def read_odometry(path: Path | str, topic: str = "/odom") -> BagOdometry:
    """The nav_msgs/Odometry messages on ``topic`` of a rosbag2, in header-stamp order (evo
    reads bags by header stamp too), every file streamed: a file cut by a crash counts as far
    as it is whole. Bad input: ``UserError``."""
    import math

    import numpy as np

    from ..errors import UserError

    path = Path(path)
    try:
        scans = read_bag(path)
    except (ValueError, OSError) as exc:
        raise UserError(f"{path}: not a readable rosbag2: {getattr(exc, 'strerror', None) or exc}") from None
    topics = dict(_topics(scans))
    if topic not in topics:
        raise UserError(f"{path}: no topic {topic} (topics: {', '.join(sorted(topics)) or 'none'})")
    if topics[topic] != ROS_TYPES["/odom"]:
        raise UserError(f"{path}: {topic} is {topics[topic]}, not {ROS_TYPES['/odom']}")
    store = typestore()
    rows = []
    for s in scans:
        ids = {cid for cid, (t, _) in s.channels.items() if t == topic}
        for cid, log_ns, pub_ns, raw in s.messages:
            if cid not in ids:
                continue
            m = store.deserialize_cdr(raw, ROS_TYPES["/odom"])
            q, p = m.pose.pose.orientation, m.pose.pose.position
            yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
            rows.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, p.x * 1e3, p.y * 1e3,
                         yaw, pub_ns * 1e-9, pub_ns != log_ns))
    if not rows:
        raise UserError(f"{path}: no messages on {topic}")
    a = np.array(sorted(rows))
    session = a[:, 4] if a[:, 5].all() else None
    return BagOdometry(a[:, 0], a[:, 1:3], np.unwrap(a[:, 3]), session,
                       [s.path.name for s in scans if not s.complete])
