"""``mousepose simulate``: a named trajectory through the kinematic simulator -> raw CSV + TUM."""

from __future__ import annotations

import argparse

from ..errors import UserError
from ..kinesim import Fault, FaultKind, NoiseModel, SensorModelError, TrajectoryError, TrajectoryName
from ..kinesim import make, simulate
from ..kinesim.trajectories import parse_param
from ..io.atomic import Rollback
from ..io.rawcsv import write_raw_csv
from ..kinesim.gyro import GyroModel, read_sums
from ..io.rigfile import load_rig
from ..io.tum import write_tum
from ..validate import SEED, Number


# simulate holds the whole run in memory (~250 bytes a read at N = 3): at most this many reads
MAX_READS = 4_000_000

_FAULT_PARAMS = {"slip": Number("fraction of the motion reported", 0, 1),
                 "quality": Number("IMAGE_QUALITY", 0, 255, integer=True),
                 "noise_factor": Number("x the relative noise", 0, 1000),
                 "scale": Number("scale factor", 0, 10, lo_open=True),
                 "surface_quality": Number("IMAGE_QUALITY", 0, 255, integer=True),
                 "height_mm": Number("mm", -100, 100)}
FAULT_SENSOR = Number("sensor index", 0, 7, integer=True)
FAULT_TIME_S = Number("trajectory seconds", 0, 604_800)


def _fault(text: str) -> Fault:
    """SENSOR:KIND:START_S:END_S[:NAME=VALUE,...], e.g. 1:frozen:2.0:3.5 or
    0:surface:12:30:scale=0.95,surface_quality=60"""
    parts = text.split(":")
    if len(parts) not in (4, 5):
        raise argparse.ArgumentTypeError("expected SENSOR:KIND:START_S:END_S[:NAME=VALUE,...]")
    params = {}
    for kv in (parts[4].split(",") if len(parts) == 5 and parts[4] else []):
        name, sep, value = kv.partition("=")
        if not sep or name not in _FAULT_PARAMS:
            raise argparse.ArgumentTypeError(
                f"{text}: {kv!r}: expected NAME=VALUE, NAME one of {', '.join(_FAULT_PARAMS)}")
        try:
            params[name] = _FAULT_PARAMS[name].param(name, value)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{text}: {exc}") from None
    try:
        sensor = FAULT_SENSOR.param("SENSOR", parts[0])
        t0, t1 = FAULT_TIME_S.param("START_S", parts[2]), FAULT_TIME_S.param("END_S", parts[3])
        if not t1 > t0:
            raise ValueError(f"END_S {t1:g} must be after START_S {t0:g}")
        return Fault(sensor, FaultKind(parts[1]), t0, t1, **params)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text}: {exc}") from None


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="simulate a rig driving a named trajectory (raw CSV + ground-truth TUM)",
        description="Kinematic simulator with the documented sensor model (see "
        "mousepose.kinesim.sensors): scale, mount, quantisation, noise, saturation, faults.",
    )
    p.add_argument("trajectory", choices=[t.value for t in TrajectoryName])
    p.add_argument("--rig", required=True, metavar="RIG.toml", help="the sensors' true parameters")
    p.add_argument("--raw-csv", metavar="OUT.csv", help="what the chips report")
    p.add_argument("--tum", metavar="GT.tum", help="ground truth")
    p.add_argument("--read-period-us", type=Number("us", 10, 1_000_000, integer=True), default=1000,
                   help="time between two reads (default 1000)")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--no-noise", action="store_true", help="quantisation and saturation only")
    p.add_argument("--gyro", action="store_true",
                   help="add a gz_raw column: an MPU-6050 at +-250 dps read every 1 ms tick "
                        "(kinesim.gyro: 0.6 dps offset, drift, noise; --no-noise: an ideal one); "
                        "needs --read-period-us a multiple of 1000")
    p.add_argument("--fault", type=_fault, action="append", default=[], metavar="S:KIND:T0:T1[:K=V,..]",
                   help="fault or scale effect on a schedule (kinds: "
                   + ", ".join(k.value for k in FaultKind) + "; parameters: "
                   + ", ".join(_FAULT_PARAMS) + ", e.g. 0:surface:12:30:scale=0.95)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="trajectory parameter, e.g. radius_mm=300")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not (args.raw_csv or args.tum):
        raise UserError("nothing to write: give --raw-csv and/or --tum")
    rig = load_rig(args.rig)
    params = {}
    for kv in args.param:
        name, sep, value = kv.partition("=")
        if not sep:
            raise UserError(f"--param {kv}: expected NAME=VALUE")
        try:
            params[name] = parse_param(name, value)
        except ValueError as exc:
            raise UserError(f"--param {exc}") from None
    try:
        traj = make(args.trajectory, read_period_us=args.read_period_us,
                    max_s=MAX_READS * args.read_period_us * 1e-6, **params)
        noise = NoiseModel.off() if args.no_noise else NoiseModel()
        run_ = simulate(rig, traj, noise, faults=args.fault, seed=args.seed)
    except (TrajectoryError, SensorModelError) as exc:
        raise UserError(str(exc)) from None
    gz = None
    if args.gyro:
        if args.read_period_us % 1000:
            raise UserError(f"--gyro: --read-period-us {args.read_period_us} is not a multiple of "
                            "the gyro's 1000 us tick (one reading per tick)")
        gz = read_sums(traj, GyroModel.ideal() if args.no_noise else GyroModel(),
                       tick_us=1000, seed=args.seed + 1)
    with Rollback() as written:   # both files or neither
        if args.raw_csv:
            write_raw_csv(args.raw_csv, run_.t_us, run_.dx_counts, run_.dy_counts, run_.ok,
                          overflow=run_.overflow, quality=run_.quality, gz_raw=gz)
            written.add(args.raw_csv)
        if args.tum:
            write_tum(args.tum, run_.t_us * 1e-6, run_.gt_xy_mm, run_.gt_yaw_rad)
    return 0
