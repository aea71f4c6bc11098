"""Pinhole camera with Brown-Conrady distortion: lifting (u, v, depth) to metres (thesis 4.2.1).

Camera frame: x right, y down, z forward (OpenCV). ``T_world_cam`` maps camera-frame points
to the world frame (the hand-eye calibration). Depth is the z coordinate in the camera
frame, in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParticleDataError

#: Thesis 4.2.1: the undistortion iterates ten times.
UNDISTORT_ITERATIONS = 10


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics ``K`` (3, 3), OpenCV distortion ``dist`` (k1, k2, p1, p2[, k3, ...]),
    extrinsics ``T_world_cam`` (4, 4), image ``width`` x ``height`` in pixels."""

    K: np.ndarray
    dist: np.ndarray
    T_world_cam: np.ndarray
    width: int
    height: int

    def __post_init__(self):
        K = np.asarray(self.K, dtype=np.float64)
        dist = np.asarray(self.dist, dtype=np.float64).reshape(-1)
        T = np.asarray(self.T_world_cam, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ParticleDataError(f"camera K: expected a finite 3x3 matrix with positive focal lengths, got {K.tolist()}")
        if dist.size not in (0, 4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
            raise ParticleDataError(f"camera dist: expected 0, 4, 5, 8, 12 or 14 OpenCV coefficients, got {dist.size}")
        if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
            raise ParticleDataError(f"camera T_world_cam: expected a 4x4 homogeneous transform, got shape {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ParticleDataError("camera T_world_cam: the rotation part is not a proper rotation matrix")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ParticleDataError(f"camera size: expected positive width and height, got {self.width}x{self.height}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist if dist.size else np.zeros(5))
        object.__setattr__(self, "T_world_cam", T)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    def to_dict(self) -> dict:
        return {"K": self.K.tolist(), "dist": self.dist.tolist(), "T_world_cam": self.T_world_cam.tolist(),
                "width": self.width, "height": self.height}

    @classmethod
    def from_dict(cls, d: dict, where: str = "camera") -> CameraModel:
        try:
            return cls(K=d["K"], dist=d.get("dist", []), T_world_cam=d["T_world_cam"], width=d["width"], height=d["height"])
        except KeyError as exc:
            raise ParticleDataError(f"{where}: missing camera field {exc}; expected K, dist, T_world_cam, width, height") from None


def undistort_pixels(uv, camera: CameraModel) -> np.ndarray:
    """Distorted pixels (..., 2) -> normalised image coordinates (x', y') (..., 2), by OpenCV's
    iterative Brown-Conrady inversion (``UNDISTORT_ITERATIONS`` iterations, thesis 4.2.1)."""
    import cv2

    uv = np.asarray(uv, dtype=np.float64)
    flat = uv.reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, UNDISTORT_ITERATIONS, 1e-12)
    out = cv2.undistortPointsIter(flat, camera.K, camera.dist, None, None, criteria)
    return out.reshape(uv.shape)


def lift_uvd(uvd, camera: CameraModel, *, frame: str = "world") -> np.ndarray:
    """(u, v, depth) (..., 3) -> 3D points (..., 3) in metres (thesis 4.2.1).

    Pixels are undistorted to (x', y'), then (x, y, z) = (d x', d y', d) in the camera frame,
    moved to the world with ``T_world_cam`` unless ``frame="camera"``. Non-finite or zero
    depth gives NaN points (clean them with ``geometry.clean_tracks``).
    """
    uvd = np.asarray(uvd, dtype=np.float64)
    if uvd.ndim < 1 or uvd.shape[-1] != 3:
        raise ParticleDataError(f"uvd: expected (..., 3) pixel/depth triples, got shape {uvd.shape}")
    if frame not in ("world", "camera"):
        raise ParticleDataError(f"frame: expected 'world' or 'camera', got {frame!r}")
    d = uvd[..., 2]
    safe_uv = np.where(np.isfinite(uvd[..., :2]), uvd[..., :2], 0.0)
    xy = undistort_pixels(safe_uv, camera)
    pts = np.concatenate([xy * d[..., None], d[..., None]], axis=-1)
    bad = ~np.isfinite(uvd).all(axis=-1) | (d <= 0)
    pts[bad] = np.nan
    if frame == "camera":
        return pts
    return pts @ camera.T_world_cam[:3, :3].T + camera.T_world_cam[:3, 3]


def project_points(points_world, camera: CameraModel) -> np.ndarray:
    """World points (..., 3) -> (u, v, depth) (..., 3) through the distorted camera."""
    import cv2

    pts = np.asarray(points_world, dtype=np.float64)
    if pts.ndim < 1 or pts.shape[-1] != 3:
        raise ParticleDataError(f"points_world: expected (..., 3), got shape {pts.shape}")
    T_cam_world = np.linalg.inv(camera.T_world_cam)
    cam = pts.reshape(-1, 3) @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    uv, _ = cv2.projectPoints(cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.K, camera.dist)
    return np.concatenate([uv.reshape(-1, 2), cam[:, 2:3]], axis=1).reshape(pts.shape)
