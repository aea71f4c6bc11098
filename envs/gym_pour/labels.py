"""Printed labels of the bottle and the cups (visual only, scene.Appearance.objects = "printed"):
a thin closed tube mesh around an object's wall (MJCF inline <mesh> with texture coordinates)
and its print, a deterministic random pattern of blobs, rectangles and bars on the object's
colour, given to MuJoCo as in-memory PNG bytes (MjModel.from_xml_string(xml, assets)).

The print has 2-D structure (corners) at 1-2 cm so that a point tracker (Lucas-Kanade) can
follow the objects in the front camera's images (about 3.5 mm per pixel at 320 x 240).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import struct
import zlib

import numpy as np

LABEL_THICKNESS_M = 0.0008
LABEL_CLEARANCE_M = 0.0002  # gap between the wall boxes' outer corners and the label's inner surface
N_SEGMENTS = 64  # facets around
TEXTURE_WIDTH_PX = 256  # around the object; the height follows the band's aspect (square texels)
FEATURE_HALF_SIZE_M = (0.004, 0.010)  # blobs and rectangles: 0.8-2 cm across
PRINT_COVERAGE = 0.9  # summed shape area / band area (about 60 % of the band covered)
# candidate print colours (dark, light, blue, orange); those with too little luminance contrast
# to the object's colour are skipped
PRINT_COLOURS = ((0.08, 0.08, 0.10), (0.97, 0.96, 0.92), (0.10, 0.25, 0.75), (0.95, 0.55, 0.10))
MIN_LUMINANCE_CONTRAST = 0.25


@dataclasses.dataclass(frozen=True)
class Tube:
    """A (conical) label tube in the object frame: inner radius r0_m at height z0_m to r1_m at z1_m
    (m, the flats between the facets' vertices; the vertices lie 1/cos(pi/N_SEGMENTS) further out)."""

    z0_m: float
    z1_m: float
    r0_m: float
    r1_m: float
    thickness_m: float = LABEL_THICKNESS_M

    @property
    def circumference_m(self) -> float:
        return 2 * math.pi * (max(self.r0_m, self.r1_m) + self.thickness_m)

    def mesh_arrays(self, n: int = N_SEGMENTS):
        """(vertex (V, 3) m, normal (V, 3), texcoord (V, 2), face (F, 3) int): outer and inner
        surface and the two end rings, each with its own vertices (sharp edges); the seam column
        is duplicated so that u runs 0..1 around; faces counter-clockwise seen from outside."""
        u = np.arange(n + 1) / n
        th = 2 * math.pi * u
        c, s = np.cos(th), np.sin(th)
        k = 1 / math.cos(math.pi / n)
        h = self.z1_m - self.z0_m
        slope = (self.r1_m - self.r0_m) / h
        nrm = np.hypot(1.0, slope)
        verts, norms, uvs, faces = [], [], [], []

        def ring(r, z, normal, v):
            verts.append(np.stack([k * r * c, k * r * s, np.full(n + 1, z)], 1))
            norms.append(normal)
            uvs.append(np.stack([u, np.full(n + 1, v)], 1))
            return (len(verts) - 1) * (n + 1)

        def quads(a, b, flip):  # rows a (from) and b (to), columns j, j + 1
            j = np.arange(n)
            t1 = np.stack([a + j, a + j + 1, b + j + 1], 1)
            t2 = np.stack([a + j, b + j + 1, b + j], 1)
            faces.extend([t1[:, [0, 2, 1]], t2[:, [0, 2, 1]]] if flip else [t1, t2])

        out = np.stack([c / nrm, s / nrm, np.full(n + 1, -slope / nrm)], 1)
        up, down = np.tile([0.0, 0.0, 1.0], (n + 1, 1)), np.tile([0.0, 0.0, -1.0], (n + 1, 1))
        r0o, r1o = self.r0_m + self.thickness_m, self.r1_m + self.thickness_m
        quads(ring(r0o, self.z0_m, out, 0.0), ring(r1o, self.z1_m, out, 1.0), False)  # outer
        quads(ring(self.r0_m, self.z0_m, -out, 0.0), ring(self.r1_m, self.z1_m, -out, 1.0), True)  # inner
        quads(ring(r1o, self.z1_m, up, 1.0), ring(self.r1_m, self.z1_m, up, 1.0), False)  # top ring
        quads(ring(r0o, self.z0_m, down, 0.0), ring(self.r0_m, self.z0_m, down, 0.0), True)  # bottom ring
        return np.concatenate(verts), np.concatenate(norms), np.concatenate(uvs), np.concatenate(faces)


def ring_half_width_m(r0: float, r1: float, wall: float, n: int) -> float:
    """Half width (m) of the boxes of scene.ring_wall_geoms (a ring of n, inner radii r0, r1, m)."""
    return (max(r0, r1) + wall) * math.tan(math.pi / n) * 1.08


def ring_corner_radius_m(r0: float, r1: float, z0: float, z1: float, wall: float, n: int, z_m: float) -> float:
    """Largest distance (m) from the axis of the scene.ring_wall_geoms boxes at height z_m (away
    from the boxes' ends): their outer long edges."""
    beta = math.atan2(r0 - r1, z1 - z0)
    r_inner = r0 + (r1 - r0) * (z_m - z0) / (z1 - z0)
    return math.hypot(r_inner + wall / math.cos(beta), ring_half_width_m(r0, r1, wall, n))


CUP_LABEL_BAND = (0.08, 0.92)  # a cup's label: this fraction of its wall's height above the base plate


def cup_label_tube(spec) -> Tube:
    """The label band of a scene.CupSpec (cup frame), clear of its wall boxes; open at the rim,
    conical if the cup is."""
    h = spec.height_m - spec.wall_m
    z0, z1 = (spec.wall_m + f * h for f in CUP_LABEL_BAND)
    r0, r1 = (ring_corner_radius_m(spec.inner_radius_bottom_m, spec.inner_radius_rim_m, spec.wall_m, spec.height_m,
                                   spec.wall_m, spec.n_wall_boxes, z) + LABEL_CLEARANCE_M for z in (z0, z1))
    return Tube(z0, z1, r0, r1)


def bottle_label_tube(spec, n_boxes: int) -> Tube:
    """The label band of a scene.BottleSpec (bottle frame; its body a ring of n_boxes): the straight
    body from 10 % of its height to one wall below the shoulder (whose boxes reach out below
    shoulder_start_m), clear of the wall boxes."""
    r = spec.body_inner_radius_m
    z0, z1 = 0.1 * spec.shoulder_start_m, spec.shoulder_start_m - spec.wall_m
    rc = ring_corner_radius_m(r, r, spec.wall_m, spec.shoulder_start_m, spec.wall_m, n_boxes, z0) + LABEL_CLEARANCE_M
    return Tube(z0, z1, rc, rc)


def _fmt(a) -> str:
    return " ".join(f"{x:.6g}" for x in np.ravel(a))


def label_assets_xml(name: str, tube: Tube) -> str:
    """The <texture> (file `name`.png, from label_png), <material> and <mesh> of a label, all named `name`."""
    v, nrm, uv, f = tube.mesh_arrays()
    return (f'\n    <texture name="{name}" type="2d" file="{name}.png"/>'
            f'\n    <material name="{name}" texture="{name}"/>'
            f'\n    <mesh name="{name}" vertex="{_fmt(v)}" normal="{_fmt(nrm)}" texcoord="{_fmt(uv)}" '
            f'face="{" ".join(map(str, f.ravel()))}"/>')


def label_geom_xml(name: str) -> str:
    """The label's geom: visual only (class "visual": no contacts) and massless, so that it
    leaves the body's mass and inertia exactly as they are."""
    return f'<geom name="{name}" type="mesh" mesh="{name}" material="{name}" class="visual" mass="0"/>'


def _luminance(rgb) -> float:
    return 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]


