"""Grading a pour by counting grains (thesis 5.2) and detecting simulation faults.

Classes (thesis 5.2, table 5.3): a trial is successful when the majority of the bottle's
contents reaches the cup with < 10 % spilled.
  none    -- no grain in the cup
  fail    -- >= 10 % of the grains spilled, or at most half of them reached the cup
  near    -- < 10 % spilled (but some)
  perfect -- none spilled
"in cup": inside the cup's inner volume (radius + 1 mm, up to the rim + 1 cm); "in bottle":
inside the bottle's cavity; everything else is spilled (table, floor, in flight).
"""

from __future__ import annotations

import numpy as np

from .scene import GRAIN_RADIUS_M, BottleSpec, CupSpec
from .transforms import inv_T, transform_points

OUTCOMES = ("perfect", "near", "fail", "none")
SPILL_FRACTION_NEAR = 0.10
MIN_CUP_FRACTION = 0.5


def in_cup_mask(points_world, T_world_cup, cup: CupSpec, radius_margin_m: float = 0.001,
                rim_margin_m: float = 0.01) -> np.ndarray:
    """Boolean (N,): grain centres inside the cup's inner volume."""
    p = transform_points(inv_T(T_world_cup), points_world)
    r = np.hypot(p[:, 0], p[:, 1])
    return ((p[:, 2] > cup.wall_m - 0.002) & (p[:, 2] < cup.height_m + rim_margin_m)
            & (r <= cup.inner_radius_at(p[:, 2]) + radius_margin_m))


def in_bottle_mask(points_world, T_world_bottle, bottle: BottleSpec, radius_margin_m: float = 0.001) -> np.ndarray:
    """Boolean (N,): grain centres inside the bottle's cavity (up to the opening)."""
    p = transform_points(inv_T(T_world_bottle), points_world)
    r = np.hypot(p[:, 0], p[:, 1])
    return ((p[:, 2] > bottle.wall_m - 0.002) & (p[:, 2] < bottle.height_m)
            & (r <= bottle.inner_radius_at(p[:, 2]) + radius_margin_m))


def count_grains(points_world, T_world_cup, cup: CupSpec, T_world_bottle, bottle: BottleSpec,
                 velocities=None, moving_speed_m_s: float = 0.05) -> dict:
    """dict(in_cup, in_bottle, spilled, total, moving) for grain centres (N, 3) in metres."""
    cup_m = in_cup_mask(points_world, T_world_cup, cup)
    bottle_m = in_bottle_mask(points_world, T_world_bottle, bottle) & ~cup_m
    n = len(points_world)
    out = {"in_cup": int(cup_m.sum()), "in_bottle": int(bottle_m.sum()),
           "spilled": int(n - cup_m.sum() - bottle_m.sum()), "total": int(n)}
    if velocities is not None:  # grains below the table top are spilled for good: ignored here
        above = np.asarray(points_world)[:, 2] > -0.01
        out["moving"] = int(((np.linalg.norm(velocities, axis=1) > moving_speed_m_s) & above).sum())
    return out


def outcome(grains: dict, spill_fraction_near: float = SPILL_FRACTION_NEAR,
            min_cup_fraction: float = MIN_CUP_FRACTION) -> str:
    """perfect / near / fail / none from a count_grains() dict (see module docstring)."""
    total = max(grains["total"], 1)
    if grains["in_cup"] == 0:
        return "none"
    if grains["spilled"] >= spill_fraction_near * total or grains["in_cup"] <= min_cup_fraction * total:
        return "fail"
    return "perfect" if grains["spilled"] == 0 else "near"


# the amount asked (a person asked for "half a cup" is judged by the cup, as ManiSkill2's Pour-v0 grades a fill line): met when the cup
# holds the request to within 10 % of the bottle's content and < 10 % of it spilled
AMOUNT_OUTCOMES = ("met", "under", "over", "spilled")
AMOUNT_TOLERANCE_SHARE = 0.10


def amount_grade(grains: dict, requested_share: float, tolerance_share: float = AMOUNT_TOLERANCE_SHARE,
                 spill_fraction: float = SPILL_FRACTION_NEAR) -> dict:
    """The amount poured against the amount asked, from a count_grains() dict: the request as a share
    of the bottle's content and in grains, the grains in the cup, the error (grains and share of the
    content; > 0: too much) and the outcome, one of AMOUNT_OUTCOMES."""
    total = max(grains["total"], 1)
    requested = requested_share * grains["total"]
    error = grains["in_cup"] - requested
    if grains["spilled"] >= spill_fraction * total:
        out = "spilled"
    elif abs(error) <= tolerance_share * total:
        out = "met"
    else:
        out = "over" if error > 0 else "under"
    return {"requested_share": float(requested_share), "requested_grains": float(requested),
            "in_cup": int(grains["in_cup"]), "error_grains": float(error), "error_share": float(error / total),
            "outcome": out}


