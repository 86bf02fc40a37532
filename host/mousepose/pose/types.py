"""The estimators' data types (numpy only): what goes in (``Reads``, ``EstimatorOptions``),
what comes out (``Estimate``), and the per-sensor and per-read verdicts."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class EstimatorError(ValueError):
    """Inputs of the wrong shape or type for the estimator."""


class SensorState(enum.IntEnum):
    """Why a sensor's sample was or was not used for a read (``Estimate.sensor_state``)."""

    USED = 0
    NOT_OK = 1  # the device could not read the sensor
    OVERFLOW = 2  # the chip's DXOVF/DYOVF: more motion than 8 bits, motion lost
    REENTRY = 3  # first sample after a not-ok one: its interval differs from the others'
    INCONSISTENT = 4  # answered, but disagrees with the rigid-body fit of the others
    EXCLUDED = 5  # excluded by the caller (e.g. the ideal estimator's known faults)
    LOW_QUALITY = 6  # IMAGE_QUALITY below ``EstimatorOptions.quality_min``: the chip is not tracking


class FrameFlag(enum.IntFlag):
    """Per-read health of the pose (``Estimate.flags``)."""

    NONE = 0
    HELD = 1  # too few usable sensors for the motion: the pose held (zero twist)
    INCONSISTENT = 2  # the sensors disagree and the culprit could not be isolated (N = 2)
    GAP_BRIDGED = 4  # reads were lost (sequence gap): the twist over the gap is not constant
    DEGRADED = 8  # some sensor was excluded for this read
    NONHOLONOMIC = 16  # the twist needed the nonholonomic equation (fewer than 2 sensors)
    UNOBSERVED = 32  # the device did not observe part of the interval before this read (its
    # reboot's boot window; an outage the counts do not bridge): motion missing, covariance grown


@dataclass(frozen=True)
class Reads:
    """A batch of synchronous reads of N sensors (one row per read)."""

    t_us: np.ndarray  # (F,) int64, device time of each read, monotonic
    dx_counts: np.ndarray  # (F, N) counts since the previous read, as the chip reports them
    dy_counts: np.ndarray  # (F, N)
    ok: np.ndarray | None = None  # (F, N) bool, False: the device could not read the sensor
    overflow: np.ndarray | None = None  # (F, N) bool, DXOVF or DYOVF
    quality: np.ndarray | None = None  # (F, N) surface quality (IMAGE_QUALITY), None: unknown
    gap_bridged: np.ndarray | None = None  # (F,) bool, reads were lost before this one
    unobserved: np.ndarray | None = None  # (F,) bool, the device did not observe all of its interval

    @property
    def n_reads(self) -> int:
        return int(np.shape(self.t_us)[0])


@dataclass(frozen=True)
class EstimatorOptions:
    robust: bool = True  # fault detection and exclusion (needs N >= 3 to exclude)
    window_reads: tuple[int, ...] = (16, 128)  # windows of the sliding consistency tests
    quality_min: float = 12.0  # IMAGE_QUALITY below this: the sample is not used
    n_sigma: float = 4.0  # consistency tolerance in standard deviations of the noise model
    abs_tol_counts: float = 1.0  # ... plus this many counts
    model_rel_tol: float = 0.02  # ... plus this fraction of the mean sensor motion
    quant_sigma_counts: float = 0.41  # per-read count noise of carried-remainder quantisation
    jitter_sigma_counts: float = 0.2  # per-read count jitter while moving
    rel_sigma: float = 0.01  # noise proportional to motion, per read
    quality_good: float = 32.0  # IMAGE_QUALITY at and above which a sensor gets full weight
    nonholonomic: bool | None = None  # None: as the rig says
    nonholonomic_weight: float = 1.0  # in units of one sensor's weight
    max_exclusions: int | None = None  # None: as many as leave a redundant set
    # an unobserved interval (FrameFlag.UNOBSERVED) grows the twist covariance as if the robot
    # moved at up to these (1 sigma) while nobody looked
    unobserved_speed_mm_s: float = 300.0
    unobserved_rate_rad_s: float = 3.0
    hold_reads: int = 256  # a sensor found wrong twice within this many reads stays excluded between


@dataclass
class Estimate:
    t_us: np.ndarray  # (F,)
    twists: np.ndarray  # (F, 3) per read (a_mm, b_mm, theta_rad), body frame at read start
    xy_mm: np.ndarray  # (F, 2) pose after each read, odom frame
    yaw_rad: np.ndarray  # (F,) continuous (not wrapped)
    sensor_state: np.ndarray  # (F, N) uint8, SensorState
    flags: np.ndarray  # (F,) uint8, FrameFlag
    twist_cov: np.ndarray  # (F, 3, 3) covariance of each read's twist (mm, mm, rad)
    residual_mm: np.ndarray  # (F, N) norm of each sensor's residual against the final fit
    n_used: np.ndarray = field(default=None)  # (F,) sensors used per read

    def __post_init__(self):
        if self.n_used is None:
            self.n_used = np.count_nonzero(self.sensor_state == SensorState.USED, axis=1)
