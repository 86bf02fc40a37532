"""``mousepose replay``: a raw CSV log or a binary capture -> TUM trajectory (+ sensor health)."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ..capture import open_capture
from ..errors import UserError
from ..pose import EstimatorOptions, FrameFlag, Reads, SensorState, estimate
from ..pose.types import SelfCalMode
from ..rawcsv import read_raw_csv
from ..rig import load_rig
from ..tum import write_tum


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
    p.add_argument("--tum", required=True, metavar="OUT.tum", help="estimated trajectory")
    p.add_argument("--sensor-log", metavar="OUT.csv", help="per-row sensor health")
    p.add_argument("--no-robust", action="store_true", help="no fault detection/exclusion")
    p.add_argument("--self-cal", choices=[m.value for m in SelfCalMode], default=SelfCalMode.ON.value,
                   help="online relative-scale calibration from the sensors' redundancy: off = the "
                   "rig file's scales, track = estimate and report only, on = estimate and use "
                   "where significant (default; see mousepose/pose/README.md for the figures)")
    p.add_argument("--self-cal-log", metavar="OUT.csv",
                   help="per block: each sensor's relative scale and its sd; surface events")
    p.add_argument("--plot", metavar="OUT.png",
                   help="trajectory with each sensor's track, x/y/yaw against time, health strip")
    p.add_argument("--gt", metavar="GT.tum", help="reference trajectory for --plot")
    p.set_defaults(func=run)


def reads_from_batch(batch):
    """SAMPLE frames (protocol S6.1) -> ``Reads``.

    Cumulative counts are differenced modulo 2^32 (S6.1.3); a ``seq`` jump means frames were
    lost but not their motion, so the next frame's counts bridge the gap (flagged). A sensor is
    usable for a frame when OK is set and FAULT is not; REINIT marks a re-entry; DXOVF/DYOVF
    mark lost motion. Quality is carried forward between QFRESH frames.
    """
    from .. import protocol as pr

    st = np.asarray(batch.status)
    dx = pr.unwrap_counts(batch.x_counts)
    dy = pr.unwrap_counts(batch.y_counts)
    seq = np.asarray(batch.seq, np.int64)
    gap = np.zeros(seq.size, bool)
    gap[1:] = ((seq[1:] - seq[:-1]) % 65536) != 1
    t = np.asarray(batch.t_us, np.int64)
    t_us = np.concatenate([[0], np.cumsum((np.diff(t) % (1 << 32)))]) + (t[0] if t.size else 0)
    ok = ((st & pr.ST_OK) != 0) & ((st & pr.ST_FAULT) == 0)
    # a re-initialised sensor's first frame covers an interval it did not fully see
    ok &= (st & pr.ST_REINIT) == 0
    ovf = (st & (pr.ST_DXOVF | pr.ST_DYOVF)) != 0
    q = np.asarray(batch.quality, np.int64)
    fresh = (st & pr.ST_QFRESH) != 0
    if fresh.any():
        # carry the last fresh reading forward (rows before the first: unknown -> as read)
        idx = np.where(fresh, np.arange(q.shape[0])[:, None], 0)
        np.maximum.accumulate(idx, axis=0, out=idx)
        q = np.where(np.maximum.accumulate(fresh, axis=0), np.take_along_axis(q, idx, axis=0), q)
    quality = q if np.any(q > 0) else None
    return Reads(t_us=t_us, dx_counts=dx, dy_counts=dy, ok=ok, overflow=ovf, quality=quality,
                 gap_bridged=gap)


def reads_from_capture(path, n_sensors: int):
    """Decode a capture file (the raw byte stream, COBS frames 0x00-delimited) into ``Reads``."""
    from .. import protocol as pr

    with open_capture(path) as fh:
        data = fh.read()
    batch = pr.decode_samples(data, n_sensors)
    if len(batch) == 0:
        extra = f" ({batch.frames_other_n} SAMPLEs with another sensor count)" if batch.frames_other_n else ""
        raise UserError(f"{path}: no SAMPLE frames for {n_sensors} sensors{extra}")
    return reads_from_batch(batch)


def health_csv(est, n_sensors: int) -> str:
    """Per-row health: flags by name, sensors used, and each sensor's state and residual."""
    names = ["t_us", "flags", "held", "inconsistent", "gap_bridged", "n_used"]
    names += [f"s{i}_state" for i in range(n_sensors)]
    names += [f"s{i}_resid_mm" for i in range(n_sensors)]
    names += ["sigma_x_mm", "sigma_y_mm", "sigma_yaw_rad"]
    f = est.flags.astype(np.int64)
    sd = np.sqrt(np.clip(np.diagonal(est.twist_cov, axis1=1, axis2=2), 0, np.inf))
    cols = [
        est.t_us.astype(np.int64).astype(str),
        f.astype(str),
        ((f & FrameFlag.HELD) != 0).astype(int).astype(str),
        ((f & FrameFlag.INCONSISTENT) != 0).astype(int).astype(str),
        ((f & FrameFlag.GAP_BRIDGED) != 0).astype(int).astype(str),
        est.n_used.astype(str),
    ]
    state_names = np.array([s.name.lower() for s in SensorState])
    cols += [state_names[est.sensor_state[:, i]] for i in range(n_sensors)]
    cols += [np.char.mod("%.4f", est.residual_mm[:, i]) for i in range(n_sensors)]
    cols += [np.char.mod("%.3g", sd[:, k]) for k in range(3)]
    rows = np.column_stack(cols)
    return ",".join(names) + "\n" + "\n".join(",".join(r) for r in rows) + "\n"