def is_success(outcome_name: str) -> bool:
    return outcome_name in ("perfect", "near")


class FaultMonitor:
    """Detects simulation faults that must not be graded: NaN state, grains that leave a
    container through its wall or bottom, grains through the table or out of the world.

    A grain seen inside a container's cavity (cup or bottle, in the container's frame) and
    later outside its wall (centre beyond the local outer radius + one grain radius, below the
    rim) without having been seen near the opening in between (centre above the rim minus two
    radii) went through the wall: grains leave a container through its opening only.

    Call `check()` every few physics steps (>= every 4 ms) with grain centres in metres.
    """

    def __init__(self, cup: CupSpec, bottle: BottleSpec, table_half_extent, table_center_xy,
                 floor_z: float, radius_m: float = GRAIN_RADIUS_M):
        self.cup, self.bottle, self.r = cup, bottle, radius_m
        self.table_half = np.asarray(table_half_extent)
        self.table_c = np.asarray(table_center_xy)
        self.floor_z = floor_z
        self.reset()

    def reset(self):
        """Forget the grains' history (after teleporting them) and any fault."""
        self._seen_inside = {}  # container -> (n,) bool: inside since it last left by the opening
        self._at_opening = {}  # container -> (n,) bool: near the opening since it was last inside
        self.fault = ""

    def _escaped(self, key: str, p, r_inner_fn, z_bottom: float, z_rim: float, wall: float) -> np.ndarray:
        """(n,) bool: grains (container frame, m) out through the wall or the bottom of the container."""
        R = self.r
        r, z = np.hypot(p[:, 0], p[:, 1]), p[:, 2]
        r_in = r_inner_fn(z)
        inside = (r < r_in) & (z > z_bottom) & (z < z_rim - R)
        if key not in self._seen_inside:
            self._seen_inside[key] = np.zeros(len(p), bool)
            self._at_opening[key] = np.zeros(len(p), bool)
        seen, opening = self._seen_inside[key], self._at_opening[key]
        seen |= inside
        opening &= ~inside
        opening |= ~inside & (z > z_rim - 2 * R)
        outside = (r > r_in + wall + R) & (z > -R) & (z < z_rim - 2 * R)
        below = (z < -R) & (z > -0.05) & (r < r_in)
        escaped = seen & ~opening & (outside | below)
        seen &= ~escaped
        return escaped

    def check(self, grain_pos, T_world_cup, T_world_bottle, state_finite: bool = True) -> str:
        """Returns the (sticky) fault description, '' when none."""
        if self.fault:
            return self.fault
        if not state_finite or not np.all(np.isfinite(grain_pos)):
            self.fault = "nan_state"
            return self.fault
        # through the table or out of the world
        xy = grain_pos[:, :2] - self.table_c
        on_table = np.all(np.abs(xy) < self.table_half - self.r, axis=1)
        through = on_table & (grain_pos[:, 2] < -1.5 * self.r) & (grain_pos[:, 2] > -0.2)
        lost = (grain_pos[:, 2] < self.floor_z - 0.05) | (np.abs(grain_pos[:, :2]) > 5).any(axis=1)
        if through.any():
            self.fault = f"grain_through_table:{int(np.argmax(through))}"
            return self.fault
        if lost.any():
            self.fault = f"grain_left_world:{int(np.argmax(lost))}"
            return self.fault
        c, b = self.cup, self.bottle
        esc_c = self._escaped("cup", transform_points(inv_T(T_world_cup), grain_pos), c.inner_radius_at, c.wall_m,
                              c.height_m, c.wall_m)
        esc_b = self._escaped("bottle", transform_points(inv_T(T_world_bottle), grain_pos), b.inner_radius_at,
                              b.wall_m, b.height_m, b.wall_m)
        if esc_c.any():
            self.fault = f"grain_through_cup_wall:{int(np.argmax(esc_c))}"
        elif esc_b.any():
            self.fault = f"grain_through_bottle_wall:{int(np.argmax(esc_b))}"
        return self.fault


