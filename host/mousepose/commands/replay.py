"""``mousepose replay``: a raw CSV log or a binary capture -> TUM trajectory (+ sensor health)."""

from __future__ import annotations

import argparse
import sys

from ..io.atomic import Rollback, write_atomic
from ..io.capture import read_capture_reads
from ..errors import UserError
from ..io.sensorlog import health_csv
from ..pose import EstimatorOptions, estimate
from ..io.rawcsv import read_raw_csv
from ..io.rigfile import load_rig
from ..io.tum import write_tum


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "replay",
        help="pose from a raw CSV log or a binary capture, written as TUM",
        description="Replay recorded reads through the estimator: one TUM row per input "
        "row/frame (t x y z qx qy qz qw; seconds, metres, yaw-only quaternion).",
    )
    p.add_argument("--rig", required=True, metavar="RIG.toml", help="rig file (or a built-in name: paper3, rect4, ring8)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--raw-csv", metavar="IN.csv", help="raw CSV log (t_us,s0_dx,s0_dy,s0_ok,...)")
    src.add_argument("--capture", metavar="IN.bin", help="binary capture: the byte stream as received")
    p.add_argument("--session", type=int, metavar="K",
                   help="with --capture: replay session K (1-based) of a capture appended to with run --append")
    p.add_argument("--tum", required=True, metavar="OUT.tum", help="estimated trajectory")
    p.add_argument("--sensor-log", metavar="OUT.csv", help="per-row sensor health")
    p.add_argument("--no-robust", action="store_true", help="no fault detection/exclusion")
    p.add_argument("--plot", metavar="OUT.png",
                   help="trajectory with each sensor's track, x/y/yaw against time, health strip")
    p.add_argument("--gt", metavar="GT.tum", help="reference trajectory for --plot")
    p.set_defaults(func=run)


def _progress(message: str) -> None:
    """Stage messages on a terminal only (batch replay is fast; reading and fitting are the
    stages a long capture waits on); quiet when stderr is a file or a pipe."""
    if sys.stderr.isatty():
        sys.stderr.write(f"\rreplay: {message:<40}")
        sys.stderr.flush()


def run(args: argparse.Namespace) -> int:
    rig = load_rig(args.rig)
    if args.plot:
        from ..io import plots

        plots.check_path(args.plot)     # before anything is written
    _progress("reading input")
    if args.raw_csv:
        reads = read_raw_csv(args.raw_csv, rig.n_sensors)
    else:
        reads = read_capture_reads(args.capture, rig.n_sensors, args.session)
    if reads.n_reads == 0:
        raise UserError("no reads in the input")
    _progress(f"estimating {reads.n_reads} reads")
    est = estimate(rig, reads, EstimatorOptions(robust=not args.no_robust))
    _progress("writing")
    with Rollback() as written:    # every output or none
        _write_outputs(args, rig, est, written)
    if sys.stderr.isatty():
        sys.stderr.write("\r" + " " * 50 + "\r")
    return 0


def _write_outputs(args: argparse.Namespace, rig, est, written: Rollback) -> None:
    write_tum(args.tum, est.t_us * 1e-6, est.xy_mm, est.yaw_rad)  # TUM t = device time
    written.add(args.tum)
    if args.sensor_log:
        try:
            write_atomic(args.sensor_log, health_csv(est, rig.n_sensors))
        except OSError as exc:
            raise UserError(f"{args.sensor_log}: cannot write: {exc.strerror or exc}") from None
        written.add(args.sensor_log)
    if args.plot:
        from ..io import plots
        from ..io.tum import TumTrajectory, read_tum

        gt = read_tum(args.gt) if args.gt else None
        e = TumTrajectory(est.t_us * 1e-6, est.xy_mm, est.yaw_rad)
        plots.save_eval_figure(args.plot, e, gt, positions_mm=rig.positions_mm,
                               health=(est.sensor_state, est.flags))
