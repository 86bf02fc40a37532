"""Calibration of each sensor's scale, mount angle and position (numpy only).

Runs: *straight* pushes of known length along body x, and *spins* of known angle about the base
origin. For one sensor, with ``v`` its total counts over a run after the (known) flip, written
as a complex number, and ``z = k e^{-i angle}`` (k = counts per mm):

    straight of length L:      v = z L                (the sensor moved L along body x)
    spin of angle Theta:       v = z i Theta p         (p = x + i y, its position)

so with ``w = z p`` both are *linear*: ``z`` from the straights and ``w`` from the spins by
complex least squares over all runs; then ``scale = |z| 25.4 / cpi``, ``angle = -arg z`` and
``p = w / z``. Residuals are reported per sensor and run. At least one straight run is needed
for scale and angle, and one spin run for the positions; samples flagged not-ok make a run
unusable for that sensor.

``check_runs`` and ``check_flips`` are the sanity checks a user's runs get before a rig is
written (``calibrate_checked`` does all three): they use the nominal rig's geometry, which
``calibrate`` itself ignores, to catch runs given as the wrong kind, spin signs and pushes
the wrong way, ``flip_y`` values the data contradict, and run sets without redundancy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .estimator import estimate
from .rig import MM_PER_INCH, Rig, counts_to_body_mm, floor_speed_m_s, speed_corrected
from .se2 import wrap_angle
from .types import EstimatorOptions, Reads


class CalibrationError(ValueError):
    """The runs cannot determine a parameter (missing run kind, a sensor never usable...)."""


class RunContradiction(CalibrationError):
    """A run's counts contradict what it was given as: ``finding`` says what the counts show,
    ``fix`` what to change on the command line (guided calibration asks for the run again)."""

    def __init__(self, finding: str, fix: str):
        super().__init__(f"{finding}: {fix}")
        self.finding, self.fix = finding, fix


@dataclass(frozen=True)
class Run:
    kind: str  # "straight" or "spin"
    amount: float  # length_mm for straight, angle_rad for spin
    dx_counts: np.ndarray  # (F, N)
    dy_counts: np.ndarray
    ok: np.ndarray | None = None  # (F, N)
    label: str = ""
    t_us: np.ndarray | None = None  # (F,) device time of each read (for ``end_error``)
    gz_raw: np.ndarray | None = None  # (F,) the gyro's raw z sums per read (None: no gyro)
    gyro_ok: np.ndarray | None = None  # (F,) bool


@dataclass(frozen=True)
class GyroScaleFit:
    """The gyro's scale fitted from the spins (``fit_gyro_scale``)."""

    scale: float  # the gyro reads this times the true rate (the rig file's [imu] scale)
    scale_sd: float
    bias_dps: float  # the zero-rate offset taken out (from the reads the mice saw still)
    spins: int  # spins used
    residual_deg: tuple  # per spin used: measured - fitted turn


def fit_gyro_scale(imu, runs: list, still_s_min: float = 0.2, still_ms: float = 20.0,
                   noise_density_dps_per_sqrt_hz: float = 0.005) -> "GyroScaleFit | None":
    """The gyro's scale from the spins of known angle (issue 25): each spin's gyro turn is
    ``scale * Theta + bias * T``; the bias from the reads in which every mouse read 0 (the
    robot still, before and after each run: at least ``still_s_min`` of them), else fitted
    with the scale when the spins' turns and durations tell them apart (spins both ways).
    None when no spin carries a valid gyro. The sd from the gyro's angle random walk and the
    bias's sd (or the spins' residuals, whichever is larger)."""
    spins = [r for r in runs if r.kind == "spin" and r.gz_raw is not None and r.t_us is not None
             and (r.gyro_ok is None or np.all(r.gyro_ok[1:]))]
    if not spins:
        return None
    per_lsb_deg = imu.sign / (imu.tick_hz * imu.lsb_per_dps)     # scale 1
    g, theta, dur = [], [], []
    still_g = still_t = 0.0
    for r in spins:
        gz = np.asarray(r.gz_raw, float)
        t = np.asarray(r.t_us, np.int64)
        dt = np.diff(t, prepend=t[0]) * 1e-6
        ok = np.ones(np.shape(r.dx_counts), bool) if r.ok is None else np.asarray(r.ok, bool)
        moved = np.any(ok & ((np.asarray(r.dx_counts) != 0) | (np.asarray(r.dy_counts) != 0)), axis=1)
        # still: no mouse moved for still_ms (a slow ramp also reads 0 now and then)
        last = np.maximum.accumulate(np.where(moved, t, t[0]))
        still = ~moved & (t - last >= still_ms * 1000)
        still[0] = False
        still_g += float(gz[still].sum()) * per_lsb_deg
        still_t += float(dt[still].sum())
        g.append(float(gz.sum()) * per_lsb_deg)
        theta.append(math.degrees(r.amount))
        dur.append(float(dt.sum()))
    g, theta, dur = np.array(g), np.array(theta), np.array(dur)
    nd = noise_density_dps_per_sqrt_hz
    if still_t >= still_s_min:
        bias = still_g / still_t
        bias_sd = nd / math.sqrt(still_t)
        scale = float(np.sum((g - bias * dur) * theta) / np.sum(theta * theta))
    else:
        A = np.column_stack([theta, dur])
        if len(spins) < 2 or np.linalg.cond(A) > 1e6:
            return None
        (scale, bias), *_ = np.linalg.lstsq(A, g, rcond=None)
        bias_sd = nd / math.sqrt(max(float(dur.sum()), 1e-9))
    res = g - scale * theta - bias * dur
    noise = math.sqrt(float(np.sum(nd * nd * dur + (bias_sd * dur) ** 2)))
    spread = float(np.sqrt(np.mean(res * res))) if len(spins) > 1 else 0.0
    sd = max(noise, spread) / math.sqrt(float(np.sum(theta * theta)))
    return GyroScaleFit(scale=float(scale), scale_sd=float(sd), bias_dps=float(bias),
                        spins=len(spins), residual_deg=tuple(float(x) for x in res))


