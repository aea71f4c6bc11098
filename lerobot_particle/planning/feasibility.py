"""Kinematic feasibility of planned object motions for a given arm (optional planning step).

The object is held rigidly, so the tool follows it: ``T_tool(t) = D_t T_tool(0)`` with D_t the
object's displacement since the first frame (base frame). :func:`track_ik` solves inverse
kinematics along that path by damped least squares, warm-started step by step from the arm's
observed joint angles (as the arm itself would move), and reports where it first fails: the
target is not reached, or a joint comes within ``min_margin_rad`` of its limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..geometry import GeometryError
from .kinematics import ArmKinematics, forward_kinematics, joint_positions, tool_pose_and_jacobian


def first_true(mask: np.ndarray) -> np.ndarray:
    """(B,) the first index along the last axis where ``mask`` (B, K) is True, -1 where it never is."""
    return np.where(mask.any(axis=1), mask.argmax(axis=1), -1)


@dataclass(frozen=True)
class TrackIK:
    """IK along B paths of K tool poses: joint angles ``q`` (B, K, n) rad, ``reached`` (B, K),
    the smallest joint-limit margin ``margin_rad`` (B, K), and ``first_failure`` (B,): the first
    step that is unreached or too close to a limit (-1: the whole path is feasible)."""

    q: np.ndarray
    reached: np.ndarray
    margin_rad: np.ndarray
    first_failure: np.ndarray
    spin_rad: np.ndarray | None = None  # (B, K) the free spin about the object's axis (spin_axis_tool given)
    tool_poses: np.ndarray | None = None  # (B, K, 4, 4) the tool poses the joints reach (spin_axis_tool given)
    # (B, K) elbow and wrist clear of the floor (floor_clearance_m given); True from a path's first failure on
    above_floor: np.ndarray | None = None

    @property
    def feasible(self) -> np.ndarray:
        return self.first_failure < 0

    def failed_steps(self, min_margin_rad: float) -> np.ndarray:
        """(B, K) the steps that fail: unreached, within ``min_margin_rad`` of a limit, or (with
        the floor) too low; ``first_true`` of it is ``first_failure``."""
        return _failed_steps(self.reached, self.margin_rad, self.above_floor, min_margin_rad)

    def restricted(self, rows: slice, length: int, min_margin_rad: float) -> TrackIK:
        """The paths ``rows`` over their first ``length`` steps, as :func:`track_ik` of those alone
        returns them: a path's steps depend only on its own earlier steps, so padding a short
        path with more steps (to batch it with longer ones) changes nothing before them."""
        cut = {f: None if getattr(self, f) is None else getattr(self, f)[rows, :length]
               for f in ("q", "reached", "margin_rad", "spin_rad", "tool_poses", "above_floor")}
        bad = _failed_steps(cut["reached"], cut["margin_rad"], cut["above_floor"], min_margin_rad)
        return TrackIK(**cut, first_failure=first_true(bad))


def _failed_steps(reached, margin_rad, above_floor, min_margin_rad: float) -> np.ndarray:
    bad = ~reached | (margin_rad < min_margin_rad)
    return bad if above_floor is None else bad | ~above_floor


def tool_offset_from_observation(arm: ArmKinematics, q, T_base_tool) -> np.ndarray:
    """T_frame_tool (4, 4): the reported tool pose in the arm's tool frame, from one observed
    joint configuration ``q`` (n,) and the tool pose the robot reports for it (identity when
    the description's tool frame is the reported tool; otherwise the planner still needs no
    gripper model of its own)."""
    frame = forward_kinematics(arm, np.asarray(q, dtype=np.float64)[None])
    return np.linalg.inv(frame[0]) @ np.asarray(T_base_tool, dtype=np.float64)


def rotation_vectors(R: np.ndarray) -> np.ndarray:
    """(B, 3) the rotation vectors (axis times angle, rad) of rotation matrices ``R`` (B, 3, 3):
    the logarithm from the matrix's skew part and trace, and scipy's quaternion route for the
    angles beyond 150° (where the skew part no longer fixes the axis well)."""
    skew = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    cos = np.clip(0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0), -1.0, 1.0)
    sin = np.sqrt(np.einsum("bi,bi->b", skew, skew))
    angle = np.arctan2(sin, cos)
    # angle / sin(angle), with its series where sin is tiny (1 + angle^2 / 6)
    scale = np.where(sin > 1e-8, angle / np.maximum(sin, 1e-300), 1.0 + angle * angle / 6.0)
    out = skew * scale[:, None]
    wide = cos < _COS_150
    if wide.any():
        out[wide] = Rotation.from_matrix(R[wide]).as_rotvec()
    return out


_COS_150 = math.cos(math.radians(150.0))


def _pose_error(T_target: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(B, 6): position error (m) and rotation-vector error (rad) in the base frame."""
    dp = T_target[:, :3, 3] - T[:, :3, 3]
    dR = T_target[:, :3, :3] @ np.swapaxes(T[:, :3, :3], 1, 2)
    return np.concatenate([dp, rotation_vectors(dR)], axis=1)


