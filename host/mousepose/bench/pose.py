"""Benchmarks (not tests): batch replay speed and the accuracy table on the simulator.

    tools/bench_pose            # prints frames/s (decode + pose, N = 8) and the ATE table
    tools/bench_pose --quick    # fewer seeds

Accuracy: the seed paper's three tests and the pivot on the paper's 3-sensor triangle with the
documented noise model (``mousepose.kinesim.sensors``), each clean and with faults (a frozen
sensor, a slipping one, an unplugged one, one after another). Estimators on the same data:
ours (``mousepose.pose.estimate``), the seed model (eq. 1-6, ``mousepose.pose.seed``) and the
ideal estimator (ours without fault detection, told which samples are faulty). All are given
the true rig (as after calibration). Simulation figures, not hardware.
"""

from __future__ import annotations

import argparse
import binascii
import time

import numpy as np

from .. import kinesim
from ..kinesim import Fault, FaultKind
from ..pose import EstimatorOptions, estimate
from ..pose.metrics import evaluate
from ..pose.seed import seed_estimate
from ..io.rigfile import load_rig

PAPER_ATE_MM = {"inverted_l": "30.95 (fusion); 39.24 / 86.07 (pairs)", "semicircle": "171.25",
                "zigzag": "-", "pivot": "- (~60 deg yaw error)"}
CASES = ("inverted_l", "zigzag", "semicircle", "pivot")


def fault_schedule(duration_s: float) -> list[Fault]:
    T = duration_s
    return [Fault(2, FaultKind.FROZEN, 0.15 * T, 0.35 * T),
            Fault(0, FaultKind.SLIPPING, 0.45 * T, 0.6 * T),
            Fault(1, FaultKind.UNPLUGGED, 0.7 * T, 0.85 * T)]


def accuracy(seeds=(1, 2, 3), options: EstimatorOptions | None = None,
             read_period_us: int = 1000, with_faults=(False, True)) -> list[dict]:
    rig = load_rig("paper3")
    rows = []
    for case in CASES:
        params = {"about_mm": tuple(rig.positions_mm[0])} if case == "pivot" else {}
        tr = kinesim.make(case, read_period_us=read_period_us, **params)
        for faulty in with_faults:
            res = {"ours": [], "seed": [], "ideal": []}
            for seed in seeds:
                faults = fault_schedule(tr.n_reads * tr.read_period_us * 1e-6) if faulty else []
                run = kinesim.simulate(rig, tr, faults=faults, seed=seed)
                t = run.t_us * 1e-6

                def ate(xy, yaw):
                    return evaluate(t, xy, yaw, t, run.gt_xy_mm, run.gt_yaw_rad).ate_mm

                ours = estimate(rig, run.reads(), options)
                ideal = estimate(rig, run.reads(), EstimatorOptions(robust=False), exclude=run.faulty)
                sxy, syaw, _ = seed_estimate(rig, run.dx_counts, run.dy_counts)
                res["ours"].append(ate(ours.xy_mm, ours.yaw_rad))
                res["ideal"].append(ate(ideal.xy_mm, ideal.yaw_rad))
                res["seed"].append(ate(sxy, syaw))
            rows.append({"case": case, "faults": faulty, "read_hz": 1e6 / read_period_us,
                         **{k: float(np.mean(v)) for k, v in res.items()}})
    return rows