@dataclass(frozen=True)
class Calibration:
    rig: Rig
    residual_counts: np.ndarray  # (runs, N) norm of each run's residual, nan: run unusable
    residual_rel: np.ndarray  # (runs, N) residual / measured counts
    labels: tuple[str, ...]


def _flipped_total(rig: Rig, run: Run) -> tuple[np.ndarray, np.ndarray]:
    dx = np.asarray(run.dx_counts, float)
    dy = np.asarray(run.dy_counts, float)
    if dx.ndim != 2 or dx.shape[1] != rig.n_sensors or dy.shape != dx.shape:
        raise CalibrationError(f"run {run.label or run.kind}: counts do not match the rig's {rig.n_sensors} sensors")
    ok = np.ones(dx.shape, bool) if run.ok is None else np.asarray(run.ok, bool)
    usable = ok.all(axis=0)
    fy = np.where(rig.flip_y, -1.0, 1.0)
    v = dx.sum(axis=0) + 1j * fy * dy.sum(axis=0)
    return v, usable


def calibrate(nominal: Rig, runs: list[Run]) -> Calibration:
    """Least-squares scale, angle and position of every sensor (flip and cpi from ``nominal``)."""
    straights = [r for r in runs if r.kind == "straight"]
    spins = [r for r in runs if r.kind == "spin"]
    if not straights:
        raise CalibrationError("no straight run: scale and mount angle cannot be determined (give --straight RUN:LENGTH_MM)")
    if not spins:
        raise CalibrationError("no spin run: sensor positions cannot be determined (give --spin RUN:TURNS)")
    for r in runs:
        if not (math.isfinite(r.amount) and r.amount != 0):
            raise CalibrationError(f"run {r.label or r.kind}: its length/angle must be non-zero")
    N = nominal.n_sensors
    tot = [_flipped_total(nominal, r) for r in runs]
    z = np.zeros(N, complex)
    w = np.zeros(N, complex)
    for i in range(N):
        num = den = 0.0
        for r, (v, us) in zip(runs, tot):
            if r.kind == "straight" and us[i]:
                num = num + r.amount * v[i]
                den += r.amount**2
        if den == 0:
            raise CalibrationError(f"sensor {i}: not-ok in every straight run, its scale and angle cannot be determined")
        z[i] = num / den
        if abs(z[i]) * max(abs(r.amount) for r in straights) < 10:
            raise CalibrationError(f"sensor {i}: (almost) no counts in the straight runs: frozen or unplugged?")
        num = den = 0.0
        for r, (v, us) in zip(runs, tot):
            if r.kind == "spin" and us[i]:
                a = 1j * r.amount
                num = num + np.conj(a) * v[i]
                den += abs(a) ** 2
        if den == 0:
            raise CalibrationError(f"sensor {i}: not-ok in every spin run, its position cannot be determined")
        w[i] = num / den
    p = w / z
    rig = nominal.replace(
        positions_mm=np.column_stack([p.real, p.imag]),
        angles_rad=np.array([-np.angle(zi) for zi in z]),
        scale=np.abs(z) * MM_PER_INCH / nominal.cpi,
    )
    res = np.full((len(runs), N), np.nan)
    rel = np.full((len(runs), N), np.nan)
    for k, (r, (v, us)) in enumerate(zip(runs, tot)):
        pred = z * r.amount if r.kind == "straight" else 1j * r.amount * w
        e = np.abs(v - pred)
        res[k] = np.where(us, e, np.nan)
        rel[k] = np.where(us, e / np.maximum(np.abs(v), 1.0), np.nan)
    return Calibration(rig=rig, residual_counts=res, residual_rel=rel,
                       labels=tuple(r.label or r.kind for r in runs))


