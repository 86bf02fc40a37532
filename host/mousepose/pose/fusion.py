"""Heading from the gyro and the mice in one filter (numpy only; ``pose/README.md`` states the
model). Used by both estimators after their fit: ``GyroFusion.feed`` takes each read's mice
twist and covariance and returns the fused twist, covariance and ``GyroFlag``s, continuing
from the previous call, so the batch path (one call) and the live path (one call per batch of
frames) give the same result whatever the chunking.

Error state, per block of ``block_reads`` reads (fixed by read index from the first read):

    x = (psi, b, l, g, c)  heading error (rad), gyro bias (rad/s), the mice's common log
                           scale, the gyro's log scale (relative to the rig file's [imu]
                           scale), the mice's slow turn-rate error (rad/s)

- Heading of a read: ``theta = e^-g (theta_g - b dt)`` with ``theta_g`` the gyro's angle
  (``gz_raw / tick_hz / lsb_per_dps / scale``, times the mount sign) and ``b, g`` the state in
  force (the state after the blocks before it). The mice twist, divided by ``e^l``, is then
  conditioned on that heading (a Kalman update of the twist with the gyro's heading as a
  measurement, its white noise only: the errors of ``b`` and ``g`` are common to every read
  and carried by ``psi``): the translation moves by its correlation with the rotation.
- Propagation over a block: ``psi`` grows by ``-e^-g dt b`` and ``-theta g`` (their errors)
  plus the gyro's angle random walk, each weighted by the gyro's share ``k`` of the read's
  heading; ``b`` is a random walk in time, ``l`` a random walk per
  metre of path, ``g`` constant, ``c`` a Gauss-Markov process (sd ``mice_rate_sd_dps``,
  correlation time ``mice_rate_tau_s``): the self-calibrated mice's heading is not a plain
  random walk, their relative scales (and self-cal's estimate of them, used where its
  evidence holds) turn it by rates that last seconds; without ``c`` those went into ``b``.
- Measurements, at the end of each block:
  1. stillness: reads in which every readable mouse reported exactly 0 counts for at least
     ``still_ms`` (the mice read exactly 0 when still): the true turn is 0, the gyro's angle
     over them is ``b dt`` plus noise;
  2. agreement: over the block's other reads where the mice fit is sound (not held,
     consistent, observed) and the gyro valid, the mice's turn ``theta_m = e^l Theta + c dt``
     (its noise: the count noise that accumulates, jitter and 1 % of the motion per read, by
     the rig's geometry, plus one read's quantisation: the chips carry their remainder)
     against the gyro's ``e^g Theta + b dt``: ``r = theta_m - e^(l-g) (theta_g - b dt) - c dt``;
     with turns of both signs this separates the bias from the scale ratio, and turns make
     the ratio ``l - g`` observable (the split between the two comes from their priors and
     random walks: the gyro's scale is the stable one).
  Each is gated (chi-square at ``gate_sigma``); a failure updates nothing and is classified
  by the shape of its reads (``_classify``: slipping, lifted, bumped, or none for a ratio a
  floor gives); a ratio no floor gives is never an agreement nor a scale step.
  The agreement is used ``lag_blocks`` late, after a test of the blocks since for a step of
  the common scale (their residuals regressed on their turns and durations, the rate term's
  prior sd ``step_rate_sd_dps``): a step that passes grows ``l``'s variance by
  (``step_sigmas`` x its measured size)^2, at most ``surface_sigma``^2.
- The heading correction of an update (``psi``'s part) is added to the twist of the read that
  ends the block: past reads are not rewritten (live = batch).
"""

from __future__ import annotations

import collections
import enum
import math
from dataclasses import dataclass, field

import numpy as np

from .rig import Rig
from .types import FrameFlag, GyroOptions, Reads

_SOUND = int(FrameFlag.HELD | FrameFlag.INCONSISTENT | FrameFlag.UNOBSERVED | FrameFlag.GAP_BRIDGED)
_HELD = int(FrameFlag.HELD)
_UNOBSERVED = int(FrameFlag.UNOBSERVED)
RAW_FULL_SCALE = 32767  # the 16-bit rate register's largest reading