def self_cal_csv(report, n_sensors: int) -> str:
    """Self-calibration log: one ``estimate`` row per block (status: none / used / rejected,
    i.e. too little motion, an update, a fault), one ``event`` row per surface change, whose
    scale column is the factor the sensor's scale changed by there."""
    names = ["t_us", "kind", "status"]
    for i in range(n_sensors):
        names += [f"s{i}_scale", f"s{i}_sigma"]
    names.append("message")
    status = np.array(["none", "used", "rejected"])[report.status]
    lines = [",".join(names)]
    for k in range(report.t_us.size):
        vals = [f"{report.scale_rel[k, i]:.5f},{report.sigma_rel[k, i]:.5f}" for i in range(n_sensors)]
        lines.append(f"{report.t_us[k]},estimate,{status[k]}," + ",".join(vals) + ",")
    for ev in report.events:
        vals = ["," if i != ev.sensor else f"{1 + ev.scale_change:.5f},{ev.sigma:.5f}"
                for i in range(n_sensors)]
        lines.append(f"{ev.t_us},event,," + ",".join(vals) + f",{ev.message().replace(',', ';')}")
    return "\n".join(lines) + "\n"


def _write(path: str, text: str) -> None:
    try:
        with open(path, "w") as fh:
            fh.write(text)
    except OSError as exc:
        raise UserError(f"{path}: cannot write: {exc.strerror or exc}") from None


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
    _progress("reading input")
    if args.raw_csv:
        reads = read_raw_csv(args.raw_csv, rig.n_sensors)
    else:
        reads = reads_from_capture(args.capture, rig.n_sensors)
    if reads.n_reads == 0:
        raise UserError("no reads in the input")
    _progress(f"estimating {reads.n_reads} reads")
    est = estimate(rig, reads, EstimatorOptions(robust=not args.no_robust,
                                                self_cal=SelfCalMode(args.self_cal)))
    _progress("writing")
    t0 = 0  # device time is kept as is: TUM t = t_us / 1e6
    write_tum(args.tum, (est.t_us - t0) * 1e-6, est.xy_mm, est.yaw_rad)
    if args.sensor_log:
        _write(args.sensor_log, health_csv(est, rig.n_sensors))
    if args.self_cal_log:
        _write(args.self_cal_log, self_cal_csv(est.self_cal, rig.n_sensors))
    if est.self_cal is not None:
        for ev in est.self_cal.events:
            print(f"replay: {ev.message()}", file=sys.stderr)
    if args.plot:
        from .. import plots
        from ..tum import TumTrajectory, read_tum

        gt = read_tum(args.gt) if args.gt else None
        e = TumTrajectory(est.t_us * 1e-6, est.xy_mm, est.yaw_rad)
        try:
            plots.save_eval_figure(args.plot, e, gt, positions_mm=rig.positions_mm,
                                   health=(est.sensor_state, est.flags))
        except plots.PlotError as exc:
            raise UserError(str(exc)) from None
    if sys.stderr.isatty():
        sys.stderr.write("\r" + " " * 50 + "\r")
    return 0
