"""A sample through K knots in time, for ``sample_knots`` > 0: trajectories smooth by construction.

The model then denoises K values per channel instead of one per trajectory frame; the T frames
are a uniform Catmull-Rom spline through the knots (C¹, it passes through every knot, the first
and last frame are the first and last knot). Training targets are the least-squares knots of
each demonstration. Whatever the model's residual noise, it cannot add frame-to-frame jitter:
it can only move the knots. (The thesis samples every frame; its trajectories are smoothed
afterwards.) Batched torch on the last axis; no units (the sample's own).
"""

from __future__ import annotations

import functools

import numpy as np
import torch
from torch import Tensor


@functools.lru_cache(maxsize=16)
def catmull_rom_basis(frames: int, knots: int) -> np.ndarray:
    """(frames, knots) B with x = B @ k: the uniform Catmull-Rom spline through ``knots`` values,
    evaluated at ``frames`` evenly spaced times (frame 0 = knot 0, the last frame = the last knot).
    The end segments use linearly extrapolated ghost knots."""
    if knots < 2 or frames < knots:
        raise ValueError(f"a spline needs 2 <= knots <= frames, got knots={knots}, frames={frames}")
    B = np.zeros((frames, knots))
    u = np.arange(frames) * (knots - 1) / (frames - 1)
    seg = np.minimum(np.floor(u).astype(int), knots - 2)
    tau = u - seg
    w = np.stack([(-tau**3 + 2 * tau**2 - tau) / 2, (3 * tau**3 - 5 * tau**2 + 2) / 2,
                  (-3 * tau**3 + 4 * tau**2 + tau) / 2, (tau**3 - tau**2) / 2], axis=1)
    for f in range(frames):
        for j, weight in zip(range(seg[f] - 1, seg[f] + 3), w[f]):
            if j < 0:  # ghost P_-1 = 2 P_0 - P_1
                B[f, 0] += 2 * weight
                B[f, 1] -= weight
            elif j >= knots:  # ghost P_K = 2 P_{K-1} - P_{K-2}
                B[f, knots - 1] += 2 * weight
                B[f, knots - 2] -= weight
            else:
                B[f, j] += weight
    return B


def _basis(frames: int, knots: int, like: Tensor, inverse: bool) -> Tensor:
    B = catmull_rom_basis(frames, knots)
    return torch.as_tensor(np.linalg.pinv(B) if inverse else B, dtype=like.dtype, device=like.device)


def to_knots(x: Tensor, knots: int) -> Tensor:
    """The least-squares knots (..., K) of trajectories sampled at every frame (..., T)."""
    return x @ _basis(x.shape[-1], knots, x, inverse=True).T


def from_knots(k: Tensor, frames: int) -> Tensor:
    """Trajectories at every frame (..., T) from their knots (..., K)."""
    return k @ _basis(frames, k.shape[-1], k, inverse=False).T
