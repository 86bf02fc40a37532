"""Daemon cost: CPU seconds of `mousepose run` per second of stream, N = 1, 3, 8, at 1 kHz.

The rig is another process (`python -m mousepose.vrig.pty`, the real ELF in simavr, live), so
what is measured is the daemon alone, reading a tty as on a robot, with every output on:
capture, TUM, bag and DDS (loopback). The CPU time is read from /proc over a window that starts
after a warm-up (imports, DDS discovery and the start-up backlog are not counted), and divided
by the device time the daemon received in that window (from its capture), so a rig slowed
down by a loaded machine does not flatter the figure. Not a test: timings on a shared machine
are noisy; read the figure as a ratio to a core.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..io.rigfile import format_rig, load_rig
from ..protocol import decode_samples

CLK_TCK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK   # utime + stime


def _device_s(capture: Path) -> float:
    b = decode_samples(capture.read_bytes())
    if len(b) < 2:
        return 0.0
    return float((int(b.t_us[-1]) - int(b.t_us[0])) % (1 << 32)) * 1e-6


def _rig_file(n: int, tmp: Path) -> Path:
    builtin = {3: "paper3", 8: "ring8"}
    if n in builtin:
        return Path(builtin[n])
    rig = load_rig("ring8").replace(nonholonomic=True).subset(range(n))
    path = tmp / f"rig{n}.toml"
    path.write_text(format_rig(rig, header=f"first {n} sensors of ring8"))
    return path


def _pinned(cpu: int | None):
    """A preexec_fn that pins the child to one CPU (None: no pinning)."""
    if cpu is None:
        return None
    return lambda: os.sched_setaffinity(0, {cpu})


def measure(n: int, warmup_s: float = 4.0, window_s: float = 10.0, ros2: bool = True,
            extra: list[str] = (), pin: bool = False) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rig = _rig_file(n, tmp)
        total = warmup_s + window_s + 130
        url = f"sim://random?rig={rig}&duration_s={total + 5:g}"
        cpus = sorted(os.sched_getaffinity(0))
        pin = pin and len(cpus) >= 2
        bridge = subprocess.Popen([sys.executable, "-m", "mousepose.vrig.pty", url],
                                  stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                                  preexec_fn=_pinned(cpus[0] if pin else None))
        try:
            tty = bridge.stdout.readline().strip()
            out = tmp / "out"
            cmd = [sys.executable, "-m", "mousepose", "run", "--port", tty, "--rig", str(rig),
                   "--out", str(out), "--quiet", "--no-reconnect", "--duration", f"{total:g}",
                   *(["--ros2"] if ros2 else []), *extra]
            daemon = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                      text=True, preexec_fn=_pinned(cpus[-1] if pin else None))
            cap = out / "capture.bin"
            deadline = time.monotonic() + 120     # a loaded machine connects slowly
            while not cap.exists() and daemon.poll() is None and time.monotonic() < deadline:
                time.sleep(0.2)
            if not cap.exists():
                daemon.kill()
                raise SystemExit(f"bench_daemon: the daemon did not connect (N = {n}): "
                                 + (daemon.communicate()[1] or "").strip()[-300:])
            time.sleep(warmup_s)
            c0, d0 = _cpu_s(daemon.pid), _device_s(cap)
            time.sleep(window_s)
            c1, d1 = _cpu_s(daemon.pid), _device_s(cap)
            daemon.terminate()
            daemon.wait(timeout=60)
        finally:
            bridge.terminate()
            bridge.wait(timeout=30)
    stream_s = d1 - d0
    return {"n": n, "cpu_s": c1 - c0, "stream_s": stream_s,
            "cpu_per_stream_s": (c1 - c0) / stream_s if stream_s > 0 else float("nan")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench_daemon", description=__doc__.splitlines()[0])
    ap.add_argument("--sensors", type=int, nargs="*", default=[1, 3, 8])
    ap.add_argument("--window", type=float, default=10.0, help="measured seconds (default 10)")
    ap.add_argument("--no-ros2", action="store_true", help="without DDS (bag, TUM, capture only)")
    ap.add_argument("--publish-rate", type=float, metavar="HZ",
                    help="the daemon's --publish-rate (default: the daemon's, 50 Hz)")
    ap.add_argument("--pin", action="store_true",
                    help="the rig on the first CPU, the daemon on the last (on a robot the rig is "
                         "a separate board, not a process sharing the daemon's caches)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    extra = [] if args.publish_rate is None else ["--publish-rate", f"{args.publish_rate:g}"]
    rows = [measure(n, window_s=args.window, ros2=not args.no_ros2, extra=extra, pin=args.pin)
            for n in args.sensors]
    if args.json:
        print(json.dumps(rows))
        return 0
    rate = "" if args.publish_rate is None else f", published at {args.publish_rate:g} Hz"
    print("| N | daemon CPU per stream second (1 kHz, capture + TUM + bag"
          f"{'' if args.no_ros2 else ' + DDS'}{rate}) |")
    print("|---|---|")
    for r in rows:
        print(f"| {r['n']} | {100 * r['cpu_per_stream_s']:.1f} % of one core "
              f"({r['cpu_s']:.2f} CPU s over {r['stream_s']:.1f} s) |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
