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
        K, dist, T = (_matrix(getattr(self, name), name) for name in ("K", "dist", "T_world_cam"))
        dist = dist.reshape(-1)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ParticleDataError(f"camera K: expected a finite 3x3 matrix with positive focal lengths, got {K.tolist()}")
        if dist.size not in (0, 4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
            raise ParticleDataError(f"camera dist: expected 0, 4, 5, 8, 12 or 14 OpenCV coefficients, got {dist.size}")
        if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
            raise ParticleDataError(f"camera T_world_cam: expected a 4x4 homogeneous transform, got shape {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ParticleDataError("camera T_world_cam: the rotation part is not a proper rotation matrix")
        if not all(_is_whole(v) and v > 0 for v in (self.width, self.height)):
            raise ParticleDataError(f"camera size: expected positive integer width and height in pixels, "
                                    f"got {self.width!r} x {self.height!r}")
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
        if not isinstance(d, dict):
            raise ParticleDataError(f"{where}: expected a JSON object with K, dist, T_world_cam, width, height; "
                                    f"got a {type(d).__name__}")
        try:
            return cls(K=d["K"], dist=d.get("dist", []), T_world_cam=d["T_world_cam"], width=d["width"], height=d["height"])
        except KeyError as exc:
            raise ParticleDataError(f"{where}: missing camera field {exc}; expected K, dist, T_world_cam, width, height") from None
        except ParticleDataError as exc:
            raise ParticleDataError(f"{where}: {exc}") from None


def _is_whole(v) -> bool:
    """An int (not a bool) or a float with an integer value, like 640 or 640.0."""
    if isinstance(v, bool):
        return False
    return isinstance(v, (int, np.integer)) or (isinstance(v, (float, np.floating)) and float(v).is_integer())


def _matrix(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ParticleDataError(f"camera {name}: expected numbers, got {value!r:.80} ({exc})") from None
    return arr


#: A camera of a tabletop demonstration does not look up: its optical axis rises at most
#: this far above the horizon in a z-up world (sin 30 deg).
MAX_UPWARD_VIEW = 0.5


def check_z_up_world(camera: CameraModel, where: str = "camera") -> None:
    """Raise :class:`ParticleDataError` unless ``T_world_cam`` plausibly maps the OpenCV camera
    frame (x right, y down, z forward) into a z-up world.

    The identity is the common mistake (the points then stay in the camera frame, y down,
    and the automatic phases look for the lift along the wrong axis); more generally a
    camera whose optical axis points more than 30 deg above the horizon cannot be filming a
    tabletop demonstration in a z-up world.
    """
    R = camera.T_world_cam[:3, :3]
    if np.allclose(R, np.eye(3), atol=1e-6):
        raise ParticleDataError(f"{where}: T_world_cam has the identity rotation, so the particles would stay in the "
                                "camera frame (y down, z forward), not the z-up world frame; give the hand-eye "
                                "calibration (camera -> world, z up, metres)")
    up = float(R[2, 2])  # world z of the optical axis
    if up > MAX_UPWARD_VIEW:
        raise ParticleDataError(f"{where}: T_world_cam points the camera's optical axis {np.degrees(np.arcsin(min(up, 1.0))):.0f} "
                                "deg above the horizon; in a z-up world a tabletop camera looks down or level. Is "
                                "T_world_cam inverted (world -> camera) or the world frame y-down? Give camera -> world, z up")


def same_intrinsics(K_a, K_b, *, rtol: float = 1e-3, atol_px: float = 0.5) -> bool:
    """True when two 3x3 intrinsics agree within ``rtol`` (focal lengths) and ``atol_px`` pixels."""
    K_a, K_b = np.asarray(K_a, float), np.asarray(K_b, float)
    return K_a.shape == K_b.shape == (3, 3) and bool(np.allclose(K_a, K_b, rtol=rtol, atol=atol_px))


def same_distortion(d_a, d_b, *, atol: float = 1e-4) -> bool:
    """True when two OpenCV distortion vectors agree (the shorter padded with zeros)."""
    a, b = np.asarray(d_a, float).reshape(-1), np.asarray(d_b, float).reshape(-1)
    n = max(a.size, b.size)
    return bool(np.allclose(np.pad(a, (0, n - a.size)), np.pad(b, (0, n - b.size)), atol=atol, rtol=1e-3))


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
