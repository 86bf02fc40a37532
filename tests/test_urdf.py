"""`mousepose urdf`: a URDF of the rig for RViz2."""

import math
import subprocess
import sys

import pytest


def test_urdf_has_one_fixed_frame_per_sensor_at_its_mount(tmp_path):
    import xml.etree.ElementTree as ET

    rig = tmp_path / "rig.toml"
    rig.write_text("cpi = 1000\n[[sensor]]\nx_mm = 100.0\ny_mm = 75.0\nangle_deg = 90.0\n"
                   "[[sensor]]\nx_mm = -50.0\ny_mm = 0.0\nflip_y = true\n")
    out = tmp_path / "rig.urdf"

    proc = subprocess.run([sys.executable, "-m", "mousepose", "urdf", "--rig", str(rig),
                           "-o", str(out)], capture_output=True, text=True, timeout=60)

    assert proc.returncode == 0, proc.stderr
    robot = ET.parse(out).getroot()
    assert [link.get("name") for link in robot.iter("link")] == ["base_link", "mouse_0", "mouse_1"]
    joints = {j.find("child").get("link"): j for j in robot.iter("joint")}
    assert all(j.get("type") == "fixed" and j.find("parent").get("link") == "base_link"
               for j in joints.values())
    o = joints["mouse_0"].find("origin")
    assert [float(v) for v in o.get("xyz").split()] == [0.1, 0.075, 0.0]
    assert float(o.get("rpy").split()[2]) == pytest.approx(math.pi / 2)


def test_urdf_with_malformed_rig_gives_one_line(tmp_path):
    rig = tmp_path / "bad.toml"
    rig.write_text("cpi = 1000\n[[sensor]]\ny_mm = 1\n")

    proc = subprocess.run([sys.executable, "-m", "mousepose", "urdf", "--rig", str(rig)],
                          capture_output=True, text=True, timeout=60)

    assert proc.returncode != 0
    assert len(proc.stderr.strip().splitlines()) == 1 and "missing x_mm" in proc.stderr
