"""Training-time augmentation of thesis 4.3.1 (observations and trajectories)."""

from __future__ import annotations

import math

import numpy as np

from . import _checks
from .errors import GeometryError
from .rigid import axis_angle_matrix

#: Thesis 4.3.1: clouds are scaled to 90-110 % of their volume.
OBSERVATION_VOLUME_RANGE = (0.9, 1.1)
#: Thesis 5.1: "condition noise 1 %" (the larger-augmentation variant uses 5 %).
OBSERVATION_NOISE_FRACTION = 0.01
#: Thesis 5.1: trajectories scaled 90-110 % (larger-augmentation variant: 75-125 %).
TRAJECTORY_SCALE_RANGE = (0.9, 1.1)


def _range(r, name: str) -> tuple[float, float]:
    lo, hi = (float(v) for v in r)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise GeometryError(f"{name}: expected finite (low, high) with low <= high, got {r}")
    return lo, hi


def augment_observation(
    points,
    rng,
    *,
    volume_range=OBSERVATION_VOLUME_RANGE,
    noise_fraction: float = OBSERVATION_NOISE_FRACTION,
) -> np.ndarray:
    """Scale a cloud (N, 3) about its centroid to 90-110 % of its volume, add per-point noise.

    The linear scale is v^(1/3) for a volume factor v ~ U(volume_range). The Gaussian noise
    has standard deviation ``noise_fraction`` times the cloud's RMS radius, per coordinate.
    """
    pts = _checks.points(points, "points")
    rng = _checks.generator(rng)
    lo, hi = _range(volume_range, "volume_range")
    if lo <= 0:
        raise GeometryError(f"volume_range: must be positive, got {volume_range}")
    scale = rng.uniform(lo, hi) ** (1.0 / 3.0)
    centroid = pts.mean(axis=0)
    rms = float(np.sqrt(((pts - centroid) ** 2).sum(axis=1).mean()))
    if not np.isfinite(rms):
        raise GeometryError(f"points: coordinates too large to augment (RMS radius overflows; max |x| = "
                            f"{np.abs(pts).max():.3g}); clouds are expected in metres")
    noise = rng.normal(0.0, noise_fraction * rms, size=pts.shape)
    return (pts - centroid) * scale + centroid + noise


def similarity_about(centre, angle_rad: float, scale: float, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """4x4 similarity: rotation by ``angle_rad`` about the vertical line through ``centre``,
    then isotropic scaling by ``scale`` about ``centre``."""
    c = np.asarray(centre, dtype=np.float64).reshape(3)
    S = np.eye(4)
    S[:3, :3] = scale * axis_angle_matrix(up, angle_rad)
    S[:3, 3] = c - S[:3, :3] @ c
    return S


def apply_similarity(points, S) -> np.ndarray:
    """Apply a 4x4 similarity to (..., 3) points."""
    arr = np.asarray(points, dtype=np.float64)
    return arr @ S[:3, :3].T + S[:3, 3]


def augment_trajectory(
    traj,
    cup,
    rng,
    *,
    angle_range=(-math.pi, math.pi),
    scale_range=TRAJECTORY_SCALE_RANGE,
    up=(0.0, 0.0, 1.0),
    return_transform: bool = False,
):
    """Rotate a trajectory (T, N, 3) about the vertical axis through the cup and scale it
    isotropically about the cup (thesis 4.3.1, figure 4.8).

    ``cup`` is the cup centre (3,) or its cloud (N_c, 3). With ``return_transform`` the 4x4
    similarity is returned too, to move the matching observation clouds the same way
    (:func:`apply_similarity`), so condition and trajectory stay consistent.
    """
    trk = _checks.track(traj, "traj")
    rng = _checks.generator(rng)
    cup = np.asarray(cup, dtype=np.float64)
    centre = _checks.points(cup, "cup").mean(axis=0) if cup.ndim == 2 else _checks.as_array(cup, "cup", ndim=1)
    a_lo, a_hi = _range(angle_range, "angle_range")
    s_lo, s_hi = _range(scale_range, "scale_range")
    if s_lo <= 0:
        raise GeometryError(f"scale_range: must be positive, got {scale_range}")
    S = similarity_about(centre, rng.uniform(a_lo, a_hi), rng.uniform(s_lo, s_hi), up)
    out = apply_similarity(trk, S)
    return (out, S) if return_transform else out
