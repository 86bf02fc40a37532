"""What `mousepose run` is asked to do: the port, the rig, the outputs, the limits."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..device.link import DEFAULT_BAUD
from ..errors import UserError
from ..pose.rig import Rig
from ..ros2.names import Ros2Names
from .health import HealthThresholds

STAMPS = ("host", "device")

# The loop estimates the frames that gathered in the port's buffer once per step. Each step
# has a fixed cost (a few hundred small array operations, mostly on cold caches), so the
# daemon's CPU is close to proportional to the step rate (README "Daemon cost").
MAX_PUBLISH_HZ = 1000.0  # the default tick: one message per frame at most
FILES_STEP_MS = 100.0    # nothing consumes messages live: TUM, bag and capture only
MIN_STEP_MS = 5.0
# What may wait in the kernel between two reads: Linux's tty layer holds 4 KB (N_TTY_BUF_SIZE)
# before it throttles the USB serial driver, and the board's USB bridge then drops bytes.
PORT_BUDGET_BYTES = 2048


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
    step_ms: float | None = None  # batch period; None: see ``step_period_ms``
    thresholds: HealthThresholds = field(default_factory=HealthThresholds)
    names: Ros2Names = field(default_factory=Ros2Names)   # frames and topics
    tf: bool = True               # publish /tf odom -> base_link (off: an EKF publishes it)
    stamp: str = "host"           # message stamps: "host" (mapped device time) or "device"
    foxglove_port: int | None = None   # live view on ws://127.0.0.1:PORT (None: off)
    self_cal: str = "on"          # per-sensor relative scale from redundancy: off | track | on
    fusion: bool = True           # a device with a gyro: heading fused (off: the mice alone, /imu raw)


def step_period_ms(opts: RunOptions, live: bool, n: int, frame_hz: float) -> float:
    """The batch period. ``opts.step_ms`` if set; else one step per publish period when
    something consumes messages live (DDS, Foxglove, an rclpy node), so a
    message waits at most one period in the port's buffer, and 100 ms when the outputs are
    files only (their content does not depend on the step). In both cases no longer than it
    takes the stream to put 2 KB in the port's buffer (SAMPLEs are 13 + 10 n wire bytes,
    spec S9: 48 ms at N = 3 and 1000 frames/s), and between 5 and 100 ms."""
    if opts.step_ms is not None:
        return float(opts.step_ms)
    ms = 1000.0 / opts.publish_hz if live else FILES_STEP_MS
    ms = min(ms, 1000.0 * PORT_BUDGET_BYTES / ((13 + 10 * n) * max(float(frame_hz), 1.0)))
    return min(max(ms, MIN_STEP_MS), FILES_STEP_MS)


def checked_publish_rate(rate: float) -> float:
    """``rate`` (Hz) if it is a publish rate the daemon can keep; a UserError otherwise."""
    if not 0 < rate <= MAX_PUBLISH_HZ:    # NaN fails too
        raise UserError(f"publish rate must be above 0 and at most {MAX_PUBLISH_HZ:g} Hz, "
                        f"not {rate:g}")
    return float(rate)
