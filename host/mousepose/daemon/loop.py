"""`mousepose run`: the live daemon. Device in; pose, health, logs and ROS 2 topics out.

One loop, single-threaded: read what the port has, decode, place each SAMPLE on the session
timeline, turn the frames into reads and feed the live estimator in small batches, update
sensor health, write the outputs. Device timestamps drive the maths; the host clock only
stamps messages (through ``DeviceClock``). The parts, each testable alone:

- ``connector``: open, handshake, configure; reconnect with backoff;
- ``timeline``: session time across links and reboots, reboot detection, frames lost;
- ``protocol.samples.SampleReads`` + ``pose.live.LiveEstimator``: SAMPLE -> reads -> pose;
- ``health``: per-sensor state machine; ``outputs``: TUM, bag, DDS and message building.

When the link is lost the daemon reconnects and tells a device reboot (its counts restart) from
a reconnect to a device that kept counting (then the cumulative counts bridge the outage and no
motion is lost). Every output is flushed as it goes and closed cleanly on SIGINT/SIGTERM.
"""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass, field
from typing import Callable

from ..device.link import DeviceLink, LinkLost
from ..io.capture import CaptureWriter
from ..pose import FrameFlag, SensorState
from ..pose.live import LiveEstimator, LiveStep
from ..protocol import MsgType, SampleReads, Status
from .connector import Connector, LinkSettings
from .health import HealthMonitor
from .options import RunOptions
from .outputs import (Outputs, PoseCovariance, diagnostics_msg, odom_sample, refuse_existing,
                      twist_cov_si)
from .shutdown import close_all, is_write_failure, output_failure
from .timeline import SessionTimeline


@dataclass
class RunStats:
    frames: int = 0
    first_host_s: float | None = None
    last_host_s: float | None = None
    reconnects: int = 0
    reboots: int = 0
    gaps_bridged: int = 0
    crc_errors: int = 0
    other_errors: int = 0
    frames_lost: int = 0
    last_health: dict | None = None
    transitions: list = field(default_factory=list)

    def rate_hz(self) -> float:
        if self.first_host_s is None or self.last_host_s == self.first_host_s:
            return 0.0
        return (self.frames - 1) / (self.last_host_s - self.first_host_s)


INCONSISTENT_REASON = "inconsistent with the rigid-body fit of the others"


def estimator_reasons(step: LiveStep) -> list[str | None]:
    """Why the estimator left each sensor out of this step, for the health monitor (None:
    used). Only inconsistency is passed on: the firmware's flags already tell the other
    reasons (not ok, overflow, re-entry), and low quality comes with its QFRESH value."""
    return [INCONSISTENT_REASON if s == SensorState.INCONSISTENT else None
            for s in step.sensor_state]


