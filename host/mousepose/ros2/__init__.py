"""ROS 2 without a ROS install: message types, DDS publishing, rosbag2 (MCAP), URDF.

``msgs`` and ``dds`` need the optional ``cyclonedds`` package, ``bag`` needs ``rosbags``;
import them only where used.
"""
