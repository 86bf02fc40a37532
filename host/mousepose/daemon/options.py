"""What `mousepose run` is asked to do: the port, the rig, the outputs, the limits."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..device.link import DEFAULT_BAUD
from ..pose.rig import Rig
from ..ros2.names import Ros2Names
from .health import HealthThresholds

STAMPS = ("host", "device")


@dataclass
class RunOptions:
    port: str
    rig: Rig
    baud: int = DEFAULT_BAUD
    frame_hz: int | None = None
    cpi: int | None = None
    capture: Path | None = None
    capture_append: bool = False     # add a session to an existing capture (S11.2)
    tum: Path | None = None
    bag: Path | None = None
    ros2: bool = False
    dds_network: bool = False
    domain_id: int | None = None
    publish_hz: float = 50.0
    duration_s: float | None = None
    max_frames: int | None = None
    reconnect: bool = True
    link_timeout_s: float = 2.0
    step_ms: float = 20.0
    thresholds: HealthThresholds = field(default_factory=HealthThresholds)
    names: Ros2Names = field(default_factory=Ros2Names)   # frames and topics
    tf: bool = True               # publish /tf odom -> base_link (off: an EKF publishes it)
    stamp: str = "host"           # message stamps: "host" (mapped device time) or "device"
    foxglove_port: int | None = None   # live view on ws://127.0.0.1:PORT (None: off)
    self_cal: str = "on"          # per-sensor relative scale from redundancy: off | track | on
