import math

import numpy as np
import pytest

from lerobot_particle.geometry import (
    FeatureStats,
    GeometryError,
    batch_trajectory_features,
    correct_rotation,
    corrected_features,
    cylinder_surface_points,
    fit_feature_stats,
    kabsch_umeyama,
    mahalanobis_select,
    mahalanobis_sq,
    pour_track,
    regularized_inverse,
    relative_angle,
    rotation_angle,
    synthetic_pour,
    trajectory_features,
)


@pytest.fixture
def scene():
    rng = np.random.default_rng(1)
    cup = cylinder_surface_points(100, rng, radius_m=0.05, height_m=0.09)
    bottle = cylinder_surface_points(100, rng, radius_m=0.035, height_m=0.2, base=(0.3, 0.0, 0.0))
    return bottle, cup


def test_features_of_a_known_pour(scene):
    bottle, cup = scene
    track = pour_track(bottle, cup.mean(0), T=100, tilt_rad=math.radians(135))
    d, rot, rel = trajectory_features(track, cup)
    assert math.degrees(rot) == pytest.approx(135.0, abs=1e-6)
    assert math.degrees(rel) == pytest.approx(135.0, abs=2.0)  # cup and bottle both upright at t=0
    centroids = track.mean(axis=1)
    assert d == pytest.approx(np.linalg.norm(centroids - cup.mean(0), axis=1).mean())
    assert 0.1 < d < 0.4  # the Table 4.1 pour magnitude is 0.21 m


def test_features_of_a_pick_are_small(scene):
    bottle, cup = scene
    lift = np.linspace(0, 0.1, 50)[:, None, None] * np.array([0, 0, 1.0])
    d, rot, rel = trajectory_features(bottle[None] + lift, cup)
    assert rot < 1e-9
    assert math.degrees(rel) < 10.0  # noise of a sampled cup's axis (thesis pick: 5.95 ± 6.57°)


def test_features_are_invariant_to_a_rigid_motion_about_the_vertical(scene):
    bottle, cup = scene
    track = pour_track(bottle, cup.mean(0))
    c, s = math.cos(0.7), math.sin(0.7)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    shift = np.array([0.4, -0.2, 0.0])
    np.testing.assert_allclose(
        trajectory_features(track @ Rz.T + shift, cup @ Rz.T + shift), trajectory_features(track, cup), atol=1e-9
    )


def test_fit_stats_and_select_a_planted_best_candidate():
    rng = np.random.default_rng(0)
    feats = rng.normal(size=(200, 3)) * [0.036, 0.22, 0.28] + [0.208, 2.36, 2.30]
    stats = fit_feature_stats({"pour": feats})["pour"]
    np.testing.assert_allclose(stats.mean, feats.mean(0))
    candidates = stats.mean + rng.normal(size=(20, 3)) * [0.2, 1.0, 1.0]
    candidates[13] = stats.mean + [0.001, -0.002, 0.001]
    best, scores = mahalanobis_select(candidates, stats.mean, stats.cov)
    assert best == 13 and scores.shape == (20,)
    assert scores[13] == pytest.approx(mahalanobis_sq(candidates[13:14], stats.mean, stats.cov)[0])


def test_mahalanobis_accounts_for_variance():
    mu, cov = np.zeros(2), np.diag([1.0, 100.0])
    # 5 units along the wide axis is closer than 2 units along the narrow one
    best, scores = mahalanobis_select(np.array([[2.0, 0.0], [0.0, 5.0]]), mu, cov)
    assert best == 1
    np.testing.assert_allclose(scores, [4.0, 0.25])


def test_singular_covariance_is_regularised_not_inverted_blindly():
    cov = np.diag([1.0, 1.0, 0.0])  # a constant feature
    inv = regularized_inverse(cov)
    assert np.all(np.isfinite(inv))
    _, scores = mahalanobis_select(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1e-2]]), np.zeros(3), cov)
    assert np.all(np.isfinite(scores))
    assert scores[1] > scores[0]  # leaving a zero-variance feature is penalised heavily


def test_indefinite_covariance_is_an_error():
    with pytest.raises(GeometryError, match="positive semi-definite"):
        regularized_inverse(np.diag([1.0, -1.0, 1.0]))


def test_fit_stats_needs_two_samples():
    with pytest.raises(GeometryError, match="at least 2"):
        fit_feature_stats({"pick": np.zeros((1, 3))})


def test_feature_stats_round_trip_through_a_dict():
    stats = fit_feature_stats({"pour": np.random.default_rng(0).normal(size=(5, 3))})["pour"]
    back = FeatureStats.from_dict(stats.to_dict())
    np.testing.assert_array_equal(back.mean, stats.mean)
    np.testing.assert_array_equal(back.cov, stats.cov)


def test_batch_features_match_single(scene):
    track, cup = synthetic_pour(np.random.default_rng(3), T=30, n_bottle=25)
    batch = np.stack([track, track + 0.01])
    np.testing.assert_allclose(batch_trajectory_features(batch, cup)[0], trajectory_features(track, cup))


