"""Mount angle and mirror flag of every sensor from two pushes: forward, then left (numpy only).

A pure translation moves every sensor by the same body vector u, and a sensor reports
``c = k F R(-angle) u`` (``rig.py``). For a push forward (u along +x) and one to the left (u along
+y) the left push's counts are the forward push's turned by +90 deg in the chip's axes when the
chip is not mirrored, by -90 deg when it is (``flip_y``); after the flip, the forward counts
point at ``-angle``. Neither push needs a known length: calibration finds the scales. Positions
are not seen by translations at all: they come from the user's measurements or a spin.

Two clean pushes turn every sensor's counts by the same angle (whatever its mount, mirror or
scale), so a pair of pushes during which the robot turned shows as sensors that disagree about
that angle (by about turn x distance / push length): that, and a push whose direction wanders
in the chips' axes, is "too curved".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .rig import MM_PER_INCH

MIN_PUSH_MM = 50.0  # shorter pushes are refused: a few counts of noise would tilt the angle
MAX_TURN_DEG = 5.0  # a push whose direction turns more than this is refused
RIGHT_ANGLE_TOL_DEG = 25.0  # the left push must be this close to 90 deg from the forward one
MAX_SPREAD_DEG = 4.0  # sensors disagreeing by more about the angle between the pushes: it turned
DEAD_FRACTION = 0.1  # a sensor seeing this little of the median motion saw nothing


class MountError(ValueError):
    """The pushes cannot give the mounts (too short, too curved, not at right angles...)."""


@dataclass(frozen=True)
class Mounts:
    angles_rad: np.ndarray  # (N,)
    flip_y: np.ndarray  # (N,) bool
    push_mm: tuple[float, float]  # median length of the forward and left push (nominal cpi)
    between_deg: np.ndarray  # (N,) the left push's direction from the forward one, chip axes
    turn_deg: tuple[float, float]  # how much each push's direction turned


def _wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def _push(name: str, dx: np.ndarray, dy: np.ndarray, k: float) -> tuple[np.ndarray, float, float]:
    """(total counts as complex (N,), median length mm, median turn deg) of one push."""
    c = np.asarray(dx, float) + 1j * np.asarray(dy, float)  # (F, N)
    if c.ndim != 2 or c.shape[0] == 0:
        raise MountError(f"the {name} push has no reads")
    total = c.sum(axis=0)
    length = np.abs(total) / k
    med = float(np.median(length))
    if med < MIN_PUSH_MM:
        raise MountError(f"the {name} push moved only {med:.0f} mm: too short to tell the mounts, "
                         f"push about 200 mm (at least {MIN_PUSH_MM:.0f}) along a ruler")
    dead = np.flatnonzero(length < DEAD_FRACTION * med)
    if len(dead):
        raise MountError(f"sensor {', '.join(map(str, dead))} saw no motion in the {name} push "
                         "while the others moved: run `mousepose doctor`")
    # direction of the first and of the second half of each sensor's path, in its chip axes
    path = np.cumsum(np.abs(c), axis=0)
    first = np.where(path <= path[-1] / 2, c, 0).sum(axis=0)
    turn = _wrap_deg(np.degrees(np.angle(total - first) - np.angle(first)))
    med_turn = float(np.median(np.abs(turn)))
    if med_turn > MAX_TURN_DEG:
        raise MountError(f"the {name} push turned about {med_turn:.0f} deg: too curved to tell the "
                         f"mounts (at most {MAX_TURN_DEG:g}); push straight along a ruler or a wall")
    return total, med, med_turn


def mounts_from_pushes(cpi: float, forward: tuple[np.ndarray, np.ndarray],
                       left: tuple[np.ndarray, np.ndarray]) -> Mounts:
    """Angles and flips from the per-read counts ``(dx, dy)`` (F, N) of each push."""
    k = cpi / MM_PER_INCH
    cf, lf, tf = _push("forward", *forward, k)
    cl, ll, tl = _push("left", *left, k)
    if cf.shape != cl.shape:
        raise MountError("the two pushes have different sensor counts")
    between = _wrap_deg(np.degrees(np.angle(cl) - np.angle(cf)))
    bad = np.flatnonzero(np.abs(np.abs(between) - 90.0) > RIGHT_ANGLE_TOL_DEG)
    if len(bad):
        i = int(bad[0])
        raise MountError(f"sensor {i}: the second push went {between[i]:.0f} deg from the first in "
                         "its axes, not about 90: push forward first, then to the left")
    spread = float(np.ptp(np.abs(between)))
    if spread > MAX_SPREAD_DEG:
        raise MountError(f"the pushes were too curved: the robot turned during them (the sensors "
                         f"disagree by {spread:.0f} deg about the angle between the two pushes; at most "
                         f"{MAX_SPREAD_DEG:g}): push straight along a ruler or a wall, without turning")
    flip = between < 0
    v = np.where(flip, np.conj(cf), cf)  # forward counts after the flip: k e^{-i angle} L
    return Mounts(angles_rad=-np.angle(v), flip_y=flip, push_mm=(lf, ll), between_deg=between,
                  turn_deg=(tf, tl))


def positions_from_spin(cpi: float, mounts: Mounts, dx: np.ndarray, dy: np.ndarray,
                        angle_rad: float) -> np.ndarray:
    """(N, 2) positions from a spin of ``angle_rad`` about the base origin (scale 1 assumed:
    calibration refines them): v = k e^{-i angle} i Theta p, solved for p."""
    if not (math.isfinite(angle_rad) and angle_rad != 0):
        raise MountError("the spin's angle must be non-zero")
    k = cpi / MM_PER_INCH
    fy = np.where(mounts.flip_y, -1.0, 1.0)
    v = np.asarray(dx, float).sum(axis=0) + 1j * fy * np.asarray(dy, float).sum(axis=0)
    p = v * np.exp(1j * mounts.angles_rad) / (k * 1j * angle_rad)
    return np.column_stack([p.real, p.imag])
