"""Online self-calibration of each sensor's relative scale from the rigid-body redundancy
(numpy only). Used by the batch estimator and the live one alike (``SelfCal.feed``).

Model. Sensor i's true counts per mm are the rig file's times ``exp(lam_i)``. The state per
sensor is ``lam_i`` and its rate ``rho_i`` per metre of that sensor's path (scale changes with
surface, wear and height, i.e. with where the robot goes, not with the clock):
``lam += rho * path_m`` plus a random walk of ``rw_sigma_per_sqrt_m`` per sqrt(m), and ``rho``
a random walk of ``rate_rw_per_m_sqrt_m`` per sqrt(m). The rate is what lets a slow drift be
followed without lag; without it a random walk trails a ramp by rate / gain.

Measurement. Reads are summed over fixed blocks of ``block_reads`` (by read index, so the
result does not depend on how the live path is fed). The measurement is linear in the twist,
so a block's sums ``U_i`` obey the rigid-body model exactly: ``U_i exp(-lam_i) = M_i Xi``.
Whitened by each sum's noise (quantisation, jitter, motion-proportional noise of the
estimator's noise model, plus ``model_rel_sigma``), the twist is eliminated with an
orthonormal basis ``Q`` of the complement of the range of ``M``: ``z = Q^T U~`` is pure
residual, and linearised ``z = Q^T A dlam + v`` with ``A``'s column i the whitened ``U_i``.
A Kalman update follows, restricted to the *excited* sensors (net motion over the block at
least ``min_travel_mm``): a sensor that did not move is never changed.

What cannot be observed. Scaling all sensors alike scales the twist and fits as well: the
common scale is invisible to redundancy. The update is projected onto zero-mean changes of
the excited sensors, and the common level is pinned by the estimates near their median (held
at the rig file's value, ``lam`` = 0; see ``nearest_median``): a surface or height change that
reaches one sensor at a time is attributed to that sensor; one that changes every sensor alike
(a uniform ride-height change) stays in the rig file's calibration and must be calibrated
(``mousepose calibrate``).

Faults and drift. A block whose innovation fails a chi-square test at ``gate_sigma`` is a
fault (frozen, slipping: the estimator's fault detection excludes it) and does not update the
scales; slow drift passes the test and is tracked. The change per block is bounded by
``max_rate_per_mm`` times the sensor's path. A step of a sensor's IMAGE_QUALITY (block mean
against a slow reference) marks a surface boundary: the sensor's scale variance is raised by
``surface_sigma**2`` so the filter may follow a scale step there, and once the estimate has
settled a ``SurfaceEvent`` reports the boundary's time and the scale change.

Use. The pose uses an estimate only where it is significant (``apply_sigma``), times the
probability that the rig file is wrong (``weight``, ``evidence_weight``): on a calibrated
rig the estimates are noise and using them would cost accuracy.

Speed dependence. What the rig file's k (``Rig.speed_k``, divided out before the reads get
here) leaves is fitted as a constant (``_fit_k``: scales, k and the positions' errors as a
nuisance) and reported relative to the others' (``kap_rel``): the common part of k is
calibrate's. The pose uses it only with ``apply_speed_k``. The live path applies the
state after the blocks before each read (causal); the batch path (``apply_batch``) smooths over
the whole run first (Rauch-Tung-Striebel), so a drift is corrected from its start.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from . import _c
from .rig import Rig, rigid_matrix
from .types import EstimatorOptions, SelfCalOptions


@dataclass(frozen=True)
class SurfaceEvent:
    sensor: int
    t_us: int  # first read of the boundary's block whose quality shows the new surface
    reported_t_us: int  # end of the block where the scale had settled
    path_mm: float  # the sensor's path from the boundary to the report
    quality_before: float
    quality_after: float
    scale_change: float  # relative: -0.04 is 4 % fewer counts per mm than before
    sigma: float  # sd of the scale after the boundary (relative)

    @property
    def scale_changed(self) -> bool:
        """Quality and scale both stepped (3 sd): a different surface. A quality step alone
        (a uniform height change, a patch of another colour) leaves the scale as it was."""
        return abs(self.scale_change) > 3 * self.sigma

    def message(self) -> str:
        t = f"{self.t_us * 1e-6:.1f} s"
        q = f"quality {self.quality_before:.0f} -> {self.quality_after:.0f}"
        if not self.scale_changed:
            return f"sensor {self.sensor}: {q} at {t}, scale unchanged (+-{self.sigma * 100:.1f} %)"
        return (f"sensor {self.sensor} crossed onto a different surface at {t}, scale "
                f"{self.scale_change * 100:+.1f} % (+-{self.sigma * 100:.1f} %), {q}")


@dataclass(frozen=True)
class SelfCalEstimate:
    """The filter's current state, for a live view or /diagnostics."""

    t_us: int  # end of the last block processed
    scale_rel: np.ndarray  # (N,) true counts per mm / the rig file's
    sigma_rel: np.ndarray  # (N,) sd of each, relative to the others (the observable part)
    blocks_used: int
    blocks_rejected: int  # innovation test failed: a fault, not drift
    # (N,) each sensor's speed dependence k per m/s less the rig file's, relative to the others
    # (the common part is calibrate's), and its sd; None when not tracked
    speed_k_rel: np.ndarray | None = None
    speed_k_sigma: np.ndarray | None = None

    def as_dict(self) -> dict:
        """Plain values (a live view, /diagnostics key-values, JSON)."""
        d = {"t_us": int(self.t_us), "scale_rel": [float(v) for v in self.scale_rel],
             "sigma_rel": [float(v) for v in self.sigma_rel],
             "blocks_used": int(self.blocks_used), "blocks_rejected": int(self.blocks_rejected)}
        if self.speed_k_rel is not None:
            d["speed_k_rel"] = [float(v) for v in self.speed_k_rel]
            d["speed_k_sigma"] = [float(v) for v in self.speed_k_sigma]
        return d

    def words(self) -> str:
        """One line: each sensor's relative scale and its sd, then (when tracked) its k
        relative to the others' per m/s (a live view, the run's log)."""
        w = [f"s{i} {v:.4f}+-{sd:.4f}" for i, (v, sd) in enumerate(zip(self.scale_rel, self.sigma_rel))]
        if self.speed_k_rel is not None:
            w += [f"k{i} {v:+.3f}+-{sd:.3f}" for i, (v, sd) in
                  enumerate(zip(self.speed_k_rel, self.speed_k_sigma))]
        return " ".join(w)


