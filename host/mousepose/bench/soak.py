"""``tools/soak``: hours of the daemon on the virtual rig through a pty, with sensor faults,
line outages, device reboots and line noise; RSS and open files over time, frames and motion
lost, the final pose error. Not a test: a long run and its figures.

The daemon runs as its own process (``mousepose run --port /dev/pts/N``), exactly as on a
robot; this process hosts the rig and the pty and samples ``/proc/<pid>`` every
``--sample-s``. Memory growth is the slope of RSS over the run after the warm-up.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from ..io.tum import read_tum
from ..pose.metrics import evaluate
from ..vrig.pty import bridge


def schedule(minutes: float, seed: int) -> dict:
    """Faults, reboots and outages spread over the run (seconds of rig time)."""
    rng = np.random.default_rng(seed)
    total = minutes * 60.0
    every = lambda period: np.arange(period / 2, total - 5.0, period)  # noqa: E731
    faults = [f"{int(rng.integers(0, 3))}:unplugged:{t:.1f}-{t + 1.5:.1f}" for t in every(97.0)]
    reboots = [round(float(t), 1) for t in every(173.0)]
    outages = [(float(t), float(t) + 5.0) for t in every(131.0)]  # > the 2 s link timeout
    return {"total_s": total, "faults": faults, "reboots": reboots, "outages": outages}


def _proc_figures(pid: int) -> tuple[float, int]:
    """(RSS in MB, open file descriptors) of a process."""
    rss_kb = 0
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                rss_kb = int(line.split()[1])
    return rss_kb / 1024.0, len(os.listdir(f"/proc/{pid}/fd"))


def run(minutes: float, out: Path, seed: int, sample_s: float, noise: float) -> dict:
    plan = schedule(minutes, seed)
    gt = out / "gt.tum"
    url = (f"sim://random?rig=paper3&speed=live&duration_s={plan['total_s']:.0f}&seed={seed}"
           f"&gt={gt}&flip={noise}&drop={noise}&end=close"
           + "".join(f"&fault={f}" for f in plan["faults"])
           + (f"&reboot_at={','.join(str(t) for t in plan['reboots'])}" if plan["reboots"] else ""))
    start = [None]

    def passing() -> bool:
        if start[0] is None:
            return True
        t = time.monotonic() - start[0]
        return not any(a <= t < b for a, b in plan["outages"])

    paths: list[str] = []
    th = threading.Thread(target=bridge, args=(url, paths.append, passing), daemon=True)
    th.start()
    while not paths:
        time.sleep(0.05)
    start[0] = time.monotonic()
    log = open(out / "daemon.log", "w")
    daemon = subprocess.Popen([sys.executable, "-m", "mousepose", "run", "--port", paths[0],
                               "--rig", "paper3", "--out", str(out / "run"), "--quiet"],
                              stdout=log, stderr=subprocess.STDOUT)
    samples = []
    try:
        while daemon.poll() is None and th.is_alive():
            t = time.monotonic() - start[0]
            try:
                rss, fds = _proc_figures(daemon.pid)
            except OSError:
                break
            samples.append((t, rss, fds))
            print(f"soak: t={t:7.0f} s  RSS {rss:7.1f} MB  open files {fds}", flush=True)
            time.sleep(sample_s)
    finally:
        if daemon.poll() is None:
            daemon.send_signal(signal.SIGINT)
            try:
                daemon.wait(timeout=60)
            except subprocess.TimeoutExpired:
                daemon.kill()
        log.close()
    return summarise(plan, samples, out)


def summarise(plan: dict, samples: list, out: Path) -> dict:
    s = np.array(samples) if samples else np.zeros((0, 3))
    warm = s[s[:, 0] >= min(120.0, 0.2 * plan["total_s"])] if len(s) else s
    slope = float(np.polyfit(warm[:, 0], warm[:, 1], 1)[0] * 3600) if len(warm) >= 3 else None
    text = (out / "daemon.log").read_text()
    stopped = [line for line in text.splitlines() if line.startswith("stopped:")]
    result = {
        "minutes": plan["total_s"] / 60.0, "faults": len(plan["faults"]),
        "reboots_planned": len(plan["reboots"]), "outages_planned": len(plan["outages"]),
        "rss_mb_first": float(s[0, 1]) if len(s) else None,
        "rss_mb_last": float(s[-1, 1]) if len(s) else None,
        "rss_mb_per_hour_after_warmup": slope,
        "open_files_min_max": [int(s[:, 2].min()), int(s[:, 2].max())] if len(s) else None,
        "daemon_stopped_line": stopped[-1] if stopped else None,
        "link_lost_lines": text.count("link lost"), "reboot_lines": text.count("device rebooted"),
    }
    try:
        est, gt = read_tum(out / "run" / "pose.tum"), read_tum(out / "gt.tum")
        res = evaluate(est.t_s, est.xy_mm, est.yaw_rad, gt.t_s, gt.xy_mm, gt.yaw_rad)
        result["ate_mm"] = res.ate_mm
        result["final_pose_error_mm"] = float(np.linalg.norm(est.xy_mm[-1] - gt.xy_mm[-1]))
    except Exception as exc:  # noqa: BLE001 - a soak reports what it could not measure
        result["pose_error"] = f"not measured: {exc}"
    return result


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=30.0, help="length of the run (default 30)")
    p.add_argument("--out", help="directory for the run's files (default: a temporary one)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--sample-s", type=float, default=10.0, help="RSS/open-files sampling period")
    p.add_argument("--noise", type=float, default=2e-5, help="per-byte flip and drop probability")
    args = p.parse_args(argv)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="mousepose-soak-"))
    out.mkdir(parents=True, exist_ok=True)
    result = run(args.minutes, out, args.seed, args.sample_s, args.noise)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
