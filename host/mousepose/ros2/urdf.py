"""URDF of a rig for RViz2: ``base_link`` plus one fixed frame ``mouse_i`` per sensor.

The sensor frames match the static TF the daemon publishes (``mouse_i`` at the sensor point,
turned by its mount angle); a mirrored chip (``flip_y``) is noted in the joint's comment, since
a URDF frame is always right-handed.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

from ..pose.rig import Rig
from .names import Ros2Names

SENSOR_BOX_M = (0.02, 0.015, 0.006)


def rig_urdf(rig: Rig, robot_name: str = "mousepose", names: Ros2Names = Ros2Names()) -> str:
    """``names.child_frame_id`` with one ``names.sensor_frame(i)`` per sensor: the same
    frames `mousepose run` puts on /tf_static."""
    base = names.child_frame_id
    half = float(abs(rig.positions_mm).max()) / 1000 + 0.03  # deck covers every sensor
    lines = [
        '<?xml version="1.0"?>',
        f"<robot name={quoteattr(robot_name)}>",
        f'  <link name="{base}">',
        "    <visual>",
        f'      <geometry><box size="{2 * half:.4f} {2 * half:.4f} 0.005"/></geometry>',
        '      <material name="deck"><color rgba="0.6 0.6 0.65 0.6"/></material>',
        "    </visual>",
        "  </link>",
    ]
    for i in range(rig.n_sensors):
        x, y = (float(v) / 1000 for v in rig.positions_mm[i])
        yaw = float(rig.angles_rad[i])
        flip = bool(rig.flip_y[i])
        name = names.sensor_frame(i)
        lines += [
            f'  <link name="{name}">',
            "    <visual>",
            '      <geometry><box size="{:.3f} {:.3f} {:.3f}"/></geometry>'.format(*SENSOR_BOX_M),
            '      <material name="sensor"><color rgba="0.9 0.3 0.1 1"/></material>',
            "    </visual>",
            "  </link>",
            f"  <!-- sensor {i}: angle {math.degrees(yaw):.3f} deg, flip_y {str(flip).lower()},"
            f" scale {float(rig.scale[i]):.5f} -->",
            f'  <joint name="{base}_to_{name}" type="fixed">',
            f'    <parent link="{base}"/>',
            f'    <child link="{name}"/>',
            f'    <origin xyz="{x:.5f} {y:.5f} 0" rpy="0 0 {yaw:.6f}"/>',
            "  </joint>",
        ]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
