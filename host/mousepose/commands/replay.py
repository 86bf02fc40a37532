"""``mousepose replay``: a recording (run folder, capture or raw CSV) -> TUM trajectory (+ sensor health)."""

from __future__ import annotations

import argparse
import sys

from ..errors import UserError
from ..io.atomic import Rollback, write_atomic
from ..io.raw import read_recording
from ..io.rigfile import load_rig
from ..io.sensorlog import gyro_csv, health_csv, self_cal_csv
from ..io.tum import write_tum
from ..pose import EstimatorOptions, estimate
from ..pose.live import replay as live_replay
from ..pose.types import SelfCalMode
from ..validate import Number


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "replay",
        help="pose from a recording (run folder, capture or raw CSV), written as TUM",
        description="Replay recorded reads through the estimator: one TUM row per input "
        "row/frame (t x y z qx qy qz qw; seconds, metres, yaw-only quaternion). By default the "
        "live estimator, as the daemon ran it: the replay of a run's capture gives the daemon's "
        "own poses (to 1e-6 mm); --batch for the offline estimator.",
    )
    p.add_argument("--rig", required=True, metavar="RIG.toml", help="rig file (or a built-in name: paper3, rect4, ring8)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--raw", dest="raw", metavar="IN",
                     help="a recording: a run folder (`mousepose run --out DIR`), its capture.bin, "
                          "or a raw CSV log; which one is read from the content")
    # the older names: the same reader, whatever the file is
    src.add_argument("--raw-csv", dest="raw", metavar="IN.csv", help="same as --raw")
    src.add_argument("--capture", dest="raw", metavar="IN.bin", help="same as --raw")
    p.add_argument("--session", type=Number("session number", 1, 1_000_000, integer=True), metavar="K",
                   help="replay session K (1-based) of a capture appended to with run --append")
    p.add_argument("--tum", required=True, metavar="OUT.tum", help="estimated trajectory")
    p.add_argument("--sensor-log", metavar="OUT.csv", help="per-row sensor health")
    p.add_argument("--no-robust", action="store_true", help="no fault detection/exclusion")
    p.add_argument("--self-cal", choices=[m.value for m in SelfCalMode], default=SelfCalMode.ON.value,
                   help="online relative-scale calibration from the sensors' redundancy: off = the "
                   "rig file's scales, track = estimate and report only, on = estimate and use "
                   "where significant (default; see mousepose/pose/README.md for the figures)")
    p.add_argument("--batch", action="store_true",
                   help="the batch estimator: fault tests on both sides of each read and the "
                   "self-calibration smoothed over the whole run (a drift corrected from its "
                   "start); more accurate offline, but not what the robot saw live")
    p.add_argument("--self-cal-log", metavar="OUT.csv",
                   help="per block: each sensor's relative scale and its sd; surface events")
    p.add_argument("--no-fusion", action="store_true",
                   help="a recording with a gyro (gz_raw): the mice alone, the gyro ignored")
    p.add_argument("--gyro-log", metavar="OUT.csv",
                   help="per block of the gyro fusion: the gyro's bias and scale, the mice's "
                        "common scale, each with its sd")
    p.add_argument("--plot", metavar="OUT.png",
                   help="trajectory with each sensor's track, x/y/yaw against time, health strip")
    p.add_argument("--gt", metavar="GT.tum", help="reference trajectory for --plot")
    p.set_defaults(func=run)


def _write(path: str, text: str, written: Rollback) -> None:
    try:
        write_atomic(path, text)
    except OSError as exc:
        raise UserError(f"{path}: cannot write: {exc.strerror or exc}") from None
    written.add(path)


def _progress(message: str) -> None:
    """Stage messages on a terminal only (batch replay is fast; reading and fitting are the
    stages a long capture waits on); quiet when stderr is a file or a pipe."""
    if sys.stderr.isatty():
        sys.stderr.write(f"\rreplay: {message:<40}")
        sys.stderr.flush()


def run(args: argparse.Namespace) -> int:
    if args.self_cal_log and args.self_cal == SelfCalMode.OFF.value:
        raise UserError("--self-cal-log needs --self-cal track or on")
    rig = load_rig(args.rig)
    if args.plot:
        from ..io import plots

        plots.check_path(args.plot)     # before anything is written
    _progress("reading input")
    reads = read_recording(args.raw, rig.n_sensors, args.session)
    if reads.n_reads == 0:
        raise UserError("no reads in the input")
    if args.gyro_log and (reads.gz_raw is None or args.no_fusion):
        raise UserError("--gyro-log needs a recording with a gyro (gz_raw) and fusion on")
    _progress(f"estimating {reads.n_reads} reads")
    opts = EstimatorOptions(robust=not args.no_robust, self_cal=SelfCalMode(args.self_cal),
                            fusion=not args.no_fusion)
    est = estimate(rig, reads, opts) if args.batch else live_replay(rig, reads, opts)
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
        _write(args.sensor_log, health_csv(est, rig.n_sensors), written)
    if args.self_cal_log:
        _write(args.self_cal_log, self_cal_csv(est.self_cal, rig.n_sensors), written)
    if est.self_cal is not None:
        for ev in est.self_cal.events:
            print(f"replay: {ev.message()}", file=sys.stderr)
    if args.gyro_log:
        _write(args.gyro_log, gyro_csv(est.gyro), written)
    if est.gyro is not None:
        for line in est.gyro.lines():
            print(f"replay: {line}", file=sys.stderr)
    if args.plot:
        from ..io import plots
        from ..io.tum import TumTrajectory, read_tum

        gt = read_tum(args.gt) if args.gt else None
        e = TumTrajectory(est.t_us * 1e-6, est.xy_mm, est.yaw_rad)
        plots.save_eval_figure(args.plot, e, gt, positions_mm=rig.positions_mm,
                               health=(est.sensor_state, est.flags))
