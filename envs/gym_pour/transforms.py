"""Small rigid-transform helpers (4x4 homogeneous matrices, quaternions wxyz)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def quat_to_mat(quat_wxyz) -> np.ndarray:
    return Rotation.from_quat(np.asarray(quat_wxyz, dtype=float), scalar_first=True).as_matrix()


def mat_to_quat(R) -> np.ndarray:
    """Rotation matrix -> unit quaternion wxyz with w >= 0."""
    q = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat(scalar_first=True)
    return q if q[0] >= 0 else -q


def make_T(R=None, p=None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def pose_to_T(pose7) -> np.ndarray:
    """xyz + quaternion wxyz -> 4x4."""
    pose7 = np.asarray(pose7, dtype=float)
    return make_T(quat_to_mat(pose7[3:7]), pose7[:3])


def T_to_pose(T) -> np.ndarray:
    return np.concatenate([T[:3, 3], mat_to_quat(T[:3, :3])])


def inv_T(T) -> np.ndarray:
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def transform_points(T, pts) -> np.ndarray:
    pts = np.asarray(pts, dtype=float)
    return pts @ T[:3, :3].T + T[:3, 3]


def rot_z(a: float) -> np.ndarray:
    return Rotation.from_rotvec([0, 0, a]).as_matrix()


def rot_axis(axis, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()


def rotation_angle_between(R_a, R_b) -> float:
    """Geodesic angle (rad) between two rotation matrices."""
    c = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def tilt_angle(R) -> float:
    """Angle (rad) between an object's z axis and world up."""
    return float(np.arccos(np.clip(R[2, 2], -1.0, 1.0)))