class GyroFlag(enum.IntFlag):
    """Per-read gyro and fusion verdicts (``Estimate.gyro_flags``)."""

    NONE = 0
    FUSED = 1  # the read's heading is the gyro's (bias and scale corrected)
    STILL = 2  # the mice read exactly 0 (for still_ms or more): the gyro's bias measured
    SATURATED = 4  # the read's mean rate is at the gyro's full scale: heading from the mice
    GYRO_BAD = 8  # the device had no valid gyro reading for some tick: heading from the mice
    LIFTED = 16  # the gyro turns while the mice see nothing (no floor under them)
    SLIPPING = 32  # the mice, consistent among themselves, under-read the gyro's turn
    BUMPED = 64  # the mice over-read the gyro's turn (a jolt moved them)
    REJECTED = 128  # a block's comparison failed its gate: the filter was not updated


# the disagreements a run's health counts (GyroFlag names, lower case)
DISAGREEMENTS = (GyroFlag.LIFTED, GyroFlag.SLIPPING, GyroFlag.BUMPED, GyroFlag.SATURATED,
                 GyroFlag.GYRO_BAD)


@dataclass(frozen=True)
class GyroState:
    """The filter's state after a block (or the current one, ``GyroFusion.state()``)."""

    t_us: int
    bias_dps: float
    bias_sd_dps: float
    mice_scale: float  # the mice read this times the true motion (1.0: as the rig file says)
    mice_scale_sd: float
    gyro_scale: float  # the gyro reads this times the rig file's [imu] scale
    gyro_scale_sd: float
    heading_sd_deg: float  # of the heading since the start (grows: nothing measures it)
    mice_rate_err_dps: float = 0.0  # the mice's slow turn-rate error now (its sd: the prior's)


@dataclass
class GyroReport:
    """What the fusion found over a run (``Estimate.gyro``)."""

    states: list[GyroState] = field(default_factory=list)  # after each block
    counts: dict = field(default_factory=dict)  # GyroFlag name -> reads flagged
    first_s: dict = field(default_factory=dict)  # GyroFlag name -> first read's time, s

    def final(self) -> GyroState | None:
        return self.states[-1] if self.states else None

    def lines(self) -> list[str]:
        out = []
        s = self.final()
        if s is not None:
            out.append(f"gyro bias {s.bias_dps:+.4f} dps (sd {s.bias_sd_dps:.4f}), gyro scale "
                       f"{s.gyro_scale:.4f} (sd {s.gyro_scale_sd:.4f}), mice common scale "
                       f"{s.mice_scale:.4f} (sd {s.mice_scale_sd:.4f}), heading sd "
                       f"{s.heading_sd_deg:.2f} deg")
        for name, n in self.counts.items():
            if n and name in {f.name.lower() for f in DISAGREEMENTS}:
                out.append(f"gyro/mice: {name} in {n} reads (first at {self.first_s[name]:.3f} s)")
        return out


