"""Ingest real tracker output into raw particle tracks (thesis 4.2.1).

Two formats:

- **SpatialTracker** (v1): per object, (T, N, 3) tracks of (u, v, depth) — pixels of the
  *distorted* image and metric depth — with a (T, N) visibility. They are lifted to metres
  with the camera's own K and Brown-Conrady distortion D (never an assumed matrix).
  Accepted as ``.npy`` pairs or an ``.npz`` with ``tracks`` (or ``pred_tracks``, with an
  optional leading batch axis of 1) and ``visibility`` (or ``pred_visibility``).
- **TAPIP3D / SpatialTrackerV2** ``.npz``: ``coords`` (T, N, 3) metric points in the
  tracker's world frame, ``visibs`` (T, N[, 1]), ``intrinsics`` (T, 3, 3) and
  ``extrinsics`` (T, 4, 4) world-to-camera. Points are taken to the first camera's frame
  with ``extrinsics[0]``, then to our world with the hand-eye calibration ``T_world_cam``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .camera import CameraModel, lift_uvd
from .errors import ParticleDataError


def _load_npz(path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ParticleDataError(f"{path}: file not found")
    try:
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    except Exception as exc:  # zipfile.BadZipFile, EOFError, ValueError on a truncated file
        raise ParticleDataError(f"{path}: not a readable .npz ({type(exc).__name__}: {exc}); is the file truncated?") from None


def _pick(data: dict, names: tuple[str, ...], path) -> np.ndarray:
    for n in names:
        if n in data:
            return data[n]
    raise ParticleDataError(f"{path}: missing field {names[0]!r} (also tried {list(names[1:])}); fields present: {sorted(data)}")


def _squeeze_batch(arr: np.ndarray, ndim: int, field: str, path) -> np.ndarray:
    if arr.ndim == ndim + 1 and arr.shape[0] == 1:
        arr = arr[0]
    if arr.ndim != ndim:
        raise ParticleDataError(f"{path}: field {field!r} has shape {arr.shape}; expected {ndim} axes")
    return arr


def _visibility(vis: np.ndarray, shape: tuple[int, int], field: str, path) -> np.ndarray:
    if vis.ndim == 3 and vis.shape[-1] == 1:
        vis = vis[..., 0]
    if vis.ndim == 3 and vis.shape[0] == 1:
        vis = vis[0]
    if vis.shape != shape:
        raise ParticleDataError(f"{path}: field {field!r} has shape {vis.shape}; expected {shape} to match the tracks")
    return vis.astype(bool) if vis.dtype == bool else vis > 0.5


def load_spatialtracker_uvd(path, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """SpatialTracker (u, v, depth) output -> (world points (T, N, 3), valid (T, N)).

    A particle reading is invalid where the tracker says invisible or the depth is zero,
    NaN or inf; its coordinates are NaN.
    """
    data = _load_npz(path)
    uvd = _squeeze_batch(np.asarray(_pick(data, ("tracks", "pred_tracks"), path), dtype=np.float64), 3, "tracks", path)
    if uvd.shape[-1] != 3:
        raise ParticleDataError(f"{path}: field 'tracks' has shape {uvd.shape}; expected (T, N, 3) of (u, v, depth)")
    vis = _visibility(np.asarray(_pick(data, ("visibility", "pred_visibility"), path)), uvd.shape[:2], "visibility", path)
    points = lift_uvd(uvd, camera)
    valid = vis & np.isfinite(points).all(axis=-1)
    points[~valid] = np.nan
    return points, valid


def load_tapip3d_npz(path, T_world_cam: np.ndarray | None = None) -> dict:
    """TAPIP3D / SpatialTrackerV2 ``.npz`` -> dict with ``points`` (T, N, 3) in our world
    frame (or the first camera's frame when ``T_world_cam`` is None), ``valid`` (T, N),
    ``intrinsics`` (3, 3) of the first frame, ``T_cam0_trackerworld`` (4, 4)."""
    data = _load_npz(path)
    coords = np.asarray(_pick(data, ("coords",), path), dtype=np.float64)
    if coords.ndim != 3 or coords.shape[-1] != 3:
        raise ParticleDataError(f"{path}: field 'coords' has shape {coords.shape}; expected (T, N, 3)")
    T, N, _ = coords.shape
    vis = _visibility(np.asarray(_pick(data, ("visibs", "visibility"), path)), (T, N), "visibs", path)
    extr = np.asarray(_pick(data, ("extrinsics",), path), dtype=np.float64)
    intr = np.asarray(_pick(data, ("intrinsics",), path), dtype=np.float64)
    if extr.shape != (T, 4, 4):
        raise ParticleDataError(f"{path}: field 'extrinsics' has shape {extr.shape}; expected ({T}, 4, 4) world-to-camera")
    if intr.shape != (T, 3, 3):
        raise ParticleDataError(f"{path}: field 'intrinsics' has shape {intr.shape}; expected ({T}, 3, 3)")
    if not np.all(np.isfinite(extr)):
        raise ParticleDataError(f"{path}: field 'extrinsics' has non-finite values")
    cam0 = extr[0]
    pts = coords @ cam0[:3, :3].T + cam0[:3, 3]
    if T_world_cam is not None:
        Tw = np.asarray(T_world_cam, dtype=np.float64)
        pts = pts @ Tw[:3, :3].T + Tw[:3, 3]
    # depth of each reading in its own frame's camera: zero, negative or NaN is invalid
    depth = np.einsum("tj,tnj->tn", extr[:, 2, :3], coords) + extr[:, 2, 3][:, None]
    valid = vis & np.isfinite(pts).all(axis=-1) & np.isfinite(depth) & (depth > 0)
    pts[~valid] = np.nan
    return {"points": pts, "valid": valid, "intrinsics": intr[0], "T_cam0_trackerworld": cam0}
