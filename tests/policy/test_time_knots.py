"""Samples through K knots in time (sample_knots): known answers, projection, the policy path."""

import numpy as np
import pytest
import torch

from lerobot_particle.policy import time_knots as tk


def test_the_spline_passes_its_ends_and_reproduces_constants_and_lines_exactly():
    B = tk.catmull_rom_basis(100, 20)
    assert B.shape == (100, 20)
    np.testing.assert_allclose(B.sum(axis=1), 1.0, atol=1e-12)  # weights of every frame sum to one
    k = np.random.default_rng(0).normal(size=20)
    x = B @ k
    assert x[0] == pytest.approx(k[0]) and x[-1] == pytest.approx(k[-1])
    line = 0.3 - 1.7 * np.linspace(0, 1, 20)  # a line through the knots is a line at every frame
    np.testing.assert_allclose(B @ line, 0.3 - 1.7 * np.linspace(0, 1, 100), atol=1e-12)


def test_knots_are_a_projection_and_fit_a_smooth_motion_closely():
    t = torch.linspace(0, 1, 100, dtype=torch.float64)
    smooth = torch.stack([torch.sin(3 * t), 0.5 * t**2 - 0.2 * torch.cos(5 * t)])  # (2, T)
    knots = tk.to_knots(smooth, 20)
    assert knots.shape == (2, 20)
    rebuilt = tk.from_knots(knots, 100)
    assert float((rebuilt - smooth).abs().max()) < 1e-3
    # fitting what the spline already is returns it unchanged
    torch.testing.assert_close(tk.from_knots(tk.to_knots(rebuilt, 20), 100), rebuilt, atol=1e-12, rtol=0)
    # frame-to-frame noise cannot pass: the spline of noisy knots moves far less per frame than noise does
    noise = torch.randn(9, 100, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    per_frame = tk.from_knots(tk.to_knots(noise, 20), 100).diff(dim=-1).abs().mean()
    assert float(per_frame) < 0.3 * float(noise.diff(dim=-1).abs().mean())
    with pytest.raises(ValueError, match="knots"):
        tk.catmull_rom_basis(10, 20)


def test_a_knot_policy_trains_and_plans_smooth_rigid_candidates(tiny_meta):
    from policy_helpers import make_tiny_policy
    from test_policy import _batch

    from lerobot_particle.policy import ParticleDiffusionConfig, ParticlePolicyError

    policy = make_tiny_policy(tiny_meta, trajectory_representation="rigid", sample_knots=20, num_candidates=3)
    assert policy.model.sample_length == 20
    policy.train()
    loss, _ = policy.forward(_batch(tiny_meta, (0, 1, 2)))
    loss.backward()
    assert torch.isfinite(loss)
    policy.eval()
    batch = _batch(tiny_meta, (3,))
    moving, target = batch["observation.particles.bottle"], batch["observation.particles.cup"]
    tracks = policy.generate_tracks(moving, target, batch["task"], 3, generator=torch.Generator().manual_seed(0))
    assert tracks.shape == (1, 3, 100, 25, 3)
    torch.testing.assert_close(tracks[0, :, 0], moving.expand(3, 25, 3).to(tracks), atol=1e-5, rtol=0)
    # the centroid path lies on the spline: refitting its knots does not change it
    centroid = tracks[0].mean(dim=2).transpose(1, 2).double()  # (3, 3, T)
    torch.testing.assert_close(tk.from_knots(tk.to_knots(centroid, 20), 100), centroid, atol=1e-5, rtol=0)
    # the free-point model takes knots too
    points = make_tiny_policy(tiny_meta, trajectory_representation="points", sample_knots=20, num_candidates=2)
    assert points.generate_tracks(moving, target, batch["task"], 2).shape == (1, 2, 100, 25, 3)
    for bad in (2, 101, 30):  # too few, more than T, not divisible by 2^halvings of the 1D UNet
        with pytest.raises(ParticlePolicyError, match="sample_knots"):
            ParticleDiffusionConfig(device="cpu", sample_knots=bad)
