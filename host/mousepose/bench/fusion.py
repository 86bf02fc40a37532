"""Gyro fusion figures (not tests): issue 25's drive, mice alone against mice + gyro.

    tools/bench_fusion            # seeds 1..6, the random drive and the patrol, stops and none
    tools/bench_fusion --quick    # seed 1
    tools/bench_fusion --seeds 12 # seeds 1..12
    tools/bench_fusion --limit    # no stop: the best final heading the data allows, per seed,
                                  # against the filter (--drifts, --rests, --biases)

The drive (issue 25's acceptance, rebuilt from its description): the paper3 rig, a 60 s random
drive at 1 kHz reads (about 9.4 m, 2,200 degrees of turning), every sensor 6 % short from 20 s
on (a floor that reads short, IMAGE_QUALITY unchanged: nothing but the gyro can see it), sensor
1's scale drifting to +4 % over the run, the documented mouse noise model, and the gyro model
of ``kinesim.gyro`` (0.6 dps zero-rate offset, 0.005 dps/sqrt(s) bias drift, 0.005
dps/sqrt(Hz) noise through its 188 Hz low-pass, one reading per 1 ms tick). Columns: the mice told the
true scales (``informed``), today's estimator with self-calibration on (``mice``), the gyro
integrated alone (``gyro``, its bias and scale uncorrected), the fusion batch and live (chunks
of random sizes). Figures: heading RMS and final heading error (degrees), ATE (mm).

Each drive runs with a 1 s stop every 10 s and without a stop between its start and its end
(0.2 s at rest either side: the gyro's bias is then known from the start's rest and from the
mice's turn alone). A second drive the filter was not built on, the *patrol*: straight legs of
1.5-4 s (yaw rate exactly 0) and arcs of 45-180 degrees at a mean 40-100 deg/s (peak twice
that) of either sign at
250 mm/s, the gyro's zero-rate offset drawn from 0.3-1.0 dps of either sign per seed.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from .. import kinesim
from ..io.rigfile import load_rig
from ..kinesim import Fault, FaultKind
from ..kinesim.gyro import GyroModel, read_sums
from ..kinesim.trajectories import Trajectory
from ..pose import EstimatorOptions, Reads, estimate
from ..pose.live import LiveEstimator, replay
from ..pose.metrics import evaluate
from ..pose.types import SelfCalMode

DURATION_S = 60.0
SPEED_MM_S = 300.0
TURN_DEG_S = 78.0
STOP_EVERY_S = 10.0  # a 1 s stop at the end of every 10 s (the gyro's bias measured there)


def drive_faults(n: int = 3, after_s: float = 0.0) -> list:
    """Every sensor 6 % short from 20 s on (quality unchanged), sensor 1 drifting to +4 %
    (``after_s``: the drive starts that much later)."""
    return ([Fault(i, FaultKind.SURFACE, 20.0 + after_s, 1e9, scale=0.94, surface_quality=100)
             for i in range(n)]
            + [Fault(1, FaultKind.SCALE_DRIFT, after_s, DURATION_S + 1.0 + after_s, scale=1.04)])


def with_rest(tr: Trajectory, extra_s: float) -> Trajectory:
    """``tr`` with ``extra_s`` more seconds at rest before it (its start's rest longer)."""
    k = int(round(extra_s * 1e6 / tr.read_period_us)) * tr.substeps
    if k <= 0:
        return tr
    idle = (0, k, lambda a, b: np.zeros((b - a, 3)), np.zeros(3))
    segs = (idle,) + tuple((first + k, n, fill, peak) for first, n, fill, peak in tr.segments)
    return Trajectory(tr.name, tr.read_period_us, tr.substeps, segs, tr.n_sub + k)


def patrol(seed: int, read_period_us: int = 1000, stops: bool = True, substeps: int = 4) -> Trajectory:
    """The patrol (see the module's docstring): straight legs and arcs at a steady speed, with
    a 1 s stop every 10 s if ``stops``, at rest for 0.2 s at either end (1 s ramps)."""
    rng = np.random.default_rng(10_000 + seed)
    dt = read_period_us * 1e-6 / substeps
    n = int(round(DURATION_S / dt))
    w = np.zeros(n)
    i = int(round(rng.uniform(1.5, 4.0) / dt))
    while i < n:
        rate = math.radians(rng.uniform(40.0, 100.0)) * rng.choice((-1.0, 1.0))
        m = int(round(math.radians(rng.uniform(45.0, 180.0)) / abs(rate) / dt))
        k = np.arange(min(m, n - i))
        w[i:i + k.size] = rate * np.sin(np.pi * (k + 0.5) / m) ** 2 * 2.0  # same turn, smooth ends
        i += m + int(round(rng.uniform(1.5, 4.0) / dt))
    t = (np.arange(n) + 0.5) * dt
    ramp = np.clip(np.minimum(t, DURATION_S - t) / 1.0, 0.0, 1.0)
    if stops:
        ph = np.mod(t, STOP_EVERY_S)
        edge = np.minimum(ph, STOP_EVERY_S - 1.0 - ph)
        ramp = ramp * 0.5 * (1.0 - np.cos(np.pi * np.clip(edge / 0.3, 0.0, 1.0)))
    idle = np.zeros((int(round(0.2 / dt)), 3))
    tw = np.concatenate([idle, np.stack([250.0 * ramp, np.zeros(n), w * ramp], axis=1) * dt, idle])
    tw = np.concatenate([tw, np.zeros(((-tw.shape[0]) % substeps, 3))])
    return Trajectory("patrol", read_period_us, substeps,
                      ((0, tw.shape[0], lambda a, b: tw[a:b], np.abs(tw).max(axis=0)),), tw.shape[0])


def drive(seed: int = 1, gyro: GyroModel | None = None, read_period_us: int = 1000,
          stops: bool = True, kind: str = "random", drift: float | None = None,
          rest_s: float = 0.2, bias: float | None = None):
    """(rig, SimRun, Reads with the gyro) of the drive (``stops`` False: no stop between its
    start and its end, where only the mice can tell the gyro's bias; ``kind`` "patrol": the
    patrol, its gyro's offset drawn from 0.3-1.0 dps unless ``gyro`` is given; ``drift``: the
    gyro's bias random walk, dps/sqrt(s), instead of GyroModel's; ``rest_s``: the start's rest
    (0.2 s as made); ``bias``: the gyro's zero-rate offset, dps, instead of GyroModel's or the
    patrol's draw)."""
    rig = load_rig("paper3")
    if kind == "patrol":
        tr = patrol(seed, read_period_us, stops)
        if gyro is None:
            rng = np.random.default_rng(20_000 + seed)
            gyro = GyroModel(bias_dps=float(rng.uniform(0.3, 1.0) * rng.choice((-1.0, 1.0))))
    else:
        tr = kinesim.make("random", read_period_us=read_period_us, duration_s=DURATION_S,
                          seed=seed, speed_mm_s=SPEED_MM_S, turn_deg_s=TURN_DEG_S,
                          stop_every_s=STOP_EVERY_S if stops else 0.0, stop_s=1.0)
    gyro = gyro or GyroModel()
    if drift is not None:
        gyro = dataclasses.replace(gyro, bias_rw_dps_per_sqrt_s=drift)
    if bias is not None:
        gyro = dataclasses.replace(gyro, bias_dps=bias)
    extra = max(0.0, rest_s - 0.2)
    tr = with_rest(tr, extra)
    run = kinesim.simulate(rig, tr, faults=drive_faults(rig.n_sensors, extra), seed=seed)
    gz = read_sums(tr, gyro, tick_us=1000, seed=seed + 1000)
    reads = dataclasses.replace(run.reads(), gz_raw=gz, gyro_ok=np.ones(gz.size, bool))
    return rig, run, reads


def informed(run, reads: Reads) -> Reads:
    """The counts as if the rig file had the true scales (no gyro)."""
    return Reads(t_us=reads.t_us, dx_counts=reads.dx_counts / run.scale_factor,
                 dy_counts=reads.dy_counts / run.scale_factor, ok=reads.ok,
                 overflow=reads.overflow, quality=reads.quality)


def without_gyro(reads: Reads) -> Reads:
    return dataclasses.replace(reads, gz_raw=None, gyro_ok=None)


def live(rig, reads: Reads, opts, seed: int = 0):
    """The live estimator fed chunks of random sizes (1..200 reads)."""
    rng = np.random.default_rng(seed)
    est = LiveEstimator(rig, opts)
    out, i = [], 0
    while i < reads.n_reads:
        j = min(reads.n_reads, i + int(rng.integers(1, 201)))
        out.append(est.feed(chunk(reads, i, j)))
        i = j
    return (np.concatenate([e.xy_mm for e in out]), np.concatenate([e.yaw_rad for e in out]),
            est.gyro_state())


def chunk(reads: Reads, i: int, j: int) -> Reads:
    """Reads i..j-1 (every per-read field sliced)."""
    return Reads(**{f.name: (None if getattr(reads, f.name) is None else getattr(reads, f.name)[i:j])
                    for f in dataclasses.fields(Reads)})


def gyro_alone(rig, reads: Reads) -> np.ndarray:
    """The gyro's heading integrated alone (the rig file's [imu], no bias removed)."""
    imu = rig.imu
    return np.cumsum(imu.sign * np.radians(reads.gz_raw / (imu.tick_hz * imu.lsb_per_dps * imu.scale)))


def figures(run, xy, yaw) -> tuple[float, float, float]:
    """(heading RMS deg, |final heading error| deg, ATE mm)."""
    d = np.degrees(yaw - run.gt_yaw_rad)
    r = evaluate(run.t_us * 1e-6, xy, yaw, run.t_us * 1e-6, run.gt_xy_mm, run.gt_yaw_rad)
    return float(np.sqrt(np.mean(d * d))), float(abs(d[-1])), r.ate_mm


def case(seed: int, stops: bool = True, kind: str = "random", drift: float | None = None,
         rest_s: float = 0.2, bias: float | None = None) -> dict:
    rig, run, reads = drive(seed, stops=stops, kind=kind, drift=drift, rest_s=rest_s, bias=bias)
    on = EstimatorOptions(self_cal=SelfCalMode.ON)
    rows = {}
    e = estimate(rig, informed(run, reads))
    rows["informed"] = figures(run, e.xy_mm, e.yaw_rad)
    e = replay(rig, informed(run, reads))
    rows["informed_live"] = figures(run, e.xy_mm, e.yaw_rad)
    e = estimate(rig, without_gyro(reads), on)
    rows["mice"] = figures(run, e.xy_mm, e.yaw_rad)
    rows["gyro"] = figures(run, e.xy_mm, gyro_alone(rig, reads))[:2] + (math.nan,)  # heading only
    e = estimate(rig, reads, on)
    rows["fused"] = figures(run, e.xy_mm, e.yaw_rad)
    xy, yaw, state = live(rig, reads, on, seed)
    rows["fused_live"] = figures(run, xy, yaw)
    tr = run.trajectory.read_twists()
    path_m = float(np.hypot(tr[:, 0], tr[:, 1]).sum() * 1e-3)
    turn_deg = float(np.degrees(np.abs(tr[:, 2]).sum()))
    return {"seed": seed, "kind": kind, "stops": stops, "rows": rows, "path_m": path_m,
            "turn_deg": turn_deg, "state": e.gyro.final(), "live_state": state,
            "counts": e.gyro.counts}


# informed: told the true scales (batch, live); fused: batch, live (random chunks)
COLUMNS = ("informed", "informed_live", "mice", "gyro", "fused", "fused_live")
GOAL_DEG, GOAL_RATIO = 0.5, 3.0  # issue 25's acceptance


def _cell(v) -> str:
    ate = "-" if math.isnan(v[2]) else f"{v[2]:.1f}"
    return f"{v[0]:.2f} / {v[1]:.2f}, {ate}"


def ratios(r) -> tuple[float, float]:
    """Fused ATE over told ATE: (batch / batch, live / live)."""
    w = r["rows"]
    return w["fused"][2] / w["informed"][2], w["fused_live"][2] / w["informed_live"][2]


def meets(r, col: str = "fused_live") -> bool:
    v = r["rows"][col]
    return v[0] <= GOAL_DEG and v[1] <= GOAL_DEG and ratios(r)[col == "fused_live"] <= GOAL_RATIO


def heading_rw(err_rad: np.ndarray, t_s: np.ndarray, lags_s=(0.5, 2.0, 10.0)) -> float:
    """deg^2/s: the random walk of a heading error, the mean over ``lags_s`` of the variance
    of its change over the lag divided by the lag."""
    e = np.degrees(err_rad)
    dt = float(np.median(np.diff(t_s)))
    out = []
    for lag in lags_s:
        k = int(round(lag / dt))
        d = e[k:] - e[:-k]
        out.append(float(np.mean(d * d)) / lag)
    return float(np.mean(out))


def rest_ends(run, still_ms: float = 20.0) -> tuple[float, float, float]:
    """(start rest, motion, end rest) in s: the reads of exactly no motion at either end, less
    the ``still_ms`` stillness takes to be declared, and the time between."""
    tw = run.trajectory.read_twists()[1:]
    moving = np.flatnonzero(np.any(tw != 0.0, axis=1))
    dt = run.trajectory.read_period_us * 1e-6
    a, b = moving[0] * dt, (tw.shape[0] - 1 - moving[-1]) * dt
    return (max(0.0, a - still_ms * 1e-3), (moving[-1] - moving[0] + 1) * dt,
            max(0.0, b - still_ms * 1e-3))


def heading_bound(rest0_s: float, move_s: float, rest1_s: float, q_deg2_s: float,
                  arw_deg_sqrt_s: float, drift_dps_sqrt_s: float, step_s: float = 0.05) -> float:
    """deg: the final heading sd of the best estimate from all the data (the smoother's at
    the last read, which a causal filter can reach there): the gyro's angle (white rate
    noise ``arw``, its offset a random walk of ``drift`` from a start of prior sd 2 dps, the filter's), the mice's
    heading (a random walk of ``q``) while moving, and at rest the true turn 0. Exact
    Gaussian conditioning on a grid of ``step_s``."""
    parts = [(x, max(1, int(math.ceil(x / step_s))) if x > 0 else 0) for x in (rest0_s, move_s, rest1_s)]
    dt = np.concatenate([np.full(n, x / n) for x, n in parts if n])
    moving = np.concatenate([np.full(n, k == 1) for k, (_, n) in enumerate(parts) if n])
    M = dt.size
    # unknowns z: b0, drift steps (M), gyro angle noise (M), mice heading steps (M)
    var = np.concatenate([[2.0 ** 2], drift_dps_sqrt_s ** 2 * dt, arw_deg_sqrt_s ** 2 * dt,
                          q_deg2_s * dt])
    # b_k dt_k = (b0 + sum_{j<k} beta_j) dt_k
    A = np.zeros((M, 1 + 3 * M))
    A[:, 0] = dt
    A[:, 1:1 + M] = np.tril(np.ones((M, M)), -1) * dt[:, None]
    A[:, 1 + M:1 + 2 * M] = np.eye(M)
    A[:, 1 + 2 * M:] = -np.diag(moving.astype(float))  # y = gyro angle - mice heading (or 0 at rest)
    a = A[:, :1 + 2 * M].sum(axis=0)  # the target: the gyro's angle error at the end
    a = np.concatenate([a, np.zeros(M)])
    S = (A * var) @ A.T
    c = (A * var) @ a
    return math.sqrt(max(float(a @ (var * a) - c @ np.linalg.solve(S, c)), 0.0))


def limit_case(seed: int, drift: float | None, rest_s: float, bias: float | None,
               gyro: GyroModel | None = None) -> dict:
    """The no-stop drive of ``seed``: the told mice's heading random walk, the bound on the
    final heading sd it and the gyro allow, and the fusion (live) against it."""
    rig, run, reads = drive(seed, gyro, stops=False, drift=drift, rest_s=rest_s, bias=bias)
    t = run.t_us * 1e-6
    told = estimate(rig, informed(run, reads))
    q = heading_rw(told.yaw_rad - run.gt_yaw_rad, t)
    g = gyro or GyroModel()
    d = g.bias_rw_dps_per_sqrt_s if drift is None else drift
    arw = g.angle_random_walk_dps_per_sqrt_s(1e-3)
    r0, mv, r1 = rest_ends(run)
    # the mice the filter has (self-cal on, no gyro): their heading's wander about the truth
    # once the common scale is fitted (one before the floor change, one after)
    mice = estimate(rig, without_gyro(reads), EstimatorOptions(self_cal=SelfCalMode.ON))
    true_turn = np.diff(run.gt_yaw_rad, prepend=0.0)
    res = np.zeros_like(true_turn)
    for part in (t < 20.0 + max(0.0, rest_s - 0.2), t >= 20.0 + max(0.0, rest_s - 0.2)):
        k = float(mice.twists[part, 2] @ true_turn[part] / (true_turn[part] @ true_turn[part]))
        res[part] = mice.twists[part, 2] - k * true_turn[part]
    q_mice = heading_rw(np.cumsum(res), t, (2.0, 10.0, 30.0))
    told_live = replay(rig, informed(run, reads))
    xy, yaw, state = live(rig, reads, EstimatorOptions(self_cal=SelfCalMode.ON), seed)
    rms, fin, ate = figures(run, xy, yaw)
    err = float(np.degrees(yaw[-1] - run.gt_yaw_rad[-1]))
    return {"seed": seed, "q": q, "bound": heading_bound(r0, mv, r1, q, arw, d),
            "bound_start": heading_bound(r0, mv, 0.0, q, arw, d), "rests": (r0, r1),
            "q_mice": q_mice, "bound_mice": heading_bound(r0, mv, r1, q_mice, arw, d),
            "sd": state.heading_sd_deg, "final": err, "rms": rms,
            "ate": ate, "told_ate": figures(run, told_live.xy_mm, told_live.yaw_rad)[2],
            "bias_err": state.bias_dps - (g.bias_dps if bias is None else bias)}


def limit(seeds, drifts, rests, biases) -> None:
    """The no-stop limit study's table (``--limit``)."""
    print("| drift dps/sqrt(s) | start rest s | bias dps | seed | told mice RW deg/sqrt(s) | "
          "bound: final sd deg (start rest only) | self-cal mice RW, 2-30 s lags | bound with "
          "them | filter's final sd deg | final err deg | "
          "heading RMS deg | ATE mm (told) | bias err dps |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for d in drifts:
        for rest in rests:
            for b in biases:
                for s in seeds:
                    r = limit_case(s, d, rest, b)
                    print(f"| {d:g} | {rest:g} | {b:+g} | {s} | {math.sqrt(r['q']):.4f} | "
                          f"{r['bound']:.3f} ({r['bound_start']:.3f}) | "
                          f"{math.sqrt(r['q_mice']):.4f} | {r['bound_mice']:.3f} | {r['sd']:.3f} | "
                          f"{r['final']:+.3f} | {r['rms']:.3f} | {r['ate']:.1f} ({r['told_ate']:.1f}) | "
                          f"{r['bias_err']:+.4f} |", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_fusion", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="seed 1 only")
    ap.add_argument("--seeds", type=int, default=6, help="seeds 1..SEEDS (default 6)")
    ap.add_argument("--drift", type=float, default=None,
                    help="the gyro's bias random walk, dps/sqrt(s) (default kinesim.gyro's 0.005)")
    ap.add_argument("--limit", action="store_true",
                    help="the no-stop limit study: the bound on the final heading against the "
                         "fusion, per seed, over --drifts, --rests and --biases")
    ap.add_argument("--drifts", type=float, nargs="+", default=[0.005, 0.0])
    ap.add_argument("--rests", type=float, nargs="+", default=[0.2, 0.5, 1.0, 2.0])
    ap.add_argument("--biases", type=float, nargs="+", default=[0.6, -0.6])
    args = ap.parse_args(argv)
    seeds = range(1, 2 if args.quick else args.seeds + 1)
    if args.limit:
        limit(seeds, args.drifts, args.rests, args.biases)
        return 0
    groups = [(kind, stops, [case(s, stops, kind, args.drift) for s in seeds])
              for kind in ("random", "patrol") for stops in (True, False)]
    print("| drive, seed | path m | turn deg | " + " | ".join(
        f"{c}: hdg RMS / final deg, ATE mm" for c in COLUMNS) + " | fused ATE / told (batch, live) |")
    print("|---|---|---|" + "---|" * (len(COLUMNS) + 1))
    for kind, stops, rows in groups:
        name = f"{kind}, {'stop every 10 s' if stops else 'no stop'}"
        for r in rows:
            cells = " | ".join(_cell(r["rows"][c]) for c in COLUMNS)
            rb, rl = ratios(r)
            print(f"| {name}, {r['seed']} | {r['path_m']:.2f} | {r['turn_deg']:.0f} | {cells} | "
                  f"{rb:.2f}, {rl:.2f} |")
        worst = {c: np.max([r["rows"][c] for r in rows], axis=0) for c in COLUMNS}
        cells = " | ".join(_cell(worst[c]) for c in COLUMNS)
        rb, rl = np.max([ratios(r) for r in rows], axis=0)
        print(f"| {name}, worst | | | {cells} | {rb:.2f}, {rl:.2f} |")
    print()
    for kind, stops, rows in groups:
        print(f"{kind}, {'stops' if stops else 'no stop'}: the goal (heading RMS and final <= "
              f"{GOAL_DEG} deg, ATE <= {GOAL_RATIO:g}x told) met by batch "
              f"{sum(meets(r, 'fused') for r in rows)}/{len(rows)}, live "
              f"{sum(meets(r) for r in rows)}/{len(rows)}")
        for r in rows:
            s = r["live_state"]
            print(f"  seed {r['seed']} live: bias {s.bias_dps:+.4f} dps (sd {s.bias_sd_dps:.4f}), gyro "
                  f"scale {s.gyro_scale:.4f} (sd {s.gyro_scale_sd:.4f}), mice scale "
                  f"{s.mice_scale:.4f} (sd {s.mice_scale_sd:.4f}); flags {r['counts']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
