"""Scene: table, floor, hollow cups and bottles, grains, the evaluation grid (thesis 5.2).

World frame: origin at the Franka's base on the table top (the Kinova stands 0.15 m further
back, x = -0.15, the UR5e 0.30 m, x = -0.30: their descriptions' "Mounting"), x forward (away from the
robot, toward the camera), y to the robot's left, z up; metres and radians throughout.
The table top is the plane z = 0.

Object frames: a cup's and a bottle's frame sits at the centre of its base (outer bottom
face), z along the axis toward the opening.

Grid (thesis 5.2, figure 5.3): positions A-C (columns, along y) x 1-2 (rows, along x),
20 cm apart; column B on the robot-base axis (y = 0), B1 32 cm from the base. Column A is on
the robot's left (y = +0.20 m), so "A -> C" is a left-to-right move seen from the robot.
A configuration "A1->C1" puts the bottle at A1 and the cup at C1; valid ones use two
different positions in different columns (24 in all).
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np

from . import labels
from .errors import PourEnvError
from .transforms import quat_z, quat_zy

# --------------------------------------------------------------------------- physics
# 2 ms steps (500 Hz, the controller's rate), implicitfast, pyramidal cones, CG (scene_xml)
TIMESTEP_S = 0.002
CONTACT_SOLREF = "0.004 1"  # time constant 2 steps, the stiffest MuJoCo integrates stably: grains stay out of walls
CONTACT_SOLIMP = "0.9 0.95 0.001 0.5 2"

# the full task's grasp (MuJoCo's advice for grasping, "Contact"/"Solver" in its documentation):
# elliptic friction cones, whose frictional constraint is the true circle, and impratio 10, which
# makes the friction stiffer than the normal force, so a pinched bottle does not creep out of the
# pads; noslip is off (it costs about a third of the step and was not needed, docs/gym_pour.md)
GRASP_CONE = "elliptic"
GRASP_IMPRATIO = 10.0

TABLE_HALF_EXTENT_M = (0.65, 0.75)  # x, y half sizes of the table top
TABLE_CENTER_XY_M = (0.45, 0.0)
TABLE_THICKNESS_M = 0.04
FLOOR_Z_M = -0.75

GRAIN_RADIUS_M = 0.005
GRAIN_MASS_KG = 0.0007  # a dried chickpea
DEFAULT_N_GRAINS = 60

# segmentation labels (perception.py maps geom ids to these)
LABELS = {"background": 0, "table": 1, "bottle": 2, "cup": 3, "grain": 4, "robot": 5, "hand": 6, "obstacle": 7}


# --------------------------------------------------------------------------- objects
@dataclasses.dataclass(frozen=True)
class CupSpec:
    """A hollow cup; inner radii at the bottom and at the rim (m), inner height (m).

    Thesis appendix A.3 gives the (rim) inner diameters: original 10 cm, white 8.5 cm,
    green 8.5 cm, yellow 7.2 cm. Heights and the green taper are our choice.
    """

    name: str
    inner_radius_bottom_m: float
    inner_radius_rim_m: float
    height_m: float  # outer height, base to rim
    wall_m: float = 0.006
    rgba: tuple = (0.8, 0.3, 0.2, 1.0)
    n_wall_boxes: int = 24

    @property
    def outer_radius_m(self) -> float:
        return max(self.inner_radius_bottom_m, self.inner_radius_rim_m) + self.wall_m

    def inner_radius_at(self, z_m):
        """Inner wall radius (m) at height z (cup frame), clamped to [bottom, rim]."""
        s = np.clip((np.asarray(z_m) - self.wall_m) / (self.height_m - self.wall_m), 0.0, 1.0)
        return self.inner_radius_bottom_m + s * (self.inner_radius_rim_m - self.inner_radius_bottom_m)


@dataclasses.dataclass(frozen=True)
class BottleSpec:
    """A hollow bottle: cylindrical body, conical shoulder, cylindrical neck (m).

    Thesis appendix A.3: original H = 20 cm with a 3.5 cm opening; second H = 24.5 cm with
    2.8 cm. Body diameter and shoulder heights are our choice.
    """

    name: str
    height_m: float
    opening_radius_m: float  # inner radius of the neck
    body_inner_radius_m: float
    shoulder_start_m: float  # top of the cylindrical body
    neck_start_m: float  # top of the shoulder cone
    wall_m: float = 0.005
    mass_kg: float = 0.08
    grasp_height_m: float = 0.085  # where the hand holds it, above the base
    rgba: tuple = (0.25, 0.45, 0.9, 1.0)

    @property
    def body_outer_radius_m(self) -> float:
        return self.body_inner_radius_m + self.wall_m

    def inner_radius_at(self, z_m):
        """Inner radius (m) of the bottle's cavity at height z (bottle frame)."""
        z = np.asarray(z_m, dtype=float)
        s = np.clip((z - self.shoulder_start_m) / (self.neck_start_m - self.shoulder_start_m), 0.0, 1.0)
        return self.body_inner_radius_m + s * (self.opening_radius_m - self.body_inner_radius_m)