def synth_capture(run) -> bytes:
    """SAMPLE frames of a simulated run, built with numpy (the bench must not time encoding)."""
    from cobs import cobs

    from ..protocol import LAYOUTS, ST_OK, ST_QFRESH, MsgType, build_body

    n = run.ok.shape[1]
    layout = LAYOUTS[MsgType.SAMPLE]
    rows = np.zeros(run.t_us.size, dtype=layout.dtype(n))
    rows["seq"] = np.arange(run.t_us.size) % 65536
    rows["t_us"] = run.t_us % (1 << 32)
    rows["n"] = n
    s = rows["sensors"]
    s["status"] = np.where(run.ok, ST_OK | ST_QFRESH, 0)
    s["x_counts"] = np.cumsum(run.dx_counts, axis=0)
    s["y_counts"] = np.cumsum(run.dy_counts, axis=0)
    s["quality"] = run.quality
    sensors = [dict(status=1, x_counts=0, y_counts=0, quality=0)] * n
    head = build_body(MsgType.SAMPLE, dict(seq=0, t_us=0, sensors=sensors))[:2]
    out = []
    raw = rows.tobytes()
    size = rows.dtype.itemsize
    for k in range(rows.size):
        rec = raw[k * size:(k + 1) * size]
        body = head + rec
        crc = binascii.crc_hqx(body, 0xFFFF)
        out.append(cobs.encode(body + bytes((crc & 0xFF, crc >> 8))))
    return b"\x00".join(out) + b"\x00"


def throughput(n_sensors: int = 8, duration_s: float = 100.0, repeat: int = 3) -> dict:
    from ..protocol import reads_from_batch
    from ..protocol import decode_samples

    rig = load_rig("ring8" if n_sensors == 8 else "paper3")
    run = kinesim.simulate(rig, kinesim.make("random", duration_s=duration_s), seed=1)
    data = synth_capture(run)
    best = {"decode": np.inf, "pose": np.inf, "total": np.inf}
    for _ in range(repeat):
        t0 = time.perf_counter()
        batch = decode_samples(data, n_sensors)
        reads = reads_from_batch(batch)
        t1 = time.perf_counter()
        estimate(rig, reads)
        t2 = time.perf_counter()
        best["decode"] = min(best["decode"], t1 - t0)
        best["pose"] = min(best["pose"], t2 - t1)
        best["total"] = min(best["total"], t2 - t0)
    f = run.t_us.size
    return {"frames": f, **{f"{k}_fps": f / v for k, v in best.items()}}


def live_latency(n_frames: int = 3000, chunk: int = 10) -> dict:
    """Per-frame time of the live path, N = 8, with a fault: one frame per call (``step``)
    and ``chunk`` frames per call (``feed``, what a daemon does with what arrived)."""
    from ..pose.live import LiveEstimator

    rig = load_rig("ring8")
    tr = kinesim.make("random", duration_s=n_frames / 1000.0)
    run = kinesim.simulate(rig, tr, faults=[Fault(3, FaultKind.FROZEN, 0.5, 2.0)], seed=1)
    live = LiveEstimator(rig)
    times = np.empty(run.t_us.size)
    for i in range(run.t_us.size):
        t0 = time.perf_counter()
        live.step(run.dx_counts[i], run.dy_counts[i], run.ok[i], run.overflow[i], run.quality[i],
                  t_us=int(run.t_us[i]))
        times[i] = time.perf_counter() - t0
    reads = run.reads()
    live = LiveEstimator(rig)
    t0 = time.perf_counter()
    for i in range(0, run.t_us.size, chunk):
        sl = slice(i, i + chunk)
        live.feed(type(reads)(t_us=reads.t_us[sl], dx_counts=reads.dx_counts[sl],
                              dy_counts=reads.dy_counts[sl], ok=reads.ok[sl],
                              overflow=reads.overflow[sl], quality=reads.quality[sl]))
    chunked = (time.perf_counter() - t0) / run.t_us.size
    return {"median_us": float(np.median(times) * 1e6), "p99_us": float(np.percentile(times, 99) * 1e6),
            "chunk": chunk, "chunked_us": chunked * 1e6}