@pytest.mark.parametrize("target_deg", [100.0, 132.0, 150.0])
def test_correct_rotation_hits_the_mean_and_leaves_the_start_alone(scene, target_deg):
    bottle, cup = scene
    track = pour_track(bottle, cup.mean(0), T=100, tilt_rad=math.radians(120))
    out = correct_rotation(track, cup, math.radians(target_deg))
    assert math.degrees(relative_angle(out, cup)) == pytest.approx(target_deg, abs=1e-6)
    np.testing.assert_array_equal(out[:75], track[:75])
    # each frame is moved rigidly about its centroid
    np.testing.assert_allclose(out.mean(axis=1), track.mean(axis=1), atol=1e-12)
    d_in = np.linalg.norm(track[-1, :, None] - track[-1, None], axis=-1)
    d_out = np.linalg.norm(out[-1, :, None] - out[-1, None], axis=-1)
    np.testing.assert_allclose(d_out, d_in, atol=1e-12)
    # the correction ramps in linearly over the final 25 frames
    applied = [math.degrees(rotation_angle(kabsch_umeyama(track[t], out[t])[0])) for t in range(75, 100)]
    delta = abs(target_deg - math.degrees(relative_angle(track, cup)))
    np.testing.assert_allclose(applied, delta * np.arange(1, 26) / 25, atol=1e-6)


def test_correct_rotation_from_parallel_axes(scene):
    bottle, cup = scene
    track = bottle[None] + np.linspace(0, 0.1, 20)[:, None, None] * np.array([0, 0, 1.0])
    out = correct_rotation(track, cup, math.radians(30.0))
    assert math.degrees(relative_angle(out, cup)) == pytest.approx(30.0, abs=1e-6)


def test_corrected_features_are_those_of_the_corrected_tracks(scene):
    """The features of each correction, read without building its track, equal those of the
    track :func:`correct_rotation` builds: a rigid pour, a generated (not quite rigid) one, and
    a track whose axes start parallel."""
    bottle, cup = scene
    rng = np.random.default_rng(4)
    pour = pour_track(bottle, cup.mean(0), T=100, tilt_rad=math.radians(120))
    noisy = pour + rng.normal(0.0, 0.004, pour.shape)
    parallel = bottle[None] + np.linspace(0, 0.1, 20)[:, None, None] * np.array([0, 0, 1.0])
    angles = np.radians([0.0, 30.0, 100.0, 132.0, 150.0, 180.0])
    for track in (pour, noisy, parallel):
        expected = np.stack([trajectory_features(correct_rotation(track, cup, a), cup) for a in angles])
        np.testing.assert_allclose(corrected_features(track, cup, angles), expected, atol=1e-9)


def test_least_d2_correction_picks_the_share_whose_track_scores_least(scene):
    from lerobot_particle.planning.plan import least_d2_correction

    bottle, cup = scene
    rng = np.random.default_rng(5)
    track = pour_track(bottle, cup.mean(0), T=100, tilt_rad=math.radians(110)) + rng.normal(0.0, 0.003, (100, 100, 3))
    for mean_rel in (100.0, 132.0, 170.0):
        stats = FeatureStats(mean=np.array([0.2, math.radians(125), math.radians(mean_rel)]),
                             cov=np.diag([0.02, 0.1, 0.05]) ** 2, count=10)
        goal, theta = math.radians(mean_rel), relative_angle(track, cup)
        tracks = [track] + [correct_rotation(track, cup, float(np.clip(theta + s * (goal - theta), 0, np.pi)))
                            for s in np.arange(1, 11) / 10]
        scores = [mahalanobis_sq(trajectory_features(t, cup)[None], stats.mean, stats.cov)[0] for t in tracks]
        np.testing.assert_allclose(least_d2_correction(track, cup, stats), tracks[int(np.argmin(scores))], atol=1e-12)


def test_correct_rotation_rejects_degrees(scene):
    bottle, cup = scene
    with pytest.raises(GeometryError, match="radians"):
        correct_rotation(bottle[None].repeat(5, 0), cup, 132.0)


def test_distance_conditioned_stats_recover_a_planted_line_and_round_trip():
    from lerobot_particle.geometry import initial_distance

    rng = np.random.default_rng(1)
    d0 = rng.uniform(0.15, 0.45, size=60)  # metres
    slope, noise = np.array([0.8, 0.0, -1.5]), np.array([0.004, 0.03, 0.02])
    feats = np.array([0.2, 2.3, 2.4]) + (d0 - 0.3)[:, None] * slope + rng.normal(size=(60, 3)) * noise
    stats = fit_feature_stats({"pour": feats}, {"pour": d0})["pour"]
    assert stats.distance_conditioned and stats.distance_mean_m == pytest.approx(d0.mean())
    np.testing.assert_allclose(stats.distance_slope, slope, atol=0.2)
    # the residual spread is the planted noise, far tighter than the spread over all distances
    np.testing.assert_allclose(np.sqrt(np.diag(stats.residual_cov)), noise, rtol=0.3)
    assert stats.residual_cov[0, 0] < 0.1 * stats.cov[0, 0]
    at = stats.at_initial_distance(0.4)
    np.testing.assert_allclose(at.mean, stats.mean + stats.distance_slope * (0.4 - d0.mean()))
    np.testing.assert_array_equal(at.cov, stats.residual_cov)
    back = FeatureStats.from_dict(stats.to_dict())
    np.testing.assert_array_equal(back.distance_slope, stats.distance_slope)
    np.testing.assert_array_equal(back.residual_cov, stats.residual_cov)
    # at its own distance, a sample that is typical there beats one typical only over all distances
    near, far = at.mean, stats.mean
    best, _ = mahalanobis_select(np.stack([far, near]), at.mean, at.cov)
    assert best == 1
    assert initial_distance(np.array([[0.3, 0.4, 0.0]]), np.zeros((1, 3))) == pytest.approx(0.5)


