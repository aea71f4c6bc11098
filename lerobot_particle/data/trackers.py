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

What a tracker file says about its camera is checked, not ignored: intrinsics (``intrinsics``
or ``K``) and distortion (``dist``, ``distortion`` or ``D``) stored in the file must agree
with the camera given (:func:`tracker_calibration` reads them, so ingestion can use them
when the camera file leaves them out). Depth must be metres (a median beyond
``MAX_DEPTH_M`` is taken for millimetres), pixels must be pixels of the camera's image,
and an object needs tracks and at least one valid reading.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import reading
from .camera import CameraModel, lift_uvd, same_distortion, same_intrinsics
from .errors import ParticleDataError

#: Depths (camera z) beyond this many metres are not a tabletop scene: millimetres, most likely.
MAX_DEPTH_M = 20.0
K_FIELDS = ("intrinsics", "K")
DIST_FIELDS = ("dist", "distortion", "D")


def _load_npz(path) -> dict:
    path = Path(path)
    if not path.exists():
        raise ParticleDataError(f"{path}: file not found")
    if not path.is_file():
        raise ParticleDataError(f"{path}: a folder, not a tracker .npz file")
    # ValueError: numpy's answer to an object array (allow_pickle=False) or a damaged member
    with reading(path, "not a readable .npz", ParticleDataError, "; is the file truncated?", also=(ValueError,)), \
            np.load(path, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def _floats(arr, field: str, path) -> np.ndarray:
    try:
        return np.asarray(arr, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParticleDataError(f"{path}: field {field!r} has dtype {np.asarray(arr).dtype}; expected numbers") from None


def _calibration(data: dict, path) -> dict:
    """``K`` (3, 3) of the first frame and ``dist`` (n,) where the file stores them."""
    out = {}
    name = next((n for n in K_FIELDS if n in data), None)
    if name is not None:
        K = _floats(data[name], name, path)
        K = K[0] if K.ndim == 3 and len(K) else K
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise ParticleDataError(f"{path}: field {name!r} has shape {K.shape}; expected finite (3, 3) or (T, 3, 3) intrinsics")
        out["K"] = K
    name = next((n for n in DIST_FIELDS if n in data), None)
    if name is not None:
        dist = _floats(data[name], name, path).reshape(-1)
        if dist.size not in (0, 4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
            raise ParticleDataError(f"{path}: field {name!r} holds {dist.size} values; expected 0, 4, 5, 8, 12 or 14 "
                                    "finite OpenCV distortion coefficients")
        out["dist"] = dist
    return out


def tracker_calibration(path) -> dict:
    """The camera calibration a tracker file carries: ``{"K": (3, 3), "dist": (n,)}``, either
    key absent where the file has none."""
    return _calibration(_load_npz(path), path)


def check_calibration(calib: dict, camera: CameraModel, path) -> None:
    """A tracker file's own intrinsics / distortion must be the camera's: a tracker run with other
    intrinsics, or a camera file with the distortion left at zero, misplaces points by millimetres."""
    if "K" in calib and not same_intrinsics(calib["K"], camera.K):
        scale = calib["K"][0, 0] / camera.K[0, 0]
        hint = (f" (focal lengths differ by a factor {scale:.3f}: the tracker ran at another image size?)"
                if abs(scale - 1.0) > 0.01 else "")
        raise ParticleDataError(f"{path}: the tracker's intrinsics {np.round(calib['K'], 2).tolist()} differ from the "
                                f"camera's {np.round(camera.K, 2).tolist()}{hint}; give the camera file the intrinsics "
                                "the tracker used (or leave K out of it to take the tracker's)")
    if "dist" in calib and not same_distortion(calib["dist"], camera.dist):
        raise ParticleDataError(f"{path}: the tracker's distortion {np.round(calib['dist'], 5).tolist()} differs from the "
                                f"camera's {np.round(camera.dist, 5).tolist()}; give the camera file the calibration the "
                                "tracker used (or leave dist out of it to take the tracker's)")


def _check_object(valid: np.ndarray, path) -> None:
    T, N = valid.shape
    if T == 0 or N == 0:
        raise ParticleDataError(f"{path}: {T} frames x {N} tracks; an object needs tracks over at least 2 frames "
                                "(did the tracker find no points in the object's mask?)")
    if not valid.any():
        raise ParticleDataError(f"{path}: none of the {T} x {N} readings is valid (all invisible, or no valid depth); "
                                "check the visibility field and the depth")


def _check_depth_units(depth: np.ndarray, valid: np.ndarray, path, field: str) -> None:
    d = depth[valid & np.isfinite(depth) & (depth > 0)]
    if d.size and float(np.median(d)) > MAX_DEPTH_M:
        raise ParticleDataError(f"{path}: field {field!r}: median depth {float(np.median(d)):.4g} m is not a tabletop scene; "
                                "depth must be metres (millimetres? divide by 1000)")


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
    if vis.dtype == bool:
        return vis.copy()
    return _floats(vis, field, path) > 0.5


def load_spatialtracker_uvd(path, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """SpatialTracker (u, v, depth) output -> (world points (T, N, 3), valid (T, N)).

    A particle reading is invalid where the tracker says invisible or the depth is zero,
    NaN or inf; its coordinates are NaN.
    """
    data = _load_npz(path)
    check_calibration(_calibration(data, path), camera, path)
    uvd = _squeeze_batch(_floats(_pick(data, ("tracks", "pred_tracks"), path), "tracks", path), 3, "tracks", path)
    if uvd.shape[-1] != 3:
        raise ParticleDataError(f"{path}: field 'tracks' has shape {uvd.shape}; expected (T, N, 3) of (u, v, depth)")
    vis = _visibility(np.asarray(_pick(data, ("visibility", "pred_visibility"), path)), uvd.shape[:2], "visibility", path)
    seen = vis & np.isfinite(uvd).all(axis=-1) & (uvd[..., 2] > 0)
    _check_object(seen, path)
    _check_depth_units(uvd[..., 2], seen, path, "tracks")
    u, v = uvd[..., 0][seen], uvd[..., 1][seen]
    if max(camera.width, camera.height) > 2 and u.max() <= 1.0 and v.max() <= 1.0:
        raise ParticleDataError(f"{path}: field 'tracks': every (u, v) lies in [0, 1]; pixels must be pixels of the "
                                f"{camera.width} x {camera.height} image, not normalised coordinates")
    if not (0 <= np.median(u) <= camera.width and 0 <= np.median(v) <= camera.height):
        raise ParticleDataError(f"{path}: field 'tracks': the median pixel ({np.median(u):.0f}, {np.median(v):.0f}) lies "
                                f"outside the camera's {camera.width} x {camera.height} image; were the tracks made at "
                                "another resolution? Give the camera of the tracked video")
    points = lift_uvd(uvd, camera)
    valid = vis & np.isfinite(points).all(axis=-1)
    points[~valid] = np.nan
    return points, valid


def load_tapip3d_npz(path, T_world_cam: np.ndarray | None = None, *, camera: CameraModel | None = None) -> dict:
    """TAPIP3D / SpatialTrackerV2 ``.npz`` -> dict with ``points`` (T, N, 3) in our world
    frame (or the first camera's frame when ``T_world_cam`` is None), ``valid`` (T, N),
    ``intrinsics`` (3, 3) of the first frame, ``T_cam0_trackerworld`` (4, 4).

    With ``camera``, the file's intrinsics (and distortion, if stored) must be the camera's,
    and ``T_world_cam`` defaults to the camera's."""
    data = _load_npz(path)
    if camera is not None:
        check_calibration(_calibration(data, path), camera, path)
        T_world_cam = camera.T_world_cam if T_world_cam is None else T_world_cam
    coords = _floats(_pick(data, ("coords",), path), "coords", path)
    if coords.ndim != 3 or coords.shape[-1] != 3:
        raise ParticleDataError(f"{path}: field 'coords' has shape {coords.shape}; expected (T, N, 3)")
    T, N, _ = coords.shape
    vis = _visibility(np.asarray(_pick(data, ("visibs", "visibility"), path)), (T, N), "visibs", path)
    extr = _floats(_pick(data, ("extrinsics",), path), "extrinsics", path)
    intr = _floats(_pick(data, ("intrinsics",), path), "intrinsics", path)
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
    _check_object(valid, path)
    _check_depth_units(depth, valid, path, "coords")
    pts[~valid] = np.nan
    return {"points": pts, "valid": valid, "intrinsics": intr[0], "T_cam0_trackerworld": cam0}