def daemon_pose_path(n_sensors: int, n_frames: int = 3000, batch: int = 20) -> float:
    """Microseconds per frame of the daemon's pose path: decoded SAMPLE fields into
    ``protocol.SampleReads``, ``batch`` frames at a time into ``LiveEstimator.steps`` (what
    ``mousepose run`` does every ~20 ms at 1 kHz)."""
    from ..pose.live import LiveEstimator
    from ..protocol import SampleReads, decode_bytes

    rig = load_rig("ring8" if n_sensors == 8 else "paper3")
    run = kinesim.simulate(rig, kinesim.make("random", duration_s=n_frames / 1000.0), seed=1)
    events, _ = decode_bytes(synth_capture(run))
    frames = [(int(e.fields["t_us"]), e.fields["sensors"]) for e in events if e.ok]
    reads, live = SampleReads(rig.n_sensors), LiveEstimator(rig)
    t0 = time.perf_counter()
    for k, (t_us, sensors) in enumerate(frames):
        reads.add(t_us, sensors)
        if k % batch == batch - 1:
            live.steps(reads.take())
    live.steps(reads.take())
    return (time.perf_counter() - t0) / len(frames) * 1e6


def figures(out_dir: str) -> list[str]:
    """The paper's figures from the simulator: trajectory with sensor tracks, pose against time,
    health strip (inverted L and semicircle with the fault schedule)."""
    from pathlib import Path

    from ..io import plots
    from ..io.tum import TumTrajectory

    rig = load_rig("paper3")
    out = []
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    for case in ("inverted_l", "semicircle"):
        tr = kinesim.make(case)
        run = kinesim.simulate(rig, tr, faults=fault_schedule(tr.n_reads * 1e-3), seed=1)
        est = estimate(rig, run.reads())
        t = run.t_us * 1e-6
        e = TumTrajectory(t, est.xy_mm, est.yaw_rad)
        g = TumTrajectory(t, run.gt_xy_mm, run.gt_yaw_rad)
        ate = evaluate(t, est.xy_mm, est.yaw_rad, t, run.gt_xy_mm, run.gt_yaw_rad).ate_mm
        path = str(Path(out_dir) / f"{case}.png")
        plots.save_eval_figure(path, e, g, title=f"{case} (simulation, faults): ATE {ate:.2f} mm",
                               positions_mm=rig.positions_mm, health=(est.sensor_state, est.flags))
        out.append(path)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_pose", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--figures", metavar="DIR", help="also write the figures (PNG) there")
    args = ap.parse_args(argv)
    tp = throughput(duration_s=30.0 if args.quick else 100.0)
    print(f"batch replay, N = 8, {tp['frames']} frames, one core:")
    print(f"  decode {tp['decode_fps']:,.0f} frames/s   pose {tp['pose_fps']:,.0f} frames/s   "
          f"decode + pose {tp['total_fps']:,.0f} frames/s")
    lat = live_latency(1000 if args.quick else 3000)
    print(f"live path, N = 8: {lat['median_us']:.0f} us per frame one at a time (median; p99 "
          f"{lat['p99_us']:.0f} us), {lat['chunked_us']:.0f} us per frame fed {lat['chunk']} at a time")
    dp = {n: daemon_pose_path(n, 1000 if args.quick else 3000) for n in (3, 8)}
    print(f"daemon pose path (SAMPLE fields -> SampleReads -> LiveEstimator, 20 frames a batch): "
          f"N = 3 {dp[3]:.0f} us, N = 8 {dp[8]:.0f} us per frame")
    seeds = (1,) if args.quick else (1, 2, 3)
    rows = accuracy(seeds=seeds)
    # the seed model's small-angle steps and previous-heading integration show at slower reads
    rows += accuracy(seeds=seeds, read_period_us=10_000, with_faults=(False,))
    print()
    print("| test (simulation, paper3 rig) | reads/s | faults | ours ATE mm | seed model eq.1-6 | ideal | ours/ideal | paper hardware ATE mm |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['read_hz']:.0f} | {'yes' if r['faults'] else 'no'} | {r['ours']:.2f} | {r['seed']:.2f} | "
              f"{r['ideal']:.2f} | {r['ours'] / r['ideal']:.2f} | {PAPER_ATE_MM[r['case']]} |")
    if args.figures:
        for path in figures(args.figures):
            print(f"figure: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
