"""Self-calibration figures (not tests): off / track / on per scale case, against the estimator
told the true scale, batch (smoothed) and live (causal), and the bench_pose cases with it on.

    tools/bench_selfcal            # 3 seeds
    tools/bench_selfcal --quick    # 1 seed
    tools/bench_selfcal --limit    # the speed case's bound: what the calibration runs allow

Cases on the paper3 rig, 20 s random drive (about 1.7 m), the documented noise model:
drift (sensor 0 scale 1.00 -> 1.08 over the run, quality unchanged), step (sensor 0 -5 % from
10 s on, IMAGE_QUALITY 100 -> 60), height1 (sensor 1 1 mm higher over 5-15 s: -3 %, quality
-15), height_all (all three 1 mm higher over 5-15 s: the common scale, invisible to redundancy).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from .. import kinesim
from ..kinesim import Fault, FaultKind
from ..pose import EstimatorOptions, Reads, estimate
from ..pose.live import LiveEstimator
from ..pose.metrics import evaluate
from ..pose.se2 import relative
from ..pose.types import SelfCalMode
from ..io.rigfile import load_rig
from . import pose as bench

CASES = {
    "drift": [Fault(0, FaultKind.SCALE_DRIFT, 0.0, 20.0, scale=1.08)],
    "step": [Fault(0, FaultKind.SURFACE, 10.0, 99.0, scale=0.95, surface_quality=60)],
    "height1": [Fault(1, FaultKind.RIDE_HEIGHT, 5.0, 15.0, height_mm=1.0)],
    "height_all": [Fault(i, FaultKind.RIDE_HEIGHT, 5.0, 15.0, height_mm=1.0) for i in range(3)],
}
COLUMNS = ("informed", "off", "track", "on", "on_live")


def informed(run) -> Reads:
    r = run.reads()
    return Reads(t_us=r.t_us, dx_counts=r.dx_counts / run.scale_factor,
                 dy_counts=r.dy_counts / run.scale_factor, ok=r.ok, overflow=r.overflow,
                 quality=r.quality)


def live(rig, reads: Reads, opts, chunk: int = 10):
    est = LiveEstimator(rig, opts)
    xy, yaw = [], []
    for i in range(0, reads.n_reads, chunk):
        sl = slice(i, i + chunk)
        e = est.feed(Reads(t_us=reads.t_us[sl], dx_counts=reads.dx_counts[sl],
                           dy_counts=reads.dy_counts[sl], ok=reads.ok[sl],
                           overflow=reads.overflow[sl], quality=reads.quality[sl]))
        xy.append(e.xy_mm)
        yaw.append(e.yaw_rad)
    return np.concatenate(xy), np.concatenate(yaw)


def errors(run, xy, yaw, t0_s=None):
    """ATE mm and |final yaw| deg; from ``t0_s`` on with both restarted at that pose."""
    t, gxy, gyaw = run.t_us * 1e-6, run.gt_xy_mm, run.gt_yaw_rad
    if t0_s is not None:
        k = int(np.searchsorted(t, t0_s))
        gxy, gyaw = relative(gxy[k], gyaw[k], gxy[k:], gyaw[k:])
        xy, yaw = relative(xy[k], yaw[k], xy[k:], yaw[k:])
        t = t[k:]
    r = evaluate(t, xy, yaw, t, gxy, gyaw)
    return r.ate_mm, abs(r.final_yaw_err_deg)


def settle_time(run, sensor: int, t0_s: float, path_mm: float) -> float:
    u = kinesim.sensors.sensor_displacements_mm(run.true_rig.positions_mm, run.trajectory.read_twists())
    s = np.cumsum(np.linalg.norm(u[:, sensor], axis=1))
    k0 = int(np.searchsorted(run.t_us * 1e-6, t0_s))
    return float(run.t_us[min(np.searchsorted(s, s[k0] + path_mm), s.size - 1)] * 1e-6)


def case_rows(name: str, seeds) -> dict:
    rig = load_rig("paper3")
    tr = kinesim.make("random", duration_s=20.0)
    res = {c: [] for c in COLUMNS}
    after = {c: [] for c in COLUMNS}
    events = []
    for seed in seeds:
        run = kinesim.simulate(rig, tr, faults=CASES[name], seed=seed)
        t_settle = settle_time(run, 0, 10.0, EstimatorOptions().self_cal_options.settle_mm)
        tracks = {"informed": estimate(rig, informed(run))}
        for mode in SelfCalMode:
            tracks[mode.value] = estimate(rig, run.reads(), EstimatorOptions(self_cal=mode))
        events += [e.message() for e in tracks["on"].self_cal.events]
        tracks = {k: (v.xy_mm, v.yaw_rad) for k, v in tracks.items()}
        tracks["on_live"] = live(rig, run.reads(), EstimatorOptions(self_cal=SelfCalMode.ON))
        for c in COLUMNS:
            res[c].append(errors(run, *tracks[c]))
            after[c].append(errors(run, *tracks[c], t0_s=t_settle))
    return {"case": name, "all": {c: np.mean(v, axis=0) for c, v in res.items()},
            "after": {c: np.mean(v, axis=0) for c, v in after.items()}, "events": events}


def print_table(rows) -> None:
    print("| case | " + " | ".join(f"{c} ATE mm / yaw deg" for c in COLUMNS) + " |")
    print("|---|" + "---|" * len(COLUMNS))
    for r in rows:
        cells = " | ".join(f"{r['all'][c][0]:.2f} / {r['all'][c][1]:.2f}" for c in COLUMNS)
        print(f"| {r['case']} | {cells} |")
        if r["case"] == "step":
            cells = " | ".join(f"{r['after'][c][0]:.2f} / {r['after'][c][1]:.2f}" for c in COLUMNS)
            print(f"| step, after 300 mm past the boundary | {cells} |")


# the exact-rig paths of issue 24.1 (the seed paper's short ones, a turn, a short drive)
SHORT = {"inverted_l": {}, "zigzag": {}, "pivot": {}, "semicircle": {},
         "spin, one turn": dict(name="spin", turns=1.0), "random 8 s": dict(name="random", duration_s=8.0)}
SPEED_K = np.array([0.04, 0.09, 0.06])   # issue 24.2: the sensors lose 4, 9 and 6 % per m/s
SPEED_SCALE = np.array([1.02, 0.98, 1.01])


def exact_rig():
    """paper3 with other scales, turned mounts and a mirrored chip: a rig file that is exact
    (the simulator is given it) but not the nominal one."""
    base = load_rig("paper3")
    return base.replace(scale=np.array([1.03, 0.97, 1.01]),
                        angles_rad=base.angles_rad + np.array([0.05, -0.1, 0.2]),
                        flip_y=np.array([False, True, False]))


def short_rows(seeds):
    """Per path and floor noise (the model's, twice it): ATE of OFF and of the default (ON,
    live: what replay and the daemon run) on an exact rig."""
    from ..kinesim.sensors import NoiseModel
    from ..pose.live import replay

    rig, rows = exact_rig(), []
    for noisier in (1.0, 2.0):
        noise = NoiseModel(rel_sigma=0.01 * noisier, jitter_counts=0.2 * noisier)
        for label, kw in SHORT.items():
            kw = dict(kw)
            tr = kinesim.make(kw.pop("name", label), **kw)
            ate = {m: [] for m in ("off", "on")}
            for seed in seeds:
                run = kinesim.simulate(rig, tr, noise=noise, seed=seed)
                for m in ate:
                    e = replay(rig, run.reads(), EstimatorOptions(self_cal=SelfCalMode(m)))
                    ate[m].append(errors(run, e.xy_mm, e.yaw_rad)[0])
            rows.append((label, noisier, float(np.mean(ate["off"])), float(np.mean(ate["on"]))))
    return rows


# the exact-rig property test's distribution (tests/test_pose_selfcal.py,
# test_the_default_never_hurts_an_exact_rig), drawn here from a seeded generator
SWEEP_PATHS = ("inverted_l", "pivot", "semicircle", "spin", "zigzag", "random")


def sweep_example(rng) -> dict:
    """One example of the property test's distribution."""
    return dict(path=str(rng.choice(SWEEP_PATHS)), duration_s=float(rng.uniform(2.0, 12.0)),
                seed=int(rng.integers(0, 10_001)), speed=float(rng.uniform(60.0, 400.0)),
                turn=float(rng.uniform(30.0, 180.0)), noisier=float(rng.choice([1.0, 2.0])),
                mount_deg=rng.uniform(-20.0, 20.0, 3).tolist(),
                scales=rng.uniform(0.9, 1.1, 3).tolist(), mirrored=int(rng.integers(-1, 3)))