def spin_about_tool_axis(point_tool, direction_tool, angle_rad) -> np.ndarray:
    """(B, 4, 4) rotations by ``angle_rad`` (B,) about the line through ``point_tool`` along the
    unit ``direction_tool`` (tool frame, m), as transforms in the tool frame."""
    a = np.asarray(angle_rad, dtype=np.float64)
    R = Rotation.from_rotvec(direction_tool[None] * a[:, None]).as_matrix()
    S = np.repeat(np.eye(4)[None], len(a), axis=0)
    S[:, :3, :3] = R
    S[:, :3, 3] = point_tool - R @ point_tool
    return S


def _limit_weights(q, lim, finite, min_margin_rad: float, ramp_rad: float) -> np.ndarray:
    """(B, n) joint weights of the weighted DLS: 1 far from a limit, falling to 0 at
    ``min_margin_rad`` from it over ``ramp_rad`` (continuous joints: 1)."""
    d = np.minimum(np.where(finite[:, 0], q - lim[:, 0], np.inf), np.where(finite[:, 1], lim[:, 1] - q, np.inf))
    return np.clip((d - min_margin_rad) / ramp_rad, 0.0, 1.0)


def track_ik(arm: ArmKinematics, T_base_tool, q_start, T_frame_tool, *, iters: int = 25,
             tol_pos_m: float = 2e-3, tol_rot_rad: float = 0.02, min_margin_rad: float = math.radians(2.0),
             damping: float = 0.05, spin_axis_tool=None, spin_weight: float = 100.0,
             limit_ramp_rad: float = math.radians(15.0), floor_clearance_m: float | None = None) -> TrackIK:
    """Inverse kinematics along tool paths ``T_base_tool`` (B, K, 4, 4), warm-started from
    ``q_start`` (n,) at step 0 and from the previous step's solution after that.

    Damped least squares (``dq = J^T (J J^T + damping^2 I)^-1 e``, joints clipped to their
    limits), at most ``iters`` iterations per step; a step is reached when the position error
    is below ``tol_pos_m`` and the rotation error below ``tol_rot_rad``. A path is not followed
    past its first failure (unreached, or within ``min_margin_rad`` of a limit): its joints stay
    where it failed and its later steps count as unreached. One forward-kinematics call per
    iteration: the pose after a step's last update starts the next step.

    ``spin_axis_tool`` = (point (3,), unit direction (3,)) in the tool frame: the held object is
    round about that line, so its spin about it is free at every step (the redundancy a round
    bottle gives, beyond the arm's own). The target of step k is then ``T_k S(phi_k)`` with the
    spin phi_k solved with the joints (warm-started from phi_{k-1}), and the joints are
    weighted by their distance to their limits (weighted DLS, :func:`_limit_weights`), so the
    spare freedom keeps them away from the limits. The spin's weight ``spin_weight`` (a joint's:
    1) makes it the cheap way to turn about the axis: the hand turns about the bottle only when
    the joints gain from it. ``spin_rad`` and ``tool_poses`` say what was reached.

    ``floor_clearance_m``: the plane z = 0 of the base frame is a floor (gym_pour: the table top);
    a step also fails when a joint point from the elbow on (:func:`joint_positions`) comes
    lower than this above it, or lower than it started when it started lower.
    """
    T = np.asarray(T_base_tool, dtype=np.float64)
    if T.ndim != 4 or T.shape[2:] != (4, 4) or T.shape[1] == 0 or not np.all(np.isfinite(T)):
        raise GeometryError(f"T_base_tool: expected finite tool poses (B, K, 4, 4), got shape {T.shape}")
    q0 = np.asarray(q_start, dtype=np.float64)
    n = arm.n_joints
    if q0.shape != (n,) or not np.all(np.isfinite(q0)):
        raise GeometryError(f"q_start: expected {n} finite joint angles (rad) for arm {arm.name!r}, got {q0!r}")
    lim = arm.limits
    finite = np.isfinite(lim)
    B, K = T.shape[:2]
    q = np.repeat(q0[None], B, axis=0)
    qs = np.empty((B, K, n))
    reached = np.zeros((B, K), dtype=bool)
    margin = np.empty((B, K))
    failed = np.zeros(B, dtype=bool)
    eye = np.eye(6) * damping ** 2
    floor = floor_clearance_m is not None
    if floor:  # the joint points (B, joints, 3) come with each pose and Jacobian, from the same kinematics
        tool, J, points = tool_pose_and_jacobian(arm, q, T_frame_tool, with_joint_positions=True)
        floor_z = np.minimum(points[..., 2], floor_clearance_m)  # (B, joints)
        above_floor = np.ones((B, K), dtype=bool)
    else:
        tool, J = tool_pose_and_jacobian(arm, q, T_frame_tool)
    free_spin = spin_axis_tool is not None
    if free_spin:
        c_tool, u_tool = (np.asarray(v, dtype=np.float64) for v in spin_axis_tool)
        if c_tool.shape != (3,) or u_tool.shape != (3,) or not np.isclose(np.linalg.norm(u_tool), 1.0):
            raise GeometryError(f"spin_axis_tool: expected (point (3,), unit direction (3,)), got {spin_axis_tool!r}")
        phi = np.zeros(B)
        phis = np.zeros((B, K))
        reached_poses = np.empty((B, K, 4, 4))

    def within_tolerance(target, tool):
        e = _pose_error(target, tool)
        sq = e * e
        return e, (sq[:, :3].sum(axis=1) < tol_pos_m ** 2) & (sq[:, 3:].sum(axis=1) < tol_rot_rad ** 2)

    for k in range(K):
        # Only the paths still iterating at this step are computed: a path's update depends on its
        # own state alone, and a path that is done or failed keeps its joints (and so its pose)
        # for the rest of the step, so leaving it out changes no number of any path.
        rows = np.nonzero(~failed)[0]
        for _ in range(iters):
            if rows.size == 0:
                break
            Tk = T[rows, k]
            target = Tk @ spin_about_tool_axis(c_tool, u_tool, phi[rows]) if free_spin else Tk
            e, done = within_tolerance(target, tool[rows])
            if done.all():
                break
            rows, target, e = rows[~done], target[~done], e[~done]
            Jr, qr = J[rows], q[rows]
            if free_spin:  # unknowns (q, phi): J dq - t_phi dphi = e, t_phi the target's twist per radian of spin
                w_axis = target[:, :3, :3] @ u_tool
                c = target[:, :3, :3] @ c_tool + target[:, :3, 3]
                t_phi = np.concatenate([np.cross(w_axis, target[:, :3, 3] - c), w_axis], axis=1)
                A = np.concatenate([Jr, -t_phi[:, :, None]], axis=2)
                W = np.concatenate([_limit_weights(qr, lim, finite, min_margin_rad, limit_ramp_rad),
                                    np.full((len(rows), 1), spin_weight)], axis=1)
                AW = A * W[:, None, :]
                dx = W * np.einsum("bji,bj->bi", A, np.linalg.solve(AW @ np.swapaxes(A, 1, 2) + eye, e[:, :, None])[:, :, 0])
                dq, dphi = dx[:, :n], dx[:, n]
                phi[rows] = phi[rows] + dphi
            else:
                dq = np.einsum("bji,bj->bi", Jr, np.linalg.solve(Jr @ np.swapaxes(Jr, 1, 2) + eye, e[:, :, None])[:, :, 0])
            q[rows] = np.clip(qr + dq, lim[:, 0], lim[:, 1])
            if floor:
                tool[rows], J[rows], points[rows] = tool_pose_and_jacobian(arm, q[rows], T_frame_tool,
                                                                           with_joint_positions=True)
            else:
                tool[rows], J[rows] = tool_pose_and_jacobian(arm, q[rows], T_frame_tool)
        target = T[:, k] @ spin_about_tool_axis(c_tool, u_tool, phi) if free_spin else T[:, k]
        reached[:, k] = within_tolerance(target, tool)[1] & ~failed
        qs[:, k] = q
        if free_spin:
            phis[:, k] = phi
            reached_poses[:, k] = target
        margin[:, k] = np.minimum(np.where(finite[:, 0], q - lim[:, 0], np.inf),
                                  np.where(finite[:, 1], lim[:, 1] - q, np.inf)).min(axis=1)
        failed |= ~reached[:, k] | (margin[:, k] < min_margin_rad)
        if floor:  # the paths not failed yet (a failed path's later steps do not count)
            alive = ~failed
            above_floor[alive, k] = (points[alive][..., 2] >= floor_z[alive] - 1e-9).all(axis=1)
            failed |= ~above_floor[:, k]
    bad = _failed_steps(reached, margin, above_floor if floor else None, min_margin_rad)
    return TrackIK(q=qs, reached=reached, margin_rad=margin, first_failure=first_true(bad),
                   spin_rad=phis if free_spin else None, tool_poses=reached_poses if free_spin else None,
                   above_floor=above_floor if floor else None)


