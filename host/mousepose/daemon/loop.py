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

import numpy as np

from ..device.link import DeviceLink, LinkLost
from ..io.capture import CaptureWriter
from ..pose import EstimatorOptions, FrameFlag, SensorState
from ..pose.types import SelfCalMode
from ..pose import fusion
from ..pose.live import LiveEstimator, LiveStep
from ..pose.rig import floor_speed_m_s
from ..protocol import MsgType, SampleReads, SampleRun, Status
from .clock import DeviceClock
from .connector import Connector, LinkSettings
from .health import HealthMonitor
from .options import FILES_STEP_MS, RunOptions, step_period_ms
from .outputs import Odometry, Outputs, refuse_existing, still_reads
from .shutdown import close_all, is_write_failure, output_failure
from .timeline import SessionTimeline, arrival_estimates

# plain ints for the numpy ops of every step (an IntEnum there costs attribute lookups)
_INCONSISTENT = int(SensorState.INCONSISTENT)
_GAP_BRIDGED, _UNOBSERVED = int(FrameFlag.GAP_BRIDGED), int(FrameFlag.UNOBSERVED)


@dataclass
class RunStats:
    frames: int = 0
    first_host_s: float | None = None
    last_host_s: float | None = None
    first_session_us: int | None = None   # session (device) time of the first and newest
    last_session_us: int | None = None    # SAMPLE: what `run --duration` counts
    reconnects: int = 0
    reboots: int = 0
    gaps_bridged: int = 0
    crc_errors: int = 0
    other_errors: int = 0
    frames_lost: int = 0
    unobserved: int = 0           # reads over an interval the device did not observe
    unobserved_s: float = 0.0     # ... and the time they cover (a reboot's boot window)
    last_health: dict | None = None
    transitions: list = field(default_factory=list)

    def rate_hz(self) -> float:
        if self.first_host_s is None or self.last_host_s == self.first_host_s:
            return 0.0
        return (self.frames - 1) / (self.last_host_s - self.first_host_s)


class GapLog:
    """The "gap bridged" log line, rate-limited: the first gap is logged at once, later ones
    are summed and logged at most every ``every_s`` of session time (a noisy line makes
    hundreds of gaps an hour; each costs nothing, since the cumulative counts bridge it)."""

    def __init__(self, log: Callable[[str], None], every_s: float = 10.0):
        self.log, self.every_s = log, every_s
        self._last_s: float | None = None
        self._pending = 0

    def note(self, gaps: int, t_s: float) -> None:
        if self._last_s is None:
            self.log(f"gap bridged at t={t_s:.3f} s: frames lost, their motion kept "
                     "(cumulative counts), twist over the gap not constant")
            self._last_s, gaps = t_s, 0
        self._pending += gaps

    def flush(self, t_s: float) -> None:
        if self._pending and t_s - self._last_s >= self.every_s:
            self.log(f"gaps bridged: {self._pending} more in the last {t_s - self._last_s:.0f} s"
                     " (frames lost, their motion kept)")
            self._last_s, self._pending = t_s, 0