@dataclass
class SelfCalReport:
    """Per block: what the filter held after it (batch replay's log)."""

    t_us: np.ndarray  # (B,) end of each block
    scale_rel: np.ndarray  # (B, N)
    sigma_rel: np.ndarray  # (B, N)
    status: np.ndarray  # (B,) 0 no update (too little motion or sensors), 1 used, 2 rejected
    events: list = field(default_factory=list)  # SurfaceEvent
    applied: bool = False  # ON mode: the pose used these scales
    smoothed: bool = False  # batch: estimates given the whole run (else as known at the time)
    speed_k_rel: np.ndarray | None = None  # (B, N) per m/s (SelfCalEstimate's), None: not tracked
    speed_k_sigma: np.ndarray | None = None  # (B, N)


NO_UPDATE, USED, REJECTED = 0, 1, 2


def chi2_gate(dof: int, n_sigma: float) -> float:
    """Wilson-Hilferty quantile of chi-square(dof) at the normal deviate ``n_sigma``."""
    k = float(dof)
    return k * (1.0 - 2.0 / (9.0 * k) + n_sigma * np.sqrt(2.0 / (9.0 * k))) ** 3


def evidence_weight(proj: np.ndarray, info: np.ndarray, infl: float, prior_sigma: float,
                    prior_odds: float) -> float:
    """P(the rig file is wrong | the recent blocks): the posterior probability of H1 (the
    relative scales differ from the rig file's, each by N(0, ``prior_sigma``^2)) against H0
    (they are the rig file's), ``prior_odds`` = P(H1) / P(H0) before the data. The constant
    fit in its eigenbasis: ``info`` the information (eigenvalues of J), ``proj`` = V^T b, the
    noise variance inflated by ``infl``. Each direction's Bayes factor is that of a normal
    mean: sd s = sqrt(infl / info), estimate y = proj / info,
    log BF = -1/2 log(1 + p^2/s^2) + 1/2 (y/s)^2 p^2 / (s^2 + p^2). Little information (a
    short path) is penalised by the first term, so noise on a right rig leaves the weight near
    0; strong evidence takes it to 1 at once, weak evidence part of the way."""
    s2 = infl / info
    p2 = prior_sigma**2
    z2 = proj**2 / (info * infl)
    log_bf = float(np.sum(-0.5 * np.log1p(p2 / s2) + 0.5 * z2 * p2 / (s2 + p2)))
    x = log_bf + float(np.log(prior_odds))
    return float(1.0 / (1.0 + np.exp(-x))) if x > -700 else 0.0