def exact_case(ex: dict):
    """(rig, run) of one example of the property test's distribution (``sweep_example``'s
    keys): paper3 with its mounts turned, its scales changed and a mirrored chip (``mirrored``
    -1: none), a rig file that is exact (the simulator is given it), on the example's path and
    floor noise (``noisier`` times the estimator's model)."""
    from ..kinesim.sensors import NoiseModel

    base = load_rig("paper3")
    rig = base.replace(angles_rad=base.angles_rad + np.radians(ex["mount_deg"]),
                       scale=np.asarray(ex["scales"], float), flip_y=np.arange(3) == ex["mirrored"])
    params = (dict(duration_s=ex["duration_s"], seed=ex["seed"], speed_mm_s=ex["speed"],
                   turn_deg_s=ex["turn"]) if ex["path"] == "random"
              else dict(turns=1.0) if ex["path"] == "spin" else {})
    run = kinesim.simulate(rig, kinesim.make(ex["path"], **params), seed=ex["seed"],
                           noise=NoiseModel(rel_sigma=0.01 * ex["noisier"],
                                            jitter_counts=0.2 * ex["noisier"]))
    return rig, run


def exact_example(ex: dict, options=None) -> tuple[float, float]:
    """(ATE of OFF, ATE of the default ON, live) on the example's exact rig, mm."""
    from ..pose.live import replay

    rig, run = exact_case(ex)
    opts = options or EstimatorOptions()
    ate = [errors(run, *(lambda e: (e.xy_mm, e.yaw_rad))(
        replay(rig, run.reads(), dataclasses.replace(opts, self_cal=mode))))[0]
        for mode in (SelfCalMode.OFF, SelfCalMode.ON)]
    return ate[0], ate[1]