class Daemon:
    def __init__(self, opts: RunOptions, log: Callable[[str], None] = print,
                 view: Callable[["Daemon"], None] | None = None, sinks=(),
                 view_every_s: float = 0.25):
        """``view(daemon)`` is called every ``view_every_s`` of the loop (the live view; the
        rclpy node spins there); ``sinks`` are extra outputs (see ``Outputs``)."""
        self.opts = opts
        self.sinks = list(sinks)
        self.view_every_s = view_every_s
        self.log = log
        self.view = view
        self.rig = opts.rig
        self.n = opts.rig.n_sensors
        self.stats = RunStats()
        self.reads = SampleReads(self.n)
        self.estimator = LiveEstimator(opts.rig, EstimatorOptions(self_cal=SelfCalMode(opts.self_cal),
                                                                  fusion=opts.fusion))
        self.gyro_log = fusion.DisagreementLog(log)
        self.gyro_rates = fusion.GyroRates(opts.rig)
        self.health = HealthMonitor(self.n, opts.thresholds)
        self.timeline = SessionTimeline()
        self.clock = DeviceClock()
        self.link: DeviceLink | None = None
        self.info: dict | None = None
        refuse_existing(opts.tum, opts.bag)
        self.capture = CaptureWriter(opts.capture, append=opts.capture_append,
                                     n_sensors=self.n) if opts.capture else None
        self.connector = Connector(
            LinkSettings(port=opts.port, n_sensors=self.n, baud=opts.baud,
                         frame_hz=opts.frame_hz, cpi=opts.cpi),
            on_bytes=self.capture.write if self.capture else None, log=log,
            should_stop=lambda: self._stop)
        self.outputs: Outputs | None = None
        self.last_step: LiveStep | None = None
        self._stop = False
        self._unstepped = 0            # SAMPLEs added to self.reads since the last step
        self._last_frame_mono = 0.0
        self._last_step_s = 0.0
        self._last_write_s = 0.0
        self._held: list[tuple] = []   # estimated batches not yet written (``_write_held``)
        # messages consumed as they come (the terminal view is not: it refreshes every 0.25 s)
        self._live = bool(self.sinks or opts.ros2 or opts.foxglove_port is not None)
        self.step_ms = step_period_ms(opts, self._live, self.n, 1000.0)
        self._last_data_s = time.monotonic()
        self.odom = Odometry(self.opts.rig)
        self._diag_seen = (0, 0, 0)
        self._gap_log = GapLog(log)
        self._prev_read_us: int | None = None   # session time of the last read estimated
        self._speed_prev_us: int | None = None  # ... for each sensor's floor speed (health)


    # -- lifecycle ------------------------------------------------------------------------

    def stop(self, *_):
        self._stop = True

    def reset_pose(self) -> None:
        """Back to the origin of the odom frame, with a zero covariance (e.g. ~/reset_pose)."""
        self._step(force=True)
        self.estimator.xy_mm = self.estimator.xy_mm * 0.0
        self.estimator.yaw_rad = 0.0
        self.odom = Odometry(self.opts.rig)

    def run(self) -> RunStats:
        old = {s: signal.signal(s, self.stop) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self._connect(first=True)
            self.outputs = Outputs(self.opts, self.sinks,
                                   imu=bool(self.info and self.info.get("gyro")))
            if self.outputs.foxglove:
                self.log(f"foxglove live view on ws://127.0.0.1:{self.outputs.foxglove.port}")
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
        cal = self.estimator.self_cal_estimates()
        if cal is not None and cal.blocks_used:   # the run's last word on the rig file
            self.log(f"self-calibration at the end: {cal.words()} (k: per m/s, relative to the "
                     "others'; the common part is calibrate's)")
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
        self._set_step()
        self.timeline.new_link()
        self._last_data_s = time.monotonic()

    def _set_step(self) -> None:
        hz = (self.info or {}).get("frame_hz") or 1000.0
        self.step_ms = step_period_ms(self.opts, self._live, self.n, hz)

    def _lost(self, why: str) -> None:
        self.log(f"link lost: {why}")
        try:
            self.link.port.close()
        except Exception:  # noqa: BLE001
            pass
        self.link = None
        if self.capture:
            self.capture.new_link()   # S11.1: the old link's cut frame is not kept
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
        if self.opts.duration_s is not None and s.first_session_us is not None and \
                s.last_session_us - s.first_session_us >= self.opts.duration_s * 1e6:
            return True     # seconds of data, in device time (what --duration says it counts)
        return False

    def _loop(self) -> None:
        last_view = 0.0
        while not self._stop and not self._done():
            try:
                events = self.link.poll(runs=True)
            except LinkLost as exc:
                self._lost(str(exc))
                continue
            now, mono = time.time(), time.monotonic()
            if events:
                self._last_data_s = time.monotonic()
            elif time.monotonic() - self._last_data_s > self.opts.link_timeout_s:
                self._lost(f"no data for {self.opts.link_timeout_s:g} s")
                continue
            self._handle(events, now, mono)
            self._step()
            if not self._unstepped and self.stats.frames and not events:
                self._silence()
            if self.view and time.monotonic() - last_view >= self.view_every_s:
                self.view(self)
                last_view = time.monotonic()
            # frames are estimated every step anyway: let them gather in the port's buffer
            # (at most ~2 KB, see step_period_ms) instead of waking for each one
            idle = self.step_ms / 1000 - (time.monotonic() - self._last_step_s)
            if idle > 0 and not self._stop:
                time.sleep(idle)

    def _event(self, e, now: float, mono: float) -> None:
        st = self.stats
        if not e.ok:
            if e.status is Status.CRC_MISMATCH:
                st.crc_errors += 1
            elif e.status is not Status.INCOMPLETE:
                st.other_errors += 1
            return
        if e.type is MsgType.INFO:
            self.timeline.device_info(e.fields, e.version)   # a boot INFO begins a boot
            self.info = e.fields
            self._set_step()
            return
        if e.type is not MsgType.SAMPLE:
            self.timeline.other_frame(e.type, e.fields)
            if e.type is MsgType.HEALTH:
                st.last_health = e.fields
            return
        f = e.fields
        if e.other_n:       # S6.1.5: the decoder (told the rig's n) skips it, and so do we
            st.other_errors += 1
            return
        rebooted = self.timeline.is_reboot(f["t_us"], f["seq"], e.restart)
        if rebooted:
            self._step(force=True)      # the old boot's frames first
            st.reboots += 1
            self.log("device rebooted: counts restart from zero; the pose carries on")
            self.reads.rebase(counts_zero=True)
        tick = self.timeline.sample(f["t_us"], f["seq"], e.lost_before, mono, rebooted)
        if rebooted and self.capture:   # S11.2: replay places the new boot where we did
            self.capture.mark_reboot(f["seq"], f["t_us"], tick.session_us)
        self.clock.observe(tick.session_us, now)
        if tick.lost:
            st.gaps_bridged += 1
            st.frames_lost += tick.lost
        self.reads.add(tick.session_us, f["sensors"], tick.lost, unobserved=rebooted,
                       gyro=f.get("gyro"))
        self._added(1, now, mono, int(tick.session_us))

    def _added(self, k: int, now: float, mono: float, session_us: int) -> None:
        """``k`` SAMPLEs went to ``self.reads``, the last received at ``mono`` (``now``),
        stamped ``session_us``."""
        st = self.stats
        if st.first_session_us is None:
            st.first_session_us = session_us
        st.last_session_us = session_us
        self._unstepped += k
        self._last_frame_mono = mono
        st.frames += k
        if st.first_host_s is None:
            st.first_host_s = now
        st.last_host_s = now

    def _handle(self, events: list, now: float, mono: float) -> None:
        """One poll's events and SAMPLE runs (``link.poll(runs=True)``), read at ``now``
        (host clock) and ``mono`` (monotonic): each frame placed by its arrival estimate."""
        if len(events) == 1 and type(events[0]) is SampleRun:     # a poll's usual content
            self._sample_run(events[0], now, mono)
            return
        sample_t: list = []
        for e in events:
            if type(e) is SampleRun:
                sample_t += e.t_us.tolist()
            else:
                sample_t.append(e.fields["t_us"] if e.ok and e.type is MsgType.SAMPLE
                                else None)
        arrived = arrival_estimates(sample_t, mono)
        i = 0
        for e in events:
            if type(e) is SampleRun:
                self._sample_run(e, now, arrived[i + len(e) - 1], arrived[i:i + len(e)])
                i += len(e)
            else:
                self._event(e, now, arrived[i])
                i += 1

    def _sample_run(self, run: SampleRun, now: float, last: float,
                    arrived: list[float] | None = None) -> None:
        """Consecutive SAMPLEs as arrays: what ``_event`` does for each, at once, when the
        timeline can place them without a boot, a wrap or a gap; else ``_event`` each.
        ``last``: the arrival estimate of the run's last frame; ``arrived``: of each (None: a
        poll of this run alone, whose last frame arrived at the poll)."""
        session_us = self.timeline.sample_run(run.t_us, run.seq, last)
        if session_us is None:
            if arrived is None:
                arrived = arrival_estimates(run.t_us.tolist(), last)
            for e, a in zip(run.events(), arrived):
                self._event(e, now, a)
            return
        self.clock.observe_many(session_us, now)
        self.reads.add_run(session_us, run.status, run.x_counts, run.y_counts, run.quality)
        self._added(len(run), now, last, int(session_us[-1]))

    def _step(self, force: bool = False) -> None:
        """Estimate what arrived and publish it every step (``step_ms``: the publish period
        when something consumes messages live); what does not need that latency (the health
        monitor and its logs, the TUM, the bag, /diagnostics) is held and written every
        ``FILES_STEP_MS`` in one batch (its content does not depend on how it is batched)."""
        now = time.monotonic()
        if self._unstepped and (force or (now - self._last_step_s) * 1000 >= self.step_ms):
            self._last_step_s = now
            self._estimate()
        if self._held and (force or (now - self._last_write_s) * 1000 >= FILES_STEP_MS):
            self._last_write_s = now
            self._write_held()

    def _estimate(self) -> None:
        """The estimator over the frames since the last step, the odometry rows that are due
        and their messages: arrays throughout, messages only for what is published."""
        reads, status, quality = self.reads.take_frames()
        self._unstepped = 0
        F = reads.n_reads
        if F == 0:
            return
        est = self.estimator.feed(reads)
        session_us = np.asarray(reads.t_us, np.int64)
        for ev in self.estimator.self_cal_events():
            self.log(f"self-calibration: {ev.message()}")
        if est.gyro_flags is not None:
            self.gyro_log.note(est.gyro_flags, session_us)
        self.last_step = LiveStep(
            t_us=int(session_us[-1]), xy_mm=est.xy_mm[-1], yaw_rad=float(est.yaw_rad[-1]),
            twist=est.twists[-1], twist_cov=est.twist_cov[-1], sensor_state=est.sensor_state[-1],
            flags=int(est.flags[-1]), n_used=int(est.n_used[-1]))
        speed = floor_speed_m_s(self.rig, reads, self._speed_prev_us)   # the chip's limit
        self._speed_prev_us = int(session_us[-1])
        self._held.append((session_us, status, quality,
                           est.sensor_state == _INCONSISTENT, est.flags, est.xy_mm,
                           est.yaw_rad, speed))
        out = self.outputs
        if out is None or not out.publishes:
            return
        still = still_reads(est, reads.dx_counts, reads.dy_counts)
        due = out.due(session_us)
        for row in self.odom.rows(est, session_us, still, due):
            out.odometry(self._stamp_ns(row.session_us), row)
        if reads.gz_raw is not None:     # /imu at the /odom rate (bias removed when fused)
            state = self.estimator.gyro_state() if self.opts.fusion else None
            for j, w, var in self.gyro_rates.rows(reads, due, state):
                out.imu(self._stamp_ns(int(session_us[j])), w, var)

    def _write_held(self) -> None:
        """The held batches: health (transitions logged), gap and unobserved accounting, TUM,
        bag, /diagnostics; then every file is flushed."""
        held, self._held = self._held, []
        session_us, status, quality, inconsistent, flags, xy_mm, yaw_rad, speed = (
            np.concatenate(a) if len(held) > 1 else a[0] for a in zip(*held))
        trs = self.health.update_batch(session_us, status, quality, inconsistent,
                                       speed_m_s=speed)
        for tr in trs:
            self.stats.transitions.append(tr)
            self.log(f"health: {tr}")
        gaps = np.flatnonzero(flags & _GAP_BRIDGED)
        if gaps.size:
            self._gap_log.note(gaps.size, float(session_us[gaps[-1]]) * 1e-6)
        self._gap_log.flush(float(session_us[-1]) * 1e-6)
        unob = np.flatnonzero(flags & _UNOBSERVED)
        if unob.size:
            prev = np.concatenate([[self._prev_read_us if self._prev_read_us is not None
                                    else session_us[0]], session_us[:-1]])
            dt_s = float(np.sum(session_us[unob] - prev[unob])) * 1e-6
            self.stats.unobserved += int(unob.size)
            self.stats.unobserved_s += dt_s
            self.log(f"unobserved: {dt_s * 1e3:.0f} ms the device did not see (reboot); the "
                     "pose is flagged UNOBSERVED there and its covariance grows")
        self._prev_read_us = int(session_us[-1])
        if self.outputs is None:
            return
        out = self.outputs
        out.trajectory(session_us, xy_mm, yaw_rad)
        if out.publishes:
            k = session_us.size - 1 if not trs else int(np.searchsorted(session_us, trs[-1].t_us))
            stamp_ns = self._stamp_ns(int(session_us[k]))
            out.diagnostics(stamp_ns, self.health, self.info,
                            lambda: (self._link_values(), self._clock_values()), force=bool(trs),
                            session_us=int(session_us[k]))
        out.flush()

    def _stamp_ns(self, session_us: int) -> int:
        """Message stamps: the host clock through the slewed device-clock mapping (strictly
        increasing), or session time itself with ``--stamp device``."""
        if self.opts.stamp == "device":
            return session_us * 1000
        return int(self.clock.stamp(session_us) * 1e9)

    def _link_values(self) -> dict:
        s = self.stats
        recent = (s.crc_errors, s.frames_lost, s.unobserved) != self._diag_seen
        self._diag_seen = (s.crc_errors, s.frames_lost, s.unobserved)
        cal = self.estimator.self_cal_estimates()
        scales = {} if cal is None else {
            f"scale_s{i}": f"{v:.5f} +- {sd:.5f}" for i, (v, sd) in
            enumerate(zip(cal.scale_rel, cal.sigma_rel))}
        if cal is not None and cal.speed_k_rel is not None:   # relative k (track_speed_k)
            scales.update({f"speed_k_rel_s{i}": f"{v:+.4f} +- {sd:.4f} per m/s" for i, (v, sd)
                           in enumerate(zip(cal.speed_k_rel, cal.speed_k_sigma))})
        scales.update(fusion.diagnostic_values(self.estimator.gyro_state(),
                                               self.estimator.gyro_report()))
        return {"port": self.opts.port, "frame_rate_hz": f"{s.rate_hz():.1f}", **scales,
                "frames": s.frames, "crc_errors": s.crc_errors, "other_errors": s.other_errors,
                "frames_lost": s.frames_lost, "gaps_bridged": s.gaps_bridged,
                "unobserved_s": f"{s.unobserved_s:.3f}",
                "reconnects": s.reconnects, "reboots": s.reboots, "recent_trouble": recent}

    def _clock_values(self) -> dict:
        c = self.clock
        last = self.last_step.t_us * 1e-6 if self.last_step else 0.0
        return {"stamps": self.opts.stamp, "offset_s": f"{c.offset_s(last):.6f}",
                "drift_ppm": f"{c.drift_ppm:.1f}", "jitter_ms": f"{c.jitter_s * 1e3:.3f}",
                "slewing_ms": f"{c.slewing_s * 1e3:.3f}", "acquiring": not c.locked}

    def _silence(self) -> None:
        if self._held:      # the health monitor first sees every frame that came
            self._write_held()
        if self.health.last_frame_us is None:
            return
        # device time has not advanced: estimate it from the host clock
        dev_now = self.health.last_frame_us + int((time.monotonic() - self._last_frame_mono) * 1e6)
        for tr in self.health.check_silence(dev_now):
            self.stats.transitions.append(tr)
            self.log(f"health: {tr}")
