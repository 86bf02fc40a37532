"""For tests/test_ros2_real.py: talks to `mousepose_node` as a ROS 2 user would. Waits for
COUNT messages on /robot1/odom, calls /robot1/mousepose/reset_pose, waits for three more, and
prints one JSON object. Runs in the ROS venv (build/ros2-venv)."""

import json
import sys
import time

import rclpy
from nav_msgs.msg import Odometry
from std_srvs.srv import Trigger


def main() -> int:
    count, timeout_s = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("mousepose_test_probe")
    xs, stamps = [], []

    def on_odom(m):
        xs.append(m.pose.pose.position.x)
        stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)

    node.create_subscription(Odometry, "/robot1/odom", on_odom, 10)
    print(json.dumps({"ready": True}), flush=True)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and len(xs) < count:
        rclpy.spin_once(node, timeout_sec=0.05)
    graph = sorted(f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces())
    before = list(xs)
    client = node.create_client(Trigger, "/robot1/mousepose/reset_pose")
    answer = None
    if client.wait_for_service(timeout_sec=timeout_s):
        fut = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout_s)
        answer = fut.result().success if fut.result() else None
    xs.clear()
    while time.monotonic() < deadline and len(xs) < 3:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({"before": before, "stamps": stamps, "graph": graph, "reset": answer,
                      "after": xs}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
