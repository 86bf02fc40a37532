"""Publish ROS 2 topics through Cyclone DDS, pinned to loopback unless told otherwise.

Topics (ROS 2 name -> DDS topic): ``/odom`` -> ``rt/odom`` (nav_msgs/Odometry), ``/tf`` ->
``rt/tf`` and ``/tf_static`` -> ``rt/tf_static`` (tf2_msgs/TFMessage), ``/diagnostics`` ->
``rt/diagnostics`` (diagnostic_msgs/DiagnosticArray). QoS are the ROS 2 defaults (reliable,
volatile, keep last 10); ``/tf`` keeps 100 like tf2's broadcaster and ``/tf_static`` is
transient-local keep-last-1 like its static broadcaster, so late joiners (RViz2) get it.

Network policy: by default the domain uses only 127.0.0.1 with multicast off and the loopback
address as its only discovery peer, so nothing leaves the machine. ``network=True`` (the
``--dds-network`` option) hands configuration to Cyclone's own defaults or ``CYCLONEDDS_URI``,
for a real robot whose ROS 2 machines are on a LAN.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

from cyclonedds._clayer import ddspy_write
from cyclonedds.core import DDSException, Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter, Publisher
from cyclonedds.sub import DataReader, Subscriber
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from . import msgs
from .names import dds_topic

# a malformed $ROS_DOMAIN_ID must not fail the import: `mousepose run --ros2` checks it
DEFAULT_DOMAIN_ID = int(os.environ["ROS_DOMAIN_ID"]) if os.environ.get("ROS_DOMAIN_ID", "").strip().isdigit() else 0


def loopback_config(domain_id: int) -> str:
    """Cyclone DDS XML: loopback interface only, no multicast, unicast discovery on 127.0.0.1."""
    return (
        "<CycloneDDS><Domain Id=\"{id}\"><General>"
        "<Interfaces><NetworkInterface address=\"127.0.0.1\"/></Interfaces>"
        "<AllowMulticast>false</AllowMulticast></General>"
        "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
        "<MaxAutoParticipantIndex>60</MaxAutoParticipantIndex>"
        "<Peers><Peer address=\"127.0.0.1\"/></Peers></Discovery>"
        "</Domain></CycloneDDS>"
    ).format(id=domain_id)


def gid(entity) -> "msgs.Gid":
    """An entity's ROS 2 GID: its 16-byte DDS GUID (rmw_cyclonedds)."""
    return msgs.Gid(data=list(entity.guid.bytes))


def participant(domain_id: int = DEFAULT_DOMAIN_ID, network: bool = False):
    """A DomainParticipant on ``domain_id``; loopback-only unless ``network``.

    Returns (domain, participant): keep the domain object alive as long as the participant.
    """
    domain = None if network else _loopback_domain(domain_id)
    return domain, DomainParticipant(domain_id)


_DOMAINS: dict[int, Domain] = {}


def _loopback_domain(domain_id: int) -> Domain:
    # one configured Domain per id and process: Cyclone refuses a second one (a test's reader
    # and the publisher in one process share it)
    if domain_id not in _DOMAINS:
        _DOMAINS[domain_id] = Domain(domain_id, loopback_config(domain_id))
    return _DOMAINS[domain_id]


QOS_DEFAULT = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(10),
)
QOS_TF = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(100),
)
# rmw_dds_common's graph topic: every rmw participant says which nodes it hosts and their
# readers and writers; `ros2 node list` and `ros2 topic info` read it.
DISCOVERY_TOPIC = "ros_discovery_info"
QOS_DISCOVERY = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
)
QOS_TF_STATIC = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
)

TOPICS = {
    # ROS name: (DDS topic name, type, QoS)
    "/odom": ("rt/odom", msgs.Odometry, QOS_DEFAULT),
    "/tf": ("rt/tf", msgs.TFMessage, QOS_TF),
    "/tf_static": ("rt/tf_static", msgs.TFMessage, QOS_TF_STATIC),
    "/diagnostics": ("rt/diagnostics", msgs.DiagnosticArray, QOS_DEFAULT),
    "/imu": ("rt/imu", msgs.Imu, QOS_DEFAULT),    # a device with a gyro only (issue 25)
}


