"""`mousepose run`: the live daemon. Device in; pose, health, logs and ROS 2 topics out.

One loop, single-threaded: read what the port has, decode, feed the live estimator in small
batches, update sensor health, write the outputs. Device timestamps drive the maths; the host
clock only stamps messages (through ``DeviceClock``). When the link is lost the daemon
reconnects with backoff, re-handshakes, and tells a device reboot (its counts restart) from a
reconnect to a device that kept counting (then the cumulative counts bridge the outage and no
motion is lost). Every output is flushed as it goes and closed cleanly on SIGINT/SIGTERM.
"""

from __future__ import annotations

import math
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .capture import CaptureWriter
from .clock import DeviceClock
from .device import DEFAULT_BAUD, DeviceError, DeviceLink, LinkLost, PortError, open_port
from .errors import UserError
from .health import HealthMonitor, HealthThresholds
from .live import LivePose, PoseStep, estimator_reasons
from .pose import FrameFlag, Rig
from .protocol import MsgType, Status
from .tum import format_rows


@dataclass
class RunOptions:
    port: str
    rig: Rig
    baud: int = DEFAULT_BAUD
    frame_hz: int | None = None
    cpi: int | None = None
    capture: Path | None = None
    tum: Path | None = None
    bag: Path | None = None
    ros2: bool = False
    dds_network: bool = False
    domain_id: int | None = None
    publish_hz: float = 50.0
    duration_s: float | None = None
    max_frames: int | None = None
    reconnect: bool = True
    link_timeout_s: float = 2.0
    step_ms: float = 20.0
    thresholds: HealthThresholds = field(default_factory=HealthThresholds)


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


class Outputs:
    """TUM, bag and DDS sinks; each optional."""

    def __init__(self, opts: RunOptions):
        self.opts = opts
        self.tum = None
        self.bag = None
        self.dds = None
        if opts.tum:
            Path(opts.tum).parent.mkdir(parents=True, exist_ok=True)
            self.tum = open(opts.tum, "w", buffering=1 << 16)
        if opts.bag:
            from .ros2.bag import BagWriter
            self.bag = BagWriter(opts.bag)
        if opts.ros2:
            from .ros2.dds import DEFAULT_DOMAIN_ID, Ros2Publisher
            dom = DEFAULT_DOMAIN_ID if opts.domain_id is None else opts.domain_id
            self.dds = Ros2Publisher(domain_id=dom, network=opts.dds_network)
        self._last_pub_us = -math.inf
        self._last_diag_ns = -math.inf
        self._static_sent = False

    def pose(self, session_us: int, stamp_ns: int, step: PoseStep, sample) -> None:
        """TUM rows carry device time (as `mousepose replay` writes them, so `eval` compares
        with a ground truth in device time); ROS messages carry host time."""
        if self.tum:
            self.tum.write(format_rows([session_us * 1e-6], step.xy_mm[None], [step.yaw_rad]))
        if not (self.bag or self.dds):
            return
        # decimate by device time: deterministic, and the device clock is the one that
        # says when the reads happened
        if session_us - self._last_pub_us < 1e6 / self.opts.publish_hz:
            return
        self._last_pub_us = session_us
        from .ros2 import convert
        if not self._static_sent:
            rig = self.opts.rig
            st = convert.static_tf(stamp_ns, [(float(x) / 1000, float(y) / 1000, float(a))
                                              for (x, y), a in zip(rig.positions_mm, rig.angles_rad)])
            self._emit("/tf_static", stamp_ns, st)
            self._static_sent = True
        self._emit("/odom", stamp_ns, convert.odometry(sample))
        self._emit("/tf", stamp_ns, convert.odom_tf(sample))

    def diagnostics(self, stamp_ns: int, msg, force: bool = False) -> None:
        if not force and stamp_ns - self._last_diag_ns < 1e9:
            return
        self._last_diag_ns = stamp_ns
        self._emit("/diagnostics", stamp_ns, msg)

    def _emit(self, topic, stamp_ns, msg) -> None:
        if self.bag:
            self.bag.write(topic, stamp_ns, msg)
        if self.dds:
            self.dds.write(topic, msg)

    def flush(self) -> None:
        if self.tum:
            self.tum.flush()

    def close(self) -> None:
        if self.tum:
            self.tum.close()
            self.tum = None
        if self.bag:
            self.bag.close()
            self.bag = None
        if self.dds:
            self.dds.close()
            self.dds = None


