"""Compact MJCF arms generated from the makers' published kinematic tables.

Franka Emika Panda: modified (Craig) DH, T_{i-1,i} = RotX(alpha) TransX(a) RotZ(q) TransZ(d).
Kinova Gen3 7-DoF: classic DH from its user guide, T_{i-1,i} = RotZ(q + offset) TransZ(d)
TransX(a) RotX(alpha), after a base -> frame 0 rotation of pi about x.

Links are capsules between joint origins plus a housing capsule along each joint axis;
masses approximate the makers' data; arm self-contacts are excluded (contype 2 /
conaffinity 1: arm geoms touch the scene and grains, not each other). Torque motors with the
makers' torque limits. The hand carries a "tcp" site; the held bottle becomes a child body of
the hand (drivers.ArmDriver). `dh_fk` is the numpy reference the MJCF must match.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .transforms import make_T, mat_to_quat, rot_x_cossin, rot_z_cossin

PI = math.pi


@dataclasses.dataclass(frozen=True)
class MotionLimits:
    """Cartesian limits of the TCP that the arm's motion generator holds the reference to
    (norms of the linear / angular velocity and acceleration; control.MotionLimiter), with
    where they come from."""

    v_m_s: float
    a_m_s2: float
    w_rad_s: float
    alpha_rad_s2: float
    source: str

    def as_dict(self) -> dict:
        return {"v_m_s": self.v_m_s, "a_m_s2": self.a_m_s2, "w_rad_s": self.w_rad_s,
                "alpha_rad_s2": self.alpha_rad_s2, "source": self.source}


# Franka Control Interface documentation, "Robot and interface specifications" (Panda):
# Cartesian translation 1.7 m/s, 13 m/s^2; rotation 2.5 rad/s, 25 rad/s^2 (the limits
# libfranka's rate limiter holds commands to). Joint speeds 2.175 (1-4) / 2.61 (5-7) rad/s.
PANDA_LIMITS = MotionLimits(1.7, 13.0, 2.5, 25.0, "Franka FCI 'Limits for Panda': Cartesian 1.7 m/s, 13 m/s^2, "
                                                  "2.5 rad/s, 25 rad/s^2")
# Kinova Gen3: maximum Cartesian translation speed 0.5 m/s (Gen3 specifications). Kinova
# publishes no Cartesian angular speed or acceleration limit we could source: the angular
# speed is held to the small actuators' joint speed 70 deg/s = 1.2218 rad/s (joints 5-7,
# Kinova's ros_kortex gen3 description; the grasp from behind makes the pouring tilt a
# rotation of joint 7 alone), the accelerations to the Panda's.
GEN3_LIMITS = MotionLimits(0.5, 13.0, 1.2218, 25.0, "Kinova Gen3: Cartesian translation 0.5 m/s; angular speed = "
                                                     "joint 5-7 speed 1.2218 rad/s (ros_kortex); accelerations: "
                                                     "the Panda's")


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    name: str
    convention: str  # "modified" (Craig) or "classic"
    dh: tuple  # per joint: modified (a, d, alpha); classic (alpha, a, d, theta_offset)
    flange: tuple  # modified: (a, d, alpha) of the flange; classic: unused (joint 7 row ends at the tool)
    base_rot_x: float  # classic: base -> frame 0 rotation about x (rad)
    joint_limits_rad: tuple  # (lo, hi) per joint, None = continuous
    torque_limits_nm: tuple
    link_masses_kg: tuple
    link_radius_m: tuple
    tcp_offset_m: float  # flange/tool -> grasp centre along the tool z axis
    tcp_yaw_rad: float  # hand frame rotation about the flange z axis
    hand_mass_kg: float
    home_rad: tuple  # a comfortable posture, used to seed IK
    grasp: str  # "side" or "behind"
    motion_limits: MotionLimits  # the TCP's Cartesian limits (control.MotionLimiter)
    joint_speed_limits_rad_s: tuple  # the makers' joint speed limits (control.OperationalSpaceController)


PANDA = RobotSpec(
    name="franka",
    convention="modified",
    dh=((0.0, 0.333, 0.0), (0.0, 0.0, -PI / 2), (0.0, 0.316, PI / 2), (0.0825, 0.0, PI / 2),
        (-0.0825, 0.384, -PI / 2), (0.0, 0.0, PI / 2), (0.088, 0.0, PI / 2)),
    flange=(0.0, 0.107, 0.0),
    base_rot_x=0.0,
    joint_limits_rad=((-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698),
                      (-2.8973, 2.8973), (-0.0175, 3.7525), (-2.8973, 2.8973)),
    torque_limits_nm=(87, 87, 87, 87, 12, 12, 12),
    link_masses_kg=(4.97, 0.65, 3.23, 3.59, 1.23, 1.67, 0.74),
    link_radius_m=(0.06, 0.06, 0.055, 0.055, 0.05, 0.045, 0.04),
    tcp_offset_m=0.1034,
    tcp_yaw_rad=-PI / 4,
    hand_mass_kg=0.73,
    home_rad=(0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785),
    grasp="side",
    motion_limits=PANDA_LIMITS,
    # Franka FCI "Limits for Panda": joints 1-4 2.175 rad/s, 5-7 2.61 rad/s
    joint_speed_limits_rad_s=(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
)

GEN3 = RobotSpec(
    name="kinova",
    convention="classic",
    dh=((PI / 2, 0.0, -0.2848, 0.0), (PI / 2, 0.0, -0.0118, PI), (PI / 2, 0.0, -0.4208, PI),
        (PI / 2, 0.0, -0.0128, PI), (PI / 2, 0.0, -0.3143, PI), (PI / 2, 0.0, 0.0, PI),
        (PI, 0.0, -0.1674, PI)),
    flange=(0.0, 0.0, 0.0),
    base_rot_x=PI,
    joint_limits_rad=(None, (-2.2497, 2.2497), None, (-2.5796, 2.5796), None, (-2.0996, 2.0996), None),
    torque_limits_nm=(39, 39, 39, 39, 9, 9, 9),
    link_masses_kg=(1.38, 1.16, 1.16, 0.93, 0.68, 0.68, 0.5),
    link_radius_m=(0.05, 0.05, 0.045, 0.045, 0.04, 0.04, 0.04),
    tcp_offset_m=0.13,  # Robotiq 2F-85 style gripper: fingertip pads ~13 cm past the tool interface
    tcp_yaw_rad=0.0,
    hand_mass_kg=0.92,
    home_rad=(0.0, 0.26, PI, -2.27, 0.0, 0.96, PI / 2),
    grasp="behind",
    motion_limits=GEN3_LIMITS,
    # Kinova ros_kortex gen3 description: large actuators (joints 1-4) 1.3963 rad/s = 80 deg/s,
    # small actuators (5-7) 1.2218 rad/s = 70 deg/s
    joint_speed_limits_rad_s=(1.3963, 1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218),
)

ROBOTS = {"franka": PANDA, "kinova": GEN3}


def dh_fk(spec: RobotSpec, q) -> list:
    """Reference forward kinematics from the DH table: the list of 4x4 frames of joints
    1..7 (the frame each joint's angle lives in, after rotation) followed by the flange /
    tool interface, then the TCP; base frame = world."""
    q = np.asarray(q, dtype=float)
    frames = []
    if spec.convention == "modified":
        T = np.eye(4)
        for (a, d, al), qi in zip(spec.dh, q):
            T = T @ make_T(rot_x_cossin(al)) @ make_T(p=(a, 0, 0)) @ make_T(rot_z_cossin(qi)) @ make_T(p=(0, 0, d))
            frames.append(T)
        a, d, al = spec.flange
        T = T @ make_T(rot_x_cossin(al)) @ make_T(p=(a, 0, 0)) @ make_T(p=(0, 0, d))
    else:
        T = make_T(rot_x_cossin(spec.base_rot_x))
        for (al, a, d, off), qi in zip(spec.dh, q):
            T = T @ make_T(rot_z_cossin(qi + off))
            frames.append(T)  # joint i rotates about z of this frame
            T = T @ make_T(p=(0, 0, d)) @ make_T(p=(a, 0, 0)) @ make_T(rot_x_cossin(al))
    frames.append(T)
    frames.append(T @ make_T(rot_z_cossin(spec.tcp_yaw_rad), (0, 0, 0)) @ make_T(p=(0, 0, spec.tcp_offset_m)))
    return frames


def _body_offsets(spec: RobotSpec):
    """Per joint body: (pos, R) of the body frame in its parent body frame; the joint is a
    hinge about the body's z axis at its origin. Last entry: the flange body."""
    out = []
    if spec.convention == "modified":
        for a, d, al in spec.dh:
            out.append((np.array([a, -d * math.sin(al), d * math.cos(al)]), rot_x_cossin(al)))
        a, d, al = spec.flange
        out.append((np.array([a, -d * math.sin(al), d * math.cos(al)]), rot_x_cossin(al)))
    else:
        out.append((np.zeros(3), rot_x_cossin(spec.base_rot_x) @ rot_z_cossin(spec.dh[0][3])))
        for i, (al, a, d, _offset) in enumerate(spec.dh):
            R = rot_x_cossin(al)
            if i + 1 < len(spec.dh):
                R = R @ rot_z_cossin(spec.dh[i + 1][3])
            out.append((np.array([a, 0.0, d]), R))
    return out


def _f(v):
    return " ".join(f"{x:.9g}" for x in np.atleast_1d(v))


def robot_mjcf(spec: RobotSpec, bottle_body_xml: str, bottle_radius_m: float) -> str:
    """Nested bodies base -> link1..7 -> flange -> hand (+ tcp site, fingers) -> bottle.

    `bottle_body_xml` is the bottle <body> placed as a child of the hand (pos/quat may be
    changed later through model.body_pos / body_quat)."""
    offs = _body_offsets(spec)
    lines = ['<body name="robot_base" pos="0 0 0">',
             '<geom name="robot_base_geom" type="cylinder" size="0.07 0.03" pos="0 0 0.03" class="arm" mass="4"/>']
    depth = 1
    for i in range(7):
        pos, R = offs[i]
        lo_hi = spec.joint_limits_rad[i]
        rng = f'range="{lo_hi[0]:.6g} {lo_hi[1]:.6g}"' if lo_hi is not None else ""
        arm = 0.1 if i < 4 else 0.05
        lines.append(f'<body name="link{i + 1}" pos="{_f(pos)}" quat="{_f(mat_to_quat(R))}">')
        lines.append(f'<joint name="joint{i + 1}" type="hinge" axis="0 0 1" {rng} armature="{arm}" damping="0.2"/>')
        # capsule to the next body's origin (+ a housing along the joint axis)
        nxt = offs[i + 1][0]
        r = spec.link_radius_m[i]
        m = spec.link_masses_kg[i]
        if np.linalg.norm(nxt) > 1e-3:
            lines.append(f'<geom name="link{i + 1}_geom" type="capsule" fromto="0 0 0 {_f(nxt)}" size="{r}" '
                         f'class="arm" mass="{0.8 * m:.4g}"/>')
        lines.append(f'<geom name="link{i + 1}_housing" type="capsule" fromto="0 0 {-r:.4g} 0 0 {r:.4g}" '
                     f'size="{r:.4g}" class="arm" mass="{0.2 * m if np.linalg.norm(nxt) > 1e-3 else m:.4g}"/>')
        depth += 1
    pos, R = offs[7]
    lines.append(f'<body name="flange" pos="{_f(pos)}" quat="{_f(mat_to_quat(R))}">')
    Rh = rot_z_cossin(spec.tcp_yaw_rad)
    lines.append(f'<body name="hand" quat="{_f(mat_to_quat(Rh))}">')
    off = spec.tcp_offset_m
    fy = bottle_radius_m + 0.009
    if spec.name == "franka":
        lines += [
            f'<geom name="hand_palm" type="box" size="0.025 0.1 0.03" pos="0 0 0.03" class="arm" mass="{spec.hand_mass_kg * 0.8:.4g}"/>',
            '<geom name="hand_flange" type="cylinder" size="0.04 0.01" pos="0 0 0.005" class="arm" mass="0.05"/>',
        ]
    else:
        lines += [
            '<geom name="hand_coupling" type="cylinder" size="0.04 0.02" pos="0 0 0.02" class="arm" mass="0.3"/>',
            f'<geom name="hand_palm" type="box" size="0.03 0.045 0.03" pos="0 0 0.07" class="arm" mass="{spec.hand_mass_kg * 0.5:.4g}"/>',
        ]
    lines += [
        f'<geom name="finger_left" type="box" size="0.011 0.008 {(off - 0.06) / 2 + 0.012:.4g}" '
        f'pos="0 {fy:.4g} {(off + 0.06) / 2 - 0.006:.4g}" class="arm" mass="0.05"/>',
        f'<geom name="finger_right" type="box" size="0.011 0.008 {(off - 0.06) / 2 + 0.012:.4g}" '
        f'pos="0 {-fy:.4g} {(off + 0.06) / 2 - 0.006:.4g}" class="arm" mass="0.05"/>',
        f'<site name="tcp" pos="0 0 {off:.6g}" size="0.005" rgba="1 0 0 1" group="3"/>',
        bottle_body_xml,
        "</body>", "</body>",
    ]
    lines += ["</body>"] * 7
    lines.append("</body>")
    motors = "\n".join(
        f'<motor name="motor{i + 1}" joint="joint{i + 1}" ctrlrange="{-t} {t}"/>'
        for i, t in enumerate(spec.torque_limits_nm))
    return "\n".join(lines), f"<actuator>{motors}</actuator>"


ROBOT_DEFAULTS = ('<default class="arm"><geom contype="2" conaffinity="1" rgba="0.92 0.92 0.95 1" '
                  'condim="3"/></default>')


def reach_radius_m(spec: RobotSpec) -> float:
    """Upper bound of the distance from the shoulder (joint 2) to the TCP (m)."""
    if spec.convention == "modified":
        return 0.316 + math.hypot(0.0825, 0.384) + 0.088 + 0.107 + spec.tcp_offset_m + 0.0825
    return 0.0118 + 0.4208 + 0.0128 + 0.3143 + 0.1674 + spec.tcp_offset_m


def shoulder_position_m(spec: RobotSpec) -> np.ndarray:
    return np.array([0.0, 0.0, 0.333 if spec.convention == "modified" else 0.2848])


def solve_ik(model, data, site_id: int, n_arm: int, p_target, R_target, q_seed, limits,
             iters: int = 100, tol_pos_m: float = 5e-4, tol_rot_rad: float = 5e-3, damping: float = 0.02):
    """Damped least-squares IK for the site pose on a scratch MjData, with joint-limit
    clamping. Returns (q, converged, pos_err_m, rot_err_rad). `limits`: (n, 2), +-inf for
    continuous joints."""
    import mujoco

    q = np.array(q_seed, dtype=float)
    jp = np.zeros((3, model.nv))
    jr = np.zeros((3, model.nv))
    qt = np.zeros(4)
    qc = np.zeros(4)
    er = np.zeros(3)
    mujoco.mju_mat2Quat(qt, np.ascontiguousarray(R_target).reshape(9))
    pe = re = np.inf
    for _ in range(iters):
        data.qpos[:n_arm] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        p = data.site_xpos[site_id]
        R = data.site_xmat[site_id].reshape(3, 3)
        mujoco.mju_mat2Quat(qc, data.site_xmat[site_id])
        mujoco.mju_subQuat(er, qt, qc)
        e = np.concatenate([np.asarray(p_target) - p, R @ er])
        pe, re = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
        if pe < tol_pos_m and re < tol_rot_rad:
            return q, True, pe, re
        mujoco.mj_jacSite(model, data, jp, jr, site_id)
        J = np.vstack([jp[:, :n_arm], jr[:, :n_arm]])
        e[3:] *= 0.5
        dq = J.T @ np.linalg.solve(J @ J.T + damping ** 2 * np.eye(6), e)
        step = np.linalg.norm(dq)
        if step > 0.3:
            dq *= 0.3 / step
        q = np.clip(q + dq, limits[:, 0], limits[:, 1])
    return q, False, pe, re


def limits_array(spec: RobotSpec) -> np.ndarray:
    return np.array([lh if lh is not None else (-np.inf, np.inf) for lh in spec.joint_limits_rad], dtype=float)
