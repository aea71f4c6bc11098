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
from .drivers import grasp_tcp_in_bottle
from .errors import PourEnvError
from .transforms import inv_T, make_T, mat_to_quat, rot_axis, rot_z, yaw_between

POUR_ANGLE_RAD = math.radians(125.0)
#: the full task: the bottle's base is set down 3 mm above the table top, then released
PLACE_HEIGHT_M = 0.003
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


def _oracle_keys(env, var: OracleVariation, T_world_bottle_start, place: bool):
    """The oracle's bottle key poses [(position m, R)] and segment durations (s), from
    T_world_bottle_start; with ``place`` the bottle is carried back and set down upright where
    it stood (the full task) instead of being held in the air beside the cup."""
    bottle, cup = env.bottle_spec, env.cup_spec
    b0 = T_world_bottle_start[:3, 3].copy()
    c = env.T_world_cup[:3, 3].copy()
    up = np.array([0.0, 0.0, 1.0])
    d = np.append(c[:2] - b0[:2], 0.0)
    d /= np.linalg.norm(d)
    a = np.cross(up, d)  # tilting about +a moves the bottle top toward the cup
    hand = -grasp_tcp_in_bottle(env.robot, env.configuration, bottle)[:3, 2]  # bottle axis -> hand (bottle frame)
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
    if place:  # back over where it stood, turned back as it stood (the hand as it grasped), then down
        keys.append((b0 + up * (lift + 0.03), np.eye(3)))
        durations.append(1.6)
        keys.append((b0 + up * PLACE_HEIGHT_M, np.eye(3)))
        durations.append(1.0)
    keys.append(keys[-1])
    durations.append(0.6)  # let the grains settle
    if not place:  # the full task's oracle is not varied
        durations = [t * k for t, k in zip(durations, var.duration_scale)]
    return keys, durations


def plan_oracle(env, dt_s: float | None = None, variation: OracleVariation | None = None) -> np.ndarray:
    """Action sequence (T, 7) float32 (bottle pose xyz + wxyz per control step) for the
    current episode of a robot PourEnv of the lifted protocol (call after reset); `variation`
    perturbs it."""
    env = env.unwrapped
    var = variation or OracleVariation()
    if len(var.duration_scale) != N_SEGMENTS or min(var.duration_scale) <= 0:
        raise PourEnvError(f"OracleVariation.duration_scale needs {N_SEGMENTS} positive factors, "
                           f"got {var.duration_scale}")
    dt = dt_s or 1.0 / env.control_hz
    keys, durations = _oracle_keys(env, var, env.T_world_bottle_start, place=False)
    ps, Rs = min_jerk_pose_path(keys, durations, dt)
    acts = np.zeros((len(ps) - 1, 7), dtype=np.float32)
    for i in range(1, len(ps)):
        acts[i - 1, :3] = ps[i]
        acts[i - 1, 3:] = mat_to_quat(Rs[i])
    return acts


# ---------------------------------------------------------------------------- the full task
#: the approach: to a pre-grasp this far back along the approach direction, reached from above
#: (this high over the bottle's top), then straight in; after the release, up (RETREAT_UP_M), then back out
PRE_GRASP_BACK_M = 0.08
PRE_GRASP_CLEAR_TOP_M = 0.05
#: seconds: home -> above the pre-grasp, -> pre-grasp, -> grasp; closing; opening
APPROACH_S = (1.5, 1.0, 1.0)
CLOSE_S = 0.8
RELEASE_S = 0.6
RETREAT_S = (1.0, 0.8)
RETREAT_UP_M = 0.15
#: yaws (rad) of the carried bottle the oracle tries, in order, added to the lifted protocol's (the
#: hand on the bottle's side away from the cup, or behind it): then the hand on either side of the
#: tilt axis; the first whose whole path (the carry, the set-down, the retreat) the arm's IK follows
#: from the grasp is carried out (the Franka reached its wrist limits from B1 with the first)
FULL_TASK_YAW_OFFSETS_RAD = (0.0, math.pi / 2, -math.pi / 2)
#: that IK check keeps every joint this far from its limits (rad)
PATH_LIMIT_MARGIN_RAD = math.radians(2.0)
#: after the retreat the hand holds still until the grains have settled, at most this long (s)
SETTLE_MAX_S = 2.0


