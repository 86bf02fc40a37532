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
    """ROS's row-major 6x6 covariance from a planar (x, y, yaw) 3x3 one; the unmeasured
    z, roll and pitch get ``UNMEASURED_VARIANCE``."""
    out = _COV36_BASE.copy()
    out[_COV36_AT] = np.asarray(cov3, float).ravel()
    return out.tolist()


_COV36_BASE = np.zeros(36)
_COV36_BASE[[14, 21, 28]] = UNMEASURED_VARIANCE        # (2, 2), (3, 3), (4, 4)
_COV36_AT = np.array([6 * i + j for i in _PLANAR_INDEX for j in _PLANAR_INDEX])
