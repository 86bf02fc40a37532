"""Frame ids and topic names, as a ROS 2 user configures them (REP-105 defaults).

- ``frame_id`` (``odom``) and ``child_frame_id`` (``base_link``): the odometry's frames, and
  the ``/tf`` transform between them; ``sensor_frame_prefix`` (``mouse_``) + i: each sensor's
  frame under ``child_frame_id`` on ``/tf_static``.
- ``odom_topic`` (``odom``): relative names are resolved under ``namespace``, as a ROS 2 node's
  would be (``namespace = robot1`` -> ``/robot1/odom``); an absolute name (``/wheel/odom``) is
  taken as is. ``/tf``, ``/tf_static`` and ``/diagnostics`` stay absolute: tf2 listeners and
  the diagnostic aggregator listen there whatever a node's namespace is.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
ROLES = ("/odom", "/tf", "/tf_static", "/diagnostics")


class Ros2NameError(ValueError):
    """A frame id or topic name ROS 2 would reject."""


def _check_topic(name: str, what: str) -> None:
    tokens = name.strip("/").split("/")
    if not name.strip("/") or "//" in name or name.endswith("/") or \
            not all(_TOKEN.match(t) for t in tokens):
        raise Ros2NameError(f"{what} {name!r} is not a valid ROS 2 name (tokens of letters, digits "
                         "and _, not starting with a digit, separated by single /)")


def _check_frame(name: str, what: str) -> None:
    if not name or name.startswith("/") or any(c.isspace() for c in name):
        raise Ros2NameError(f"{what} {name!r} is not a valid frame id (no leading /, no spaces)")


@dataclass(frozen=True)
class Ros2Names:
    frame_id: str = "odom"
    child_frame_id: str = "base_link"
    sensor_frame_prefix: str = "mouse_"
    odom_topic: str = "odom"
    namespace: str = ""

    def __post_init__(self):
        _check_frame(self.frame_id, "frame_id")
        _check_frame(self.child_frame_id, "child_frame_id")
        _check_frame(self.sensor_frame_prefix + "0", "sensor_frame_prefix")
        if self.frame_id == self.child_frame_id:
            raise Ros2NameError(f"frame_id and child_frame_id are both {self.frame_id!r}")
        _check_topic(self.odom_topic, "odom_topic")
        if self.namespace:
            _check_topic(self.namespace, "namespace")

    @property
    def node_namespace(self) -> str:
        """The namespace of the node `ros2 node list` shows (``/`` when there is none)."""
        return "/" + self.namespace.strip("/")

    def sensor_frame(self, i: int) -> str:
        return f"{self.sensor_frame_prefix}{i}"

    def topic(self, role: str) -> str:
        """The ROS topic name of ``role`` (one of ``ROLES``)."""
        if role != "/odom":
            return role
        if self.odom_topic.startswith("/"):
            return self.odom_topic
        ns = self.namespace.strip("/")
        return f"/{ns}/{self.odom_topic}" if ns else f"/{self.odom_topic}"

    def topics(self) -> dict[str, str]:
        return {role: self.topic(role) for role in ROLES}


def dds_topic(ros_name: str) -> str:
    """The DDS topic of a ROS 2 topic (``/odom`` -> ``rt/odom``), as rmw implementations map it."""
    return "rt" + ros_name
