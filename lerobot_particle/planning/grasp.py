"""The full task's grasp, chosen from the observed clouds: where the bottle stands, how the hand
approaches it, and the hand's path in and out (world frame, metres, radians).

The bottle stands upright on the table: its axis is the cloud's vertical, its centre the centre
of the circle its points lie on (seen from one side, a cloud's centroid sits in front of the
axis), its height the top of the cloud above the table. The hand's TCP goes onto the axis at
``GRASP_HEIGHT_FRACTION`` of the height, approaching horizontally with its fingers closing
across the bottle. Candidate approaches (yaws about the axis) are tried in the arm's order of
preference; the first whose path in the arm's IK follows, whose fingers and palm stay clear of
the cup, wins (:func:`choose_grasp`); the full task previews the pick and the pour from the first
few (:func:`grasp_candidates`) and takes the first whose plans the arm can follow (policy/full_task.py).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..geometry import GeometryError, cylinder_rings, vertical_axis_xy

#: the TCP's height on the bottle, a fraction of its height (the thesis' bottle: 8.5 of 20 cm)
GRASP_HEIGHT_FRACTION = 0.425
#: the bottle's body, below the shoulder: this fraction of its height from the base (the circle is fitted there)
BODY_FRACTION = 0.6
#: the pre-grasp: this far back along the approach, reached from this high over the bottle's top
PRE_GRASP_BACK_M = 0.08
PRE_GRASP_CLEAR_TOP_M = 0.05
#: the hand's half-width (m; the fingers open to 4-4.5 cm either side): the cup must stay this far from
#: the line the hand comes in along, from the bottle's surface back to the pre-grasp
HAND_CLEARANCE_M = 0.05
#: seconds: to above the pre-grasp, down to it, in to the grasp; closing; opening; up, then back out
APPROACH_S = (1.2, 0.8, 0.8)
CLOSE_S = 0.6
RELEASE_S = 0.5
RETREAT_S = (1.0, 0.8)
RETREAT_UP_M = 0.15
#: the bottle is set down with its base this high above the table top, then released
PLACE_HEIGHT_M = 0.003
#: candidate approach yaws, offsets from the preferred one (rad), in the order they are tried
YAW_OFFSETS_RAD = tuple(math.radians(d) for d in (0, 20, -20, 40, -40, 60, -60, 90, -90, 135, -135, 180))


@dataclasses.dataclass(frozen=True)
class StandingBottle:
    """A bottle standing on the table as its cloud shows it: ``base_m`` (3,) the centre of its
    base (on the table), ``height_m``, ``radius_m`` (the fitted circle's)."""

    base_m: np.ndarray
    height_m: float
    radius_m: float

    @property
    def grasp_point_m(self) -> np.ndarray:
        return self.base_m + np.array([0.0, 0.0, GRASP_HEIGHT_FRACTION * self.height_m])

    @property
    def body_points_m(self) -> np.ndarray:
        """Points (H, 3) on its body, from the base up BODY_FRACTION of its height (the shoulder and
        neck above are narrower; the opening goes over the cup), where it stands."""
        return cylinder_rings(self.base_m[:2], self.radius_m, self.base_m[2], self.base_m[2] + BODY_FRACTION * self.height_m)


def standing_bottle(bottle_points_m, table_z_m: float = 0.0) -> StandingBottle:
    """The standing bottle of a cloud (n, 3) in the world frame (z up, table top at ``table_z_m``).

    The circle (:func:`~lerobot_particle.geometry.vertical_axis_xy`) is fitted to the points of
    the lower 60 % (the body: the shoulder and neck are narrower); a fit with an implausible
    radius (under 1 cm or over 10 cm) falls back to the cloud's centroid."""
    p = np.asarray(bottle_points_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 6 or not np.all(np.isfinite(p)):
        raise GeometryError(f"bottle cloud: expected (n >= 6, 3) finite points (metres), got shape {p.shape}")
    top = float(np.percentile(p[:, 2], 98))
    height = top - table_z_m
    if height <= 0.02:
        raise GeometryError(f"bottle cloud: its top is {height:.3f} m above the table; a standing bottle is taller")
    low = p[p[:, 2] < table_z_m + BODY_FRACTION * height]
    try:
        centre, radius = vertical_axis_xy(low if len(low) >= 6 else p)
    except GeometryError:  # collinear points: no circle
        centre, radius = p[:, :2].mean(axis=0), 0.0
    if not 0.01 <= radius <= 0.10:
        centre, radius = p[:, :2].mean(axis=0), float(np.median(np.linalg.norm(p[:, :2] - p[:, :2].mean(0), axis=1)))
    return StandingBottle(base_m=np.array([centre[0], centre[1], table_z_m]), height_m=height, radius_m=radius)


def grasp_pose(bottle: StandingBottle, approach_yaw_rad: float, fingers_down: bool) -> np.ndarray:
    """The TCP's grasp pose (4, 4): on the axis at the grasp height, its z axis (the approach)
    horizontal at ``approach_yaw_rad`` (world yaw of the approach direction), its x axis down
    the bottle (``fingers_down``) or up, its y axis (the fingers' closing direction) horizontal."""
    approach = np.array([math.cos(approach_yaw_rad), math.sin(approach_yaw_rad), 0.0])
    x_axis = np.array([0.0, 0.0, -1.0 if fingers_down else 1.0])
    T = np.eye(4)
    T[:3, :3] = np.stack([x_axis, np.cross(approach, x_axis), approach], axis=1)
    T[:3, 3] = bottle.grasp_point_m
    return T


def min_jerk_path(poses, durations_s, dt_s: float) -> np.ndarray:
    """Poses (K, 4, 4) every dt_s along minimum-jerk segments between key poses (4, 4), the
    first key excluded (it is where the hand is)."""
    out = []
    for A, B, T in zip(poses[:-1], poses[1:], durations_s):
        n = max(1, int(round(T / dt_s)))
        s = np.arange(1, n + 1) / n
        s = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([A[:3, :3], B[:3, :3]])))
        R = slerp(s).as_matrix()
        P = np.repeat(np.eye(4)[None], n, axis=0)
        P[:, :3, :3] = R
        P[:, :3, 3] = A[:3, 3] + s[:, None] * (B[:3, 3] - A[:3, 3])
        out.append(P)
    return np.concatenate(out)


