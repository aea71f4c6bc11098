"""How many grains have reached the cup, from the depth points of a camera that looks into it.

Beyond the thesis (its 6.2 names the amount poured as what its model ignores). A person pouring
"half a cup" watches the cup fill; so does the closed loop (``policy/amount.py``). The grains in
the cup raise the surface the camera sees inside the rim. The estimate is the volume under that
surface, above the empty cup's floor, in grain volumes, read off a measured calibration n(x):

    n ≈ n(x),   x = V / v_grain,   V = Σ_rings A_ring · mean(h over the ring's pixels),

with ``h`` the height above the floor of each floor pixel's depth point now (the pixels that saw
the empty floor, :func:`cup_floor`; those hidden by the bottle above the rim do not count) and n(x)
a line through (0, 0) and knots measured on gym_pour's human pours (:func:`grains_from_calibration`,
:func:`fit_grains_calibration`, ``benchmarks/bench_cup_content.py``); the older packing form
n = x (φ − k x) is :func:`grains_from_volume`. The rim comes from the cup's cloud, the floor from the
first frame, before anything is poured. Pure numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _checks
from .errors import GeometryError
from .rigid import vertical_axis_xy

#: the empty cup's floor: the points of the first frame inside the rim at most this above their 5 %
#: quantile of heights (wide beside the depth noise, so that the pixels are not chosen by their noise)
FLOOR_BAND_M = 0.012
#: the rings the floor's heights are averaged over (fill_volume)
FILL_RING_WIDTH_M = 0.01
#: points within this of the rim's height or above it are the rim, the bottle's neck dipped into
#: the cup or the stream, not the grains' surface
BELOW_RIM_M = 0.03


@dataclass(frozen=True)
class CupFloor:
    """The empty cup's floor as a fixed camera saw it, world frame, metres: which pixels (a mask
    over the camera's flattened pixels) saw it, its height ``floor_z_m``, its area ``area_m2``
    (the disk through the floor points farthest from the axis), the rim's height ``rim_z_m`` and
    the axis ``centre_xy_m`` (2,)."""

    pixels: np.ndarray
    floor_z_m: float
    area_m2: float
    rim_z_m: float
    centre_xy_m: np.ndarray


def cup_floor(cup_points, empty_depth_points, rim_quantile: float = 0.98, min_pixels: int = 10) -> CupFloor:
    """The cup's floor from its cloud (N >= 3, 3) and the depth points of a frame in which it is
    empty (H*W, 3), one per pixel (NaN where the camera read nothing): the rim's circle is fitted
    to the cloud (:func:`vertical_axis_xy`: a camera sees only the near side), its height is the
    cloud's ``rim_quantile`` of heights; the floor is what the depth points inside that circle
    show up to FLOOR_BAND_M above their lowest heights, and its height is their mean."""
    cloud = _checks.points(cup_points, "cup_points", min_points=3)
    centre, radius = vertical_axis_xy(cloud)
    rim_z = float(np.quantile(cloud[:, 2], rim_quantile))
    pts = _pixel_points(empty_depth_points, "empty_depth_points")
    ok = np.isfinite(pts).all(axis=1)
    r = np.full(len(pts), np.inf)
    r[ok] = np.hypot(pts[ok, 0] - centre[0], pts[ok, 1] - centre[1])
    inside = ok & (r < radius)
    inside[ok] &= pts[ok, 2] < rim_z - BELOW_RIM_M
    if inside.sum() < min_pixels:
        raise GeometryError(f"empty_depth_points: {int(inside.sum())} points inside the cup's rim (centre "
                            f"{np.round(centre, 3).tolist()} m, radius {radius:.3f} m); the camera does not see into "
                            f"the cup")
    lowest = float(np.quantile(pts[inside, 2], 0.05))
    floor = inside.copy()
    floor[inside] = pts[inside, 2] < lowest + FLOOR_BAND_M
    r_floor = float(np.quantile(r[floor], 0.98))
    return CupFloor(pixels=floor, floor_z_m=float(pts[floor, 2].mean()), area_m2=math.pi * r_floor ** 2,
                    rim_z_m=rim_z, centre_xy_m=centre)


def fill_volume(depth_points, floor: CupFloor, ring_width_m: float = FILL_RING_WIDTH_M, min_pixels: int = 10) -> tuple[float, int]:
    """The volume (m³) under the surface the floor's pixels see now (depth points (H*W, 3), one
    per pixel of the same camera), above the floor, and how many pixels it is over.

    The floor is cut into rings ``ring_width_m`` wide about the axis; each ring's volume is its
    area times the mean height of its pixels. The camera's view past the rim hides a strip of the
    floor along the near wall, where the first grains gather; the ring's other sides stand for it.
    A ring with no pixel left takes its inner neighbour's height. Pixels that read nothing or see
    something near the rim or above it (the bottle, the stream) do not count; NaN with fewer than
    ``min_pixels`` left (the cup is hidden). Heights are not clipped at the floor: the depth noise
    averages out."""
    pts = _pixel_points(depth_points, "depth_points")
    if len(pts) != len(floor.pixels):
        raise GeometryError(f"depth_points: {len(pts)} pixels, the floor was seen with {len(floor.pixels)}; "
                            f"use the same camera")
    p = pts[floor.pixels]
    p = p[np.isfinite(p).all(axis=1) & (p[:, 2] < floor.rim_z_m - BELOW_RIM_M)]
    if len(p) < min_pixels:
        return float("nan"), len(p)
    r_max = math.sqrt(floor.area_m2 / math.pi)
    edges = np.linspace(0.0, r_max, max(1, int(math.ceil(r_max / ring_width_m))) + 1)
    r = np.hypot(p[:, 0] - floor.centre_xy_m[0], p[:, 1] - floor.centre_xy_m[1])
    ring = np.clip(np.searchsorted(edges, r, side="right") - 1, 0, len(edges) - 2)
    h = p[:, 2] - floor.floor_z_m
    volume, last = 0.0, float(h.mean())
    for i in range(len(edges) - 1):
        here = h[ring == i]
        last = float(here.mean()) if len(here) else last
        volume += math.pi * (edges[i + 1] ** 2 - edges[i] ** 2) * last
    return volume, len(p)


def grains_from_volume(volume_m3: float, grain_radius_m: float, packing: float, packing_slope: float = 0.0) -> float:
    """Grains under a seen surface enclosing ``volume_m3``: with x = V / v_grain grain volumes,
    n = x (φ − k x), φ = ``packing`` (grains per grain volume of a thin layer, in (0, 1.5]) changing
    by −k = −``packing_slope`` per grain volume (k < 0: a deeper pile's surface stands for more of
    its grains, a thin layer's hides more). Both are measured (``benchmarks/bench_cup_content.py``)."""
    if not (math.isfinite(grain_radius_m) and grain_radius_m > 0):
        raise GeometryError(f"grain_radius_m: expected a positive radius in metres, got {grain_radius_m!r}")
    if not (math.isfinite(packing) and 0 < packing <= 1.5):
        raise GeometryError(f"packing: expected a fraction in (0, 1.5], got {packing!r}")
    if not math.isfinite(packing_slope):
        raise GeometryError(f"packing_slope: expected a finite number (per grain volume), got {packing_slope!r}")
    x = volume_m3 / (4.0 / 3.0 * math.pi * grain_radius_m ** 3)
    return x * (packing - packing_slope * x)


def grains_from_calibration(volume_m3: float, grain_radius_m: float, grain_volumes, grains) -> float:
    """Grains under a seen surface enclosing ``volume_m3``, read off a measured calibration: the line
    through (0, 0) and the knots (``grain_volumes`` x = V / v_grain, strictly increasing, ``grains``
    n, non-decreasing), straight on past the last knot along its last piece. The grains per grain volume
    under the surface change as the heap grows and changes shape: measured, not modelled
    (``benchmarks/bench_cup_content.py``)."""
    if not (math.isfinite(grain_radius_m) and grain_radius_m > 0):
        raise GeometryError(f"grain_radius_m: expected a positive radius in metres, got {grain_radius_m!r}")
    xs = np.concatenate([[0.0], np.asarray(grain_volumes, dtype=np.float64).reshape(-1)])
    ns = np.concatenate([[0.0], np.asarray(grains, dtype=np.float64).reshape(-1)])
    if len(xs) != len(ns) or len(xs) < 2 or not (np.isfinite(xs).all() and np.isfinite(ns).all()):
        raise GeometryError(f"calibration: expected as many finite grain counts as grain volumes (at least one knot), got "
                            f"{len(xs) - 1} grain volumes and {len(ns) - 1} grain counts")
    if (np.diff(xs) <= 0).any() or (np.diff(ns) < 0).any():
        raise GeometryError(f"calibration: expected grain volumes rising from above 0 and grain counts that never fall, got "
                            f"{xs[1:].tolist()} and {ns[1:].tolist()}")
    x = volume_m3 / (4.0 / 3.0 * math.pi * grain_radius_m ** 3)
    j = int(np.clip(np.searchsorted(xs, x, side="right") - 1, 0, len(xs) - 2))
    return float(ns[j] + (x - xs[j]) * (ns[j + 1] - ns[j]) / (xs[j + 1] - xs[j]))


def fit_grains_calibration(grain_volumes, grains, knots) -> list[float]:
    """The grains at ``knots`` (grain volumes, rising) of the calibration (:func:`grains_from_calibration`)
    that fits the grain counts ``grains`` (N,) seen over ``grain_volumes`` (N,) (x = V / v_grain), least
    squares on the error relative to each count (at least 5 grains); made never to fall."""
    x, n = np.asarray(grain_volumes, dtype=np.float64).reshape(-1), np.asarray(grains, dtype=np.float64).reshape(-1)
    edges = np.concatenate([[0.0], np.asarray(knots, dtype=np.float64).reshape(-1)])
    if len(x) != len(n) or len(x) < len(edges) - 1 or (np.diff(edges) <= 0).any():
        raise GeometryError(f"fit_grains_calibration: expected as many counts as volumes, at least one per knot, and knots "
                            f"rising from above 0; got {len(x)} volumes, {len(n)} counts, knots {edges[1:].tolist()}")
    j = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    t = (x - edges[j]) / (edges[j + 1] - edges[j])
    basis = np.zeros((len(x), len(edges) - 1))  # n(x) = basis @ grains at the knots: the two knots about each x
    basis[np.arange(len(x)), j] += t
    inner = j > 0
    basis[np.arange(len(x))[inner], j[inner] - 1] += 1.0 - t[inner]
    weight = 1.0 / np.maximum(n, 5.0)
    fitted, *_ = np.linalg.lstsq(basis * weight[:, None], n * weight, rcond=None)
    return np.maximum.accumulate(np.maximum(fitted, 0.0)).tolist()


def _pixel_points(points, name: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise GeometryError(f"{name}: expected (H*W, 3) points (metres), one per pixel, got shape {p.shape}")
    return p
