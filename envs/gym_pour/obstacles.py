"""What stands in the way (beyond the thesis, its 6.2: "obstacles and scene constraints are not
explicitly modeled"): one static obstacle on the table, placed from the episode's bottle and cup.

- ``"box"``: a box 4 cm thick, 16 cm wide and 10 cm high across the path, halfway between the
  bottle's and the cup's walls. The bottle must be carried over it.
- ``"bottle"``: a second bottle, as big as the poured one, standing beside the cup with a 4 cm gap,
  on a side drawn per episode. The hand and the tilted bottle must pass it.
- ``"shelf"``: a 2 cm board whose bottom is SHELF_HEIGHT_M above the table. Its edge runs above the
  path's centre line; it reaches away from the robot base over the gap between the objects. A bottle
  lifted high bumps into it.

Each obstacle is one static body "obstacle" (label "obstacle"), posed per reset by
:func:`obstacle_pose`. :func:`signed_distance` is its exact shape (m, negative inside). The human
demonstrator plans around it with that shape; the grader counts contacts with it. The policy never
sees it. World frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import PourEnvError

OBSTACLES = ("box", "bottle", "shelf")
#: the box's half-sizes (m): along the path, across it, up
BOX_HALF_M = (0.02, 0.08, 0.05)
#: the second bottle: radius and height (m), the original bottle's body; gap to the cup's wall (m)
SECOND_BOTTLE_RADIUS_M, SECOND_BOTTLE_HEIGHT_M = 0.036, 0.20
SECOND_BOTTLE_GAP_M = 0.04
#: the shelf: its bottom's height above the table (m), half-thickness, half-length along the path,
#: and how far the board reaches from its edge (m)
SHELF_HEIGHT_M = 0.32
SHELF_HALF_THICKNESS_M = 0.01
SHELF_HALF_ALONG_M = 0.05
SHELF_REACH_M = 0.30
OBSTACLE_RGBA = (0.55, 0.45, 0.35, 1.0)


@dataclass(frozen=True)
class ObstaclePose:
    """Where an obstacle stands: its body's centre (3,) m and yaw (rad) about the vertical."""

    kind: str
    centre_m: np.ndarray
    yaw_rad: float

    def to_world(self) -> np.ndarray:
        """4x4 T_world_obstacle."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = self.centre_m
        return T


def check_obstacle(kind) -> str | None:
    if kind is not None and (not isinstance(kind, str) or kind not in OBSTACLES):
        raise PourEnvError(f"obstacle={kind!r} ({type(kind).__name__}) is invalid: expected None (nothing in the way) or "
                           f"one of {list(OBSTACLES)}; pass e.g. obstacle='box'")
    return kind


def _half_sizes(kind: str) -> tuple[float, float, float]:
    if kind == "box":
        return BOX_HALF_M
    if kind == "shelf":
        return (SHELF_HALF_ALONG_M, SHELF_REACH_M / 2, SHELF_HALF_THICKNESS_M)
    raise PourEnvError(f"the {kind!r} obstacle is no box")


def obstacle_body_xml(kind: str) -> str:
    """The MJCF <body name="obstacle"> of ``kind`` (posed later: body_pos / body_quat)."""
    attrs = f'rgba="{" ".join(f"{v:g}" for v in OBSTACLE_RGBA)}" class="solid"'
    if kind == "bottle":
        geom = (f'<geom name="obstacle_geom" type="cylinder" size="{SECOND_BOTTLE_RADIUS_M:g} '
                f'{SECOND_BOTTLE_HEIGHT_M / 2:g}" {attrs}/>')
    else:
        geom = f'<geom name="obstacle_geom" type="box" size="{" ".join(f"{v:g}" for v in _half_sizes(kind))}" {attrs}/>'
    return f'<body name="obstacle" pos="0 0 -1">{geom}</body>'


def obstacle_pose(kind: str, bottle_xy_m, cup_xy_m, bottle_radius_m: float, cup_radius_m: float,
                  rng: np.random.Generator) -> ObstaclePose:
    """The obstacle's pose for a bottle and a cup standing at these centres, with these outer radii (m).
    Only the second bottle draws from ``rng`` (its side of the cup)."""
    b, c = np.asarray(bottle_xy_m, dtype=float)[:2], np.asarray(cup_xy_m, dtype=float)[:2]
    dist = float(np.linalg.norm(c - b))
    d = (c - b) / dist
    across = np.array([-d[1], d[0]])
    yaw = float(np.arctan2(d[1], d[0]))
    gap_mid = b + d * (bottle_radius_m + (dist - bottle_radius_m - cup_radius_m) / 2)
    if kind == "box":
        return ObstaclePose(kind, np.array([*gap_mid, BOX_HALF_M[2]]), yaw)
    if kind == "bottle":
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        xy = c + side * across * (cup_radius_m + SECOND_BOTTLE_GAP_M + SECOND_BOTTLE_RADIUS_M)
        return ObstaclePose(kind, np.array([*xy, SECOND_BOTTLE_HEIGHT_M / 2]), yaw)
    if kind == "shelf":
        away = across if np.dot(across, gap_mid) > 0 else -across  # away from the robot base (the origin)
        xy = gap_mid + away * SHELF_REACH_M / 2
        return ObstaclePose(kind, np.array([*xy, SHELF_HEIGHT_M + SHELF_HALF_THICKNESS_M]), yaw)
    raise PourEnvError(f"unknown obstacle {kind!r}; valid: {list(OBSTACLES)}")


def signed_distance(pose: ObstaclePose, points_m) -> np.ndarray:
    """The distance (m) of each point (..., 3) to the obstacle's surface: negative inside."""
    p = np.asarray(points_m, dtype=float)
    T_inv = np.linalg.inv(pose.to_world())
    local = p @ T_inv[:3, :3].T + T_inv[:3, 3]
    if pose.kind == "bottle":
        radial = np.linalg.norm(local[..., :2], axis=-1) - SECOND_BOTTLE_RADIUS_M
        axial = np.abs(local[..., 2]) - SECOND_BOTTLE_HEIGHT_M / 2
        q = np.stack([radial, axial], axis=-1)
    else:
        q = np.abs(local) - np.asarray(_half_sizes(pose.kind))
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    return outside + np.minimum(q.max(axis=-1), 0.0)


def bottle_surface_points(spec, n_around: int = 12, n_up: int = 9) -> np.ndarray:
    """(n_around * n_up + 1, 3) points on a bottle's outer body, shoulder and neck, in its own frame (m):
    what the human keeps clear of an obstacle."""
    z = np.linspace(0.0, spec.height_m, n_up)
    r = np.where(z <= spec.shoulder_start_m, spec.body_outer_radius_m,
                 np.asarray(spec.inner_radius_at(z)) + spec.wall_m)
    a = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a)], axis=1)
    pts = np.concatenate([np.column_stack([ring * ri, np.full(n_around, zi)]) for ri, zi in zip(r, z)])
    return np.vstack([pts, [0.0, 0.0, 0.0]])
