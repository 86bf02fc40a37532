"""Self-calibration figures (not tests): off / track / on per scale case, against the estimator
told the true scale, batch (smoothed) and live (causal), and the bench_pose cases with it on.

    tools/bench_selfcal            # 3 seeds
    tools/bench_selfcal --quick    # 1 seed

Cases on the paper3 rig, 20 s random drive (about 1.7 m), the documented noise model:
drift (sensor 0 scale 1.00 -> 1.08 over the run, quality unchanged), step (sensor 0 -5 % from
10 s on, IMAGE_QUALITY 100 -> 60), height1 (sensor 1 1 mm higher over 5-15 s: -3 %, quality
-15), height_all (all three 1 mm higher over 5-15 s: the common scale, invisible to redundancy).
"""

from __future__ import annotations

import argparse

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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_selfcal", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    seeds = (1,) if args.quick else (1, 2, 3)
    rows = [case_rows(name, seeds) for name in CASES]
    print_table(rows)
    for r in rows:
        for m in sorted(set(r["events"])):
            print(f"{r['case']}: {m}")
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