def tcp_action(T_world_tcp, gripper: float) -> np.ndarray:
    """The full task's action (8,) float32: the TCP pose (xyz m, quaternion wxyz) and the gripper command."""
    return np.concatenate([T_world_tcp[:3, 3], mat_to_quat(T_world_tcp[:3, :3]), [gripper]]).astype(np.float32)


def approach_path(T_world_tcp_now, T_world_tcp_grasp, bottle_height_m: float, dt_s: float) -> list[np.ndarray]:
    """TCP poses (4, 4) every dt_s from the hand's pose to the grasp: over the bottle to above the
    pre-grasp (PRE_GRASP_BACK_M back along the approach, its TCP z axis), down to it, then
    straight in. ``bottle_height_m``: the top of the bottle above the table (m, world z)."""
    pre = T_world_tcp_grasp.copy()
    pre[:3, 3] -= PRE_GRASP_BACK_M * T_world_tcp_grasp[:3, 2]
    high = pre.copy()
    high[2, 3] = max(pre[2, 3], bottle_height_m + PRE_GRASP_CLEAR_TOP_M, T_world_tcp_now[2, 3])
    keys = [(T[:3, 3], T[:3, :3]) for T in (T_world_tcp_now, high, pre, T_world_tcp_grasp)]
    ps, Rs = min_jerk_pose_path(keys, list(APPROACH_S), dt_s)
    return [make_T(R, p) for p, R in zip(ps[1:], Rs[1:])]


def retreat_path(T_world_tcp_release, dt_s: float) -> list[np.ndarray]:
    """TCP poses from the release straight up (the open fingers clear the bottle's top), then back out."""
    up = T_world_tcp_release.copy()
    up[2, 3] += RETREAT_UP_M
    back = up.copy()
    back[:3, 3] -= PRE_GRASP_BACK_M * T_world_tcp_release[:3, 2]
    keys = [(T[:3, 3], T[:3, :3]) for T in (T_world_tcp_release, up, back)]
    ps, Rs = min_jerk_pose_path(keys, list(RETREAT_S), dt_s)
    return [make_T(R, p) for p, R in zip(ps[1:], Rs[1:])]


