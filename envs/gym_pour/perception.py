"""Simulated RGB-D perception: projection, depth lifting, depth noise and per-object point
clouds from segmentation masks (thesis 4.9: masks + depth -> object point clouds in the
camera frame, then to the robot/world frame). The cameras themselves are in cameras.py
(`Camera` and `EXTRA_CAMERAS` are re-exported here).

Conventions: pixel (u, v) = (column, row) with integer coordinates at pixel centres
(OpenCV); camera frame x right, y down, z forward (OpenCV). `T_world_cam` maps camera-frame
points to the world frame. Depth is the z coordinate in the camera frame (m), as MuJoCo's
renderer returns it (tests/envs/test_perception.py checks the round trip).
"""

from __future__ import annotations

import numpy as np

from .cameras import EXTRA_CAMERAS, Camera
from .transforms import inv_T, transform_points

__all__ = ["EXTRA_CAMERAS", "Camera", "lift", "noisy_depth", "object_points", "project"]


def project(points_world, K, T_world_cam):
    """World points (N, 3) -> pixel coordinates (N, 2) (u, v) and depth (N,) (m)."""
    p_cam = transform_points(inv_T(T_world_cam), points_world)
    z = p_cam[:, 2]
    uv = (p_cam[:, :2] / z[:, None]) * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])
    return uv, z


def lift(uv, depth_m, K, T_world_cam) -> np.ndarray:
    """Pixels (N, 2) with depth (N,) (m) -> world points (N, 3)."""
    uv = np.asarray(uv, dtype=float)
    z = np.asarray(depth_m, dtype=float)
    x = (uv[:, 0] - K[0, 2]) / K[0, 0] * z
    y = (uv[:, 1] - K[1, 2]) / K[1, 1] * z
    return transform_points(T_world_cam, np.stack([x, y, z], axis=1))


def noisy_depth(depth_m: np.ndarray, rng: np.random.Generator, std_at_1m: float,
                dropout: float = 0.0) -> np.ndarray:
    """Gaussian depth noise whose std grows with depth squared (std_at_1m at z = 1 m, a
    structured-light / ToF sensor model); `dropout` fraction of pixels become 0 (invalid)."""
    d = np.asarray(depth_m, dtype=float)
    if std_at_1m > 0:
        d = d + rng.normal(size=d.shape) * std_at_1m * d * d
    if dropout > 0:
        d = np.where(rng.random(d.shape) < dropout, 0.0, d)
    return d


def object_points(depth_m: np.ndarray, labels: np.ndarray, label: int, n: int, K, T_world_cam,
                  rng: np.random.Generator, max_depth_m: float = 5.0):
    """Sample n points uniformly from the pixels labelled `label` with valid depth and lift
    them to the world frame. Returns (points (n, 3) or None when no pixel is visible,
    number of valid pixels)."""
    valid = (labels == label) & (depth_m > 1e-3) & (depth_m < max_depth_m)
    rows, cols = np.nonzero(valid)
    count = rows.size
    if count == 0:
        return None, 0
    idx = rng.choice(count, size=n, replace=count < n)
    uv = np.stack([cols[idx], rows[idx]], axis=1).astype(float)
    return lift(uv, depth_m[rows[idx], cols[idx]], K, T_world_cam), int(count)


def scene_points(depth_m: np.ndarray, labels: np.ndarray, object_labels, n: int, K, T_world_cam,
                 rng: np.random.Generator, table_xy_m, table_half_m, min_height_m: float = 0.015,
                 max_height_m: float = 1.0):
    """The scene beyond the objects: up to n world points (m) lifted from the valid depth pixels
    that are not labelled one of ``object_labels`` (the bottle, the cup, the grains, the robot) and
    lie over the table top (centre ``table_xy_m``, half-sizes ``table_half_m``), between
    ``min_height_m`` and ``max_height_m`` above it. Returns ((n, 3) float32 points, the first
    ``count`` of them real and the rest zeros; count)."""
    valid = (depth_m > 1e-3) & ~np.isin(labels, list(object_labels))
    rows, cols = np.nonzero(valid)
    out = np.zeros((n, 3), dtype=np.float32)
    if rows.size == 0:
        return out, 0
    pts = lift(np.stack([cols, rows], axis=1).astype(float), depth_m[rows, cols], K, T_world_cam)
    keep = ((np.abs(pts[:, 0] - table_xy_m[0]) <= table_half_m[0]) & (np.abs(pts[:, 1] - table_xy_m[1]) <= table_half_m[1])
            & (pts[:, 2] >= min_height_m) & (pts[:, 2] <= max_height_m))
    pts = pts[keep]
    count = min(len(pts), n)
    if count:
        out[:count] = pts[rng.choice(len(pts), size=count, replace=False)]
    return out, count