def nearest_median(lam: np.ndarray) -> np.ndarray:
    """Indices of the estimates nearest their median (all but the (n-1)//2 farthest): their
    mean is the common level to remove. A plain median of three would pick the larger of two
    noisy unchanged sensors and bias the changed one by about half their noise."""
    keep = lam.size - (lam.size - 1) // 2
    srt = np.sort(lam)
    med = 0.5 * (srt[(lam.size - 1) // 2] + srt[lam.size // 2])  # np.median, without its overhead
    return np.argsort(np.abs(lam - med), kind="stable")[:keep]


class SelfCal:
    """The filter, fed per-read body motion from the *nominal* rig and per-read availability."""

    def __init__(self, rig: Rig, options: EstimatorOptions, history: bool = False,
                 log: bool = True):
        """``history``: keep every block's prediction and update for ``smoothed`` (batch);
        ``log``: keep every block's estimates for ``report`` (batch; a live filter that runs
        for days keeps only its state)."""
        self.rig = rig
        self._log = log
        self._history = ({k: [] for k in ("x_p", "P_p", "path", "x_f", "P_f")}
                         if history else None)
        self.o: SelfCalOptions = options.self_cal_options
        self._noise = (options.quant_sigma_counts, options.jitter_sigma_counts, options.rel_sigma)
        n = rig.n_sensors
        self._nk = n if self.o.track_speed_k else 0   # k errors in the evidence fit
        self.x = np.zeros(2 * n)  # lam (N,), then rho (N,) per metre
        self.P = np.diag(np.r_[np.full(n, self.o.sigma0**2), np.full(n, self.o.rate0_per_m**2)])
        # each sensor's k less the rig file's, as the evidence's constant fit has it (per m/s),
        # and its covariance (``_evidence``)
        self._kap = np.zeros(n)
        self._kap_cov = np.eye(n) * self.o.speed_k0_per_m_s**2
        self._k_stale = False
        self._buf: list[tuple] = []
        self._buf_n = 0
        self._q_ref = np.full(n, np.nan)
        self._limited = np.zeros(n, bool)  # the last update hit the rate bound: not settled
        self._pending: dict[int, dict] = {}
        self._new_events: list[SurfaceEvent] = []
        self.used = self.rejected = 0
        self._pi = np.eye(n) - 1.0 / n  # projector onto the observable (zero-mean) part
        self._applied = np.zeros(n)  # applied() after the last block (feed's hot loop)
        self._applied_k = np.zeros(n)  # applied_k() after the last block
        self._prev_t_us: int | None = None  # the last read fed (its speed's interval)
        self._null: dict[tuple, np.ndarray] = {}  # _null_basis per set of sensors
        self._full: tuple | None = None  # _block_c's null basis and gate for all sensors
        self._counts_per_mm = np.ascontiguousarray(rig.counts_per_mm, float)
        self.t_us = 0
        self.log_t: list[int] = []
        self.log_lam: list[np.ndarray] = []
        self.log_sd: list[np.ndarray] = []
        self.log_k: list[np.ndarray] = []
        self.log_sd_k: list[np.ndarray] = []
        self.log_applied_k: list[np.ndarray] = []   # batch: the k in use over each block
        self.log_status: list[int] = []
        self.events: list[SurfaceEvent] = []
        # the evidence that the rig file is wrong (``_evidence``): the information form of a
        # constant-scale fit relative to the rig file over the recent blocks, forgotten with path
        self._ev_J = np.zeros((n, n))
        self._ev_b = np.zeros(n)
        # the k fit (``_fit_k``): constant scales, k and the positions' x and y errors (mm),
        # forgotten over speed_k_memory_mm
        self._k_J = np.zeros((4 * self._nk, 4 * self._nk))
        self._k_b = np.zeros(4 * self._nk)
        self._ev_rss = self._ev_zz = self._ev_dof = self._ev_mm = 0.0
        self._infl = 1.0       # the noise's variance over the model's, as the fit's residual says
        self._track_f = 1.0    # the tracking filter's noise sd over the model's (_tracker_noise)
        self.weight = 0.0      # P(the rig file is wrong): ON applies this fraction of a scale
        self.evident = False   # weight >= 1/2
        self.ever_evident = False

    def feed(self, u_mm: np.ndarray, avail: np.ndarray, quality, t_us: np.ndarray) -> np.ndarray:
        """Reads (F, N, 2) body mm, (F, N) bool, (F, N) or None, (F,): returns (F, N) the log
        scale applied at each read (``applied()`` after the blocks completed before it)."""
        F = u_mm.shape[0]
        out = np.empty((F, self.rig.n_sensors))
        B = self.o.block_reads
        v = None
        if self._nk:
            v = read_speeds_m_s(u_mm, avail, t_us, self._prev_t_us)
            if F:
                self._prev_t_us = int(t_us[-1])
        i = 0
        while i < F:
            take = min(B - self._buf_n, F - i)
            sl = slice(i, i + take)
            out[sl] = self._applied if v is None else self._applied - self._applied_k * v[sl]
            self._buf.append((u_mm[sl], avail[sl], None if quality is None else quality[sl], t_us[sl],
                              None if v is None else v[sl]))
            self._buf_n += take
            i += take
            if self._buf_n == B:
                parts = list(zip(*self._buf))
                self._block(np.concatenate(parts[0]), np.concatenate(parts[1]),
                            _block_quality(parts[2], parts[1]), np.concatenate(parts[3]),
                            None if v is None else np.concatenate(parts[4]))
                self._buf, self._buf_n = [], 0
        return out

    @property
    def lam(self) -> np.ndarray:
        return self.x[:self.rig.n_sensors]

    @property
    def kap(self) -> np.ndarray:
        """(N,) each sensor's k per m/s less the rig file's, from the constant fit
        (``_fit_k``; zeros when not tracked); only its relative part is seen."""
        if self._k_stale:
            self._solve_k()
        return self._kap

    @property
    def kap_rel(self) -> np.ndarray:
        """(N,) the k errors relative to the others' (their level pinned near the median, as
        the scales'): the part the pose uses and the log reports."""
        kap = self.kap
        return kap - kap[nearest_median(kap)].mean()

    def applied(self, sd: np.ndarray | None = None) -> np.ndarray:
        """(N,) the log scales the pose uses (ON mode): an estimate within ``apply_sigma`` of the
        rig file's value (its sd as reported: inflated where the floor is noisier than the
        model) is noise as far as the pose is concerned, and using it would only add that noise
        to a calibrated rig; a significant one is used times ``weight``, the probability that
        the rig file is wrong (``_evidence``). A significant rate is used in full: a drift (or
        an uncalibrated rig, in its first second) is seen in its rate before the evidence has
        its 150 mm (times the weight instead: the speed case's nominal rig 29.8 mm for 16.8,
        for one exact-rig false alarm in 240 at 1.21x OFF instead of 1.31x)."""
        n = self.rig.n_sensors
        lam = self.lam
        sd_rho = np.sqrt(np.maximum(np.diagonal(self.P)[n:], 0.0))
        moved = np.abs(lam) > self.o.apply_sigma * np.sqrt(self._infl) * (self._sd() if sd is None else sd)
        drifting = np.abs(self.x[n:]) > self.o.apply_sigma * sd_rho
        return np.where(drifting, lam, np.where(moved, self.weight * lam, 0.0))

    def applied_k(self) -> np.ndarray:
        """(N,) the k errors the pose uses (ON mode; read r of sensor i is divided by
        ``exp(applied_i - applied_k_i v_ir)``, v its floor speed in m/s): as a scale is, a
        relative k error (``kap_rel``) beyond ``apply_sigma`` of its sd, times ``weight``."""
        if not (self._nk and self.o.apply_speed_k):
            return np.zeros(self.rig.n_sensors)
        kap = self.kap_rel
        return np.where(np.abs(kap) > self.o.apply_sigma * self._sd_k(), self.weight * kap, 0.0)

    def estimates(self) -> SelfCalEstimate:
        tracked = bool(self._nk)
        return SelfCalEstimate(t_us=self.t_us, scale_rel=np.exp(self.lam),
                               sigma_rel=self._sd() * np.sqrt(self._infl),
                               blocks_used=self.used, blocks_rejected=self.rejected,
                               speed_k_rel=self.kap_rel if tracked else None,
                               speed_k_sigma=self._sd_k() * np.sqrt(self._infl) if tracked else None)

    def take_events(self) -> list[SurfaceEvent]:
        """Surface events reported since the previous call."""
        ev, self._new_events = self._new_events, []
        return ev

    def report(self, applied: bool, smoothed=None) -> SelfCalReport:
        """``smoothed``: (lam, sd) per block from ``smoothed()``, reported instead of the
        causal estimates (batch replay; the k errors are the causal fit's either way)."""
        if not self._log:
            raise RuntimeError("SelfCal(log=False) keeps no per-block log to report")
        n = self.rig.n_sensors
        lam, sd = smoothed if smoothed is not None else (self.log_lam, self.log_sd)
        kap, sd_k = self.log_k, self.log_sd_k
        tracked = bool(self._nk)
        return SelfCalReport(t_us=np.asarray(self.log_t, np.int64),
                             scale_rel=np.exp(np.reshape(lam, (-1, n))),
                             sigma_rel=np.reshape(sd, (-1, n)),
                             status=np.asarray(self.log_status, np.uint8),
                             events=list(self.events), applied=applied,
                             smoothed=smoothed is not None,
                             speed_k_rel=np.reshape(kap, (-1, n)) if tracked else None,
                             speed_k_sigma=np.reshape(sd_k, (-1, n)) if tracked else None)

    def _sd(self) -> np.ndarray:
        # the observable part: the variance of each scale relative to the others' mean
        n = self.rig.n_sensors
        pi = self._pi
        return np.sqrt(np.maximum(np.diagonal(pi @ self.P[:n, :n] @ pi), 0.0))

    def _sd_k(self) -> np.ndarray:
        """(N,) sd of each k error relative to the others' (``kap_rel``; zeros when not
        tracked), the noise inflated as the fit measured it."""
        n = self.rig.n_sensors
        if not self._nk:
            return np.zeros(n)
        C = np.eye(n)    # kap_rel = C kap: less the mean of those nearest the median
        C[:, nearest_median(self.kap)] -= 1.0 / (n - (n - 1) // 2)   # (kap: solved first)
        return np.sqrt(np.maximum(np.diagonal(C @ self._kap_cov @ C.T), 0.0))

    def _transition(self, path_mm: np.ndarray) -> np.ndarray:
        n = self.rig.n_sensors
        Fm = np.eye(2 * n)
        Fm[np.arange(n), n + np.arange(n)] = path_mm / 1000.0
        return Fm

    def _predict(self, path_mm: np.ndarray) -> None:
        Fm = self._transition(path_mm)
        self.x = Fm @ self.x
        n = self.rig.n_sensors
        P = Fm @ self.P @ Fm.T
        d = np.arange(2 * n)
        P[d[:n], d[:n]] += self.o.rw_sigma_per_sqrt_m**2 * path_mm / 1000.0
        P[d[n:], d[n:]] += self.o.rate_rw_per_m_sqrt_m**2 * path_mm / 1000.0
        self.P = P

    def _block(self, u, avail, quality, t_us, v=None) -> None:
        """One block of reads; ``v`` (B, N): each read's floor speed in m/s (tracking k)."""
        B, n = avail.shape
        sensors = avail.sum(axis=0) * 2 >= B  # a sensor missing most of the block sits it out
        rows = avail[:, sensors].all(axis=1)
        path = np.zeros(n)
        enough = sensors.sum() >= 3 and rows.any()
        if enough:
            u_rows = u[rows]
            mag = np.sqrt(np.sum(u_rows[:, sensors] ** 2, axis=2))  # (rows, n) mm per read
            path[sensors] = mag.sum(axis=0)
            # the block against the rig file itself (before the scales divide it)
            U0 = u_rows.sum(axis=0)
            raw = self._measurement(U0, mag, sensors,
                                    W=None if v is None else _speed_sums(u_rows, v[rows]),
                                    turn=None if v is None else self._block_turn(U0, sensors))
        if v is not None and self._applied_k.any():
            # the tracker sees the reads with the k in use divided out (as the pose does), so
            # its scales are what that leaves; none in use: the reads as they are (the C path)
            u = u * np.exp(self._applied_k * v)[..., None]
            u_rows = u[rows]
        if (_c.kernel is not None and self._history is None and not self._pending
                and (quality is None or not np.isnan(quality).any())
                and self._block_c(u, avail, quality, t_us, raw if enough else None, path)):
            return
        self.t_us = int(t_us[-1])
        status = NO_UPDATE
        self._predict(path)
        if enough and quality is not None:
            self._quality(quality, avail, t_us, sensors)
        if self._history is not None:
            self._history["x_p"].append(self.x.copy())
            self._history["P_p"].append(self.P.copy())
            self._history["path"].append(path)
        if enough:
            U = u_rows.sum(axis=0) * np.exp(-self.lam)[:, None]
            status = self._update(U, mag, sensors, path)
        if self._history is not None:
            self._history["x_f"].append(self.x.copy())
            self._history["P_f"].append(self.P.copy())
        sd = self._sd()
        self._settle(path, sd)
        self._finish_block(status, sd, raw if enough and status == USED else None, path)

    def _finish_block(self, status: int, sd: np.ndarray, raw, path) -> None:
        """After the tracker's update (Python or C): the evidence, the log, what the pose uses."""
        if self._log and self._history is not None:
            self.log_applied_k.append(self._applied_k)   # in use over this block (batch)
        self._evidence(raw, path)
        self._logged(status, sd)
        self._applied = self.applied(sd)
        self._applied_k = self.applied_k()

    def _ev_forget(self, f: float) -> None:
        """The evidence's information times ``f`` (0: forgotten, the path it took is kept)."""
        self._ev_J *= f
        self._ev_b *= f
        self._ev_rss *= f
        self._ev_zz *= f
        self._ev_dof *= f

    def _evidence(self, raw, path) -> None:
        """Is the rig file wrong? ``raw``: a used block's measurement against the rig file's
        scales (``_measurement`` of the undivided sums; None: the block says nothing). Its
        information is added to a fit of constant relative scales (forgotten over
        ``evidence_mm`` of path); after ``evidence_min_mm`` of informative path that fit's Bayes
        factor against the rig file (``evidence_weight``; the noise model's variance inflated
        where the blocks' residuals against the tracked scales say it is larger, a noisier
        floor than the model: against the tracked scales, not the constant fit, so that a
        drift does not pass for noise) gives ``weight``, the probability that the rig file is
        wrong, and ON applies that fraction of each significant scale: strong evidence at
        once, weak evidence in part (a sequential decision, no fixed window to fill), noise on
        a right rig hardly at all (a random walk lets the tracking filter's estimate wander;
        a constant fit on a right rig does not)."""
        o, n = self.o, self.rig.n_sensors
        self._ev_forget(np.exp(-float(path.mean()) / o.evidence_mm))
        if raw is not None:
            z, H, ex, R = raw
            m = ex.size
            Hn = np.zeros((H.shape[0], n))
            Hn[:, ex] = H[:, :m]
            Ri = np.linalg.inv(R)
            RiH = Ri @ Hn
            self._ev_J += Hn.T @ RiH
            self._ev_b += RiH.T @ z
            r = z - H[:, :m] @ self.lam[ex]   # against the tracked scales: the noise, not the change
            self._ev_rss += float(r @ Ri @ r)
            self._ev_zz += float(z @ Ri @ z)
            self._ev_dof += z.size
            self._ev_mm += float(path[ex].mean())
        lam_j, V = np.linalg.eigh(self._ev_J)
        keep = lam_j > 1e-9 * max(float(lam_j[-1]), 1e-300)
        lam_j, proj = lam_j[keep], (V[:, keep].T @ self._ev_b)
        if self._ev_dof >= max(3 * (n - 1), 1):
            self._infl = self._inflation(lam_j, proj)
            self._track_f = float(np.sqrt(self._infl))
        if self._nk:
            self._fit_k(raw, path)
        if self._ev_mm < o.evidence_min_mm or not keep.any():
            return
        infl = self._infl
        self.weight = evidence_weight(proj, lam_j, infl, o.evidence_prior_sigma,
                                      o.evidence_prior_odds)
        self.evident = self.weight >= 0.5
        self.ever_evident |= self.evident

    def _inflation(self, lam_j: np.ndarray, proj: np.ndarray) -> float:
        """The noise's variance over the model's, from the first blocks on: the smaller of the
        residuals' against the tracked scales (a drift is not noise there) and against the
        constant fit (nor is a wrong rig file that the tracker has not caught up with: the
        nominal speed-case rig, 33.2 mm with the first alone, 17.7 with both), each per degree
        of freedom, at least 1. From the start, not after the evidence's minimum: the tracker
        that waited believed the model meanwhile and, on a floor twice as noisy, followed the
        noise (zig-zag seed 640: 2 % at 2 s, 1.37x OFF's ATE)."""
        tracked = self._ev_rss / self._ev_dof
        dof = self._ev_dof - lam_j.size
        const = (self._ev_zz - float(np.sum(proj**2 / lam_j))) / dof if dof > 0 else np.inf
        return max(1.0, min(tracked, const))

    def _fit_k(self, raw, path) -> None:
        """Each sensor's k less the rig file's: a constant fit of the scales, the k and the
        positions' errors to the used blocks (``raw``: the measurement against the rig file
        with k's and the positions' columns; None: nothing new), forgotten over
        ``speed_k_memory_mm`` of path. The positions are a nuisance (in a turn a position
        error looks like a speed dependence; profiled out under ``evidence_pos_sigma_mm``),
        which leaves the common k as unseen as the common scale. The estimate is the
        posterior mean and covariance under N(0, ``evidence_prior_k_sigma``^2) (the noise
        inflated by ``_infl``): little information leaves k near 0, not wild."""
        o, n = self.o, self.rig.n_sensors
        f = np.exp(-float(path.mean()) / o.speed_k_memory_mm)
        self._k_J *= f
        self._k_b *= f
        if raw is not None:
            z, H, ex, R = raw
            m = ex.size
            Hn = np.zeros((H.shape[0], 4 * n))
            for q in range(4):     # scales, k, positions x, positions y
                Hn[:, q * n + ex] = H[:, q * m:(q + 1) * m]
            RiH = np.linalg.solve(R, Hn)
            self._k_J += Hn.T @ RiH
            self._k_b += RiH.T @ z
        self._k_stale = True

    def _solve_k(self) -> None:
        """``_fit_k``'s estimate from its information (when asked: a live view, the log)."""
        o, n = self.o, self.rig.n_sensors
        self._k_stale = False
        J, b, infl = self._k_J, self._k_b, self._infl
        a, q = slice(0, 2 * n), slice(2 * n, 4 * n)
        G = np.linalg.solve(J[q, q] + np.eye(2 * n) * infl / o.evidence_pos_sigma_mm**2, J[q, a]).T
        J, b = J[a, a] - G @ J[q, a], b[a] - G @ b[q]
        prior = np.r_[np.full(n, o.evidence_prior_sigma**2), np.full(n, o.evidence_prior_k_sigma**2)]
        cov = np.linalg.inv(J / infl + np.diag(1.0 / prior))
        self._kap = (cov @ b)[n:] / infl
        self._kap_cov = cov[n:, n:]

    def _logged(self, status: int, sd: np.ndarray) -> None:
        """The block's entry in the per-block log (the report's), when kept."""
        if self._log:
            self.log_t.append(self.t_us)
            self.log_lam.append(self.lam.copy())
            self.log_sd.append(sd * np.sqrt(self._infl))   # as reported: the noise as seen
            self.log_status.append(status)
            if self._nk:
                self.log_k.append(self.kap_rel)
                self.log_sd_k.append(self._sd_k())

    def _counted(self, status: int, limited: np.ndarray) -> int:
        """An update's verdict counted (``limited``: the C update's rate-bound flags)."""
        if status == USED:
            self.used += 1
            self._limited = limited.view(bool)
        elif status == REJECTED:
            self.rejected += 1
        return status

    def _block_c(self, u, avail, quality, t_us, raw, path_py) -> bool:
        """``_block`` in C (``_kernel.selfcal_block``) when every sensor takes part and no
        quality step opens a surface event (no event pending either): the same arithmetic;
        False when it is not such a block (nothing has been changed)."""
        n, o = self.rig.n_sensors, self.o
        if self._full is None:     # (below 3 sensors no update is possible: no basis)
            idx = np.arange(n, dtype=np.int64)
            self._full = ((self._null_basis(idx), chi2_gate(2 * n - 3, o.gate_sigma)) if n >= 3
                          else (np.empty(0), 0.0))
        null, gate = self._full
        limited, path = np.zeros(n, np.uint8), np.empty(n)
        sd, applied = np.empty(n), np.empty(n)
        quant, jitter, rel, model_rel = self._tracker_noise()
        status = _c.kernel.selfcal_block(
            np.ascontiguousarray(u, float), np.ascontiguousarray(avail, bool).view(np.uint8),
            None if quality is None else np.ascontiguousarray(quality, float), self.x, self.P,
            self._q_ref, null, self._counts_per_mm, limited, path, sd, applied,
            o.rw_sigma_per_sqrt_m**2, o.rate_rw_per_m_sqrt_m**2, o.quality_step,
            float(o.quality_tau_blocks), o.apply_sigma, quant, jitter, rel, model_rel,
            o.min_travel_mm, gate, o.max_rate_per_mm)
        if status < 0:
            return False
        self.t_us = int(t_us[-1])
        status = self._counted(status, limited)
        self._finish_block(status, sd, raw if status == USED else None, path_py)
        return True

    def smoothed(self) -> tuple[np.ndarray, np.ndarray]:
        """Batch only (``history=True``): per block, the log scales and their relative sd given
        the *whole* run (Rauch-Tung-Striebel over the forward pass): a drift is known from its
        start, where the causal filter needs a few seconds to see it."""
        h = self._history
        K, n = len(h["x_f"]), self.rig.n_sensors
        if K == 0:
            return np.zeros((0, n)), np.zeros((0, n))
        xs, Ps = [h["x_f"][-1]], [h["P_f"][-1]]
        for k in range(K - 2, -1, -1):
            Fm = self._transition(h["path"][k + 1])
            C = np.linalg.solve(h["P_p"][k + 1].T, (h["P_f"][k] @ Fm.T).T).T
            xs.insert(0, h["x_f"][k] + C @ (xs[0] - h["x_p"][k + 1]))
            Ps.insert(0, h["P_f"][k] + C @ (Ps[0] - h["P_p"][k + 1]) @ C.T)
        lam = np.array(xs)[:, :n]
        for k in range(K):
            lam[k] -= lam[k][nearest_median(lam[k])].mean()
        pi = np.eye(n) - 1.0 / n
        sd = np.sqrt(np.clip(np.array([np.diagonal(pi @ P[:n, :n] @ pi) for P in Ps]), 0.0, None))
        return lam, sd

    def _tracker_noise(self) -> tuple:
        """(quant, jitter, rel, model_rel) as the tracking filter weighs a block: the noise
        model's sds times the square root of the inflation the evidence fit measured (a floor
        noisier than the model: a filter that believed the model would follow the noise)."""
        f = self._track_f
        quant, jitter, rel = self._noise
        return quant * f, jitter * f, rel * f, self.o.model_rel_sigma * f

    def _whitening_sd(self, U, mag, sensors, f: float = 1.0):
        """(n,) sd in mm of each block sum per axis, from the estimator's noise model (its
        sds times ``f``); ``mag`` (rows, n): each read's motion of the block's sensors, mm."""
        quant, jitter, rel = self._noise
        k = self.rig.counts_per_mm[sensors]
        moving = np.count_nonzero(mag > 0, axis=0)
        var_counts = quant**2 + moving * jitter**2 + rel**2 * np.sum((mag * k) ** 2, axis=0)
        var = var_counts / k**2 + (self.o.model_rel_sigma * np.linalg.norm(U[sensors], axis=1)) ** 2
        return np.sqrt(var) * f

    def _update(self, U, mag, sensors, path) -> int:
        if _c.kernel is not None:
            return self._update_c(U, mag, sensors, path)
        meas = self._measurement(U, mag, sensors, self._track_f)
        if meas is None:
            return NO_UPDATE
        return self._kalman(*meas, path)

    def _update_c(self, U, mag, sensors, path) -> int:
        """``_measurement`` and ``_kalman`` in C (``_kernel.selfcal_update``), the same
        arithmetic on ``x`` and ``P`` in place."""
        idx = np.flatnonzero(sensors).astype(np.int64)
        quant, jitter, rel, model_rel = self._tracker_noise()
        limited = np.zeros(self.rig.n_sensors, np.uint8)
        status = _c.kernel.selfcal_update(
            self.x, self.P, np.ascontiguousarray(U, float), np.ascontiguousarray(mag, float),
            idx, self._null_basis(idx), self._counts_per_mm,
            np.ascontiguousarray(path, float), limited, quant, jitter, rel,
            model_rel, self.o.min_travel_mm,
            chi2_gate(2 * idx.size - 3, self.o.gate_sigma), self.o.max_rate_per_mm)
        return self._counted(status, limited)

    def _null_basis(self, idx: np.ndarray) -> np.ndarray:
        """(2m, 2m-3) orthonormal basis of what the rigid-body model of sensors ``idx`` cannot
        produce (the orthogonal complement of its columns); cached per set of sensors."""
        key = tuple(idx.tolist())
        if key not in self._null:
            pos = self.rig.positions_mm[idx] - self.rig.positions_mm[idx].mean(axis=0)
            self._null[key] = np.ascontiguousarray(
                np.linalg.qr(rigid_matrix(pos), mode="complete")[0][:, 3:])
        return self._null[key]

    def _block_turn(self, U: np.ndarray, sensors: np.ndarray) -> float:
        """The block's turn in rad: the rigid-body fit of its sums ``U`` (N, 2) mm."""
        idx = np.flatnonzero(sensors)
        pos = self.rig.positions_mm[idx] - self.rig.positions_mm[idx].mean(axis=0)
        return float(np.linalg.lstsq(rigid_matrix(pos), U[idx].reshape(-1), rcond=None)[0][2])

    def _measurement(self, U, mag, sensors, f: float = 1.0, W=None, turn=None):
        """The block's residual with the twist eliminated: (z, H, excited sensor indices, R),
        or None when fewer than two sensors moved (nothing relative to observe). ``W`` (N, 2):
        the sums of each read's motion times its floor speed (m/s), when k is tracked: a k
        error ``kap`` changes sensor i's sum by ``-kap_i W_i``, so H gets those columns after
        the scales' (whole, not zero-mean: a common k is seen where the sensors move at
        different speeds, in a turn). ``turn`` (rad, the block's): then each sensor's position
        error (x, y) too, whose effect in a turn looks like a speed dependence (the evidence
        profiles them out).

        With ``sd`` each sum's noise, the twist is eliminated by projecting onto a basis of
        the complement of the rigid-body model's columns. For the whitened model (rows
        divided by ``sd``) that complement is ``diag(sd) N`` for the unwhitened model's ``N``
        (fixed per set of sensors), so ``z = N^T U`` with noise covariance
        ``R = N^T diag(sd^2) N``: a basis that is not orthonormal in the whitened metric,
        which changes nothing in the Kalman update (an invertible map of the measurement) and
        saves a QR factorisation per block."""
        idx = np.flatnonzero(sensors)
        sd = self._whitening_sd(U, mag, sensors, f)
        m = len(idx)
        N = self._null_basis(idx)
        Ui = U[idx]
        excited = np.linalg.norm(Ui, axis=1) >= self.o.min_travel_mm
        if excited.sum() < 2:
            return None
        ex = idx[excited]
        cols = [Ui] if W is None else [Ui, -np.asarray(W)[idx]]
        if turn is not None:    # a position error dp moves a sum by turn x dp
            cols += [np.tile([0.0, turn], (m, 1)), np.tile([-turn, 0.0], (m, 1))]
        A = np.zeros((2 * m, ex.size * len(cols)))
        for q, X in enumerate(cols):
            for c, j in enumerate(np.flatnonzero(excited)):
                A[2 * j:2 * j + 2, q * ex.size + c] = X[j]
        # zero-mean scale changes: the common scale is not seen. A common k is, where the
        # sensors move at different speeds (a turn), so k's columns are kept whole
        A[:, :ex.size] = A[:, :ex.size] @ (np.eye(ex.size) - 1.0 / ex.size)
        return N.T @ Ui.reshape(-1), N.T @ A, ex, (N.T * np.repeat(sd**2, 2)) @ N

    def _kalman(self, z, H, ex, R, path) -> int:
        """Innovation test, rate-bounded update of the excited sensors, common level re-pinned."""
        n, nx = self.rig.n_sensors, self.x.size
        cols = np.concatenate([ex, n + ex])  # the excited sensors' scales and rates
        Hf = np.zeros((H.shape[0], nx))
        Hf[:, ex] = H
        Pe = self.P[cols][:, cols]
        He = Hf[:, cols]
        Sinv = np.linalg.inv(He @ Pe @ He.T + R)
        if float(z @ Sinv @ z) > chi2_gate(H.shape[0], self.o.gate_sigma):
            self.rejected += 1
            return REJECTED
        K = np.zeros((nx, H.shape[0]))
        K[cols] = Pe @ He.T @ Sinv  # only the excited sensors change
        step = K @ z
        lim = self.o.max_rate_per_mm * path
        self._limited = np.abs(step[:n]) > lim
        # bounded adaptation: scale the sensor's gain rows down to the step it may take; the
        # Joseph form below is the exact covariance for the gain actually used, so a clipped
        # step leaves the scale uncertain for the next blocks instead of falsely settled
        f = np.ones(n)
        f[self._limited] = lim[self._limited] / np.abs(step[:n][self._limited])
        K *= np.concatenate([f, f])[:, None]
        self.x += K @ z
        ikh = np.eye(nx) - K @ Hf
        self.P = ikh @ self.P @ ikh.T + K @ R @ K.T
        if ex.size >= 3:
            near = ex[nearest_median(self.x[ex])]
            self.x[ex] -= self.x[near].mean()
            self.x[n + ex] -= self.x[n + near].mean()
        self.used += 1
        return USED

    def _quality(self, quality, avail, t_us, sensors) -> None:
        """Block mean IMAGE_QUALITY per sensor against a slow reference; a step opens the
        sensor's scale (``surface_sigma``) and starts a pending surface event. NaN: unknown
        (a part of the block fed without quality); a sensor with none known sits it out."""
        avail = avail & ~np.isnan(quality)
        sensors = sensors & avail.any(axis=0)
        quality = np.where(avail, quality, 0.0)
        qmean = np.sum(quality, axis=0) / np.maximum(avail.sum(axis=0), 1)
        ref = self._q_ref
        first = sensors & np.isnan(ref)
        ref[first] = qmean[first]
        calm = sensors & ~first & (np.abs(qmean - ref) <= self.o.quality_step)
        ref[calm] += (qmean[calm] - ref[calm]) / self.o.quality_tau_blocks
        for i in np.flatnonzero(sensors & ~first & ~calm):  # a step: a surface boundary
            q = np.asarray(quality[avail[:, i], i], float)
            qm = float(qmean[i])
            far = np.flatnonzero(np.abs(q - ref[i]) > self.o.quality_step / 2)
            t0 = int(t_us[avail[:, i]][far[0]]) if far.size else int(t_us[0])
            self.P[i, i] += self.o.surface_sigma**2
            self._ev_forget(0.0)   # a new surface: the evidence starts again from here
            self._pending[i] = dict(t_us=t0, q0=float(ref[i]), q1=qm, lam0=float(self.lam[i]),
                                    path=0.0)
            ref[i] = qm

    def _settle(self, path, sd: np.ndarray) -> None:
        """A pending surface event is reported once the sensor's scale is known again (sd back
        below ``settle_sigma``) and has stopped moving (less than a quarter of that since the
        previous block), or after ``settle_mm`` of its path. ``sd``: ``_sd()`` now."""
        for i, p in list(self._pending.items()):
            p["path"] += path[i]
            still = abs(self.lam[i] - p.get("last", np.inf)) <= self.o.settle_sigma / 4
            p["last"] = float(self.lam[i])
            settled = sd[i] <= self.o.settle_sigma and still and not self._limited[i]
            if settled or p["path"] >= self.o.settle_mm:
                ev = SurfaceEvent(sensor=i, t_us=p["t_us"], reported_t_us=self.t_us,
                                  path_mm=p["path"], quality_before=p["q0"], quality_after=p["q1"],
                                  scale_change=float(np.exp(self.lam[i] - p["lam0"]) - 1.0),
                                  sigma=float(sd[i]))
                self.events.append(ev)
                self._new_events.append(ev)
                del self._pending[i]


def _block_quality(parts, avail_parts):
    """A block's quality from the parts it was fed in: None when no part had any, NaN in the
    reads of a part without (so the block does not depend on how the reads were chunked)."""
    if all(q is None for q in parts):
        return None
    return np.concatenate([np.full(a.shape, np.nan) if q is None else q
                           for q, a in zip(parts, avail_parts)])


def read_speeds_m_s(u_mm: np.ndarray, avail: np.ndarray, t_us: np.ndarray,
                    prev_t_us: int | None) -> np.ndarray:
    """(F, N) each sensor's floor speed over each read, m/s: its motion ``u_mm`` (F, N, 2)
    over the read's interval (from ``prev_t_us`` for the first; none, or not available: 0)."""
    t = np.asarray(t_us, np.int64)
    if t.size == 0:
        return np.zeros(avail.shape)
    dt = np.diff(t, prepend=t[0] if prev_t_us is None else prev_t_us).astype(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.sqrt(np.sum(u_mm**2, axis=2)) * 1e3 / dt[:, None]
    return np.where(avail & (dt[:, None] > 0) & np.isfinite(v), v, 0.0)


def _speed_sums(u_rows: np.ndarray, v_rows: np.ndarray) -> np.ndarray:
    """(N, 2) sum over the rows of each read's motion times its speed (``_measurement``'s W)."""
    return np.sum(u_rows * v_rows[..., None], axis=0)


def apply(sc: SelfCal, mode, u_mm: np.ndarray, usable: np.ndarray, quality, t_us) -> np.ndarray:
    """Feed the filter one batch of reads; returns ``u_mm`` as the pose should use it (corrected
    by the scales applied at each read in ON mode, unchanged in TRACK mode)."""
    from .types import SelfCalMode

    lam = sc.feed(u_mm, usable, None if quality is None else np.asarray(quality, float),
                  np.asarray(t_us, np.int64))
    on = mode is SelfCalMode.ON or SelfCalMode(mode) is SelfCalMode.ON
    if on and lam.any():   # (no scale applied yet: as read)
        return u_mm * np.exp(-lam)[..., None]
    return u_mm


def _smoothed_event(ev: SurfaceEvent, t_us: np.ndarray, lam: np.ndarray, sd: np.ndarray):
    """A surface event's scale change from the smoothed estimates on either side of it."""
    before = max(int(np.searchsorted(t_us, ev.t_us)) - 1, 0)
    after = min(int(np.searchsorted(t_us, ev.reported_t_us)), t_us.size - 1)
    i = ev.sensor
    return dataclasses.replace(ev, scale_change=float(np.exp(lam[after, i] - lam[before, i]) - 1.0),
                               sigma=float(sd[after, i]))


def apply_batch(rig: Rig, options: EstimatorOptions, u_mm: np.ndarray, usable: np.ndarray,
                quality, t_us) -> tuple[np.ndarray, SelfCalReport]:
    """The batch path: the forward filter, then (``smooth``) the smoother; each read's motion
    corrected by its block's estimate where that is significant (ON), and the report."""
    from .types import SelfCalMode

    o = options.self_cal_options
    sc = SelfCal(rig, options, history=o.smooth)
    u_causal = apply(sc, options.self_cal, u_mm, usable, quality, t_us)
    if not o.smooth:
        return u_causal, sc.report(SelfCalMode(options.self_cal) is SelfCalMode.ON)
    lam, sd = sc.smoothed()
    on = SelfCalMode(options.self_cal) is SelfCalMode.ON
    sc.events = [_smoothed_event(ev, np.asarray(sc.log_t), lam, sd) for ev in sc.events]
    if on and lam.shape[0] and sc.ever_evident:   # the whole run's smoothed estimates
        use = np.where(np.abs(lam) > o.apply_sigma * sd, lam, 0.0)
        block = np.minimum(np.arange(u_mm.shape[0]) // o.block_reads, lam.shape[0] - 1)
        g = use[block]
        if o.track_speed_k:   # the k in use over each block, as the forward pass had it
            g = g - np.asarray(sc.log_applied_k)[block] * read_speeds_m_s(u_mm, usable, t_us, None)
        u_mm = u_mm * np.exp(-g)[..., None]
    return u_mm, sc.report(on, smoothed=(lam, sd))
