"""What every ROS 2 path shares and needs no DDS library: the pose and diagnostic records the
daemon hands over, ROS's 6x6 covariance layout, the REP-105 frame names. ``convert`` builds
Cyclone DDS structs from these, ``node`` rclpy messages."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

# Variance reported for the degrees of freedom a planar sensor does not measure (z, roll,
# pitch and their rates): large, so a fusion filter (robot_localization) ignores them.
UNMEASURED_VARIANCE = 1e6
_PLANAR_INDEX = (0, 1, 5)  # x, y, yaw in ROS's 6x6 (x, y, z, rot x, rot y, rot z) order

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"


@dataclass
class OdomSample:
    """One pose estimate in the odom frame, SI units."""

    stamp_ns: int
    x_m: float
    y_m: float
    yaw_rad: float
    vx_mps: float = 0.0          # body-frame twist
    vy_mps: float = 0.0
    wz_radps: float = 0.0
    pose_cov: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))   # x, y, yaw
    twist_cov: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # vx, vy, wz


@dataclass
class SensorDiagnostic:
    name: str                    # e.g. "mousepose sensor 0"
    level: int                   # 0 OK, 1 WARN, 2 ERROR, 3 STALE (diagnostic_msgs)
    message: str
    hardware_id: str = ""
    values: Mapping[str, object] = field(default_factory=dict)


def covariance36(cov3: np.ndarray) -> list[float]:
    out = np.zeros((6, 6))
    for i in (2, 3, 4):
        out[i, i] = UNMEASURED_VARIANCE
    idx = np.array(_PLANAR_INDEX)
    out[np.ix_(idx, idx)] = cov3
    return [float(v) for v in out.ravel()]
