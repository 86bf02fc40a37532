"""The rig model: where each sensor sits on the body and how its counts map to body motion.

Measurement model (pose issue, kept exactly): per read, sensor i reports

    c_i = k_i * F_i * R(-angle_i) * u_i,    k_i = scale_i * cpi / 25.4  [counts/mm]

with ``F_i = diag(1, -1)`` when ``flip_y`` and ``u_i`` the floor displacement of the sensor
point in body axes over the read. For a body twist ``xi = (a_mm, b_mm, theta_rad)`` held
constant over the read (``xi`` = twist * read duration),

    u_i = (a - theta * y_i, b + theta * x_i) = M_i @ xi,    M_i = [[1, 0, -y_i], [0, 1, x_i]]

which is exact (the velocity of a body point in body axes is constant for a constant twist),
so the estimator is a linear least-squares problem. Everything here is numpy only.
"""

from __future__ import annotations

import dataclasses
import math

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

MM_PER_INCH = 25.4


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class RigError(ValueError):
    """A rig description that is inconsistent (wrong shapes, non-positive scale or cpi)."""


@dataclass(frozen=True)
class Imu:
    """The gyro's calibration (rig file ``[imu]``): raw z-rate LSB -> turn.

    A read's turn is ``sign * gz_raw / (tick_hz * lsb_per_dps * scale)`` degrees, ``gz_raw``
    the sum of one raw reading per tick (protocol S6.1, raw CSV ``gz_raw``)."""

    lsb_per_dps: float = 131.0  # MPU-6050 at +-250 dps (FS_SEL 0)
    sign: int = 1  # +1: the chip flat, component side up (z up, REP-103); -1: upside down
    scale: float = 1.0  # the gyro reads this times the true rate (``calibrate`` fits it)
    scale_sd: float = 0.002  # its sd: a calibrated gyro (`calibrate` fits scale; the MPU-6050
    # datasheet says +-3 % untrimmed, so set 0.03 for a gyro never calibrated)
    tick_hz: float = 1000.0  # readings per second (the device's tick; INFO's tick_hz)

    def __post_init__(self) -> None:
        for name in ("lsb_per_dps", "scale", "tick_hz"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise RigError(f"[imu] {name} must be a positive number, not {v!r}")
        if self.sign not in (1, -1):
            raise RigError(f"[imu] sign must be 1 or -1, not {self.sign!r}")
        if not (math.isfinite(self.scale_sd) and self.scale_sd >= 0):
            raise RigError(f"[imu] scale_sd must be a number >= 0, not {self.scale_sd!r}")


@dataclass(frozen=True)
class Rig:
    """N sensors in wire order. Arrays have shape (N,) or (N, 2); angles in radians."""

    cpi: float
    positions_mm: np.ndarray  # (N, 2) sensor points in the body frame (x forward, y left)
    angles_rad: np.ndarray  # (N,) sensor x axis = body x axis turned CCW by this
    flip_y: np.ndarray  # (N,) bool: the chip's y count is negated
    scale: np.ndarray  # (N,) actual counts/mm = scale * cpi / 25.4
    nonholonomic: bool = False
    names: tuple[str, ...] = field(default=())
    imu: Imu = field(default_factory=Imu)  # the gyro's calibration, used when reads carry one
    # (N,) per m/s: sensor i reads scale_i (1 - k_i v) of its motion, v its own floor speed in
    # m/s over the read (rig file ``speed_scale_per_m_s``; None: 0, no speed dependence)
    speed_k: np.ndarray | None = None

    def __post_init__(self) -> None:
        pos = np.asarray(self.positions_mm, dtype=float).reshape(-1, 2)
        n = pos.shape[0]
        ang = np.asarray(self.angles_rad, dtype=float).reshape(-1)
        flip = np.asarray(self.flip_y, dtype=bool).reshape(-1)
        scale = np.asarray(self.scale, dtype=float).reshape(-1)
        if n == 0:
            raise RigError("a rig needs at least one sensor")
        if not (ang.shape == flip.shape == scale.shape == (n,)):
            raise RigError("positions, angles, flip_y and scale must have one entry per sensor")
        if not np.all(np.isfinite(pos)) or not np.all(np.isfinite(ang)):
            raise RigError("sensor positions and angles must be finite")
        if not (np.all(scale > 0) and np.all(np.isfinite(scale))):
            raise RigError("every sensor's scale must be a positive number")
        if not (np.isfinite(self.cpi) and self.cpi > 0):
            raise RigError("cpi must be a positive number")
        k = (np.zeros(n) if self.speed_k is None
             else np.asarray(self.speed_k, dtype=float).reshape(-1))
        if k.shape != (n,) or not np.all(np.isfinite(k)) or np.any(np.abs(k) >= 1.0):
            raise RigError("speed_scale_per_m_s must be one finite number per sensor, "
                           "|k| < 1 per m/s")
        # read-only copies: a rig is a value, so what is derived from it can be cached
        for name, a in (("positions_mm", pos), ("angles_rad", ang), ("flip_y", flip),
                        ("scale", scale), ("speed_k", k)):
            a = a.copy()
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "cpi", float(self.cpi))

    @property
    def n_sensors(self) -> int:
        return self.positions_mm.shape[0]

    @cached_property
    def counts_per_mm(self) -> np.ndarray:
        """(N,) k_i, counts per millimetre of floor motion."""
        return _frozen(self.scale * self.cpi / MM_PER_INCH)

    @cached_property
    def size_mm(self) -> float:
        """A length scale of the rig (largest sensor distance from the centroid, >= 1 mm)."""
        c = self.positions_mm.mean(axis=0)
        return float(max(1.0, np.max(np.linalg.norm(self.positions_mm - c, axis=1))))

    def counts_to_body_matrices(self) -> np.ndarray:
        """(N, 2, 2) matrices B_i with u_i = B_i @ c_i, i.e. R(angle) F / k (read-only)."""
        return self._counts_to_body

    @cached_property
    def _counts_to_body(self) -> np.ndarray:
        c, s = np.cos(self.angles_rad), np.sin(self.angles_rad)
        fy = np.where(self.flip_y, -1.0, 1.0)
        k = self.counts_per_mm
        out = np.empty((self.n_sensors, 2, 2))
        out[:, 0, 0] = c / k
        out[:, 0, 1] = -s * fy / k
        out[:, 1, 0] = s / k
        out[:, 1, 1] = c * fy / k
        return _frozen(out)

    def body_to_counts_matrices(self) -> np.ndarray:
        """(N, 2, 2) matrices with c_i = k F R(-angle) u_i (the inverse of the above)."""
        return np.linalg.inv(self.counts_to_body_matrices())

    def measurement_matrix(self) -> np.ndarray:
        """(2N, 3) the body-axes displacement of every sensor point per twist (vx, vy, omega),
        omega in rad scaled by ``size_mm`` so the columns are commensurate; with
        ``nonholonomic`` the vy column is dropped (2N, 2). The counts are these through the
        invertible B_i, so this has the rank of the whole measurement model."""
        m = rigid_matrix(self.positions_mm / self.size_mm)
        return m[:, [0, 2]] if self.nonholonomic else m

    def undetermined(self) -> str | None:
        """Why these sensors cannot determine the twist (the measurement model's rank is short
        of the unknowns), or None when they can."""
        m = self.measurement_matrix()
        sv = np.linalg.svd(m, compute_uv=False)
        if np.count_nonzero(sv > 1e-6 * sv[0]) == m.shape[1]:
            return None
        unknowns = "vx, omega (nonholonomic)" if self.nonholonomic else "vx, vy, omega"
        spread = float(np.max(np.linalg.norm(self.positions_mm - self.positions_mm.mean(axis=0), axis=1)))
        if self.nonholonomic:
            why = "every sensor is on the body's y axis at x = 0, where turning and driving look alike"
        elif self.n_sensors == 1:
            why = "one sensor sees 2 of the 3 (set nonholonomic = true for a robot that cannot slide sideways)"
        elif spread < 1e-3:
            x, y = self.positions_mm[0]
            why = f"all {self.n_sensors} sensors are at one point ({x:g}, {y:g}) mm"
        else:
            why = "the sensors' measurements are linearly dependent"
        return f"the sensors cannot determine the twist ({unknowns}): {why}"

    def replace(self, **changes) -> "Rig":
        """A copy with ``changes``, validated like a new rig."""
        return dataclasses.replace(self, **changes)

    def subset(self, indices) -> "Rig":
        idx = np.asarray(indices, dtype=int)
        return self.replace(
            positions_mm=self.positions_mm[idx],
            angles_rad=self.angles_rad[idx],
            flip_y=self.flip_y[idx],
            scale=self.scale[idx],
            speed_k=self.speed_k[idx],
            names=tuple(self.names[i] for i in idx) if self.names else (),
        )