class GyroFusion:
    """The filter, causal and chunking-invariant (see the module's docstring)."""

    @classmethod
    def from_options(cls, rig: Rig, opts, log: bool = True) -> "GyroFusion":
        """The filter with the estimator's options (``EstimatorOptions``): its gyro model and
        the mice's count noise (quantisation, jitter, relative), as the estimator has them."""
        return cls(rig, opts.gyro_options, log=log, quant_sigma_counts=opts.quant_sigma_counts,
                   jitter_sigma_counts=opts.jitter_sigma_counts, rel_sigma=opts.rel_sigma)

    def __init__(self, rig: Rig, options: GyroOptions | None = None, log: bool = True,
                 quant_sigma_counts: float = 0.41, jitter_sigma_counts: float = 0.2,
                 rel_sigma: float = 0.01):
        self.o = o = options or GyroOptions()
        imu = rig.imu
        # gyro angle per raw LSB, rad: sign / (tick_hz * lsb_per_dps * scale) degrees
        self._rad_per_lsb = imu.sign * math.radians(1.0) / (imu.tick_hz * imu.lsb_per_dps * imu.scale)
        self._tick_hz = imu.tick_hz
        self._full_dps = RAW_FULL_SCALE / imu.lsb_per_dps
        self._arw = angle_random_walk(o)  # rad^2 per s
        self._var_q = quantisation_turn_variance(rig, quant_sigma_counts)
        # the count noise that accumulates (per read, per axis: jitter while moving and the
        # part proportional to the motion), as turn variance per count^2 (the geometry's)
        self._turn_per_count2 = self._var_q / quant_sigma_counts ** 2
        self._jitter2, self._rel2 = jitter_sigma_counts ** 2, rel_sigma ** 2
        self._size_mm = rig.size_mm
        self.x = np.zeros(_NX)  # psi, b, l, g, c
        self.P = np.diag([0.0, math.radians(o.bias0_dps) ** 2, o.mice_scale_sigma0 ** 2,
                          imu.scale_sd ** 2, math.radians(o.mice_rate_sd_dps) ** 2])
        self._log = log
        self.report = GyroReport()
        self._n = 0  # reads seen (block index = n // block_reads)
        self._acc = np.zeros(_NACC)
        self._prev_t_us: int | None = None
        self._last_motion_us: int | None = None  # the last read in which a mouse moved
        self._q_ref: float | None = None
        self._rejects = 0
        self._lag: collections.deque = collections.deque()  # blocks' agreement sums, oldest first
        self._cool = 0  # blocks until the next scale-step test
        self._t_us = 0

    # -- the per-read part ------------------------------------------------------------------
    def feed(self, reads: Reads, twists: np.ndarray, cov: np.ndarray, flags: np.ndarray):
        """Fused (twists (F, 3), cov (F, 3, 3), gyro_flags (F,) uint8) of ``reads``, given the
        mice estimator's twists, covariances and ``FrameFlag``s of them."""
        F = reads.n_reads
        tw = np.array(twists, float)
        cv = np.array(cov, float)
        gflags = np.zeros(F, np.uint8)
        if F == 0:
            return tw, cv, gflags
        t = np.asarray(reads.t_us, np.int64)
        dt_us = t - np.concatenate([[t[0] if self._prev_t_us is None else self._prev_t_us], t[:-1]])
        self._prev_t_us = int(t[-1])
        dt = dt_us * 1e-6
        gz = np.asarray(reads.gz_raw, float)
        theta_g = gz * self._rad_per_lsb
        gok = np.ones(F, bool) if reads.gyro_ok is None else np.asarray(reads.gyro_ok, bool)
        ticks = dt_us * (self._tick_hz * 1e-6)
        with np.errstate(divide="ignore", invalid="ignore"):
            mean_dps = np.where(ticks > 0, np.abs(theta_g) / np.maximum(dt, 1e-12), 0.0)
        sat = gok & (ticks > 0) & (np.degrees(mean_dps) >= self.o.saturation_fraction * self._full_dps)
        flags = np.asarray(flags, np.uint8)
        # an unobserved read (a reboot's boot window): its interval is longer than the
        # gyro's sum covers (the gyro restarted with the device), so the mice's turn there
        usable = gok & ~sat & ((flags & _UNOBSERVED) == 0)
        gflags |= (~gok).view(np.uint8) * np.uint8(GyroFlag.GYRO_BAD)
        gflags |= sat.view(np.uint8) * np.uint8(GyroFlag.SATURATED)
        still = self._still(reads, t)
        sound = (flags & _SOUND) == 0
        held = (flags & _HELD) != 0
        q = None if reads.quality is None else np.asarray(reads.quality, float)
        white = self._white_turn_variance(reads)
        B = self.o.block_reads
        i = 0
        while i < F:
            j = min(F, i + B - self._n % B)
            self._segment(slice(i, j), tw, cv, gflags, dt, theta_g, usable, still, sound, held, q,
                          white)
            self._n += j - i
            self._t_us = int(t[j - 1])
            if self._n % B == 0:
                self._update(j - 1, tw, gflags)
            i = j
        return tw, cv, gflags

    def _still(self, reads: Reads, t: np.ndarray) -> np.ndarray:
        """(F,) bool: every readable mouse reported 0 counts in this read and in every read of
        the ``still_ms`` before it (before the first read: unknown, so not before ``still_ms``
        after it)."""
        ok = np.ones(np.shape(reads.dx_counts), bool) if reads.ok is None else np.asarray(reads.ok, bool)
        moved = np.any(ok & ((np.asarray(reads.dx_counts) != 0) | (np.asarray(reads.dy_counts) != 0)), axis=1)
        if self._last_motion_us is None:
            self._last_motion_us = int(t[0])  # the first read: nothing known before it
        last = np.maximum.accumulate(np.where(moved, t, self._last_motion_us))
        self._last_motion_us = int(last[-1])
        return ~moved & np.any(ok, axis=1) & (t - last >= self.o.still_ms * 1000)

    def _white_turn_variance(self, reads: Reads) -> np.ndarray:
        """(F,) rad^2: each read's share of the mice's turn variance that random-walks (the
        count noise the chips do not carry over: jitter on moving reads and 1 % of the
        motion, per axis), by the rig's geometry; the quantisation, carried, is apart."""
        dx, dy = np.asarray(reads.dx_counts, float), np.asarray(reads.dy_counts, float)
        ok = np.ones(dx.shape, bool) if reads.ok is None else np.asarray(reads.ok, bool)
        mag = np.where(ok, np.hypot(dx, dy), 0.0)
        n = np.maximum(ok.sum(axis=1), 1)
        mean_mag = mag.sum(axis=1) / n
        moving = np.any(ok & (mag > 0), axis=1)
        return self._turn_per_count2 * (self._jitter2 * moving + self._rel2 * mean_mag ** 2)

    def _segment(self, s, tw, cv, gflags, dt, theta_g, usable, still, sound, held, q, white):
        """Reads ``s`` (inside one block): their fused twists under the state in force, and
        the block's sums."""
        x, P, o = self.x, self.P, self.o
        b, l, g = x[1], x[2], x[3]
        eg, el = math.exp(-g), math.exp(-l)
        th = eg * (theta_g[s] - b * dt[s])  # the gyro's heading per read
        # its own noise per read: the white part only; the errors of b and g are common to
        # every read, carried by the error state (psi's propagation), not noise per read
        var_th = eg * eg * (self._arw * dt[s])
        m = tw[s]
        mc = cv[s]
        theta_m = m[:, 2].copy()
        var_m = mc[:, 2, 2].copy()
        # the mice's motion at their common scale (translation, rotation alike)
        xs = m * el
        ps = mc * (el * el)
        finite = np.isfinite(ps).all(axis=(1, 2))
        ps[finite] += (xs[finite, :, None] * xs[finite, None, :]) * P[2, 2]
        u = usable[s]
        # the twist conditioned on the gyro's heading
        fuse = u & finite
        kg = np.zeros(s.stop - s.start)  # the gyro's share of each read's heading
        if fuse.any():
            pk = ps[fuse]
            k = pk[:, :, 2] / (pk[:, 2, 2] + var_th[fuse])[:, None]
            xs[fuse] += k * (th[fuse] - xs[fuse, 2])[:, None]
            ps[fuse] -= k[:, :, None] * pk[:, 2, None, :]
            kg[fuse] = k[:, 2]
        nofit = u & ~finite  # mice hold: the gyro's turn, no translation
        kg[nofit] = 1.0
        if nofit.any():
            xs[nofit] = 0.0
            xs[nofit, 2] = th[nofit]
            ps[nofit] = np.diag([np.inf, np.inf, 0.0])
            ps[nofit, 2, 2] = var_th[nofit]
        tw[s] = xs
        cv[s] = ps
        gflags[s] |= u.view(np.uint8) * np.uint8(GyroFlag.FUSED)
        st = still[s] & u
        gflags[s] |= st.view(np.uint8) * np.uint8(GyroFlag.STILL)
        mv = u & sound[s] & ~st & np.isfinite(var_m)
        hd = u & held[s]
        if mv.any():  # the disagreement's shape over the block's reads (GyroFusion._classify)
            h = math.exp(l) * th[mv]  # the gyro's turn as the mice should read it
            tmv, vmv = theta_m[mv], var_m[mv]
            # a slip reads a fraction of each read's turn: its mice turn lies between 0 and h
            out = tmv - np.clip(tmv, np.minimum(h, 0.0), np.maximum(h, 0.0))
            sh = self._acc[_SHAPE]
            sh += (h @ h, h @ tmv, tmv @ tmv, out @ out, vmv.sum(), m[mv, 0].sum(),
                   m[mv, 1].sum(), (mc[mv, 0, 0] + mc[mv, 1, 1]).sum())
        # the block's sums, one product of the masks (rows) with the values (columns)
        fin = np.isfinite(var_m) & np.isfinite(theta_m)
        nu = ~u & fin
        tm = np.where(fin, theta_m, 0.0)
        path = np.where(fin, np.hypot(m[:, 0], m[:, 1]), 0.0) + np.abs(tm) * self._size_mm
        W = np.stack([kg, st, mv, hd, nu, kg * kg]).astype(float)
        S = W @ np.stack([theta_g[s], dt[s], tm, np.where(fin, var_m, 0.0), np.abs(tm), path], axis=1)
        a = self._acc
        a[_DT] += dt[s].sum()
        a[_K_G] += S[0, 0]
        a[_K_DT] += S[0, 1]
        a[_KK_DT] += S[5, 1]
        a[_ST_G] += S[1, 0]
        a[_ST_DT] += S[1, 1]
        a[_MV_G] += S[2, 0]
        a[_MV_DT] += S[2, 1]
        a[_MV_M] += S[2, 2]
        a[_MV_W] += float(white[s] @ mv)
        a[_MV_ABS] += S[2, 4]
        a[_PATH] += S[2, 5]
        a[_MV_N] += W[2].sum()
        a[_HD_G] += S[3, 0]
        a[_HD_DT] += S[3, 1]
        a[_NU_VM] += S[4, 3] * el * el
        if q is not None:
            a[_Q] += q[s].mean(axis=1).sum()
            a[_QN] += s.stop - s.start

    # -- the per-block part -----------------------------------------------------------------
    def _update(self, last: int, tw: np.ndarray, gflags: np.ndarray) -> None:
        a, o = self._acc, self.o
        x, P = self.x, self.P
        g = x[3]
        eg = math.exp(-g)
        # propagation over the block (its sums): psi's error grows with b's and g's, by the
        # gyro's share of each read's heading
        Fm = np.eye(_NX)
        Fm[0, 1] = -eg * a[_K_DT]
        Fm[0, 3] = -eg * (a[_K_G] - x[1] * a[_K_DT])
        phi = math.exp(-a[_DT] / o.mice_rate_tau_s)
        Fm[4, 4] = phi
        P[:] = Fm @ P @ Fm.T
        self.x[4] *= phi
        P[4, 4] += math.radians(o.mice_rate_sd_dps) ** 2 * (1.0 - phi * phi)
        P[0, 0] += eg * eg * self._arw * a[_KK_DT] + a[_NU_VM]  # the mice's turns where the gyro was not used
        P[1, 1] += math.radians(o.bias_rw_dps_per_sqrt_s) ** 2 * a[_DT]
        P[2, 2] += o.mice_scale_rw_per_sqrt_m ** 2 * a[_PATH] * 1e-3
        if a[_QN]:  # a common step of the mice's surface quality: another floor, maybe another scale
            qm = a[_Q] / a[_QN]
            if self._q_ref is None:
                self._q_ref = qm
            elif abs(qm - self._q_ref) > o.quality_step:
                P[2, 2] += o.surface_sigma ** 2
                self._q_ref = qm
            else:
                self._q_ref += (qm - self._q_ref) / o.quality_tau_blocks
        verdict = 0
        dpsi = 0.0
        # 1. stillness: the gyro's angle over still reads is its bias
        if a[_ST_DT] > 0:
            z = a[_ST_G] - x[1] * a[_ST_DT]
            H = np.zeros(_NX)
            H[1] = a[_ST_DT]
            R = self._arw * a[_ST_DT] + (math.radians(o.still_rate_sd_dps) * a[_ST_DT]) ** 2
            ok, d = self._kalman(z, H, R)
            if ok:
                dpsi += d
            else:
                verdict |= GyroFlag.LIFTED | GyroFlag.REJECTED  # turning while the mice read 0
        # 2. agreement while moving: the mice's turn against the gyro's, ``lag_blocks`` late,
        # after a test of the blocks since for a step of the mice's common scale
        if a[_MV_DT] > 0 and a[_MV_ABS] > 0:
            # the counts carry their remainder: a sum of reads has one read's quantisation
            vm = a[_MV_W] + self._var_q
            self._lag.append(((a[_MV_M], vm, a[_MV_G], a[_MV_DT], a[_MV_ABS]), a[_SHAPE].copy()))
        if len(self._lag) > o.lag_blocks:
            step = self._scale_step() if self._cool == 0 else None
            if step is not None:  # the step's size as the lagged blocks measure it
                P[2, 2] += min(o.step_sigmas * abs(step), o.surface_sigma) ** 2
                self._cool = o.lag_blocks + 1
            self._cool = max(0, self._cool - 1)
            ok, d, v = self._agreement(*self._lag.popleft())
            if ok:
                dpsi += d
            verdict |= v
        # 3. the mice held (no tracking) while the gyro turned: lifted
        if a[_HD_DT] > 0:
            z = eg * (a[_HD_G] - x[1] * a[_HD_DT])
            sd = math.sqrt(eg * eg * self._arw * a[_HD_DT] + (eg * a[_HD_DT]) ** 2 * P[1, 1])
            if abs(z) > o.gate_sigma * sd + math.radians(o.lifted_deg):
                verdict |= GyroFlag.LIFTED
        # the heading correction goes on the read that ends the block
        if dpsi:
            tw[last, 2] += dpsi
        gflags[last] |= np.uint8(verdict)
        self._acc[:] = 0.0
        if self._log:
            self.report.states.append(self.state())

    def _residual(self, m, vm, gs, dts, ab):
        """The agreement of one block's sums: (residual, Jacobian, variance, gyro's turn)."""
        x, o = self.x, self.o
        e = math.exp(x[2] - x[3])
        h = e * (gs - x[1] * dts)
        R = vm + e * e * self._arw * dts + (o.model_rel_sigma * ab) ** 2
        return m - h - x[4] * dts, np.array([0.0, -e * dts, h, -h, dts]), R, h

    def _scale_step(self) -> float | None:
        """The step of the mice's common log scale (a new floor) the lagged blocks' residuals
        say, regressed on their turns and their durations together (a turn-rate error of the
        mice lasting a one-signed arc is not a scale step), if it passes chi-square at
        ``gate_sigma`` (else None): its size, not a fixed prior, is what the state's variance
        grows by. A step beyond 3 ``surface_sigma`` is no floor's: None (the blocks are then
        gated and classified, ``_classify``)."""
        A = np.zeros((2, 2))
        v = np.zeros(2)
        for blk, _ in self._lag:
            z, H, R, h = self._residual(*blk)
            S = R + float(H @ self.P @ H)
            u = np.array([h, blk[3]])
            A += np.outer(u, u) / S
            v += u * z / S
        A[1, 1] += 1.0 / math.radians(self.o.step_rate_sd_dps) ** 2  # the rate's prior
        det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
        if not det > 1e-12 * A[0, 0] * A[1, 1]:
            return None
        step = (A[1, 1] * v[0] - A[0, 1] * v[1]) / det
        var = A[1, 1] / det
        if abs(step) > 3.0 * self.o.surface_sigma:  # no floor reads that differently: the
            return None                              # mice slip, lift or are knocked (gated)
        return step if step * step > self.o.gate_sigma ** 2 * var else None

    def _agreement(self, blk, shape):
        """The agreement update of one block: (accepted, heading correction, GyroFlags)."""
        o = self.o
        z, H, R, h = self._residual(*blk)
        ok, d = (False, 0.0) if self._unlike_a_floor(shape) else self._kalman(z, H, R)
        if ok:
            self._rejects = 0
            return True, d, 0
        verdict, floor = self._classify(shape)
        self._rejects = self._rejects + 1 if floor else 0
        if self._rejects >= o.reacquire_blocks:  # persistent: the scale has changed
            self.P[2, 2] += o.surface_sigma ** 2
            self._rejects = 0
        return False, 0.0, GyroFlag.REJECTED | verdict

    def _unlike_a_floor(self, shape) -> bool:
        """Whether a block's mice read its turn at a ratio to the gyro's that no floor gives
        (beyond 3 ``surface_sigma`` of the common scale in force, their turn well above
        their noise): a slip or a knock, never an agreement, however wide the scale's sd."""
        hh, hm, mm, _, v = shape[:5]
        if not hh > 25.0 * v:  # too little turn to read a ratio from
            return False
        k = hm / hh
        return not (k > 0 and abs(math.log(k)) < 3.0 * self.o.surface_sigma)

    def _classify(self, shape):
        """Which source a rejected block's disagreement blames, from its reads (the sums of
        ``_segment``): (GyroFlag, whether it could be another floor).

        - SLIPPING: every read's mice turn lies between 0 and the gyro's (within the mice's
          noise: the out-of-range energy at most twice their variance), less in all: the
          mice, consistent among themselves, lost part of the turn;
        - LIFTED: so, and the mice read neither turn nor translation (net, over the block)
          beyond their noise (and ``lifted_mm``);
        - BUMPED: any other: the mice read turn the gyro did not (a jolt, a knock).

        First, a floor (a common scale) reads each turn in proportion: the block's reads fit
        ``m = k h`` to their noise, ``k`` within 3 ``surface_sigma`` of the scale in force:
        no disagreement flagged (another floor until shown otherwise); only such blocks count
        towards taking the scale as changed (``reacquire_blocks``), so a slip or a knock that
        ends does not leave its ratio behind as the mice's scale."""
        hh, hm, mm, out, v, tx, ty, vt = shape
        v = max(v, 1e-30)
        k = hm / hh if hh > 0 else 0.0
        fit = mm - (hm * hm / hh if hh > 0 else 0.0)  # the energy a proportional read leaves
        floor = hh > 0 and fit <= 2.0 * v and k > 0 and abs(math.log(k)) < 3.0 * self.o.surface_sigma
        if floor:
            return GyroFlag.NONE, True
        if out > 2.0 * v or hm >= hh:   # past here no floor reads it (returned above)
            return GyroFlag.BUMPED, False
        if mm <= 9.0 * v + 0.01 * hh and math.hypot(tx, ty) <= 3.0 * math.sqrt(vt) + self.o.lifted_mm:
            return GyroFlag.LIFTED, False
        return GyroFlag.SLIPPING, False

    def _kalman(self, z: float, H: np.ndarray, R: float):
        """One scalar update of (x, P) with residual ``z`` (measured - predicted) and
        Jacobian ``H``; gated. Returns (accepted, the update's heading error estimate)."""
        P = self.P
        PH = P @ H
        S = float(H @ PH) + R
        if not S > 0 or z * z > self.o.gate_sigma ** 2 * S:
            return False, 0.0
        K = PH / S
        dx = K * z
        # psi's part is the heading's error: it corrects the twist, the state keeps 0
        self.x[1:] += dx[1:]
        IKH = np.eye(_NX) - np.outer(K, H)
        self.P[:] = IKH @ P @ IKH.T + np.outer(K, K) * R
        return True, float(dx[0])

    def state(self) -> GyroState:
        x, P = self.x, self.P
        return GyroState(
            t_us=self._t_us,
            bias_dps=math.degrees(x[1]), bias_sd_dps=math.degrees(math.sqrt(max(P[1, 1], 0.0))),
            mice_scale=math.exp(x[2]), mice_scale_sd=math.exp(x[2]) * math.sqrt(max(P[2, 2], 0.0)),
            gyro_scale=math.exp(x[3]), gyro_scale_sd=math.exp(x[3]) * math.sqrt(max(P[3, 3], 0.0)),
            heading_sd_deg=math.degrees(math.sqrt(max(P[0, 0], 0.0))),
            mice_rate_err_dps=math.degrees(x[4]))


