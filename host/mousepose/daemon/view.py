"""What the daemon shows while it runs: a live table on a terminal, a status line every few
seconds in logs and pipes, and the one-line summary when it stops."""

from __future__ import annotations

import time

from .health import Health
from .loop import Daemon

RAD_TO_DEG = 57.29577951308232


def status_line(d: Daemon) -> str:
    s = d.stats
    step = d.last_step
    pose = "pose -" if step is None else (
        f"x {step.xy_mm[0] / 1000:+.3f} m  y {step.xy_mm[1] / 1000:+.3f} m  "
        f"yaw {step.yaw_rad * RAD_TO_DEG:+.1f} deg")
    health = " ".join(f"s{i}:{h.name.lower()}" for i, h in enumerate(d.health.states))
    cal = self_cal_words(d)
    gyro = gyro_words(d)
    return (f"{s.frames} frames ({s.rate_hz():.0f}/s)  {pose}  | crc {s.crc_errors} "
            f"lost {s.frames_lost} reboots {s.reboots} | {health}" + (f" | scale {cal}" if cal else "")
            + (f" | gyro {gyro}" if gyro else ""))


def gyro_words(d: Daemon) -> str:
    """The gyro's bias and sd, the mice's common scale ('' without a gyro fused)."""
    g = d.estimator.gyro_state()
    if g is None:
        return ""
    return (f"bias {g.bias_dps:+.3f}+-{g.bias_sd_dps:.3f} dps  mice scale "
            f"{g.mice_scale:.4f}+-{g.mice_scale_sd:.4f}")


def self_cal_words(d: Daemon) -> str:
    """Each sensor's tracked relative scale and its sd ('' while self-calibration is off)."""
    cal = d.estimator.self_cal_estimates()
    if cal is None:
        return ""
    return cal.words()


class PlainView:
    """A status line every few seconds, for logs and pipes."""

    def __init__(self, every_s: float = 2.0):
        self.every_s = every_s
        self._last = time.monotonic()

    def __call__(self, d: Daemon) -> None:
        if time.monotonic() - self._last >= self.every_s:
            self._last = time.monotonic()
            print(status_line(d), flush=True)


class RichView:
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
                      f"   yaw {step.yaw_rad * RAD_TO_DEG:+.2f} deg")
        t.add_row("frames", f"{s.frames}  ({s.rate_hz():.0f}/s)")
        t.add_row("link", f"crc errors {s.crc_errors}  other {s.other_errors}  frames lost "
                  f"{s.frames_lost}  gaps {s.gaps_bridged}  reconnects {s.reconnects}  "
                  f"reboots {s.reboots}")
        for i, trk in enumerate(d.health.sensors):
            c = self.COLOURS[trk.state]
            t.add_row(f"sensor {i}", f"[{c}]{trk.state.name.lower()}[/{c}]  {trk.reason}  "
                      f"quality {trk.quality}")
        cal = self_cal_words(d)
        if cal:
            t.add_row("self-cal", f"relative scale {cal}")
        gyro = gyro_words(d)
        if gyro:
            t.add_row("gyro", gyro)
        self.live.update(t)

    def close(self) -> None:
        self.live.stop()
