"""Track preprocessing of thesis 4.2.1 and 4.3.1: clean -> smooth -> resample -> order -> frame.

All tracks are (T, N, 3) arrays in metres: T timesteps, N particles, x/y/z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.signal import savgol_filter

from . import _checks
from .errors import GeometryError
from .rigid import kabsch_umeyama, vertical_axis_xy

#: Thesis 4.3.1: points farther than this from the cloud mean are outliers (metres).
MAX_DISTANCE_FROM_MEAN_M = 0.20
#: Thesis 4.2.1: median-distance outliers beyond this many standard deviations.
OUTLIER_SIGMA = 3.0


@dataclass(frozen=True)
class CleanedTracks:
    """Result of :func:`clean_tracks`.

    ``tracks`` keeps the particles listed in ``kept`` (indices into the input's N axis);
    ``dropped`` says, per reason, which input particles were removed.
    """

    tracks: np.ndarray
    kept: np.ndarray
    dropped: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def num_dropped(self) -> int:
        return sum(len(v) for v in self.dropped.values())


def clean_tracks(
    tracks,
    valid=None,
    *,
    depth=None,
    sigma: float = OUTLIER_SIGMA,
    max_distance_m: float = MAX_DISTANCE_FROM_MEAN_M,
    min_points: int = 3,
) -> CleanedTracks:
    """Drop whole particle trajectories that are invalid or outliers (thesis 4.2.1, 4.3.1).

    A particle (one column of the N axis) is dropped, in this order, when:

    1. ``invalid_depth``: any frame is NaN/inf, is marked False in ``valid`` (T, N), or has
       ``depth`` (T, N) equal to 0, NaN or inf (the thesis discards such trajectories);
    2. ``median_outlier``: its median-over-time distance to the per-frame median of the
       cloud exceeds the mean of those distances by more than ``sigma`` standard deviations;
    3. ``far_from_mean``: in any frame it lies more than ``max_distance_m`` (20 cm) from the
       mean of the remaining cloud; applied farthest first (particles beyond half the worst
       distance go, the mean is recomputed) so a few far outliers cannot drag the mean away.

    Whole trajectories are dropped, never single frames, so the result is still a
    consistent (T, N_kept, 3) track. Raises :class:`GeometryError` if fewer than
    ``min_points`` particles survive.
    """
    arr = _checks.gappy_track(tracks)
    n_frames, n_points, _ = arr.shape

    bad = ~np.all(np.isfinite(arr), axis=-1)  # (T, N)
    if valid is not None:
        valid = np.asarray(valid)
        if valid.shape != (n_frames, n_points):
            raise GeometryError(f"valid: expected shape {(n_frames, n_points)} to match tracks, got {valid.shape}")
        bad |= ~valid.astype(bool)
    if depth is not None:
        depth = np.asarray(depth, dtype=np.float64)
        if depth.shape != (n_frames, n_points):
            raise GeometryError(f"depth: expected shape {(n_frames, n_points)} to match tracks, got {depth.shape}")
        bad |= ~np.isfinite(depth) | (depth == 0.0)

    dropped: dict[str, np.ndarray] = {}
    keep = ~bad.any(axis=0)
    dropped["invalid_depth"] = np.flatnonzero(~keep)

    def _require(count: int, stage: str) -> None:
        if count < min_points:
            raise GeometryError(
                f"tracks: only {count} of {n_points} particles survive {stage} (need >= {min_points}); "
                "the object is barely visible or the validity mask is wrong"
            )

    _require(int(keep.sum()), "the invalid-depth filter")

    idx = np.flatnonzero(keep)
    sub = arr[:, idx]
    median = np.median(sub, axis=1, keepdims=True)  # (T, 1, 3)
    r = np.median(np.linalg.norm(sub - median, axis=-1), axis=0)  # (N_kept,)
    std = float(r.std())
    outlier = r > r.mean() + sigma * std if std > 0 else np.zeros_like(r, dtype=bool)
    dropped["median_outlier"] = idx[outlier]
    idx = idx[~outlier]
    _require(len(idx), "the median-distance outlier filter")

    # Farthest first: a few far outliers must not drag the mean and condemn the whole cloud.
    far_ids = []
    while len(idx) >= min_points:
        sub = arr[:, idx]
        worst = np.linalg.norm(sub - sub.mean(axis=1, keepdims=True), axis=-1).max(axis=0)  # (N,)
        top = float(worst.max())
        if not np.isfinite(top):  # finite coordinates whose distances overflow (|x| ~ 1e154 and more)
            raise GeometryError(f"tracks: coordinates too large to measure (distance {top}); expected metres")
        if top <= max_distance_m:
            break
        far = worst > max(max_distance_m, 0.5 * top)  # holds for the farthest, as top > 0
        far_ids.extend(idx[far].tolist())
        idx = idx[~far]
    dropped["far_from_mean"] = np.array(sorted(far_ids), dtype=np.int64)
    _require(len(idx), "the 20 cm distance-from-mean filter")

    return CleanedTracks(tracks=arr[:, idx].copy(), kept=idx, dropped=dropped)


#: fill_rigid_gaps: a frame's motion needs this many particles measured in it and in the reference frame
MIN_MOTION_POINTS = 6
#: fill_rigid_gaps: a particle is completed only if it was measured in at least this share of the frames
MIN_MEASURED_SHARE = 0.25


def fill_rigid_gaps(tracks, valid, *, min_points: int = MIN_MOTION_POINTS,
                    min_measured_share: float = MIN_MEASURED_SHARE,
                    seen_first: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Complete a rigid object's unmeasured readings from the motion of its measured particles.

    A tracker that reads pixels loses a particle while it is occluded or turned away; the
    thesis' SpatialTracker reports such particles through its rigidity prior. Here: from the
    reference frame (the one with the most valid readings) outwards, each frame's rigid motion
    is fitted by :func:`kabsch_umeyama` to the particles already placed on the object and valid
    in it, and the particles first seen there are placed through it; a particle's place is then
    the mean of its valid readings carried back by those motions, and its missing readings are
    that place carried forward. Frames with fewer than ``min_points`` placed particles and
    particles measured in fewer than ``min_measured_share`` of the frames stay invalid, so
    :func:`clean_tracks` drops them as before. Valid readings are never changed. With
    ``seen_first``, only particles measured in the first frame are completed (the others still
    carry the motion): a sample's starting cloud is then what the camera saw.

    ``tracks`` (T, N, 3) metres, ``valid`` (T, N) bool. Returns (tracks, valid) completed.
    """
    arr = _checks.gappy_track(tracks)
    ok = np.asarray(valid, dtype=bool)
    if ok.shape != arr.shape[:2]:
        raise GeometryError(f"valid: expected shape {arr.shape[:2]} to match tracks, got {ok.shape}")
    ok = ok & np.isfinite(arr).all(axis=-1)
    n_frames, n_points = ok.shape
    ref = int(np.argmax(ok.sum(axis=1)))
    motions = np.full((n_frames, 4, 4), np.nan)
    motions[ref] = np.eye(4)
    place = np.where(ok[ref][:, None], arr[ref], np.nan)  # each particle's place in the reference frame
    # outwards from the reference frame: a frame's motion from the particles already placed, then
    # the particles first measured there are placed through it (a 120° pour shares no particle
    # between its upright and its inverted frames, but every two neighbouring frames share many)
    for t in sorted(range(n_frames), key=lambda k: (abs(k - ref), k)):
        if t == ref:
            continue
        shared = ok[t] & np.isfinite(place).all(axis=1)
        if shared.sum() < min_points or _checks.spread_rank(place[shared]) < 2:
            continue
        R, tr = kabsch_umeyama(place[shared], arr[t, shared])
        motions[t] = np.eye(4)
        motions[t, :3, :3], motions[t, :3, 3] = R, tr
        new = ok[t] & ~np.isfinite(place).all(axis=1)
        place[new] = (arr[t, new] - tr) @ R
    known = np.isfinite(motions).all(axis=(1, 2))
    out, out_valid = arr.copy(), ok.copy()
    # each place refined to the mean of its valid readings carried back to the reference frame
    inv = np.linalg.inv(motions[known])
    back = np.einsum("tij,tnj->tni", inv[:, :3, :3], np.nan_to_num(arr[known])) + inv[:, None, :3, 3]
    measured = ok[known]
    counts = measured.sum(axis=0)
    place = np.where(counts[:, None] > 0, np.where(measured[..., None], back, 0.0).sum(axis=0)
                     / np.maximum(counts, 1)[:, None], np.nan)
    eligible = ok.sum(axis=0) >= max(1, math.ceil(min_measured_share * n_frames))
    if seen_first:
        eligible &= ok[0]
        out_valid &= ok[0][None, :]
    fill = ~ok & known[:, None] & eligible[None, :] & np.isfinite(place).all(axis=1)[None, :]
    carried = np.einsum("tij,nj->tni", np.nan_to_num(motions[:, :3, :3]), np.nan_to_num(place)) + np.nan_to_num(
        motions[:, None, :3, 3])
    out[fill] = carried[fill]
    out_valid |= fill
    return out, out_valid


def savgol_smooth(tracks, window: int = 5, order: int = 2) -> np.ndarray:
    """Savitzky-Golay filter along time, per particle and coordinate (thesis 4.3.1: 5, 2)."""
    arr = _checks.track(tracks, "tracks")
    window = _checks.positive_int(window, "window")
    if window % 2 == 0 or order >= window:
        raise GeometryError(f"savgol: window must be odd and > order; got window={window}, order={order}")
    if arr.shape[0] < window:
        raise GeometryError(
            f"tracks: {arr.shape[0]} timesteps is shorter than the smoothing window {window}; "
            "use a shorter window or a longer recording"
        )
    return savgol_filter(arr, window_length=window, polyorder=order, axis=0, mode="interp")


def resample_time(tracks, T: int) -> np.ndarray:
    """Resample to ``T`` timesteps (thesis 4.3.1).

    Longer sequences: linear interpolation at ``T`` evenly spaced frames (first and last frame
    kept exactly). Shorter: the final frame is repeated until the length is ``T``.
    """
    arr = _checks.track(tracks, "tracks")
    T = _checks.positive_int(T, "T")
    if T < 2:
        raise GeometryError(f"T: a resampled trajectory needs at least 2 timesteps (first and last), got {T}")
    n = arr.shape[0]
    if n == T:
        return arr.copy()
    if n < T:
        return np.concatenate([arr, np.repeat(arr[-1:], T - n, axis=0)], axis=0)
    s = np.linspace(0.0, n - 1, T)
    lo = np.floor(s).astype(int)
    hi = np.minimum(lo + 1, n - 1)
    w = (s - lo)[:, None, None]
    out = (1.0 - w) * arr[lo] + w * arr[hi]
    out[-1] = arr[-1]
    return out


def resample_points(tracks, N: int, rng) -> np.ndarray:
    """Resample to ``N`` particles (thesis 4.3.1).

    More than ``N``: keep ``N`` indices evenly spaced over the whole particle array (the
    thesis' "uniformly sampling indices over the full range"). Fewer: append synthetic
    particles, each the mean of 3 distinct randomly chosen particles, computed at every
    timestep (the same 3 particles throughout, so a synthetic particle moves rigidly
    with the object; inside the hull for convex objects). Needs at least 3 particles.
    """
    arr = _checks.track(tracks, "tracks")
    N = _checks.positive_int(N, "N")
    n = arr.shape[1]
    if n == N:
        return arr.copy()
    if n > N:
        idx = np.round(np.linspace(0, n - 1, N)).astype(int)
        return arr[:, idx].copy()
    if n < 3:
        raise GeometryError(f"tracks: {n} particles; synthesising points needs at least 3")
    rng = _checks.generator(rng)
    triples = np.stack([rng.choice(n, size=3, replace=False) for _ in range(N - n)])  # (N-n, 3)
    synthetic = arr[:, triples].mean(axis=2)  # (T, N-n, 3)
    return np.concatenate([arr, synthetic], axis=1)


def grid_order(points, *, axes: tuple[int, int] = (0, 1), y_down: bool = True) -> np.ndarray:
    """Grid ordering of thesis 4.3.1: a permutation of the N indices, row-major over xy cells.

    The bounding box of the cloud's x/y coordinates is split into a ceil(sqrt N) x ceil(sqrt N)
    grid. Cells are visited row by row, top to bottom, and left to right inside a row; each
    visited cell names its point. "Top" is the smallest y when ``y_down`` (camera frame: x
    right, y down, as in the thesis, where the tracks are in the camera frame) and the
    largest y otherwise.

    The thesis picks, per cell, "a point closest to its centre" and is silent on empty cells,
    crowded cells and ties. Here every point gets exactly one cell through the optimal
    assignment (Hungarian method) of points to cell centres that minimises the total squared
    distance, measured in cell units so tall and wide clouds get the same grid. Points are
    then listed in the visiting order of their cells; cells without a point are skipped.
    The result is always a permutation of ``range(N)``; it does not depend on the input
    order (points are sorted lexicographically before the assignment, which settles ties).

    ``axes`` picks the coordinates that play image x (right) and y: (0, 1) for the camera
    frame; (0, 2) with ``y_down=False`` for a z-up world frame seen from the front.
    Apply it to the first frame and carry it through the track: ``track[:, order]``.
    """
    pts = _checks.points(points, "points")
    n = len(pts)
    g = math.ceil(math.sqrt(n))
    if len(axes) != 2 or len(set(axes)) != 2 or not all(a in (0, 1, 2) for a in axes):
        raise GeometryError(f"axes: expected two different coordinates out of 0, 1, 2; got {axes!r}")
    xy = pts[:, list(axes)].copy()
    if not y_down:
        xy[:, 1] = -xy[:, 1]
    lo = xy.min(axis=0)
    span = xy.max(axis=0) - lo
    span[span <= 1e-12] = 1.0  # a flat extent: all points share one column or row
    uv = (xy - lo) / span * g  # cell units, in [0, g]
    # Sort first so ties resolve the same way whatever the input order.
    presort = np.lexsort((pts[:, 2], pts[:, 1], pts[:, 0], xy[:, 0], xy[:, 1]))
    rows, cols = np.meshgrid(np.arange(g), np.arange(g), indexing="ij")
    centres = np.stack([cols.ravel() + 0.5, rows.ravel() + 0.5], axis=1)  # (g*g, 2), row-major
    cost = ((uv[presort, None, :] - centres[None, :, :]) ** 2).sum(-1)  # (n, g*g)
    point_rows, cell_cols = linear_sum_assignment(cost)
    order = presort[point_rows[np.argsort(cell_cols)]]
    return order.astype(np.int64)


#: The grid-order image plane of every prepared sample: a camera facing the robot sees world y
#: to its right and z up (docs/geometry.md), so clouds are ordered on (y, z), z up.
ORDER_AXES = (1, 2)
ORDER_Y_DOWN = False


def order_cloud(points) -> np.ndarray:
    """Indices that grid-order a world-frame cloud (N, 3) the way every prepared sample is
    ordered (:func:`grid_order` on world (y, z), z up)."""
    return grid_order(points, axes=ORDER_AXES, y_down=ORDER_Y_DOWN)


def prepare_cloud(points, N: int, rng, *, ordered: bool = True) -> np.ndarray:
    """One cloud (n >= 1, 3) → the model's (N, 3) input (thesis 4.3.1): resampled to N points
    (:func:`resample_points`) and, unless ``ordered`` is False (the random-order ablation),
    grid-ordered (:func:`order_cloud`). Training samples and inference observations both
    pass through here."""
    cloud = resample_points(np.asarray(points, dtype=np.float64)[None], N, rng)[0]
    return cloud[order_cloud(cloud)] if ordered else cloud


#: How the cup frame's origin is read from the cup's cloud: ``"mean"`` the cloud's centroid (thesis
#: 4.3.1); ``"axis"`` the cup's vertical symmetry axis (:func:`~lerobot_particle.geometry.vertical_axis_xy`,
#: a circle fit) at the cloud's mean height. A camera sees the near half of the cup, so its centroid
#: lies off the axis toward the camera (in gym_pour 0.9 cm along the pour and 1.5 cm across it, RMS,
#: against 0.2 / 0.3 cm for the circle fit: ``docs/results/cup_centre_error.json``, written by
#: ``benchmarks/cup_centre_error.py``), by an amount that changes with where the cup stands.
CUP_CENTRES = ("mean", "axis")


def cup_centre(cup_points, method: str = "mean") -> np.ndarray:
    """The cup frame's origin (3,) in the cloud's frame (metres), as :data:`CUP_CENTRES` says."""
    pts = _checks.points(cup_points, "cup_points")
    centre = pts.mean(axis=0)
    if method == "mean":
        return centre
    if method != "axis":
        raise GeometryError(f"cup centre method {method!r}: expected one of {CUP_CENTRES}")
    axis_xy, radius = vertical_axis_xy(pts)
    spread = float(np.linalg.norm(pts[:, :2] - centre[:2], axis=1).max())
    if not radius <= 4.0 * max(spread, 1e-6):
        # the cloud's horizontal footprint is nearly straight: the circle through it is not the cup's
        raise GeometryError(f"cup_points: the circle fitted to the cup's horizontal projection has radius {radius:.3f} m "
                            f"for a cloud {spread:.3f} m across; the cloud does not show a round cup's wall. "
                            f"Use the centroid (cup_centre='mean') for such a target")
    return np.array([axis_xy[0], axis_xy[1], centre[2]])


def to_cup_frame(points, cup_points, centre: str = "mean") -> tuple[np.ndarray, np.ndarray]:
    """Translate into the cup-centred frame of thesis 4.3.1: origin at :func:`cup_centre` of
    ``cup_points`` (the thesis: the cloud's mean; ``centre="axis"``: the cup's symmetry axis).

    ``points`` may be a cloud (N, 3) or a track (T, N, 3); ``cup_points`` is the cup's
    cloud (N_c, 3) at t = 0. Returns ``(points - origin, origin)``; add ``origin`` back
    to return to the original frame.
    """
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim not in (2, 3):
        raise GeometryError(f"points: expected (N, 3) or (T, N, 3), got shape {arr.shape}")
    arr = _checks.as_array(arr, "points", ndim=arr.ndim)
    origin = cup_centre(cup_points, centre)
    return arr - origin, origin


@dataclass(frozen=True)
class NormalizationBounds:
    """Per-coordinate bounds (metres) mapped to [-1, 1] by :func:`normalize`."""

    low: np.ndarray
    high: np.ndarray

    @classmethod
    def fit(cls, *arrays, margin: float = 0.0) -> NormalizationBounds:
        """Bounds covering every (..., 3) array given, widened by ``margin`` of the span per side."""
        if not arrays:
            raise GeometryError("NormalizationBounds.fit: give at least one array")
        flat = np.concatenate([_checks.as_array(a, "array", ndim=np.ndim(a)).reshape(-1, 3) for a in arrays])
        low, high = flat.min(axis=0), flat.max(axis=0)
        span = np.maximum(high - low, 1e-6)
        return cls(low=low - margin * span, high=high + margin * span)

    def __post_init__(self):
        low = np.asarray(self.low, dtype=np.float64)
        high = np.asarray(self.high, dtype=np.float64)
        if low.shape != (3,) or high.shape != (3,):
            raise GeometryError(f"bounds: low and high must have shape (3,), got {low.shape} and {high.shape}")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise GeometryError(f"bounds: need finite low < high per axis, got low={low}, high={high}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)


def normalize(x, bounds: NormalizationBounds) -> np.ndarray:
    """Map metres to [-1, 1] per coordinate: 2 (x - low) / (high - low) - 1 (thesis 4.3.1)."""
    arr = _checks.as_array(x, "x", ndim=np.ndim(x))
    return 2.0 * (arr - bounds.low) / (bounds.high - bounds.low) - 1.0


def denormalize(x, bounds: NormalizationBounds) -> np.ndarray:
    """Exact inverse of :func:`normalize`."""
    arr = _checks.as_array(x, "x", ndim=np.ndim(x))
    return (arr + 1.0) * 0.5 * (bounds.high - bounds.low) + bounds.low