# the block's sums (GyroFusion._acc)
(_DT, _ST_G, _ST_DT, _MV_M, _MV_VM, _MV_G, _MV_DT, _MV_ABS, _HD_G, _HD_DT, _PATH, _Q, _QN,
 _K_G, _K_DT, _NU_VM, _MV_N, _KK_DT, _SH_HH, _SH_HM, _SH_MM, _SH_OUT, _SH_V, _SH_TX,
 _SH_TY, _SH_VT, _MV_W) = range(27)
_NACC = 27
_SHAPE = slice(_SH_HH, _SH_VT + 1)
_NX = 5  # the error state's size


def angle_random_walk(options: GyroOptions) -> float:
    """rad^2/s: the variance rate of the gyro's summed angle: its rate noise density N is
    the datasheet's one-sided one (N sqrt(B) the RMS in a band B), which a sum of readings
    integrates at its low-frequency level, N^2 / 2 (the chip's low-pass passes it whatever
    the read rate; ``kinesim.gyro``)."""
    return math.radians(options.noise_density_dps_per_sqrt_hz) ** 2 / 2.0


def quantisation_turn_variance(rig: Rig, quant_sigma_counts: float) -> float:
    """rad^2: the variance of one read's fitted turn from count quantisation alone (every
    sensor, ``quant_sigma_counts`` per axis), the part of the estimator's per-read variance
    that a sum of reads has only once (the chips carry their remainder)."""
    sq = (quant_sigma_counts / rig.counts_per_mm) ** 2  # (N,) mm^2
    p = rig.positions_mm
    G = np.zeros((3, 3))
    for i in range(rig.n_sensors):
        M = np.array([[1.0, 0.0, -p[i, 1]], [0.0, 1.0, p[i, 0]]])
        G += M.T @ M / sq[i]
    if rig.n_sensors < 2 or abs(np.linalg.det(G)) < 1e-300:
        return 0.0
    return float(np.linalg.inv(G)[2, 2])


