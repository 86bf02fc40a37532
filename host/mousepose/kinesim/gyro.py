"""The gyro model: what a MEMS z-rate gyro (MPU-6050 first) reads while the robot turns.

One definition of the gyro's error model, used by the host-side simulator (``SimRun``'s gyro
column, raw CSV ``gz_raw``) and by the virtual rig (the emulated MPU-6050's GYRO_ZOUT values):

1. The true rate of a reading is the robot's mean yaw rate over the reading's period (the
   chip's low-pass at one reading per tick: sums of readings then integrate the turn exactly).
2. ``raw = clip(round(lsb_per_dps * ((1 + scale_error) * rate_dps + bias_dps(t) + noise)))``,
   clipped to the 16-bit register (-32768..32767 at +-250 dps: saturation), with
   - ``bias_dps(t) = bias_dps + random walk`` of ``bias_rw_dps_per_sqrt_s`` (bias drift);
   - the rate noise as the chip puts it out: white noise of density
     ``noise_density_dps_per_sqrt_hz`` (the datasheet's, one-sided: N sqrt(B) is the RMS in
     a band B) through the chip's digital low-pass (first order at ``bandwidth_hz``, DC gain
     1), sampled once a reading. Successive readings are correlated by the filter, so a sum
     of readings integrates the noise at the density's low-frequency level: an angle random
     walk of N / sqrt(2) deg/sqrt(s) (0.0035 for the MPU-6050), whatever the bandwidth; each
     reading's RMS is about N sqrt(pi/2 bandwidth) (0.08 dps at 188 Hz). Readings drawn white
     at N sqrt(bandwidth) each, as before, integrated to 0.61x that at 188 Hz.
3. Sign: positive for a counter-clockwise turn seen from above (REP-103, z up), the chip's own
   sign when it lies flat, component side up.

Defaults: MPU-6050 datasheet figures at +-250 dps (131 LSB/dps, 0.005 dps/sqrt(Hz)), DLPF_CFG 1
(188 Hz bandwidth), a zero-rate offset of 0.6 dps, a bias drift of 0.005 dps/sqrt(s): a
pessimistic drift (a measured MPU-6050's bias instability of 0.0012 dps puts its rate random
walk near 2e-4 dps/sqrt(s); temperature adds to it), kept as what the fusion must survive
(``tools/bench_fusion --drift`` sets another).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RAW_MIN, RAW_MAX = -32768, 32767  # the 16-bit output register


@dataclass(frozen=True)
class GyroModel:
    lsb_per_dps: float = 131.0  # MPU-6050 at FS_SEL 0 (+-250 dps)
    bias_dps: float = 0.6  # zero-rate offset at the start
    bias_rw_dps_per_sqrt_s: float = 0.005  # bias drift (random walk)
    noise_density_dps_per_sqrt_hz: float = 0.005
    bandwidth_hz: float = 188.0  # DLPF_CFG 1
    scale_error: float = 0.0  # relative: +0.01 reads 1 % more turn than there was

    @classmethod
    def ideal(cls) -> "GyroModel":
        return cls(bias_dps=0.0, bias_rw_dps_per_sqrt_s=0.0, noise_density_dps_per_sqrt_hz=0.0)

    def angle_random_walk_dps_per_sqrt_s(self, period_s: float) -> float:
        """deg/sqrt(s): the white noise of a sum of readings (one every ``period_s``: the
        low-pass passes the density's DC level whatever the rate), the angle's random walk;
        the bias drift apart."""
        return self.noise_density_dps_per_sqrt_hz / math.sqrt(2.0)

    def lowpass(self, period_s: float) -> np.ndarray:
        """The chip's low-pass as the readings see it: the impulse response of a first-order
        filter at ``bandwidth_hz`` sampled every ``period_s`` (DC gain 1), cut where its taps
        fall below 1e-12."""
        a = math.exp(-2.0 * math.pi * self.bandwidth_hz * period_s)
        n = 1 if a <= 1e-12 else int(math.ceil(math.log(1e-12) / math.log(a)))
        return (1.0 - a) * a ** np.arange(n)

    def readings(self, rate_rad_s: np.ndarray, period_s: float, seed: int = 0) -> np.ndarray:
        """Raw readings (int16 LSB), one per element of ``rate_rad_s`` (the true mean rate over
        each reading's period of ``period_s`` seconds)."""
        raw = np.round(self.measured_lsb(rate_rad_s, period_s, seed))
        return np.clip(raw, RAW_MIN, RAW_MAX).astype(np.int16)

    def measured_lsb(self, rate_rad_s: np.ndarray, period_s: float, seed: int = 0) -> np.ndarray:
        """What the chip measures before its 16-bit register clips it (float LSB): the virtual
        rig's MPU-6050 scales it by its FS_SEL and clips it itself (saturation)."""
        rate = np.asarray(rate_rad_s, dtype=float)
        return GyroStream(self, period_s, seed, rate.shape[0])(rate)


class GyroStream:
    """``GyroModel.measured_lsb`` of ``n`` readings in pieces: ``stream(rates)`` gives the next
    ``len(rates)`` readings, the bias random walk and both noise draws carried over, so any
    split gives the readings of the whole. The whole draws its bias steps (n) and then the
    low-pass's white input (its history, then n) from one generator seeded ``seed``; a stream
    in pieces starts the noise where the bias steps end, by drawing and dropping them."""

    def __init__(self, model: GyroModel, period_s: float, seed: int, n: int):
        self.model, self.period_s, self.seed, self.n = model, period_s, seed, n
        self._walk = 0.0  # sum of the bias steps so far
        self._gens = None
        self._taps = model.lowpass(period_s)
        # white input of the low-pass at the density N over the readings' band (0..1/2T)
        self._sigma_in = model.noise_density_dps_per_sqrt_hz * math.sqrt(0.5 / period_s)
        self._hist = None  # the low-pass's last inputs (len(taps) - 1)

    def __call__(self, rate_rad_s: np.ndarray) -> np.ndarray:
        m = self.model
        rate_dps = np.degrees(np.asarray(rate_rad_s, dtype=float))
        k = rate_dps.shape[0]
        if self._gens is None:
            g = np.random.default_rng(self.seed)
            if k == self.n:
                self._gens = (g, g)
            else:
                noise = np.random.default_rng(self.seed)
                for left in range(self.n, 0, -(1 << 18)):
                    noise.standard_normal(min(left, 1 << 18))
                self._gens = (g, noise)
        walk = np.cumsum(np.concatenate([[self._walk], self._gens[0].standard_normal(k)]))[1:]
        if k:
            self._walk = walk[-1]
        bias = m.bias_dps + m.bias_rw_dps_per_sqrt_s * math.sqrt(self.period_s) * walk
        taps = self._taps
        if self._hist is None:  # the filter in its steady state from the first reading
            self._hist = self._sigma_in * self._gens[1].standard_normal(taps.size - 1)
        x = np.concatenate([self._hist, self._sigma_in * self._gens[1].standard_normal(k)])
        noise = np.convolve(x, taps)[taps.size - 1:taps.size - 1 + k]
        self._hist = x[x.size - (taps.size - 1):] if taps.size > 1 else x[:0]
        return m.lsb_per_dps * ((1.0 + m.scale_error) * rate_dps + bias + noise)


def tick_rates_rad_s(trajectory, tick_us: int) -> np.ndarray:
    """The trajectory's mean yaw rate over each tick of ``tick_us`` (ticks after the initial
    read), from its exact substep twists."""
    period_us = trajectory.read_period_us
    if period_us % tick_us and tick_us % period_us:
        raise ValueError("the tick and the read period must divide one another")
    yaw = np.concatenate([[0.0], np.cumsum(trajectory.twists_sub[:, 2])])
    sub_us = period_us / trajectory.substeps
    t_sub_us = np.arange(yaw.size) * sub_us
    t_tick_us = np.arange(0.0, t_sub_us[-1] + 0.5, tick_us)
    yaw_tick = np.interp(t_tick_us, t_sub_us, yaw)
    return np.diff(yaw_tick) / (tick_us * 1e-6)


def read_sums(trajectory, model: GyroModel, tick_us: int = 1000, seed: int = 0) -> np.ndarray:
    """(R,) int64: per read of ``trajectory``, the sum of the raw readings of the ticks in its
    interval (row 0, the initial read, is 0): the raw CSV's ``gz_raw`` column."""
    readings = model.readings(tick_rates_rad_s(trajectory, tick_us), tick_us * 1e-6, seed)
    per_read = trajectory.read_period_us // tick_us
    if per_read < 1:
        raise ValueError("a read must span at least one tick")
    sums = readings.astype(np.int64).reshape(-1, per_read).sum(axis=1)
    return np.concatenate([[0], sums])
