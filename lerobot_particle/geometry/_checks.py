"""Input validation shared by the geometry functions (private)."""

from __future__ import annotations

import numpy as np

from .errors import GeometryError

#: Larger coordinates are not metres of a tabletop scene (and overflow squared distances).
MAX_COORDINATE_M = 1e6


def as_array(x, name: str, ndim: int, last: int | None = 3, dtype=np.float64) -> np.ndarray:
    """Return ``x`` as a float array of ``ndim`` dims (last axis ``last``), all finite."""
    try:
        arr = np.asarray(x, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise GeometryError(f"{name}: expected a numeric array, got {type(x).__name__} ({exc})") from None
    if arr.ndim != ndim or arr.ndim == 0:
        want = {2: "(N, 3)", 3: "(T, N, 3)", 1: "(3,)"}.get(ndim, f"{ndim}-D")
        raise GeometryError(f"{name}: expected shape {want}, got shape {arr.shape}")
    if last is not None and arr.shape[-1] != last:
        raise GeometryError(f"{name}: last axis must have size {last} (x, y, z), got shape {arr.shape}")
    if arr.size == 0 or 0 in arr.shape:
        raise GeometryError(f"{name}: empty array of shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise GeometryError(
            f"{name}: {bad} non-finite value(s) (NaN or inf); clean the input first "
            "(for tracks: lerobot_particle.geometry.clean_tracks)"
        )
    if last == 3 and arr.size and np.abs(arr).max() > MAX_COORDINATE_M:
        raise GeometryError(f"{name}: coordinates up to {np.abs(arr).max():.3g} m; geometry works in metres "
                            f"(|x| <= {MAX_COORDINATE_M:g}): convert the units first")
    return arr


def gappy_track(x, name: str = "tracks") -> np.ndarray:
    """A non-empty (T, N, 3) float track that may hold NaN or inf where a reading is missing."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise GeometryError(f"{name}: expected a numeric (T, N, 3) array ({exc})") from None
    if arr.ndim != 3 or arr.shape[-1] != 3 or 0 in arr.shape:
        raise GeometryError(f"{name}: expected a non-empty (T, N, 3) array, got shape {arr.shape}")
    return arr


def points(x, name: str = "points", min_points: int = 1) -> np.ndarray:
    """(N, 3) finite cloud with at least ``min_points`` points."""
    arr = as_array(x, name, ndim=2)
    if arr.shape[0] < min_points:
        raise GeometryError(f"{name}: need at least {min_points} points, got {arr.shape[0]}")
    return arr


def track(x, name: str = "track", min_points: int = 1, min_frames: int = 1) -> np.ndarray:
    """(T, N, 3) finite track with at least ``min_frames`` frames and ``min_points`` points."""
    arr = as_array(x, name, ndim=3)
    if arr.shape[0] < min_frames:
        raise GeometryError(f"{name}: need at least {min_frames} timesteps, got {arr.shape[0]}")
    if arr.shape[1] < min_points:
        raise GeometryError(f"{name}: need at least {min_points} points, got {arr.shape[1]}")
    return arr


def positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise GeometryError(f"{name}: expected a positive integer, got {value!r}")
    return int(value)


def generator(rng) -> np.random.Generator:
    """Accept a Generator or an int seed; anything else is an error (runs must be reproducible)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise GeometryError(f"rng: expected a numpy.random.Generator or an int seed, got {type(rng).__name__}")


def spread_rank(pts: np.ndarray, rel_tol: float = 1e-9) -> int:
    """Numerical rank of the centred cloud: 0 coincident, 1 collinear, 2 coplanar, 3 full."""
    centred = pts - pts.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    scale = max(float(np.abs(pts).max()), 1.0)
    return int(np.count_nonzero(s > rel_tol * scale * np.sqrt(len(pts))))