def wanted(options, reads: Reads) -> bool:
    """Whether the estimators fuse the gyro: the reads carry one and fusion is on."""
    return reads.gz_raw is not None and bool(options.fusion)


def count_flags(report: GyroReport, gflags: np.ndarray, t_us: np.ndarray) -> None:
    """Add ``gflags``' counts (and first times) to ``report``."""
    gflags = np.asarray(gflags, np.uint8)
    present = int(np.bitwise_or.reduce(gflags)) if gflags.size else 0
    for f in GyroFlag:
        if not present & f:
            continue
        hit = (gflags & np.uint8(f)) != 0
        n = int(np.count_nonzero(hit))
        if n:
            name = f.name.lower()
            report.counts[name] = report.counts.get(name, 0) + n
            report.first_s.setdefault(name, float(t_us[int(np.argmax(hit))]) * 1e-6)


def diagnostic_values(state: GyroState | None, report: GyroReport | None) -> dict:
    """/diagnostics key-values of the fusion (empty without a gyro fused)."""
    if state is None:
        return {}
    out = {"gyro_bias_dps": f"{state.bias_dps:+.4f} +- {state.bias_sd_dps:.4f}",
           "gyro_scale": f"{state.gyro_scale:.5f} +- {state.gyro_scale_sd:.5f}",
           "mice_common_scale": f"{state.mice_scale:.5f} +- {state.mice_scale_sd:.5f}",
           "heading_sd_deg": f"{state.heading_sd_deg:.3f}"}
    for f in DISAGREEMENTS:
        name = f.name.lower()
        out[f"gyro_{name}_reads"] = 0 if report is None else report.counts.get(name, 0)
    return out