# A run is of the other kind than its flag says when that kind's model fits it this much better.
KIND_DOMINANCE = 2.0
# A stated length or angle this far from what the nominal rig makes of the counts is flagged.
AMOUNT_RATIO_WARN = 1.25
# A sensor's calibrated mount "matches" the nominal within these (scaled errors below 1).
FLIP_ANGLE_TOL_RAD = math.radians(10.0)
FLIP_POSITION_TOL_MM = 10.0


@dataclass(frozen=True)
class RunFit:
    """What the nominal rig makes of a run's total counts under each kind of run: the best push
    along body x and the best spin about the base origin, each with how far the sensors' motion
    is from it (rms over the sensors, mm).

    Two one-parameter models, not one free rigid motion: with sensors close together far from
    the origin a spin moves them all alike, so a free fit trades rotation for translation and
    can call a spin a push backwards. Each model predicts the *direction* every sensor moves
    (along x for a push, across its position for a spin); the one that fits is the kind."""

    push_mm: float
    push_misfit_mm: float
    spin_rad: float
    spin_misfit_mm: float

    def best_misfit_mm(self) -> float:
        return min(self.push_misfit_mm, self.spin_misfit_mm)

    def kinds_alike(self) -> bool:
        """Neither kind fits clearly better: the sensors sit where a spin moves them all
        along x (close together on the y axis), so the counts cannot tell the kinds apart."""
        return (self.spin_misfit_mm < KIND_DOMINANCE * self.push_misfit_mm and
                self.push_misfit_mm < KIND_DOMINANCE * self.spin_misfit_mm)


def _fit_kinds(u: np.ndarray, p: np.ndarray) -> RunFit:
    """Least squares ``u_i = (s, 0)`` and ``u_i = theta J p_i`` over the sensors given."""
    s = float(np.mean(u[:, 0]))
    push_res = u - np.array([s, 0.0])
    jp = np.column_stack([-p[:, 1], p[:, 0]])
    theta = float(np.sum(u * jp) / max(float(np.sum(jp**2)), 1e-9))
    spin_res = u - theta * jp
    rms = lambda e: float(np.sqrt(np.mean(np.sum(e**2, axis=1))))  # noqa: E731
    return RunFit(push_mm=s, push_misfit_mm=rms(push_res), spin_rad=theta, spin_misfit_mm=rms(spin_res))


def fit_run(nominal: Rig, run: Run) -> RunFit | None:
    """A run's total counts as a push and as a spin, by the nominal rig; None with fewer than
    two usable sensors. With three or more, the best fit that leaves one sensor out is taken
    when it fits much better, so one sensor with a wrong nominal mount does not decide the kind."""
    ok = np.ones(np.shape(run.dx_counts), bool) if run.ok is None else np.asarray(run.ok, bool)
    use = np.flatnonzero(ok.all(axis=0))
    if len(use) < 2:
        return None
    dx = np.asarray(run.dx_counts, float).sum(axis=0)
    dy = np.asarray(run.dy_counts, float).sum(axis=0)
    u = counts_to_body_mm(nominal, dx[None], dy[None])[0]
    p = nominal.positions_mm
    best = _fit_kinds(u[use], p[use])
    if len(use) >= 3:
        for k in range(len(use)):
            sub = np.delete(use, k)
            f = _fit_kinds(u[sub], p[sub])
            if f.best_misfit_mm() < 0.5 * best.best_misfit_mm():
                best = f
    return best


def _alike_note(m: RunFit) -> str:
    if not m.kinds_alike():
        return ""
    return (f"; or is it the other kind? with this rig's sensors the counts fit a push "
            f"({m.push_misfit_mm:.0f} mm rms off) and a spin ({m.spin_misfit_mm:.0f} mm) alike")


def _turns(rad: float) -> str:
    return f"{rad / (2 * math.pi):+.2f} turns"


def check_runs(nominal: Rig, runs: list[Run]) -> list[str]:
    """Each run against its stated kind and amount (via the nominal rig); raises
    ``CalibrationError`` on a contradiction, returns warnings (amounts off, no redundancy)."""
    warnings = [w for r in runs for w in check_run(nominal, r)]
    return warnings + _redundancy(nominal, runs)


