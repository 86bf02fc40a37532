"""Motion for the virtual rig: the kinematic simulator's per-step integer counts and fault
schedule, as the binary motion file the C harness (``harness/rig.c``) applies in exact cycles.

Time base ("rig time"): microseconds of the device clock of the firmware's first boot. The
trajectory starts at rig time ``lead_us`` (after the firmware's ~0.33 s boot), so trajectory
time tau is rig time ``lead_us + tau``; step j's counts are applied when its interval is over,
at rig time ``lead_us + (j + 1) * step_us``. A SAMPLE with device ``t_us = T`` thus holds the
motion of the trajectory up to tau = T - lead_us, and the ground truth TUM is stamped in rig
seconds. A reboot restarts the device clock but not rig time.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import kinesim
from ..kinesim import FaultKind, NoiseModel
from ..pose.rig import Rig
from ..io.tum import write_tum

MAGIC = b"MPMOTN1\x00"
IMU_MAGIC = b"MPIMU1\x00\x00"
IMU_TAIL_MS = 30_000  # still samples after the trajectory; they repeat for longer runs
DEFAULT_STEP_US = 250  # 4 motion steps per 1 kHz tick: the chips see motion between reads
DEFAULT_LEAD_US = 500_000  # the firmware's boot (tSIWTT from sleep, 320 ms) is over by then


class MotionError(ValueError):
    """A motion plan that the harness cannot apply (counts beyond 16 bits per step...)."""


class EventKind:
    UNPLUG = 1
    PLUG = 2
    QUALITY = 3
    REBOOT = 4
    IMU_UNPLUG = 5  # the emulated MPU-6050 (sensor 0, unused)
    IMU_PLUG = 6
    IMU_STUCK = 7   # value 1: its outputs stop updating, 0: they update again
    BOOT = 16  # harness only: device time 0 found
    END = 17  # harness only: last motion step applied


@dataclass(frozen=True)
class RigEvent:
    t_us: int  # rig time
    kind: int
    sensor: int = 0
    value: int = 0


@dataclass
class MotionPlan:
    rig: Rig
    step_us: int
    lead_us: int
    steps: np.ndarray  # (S, N, 2) int16: counts per step, applied at lead + (j+1) step
    events: list[RigEvent] = field(default_factory=list)
    sim: kinesim.SimRun | None = None
    # the emulated MPU-6050's input (``with_imu``): (M, 3) what it measures in rig millisecond
    # m, LSB at +-250 dps before its clip; samples from ``imu_loop`` on repeat after the M-th
    imu: np.ndarray | None = None
    imu_loop: int = 0
    imu_missing: bool = False
    imu_chip: int = 0  # the harness's chip: 0 MPU-6050, 1 LSM6DSO, 2 LSM6DS3

    @property
    def n_sensors(self) -> int:
        return self.rig.n_sensors

    @property
    def end_us(self) -> int:
        """Rig time of the last motion step."""
        return self.lead_us + self.steps.shape[0] * self.step_us

    def counts_at(self, rig_us) -> np.ndarray:
        """(len(rig_us), N, 2) cumulative counts fed to the chips by rig time ``rig_us``."""
        t = np.atleast_1d(np.asarray(rig_us, np.int64))
        done = np.clip((t - self.lead_us) // self.step_us, 0, self.steps.shape[0])
        cum = np.concatenate([np.zeros((1,) + self.steps.shape[1:], np.int64),
                              np.cumsum(self.steps, axis=0, dtype=np.int64)])
        return cum[done]

    def write(self, path) -> Path:
        path = Path(path)
        head = MAGIC + struct.pack("<5I", self.n_sensors, self.step_us, self.steps.shape[0],
                                   len(self.events), self.lead_us)
        ev = b"".join(struct.pack("<IBBH", e.t_us, e.kind, e.sensor, e.value)
                      for e in sorted(self.events, key=lambda e: e.t_us))
        path.write_bytes(head + self.steps.astype("<i2").tobytes() + ev)
        return path

    def write_imu(self, path) -> Path:
        path = Path(path)
        head = IMU_MAGIC + struct.pack("<2I", self.imu.shape[0], self.imu_loop)
        path.write_bytes(head + np.round(self.imu).astype("<i4").tobytes())
        return path

    def yaw_at_rig_ms(self, n_ms: int) -> np.ndarray:
        """(n_ms + 1,) the true heading at rig times 0, 1, ..., n_ms ms (0 before the start)."""
        t_us = np.arange(n_ms + 1, dtype=np.int64) * 1000 - self.lead_us
        if self.sim is None:
            return np.zeros(n_ms + 1)
        return np.interp(t_us, self.sim.t_us, self.sim.gt_yaw_rad, left=0.0)

    def write_gt(self, path, period_us: int = 1000) -> None:
        """Ground truth TUM in rig seconds: identity until the trajectory starts, then the
        pose after every ``period_us`` of it."""
        if self.sim is None:
            raise MotionError("this plan has no trajectory ground truth")
        k = np.arange(0, self.sim.t_us.size, max(1, period_us // self.step_us))
        t_s = (self.lead_us + self.sim.t_us[k]) / 1e6
        xy = self.sim.gt_xy_mm[k]
        yaw = self.sim.gt_yaw_rad[k]
        write_tum(path, np.concatenate([[0.0], t_s]), np.vstack([[0.0, 0.0], xy]),
                  np.concatenate([[0.0], yaw]))


def plan(
    trajectory: str,
    rig: Rig,
    *,
    seed: int = 0,
    noise: NoiseModel | None = None,
    faults=(),
    step_us: int = DEFAULT_STEP_US,
    lead_us: int = DEFAULT_LEAD_US,
    reboot_at_us=(),
    **params,
) -> MotionPlan:
    """Simulate ``trajectory`` on ``rig`` and turn it into harness steps and events.

    Faults (``kinesim.Fault``, times in trajectory seconds): FROZEN and POOR_QUALITY /
    SLIPPING change the counts (kinesim); UNPLUGGED also unplugs the emulated chip for its
    interval and POOR_QUALITY sets its IMAGE_QUALITY register. Every chip starts with the noise
    model's mean quality.
    """
    noise = noise or NoiseModel()
    # The noise model is stated per 1 ms read (kinesim README); motion goes to the chips in
    # steps of step_us, so draw the per-step noise such that a 1 ms read sees the stated
    # statistics: k independent steps add jitter as sqrt(k), relative noise as 1/sqrt(k).
    k = 1000 / step_us
    step_noise = replace(noise, rel_sigma=noise.rel_sigma * math.sqrt(k),
                         jitter_counts=noise.jitter_counts / math.sqrt(k))
    traj = kinesim.make(trajectory, read_period_us=step_us, substeps=1, **params)
    sim = kinesim.simulate(rig, traj, noise=step_noise, faults=faults, seed=seed)
    counts = sim.motion_counts[1:]
    if counts.size and np.abs(counts).max() > 32767:
        raise MotionError("more than 32767 counts in one motion step: use a smaller step_us")
    base_q = int(np.clip(round(noise.quality_mean), 0, 255))
    events = [RigEvent(0, EventKind.QUALITY, i, base_q) for i in range(rig.n_sensors)]
    for f in faults:
        t0 = lead_us + int(round(f.start_s * 1e6))
        t1 = lead_us + int(round(f.end_s * 1e6))
        kind = FaultKind(f.kind)
        if kind is FaultKind.UNPLUGGED:
            events += [RigEvent(t0, EventKind.UNPLUG, f.sensor), RigEvent(t1, EventKind.PLUG, f.sensor)]
        elif kind is FaultKind.POOR_QUALITY:
            events += [RigEvent(t0, EventKind.QUALITY, f.sensor, f.quality),
                       RigEvent(t1, EventKind.QUALITY, f.sensor, base_q)]
    events += [RigEvent(int(t), EventKind.REBOOT) for t in reboot_at_us]
    return MotionPlan(rig=rig, step_us=step_us, lead_us=lead_us,
                      steps=counts.astype(np.int16), events=events, sim=sim)


def with_imu(p: MotionPlan, model, seed: int = 0, faults=(), missing: bool = False,
             tail_ms: int = IMU_TAIL_MS, chip: int = 0) -> MotionPlan:
    """``p`` with an emulated MPU-6050 on the TWI, reading the plan's own trajectory through
    ``model`` (``kinesim.gyro.GyroModel``): z is the mean yaw rate of each rig millisecond
    (REP-103: + counter-clockwise seen from above), x and y a level robot's (0) with their own
    bias and noise draws. ``faults``: (kind, t0_s, t1_s) in trajectory seconds, kind "unplugged"
    or "stuck"; ``missing``: no chip on the bus at all."""
    n_ms = -(-p.end_us // 1000) + tail_ms
    rate = np.diff(p.yaw_at_rig_ms(n_ms)) / 1e-3
    z = model.measured_lsb(rate, 1e-3, seed)
    zero = np.zeros(n_ms)
    x = model.measured_lsb(zero, 1e-3, seed + 1)
    y = model.measured_lsb(zero, 1e-3, seed + 2)
    events = list(p.events)
    kinds = {"unplugged": (EventKind.IMU_UNPLUG, EventKind.IMU_PLUG, 0, 0),
             "stuck": (EventKind.IMU_STUCK, EventKind.IMU_STUCK, 1, 0)}
    for kind, t0, t1 in faults:
        on, off, v_on, v_off = kinds[kind]
        events += [RigEvent(p.lead_us + int(round(t0 * 1e6)), on, 0, v_on),
                   RigEvent(p.lead_us + int(round(t1 * 1e6)), off, 0, v_off)]
    return replace(p, imu=np.stack([x, y, z], axis=1), imu_loop=n_ms - tail_ms, events=events,
                   imu_missing=missing, imu_chip=chip)
