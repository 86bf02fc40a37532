"""`./tools/demo`: the main job, end to end, on the virtual rig, with no hardware.
(`./tools/demo journey`: the README's journey from parts to a calibrated rig, ``journey.py``.)

The real firmware ELF runs in simavr with three emulated FCT3065 chips moved along the seed
paper's first test (inverted L: 300 mm, turn -90 deg, 300 mm). `mousepose run` talks to it
through the `sim://` port exactly as to a MEGA on /dev/ttyACM0, live and paced to real time;
then `mousepose eval` scores the estimate against the simulator's ground truth and
`mousepose replay` redraws the run with every sensor's track and health. Everything lands in
``out/demo/``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAPER_ATE_MM = {"inverted_l": "30.95", "semicircle": "171.25"}


def _cmd(args: list[str], capture: bool = False) -> str:
    print("$ mousepose " + " ".join(shlex.quote(a) for a in args), flush=True)
    proc = subprocess.run([sys.executable, "-m", "mousepose", *args], text=True,
                          stdout=subprocess.PIPE if capture else None)
    if proc.returncode != 0:
        raise SystemExit(f"demo: `mousepose {args[0]}` failed (exit {proc.returncode})")
    return proc.stdout or ""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["journey"]:    # ./tools/demo journey [DIR]: the README's journey, checked
        from . import journey

        return journey.main(argv[1:])
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trajectory", default="inverted_l",
                   help="inverted_l, semicircle, zigzag, pivot, random (default inverted_l)")
    p.add_argument("--rig", default="paper3", help="built-in rig or rig file (default paper3)")
    p.add_argument("--speed", default="live", help="live (real time, default) or fast")
    p.add_argument("--out", default=str(ROOT / "out" / "demo"))
    args = p.parse_args(argv)

    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    print("mousepose demo: the real firmware in simavr, emulated sensors, the live daemon\n",
          flush=True)

    from .vrig.rigproc import build_rig_harness, firmware_for
    from .io.rigfile import load_rig

    t0 = time.monotonic()
    n = load_rig(args.rig).n_sensors
    firmware_for(n)
    build_rig_harness()
    print(f"firmware ELF (N = {n}) and simavr rig harness ready ({time.monotonic() - t0:.1f} s)\n",
          flush=True)

    gt = out / "gt.tum"
    url = f"sim://{args.trajectory}?rig={args.rig}&speed={args.speed}&end=close&gt={gt}"
    t1 = time.monotonic()
    _cmd(["run", "--port", url, "--rig", args.rig, "--out", str(out), "--no-reconnect"])
    run_s = time.monotonic() - t1
    print()
    metrics = json.loads(_cmd(["eval", str(out / "pose.tum"), str(gt), "--json", "--plot",
                               str(out / "eval.png")], capture=True))
    _cmd(["replay", "--rig", args.rig, "--capture", str(out / "capture.bin"), "--tum",
          str(out / "replay.tum"), "--sensor-log", str(out / "sensors.csv"), "--plot",
          str(out / "replay.png"), "--gt", str(gt)])
    decoded = json.loads(_cmd(["decode", str(out / "capture.bin"), "--summary"],
                              capture=True))["counters"]

    paper = PAPER_ATE_MM.get(args.trajectory)
    print("\nsummary")
    print(f"  trajectory     {args.trajectory} on rig {args.rig} ({n} sensors), {run_s:.1f} s live")
    print(f"  frames         {decoded['frames_ok']} ok, {decoded['errors']['CRC_MISMATCH']} CRC "
          f"errors, {decoded['frames_lost']} lost")
    print(f"ATE {metrics['ate_mm']:.2f} mm")
    if paper:
        print(f"  seed paper     {paper} mm ATE on its hardware for this test (ours: simulation)")
    print(f"  RPE (100 mm)   {metrics['rpe_mm']:.2f} mm")
    print(f"  final yaw err  {metrics['final_yaw_err_deg']:+.2f} deg")
    print(f"  files          {out}/: capture.bin pose.tum gt.tum bag/ eval.png replay.png "
          "sensors.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
