"""The batched torch augmentation matches the numpy geometry functions."""

import math

import numpy as np
import torch

from lerobot_particle import geometry as g
from lerobot_particle.policy import augmentation as aug


def test_similarity_matches_numpy(rng):
    centre = rng.normal(size=(4, 3))
    angle = rng.uniform(-math.pi, math.pi, 4)
    scale = rng.uniform(0.9, 1.1, 4)
    pts = rng.normal(size=(4, 7, 5, 3))
    A, b = aug.similarity_about(torch.tensor(centre), torch.tensor(angle), torch.tensor(scale))
    out = aug.apply_similarity(torch.tensor(pts), A, b).numpy()
    for i in range(4):
        S = g.similarity_about(centre[i], angle[i], scale[i])
        np.testing.assert_allclose(out[i], g.apply_similarity(pts[i], S), atol=1e-12)


def test_rotation_keeps_cup_and_height():
    centre = torch.zeros(8, 3)
    A, b = aug.random_trajectory_similarity(centre, (-math.pi, math.pi), (1.0, 1.0))
    pts = torch.randn(8, 10, 3, dtype=torch.float32)
    out = aug.apply_similarity(pts, A.float(), b.float())
    torch.testing.assert_close(out[..., 2], pts[..., 2])  # rotation about the vertical
    torch.testing.assert_close(out[..., :2].norm(dim=-1), pts[..., :2].norm(dim=-1))


def test_observation_scaling_matches_volume_range():
    pts = torch.randn(64, 25, 3, dtype=torch.float64)
    out = aug.augment_observation(pts, (0.9, 1.1), 0.0)
    r_in = (pts - pts.mean(1, keepdim=True)).norm(dim=-1).mean(-1)
    r_out = (out - out.mean(1, keepdim=True)).norm(dim=-1).mean(-1)
    ratio = (r_out / r_in) ** 3  # volume factor
    assert float(ratio.min()) >= 0.9 - 1e-9 and float(ratio.max()) <= 1.1 + 1e-9
    torch.testing.assert_close(out.mean(1), pts.mean(1))