class FullTaskOracle:
    """The full task's oracle (gym_pour/Pour*Full-v0), one action per step: grasp the bottle where it
    stands (the lifted protocol's grasp, from the true pose: it is the oracle), close, read the
    hand-to-bottle transform the grasp produced, carry the bottle along the oracle pour (with
    ``variation``) and back onto the table, release, retreat. ``act(info)`` takes the last step's
    (or the reset's) info and returns the next action (8,), or None when the task is done."""

    def __init__(self, env, variation: OracleVariation | None = None, extra_steps: int = 5):
        self.env, self.u = env, env.unwrapped
        self.variation = variation or OracleVariation()
        self.extra_steps = extra_steps
        self.queue: list[np.ndarray] | None = None
        self.carrying = False
        self.yaw_offset_rad = 0.0  # the carried yaw's offset the IK check chose (FULL_TASK_YAW_OFFSETS_RAD)

    def _task_path(self, B, X, yaw_offset_rad: float, dt: float):
        """The TCP poses (K, 4, 4) and the actions (8,) from the closed grasp on: the bottle carried
        along the oracle pour (its yaw ``yaw_offset_rad`` past the variation's) and back onto the
        table, the release, the retreat."""
        var = dataclasses.replace(self.variation, yaw_rad=self.variation.yaw_rad + yaw_offset_rad)
        keys, durations = _oracle_keys(self.u, var, B, place=True)
        ps, Rs = min_jerk_pose_path(keys, durations, dt)
        carry = [make_T(R, p) @ X for p, R in zip(ps[1:], Rs[1:])]
        retreat = retreat_path(carry[-1], dt)
        actions = [tcp_action(T, 1.0) for T in carry] + [tcp_action(carry[-1], 0.0)] * int(round(RELEASE_S / dt))
        return np.array(carry + retreat), actions + [tcp_action(T, 0.0) for T in retreat]

    def act(self, info: dict) -> np.ndarray | None:
        u, dt = self.u, 1.0 / self.u.control_hz
        if self.queue is None:  # the first call: the approach and the closing
            T0 = info["T_world_bottle"]
            Tg = T0 @ grasp_tcp_in_bottle(u.robot, u.configuration, u.bottle_spec)
            path = approach_path(info["T_world_tcp"], Tg, T0[2, 3] + u.bottle_spec.height_m, dt)
            self.queue = [tcp_action(T, 0.0) for T in path] + [tcp_action(Tg, 1.0)] * int(round(CLOSE_S / dt))
        if not self.queue and not self.carrying:  # closed: the rest, through the grasp as it is
            self.carrying = True
            B, H = info["T_world_bottle"], info["T_world_tcp"]
            X = inv_T(B) @ H  # the TCP in the bottle frame, as the grasp left it
            paths = [self._task_path(B, X, off, dt) for off in FULL_TASK_YAW_OFFSETS_RAD]
            driver = u._driver
            k = next((i for i, (T, _) in enumerate(paths) if driver.follows(T[::2], PATH_LIMIT_MARGIN_RAD)), 0)
            self.yaw_offset_rad = FULL_TASK_YAW_OFFSETS_RAD[k]
            self.queue = paths[k][1] + [paths[k][1][-1]] * self.extra_steps
        return self.queue.pop(0) if self.queue else None


def run_oracle_full(env, seed: int | None = None, options: dict | None = None, extra_steps: int = 5,
                    variation: OracleVariation | None = None):
    """Reset and run the :class:`FullTaskOracle`, then hold still until the grains have settled (at most
    SETTLE_MAX_S); returns the final info dict, with ``oracle_yaw_offset_deg`` (the carried yaw's
    offset its IK check chose)."""
    obs, info = env.reset(seed=seed, options=options)
    oracle = FullTaskOracle(env, variation, extra_steps)
    last = None
    while (act := oracle.act(info)) is not None:
        last = act
        obs, r, terminated, truncated, info = env.step(act)
        if terminated or truncated or info.get("infeasible"):
            return {**info, "oracle_yaw_offset_deg": math.degrees(oracle.yaw_offset_rad)}
    for _ in range(int(round(SETTLE_MAX_S * env.unwrapped.control_hz))):  # the hand still, the grains settling
        if last is None or info.get("settled"):
            break
        obs, r, terminated, truncated, info = env.step(last)
        if terminated or truncated or info.get("infeasible"):
            break
    return {**info, "oracle_yaw_offset_deg": math.degrees(oracle.yaw_offset_rad)}


def run_oracle(env, seed: int | None = None, options: dict | None = None, extra_steps: int = 5):
    """Reset, execute the oracle pour, hold the last pose for `extra_steps`; returns the final
    info dict (grains, outcome, is_success, infeasible, sim_fault, ...). The full task's env
    (protocol "full") runs :func:`run_oracle_full`."""
    if getattr(env.unwrapped, "full_task", False):
        return run_oracle_full(env, seed, options, extra_steps)
    obs, info = env.reset(seed=seed, options=options)
    if info.get("infeasible"):
        return info
    acts = plan_oracle(env)
    for act in list(acts) + [acts[-1]] * extra_steps:
        obs, r, terminated, truncated, info = env.step(act)
        if terminated or truncated:
            break
    return info
