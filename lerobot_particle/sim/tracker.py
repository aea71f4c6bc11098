"""A simulated particle tracker: what SpatialTracker would report for objects whose true
poses the simulator knows (thesis 4.2).

Particles are seeded at t = 0 in the object masks and lifted with *noisy* depth, so their
anchors on the object already carry the sensor's error. Each later frame reports the anchor
carried by the object's true pose, corrupted by:

- **depth noise** along the camera ray, σ = ``depth_std_at_1m_m`` · z² (structured-light /
  ToF sensors; Azure Kinect: ~1-2 mm at 1 m, growing with the square of the distance);
- **lateral jitter** ``lateral_std_m`` per coordinate (sub-pixel tracking error);
- **drift**: a per-particle random walk of ``drift_std_m`` per frame (trackers slide along
  surfaces; ~5 mm over 100 frames at the default);
- **occlusion dropouts**: a particle is invalid while something renders in front of it
  (the hand, the other object) or it leaves the image;
- **invalid depth**: a reading is lost with probability ``invalid_depth_prob`` (zero depth);
- **lost tracks**: ``lost_track_fraction`` of the particles slip off the object at a random
  frame and stick to whatever lies behind them (the table, the background) — the outliers
  that the 3σ and 20 cm filters of 4.2.1 / 4.3.1 must remove.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..data.camera import CameraModel, lift_uvd, project_points
from ..data.errors import ParticleDataError

#: field -> (upper bound, command-line flag): noise magnitudes in metres, probabilities in [0, 1]
NOISE_LIMITS = {
    "depth_std_at_1m_m": (0.1, "--depth-noise"),
    "lateral_std_m": (0.1, ""),
    "drift_std_m": (0.05, "--drift"),
    "invalid_depth_prob": (1.0, ""),
    "lost_track_fraction": (1.0, "--lost-tracks"),
    "occlusion_margin_m": (0.5, ""),
}


@dataclass(frozen=True)
class TrackerNoise:
    depth_std_at_1m_m: float = 0.002
    lateral_std_m: float = 0.001
    drift_std_m: float = 0.0005
    invalid_depth_prob: float = 0.002
    lost_track_fraction: float = 0.03
    occlusion_margin_m: float = 0.01

    def __post_init__(self):
        for name, (hi, flag) in NOISE_LIMITS.items():
            value = getattr(self, name)
            number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
            if number and math.isfinite(float(value)) and 0.0 <= float(value) <= hi:
                continue
            what = f"{name} ({flag})" if flag else name
            expected = "a fraction in [0, 1]" if hi == 1.0 else f"metres in [0, {hi}]"
            hint = ""
            if hi != 1.0 and number and math.isfinite(float(value)) and float(value) > hi:
                hint = f" (millimetres? {float(value):g} mm is {float(value) / 1000:g} m)"
            raise ParticleDataError(f"{what} {value!r}: expected {expected}{hint}")

    def to_dict(self) -> dict:
        return asdict(self)


class SimulatedTracker:
    """Tracks the particles of several rigid objects through a rendered sequence."""

    def __init__(self, camera: CameraModel, noise: TrackerNoise, rng: np.random.Generator):
        self.camera = camera
        self.noise = noise
        self.rng = rng
        self._anchors: dict[str, np.ndarray] = {}
        self._drift: dict[str, np.ndarray] = {}
        self._lost_at: dict[str, np.ndarray] = {}
        self._lost_point: dict[str, np.ndarray] = {}
        self._frame = 0

    def start(self, seeds_world: dict[str, np.ndarray], T_world_obj: dict[str, np.ndarray], num_frames_hint: int = 200):
        """Anchor the first-frame particles (N, 3) to their objects; NaN seeds stay invalid."""
        self._frame = 0
        for name, pts in seeds_world.items():
            T_obj_world = np.linalg.inv(T_world_obj[name])
            self._anchors[name] = pts @ T_obj_world[:3, :3].T + T_obj_world[:3, 3]
            n = len(pts)
            self._drift[name] = np.zeros((n, 3))
            lost = self.rng.random(n) < self.noise.lost_track_fraction
            self._lost_at[name] = np.where(lost, self.rng.integers(1, max(2, num_frames_hint), n), -1)
            self._lost_point[name] = np.full((n, 3), np.nan)

    def observe(self, T_world_obj: dict[str, np.ndarray], depth: np.ndarray, labels: np.ndarray,
                label_of: dict[str, int]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """One frame: {object: (points (N, 3) world, valid (N,))} from the true poses and the
        rendered depth (H, W, metres) and label image (H, W)."""
        h, w = depth.shape
        out = {}
        for name, anchors in self._anchors.items():
            T = T_world_obj[name]
            true = anchors @ T[:3, :3].T + T[:3, 3]
            n = len(true)
            uvd = project_points(np.nan_to_num(true), self.camera)
            u = np.round(uvd[:, 0]).astype(int)
            v = np.round(uvd[:, 1]).astype(int)
            inside = (u >= 0) & (u < w) & (v >= 0) & (v < h) & (uvd[:, 2] > 0)
            uc, vc = np.clip(u, 0, w - 1), np.clip(v, 0, h - 1)
            rendered = depth[vc, uc]
            occluded = (labels[vc, uc] != label_of[name]) & (rendered < uvd[:, 2] - self.noise.occlusion_margin_m)
            valid = np.isfinite(true).all(axis=1) & inside & ~occluded
            valid &= self.rng.random(n) >= self.noise.invalid_depth_prob

            # measured depth along the ray, then lateral jitter and drift
            z = uvd[:, 2] + self.rng.normal(size=n) * self.noise.depth_std_at_1m_m * uvd[:, 2] ** 2
            measured = lift_uvd(np.stack([uvd[:, 0], uvd[:, 1], z], axis=1), self.camera)
            self._drift[name] += self.rng.normal(size=(n, 3)) * self.noise.drift_std_m
            measured = measured + self._drift[name] + self.rng.normal(size=(n, 3)) * self.noise.lateral_std_m

            # lost tracks stick to what lies behind them from their onset frame on
            onset = self._lost_at[name] == self._frame
            if np.any(onset & inside):
                idx = np.flatnonzero(onset & inside)
                back = rendered[idx] + self.rng.uniform(0.05, 0.30, idx.size)  # onto what lies behind
                behind = lift_uvd(np.stack([uvd[idx, 0], uvd[idx, 1], back], axis=1), self.camera)
                self._lost_point[name][idx] = behind
            gone = (self._lost_at[name] >= 0) & (self._lost_at[name] <= self._frame) & np.isfinite(self._lost_point[name]).all(1)
            measured[gone] = self._lost_point[name][gone] + self.rng.normal(size=(int(gone.sum()), 3)) * self.noise.lateral_std_m
            valid |= gone & np.isfinite(measured).all(axis=1)

            measured[~valid] = np.nan
            out[name] = (measured, valid)
        self._frame += 1
        return out
