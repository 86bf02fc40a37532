"""``mousepose calibrate``: scale, mount angle and position of each sensor from known runs."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from ..bringup.calruns import asks_for, record_runs
from ..device.link import DEFAULT_BAUD
from ..errors import UserError
from ..io.raw import read_recording
from ..io.rigfile import load_health, load_rig, load_ros2, save_rig
from ..pose.calibration import (CalibrationError, Run, SpeedFit, calibrate_checked,
                                calibrate_speed, end_error, fit_gyro_scale,
                                push_turn_warnings)
from ..validate import BAUD, WAIT_S, Number

# what a known run can be: a push of up to 100 m either way, up to 100 turns either way
RUN_AMOUNT = {"straight": Number("mm", -100_000, 100_000), "spin": Number("turns", -100, 100)}


def _run_arg(kind: str):
    def parse(text: str):
        path, sep, amount = text.rpartition(":")
        if not sep or not path:
            unit = "LENGTH_MM" if kind == "straight" else "TURNS"
            raise argparse.ArgumentTypeError(f"expected RUN:{unit}, got {text!r}")
        try:
            value = RUN_AMOUNT[kind].parse(amount)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{text}: {amount}: {exc}") from None
        if value == 0:   # a push of no length or a spin of no angle calibrates nothing
            raise argparse.ArgumentTypeError(f"{text}: want a {kind} run of non-zero "
                                             f"{'length' if kind == 'straight' else 'turns'}")
        return kind, path, value

    return parse


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="estimate each sensor's scale, mount angle and position from known runs",
        description="Least squares over all runs: pushes of known length along body x "
        "(--straight) and in-place spins of known angle about the base origin (--spin). A RUN is "
        "a run folder (`mousepose run --out DIR`), its capture.bin, or a raw CSV log. Runs that "
        "contradict their flag, the nominal rig's flip_y or each other are refused: no rig written. "
        "With --port instead of runs: guided, it asks for two pushes and two spins on the device, "
        "records each in a run folder under --record, checks each as it comes (a run that is not "
        "what was asked is asked for again) and calibrates from them.",
    )
    p.add_argument("--rig", required=True, metavar="NOMINAL.toml", help="nominal rig (cpi, flips)")
    p.add_argument("--straight", type=_run_arg("straight"), action="append", default=[],
                   metavar="RUN:LENGTH_MM")
    p.add_argument("--spin", type=_run_arg("spin"), action="append", default=[], metavar="RUN:TURNS",
                   help="turns, positive counter-clockwise")
    p.add_argument("--from-run", metavar="DIR|FILE",
                   help="instead of known runs: any recorded run (a `mousepose run --out` "
                   "directory, its capture.bin, or a raw CSV); writes the relative scales "
                   "self-calibration tracked at its end (the common scale stays the nominal rig's)")
    p.add_argument("--out", required=True, metavar="RIG.toml")
    g = p.add_argument_group("guided, on the device (--port)")
    g.add_argument("--port", help="record the runs live: /dev/ttyACM0, or a pySerial URL (sim://...)")
    g.add_argument("--record", metavar="DIR", help="where the runs are kept, one run folder each "
                   "(default: RIG-runs beside --out); must not exist yet")
    g.add_argument("--length-mm", type=Number("mm", 0, 100_000, lo_open=True), default=1000.0, metavar="MM",
                   help="length of each push forward, along a ruler (default 1000)")
    g.add_argument("--turns", type=Number("turns", 0, 100, lo_open=True), default=2.0, help="turns of each spin (default 2)")
    g.add_argument("--baud", type=BAUD, default=DEFAULT_BAUD)
    g.add_argument("--yes", action="store_true", help="no prompts (scripts, the virtual rig)")
    g.add_argument("--push-s", type=WAIT_S, default=60.0, metavar="S",
                   help="how long (device time) to wait for each run (default 60)")
    p.set_defaults(func=run)


def run_from_run(args: argparse.Namespace) -> int:
    """The scales the self-calibration tracked over a recorded run, written into a rig file."""
    from ..pose import EstimatorOptions, estimate
    from ..pose.selfcal import USED
    from ..pose.types import SelfCalMode

    nominal = load_rig(args.rig)
    reads = read_recording(args.from_run, nominal.n_sensors)
    rep = estimate(nominal, reads, EstimatorOptions(self_cal=SelfCalMode.TRACK)).self_cal
    if not np.any(rep.status == USED):
        raise UserError(f"{args.from_run}: the run never moved three sensors together: "
                        "nothing to calibrate from")
    rel, sd = rep.scale_rel[-1], rep.sigma_rel[-1]
    rig = nominal.replace(scale=nominal.scale * rel)
    print("sensor  scale      was        change    sd", file=sys.stdout)
    for i in range(rig.n_sensors):
        print(f"{i:6d}  {rig.scale[i]:.5f}  {nominal.scale[i]:.5f}  {100 * (rel[i] - 1):+7.2f} %  "
              f"{100 * sd[i]:.2f} %", file=sys.stdout)
    for ev in rep.events:
        print(ev.message(), file=sys.stdout)
    header = (f"Scales tracked by `mousepose calibrate --from-run {args.from_run}` (relative to "
              f"{args.rig}; the common scale of all sensors is not observable and stays as it was)")
    save_rig(rig, args.out, header=header, health=load_health(args.rig),
             ros2=load_ros2(args.rig))
    return 0


def run(args: argparse.Namespace) -> int:
    if args.port:
        if args.straight or args.spin or args.from_run:
            raise UserError("give either --port (guided) or recorded runs (--straight/--spin, --from-run), not both")
        return run_guided(args)
    if args.from_run:
        if args.straight or args.spin:
            raise UserError("give either --from-run or --straight/--spin runs, not both")
        return run_from_run(args)
    nominal = load_rig(args.rig)
    runs = []
    todo = args.straight + args.spin
    for k, (kind, path, value) in enumerate(todo):
        if sys.stderr.isatty():
            sys.stderr.write(f"\rcalibrate: reading run {k + 1}/{len(todo)}  ")
            sys.stderr.flush()
        reads = read_recording(path, nominal.n_sensors)
        amount = value if kind == "straight" else 2 * math.pi * value
        runs.append(Run(kind, amount, reads.dx_counts, reads.dy_counts, reads.ok, label=f"{path}",
                        t_us=reads.t_us, gz_raw=reads.gz_raw, gyro_ok=reads.gyro_ok))
    if sys.stderr.isatty():
        sys.stderr.write("\r" + " " * 40 + "\r")
    header = "Calibrated by `mousepose calibrate` from:\n" + "\n".join(
        f"  {k} {p}:{v:g}" for k, p, v in todo)
    return write_calibrated(args, nominal, runs, header)


def run_guided(args: argparse.Namespace) -> int:
    """The runs asked for and recorded live (``bringup.calruns``), then calibrated as run folders are."""
    nominal = load_rig(args.rig)
    out = Path(args.out)
    record = Path(args.record) if args.record else out.with_name(out.stem + "-runs")
    if record.exists():
        raise UserError(f"{record} exists already: give --record a new folder (the runs are kept there)")
    interactive = sys.stdin.isatty() and not args.yes
    if interactive and args.port.startswith("sim://"):
        # the virtual robot moves on the URL's schedule: waiting for Enter would let a run go
        # by unrecorded, and the next one would be refused as the wrong kind
        print("virtual rig: its robot does each run on the URL's schedule and cannot wait for "
              "Enter: recording without asking (as with --yes)", flush=True)
        interactive = False

    def say(text: str) -> None:
        print(text, flush=True)

    def ready(text: str) -> bool:
        if interactive:
            try:
                input(f">>> {text}; put the robot at its start and press Enter, then go ...")
            except EOFError:
                raise UserError(f"stopped, no rig written (the runs so far are in {record})") from None
        return interactive

    def progress(text: str) -> None:     # on a terminal: one line, rewritten in place
        print(f"\r{text}\033[K", end="", flush=True)

    def say_line(text: str) -> None:
        if sys.stdout.isatty():
            print("\r\033[K", end="")
        say(text)

    asks = asks_for(args.length_mm, args.turns)
    recorded = record_runs(args.port, args.baud, nominal, asks, record, say_line, ready,
                           args.push_s, progress=progress if sys.stdout.isatty() else None)
    lines = [f"  {r.ask.kind} {r.folder}/:{r.ask.amount:g}" for r in recorded]
    header = f"Calibrated by `mousepose calibrate --port {args.port}` from the runs it recorded:\n" + "\n".join(lines)
    again = " ".join(f"--{r.ask.kind} {r.folder}/:{r.ask.amount:g}" for r in recorded)
    try:
        rc = write_calibrated(args, nominal, [r.run for r in recorded], header)
    except UserError as exc:
        raise UserError(f"{exc} (the runs are kept in {record})") from None
    print(f"the runs are kept in {record}; `mousepose calibrate --rig {args.rig} {again} --out RIG.toml` "
          "calibrates from them again", flush=True)
    return rc


def write_calibrated(args: argparse.Namespace, nominal, runs: list[Run], header: str) -> int:
    """The one way from checked runs to a rig file, for run folders and guided runs alike:
    checks, calibration, the table, the rig (with the nominal's [health] and [ros2])."""
    try:
        cal, warnings = calibrate_checked(nominal, runs)
    except CalibrationError as exc:
        raise UserError(str(exc)) from None
    for w in warnings:
        print(f"mousepose calibrate: warning: {w}", file=sys.stderr)
    speed = calibrate_speed(nominal, runs, cal)
    cal = speed.calibration
    for w in push_turn_warnings(cal.rig, runs):
        print(f"mousepose calibrate: warning: {w}", file=sys.stderr)
    rig = with_gyro_scale(cal.rig.replace(imu=nominal.imu), runs)
    problem = rig.undetermined()
    if problem:   # e.g. a straight run given as --spin: every sensor "at the centre"
        raise UserError(f"the calibrated rig is unusable, not written: {problem}; check that "
                        "each --straight/--spin run is what it says")
    print_before_after(nominal, cal, runs)
    print_speed_fit(speed, runs)
    # the nominal rig's [health] and [ros2] tables belong to the robot, not to its geometry
    save_rig(rig, args.out, header=header, health=load_health(args.rig),
             ros2=load_ros2(args.rig))
    return 0


def with_gyro_scale(rig, runs: list[Run]):
    """``rig`` with its [imu] scale fitted from the spins' gyro (unchanged without one)."""
    fit = fit_gyro_scale(rig.imu, runs)
    if fit is None:
        return rig
    print(f"gyro: scale {fit.scale:.5f} +- {fit.scale_sd:.5f} (was {rig.imu.scale:.5f}) from "
          f"{fit.spins} spin(s), zero-rate offset {fit.bias_dps:+.3f} dps taken out; residuals "
          + ", ".join(f"{r:+.2f}" for r in fit.residual_deg) + " deg", file=sys.stdout)
    return rig.replace(imu=dataclasses.replace(rig.imu, scale=fit.scale, scale_sd=fit.scale_sd))


def print_before_after(nominal, cal, runs: list[Run]) -> None:
    """Each sensor calibrated (and what the nominal rig said), then where each run ends under
    the nominal and the calibrated rig."""
    out, rig = sys.stdout, cal.rig

    def row(head: str, r, i: int) -> str:
        return (f"{head:>6}  {r.scale[i]:.5f}  {math.degrees(r.angles_rad[i]):10.4f}  "
                f"{r.positions_mm[i, 0]:8.3f}  {r.positions_mm[i, 1]:8.3f}")

    print("sensor  scale      angle_deg   x_mm      y_mm     max resid (counts, %)", file=out)
    for i in range(rig.n_sensors):
        r, rr = cal.residual_counts[:, i], cal.residual_rel[:, i]
        print(row(str(i), rig, i) + f"   {np.nanmax(r):8.2f}, {100 * np.nanmax(rr):.3f} %", file=out)
        print(row("was", nominal, i), file=out)
    print("where each run ends against where it should: nominal rig -> calibrated rig", file=out)
    for run in runs:
        (mm0, deg0), (mm1, deg1) = end_error(nominal, run), end_error(rig, run)
        what = f"{run.amount:g} mm" if run.kind == "straight" else f"{run.amount / (2 * math.pi):+g} turns"
        print(f"  {mm0:7.1f} mm {deg0:+7.2f} deg -> {mm1:5.1f} mm {deg1:+6.2f} deg   "
              f"{run.kind} {what}  {run.label}", file=out)


def print_speed_fit(fit: SpeedFit, runs: list[Run]) -> None:
    """Each sensor's scale and its sd (at rest, and where the runs know its reading best), its
    speed-dependent scale k (or the line saying the runs cannot tell it), then each run's speed
    and its largest residual without and with k."""
    out = sys.stdout
    rig = fit.calibration.rig
    for i in range(fit.k.size):
        # the sd from the runs' count noise (the estimator's noise model, inflated where the
        # residuals are larger): what any calibration from these runs is left with
        print(f"sensor {i}: scale {rig.scale[i]:.5f} +- {100 * fit.scale_sd[i]:.3f} %"
              + (f", its reading at {fit.best_m_s[i]:.2f} m/s (where these runs know it best) "
                 f"+- {100 * fit.best_sd[i]:.3f} %" if fit.best_m_s[i] > 0 else ""), file=out)
        if fit.observable[i]:
            print(f"sensor {i}: speed_scale_per_m_s {fit.k[i]:+.4f} +- {fit.sd[i]:.4f} "
                  f"(reads {100 * fit.k[i]:.1f} % less per m/s of its floor speed)", file=out)
    if fit.note:
        print(fit.note, file=out)
    print("each run: mean floor speed (m/s, per sensor), largest residual without -> with k",
          file=out)
    for j, r in enumerate(runs):
        v = " ".join(f"{s:.2f}" for s in fit.speeds_m_s[j])
        print(f"  {r.kind:8s} {v}   {100 * np.nanmax(fit.plain.residual_rel[j]):.3f} % -> "
              f"{100 * np.nanmax(fit.calibration.residual_rel[j]):.3f} %   {r.label}", file=out)