def print_colours(rgba) -> list[tuple]:
    """The print's colours for an object of colour rgba: PRINT_COLOURS with enough contrast, at most 3."""
    base = _luminance(rgba)
    return [c for c in PRINT_COLOURS if abs(_luminance(c) - base) >= MIN_LUMINANCE_CONTRAST][:3]


@functools.lru_cache(maxsize=32)
def print_texture(rgba: tuple, seed_name: str, circumference_m: float, height_m: float) -> np.ndarray:
    """(H, W, 3) uint8 print of a band circumference_m x height_m (m): the object's colour rgba
    with random ellipses and rectangles (0.8-2 cm) and bars (1.4-3.6 x 0.4-0.9 cm) in print_colours(rgba); W =
    TEXTURE_WIDTH_PX around (the pattern wraps without a seam), H for square texels. The
    random generator is seeded from seed_name, so the same name always gives the same pixels."""
    w = TEXTURE_WIDTH_PX
    h = max(16, int(round(w * height_m / circumference_m)))
    du, dv = circumference_m / w, height_m / h
    x = (np.arange(w) + 0.5) * du
    y = (np.arange(h)[:, None] + 0.5) * dv
    img = np.empty((h, w, 3), dtype=float)
    img[:] = rgba[:3]
    colours = print_colours(rgba)
    rng = np.random.default_rng(zlib.crc32(seed_name.encode()))
    lo, hi = FEATURE_HALF_SIZE_M
    n_shapes = int(PRINT_COVERAGE * circumference_m * height_m / (math.pi * ((lo + hi) / 2) ** 2))
    for _ in range(n_shapes):
        kind = rng.integers(3)
        cx, cy = rng.uniform(0, circumference_m), rng.uniform(-lo, height_m + lo)
        ang = rng.uniform(0, math.pi)
        a, b = rng.uniform(lo, hi, 2)
        if kind == 2:  # bar: long and narrow
            a, b = 1.8 * max(a, b), 0.45 * min(a, b)
        colour = colours[rng.integers(len(colours))]
        rows = slice(max(0, int((cy - a - b) / dv)), max(0, int((cy + a + b) / dv) + 2))  # the rows it can reach
        dx = (x - cx + circumference_m / 2) % circumference_m - circumference_m / 2  # wraps around
        dy = y[rows] - cy
        p, q = dx * math.cos(ang) + dy * math.sin(ang), -dx * math.sin(ang) + dy * math.cos(ang)
        inside = (p / a) ** 2 + (q / b) ** 2 <= 1 if kind == 0 else (np.abs(p) <= a) & (np.abs(q) <= b)
        img[rows][inside] = colour
    out = np.round(img * 255).astype(np.uint8)
    out.setflags(write=False)  # cached: shared by every caller
    return out


def png_bytes(img: np.ndarray) -> bytes:
    """A (H, W, 3) uint8 image as PNG file bytes (8-bit RGB, no filter)."""
    h, w, _ = img.shape
    raw = b"".join(b"\x00" + row.tobytes() for row in np.ascontiguousarray(img, dtype=np.uint8))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def label_png(rgba: tuple, seed_name: str, tube: Tube) -> bytes:
    """PNG bytes of the print of `tube` (print_texture)."""
    return png_bytes(print_texture(tuple(rgba), seed_name, tube.circumference_m, tube.z1_m - tube.z0_m))
