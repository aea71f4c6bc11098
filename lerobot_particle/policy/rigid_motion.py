"""The held object's motion as a rigid transform per frame, for ``trajectory_representation="rigid"``.

The thesis generates free points (3 x N x T); a rigid object's generated cloud then deforms a
little from frame to frame, which Kabsch reads as rotation (thesis 5.3). Here the model can
instead generate, per frame t, the displacement d_t of a reference point c_0 of the first cloud
(metres, scaled to about [-1, 1]) and the rotation R_t as its first two columns (the continuous 6-D
representation of Zhou et al., 2019): 9 channels x T. The track is then rebuilt from the
*observed* first cloud, x_t = R_t (x_0 - c_0) + c_0 + d_t: rigid, and exact at t = 0.
Batched torch; all frames z up, metres.

The point the motion turns about, c_0, is the ``reference`` (:data:`RIGID_REFERENCES`):
``"centroid"`` the first cloud's centroid, ``"axis"`` that centroid moved onto the object's
symmetry axis (:func:`symmetry_axis_points`), ``"axis_middle"`` the point on that axis halfway
between the cloud's two ends along it. A camera sees the near half of a round object,
so its centroid lies off the axis toward the camera (2.4 cm for gym_pour's bottle), by a vector
fixed in the camera's frame; the training augmentation's rotations about the vertical turn
that vector every way, which hides from the model on which side of the object its points are.
On the axis, the displacement d_t is the object's own, whichever side the camera saw
(docs/policy.md, "What the rigid motion turns about"). Along the axis, the centroid's height
follows which of the visible points the N are (the resampling keeps 25 of gym_pour's ~64),
while the middle of the cloud's extent is set by its two ends and moves less (the same
section). Every error of the point turns with the tilt into an error of the planned opening,
(I - R_t) e.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .errors import ParticlePolicyError

#: channels of one frame: centroid displacement (3) + the rotation's first two columns (6)
RIGID_CHANNELS = 9
#: the point the rigid motion turns about, read from the first cloud (see the module docstring)
RIGID_REFERENCES = ("centroid", "axis", "axis_middle")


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


def symmetry_axis_points(cloud: Tensor, along: str = "centroid") -> Tensor:
    """For clouds (B, N >= 4, 3) on the surface of round objects, in any orientation: a point on
    each object's symmetry axis (B, 3), metres: level with the cloud's centroid (``along=
    "centroid"``) or halfway between the cloud's two ends along the axis (``along="middle"``).

    The axis runs along the cloud's principal direction (the object's length: a bottle is longer
    than it is wide); a least-squares circle (Kasa) fitted to the points projected on the plane
    across it gives where the axis crosses that plane. A cloud whose cross-section shows no round
    wall (the fitted centre further from the centroid than the cloud is wide: a flat face, a
    degenerate cloud) keeps its centroid. The batched torch counterpart of the numpy
    :func:`~lerobot_particle.geometry.vertical_axis_xy` (the same fit, upright objects only),
    for the training step's batches on any device.
    """
    c = cloud.mean(dim=1, keepdim=True)  # (B, 1, 3)
    X = cloud - c
    _, vec = torch.linalg.eigh(X.transpose(1, 2) @ X)  # ascending eigenvalues
    u = vec[..., 2]  # (B, 3) the principal direction
    helper = torch.zeros_like(u)
    helper[:, 0] = 1.0
    helper[u[:, 0].abs() > 0.9] = torch.tensor([0.0, 1.0, 0.0], dtype=u.dtype, device=u.device)
    e1 = torch.nn.functional.normalize(helper - (helper * u).sum(-1, keepdim=True) * u, dim=-1)
    e2 = torch.cross(u, e1, dim=-1)
    a, b = (X * e1[:, None]).sum(-1), (X * e2[:, None]).sum(-1)  # (B, N) across the axis
    A = torch.stack([2 * a, 2 * b, torch.ones_like(a)], dim=-1)  # a² + b² = 2 a ca + 2 b cb + k
    AtA = A.transpose(1, 2) @ A
    Aty = A.transpose(1, 2) @ (a * a + b * b)[..., None]
    sol = torch.linalg.lstsq(AtA, Aty).solution[..., 0]  # (B, 3)
    offset = sol[:, :1] * e1 + sol[:, 1:2] * e2  # (B, 3), across the axis
    width = torch.sqrt(a * a + b * b).amax(dim=1)
    ok = torch.isfinite(offset).all(dim=1) & (offset.norm(dim=1) <= width)
    point = c[:, 0] + torch.where(ok[:, None], offset, torch.zeros_like(offset))
    if along == "centroid":
        return point
    if along != "middle":
        raise ParticlePolicyError(f"symmetry_axis_points: along={along!r}, expected 'centroid' or 'middle'")
    s = (X * u[:, None]).sum(-1)  # (B, N) along the axis; either sign of u gives the same middle
    return point + 0.5 * (s.amax(dim=1) + s.amin(dim=1))[:, None] * u


def reference_points(cloud: Tensor, reference: str) -> Tensor:
    """The point (B, 3) the rigid motion of clouds (B, N, 3) turns about: :data:`RIGID_REFERENCES`."""
    if reference == "centroid":
        return cloud.mean(dim=1)
    if reference == "axis":
        return symmetry_axis_points(cloud)
    if reference == "axis_middle":
        return symmetry_axis_points(cloud, along="middle")
    raise ParticlePolicyError(f"rigid reference {reference!r}: expected one of {RIGID_REFERENCES}")


def reference_displacements(track: Tensor, reference: str = "centroid") -> tuple[Tensor, Tensor]:
    """A track (B, T, N, 3) → its Kabsch rotations from frame 0 (B, T, 3, 3) and the displacement
    (B, T, 3), metres, of the body-fixed point that is :func:`reference_points` at frame 0."""
    B, T, N, _ = track.shape
    R = kabsch_rotations(track[:, :1].expand(B, T, N, 3), track)  # (B, T, 3, 3)
    centroid = track.mean(dim=2)  # (B, T, 3)
    if reference == "centroid":
        return R, centroid - centroid[:, :1]
    p0 = reference_points(track[:, 0], reference)  # (B, 3)
    p = torch.einsum("btij,bj->bti", R, p0 - centroid[:, 0]) + centroid  # carried with the cloud
    return R, p - p0[:, None]


def motion_from_track(track: Tensor, translation_scale_m: Tensor, reference: str = "centroid") -> Tensor:
    """A track (B, T, N, 3) → its rigid motion relative to frame 0 as the model's sample (B, 9, 1, T):
    the reference point's displacement / ``translation_scale_m`` (3,) and R_t's first two columns."""
    R, d = reference_displacements(track, reference)
    six = torch.cat([R[..., :, 0], R[..., :, 1]], dim=-1)  # (B, T, 6)
    return torch.cat([d / translation_scale_m, six], dim=-1).permute(0, 2, 1)[:, :, None, :]


def track_from_motion(motion: Tensor, translation_scale_m: Tensor, cloud0: Tensor, reference: str = "centroid") -> Tensor:
    """The model's sample (B, 9, 1, T) applied to the observed first clouds (B, N, 3): the track
    (B, T, N, 3), rigid, turning about ``reference`` of ``cloud0``; frame 0 is ``cloud0`` exactly
    (the sample is taken relative to its frame 0)."""
    m = motion[:, :, 0, :].permute(0, 2, 1)  # (B, T, 9)
    d = m[..., :3] * translation_scale_m
    R = rotation_from_6d(m[..., 3:])  # (B, T, 3, 3)
    R = R @ R[:, :1].transpose(-1, -2)  # relative to the generated frame 0
    d = d - d[:, :1]
    p0 = reference_points(cloud0, reference)[:, None]  # (B, 1, 3)
    return torch.einsum("btij,bnj->btni", R, cloud0 - p0) + (p0 + d)[:, :, None, :]


def check_reach(track: Tensor, translation_scale_m: Tensor, config) -> None:
    """Refuse training tracks (B, T, N, 3), before augmentation, whose reference point moves further
    than the sample's clip range can hold at ``rigid_translation_scale_m`` (sampling would clamp it);
    the fix names the scale that would. The augmentation's rotation and up-scaling may carry a
    displacement a little past it; sampling clips that to the range."""
    import numpy as np

    _, d = reference_displacements(track, config.rigid_reference_point)  # (B, T, 3)
    reach = (d.abs() / translation_scale_m).amax(dim=(0, 1))
    if config.clip_sample and float(reach.max()) > config.clip_sample_range:
        scale = np.asarray(config.rigid_translation_scale_m)
        need = np.maximum(scale, 1.1 * scale * reach.cpu().double().numpy() / config.clip_sample_range)
        raise ParticlePolicyError(
            f"a training track moves its {config.rigid_reference_point} point up to {float(reach.max()):.2f}x "
            f"rigid_translation_scale_m={tuple(float(v) for v in scale)} m, beyond the sample's clip range; pass "
            f"--policy.rigid_translation_scale_m='[{need[0]:.2f}, {need[1]:.2f}, {need[2]:.2f}]'")
