"""`mousepose run --port URL --rig RIG.toml`: live pose, sensor health, logs, ROS 2 topics."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..daemon import Daemon, RunOptions
from ..health import Health, HealthThresholds
from ..rig import load_health, load_rig


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run the live daemon: pose, health, logs, ROS 2 odometry",
        description="Stream from a device (a tty, or any pySerial URL such as socket:// or the "
                    "virtual rig's sim://), estimate the pose, watch every sensor's health, log "
                    "everything, and optionally publish ROS 2 topics over DDS.")
    p.add_argument("--port", required=True, help="/dev/ttyACM0, or a pySerial URL (sim://...)")
    p.add_argument("--rig", required=True, help="rig TOML file (or a built-in rig name)")
    p.add_argument("--baud", type=int, default=1_000_000)
    p.add_argument("--frame-rate", type=int, metavar="HZ", help="ask the device for this SAMPLE rate")
    p.add_argument("--cpi", type=int, help="ask the device for this resolution")
    p.add_argument("--out", metavar="DIR", help="write capture.bin, pose.tum and bag/ in DIR")
    p.add_argument("--capture", metavar="FILE", help="raw capture (default DIR/capture.bin)")
    p.add_argument("--tum", metavar="FILE", help="TUM trajectory (default DIR/pose.tum)")
    p.add_argument("--bag", metavar="DIR", help="rosbag2 (MCAP) directory (default DIR/bag)")
    p.add_argument("--ros2", action="store_true", help="publish /odom, /tf, /tf_static, /diagnostics over DDS")
    p.add_argument("--dds-network", action="store_true",
                   help="let DDS use the network (default: loopback only, no multicast)")
    p.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or 0)")
    p.add_argument("--publish-rate", type=float, default=50.0, metavar="HZ",
                   help="rate of /odom and /tf (default 50)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds of data")
    p.add_argument("--frames", type=int, metavar="N", help="stop after N SAMPLE frames")
    p.add_argument("--no-reconnect", action="store_true", help="stop when the link is lost")
    # health thresholds: these options, else the rig file's [health] table, else the defaults
    d = HealthThresholds()
    p.add_argument("--quality-min", type=int,
                   help=f"IMAGE_QUALITY below this degrades a sensor (default {d.quality_min})")
    p.add_argument("--stale-ms", type=float,
                   help=f"no frame for this long: stale (default {d.stale_after_ms:g})")
    p.add_argument("--frozen-frames", type=int,
                   help=f"frames without motion while the others move: stale (default {d.frozen_frames})")
    p.add_argument("--quiet", action="store_true", help="no periodic status lines")
    p.set_defaults(func=run)


def options_from_args(args: argparse.Namespace) -> RunOptions:
    out = Path(args.out) if args.out else None

    def pick(explicit, default_name):
        if explicit:
            return Path(explicit)
        return out / default_name if out else None

    rig = load_rig(args.rig)
    th = load_health(args.rig)
    cli = {"quality_min": args.quality_min, "stale_ms": args.stale_ms,
           "frozen_frames": args.frozen_frames}
    th.update({k: v for k, v in cli.items() if v is not None})
    thresholds = HealthThresholds(**{
        {"stale_ms": "stale_after_ms"}.get(k, k): v for k, v in th.items()})
    return RunOptions(
        port=args.port, rig=rig, baud=args.baud, frame_hz=args.frame_rate,
        cpi=args.cpi, capture=pick(args.capture, "capture.bin"), tum=pick(args.tum, "pose.tum"),
        bag=pick(args.bag, "bag"), ros2=args.ros2, dds_network=args.dds_network,
        domain_id=args.domain_id, publish_hz=args.publish_rate, duration_s=args.duration,
        max_frames=args.frames, reconnect=not args.no_reconnect, thresholds=thresholds)


def status_line(d: Daemon) -> str:
    s = d.stats
    step = d.last_step
    pose = "pose -" if step is None else (
        f"x {step.xy_mm[0] / 1000:+.3f} m  y {step.xy_mm[1] / 1000:+.3f} m  "
        f"yaw {step.yaw_rad * 57.29577951308232:+.1f} deg")
    health = " ".join(f"s{i}:{h.name.lower()}" for i, h in enumerate(d.health.states))
    return (f"{s.frames} frames ({s.rate_hz():.0f}/s)  {pose}  | crc {s.crc_errors} "
            f"lost {s.frames_lost} reboots {s.reboots} | {health}")


class _PlainView:
    """A status line every few seconds, for logs and pipes."""

    def __init__(self, every_s: float = 2.0):
        self.every_s = every_s
        self._last = time.monotonic()

    def __call__(self, d: Daemon) -> None:
        if time.monotonic() - self._last >= self.every_s:
            self._last = time.monotonic()
            print(status_line(d), flush=True)


class _RichView:
    """A live table on a terminal."""

    COLOURS = {Health.OK: "green", Health.DEGRADED: "yellow", Health.STALE: "magenta",
               Health.MISSING: "red"}

    def __init__(self):
        from rich.console import Console
        from rich.live import Live

        self.console = Console(log_path=False)
        self.live = Live(console=self.console, refresh_per_second=4, transient=False)
        self.live.start()

    def log(self, line: str) -> None:
        self.console.log(line)

    def __call__(self, d: Daemon) -> None:
        from rich.table import Table

        t = Table(title=f"mousepose run  {d.opts.port}", expand=False)
        t.add_column("")
        t.add_column("")
        s, step = d.stats, d.last_step
        if step is not None:
            t.add_row("pose", f"x {step.xy_mm[0] / 1000:+.4f} m   y {step.xy_mm[1] / 1000:+.4f} m"
                      f"   yaw {step.yaw_rad * 57.29577951308232:+.2f} deg")
        t.add_row("frames", f"{s.frames}  ({s.rate_hz():.0f}/s)")
        t.add_row("link", f"crc errors {s.crc_errors}  other {s.other_errors}  frames lost "
                  f"{s.frames_lost}  gaps {s.gaps_bridged}  reconnects {s.reconnects}  "
                  f"reboots {s.reboots}")
        for i, trk in enumerate(d.health.sensors):
            c = self.COLOURS[trk.state]
            t.add_row(f"sensor {i}", f"[{c}]{trk.state.name.lower()}[/{c}]  {trk.reason}  "
                      f"quality {trk.quality}")
        self.live.update(t)

    def close(self) -> None:
        self.live.stop()


def run(args: argparse.Namespace) -> int:
    opts = options_from_args(args)
    rich_view = None
    if sys.stdout.isatty() and not args.quiet:
        rich_view = _RichView()
        log, view = rich_view.log, rich_view
    else:
        def log(line: str) -> None:
            print(line, flush=True)
        view = None if args.quiet else _PlainView()
    daemon = Daemon(opts, log=log, view=view)
    try:
        stats = daemon.run()
    finally:
        if rich_view:
            rich_view.close()
    print(f"stopped: {status_line(daemon)}", flush=True)
    written = [str(p) for p in (opts.capture, opts.tum, opts.bag) if p]
    if written:
        print("wrote " + ", ".join(written), flush=True)
    return 0 if stats.frames else 1