def check_run(nominal: Rig, r: Run, given: str | None = None) -> list[str]:
    """One run against its stated kind and sign (``CalibrationError``), and its amount (a
    warning: the nominal scale may be off). Guided calibration checks each run as it comes
    (``given``: how the messages say what the run was meant to be, default the flag)."""
    given = given or f"given as --{r.kind}"
    m = fit_run(nominal, r)
    if m is None:
        return []
    name = r.label or r.kind
    as_push = f"a push of {m.push_mm:.0f} mm along x ({m.push_misfit_mm:.0f} mm rms off)"
    as_spin = f"a spin of {_turns(m.spin_rad)} ({m.spin_misfit_mm:.0f} mm rms off)"
    # per kind: misfit, amount found, what the counts say, its name, its flag
    push = (m.push_misfit_mm, m.push_mm, as_push, "a straight push", f"--straight {name}:LENGTH_MM")
    spin = (m.spin_misfit_mm, m.spin_rad, as_spin, "a spin", f"--spin {name}:TURNS")
    (misfit, found, said, _, _), (other_misfit, _, other_said, other, other_flag) = \
        (push, spin) if r.kind == "straight" else (spin, push)
    if KIND_DOMINANCE * other_misfit < misfit:
        raise RunContradiction(f"{name} looks like {other}, {given}: the counts fit {other_said} "
                               f"better than {said}", f"give it as {other_flag}")
    if found * r.amount < 0 and r.kind == "straight":
        raise RunContradiction(
            f"{name}: the counts say the robot went {'backwards' if r.amount > 0 else 'forwards'} "
            f"({as_push}) but LENGTH_MM is {r.amount:g}",
            f"give {-r.amount:g}, or check the rig's angle_deg values (180 deg off?)" + _alike_note(m))
    if found * r.amount < 0:
        raise RunContradiction(
            f"{name}: the counts say the robot turned {_turns(m.spin_rad)} but TURNS says "
            f"{_turns(r.amount)} (positive is counter-clockwise seen from above)",
            f"give {-r.amount / (2 * math.pi):g}" + _alike_note(m))
    ratio = abs(found) / abs(r.amount)
    if not 1 / AMOUNT_RATIO_WARN <= ratio <= AMOUNT_RATIO_WARN:
        return [f"{name}: the nominal rig makes {said} of it, {ratio:.2f}x what you "
                "stated: check the stated length/turns" + _alike_note(m)]
    return []


def _redundancy(nominal: Rig, runs: list[Run]) -> list[str]:
    """A kind with one usable run per sensor fits it exactly: its residuals read 0."""
    out = []
    every = []
    for kind, what in (("straight", "scale and angle"), ("spin", "position")):
        usable = np.zeros(nominal.n_sensors, int)
        for r in runs:
            if r.kind == kind:
                ok = np.ones(np.shape(r.dx_counts), bool) if r.ok is None else np.asarray(r.ok, bool)
                usable += ok.all(axis=0)
        single = np.flatnonzero(usable == 1)
        every.append(len(single) == nominal.n_sensors)
        if len(single):
            who = "every sensor" if len(single) == nominal.n_sensors else \
                "sensor " + ", ".join(str(i) for i in single)
            out.append(f"one {kind} run for {who}: it determines the {what} exactly, so its "
                       f"residual reads 0; add a second {kind} run to see the residual")
    if all(every):
        return ["one straight and one spin run determine the rig exactly (the residuals read 0); "
                "add a second of each to see the residual"]
    return out


def _mount_error(nominal: Rig, i: int, angle: float, pos: np.ndarray) -> float:
    da = abs(float(wrap_angle(angle - nominal.angles_rad[i]))) / FLIP_ANGLE_TOL_RAD
    dp = float(np.hypot(*(pos - nominal.positions_mm[i]))) / FLIP_POSITION_TOL_MM
    return max(da, dp)


def check_flips(nominal: Rig, cal: Calibration) -> None:
    """Raise ``CalibrationError`` for a sensor whose nominal ``flip_y`` the data contradict.

    Straights along x and spins cannot see a mirror on their own: with flip_y wrong the fit is
    just as exact, at angle -a and position (-x, y). The nominal mount tells them apart: if the
    mirrored solution matches it and the one found does not, the flag is wrong."""
    wrong = _wrong_flips(nominal, cal)
    if wrong:
        raise CalibrationError(wrong[0][1])


def _wrong_flips(nominal: Rig, cal: Calibration) -> list[tuple[int, str]]:
    """(sensor, message) for each sensor whose nominal ``flip_y`` the data contradict."""
    rig, out = cal.rig, []
    for i in range(rig.n_sensors):
        angle, pos = rig.angles_rad[i], rig.positions_mm[i]
        found = _mount_error(nominal, i, angle, pos)
        mirrored = _mount_error(nominal, i, -angle, np.array([-pos[0], pos[1]]))
        if found > 1.0 and mirrored < 1.0 and mirrored < found / 3:
            flag = bool(nominal.flip_y[i])
            out.append((i, f"sensor {i}: flip_y = {str(flag).lower()} contradicts the data: with it "
                        f"the runs put the sensor at {math.degrees(angle):.1f} deg, ({pos[0]:.1f}, "
                        f"{pos[1]:.1f}) mm, far from the nominal mount; with flip_y = "
                        f"{str(not flag).lower()} they match it: fix flip_y in the rig file (or "
                        "make one with `mousepose rig new`)"))
    return out


