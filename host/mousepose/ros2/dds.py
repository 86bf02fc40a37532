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

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter, Publisher
from cyclonedds.sub import DataReader, Subscriber
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from . import msgs
from .names import dds_topic

DEFAULT_DOMAIN_ID = int(os.environ.get("ROS_DOMAIN_ID", "0"))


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


def participant(domain_id: int = DEFAULT_DOMAIN_ID, network: bool = False):
    """A DomainParticipant on ``domain_id``; loopback-only unless ``network``.

    Returns (domain, participant): keep the domain object alive as long as the participant.
    """
    domain = None if network else Domain(domain_id, loopback_config(domain_id))
    return domain, DomainParticipant(domain_id)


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
}


class Ros2Publisher:
    """Writers for the mousepose topics on one participant. ``names`` maps each role of
    ``TOPICS`` to the ROS topic it is published on (default: the role's own name); roles
    left out (e.g. ``/tf`` with ``--no-tf``) get no writer."""

    def __init__(self, domain_id: int = DEFAULT_DOMAIN_ID, network: bool = False,
                 names: Mapping[str, str] | None = None):
        self._domain, self.participant = participant(domain_id, network)
        self._publisher = Publisher(self.participant)
        self._writers = {}
        names = {role: role for role in TOPICS} if names is None else names
        for role, ros_name in names.items():
            _, mtype, qos = TOPICS[role]
            topic = Topic(self.participant, dds_topic(ros_name), mtype, qos=qos)
            self._writers[role] = DataWriter(self._publisher, topic, qos=qos)

    def write(self, role: str, message) -> None:
        self._writers[role].write(message)

    def close(self) -> None:
        self._writers.clear()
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