class Ros2Publisher:
    """Writers for the mousepose topics on one participant. ``names`` maps each role of
    ``TOPICS`` to the ROS topic it is published on (default: the role's own name); roles
    left out (e.g. ``/tf`` with ``--no-tf``) get no writer."""

    def __init__(self, domain_id: int = DEFAULT_DOMAIN_ID, network: bool = False,
                 names: Mapping[str, str] | None = None, node_name: str = "mousepose",
                 node_namespace: str = "/"):
        self._domain, self.participant = participant(domain_id, network)
        self._publisher = Publisher(self.participant)
        self._writers = {}
        names = ({role: role for role in TOPICS if role != "/imu"}   # /imu: a gyro's, asked for
                 if names is None else names)
        for role, ros_name in names.items():
            _, mtype, qos = TOPICS[role]
            topic = Topic(self.participant, dds_topic(ros_name), mtype, qos=qos)
            self._writers[role] = DataWriter(self._publisher, topic, qos=qos)
        self._announce(node_name, node_namespace)

    def _announce(self, node_name: str, node_namespace: str) -> None:
        """Be a node in the ROS 2 graph: publish this participant's ParticipantEntitiesInfo
        (one node, its writers) on ros_discovery_info, as rmw_cyclonedds does."""
        topic = Topic(self.participant, DISCOVERY_TOPIC, msgs.ParticipantEntitiesInfo,
                      qos=QOS_DISCOVERY)
        self._graph = DataWriter(self._publisher, topic, qos=QOS_DISCOVERY)
        self._graph.write(msgs.ParticipantEntitiesInfo(
            gid=gid(self.participant),
            node_entities_info_seq=[msgs.NodeEntitiesInfo(
                node_namespace=node_namespace, node_name=node_name,
                writer_gid_seq=[gid(w) for w in self._writers.values()])]))

    def write(self, role: str, message) -> None:
        self._writers[role].write(message)

    def write_cdr(self, role: str, data: bytes) -> None:
        """Write a message already serialised to CDR (``ros2.cdr``), as ``DataWriter.write``
        does after its own serialisation: Cyclone DDS's Python binding has no public call for
        this, so its C-layer write is used, on the writer's handle; the representation must
        be the type's native XCDR1 (the writers are created that way above)."""
        w = self._writers[role]
        if w._use_version_2:
            raise RuntimeError(f"{role}: the writer uses XCDR2, the packed message is XCDR1")
        if ddspy_write(w._ref, data.ljust(-(-len(data) // 4) * 4, b"\0")) < 0:
            raise DDSException(-1, f"writing {role}")

    def close(self) -> None:
        self._writers.clear()
        self._graph = None
        self.participant = None
        self._domain = None


class Ros2Subscriber:
    """Readers for a chosen set of mousepose topics (for tests and `mousepose ros2-echo`)."""

    def __init__(self, topics: Sequence[str], domain_id: int = DEFAULT_DOMAIN_ID,
                 network: bool = False, types: Mapping[str, str] | None = None):
        """``topics``: ROS topic names; ``types`` maps a name that is not a role of ``TOPICS``
        (a renamed topic, e.g. ``/robot1/odom``) to the role whose type it carries."""
        self._domain, self.participant = participant(domain_id, network)
        self._subscriber = Subscriber(self.participant)
        self.readers = {}
        for ros_name in topics:
            _, mtype, qos = TOPICS[(types or {}).get(ros_name, ros_name)]
            topic = Topic(self.participant, dds_topic(ros_name), mtype, qos=qos)
            self.readers[ros_name] = DataReader(self._subscriber, topic, qos=qos)

    def take(self, ros_topic: str, n: int = 100) -> list:
        return list(self.readers[ros_topic].take(N=n))
