"""`mousepose doctor --port URL [--rig RIG] [--yes]`: the bring-up check, one line per finding."""

from __future__ import annotations

import argparse
import sys

from ..bringup.doctor import Finding, run_doctor
from ..device.link import DEFAULT_BAUD
from ..io.rigfile import load_rig
from ..validate import BAUD, WAIT_S, Number


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "doctor", help="bring-up check: port, device, every sensor, the rig file, a push",
        description="Check everything a pose needs, one line per finding (ok / warn / FAIL): the "
                    "port, the device, each sensor (product ID, surface quality, read errors, "
                    "motion while you push the robot forward) and, with --rig, the rig file "
                    "against the device and against the push. Exit 0 only when nothing fails.")
    p.add_argument("--port", required=True, help="/dev/ttyACM0, or a pySerial URL (sim://...)")
    p.add_argument("--rig", help="rig TOML file (or a built-in rig name) to check")
    p.add_argument("--baud", type=BAUD, default=DEFAULT_BAUD)
    p.add_argument("--yes", action="store_true",
                   help="no prompts: watch for the push without asking (scripts, the virtual rig)")
    p.add_argument("--push-mm", type=Number("mm", 0, 100_000, lo_open=True), default=100.0, help=argparse.SUPPRESS)
    p.add_argument("--push-s", type=WAIT_S, default=20.0, metavar="S",
                   help="how long (device time) to wait for the push (default 20)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rig = load_rig(args.rig) if args.rig else None
    interactive = sys.stdin.isatty() and not args.yes

    def say(f: Finding) -> None:
        print(f.line(), flush=True)

    def prompt(text: str) -> None:
        if interactive:
            print(f">>>   {text} ...", flush=True)

    ok = run_doctor(args.port, rig, say, prompt, args.baud, args.push_mm, args.push_s)
    print("doctor: all a pose needs is right" if ok else "doctor: FAIL: fix the lines marked FAIL, then run doctor again",
          flush=True)
    return 0 if ok else 1
