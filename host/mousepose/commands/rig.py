"""`mousepose rig new`: a rig file from two guided pushes (live, or from two recordings)."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from ..bringup.watch import require_reads, watch
from ..device.link import DEFAULT_BAUD, DeviceLink, open_port
from ..errors import UserError
from ..io.raw import read_recording
from ..io.rigfile import save_rig
from ..pose.mounts import MountError, mounts_from_pushes, positions_from_spin
from ..pose.rig import Rig, RigError
from ..validate import BAUD, WAIT_S, Number

POSITION_MM = Number("mm", -10_000, 10_000)
SPIN_TURNS = Number("turns", -100, 100)


def _positions(text: str) -> np.ndarray:
    try:
        rows = [[POSITION_MM.parse(v) for v in part.split(",")] for part in text.replace(";", " ").split()]
        arr = np.array(rows, float)
    except ValueError:
        arr = None
    if arr is None or arr.ndim != 2 or arr.shape[1] != 2:
        raise argparse.ArgumentTypeError(f"expected X,Y X,Y ... in mm, each within "
                                         f"+-10000 (one pair per sensor), got {text!r}")
    return arr


def _spin(text: str):
    path, sep, turns = text.rpartition(":")
    try:
        value = SPIN_TURNS.parse(turns)
    except ValueError:
        value = None
    if not sep or not path or not value:
        raise argparse.ArgumentTypeError(f"expected RUN:TURNS, TURNS non-zero within +-100, "
                                         f"got {text!r}")
    return path, value


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rig", help="make a rig file (rig new)",
                       description="Rig files: `rig new` makes one from two pushes.")
    rsub = p.add_subparsers(dest="rig_command", metavar="SUBCOMMAND")
    rsub.required = True
    n = rsub.add_parser(
        "new", help="mount angle and flip_y of every sensor from two pushes: forward, then left",
        description="Push the robot about 20 cm straight forward, then about 20 cm straight to "
                    "the left (along a ruler; it must not turn). Each sensor's mount angle and "
                    "mirror flag follow from the directions its counts took; positions come from "
                    "your measurements (--positions) or a spin about the base origin (--spin). "
                    "Scales are 1: `mousepose calibrate` measures them.")
    src = n.add_mutually_exclusive_group(required=True)
    src.add_argument("--port", help="watch the device live: /dev/ttyACM0, or a pySerial URL")
    src.add_argument("--forward", metavar="REC", help="a recording of the forward push (run folder, capture or raw CSV)")
    n.add_argument("--left", metavar="REC", help="a recording of the push to the left (with --forward)")
    where = n.add_mutually_exclusive_group(required=True)
    where.add_argument("--positions", type=_positions, metavar="X,Y ...",
                       help="each sensor's measured position in mm, in wire order: '0,75 0,-75 120,0'")
    where.add_argument("--spin", type=_spin, metavar="REC:TURNS",
                       help="a recording of an in-place spin about the base origin, and its turns (CCW +)")
    n.add_argument("--cpi", type=Number("counts per inch", 0, 100_000, lo_open=True), help="counts per inch (default: the device's, or 1000 for recordings)")
    n.add_argument("--out", required=True, metavar="RIG.toml")
    n.add_argument("--baud", type=BAUD, default=DEFAULT_BAUD)
    n.add_argument("--yes", action="store_true", help="no prompts (scripts, the virtual rig)")
    n.add_argument("--push-s", type=WAIT_S, default=30.0, metavar="S",
                   help="how long (device time) to wait for each push (default 30)")
    n.set_defaults(func=run)


def _live_pushes(args, say):
    """(cpi, forward reads, left reads) watched on the device, each push prompted."""
    port = open_port(args.port, args.baud)
    try:
        link = DeviceLink(port)
        info = link.handshake()
        pushes = []
        for what in ("forward", "to the left"):
            say(f"push the robot about 20 cm straight {what} (along a ruler, without turning), then hold it still")
            w = watch(link, info["n"], args.push_s)
            if not w.ended:
                raise UserError(f"no complete push {what} within {args.push_s:g} s: push, then hold still")
            pushes.append(require_reads(w, f"push {what}"))
    finally:
        port.close()
    return float(info["cpi"]), pushes[0], pushes[1]


def run(args: argparse.Namespace) -> int:
    interactive = sys.stdin.isatty() and not args.yes

    def say(text: str) -> None:
        if interactive:
            print(f">>> {text} ...", flush=True)

    if args.port:
        cpi, fwd, left = _live_pushes(args, say)
        source = f"pushes watched on {args.port}"
    else:
        if not args.left:
            raise UserError("--forward needs --left (the push to the left)")
        fwd, left = read_recording(args.forward), read_recording(args.left)
        cpi = 1000.0
        source = f"pushes recorded in {args.forward} (forward) and {args.left} (left)"
    cpi = args.cpi or cpi
    n = fwd.dx_counts.shape[1]
    try:
        m = mounts_from_pushes(cpi, (fwd.dx_counts, fwd.dy_counts), (left.dx_counts, left.dy_counts))
        if args.spin:
            spin_path, turns = args.spin
            s = read_recording(spin_path, n)
            pos = positions_from_spin(cpi, m, s.dx_counts, s.dy_counts, 2 * math.pi * turns)
            pos_note = f"from the spin {spin_path}:{turns:g}"
        else:
            pos = args.positions
            if len(pos) != n:
                raise UserError(f"--positions gives {len(pos)} sensors, the pushes show {n}")
            pos_note = "as measured (--positions)"
    except MountError as exc:
        raise UserError(str(exc)) from None
    try:
        rig = Rig(cpi=cpi, positions_mm=pos, angles_rad=m.angles_rad, flip_y=m.flip_y, scale=np.ones(n))
    except RigError as exc:
        raise UserError(str(exc)) from None
    header = (f"Made by `mousepose rig new` from {source}:\n"
              f"forward push about {m.push_mm[0]:.0f} mm (turned {m.turn_deg[0]:.1f} deg), "
              f"left push about {m.push_mm[1]:.0f} mm (turned {m.turn_deg[1]:.1f} deg).\n"
              f"Positions {pos_note}. Scales are 1 until `mousepose calibrate` measures them.")
    notes = [f"sensor {i}: the left push turned {m.between_deg[i]:+.0f} deg from the forward one in "
             f"the chip's axes: {'mirrored' if m.flip_y[i] else 'not mirrored'}"
             for i in range(n)]
    save_rig(rig, args.out, header=header, sensor_notes=notes)
    print("sensor  angle_deg  flip_y   x_mm     y_mm")
    for i in range(n):
        print(f"{i:6d}  {math.degrees(m.angles_rad[i]):9.2f}  {str(bool(m.flip_y[i])).lower():6s}  "
              f"{pos[i, 0]:7.1f}  {pos[i, 1]:7.1f}")
    print(f"wrote {args.out}")
    return 0
