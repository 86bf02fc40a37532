"""The logs of `mousepose replay`: the sensor log (``--sensor-log``: per read, the frame flags
by name, the sensors used, each sensor's state and residual) and the self-calibration log
(``--self-cal-log``), as CSV."""

from __future__ import annotations

import numpy as np

from ..pose import Estimate, FrameFlag, SensorState


def health_csv(est: Estimate, n_sensors: int) -> str:
    """Per-row health: flags by name, sensors used, and each sensor's state and residual."""
    names = ["t_us", "flags", "held", "inconsistent", "gap_bridged", "unobserved", "n_used"]
    names += [f"s{i}_state" for i in range(n_sensors)]
    names += [f"s{i}_resid_mm" for i in range(n_sensors)]
    names += ["sigma_x_mm", "sigma_y_mm", "sigma_yaw_rad"]
    f = est.flags.astype(np.int64)
    sd = np.sqrt(np.clip(np.diagonal(est.twist_cov, axis1=1, axis2=2), 0, np.inf))
    cols = [
        est.t_us.astype(np.int64).astype(str),
        f.astype(str),
        ((f & FrameFlag.HELD) != 0).astype(int).astype(str),
        ((f & FrameFlag.INCONSISTENT) != 0).astype(int).astype(str),
        ((f & FrameFlag.GAP_BRIDGED) != 0).astype(int).astype(str),
        ((f & FrameFlag.UNOBSERVED) != 0).astype(int).astype(str),
        est.n_used.astype(str),
    ]
    state_names = np.array([s.name.lower() for s in SensorState])
    cols += [state_names[est.sensor_state[:, i]] for i in range(n_sensors)]
    cols += [np.char.mod("%.4f", est.residual_mm[:, i]) for i in range(n_sensors)]
    cols += [np.char.mod("%.3g", sd[:, k]) for k in range(3)]
    rows = np.column_stack(cols)
    return ",".join(names) + "\n" + "\n".join(",".join(r) for r in rows) + "\n"


def self_cal_csv(report, n_sensors: int) -> str:
    """Self-calibration log: one ``estimate`` row per block (status: none / used / rejected,
    i.e. too little motion, an update, a fault), one ``event`` row per surface change, whose
    scale column is the factor the sensor's scale changed by there."""
    names = ["t_us", "kind", "status"]
    for i in range(n_sensors):
        names += [f"s{i}_scale", f"s{i}_sigma"]
    has_k = report.speed_k_rel is not None   # each sensor's k relative to the others' (per m/s)
    for i in range(n_sensors if has_k else 0):
        names += [f"s{i}_speed_k_rel", f"s{i}_speed_k_sigma"]
    names.append("message")
    status = np.array(["none", "used", "rejected"])[report.status]
    lines = [",".join(names)]
    for k in range(report.t_us.size):
        vals = [f"{report.scale_rel[k, i]:.5f},{report.sigma_rel[k, i]:.5f}" for i in range(n_sensors)]
        if has_k:
            vals += [f"{report.speed_k_rel[k, i]:+.5f},{report.speed_k_sigma[k, i]:.5f}"
                     for i in range(n_sensors)]
        lines.append(f"{report.t_us[k]},estimate,{status[k]}," + ",".join(vals) + ",")
    for ev in report.events:
        vals = ["," if i != ev.sensor else f"{1 + ev.scale_change:.5f},{ev.sigma:.5f}"
                for i in range(n_sensors)] + [","] * (n_sensors if has_k else 0)
        lines.append(f"{ev.t_us},event,," + ",".join(vals) + f",{ev.message().replace(',', ';')}")
    return "\n".join(lines) + "\n"


GYRO_COLUMNS = ("t_us", "bias_dps", "bias_sd_dps", "gyro_scale", "gyro_scale_sd", "mice_scale",
                "mice_scale_sd", "heading_sd_deg")


def gyro_csv(report) -> str:
    """Gyro fusion log (``fusion.GyroReport``): one row per block, the filter's state after it."""
    lines = [",".join(GYRO_COLUMNS)]
    for s in report.states:
        lines.append(f"{s.t_us},{s.bias_dps:.5f},{s.bias_sd_dps:.5f},{s.gyro_scale:.6f},"
                     f"{s.gyro_scale_sd:.6f},{s.mice_scale:.6f},{s.mice_scale_sd:.6f},"
                     f"{s.heading_sd_deg:.4f}")
    return "\n".join(lines) + "\n"