class Daemon:
    def __init__(self, opts: RunOptions, log: Callable[[str], None] = print,
                 view: Callable[["Daemon"], None] | None = None):
        self.opts = opts
        self.log = log
        self.view = view
        self.rig = opts.rig
        self.n = opts.rig.n_sensors
        self.stats = RunStats()
        self.live = LivePose(opts.rig)
        self.health = HealthMonitor(self.n, opts.thresholds)
        self.clock = DeviceClock()
        self.link: DeviceLink | None = None
        self.info: dict | None = None
        # never overwrite what an earlier run logged (the capture only ever appends)
        if opts.bag and Path(opts.bag).exists():
            raise UserError(f"bag directory exists already: {opts.bag}")
        if opts.tum and Path(opts.tum).exists():
            raise UserError(f"trajectory file exists already: {opts.tum}")
        self.capture = CaptureWriter(opts.capture) if opts.capture else None
        self.outputs: Outputs | None = None
        self.last_step: PoseStep | None = None
        self._stop = False
        self._last_raw_t_us: int | None = None
        self._base_us = 0              # session time = device time + this (reboots)
        self._last_seq: int | None = None
        self._new_link = False
        self._last_session_us = 0
        self._expect_restart = False
        self._pending: list = []
        self._last_step_s = 0.0
        self._last_data_s = time.monotonic()
        self._pcov = np.zeros((3, 3))

    # -- lifecycle ------------------------------------------------------------------------

    def stop(self, *_):
        self._stop = True

    def run(self) -> RunStats:
        old = {s: signal.signal(s, self.stop) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self._connect(first=True)
            self.outputs = Outputs(self.opts)
            self._loop()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            self._close()
        return self.stats

    def _close(self) -> None:
        try:
            self._step(force=True)
        except Exception:  # noqa: BLE001 - never lose the files because of a late step
            pass
        if self.outputs:
            self.outputs.close()
        if self.capture:
            self.capture.close()
        if self.link:
            try:
                self.link.port.close()
            except Exception:  # noqa: BLE001
                pass

    def _connect(self, first: bool) -> None:
        delay = 0.2
        while not self._stop:
            port = None
            try:
                port = open_port(self.opts.port, self.opts.baud)
                link = DeviceLink(port, on_bytes=self.capture.write if self.capture else None)
                info = link.handshake()
                if info["n"] != self.n:
                    raise DeviceError(f"the device reads {info['n']} sensors but the rig file "
                                      f"describes {self.n}")
                link.configure(self.opts.frame_hz, self.opts.cpi)
                self.link, self.info = link, link.info
                self.log(f"connected: {self.opts.port}, firmware {info['fw_major']}."
                         f"{info['fw_minor']}.{info['fw_patch']}, {info['n']} sensors, tick "
                         f"{info['tick_hz']} Hz, frames {self.info['frame_hz']} Hz, "
                         f"cpi {self.info['cpi']}, product ids "
                         + " ".join(f"{s['product_id1']:02x}{s['product_id2']:02x}"
                                    for s in info["sensors"]))
                self._expect_restart = False
                self._new_link = True
                self._last_data_s = time.monotonic()
                return
            except (PortError, DeviceError, LinkLost) as exc:
                if port is not None:
                    port.close()
                if first or not self.opts.reconnect:
                    raise UserError(str(exc)) from None
                self.log(f"reconnect failed ({exc}); retrying in {delay:.1f} s")
                time.sleep(delay)
                delay = min(delay * 2, 5.0)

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
            self._expect_restart = True     # unsolicited INFO: the device (re)booted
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
        raw_t = f["t_us"]
        rebooted = e.restart or (self._last_raw_t_us is not None and raw_t < self._last_raw_t_us
                                 and self._last_raw_t_us - raw_t < 1 << 31
                                 and (self._expect_restart or f["seq"] < 1000))
        if rebooted:
            self._step(force=True)
            st.reboots += 1
            self.log("device rebooted: counts restart from zero; the pose carries on")
            self.live.rebase(counts_zero=True)
            self.clock.reset()
        self._expect_restart = False
        self._last_raw_t_us = raw_t
        dev_us = self.clock.observe(raw_t, now)
        if rebooted:
            # session time stays continuous: the reboot took the host-measured gap, and at
            # least the new life's device time (a fast resume streams again within ms: both
            # lives' frames can arrive in one read)
            gap_us = max(int((now - st.last_host_s) * 1e6), dev_us)
            self._base_us = self._last_session_us + gap_us - dev_us
        session_us = dev_us + self._base_us
        self._last_session_us = session_us
        lost = e.lost_before
        if self._new_link and not rebooted and self._last_seq is not None:
            # a new link's decoder starts afresh: count what the device sent meanwhile
            lost = (f["seq"] - self._last_seq - 1) % (1 << 16)
        self._new_link = False
        self._last_seq = f["seq"]
        if lost:
            st.gaps_bridged += 1
            st.frames_lost += lost
        self.live.add(session_us, f["sensors"], lost)
        self._pending.append((session_us, dev_us, f))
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
        steps = self.live.step()
        pending, self._pending = self._pending, []
        # the first frame after (re)start is a baseline: it has no step
        pending = pending[len(pending) - len(steps):] if steps else []
        for step, (session_us, dev_us, f) in zip(steps, pending):
            self._publish(step, session_us, dev_us, f)
        if self.outputs:
            self.outputs.flush()

    def _publish(self, step: PoseStep, session_us: int, dev_us: int, f: dict) -> None:
        """``session_us``: device time since the first boot seen, continuous across reboots
        (TUM, health); ``dev_us``: the device clock now (host stamps through DeviceClock)."""
        from .ros2 import convert

        trs = self.health.update(session_us, [s["status"] for s in f["sensors"]],
                                 [s["quality"] for s in f["sensors"]], estimator_reasons(step))
        self.last_step = step
        stamp_ns = int(self.clock.host_time(dev_us) * 1e9)
        for tr in trs:
            self.stats.transitions.append(tr)
            self.log(f"health: {tr}")
        if step.flags & FrameFlag.GAP_BRIDGED:
            self.log(f"gap bridged at t={session_us * 1e-6:.3f} s: frames lost, their motion kept "
                     "(cumulative counts), twist over the gap not constant")
        if self.outputs is None:
            return
        dt = max(step.dt_us, 1) * 1e-6
        cov = step.twist_cov.copy()
        cov[:2, :2] *= 1e-6  # mm^2 -> m^2
        cov[:2, 2] *= 1e-3
        cov[2, :2] *= 1e-3
        sample = convert.OdomSample(
            stamp_ns=stamp_ns, x_m=float(step.xy_mm[0]) / 1000, y_m=float(step.xy_mm[1]) / 1000,
            yaw_rad=step.yaw_rad, vx_mps=float(step.twist[0]) / 1000 / dt,
            vy_mps=float(step.twist[1]) / 1000 / dt, wz_radps=float(step.twist[2]) / dt,
            pose_cov=self._pose_cov(cov), twist_cov=cov / (dt * dt))
        self.outputs.pose(session_us, stamp_ns, step, sample)
        self.outputs.diagnostics(stamp_ns, self.diagnostics_msg(stamp_ns), force=bool(trs))

    def _pose_cov(self, step_cov: np.ndarray) -> np.ndarray:
        """Dead reckoning: the pose covariance grows by each step's twist covariance
        (first order, rotated into the odom frame)."""
        c, s = math.cos(self.live.yaw_rad), math.sin(self.live.yaw_rad)
        r = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        self._pcov = self._pcov + r @ step_cov @ r.T
        return self._pcov

    def _silence(self) -> None:
        if self.health.last_frame_us is None:
            return
        # device time has not advanced: estimate it from the host clock
        dev_now = self.health.last_frame_us + int((time.time() - self.stats.last_host_s) * 1e6)
        for tr in self.health.check_silence(dev_now):
            self.stats.transitions.append(tr)
            self.log(f"health: {tr}")

    def diagnostics_msg(self, stamp_ns: int):
        from .ros2 import convert

        out = []
        for i, trk in enumerate(self.health.sensors):
            pid = ""
            if self.info:
                s = self.info["sensors"][i]
                pid = f"{s['product_id1']:02x}{s['product_id2']:02x}"
            out.append(convert.SensorDiagnostic(
                name=f"mousepose: sensor {i}", level=trk.state.diagnostic_level,
                message=f"{trk.state.name.lower()}: {trk.reason}",
                hardware_id=f"fct3065 pid {pid}",
                values={"quality": trk.quality, "reinits": trk.reinits,
                        "state": trk.state.name.lower()}))
        return convert.diagnostics(stamp_ns, out)
