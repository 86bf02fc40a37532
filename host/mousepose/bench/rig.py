"""Virtual-rig figures (not tests), for N = 1, 3, 8, from simulated cycle counts:

- sensor-read time per tick: the lock-step reads of MOTION_STATUS, DELTA_X, DELTA_Y of every
  sensor (first SCLK edge to the last of the three), and all bus traffic of the tick (with the
  one maintenance read: PRODUCT_ID1 or IMAGE_QUALITY);
- inter-sensor skew: spread of the MOTION_STATUS latch instants of the sensors in one tick;
- CPU load per tick: the firmware's busy probe (the tick's work, with the UART interrupts that
  nest into it) over the tick period, with the full 1 kHz SAMPLE stream on the UART. The TX
  interrupts that run between ticks (one per byte sent) come on top; see the README;
- simulated speed of the rig: simulated seconds per wall second of ``harness/rig.c`` in fast
  mode, moving along a trajectory (the one wall-clock figure; it depends on the machine).

    python -m mousepose.vrig.bench [--markdown]
"""

from __future__ import annotations

import argparse

from ..kinesim import NoiseModel
from ..vrig import motion, smoke
from ..vrig.protocol_sim import _rig_for
from ..vrig.rigproc import CYCLES_PER_US, firmware_for, run_batch

BOOT_MS = 330
TICK_CYCLES = 16_000
SENSOR_COUNTS = (1, 3, 8)


def tick_figures(n: int) -> dict[str, float]:
    """Cycle-exact figures of the steady 1 kHz stream, ticks 20 ms into it."""
    start = smoke.ms_to_cycles(BOOT_MS + 20)
    st = smoke.run(firmware_for(n), n, start + smoke.ms_to_cycles(200),
                   measure_from=start).stats
    us = 1 / CYCLES_PER_US
    return {
        "motion_read_us": st["motion_read_cycles_mean"] * us,
        "bus_us": st["bus_cycles_mean"] * us,
        "skew_ns_max": st["latch_skew_ns_max"],
        "busy_us_mean": st["busy_cycles_mean"] * us,
        "busy_us_max": st["busy_cycles_max"] * us,
        "cpu_load_mean": st["busy_cycles_mean"] / TICK_CYCLES,
        "cpu_load_max": st["busy_cycles_max"] / TICK_CYCLES,
        "ticks": st["ticks_measured"],
    }


def rig_figures(n: int, run_s: float = 5.0) -> dict[str, float]:
    """Streaming harness in fast mode, robot moving: simulated seconds per wall second."""
    plan = motion.plan("random", _rig_for(n), noise=NoiseModel(), duration_s=run_s + 1.0)
    rp = run_batch(plan, stop_us=plan.lead_us + int(run_s * 1e6))
    return {"sim_speed": rp.stats["cycles"] / rp.stats["f_cpu"] / rp.stats["wall_s"]}


def figures() -> dict[int, dict[str, float]]:
    return {n: {**tick_figures(n), **rig_figures(n)} for n in SENSOR_COUNTS}


def markdown(figs: dict[int, dict[str, float]]) -> str:
    rows = [
        "| N | sensor reads (3 registers, all sensors) | all bus traffic per tick | skew | "
        "tick work mean / max | CPU load per tick mean / max | rig speed (sim s / wall s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for n, f in figs.items():
        rows.append(
            f"| {n} | {f['motion_read_us']:.1f} us | {f['bus_us']:.1f} us | "
            f"{f['skew_ns_max']:.0f} ns | {f['busy_us_mean']:.0f} / {f['busy_us_max']:.0f} us | "
            f"{100 * f['cpu_load_mean']:.1f} % / {100 * f['cpu_load_max']:.1f} % | "
            f"{f['sim_speed']:.1f}x |")
    return "\n".join(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--markdown", action="store_true", help="print the README table only")
    args = p.parse_args(argv)
    figs = figures()
    if args.markdown:
        print(markdown(figs))
        return 0
    for n, f in figs.items():
        print(f"N={n}: " + "  ".join(f"{k}={v:.4g}" for k, v in f.items()))
    print()
    print(markdown(figs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