def test_distance_conditioning_refuses_what_it_cannot_do():
    plain = fit_feature_stats({"pick": np.random.default_rng(0).normal(size=(5, 3))})["pick"]
    assert not plain.distance_conditioned and "residual_cov" not in plain.to_dict()
    with pytest.raises(GeometryError, match="re-run `lerobot-particle prepare`"):
        plain.at_initial_distance(0.3)
    two = fit_feature_stats({"pick": np.zeros((2, 3)) + [[0.0], [1.0]]}, {"pick": [0.2, 0.3]})["pick"]
    assert not two.distance_conditioned  # a line and its residual spread need three samples
    with pytest.raises(GeometryError, match="expected 5 finite distances"):
        fit_feature_stats({"pick": np.zeros((5, 3))}, {"pick": [0.1, 0.2]})
    stats = fit_feature_stats({"a": np.random.default_rng(0).normal(size=(6, 3))}, {"a": np.linspace(0.1, 0.6, 6)})["a"]
    with pytest.raises(GeometryError, match="distance_m"):
        stats.at_initial_distance(float("nan"))


def test_request_conditioned_stats_recover_a_planted_plane_and_round_trip():
    rng = np.random.default_rng(2)
    requests = np.stack([rng.choice([0.25, 0.5, 0.75, 1.0], 80), rng.choice([0.25, 0.5, 0.75, 1.0], 80)], axis=1)
    slope, noise = np.array([[0.0, 0.01], [-0.3, 0.6], [-0.2, 0.5]]), np.array([0.004, 0.02, 0.02])
    feats = np.array([0.2, 2.0, 2.1]) + (requests - 0.6) @ slope.T + rng.normal(size=(80, 3)) * noise
    stats = fit_feature_stats({"pour": feats}, requests_by_action={"pour": requests})["pour"]
    assert stats.request_conditioned and not stats.distance_conditioned
    np.testing.assert_allclose(stats.request_mean, requests.mean(axis=0))
    np.testing.assert_allclose(stats.request_slope, slope, atol=0.03)
    np.testing.assert_allclose(np.sqrt(np.diag(stats.request_residual_cov)), noise, rtol=0.3)
    at = stats.at_request(0.25, 0.5)
    np.testing.assert_allclose(at.mean, stats.mean + stats.request_slope @ (np.array([0.25, 0.5]) - requests.mean(axis=0)))
    np.testing.assert_array_equal(at.cov, stats.request_residual_cov)
    assert not at.request_conditioned  # a conditioned distribution is not conditioned again
    back = FeatureStats.from_dict(stats.to_dict())
    np.testing.assert_array_equal(back.request_slope, stats.request_slope)
    np.testing.assert_array_equal(back.request_residual_cov, stats.request_residual_cov)
    # asked for a quarter of a half-full bottle, the candidate typical there beats the one typical over all requests
    best, _ = mahalanobis_select(np.stack([stats.mean, at.mean]), at.mean, at.cov)
    assert best == 1


def test_request_conditioning_refuses_what_it_cannot_do():
    feats = np.random.default_rng(0).normal(size=(6, 3))
    same = fit_feature_stats({"pour": feats}, requests_by_action={"pour": np.ones((6, 2))})["pour"]
    assert not same.request_conditioned and "request_slope" not in same.to_dict()  # every demonstration asked the same
    with pytest.raises(GeometryError, match="no fit on the request"):
        same.at_request(0.5, 0.5)
    with pytest.raises(GeometryError, match=r"expected 6 finite \(fill level, share\) rows"):
        fit_feature_stats({"pour": feats}, requests_by_action={"pour": np.ones((5, 2))})
    # one varying column (the share) is enough; the fill's slope is then the least-norm one, 0
    c = np.stack([np.full(6, 0.5), np.linspace(0.25, 1.0, 6)], axis=1)
    one = fit_feature_stats({"pour": feats}, requests_by_action={"pour": c})["pour"]
    assert one.request_conditioned and np.allclose(one.request_slope[:, 0], 0.0)
    with pytest.raises(GeometryError, match="finite fill level"):
        one.at_request(float("nan"), 0.5)