CUP_VARIANTS: dict[str, CupSpec] = {
    "original": CupSpec("original", 0.050, 0.050, 0.090, rgba=(0.80, 0.25, 0.20, 1.0)),
    "white": CupSpec("white", 0.0425, 0.0425, 0.095, rgba=(0.93, 0.93, 0.93, 1.0)),
    # same rim diameter as white, taller and tapered toward the bottom
    "green": CupSpec("green", 0.034, 0.0425, 0.115, rgba=(0.20, 0.65, 0.30, 1.0)),
    "yellow": CupSpec("yellow", 0.036, 0.036, 0.080, rgba=(0.95, 0.80, 0.15, 1.0)),
}

BOTTLE_VARIANTS: dict[str, BottleSpec] = {
    "original": BottleSpec("original", 0.200, 0.0175, 0.031, 0.130, 0.170),
    "tall": BottleSpec("tall", 0.245, 0.014, 0.028, 0.160, 0.205, grasp_height_m=0.10,
                       rgba=(0.30, 0.70, 0.85, 1.0)),
}


def _lookup(table: dict, name, what: str):
    if name not in table:
        raise PourEnvError(f"unknown {what} {name!r}; valid: {sorted(table)}")
    return table[name]


def cup_spec(name: str) -> CupSpec:
    """Cup variant by name ('original', 'white', 'green', 'yellow')."""
    return _lookup(CUP_VARIANTS, name, "cup variant")


def bottle_spec(name: str) -> BottleSpec:
    """Bottle variant by name ('original', 'tall')."""
    return _lookup(BOTTLE_VARIANTS, name, "bottle variant")


# --------------------------------------------------------------------------- grid
GRID_SPACING_M = 0.20
GRID_B1_DISTANCE_M = 0.32
COLUMNS = ("A", "B", "C")
ROWS = ("1", "2")
GRID_POSITIONS_M: dict[str, np.ndarray] = {
    c + r: np.array([GRID_B1_DISTANCE_M + GRID_SPACING_M * ROWS.index(r),
                     GRID_SPACING_M * (1 - COLUMNS.index(c))])
    for r in ROWS for c in COLUMNS
}
POSITION_NAMES = tuple(c + r for r in ROWS for c in COLUMNS)  # A1 B1 C1 A2 B2 C2


@dataclasses.dataclass(frozen=True)
class Configuration:
    """A (bottle position, cup position) pair on the grid; xy in metres, world frame."""

    index: int
    name: str
    bottle_position: str
    cup_position: str

    @property
    def bottle_xy_m(self) -> np.ndarray:
        return GRID_POSITIONS_M[self.bottle_position].copy()

    @property
    def cup_xy_m(self) -> np.ndarray:
        return GRID_POSITIONS_M[self.cup_position].copy()

    @property
    def grasp_side(self) -> str:
        """Franka side grasp (thesis 5.2): 'left' for moves toward C (A->B, A->C, B->C),
        'right' for moves toward A. The hand sits on the side away from the cup."""
        return "left" if COLUMNS.index(self.cup_position[0]) > COLUMNS.index(self.bottle_position[0]) else "right"


def _valid_pairs():
    pairs = []
    for b in POSITION_NAMES:
        for c in POSITION_NAMES:
            if b != c and b[0] != c[0]:
                pairs.append((b, c))
    return pairs


CONFIGURATIONS: tuple[Configuration, ...] = tuple(
    Configuration(i, f"{b}->{c}", b, c) for i, (b, c) in enumerate(_valid_pairs())
)


def configuration_names() -> list[str]:
    """The 24 valid configuration names in index order, e.g. 'A1->B1'."""
    return [c.name for c in CONFIGURATIONS]


