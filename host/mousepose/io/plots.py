"""Figures (matplotlib, imported lazily): the seed paper's Fig. 5/6/7, better.

- ``trajectory``: the estimate against the reference, with each sensor's own track (where it
  went over the floor), start and end marked, equal axes, in mm.
- ``pose_vs_time``: x, y (mm) and yaw (deg) against time, estimate and reference.
- ``health_strip``: one row per sensor coloured by its state each read (used, not ok,
  overflow, inconsistent...), and a row of frame flags (held, inconsistent, gap bridged).
"""

from __future__ import annotations

import numpy as np

from ..errors import UserError
from .atomic import atomic_target


class PlotError(UserError):
    """matplotlib is missing or the figure cannot be written (one line for the user)."""


def check_path(path) -> None:
    """Refuse a figure path that cannot work (no such directory, a format matplotlib does not
    write) before a command writes anything else."""
    from pathlib import Path

    p = Path(path)
    if not p.parent.is_dir():
        raise PlotError(f"{path}: no such directory: {p.parent}")
    plt = _plt()
    formats = plt.figure().canvas.get_supported_filetypes()
    plt.close("all")
    if p.suffix.lstrip(".").lower() not in formats:
        raise PlotError(f"{path}: cannot write a figure as {p.suffix or 'a file without suffix'!r}; "
                        f"use one of {', '.join('.' + f for f in sorted(formats))}")


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - matplotlib is a dependency
        raise PlotError(f"plots need matplotlib: {exc}") from None
    return plt


def sensor_tracks_mm(xy_mm, yaw_rad, positions_mm):
    """(F, N, 2) floor position of every sensor point for the body poses given."""
    c, s = np.cos(yaw_rad)[:, None], np.sin(yaw_rad)[:, None]
    px, py = positions_mm[None, :, 0], positions_mm[None, :, 1]
    out = np.empty((len(yaw_rad), positions_mm.shape[0], 2))
    out[..., 0] = xy_mm[:, None, 0] + c * px - s * py
    out[..., 1] = xy_mm[:, None, 1] + s * px + c * py
    return out


