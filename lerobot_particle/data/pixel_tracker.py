"""A particle tracker that reads only pixels: RGB-D frames in, 3D particle tracks out (thesis 4.2).

The thesis tracks with SpatialTracker, whose weights need the internet; this tracker is built
on OpenCV and reads the colour frames, the depth frames (metres), the camera model and the
first frame's object masks, nothing else:

1. **Seeding** (frame 0): particles on a regular grid inside each mask (the thesis' uniform
   pattern, :func:`~lerobot_particle.data.perception.seed_pixels_in_mask`), the mask eroded by
   ``mask_erosion_px`` so no particle starts on a silhouette edge; each is lifted with depth.
2. **Following**: pyramidal Lucas-Kanade optical flow from frame to frame, kept only where the
   flow run backwards lands within ``forward_backward_px`` of where it started.
3. **Lifting**: with the depth frame, robust to invalid and edge pixels (:func:`depth_at`).
4. **Rigid check**: an object is rigid, so each frame the particles' lifted points are fitted
   to their first-frame anchors by RANSAC + Kabsch (:func:`~lerobot_particle.geometry.ransac_rigid`);
   particles that break the object's rigid motion by more than ``rigid_threshold_m`` are lost.
5. **Re-acquisition**: a lost particle is re-seeded where the object's propagated mask shows
   it again: its anchor moved by the object's estimated pose projects inside the image and the
   depth frame there agrees with it (it is in view, not occluded), so the flow restarts there.

Occluded, lost and not yet re-acquired particles are invalid (NaN). The output is the raw
format that :func:`~lerobot_particle.data.raw.write_raw_dataset` writes and ``prepare`` reads.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..geometry import GeometryError, ransac_rigid
from .camera import CameraModel, lift_uvd, project_points
from .errors import ParticleDataError
from .perception import seed_pixels_in_mask


@dataclass(frozen=True)
class PixelTrackerConfig:
    """Lucas-Kanade window (pixels, odd) and pyramid levels; thresholds in pixels and metres."""

    window_px: int = 5
    pyramid_levels: int = 3
    forward_backward_px: float = 1.0
    rigid_threshold_m: float = 0.01
    depth_edge_m: float = 0.015
    mask_erosion_px: int = 1
    min_inliers: int = 6
    reacquire_depth_m: float = 0.01
    ransac_iterations: int = 64
    # share of each object's particles kept back at frame 0 and seeded later, where the object's
    # propagated mask shows surface that no particle covers (a turning bottle shows new sides)
    reserve_share: float = 0.3
    new_seed_spacing_px: int = 4
    # seeds only where the image has texture to follow: the smaller eigenvalue of the structure
    # tensor over the flow window (cv2.cornerMinEigenVal) at least this; 0: anywhere in the mask
    min_texture: float = 0.0

    def __post_init__(self):
        def whole(v, lo) -> bool:
            return isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= lo

        if not whole(self.window_px, 3) or self.window_px % 2 == 0:
            raise ParticleDataError(f"window_px {self.window_px!r}: expected an odd number of pixels >= 3")
        for name, lo in (("pyramid_levels", 0), ("mask_erosion_px", 0), ("min_inliers", 3), ("ransac_iterations", 1)):
            if not whole(getattr(self, name), lo):
                raise ParticleDataError(f"{name} {getattr(self, name)!r}: expected an integer >= {lo}")
        if isinstance(self.reserve_share, bool) or not isinstance(self.reserve_share, (int, float)) or not (
                0.0 <= self.reserve_share < 1.0):
            raise ParticleDataError(f"reserve_share {self.reserve_share!r}: expected a fraction in [0, 1)")
        if not whole(self.new_seed_spacing_px, 1):
            raise ParticleDataError(f"new_seed_spacing_px {self.new_seed_spacing_px!r}: expected an integer >= 1")
        if isinstance(self.min_texture, bool) or not isinstance(self.min_texture, (int, float)) or not (
                math.isfinite(self.min_texture) and self.min_texture >= 0):
            raise ParticleDataError(f"min_texture {self.min_texture!r}: expected a number >= 0")
        for name in ("forward_backward_px", "rigid_threshold_m", "depth_edge_m", "reacquire_depth_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParticleDataError(f"{name} {v!r}: expected a positive number")

    def to_dict(self) -> dict:
        return asdict(self)


def _gray(rgb) -> np.ndarray:
    import cv2

    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ParticleDataError(f"colour frame: expected (H, W, 3) uint8 RGB, got {img.dtype} {img.shape}")
    return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)


def depth_at(depth_m: np.ndarray, uv: np.ndarray, edge_m: float) -> np.ndarray:
    """Depth (metres) at pixels ``uv`` (K, 2): the median of the 3x3 neighbourhood's valid readings
    (> 0, finite) that lie within ``edge_m`` of their median; NaN where fewer than 5 of the 9 do
    (an invalid patch, or a silhouette edge: the pixel mixes the object and what lies behind)."""
    h, w = depth_m.shape
    finite = np.isfinite(uv).all(axis=1)
    uv = np.where(finite[:, None], uv, 0.0)
    u = np.clip(np.round(uv[:, 0]).astype(int), 1, w - 2)
    v = np.clip(np.round(uv[:, 1]).astype(int), 1, h - 2)
    offsets = np.array([(du, dv) for dv in (-1, 0, 1) for du in (-1, 0, 1)])
    patch = depth_m[v[:, None] + offsets[:, 1], u[:, None] + offsets[:, 0]].astype(np.float64)  # (K, 9)
    patch[~np.isfinite(patch) | (patch <= 0)] = np.nan
    out = np.full(len(uv), np.nan)
    ok = finite & (np.isfinite(patch).sum(axis=1) >= 5)
    if np.any(ok):
        p = patch[ok]
        med = np.nanmedian(p, axis=1)
        near = np.abs(p - med[:, None]) <= edge_m  # NaN compares False
        enough = near.sum(axis=1) >= 5
        agreed = np.where(near[enough], p[enough], np.nan)
        out[np.flatnonzero(ok)[enough]] = np.nanmedian(agreed, axis=1)
    return out


class PixelTracker:
    """Follows the particles of several rigid objects through RGB-D frames (see the module)."""

    def __init__(self, camera: CameraModel, config: PixelTrackerConfig | None = None, seed: int = 0):
        if not isinstance(camera, CameraModel):
            raise ParticleDataError(f"camera: expected a CameraModel, got {type(camera).__name__}")
        self.camera = camera
        self.config = config or PixelTrackerConfig()
        self.rng = np.random.default_rng(seed)
        self.seed_pixels: dict[str, np.ndarray] = {}  # object -> (N, 2) first-frame pixels
        self.poses: dict[str, np.ndarray] = {}  # object -> 4x4 motion since frame 0 (world frame)
        self._previous_pose: dict[str, np.ndarray] = {}  # the frame before's, for the motion prediction
        self._pose_known: dict[str, bool] = {}  # False once too few particles agreed on a rigid motion
        self._template: dict[str, np.ndarray] = {}  # (N, TEMPLATE_PX²) first-frame grey patches
        self._coasted: dict[str, int] = {}  # frames since the last measured rigid motion
        self._reserve: dict[str, np.ndarray] = {}  # particle slots not seeded yet
        self._mask: dict[str, np.ndarray] = {}  # the object's mask, propagated with its particles' flow
        self._anchor: dict[str, np.ndarray] = {}
        self._uv: dict[str, np.ndarray] = {}
        self._alive: dict[str, np.ndarray] = {}
        self._prev: np.ndarray | None = None

    def _check_frame(self, rgb, depth_m) -> tuple[np.ndarray, np.ndarray]:
        gray = _gray(rgb)
        depth = np.asarray(depth_m)
        size = (self.camera.height, self.camera.width)
        if depth.shape != gray.shape or gray.shape != size:
            raise ParticleDataError(f"frame size: colour {gray.shape}, depth {depth.shape}, camera {size} "
                                    f"(height, width); they must agree (intrinsics of another resolution?)")
        return gray, depth

    def _lift(self, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
        d = depth_at(depth, uv, self.config.depth_edge_m)
        return lift_uvd(np.concatenate([uv, d[:, None]], axis=1), self.camera)

    def start(self, rgb, depth_m, masks: dict, counts: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Frame 0: seed ``counts[object]`` particles in each ``masks[object]`` (H, W) bool.
        Returns {object: (points (N, 3) world, metres, NaN where invalid; valid (N,))}."""
        import cv2

        gray, depth = self._check_frame(rgb, depth_m)
        erosion = self.config.mask_erosion_px
        kernel = np.ones((2 * erosion + 1, 2 * erosion + 1), np.uint8)
        out = {}
        for name, n in counts.items():
            if name not in masks:
                raise ParticleDataError(f"no first-frame mask for object {name!r}; masks given: {sorted(masks)}")
            mask = np.asarray(masks[name], dtype=bool)
            if mask.shape != gray.shape:
                raise ParticleDataError(f"mask of {name!r}: shape {mask.shape}, expected the frame's {gray.shape}")
            if not mask.any():
                raise ParticleDataError(f"mask of {name!r} covers nothing: the object is not in the first frame's mask")
            eroded = cv2.erode(mask.astype(np.uint8), kernel).astype(bool) if erosion else mask
            seedable = eroded & self._readable(depth)  # no seed where the depth cannot be read
            if self.config.min_texture > 0:
                textured = seedable & (cv2.cornerMinEigenVal(gray, self.config.window_px, 3) >= self.config.min_texture)
                seedable = textured if textured.sum() >= n else seedable
            first = max(3, int(round(n * (1.0 - self.config.reserve_share))))
            uv = np.full((n, 2), np.nan)
            uv[:first] = seed_pixels_in_mask(seedable if seedable.any() else mask, first)
            points = np.full((n, 3), np.nan)
            points[:first] = self._lift(uv[:first], depth)
            valid = np.isfinite(points).all(axis=1)
            self.seed_pixels[name] = uv.copy()
            self._anchor[name] = points
            self._uv[name] = np.nan_to_num(uv).astype(np.float32)
            self._template[name] = np.zeros((n, TEMPLATE_PX * TEMPLATE_PX))
            self._template[name][:first] = _patches(gray, uv[:first], TEMPLATE_PX)
            self._reserve[name] = np.arange(first, n)
            self._mask[name] = mask
            self._alive[name] = valid.copy()
            self.poses[name] = np.eye(4)
            self._previous_pose[name] = np.eye(4)
            self._pose_known[name] = True
            out[name] = (points.copy(), valid)
        self._prev = gray
        return out

    def step(self, rgb, depth_m) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The next frame: {object: (points (N, 3) world, NaN where invalid; valid (N,))}."""
        import cv2

        if self._prev is None:
            raise ParticleDataError("PixelTracker.step before start: seed the particles on the first frame")
        gray, depth = self._check_frame(rgb, depth_m)
        cfg = self.config
        lk = {"winSize": (cfg.window_px, cfg.window_px), "maxLevel": cfg.pyramid_levels,
              "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)}
        h, w = gray.shape
        out = {}
        for name, anchor in self._anchor.items():
            n = len(anchor)
            points = np.full((n, 3), np.nan)
            valid = np.zeros(n, dtype=bool)
            alive = np.flatnonzero(self._alive[name])
            if alive.size:
                p0 = self._uv[name][alive].reshape(-1, 1, 2)
                # the flow starts where the object's last motion, repeated, would carry each particle
                guess = self._predicted_shift(name, alive).reshape(-1, 1, 2) + p0
                p1, st1, _ = cv2.calcOpticalFlowPyrLK(self._prev, gray, p0, guess.copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
                                                      **lk)
                p0b, st0, _ = cv2.calcOpticalFlowPyrLK(gray, self._prev, p1, (p1 - (guess - p0)).copy(),
                                                       flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **lk)
                p1, p0b = p1.reshape(-1, 2), p0b.reshape(-1, 2)
                fb = np.linalg.norm(p0b - p0.reshape(-1, 2), axis=1)
                inside = (p1[:, 0] >= 0) & (p1[:, 0] <= w - 1) & (p1[:, 1] >= 0) & (p1[:, 1] <= h - 1)
                ok = (st1.ravel() == 1) & (st0.ravel() == 1) & (fb < cfg.forward_backward_px) & inside
                lifted = self._lift(p1.astype(np.float64), depth)
                ok &= np.isfinite(lifted).all(axis=1)
                self._uv[name][alive] = p1
                self._alive[name][alive[~ok]] = False
                good = alive[ok]
                if good.size >= cfg.min_inliers:
                    try:
                        R, t, inl = ransac_rigid(anchor[good], lifted[ok], threshold_m=cfg.rigid_threshold_m,
                                                 iterations=cfg.ransac_iterations, rng=self.rng)
                    except GeometryError:
                        inl = np.zeros(good.size, dtype=bool)
                    if inl.sum() >= cfg.min_inliers:
                        self._pose_known[name] = True
                        self._coasted[name] = 0
                        self._previous_pose[name] = self.poses[name]
                        self.poses[name] = np.eye(4)
                        self.poses[name][:3, :3], self.poses[name][:3, 3] = R, t
                        points[good[inl]] = lifted[ok][inl]
                        valid[good[inl]] = True
                        self._propagate_mask(name, p0.reshape(-1, 2)[ok][inl], p1[ok][inl])
                    else:
                        self._pose_known[name] = False
                    self._alive[name][good[~inl]] = False
                else:
                    self._alive[name][good] = False
                    self._pose_known[name] = False
            else:
                self._pose_known[name] = False
            if not self._pose_known[name]:
                self._coast(name)
            self._reacquire(name, gray, depth)
            if self._pose_known[name] and self._reserve[name].size:
                self._seed_new(name, gray, depth, points, valid)
            out[name] = (points, valid)
        self._prev = gray
        return out

    def _propagate_mask(self, name: str, uv_before: np.ndarray, uv_now: np.ndarray) -> None:
        """Carry the object's mask along with its particles' image motion (a partial affine fit)."""
        import cv2

        if len(uv_before) < 3:
            return
        A, _ = cv2.estimateAffinePartial2D(uv_before.astype(np.float32), uv_now.astype(np.float32))
        if A is None:
            return
        h, w = self._mask[name].shape
        self._mask[name] = cv2.warpAffine(self._mask[name].astype(np.uint8), A, (w, h),
                                          flags=cv2.INTER_NEAREST).astype(bool)

    def _seed_new(self, name: str, gray: np.ndarray, depth: np.ndarray, points: np.ndarray, valid: np.ndarray) -> None:
        """Seed reserve particles where the propagated mask shows the object and no live particle
        is within ``new_seed_spacing_px``: readable depth, and a lifted point within
        ``NEW_SEED_REACH_M`` of this frame's valid readings (surface next to what is tracked, not
        the hand or the table). They are measured now, so their readings count from this frame."""
        import cv2

        cfg = self.config
        if valid.sum() < cfg.min_inliers:
            return
        r = cfg.mask_erosion_px + 1
        free = cv2.erode(self._mask[name].astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8))
        for u, v in self._uv[name][self._alive[name]]:
            cv2.circle(free, (int(round(u)), int(round(v))), cfg.new_seed_spacing_px, 0, -1)
        step = cfg.new_seed_spacing_px
        vs, us = np.nonzero(free[::step, ::step])
        if vs.size == 0:
            return
        uv = np.stack([us * step, vs * step], axis=1).astype(np.float64)
        lifted = self._lift(uv, depth)
        ok = np.isfinite(lifted).all(axis=1)
        uv, lifted = uv[ok], lifted[ok]
        if len(uv) == 0:
            return
        seen = points[valid]
        near = np.min(np.linalg.norm(lifted[:, None, :] - seen[None, :, :], axis=2), axis=1) < NEW_SEED_REACH_M
        uv, lifted = uv[near], lifted[near]
        take = min(len(uv), self._reserve[name].size, MAX_NEW_SEEDS_PER_FRAME)
        if take == 0:
            return
        pick = np.round(np.linspace(0, len(uv) - 1, take)).astype(int)
        slots, self._reserve[name] = self._reserve[name][:take], self._reserve[name][take:]
        T = self.poses[name]
        self._anchor[name][slots] = (lifted[pick] - T[:3, 3]) @ T[:3, :3]  # back to the first frame's pose
        self._uv[name][slots] = uv[pick].astype(np.float32)
        self._template[name][slots] = _patches(gray, uv[pick], TEMPLATE_PX)
        self._alive[name][slots] = True
        points[slots] = lifted[pick]
        valid[slots] = True

    def _coast(self, name: str) -> None:
        """No rigid motion this frame: the pose goes on with the object's last frame-to-frame motion
        for up to ``COAST_FRAMES`` frames (then it stays), so that re-acquisition looks where the
        object should be; the appearance check keeps a wrong guess from re-acquiring anything."""
        self._coasted[name] = self._coasted.get(name, 0) + 1
        T, T_before = self.poses[name], self._previous_pose[name]
        self._previous_pose[name] = T
        if self._coasted[name] <= COAST_FRAMES:
            self.poses[name] = (T @ np.linalg.inv(T_before)) @ T
        else:
            self._previous_pose[name] = self.poses[name]

    def _readable(self, depth: np.ndarray) -> np.ndarray:
        """(H, W) bool: pixels whose depth :func:`depth_at` can read (valid, not on an edge)."""
        h, w = depth.shape
        vs, us = np.mgrid[0:h, 0:w]
        uv = np.stack([us.ravel(), vs.ravel()], axis=1).astype(np.float64)
        return np.isfinite(depth_at(depth, uv, self.config.depth_edge_m)).reshape(h, w)

    def _predicted_shift(self, name: str, index: np.ndarray) -> np.ndarray:
        """(K, 2) pixels: where the object's last frame-to-frame motion, applied once more, moves
        the anchors of particles ``index`` in the image (zero before the object has moved)."""
        T, T_before = self.poses[name], self._previous_pose[name]
        step = T @ np.linalg.inv(T_before)
        if np.allclose(step, np.eye(4)):
            return np.zeros((len(index), 2), np.float32)
        anchors = self._anchor[name][index]
        now = anchors @ T[:3, :3].T + T[:3, 3]
        then = now @ step[:3, :3].T + step[:3, 3]
        shift = project_points(then, self.camera)[:, :2] - project_points(now, self.camera)[:, :2]
        return np.nan_to_num(shift).astype(np.float32)

    def _reacquire(self, name: str, gray: np.ndarray, depth: np.ndarray) -> None:
        """Restart lost particles whose anchor, moved by the object's pose, is in view again: inside
        the image, the depth there agrees with it, and the image there looks like the particle's
        first-frame patch (normalised cross-correlation >= ``REACQUIRE_NCC``; on a round object the
        depth alone cannot tell a particle from its neighbours around the axis)."""
        lost = np.flatnonzero(~self._alive[name] & np.isfinite(self._anchor[name]).all(axis=1))
        if lost.size == 0:
            return
        T = self.poses[name]
        predicted = self._anchor[name][lost] @ T[:3, :3].T + T[:3, 3]
        uvz = project_points(predicted, self.camera)
        margin = max(self.config.window_px // 2, TEMPLATE_PX // 2 + 1)
        h, w = depth.shape
        inside = (np.isfinite(uvz).all(axis=1) & (uvz[:, 0] >= margin) & (uvz[:, 0] <= w - 1 - margin)
                  & (uvz[:, 1] >= margin) & (uvz[:, 1] <= h - 1 - margin) & (uvz[:, 2] > 0))
        if not inside.any():
            return
        lost, uvz = lost[inside], uvz[inside]
        seen = depth_at(depth, uvz[:, :2], self.config.depth_edge_m)
        agrees = np.abs(seen - uvz[:, 2]) < self.config.reacquire_depth_m
        if agrees.any():
            ncc = _ncc(_patches(gray, uvz[agrees, :2], TEMPLATE_PX), self._template[name][lost[agrees]])
            agrees[np.flatnonzero(agrees)[ncc < REACQUIRE_NCC]] = False
        back = lost[agrees]
        self._uv[name][back] = uvz[agrees, :2].astype(np.float32)
        self._alive[name][back] = True


#: new particles: at most this many a frame, and within this distance (m) of the tracked surface
MAX_NEW_SEEDS_PER_FRAME = 8
NEW_SEED_REACH_M = 0.02
#: frames a lost object's pose goes on with its last motion (then it stays where it was)
COAST_FRAMES = 5
#: side of the grey patches (pixels) that re-acquisition compares, and the correlation it needs
TEMPLATE_PX = 7
REACQUIRE_NCC = 0.8


def _patches(gray: np.ndarray, uv: np.ndarray, size: int) -> np.ndarray:
    """(K, size²) grey patches centred on the pixels ``uv`` (K, 2), clipped at the borders."""
    h, w = gray.shape
    r = size // 2
    u = np.clip(np.round(uv[:, 0]).astype(int), r, w - 1 - r)
    v = np.clip(np.round(uv[:, 1]).astype(int), r, h - 1 - r)
    dv, du = np.mgrid[-r:r + 1, -r:r + 1]
    return gray[v[:, None] + dv.ravel(), u[:, None] + du.ravel()].astype(np.float64)


def _ncc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise normalised cross-correlation of patches (K, P); 0 for a flat patch."""
    a = a - a.mean(axis=1, keepdims=True)
    b = b - b.mean(axis=1, keepdims=True)
    denom = np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    return np.where(denom > 1e-9, (a * b).sum(axis=1) / np.maximum(denom, 1e-9), 0.0)


def track_rgbd(frames, masks: dict, counts: dict, camera: CameraModel, config: PixelTrackerConfig | None = None,
               seed: int = 0) -> tuple[dict, dict, PixelTracker]:
    """Track an RGB-D sequence: ``frames`` yields (rgb (H, W, 3) uint8, depth (H, W) metres).

    Returns (tracks {object: (T, N, 3)}, valid {object: (T, N)}, the tracker)."""
    tracker = PixelTracker(camera, config, seed=seed)
    per_frame = []
    for k, (rgb, depth) in enumerate(frames):
        per_frame.append(tracker.start(rgb, depth, masks, counts) if k == 0 else tracker.step(rgb, depth))
    if not per_frame:
        raise ParticleDataError("the recording has no frames")
    tracks = {name: np.stack([f[name][0] for f in per_frame]) for name in counts}
    valid = {name: np.stack([f[name][1] for f in per_frame]) for name in counts}
    return tracks, valid, tracker