def calibrate_checked(nominal: Rig, runs: list[Run]) -> tuple[Calibration, list[str]]:
    """``check_runs``, ``calibrate``, ``check_flips``: a calibration and its warnings, or one
    ``CalibrationError`` saying what is wrong with the runs."""
    try:
        warnings = check_runs(nominal, runs)
    except CalibrationError as kind_error:
        # a wrong flip_y in the nominal rig bends what check_runs sees of each run's net
        # motion: when the data name flips and the runs pass once they are fixed, the flips
        # are the cause; say that instead
        try:
            wrong = _wrong_flips(nominal, calibrate(nominal, runs))
            if wrong:
                flips = nominal.flip_y.copy()
                flips[[i for i, _ in wrong]] ^= True
                check_runs(nominal.replace(flip_y=flips), runs)
        except CalibrationError:
            raise kind_error from None
        if wrong:
            raise CalibrationError(wrong[0][1]) from None
        raise
    cal = calibrate(nominal, runs)
    check_flips(nominal, cal)
    return cal, warnings


def end_error(rig: Rig, run: Run) -> tuple[float, float]:
    """How far from where it should the estimator with ``rig`` ends ``run`` (a push ends its
    length ahead, a spin where it began turned by its angle): (position mm, yaw deg). The
    before/after figure of a calibration: the runs under the nominal and the calibrated rig."""
    f = np.shape(run.dx_counts)[0]
    t = np.arange(f, dtype=np.int64) * 1000 if run.t_us is None else np.asarray(run.t_us)
    est = estimate(rig, Reads(t_us=t, dx_counts=np.asarray(run.dx_counts), dy_counts=np.asarray(run.dy_counts),
                              ok=None if run.ok is None else np.asarray(run.ok)), EstimatorOptions())
    want_xy = np.array([run.amount, 0.0]) if run.kind == "straight" else np.zeros(2)
    want_yaw = 0.0 if run.kind == "straight" else run.amount
    xy, yaw = est.xy_mm[-1], float(est.yaw_rad[-1])
    return float(np.hypot(*(xy - want_xy))), math.degrees(yaw - want_yaw)


# The runs leave k unobservable when their speeds differ by less than this factor (all at one
# speed: k and the scale trade off exactly) or when its sd would exceed K_SD_MAX per m/s.
SPEED_SPREAD_MIN = 1.3
K_SD_MAX = 0.02
K_GRID = np.linspace(-0.3, 0.3, 25)   # per m/s: the search before the parabolic refinement


def _fit_k(nominal: Rig, runs: list[Run], scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) k and its sd per sensor: the grid's best, a parabola through it and its neighbours
    (the residual is quadratic in k near its minimum), the sd from that curvature."""
    n = nominal.n_sensors
    ssr = np.array([_ssr(nominal, runs, np.full(n, g), scale) for g in K_GRID])   # (G, N)
    k, sd = np.zeros(n), np.full(n, np.inf)
    h = K_GRID[1] - K_GRID[0]
    dof = 2 * len(runs) - 4 - 1
    for i in range(n):
        g = int(np.clip(np.argmin(ssr[:, i]), 1, K_GRID.size - 2))
        a, b, c = ssr[g - 1:g + 2, i]
        curv = (a - 2 * b + c) / h**2            # d^2 SSR / dk^2
        if curv <= 0:
            continue
        k[i] = K_GRID[g] + float(np.clip(0.5 * h * (a - c) / (a - 2 * b + c), -h, h))
        at = np.where(np.arange(n) == i, k[i], 0.0)
        var = max(float(_ssr(nominal, runs, at, scale)[i]) / dof if dof > 0 else 1.0, 1.0)
        sd[i] = math.sqrt(2.0 * var / curv)
    return k, sd


@dataclass(frozen=True)
class SpeedFit:
    """Each sensor's speed-dependent scale k (``Rig.speed_k``) from runs at several speeds."""

    calibration: Calibration  # with k (``rig.speed_k``) where observable, else the plain one
    plain: Calibration  # without k (k = 0)
    k: np.ndarray  # (N,) per m/s, 0 where unobservable or within 2 sd of 0
    sd: np.ndarray  # (N,) its sd per m/s (inf where unobservable)
    observable: np.ndarray  # (N,) bool
    speeds_m_s: np.ndarray  # (runs, N) each run's mean floor speed of each sensor while moving
    note: str  # one line: why k stayed 0 (unobservable), or ""
    # (N,) the sd of each calibrated scale, relative: at rest (the rig file's ``scale``), and at
    # ``best_m_s`` (N,), the floor speed where the runs know the sensor's reading best
    # (``scale_information``; with k fitted the two are correlated, so the scale at the runs'
    # speeds is known far better than at rest)
    scale_sd: np.ndarray | None = None
    best_m_s: np.ndarray | None = None
    best_sd: np.ndarray | None = None