def approach_path(T_world_tcp_now, T_world_tcp_grasp, bottle_top_z_m: float, dt_s: float) -> np.ndarray:
    """TCP poses (K, 4, 4) from the hand's pose over the bottle to above the pre-grasp
    (PRE_GRASP_BACK_M back along the approach), down to it, then straight in to the grasp."""
    pre = T_world_tcp_grasp.copy()
    pre[:3, 3] -= PRE_GRASP_BACK_M * T_world_tcp_grasp[:3, 2]
    high = pre.copy()
    high[2, 3] = max(pre[2, 3], bottle_top_z_m + PRE_GRASP_CLEAR_TOP_M, T_world_tcp_now[2, 3])
    return min_jerk_path([T_world_tcp_now, high, pre, T_world_tcp_grasp], APPROACH_S, dt_s)


def retreat_path(T_world_tcp_release, dt_s: float) -> np.ndarray:
    """TCP poses (K, 4, 4) from the release straight up (the open fingers clear the bottle's top), then
    back along the approach."""
    return retreat_paths(T_world_tcp_release, dt_s)[0]


def retreat_paths(T_world_tcp_release, dt_s: float) -> list[np.ndarray]:
    """The retreats to try, in order (TCP poses (K, 4, 4) each): up RETREAT_UP_M, then back out
    along the approach; up only (the open fingers are above the bottle's top there)."""
    T = np.asarray(T_world_tcp_release, dtype=np.float64)
    paths = []
    for up_m, back in ((RETREAT_UP_M, True), (RETREAT_UP_M, False)):
        up = T.copy()
        up[2, 3] += up_m
        keys, times = [T, up], [RETREAT_S[0]]
        if back:
            out = up.copy()
            out[:3, 3] -= PRE_GRASP_BACK_M * T[:3, 2]
            keys, times = keys + [out], times + [RETREAT_S[1]]
        paths.append(min_jerk_path(keys, times, dt_s))
    return paths


