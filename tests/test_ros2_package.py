"""The ROS 2 package in ros2/mousepose (ament_python): its manifest, parameters file and launch
file agree with the node, and colcon (colcon-core + colcon-ros from PyPI, in the same venv as
ROS 2 Jazzy's rclpy from PyPI, tests/test_ros2_real.py's) builds it in a fresh workspace; the
node found the way `ros2 run mousepose mousepose_node` finds it (the ament index under the
sourced install's AMENT_PREFIX_PATH, then lib/mousepose/) and started with the package's own
parameters file publishes /odom and /diagnostics to a real rclpy subscriber.

Not run here, because PyPI has no wheel of them: `ros2 launch` (launch, launch_ros), `ros2 run`
itself (ros2cli), tf2_msgs (so /tf_static is received only on the DDS path's tests) and
robot_localization. The launch file is checked by reading it."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from mousepose.daemon.rosnode import PARAMS

from test_ros2_real import HERE, _ros_env, probe_beside_node, ros_python  # noqa: F401  (the ROS venv fixture)

PKG = Path(__file__).resolve().parents[1] / "ros2" / "mousepose"
COLCON = ["colcon-core==0.21.3", "colcon-ros==0.5.0", "colcon-python-setup-py==0.2.9"]


def test_package_xml_is_an_ament_python_package_named_mousepose():
    root = ET.parse(PKG / "package.xml").getroot()

    assert root.get("format") == "3" and root.findtext("name") == "mousepose"
    assert root.find("export/build_type").text == "ament_python"
    deps = {e.text for e in root.findall("exec_depend")}
    assert {"rclpy", "nav_msgs", "diagnostic_msgs", "std_srvs", "tf2_msgs", "geometry_msgs",
            "launch_ros", "robot_localization"} <= deps
    assert root.findtext("license") == "MIT"
    assert (PKG / "resource" / "mousepose").exists()
    assert "install_scripts=$base/lib/mousepose" in (PKG / "setup.cfg").read_text()


def test_the_parameters_file_lists_every_node_parameter_with_its_type_and_default():
    params = yaml.safe_load((PKG / "config" / "mousepose.yaml").read_text())["mousepose"]["ros__parameters"]

    assert list(params) == list(PARAMS)
    for name, value in params.items():
        default = PARAMS[name][0]
        assert type(value) is type(default), name     # ROS 2 parameters keep their first type
        if name not in ("port", "rig"):
            assert value == default, name


def test_the_ekf_parameters_fuse_the_twist_only_in_2d():
    ekf = yaml.safe_load((PKG / "config" / "ekf.yaml").read_text())["ekf_filter_node"]["ros__parameters"]

    assert ekf["two_d_mode"] is True and ekf["odom0_differential"] is False
    cfg = ekf["odom0_config"]
    assert [i for i, on in enumerate(cfg) if on] == [6, 7, 11]     # vx, vy, vyaw


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) == name]


def _kw(call: ast.Call, key: str):
    return next((ast.literal_eval(k.value) for k in call.keywords if k.arg == key
                 and isinstance(k.value, ast.Constant)), None)


def test_the_launch_file_starts_the_node_with_the_packages_parameters_and_an_optional_ekf():
    tree = ast.parse((PKG / "launch" / "mousepose.launch.py").read_text())
    nodes = _calls(tree, "Node")
    args = {ast.literal_eval(c.args[0]): c for c in _calls(tree, "DeclareLaunchArgument")}

    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    assert {(_kw(n, "package"), _kw(n, "executable")) for n in nodes} == {
        ("mousepose", "mousepose_node"), ("robot_localization", "ekf_node")}
    assert set(args) == {"params_file", "namespace", "use_ekf", "ekf_params_file"}
    assert _kw(args["use_ekf"], "default_value") == "false"
    text = ast.unparse(tree)
    assert "'mousepose.yaml'" in text and "'ekf.yaml'" in text and "{'publish_tf': False}" in text
    for f in ("mousepose.yaml", "ekf.yaml"):
        assert (PKG / "config" / f).is_file()


@pytest.fixture(scope="module")
def colcon_python(ros_python):  # noqa: F811
    stamp = ros_python.parent.parent / ".mousepose-colcon"
    if not stamp.exists() or stamp.read_text() != "\n".join(COLCON):
        proc = subprocess.run([str(ros_python), "-m", "pip", "install", "-q", "--disable-pip-version-check",
                               *COLCON], capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, proc.stderr[-2000:]
        stamp.write_text("\n".join(COLCON))
    return ros_python


def _sourced_env(install: Path, base: dict) -> dict:
    out = subprocess.run(["sh", "-c", f". {install}/setup.sh && env -0"], env=base,
                         capture_output=True, timeout=60, check=True).stdout
    return dict(line.split("=", 1) for line in out.decode().split("\0") if "=" in line)


def test_colcon_builds_the_package_and_its_node_publishes_odom_to_a_real_subscriber(colcon_python, tmp_path):
    ws = tmp_path / "ws"
    (ws / "src").mkdir(parents=True)
    (ws / "src" / "mousepose").symlink_to(PKG)
    env = _ros_env(160 + os.getpid() % 50)
    build = subprocess.run([str(colcon_python.parent / "colcon"), "build", "--base-paths", "src"],
                           cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-2000:] + build.stderr[-2000:]
    assert "Finished <<< mousepose" in build.stdout
    env = _sourced_env(ws / "install", env)

    find = subprocess.run([str(colcon_python), "-c", "import json; from ament_index_python.packages import "
                           "get_package_prefix, get_package_share_directory as s; "
                           "print(json.dumps([get_package_prefix('mousepose'), s('mousepose')]))"],
                          env=env, capture_output=True, text=True, timeout=60)
    assert find.returncode == 0, find.stderr
    prefix, share = map(Path, json.loads(find.stdout))
    node_exe = prefix / "lib" / "mousepose" / "mousepose_node"     # where `ros2 run` looks
    assert node_exe.is_file() and os.access(node_exe, os.X_OK)
    assert (share / "launch" / "mousepose.launch.py").is_file()

    got, err = probe_beside_node(
        [str(colcon_python), str(HERE / "listener.py"), "40", "180"],
        [str(node_exe), "--ros-args", "--params-file", str(share / "config" / "mousepose.yaml"),
         "-p", "port:=sim://straight?rig=paper3&speed=live&length_mm=400&end=close",
         "-p", "reconnect:=false"], env)

    assert len(got["odom"]) >= 40 and len(got["diagnostics"]) >= 2, err[-2000:]
    assert got["frames"] == [["odom", "base_link"]]
    assert "mousepose" in got["nodes"]