def get_configuration(key) -> Configuration:
    """A configuration by name ('A1->C1', also 'A1-C1' / 'a1->c1') or index 0..23."""
    if isinstance(key, Configuration):
        return key
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        if 0 <= int(key) < len(CONFIGURATIONS):
            return CONFIGURATIONS[int(key)]
        raise PourEnvError(f"configuration index {key} out of range 0..{len(CONFIGURATIONS) - 1}; "
                           f"valid names: {configuration_names()}")
    if isinstance(key, str):
        norm = key.strip().upper().replace("->", "-").replace(" ", "")
        for c in CONFIGURATIONS:
            if c.name.replace("->", "-") == norm:
                return c
    raise PourEnvError(f"unknown configuration {key!r}; valid: {configuration_names()} (or index 0..23)")


# --------------------------------------------------------------------------- MJCF pieces
def _fmt(v) -> str:
    return " ".join(f"{x:.6g}" for x in np.atleast_1d(v))


def ring_wall_geoms(prefix: str, r0: float, r1: float, z0: float, z1: float, wall: float, n: int,
                    geom_attrs: str) -> list[str]:
    """Box ring approximating a (conical) wall whose inner surface goes from radius r0 at
    height z0 to r1 at z1 (m). Boxes are `wall` thick and overlap slightly."""
    slant = math.hypot(r1 - r0, z1 - z0)
    beta = math.atan2(r0 - r1, z1 - z0)  # > 0: the wall leans inward going up
    half_w = labels.ring_half_width_m(r0, r1, wall, n)
    half_l = slant / 2 + wall / 2
    rm, zm = (r0 + r1) / 2, (z0 + z1) / 2
    # box centre: inner surface midpoint pushed outward by wall/2 along the wall normal
    rc = rm + wall / 2 * math.cos(beta)
    zc = zm + wall / 2 * math.sin(beta)
    out = []
    for i in range(n):
        th = 2 * math.pi * i / n
        q = quat_zy(th, -beta)
        pos = (rc * math.cos(th), rc * math.sin(th), zc)
        out.append(f'<geom name="{prefix}{i}" type="box" size="{_fmt((wall / 2, half_w, half_l))}" '
                   f'pos="{_fmt(pos)}" quat="{_fmt(q)}" {geom_attrs}/>')
    return out


def cup_body_xml(spec: CupSpec, pos, yaw: float = 0.0, name: str = "cup", slide_armature_kg: float | None = None,
                 printed: bool = False) -> str:
    """A static hollow cup (walls as a box ring, 6 mm) standing at `pos` (m). With
    slide_armature_kg, the cup has two slide joints (world x, y: `{name}_x`, `{name}_y`) with
    that armature, to be driven kinematically (perturbations.py: cup_shift). printed: with the
    label geom `{name}_label` (its assets: label_assets_xml)."""
    attrs = f'rgba="{_fmt(spec.rgba)}" class="solid"'
    geoms = [] if slide_armature_kg is None else [
        f'<joint name="{name}_{ax}" type="slide" axis="{axis}" armature="{slide_armature_kg:g}"/>'
        for ax, axis in (("x", "1 0 0"), ("y", "0 1 0"))]
    geoms += [f'<geom name="{name}_bottom" type="cylinder" size="{spec.inner_radius_bottom_m + spec.wall_m:.6g} '
             f'{spec.wall_m / 2:.6g}" pos="0 0 {spec.wall_m / 2:.6g}" {attrs}/>']
    geoms += ring_wall_geoms(f"{name}_wall", spec.inner_radius_bottom_m, spec.inner_radius_rim_m,
                             spec.wall_m, spec.height_m, spec.wall_m, spec.n_wall_boxes, attrs)
    if printed:
        geoms.append(labels.label_geom_xml(f"{name}_label"))
    return (f'<body name="{name}" pos="{_fmt(pos)}" quat="{_fmt(quat_z(yaw))}">\n  ' + "\n  ".join(geoms)
            + "\n</body>")


BOTTLE_BODY_BOXES = 24  # boxes of the bottle's body ring


