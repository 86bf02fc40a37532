"""``mousepose eval``: ATE (seed paper eq. 10), RPE over 100 mm, final yaw error."""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from ..errors import UserError
from ..io.tum import TumTrajectory, read_tum
from ..validate import Number
from ..pose.metrics import Alignment, MetricsError, estimate_time_offset, evaluate, time_overlap

SHIFT_WARN_S = 0.02  # an automatic offset estimate beyond this (and 2 sample periods): warn
# below this fraction of either file's time span in common, a score would describe a part of
# the run as if it were the whole: refused unless --allow-partial
MIN_OVERLAP = 0.9
# ratios of path lengths that are a units mistake (mm/m, inch/mm, inch/m) within UNIT_TOL
UNIT_FACTORS = (1000.0, 25.4, 39.37)
UNIT_TOL = 1.15
STILL_MM, STILL_DEG = 1.0, 1.0   # a reference within this of its start has not moved


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "eval",
        usage="mousepose eval [options] EST.tum GT.tum\n"
              "       mousepose eval [options] --bag BAG GT.tum",
        help="compare an estimated trajectory (TUM or a rosbag2 /odom) with ground truth",
        description="ATE: RMS position error, ground truth linearly interpolated at the "
        "estimate's timestamps (or, with --t-max-diff, associated by nearest timestamp as evo "
        "does), no alignment by default (mm). RPE over 100 mm of path (mm). Final yaw error (deg).",
    )
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="EST.tum GT.tum: the estimate and the reference; with --bag only the "
                        "reference GT.tum")
    p.add_argument("--bag", metavar="BAG", help="read the estimate from this rosbag2 directory")
    p.add_argument("--topic", default="/odom", help="nav_msgs/Odometry topic in --bag (default /odom)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="OUT.png",
                   help="trajectory coloured by error, x/y/yaw and error against time")
    p.add_argument("--align", choices=[a.value for a in Alignment], default=Alignment.NONE.value)
    p.add_argument("--t-offset", default=0.0, type=_t_offset, metavar="S|auto",
                   help="seconds added to the estimate's timestamps (evo's --t_offset); auto: "
                   "estimated from the motion (speed and yaw rate correlation)")
    p.add_argument("--t-max-diff", type=Number("s", 0, 1e6, lo_open=True), metavar="S",
                   help="associate by nearest timestamp, pairs more than S apart dropped (evo's "
                   "--t_max_diff) instead of interpolating the reference")
    p.add_argument("--rpe-delta-mm", type=Number("mm", 0, 1e9, lo_open=True), default=100.0, help=argparse.SUPPRESS)
    p.add_argument("--bag-clock", choices=["auto", "stamp", "session"], default="auto",
                   help="with --bag: compare the header stamps (stamp), or the session time "
                        "each message describes, the clock of the TUM the same run wrote "
                        "(session); auto (default): the one the reference overlaps")
    p.add_argument("--allow-units", action="store_true",
                   help="score even when the two paths' lengths differ by a factor near "
                        f"{', '.join(f'{k:g}' for k in UNIT_FACTORS)} (a units error, else)")
    p.add_argument("--allow-partial", action="store_true",
                   help=f"score even when the two overlap in time over less than "
                        f"{100 * MIN_OVERLAP:g} %% of either file's span")
    p.set_defaults(func=run)


T_OFFSET_S = Number("s", -1e10, 1e10)    # host (Unix) against session time is ~1.8e9 s


def _t_offset(text: str):
    """--t-offset: seconds, or auto."""
    return "auto" if text.strip().lower() == "auto" else T_OFFSET_S(text)


def _inputs(args) -> tuple[TumTrajectory, TumTrajectory, str]:
    want = 1 if args.bag else 2
    if len(args.files) != want:
        raise UserError("give EST.tum GT.tum, or --bag BAG GT.tum" if not args.bag
                        else "with --bag give only the reference GT.tum")
    if args.bag:
        from ..io.tum import unique_times
        from ..ros2.bag import read_odometry

        name = f"{args.bag}:{args.topic}"
        odo = read_odometry(args.bag, args.topic)
        gt = read_tum(args.files[0])
        for f in odo.cut:
            _note(f"{args.bag}/{f} was cut (a crash): read as far as its records are whole")
        t = odo.t_s
        if args.bag_clock == "session" or (args.bag_clock == "auto" and odo.session_s is not None
                                           and _better_clock(odo, gt)):
            if odo.session_s is None:
                raise UserError(f"{name}: the bag records no session times (a bag not written "
                                "by mousepose run, or with --stamp device: use --bag-clock stamp)")
            t = odo.session_s
            if args.bag_clock == "auto":
                _note(f"{name}: compared on the session time each message describes (the "
                      "TUM's clock); --bag-clock stamp compares header stamps")
        t, xy, yaw = unique_times(name, t, odo.xy_mm, odo.yaw_rad)
        return TumTrajectory(t, xy, yaw), gt, name
    return read_tum(args.files[0]), read_tum(args.files[1]), args.files[0]


def _better_clock(odo, gt) -> bool:
    """Whether the reference overlaps the bag's session times better than its stamps."""
    return min(time_overlap(odo.session_s, gt.t_s)) > min(time_overlap(odo.t_s, gt.t_s))


def _note(text: str) -> None:
    print(f"mousepose eval: note: {text}", file=sys.stderr)


def _path_mm(tr: TumTrajectory) -> float:
    return float(np.sum(np.hypot(*np.diff(tr.xy_mm, axis=0).T))) if tr.t_s.size > 1 else 0.0


