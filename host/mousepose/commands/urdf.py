"""`mousepose urdf --rig RIG.toml [-o OUT.urdf]`: a URDF of the rig for RViz2."""

from __future__ import annotations

import argparse
import sys

from ..errors import UserError
from ..io.atomic import write_atomic
from ..io.rigfile import load_rig, load_ros2
from ..ros2.names import Ros2NameError, Ros2Names
from ..ros2.urdf import rig_urdf


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("urdf", help="write a URDF (base_link + one frame per sensor) for RViz2")
    p.add_argument("--rig", required=True, help="rig TOML file (or a built-in rig name)")
    p.add_argument("-o", "--output", help="output file (default: standard output)")
    p.add_argument("--name", default="mousepose", help="robot name in the URDF")
    p.add_argument("--child-frame-id", help="robot frame (default: the rig's [ros2] table, else base_link)")
    p.add_argument("--sensor-frame-prefix", help="sensor frames (default: [ros2] table, else mouse_)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    ros = load_ros2(args.rig)
    keys = ("child_frame_id", "sensor_frame_prefix")
    ros.update({k: getattr(args, k) for k in keys if getattr(args, k) is not None})
    try:
        names = Ros2Names(**{k: ros[k] for k in keys if k in ros})
    except Ros2NameError as exc:
        raise UserError(str(exc)) from None
    text = rig_urdf(load_rig(args.rig), args.name, names)
    if args.output is None:
        sys.stdout.write(text)
        return 0
    try:
        write_atomic(args.output, text)
    except OSError as exc:
        raise UserError(f"cannot write {args.output}: {exc.strerror or exc}") from None
    return 0
