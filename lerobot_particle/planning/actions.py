"""Object poses → the env's actions: rigid displacements of the held object since the plan's
first frame, as ``relative_pose_wxyz`` 7-vectors [x, y, z, qw, qx, qy, qz] (metres, unit
quaternion, scalar first): T_world_obj(t) = D_t · T_world_obj(0)."""

from __future__ import annotations

import numpy as np

from ..geometry.transforms import matrix_to_quaternion_wxyz


def world_displacements(poses_cup: np.ndarray, cup_centre_world: np.ndarray) -> np.ndarray:
    """D_t = P_t · P_0⁻¹ (T, 4, 4) moved from the cup frame to the world frame (the cup frame is
    the world frame translated by the cup centre c): D_world = Tr(c) D_t Tr(-c)."""
    D = poses_cup @ np.linalg.inv(poses_cup[0])
    c = np.asarray(cup_centre_world, dtype=np.float64)
    D[:, :3, 3] += c - D[:, :3, :3] @ c
    return D


def displacement_actions(D_world: np.ndarray) -> np.ndarray:
    """``relative_pose_wxyz`` actions (T, 7) float32 from world-frame displacements (T, 4, 4)."""
    return np.concatenate([D_world[:, :3, 3], matrix_to_quaternion_wxyz(D_world[:, :3, :3])], axis=1).astype(np.float32)


def relative_pose_actions(poses_cup: np.ndarray, cup_centre_world: np.ndarray) -> np.ndarray:
    """``relative_pose_wxyz`` actions (T, 7) from plan poses P_t (T, 4, 4) in the cup frame."""
    return displacement_actions(world_displacements(poses_cup, cup_centre_world))
