"""Observation and action spaces of the PourEnvs, and the decoding of an action into the
bottle's target pose (world frame, metres; quaternions wxyz)."""

from __future__ import annotations

import math

import numpy as np
from gymnasium.spaces import Box, Dict

from .errors import PourEnvError
from .transforms import make_T, mat_to_quat, quat_to_mat

# the action box (m, world): the table and the air above it, with the robot base inside
WORKSPACE_LOW_M = np.array([-0.4, -0.8, -0.05])
WORKSPACE_HIGH_M = np.array([1.1, 0.8, 1.0])
# perceived points are clipped to this box (m, world): a depth outlier must not leave the space
POINTS_LOW_M = np.array([-1.0, -1.5, -1.0], dtype=np.float32)
POINTS_HIGH_M = np.array([2.0, 1.5, 2.0], dtype=np.float32)
# a quaternion whose norm is below this has no direction to normalise to
MIN_QUATERNION_NORM = 1e-3
# with strict_quaternion: the tolerated distance of the norm from 1
STRICT_QUATERNION_TOL = 1e-3
#: privileged_state: the "environment_state" observation, the bottle's then the cup's true pose
ENVIRONMENT_STATE_NAMES = [f"{obj}_{n}" for obj in ("bottle", "cup") for n in ("x", "y", "z", "qw", "qx", "qy", "qz")]
# an "environment_state" pose: position (m, world; clipped to the points' box) + unit quaternion wxyz
_POSE_LOW = np.concatenate([POINTS_LOW_M, [-1] * 4]).astype(np.float32)
_POSE_HIGH = np.concatenate([POINTS_HIGH_M, [1] * 4]).astype(np.float32)


def observation_space(n_particles: int, image_size, pixels_cameras=(), privileged_state: bool = False,
                      n_joints: int = 7, cup_depth_size=None, scene_cloud_points: int = 0) -> Dict:
    """Dict of "particles.bottle", "particles.cup" (n, 3) float32 m, "pixels" uint8 (H, W, 3)
    (a Dict per camera with pixels_cameras) and "agent_pos" (7 + n_joints,) float32; with
    privileged_state also "environment_state" (14,) float32 (:func:`environment_state`); with
    cup_depth_size (H, W) also "cup_depth" (H, W) float32 m (0: no reading) and "cup_depth_camera"
    (25,) float32: that camera's K (3x3, pixels) and T_world_cam (4x4, OpenCV frame), row-major,
    and "pour_request" (3,) float32: the fill level, the share of the content asked, the grains."""
    n, (h, w) = n_particles, image_size
    pts = Box(np.tile(POINTS_LOW_M, (n, 1)), np.tile(POINTS_HIGH_M, (n, 1)), dtype=np.float32)
    q_hi = np.array([2 * math.pi] * n_joints, dtype=np.float32)
    agent_lo = np.concatenate([[-3, -3, -3], [-1] * 4, -q_hi]).astype(np.float32)
    spaces = {
        "particles.bottle": pts,
        "particles.cup": pts,
        "pixels": (Dict({c: Box(0, 255, (h, w, 3), dtype=np.uint8) for c in pixels_cameras})
                   if pixels_cameras else Box(0, 255, (h, w, 3), dtype=np.uint8)),
        "agent_pos": Box(agent_lo, -agent_lo, dtype=np.float32),
    }
    if privileged_state:
        spaces["environment_state"] = Box(np.tile(_POSE_LOW, 2), np.tile(_POSE_HIGH, 2), dtype=np.float32)
    if cup_depth_size is not None:
        spaces["cup_depth"] = Box(0.0, np.inf, tuple(cup_depth_size), dtype=np.float32)
        spaces["cup_depth_camera"] = Box(-np.inf, np.inf, (25,), dtype=np.float32)
        spaces["pour_request"] = Box(0.0, np.inf, (3,), dtype=np.float32)
    if scene_cloud_points:
        spaces["scene_points"] = Box(np.tile(POINTS_LOW_M, (scene_cloud_points, 1)), np.tile(POINTS_HIGH_M, (scene_cloud_points, 1)),
                                     dtype=np.float32)
        spaces["scene_points_count"] = Box(0.0, float(scene_cloud_points), (1,), dtype=np.float32)
    return Dict(spaces)


