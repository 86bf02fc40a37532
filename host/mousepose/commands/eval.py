"""``mousepose eval``: ATE (seed paper eq. 10), RPE over 100 mm, final yaw error."""

from __future__ import annotations

import argparse
import json
import math

from ..errors import UserError
from ..pose.metrics import Alignment, MetricsError, evaluate, time_overlap
from ..io.tum import read_tum


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "eval",
        help="compare an estimated TUM trajectory with ground truth",
        description="ATE: RMS position error, ground truth linearly interpolated at the "
        "estimate's timestamps, no alignment by default (mm). RPE over 100 mm of path (mm). "
        "Final yaw error (deg).",
    )
    p.add_argument("est", metavar="EST.tum")
    p.add_argument("gt", metavar="GT.tum")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="OUT.png", help="trajectory, x/y/yaw against time")
    p.add_argument("--align", choices=[a.value for a in Alignment], default=Alignment.NONE.value)
    p.add_argument("--rpe-delta-mm", type=float, default=100.0, help=argparse.SUPPRESS)
    p.add_argument("--allow-partial", action="store_true",
                   help=f"score even when the two overlap in time over less than "
                        f"{100 * MIN_OVERLAP:g} %% of either file's span")
    p.set_defaults(func=run)


# below this fraction of either file's time span in common, a score would describe a part of
# the run as if it were the whole: refused unless --allow-partial
MIN_OVERLAP = 0.9


def _check_overlap(args: argparse.Namespace, est, gt) -> tuple[float, float]:
    """The time overlap as fractions of (estimate, reference) spans; a UserError below
    MIN_OVERLAP of either unless --allow-partial."""
    f_est, f_gt = time_overlap(est.t_s, gt.t_s)
    if min(f_est, f_gt) < MIN_OVERLAP and not args.allow_partial:
        raise UserError(
            f"{args.est} vs {args.gt}: they overlap in time over {100 * f_est:.1f} % of the "
            f"estimate and {100 * f_gt:.1f} % of the reference (under {100 * MIN_OVERLAP:g} %; "
            "same time base and units? --allow-partial scores the overlap anyway)")
    return f_est, f_gt


def _json_safe(d: dict) -> dict:
    """JSON has no NaN: an undefined metric (an RPE over a path shorter than its delta) is null."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def run(args: argparse.Namespace) -> int:
    if args.plot:
        from ..io import plots

        plots.check_path(args.plot)
    est = read_tum(args.est)
    gt = read_tum(args.gt)
    overlap = _check_overlap(args, est, gt)
    try:
        res = evaluate(est.t_s, est.xy_mm, est.yaw_rad, gt.t_s, gt.xy_mm, gt.yaw_rad,
                       align=Alignment(args.align), delta_mm=args.rpe_delta_mm)
    except MetricsError as exc:
        raise UserError(f"{args.est} vs {args.gt}: {exc}") from None
    if args.json:
        print(json.dumps(_json_safe({**res.as_dict(), "overlap_est": overlap[0],
                                     "overlap_gt": overlap[1]}), allow_nan=False))
    else:
        print(f"ATE  {res.ate_mm:10.3f} mm   (n = {res.n}, align {args.align}; overlap "
              f"{100 * overlap[0]:.1f} % of the estimate, {100 * overlap[1]:.1f} % of the reference)")
        print(f"RPE  {res.rpe_mm:10.3f} mm   (over {args.rpe_delta_mm:g} mm of path)")
        print(f"yaw  {res.final_yaw_err_deg:10.3f} deg  (final)")
    if args.plot:
        from ..io import plots

        plots.save_eval_figure(args.plot, est, gt, title=f"ATE {res.ate_mm:.2f} mm")
    return 0
