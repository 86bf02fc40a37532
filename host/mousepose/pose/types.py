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
    # the gyro (protocol S6.1 1.4; raw CSV gz_raw): None when the device has no gyro
    gz_raw: np.ndarray | None = None  # (F,) int64, sum over the read's ticks of the raw z-rate
    # readings (one reading per tick, LSB; + = counter-clockwise seen from above, REP-103)
    gyro_ok: np.ndarray | None = None  # (F,) bool, every tick of the read has a valid reading

    @property
    def n_reads(self) -> int:
        t = self.t_us
        return t.shape[0] if type(t) is np.ndarray else int(np.shape(t)[0])


class SelfCalMode(str, enum.Enum):
    """Online self-calibration of the sensors' relative scale (``mousepose.pose.selfcal``)."""

    OFF = "off"  # today's estimator: the rig file's scales
    TRACK = "track"  # estimate and report, the pose still uses the rig file's scales
    ON = "on"  # estimate, report and use the estimates for the pose


@dataclass(frozen=True)
class SelfCalOptions:
    """The self-calibration filter's model (see ``mousepose.pose.selfcal``)."""

    smooth: bool = True  # batch path: estimates given the whole run (the live path is causal)
    block_reads: int = 50  # reads summed into one measurement (fixed by read index)
    min_travel_mm: float = 2.0  # a sensor's net motion over a block that excites its scale
    sigma0: float = 0.003  # prior sd of each relative (log) scale: the rig file is calibrated
    rw_sigma_per_sqrt_m: float = 0.01  # random walk of each log scale per sqrt(m) of its path
    rate0_per_m: float = 0.05  # prior sd of each scale's rate of change, per m of path
    rate_rw_per_m_sqrt_m: float = 0.05  # random walk of that rate per sqrt(m) of path
    model_rel_sigma: float = 0.001  # un-modelled error of a block sum (mounts, positions)
    max_rate_per_mm: float = 0.001  # bounded adaptation: |change| per mm of the sensor's path
    apply_sigma: float = 3.0  # ON: a scale is used once it differs from the rig's by this many sd
    # ... times the probability that the rig file is wrong: the scales that fit the recent
    # blocks best as constants (no random walk, relative to the rig file; memory ``evidence_mm``
    # of path; the noise model's sd inflated by the fit's own residual) weighed as a Bayes factor
    # of H1 (the relative scales off by N(0, evidence_prior_sigma^2)) against H0 (the rig file's),
    # prior odds ``evidence_prior_odds``, after ``evidence_min_mm`` of informative motion
    # (``selfcal.evidence_weight``). Every exact-rig false alarm in 480 random examples of the
    # property test's distribution (bench_selfcal --sweep, generator seeds 0 and 1) came at the
    # first evaluation, at 100-110 mm of path, where the constant fit and the tracker rest on the
    # same few noisy blocks (worst 1.105x OFF, two above 1.05); from 150 mm on the worst is
    # 1.032x at prior odds 1 and 1.043x at 1.5 (the rig file a little more likely wrong than
    # not, before the data), which buys the drift case 5.36 mm live (5.56 at odds 1; 100 mm and
    # odds 1 gave 5.46); odds 2 gave 5.20 but 1.052x, odds 3 4.96 but 1.066x
    evidence_prior_sigma: float = 0.03
    evidence_prior_odds: float = 1.5
    evidence_mm: float = 3000.0
    evidence_min_mm: float = 150.0
    gate_sigma: float = 5.0  # innovation test (chi-square at this many sigma): above = a fault
    # each sensor's speed dependence k (``Rig.speed_k``) less the rig file's, fitted as a
    # constant (``selfcal.SelfCal._fit_k``) and reported relative to the others' (the common
    # part is calibrate's); ``apply_speed_k``: the pose (and the scales' tracker) uses it as it
    # uses a scale (significant, times the weight). Off: on the speed case the scales' tracker
    # follows the speed-dependent part better by itself (calibrated without k 25.7 mm, with k
    # applied 62.4; nominal 17.7 and 91.5; 6 seeds, live)
    track_speed_k: bool = True
    apply_speed_k: bool = False
    speed_k0_per_m_s: float = 0.03  # sd reported before any block (the fit's prior)
    speed_k_memory_mm: float = 10000.0
    evidence_prior_k_sigma: float = 0.03  # the fit's prior sd of each k error, per m/s
    evidence_pos_sigma_mm: float = 2.0  # ... and of each position coordinate's error
    quality_step: float = 10.0  # IMAGE_QUALITY step of a block mean that marks a new surface
    quality_tau_blocks: float = 20.0  # memory of the quality reference, in blocks
    surface_sigma: float = 0.10  # prior sd of the scale change at a surface boundary
    settle_sigma: float = 0.004  # surface event reported when the scale's sd is back below this
    settle_mm: float = 300.0  # ... or after this much path of the sensor, whichever first