class DisagreementLog:
    """The run's log lines of the gyro/mice disagreements: one when a kind starts (after
    ``quiet_s`` without it), with its reads counted while it lasts."""

    def __init__(self, log, quiet_s: float = 1.0):
        self.log = log
        self.quiet_s = quiet_s
        self._last_s: dict = {}

    def note(self, gflags: np.ndarray, t_us: np.ndarray) -> None:
        gflags = np.asarray(gflags, np.uint8)
        for f in DISAGREEMENTS:
            hit = np.flatnonzero(gflags & np.uint8(f))
            if not hit.size:
                continue
            t = np.asarray(t_us, np.int64)[hit] * 1e-6
            prev = self._last_s.get(f.name)
            starts = t[np.concatenate([[prev is None or t[0] - prev > self.quiet_s],
                                       np.diff(t) > self.quiet_s])]
            for ts in starts:
                self.log(f"gyro/mice: {_WHY[f]} at {ts:.3f} s")
            self._last_s[f.name] = float(t[-1])


_WHY = {GyroFlag.LIFTED: "lifted (the gyro turns, the mice see no floor)",
        GyroFlag.SLIPPING: "every mouse slipping (they under-read the gyro's turn)",
        GyroFlag.BUMPED: "bumped (the mice over-read the gyro's turn)",
        GyroFlag.SATURATED: "gyro saturated (past its range: heading from the mice)",
        GyroFlag.GYRO_BAD: "gyro without valid readings (heading from the mice)"}