def cup_clear(T_world_tcp_grasp, cup_points_m, bottle_radius_m: float = 0.0,
              clearance_m: float = HAND_CLEARANCE_M) -> bool:
    """Whether the cup's points stay ``clearance_m`` from the hand's way in: the approach line
    from the bottle's surface (``bottle_radius_m`` behind the TCP) back to the pre-grasp
    (PRE_GRASP_BACK_M along -z of the grasp pose)."""
    cup = np.asarray(cup_points_m, dtype=np.float64)
    a = T_world_tcp_grasp[:3, 3]
    z = T_world_tcp_grasp[:3, 2]
    v = cup - a
    t = np.clip(-(v @ z), bottle_radius_m, PRE_GRASP_BACK_M)  # distance back along -z from the TCP
    closest = a[None] - t[:, None] * z[None]
    return bool(np.min(np.linalg.norm(cup - closest, axis=1)) >= clearance_m)


def preferred_yaw(grasp: str, bottle: StandingBottle, cup_centre_m) -> tuple[float, bool]:
    """The arm's preferred approach (world yaw, rad) and finger roll: "side" (the Franka, thesis
    5.2): from the side away from the cup, fingers down when the cup lies to the robot's right
    (toward -y) and up otherwise (the Panda's asymmetric wrist keeps room for the pour); "behind"
    (the Kinova, the UR5e): from the robot's base (+x), fingers down, so that the pour's tilt is a
    roll of the last joint."""
    b = bottle.base_m[:2]
    if grasp == "side":
        cup_right = float(cup_centre_m[1]) < b[1]  # the cup toward -y: the hand goes on the +y side
        return (-math.pi / 2 if cup_right else math.pi / 2), cup_right
    if grasp == "behind":
        return 0.0, True  # along +x, away from the base
    raise GeometryError(f"grasp style {grasp!r}: expected 'side' or 'behind'")


#: arms' grasp styles (gym_pour's robots: the Franka grasps from the side, the others from behind)
GRASP_STYLES = {"franka": "side", "kinova": "behind", "ur5e": "behind"}
#: the grasp's IK check: the elbow and wrist points stay this high over the table (the hand works low)
GRASP_FLOOR_CLEARANCE_M = 0.02


@dataclasses.dataclass(frozen=True)
class GraspChoice:
    """The chosen grasp: the TCP's ``T_world_tcp`` (4, 4), its ``approach`` path (K, 4, 4), the
    approach ``yaw_rad``, and the yaws ``tried`` before it with why each was dropped; ``previews``:
    (yaw deg, whether its previewed pick and pour were feasible) of the candidates previewed, in order."""

    T_world_tcp: np.ndarray
    approach: np.ndarray
    yaw_rad: float
    fingers_down: bool
    tried: tuple
    feasible: bool = True  # False: no candidate passed; the preferred one, for the arm to try and fail at
    previews: tuple = ()

    def as_dict(self) -> dict:
        return {"yaw_deg": round(math.degrees(self.yaw_rad), 2), "fingers_down": self.fingers_down,
                "feasible": self.feasible, "tried": [[round(y, 1), why] for y, why in self.tried],
                "previews": [[round(y, 1), ok] for y, ok in self.previews]}


