"""Object masks from one RGB-D frame without a segmentation buffer or learned weights.

:class:`TablePlaneSegmenter` (a :class:`~lerobot_particle.data.perception.Segmenter`):

1. the depth frame lifted to the world (camera model, metres);
2. the table: the plane with the most points within ``plane_tolerance_m`` (RANSAC);
3. what stands on it: points between ``min_height_m`` and ``max_height_m`` above the plane,
   over the table's extent (the plane's own points' bounding box);
4. objects: connected components of that mask, opened by a pixel (with ``depth_edge_m``, first cut
   along depth edges, neighbouring pixels more apart than that: a hand in front of the bottle
   comes apart, but so does a cup's rim from its inside);
   components under ``min_pixels`` are dropped, the others grown back by a pixel;
5. names: the ``len(objects)`` largest components, ordered by their height above the table and
   named tallest first (the thesis' scene: the bottle stands taller than the cup).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import CameraModel, lift_uvd
from .errors import ParticleDataError


@dataclass
class TablePlaneSegmenter:
    camera: CameraModel
    objects: tuple = ("bottle", "cup")  # named from the tallest component down
    plane_tolerance_m: float = 0.005
    min_height_m: float = 0.004
    max_height_m: float = 0.40
    depth_edge_m: float | None = None  # cut along depth edges this large (None: no cut)
    min_pixels: int = 30
    ransac_iterations: int = 200
    seed: int = 0

    def _plane(self, points: np.ndarray) -> tuple[np.ndarray, float]:
        """(unit normal n, offset d) of the plane n·x = d with the most points within tolerance;
        the normal points to the camera's side (up for a table seen from above)."""
        rng = np.random.default_rng(self.seed)
        sample = points[rng.choice(len(points), min(len(points), 6000), replace=False)]
        best, best_count = None, -1
        for _ in range(self.ransac_iterations):
            a, b, c = sample[rng.choice(len(sample), 3, replace=False)]
            n = np.cross(b - a, c - a)
            if np.linalg.norm(n) < 1e-9:
                continue
            n /= np.linalg.norm(n)
            count = int((np.abs(sample @ n - n @ a) < self.plane_tolerance_m).sum())
            if count > best_count:
                best, best_count = (n, float(n @ a)), count
        if best is None:
            raise ParticleDataError("TablePlaneSegmenter: no plane in the depth frame (every sample is degenerate)")
        n, d = best
        inliers = np.abs(sample @ n - d) < self.plane_tolerance_m
        centroid = sample[inliers].mean(axis=0)  # least-squares refit on the inliers
        _, _, vt = np.linalg.svd(sample[inliers] - centroid)
        n = vt[2]
        if n @ (self.camera.T_world_cam[:3, 3] - centroid) < 0:
            n = -n
        return n, float(n @ centroid)

    def segment(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> dict[str, np.ndarray]:
        import cv2

        if depth is None:
            raise ParticleDataError("TablePlaneSegmenter needs the depth frame (metres)")
        depth = np.asarray(depth, dtype=np.float64)
        h, w = depth.shape
        if (w, h) != (self.camera.width, self.camera.height):
            raise ParticleDataError(f"depth frame {w}x{h} does not fit the camera's {self.camera.width}x"
                                    f"{self.camera.height}")
        vs, us = np.mgrid[0:h, 0:w]
        valid = np.isfinite(depth) & (depth > 0) & (depth < 10.0)
        if valid.sum() < 100:
            raise ParticleDataError("TablePlaneSegmenter: fewer than 100 valid depth pixels")
        uvd = np.stack([us[valid], vs[valid], depth[valid]], axis=1).astype(np.float64)
        points = lift_uvd(uvd, self.camera)
        n, d = self._plane(points)
        height = np.full((h, w), np.nan)
        height[valid] = points @ n - d
        on_plane = valid.copy()
        on_plane[valid] = np.abs(height[valid]) < self.plane_tolerance_m
        # the table's extent: where its own points lie, in the plane's coordinates
        e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        coords = np.full((h, w, 2), np.nan)
        coords[valid] = np.stack([points @ e1, points @ e2], axis=1)
        lo, hi = np.nanpercentile(coords[on_plane], 1, axis=0), np.nanpercentile(coords[on_plane], 99, axis=0)
        over_table = np.all((coords >= lo) & (coords <= hi), axis=2)
        standing = (valid & (height > self.min_height_m) & (height < self.max_height_m) & over_table).astype(np.uint8)
        # cut along depth edges, so that touching objects at different depths come apart
        edge = np.zeros((h, w), bool)
        jump = np.inf if self.depth_edge_m is None else self.depth_edge_m
        dz_x = np.abs(np.diff(depth, axis=1)) > jump
        dz_y = np.abs(np.diff(depth, axis=0)) > jump
        edge[:, 1:] |= dz_x
        edge[1:, :] |= dz_y
        uncut = standing.copy()
        if self.depth_edge_m is not None:
            standing[edge] = 0
        standing = cv2.morphologyEx(standing, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        count, comp, stats, _ = cv2.connectedComponentsWithStats(standing, connectivity=4)
        big = [k for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= self.min_pixels]
        big.sort(key=lambda k: -stats[k, cv2.CC_STAT_AREA])
        if len(big) < len(self.objects):
            raise ParticleDataError(f"TablePlaneSegmenter: {len(big)} object(s) stand on the table, expected "
                                    f"{len(self.objects)} ({', '.join(self.objects)}); give masks as PNG files instead")
        chosen = big[:len(self.objects)]
        tops = {k: float(np.nanpercentile(height[comp == k], 98)) for k in chosen}
        chosen.sort(key=lambda k: -tops[k])
        kernel = np.ones((3, 3), np.uint8)  # each mask grows back over its cut and opened border
        masks = {}
        for name, k in zip(self.objects, chosen, strict=True):
            grown = cv2.dilate((comp == k).astype(np.uint8), kernel).astype(bool) & uncut.astype(bool)
            masks[name] = grown
        return masks