def exact_sweep(n: int, seed: int = 0, options=None) -> list:
    """(ON / OFF, ATE off, ATE on, example) for ``n`` examples, worst first."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        ex = sweep_example(rng)
        off, on = exact_example(ex, options)
        rows.append((on / off, off, on, ex))
    return sorted(rows, key=lambda r: -r[0])


def speed_calibration_runs(true, push_m_s=(0.15, 0.35, 0.6), spin_rad_s=(1.6, 4.0), seed=0,
                           length_mm=1000.0, turns=2.0):
    """Issue 24.2's calibration: pushes of 1 m at ``push_m_s`` and spins of 2 turns at
    ``spin_rad_s`` (or ``length_mm``, ``turns``), simulated on ``true`` (``pose.calibration.Run``s)."""
    import math

    from ..pose.calibration import Run

    runs = []
    for j, v in enumerate(push_m_s):
        r = kinesim.simulate(true, kinesim.make("straight", length_mm=length_mm,
                                                speed_mm_s=1000.0 * v), seed=seed + j)
        runs.append(Run("straight", length_mm, r.dx_counts, r.dy_counts, r.ok, f"push {v}", r.t_us))
    for j, w in enumerate(spin_rad_s):
        r = kinesim.simulate(true, kinesim.make("spin", turns=turns, turn_deg_s=math.degrees(w)),
                             seed=seed + 10 + j)
        runs.append(Run("spin", 2 * math.pi * turns, r.dx_counts, r.dy_counts, r.ok, f"spin {w}", r.t_us))
    return runs


K_TRACKED = ("calibrated with k", "calibrated without k", "nominal, self-cal on")
SPEED_COLUMNS = ("told the true rig", "told the true speed curves", "told the true k",
                 "calibrated with k", "calibrated with k, self-cal off",
                 "calibrated without k", "nominal", "nominal, self-cal on")


def speed_case():
    """(nominal rig, true rig, drive) of the speed case: paper3 whose sensors lose ``SPEED_K``
    per m/s at scales ``SPEED_SCALE``, and an 8.6 m, 30 s random drive."""
    base = load_rig("paper3")
    true = base.replace(speed_k=SPEED_K, scale=SPEED_SCALE)
    return base, true, kinesim.make("random", duration_s=30.0, speed_mm_s=500.0, turn_deg_s=100.0, seed=2)


def speed_rows(seeds):
    """The speed case: the issue's rig calibrated from its runs (with and without k), then an
    8.6 m, 30 s drive (sensors up to 0.45 m/s, inside the chip's 0.71 m/s; up to 1.7 rad/s);
    ATE with the default self-calibration (live) per rig; and the fitted k."""
    from ..pose.calibration import calibrate_given_k, calibrate_speed
    from ..pose.live import replay
    from ..pose.selfcal import nearest_median

    base, true, tr = speed_case()
    res = {c: [] for c in SPEED_COLUMNS}
    ks = []
    tracked = {c: [] for c in K_TRACKED}   # self-cal's relative k at the end of the drive
    for seed in seeds:
        cal_runs = speed_calibration_runs(true, seed=100 * seed)
        fit = calibrate_speed(base, cal_runs)
        ks.append(fit.k)
        run = kinesim.simulate(true, tr, seed=seed)
        # the references: the whole true rig (mounts included, which 1 m pushes give to
        # ~10 mdeg only); the true speed curves scale (1 - k v) with the mounts calibrated
        # from the same runs; the true k with everything else calibrated from the same runs
        curves = fit.calibration.rig.replace(scale=true.scale, speed_k=true.speed_k)
        told_k = calibrate_given_k(base, cal_runs, true.speed_k, fit.plain.rig.scale).rig
        rigs = {"told the true rig": (true, "on"), "told the true speed curves": (curves, "on"),
                "told the true k": (told_k, "on"),
                "calibrated with k": (fit.calibration.rig, "on"),
                "calibrated with k, self-cal off": (fit.calibration.rig, "off"),
                "calibrated without k": (fit.plain.rig, "on"), "nominal": (base, "off"),
                "nominal, self-cal on": (base, "on")}
        for c, (rig, mode) in rigs.items():
            e = replay(rig, run.reads(), EstimatorOptions(self_cal=SelfCalMode(mode)))
            res[c].append(errors(run, e.xy_mm, e.yaw_rad)[0])
            if c in tracked:   # (k error: the truth less the rig file's, relative as reported)
                want = true.speed_k - rig.speed_k
                want = want - want[nearest_median(want)].mean()
                tracked[c].append((e.self_cal.speed_k_rel[-1], e.self_cal.speed_k_sigma[-1], want))
    path_m = float(np.sum(np.linalg.norm(np.diff(tr.ground_truth()[0], axis=0), axis=1))) / 1e3
    return res, np.mean(ks, axis=0), path_m, tracked


def calibration_covariance(true, push_m_s=(0.15, 0.35, 0.6), spin_rad_s=(1.6, 4.0),
                           length_mm=1000.0, turns=2.0):
    """(N, 2, 2) the least covariance of each sensor's (scale, k) that the speed case's runs
    (``speed_calibration_runs`` with the same arguments) allow (Cramer-Rao, ``pose.calibration.run_information``), from
    the true motion of each read, under the simulator's noise model (the estimator's figures:
    ``rel_sigma`` 1 %, ``jitter`` 0.2 counts)."""
    import math

    from ..pose.calibration import run_information, scale_covariance
    from ..pose.rig import sensor_displacements_mm

    info = np.zeros((true.n_sensors, 3, 3))
    rho = np.linalg.norm(true.positions_mm, axis=1)
    trs = [("straight", kinesim.make("straight", length_mm=length_mm, speed_mm_s=1000.0 * v)) for v in push_m_s]
    trs += [("spin", kinesim.make("spin", turns=turns, turn_deg_s=math.degrees(w))) for w in spin_rad_s]
    for kind, tr in trs:
        m = np.linalg.norm(sensor_displacements_mm(true.positions_mm, tr.read_twists()), axis=2)
        info += run_information(kind, m, m * 1e3 / tr.read_period_us, true.scale, true.speed_k,
                                rho, true.cpi)
    return scale_covariance(info, np.ones(true.n_sensors, bool))


def _xy(rig, reads):
    from ..pose.live import replay

    return replay(rig, reads, EstimatorOptions(self_cal=SelfCalMode.OFF)).xy_mm


def _with_drive(C, rig, reads, pos_sd_mm: float = 0.05, angle_sd_rad: float = 2.5e-4):
    """``C`` (scales, then k) combined with what the drive's redundancy tells of them: the
    information of self-calibration's block measurements (the twist eliminated; columns: the
    zero-mean scales, k, and as nuisances each sensor's position (x, y) and mount angle errors,
    profiled out under N(0, ``pos_sd_mm``^2) and N(0, ``angle_sd_rad``^2), about what the runs
    leave of them: 0.04 mm, 13 mdeg rms over 12 seeds) over the whole drive."""
    from ..pose.rig import counts_to_body_mm, speed_corrected
    from ..pose.selfcal import SelfCal, read_speeds_m_s, _speed_sums

    n = rig.n_sensors
    sc = SelfCal(rig, EstimatorOptions(self_cal=SelfCalMode.TRACK), log=False)
    r = speed_corrected(rig, reads)
    u = counts_to_body_mm(rig, np.asarray(r.dx_counts, float), np.asarray(r.dy_counts, float))
    avail = np.ones(u.shape[:2], bool)
    v = read_speeds_m_s(u, avail, reads.t_us, None)
    every = np.ones(n, bool)
    B = sc.o.block_reads
    J = np.zeros((5 * n, 5 * n))
    for b in range(u.shape[0] // B):
        ub = u[b * B:(b + 1) * B]
        U = ub.sum(axis=0)
        meas = sc._measurement(U, np.linalg.norm(ub, axis=2), every, W=_speed_sums(ub, v[b * B:(b + 1) * B]),
                               turn=sc._block_turn(U, every))
        if meas is None or meas[2].size < n:
            continue
        z, H, ex, R = meas
        # a mount angle error a turns the sensor's sum by a: d U_i = a (-U_iy, U_ix)
        H = np.hstack([H, sc._null_basis(np.arange(n)).T @ _angle_columns(U)])
        J += H.T @ np.linalg.solve(R, H)
    a, q = slice(0, 2 * n), slice(2 * n, 5 * n)
    Jq = J[q, q] + np.diag(np.r_[np.full(2 * n, pos_sd_mm**-2), np.full(n, angle_sd_rad**-2)])
    J = J[a, a] - J[a, q] @ np.linalg.solve(Jq, J[q, a])
    D = np.diag(np.r_[1.0 / np.asarray(rig.scale, float), np.ones(n)])   # lam = d scale / scale
    return np.linalg.inv(np.linalg.inv(C) + D @ J @ D)


def _angle_columns(U: np.ndarray) -> np.ndarray:
    """(2N, N): sensor i's sum (N, 2) turned by a small angle, per unit angle, in its rows."""
    n = U.shape[0]
    A = np.zeros((2 * n, n))
    for i in range(n):
        A[2 * i:2 * i + 2, i] = (-U[i, 1], U[i, 0])
    return A


