"""`mousepose run --port URL --rig RIG.toml`: live pose, sensor health, logs, ROS 2 topics."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..daemon import Daemon, HealthThresholds, RunOptions
from ..daemon.options import STAMPS, checked_publish_rate
from ..daemon.view import PlainView, RichView, status_line
from ..errors import UserError
from ..io.rigfile import HEALTH_KEYS, ROS2_KEYS, load_health, load_rig, load_ros2
from ..ros2.names import Ros2NameError, Ros2Names
from ..validate import BAUD, Number

# the domains of run's numbers (the rig file's [ros2] values are checked against the same)
FRAME_HZ = Number("SAMPLEs per second, Hz", 1, 65535, integer=True)   # u16 on the wire (S8)
CPI = Number("counts per inch", 1, 65535, integer=True)             # u16; the device NAKs others
DOMAIN_ID = Number("ROS_DOMAIN_ID", 0, 232, integer=True)          # DDS's port formula ends at 232
PUBLISH_HZ = Number("Hz", 0, 1000, lo_open=True)                   # options.MAX_PUBLISH_HZ
TCP_PORT = Number("TCP port", 1, 65535, integer=True)
DURATION_S = Number("seconds of device time", 0, 604_800, lo_open=True)   # a week
FRAMES = Number("SAMPLE frames", 1, 10**12, integer=True)

DEFAULT_PUBLISH_HZ = 50.0
NAME_KEYS = ("frame_id", "child_frame_id", "sensor_frame_prefix", "odom_topic", "namespace")

# The [health] settings `run` takes as options too, with their help text.
HEALTH_OPTIONS = {
    "quality_min": "IMAGE_QUALITY below this degrades a sensor",
    "stale_ms": "no frame for this long: stale",
    "frozen_frames": "frames without motion while the others move: stale",
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run the live daemon: pose, health, logs, ROS 2 odometry",
        description="Stream from a device (a tty, or any pySerial URL such as socket:// or the "
                    "virtual rig's sim://), estimate the pose, watch every sensor's health, log "
                    "everything, and optionally publish ROS 2 topics over DDS.")
    p.add_argument("--port", required=True, help="/dev/ttyACM0, or a pySerial URL (sim://...)")
    p.add_argument("--rig", required=True, help="rig TOML file (or a built-in rig name)")
    p.add_argument("--baud", type=BAUD, default=1_000_000)
    p.add_argument("--frame-rate", type=FRAME_HZ, metavar="HZ", help="ask the device for this SAMPLE rate")
    p.add_argument("--cpi", type=CPI, help="ask the device for this resolution (the FCT3065 takes "
                   "800, 1000, 1300 or 1600)")
    p.add_argument("--out", metavar="DIR", help="write capture.bin, pose.tum and bag/ in DIR")
    p.add_argument("--capture", metavar="FILE", help="raw capture (default DIR/capture.bin)")
    p.add_argument("--append", action="store_true",
                   help="add this run to an existing capture as a new session (marked in the file; "
                        "replay --session K picks one)")
    p.add_argument("--tum", metavar="FILE", help="TUM trajectory (default DIR/pose.tum)")
    p.add_argument("--bag", metavar="DIR", help="rosbag2 (MCAP) directory (default DIR/bag)")
    p.add_argument("--ros2", action="store_true", help="publish /odom, /tf, /tf_static, /diagnostics over DDS")
    p.add_argument("--dds-network", action="store_true",
                   help="let DDS use the network (default: loopback only, no multicast)")
    # ROS 2: these options, else the rig file's [ros2] table, else the ROS defaults (REP-105)
    r = p.add_argument_group("ROS 2 (also the rig file's [ros2] table, same names)")
    r.add_argument("--domain-id", type=DOMAIN_ID, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or 0)")
    r.add_argument("--publish-rate", type=PUBLISH_HZ, metavar="HZ",
                   help=f"rate of /odom and /tf (default {DEFAULT_PUBLISH_HZ:g})")
    r.add_argument("--frame-id", help="odometry frame (default odom)")
    r.add_argument("--child-frame-id", help="robot frame (default base_link)")
    r.add_argument("--sensor-frame-prefix", help="sensor i's frame is PREFIX + i (default mouse_)")
    r.add_argument("--odom-topic", help="odometry topic, relative to --namespace (default odom)")
    r.add_argument("--namespace", help="namespace of the odometry topic (default none)")
    r.add_argument("--no-tf", dest="tf", action="store_false", default=None,
                   help="no /tf odom -> base_link (robot_localization or a drive controller "
                        "publishes it)")
    r.add_argument("--foxglove", nargs="?", const=8765, type=TCP_PORT, metavar="PORT",
                   dest="foxglove_port",
                   help="live view for Foxglove on ws://127.0.0.1:PORT (default port 8765)")
    r.add_argument("--stamp", choices=STAMPS,
                   help="message stamps: host (the device clock mapped to host time, "
                        "default) or device (session time since the first boot)")
    p.add_argument("--duration", type=DURATION_S, metavar="S",
                   help="stop after S seconds of data: session (device) time since the first "
                        "SAMPLE, the TUM's clock (a virtual rig at speed=fast delivers them in "
                        "less wall time)")
    p.add_argument("--frames", type=FRAMES, metavar="N", help="stop after N SAMPLE frames")
    p.add_argument("--no-reconnect", action="store_true", help="stop when the link is lost")
    # health thresholds: these options, else the rig file's [health] table, else the defaults;
    # each option has the name of its rig-file key and HealthThresholds field
    d = HealthThresholds()
    for key, text in HEALTH_OPTIONS.items():
        p.add_argument("--" + key.replace("_", "-"), type=HEALTH_KEYS[key],
                       help=f"{text} (default {getattr(d, key):g})")
    p.add_argument("--self-cal", choices=["off", "track", "on"], default="on",
                   help="each sensor's relative scale tracked from the sensors' redundancy: off = "
                        "the rig file's scales, track = estimate and report (/diagnostics, log), "
                        "on = and use where significant (default; figures in pose/README.md)")
    p.add_argument("--no-fusion", action="store_true",
                   help="a device with a gyro: the heading from the mice alone, /imu the gyro's "
                        "raw rate (for robot_localization to fuse it instead)")
    p.add_argument("--quiet", action="store_true", help="no periodic status lines")
    p.set_defaults(func=run)


def options_from_args(args: argparse.Namespace) -> RunOptions:
    out = Path(args.out) if args.out else None

    def pick(explicit, default_name):
        if explicit:
            return Path(explicit)
        return out / default_name if out else None

    rig = load_rig(args.rig)
    th = load_health(args.rig)
    th.update({k: getattr(args, k) for k in HEALTH_OPTIONS if getattr(args, k) is not None})
    thresholds = HealthThresholds(**th)
    ros = load_ros2(args.rig)
    ros.update({k: getattr(args, k) for k in ROS2_KEYS if getattr(args, k, None) is not None})
    rate = checked_publish_rate(_checked("publish_rate", PUBLISH_HZ, ros.get("publish_rate", DEFAULT_PUBLISH_HZ)))
    domain_id = ros.get("domain_id")
    if domain_id is not None:
        domain_id = _checked("domain_id", DOMAIN_ID, domain_id)
    elif args.ros2:
        env = os.environ.get("ROS_DOMAIN_ID", "").strip()
        try:
            domain_id = DOMAIN_ID.parse(env) if env else 0
        except ValueError as exc:
            raise UserError(f"ROS_DOMAIN_ID={env}: {exc}") from None
    if ros.get("stamp", "host") not in STAMPS:
        raise UserError(f"stamp must be one of {', '.join(STAMPS)}, not {ros['stamp']!r}")
    try:
        names = Ros2Names(**{k: ros[k] for k in NAME_KEYS if k in ros})
    except Ros2NameError as exc:
        raise UserError(str(exc)) from None
    return RunOptions(
        port=args.port, rig=rig, baud=args.baud, frame_hz=args.frame_rate,
        cpi=args.cpi, capture=pick(args.capture, "capture.bin"), capture_append=args.append,
        tum=pick(args.tum, "pose.tum"),
        bag=pick(args.bag, "bag"), ros2=args.ros2, dds_network=args.dds_network,
        domain_id=domain_id, publish_hz=rate,
        names=names, tf=ros.get("tf", True), stamp=ros.get("stamp", "host"),
        foxglove_port=args.foxglove_port, self_cal=args.self_cal, fusion=not args.no_fusion,
        duration_s=args.duration,
        max_frames=args.frames, reconnect=not args.no_reconnect, thresholds=thresholds)


def _checked(key: str, domain: Number, value):
    """A [ros2] value of the rig file (options are checked by argparse) in its domain."""
    try:
        return domain.check(value)
    except ValueError as exc:
        raise UserError(f"{key} = {value!r}: {exc}") from None


def run(args: argparse.Namespace) -> int:
    opts = options_from_args(args)
    rich_view = None
    if sys.stdout.isatty() and not args.quiet:
        rich_view = RichView()
        log, view = rich_view.log, rich_view
    else:
        def log(line: str) -> None:
            print(line, flush=True)
        view = None if args.quiet else PlainView()
    daemon = Daemon(opts, log=log, view=view)
    try:
        stats = daemon.run()
    finally:
        if rich_view:
            rich_view.close()
    print(f"stopped: {status_line(daemon)}", flush=True)
    written = [str(p) for p in (opts.capture, opts.tum, opts.bag) if p]
    if written:
        print("wrote " + ", ".join(written), flush=True)
    return 0 if stats.frames else 1