def run_speeds(nominal: Rig, r: Run) -> np.ndarray:
    """(N,) the sensor's mean floor speed over the reads it moved in, m/s (its path over the
    time it took, from the nominal scale)."""
    dx, dy = np.asarray(r.dx_counts, float), np.asarray(r.dy_counts, float)
    f = dx.shape[0]
    t = np.arange(f, dtype=np.int64) * 1000 if r.t_us is None else np.asarray(r.t_us, np.int64)
    dt = np.diff(t, prepend=t[0]).astype(float)
    mm = np.hypot(dx, dy) / nominal.counts_per_mm
    moving = mm > 0
    return mm.sum(axis=0) * 1e3 / np.maximum((dt[:, None] * moving).sum(axis=0), 1.0)


def _speed_corrected_run(rig: Rig, r: Run) -> Run:
    f = np.shape(r.dx_counts)[0]
    t = np.arange(f, dtype=np.int64) * 1000 if r.t_us is None else np.asarray(r.t_us, np.int64)
    c = speed_corrected(rig, Reads(t_us=t, dx_counts=np.asarray(r.dx_counts, float),
                                   dy_counts=np.asarray(r.dy_counts, float)))
    return Run(r.kind, r.amount, c.dx_counts, c.dy_counts, r.ok, r.label, r.t_us)


def _ssr(nominal: Rig, runs: list[Run], k: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """(N,) each sensor's sum of squared residuals (counts^2) of the calibration on the runs
    with its speed loss at ``k`` divided out (the fit is per sensor: independent); ``scale``
    the counts per mm the sensor's speed is measured with."""
    rig = nominal.replace(speed_k=k, scale=scale)
    cal = calibrate(nominal, [_speed_corrected_run(rig, r) for r in runs])
    return np.nansum(cal.residual_counts**2, axis=0)


def run_information(kind: str, m_mm: np.ndarray, v_m_s: np.ndarray, scale, k, rho_mm, cpi: float,
                    noise: EstimatorOptions | None = None) -> np.ndarray:
    """(N, 3, 3) the Fisher information one run gives about each sensor's (scale, k, radius),
    from its floor motion per read ``m_mm`` (F, N) at the floor speed ``v_m_s`` (F, N) and
    the noise model of ``noise`` (the estimator's: per read and axis ``rel_sigma |c|`` and
    ``jitter_sigma_counts`` while moving; the run's total quantised once, 1/12 count^2).

    The run's count along the sensor's motion totals ``y = c0 scale sum m (1 - k v)`` (v each
    read's speed, ``c0`` the cpi's counts per mm); a push knows its length, a spin its angle but
    not the sensor's radius ``rho`` (m = rho |turn|), the third unknown. The sensors' noises are
    independent and the totals carry the scale and k information (what each read's own counts
    tell beyond them is second order), so the inverse of the runs' summed information is the
    least covariance any calibration from them reaches (Cramer-Rao)."""
    o = noise or EstimatorOptions()
    c0 = cpi / MM_PER_INCH
    scale, k = np.asarray(scale, float), np.asarray(k, float)
    m, v = np.asarray(m_mm, float), np.asarray(v_m_s, float)
    var = _total_var(c0 * scale * m * (1.0 - k * v), o)
    g = np.zeros((m.shape[1], 3))
    g[:, 0] = c0 * np.sum(m * (1.0 - k * v), axis=0)
    g[:, 1] = -c0 * scale * np.sum(m * v, axis=0)
    if kind == "spin":
        g[:, 2] = c0 * scale * np.sum(m * (1.0 - 2.0 * k * v), axis=0) / np.asarray(rho_mm, float)
    return g[:, :, None] * g[:, None, :] / var[:, None, None]


def _total_var(counts: np.ndarray, o: EstimatorOptions) -> np.ndarray:
    """(N,) the noise model's variance of a run's total count per axis, from each read's
    counts ``counts`` (F, N): jitter and the proportional noise while moving, one rounding."""
    return np.sum((counts > 0) * (o.jitter_sigma_counts**2 + (o.rel_sigma * counts) ** 2), axis=0) + 1 / 12


def scale_covariance(info: np.ndarray, fit_k: np.ndarray) -> np.ndarray:
    """(N, 2, 2) covariance of (scale, k) from the summed ``run_information`` (N, 3, 3); a
    sensor whose k was not fitted (``fit_k`` False) has k known (its row and column 0), one
    without a spin has no radius to profile."""
    n = info.shape[0]
    cov = np.zeros((n, 2, 2))
    for i in range(n):
        use = [0] + ([1] if fit_k[i] else []) + ([2] if info[i, 2, 2] > 0 else [])
        q = 2 if fit_k[i] else 1
        cov[i, :q, :q] = np.linalg.pinv(info[i][np.ix_(use, use)])[:q, :q]
    return cov


def best_known_scale(cov: np.ndarray, scale, k) -> tuple[np.ndarray, np.ndarray]:
    """(N,) the floor speed (m/s) where each sensor's reading ``scale (1 - k v)`` is known
    best, and its relative sd there, from the (scale, k) covariance ``cov`` (N, 2, 2).

    The reading's variance is a quadratic in v, ``a (1 - k v)^2 - 2 b s v (1 - k v) + c s^2 v^2``
    (a, b, c: var scale, cov, var k); its vertex ``v = (a k + b s) / (a k^2 + 2 b k s + c s^2)``
    is the least, taken at v >= 0. Where the v^2 term is 0 (k neither fitted nor non-zero) the
    variance is the same at every speed: v = 0, the sd at rest."""
    scale, k = np.asarray(scale, float), np.asarray(k, float)
    a, b, c = cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]
    curv = a * k**2 + 2 * b * k * scale + c * scale**2
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(curv > 0, np.maximum((a * k + b * scale) / curv, 0.0), 0.0)
    var = (1 - k * v) ** 2 * a - 2 * (1 - k * v) * scale * v * b + (scale * v) ** 2 * c
    return v, np.sqrt(np.maximum(var, 0.0)) / (scale * (1 - k * v))


