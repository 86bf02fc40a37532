<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mousepose</name>
  <version>0.1.0</version>
  <description>
    2-D odometry (x, y, yaw) from N synchronised optical mouse sensors on an Arduino: the
    mousepose daemon as an rclpy node (nav_msgs/Odometry, /tf, /tf_static for the sensor frames,
    /diagnostics), a launch file with an optional robot_localization EKF, and parameter files.
    The node runs the mousepose Python package (pip install mousepose, or the wheel built by
    tools/wheel, which carries the firmware for `mousepose flash`).
  </description>
  <maintainer email="maintainers@users.noreply.mousepose.example">mousepose maintainers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- the mousepose library's own dependencies (rosdep keys) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <!-- the EKF of launch/mousepose.launch.py (use_ekf:=true) -->
  <exec_depend>robot_localization</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
