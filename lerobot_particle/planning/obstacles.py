"""Keeping clear of what stands in the way (beyond the thesis, its 6.2: "obstacles and scene
constraints are not explicitly modeled").

The obstacle is what the camera sees beyond the two objects: the scene cloud, the depth points over
the table that are not on the bottle, the cup or the robot (gym_pour's ``scene_cloud``). A path
clashes at a step where the carried bottle, or the arm, comes within ``clearance_m`` of any of those
points. The bottle is the upright cylinder its first cloud spans (:func:`held_body_points`). The arm
is points along its links from the shoulder on and along the hand (:func:`arm_points`). A path may be
raised over the points under the bottle (:func:`lift_over_cloud`). Pure numpy (+ scipy's k-d tree);
metres, base = world frame.
"""

from __future__ import annotations

import numpy as np

from .. import geometry as g
from .kinematics import joint_positions

#: the held body: points around (per ring) and rings from its lowest to its highest seen point
HELD_BODY_AROUND, HELD_BODY_RINGS = 12, 8
#: points along the hand from the last joint to the tool point (m apart)
HAND_SPACING_M = 0.03
#: points on each link between two joints, from the shoulder on (a link of an arm is up to about 0.4 m long)
LINK_POINTS = 8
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
    (R, K, 4, 4): LINK_POINTS on each link from the shoulder (joint 2) on, and points every
    HAND_SPACING_M from the last joint to the tool point. A link's middle, not only its joints: a
    link 30-40 cm long passes an edge that both its joints clear. The held object's body is
    checked on its own (:func:`carried`)."""
    q = np.asarray(q, dtype=np.float64)
    R, K, n = q.shape
    axes = joint_positions(arm, q.reshape(R * K, n), first_joint=2).reshape(R, K, -1, 3)
    f = np.linspace(0.0, 1.0, LINK_POINTS, endpoint=False)[None, None, None, :, None]
    links = axes[..., :-1, None, :] + f * (axes[..., 1:, None, :] - axes[..., :-1, None, :])
    joints = np.concatenate([links.reshape(R, K, -1, 3), axes[..., -1:, :]], axis=2)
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


#: a lift over the scene cloud ramps in and out over this many steps on either side of where it is needed
CLOUD_LIFT_RAMP_STEPS = 12
#: a lift over the scene cloud keeps this much more than the clearance (m): in 6 of 48 trials over a box, the
#: bottle touched it with the plan 2.0-2.4 cm clear (the arm's tracking, the bottle's lowest point the camera misses)
CLOUD_LIFT_MARGIN_M = 0.02
#: the held body is raised this far (m) over the cup's points (and CLOUD_LIFT_MARGIN_M more) where a path
#: would graze the cup's wall (the feasibility search's last row: planning.planner)
CUP_LIFT_CLEARANCE_M = 0.01


def lift_over_cloud(D_world, body_world, obstacle_world, clearance_m: float, margin_m: float = CLOUD_LIFT_MARGIN_M,
                    ramp_steps: int = CLOUD_LIFT_RAMP_STEPS) -> tuple[np.ndarray, float]:
    """The path ``D_world`` (K, 4, 4) raised, step by step, just enough that the carried body
    (``body_world`` (P, 3), moved by each D_k) passes ``clearance_m + margin_m`` (m) above every point
    of the obstacle cloud (M, 3) under it: within ``clearance_m`` horizontally of a body point and lower
    than the body's top plus ``clearance_m`` at that step (what hangs above it, a shelf, is left to the
    arm's check). The height needed at each step is spread over ``ramp_steps`` steps either side
    (minimum jerk), and the start is kept where it was observed. Returns the path and its largest
    lift (m).

    Unlike :func:`~lerobot_particle.geometry.lift_over`, which raises a path by a fixed height until
    the bottle tilts, this one holds as long as the body is over the obstacle: a generated pour
    that starts to tilt while it still crosses a box between the bottle and the cup."""
    from scipy.spatial import cKDTree

    from ..geometry.rigid import min_jerk

    D = np.asarray(D_world, dtype=np.float64)
    obstacle = np.asarray(obstacle_world, dtype=np.float64).reshape(-1, 3)
    if D.ndim != 3 or D.shape[1:] != (4, 4) or len(D) < 2 or not np.isfinite(clearance_m) or clearance_m <= 0 or margin_m < 0:
        raise g.GeometryError(f"lift_over_cloud: expected (K >= 2, 4, 4) displacements, a clearance > 0 m and a margin "
                              f">= 0 m, got shape {D.shape}, {clearance_m!r} and {margin_m!r}")
    K = len(D)
    if len(obstacle) == 0:
        return D.copy(), 0.0
    moved = carried(body_world, D)
    top = moved[..., 2].max(axis=1)  # (K,)
    moved = moved.reshape(-1, 3)  # (K * P, 3)
    pairs = cKDTree(moved[:, :2]).sparse_distance_matrix(cKDTree(obstacle[:, :2]), clearance_m, output_type="ndarray")
    need = np.zeros(K)
    if len(pairs):
        i, j = pairs["i"], pairs["j"]
        step = i // (len(moved) // K)
        below = obstacle[j, 2] <= top[step] + clearance_m
        np.maximum.at(need, step[below], obstacle[j[below], 2] + clearance_m + margin_m - moved[i[below], 2])
    if not need.any():
        return D.copy(), 0.0
    steps = np.arange(K)
    weight = min_jerk(np.clip(1.0 - np.abs(steps[:, None] - steps[None, :]) / max(ramp_steps, 1), 0.0, 1.0))  # (K, K)
    lift = (weight * need[None, :]).max(axis=1)
    lift *= min_jerk(np.clip(steps / max(ramp_steps, 1), 0.0, 1.0))  # the start stays where it was observed
    out = D.copy()
    out[:, 2, 3] += lift
    return out, float(lift.max())
