"""What the daemon writes: the TUM trajectory, the rosbag2, the DDS topics; and the step from
an estimator step to an odometry sample (units, covariance) and from health to diagnostics.

Output policy, in one place: TUM rows for every read in device (session) time, as
`mousepose replay` writes them, so `eval` compares with a ground truth in device time; /odom
and /tf decimated to the publish rate by device time (deterministic: the device clock says
when the reads happened), stamped in host time; /tf_static once; /diagnostics once a second
and at every health transition.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..io.tum import format_rows
from ..pose.live import LiveStep
from .health import HealthMonitor
from .options import RunOptions
from .shutdown import close_all

MM2_TO_M2 = 1e-6
MM_TO_M = 1e-3


def refuse_existing(tum: Path | None, bag: Path | None) -> None:
    """Never overwrite what an earlier run logged (the capture only ever appends)."""
    if bag and Path(bag).exists():
        raise UserError(f"bag directory exists already: {bag}")
    if tum and Path(tum).exists():
        raise UserError(f"trajectory file exists already: {tum}")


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
            from ..ros2.bag import BagWriter
            self.bag = BagWriter(opts.bag)
        if opts.ros2:
            from ..ros2.dds import DEFAULT_DOMAIN_ID, Ros2Publisher
            dom = DEFAULT_DOMAIN_ID if opts.domain_id is None else opts.domain_id
            self.dds = Ros2Publisher(domain_id=dom, network=opts.dds_network)
        self._last_pub_us = -math.inf
        self._last_diag_ns = -math.inf
        self._static_sent = False

    @property
    def publishes(self) -> bool:
        """Whether ROS messages go anywhere (bag or DDS)."""
        return bool(self.bag or self.dds)

    def pose(self, session_us: int, stamp_ns: int, step: LiveStep, sample) -> None:
        """One step: a TUM row; /odom and /tf at the publish rate (``sample``: an
        ``OdomSample``, or a callable building one, called only when it is published)."""
        if self.tum:
            self.tum.write(format_rows([session_us * 1e-6], step.xy_mm[None], [step.yaw_rad]))
        if not self.publishes:
            return
        if session_us - self._last_pub_us < 1e6 / self.opts.publish_hz:
            return
        self._last_pub_us = session_us
        from ..ros2 import convert
        if not self._static_sent:
            rig = self.opts.rig
            st = convert.static_tf(stamp_ns, [(float(x) * MM_TO_M, float(y) * MM_TO_M, float(a))
                                              for (x, y), a in zip(rig.positions_mm, rig.angles_rad)])
            self._emit("/tf_static", stamp_ns, st)
            self._static_sent = True
        if callable(sample):
            sample = sample()
        self._emit("/odom", stamp_ns, convert.odometry(sample))
        self._emit("/tf", stamp_ns, convert.odom_tf(sample))

    def diagnostics(self, stamp_ns: int, msg, force: bool = False) -> None:
        """At most once a second unless ``force`` (a health transition); ``msg`` may be a
        callable building the message, called only when it is sent."""
        if not force and stamp_ns - self._last_diag_ns < 1e9:
            return
        self._last_diag_ns = stamp_ns
        self._emit("/diagnostics", stamp_ns, msg() if callable(msg) else msg)

    def _emit(self, topic, stamp_ns, msg) -> None:
        if self.bag:
            self.bag.write(topic, stamp_ns, msg)
        if self.dds:
            self.dds.write(topic, msg)

    def flush(self) -> None:
        if self.tum:
            self.tum.flush()
        if self.bag:   # its chunk timer, also while nothing is published
            self.bag.tick()

    def close(self) -> None:
        """Close each sink, every one even if another fails (a full disk): OSError after."""
        sinks, self.tum, self.bag, self.dds = (self.tum, self.bag, self.dds), None, None, None
        failed = close_all([(name, s.close if s else None)
                            for name, s in zip(("TUM", "bag", "DDS"), sinks)])
        if failed:
            raise OSError("; ".join(failed))


def twist_cov_si(step: LiveStep) -> np.ndarray:
    """The step's twist covariance (mm, mm, rad) in (m, m, rad)."""
    cov = step.twist_cov.copy()
    cov[:2, :2] *= MM2_TO_M2
    cov[:2, 2] *= MM_TO_M
    cov[2, :2] *= MM_TO_M
    return cov


class PoseCovariance:
    """Dead reckoning: the pose covariance grows by each step's twist covariance (first
    order, rotated into the odom frame)."""

    def __init__(self):
        self.cov = np.zeros((3, 3))

    def add(self, step_cov_si: np.ndarray, yaw_rad: float) -> np.ndarray:
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        r = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        self.cov = self.cov + r @ step_cov_si @ r.T
        return self.cov


def odom_sample(step: LiveStep, stamp_ns: int, cov_si: np.ndarray, pose_cov: np.ndarray):
    """An ``OdomSample`` (SI units) of one step: pose, the step's body twist as a velocity."""
    from ..ros2 import convert

    dt = max(step.dt_us, 1) * 1e-6
    return convert.OdomSample(
        stamp_ns=stamp_ns, x_m=float(step.xy_mm[0]) * MM_TO_M, y_m=float(step.xy_mm[1]) * MM_TO_M,
        yaw_rad=step.yaw_rad, vx_mps=float(step.twist[0]) * MM_TO_M / dt,
        vy_mps=float(step.twist[1]) * MM_TO_M / dt, wz_radps=float(step.twist[2]) / dt,
        pose_cov=pose_cov.copy(), twist_cov=cov_si / (dt * dt))


def diagnostics_msg(stamp_ns: int, health: HealthMonitor, info: dict | None):
    """/diagnostics: one DiagnosticStatus per sensor."""
    from ..ros2 import convert

    out = []
    for i, trk in enumerate(health.sensors):
        pid = ""
        if info:
            s = info["sensors"][i]
            pid = f"{s['product_id1']:02x}{s['product_id2']:02x}"
        out.append(convert.SensorDiagnostic(
            name=f"mousepose: sensor {i}", level=trk.state.diagnostic_level,
            message=f"{trk.state.name.lower()}: {trk.reason}",
            hardware_id=f"fct3065 pid {pid}",
            values={"quality": trk.quality, "reinits": trk.reinits,
                    "state": trk.state.name.lower()}))
    return convert.diagnostics(stamp_ns, out)
