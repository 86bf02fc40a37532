"""``mousepose calibrate``: scale, mount angle and position of each sensor from known runs."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from ..errors import UserError
from ..pose.calibration import CalibrationError, Run, calibrate
from ..io.rawcsv import read_raw_csv
from ..io.rigfile import load_health, load_rig, save_rig


def _run_arg(kind: str):
    def parse(text: str):
        path, sep, amount = text.rpartition(":")
        if not sep or not path:
            unit = "LENGTH_MM" if kind == "straight" else "TURNS"
            raise argparse.ArgumentTypeError(f"expected RUN.csv:{unit}, got {text!r}")
        try:
            value = float(amount)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: {amount!r} is not a number") from None
        return kind, path, value

    return parse


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="estimate each sensor's scale, mount angle and position from known runs",
        description="Least squares over all runs: pushes of known length along body x "
        "(--straight) and in-place spins of known angle about the base origin (--spin).",
    )
    p.add_argument("--rig", required=True, metavar="NOMINAL.toml", help="nominal rig (cpi, flips)")
    p.add_argument("--straight", type=_run_arg("straight"), action="append", default=[],
                   metavar="RUN.csv:LENGTH_MM")
    p.add_argument("--spin", type=_run_arg("spin"), action="append", default=[], metavar="RUN.csv:TURNS",
                   help="turns, positive counter-clockwise")
    p.add_argument("--out", required=True, metavar="RIG.toml")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    nominal = load_rig(args.rig)
    runs = []
    todo = args.straight + args.spin
    for k, (kind, path, value) in enumerate(todo):
        if sys.stderr.isatty():
            sys.stderr.write(f"\rcalibrate: reading run {k + 1}/{len(todo)}  ")
            sys.stderr.flush()
        reads = read_raw_csv(path, nominal.n_sensors)
        amount = value if kind == "straight" else 2 * math.pi * value
        runs.append(Run(kind, amount, reads.dx_counts, reads.dy_counts, reads.ok, label=f"{path}"))
    if sys.stderr.isatty():
        sys.stderr.write("\r" + " " * 40 + "\r")
    try:
        cal = calibrate(nominal, runs)
    except CalibrationError as exc:
        raise UserError(str(exc)) from None
    rig = cal.rig
    problem = rig.undetermined()
    if problem:   # e.g. a straight run given as --spin: every sensor "at the centre"
        raise UserError(f"the calibrated rig is unusable, not written: {problem}; check that "
                        "each --straight/--spin run is what it says")
    out = sys.stdout
    print("sensor  scale      angle_deg   x_mm      y_mm     max resid (counts, %)", file=out)
    for i in range(rig.n_sensors):
        r = cal.residual_counts[:, i]
        rr = cal.residual_rel[:, i]
        print(f"{i:6d}  {rig.scale[i]:.5f}  {math.degrees(rig.angles_rad[i]):10.4f}  "
              f"{rig.positions_mm[i, 0]:8.3f}  {rig.positions_mm[i, 1]:8.3f}   "
              f"{np.nanmax(r):8.2f}, {100 * np.nanmax(rr):.3f} %", file=out)
    header = "Calibrated by `mousepose calibrate` from:\n" + "\n".join(
        f"  {k} {p}:{v:g}" for k, p, v in args.straight + args.spin)
    # the nominal rig's [health] thresholds belong to the rig, not to its geometry: keep them
    save_rig(rig, args.out, header=header, health=load_health(args.rig))
    return 0
