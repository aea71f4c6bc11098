"""Arm kinematics from the makers' published tables, for planning-time feasibility checks.

Pure numpy: batched forward kinematics and the geometric Jacobian of a 7-joint serial arm
given by its Denavit-Hartenberg table. The robot base is the frame the poses are given in
(in ``gym_pour`` the world origin). ``gym_pour`` builds its MuJoCo arms from the same
published tables; ``tests/planning/test_kinematics.py`` checks that both agree.

- Franka Emika Panda: modified (Craig) DH, ``T_{i-1,i} = RotX(alpha) TransX(a) RotZ(q) TransZ(d)``.
- Kinova Gen3 7-DoF: classic DH (user guide), a base -> frame 0 rotation of pi about x, then
  ``T_{i-1,i} = RotZ(q + offset) TransZ(d) TransX(a) RotX(alpha)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import GeometryError
from ..geometry.transforms import homogeneous_rot_x, homogeneous_rot_z, homogeneous_translation

PI = math.pi


@dataclass(frozen=True)
class ArmKinematics:
    """A 7-joint arm: DH rows (modified: (a, d, alpha); classic: (alpha, a, d, theta_offset),
    metres / radians), the flange row (modified only), and joint limits (rad; +-inf for
    continuous joints)."""

    name: str
    convention: str
    dh: tuple
    flange: tuple
    base_rot_x_rad: float
    joint_limits_rad: tuple

    @property
    def limits(self) -> np.ndarray:
        """(7, 2) lower / upper joint limits (rad), +-inf for continuous joints."""
        return np.array([(-np.inf, np.inf) if lim is None else lim for lim in self.joint_limits_rad], dtype=np.float64)


FRANKA_PANDA = ArmKinematics(
    name="franka",
    convention="modified",
    dh=((0.0, 0.333, 0.0), (0.0, 0.0, -PI / 2), (0.0, 0.316, PI / 2), (0.0825, 0.0, PI / 2),
        (-0.0825, 0.384, -PI / 2), (0.0, 0.0, PI / 2), (0.088, 0.0, PI / 2)),
    flange=(0.0, 0.107, 0.0),
    base_rot_x_rad=0.0,
    joint_limits_rad=((-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698),
                      (-2.8973, 2.8973), (-0.0175, 3.7525), (-2.8973, 2.8973)),
)

KINOVA_GEN3 = ArmKinematics(
    name="kinova",
    convention="classic",
    dh=((PI / 2, 0.0, -0.2848, 0.0), (PI / 2, 0.0, -0.0118, PI), (PI / 2, 0.0, -0.4208, PI),
        (PI / 2, 0.0, -0.0128, PI), (PI / 2, 0.0, -0.3143, PI), (PI / 2, 0.0, 0.0, PI),
        (PI, 0.0, -0.1674, PI)),
    flange=(0.0, 0.0, 0.0),
    base_rot_x_rad=PI,
    joint_limits_rad=(None, (-2.2497, 2.2497), None, (-2.5796, 2.5796), None, (-2.0996, 2.0996), None),
)

ARMS = {"franka": FRANKA_PANDA, "kinova": KINOVA_GEN3}


def get_arm(name: str) -> ArmKinematics:
    """The arm called ``name`` ("franka" or "kinova")."""
    if name not in ARMS:
        raise GeometryError(f"unknown arm {name!r}; known: {sorted(ARMS)}")
    return ARMS[name]


def forward_kinematics(arm: ArmKinematics, q) -> tuple[np.ndarray, np.ndarray]:
    """Joint frames and flange pose for joint angles ``q`` (B, 7) (rad).

    Returns ``joints`` (B, 7, 4, 4): the frame whose z axis and origin are joint i's axis and
    a point on it, and ``flange`` (B, 4, 4): the flange / tool interface, in the base frame.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 7 or not np.all(np.isfinite(q)):
        raise GeometryError(f"q: expected finite joint angles (B, 7) in rad, got shape {q.shape}")
    B = q.shape[0]
    joints = np.empty((B, 7, 4, 4))
    if arm.convention == "modified":
        T = np.broadcast_to(np.eye(4), (B, 4, 4))
        for i, (a, d, alpha) in enumerate(arm.dh):
            T = (T @ (homogeneous_rot_x(alpha) @ homogeneous_translation(a, 0, 0)) @ homogeneous_rot_z(q[:, i])
                 @ homogeneous_translation(0, 0, d))
            joints[:, i] = T
        a, d, alpha = arm.flange
        flange = T @ (homogeneous_rot_x(alpha) @ homogeneous_translation(a, 0, 0) @ homogeneous_translation(0, 0, d))
    elif arm.convention == "classic":
        T = np.broadcast_to(homogeneous_rot_x(arm.base_rot_x_rad), (B, 4, 4))
        for i, (alpha, a, d, offset) in enumerate(arm.dh):
            T = T @ homogeneous_rot_z(q[:, i] + offset)
            joints[:, i] = T
            T = T @ (homogeneous_translation(0, 0, d) @ homogeneous_translation(a, 0, 0) @ homogeneous_rot_x(alpha))
        flange = T
    else:
        raise GeometryError(f"arm {arm.name!r}: unknown DH convention {arm.convention!r} (modified | classic)")
    return joints, flange


def tool_pose_and_jacobian(arm: ArmKinematics, q, T_flange_tool) -> tuple[np.ndarray, np.ndarray]:
    """Tool poses (B, 4, 4) and geometric Jacobians (B, 6, 7) (rows: linear velocity of the
    tool point in m/rad, then angular velocity), base frame, for ``q`` (B, 7)."""
    joints, flange = forward_kinematics(arm, q)
    tool = flange @ np.asarray(T_flange_tool, dtype=np.float64)
    axes = joints[:, :, :3, 2]  # (B, 7, 3)
    lever = tool[:, None, :3, 3] - joints[:, :, :3, 3]
    J = np.concatenate([np.cross(axes, lever), axes], axis=2).transpose(0, 2, 1)
    return tool, J