def _check_content(args, name: str, est: TumTrajectory, gt: TumTrajectory) -> None:
    """Refuse what cannot be scored: a reference that does not move (every estimate that
    stands still scores 0 against it), and path lengths a units factor apart."""
    ref = args.files[-1]
    reach = float(np.max(np.hypot(*(gt.xy_mm - gt.xy_mm[0]).T)))
    turn = float(np.degrees(np.ptp(gt.yaw_rad)))
    if reach < STILL_MM and turn < STILL_DEG:
        raise UserError(f"{ref}: the reference does not move (it stays within {reach:.3f} mm "
                        f"and {turn:.3f} deg of its first pose): an ATE against it measures "
                        "nothing")
    l_est, l_gt = _path_mm(est), _path_mm(gt)
    if args.allow_units or l_gt <= 0:
        return
    ratio = l_est / l_gt if l_est > 0 else 0.0
    for k in UNIT_FACTORS:
        for r, which in ((k, "longer"), (1 / k, "shorter")):
            if r / UNIT_TOL <= ratio <= r * UNIT_TOL:
                raise UserError(
                    f"{name} vs {ref}: the estimate's path ({l_est:.6g}) is {ratio:.4g} times "
                    f"the reference's ({l_gt:.6g}), {which} by about {k:g}: a units mistake "
                    f"({'mm against m' if k == 1000 else 'inches against mm' if k == 25.4 else 'inches against m'}"
                    "?); --allow-units scores it anyway")


def _offset(args, est, gt) -> tuple[float, float | None]:
    """(offset to use, automatic estimate or None)."""
    auto = None
    try:
        auto = estimate_time_offset(est.t_s, est.xy_mm, est.yaw_rad, gt.t_s, gt.xy_mm, gt.yaw_rad)
    except MetricsError as exc:
        if args.t_offset == "auto":
            raise UserError(f"--t-offset auto: {exc}") from None
    if args.t_offset == "auto":
        return auto, auto
    return float(args.t_offset), auto


def _check_overlap(args: argparse.Namespace, name: str, est, gt, offset_s: float):
    """The time overlap as fractions of (estimate, reference) spans; a UserError below
    MIN_OVERLAP of either unless --allow-partial."""
    f_est, f_gt = time_overlap(est.t_s + offset_s, gt.t_s)
    if min(f_est, f_gt) < MIN_OVERLAP and not args.allow_partial:
        raise UserError(
            f"{name} vs {args.files[-1]}: they overlap in time over {100 * f_est:.1f} % of the "
            f"estimate and {100 * f_gt:.1f} % of the reference (under {100 * MIN_OVERLAP:g} %; "
            "same time base and units? --allow-partial scores the overlap anyway)")
    return f_est, f_gt


def _json_safe(d: dict) -> dict:
    """JSON has no NaN: an undefined metric (an RPE over a path shorter than its delta) is null."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def _warnings(args, name, est, gt, offset_s, auto) -> list[str]:
    out = []
    period = float(np.median(np.diff(est.t_s))) if est.t_s.size > 1 else 0.0
    if auto is not None and args.t_offset != "auto":
        rest = auto - offset_s
        if abs(rest) > max(SHIFT_WARN_S, 2 * period):
            out.append(f"{name} looks shifted by {rest:+.3f} s against the reference "
                       f"(try --t-offset {auto:.3f} or --t-offset auto)")
    return out


def run(args: argparse.Namespace) -> int:
    if args.plot:
        from ..io import plots

        plots.check_path(args.plot)
    est, gt, name = _inputs(args)
    for tr in (est, gt):
        for line in tr.skipped:
            print(f"mousepose eval: warning: {line}", file=sys.stderr)
    _check_content(args, name, est, gt)
    offset_s, auto = _offset(args, est, gt)
    overlap = _check_overlap(args, name, est, gt, offset_s)
    try:
        res = evaluate(est.t_s, est.xy_mm, est.yaw_rad, gt.t_s, gt.xy_mm, gt.yaw_rad,
                       align=Alignment(args.align), delta_mm=args.rpe_delta_mm,
                       t_offset_s=offset_s, t_max_diff_s=args.t_max_diff)
    except MetricsError as exc:
        raise UserError(f"{name} vs {args.files[-1]}: {exc}") from None
    for w in _warnings(args, name, est, gt, offset_s, auto):
        print(f"mousepose eval: warning: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(_json_safe({**res.as_dict(), "t_offset_s": offset_s,
                                     "overlap_est": overlap[0], "overlap_gt": overlap[1]}),
                         allow_nan=False))
    else:
        print(f"ATE  {res.ate_mm:10.3f} mm   (n = {res.n}, align {args.align}, t offset {offset_s:+.3f} s; "
              f"overlap {100 * overlap[0]:.1f} % of the estimate, {100 * overlap[1]:.1f} % of the reference)")
        print(f"RPE  {res.rpe_mm:10.3f} mm   (over {args.rpe_delta_mm:g} mm of path)")
        print(f"yaw  {res.final_yaw_err_deg:10.3f} deg  (final)")
    if args.plot:
        from ..io import plots

        title = (f"ATE {res.ate_mm:.2f} mm, RPE {res.rpe_mm:.2f} mm / {args.rpe_delta_mm:g} mm, "
                 f"final yaw {res.final_yaw_err_deg:+.2f} deg")
        shifted = TumTrajectory(est.t_s + offset_s, est.xy_mm, est.yaw_rad)
        try:
            plots.save_eval_figure(args.plot, shifted, gt, title=title,
                                   error=(res.t_s, res.err_mm, res.xy_mm))
        except plots.PlotError as exc:
            raise UserError(str(exc)) from None
    return 0
