"""The ROS 2 package `mousepose` (ament_python): the node's executable, its launch file and its
parameter files. The node itself is the mousepose library's `mousepose.daemon.rosnode`
(installed with pip: `pip install mousepose`, or the wheel tools/wheel builds), so this package
holds no Python module of its own."""

from glob import glob

from setuptools import setup

PACKAGE = "mousepose"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    # `ros2 run mousepose mousepose_node` finds it in lib/mousepose (setup.cfg)
    scripts=["scripts/mousepose_node"],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="mousepose maintainers",
    maintainer_email="maintainers@users.noreply.mousepose.example",
    description="mousepose odometry as a ROS 2 node, with a launch file and parameters",
    license="MIT",
)
