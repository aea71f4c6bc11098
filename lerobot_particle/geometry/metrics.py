"""Trajectory metrics of thesis Table 5.1 / 5.2 (validation of generated trajectories)."""

from __future__ import annotations

import math

import numpy as np

from . import _checks
from .errors import GeometryError
from .features import FeatureStats, mahalanobis_sq, trajectory_features
from .rigid import poses_from_track, rotation_angle

METRIC_NAMES = (
    "endpoint_error_m",
    "trajectory_length_error_m",
    "centroid_trajectory_error_m",
    "mean_per_timestep_error_m",
    "chamfer_distance_m",
    "hausdorff_distance_m",
    "mean_rotation_deg",
    "mean_inter_object_distance_m",
    "mean_relative_rotation_deg",
    "mahalanobis_sq",
    "median_step_rotation_deg",
    "peak_step_rotation_deg",
)


def _pairwise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, N, M) distances between the clouds of two tracks, frame by frame."""
    return np.linalg.norm(a[:, :, None, :] - b[:, None, :, :], axis=-1)


def _as_track(x, name: str) -> np.ndarray:
    """A cloud (N, 3) as a one-frame track (1, N, 3); a track (T, N, 3) as it is."""
    arr = np.asarray(x, dtype=np.float64)
    return _checks.track(arr[None] if arr.ndim == 2 else arr, name)


def chamfer_distance(a, b) -> float:
    """Symmetric Chamfer distance (m): mean nearest-neighbour distance both ways, halved,
    averaged over timesteps; ``a`` and ``b`` are (T, N, 3) and (T, M, 3) or single clouds."""
    d = _pairwise(_as_track(a, "a"), _as_track(b, "b"))
    return float((0.5 * (d.min(axis=2).mean(axis=1) + d.min(axis=1).mean(axis=1))).mean())


def hausdorff_distance(a, b) -> float:
    """Symmetric Hausdorff distance (m) per timestep, averaged over timesteps."""
    d = _pairwise(_as_track(a, "a"), _as_track(b, "b"))
    return float(np.maximum(d.min(axis=2).max(axis=1), d.min(axis=1).max(axis=1)).mean())


def path_length(track) -> float:
    """Length (m) of the centroid path of a track (T, N, 3)."""
    c = np.asarray(track, float).mean(axis=1)
    return float(np.linalg.norm(np.diff(c, axis=0), axis=-1).sum())


def step_rotations_deg(track) -> np.ndarray:
    """Rotation (degrees) of each step (T - 1,) of the rigid poses an arm would execute from a
    track (T, N, 3): :func:`poses_from_track` with every frame fitted to frame 0, unsmoothed.
    The execution retimes steps above 5 degrees (``PlannerConfig.max_rotation_step_deg``)."""
    poses = poses_from_track(_checks.track(track, "track", min_points=3), "first")
    steps = poses[1:, :3, :3] @ np.transpose(poses[:-1, :3, :3], (0, 2, 1))
    return np.degrees(rotation_angle(steps))


def trajectory_metrics(pred, truth, target_points, stats: FeatureStats) -> dict[str, float]:
    """The rows of Table 5.1 for one predicted track against its ground truth.

    ``pred`` and ``truth`` are (T, N, 3) tracks of the moving object with the same point
    order; ``target_points`` is the target (cup) cloud; ``stats`` the action's feature
    distribution. Distances in metres, angles in degrees (report units):

    - endpoint error: mean per-particle distance at the final timestep;
    - trajectory length error: |centroid path length(pred) − (truth)|;
    - centroid trajectory error: mean over timesteps of the centroid distance (the thesis'
      5 mm, beside a 7 cm endpoint error, reads like a mean *squared* error in m²; ours is
      a distance);
    - mean per-timestep error: mean per-particle distance over all timesteps;
    - Chamfer and Hausdorff distances: per timestep, averaged;
    - mean rotation, mean inter-object distance, mean relative rotation: the eq. 4.9
      features of ``pred`` (θ_rot, d_inter, θ_rel);
    - Mahalanobis: D_M² of those features under ``stats`` (eq. 4.8);
    - median and peak step rotation: :func:`step_rotations_deg` of ``pred`` (beyond the
      thesis: how smoothly the rigid poses of the track turn, before any smoothing).
    """
    p = _checks.track(pred, "pred", min_points=3)
    g = _checks.track(truth, "truth", min_points=3)
    if p.shape != g.shape:
        raise GeometryError(f"pred and truth must have the same shape, got {p.shape} and {g.shape}")
    if not isinstance(stats, FeatureStats):
        raise GeometryError(f"stats: expected a FeatureStats, got {type(stats).__name__}")
    per_point = np.linalg.norm(p - g, axis=-1)  # (T, N)
    f = trajectory_features(p, target_points)
    step_rot = step_rotations_deg(p) if p.shape[0] > 1 else np.zeros(1)
    return {
        "endpoint_error_m": float(per_point[-1].mean()),
        "trajectory_length_error_m": abs(path_length(p) - path_length(g)),
        "centroid_trajectory_error_m": float(np.linalg.norm(p.mean(axis=1) - g.mean(axis=1), axis=-1).mean()),
        "mean_per_timestep_error_m": float(per_point.mean()),
        "chamfer_distance_m": chamfer_distance(p, g),
        "hausdorff_distance_m": hausdorff_distance(p, g),
        "mean_rotation_deg": math.degrees(f[1]),
        "mean_inter_object_distance_m": float(f[0]),
        "mean_relative_rotation_deg": math.degrees(f[2]),
        "mahalanobis_sq": float(mahalanobis_sq(f[None], stats.mean, stats.cov)[0]),
        "median_step_rotation_deg": float(np.median(step_rot)),
        "peak_step_rotation_deg": float(step_rot.max()),
    }
