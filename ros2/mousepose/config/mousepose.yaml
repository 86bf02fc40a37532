# mousepose_node's parameters, every one (mousepose_node --help lists the same; the test
# tests/test_ros2_package.py keeps this file and the node's PARAMS equal).
#   ros2 run mousepose mousepose_node --ros-args --params-file config/mousepose.yaml
#   ros2 launch mousepose mousepose.launch.py params_file:=/path/to/yours.yaml
# Frames follow REP-105: odom -> base_link (x forward, y left, yaw counter-clockwise), each
# sensor's mount as base_link -> mouse_<i> on /tf_static.
mousepose:
  ros__parameters:
    # the device: a serial port (a udev rule can give it a stable name) or a pySerial URL; on the
    # virtual rig from a clone e.g. "sim://inverted_l?rig=paper3&speed=live"
    port: "/dev/ttyACM0"
    # the rig file `mousepose calibrate` wrote (or a built-in rig name: paper3, rect4, ring8)
    rig: "paper3"
    baud: 1000000
    # names
    frame_id: "odom"
    child_frame_id: "base_link"
    sensor_frame_prefix: "mouse_"
    odom_topic: "odom"                  # relative: under the node's namespace
    # outputs
    publish_rate: 50.0                  # Hz, 0 < rate <= 1000
    publish_tf: true                    # false when robot_localization publishes odom -> base_link
    publish_tf_static: true             # false when robot_state_publisher has `mousepose urdf`'s URDF
    stamp: "host"                       # host: device clock mapped to host time; device: session time
    # the device's settings (0: its defaults, 1000 SAMPLE/s and the chips' cpi)
    frame_rate: 0
    cpi: 0
    # per-sensor scale tracked from the sensors' redundancy: off, track (report only) or on (use)
    self_cal: "on"
    # health thresholds; 0: the rig file's [health] value, else the default in brackets
    quality_min: 0                      # IMAGE_QUALITY below this degrades a sensor [12]
    stale_ms: 0.0                       # no frame for this long: stale [250]
    frozen_frames: 0                    # frames without motion while the others move: stale [50]
    hold_ms: 0.0                        # a degradation holds the state this long [500]
    reconnect: true                     # reopen the port when the link is lost
    # logging: a folder for capture.bin + pose.tum, a rosbag2 (MCAP) folder; "": none
    out: ""
    bag: ""
