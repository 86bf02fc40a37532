"""Calibration of each sensor's scale, mount angle and position (numpy only).

Runs: *straight* pushes of known length along body x, and *spins* of known angle about the base
origin. For one sensor, with ``v`` its total counts over a run after the (known) flip, written
as a complex number, and ``z = k e^{-i angle}`` (k = counts per mm):

    straight of length L:      v = z L                (the sensor moved L along body x)
    spin of angle Theta:       v = z i Theta p         (p = x + i y, its position)

so with ``w = z p`` both are *linear*: ``z`` from the straights and ``w`` from the spins by
complex least squares over all runs; then ``scale = |z| 25.4 / cpi``, ``angle = -arg z`` and
``p = w / z``. Residuals are reported per sensor and run. At least one straight run is needed
for scale and angle, and one spin run for the positions; samples flagged not-ok make a run
unusable for that sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .rig import MM_PER_INCH, Rig


class CalibrationError(ValueError):
    """The runs cannot determine a parameter (missing run kind, a sensor never usable...)."""


@dataclass(frozen=True)
class Run:
    kind: str  # "straight" or "spin"
    amount: float  # length_mm for straight, angle_rad for spin
    dx_counts: np.ndarray  # (F, N)
    dy_counts: np.ndarray
    ok: np.ndarray | None = None  # (F, N)
    label: str = ""


@dataclass(frozen=True)
class Calibration:
    rig: Rig
    residual_counts: np.ndarray  # (runs, N) norm of each run's residual, nan: run unusable
    residual_rel: np.ndarray  # (runs, N) residual / measured counts
    labels: tuple[str, ...]


def _flipped_total(rig: Rig, run: Run) -> tuple[np.ndarray, np.ndarray]:
    dx = np.asarray(run.dx_counts, float)
    dy = np.asarray(run.dy_counts, float)
    if dx.ndim != 2 or dx.shape[1] != rig.n_sensors or dy.shape != dx.shape:
        raise CalibrationError(f"run {run.label or run.kind}: counts do not match the rig's {rig.n_sensors} sensors")
    ok = np.ones(dx.shape, bool) if run.ok is None else np.asarray(run.ok, bool)
    usable = ok.all(axis=0)
    fy = np.where(rig.flip_y, -1.0, 1.0)
    v = dx.sum(axis=0) + 1j * fy * dy.sum(axis=0)
    return v, usable


def calibrate(nominal: Rig, runs: list[Run]) -> Calibration:
    """Least-squares scale, angle and position of every sensor (flip and cpi from ``nominal``)."""
    straights = [r for r in runs if r.kind == "straight"]
    spins = [r for r in runs if r.kind == "spin"]
    if not straights:
        raise CalibrationError("no straight run: scale and mount angle cannot be determined (give --straight RUN.csv:LENGTH_MM)")
    if not spins:
        raise CalibrationError("no spin run: sensor positions cannot be determined (give --spin RUN.csv:TURNS)")
    for r in runs:
        if not (math.isfinite(r.amount) and r.amount != 0):
            raise CalibrationError(f"run {r.label or r.kind}: its length/angle must be non-zero")
    N = nominal.n_sensors
    tot = [_flipped_total(nominal, r) for r in runs]
    z = np.zeros(N, complex)
    w = np.zeros(N, complex)
    for i in range(N):
        num = den = 0.0
        for r, (v, us) in zip(runs, tot):
            if r.kind == "straight" and us[i]:
                num = num + r.amount * v[i]
                den += r.amount**2
        if den == 0:
            raise CalibrationError(f"sensor {i}: not-ok in every straight run, its scale and angle cannot be determined")
        z[i] = num / den
        if abs(z[i]) * max(abs(r.amount) for r in straights) < 10:
            raise CalibrationError(f"sensor {i}: (almost) no counts in the straight runs: frozen or unplugged?")
        num = den = 0.0
        for r, (v, us) in zip(runs, tot):
            if r.kind == "spin" and us[i]:
                a = 1j * r.amount
                num = num + np.conj(a) * v[i]
                den += abs(a) ** 2
        if den == 0:
            raise CalibrationError(f"sensor {i}: not-ok in every spin run, its position cannot be determined")
        w[i] = num / den
    p = w / z
    rig = nominal.replace(
        positions_mm=np.column_stack([p.real, p.imag]),
        angles_rad=np.array([-np.angle(zi) for zi in z]),
        scale=np.abs(z) * MM_PER_INCH / nominal.cpi,
    )
    res = np.full((len(runs), N), np.nan)
    rel = np.full((len(runs), N), np.nan)
    for k, (r, (v, us)) in enumerate(zip(runs, tot)):
        pred = z * r.amount if r.kind == "straight" else 1j * r.amount * w
        e = np.abs(v - pred)
        res[k] = np.where(us, e, np.nan)
        rel[k] = np.where(us, e / np.maximum(np.abs(v), 1.0), np.nan)
    return Calibration(rig=rig, residual_counts=res, residual_rel=rel,
                       labels=tuple(r.label or r.kind for r in runs))