class GyroRates:
    """The gyro's z rate for /imu: per published read, the mean over the reads since the
    previous one (valid readings only), scale-corrected by the rig file's [imu]; with the
    fusion's state, its bias and scale removed too (its sd in the variance), else the raw
    rate (the bias left in, its prior sd ``bias0_dps`` in the variance), for a
    robot_localization that fuses the gyro itself."""

    def __init__(self, rig: Rig, options: GyroOptions | None = None):
        self.o = options or GyroOptions()
        imu = rig.imu
        self._rad_per_lsb = imu.sign * math.radians(1.0) / (imu.tick_hz * imu.lsb_per_dps * imu.scale)
        self._arw = angle_random_walk(self.o)
        self._g = 0.0  # carried: the angle and time since the last row
        self._dt = 0.0
        self._prev_t_us: int | None = None

    def rows(self, reads: Reads, due, state: GyroState | None) -> list:
        """[(read index, rate rad/s, variance (rad/s)^2)] for the reads ``due``."""
        t = np.asarray(reads.t_us, np.int64)
        if t.size == 0:
            return []
        dt = np.diff(t, prepend=t[0] if self._prev_t_us is None else self._prev_t_us) * 1e-6
        self._prev_t_us = int(t[-1])
        ok = np.ones(t.size, bool) if reads.gyro_ok is None else np.asarray(reads.gyro_ok, bool)
        g = np.where(ok, np.asarray(reads.gz_raw, float) * self._rad_per_lsb, 0.0)
        d = np.where(ok, dt, 0.0)
        cg, cd = np.cumsum(g), np.cumsum(d)
        out, prev = [], -1
        for j in due:
            sg = self._g + cg[j] - (cg[prev] if prev >= 0 else 0.0)
            sd = self._dt + cd[j] - (cd[prev] if prev >= 0 else 0.0)
            self._g = self._dt = 0.0
            prev = j
            if sd <= 0:
                continue
            if state is None:
                rate, var_b = sg / sd, math.radians(self.o.bias0_dps) ** 2
            else:
                rate = (sg / sd - math.radians(state.bias_dps)) / state.gyro_scale
                var_b = math.radians(state.bias_sd_dps) ** 2
            out.append((int(j), float(rate), float(self._arw / sd + var_b)))
        self._g += cg[-1] - (cg[prev] if prev >= 0 else 0.0)
        self._dt += cd[-1] - (cd[prev] if prev >= 0 else 0.0)
        return out