def environment_state(T_world_bottle, T_world_cup) -> np.ndarray:
    """float32 (14,): the bottle's true pose (x, y, z in metres, world frame, of its base centre;
    quaternion qw, qx, qy, qz with qw >= 0) followed by the cup's, in the order of
    ENVIRONMENT_STATE_NAMES. Positions are clipped to the perceived points' box
    (POINTS_LOW_M .. POINTS_HIGH_M) so that the observation stays in its space."""
    poses = [np.concatenate([np.clip(T[:3, 3], POINTS_LOW_M, POINTS_HIGH_M), mat_to_quat(T[:3, :3])])
             for T in (T_world_bottle, T_world_cup)]
    return np.concatenate(poses).astype(np.float32)


def action_space(action_frame: str, gripper: bool = False) -> Box:
    """Box (7,) float32: position (m) + quaternion wxyz; "relative": a displacement, whose
    extent is the workspace's either way. gripper (the full task): (8,), the gripper command
    in [0, 1] (0 open, 1 closed) last."""
    if action_frame == "relative":
        span = WORKSPACE_HIGH_M - WORKSPACE_LOW_M
        low, high = -span, span
    else:
        low, high = WORKSPACE_LOW_M, WORKSPACE_HIGH_M
    extra_lo, extra_hi = ([0.0], [1.0]) if gripper else ([], [])
    return Box(np.concatenate([low, [-1] * 4, extra_lo]).astype(np.float32),
               np.concatenate([high, [1] * 4, extra_hi]).astype(np.float32), dtype=np.float32)


def decode_tcp_action(action, action_frame: str, strict_quaternion: bool, T_world_tcp_first):
    """The full task's action (8,): (TCP target position (3,) m clipped to the workspace, unit
    quaternion wxyz (4,), clipped?, gripper command in [0, 1]). "relative": the pose is the
    TCP's displacement since T_world_tcp_first (target = D @ T_world_tcp_first)."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (8,):
        raise PourEnvError(f"the full task's action must have shape (8,) = the TCP's x, y, z (m, world) + quaternion "
                           f"w, x, y, z + the gripper command (0 open .. 1 closed); got shape {a.shape}. A 7-value "
                           f"bottle pose is the lifted protocol's action (gym_pour/PourFranka-v0)")
    if not np.isfinite(a[7]):
        raise PourEnvError(f"the gripper command (action[7]) must be finite; got {a[7]}")
    pos, quat, clipped = decode_action(a[:7], action_frame, strict_quaternion, T_world_tcp_first)
    return pos, quat, clipped, float(np.clip(a[7], 0.0, 1.0))


def decode_action(action, action_frame: str, strict_quaternion: bool, T_world_bottle_first):
    """(position (3,) m clipped to the workspace, unit quaternion wxyz (4,), clipped?) of the
    bottle's target in the world frame. "relative" actions are displacements D of the bottle
    since T_world_bottle_first (target = D @ T_world_bottle_first)."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (7,):
        raise PourEnvError(f"action must have shape (7,) = x, y, z (m, world) + quaternion w, x, y, z; "
                           f"got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise PourEnvError(f"action must be finite; got {a.tolist()}")
    n = np.linalg.norm(a[3:])
    if n < MIN_QUATERNION_NORM or (strict_quaternion and abs(n - 1.0) > STRICT_QUATERNION_TOL):
        raise PourEnvError(f"action quaternion (w, x, y, z) {a[3:].tolist()} has norm {n:.4g}; "
                           f"it must be a unit quaternion" + ("" if strict_quaternion else
                                                              " (norm >= 1e-3 is normalised)"))
    quat = a[3:] / n
    pos = a[:3]
    if action_frame == "relative":
        T = make_T(quat_to_mat(quat), pos) @ T_world_bottle_first
        pos, quat = T[:3, 3], mat_to_quat(T[:3, :3])
    clipped = np.clip(pos, WORKSPACE_LOW_M, WORKSPACE_HIGH_M)
    return clipped, quat, bool(np.any(clipped != pos))
