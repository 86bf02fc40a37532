"""What the daemon writes: the TUM trajectory, the rosbag2, the DDS topics; and, per batch of
estimated reads, the odometry those carry (units, twist over the publish interval, covariance).

Output policy, in one place:
- TUM: one row per read, in session (device) time, as `mousepose replay` writes them, so
  `eval` compares with a ground truth in device time; written once per batch.
- /odom and /tf at the publish rate, decimated by device time (deterministic: the device clock
  says when the reads happened); the twist is the body twist over the publish interval (the
  SE(2) log of the motion since the previous message, exact for the summed reads), its
  covariance the sum of the reads' over that interval; the pose covariance grows by each
  read's twist covariance rotated by that read's own heading, except for reads in which every
  sensor reported OK with zero motion (a standing robot is not getting lost). Every twist
  covariance carries the counts' quantisation floor (``quantisation_floor``): never 0, also
  while standing still, so an EKF never takes the twist as exact.
- /tf_static once; /diagnostics once a second and at every health transition.
- Messages are built only for what is published: work per frame is a few numpy rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..io.tum import TumAppender
from ..pose import Estimate, Rig, SensorState, _c, se2
from ..pose.rig import rigid_matrix
from ..ros2.common import UNMEASURED_VARIANCE, OdomSample, SensorDiagnostic
from .health import Health, HealthMonitor
from .options import RunOptions
from .shutdown import close_all

MM_TO_M = 1e-3
_UNMEASURED = np.eye(3) * UNMEASURED_VARIANCE
_USED = int(SensorState.USED)    # a plain int: an IntEnum in a numpy op costs lookups
# diagnostic_msgs/DiagnosticStatus levels
OK, WARN, ERROR, STALE = 0, 1, 2, 3


def refuse_existing(tum: Path | None, bag: Path | None) -> None:
    """Never overwrite what an earlier run logged (the capture only ever appends). What a
    run killed while it started left holding nothing (an empty TUM, a bag without a
    message) is taken over instead of blocking the next run."""
    if bag and Path(bag).exists():
        from ..ros2.bag import bag_is_empty

        if not (Path(bag).is_dir() and bag_is_empty(bag)):
            raise UserError(f"bag directory exists already: {bag}")
        import shutil

        shutil.rmtree(bag)
    if tum and Path(tum).exists() and not (Path(tum).is_file() and Path(tum).stat().st_size == 0):
        raise UserError(f"trajectory file exists already: {tum}")


def twist_cov_si(twist_cov_mm: np.ndarray) -> np.ndarray:
    """(..., 3, 3) twist covariances in (mm, mm, rad) -> (m, m, rad)."""
    s = np.array([MM_TO_M, MM_TO_M, 1.0])
    return twist_cov_mm * s[:, None] * s[None, :]


def quantisation_floor(rig: Rig | None) -> np.ndarray:
    """(3, 3) in (m, m, rad)^2: the covariance a twist integrated from the counts carries
    whatever the reads' own covariance says, the motion one count cannot resolve. A sensor
    reports whole counts (q_i = 25.4 / (cpi * scale_i) mm); the motion over an interval is the
    difference of two cumulative counts, each with an unseen remainder uniform over one count,
    so each axis of each sensor is off by a variance 2 q_i^2 / 12 (independent remainders),
    and the rigid fit over the sensors gives (A^T W A)^-1 with W = 1 / that variance (A:
    ``rigid_matrix``). Divided by the interval squared it is the twist's floor: at cpi 1000 on
    paper3 (3 sensors) and 50 Hz: 0.30 / 0.33 mm/s on vx / vy, 0.0036 rad/s on yaw rate. A rig
    whose twist is undetermined has ``UNMEASURED_VARIANCE`` instead."""
    if rig is None or rig.undetermined():
        return np.eye(3) * UNMEASURED_VARIANCE
    var_mm2 = np.repeat(2.0 * (1.0 / rig.counts_per_mm) ** 2 / 12.0, 2)
    a = rigid_matrix(rig.positions_mm)
    return twist_cov_si(np.linalg.inv(a.T @ (a / var_mm2[:, None])))


@dataclass
class OdomRow:
    """What one published message says (SI units, odom frame; twist in the body frame)."""

    session_us: int
    x_m: float
    y_m: float
    yaw_rad: float
    twist: np.ndarray         # (3,) vx, vy, wz over the publish interval
    twist_cov: np.ndarray     # (3, 3)
    pose_cov: np.ndarray      # (3, 3)


class Odometry:
    """Pose covariance and interval twists over the stream of estimated reads (pure numpy)."""

    def __init__(self, rig: Rig | None = None):
        """``rig``: whose counts set the twist covariance's floor (``quantisation_floor``;
        None: no floor, the reads' covariances only)."""
        self.floor = np.zeros((3, 3)) if rig is None else quantisation_floor(rig)
        self.pose_cov = np.zeros((3, 3))
        self._yaw = 0.0                 # heading before the next read
        self._ref: tuple[int, float, float, float] | None = None  # last published (t, x, y, yaw)
        self._twist_cov_sum = np.zeros((3, 3))                   # since the last published

    def rows(self, est: Estimate, session_us: np.ndarray, still: np.ndarray,
             due: list[int]) -> list[OdomRow]:
        """Advance over a batch (``still``: reads with every sensor OK and zero motion) and
        return the rows of the ``due`` reads."""
        pose_cov, twist_cum = self._sums(est, still)
        out, last_j = [], -1
        for j in due:
            t = int(session_us[j])
            tw_cov = self._twist_cov_sum + twist_cum[j] - (twist_cum[last_j] if last_j >= 0 else 0)
            x, y, yaw = float(est.xy_mm[j, 0]), float(est.xy_mm[j, 1]), float(est.yaw_rad[j])
            if self._ref is None:   # the first message: the read's own twist
                dt = max(int(session_us[j] - (session_us[j - 1] if j else session_us[j])), 1) * 1e-6
                xi = est.twists[j].tolist()
            else:
                t0, x0, y0, yaw0 = self._ref
                dt = max(t - t0, 1) * 1e-6
                xi = se2.log_between(x0, y0, yaw0, x, y, yaw)
            twist = np.array([xi[0] * MM_TO_M / dt, xi[1] * MM_TO_M / dt, xi[2] / dt])
            out.append(OdomRow(t, x * MM_TO_M, y * MM_TO_M, yaw, twist, (tw_cov + self.floor) / (dt * dt),
                               pose_cov[j].copy()))
            self._ref = (t, x, y, yaw)
            self._twist_cov_sum = np.zeros((3, 3))
            last_j = j
        self._twist_cov_sum = self._twist_cov_sum + twist_cum[-1] - (
            twist_cum[last_j] if last_j >= 0 else 0)
        self.pose_cov = pose_cov[-1].copy()
        self._yaw = float(est.yaw_rad[-1])
        return out

    def _sums(self, est: Estimate, still: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(F, 3, 3) each: the pose covariance after each read and the running sum of the
        reads' twist covariances (SI units). A held read (the twist undetermined) has infinite
        covariance: it counts as the large variance ROS uses for what is not measured, so the
        messages stay finite; a still read counts zero."""
        yaw_before = np.concatenate([[self._yaw], est.yaw_rad[:-1]])
        cov = twist_cov_si(est.twist_cov)
        if _c.kernel is not None:
            F = yaw_before.size
            pose_cov, twist_cum = np.empty((F, 3, 3)), np.empty((F, 3, 3))
            _c.kernel.odom_accumulate(cov, yaw_before, np.ascontiguousarray(still, bool).view(np.uint8),
                                      _UNMEASURED, np.ascontiguousarray(self.pose_cov, float),
                                      pose_cov, twist_cum)
            return pose_cov, twist_cum
        cov = np.where(np.isfinite(cov), cov, _UNMEASURED)
        cov = np.where(still[:, None, None], 0.0, cov)
        c, s = np.cos(yaw_before), np.sin(yaw_before)
        r = np.zeros((len(c), 3, 3))
        r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
        pose_cov = self.pose_cov + np.cumsum(np.einsum("fij,fjk,flk->fil", r, cov, r), axis=0)
        return pose_cov, np.cumsum(cov, axis=0)


class Outputs:
    """TUM, bag and DDS sinks; each optional."""

    def __init__(self, opts: RunOptions, sinks=(), imu: bool = False):
        """``sinks``: more outputs with ``odometry(stamp_ns, row)``, ``status(stamp_ns,
        health, info, link, clock)`` and ``close()`` (the Foxglove view, an rclpy node)."""
        self.opts = opts
        self.sinks = list(sinks)
        self.names = opts.names
        self.roles = {role: name for role, name in opts.names.topics().items()
                      if role != "/tf" or opts.tf}
        if imu:       # the device has a gyro: /imu too (never in a bag of a device without)
            self.roles["/imu"] = "/imu"
        self.tum = None
        self.bag = None
        self.dds = None
        if opts.tum:
            self.tum = TumAppender(opts.tum)
        if opts.bag:
            from ..ros2.bag import BagWriter
            self.bag = BagWriter(opts.bag, names=self.roles)
        if opts.ros2:
            from ..ros2.dds import DEFAULT_DOMAIN_ID, Ros2Publisher
            dom = DEFAULT_DOMAIN_ID if opts.domain_id is None else opts.domain_id
            self.dds = Ros2Publisher(domain_id=dom, network=opts.dds_network, names=self.roles,
                                     node_namespace=opts.names.node_namespace)
        self.foxglove = None
        if opts.foxglove_port is not None:
            from .foxglove import FoxgloveView
            self.foxglove = FoxgloveView(opts.rig, opts.names, port=opts.foxglove_port)
            self.sinks.append(self.foxglove)
        self._last_pub_us = -math.inf
        self._last_diag_ns = -math.inf
        self._static_sent = False
        self._packer = None          # ros2.cdr.OdomPacker for the frame names, when first used
        self._bag_held: list[tuple] = []   # (role, stamp_ns, CDR) for the bag's next flush

    @property
    def publishes(self) -> bool:
        """Whether messages go anywhere (bag, DDS or the live view)."""
        return bool(self.bag or self.dds or self.sinks)

    def trajectory(self, session_us: np.ndarray, xy_mm: np.ndarray, yaw_rad: np.ndarray) -> None:
        """TUM rows of a batch of reads."""
        if self.tum and len(session_us):
            self.tum.write(np.asarray(session_us) * 1e-6, xy_mm, yaw_rad)

    def due(self, session_us: np.ndarray) -> list[int]:
        """The reads of a batch that get an /odom message (the publish-rate decimation)."""
        if not self.publishes:
            return []
        period = 1e6 / self.opts.publish_hz
        out, j = [], 0
        while True:     # each pick: the first read a period after the last one published
            j += int(np.searchsorted(session_us[j:], self._last_pub_us + period, side="left"))
            if j >= session_us.size:
                return out
            self._last_pub_us = int(session_us[j])
            out.append(j)
            j += 1

    def odometry(self, stamp_ns: int, row: OdomRow) -> None:
        for sink in self.sinks:
            sink.odometry(stamp_ns, row)
        if not (self.bag or self.dds):
            return
        from ..ros2 import convert

        if not self._static_sent:
            rig = self.opts.rig
            st = convert.static_tf(stamp_ns, [(float(x) * MM_TO_M, float(y) * MM_TO_M, float(a))
                                              for (x, y), a in zip(rig.positions_mm, rig.angles_rad)],
                                   parent=self.names.child_frame_id,
                                   prefix=self.names.sensor_frame_prefix)
            self._emit("/tf_static", stamp_ns, st, row.session_us)
            self._static_sent = True
        sample = OdomSample(
            stamp_ns=stamp_ns, x_m=row.x_m, y_m=row.y_m, yaw_rad=row.yaw_rad,
            vx_mps=float(row.twist[0]), vy_mps=float(row.twist[1]), wz_radps=float(row.twist[2]),
            pose_cov=row.pose_cov, twist_cov=row.twist_cov)
        if self._packer is None:
            from ..ros2.cdr import OdomPacker
            self._packer = OdomPacker(self.names.frame_id, self.names.child_frame_id)
        self._emit_cdr("/odom", stamp_ns, self._packer.odometry(sample), row.session_us)
        if self.opts.tf:
            self._emit_cdr("/tf", stamp_ns, self._packer.odom_tf(sample), row.session_us)

    def imu(self, stamp_ns: int, wz_radps: float, wz_var: float) -> None:
        """/imu: the gyro's z rate over the reads since the previous /odom message."""
        if "/imu" not in self.roles or not (self.bag or self.dds):
            return
        from ..ros2 import convert

        self._emit("/imu", stamp_ns, convert.imu(stamp_ns, self.names.child_frame_id, wz_radps, wz_var))

    def diagnostics(self, stamp_ns: int, health: HealthMonitor, info: dict | None, values,
                    force: bool = False, session_us: int | None = None) -> None:
        """/diagnostics (and the live view's status) at most once a second unless ``force``
        (a health transition); ``values()`` gives the link's and the clock's figures, asked
        only when something is sent."""
        if not self.publishes or (not force and stamp_ns - self._last_diag_ns < 1e9):
            return
        self._last_diag_ns = stamp_ns
        link, clock = values()
        if self.bag or self.dds:
            self._emit("/diagnostics", stamp_ns,
                       diagnostics_msg(stamp_ns, health, info, dict(link), dict(clock)), session_us)
        for sink in self.sinks:
            sink.status(stamp_ns, health, info, link, clock)

    def _emit(self, role, stamp_ns, msg, session_us=None) -> None:
        self._emit_cdr(role, stamp_ns, msg.serialize(), session_us)

    def _emit_cdr(self, role, stamp_ns, data: bytes, session_us: int | None = None) -> None:
        """One serialisation for both sinks: the bag stores what DDS sends (written at the
        next ``flush``: DDS has the latency to keep, the file only its order), with the
        session time it describes (the TUM's clock)."""
        if self.bag:
            self._bag_held.append((role, stamp_ns, data,
                                   None if session_us is None else int(session_us) * 1000))
        if self.dds:
            self.dds.write_cdr(role, data)

    def flush(self) -> None:
        if self.tum:
            self.tum.flush()
        if self.bag:   # its chunk timer, also while nothing is published
            held, self._bag_held = self._bag_held, []
            for role, stamp_ns, data, session_ns in held:
                self.bag.write_cdr(role, stamp_ns, data, session_ns)
            self.bag.flush()    # every files step (100 ms): a SIGKILL loses at most that

    def close(self) -> None:
        """Close each sink, every one even if another fails (a full disk): OSError after."""
        if self.bag and self._bag_held:
            try:
                self.flush()
            except OSError:
                pass    # the bag's close below reports the disk's trouble
        sinks, self.tum, self.bag, self.dds = (self.tum, self.bag, self.dds), None, None, None
        extra, self.sinks, self.foxglove = self.sinks, [], None
        failed = close_all([(name, s.close if s else None)
                            for name, s in zip(("TUM", "bag", "DDS"), sinks)]
                           + [(type(s).__name__, s.close) for s in extra])
        if failed:
            raise OSError("; ".join(failed))


def still_reads(est: Estimate, dx_counts: np.ndarray, dy_counts: np.ndarray) -> np.ndarray:
    """(F,) reads in which every sensor was used and none moved: the robot stands."""
    used = (est.sensor_state == _USED).all(axis=1)
    return used & (dx_counts == 0).all(axis=1) & (dy_counts == 0).all(axis=1)


SENSOR_LEVEL = {Health.OK: OK, Health.DEGRADED: WARN, Health.MISSING: ERROR, Health.STALE: STALE}


def diagnostics_msg(stamp_ns: int, health: HealthMonitor, info: dict | None, link: dict,
                    clock: dict):
    """/diagnostics as a Cyclone DDS struct (``diagnostic_entries``)."""
    from ..ros2 import convert

    return convert.diagnostics(stamp_ns, diagnostic_entries(health, info, link, clock))


def diagnostic_entries(health: HealthMonitor, info: dict | None, link: dict,
                       clock: dict) -> list[SensorDiagnostic]:
    """One status per sensor (state and its reason in words), one for the link (rate, CRC
    errors, frames lost, reconnects, reboots, time unobserved; WARN while the last second lost
    frames, had CRC errors or an unobserved interval),
    one for the clock mapping (offset, drift, jitter, slew left; WARN while acquiring or more
    than 10 ms off). ``link`` and ``clock`` lose their ``recent_trouble``/``acquiring`` keys."""
    out = []
    for i, trk in enumerate(health.sensors):
        pid = ""
        if info:
            s = info["sensors"][i]
            pid = f"{s['product_id1']:02x}{s['product_id2']:02x}"
        words = (f"tracking, surface quality {trk.quality}" if trk.state == Health.OK
                 else f"{trk.state.name.lower()}: {trk.reason}")
        out.append(SensorDiagnostic(
            name=f"mousepose: sensor {i}", level=SENSOR_LEVEL[trk.state], message=words,
            hardware_id=f"fct3065 pid {pid}",
            values={"state": trk.state.name.lower(), "reason": trk.reason,
                    "quality": trk.quality, "reinits": trk.reinits}))
    bad = link.pop("recent_trouble", False)
    out.append(SensorDiagnostic(
        name="mousepose: link", level=WARN if bad else OK,
        message=("frames lost or corrupted, or an interval unobserved (a reboot), in the last"
                 " second" if bad else "streaming"),
        hardware_id=str(link.get("port", "")), values=link))
    acquiring = clock.pop("acquiring", False)
    off = abs(float(clock.get("slewing_ms", 0.0))) > 10.0
    out.append(SensorDiagnostic(
        name="mousepose: clock", level=WARN if acquiring or off else OK,
        message=("acquiring the device clock" if acquiring else
                 "stamps still slewing towards the device clock" if off else "locked"),
        values=clock))
    return out
