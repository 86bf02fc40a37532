"""A real ROS 2 node (rclpy, Jazzy, rmw_fastrtps_cpp) for tests/test_ros2_real.py: subscribes to
/odom and /diagnostics, waits for COUNT odometry messages, and prints one JSON object with the
stamps it received and the node names the graph shows. Runs in its own venv (build/ros2-venv),
never imported by the test process."""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile


def main() -> int:
    count, timeout_s = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("mousepose_test_listener")
    got = {"odom": [], "diagnostics": [], "frames": set()}
    qos = QoSProfile(depth=10)

    def on_odom(m):
        got["odom"].append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
        got["frames"].add((m.header.frame_id, m.child_frame_id))

    def on_diag(m):
        got["diagnostics"].append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)

    node.create_subscription(Odometry, "/odom", on_odom, qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos)
    print(json.dumps({"ready": True}), flush=True)
    names = set()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and (len(got["odom"]) < count or len(got["diagnostics"]) < 2):
        rclpy.spin_once(node, timeout_sec=0.05)
        names |= {n for n, _ns in node.get_node_names_and_namespaces()}
    print(json.dumps({"odom": got["odom"], "diagnostics": got["diagnostics"],
                      "frames": sorted(got["frames"]), "nodes": sorted(names)}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