class Daemon:
    def __init__(self, opts: RunOptions, log: Callable[[str], None] = print,
                 view: Callable[["Daemon"], None] | None = None):
        self.opts = opts
        self.log = log
        self.view = view
        self.rig = opts.rig
        self.n = opts.rig.n_sensors
        self.stats = RunStats()
        self.reads = SampleReads(self.n)
        self.estimator = LiveEstimator(opts.rig)
        self.health = HealthMonitor(self.n, opts.thresholds)
        self.timeline = SessionTimeline()
        self.link: DeviceLink | None = None
        self.info: dict | None = None
        refuse_existing(opts.tum, opts.bag)
        self.capture = CaptureWriter(opts.capture, append=opts.capture_append) if opts.capture else None
        self.connector = Connector(
            LinkSettings(port=opts.port, n_sensors=self.n, baud=opts.baud,
                         frame_hz=opts.frame_hz, cpi=opts.cpi),
            on_bytes=self.capture.write if self.capture else None, log=log,
            should_stop=lambda: self._stop)
        self.outputs: Outputs | None = None
        self.last_step: LiveStep | None = None
        self._stop = False
        self._pending: list = []       # (Tick, SAMPLE fields) not yet estimated
        self._last_step_s = 0.0
        self._last_data_s = time.monotonic()
        self._pcov = PoseCovariance()

    @property
    def clock(self):
        return self.timeline.clock

    # -- lifecycle ------------------------------------------------------------------------

    def stop(self, *_):
        self._stop = True

    def run(self) -> RunStats:
        old = {s: signal.signal(s, self.stop) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self._connect(first=True)
            self.outputs = Outputs(self.opts)
            self._loop()
        except OSError as exc:     # a write failed (the port's errors are LinkLost)
            self._close()
            if not is_write_failure(exc):
                raise
            raise output_failure(exc.strerror or str(exc), bool(self.opts.bag)) from None
        except BaseException:
            self._close()
            raise
        else:
            failed = self._close()
            if failed:
                raise output_failure("; ".join(failed), bool(self.opts.bag))
        finally:
            for s, h in old.items():
                signal.signal(s, h)
        return self.stats

    def _close(self) -> list[str]:
        """Close every file, each even if another fails; returns what failed."""
        try:
            self._step(force=True)
        except Exception:  # noqa: BLE001 - never lose the files because of a late step
            pass
        # a run that never saw a SAMPLE leaves no capture behind
        failed = close_all([
            ("outputs", self.outputs.close if self.outputs else None),
            ("capture", (lambda: self.capture.close(keep=self.stats.frames > 0))
             if self.capture else None)])
        if self.link:
            try:
                self.link.port.close()
            except Exception:  # noqa: BLE001
                pass
        return failed

    def _connect(self, first: bool) -> None:
        link = self.connector.connect(first, reconnect=self.opts.reconnect)
        if link is None:   # stopped while retrying
            return
        self.link, self.info = link, link.info
        self.timeline.new_link()
        self._last_data_s = time.monotonic()

    def _lost(self, why: str) -> None:
        self.log(f"link lost: {why}")
        try:
            self.link.port.close()
        except Exception:  # noqa: BLE001
            pass
        self.link = None
        self._step(force=True)
        if not self.opts.reconnect:
            self._stop = True
            return
        self.stats.reconnects += 1
        self._connect(first=False)

    # -- the loop -------------------------------------------------------------------------

    def _done(self) -> bool:
        s = self.stats
        if self.opts.max_frames is not None and s.frames >= self.opts.max_frames:
            return True
        if self.opts.duration_s is not None and s.first_host_s is not None and \
                time.time() - s.first_host_s >= self.opts.duration_s:
            return True
        return False

    def _loop(self) -> None:
        last_view = 0.0
        while not self._stop and not self._done():
            try:
                events = self.link.poll()
            except LinkLost as exc:
                self._lost(str(exc))
                continue
            now = time.time()
            if events:
                self._last_data_s = time.monotonic()
            elif time.monotonic() - self._last_data_s > self.opts.link_timeout_s:
                self._lost(f"no data for {self.opts.link_timeout_s:g} s")
                continue
            for e in events:
                self._event(e, now)
            self._step()
            if self._pending == [] and self.stats.frames and events == []:
                self._silence()
            if self.view and time.monotonic() - last_view > 0.25:
                self.view(self)
                last_view = time.monotonic()

    def _event(self, e, now: float) -> None:
        st = self.stats
        if not e.ok:
            if e.status is Status.CRC_MISMATCH:
                st.crc_errors += 1
            elif e.status is not Status.INCOMPLETE:
                st.other_errors += 1
            return
        if e.type is MsgType.INFO:
            self.timeline.device_info()     # unsolicited INFO: the device (re)booted
            self.info = e.fields
            return
        if e.type is MsgType.HEALTH:
            st.last_health = e.fields
            return
        if e.type is not MsgType.SAMPLE:
            return
        f = e.fields
        if f["n"] != self.n:
            st.other_errors += 1
            return
        rebooted = self.timeline.is_reboot(f["t_us"], f["seq"], e.restart)
        if rebooted:
            self._step(force=True)      # publish the old boot's frames with its clock
            st.reboots += 1
            self.log("device rebooted: counts restart from zero; the pose carries on")
            self.reads.rebase(counts_zero=True)
        tick = self.timeline.sample(f["t_us"], f["seq"], e.lost_before, now, rebooted)
        if rebooted and self.capture:   # S11.2: replay places the new boot where we did
            self.capture.mark_reboot(f["seq"], f["t_us"], tick.session_us)
        if tick.lost:
            st.gaps_bridged += 1
            st.frames_lost += tick.lost
        self.reads.add(tick.session_us, f["sensors"], tick.lost, unobserved=rebooted)
        self._pending.append((tick, f))
        st.frames += 1
        if st.first_host_s is None:
            st.first_host_s = now
        st.last_host_s = now

    def _step(self, force: bool = False) -> None:
        if not self._pending:
            return
        now = time.monotonic()
        if not force and (now - self._last_step_s) * 1000 < self.opts.step_ms:
            return
        self._last_step_s = now
        steps = self.estimator.steps(self.reads.take())
        pending, self._pending = self._pending, []
        # the first frame after (re)start is a baseline: it has no step
        pending = pending[len(pending) - len(steps):] if steps else []
        for step, (tick, f) in zip(steps, pending):
            self._publish(step, tick, f)
        if self.outputs:
            self.outputs.flush()

    def _publish(self, step: LiveStep, tick, f: dict) -> None:
        """``tick.session_us``: device time since the first boot seen, continuous across
        reboots (TUM, health); ``tick.dev_us``: the device clock (host stamps)."""
        session_us = tick.session_us
        trs = self.health.update(session_us, [s["status"] for s in f["sensors"]],
                                 [s["quality"] for s in f["sensors"]], estimator_reasons(step))
        self.last_step = step
        stamp_ns = int(self.clock.host_time(tick.dev_us) * 1e9)
        for tr in trs:
            self.stats.transitions.append(tr)
            self.log(f"health: {tr}")
        if step.flags & FrameFlag.GAP_BRIDGED:
            self.log(f"gap bridged at t={session_us * 1e-6:.3f} s: frames lost, their motion kept "
                     "(cumulative counts), twist over the gap not constant")
        if self.outputs is None:
            return
        cov = twist_cov_si(step)
        pose_cov = self._pcov.add(cov, self.estimator.yaw_rad)
        self.outputs.pose(session_us, stamp_ns, step,
                          lambda: odom_sample(step, stamp_ns, cov, pose_cov))
        self.outputs.diagnostics(stamp_ns, lambda: diagnostics_msg(stamp_ns, self.health, self.info),
                                 force=bool(trs))

    def _silence(self) -> None:
        if self.health.last_frame_us is None:
            return
        # device time has not advanced: estimate it from the host clock
        dev_now = self.health.last_frame_us + int((time.time() - self.stats.last_host_s) * 1e6)
        for tr in self.health.check_silence(dev_now):
            self.stats.transitions.append(tr)
            self.log(f"health: {tr}")
