"""`mousepose urdf --rig RIG.toml [-o OUT.urdf]`: a URDF of the rig for RViz2."""

from __future__ import annotations

import argparse
import sys

from ..errors import UserError
from ..io.atomic import write_atomic
from ..io.rigfile import load_rig
from ..ros2.urdf import rig_urdf


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("urdf", help="write a URDF (base_link + one frame per sensor) for RViz2")
    p.add_argument("--rig", required=True, help="rig TOML file (or a built-in rig name)")
    p.add_argument("-o", "--output", help="output file (default: standard output)")
    p.add_argument("--name", default="mousepose", help="robot name in the URDF")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    text = rig_urdf(load_rig(args.rig), args.name)
    if args.output is None:
        sys.stdout.write(text)
        return 0
    try:
        write_atomic(args.output, text)
    except OSError as exc:
        raise UserError(f"cannot write {args.output}: {exc.strerror or exc}") from None
    return 0