def speed_limit(seeds, draws: int = 4000, h: float = 1e-4):
    """The speed case's bound (``--limit``): what the scales cost any estimator that knows all
    the reference knows (the true k, the mounts calibrated) but the scales, and must take them
    from the calibration runs: per seed the reference's error ``r`` (self-cal off), the
    trajectory's sensitivity ``G`` to each sensor's scale and k (finite differences; linear at
    these sizes), and the runs' least covariance ``C`` of (scale, k) (``calibration_covariance``,
    the Cramer-Rao bound); then E[ATE^2] >= ATE_ref^2 + tr(G C G^T) / T for any unbiased estimate
    from the runs (their noise is independent of the drive's: the cross term has mean 0), and
    the fraction of draws e ~ N(0, C) whose |r + G e| ATE is within 1.5x the reference's: the
    chance that even the best calibration meets the goal on that seed. The same with ``C``
    narrowed by the drive's own redundancy (``_with_drive``, the mounts' errors as nuisances):
    an estimate, not a bound (the drive's noise is then in both terms). Rows: (seed,
    ATE_ref, runs only: ratio, P(<= 1.5x), with the drive: ratio, P, the calibrated rig's ratio);
    the covariance; per seed calibrate's reported sd of each reading where it is best known and
    its actual error there."""
    from ..pose.calibration import calibrate_speed

    base, true, tr = speed_case()
    cov = calibration_covariance(true)
    n = true.n_sensors
    C = np.zeros((2 * n, 2 * n))          # (scales, then k)
    for i in range(n):
        C[np.ix_([i, n + i], [i, n + i])] = cov[i]
    rng = np.random.default_rng(0)
    rows, honest = [], []
    for seed in seeds:
        fit = calibrate_speed(base, speed_calibration_runs(true, seed=100 * seed))
        run = kinesim.simulate(true, tr, seed=seed)
        reads = run.reads()
        ref = fit.calibration.rig.replace(scale=true.scale, speed_k=true.speed_k)
        xy0 = _xy(ref, reads)
        r = (xy0 - run.gt_xy_mm).reshape(-1)
        G = np.empty((r.size, 2 * n))
        for j in range(2 * n):
            d = np.zeros(2 * n)
            d[j] = h
            rig = ref.replace(scale=true.scale + d[:n], speed_k=true.speed_k + d[n:])
            G[:, j] = (_xy(rig, reads) - xy0).reshape(-1) / h
        T = xy0.shape[0]
        ate_ref = float(np.sqrt(r @ r / T))
        cal = float(np.sqrt(np.mean(np.sum((_xy(fit.calibration.rig, reads) - run.gt_xy_mm) ** 2, axis=1))))
        row = [seed, ate_ref]
        for Cj in (C, _with_drive(C, ref, reads)):
            L = np.linalg.cholesky(Cj)
            GL = G @ L
            bound = float(np.sqrt(ate_ref**2 + np.sum(GL**2) / T))   # tr(G C G^T) = |G L|^2
            ate = np.sqrt(np.sum((r[None] + rng.standard_normal((draws, 2 * n)) @ GL.T) ** 2, axis=1) / T)
            row += [bound / ate_ref, float(np.mean(ate <= 1.5 * ate_ref))]
        rows.append(tuple(row) + (cal / ate_ref,))
        rig, vb = fit.calibration.rig, fit.best_m_s
        honest.append((fit.best_sd, rig.scale * (1 - rig.speed_k * vb) / (true.scale * (1 - true.speed_k * vb)) - 1))
    return rows, cov, honest


