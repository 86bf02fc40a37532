"""The seed paper's model (eq. 1-6), implemented for comparison only.

For a pair of sensors (i, j) a distance D apart, the paper takes the pair's midpoint as the
robot centre, its displacement as the mean of the two sensors' (eq. 1), the rotation from the
difference of their motion across the baseline with an arc approximation (eq. 2-3:
``dtheta = 2 atan((dy_j - dy_i) / (2 D))``), and integrates with the *previous* heading
(eq. 4-6). With three sensors it runs the three pairs and averages their poses. Generalised
here to any baseline direction (the paper's pairs are parallel, across the forward axis), and
each pair's midpoint track is moved to the base origin with the rig geometry so that it can be
compared with the same ground truth. It uses every sample as reported (no ok flags).
"""

from __future__ import annotations

import itertools

import numpy as np

from .rig import Rig, counts_to_body_mm


class SeedModelError(ValueError):
    """The seed model needs at least two sensors at distinct points."""


def pair_track(rig: Rig, u_mm: np.ndarray, i: int, j: int):
    """Pose of the base origin from pair (i, j) alone: (xy_mm (F, 2), yaw_rad (F,))."""
    pi, pj = rig.positions_mm[i], rig.positions_mm[j]
    base = pj - pi
    D = float(np.linalg.norm(base))
    if D <= 0:
        raise SeedModelError(f"sensors {i} and {j} are at the same point")
    e = base / D
    n = np.array([-e[1], e[0]])  # the baseline turned +90 deg
    d_across = (u_mm[:, j] - u_mm[:, i]) @ n  # eq. 3's (dy_2 - dy_1) along the paper's y
    dtheta = 2.0 * np.arctan(d_across / (2.0 * D))  # eq. 3
    dmid = 0.5 * (u_mm[:, i] + u_mm[:, j])  # eq. 1
    theta = np.cumsum(dtheta)  # eq. 4
    th_prev = theta - dtheta
    c, s = np.cos(th_prev), np.sin(th_prev)
    step = np.column_stack([dmid[:, 0] * c - dmid[:, 1] * s, dmid[:, 0] * s + dmid[:, 1] * c])
    mid = np.cumsum(step, axis=0)  # eq. 5-6
    m = 0.5 * (pi + pj)  # the midpoint in the body frame -> base origin
    c, s = np.cos(theta), np.sin(theta)
    origin = mid - np.column_stack([c * m[0] - s * m[1], s * m[0] + c * m[1]])
    origin += m  # the midpoint starts at m in the odom frame (origin starts at 0)
    return origin, theta


def seed_estimate(rig: Rig, dx_counts, dy_counts, pairs=None):
    """The paper's fused pose: the mean of all pairs' poses. Returns (xy_mm, yaw_rad, tracks)."""
    if rig.n_sensors < 2:
        raise SeedModelError("the seed model needs at least two sensors")
    u = counts_to_body_mm(rig, dx_counts, dy_counts)
    pairs = list(pairs) if pairs is not None else list(itertools.combinations(range(rig.n_sensors), 2))
    tracks = {p: pair_track(rig, u, *p) for p in pairs}
    xy = np.mean([t[0] for t in tracks.values()], axis=0)
    yaw = np.mean([t[1] for t in tracks.values()], axis=0)
    return xy, yaw, tracks
