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
from .kinematics import ArmKinematics, forward_kinematics, tool_pose_and_jacobian


@dataclass(frozen=True)
class TrackIK:
    """IK along B paths of K tool poses: joint angles ``q`` (B, K, 7) rad, ``reached`` (B, K),
    the smallest joint-limit margin ``margin_rad`` (B, K), and ``first_failure`` (B,): the first
    step that is unreached or too close to a limit (-1: the whole path is feasible)."""

    q: np.ndarray
    reached: np.ndarray
    margin_rad: np.ndarray
    first_failure: np.ndarray

    @property
    def feasible(self) -> np.ndarray:
        return self.first_failure < 0


def tool_offset_from_observation(arm: ArmKinematics, q, T_base_tool) -> np.ndarray:
    """T_flange_tool (4, 4) from one observed joint configuration ``q`` (7,) and the tool
    pose the robot reports for it: the planner needs no gripper model of its own."""
    _, flange = forward_kinematics(arm, np.asarray(q, dtype=np.float64)[None])
    return np.linalg.inv(flange[0]) @ np.asarray(T_base_tool, dtype=np.float64)


def _pose_error(T_target: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(B, 6): position error (m) and rotation-vector error (rad) in the base frame."""
    dp = T_target[:, :3, 3] - T[:, :3, 3]
    dR = T_target[:, :3, :3] @ np.swapaxes(T[:, :3, :3], 1, 2)
    return np.concatenate([dp, Rotation.from_matrix(dR).as_rotvec()], axis=1)


def track_ik(arm: ArmKinematics, T_base_tool, q_start, T_flange_tool, *, iters: int = 25,
             tol_pos_m: float = 2e-3, tol_rot_rad: float = 0.02, min_margin_rad: float = math.radians(2.0),
             damping: float = 0.05) -> TrackIK:
    """Inverse kinematics along tool paths ``T_base_tool`` (B, K, 4, 4), warm-started from
    ``q_start`` (7,) at step 0 and from the previous step's solution after that.

    Damped least squares (``dq = J^T (J J^T + damping^2 I)^-1 e``, joints clipped to their
    limits), at most ``iters`` iterations per step; a step is reached when the position error
    is below ``tol_pos_m`` and the rotation error below ``tol_rot_rad``.
    """
    T = np.asarray(T_base_tool, dtype=np.float64)
    if T.ndim != 4 or T.shape[2:] != (4, 4) or T.shape[1] == 0 or not np.all(np.isfinite(T)):
        raise GeometryError(f"T_base_tool: expected finite tool poses (B, K, 4, 4), got shape {T.shape}")
    q0 = np.asarray(q_start, dtype=np.float64)
    if q0.shape != (7,) or not np.all(np.isfinite(q0)):
        raise GeometryError(f"q_start: expected 7 finite joint angles (rad), got {q0!r}")
    lim = arm.limits
    B, K = T.shape[:2]
    q = np.repeat(q0[None], B, axis=0)
    qs = np.empty((B, K, 7))
    reached = np.zeros((B, K), dtype=bool)
    eye = np.eye(6) * damping ** 2
    for k in range(K):
        target = T[:, k]
        for _ in range(iters):
            tool, J = tool_pose_and_jacobian(arm, q, T_flange_tool)
            e = _pose_error(target, tool)
            done = (np.linalg.norm(e[:, :3], axis=1) < tol_pos_m) & (np.linalg.norm(e[:, 3:], axis=1) < tol_rot_rad)
            if done.all():
                break
            dq = np.einsum("bji,bj->bi", J, np.linalg.solve(J @ np.swapaxes(J, 1, 2) + eye, e[:, :, None])[:, :, 0])
            q = np.where(done[:, None], q, np.clip(q + dq, lim[:, 0], lim[:, 1]))
        tool, _ = tool_pose_and_jacobian(arm, q, T_flange_tool)
        e = _pose_error(target, tool)
        reached[:, k] = (np.linalg.norm(e[:, :3], axis=1) < tol_pos_m) & (np.linalg.norm(e[:, 3:], axis=1) < tol_rot_rad)
        qs[:, k] = q
    finite = np.isfinite(lim)
    margin = np.minimum(np.where(finite[:, 0], qs - lim[:, 0], np.inf), np.where(finite[:, 1], lim[:, 1] - qs, np.inf))
    margin = margin.min(axis=2)
    bad = ~reached | (margin < min_margin_rad)
    first = np.where(bad.any(axis=1), bad.argmax(axis=1), -1)
    return TrackIK(q=qs, reached=reached, margin_rad=margin, first_failure=first)
