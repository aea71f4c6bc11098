"""Simulated RGB-D camera: intrinsics, extrinsics ("hand-eye calibration"), depth lifting,
depth noise and per-object point clouds from segmentation masks (thesis 4.9: masks + depth
-> object point clouds in the camera frame, then to the robot/world frame).

Conventions: pixel (u, v) = (column, row) with integer coordinates at pixel centres
(OpenCV); camera frame x right, y down, z forward (OpenCV). `T_world_cam` maps camera-frame
points to the world frame. Depth is the z coordinate in the camera frame (m), as MuJoCo's
renderer returns it (verified by the round-trip test).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .transforms import inv_T, make_T, transform_points


@dataclasses.dataclass
class Camera:
    """Pinhole camera with square pixels. Default: in front of the table, above it, looking
    back at the grid and the robot (the thesis' Azure Kinect stands opposite the robot, so
    objects in the same grid column would occlude each other)."""

    width: int = 160
    height: int = 120
    fovy_rad: float = math.radians(45.0)
    position_m: tuple = (1.30, 0.0, 0.62)
    look_at_m: tuple = (0.42, 0.0, 0.05)
    name: str = "front"

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsics (pixels)."""
        f = (self.height / 2.0) / math.tan(self.fovy_rad / 2.0)
        return np.array([[f, 0.0, (self.width - 1) / 2.0], [0.0, f, (self.height - 1) / 2.0], [0.0, 0.0, 1.0]])

    @property
    def distortion(self) -> np.ndarray:
        """OpenCV (k1, k2, p1, p2, k3): a simulated lens has none."""
        return np.zeros(5)

    @property
    def T_world_cam(self) -> np.ndarray:
        """4x4 pose of the OpenCV camera frame in the world frame."""
        p = np.asarray(self.position_m, dtype=float)
        z = np.asarray(self.look_at_m, dtype=float) - p
        z /= np.linalg.norm(z)
        x = np.cross(z, [0.0, 0.0, 1.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        return make_T(np.stack([x, y, z], axis=1), p)

    def mjcf(self) -> str:
        """MJCF <camera>: MuJoCo cameras look along -z with y up, so x_mj = x_cv, y_mj = -y_cv."""
        R = self.T_world_cam[:3, :3]
        xa, ya = R[:, 0], -R[:, 1]
        p = self.position_m
        return (f'<camera name="{self.name}" pos="{p[0]:.6g} {p[1]:.6g} {p[2]:.6g}" '
                f'xyaxes="{" ".join(f"{v:.6g}" for v in np.concatenate([xa, ya]))}" '
                f'fovy="{math.degrees(self.fovy_rad):.6g}"/>')

    def info(self) -> dict:
        return {"K": self.K, "distortion": self.distortion, "T_world_cam": self.T_world_cam,
                "width": self.width, "height": self.height}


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


# Fixed extra RGB cameras an env can add (PourEnv(extra_cameras=("side",))); they never feed
# the particle observation. "side": on the robot's right (-y), looking across the grid.
EXTRA_CAMERAS: dict[str, Camera] = {
    "side": Camera(width=96, height=96, fovy_rad=math.radians(50.0), position_m=(0.55, -1.05, 0.55),
                   look_at_m=(0.40, 0.0, 0.08), name="side"),
}
