"""The closed loop's eyes: object clouds re-read through the pixel tracker, not the simulator.

:class:`TrackedObservation` wraps a gym_pour env. At reset it renders the first RGB-D frame,
takes the object masks from it (the segmentation buffer, standing in for the thesis' detector
and SAM, as ``collect`` does) and seeds a :class:`~lerobot_particle.data.pixel_tracker.PixelTracker`.
After that it reads only the colour frames and the noisy depth frames: at every control step
the tracker follows the particles, and the observation's ``particles.bottle`` /
``particles.cup`` become the tracker's valid readings (resampled to the env's cloud size; an
object with fewer than ``MIN_VALID`` valid readings keeps its last cloud, as the env does for
an occluded object). The first observation, which the open-loop plan reads, is the env's own.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ..data.camera import CameraModel
from ..data.pixel_tracker import PixelTracker, PixelTrackerConfig

OBJECTS = ("bottle", "cup")
#: particles the tracker seeds per object (collect's defaults)
SEEDED_PARTICLES = {"bottle": 160, "cup": 120}
#: an object seen through fewer valid readings keeps its last cloud
MIN_VALID = 8
#: the rendered frames the tracker reads (height, width), as collect renders the demonstrations
TRACKER_IMAGE_HW = (240, 320)


class TrackedObservation(gym.Wrapper):
    """Replaces the env's re-read clouds with the pixel tracker's (see the module)."""

    def __init__(self, env, config: PixelTrackerConfig | None = None):
        super().__init__(env)
        self.config = config or PixelTrackerConfig()
        self._tracker: PixelTracker | None = None
        self._last: dict[str, np.ndarray] = {}
        self._rng = np.random.default_rng(0)

    def _depth(self, depth_m: np.ndarray) -> np.ndarray:
        from gym_pour.perception import noisy_depth

        base = self.env.unwrapped
        return noisy_depth(depth_m, self._rng, base.options["depth_noise_std"], base.options["depth_dropout"])

    def reset(self, *, seed=None, options=None):
        import gym_pour

        obs, info = self.env.reset(seed=seed, options=options)
        base = self.env.unwrapped
        self._rng = np.random.default_rng(np.random.SeedSequence([0 if seed is None else int(seed), 31]))
        cam = base.camera_info()
        camera = CameraModel(K=cam["K"], dist=cam["distortion"], T_world_cam=cam["T_world_cam"],
                             width=cam["width"], height=cam["height"])
        rgb, depth, labels = base.render_views()
        masks = {name: labels == gym_pour.scene.LABELS[name] for name in OBJECTS}
        self._last = {name: np.asarray(obs[f"particles.{name}"]) for name in OBJECTS}
        visible = {name: n for name, n in SEEDED_PARTICLES.items() if masks[name].any()}
        self._tracker = PixelTracker(camera, self.config, seed=int(self._rng.integers(2**31)))
        seeded = self._tracker.start(rgb, self._depth(depth), masks, visible) if visible else {}
        info["tracked_valid"] = {name: int(seeded[name][1].sum()) if name in seeded else 0 for name in OBJECTS}
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        rgb, depth, _ = self.env.unwrapped.render_views(segmentation=False)  # masks: the first frame's only
        readings = self._tracker.step(rgb, self._depth(depth)) if self._tracker.poses else {}
        counts = {}
        for name in OBJECTS:
            points, valid = readings.get(name, (None, np.zeros(0, dtype=bool)))
            counts[name] = int(valid.sum())
            if counts[name] >= MIN_VALID:
                seen = points[valid]
                n = len(self._last[name])
                self._last[name] = seen[self._rng.choice(len(seen), n, replace=len(seen) < n)].astype(np.float32)
            obs[f"particles.{name}"] = self._last[name]
        info["tracked_valid"] = counts
        return obs, reward, terminated, truncated, info
