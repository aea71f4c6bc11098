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


def augment_training_sample(traj: Tensor, moving: Tensor, target: Tensor, config) -> tuple[Tensor, Tensor, Tensor]:
    """The training augmentation of thesis 4.3.1 on a batch, cup frame, metres: one random
    rotation about the vertical through the cup and one isotropic scale per sample for the
    track (B, T, N, 3) and both clouds (B, N, 3), then each cloud's volume and point noise."""
    centre = target.mean(dim=1)
    A, b = random_trajectory_similarity(centre, config.trajectory_angle_range, config.trajectory_scale_range)
    traj = apply_similarity(traj, A, b)
    moving = apply_similarity(moving, A, b)
    target = apply_similarity(target, A, b)
    moving = augment_observation(moving, config.observation_volume_range, config.observation_noise_fraction)
    target = augment_observation(target, config.observation_volume_range, config.observation_noise_fraction)
    return traj, moving, target


def shuffle_point_order(traj: Tensor, moving: Tensor, target: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """A random particle order per sample (the random-order ablation of thesis 5.3.1): the
    track (B, T, N, 3) and the moving cloud share one permutation, the target gets its own."""
    B, T, N, _ = traj.shape
    perm = torch.argsort(torch.rand(B, N, device=traj.device), dim=1)
    traj = torch.gather(traj, 2, perm[:, None, :, None].expand(B, T, N, 3))
    moving = torch.gather(moving, 1, perm[:, :, None].expand(B, N, 3))
    perm_t = torch.argsort(torch.rand(B, N, device=traj.device), dim=1)
    target = torch.gather(target, 1, perm_t[:, :, None].expand(B, N, 3))
    return traj, moving, target
