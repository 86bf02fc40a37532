"""`mousepose_node`: the daemon as a real ROS 2 node, for robots that have ROS 2 (rclpy).

    mousepose_node --ros-args -p port:=/dev/ttyACM0 -p rig:=/etc/mousepose/rig.toml \\
        -r __ns:=/robot1 -r odom:=wheel_odom
    mousepose_node --ros-args --params-file config/mousepose.yaml   (the ros2/ package's)
    mousepose_node --help                                           (works without rclpy)

The same daemon as `mousepose run` (connector, timeline, estimator, self-calibration, health,
capture/TUM/bag outputs), with rclpy publishers instead of the DDS-direct path: ``odom_topic``
(nav_msgs/Odometry, relative: it follows the node's namespace and remappings),
``/diagnostics``, ``/tf`` (odom -> base_link) when tf2_msgs is installed and ``publish_tf`` is
true, and ``/tf_static`` (base_link -> ``sensor_frame_prefix`` + i, transient local, as tf2's
static broadcaster) unless ``publish_tf_static`` is false (robot_state_publisher with
`mousepose urdf`'s URDF says the same). A ``~/reset_pose`` service (std_srvs/Trigger) puts the
pose back at the origin. ``PARAMS`` is every parameter with its default and meaning; the
ros2/ package's config/mousepose.yaml lists the same (tests/test_ros2_package.py checks it).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

# name: (default, meaning). 0 for a health threshold: the rig file's [health] value, else the
# daemon's default (HealthThresholds), as `mousepose run` without the option.
PARAMS: dict[str, tuple[object, str]] = {
    "port": ("", "serial device or pySerial URL (/dev/ttyACM0, /dev/mousepose, sim://...)"),
    "rig": ("", "rig file, or a built-in rig name (paper3, rect4, ring8)"),
    "baud": (1_000_000, "serial baud rate"),
    "frame_id": ("odom", "odometry frame (REP-105)"),
    "child_frame_id": ("base_link", "robot body frame"),
    "sensor_frame_prefix": ("mouse_", "sensor i's frame on /tf_static is this + i"),
    "odom_topic": ("odom", "nav_msgs/Odometry topic (relative: under the node's namespace)"),
    "publish_rate": (50.0, "odometry messages per second (0 < rate <= 1000)"),
    "publish_tf": (True, "odom -> base_link on /tf (false when robot_localization publishes it)"),
    "publish_tf_static": (True, "base_link -> sensor frames on /tf_static (false when "
                                "robot_state_publisher has `mousepose urdf`'s URDF)"),
    "stamp": ("host", "message stamps: host (device clock mapped to host time) or device"),
    "frame_rate": (0, "device SAMPLE rate in Hz (0: the device's default, 1000)"),
    "cpi": (0, "sensor resolution to configure (0: the device's default)"),
    "self_cal": ("on", "per-sensor scale from redundancy: off, track (report) or on (use)"),
    "quality_min": (0, "IMAGE_QUALITY below this degrades a sensor (0: rig file, else 12)"),
    "stale_ms": (0.0, "no frame for this long: stale (0: rig file, else 250)"),
    "frozen_frames": (0, "frames without motion while others move: stale (0: rig file, else 50)"),
    "hold_ms": (0.0, "a degradation holds the state this long (0: rig file, else 500)"),
    "reconnect": (True, "reopen the port when the link is lost (false: the node exits)"),
    "out": ("", "folder for capture.bin and pose.tum (empty: none)"),
    "bag": ("", "rosbag2 (MCAP) folder to record the messages to (empty: none; must not exist)"),
}


def usage() -> str:
    """What ``--help`` prints: the parameters, their defaults and meanings (no rclpy needed)."""
    lines = ["usage: mousepose_node [--ros-args -p NAME:=VALUE ... | --params-file FILE]",
             "",
             "The mousepose daemon as a ROS 2 node (rclpy from your ROS 2 install: Humble or",
             "newer). Publishes odom_topic (nav_msgs/Odometry), /tf, /tf_static and /diagnostics;",
             "service ~/reset_pose (std_srvs/Trigger). Without ROS 2: `mousepose run --ros2`.",
             "", "parameters:"]
    for name, (default, text) in PARAMS.items():
        shown = repr(default) if isinstance(default, str) else str(default).lower() \
            if isinstance(default, bool) else default
        lines.append(f"  {name} ({shown}): {text}")
    return "\n".join(lines)


def _stamp(msg_time_cls, stamp_ns: int):
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return msg_time_cls(sec=sec, nanosec=nsec)


class RclpySink:
    """A daemon output sink publishing through an rclpy node."""

    def __init__(self, node, names, tf: bool):
        from builtin_interfaces.msg import Time
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry

        self.node, self.names, self._Time = node, names, Time
        self._odom = node.create_publisher(Odometry, names.odom_topic, 10)
        self._diag = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._tf = None
        if tf:
            try:
                from tf2_msgs.msg import TFMessage
            except ImportError:
                node.get_logger().warning("tf2_msgs is not installed: no /tf")
            else:
                self._tf = node.create_publisher(TFMessage, "/tf", 100)

    def static_transforms(self, rig) -> None:
        """base_link -> sensor i (its mount: x, y, angle) once on /tf_static, latched (transient
        local, depth 1, as tf2_ros.StaticTransformBroadcaster), the DDS path's transforms."""
        from geometry_msgs.msg import TransformStamped
        from rclpy.qos import DurabilityPolicy, QoSProfile
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.node.get_logger().warning("tf2_msgs is not installed: no /tf_static")
            return
        qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._tf_static = self.node.create_publisher(TFMessage, "/tf_static", qos)
        stamp = self.node.get_clock().now().to_msg()
        out = []
        for i, ((x_mm, y_mm), a) in enumerate(zip(rig.positions_mm, rig.angles_rad)):
            ts = TransformStamped()
            ts.header.stamp, ts.header.frame_id = stamp, self.names.child_frame_id
            ts.child_frame_id = self.names.sensor_frame(i)
            ts.transform.translation.x, ts.transform.translation.y = float(x_mm) * 1e-3, float(y_mm) * 1e-3
            ts.transform.rotation.z, ts.transform.rotation.w = math.sin(a / 2), math.cos(a / 2)
            out.append(ts)
        self._tf_static.publish(TFMessage(transforms=out))

    def odometry(self, stamp_ns: int, row) -> None:
        from nav_msgs.msg import Odometry

        from ..ros2.common import covariance36

        m = Odometry()
        m.header.stamp = _stamp(self._Time, stamp_ns)
        m.header.frame_id = self.names.frame_id
        m.child_frame_id = self.names.child_frame_id
        p = m.pose.pose
        p.position.x, p.position.y = row.x_m, row.y_m
        p.orientation.z, p.orientation.w = math.sin(row.yaw_rad / 2), math.cos(row.yaw_rad / 2)
        m.pose.covariance = covariance36(row.pose_cov)
        t = m.twist.twist
        t.linear.x, t.linear.y, t.angular.z = (float(v) for v in row.twist)
        m.twist.covariance = covariance36(row.twist_cov)
        self._odom.publish(m)
        if self._tf is not None:
            from geometry_msgs.msg import TransformStamped
            from tf2_msgs.msg import TFMessage

            ts = TransformStamped()
            ts.header = m.header
            ts.child_frame_id = m.child_frame_id
            ts.transform.translation.x, ts.transform.translation.y = row.x_m, row.y_m
            ts.transform.rotation = p.orientation
            self._tf.publish(TFMessage(transforms=[ts]))

    def status(self, stamp_ns: int, health, info, link: dict, clock: dict) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        from .outputs import diagnostic_entries

        arr = DiagnosticArray()
        arr.header.stamp = _stamp(self._Time, stamp_ns)
        for d in diagnostic_entries(health, info, dict(link), dict(clock)):
            arr.status.append(DiagnosticStatus(
                level=bytes([d.level]), name=d.name, message=d.message, hardware_id=d.hardware_id,
                values=[KeyValue(key=str(k), value=str(v)) for k, v in d.values.items()]))
        self._diag.publish(arr)

    def close(self) -> None:
        pass