def bottle_geoms_xml(spec: BottleSpec, name: str = "bottle") -> list[str]:
    """Geoms of a hollow bottle in its own frame (base centre at the origin)."""
    n_geoms = 1 + BOTTLE_BODY_BOXES + 24 + 16
    mass = spec.mass_kg / n_geoms
    attrs = f'rgba="{_fmt(spec.rgba)}" class="solid" mass="{mass:.6g}"'
    w = spec.wall_m
    g = [f'<geom name="{name}_bottom" type="cylinder" size="{spec.body_outer_radius_m:.6g} {w / 2:.6g}" '
         f'pos="0 0 {w / 2:.6g}" {attrs}/>']
    g += ring_wall_geoms(f"{name}_body", spec.body_inner_radius_m, spec.body_inner_radius_m, w,
                         spec.shoulder_start_m, w, BOTTLE_BODY_BOXES, attrs)
    g += ring_wall_geoms(f"{name}_shoulder", spec.body_inner_radius_m, spec.opening_radius_m,
                         spec.shoulder_start_m, spec.neck_start_m, w, 24, attrs)
    g += ring_wall_geoms(f"{name}_neck", spec.opening_radius_m, spec.opening_radius_m,
                         spec.neck_start_m, spec.height_m - w / 2, w, 16, attrs)
    return g


def bottle_body_xml(spec: BottleSpec, pos: str, free: bool) -> str:
    """The <body> "bottle" at `pos` (MJCF text, m): free (a freejoint, the human env) or fixed to
    its parent (the robot's hand)."""
    joint = '<freejoint name="bottle"/>' if free else ""
    return f'<body name="bottle" pos="{pos}">{joint}' + "\n".join(bottle_geoms_xml(spec)) + "</body>"


def label_assets_xml(cup: CupSpec, bottle: BottleSpec | None) -> str:
    """The <asset> children of the printed labels "cup_label" and "bottle_label" (textures from scene_assets)."""
    out = labels.label_assets_xml("cup_label", labels.cup_label_tube(cup))
    if bottle is not None:
        out += labels.label_assets_xml("bottle_label", labels.bottle_label_tube(bottle, BOTTLE_BODY_BOXES))
    return out


def _add_to_bottle(xml: str, geom: str) -> str:
    """xml with `geom` as the last child of its <body name="bottle"> (which has no child bodies)."""
    m = re.search(r'<body name="bottle"[^>]*>', xml)
    end = xml.find("</body>", m.end()) if m else -1
    if end < 0 or "<body" in xml[m.end():end]:
        raise PourEnvError('printed objects: the scene has no <body name="bottle"> without child bodies for its label')
    return xml[:end] + geom + xml[end:]


def grain_bodies_xml(n: int) -> str:
    """n free sphere grains parked below the floor; positions are set at reset."""
    parts = []
    for i in range(n):
        parts.append(f'<body name="grain{i}" pos="{0.05 * (i % 10):.3f} {0.05 * (i // 10):.3f} -2">'
                     f'<freejoint name="grain{i}"/><geom name="grain{i}" class="grain"/></body>')
    return "\n".join(parts)


# --------------------------------------------------------------------------- appearance
@dataclasses.dataclass(frozen=True)
class Appearance:
    """Visual-only scene variant (object prints, colours, textures, backdrop, lights); physics is unchanged.

    Fields hold MJCF attribute values verbatim, so "plain" reproduces the original scene byte
    for byte. `objects`: "printed" (bottle and cup wear a textured label for point trackers,
    labels.py) or "plain" (solid colours). `table_texture`: (rgb1, rgb2, texrepeat) of a
    checker texture on the table top, or None for the flat `table_rgba`. `backdrop_rgba`:
    colour of a vertical visual-only curtain behind the robot (x = -0.6 m), or None for none.
    """

    name: str
    table_rgba: str = "0.62 0.48 0.34 1"
    table_texture: tuple | None = None
    floor_rgb: tuple = ("0.35 0.35 0.38", "0.3 0.3 0.33")
    backdrop_rgba: str | None = None
    headlight: tuple = ("0.45 0.45 0.45", "0.5 0.5 0.5", "0.1 0.1 0.1")  # ambient, diffuse, specular
    light: tuple = ("0.5 0 2.0", "0 0 -1", "0.6 0.6 0.6")  # pos (m), dir, diffuse
    objects: str = "printed"

    def __post_init__(self):
        if self.objects not in ("printed", "plain"):
            raise PourEnvError(f"appearance {self.name!r}: objects must be 'printed' or 'plain', got {self.objects!r}")

    def table_attrs(self) -> str:
        return 'material="table"' if self.table_texture else f'rgba="{self.table_rgba}"'

    def assets_xml(self) -> str:
        if not self.table_texture:
            return ""
        rgb1, rgb2, rep = self.table_texture
        return (f'\n    <texture name="table_tex" type="2d" builtin="checker" width="256" height="256" '
                f'rgb1="{rgb1}" rgb2="{rgb2}"/>\n    <material name="table" texture="table_tex" '
                f'texrepeat="{rep}" texuniform="true"/>')

    def backdrop_xml(self) -> str:
        if not self.backdrop_rgba:
            return ""
        return (f'\n    <geom name="backdrop" type="box" size="0.01 2.0 1.2" pos="-0.6 0 0.35" '
                f'rgba="{self.backdrop_rgba}" class="visual"/>')


