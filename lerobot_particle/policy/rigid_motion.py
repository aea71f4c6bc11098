"""The held object's motion as a rigid transform per frame, for ``trajectory_representation="rigid"``.

The thesis generates free points (3 x N x T); a rigid object's generated cloud then deforms a
little from frame to frame, which Kabsch reads as rotation (thesis 5.3). Here the model can
instead generate, per frame t, the displacement of the cloud's centroid d_t (metres, scaled
to about [-1, 1]) and the rotation R_t as its first two columns (the continuous 6-D
representation of Zhou et al., 2019): 9 channels x T. The track is then rebuilt from the
*observed* first cloud, x_t = R_t (x_0 - c_0) + c_0 + d_t: rigid, and exact at t = 0.
Batched torch; all frames z up, metres.
"""

from __future__ import annotations

import torch
from torch import Tensor

#: channels of one frame: centroid displacement (3) + the rotation's first two columns (6)
RIGID_CHANNELS = 9


def kabsch_rotations(src: Tensor, dst: Tensor) -> Tensor:
    """Best rotations R (..., 3, 3) with dst - mean(dst) ≈ R (src - mean(src)), for point sets (..., N, 3)."""
    a = src - src.mean(dim=-2, keepdim=True)
    b = dst - dst.mean(dim=-2, keepdim=True)
    H = a.transpose(-1, -2) @ b  # (..., 3, 3)
    U, _, Vh = torch.linalg.svd(H)
    V = Vh.transpose(-1, -2)
    d = torch.sign(torch.linalg.det(V @ U.transpose(-1, -2)))
    D = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), torch.where(d == 0, torch.ones_like(d), d)], -1))
    return V @ D @ U.transpose(-1, -2)


def rotation_from_6d(six: Tensor) -> Tensor:
    """Rotations (..., 3, 3) from two (not necessarily orthonormal) columns (..., 6) by Gram-Schmidt."""
    a1, a2 = six[..., :3], six[..., 3:]
    b1 = torch.nn.functional.normalize(a1, dim=-1, eps=1e-8)
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1, eps=1e-8)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def motion_from_track(track: Tensor, translation_scale_m: Tensor) -> Tensor:
    """A track (B, T, N, 3) → its rigid motion relative to frame 0 as the model's sample (B, 9, 1, T):
    centroid displacement / ``translation_scale_m`` (3,) and R_t's first two columns."""
    B, T, N, _ = track.shape
    R = kabsch_rotations(track[:, :1].expand(B, T, N, 3), track)  # (B, T, 3, 3)
    centroid = track.mean(dim=2)  # (B, T, 3)
    d = (centroid - centroid[:, :1]) / translation_scale_m
    six = torch.cat([R[..., :, 0], R[..., :, 1]], dim=-1)  # (B, T, 6)
    return torch.cat([d, six], dim=-1).permute(0, 2, 1)[:, :, None, :]


def track_from_motion(motion: Tensor, translation_scale_m: Tensor, cloud0: Tensor) -> Tensor:
    """The model's sample (B, 9, 1, T) applied to the observed first clouds (B, N, 3): the track
    (B, T, N, 3), rigid; frame 0 is ``cloud0`` exactly (the sample is taken relative to its frame 0)."""
    m = motion[:, :, 0, :].permute(0, 2, 1)  # (B, T, 9)
    d = m[..., :3] * translation_scale_m
    R = rotation_from_6d(m[..., 3:])  # (B, T, 3, 3)
    R = R @ R[:, :1].transpose(-1, -2)  # relative to the generated frame 0
    d = d - d[:, :1]
    c0 = cloud0.mean(dim=1, keepdim=True)  # (B, 1, 3)
    return torch.einsum("btij,bnj->btni", R, cloud0 - c0) + (c0 + d)[:, :, None, :]
