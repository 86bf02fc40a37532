"""`mousepose_node`: the daemon as a real ROS 2 node, for robots that have ROS 2 (rclpy).

    mousepose_node --ros-args -p port:=/dev/ttyACM0 -p rig:=/etc/mousepose/rig.toml \\
        -r __ns:=/robot1 -r odom:=wheel_odom

The same daemon as `mousepose run` (connector, timeline, estimator, health, TUM/capture
outputs), with rclpy publishers instead of the DDS-direct path: ``odom`` (nav_msgs/Odometry,
relative: it follows the node's namespace and remappings), ``/diagnostics``, and ``/tf`` when
tf2_msgs is installed and ``publish_tf`` is true. A ``~/reset_pose`` service (std_srvs/Trigger)
puts the pose back at the origin. Parameters: ``port``, ``rig``, ``baud``, ``frame_id``,
``child_frame_id``, ``publish_rate``, ``publish_tf``, ``stamp`` (host|device), ``out`` (a folder
for capture.bin and pose.tum, empty: none). Messages are built from the same ``OdomRow`` and
health figures as the DDS path (``mousepose.daemon.outputs``).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

PARAMS = {"port": "", "rig": "", "baud": 1_000_000, "frame_id": "odom",
          "child_frame_id": "base_link", "publish_rate": 50.0, "publish_tf": True,
          "stamp": "host", "out": ""}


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
        self._odom = node.create_publisher(Odometry, "odom", 10)
        self._diag = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._tf = None
        if tf:
            try:
                from tf2_msgs.msg import TFMessage
            except ImportError:
                node.get_logger().warning("tf2_msgs is not installed: no /tf")
            else:
                self._tf = node.create_publisher(TFMessage, "/tf", 100)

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


def main(argv: list[str] | None = None) -> int:
    try:
        import rclpy
        from std_srvs.srv import Trigger
    except ImportError:
        print("mousepose_node: rclpy is not importable: source your ROS 2 setup (or install "
              "ros-jazzy-rclpy), or use `mousepose run --ros2` (no ROS needed)", file=sys.stderr)
        return 2
    from ..errors import UserError
    from ..io.rigfile import load_rig
    from ..ros2.names import Ros2Names
    from .loop import Daemon
    from .options import RunOptions, checked_publish_rate

    rclpy.init(args=sys.argv if argv is None else argv)
    node = rclpy.create_node("mousepose")
    p = {k: node.declare_parameter(k, v).value for k, v in PARAMS.items()}
    try:
        if not p["port"] or not p["rig"]:
            raise UserError("set the parameters port and rig (-p port:=/dev/ttyACM0 -p rig:=rig.toml)")
        out = Path(p["out"]) if p["out"] else None
        names = Ros2Names(frame_id=p["frame_id"], child_frame_id=p["child_frame_id"])
        opts = RunOptions(port=p["port"], rig=load_rig(p["rig"]), baud=int(p["baud"]),
                          publish_hz=checked_publish_rate(float(p["publish_rate"])), names=names,
                          tf=bool(p["publish_tf"]), stamp=p["stamp"],
                          capture=out / "capture.bin" if out else None,
                          tum=out / "pose.tum" if out else None)
        sink = RclpySink(node, names, opts.tf)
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
