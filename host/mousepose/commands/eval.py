"""``mousepose eval``: ATE (seed paper eq. 10), RPE over 100 mm, final yaw error."""

from __future__ import annotations

import argparse
import json

from ..errors import UserError
from ..pose.metrics import Alignment, MetricsError, evaluate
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
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.plot:
        from ..io import plots

        plots.check_path(args.plot)
    est = read_tum(args.est)
    gt = read_tum(args.gt)
    try:
        res = evaluate(est.t_s, est.xy_mm, est.yaw_rad, gt.t_s, gt.xy_mm, gt.yaw_rad,
                       align=Alignment(args.align), delta_mm=args.rpe_delta_mm)
    except MetricsError as exc:
        raise UserError(f"{args.est} vs {args.gt}: {exc}") from None
    if args.json:
        print(json.dumps(res.as_dict()))
    else:
        print(f"ATE  {res.ate_mm:10.3f} mm   (n = {res.n}, align {args.align})")
        print(f"RPE  {res.rpe_mm:10.3f} mm   (over {args.rpe_delta_mm:g} mm of path)")
        print(f"yaw  {res.final_yaw_err_deg:10.3f} deg  (final)")
    if args.plot:
        from ..io import plots

        plots.save_eval_figure(args.plot, est, gt, title=f"ATE {res.ate_mm:.2f} mm")
    return 0
