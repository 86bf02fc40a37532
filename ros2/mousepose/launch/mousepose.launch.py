"""`ros2 launch mousepose mousepose.launch.py [params_file:=...] [namespace:=...] [use_ekf:=true]`

The mousepose node with its parameters file (config/mousepose.yaml by default); it publishes
/tf_static for the sensor frames itself (publish_tf_static). With use_ekf:=true also
robot_localization's ekf_node with config/ekf.yaml (fusing vx, vy, vyaw), and the node's
publish_tf is set false so the EKF alone owns odom -> base_link.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    config = PathJoinSubstitution([FindPackageShare("mousepose"), "config"])
    params_file = LaunchConfiguration("params_file")
    ekf_params_file = LaunchConfiguration("ekf_params_file")
    namespace = LaunchConfiguration("namespace")
    use_ekf = LaunchConfiguration("use_ekf")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=PathJoinSubstitution([config, "mousepose.yaml"]),
                              description="mousepose_node's parameters (every one: config/mousepose.yaml)"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of both nodes"),
        DeclareLaunchArgument("use_ekf", default_value="false",
                              description="also start robot_localization's EKF fusing the twist"),
        DeclareLaunchArgument("ekf_params_file", default_value=PathJoinSubstitution([config, "ekf.yaml"]),
                              description="the EKF's parameters"),
        # without the EKF: the parameters file as it is; with it: publish_tf forced false
        Node(package="mousepose", executable="mousepose_node", name="mousepose",
             namespace=namespace, output="screen", parameters=[params_file],
             condition=UnlessCondition(use_ekf)),
        Node(package="mousepose", executable="mousepose_node", name="mousepose",
             namespace=namespace, output="screen", parameters=[params_file, {"publish_tf": False}],
             condition=IfCondition(use_ekf)),
        Node(package="robot_localization", executable="ekf_node", name="ekf_filter_node",
             namespace=namespace, output="screen", parameters=[ekf_params_file],
             condition=IfCondition(use_ekf)),
    ])
