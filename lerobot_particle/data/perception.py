"""Perception of thesis 4.2: first-frame object masks -> particles seeded in a uniform pattern.

A :class:`Segmenter` maps an RGB(-D) frame to one boolean mask per object name. Built in:

- :class:`LabelSegmenter`: masks from a label image (the simulator's segmentation);
- :class:`YoloWorldSamSegmenter`: open-vocabulary detection (YOLO-World) + Segment Anything,
  as in the thesis; needs the optional extra ``pip install lerobot_policy_particle[perception]``
  and local weight files (nothing is downloaded).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from .camera import CameraModel, lift_uvd
from .errors import ParticleDataError


@runtime_checkable
class Segmenter(Protocol):
    """``segment(rgb (H, W, 3) uint8, depth (H, W) m or None) -> {object: mask (H, W) bool}``."""

    def segment(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> dict[str, np.ndarray]: ...


class LabelSegmenter:
    """Masks from an integer label image, e.g. MuJoCo's segmentation rendering.

    ``labels_by_object`` maps object name -> label value; call :meth:`set_labels` with the
    frame's label image before :meth:`segment`.
    """

    def __init__(self, labels_by_object: dict[str, int]):
        if not labels_by_object:
            raise ParticleDataError("LabelSegmenter: give at least one object -> label")
        self.labels_by_object = dict(labels_by_object)
        self._labels: np.ndarray | None = None

    def set_labels(self, labels: np.ndarray) -> LabelSegmenter:
        self._labels = np.asarray(labels)
        return self

    def segment(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> dict[str, np.ndarray]:
        if self._labels is None or self._labels.shape[:2] != np.asarray(rgb).shape[:2]:
            raise ParticleDataError("LabelSegmenter: call set_labels() with this frame's (H, W) label image first")
        return {name: self._labels == value for name, value in self.labels_by_object.items()}


class YoloWorldSamSegmenter:
    """Thesis 4.2: YOLO-World finds each named object, SAM segments its box.

    ``yolo_weights`` and ``sam_weights`` are local checkpoint files (e.g. ``yolov8s-worldv2.pt``
    and ``sam_b.pt`` for the ``ultralytics`` package); nothing is fetched at run time.
    """

    def __init__(self, object_prompts: dict[str, str], yolo_weights, sam_weights, *, min_confidence: float = 0.1):
        try:
            from ultralytics import SAM, YOLOWorld
        except ImportError as exc:
            raise ParticleDataError(
                "YoloWorldSamSegmenter needs the optional 'ultralytics' package: "
                "pip install 'lerobot_policy_particle[perception]'"
            ) from exc
        for label, path in (("yolo_weights", yolo_weights), ("sam_weights", sam_weights)):
            if not Path(path).is_file():
                raise ParticleDataError(f"{label}: {path} not found; download the weights once and pass their path")
        self.object_prompts = dict(object_prompts)
        self.detector = YOLOWorld(str(yolo_weights))
        self.detector.set_classes(list(self.object_prompts.values()))
        self.segmenter = SAM(str(sam_weights))
        self.min_confidence = float(min_confidence)

    def segment(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> dict[str, np.ndarray]:
        bgr = np.ascontiguousarray(np.asarray(rgb)[..., ::-1])
        det = self.detector.predict(bgr, conf=self.min_confidence, verbose=False)[0]
        masks = {}
        classes = det.boxes.cls.cpu().numpy().astype(int)
        conf = det.boxes.conf.cpu().numpy()
        boxes = det.boxes.xyxy.cpu().numpy()
        for k, name in enumerate(self.object_prompts):
            hits = np.flatnonzero(classes == k)
            if hits.size == 0:
                raise ParticleDataError(f"YOLO-World found no {self.object_prompts[name]!r} (object {name!r}) in the frame")
            box = boxes[hits[np.argmax(conf[hits])]]
            seg = self.segmenter(bgr, bboxes=[box.tolist()], verbose=False)[0]
            masks[name] = seg.masks.data[0].cpu().numpy().astype(bool)
        return masks


def seed_pixels_in_mask(mask: np.ndarray, n: int) -> np.ndarray:
    """About ``n`` pixels (u, v) on a regular grid inside ``mask``: the uniform pattern of 4.2.

    The grid step is chosen so that close to ``n`` grid pixels fall inside the mask; exactly
    ``n`` are returned (evenly spaced among the grid hits). Raises for an empty mask.
    """
    mask = np.asarray(mask, dtype=bool)
    area = int(mask.sum())
    if mask.ndim != 2 or area == 0:
        raise ParticleDataError(f"mask: expected a non-empty (H, W) boolean mask, got shape {mask.shape} with {area} pixels")
    if n < 1:
        raise ParticleDataError(f"n: expected a positive particle count, got {n}")
    step = max(1, int(math.floor(math.sqrt(area / n))))
    while True:
        rows, cols = np.nonzero(mask[::step, ::step])
        if rows.size >= n or step == 1:
            break
        step -= 1
    rows, cols = rows * step, cols * step
    # evenly spaced among the grid hits (a mask smaller than n pixels repeats some)
    idx = np.round(np.linspace(0, rows.size - 1, n)).astype(int)
    return np.stack([cols[idx], rows[idx]], axis=1).astype(np.float64)


def seed_particles(masks: dict[str, np.ndarray], depth: np.ndarray, camera: CameraModel,
                   n_by_object: dict[str, int]) -> dict[str, np.ndarray]:
    """First-frame particles per object: grid pixels in its mask lifted with depth (world, m).

    Particles on invalid depth come back as NaN rows (the tracker's validity will say so).
    """
    depth = np.asarray(depth, dtype=np.float64)
    out = {}
    for name, n in n_by_object.items():
        if name not in masks:
            raise ParticleDataError(f"segmenter returned no mask for object {name!r}; it returned {sorted(masks)}")
        uv = seed_pixels_in_mask(masks[name], n)
        d = depth[uv[:, 1].astype(int), uv[:, 0].astype(int)]
        out[name] = lift_uvd(np.concatenate([uv, d[:, None]], axis=1), camera)
    return out
