"""Rigid-transform and rotation helpers of gym_pour (4x4 homogeneous matrices, quaternions wxyz,
angles in radians). Every rotation gym_pour builds comes from here.

Two constructions coexist on purpose: scipy's (through a quaternion: `quat_to_mat`, `rot_z`,
`rot_axis`) and the cos/sin matrices written out (`rot_x_cossin`, `rot_z_cossin`, `quat_zy`).
They differ in the last bit for most angles, and the MJCF arms, the DH reference and the
oracle's trajectories each depend on the one they use bit for bit: do not swap one for the other.
"""

from __future__ import annotations

import math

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
    """3x3 rotation by a (rad) about z, through scipy's rotation vector."""
    return Rotation.from_rotvec([0, 0, a]).as_matrix()


def rot_axis(axis, angle: float) -> np.ndarray:
    """3x3 rotation by angle (rad) about axis (any length), through scipy's rotation vector."""
    axis = np.asarray(axis, dtype=float)
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()


def tilt_after_yaw(axis, tilt, yaw) -> Rotation:
    """scipy Rotation(s): yaw (rad) about world z, then tilt (rad) about the unit `axis`; tilt and
    yaw scalars or (n,) arrays (then n rotations)."""
    return Rotation.from_rotvec(np.multiply.outer(tilt, axis)) * Rotation.from_rotvec(
        np.multiply.outer(yaw, np.array([0.0, 0.0, 1.0])))


def rot_x_cossin(a: float) -> np.ndarray:
    """3x3 rotation by a (rad) about x, cos/sin written out (the DH tables' convention)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_z_cossin(a: float) -> np.ndarray:
    """3x3 rotation by a (rad) about z, cos/sin written out (the DH tables' convention)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def quat_zy(yaw: float, pitch: float) -> np.ndarray:
    """Quaternion (wxyz) of Rz(yaw) @ Ry(pitch), angles in radians."""
    cz, sz = math.cos(yaw / 2), math.sin(yaw / 2)
    cy, sy = math.cos(pitch / 2), math.sin(pitch / 2)
    # (cz + sz k)(cy + sy j) = cz cy + cz sy j + sz cy k + sz sy (k j = -i)
    return np.array([cz * cy, -sz * sy, cz * sy, sz * cy])


def quat_z(yaw: float) -> tuple:
    """Quaternion (w, x, y, z) of a rotation by yaw (rad) about z."""
    return (math.cos(yaw / 2), 0, 0, math.sin(yaw / 2))


def yaw_between(u, v) -> float:
    """Signed angle (rad) rotating horizontal u onto horizontal v about +z."""
    return math.atan2(u[0] * v[1] - u[1] * v[0], u[0] * v[0] + u[1] * v[1])


def look_at_T(position_m, target_m) -> np.ndarray:
    """4x4 pose of an OpenCV-style frame (x right, y down, z forward) at position_m looking at
    target_m, with world z up (m)."""
    p = np.asarray(position_m, dtype=float)
    z = np.asarray(target_m, dtype=float) - p
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_T(np.stack([x, y, z], axis=1), p)


def rotation_angle_between(R_a, R_b) -> float:
    """Geodesic angle (rad) between two rotation matrices."""
    c = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def tilt_angle(R) -> float:
    """Angle (rad) between an object's z axis and world up."""
    return float(np.arccos(np.clip(R[2, 2], -1.0, 1.0)))