#: spacing (m) of the points checked along the hand, from the last joint to the tool point
HAND_POINT_SPACING_M = 0.03
#: a gripper's fingers as the clearance check sees them: the corners and edge middles of each pad's
#: outer face, this far outside the held object's radius along the tool's y axis (the closing
#: direction: a pad's thickness, m), at these offsets along the tool's x axis (its width) and z
#: axis (the approach; its length) from the tool point. gym_pour's pads (the Franka Hand's, the
#: 2F-85's) are 1.6 cm thick, 2.2 cm wide and 6-6.7 cm long; points on the pads' centre lines,
#: 1 cm out, missed a corner that caught the cup's rim.
FINGER_OUTSIDE_HELD_M = 0.016
FINGER_ACROSS_M = (-0.011, 0.011)
FINGER_ALONG_APPROACH_M = (-0.03, 0.0, 0.03)
#: the held object's body (``held_points_tool``) may come this close (m) to the cup's cylinder below its
#: rim: it fails a path where it would go into the wall, not where it passes near it
HELD_BODY_CLEARANCE_M = 0.0
#: nor deeper than this (m) below the table top (z = 0 of the base frame; or below its own lowest point at
#: the start, a bottle that stands on it): a placed bottle's planned end may press a little into the
#: table, a plan that drives a lifted bottle down through it fails
HELD_BODY_FLOOR_TOLERANCE_M = 0.02