def rigid_matrix(positions: np.ndarray) -> np.ndarray:
    """(2N, 3) the rigid-body model ``u_i = (a - theta y_i, b + theta x_i)``: rows x then y of
    each point, columns a, b, theta (theta in the units of ``positions``)."""
    p = np.asarray(positions, float)
    m = np.zeros((2 * len(p), 3))
    m[0::2, 0] = 1.0
    m[1::2, 1] = 1.0
    m[0::2, 2] = -p[:, 1]
    m[1::2, 2] = p[:, 0]
    return m


def counts_to_body_mm(rig: Rig, dx_counts: np.ndarray, dy_counts: np.ndarray) -> np.ndarray:
    """Per-read counts (F, N) -> floor displacement of each sensor point in body axes, (F, N, 2) mm."""
    b = rig.counts_to_body_matrices()
    dx = np.asarray(dx_counts, dtype=float)
    dy = np.asarray(dy_counts, dtype=float)
    u = np.empty(dx.shape + (2,))
    u[..., 0] = b[:, 0, 0] * dx + b[:, 0, 1] * dy
    u[..., 1] = b[:, 1, 0] * dx + b[:, 1, 1] * dy
    return u


def sensor_displacements_mm(positions_mm: np.ndarray, twists: np.ndarray) -> np.ndarray:
    """Exact sensor-point displacement in body axes, (F, N, 2), for constant twists (F, 3)."""
    xi = np.asarray(twists, dtype=float)
    p = np.asarray(positions_mm, dtype=float)
    u = np.empty((xi.shape[0], p.shape[0], 2))
    u[..., 0] = xi[:, None, 0] - xi[:, None, 2] * p[None, :, 1]
    u[..., 1] = xi[:, None, 1] + xi[:, None, 2] * p[None, :, 0]
    return u


