
import numpy as np
import pytest

from lerobot_particle.geometry import (
    GeometryError,
    apply_similarity,
    augment_observation,
    augment_trajectory,
    synthetic_pour,
    trajectory_features,
)


def test_augment_observation_scales_volume_in_range_and_is_seeded(rng):
    pts = rng.normal(size=(500, 3)) * 0.05 + 1.0
    for seed in range(20):
        out = augment_observation(pts, np.random.default_rng(seed), noise_fraction=0.0)
        scale = np.linalg.norm(out - out.mean(0), axis=1).sum() / np.linalg.norm(pts - pts.mean(0), axis=1).sum()
        assert 0.9 ** (1 / 3) - 1e-9 <= scale <= 1.1 ** (1 / 3) + 1e-9
        np.testing.assert_allclose(out.mean(0), pts.mean(0), atol=1e-12)
    a = augment_observation(pts, np.random.default_rng(7))
    np.testing.assert_array_equal(a, augment_observation(pts, np.random.default_rng(7)))


def test_augment_observation_noise_is_one_percent_of_the_radius(rng):
    pts = rng.normal(size=(5000, 3))
    out = augment_observation(pts, rng, volume_range=(1.0, 1.0))
    rms = np.sqrt(((pts - pts.mean(0)) ** 2).sum(1).mean())
    assert np.std(out - pts) == pytest.approx(0.01 * rms, rel=0.05)


def test_augment_trajectory_keeps_the_cup_fixed_and_the_pour_a_pour():
    track, cup = synthetic_pour(np.random.default_rng(2), T=40, n_bottle=60)
    centre = cup.mean(0)
    out, S = augment_trajectory(track, cup, np.random.default_rng(5), scale_range=(1.0, 1.0), return_transform=True)
    np.testing.assert_allclose(apply_similarity(centre, S), centre, atol=1e-12)
    np.testing.assert_allclose(apply_similarity(track, S), out)
    # a rotation about the vertical through the cup leaves distance and angles unchanged
    f0 = trajectory_features(track, cup)
    f1 = trajectory_features(out, apply_similarity(cup, S))
    np.testing.assert_allclose(f0, f1, atol=1e-9)
    # heights do not change under rotation about the vertical
    np.testing.assert_allclose(out[..., 2], track[..., 2], atol=1e-12)


def test_augment_trajectory_scales_isotropically_about_the_cup():
    track, cup = synthetic_pour(np.random.default_rng(2), T=20, n_bottle=30)
    centre = cup.mean(0)
    out = augment_trajectory(track, centre, np.random.default_rng(0), angle_range=(0, 0), scale_range=(1.2, 1.2))
    np.testing.assert_allclose(out - centre, 1.2 * (track - centre), atol=1e-12)


def test_augment_trajectory_rejects_bad_ranges(rng):
    track, cup = synthetic_pour(rng, T=10, n_bottle=10)
    with pytest.raises(GeometryError, match="scale_range"):
        augment_trajectory(track, cup, rng, scale_range=(1.1, 0.9))