# --------------------------------------------------------------------------- the full task's hold
#: the bottle counts as put back upright within 10 deg of vertical, its base centre at most 1 cm
#: above the table top, no pad touching it (issue: "put back upright, standing and released")
UPRIGHT_MAX_DEG = 10.0
ON_TABLE_MAX_M = 0.01
#: the bottle is dropped when it is unheld (no pad touches it) with its base 3 cm or more above the
#: table for 0.1 s: it is falling
DROP_HEIGHT_M = 0.03
DROP_AFTER_S = 0.1
#: knocked over: unheld and tilted more than 45 deg (it lies on the table)
KNOCKED_OVER_DEG = 45.0
#: a grasp's reference is the bottle's pose in the TCP frame once both pads have held it for 0.3 s
GRASP_SETTLE_S = 0.3
#: a slip at least this large (m or deg, the bottle in the TCP frame against the grasp's
#: reference) is named as the cause of a failed pour
SLIP_SPOILS_M = 0.015
SLIP_SPOILS_DEG = 10.0
#: a failed pour's cause, when the hold explains it (in this order)
HOLD_OUTCOMES = ("dropped", "knocked_over", "slipped")


def tilt_deg(T_world_bottle) -> float:
    """Angle (deg) between the bottle's axis and the vertical."""
    return float(np.degrees(np.arccos(np.clip(T_world_bottle[2, 2], -1.0, 1.0))))


class GraspMonitor:
    """How the hand held the bottle in one full-task episode, updated once per control step.

    ``slip_m`` / ``slip_deg``: the largest change of the bottle's pose in the TCP frame while both
    pads hold it, against its pose once the grasp settled (GRASP_SETTLE_S); ``dropped``,
    ``knocked_over`` (see the constants); ``grasped``: the grasp settled at least once.
    """

    def __init__(self, dt_s: float):
        self.dt_s = dt_s
        self.reset()

    def reset(self):
        self.grasped = self.dropped = self.knocked_over = False
        self.slip_m = self.slip_deg = 0.0
        self.T_tcp_bottle_grasp = None
        self._held_s = self._unheld_air_s = 0.0

    def update(self, T_world_tcp, T_world_bottle, pads_touching, gripper_closed: bool):
        held = bool(all(pads_touching)) and gripper_closed
        T_tcp_bottle = inv_T(T_world_tcp) @ T_world_bottle
        if held:
            self._held_s += self.dt_s
            if self.T_tcp_bottle_grasp is None and self._held_s >= GRASP_SETTLE_S - 1e-9:
                self.T_tcp_bottle_grasp = T_tcp_bottle
                self.grasped = True
            elif self.T_tcp_bottle_grasp is not None:
                ref = self.T_tcp_bottle_grasp
                self.slip_m = max(self.slip_m, float(np.linalg.norm(T_tcp_bottle[:3, 3] - ref[:3, 3])))
                cos = (np.trace(ref[:3, :3].T @ T_tcp_bottle[:3, :3]) - 1.0) / 2.0
                self.slip_deg = max(self.slip_deg, float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))))
        else:
            self._held_s = 0.0
        unheld = not any(pads_touching)
        if unheld and T_world_bottle[2, 3] >= DROP_HEIGHT_M:
            self._unheld_air_s += self.dt_s
            if self._unheld_air_s >= DROP_AFTER_S - 1e-9:
                self.dropped = True
        else:
            self._unheld_air_s = 0.0
        if unheld and tilt_deg(T_world_bottle) > KNOCKED_OVER_DEG and T_world_bottle[2, 3] < DROP_HEIGHT_M:
            self.knocked_over = True

    def placed_upright(self, T_world_bottle, pads_touching) -> bool:
        """The bottle stands upright on the table and no pad touches it (released)."""
        return (tilt_deg(T_world_bottle) <= UPRIGHT_MAX_DEG and -0.005 <= T_world_bottle[2, 3] <= ON_TABLE_MAX_M
                and not any(pads_touching))

    def hold_outcome(self) -> str:
        """"dropped", "knocked_over" or "slipped" when the hold went wrong that way, else ""."""
        if self.dropped:
            return "dropped"
        if self.knocked_over:
            return "knocked_over"
        if self.slip_m >= SLIP_SPOILS_M or self.slip_deg >= SLIP_SPOILS_DEG:
            return "slipped"
        return ""

    def info(self) -> dict:
        return {"grasped": self.grasped, "dropped": self.dropped, "knocked_over": self.knocked_over,
                "slip_m": round(self.slip_m, 5), "slip_deg": round(self.slip_deg, 3)}