def speed_fraction(k: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
    """(F, N) the fraction of its motion a sensor reads at its true floor speed ``speed_m_s``
    (F, N) m/s: ``1 - k v`` (rig file ``speed_scale_per_m_s``; the simulator's side)."""
    return 1.0 - np.asarray(k, float) * np.asarray(speed_m_s, float)


# the PAW3204 family (FCT3065) is rated for 28-30 in/s of floor speed: above the lower end the
# chip's counts are not trusted as exact (it may lose motion); health and doctor both use it
CHIP_MAX_SPEED_M_S = 28 * 0.0254


def floor_speed_m_s(rig: Rig, reads, prev_t_us: int | None = None) -> np.ndarray:
    """(F, N) each sensor's floor speed over each read in m/s: its displacement from its
    counts over the read's interval (from the previous read's time, ``prev_t_us`` for the
    first; none: 0), with its speed-dependent loss (``Rig.speed_k``) solved out of the measured
    speed ``s = v (1 - k v)`` exactly (past the curve's top, ``1 - 4 k s < 0``: the top)."""
    dx = np.asarray(reads.dx_counts, float)
    dy = np.asarray(reads.dy_counts, float)
    t = np.asarray(reads.t_us, np.int64)
    if t.size == 0:
        return np.zeros(dx.shape)
    dt_us = np.diff(t, prepend=t[0] if prev_t_us is None else prev_t_us).astype(float)
    k = rig.speed_k
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.hypot(dx, dy) / rig.counts_per_mm * 1e3 / dt_us[:, None]   # m/s, measured
        s = np.where(dt_us[:, None] > 0, s, 0.0)
        if not np.any(k):
            return s
        disc = np.maximum(1.0 - 4.0 * k * s, 0.0)
        return np.where(k != 0, (1.0 - np.sqrt(disc)) / (2.0 * np.where(k != 0, k, 1.0)), s)


def speed_corrected(rig: Rig, reads, prev_t_us: int | None = None):
    """``reads`` with each sensor's speed-dependent loss divided out (``Rig.speed_k``): the
    counts of a read span the sensor's floor motion times ``scale (1 - k v)``, v its true
    floor speed over the read in m/s (``floor_speed_m_s``). Unchanged (the same object) when
    every k is 0."""
    if not np.any(rig.speed_k) or reads.n_reads == 0:
        return reads
    import dataclasses as _dc

    f = speed_fraction(rig.speed_k, floor_speed_m_s(rig, reads, prev_t_us))
    return _dc.replace(reads, dx_counts=np.asarray(reads.dx_counts, float) / f,
                       dy_counts=np.asarray(reads.dy_counts, float) / f)
