"""Against a real ROS 2: an rclpy node (ROS 2 Jazzy from PyPI, rmw_fastrtps_cpp, in its own
venv under build/) receives the daemon's /odom and /diagnostics with every stamp increasing and
sees the daemon as a node of the graph. Both sides are pinned to loopback: Fast DDS through a
profile whitelisting 127.0.0.1 with unicast discovery to it (ROS_AUTOMATIC_DISCOVERY_RANGE=
SYSTEM_DEFAULT, else rmw_fastrtps adds multicast SPDP), our Cyclone DDS by its default."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mousepose.firmware.build import BUILD_DIR

HERE = Path(__file__).parent / "ros2_real"
# ROS 2 Jazzy as wheels (cp311, ~250 MB, ~25 s from PyPI); the venv is kept between runs
ROS_PACKAGES = ["ros-jazzy-rclpy[fastrtps]==7.1.6", "ros-jazzy-nav-msgs==5.3.6",
                "ros-jazzy-diagnostic-msgs==5.3.6", "ros-jazzy-std-srvs==5.3.6",
                # what mousepose_node needs of mousepose's own dependencies (no DDS library:
                # rclpy brings its own)
                "numpy", "pyserial", "construct>=2.10,<2.11", "cobs"]
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ros_python():
    venv = BUILD_DIR / "ros2-venv"
    stamp = venv / ".mousepose-packages"
    want = "\n".join(ROS_PACKAGES)
    if not stamp.exists() or stamp.read_text() != want:
        subprocess.run([sys.executable, "-m", "venv", "--clear", str(venv)], check=True)
        proc = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q",
                               "--disable-pip-version-check", *ROS_PACKAGES],
                              capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, f"installing ROS 2 Jazzy from PyPI failed:\n{proc.stderr[-2000:]}"
        proc = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q",
                               "--disable-pip-version-check", "--no-deps", "-e", str(REPO)],
                              capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, f"installing mousepose into the ROS venv failed:\n{proc.stderr[-2000:]}"
        stamp.write_text(want)
    return venv / "bin" / "python"


def _ros_env(domain: int) -> dict:
    env = dict(os.environ, RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
               FASTRTPS_DEFAULT_PROFILES_FILE=str(HERE / "fastdds_loopback.xml"),
               ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT", ROS_DOMAIN_ID=str(domain))
    env.pop("VIRTUAL_ENV", None)
    return env


def probe_beside_node(probe_argv: list[str], node_argv: list[str], env: dict) -> tuple[dict, str]:
    """Start the rclpy probe, once it is ready the node, and return the probe's last JSON line
    and the node's stderr (both processes are gone afterwards)."""
    probe = subprocess.Popen(probe_argv, stdout=subprocess.PIPE, text=True, env=env)
    node = None
    try:
        assert json.loads(probe.stdout.readline()) == {"ready": True}
        node = subprocess.Popen(node_argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                text=True, env=env)
        out, _ = probe.communicate(timeout=300)
    finally:
        for p in (probe, node):
            if p is not None and p.poll() is None:
                p.kill()
    err = node.communicate(timeout=30)[1] if node is not None else ""
    return json.loads(out.splitlines()[-1]), err


def test_a_real_ros2_node_receives_odometry_and_sees_the_daemon(ros_python):
    domain = 40 + os.getpid() % 50
    env = _ros_env(domain)
    node = subprocess.Popen([str(ros_python), str(HERE / "listener.py"), "40", "120"],
                            stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert json.loads(node.stdout.readline()) == {"ready": True}
        run = subprocess.run(
            [sys.executable, "-m", "mousepose", "run", "--port",
             "sim://straight?rig=paper3&speed=live&length_mm=400&end=close", "--rig", "paper3",
             "--ros2", "--domain-id", str(domain), "--no-reconnect", "--quiet"],
            capture_output=True, text=True, timeout=180)
        out, _ = node.communicate(timeout=150)
    finally:
        if node.poll() is None:
            node.kill()

    assert run.returncode == 0, run.stderr
    got = json.loads(out.splitlines()[-1])
    odom, diag = np.array(got["odom"]), np.array(got["diagnostics"])
    assert len(odom) >= 40 and len(diag) >= 2
    assert np.all(np.diff(odom) > 0) and np.all(np.diff(diag) > 0)
    assert got["frames"] == [["odom", "base_link"]]
    assert "mousepose" in got["nodes"]


def test_mousepose_node_runs_the_daemon_as_an_rclpy_node_with_namespace_and_reset(ros_python):
    domain = 100 + os.getpid() % 50
    env = _ros_env(domain)
    got, _ = probe_beside_node(
        [str(ros_python), str(HERE / "node_probe.py"), "150", "120"],
        [str(ros_python.parent / "mousepose_node"), "--ros-args", "-p",
         "port:=sim://straight?rig=paper3&speed=live&length_mm=400&end=close",
         "-p", "rig:=paper3", "-r", "__ns:=/robot1"], env)

    assert len(got["before"]) >= 150 and np.all(np.diff(got["stamps"]) > 0)
    assert "/robot1/mousepose" in got["graph"]          # remapped the ROS way: -r __ns:=
    assert got["reset"] is True and len(got["after"]) == 3
    # moving forward, then back at the origin: the next poses are within a few mm of it. The
    # service's answer and the odom topic are not ordered with each other, so one message
    # published before the reset may still arrive after the answer (seen on a loaded machine)
    assert got["before"][-1] > 0.02 and min(map(abs, got["after"])) < got["before"][-1] / 2