APPEARANCES: dict[str, Appearance] = {
    "default": Appearance("default"),
    "plain": Appearance("plain", objects="plain"),
    "table_dark": Appearance("table_dark", table_rgba="0.18 0.16 0.15 1"),
    "table_texture": Appearance("table_texture", table_texture=("0.66 0.50 0.33", "0.45 0.31 0.20", "10 12")),
    "background": Appearance("background", backdrop_rgba="0.20 0.45 0.32 1",
                             floor_rgb=("0.62 0.58 0.52", "0.55 0.5 0.45")),
    "lighting": Appearance("lighting", headlight=("0.2 0.2 0.25", "0.25 0.25 0.3", "0.05 0.05 0.05"),
                           light=("1.2 0.9 1.3", "-0.55 -0.45 -0.7", "0.95 0.75 0.5")),
}


def appearance_spec(name: str) -> Appearance:
    """Appearance variant by name (scene.APPEARANCES: 'default' (printed objects), 'plain' (the
    original scene: solid-coloured objects), 'table_dark', 'table_texture', 'background',
    'lighting'; all but 'plain' with printed objects)."""
    return _lookup(APPEARANCES, name, "appearance")


def scene_xml(cup: CupSpec, bottle_body: str, n_grains: int, camera_xml: str, robot_xml: str = "",
              extra_worldbody: str = "", extra: str = "", cup_pos=(0.5, 0.0, 0.0), cup_yaw: float = 0.0,
              robot_defaults: str = "", offscreen=(640, 480), appearance: str = "default",
              cup_slide_armature_kg: float | None = None, bottle: BottleSpec | None = None,
              cone: str = "pyramidal", impratio: float = 1.0, iterations: int = 50) -> str:
    """The full MJCF: physics options, defaults, table, floor, cup, bottle, grains, camera.

    The robot (if any) comes first in the worldbody so that its joints are dofs 0..6.
    `offscreen` = (width, height) of the offscreen buffer: at least the largest rendered
    image; rendering without MSAA or shadows (they dominate the render cost on a CPU).
    `appearance`: a name in APPEARANCES (visual only; "plain" is the original scene). Printed
    objects need MjModel.from_xml_string(xml, scene_assets(cup, bottle, appearance)); `bottle`:
    the spec of the bottle in bottle_body or robot_xml, for its label (None: no bottle label).
    `cone`, `impratio`: MuJoCo's friction cone and impedance ratio (the full task's grasp:
    "elliptic", 10; GRASP_CONE, GRASP_IMPRATIO).
    `cup_slide_armature_kg`: a movable cup (cup_body_xml; it does not touch the table it is
    driven along), None: the static cup. `iterations`: the solver's cap (sim.solver_iterations).
    """
    look = appearance_spec(appearance)
    printed = look.objects == "printed"
    if printed and bottle is not None:
        geom = labels.label_geom_xml("bottle_label")
        if '<body name="bottle"' in bottle_body:
            bottle_body = _add_to_bottle(bottle_body, geom)
        else:
            robot_xml = _add_to_bottle(robot_xml, geom)
    tx, ty = TABLE_CENTER_XY_M
    hx, hy = TABLE_HALF_EXTENT_M
    return f"""
<mujoco model="gym_pour">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP_S}" integrator="implicitfast" cone="{cone}" impratio="{impratio:g}" solver="CG"
          tolerance="1e-6" iterations="{iterations}"/>
  <size memory="64M"/>
  <visual><global offwidth="{offscreen[0]}" offheight="{offscreen[1]}"/><quality shadowsize="0" offsamples="0"/>
    <headlight ambient="{look.headlight[0]}" diffuse="{look.headlight[1]}" specular="{look.headlight[2]}"/></visual>
  <default>
    <geom condim="3" solref="{CONTACT_SOLREF}" solimp="{CONTACT_SOLIMP}" friction="0.6 0.005 0.0001"/>
    <default class="solid"><geom contype="1" conaffinity="1"/></default>
    <default class="grain"><geom type="sphere" size="{GRAIN_RADIUS_M}" mass="{GRAIN_MASS_KG}"
        rgba="0.9 0.78 0.5 1" contype="1" conaffinity="1" friction="0.5 0.005 0.0001"/></default>
    <default class="visual"><geom contype="0" conaffinity="0" group="1"/></default>
    {robot_defaults}
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="{look.floor_rgb[0]}" rgb2="{look.floor_rgb[1]}"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>{look.assets_xml()}{label_assets_xml(cup, bottle) if printed else ""}
  </asset>
  <worldbody>
    <light name="top" pos="{look.light[0]}" dir="{look.light[1]}" diffuse="{look.light[2]}" castshadow="false"/>{look.backdrop_xml()}
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 {FLOOR_Z_M}" material="floor" class="solid"
          condim="6" friction="0.8 0.01 0.01"/>
    <geom name="table" type="box" size="{hx} {hy} {TABLE_THICKNESS_M / 2}" pos="{tx} {ty} {-TABLE_THICKNESS_M / 2}"
          {look.table_attrs()} class="solid"/>
    {camera_xml}
    {robot_xml}
    {cup_body_xml(cup, cup_pos, cup_yaw, slide_armature_kg=cup_slide_armature_kg, printed=printed)}
    {bottle_body}
    {extra_worldbody}
    {grain_bodies_xml(n_grains)}
  </worldbody>
  {extra}{'' if cup_slide_armature_kg is None else '<contact><exclude body1="cup" body2="world"/></contact>'}
</mujoco>
"""


