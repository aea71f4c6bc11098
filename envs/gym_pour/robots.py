"""The arms of gym_pour: one robot description (MJCF) per arm, in ``descriptions/``.

The env builds its MuJoCo arm from the file (:func:`arm_mjcf_parts`), and the planner reads the
same file (``lerobot_particle.planning.kinematics``, through pytorch-kinematics): no kinematic
constant of an arm is typed in Python. The files carry the makers' kinematic tables (their
header comments say which and how each body is one row), joint limits, torque limits, link
geometry and masses, the hand with its "tcp" site, and a "home" keyframe.

:class:`RobotSpec` holds what a robot description has no element for: how the arm grasps the
bottle and the makers' Cartesian and joint speed limits, with their sources.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .errors import PourEnvError

#: The robot description files shipped with gym_pour (``descriptions/<file>``).
DESCRIPTIONS_DIR = Path(__file__).parent / "descriptions"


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
# Kinova Gen3: maximum Cartesian translation speed 0.5 m/s (Gen3 specifications). They give
# no Cartesian angular speed or acceleration limit, so the angular speed is held to the small
# actuators' joint speed 70 deg/s = 1.2218 rad/s (joints 5-7, Kinova's ros_kortex gen3
# description; the grasp from behind makes the pouring tilt a rotation of joint 7 alone), the
# accelerations to the Panda's.
GEN3_LIMITS = MotionLimits(0.5, 13.0, 1.2218, 25.0, "Kinova Gen3: Cartesian translation 0.5 m/s; angular speed = "
                                                     "joint 5-7 speed 1.2218 rad/s (ros_kortex); accelerations: "
                                                     "the Panda's")


@dataclasses.dataclass(frozen=True)
class GripperSpec:
    """A parallel gripper (full task): two fingers sliding along the hand's y axis, coupled
    (one moves as the other), driven by one force-limited position servo.

    ``stroke_m``: how far each finger's pad face opens from the hand's centre plane (m);
    ``force_n``: the squeeze of each pad at the force limit (N); ``speed_m_s``: the fastest a
    finger's commanded opening moves (m/s); ``pad_friction``: sliding friction of the pads
    (rubber on plastic), with ``source`` saying where the numbers come from.
    """

    stroke_m: float
    force_n: float
    speed_m_s: float
    source: str
    pad_friction: float = 1.0

    def as_dict(self) -> dict:
        return {"stroke_m": self.stroke_m, "force_n": self.force_n, "speed_m_s": self.speed_m_s,
                "pad_friction": self.pad_friction, "source": self.source}


# Franka Hand (Franka "Product manual, Franka Hand"): stroke 80 mm (40 mm per finger),
# continuous grasping force 70 N, speed 50 mm/s per finger.
FRANKA_HAND = GripperSpec(0.040, 70.0, 0.05, "Franka Hand: stroke 80 mm, continuous force 70 N, 50 mm/s per finger")
# Robotiq 2F-85 (Robotiq 2F-85/2F-140 instruction manual): stroke 85 mm, grip force 20-235 N,
# closing speed 20-150 mm/s; set here to 70 N and 50 mm/s per finger, the Franka Hand's.
ROBOTIQ_2F85 = GripperSpec(0.0425, 70.0, 0.05, "Robotiq 2F-85: stroke 85 mm; force (20-235 N) and speed "
                                                 "(20-150 mm/s) set to 70 N, 50 mm/s per finger")


@dataclasses.dataclass(frozen=True)
class ArmDescription:
    """What gym_pour reads from an arm's robot description file (MJCF).

    ``joint_limits_rad`` (n, 2), +-inf for continuous joints; ``torque_limits_nm`` (n,) of the
    motors; ``home_rad`` (n,) the "home" keyframe; ``tcp_offset_m``: the "tcp" site along the
    hand's z axis; ``shoulder_position_m`` (3,): joint 2's axis point (it lies on joint 1's axis,
    so no posture moves it); ``reach_radius_m``: an upper bound of the shoulder-to-TCP distance
    (the sum of the fixed distances between consecutive joint points, then the TCP).
    """

    path: Path
    joint_names: tuple[str, ...]
    joint_limits_rad: np.ndarray
    torque_limits_nm: tuple[float, ...]
    home_rad: tuple[float, ...]
    tcp_offset_m: float
    shoulder_position_m: np.ndarray
    reach_radius_m: float


@functools.cache
def load_description(path: Path) -> ArmDescription:
    """Read an arm's description file (compiled by MuJoCo). It must have hinge joints
    joint1..jointN with one motor each, a body "hand" carrying a site "tcp" on its z axis, and a
    keyframe "home"."""
    import mujoco

    path = Path(path)
    try:
        m = mujoco.MjModel.from_xml_path(str(path))
    except (ValueError, FileNotFoundError) as err:
        raise PourEnvError(f"robot description {path}: MuJoCo cannot load it ({err})") from err
    names = tuple(m.joint(j).name for j in range(m.njnt))
    expected = tuple(f"joint{i + 1}" for i in range(m.njnt))
    if names != expected or not all(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE):
        raise PourEnvError(f"robot description {path}: expected hinge joints {expected} in chain order, got {names}")
    if m.nu != m.njnt or [m.actuator(a).trnid[0] for a in range(m.nu)] != list(range(m.njnt)):
        raise PourEnvError(f"robot description {path}: expected one motor per joint, in joint order")
    for kind, name in (("body", "hand"), ("site", "tcp"), ("key", "home")):
        if mujoco.mj_name2id(m, getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}"), name) < 0:
            raise PourEnvError(f"robot description {path}: it has no {kind} named {name!r}")
    tcp = m.site("tcp")
    if tcp.bodyid[0] != m.body("hand").id or np.any(np.abs(tcp.pos[:2]) > 1e-12):
        raise PourEnvError(f"robot description {path}: the site 'tcp' must sit on the z axis of the body 'hand'")
    limits = np.where(m.jnt_limited[:, None].astype(bool), m.jnt_range, np.array([-np.inf, np.inf]))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    points = [d.xanchor[j].copy() for j in range(1, m.njnt)] + [d.site_xpos[tcp.id].copy()]
    reach = sum(float(np.linalg.norm(b - a)) for a, b in zip(points[:-1], points[1:]))
    return ArmDescription(path=path, joint_names=names, joint_limits_rad=limits,
                          torque_limits_nm=tuple(float(x) for x in m.actuator_ctrlrange[:, 1]),
                          home_rad=tuple(float(x) for x in m.key("home").qpos[:m.njnt]),
                          tcp_offset_m=float(tcp.pos[2]), shoulder_position_m=points[0], reach_radius_m=reach)


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    """An arm of gym_pour: its robot description file (in :data:`DESCRIPTIONS_DIR`) and what the
    file has no element for. ``grasp``: "side" (from the side away from the cup, thesis 5.2) or
    "behind" (from the robot base)."""

    name: str
    description_file: str
    grasp: str
    motion_limits: MotionLimits  # the TCP's Cartesian limits (control.MotionLimiter)
    joint_speed_limits_rad_s: tuple  # the makers' joint speed limits (control.OperationalSpaceController)
    gripper: GripperSpec = FRANKA_HAND  # the hand's gripper (the full task's fingers)
    elbow_body: str = "link4"  # the body whose height the start posture prefers high (away from the table)

    @property
    def description_path(self) -> Path:
        return DESCRIPTIONS_DIR / self.description_file

    @property
    def description(self) -> ArmDescription:
        return load_description(self.description_path)

    @property
    def n_joints(self) -> int:
        return len(self.description.joint_names)

    @property
    def home_rad(self) -> tuple[float, ...]:
        return self.description.home_rad

    @property
    def torque_limits_nm(self) -> tuple[float, ...]:
        return self.description.torque_limits_nm

    @property
    def tcp_offset_m(self) -> float:
        return self.description.tcp_offset_m


PANDA = RobotSpec(
    name="franka",
    description_file="franka_panda.xml",
    grasp="side",
    motion_limits=PANDA_LIMITS,
    # Franka FCI "Limits for Panda": joints 1-4 2.175 rad/s, 5-7 2.61 rad/s
    joint_speed_limits_rad_s=(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
)

GEN3 = RobotSpec(
    name="kinova",
    description_file="kinova_gen3.xml",
    grasp="behind",
    motion_limits=GEN3_LIMITS,
    # Kinova ros_kortex gen3 description: large actuators (joints 1-4) 1.3963 rad/s = 80 deg/s,
    # small actuators (5-7) 1.2218 rad/s = 70 deg/s
    joint_speed_limits_rad_s=(1.3963, 1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218),
    gripper=ROBOTIQ_2F85,
)

# Universal Robots UR5e: "typical TCP speed 1 m/s" (UR5e technical specifications); every joint
# 180 deg/s = pi rad/s (the same); UR publishes no Cartesian angular or acceleration limit: the
# angular speed is held to the wrist joints' speed, the accelerations to the Panda's.
UR5E_LIMITS = MotionLimits(1.0, 13.0, math.pi, 25.0, "UR5e: typical TCP speed 1 m/s; angular speed = the wrist "
                                                     "joints' 180 deg/s; accelerations: the Panda's")

UR5E = RobotSpec(
    name="ur5e",
    description_file="ur5e.xml",
    grasp="behind",
    motion_limits=UR5E_LIMITS,
    joint_speed_limits_rad_s=(math.pi,) * 6,
    gripper=ROBOTIQ_2F85,
    elbow_body="link3",  # joint 3 is the UR's elbow
)

ROBOTS = {"franka": PANDA, "kinova": GEN3, "ur5e": UR5E}

#: the gap between a finger pad and the bottle's outer wall (m) when the hand holds it
FINGER_CLEARANCE_M = 0.009


def arm_mjcf_parts(spec: RobotSpec, bottle_body_xml: str, bottle_radius_m: float) -> tuple[str, str, str]:
    """The arm's MJCF for the scene, from its description file: (the ``<default>`` classes, the
    ``robot_base`` body with the bottle body ``bottle_body_xml`` as the last child of "hand" and
    the fingers at +-(``bottle_radius_m`` + FINGER_CLEARANCE_M), the ``<actuator>`` element)."""
    root = ET.parse(spec.description_path).getroot()
    hand = root.find(".//body[@name='hand']")
    for name, sign in (("finger_left", ""), ("finger_right", "-")):
        finger = hand.find(f"geom[@name='{name}']")
        if finger is None:
            raise PourEnvError(f"robot description {spec.description_path}: the hand has no geom {name!r}")
        x, _, z = finger.get("pos").split()
        finger.set("pos", f"{x} {sign}{bottle_radius_m + FINGER_CLEARANCE_M:.4g} {z}")
    hand.append(ET.fromstring(bottle_body_xml))
    defaults = "".join(ET.tostring(c, encoding="unicode") for c in root.find("default"))
    bodies = "".join(ET.tostring(b, encoding="unicode") for b in root.find("worldbody"))
    return defaults, bodies, ET.tostring(root.find("actuator"), encoding="unicode")


#: the finger slide joints' damping (N s/m) and armature (kg): the fingers come to rest within a
#: few milliseconds without ringing against the bottle
FINGER_DAMPING_N_S_M = 20.0
FINGER_ARMATURE_KG = 0.05
#: the servo reaches its force limit this far (m) from its commanded opening
GRIPPER_FULL_FORCE_AT_M = 0.01
#: the pads' contact: torsional friction too (condim 4), so a pinch resists the bottle turning about it
PAD_CONDIM = 4
PAD_TORSIONAL_FRICTION_M = 0.02


def gripper_mjcf_parts(spec: RobotSpec) -> tuple[str, str, str]:
    """The arm's MJCF for the full task: (the ``<default>`` classes, the ``robot_base`` body with
    the pads "finger_left" / "finger_right" turned into finger bodies that slide along the hand's
    +y / -y axis from 0 (closed) to the stroke (open) (joints of the same names), the
    ``<actuator>``, ``<tendon>`` and ``<equality>`` elements: the arm's motors, then the servo
    "gripper" on the tendon "gripper" (the mean finger opening, m) that the joint coupling
    keeps both fingers on). The bottle is not part of the arm: it stands free in the scene."""
    g = spec.gripper
    root = ET.parse(spec.description_path).getroot()
    hand = root.find(".//body[@name='hand']")
    for name, sign in (("finger_left", 1), ("finger_right", -1)):
        pad = hand.find(f"geom[@name='{name}']")
        if pad is None:
            raise PourEnvError(f"robot description {spec.description_path}: the hand has no geom {name!r}")
        hand.remove(pad)
        x, _, z = pad.get("pos").split()
        half_thickness = float(pad.get("size").split()[1])
        pad.set("pos", f"{x} {sign * half_thickness:.6g} {z}")  # its inner face on the joint's origin
        pad.set("condim", str(PAD_CONDIM))
        pad.set("priority", "1")  # its friction, not the larger of the pair's: a slippery pad is slippery
        pad.set("friction", f"{g.pad_friction:g} {PAD_TORSIONAL_FRICTION_M:g} 0.0001")
        body = ET.SubElement(hand, "body", name=name)
        ET.SubElement(body, "joint", name=name, type="slide", axis=f"0 {sign} 0", range=f"0 {g.stroke_m:g}",
                      damping=f"{FINGER_DAMPING_N_S_M:g}", armature=f"{FINGER_ARMATURE_KG:g}")
        body.append(pad)
    defaults = "".join(ET.tostring(c, encoding="unicode") for c in root.find("default"))
    bodies = "".join(ET.tostring(b, encoding="unicode") for b in root.find("worldbody"))
    actuator = root.find("actuator")
    # the tendon is the mean opening: a tendon force f squeezes each pad with f / 2
    kp = 2 * g.force_n / GRIPPER_FULL_FORCE_AT_M
    ET.SubElement(actuator, "general", name="gripper", tendon="gripper", ctrlrange=f"0 {g.stroke_m:g}",
                  forcerange=f"{-2 * g.force_n:g} {2 * g.force_n:g}", gainprm=f"{kp:g}", biastype="affine", biasprm=f"0 {-kp:g} 0")
    tendon = ('<tendon><fixed name="gripper"><joint joint="finger_left" coef="0.5"/>'
              '<joint joint="finger_right" coef="0.5"/></fixed></tendon>')
    equality = ('<equality><joint name="finger_coupling" joint1="finger_left" joint2="finger_right" '
                'polycoef="0 1 0 0 0" solref="0.004 1"/></equality>')
    return defaults, bodies, ET.tostring(actuator, encoding="unicode") + tendon + equality


def reach_radius_m(spec: RobotSpec) -> float:
    """Upper bound of the distance from the shoulder (joint 2) to the TCP (m)."""
    return spec.description.reach_radius_m


def shoulder_position_m(spec: RobotSpec) -> np.ndarray:
    """Joint 2's axis point in the base frame (m)."""
    return spec.description.shoulder_position_m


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
    """(n, 2) joint limits (rad), +-inf for continuous joints."""
    return spec.description.joint_limits_rad.copy()
