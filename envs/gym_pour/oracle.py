"""Scripted oracle pour, executed by a robot env through its ordinary action interface.

It proves that every configuration is solvable and that the grade is sane; it is not the
policy. Its motion is deliberately robot-like (and unlike human.py): straight segments with
minimum-jerk timing and a stop at every waypoint, upright transport, then a tilt about the
bottle's opening in fixed increments to a fixed pour angle, a long hold, and a return.

The bottle is first yawed about its axis so that the hand ends on a sensible side: for a side
grasp (Franka) the hand trails the pour direction and ends above the bottle; for a grasp from
behind (Kinova) the hand lies on the tilt axis, so the tilt is a wrist roll.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .control import min_jerk_pose_path
from .errors import PourEnvError
from .transforms import mat_to_quat, rot_axis, rot_z, yaw_between

POUR_ANGLE_RAD = math.radians(125.0)
TALL_POUR_ANGLE_RAD = math.radians(135.0)


N_SEGMENTS = 9  # lift, transport, tilt x3, hold, untilt, return, settle


@dataclasses.dataclass(frozen=True)
class OracleVariation:
    """Per-demonstration perturbation of the oracle pour (all zero / one: the plain oracle).

    pour_angle_rad: added to the final tilt; pour_offset_m: (along the pour direction,
    sideways, up) shift of the bottle opening at the pour pose; duration_scale: one factor
    per segment (N_SEGMENTS); lift_height_m / transport_height_m: added to the lift
    waypoint's and the pre-pour waypoint's height; yaw_rad: added to the bottle's yaw.
    """

    pour_angle_rad: float = 0.0
    pour_offset_m: tuple = (0.0, 0.0, 0.0)
    duration_scale: tuple = (1.0,) * N_SEGMENTS
    lift_height_m: float = 0.0
    transport_height_m: float = 0.0
    yaw_rad: float = 0.0

    @classmethod
    def sample(cls, rng: np.random.Generator, pour_angle_deg: float = 10.0, offset_m: float = 0.01,
               duration_frac: float = 0.2, height_m: float = 0.015, yaw_deg: float = 5.0) -> OracleVariation:
        """Uniform draws in ±each range (degrees, metres, fraction of each segment's duration)."""
        def u(r, n=None):
            return rng.uniform(-r, r, n)

        return cls(pour_angle_rad=math.radians(u(pour_angle_deg)), pour_offset_m=tuple(u(offset_m, 3)),
                   duration_scale=tuple(1.0 + u(duration_frac, N_SEGMENTS)), lift_height_m=u(height_m),
                   transport_height_m=u(height_m), yaw_rad=math.radians(u(yaw_deg)))

    def to_dict(self) -> dict:
        return {"pour_angle_deg": math.degrees(self.pour_angle_rad), "pour_offset_m": list(map(float, self.pour_offset_m)),
                "duration_scale": list(map(float, self.duration_scale)), "lift_height_m": float(self.lift_height_m),
                "transport_height_m": float(self.transport_height_m), "yaw_deg": math.degrees(self.yaw_rad)}


def plan_oracle(env, dt_s: float | None = None, variation: OracleVariation | None = None) -> np.ndarray:
    """Action sequence (T, 7) float32 (bottle pose xyz + wxyz per control step) for the
    current episode of a robot PourEnv (call after reset); `variation` perturbs it."""
    env = env.unwrapped
    var = variation or OracleVariation()
    if len(var.duration_scale) != N_SEGMENTS or min(var.duration_scale) <= 0:
        raise PourEnvError(f"OracleVariation.duration_scale needs {N_SEGMENTS} positive factors, "
                           f"got {var.duration_scale}")
    dt = dt_s or 1.0 / env.control_hz
    bottle, cup = env.bottle_spec, env.cup_spec
    T0 = env.T_world_bottle_start
    b0 = T0[:3, 3].copy()
    c = env.T_world_cup[:3, 3].copy()
    up = np.array([0.0, 0.0, 1.0])
    d = np.append(c[:2] - b0[:2], 0.0)
    d /= np.linalg.norm(d)
    a = np.cross(up, d)  # tilting about +a moves the bottle top toward the cup
    hand = -env.T_bottle_tcp[:3, 2]  # from the bottle axis toward the hand (bottle frame)
    if env.robot.grasp == "side":
        psi = yaw_between(hand, -d)
    else:
        psi = min((yaw_between(hand, a), yaw_between(hand, -a)), key=abs)
    Rz = rot_z(psi + var.yaw_rad)
    H = bottle.height_m
    top = np.array([0.0, 0.0, H])

    def pose_from_opening(opening, tilt):
        R = rot_axis(a, tilt) @ Rz if tilt != 0 else Rz
        return opening - R @ top, R

    pour = (TALL_POUR_ANGLE_RAD if bottle.name == "tall" else POUR_ANGLE_RAD) + var.pour_angle_rad
    rim = c + up * cup.height_m
    off = var.pour_offset_m
    o_pour = rim + up * (0.03 + off[2]) - d * (0.25 * cup.inner_radius_rim_m - off[0]) + a * off[1]
    base_pre = c - d * (cup.outer_radius_m + bottle.body_outer_radius_m + 0.015)
    base_pre[2] = cup.height_m + 0.02 + var.transport_height_m
    o_pre = base_pre + top

    lift = max(0.10 + var.lift_height_m - (b0[2] - 0.0005), 0.0)  # to 10 cm above the table (less when it starts lifted)
    keys = [(b0, np.eye(3)), (b0 + up * lift, np.eye(3)), (base_pre, Rz)]
    durations = [1.0, 1.6]
    for frac, dur in ((45 / 125, 0.9), (90 / 125, 0.9), (1.0, 0.9)):
        s = min(frac, 1.0)
        keys.append(pose_from_opening(o_pre + s * (o_pour - o_pre), s * pour))
        durations.append(dur)
    keys.append(keys[-1])
    durations.append(1.2)  # hold at full tilt (the bottle is empty ~0.6 s after reaching it)
    keys.append(pose_from_opening(o_pour + up * 0.05 - d * 0.02, math.radians(60)))
    durations.append(0.8)
    keys.append((base_pre + up * 0.03, Rz))
    durations.append(0.8)
    keys.append(keys[-1])
    durations.append(0.6)  # let the grains settle
    durations = [t * k for t, k in zip(durations, var.duration_scale)]
    ps, Rs = min_jerk_pose_path(keys, durations, dt)
    acts = np.zeros((len(ps) - 1, 7), dtype=np.float32)
    for i in range(1, len(ps)):
        acts[i - 1, :3] = ps[i]
        acts[i - 1, 3:] = mat_to_quat(Rs[i])
    return acts


def run_oracle(env, seed: int | None = None, options: dict | None = None, extra_steps: int = 5):
    """Reset, execute the oracle pour, hold the last pose for `extra_steps`; returns the final
    info dict (grains, outcome, is_success, infeasible, sim_fault, ...)."""
    obs, info = env.reset(seed=seed, options=options)
    if info.get("infeasible"):
        return info
    acts = plan_oracle(env)
    for act in list(acts) + [acts[-1]] * extra_steps:
        obs, r, terminated, truncated, info = env.step(act)
        if terminated or truncated:
            break
    return info