def grasp_candidates(bottle: StandingBottle, cup_points_m, grasp_style: str, dt_s: float, T_world_tcp_now,
                     reachable=None, limit: int | None = None) -> tuple[list[GraspChoice], tuple]:
    """The candidate approaches (YAW_OFFSETS_RAD about the preferred one, :func:`preferred_yaw`)
    whose way in keeps clear of the cup and whose approach path ``reachable(path)`` accepts (the
    arm's IK; None: every path), in the order of preference, at most ``limit`` of them (each
    records the yaws dropped before it), and every yaw dropped: (deg, "cup" or "ik")."""
    cup = np.asarray(cup_points_m, dtype=np.float64)
    yaw0, down = preferred_yaw(grasp_style, bottle, cup.mean(axis=0))
    top = bottle.base_m[2] + bottle.height_m
    tried, found = [], []
    for off in YAW_OFFSETS_RAD:
        if limit is not None and len(found) >= limit:
            break
        yaw = yaw0 + off
        T = grasp_pose(bottle, yaw, down)
        if not cup_clear(T, cup, bottle.radius_m):
            tried.append((math.degrees(yaw), "cup"))
            continue
        path = approach_path(np.asarray(T_world_tcp_now, dtype=np.float64), T, top, dt_s)
        if reachable is not None and not reachable(path):
            tried.append((math.degrees(yaw), "ik"))
            continue
        found.append(GraspChoice(T_world_tcp=T, approach=path, yaw_rad=yaw, fingers_down=down, tried=tuple(tried)))
    return found, tuple(tried)


def choose_grasp(bottle: StandingBottle, cup_points_m, grasp_style: str, dt_s: float, T_world_tcp_now,
                 reachable=None, strict: bool = True) -> GraspChoice:
    """The first of :func:`grasp_candidates`. When none passes: a GeometryError (``strict``), or
    the preferred candidate marked ``feasible=False`` (the arm tries it; the env reports why it fails)."""
    found, tried = grasp_candidates(bottle, cup_points_m, grasp_style, dt_s, T_world_tcp_now, reachable, limit=1)
    if found:
        return found[0]
    if not strict:
        return preferred_grasp_anyway(bottle, cup_points_m, grasp_style, dt_s, T_world_tcp_now, tried)
    raise GeometryError(f"no grasp of the bottle at {np.round(bottle.base_m, 3).tolist()} m: every approach was "
                        f"dropped ({list(tried)}: 'cup' = the cup is in the way, 'ik' = the arm cannot follow the path)")


def preferred_grasp_anyway(bottle: StandingBottle, cup_points_m, grasp_style: str, dt_s: float, T_world_tcp_now,
                           tried: tuple) -> GraspChoice:
    """The preferred approach marked ``feasible=False``, where every candidate was dropped
    (``tried``: why each was): the arm tries it, and the env reports why it fails."""
    cup = np.asarray(cup_points_m, dtype=np.float64)
    yaw0, down = preferred_yaw(grasp_style, bottle, cup.mean(axis=0))
    T = grasp_pose(bottle, yaw0, down)
    path = approach_path(np.asarray(T_world_tcp_now, dtype=np.float64), T, bottle.base_m[2] + bottle.height_m, dt_s)
    return GraspChoice(T_world_tcp=T, approach=path, yaw_rad=yaw0, fingers_down=down, tried=tuple(tried), feasible=False)


def set_down_pose(T_world_bottle_end, table_z_m: float) -> np.ndarray:
    """The bottle's set-down pose from where a plan leaves it: the same position over the table and
    yaw, upright, its base PLACE_HEIGHT_M above the table top."""
    T = np.asarray(T_world_bottle_end, dtype=np.float64)
    x = T[:3, 0].copy()
    x[2] = 0.0
    if np.linalg.norm(x) < 1e-6:  # the bottle's x axis points straight up or down: keep its y's yaw
        x = np.cross(T[:3, 1], [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    out = np.eye(4)
    out[:3, :3] = np.stack([x, np.cross([0.0, 0.0, 1.0], x), [0.0, 0.0, 1.0]], axis=1)
    out[:3, 3] = [T[0, 3], T[1, 3], table_z_m + PLACE_HEIGHT_M]
    return out
