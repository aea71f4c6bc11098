"""Batched torch twin of :mod:`lerobot_particle.geometry.augmentation` (thesis 4.3.1), for the
training step. Same transforms, same conventions (z up, metres); tested against numpy."""

from __future__ import annotations

import torch
from torch import Tensor


def vertical_rotation(angle_rad: Tensor) -> Tensor:
    """Rotations (B, 3, 3) about +z by ``angle_rad`` (B,)."""
    c, s = torch.cos(angle_rad), torch.sin(angle_rad)
    zero, one = torch.zeros_like(c), torch.ones_like(c)
    return torch.stack([c, -s, zero, s, c, zero, zero, zero, one], dim=-1).reshape(-1, 3, 3)


def similarity_about(centre: Tensor, angle_rad: Tensor, scale: Tensor) -> tuple[Tensor, Tensor]:
    """Batched :func:`geometry.similarity_about`: rotation about the vertical through
    ``centre`` (B, 3), then isotropic ``scale`` (B,) about it. Returns ``(A (B,3,3), b (B,3))``
    with x ↦ A x + b."""
    A = scale[:, None, None] * vertical_rotation(angle_rad)
    b = centre - torch.einsum("bij,bj->bi", A, centre)
    return A, b


def apply_similarity(points: Tensor, A: Tensor, b: Tensor) -> Tensor:
    """Apply per-sample similarities to points (B, ..., 3)."""
    shape = points.shape
    flat = points.reshape(shape[0], -1, 3)
    return (torch.einsum("bij,bnj->bni", A, flat) + b[:, None, :]).reshape(shape)


def uniform(low: float, high: float, n: int, like: Tensor, generator: torch.Generator | None = None) -> Tensor:
    return low + (high - low) * torch.rand(n, device=like.device, dtype=like.dtype, generator=generator)


def random_trajectory_similarity(centre: Tensor, angle_range, scale_range, generator=None) -> tuple[Tensor, Tensor]:
    """Random rotation about the vertical through the cup centre and isotropic scaling
    (thesis 4.3.1, figure 4.8); angles in radians, scales as linear factors."""
    n = centre.shape[0]
    angle = uniform(*angle_range, n, centre, generator)
    scale = uniform(*scale_range, n, centre, generator)
    return similarity_about(centre, angle, scale)


def scale_about_centroid(points: Tensor, linear_scale: Tensor) -> Tensor:
    """Scale each cloud (B, N, 3) about its centroid by ``linear_scale`` (B,)."""
    centroid = points.mean(dim=1, keepdim=True)
    return (points - centroid) * linear_scale[:, None, None] + centroid


def augment_observation(points: Tensor, volume_range, noise_fraction: float, generator=None) -> Tensor:
    """Batched :func:`geometry.augment_observation`: scale each cloud (B, N, 3) about its
    centroid to a volume factor v ~ U(volume_range) (linear factor v^(1/3)), then add per-point
    Gaussian noise of ``noise_fraction`` × the cloud's RMS radius per coordinate."""
    n = points.shape[0]
    linear = uniform(*volume_range, n, points, generator) ** (1.0 / 3.0)
    centroid = points.mean(dim=1, keepdim=True)
    rms = ((points - centroid) ** 2).sum(-1).mean(-1).sqrt()  # (B,)
    noise = torch.randn(points.shape, device=points.device, dtype=points.dtype, generator=generator)
    return scale_about_centroid(points, linear) + noise * (noise_fraction * rms)[:, None, None]