def options_from_params(p: dict):
    """RunOptions from the node's parameter values (a UserError for a bad one)."""
    from ..errors import UserError
    from ..io.rigfile import load_health, load_rig
    from ..ros2.names import Ros2NameError, Ros2Names
    from .health import HealthThresholds
    from .options import STAMPS, RunOptions, checked_publish_rate

    if not p["port"] or not p["rig"]:
        raise UserError("set the parameters port and rig (-p port:=/dev/ttyACM0 -p rig:=rig.toml)")
    if p["stamp"] not in STAMPS:
        raise UserError(f"stamp must be one of {', '.join(STAMPS)}, not {p['stamp']!r}")
    if p["self_cal"] not in ("off", "track", "on"):
        raise UserError(f"self_cal must be off, track or on, not {p['self_cal']!r}")
    th = load_health(p["rig"])
    th.update({k: p[k] for k in ("quality_min", "stale_ms", "frozen_frames", "hold_ms") if p[k]})
    try:
        names = Ros2Names(frame_id=p["frame_id"], child_frame_id=p["child_frame_id"],
                          sensor_frame_prefix=p["sensor_frame_prefix"], odom_topic=p["odom_topic"])
    except Ros2NameError as exc:
        raise UserError(str(exc)) from None
    out = Path(p["out"]) if p["out"] else None
    return RunOptions(port=p["port"], rig=load_rig(p["rig"]), baud=int(p["baud"]),
                      frame_hz=int(p["frame_rate"]) or None, cpi=int(p["cpi"]) or None,
                      publish_hz=checked_publish_rate(float(p["publish_rate"])), names=names,
                      tf=bool(p["publish_tf"]), stamp=p["stamp"], self_cal=p["self_cal"],
                      thresholds=HealthThresholds(**th), reconnect=bool(p["reconnect"]),
                      capture=out / "capture.bin" if out else None,
                      tum=out / "pose.tum" if out else None,
                      bag=Path(p["bag"]) if p["bag"] else None)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv if argv is None else argv
    ours = args[1:args.index("--ros-args")] if "--ros-args" in args else args[1:]
    if "-h" in ours or "--help" in ours:    # ROS's own arguments come after --ros-args
        print(usage())
        return 0
    try:
        import rclpy
        from std_srvs.srv import Trigger
    except ImportError:
        print("mousepose_node: rclpy is not importable: source your ROS 2 setup (Humble or newer: "
              ". /opt/ros/humble/setup.bash, or install ros-jazzy-rclpy from PyPI), or use "
              "`mousepose run --ros2` (no ROS needed); mousepose_node --help lists the "
              "parameters", file=sys.stderr)
        return 2
    from ..errors import UserError
    from .loop import Daemon

    rclpy.init(args=args)
    node = rclpy.create_node("mousepose")
    p = {k: node.declare_parameter(k, v).value for k, (v, _) in PARAMS.items()}
    try:
        opts = options_from_params(p)
        sink = RclpySink(node, opts.names, opts.tf)
        if p["publish_tf_static"]:
            sink.static_transforms(opts.rig)
        daemon = Daemon(opts, log=lambda line: node.get_logger().info(line),
                        view=lambda d: rclpy.spin_once(node, timeout_sec=0), sinks=[sink],
                        view_every_s=0.0)

        def reset_pose(_request, response):
            daemon.reset_pose()
            response.success, response.message = True, "pose reset to the origin"
            return response

        node.create_service(Trigger, "~/reset_pose", reset_pose)
        daemon.run()
    except UserError as exc:
        print(f"mousepose_node: {exc}", file=sys.stderr)
        return exc.exit_code
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
