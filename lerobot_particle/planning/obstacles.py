"""Keeping clear of what stands in the way (beyond the thesis, its 6.2: "obstacles and scene
constraints are not explicitly modeled").

The obstacle is what the camera sees beyond the two objects: the scene cloud, the depth points over
the table that are not on the bottle, the cup or the robot (gym_pour's ``scene_cloud``). A path
clashes at a step where the carried bottle, or the arm, comes within ``clearance_m`` of any of those
points. The bottle is the upright cylinder its first cloud spans (:func:`held_body_points`). The arm
is its joints from the elbow on and points along the hand (:func:`arm_points`). Pure numpy (+ scipy's
k-d tree); metres, base = world frame.
"""

from __future__ import annotations

import numpy as np

from .. import geometry as g
from .kinematics import joint_positions

#: the held body: points around (per ring) and rings from its lowest to its highest seen point
HELD_BODY_AROUND, HELD_BODY_RINGS = 12, 8
#: points along the hand from the last joint to the tool point (m apart)
HAND_SPACING_M = 0.03
#: the arm's points stand for links this thick (m): they keep this much more clearance than the bottle's
#: surface (a Franka link is about 6 cm in radius; its elbow passed under a shelf whose edge it hit)
ARM_LINK_RADIUS_M = 0.06


def held_body_points(cloud_world) -> np.ndarray:
    """(HELD_BODY_AROUND * HELD_BODY_RINGS, 3) points on the upright cylinder a round object's cloud
    (N, 3) spans: about its vertical axis (:func:`~lerobot_particle.geometry.vertical_axis_xy`, at
    most the cloud's own horizontal extent wide), from its lowest to its highest point. The camera sees
    the near half of the bottle; the cylinder stands in for the half it cannot see."""
    pts = np.asarray(cloud_world, dtype=np.float64)
    centre = pts[:, :2].mean(axis=0)
    extent = float(np.linalg.norm(pts[:, :2] - centre, axis=1).max())
    try:
        axis_xy, radius = g.vertical_axis_xy(pts)
    except g.GeometryError:
        axis_xy, radius = centre, extent
    if not np.all(np.isfinite(axis_xy)) or np.linalg.norm(axis_xy - centre) > extent:
        axis_xy, radius = centre, extent
    radius = min(float(radius), extent)
    a = np.linspace(0.0, 2 * np.pi, HELD_BODY_AROUND, endpoint=False)
    ring = axis_xy + radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    z = np.linspace(pts[:, 2].min(), pts[:, 2].max(), HELD_BODY_RINGS)
    return np.concatenate([np.column_stack([ring, np.full(HELD_BODY_AROUND, zi)]) for zi in z])


def carried(points_world, D_world) -> np.ndarray:
    """``points_world`` (P, 3) moved by each displacement D_world (..., 4, 4): (..., P, 3)."""
    D = np.asarray(D_world, dtype=np.float64)
    return np.einsum("...ij,pj->...pi", D[..., :3, :3], np.asarray(points_world, dtype=np.float64)) + D[..., None, :3, 3]


def arm_points(arm, q, tool_poses) -> np.ndarray:
    """(R, K, P, 3) points of the arm at joint angles ``q`` (R, K, n) with its tool at ``tool_poses``
    (R, K, 4, 4): the joints from the elbow on, and points every HAND_SPACING_M from the last joint to
    the tool point. The held object's body is checked on its own (:func:`carried`)."""
    q = np.asarray(q, dtype=np.float64)
    R, K, n = q.shape
    joints = joint_positions(arm, q.reshape(R * K, n)).reshape(R, K, -1, 3)
    tool = np.asarray(tool_poses, dtype=np.float64)[..., None, :3, 3]  # (R, K, 1, 3)
    last = joints[..., -1:, :]
    length = float(np.linalg.norm(last - tool, axis=-1).max())
    frac = np.arange(HAND_SPACING_M, length + 1e-9, HAND_SPACING_M)[None, None, :, None] / np.maximum(
        np.linalg.norm(last - tool, axis=-1, keepdims=True), 1e-9)
    hand = tool + np.clip(frac, 0.0, 1.0) * (last - tool)
    return np.concatenate([joints, hand], axis=2)


def clash_steps(points, obstacle_world, clearance_m: float, checked=None) -> np.ndarray:
    """(R, K) whether any of a step's points (R, K, P, 3) comes within ``clearance_m`` (m) of the
    obstacle cloud (M, 3). ``checked`` (R, K) bool: only those steps are checked (the rest are clear)."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=np.float64)
    R, K, P, _ = points.shape
    out = np.zeros((R, K), dtype=bool)
    obstacle = np.asarray(obstacle_world, dtype=np.float64).reshape(-1, 3)
    if len(obstacle) == 0:
        return out
    mask = np.ones((R, K), dtype=bool) if checked is None else np.asarray(checked, dtype=bool)
    if not mask.any():
        return out
    dist, _ = cKDTree(obstacle).query(points[mask].reshape(-1, 3), distance_upper_bound=clearance_m)
    out[mask] = np.isfinite(dist).reshape(-1, P).any(axis=1)
    return out


def clearance(points, obstacle_world) -> float:
    """The smallest distance (m) between any of ``points`` (..., 3) and the obstacle cloud (M, 3)
    (inf without obstacle points)."""
    from scipy.spatial import cKDTree

    obstacle = np.asarray(obstacle_world, dtype=np.float64).reshape(-1, 3)
    if len(obstacle) == 0:
        return float("inf")
    dist, _ = cKDTree(obstacle).query(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    return float(dist.min())


def first_clear(order, path, body_world, obstacle_world, clearance_m: float):
    """Selection kept clear of the obstacle: the first candidate of ``order`` (indices, by D_M²) whose
    path keeps the carried body (P, 3, world) ``clearance_m`` (m) from the obstacle cloud; none: the one
    that comes least close. ``path(index)`` -> (plan, poses, D_world (K, 4, 4)); returns (plan, poses)."""
    best = None
    for index in order:
        plan, poses, D_world = path(int(index))
        gap = clearance(carried(body_world, D_world), obstacle_world)
        if gap >= clearance_m:
            return plan, poses
        if best is None or gap > best[0]:
            best = (gap, plan, poses)
    return best[1], best[2]
