"""Synthetic objects and a rigid pouring motion, for tests, benchmarks and the demo.

Metres, z up, cup on the table at the origin unless said otherwise. Thesis appendix A.3:
bottle 20 cm tall with a 3.5 cm opening; original cup 10 cm in diameter.
"""

from __future__ import annotations

import math

import numpy as np

from . import _checks
from .rigid import axis_angle_matrix


def cylinder_surface_points(
    n: int, rng, *, radius_m: float, height_m: float, base=(0.0, 0.0, 0.0), front_only: bool = False
) -> np.ndarray:
    """``n`` points uniformly on the side of an upright cylinder standing on ``base``.

    ``front_only`` keeps the half facing −y, as a camera in front of the object sees it.
    """
    n = _checks.positive_int(n, "n")
    rng = _checks.generator(rng)
    span = math.pi if front_only else 2.0 * math.pi
    offset = -math.pi if front_only else 0.0  # front half: angles in [-pi, 0] -> y <= 0
    phi = offset + span * rng.random(n)
    z = height_m * rng.random(n)
    pts = np.stack([radius_m * np.cos(phi), radius_m * np.sin(phi), z], axis=1)
    return pts + np.asarray(base, dtype=np.float64)


def pour_track(
    bottle_points,
    cup_centre,
    *,
    T: int = 100,
    tilt_rad: float = math.radians(135.0),
    lift_m: float = 0.12,
    approach_m: float = 0.06,
) -> np.ndarray:
    """A rigid pour (T, N, 3) of ``bottle_points`` (given upright at rest) toward ``cup_centre``.

    The bottle's base centre travels on a smooth arc to ``approach_m`` beside the cup (on
    the side it comes from) and ``lift_m`` above the table, while it tilts about the
    horizontal axis normal to its approach direction until it has turned ``tilt_rad`` with
    its opening over the cup. Position and tilt follow smoothstep profiles; the tilt starts
    after a third of the motion, as a human pour does.
    """
    pts = _checks.points(bottle_points, "bottle_points", min_points=3)
    cup = np.asarray(cup_centre, dtype=np.float64).reshape(3)
    base = np.array([pts[:, 0].mean(), pts[:, 1].mean(), pts[:, 2].min()])
    to_cup = cup[:2] - base[:2]
    dist = float(np.linalg.norm(to_cup))
    direction = to_cup / dist if dist > 1e-9 else np.array([1.0, 0.0])
    goal = np.array([*(cup[:2] - approach_m * direction), base[2] + lift_m])
    tilt_axis = np.array([-direction[1], direction[0], 0.0])  # horizontal, normal to approach
    s = np.linspace(0.0, 1.0, T)
    move = s * s * (3.0 - 2.0 * s)
    tilt_s = np.clip((s - 1.0 / 3.0) * 1.5, 0.0, 1.0)
    tilt = tilt_s * tilt_s * (3.0 - 2.0 * tilt_s) * tilt_rad
    out = np.empty((T, len(pts), 3))
    local = pts - base
    for t in range(T):
        # Rotating about tilt_axis by +angle tips the top toward the cup.
        R = axis_angle_matrix(tilt_axis, tilt[t])
        centre = base + move[t] * (goal - base)
        centre[2] += 0.03 * math.sin(math.pi * move[t])  # a slight arc over the path
        out[t] = local @ R.T + centre
    return out


def synthetic_pour(rng, *, T: int = 100, n_bottle: int = 200, n_cup: int = 150, distance_m: float = 0.25):
    """A random upright bottle, a cup at the origin and a rigid pour between them.

    Returns ``(track (T, n_bottle, 3), cup_points (n_cup, 3))``. The bottle starts
    ``distance_m`` from the cup in a random horizontal direction, with a random tilt of
    120-145 degrees; the clouds are the camera-facing halves.
    """
    rng = _checks.generator(rng)
    cup = cylinder_surface_points(n_cup, rng, radius_m=0.05, height_m=0.09, front_only=True)
    heading = rng.uniform(-math.pi, math.pi)
    start = distance_m * np.array([math.cos(heading), math.sin(heading), 0.0])
    bottle = cylinder_surface_points(n_bottle, rng, radius_m=0.035, height_m=0.20, base=start, front_only=True)
    track = pour_track(bottle, cup.mean(axis=0), T=T, tilt_rad=math.radians(rng.uniform(120.0, 145.0)))
    return track, cup


def corrupt_track(track, rng, *, noise_m: float = 0.002, dropout_prob: float = 0.002, n_outliers: int = 2):
    """A tracker's view of a true track (T, N, 3): Gaussian jitter of ``noise_m`` per
    coordinate, random invalid readings (NaN, flagged in ``valid``) and ``n_outliers``
    particles that drift off the object (lost tracks). Returns ``(tracks, valid)``."""
    trk = _checks.track(track, "track")
    rng = _checks.generator(rng)
    out = trk + rng.normal(0.0, noise_m, size=trk.shape)
    T, N, _ = trk.shape
    lost = rng.choice(N, size=min(n_outliers, N), replace=False)
    drift = np.cumsum(rng.normal(0.0, 0.01, size=(T, len(lost), 3)), axis=0)
    out[:, lost] += drift + np.array([0.0, 0.0, 0.25])
    valid = rng.random((T, N)) >= dropout_prob
    out[~valid] = np.nan
    return out, valid
