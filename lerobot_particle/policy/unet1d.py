"""1D temporal UNet with FiLM conditioning (Chi et al., Diffusion Policy), the compact backbone
of the particle policy: input (B, C = 3N, T), the particles' coordinates as channels."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn


class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, x: Tensor) -> Tensor:
        half = self.dim // 2
        freq = torch.exp(torch.arange(half, device=x.device) * -(math.log(10000) / (half - 1)))
        emb = x.float()[:, None] * freq[None, :]
        return torch.cat([emb.sin(), emb.cos()], dim=-1)


class Conv1dBlock(nn.Sequential):
    """Conv1d → GroupNorm → Mish."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, n_groups: int):
        super().__init__(nn.Conv1d(in_channels, out_channels, kernel_size, padding=kernel_size // 2),
                         nn.GroupNorm(n_groups, out_channels), nn.Mish())


class ConditionalResidualBlock1D(nn.Module):
    """Two conv blocks; the condition modulates the first one's output by FiLM (scale and bias)."""

    def __init__(self, in_channels: int, out_channels: int, cond_dim: int, kernel_size: int, n_groups: int, film_scale: bool):
        super().__init__()
        self.film_scale = film_scale
        self.out_channels = out_channels
        self.conv1 = Conv1dBlock(in_channels, out_channels, kernel_size, n_groups)
        self.cond_encoder = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, out_channels * (2 if film_scale else 1)))
        self.conv2 = Conv1dBlock(out_channels, out_channels, kernel_size, n_groups)
        self.residual = nn.Conv1d(in_channels, out_channels, 1) if in_channels != out_channels else nn.Identity()

    def forward(self, x: Tensor, cond: Tensor) -> Tensor:
        out = self.conv1(x)
        film = self.cond_encoder(cond)[:, :, None]
        if self.film_scale:
            scale, bias = film[:, : self.out_channels], film[:, self.out_channels :]
            out = scale * out + bias
        else:
            out = out + film
        return self.conv2(out) + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """UNet over time: input (B, C = 3N, T); global condition = [step embedding, c] by FiLM.

    Chi et al.'s ConditionalUnet1D, with one change: every resolution's skip connection is
    used (Chi's drops the full-resolution one), so that full-resolution detail — the noise
    ε of an ε-prediction at full resolution — need not pass the downsampled bottleneck.
    """

    def __init__(self, input_dim: int, cond_dim: int, down_dims: Sequence[int], kernel_size: int = 5, n_groups: int = 8,
                 step_embed_dim: int = 128, film_scale: bool = True):
        super().__init__()
        self.step_encoder = nn.Sequential(SinusoidalPosEmb(step_embed_dim), nn.Linear(step_embed_dim, 4 * step_embed_dim),
                                          nn.Mish(), nn.Linear(4 * step_embed_dim, step_embed_dim))
        gdim = step_embed_dim + cond_dim
        dims = [input_dim, *down_dims]
        in_out = list(zip(dims[:-1], dims[1:]))

        def block(d_in: int, d_out: int) -> ConditionalResidualBlock1D:
            return ConditionalResidualBlock1D(d_in, d_out, gdim, kernel_size, n_groups, film_scale)

        self.down = nn.ModuleList()
        for i, (d_in, d_out) in enumerate(in_out):
            last = i == len(in_out) - 1
            self.down.append(nn.ModuleList([block(d_in, d_out), block(d_out, d_out),
                                             nn.Conv1d(d_out, d_out, 3, 2, 1) if not last else nn.Identity()]))
        self.mid = nn.ModuleList([block(down_dims[-1], down_dims[-1]), block(down_dims[-1], down_dims[-1])])
        self.up = nn.ModuleList()
        for d_in, d_out in reversed(in_out[1:]):  # d_in: the skip's width at the finer resolution
            self.up.append(nn.ModuleList([nn.ConvTranspose1d(d_out, d_out, 4, 2, 1), block(d_out + d_in, d_in), block(d_in, d_in)]))
        self.final = nn.Sequential(Conv1dBlock(down_dims[0], down_dims[0], kernel_size, n_groups),
                                   nn.Conv1d(down_dims[0], input_dim, 1))

    def forward(self, x: Tensor, timesteps: Tensor, cond: Tensor) -> Tensor:
        if timesteps.ndim == 0:
            timesteps = timesteps.expand(x.shape[0])
        gc = torch.cat([self.step_encoder(timesteps), cond], dim=-1)
        skips = []
        for res1, res2, down in self.down:
            x = res2(res1(x, gc), gc)
            skips.append(x)
            x = down(x)
        for m in self.mid:
            x = m(x, gc)
        skips.pop()  # the coarsest level's output is x itself
        for up, res1, res2 in self.up:
            x = torch.cat([up(x), skips.pop()], dim=1)
            x = res2(res1(x, gc), gc)
        return self.final(x)
