"""The sensor log of `mousepose replay --sensor-log`: per read, the frame flags by name, the
sensors used, and each sensor's state and residual, as CSV."""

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