def finger_points_tool(held_radius_m: float) -> np.ndarray:
    """The fingers' checked points (F, 3) in the tool frame (metres): either side of the held
    object (tool y = ±(``held_radius_m`` + FINGER_OUTSIDE_HELD_M)), across the pads (tool x,
    FINGER_ACROSS_M) and along them (tool z, FINGER_ALONG_APPROACH_M)."""
    y = held_radius_m + FINGER_OUTSIDE_HELD_M
    return np.array([[x, side * y, z] for side in (1.0, -1.0) for x in FINGER_ACROSS_M for z in FINGER_ALONG_APPROACH_M])


def target_clearance_failures(arm: ArmKinematics, q, tool_points, target_points, *, clearance_m: float,
                              held_radius_m: float, per_step: bool = False, checked: np.ndarray | None = None,
                              tool_rotations=None, finger_clearance_m: float | None = None,
                              held_points_tool=None) -> np.ndarray:
    """The first step (B,) at which the arm comes within ``clearance_m`` of the target object
    (-1: never), for joint angles ``q`` (B, K, n) and tool points ``tool_points`` (B, K, 3), base
    frame, metres; ``per_step``: instead, whether it does at each step (B, K). ``checked`` (B, K)
    bool: check only those steps (the others count as clear); each checked step's answer is the
    one checking every step gives.

    The target (the cup) is its observed cloud ``target_points`` (N, 3) taken as an upright
    cylinder: the axis of a circle fitted to it (:func:`~lerobot_particle.geometry.vertical_axis_xy`),
    as wide as its widest point and as tall as its highest (a cloud with no round wall: about
    its centroid). Checked are the joint points from the
    elbow on (:func:`joint_positions`) and points every :data:`HAND_POINT_SPACING_M` along the
    hand, from the last joint to the tool point, except within ``held_radius_m`` + 1 cm of the
    tool point (the held object's own body, which may come near the cup). A grasp from behind
    that carries the bottle toward a cup on the hand's side drives the hand into the cup; the
    kinematic check alone does not see it.

    With ``tool_rotations`` (B, K, 3, 3) and ``finger_clearance_m``, a gripper's fingers are
    checked too (:func:`finger_points_tool`), against that smaller clearance: they hold the
    bottle, whose mouth goes over the cup, so the finger under a bottle tilted toward the cup
    passes close to the rim (the full task's physical fingers hit it where the tilt is low).
    ``held_points_tool`` (H, 3), the held object's body in the tool frame (it moves with the hand;
    checked with ``tool_rotations``, fingers or not), against HELD_BODY_CLEARANCE_M: a bottle carried
    toward the cup below its rim knocks its base against the wall, and the arm, pushed off its path,
    no longer follows it; and against the table (HELD_BODY_FLOOR_TOLERANCE_M): a plan that lowers a
    lifted bottle into it.
    """
    from ..geometry import vertical_axis_xy

    q = np.asarray(q, dtype=np.float64)
    B, K, n = q.shape
    target = np.asarray(target_points, dtype=np.float64)
    centre = target[:, :2].mean(axis=0)
    extent = float(np.linalg.norm(target[:, :2] - centre, axis=1).max())
    try:
        axis_xy, _ = vertical_axis_xy(target)
    except GeometryError:
        axis_xy = centre
    if not np.all(np.isfinite(axis_xy)) or np.linalg.norm(axis_xy - centre) > extent:  # no round wall seen
        axis_xy = centre
    radius = float(np.linalg.norm(target[:, :2] - axis_xy, axis=1).max())
    top = float(target[:, 2].max())
    checked = np.ones((B, K), dtype=bool) if checked is None else np.asarray(checked, dtype=bool)
    if checked.shape != (B, K):
        raise GeometryError(f"checked: expected a (B, K) = {(B, K)} mask of the steps to check, got shape {checked.shape}")
    inside = np.zeros((B, K), dtype=bool)
    if checked.any():
        joints = joint_positions(arm, q[checked])  # (C, J, 3): the checked steps only
        tool = np.asarray(tool_points, dtype=np.float64)[checked][:, None, :]  # (C, 1, 3)
        last = joints[:, -1:, :]
        length = np.linalg.norm(last - tool, axis=-1, keepdims=True)  # (C, 1, 1)
        skip = held_radius_m + 0.01
        # distances from the tool point; beyond a step's own hand length its points are the last joint
        s = np.arange(skip, float(length.max()) + 1e-9, HAND_POINT_SPACING_M)
        frac = np.clip(s[None, :, None] / np.maximum(length, 1e-9), 0.0, 1.0)  # (C, S, 1)
        hand = tool + frac * (last - tool)
        points = np.concatenate([joints, hand], axis=1)
        hit = ((np.linalg.norm(points[..., :2] - axis_xy, axis=-1) < radius + clearance_m)
               & (points[..., 2] < top + clearance_m)).any(axis=1)
        if tool_rotations is not None and (finger_clearance_m is not None or held_points_tool is not None):
            R = np.asarray(tool_rotations, dtype=np.float64)
            if R.shape != (B, K, 3, 3):
                raise GeometryError(f"tool_rotations: expected (B, K, 3, 3) = {(B, K, 3, 3)}, got shape {R.shape}")
            held = None if held_points_tool is None else np.asarray(held_points_tool, dtype=np.float64).reshape(-1, 3)
            parts = [] if finger_clearance_m is None else [(finger_points_tool(held_radius_m), finger_clearance_m)]
            if held is not None:
                parts.append((held, HELD_BODY_CLEARANCE_M))
            for local, margin in parts:
                points = tool + np.einsum("cij,fj->cfi", R[checked], local)
                hit |= ((np.linalg.norm(points[..., :2] - axis_xy, axis=-1) < radius + margin)
                        & (points[..., 2] < top + margin)).any(axis=1)
                if local is held:  # and above the table: z = 0, or the body's lowest point at the start
                    start_z = float((np.asarray(tool_points, dtype=np.float64)[0, 0] + held @ R[0, 0].T)[:, 2].min())
                    hit |= points[..., 2].min(axis=1) < min(0.0, start_z) - HELD_BODY_FLOOR_TOLERANCE_M
        inside[checked] = hit
    return inside if per_step else first_true(inside)