@dataclass(frozen=True)
class GyroOptions:
    """The gyro fusion filter's model (see ``mousepose.pose.fusion`` and ``pose/README.md``)."""

    block_reads: int = 50  # reads summed into one measurement (fixed by read index)
    # rate noise density (MPU-6050 datasheet, one-sided): the angle random walk is N / sqrt(2)
    noise_density_dps_per_sqrt_hz: float = 0.005
    bias0_dps: float = 2.0  # prior sd of the zero-rate offset (datasheet: +-20 dps untrimmed)
    # bias drift (random walk): a measured MPU-6050's bias instability of 0.0012 dps puts its
    # rate random walk near 2e-4 dps/sqrt(s); 5x that for temperature (kinesim.gyro's and the
    # vrig's 0.005 is a pessimistic drift the filter must survive, not its model)
    bias_rw_dps_per_sqrt_s: float = 0.001
    mice_scale_sigma0: float = 0.003  # prior sd of the mice's common log scale (rig file calibrated)
    mice_scale_rw_per_sqrt_m: float = 0.01  # its random walk per sqrt(m) of path
    # the mice's slow turn-rate error (relative scale errors and their self-calibration
    # turn the mice's heading by a rate that lasts seconds): sd and correlation time
    mice_rate_sd_dps: float = 0.07
    mice_rate_tau_s: float = 3.0
    model_rel_sigma: float = 0.002  # un-modelled error of a block's turn, relative to |turn|
    still_ms: float = 20.0  # the mice read exactly 0 this long: the robot is still
    still_rate_sd_dps: float = 0.002  # the rate the mice cannot see while still (vibration)
    saturation_fraction: float = 0.98  # a read's mean rate at this fraction of full scale: saturated
    gate_sigma: float = 5.0  # innovation test (chi-square at this many sigma): above = a disagreement
    lag_blocks: int = 10  # a block's agreement is used this many blocks late (the scale-step test)
    reacquire_blocks: int = 3  # consecutive rejected blocks: the mice's scale has changed
    quality_step: float = 10.0  # IMAGE_QUALITY step of a block mean that marks a new surface
    quality_tau_blocks: float = 20.0  # memory of the quality reference, in blocks
    surface_sigma: float = 0.10  # prior sd of the common scale's change at a surface boundary
    step_sigmas: float = 2.0  # a detected scale step grows the scale's sd by this times its size
    step_rate_sd_dps: float = 0.2  # the scale-step test's prior sd of a mice rate error with it
    lifted_deg: float = 0.5  # the gyro turned this much more than its noise while the mice held
    lifted_mm: float = 1.0  # a block's mice translation below this (and their noise): no floor seen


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
    self_cal: SelfCalMode = SelfCalMode.OFF  # online relative-scale calibration
    self_cal_options: SelfCalOptions = field(default_factory=SelfCalOptions)
    fusion: bool = True  # reads that carry a gyro (Reads.gz_raw): heading fused (pose.fusion)
    gyro_options: GyroOptions = field(default_factory=GyroOptions)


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
    self_cal: object = None  # selfcal.SelfCalReport when options.self_cal is not OFF
    gyro_flags: np.ndarray | None = None  # (F,) uint8 fusion.GyroFlag, None: no gyro fused
    gyro: object = None  # fusion.GyroReport when a gyro was fused (batch path)

    def __post_init__(self):
        if self.n_used is None:
            self.n_used = np.count_nonzero(self.sensor_state == SensorState.USED, axis=1)
