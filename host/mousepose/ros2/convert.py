"""Pose, health and rig -> ROS 2 messages (the Cyclone DDS structs of ``msgs``).

One construction serves both sinks: DDS writes these structs, and the rosbag2 writer stores
their CDR serialisation, which is byte for byte what a ROS 2 node would record.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from . import msgs
from .common import (BASE_FRAME, ODOM_FRAME, OdomSample, SensorDiagnostic,
                     covariance36)

def imu(stamp_ns: int, frame_id: str, wz_radps: float, wz_var: float) -> msgs.Imu:
    """sensor_msgs/Imu of a z-rate gyro: the angular velocity's z and its variance; x and y
    unknown (variance -1 would say "no data" for the whole vector, so a large one), no
    orientation and no acceleration (their covariance's first element -1, as sensor_msgs says)."""
    big = 1e6
    return msgs.Imu(
        header=msgs.Header(stamp=stamp(stamp_ns), frame_id=frame_id),
        orientation_covariance=[-1.0] + [0.0] * 8,
        angular_velocity=msgs.Vector3(z=float(wz_radps)),
        angular_velocity_covariance=[big, 0.0, 0.0, 0.0, big, 0.0, 0.0, 0.0, float(wz_var)],
        linear_acceleration_covariance=[-1.0] + [0.0] * 8)


def stamp(stamp_ns: int) -> msgs.Time:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return msgs.Time(sec=sec, nanosec=nsec)


def yaw_quaternion(yaw_rad: float) -> msgs.Quaternion:
    return msgs.Quaternion(x=0.0, y=0.0, z=math.sin(yaw_rad / 2), w=math.cos(yaw_rad / 2))


def odometry(s: OdomSample, frame_id: str = ODOM_FRAME,
             child_frame_id: str = BASE_FRAME) -> msgs.Odometry:
    return msgs.Odometry(
        header=msgs.Header(stamp=stamp(s.stamp_ns), frame_id=frame_id),
        child_frame_id=child_frame_id,
        pose=msgs.PoseWithCovariance(
            pose=msgs.Pose(position=msgs.Point(x=s.x_m, y=s.y_m, z=0.0),
                           orientation=yaw_quaternion(s.yaw_rad)),
            covariance=covariance36(s.pose_cov)),
        twist=msgs.TwistWithCovariance(
            twist=msgs.Twist(linear=msgs.Vector3(x=s.vx_mps, y=s.vy_mps, z=0.0),
                             angular=msgs.Vector3(x=0.0, y=0.0, z=s.wz_radps)),
            covariance=covariance36(s.twist_cov)),
    )


def transform(stamp_ns: int, parent: str, child: str, x_m: float, y_m: float,
              yaw_rad: float) -> msgs.TransformStamped:
    return msgs.TransformStamped(
        header=msgs.Header(stamp=stamp(stamp_ns), frame_id=parent),
        child_frame_id=child,
        transform=msgs.Transform(translation=msgs.Vector3(x=x_m, y=y_m, z=0.0),
                                 rotation=yaw_quaternion(yaw_rad)))


def odom_tf(s: OdomSample, frame_id: str = ODOM_FRAME,
            child_frame_id: str = BASE_FRAME) -> msgs.TFMessage:
    return msgs.TFMessage(transforms=[
        transform(s.stamp_ns, frame_id, child_frame_id, s.x_m, s.y_m, s.yaw_rad)])


def static_tf(stamp_ns: int, sensors_xy_yaw: Sequence[tuple[float, float, float]],
              parent: str = BASE_FRAME, prefix: str = "mouse_") -> msgs.TFMessage:
    """base_link -> mouse_i for each sensor (x_m, y_m, yaw_rad) of the rig."""
    return msgs.TFMessage(transforms=[
        transform(stamp_ns, parent, f"{prefix}{i}", x, y, a)
        for i, (x, y, a) in enumerate(sensors_xy_yaw)])


def diagnostics(stamp_ns: int, statuses: Iterable[SensorDiagnostic]) -> msgs.DiagnosticArray:
    return msgs.DiagnosticArray(
        header=msgs.Header(stamp=stamp(stamp_ns), frame_id=""),
        status=[msgs.DiagnosticStatus(
            level=d.level, name=d.name, message=d.message, hardware_id=d.hardware_id,
            values=[msgs.KeyValue(key=str(k), value=str(v)) for k, v in d.values.items()])
            for d in statuses])