def trajectory(ax, xy_mm, ref_xy_mm=None, sensor_tracks=None, label="estimate", ref_label="reference"):
    if ref_xy_mm is not None:
        ax.plot(ref_xy_mm[:, 0], ref_xy_mm[:, 1], "k--", lw=1.5, label=ref_label)
    if sensor_tracks is not None:
        for i in range(sensor_tracks.shape[1]):
            ax.plot(sensor_tracks[:, i, 0], sensor_tracks[:, i, 1], lw=0.7, alpha=0.6, label=f"sensor {i}")
    ax.plot(xy_mm[:, 0], xy_mm[:, 1], "C3", lw=1.8, label=label)
    ax.plot(xy_mm[:1, 0], xy_mm[:1, 1], "go", ms=5)
    ax.plot(xy_mm[-1:, 0], xy_mm[-1:, 1], "rs", ms=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def pose_vs_time(axes, t_s, xy_mm, yaw_rad, ref=None):
    names = ("x [mm]", "y [mm]", "yaw [deg]")
    vals = (xy_mm[:, 0], xy_mm[:, 1], np.degrees(yaw_rad))
    for k, ax in enumerate(axes):
        if ref is not None:
            rt, rxy, ryaw = ref
            rv = (rxy[:, 0], rxy[:, 1], np.degrees(ryaw))[k]
            ax.plot(rt, rv, "k--", lw=1.2, label="reference")
        ax.plot(t_s, vals[k], "C3", lw=1.2, label="estimate")
        ax.set_ylabel(names[k])
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(fontsize=7)


def health_strip(ax, t_s, sensor_state, flags):
    from matplotlib.colors import ListedColormap

    from ..pose import FrameFlag, SensorState

    colours = ["#4caf50", "#9e9e9e", "#ff9800", "#03a9f4", "#e53935", "#7e57c2", "#795548"]
    n = sensor_state.shape[1]
    img = np.vstack([sensor_state.T.astype(float), np.zeros((1, len(t_s)))])
    f = flags.astype(int)
    img[-1] = np.where(f & FrameFlag.HELD, 1, np.where(f & FrameFlag.INCONSISTENT, 4,
                       np.where(f & FrameFlag.GAP_BRIDGED, 2, 0)))
    ext = (t_s[0], t_s[-1] if len(t_s) > 1 else t_s[0] + 1, n + 0.5, -0.5)
    ax.imshow(img, aspect="auto", interpolation="nearest", extent=ext,
              cmap=ListedColormap(colours), vmin=-0.5, vmax=len(colours) - 0.5)
    ax.set_yticks(range(n + 1), [f"s{i}" for i in range(n)] + ["pose"])
    ax.set_xlabel("t [s]")
    handles = [__import__("matplotlib.patches", fromlist=["Patch"]).Patch(color=colours[s.value], label=s.name.lower())
               for s in SensorState]
    ax.legend(handles=handles, fontsize=6, ncol=len(handles), loc="upper center", bbox_to_anchor=(0.5, -0.35))


def error_coloured(ax, xy_mm, err_mm):
    """The compared estimate poses coloured by their position error (evo's colour map plot)."""
    sc = ax.scatter(xy_mm[:, 0], xy_mm[:, 1], c=err_mm, s=4, cmap="viridis", zorder=3)
    ax.figure.colorbar(sc, ax=ax, label="position error [mm]", shrink=0.8)


def error_vs_time(ax, t_s, err_mm):
    ax.plot(t_s, err_mm, "C0", lw=1.0)
    rms = float(np.sqrt(np.mean(np.asarray(err_mm) ** 2)))
    ax.axhline(rms, color="C1", lw=1.0, ls="--", label=f"RMS (ATE) {rms:.2f} mm")
    ax.set_ylabel("error [mm]")
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)


def save_eval_figure(path, est, gt, title="", positions_mm=None, health=None, error=None):
    """Trajectory + x/y/yaw against time (+ health strip) for TumTrajectory-like est and gt
    (gt may be None); ``health`` = (sensor_state (F, N), flags (F,)) adds the health strip;
    ``error`` = (t_s, err_mm, xy_mm) of the compared poses colours the trajectory by error and
    adds an error-over-time panel."""
    plt = _plt()
    extra = [x for x in (health, error) if x is not None]
    rows = 3 + len(extra)
    fig = plt.figure(figsize=(11, 6.5 + 1.6 * len(extra)))
    gs = fig.add_gridspec(rows, 2, width_ratios=(1.1, 1.0))
    ax_traj = fig.add_subplot(gs[:3, 0])
    tracks = None
    if positions_mm is not None:
        tracks = sensor_tracks_mm(est.xy_mm, est.yaw_rad, np.asarray(positions_mm))
    trajectory(ax_traj, est.xy_mm, None if gt is None else gt.xy_mm, tracks)
    if error is not None:
        error_coloured(ax_traj, error[2], error[1])
    axes = [fig.add_subplot(gs[k, 1]) for k in range(3)]
    ref = None if gt is None else (gt.t_s, gt.xy_mm, gt.yaw_rad)
    pose_vs_time(axes, est.t_s, est.xy_mm, est.yaw_rad, ref)
    row = 3
    if health is not None:
        health_strip(fig.add_subplot(gs[row, :]), est.t_s, *health)
        row += 1
    if error is not None:
        error_vs_time(fig.add_subplot(gs[row, :]), error[0], error[1])
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    try:
        with atomic_target(path) as tmp:
            fig.savefig(tmp, dpi=110)
    except (OSError, ValueError) as exc:
        raise PlotError(f"{path}: cannot write figure: {exc}") from None
    finally:
        plt.close(fig)