def print_limit(seeds) -> None:
    """``speed_limit``'s table, and calibrate's reported scale sd against its actual errors."""
    from ..pose.calibration import best_known_scale

    rows, cov, honest = speed_limit(seeds)
    v, sd = best_known_scale(cov, SPEED_SCALE, SPEED_K)
    print("speed case's calibration runs, the least sd the count noise allows (Cramer-Rao): "
          "scale " + " / ".join(f"{100 * x:.3f}" for x in np.sqrt(cov[:, 0, 0]) / SPEED_SCALE)
          + " %, k " + " / ".join(f"{x:.4f}" for x in np.sqrt(cov[:, 1, 1])) + " per m/s (correlation "
          + " / ".join(f"{x:.2f}" for x in cov[:, 0, 1] / np.sqrt(cov[:, 0, 0] * cov[:, 1, 1]))
          + "); the reading at " + " / ".join(f"{x:.2f}" for x in v) + " m/s, where it is known best, "
          + " / ".join(f"{100 * x:.3f}" for x in sd) + " %")
    rep, err = np.array([h[0] for h in honest]), np.array([h[1] for h in honest])
    print("calibrate's reported sd of the reading where it is known best, rms over the seeds: "
          + " / ".join(f"{100 * x:.3f}" for x in np.sqrt(np.mean(rep**2, axis=0)))
          + " %; its actual error there: " + " / ".join(f"{100 * x:.3f}" for x in np.sqrt(np.mean(err**2, axis=0)))
          + " % rms")
    print("seed | reference ATE mm (told the true speed curves, self-cal off) | bound: runs only "
          "(E[ATE^2]^1/2 / ref, P(<= 1.5x)) | runs + the drive's redundancy | calibrated with k / ref")
    for seed, ref, b1, p1, b2, p2, cal in rows:
        print(f"  {seed:>2} | {ref:6.2f} | {b1:.2f}x, {100 * p1:3.0f} % | {b2:.2f}x, {100 * p2:3.0f} % | {cal:.2f}x")
    p_all = [np.prod([r[i] for r in rows]) for i in (3, 5)]
    rms = [float(np.sqrt(np.mean([(r[1] * r[i]) ** 2 for r in rows]))) for i in (2, 4, 6)]
    print(f"  rms over the seeds: runs-only bound {rms[0]:.2f} mm, with the drive {rms[1]:.2f}, "
          f"calibrated with k {rms[2]:.2f}; P(every seed <= 1.5x) for the best estimate: runs "
          f"only {p_all[0]:.2g}, with the drive {p_all[1]:.2g}; calibrated with k: "
          f"{sum(r[6] <= 1.5 for r in rows)} of {len(rows)} seeds")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_selfcal", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sweep", type=int, default=0, metavar="N",
                    help="only the exact-rig sweep: N examples of the property test's distribution")
    ap.add_argument("--limit", action="store_true",
                    help="only the speed case's bound: what the calibration runs' count noise "
                         "leaves of the scales costs any estimator, seeds 1-12")
    args = ap.parse_args(argv)
    if args.limit:
        print_limit(range(1, 13))
        return 0
    if args.sweep:
        rows = exact_sweep(args.sweep)
        print(f"exact rig, {args.sweep} examples of the property test's distribution (seeded): "
              f"ON / OFF worst {rows[0][0]:.3f}, {sum(r[0] > 1.05 for r in rows)} above 1.05")
        for ratio, off, on, ex in rows[:5]:
            print(f"  {ratio:.3f} ({off:.3f} -> {on:.3f} mm) {ex}")
        return 0
    seeds = (1,) if args.quick else (1, 2, 3)
    speed_seeds = (1,) if args.quick else tuple(range(1, 13))
    rows = [case_rows(name, seeds) for name in CASES]
    print_table(rows)
    for r in rows:
        for m in sorted(set(r["events"])):
            print(f"{r['case']}: {m}")
    print()
    print("exact rig (other scales, turned mounts, a mirrored chip), ATE mm: off -> default "
          "(on, live)")
    for label, noisier, off, on in short_rows(seeds):
        print(f"  {label:<15} noise x{noisier:g}  {off:.3f} -> {on:.3f}  ratio {on / off:.3f}")
    print()
    res, k, path_m, tracked = speed_rows(speed_seeds)
    print(f"speed case: sensors lose {', '.join(f'{100 * v:g}' for v in SPEED_K)} % per m/s; "
          f"calibrated from 1 m pushes at 0.15/0.35/0.6 m/s and 2-turn spins at 1.6/4 rad/s "
          f"(k fitted {', '.join(f'{v:.4f}' for v in k)}); {path_m:.1f} m, 30 s drive, ATE mm:")
    print("  " + " | ".join(f"{c} {np.mean(v):.2f}" for c, v in res.items()) + "  (mean over seeds)")
    for c, v in res.items():
        print(f"    {c:<32} per seed " + " ".join(f"{x:.2f}" for x in v))
    cal = np.mean(res["calibrated with k"])
    for ref in SPEED_COLUMNS[:3]:
        print(f"  calibrated with k (default self-cal) / {ref}: {cal / np.mean(res[ref]):.2f} "
              "(means over seeds; goal <= 1.5)")
    ratio = np.array(res["calibrated with k"]) / np.array(res["told the true speed curves"])
    print("  per seed, calibrated with k / told the true speed curves: "
          + " ".join(f"{x:.2f}" for x in ratio) + f" ({int(np.sum(ratio <= 1.5))} of "
          f"{ratio.size} <= 1.5)")
    print("  self-cal's relative k at the end of the drive (per m/s, less the mean of the "
          "sensors nearest the median; the common part is calibrate's), tracked +- sd vs true:")
    for c, rows in tracked.items():
        for j, (kr, sd, want) in enumerate(rows):
            print(f"    {c:<22} seed {speed_seeds[j]}: "
                  + "  ".join(f"{a:+.3f}+-{b:.3f} ({w:+.3f})" for a, b, w in zip(kr, sd, want)))
    print()
    print("bench_pose cases, self-cal on / off (ATE ratio):")
    for period, faults in ((1000, (False, True)), (10_000, (False,))):
        off = bench.accuracy(seeds=seeds, read_period_us=period, with_faults=faults)
        on = bench.accuracy(seeds=seeds, read_period_us=period, with_faults=faults,
                            options=EstimatorOptions(self_cal=SelfCalMode.ON))
        for a, b in zip(off, on):
            print(f"  {a['case']:<11} {a['read_hz']:5.0f}/s faults {'yes' if a['faults'] else 'no ':<3} "
                  f"{a['ours']:.3f} -> {b['ours']:.3f} mm  ratio {b['ours'] / a['ours']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
