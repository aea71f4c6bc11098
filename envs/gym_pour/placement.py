"""Where the bottle and the cup stand: on the grid (thesis 5.2) or anywhere on the table.

``placement="grid"`` (the default) puts both objects on their configuration's grid points
(jittered by ``position_jitter_m``). The table placements draw both centres anywhere in
:data:`TABLE_REGION_M`, 40 cm deep x 60 cm wide, between :data:`MIN_DISTANCE_M` and
:data:`MAX_DISTANCE_M` apart:

- ``"table"``: neither object in :data:`HELD_OUT_REGION_M`, the far left corner. This is where
  demonstrations are collected.
- ``"table_held_out"``: the cup in the held-out corner and the bottle anywhere in the region.
  No ``"table"`` demonstration ever placed an object there.

A table placement has no grid configuration. Its episode's configuration is a
:class:`TablePlacement` named ``"table"``. Like a grid configuration, it gives the Franka's grasp
side from the pour's direction. All lengths are metres, world frame (x away from the robot base,
y to its left).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import PourEnvError

PLACEMENTS = ("grid", "table", "table_held_out")
#: the configuration name of every table placement's episode
TABLE_CONFIGURATION = "table"
#: (x_min, x_max, y_min, y_max) of the objects' centres. The grid's points span x 0.32..0.52 and
#: y -0.2..0.2; the region adds 10 cm around them, about 60 x 40 cm of the table.
TABLE_REGION_M = (0.22, 0.62, -0.30, 0.30)
#: the far left corner (x_min, x_max, y_min, y_max), 15 x 18 cm, which table demonstrations never
#: touch: a held-out evaluation places the cup's centre in it
HELD_OUT_REGION_M = (0.47, 0.62, 0.12, 0.30)
#: the centres' distance. The grid's pairs are 20 to 45 cm apart; below 15 cm the bottle's turn
#: over the cup sweeps its wall
MIN_DISTANCE_M, MAX_DISTANCE_M = 0.15, 0.45
#: draws before a placement that meets every rule is given up on (a draw meets them about one time in four)
MAX_DRAWS = 1000


def in_region(xy_m, region_m) -> bool:
    """Whether the point ``xy_m`` lies in the rectangle ``region_m`` = (x_min, x_max, y_min, y_max)."""
    x, y = float(xy_m[0]), float(xy_m[1])
    return region_m[0] <= x <= region_m[1] and region_m[2] <= y <= region_m[3]


def draw_table_placement(rng: np.random.Generator, placement: str) -> tuple[np.ndarray, np.ndarray]:
    """Cup and bottle centres (xy, m) of a ``"table"`` or ``"table_held_out"`` placement, drawn
    uniformly under the module's rules. The cup is drawn first, then the bottle."""
    if placement not in PLACEMENTS[1:]:
        raise PourEnvError(f"placement {placement!r} is not a table placement; expected one of {list(PLACEMENTS[1:])}")
    x0, x1, y0, y1 = TABLE_REGION_M
    held = HELD_OUT_REGION_M
    for _ in range(MAX_DRAWS):
        if placement == "table_held_out":
            cup = rng.uniform((held[0], held[2]), (held[1], held[3]))
        else:
            cup = rng.uniform((x0, y0), (x1, y1))
        bottle = rng.uniform((x0, y0), (x1, y1))
        if not MIN_DISTANCE_M <= np.linalg.norm(cup - bottle) <= MAX_DISTANCE_M:
            continue
        if placement == "table" and (in_region(cup, held) or in_region(bottle, held)):
            continue
        return cup, bottle
    raise PourEnvError(f"no {placement!r} placement met the rules in {MAX_DRAWS} draws")  # pragma: no cover


@dataclass(frozen=True)
class TablePlacement:
    """The configuration of a table placement's episode: its name and the objects' centres (xy, m)."""

    bottle_xy: tuple[float, float]
    cup_xy: tuple[float, float]
    name: str = TABLE_CONFIGURATION

    @property
    def bottle_xy_m(self) -> np.ndarray:
        return np.array(self.bottle_xy, dtype=float)

    @property
    def cup_xy_m(self) -> np.ndarray:
        return np.array(self.cup_xy, dtype=float)

    @property
    def grasp_side(self) -> str:
        """The Franka's side grasp, on the side away from the cup (thesis 5.2). 'left' when the cup
        stands to the bottle's right (smaller y), as on the grid's moves toward column C."""
        return "left" if self.cup_xy[1] < self.bottle_xy[1] else "right"
