"""Guided calibration (`mousepose calibrate --port`): the runs recorded live, each checked as it comes.

The user is asked for each run in turn (two pushes forward of a known length, a spin
counter-clockwise and one back). Each is recorded through the daemon's capture path (an
``io.capture.CaptureWriter`` on the link's received bytes) into its own run folder, read back
with ``io.raw.read_recording`` like any recording, and checked with
``pose.calibration.check_run``, the check `calibrate --straight/--spin` gives run folders. A run
that contradicts what was asked (another kind, the other direction, far from the length or
turns asked for) is kept, with the reason in its folder, and asked for again. The accepted
runs go to the caller, which calibrates them as it calibrates run folders.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..device.link import DeviceLink, open_port
from ..errors import UserError
from ..io.capture import CaptureWriter
from ..io.raw import RUN_CAPTURE, read_recording
from ..pose.calibration import (CalibrationError, Run, RunContradiction, run_speeds, check_run,
                                fit_run)
from ..pose.live import LiveEstimator
from ..pose.rig import Rig
from .watch import watch

STILL_S = 1.0  # a run is over after this long without counts (a hand pausing mid-spin is not)
REFUSED_NOTE = "refused.txt"  # in a refused run's folder: why it was not used


@dataclass(frozen=True)
class Ask:
    """One run the user is asked for: its kind, amount as the command line gives it (mm,
    turns), what to do, and the folder it is recorded in."""

    kind: str
    amount: float
    text: str
    name: str

    @property
    def amount_si(self) -> float:
        """mm for a push, radians for a spin (``pose.calibration.Run``)."""
        return self.amount if self.kind == "straight" else 2 * math.pi * self.amount


def asks_for(length_mm: float, turns: float) -> list[Ask]:
    """Two pushes forward, slow then fast, and two spins, one each way, slow then fast: two of
    each kind give the residuals, and two speeds of each the speed-dependent scale (k)."""
    push = ("push the robot {l:g} mm straight forward along a ruler (without turning), {pace}, "
            "then hold it still")
    spin = ("spin the robot {t:g} turns {way} (seen from above) in place about its base origin, "
            "{pace}, then hold it still")
    slow_s, fast_s = length_mm / 150.0, length_mm / 500.0   # about 0.15 and 0.5 m/s
    return [Ask("straight", length_mm, push.format(l=length_mm, pace=f"SLOWLY (about {slow_s:.0f} s, "
                                                   "0.15 m/s)"), "straight1"),
            Ask("straight", length_mm, push.format(l=length_mm, pace=f"FAST (about {fast_s:.0f} s, "
                                                   "0.5 m/s)"), "straight2"),
            Ask("spin", turns, spin.format(t=turns, way="counter-clockwise",
                                           pace="SLOWLY (about 4 s a turn)"), "spin1"),
            Ask("spin", -turns, spin.format(t=turns, way="clockwise",
                                            pace="FAST (about 1.5 s a turn)"), "spin2")]


@dataclass(frozen=True)
class Recorded:
    ask: Ask
    folder: Path
    run: Run


def _summary(nominal: Rig, run: Run) -> str:
    m = fit_run(nominal, run)
    if m is None:
        return "fewer than two usable sensors: not checked"
    fast = float(run_speeds(nominal, run).max())   # the sensor farthest from the centre
    if run.kind == "straight":
        return f"the counts fit a push of {m.push_mm:.0f} mm along x at {fast:.2f} m/s"
    return (f"the counts fit a spin of {m.spin_rad / (2 * math.pi):+.2f} turns, the outermost "
            f"sensor at {fast:.2f} m/s")


def _check(nominal: Rig, ask: Ask, run: Run) -> str | None:
    """Why the run is not the one asked for, or None. An amount far from the one asked for is
    a refusal here (the user was told the length), not the warning a run folder gets."""
    try:
        off = check_run(nominal, run, given=f"asked for as a {'push' if ask.kind == 'straight' else 'spin'}")
    except RunContradiction as exc:
        return exc.finding
    except CalibrationError as exc:
        return str(exc)
    return off[0] if off else None


def record_runs(url: str, baud: int, nominal: Rig, asks: list[Ask], out_dir: Path,
                say: Callable[[str], None], ready: Callable[[str], bool],
                max_s: float, attempts: int = 3,
                progress: Callable[[str], None] | None = None) -> list[Recorded]:
    """Each ask in turn: ``ready(text)`` tells the user what to do (True: it waited for them,
    what came meanwhile is dropped); the run is watched for up to ``max_s`` of device time,
    recorded, read back and checked; ``say`` gets one line per outcome, ``progress`` one
    about twice a second while the robot moves (how far the nominal rig says it went). A run
    refused ``attempts`` times is one UserError."""
    port = open_port(url, baud)
    try:
        link = DeviceLink(port)
        info = link.handshake()
        if info["n"] != nominal.n_sensors:
            raise UserError(f"the rig file has {nominal.n_sensors} sensors, the device reads {info['n']}: "
                            "fix the rig file or flash the firmware for this N")
        if abs(nominal.cpi - info["cpi"]) > 0.5:
            raise UserError(f"the rig file says cpi = {nominal.cpi:g}, the device runs at {info['cpi']}: "
                            "set cpi in the rig file")
        done = []
        for k, ask in enumerate(asks):
            head = f"run {k + 1}/{len(asks)}"
            for attempt in range(1, attempts + 1):
                folder = out_dir / (ask.name if attempt == 1 else f"{ask.name}-try{attempt}")
                if ready(f"{head}: {ask.text}"):
                    port.reset_input_buffer()   # what came while the user got ready is not the run
                why, run = _record(link, nominal, ask, folder, max_s, progress)
                if why is None:
                    say(f"{head}: ok, {_summary(nominal, run)} (recorded in {folder})")
                    done.append(Recorded(ask, folder, run))
                    break
                if folder.is_dir():
                    (folder / REFUSED_NOTE).write_text(f"asked: {ask.text}\nrefused: {why}\n")
                    kept = f"; kept in {folder}, not used"
                else:
                    kept = ""
                last = attempt == attempts
                say(f"{head}: refused: {why}{kept}" + ("" if last else "; do it again"))
                if last:
                    raise UserError(f"{head} refused {attempts} times, no rig written: {why} (the "
                                    f"recordings are in {out_dir})")
    finally:
        port.close()
    return done


class _Progress:
    """Where the nominal rig puts the robot so far: the progress line of a run, fed the new
    reads each time (the live estimator carries the pose, so each line costs only them)."""

    def __init__(self, nominal: Rig, show: Callable[[str], None]):
        self.live, self.show, self.t0 = LiveEstimator(nominal), show, None

    def __call__(self, reads) -> None:
        self.t0 = int(reads.t_us[0]) if self.t0 is None else self.t0
        e = self.live.feed(reads)
        x, y = e.xy_mm[-1]
        t_s = (int(reads.t_us[-1]) - self.t0) * 1e-6
        self.show(f"  ... {t_s:4.1f} s: {math.hypot(x, y):5.0f} mm from the start, "
                  f"{float(e.yaw_rad[-1]) / (2 * math.pi):+.2f} turns (nominal rig)")


def _record(link: DeviceLink, nominal: Rig, ask: Ask, folder: Path, max_s: float,
            progress: Callable[[str], None] | None = None) -> tuple[str | None, Run | None]:
    """One run recorded in ``folder``: (why it is refused or None, the run if it was read)."""
    writer = CaptureWriter(folder / RUN_CAPTURE)
    link.on_bytes = writer.write
    show = None if progress is None else _Progress(nominal, progress)
    try:
        w = watch(link, nominal.n_sensors, max_s, still_s=STILL_S, progress=show)
    finally:
        link.on_bytes = None
        writer.close(keep=True)
    if w.notes:
        raise UserError(f"the device: {w.notes[0]}")
    if not w.moved:
        return f"no motion within {max_s:g} s", None
    if not w.ended:
        return f"the robot did not come to rest within {max_s:g} s", None
    reads = read_recording(folder, nominal.n_sensors)
    run = Run(ask.kind, ask.amount_si, reads.dx_counts, reads.dy_counts, reads.ok, label=str(folder),
              t_us=reads.t_us, gz_raw=reads.gz_raw, gyro_ok=reads.gyro_ok)
    return _check(nominal, ask, run), run
