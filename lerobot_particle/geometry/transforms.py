"""Rigid-transform helpers that scipy's ``Rotation`` does not give directly: batched
homogeneous elementary transforms (for DH chains) and quaternion / pose conversions.

Homogeneous transforms are 4x4 (metres); quaternions are [w, x, y, z], unit, w >= 0.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def homogeneous_rot_x(angle_rad) -> np.ndarray:
    """Rotations about x as homogeneous transforms (..., 4, 4) for angles (...) in radians."""
    a = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    T = np.zeros(a.shape + (4, 4))
    T[..., 0, 0] = 1.0
    T[..., 1, 1], T[..., 1, 2], T[..., 2, 1], T[..., 2, 2] = c, -s, s, c
    T[..., 3, 3] = 1.0
    return T


def homogeneous_rot_z(angle_rad) -> np.ndarray:
    """Rotations about z as homogeneous transforms (..., 4, 4) for angles (...) in radians."""
    a = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    T = np.zeros(a.shape + (4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 1, 0], T[..., 1, 1] = c, -s, s, c
    T[..., 2, 2] = T[..., 3, 3] = 1.0
    return T


def homogeneous_translation(x: float, y: float, z: float) -> np.ndarray:
    """The translation (x, y, z) metres as a homogeneous transform (4, 4)."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def translated(T, offset) -> np.ndarray:
    """A copy of the transform ``T`` (4, 4) moved by ``offset`` (3,) metres (in its parent frame)."""
    out = np.array(T, dtype=np.float64)
    out[:3, 3] += offset
    return out


def matrix_to_quaternion_wxyz(R) -> np.ndarray:
    """Unit quaternions [w, x, y, z] (..., 4), w >= 0, of rotation matrices (..., 3, 3)."""
    R = np.asarray(R, dtype=np.float64)
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat(canonical=True, scalar_first=True)
    return q.reshape(*R.shape[:-2], 4)


def pose_from_position_quaternion(position, quaternion_wxyz) -> np.ndarray:
    """The homogeneous transform (4, 4) of a position (3,) metres and a quaternion [w, x, y, z]."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(np.asarray(quaternion_wxyz, dtype=np.float64), scalar_first=True).as_matrix()
    T[:3, 3] = position
    return T