def _runs_scale_sd(nominal: Rig, runs: list[Run], cal: Calibration, fit_k: np.ndarray):
    """(scale sd at rest, best speed, sd there), each (N,), of the calibration ``cal``:
    ``run_information`` of the runs as measured (each read's floor motion from its counts and
    the calibrated rig), the noise model's variance inflated where the fit's residuals say the
    floor is noisier (their chi-square per degree of freedom, when above 1)."""
    n, rig = nominal.n_sensors, cal.rig
    info = np.zeros((n, 3, 3))
    chi, runs_used = np.zeros(n), np.zeros(n)
    rho = np.linalg.norm(rig.positions_mm, axis=1)
    o = EstimatorOptions()
    for j, r in enumerate(runs):
        f = np.shape(r.dx_counts)[0]
        t = np.arange(f, dtype=np.int64) * 1000 if r.t_us is None else np.asarray(r.t_us, np.int64)
        dx, dy = np.asarray(r.dx_counts, float), np.asarray(r.dy_counts, float)
        dt = np.diff(t, prepend=t[0]).astype(float)
        v = floor_speed_m_s(rig, Reads(t_us=t, dx_counts=dx, dy_counts=dy))
        used = np.isfinite(cal.residual_counts[j])
        info += np.where(used[:, None, None], run_information(
            r.kind, v * dt[:, None] * 1e-3, v, rig.scale, rig.speed_k, rho, nominal.cpi, o), 0.0)
        chi += np.where(used, np.nan_to_num(cal.residual_counts[j]) ** 2 / (2 * _total_var(np.hypot(dx, dy), o)), 0.0)
        runs_used += used
    dof = 2 * runs_used - 4 - np.asarray(fit_k, int)
    inflation = np.where(dof > 0, np.maximum(chi / np.maximum(dof, 1), 1.0), 1.0)
    cov = scale_covariance(info, fit_k) * inflation[:, None, None]
    best, sd = best_known_scale(cov, rig.scale, rig.speed_k)
    return np.sqrt(cov[:, 0, 0]) / rig.scale, best, sd


def calibrate_speed(nominal: Rig, runs: list[Run], plain: Calibration | None = None) -> SpeedFit:
    """``calibrate`` with each sensor's k: the k whose speed correction makes the runs fit
    best (the residual is a function of k alone once scale, angle and position are refit to
    the corrected counts), refined by a parabola through the grid's best three; its sd from the
    residual's curvature, the residual variance per degree of freedom (at least 1 count^2:
    the quantisation). k needs runs at different speeds: a kind (pushes or spins) whose runs'
    speeds differ by ``SPEED_SPREAD_MIN`` for the sensor, else it stays 0 and ``note`` says so."""
    plain = plain or calibrate(nominal, runs)
    n = nominal.n_sensors
    speeds = np.array([run_speeds(nominal, r) for r in runs])
    spread = np.zeros(n, bool)
    for kind in ("straight", "spin"):
        s = speeds[[j for j, r in enumerate(runs) if r.kind == kind]]
        if s.shape[0] >= 2:
            spread |= s.max(axis=0) >= SPEED_SPREAD_MIN * np.maximum(s.min(axis=0), 1e-6)
    # the speed is measured with the sensor's counts per mm: first the plain fit's scale
    # (low by about k times the mean speed), then the scale fitted with k
    scale = plain.rig.scale
    for _ in range(2):
        k, sd = _fit_k(nominal, runs, scale)
        rig_k = nominal.replace(speed_k=k, scale=scale)
        scale = calibrate(nominal, [_speed_corrected_run(rig_k, r) for r in runs]).rig.scale
    observable = spread & (sd <= K_SD_MAX)
    # a k within 2 sd of 0 is kept at 0: a rig without the effect gets none from the noise
    k = np.where(observable & (np.abs(k) > 2 * sd), k, 0.0)
    sd = np.where(observable, sd, np.inf)
    note = ""
    if not observable.all():
        which = ", ".join(str(i) for i in np.flatnonzero(~observable))
        note = (f"speed_scale_per_m_s stays 0 for sensor(s) {which}: the runs do not span two "
                f"speeds (pushes or spins whose speeds differ by {SPEED_SPREAD_MIN:g}x), so the "
                "speed dependence cannot be told from the scale")
    cal = plain
    if observable.any():
        cal = calibrate_given_k(nominal, runs, k, scale, rounds=1)
    scale_sd, best_m_s, best_sd = _runs_scale_sd(nominal, runs, cal, observable & (k != 0))
    return SpeedFit(calibration=cal, plain=plain, k=k, sd=sd, observable=observable,
                    speeds_m_s=speeds, note=note, scale_sd=scale_sd, best_m_s=best_m_s,
                    best_sd=best_sd)