def scene_assets(cup: CupSpec, bottle: BottleSpec | None, appearance: str = "default") -> dict[str, bytes]:
    """The in-memory files of scene_xml's model (MjModel.from_xml_string's assets): the label
    prints (PNG, deterministic per object variant), {} for plain objects."""
    if appearance_spec(appearance).objects == "plain":
        return {}
    out = {"cup_label.png": labels.label_png(cup.rgba, f"cup:{cup.name}", labels.cup_label_tube(cup))}
    if bottle is not None:
        out["bottle_label.png"] = labels.label_png(bottle.rgba, f"bottle:{bottle.name}",
                                                   labels.bottle_label_tube(bottle, BOTTLE_BODY_BOXES))
    return out


def _grain_lattice_layers(spec: BottleSpec, radius_m: float):
    """The start lattice of the grains, bottom layer first: (z, [(x, y), ...]) in the bottle
    frame (m), every layer whose centres stay below the opening (z <= height - radius)."""
    spacing = 2 * radius_m + 0.0012
    r_max = spec.body_inner_radius_m - radius_m - 0.001
    k = int(r_max // spacing) + 1
    layer = [(i * spacing, j * spacing) for i in range(-k, k + 1) for j in range(-k, k + 1)
             if math.hypot(i * spacing, j * spacing) <= r_max]
    z0 = spec.wall_m + radius_m + 0.001
    # upper layers may continue into the shoulder; shrink those layers to the local radius
    layer_idx = 0
    while True:
        z = z0 + layer_idx * spacing
        if z > spec.height_m - radius_m:
            return
        r_here = float(spec.inner_radius_at(z)) - radius_m - 0.001
        yield z, [(x, y) for x, y in layer if math.hypot(x, y) <= r_here]
        layer_idx += 1


def grain_capacity(spec: BottleSpec, radius_m: float = GRAIN_RADIUS_M) -> int:
    """How many grains the start lattice fits in the bottle (original 189, tall 153)."""
    return sum(len(pts) for _, pts in _grain_lattice_layers(spec, radius_m))


def grain_start_positions_bottle(spec: BottleSpec, n: int, rng: np.random.Generator,
                                 radius_m: float = GRAIN_RADIUS_M) -> np.ndarray:
    """(n, 3) grain centres (m) in the bottle frame: a loose jittered lattice filling the
    cylindrical body from the bottom up (they settle under gravity at reset); at most
    grain_capacity(spec) grains fit."""
    pts = []
    for z, layer in _grain_lattice_layers(spec, radius_m):
        pts += [(x, y, z) for x, y in layer]
        if len(pts) >= n:
            break
    if len(pts) < n:
        raise PourEnvError(f"n_grains={n} grains of r={radius_m} m do not fit in bottle {spec.name!r} "
                           f"(at most {grain_capacity(spec, radius_m)}); use fewer grains")
    pts = np.array(pts[:n], dtype=float)
    pts[:, :2] += rng.uniform(-0.0004, 0.0004, size=(n, 2))
    return pts