# A push whose counts fit a turn this far from the others' (and this many sd) is flagged: a
# 1 deg bend over a metre moves the relative scale of two sensors 150 mm apart by ~0.05 %, twice
# what the count noise leaves (a bend common to every push cannot be told from the scales at all)
PUSH_TURN_WARN_DEG = 0.25
PUSH_TURN_WARN_SD = 4.0


def push_turns(rig: Rig, runs: list[Run]) -> list[tuple[int, float, float]]:
    """(run index, turn deg, its sd) of each straight run: the turn its residual against the
    calibrated ``rig`` fits. A push that turns by theta moves sensor i by ``L + i theta p_i``
    (complex, body axes), so its counts are off the rig's ``z_i L`` by ``i theta w_i``,
    ``w_i = z_i p_i``; the least-squares theta over the sensors, its sd from the noise model
    (``_total_var``). The pushes' common turn is in the fitted scales and angles: what is seen is
    each push's turn less theirs."""
    fy = np.where(rig.flip_y, -1.0, 1.0)
    z = rig.counts_per_mm * np.exp(-1j * rig.angles_rad)
    w = z * (rig.positions_mm[:, 0] + 1j * rig.positions_mm[:, 1])
    o = EstimatorOptions()
    out = []
    for j, r in enumerate(runs):
        if r.kind != "straight":
            continue
        c = _speed_corrected_run(rig, r)
        v, usable = _flipped_total(rig, c)
        var = _total_var(np.hypot(np.asarray(r.dx_counts, float), np.asarray(r.dy_counts, float)), o)
        a = 1j * w[usable]
        res = v[usable] - z[usable] * r.amount
        wt = 1.0 / var[usable]
        den = float(np.sum(wt * np.abs(a) ** 2))
        if den <= 0 or usable.sum() < 2:
            continue
        theta = float(np.sum(wt * np.real(np.conj(a) * res))) / den
        out.append((j, math.degrees(theta), math.degrees(1.0 / math.sqrt(den))))
    return out


def push_turn_warnings(rig: Rig, runs: list[Run]) -> list[str]:
    """One line when a push turned (``push_turns``) against the others by more than
    ``PUSH_TURN_WARN_DEG`` and ``PUSH_TURN_WARN_SD`` of its sd: every push's turn, relative."""
    turns = push_turns(rig, runs)
    if not any(abs(t) > PUSH_TURN_WARN_DEG and abs(t) > PUSH_TURN_WARN_SD * sd for _, t, sd in turns):
        return []
    each = ", ".join(f"{runs[j].label or 'straight run ' + str(j)} {t:+.2f} (+- {sd:.2f})"
                     for j, t, sd in turns)
    return [f"the pushes turned by different amounts (deg, each against the others: {each}): push "
            "straighter (along a rail or a wall); a push that turns reads to the sensors beside "
            "its line as a scale difference (1 deg over a metre: ~0.05 % for two sensors 150 mm "
            "apart), and a turn every push shares is not seen at all"]


def calibrate_given_k(nominal: Rig, runs: list[Run], k: np.ndarray, scale: np.ndarray | None = None,
                      rounds: int = 3) -> Calibration:
    """``calibrate`` on the runs with each sensor's speed loss at ``k`` divided out (the rig
    gets ``speed_k = k``). The speed is measured with the sensor's counts per mm, so the scale
    it is measured with (``scale``; None: the plain fit's) is refined ``rounds`` times. With
    the true k this is the calibration an estimator told the true speed dependence makes of the
    same runs (``bench.selfcal``'s reference for what fitting k costs)."""
    k = np.asarray(k, float)
    scale = calibrate(nominal, runs).rig.scale if scale is None else np.asarray(scale, float)
    for _ in range(max(int(rounds), 1)):
        rig_k = nominal.replace(speed_k=k, scale=scale)
        fit = calibrate(nominal, [_speed_corrected_run(rig_k, r) for r in runs])
        scale = fit.rig.scale
    return Calibration(rig=fit.rig.replace(speed_k=k), residual_counts=fit.residual_counts,
                       residual_rel=fit.residual_rel, labels=fit.labels)
