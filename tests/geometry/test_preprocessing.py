
import numpy as np
import pytest
from scipy.signal import savgol_filter

from lerobot_particle.geometry import (
    GeometryError,
    NormalizationBounds,
    clean_tracks,
    cup_centre,
    cylinder_surface_points,
    denormalize,
    grid_order,
    normalize,
    resample_points,
    resample_time,
    savgol_smooth,
    synthetic_pour,
    to_cup_frame,
)


@pytest.fixture
def pour():
    return synthetic_pour(np.random.default_rng(0), T=60, n_bottle=80)


# -- clean_tracks --------------------------------------------------------------------------

def test_clean_keeps_a_clean_track_whole(pour):
    track, _ = pour
    out = clean_tracks(track)
    assert out.tracks.shape == track.shape
    assert out.num_dropped == 0
    np.testing.assert_array_equal(out.kept, np.arange(track.shape[1]))


def test_clean_drops_invalid_depth_nan_and_mask(pour):
    track, _ = pour
    track = track.copy()
    track[10, 3, 2] = np.nan
    track[20, 7, 0] = np.inf
    valid = np.ones(track.shape[:2], bool)
    valid[5, 11] = False
    depth = np.ones(track.shape[:2])
    depth[30, 13] = 0.0
    out = clean_tracks(track, valid, depth=depth)
    assert sorted(out.dropped["invalid_depth"].tolist()) == [3, 7, 11, 13]
    assert out.tracks.shape[1] == track.shape[1] - 4
    assert np.all(np.isfinite(out.tracks))


def test_clean_drops_median_outlier_and_far_points(pour):
    track, _ = pour
    track = track.copy()
    track[:, 5] += np.array([0.5, 0.0, 0.0])  # a whole trajectory 50 cm off: median outlier
    track[40, 9] += np.array([0.0, 0.0, 0.3])  # one frame 30 cm off the cloud
    out = clean_tracks(track)
    assert 5 in out.dropped["median_outlier"]
    assert 9 in out.dropped["far_from_mean"]
    assert 5 not in out.kept and 9 not in out.kept


def test_clean_fails_when_too_few_particles_survive(pour):
    track, _ = pour
    valid = np.zeros(track.shape[:2], bool)
    valid[:, :2] = True
    with pytest.raises(GeometryError, match="only 2 of"):
        clean_tracks(track, valid)


def test_clean_rejects_misshaped_valid(pour):
    track, _ = pour
    with pytest.raises(GeometryError, match="valid"):
        clean_tracks(track, np.ones((3, 3), bool))


# -- savgol_smooth ---------------------------------------------------------------------------

def test_savgol_matches_scipy(rng):
    track = rng.normal(size=(40, 7, 3))
    expected = savgol_filter(track, 5, 2, axis=0)
    np.testing.assert_allclose(savgol_smooth(track), expected, atol=1e-12)


def test_savgol_preserves_quadratic_motion():
    t = np.linspace(0, 1, 30)
    track = np.stack([np.stack([t, t**2, 1 - t], axis=1)] * 4, axis=1)  # (30, 4, 3)
    np.testing.assert_allclose(savgol_smooth(track), track, atol=1e-12)


def test_savgol_rejects_short_tracks(rng):
    with pytest.raises(GeometryError, match="shorter than the smoothing window"):
        savgol_smooth(rng.normal(size=(4, 5, 3)))


# -- resampling ------------------------------------------------------------------------------

@pytest.mark.parametrize("n_frames", [7, 100, 251])
def test_resample_time_keeps_endpoints(rng, n_frames):
    track = rng.normal(size=(n_frames, 6, 3))
    out = resample_time(track, 100)
    assert out.shape == (100, 6, 3)
    np.testing.assert_allclose(out[0], track[0])
    np.testing.assert_allclose(out[-1], track[-1])


def test_resample_time_interpolates_linearly():
    track = np.linspace(0, 10, 21)[:, None, None] * np.ones((1, 2, 3))
    out = resample_time(track, 11)
    np.testing.assert_allclose(out[:, 0, 0], np.linspace(0, 10, 11))


def test_resample_time_needs_two_timesteps(rng):
    with pytest.raises(GeometryError, match="at least 2"):
        resample_time(rng.normal(size=(5, 4, 3)), 1)


def test_resample_time_repeats_last_frame_when_short(rng):
    track = rng.normal(size=(5, 4, 3))
    out = resample_time(track, 9)
    np.testing.assert_array_equal(out[:5], track)
    np.testing.assert_array_equal(out[5:], np.repeat(track[-1:], 4, axis=0))


def test_resample_points_down_uses_evenly_spaced_indices(rng):
    track = rng.normal(size=(3, 100, 3))
    out = resample_points(track, 25, rng)
    idx = np.round(np.linspace(0, 99, 25)).astype(int)
    np.testing.assert_array_equal(out, track[:, idx])


def test_resample_points_up_adds_means_of_three(rng):
    track = rng.normal(size=(4, 10, 3))
    out = resample_points(track, 25, np.random.default_rng(1))
    assert out.shape == (4, 25, 3)
    np.testing.assert_array_equal(out[:, :10], track)
    # each synthetic point is a convex combination: inside the per-frame bounding box
    assert np.all(out[:, 10:] >= track.min(axis=1, keepdims=True) - 1e-12)
    assert np.all(out[:, 10:] <= track.max(axis=1, keepdims=True) + 1e-12)
    # reproducible from the seed
    np.testing.assert_array_equal(out, resample_points(track, 25, np.random.default_rng(1)))


def test_resample_points_up_needs_three(rng):
    with pytest.raises(GeometryError, match="at least 3"):
        resample_points(rng.normal(size=(4, 2, 3)), 25, rng)


def test_resample_requires_a_seeded_rng(rng):
    with pytest.raises(GeometryError, match="Generator"):
        resample_points(rng.normal(size=(4, 5, 3)), 25, rng=None)


# -- grid_order ------------------------------------------------------------------------------

def test_grid_order_on_a_regular_grid_is_row_major():
    # 5 x 5 grid in the camera frame (y down): row-major means y ascending, then x ascending
    xs, ys = np.meshgrid(np.arange(5.0), np.arange(5.0))
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(25)], axis=1)
    perm = np.random.default_rng(3).permutation(25)
    ordered = pts[perm][grid_order(pts[perm])]
    np.testing.assert_array_equal(ordered, pts)  # pts is already row-major, y ascending


def test_grid_order_y_up_visits_top_first():
    xs, ys = np.meshgrid(np.arange(3.0), np.arange(3.0))
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(9)], axis=1)
    ordered = pts[grid_order(pts, y_down=False)]
    assert ordered[0, 1] == 2.0 and ordered[-1, 1] == 0.0
    assert list(ordered[:3, 0]) == [0.0, 1.0, 2.0]


def test_grid_order_world_frame_front_view_starts_at_the_top(pour):
    track, _ = pour
    pts = track[0, :25]
    ordered = pts[grid_order(pts, axes=(0, 2), y_down=False)]
    assert ordered[:5, 2].mean() > ordered[-5:, 2].mean() + 0.1  # top of the bottle first


@pytest.mark.parametrize("n", [1, 2, 5, 24, 25, 26, 40])
def test_grid_order_is_a_permutation_independent_of_input_order(rng, n):
    pts = rng.normal(size=(n, 3))
    order = grid_order(pts)
    assert sorted(order.tolist()) == list(range(n))
    perm = rng.permutation(n)
    np.testing.assert_array_equal(pts[perm][grid_order(pts[perm])], pts[order])


def test_grid_order_handles_clustered_and_duplicate_points(rng):
    pts = np.concatenate([np.zeros((10, 3)), rng.normal(size=(15, 3)) * 1e-3 + 1.0])
    order = grid_order(pts)
    assert sorted(order.tolist()) == list(range(25))


# -- cup frame and normalisation ---------------------------------------------------------

def test_to_cup_frame_centres_the_cup(pour):
    track, cup = pour
    shifted, centre = to_cup_frame(track, cup)
    np.testing.assert_allclose(centre, cup.mean(axis=0))
    cup_shifted, _ = to_cup_frame(cup, cup)
    np.testing.assert_allclose(cup_shifted.mean(axis=0), 0.0, atol=1e-15)
    np.testing.assert_allclose(shifted + centre, track)


def test_cup_centre_axis_finds_the_axis_of_a_half_seen_cup():
    """Known answer: the camera's half of a cylinder about (0.4, -0.1): the circle fit is on the
    axis, the centroid lies 2r/pi toward the camera (-y), as thesis 4.3.1's mean does."""
    rng = np.random.default_rng(0)
    r = 0.05
    cup = cylinder_surface_points(400, rng, radius_m=r, height_m=0.09, base=(0.4, -0.1, 0.0), front_only=True)
    axis = cup_centre(cup, "axis")
    np.testing.assert_allclose(axis[:2], [0.4, -0.1], atol=1e-12)
    assert axis[2] == pytest.approx(cup[:, 2].mean())
    mean = cup_centre(cup, "mean")
    assert mean[1] - (-0.1) == pytest.approx(-2 * r / np.pi, abs=0.004)


def test_cup_frame_axis_moves_with_the_cup_and_round_trips(pour):
    track, cup = pour
    shift = np.array([0.3, -0.2, 0.05])
    a, origin = to_cup_frame(track, cup, "axis")
    b, origin_shifted = to_cup_frame(track + shift, cup + shift, "axis")
    np.testing.assert_allclose(origin_shifted, origin + shift, atol=1e-9)
    np.testing.assert_allclose(a, b, atol=1e-9)
    np.testing.assert_allclose(a + origin, track)


def test_cup_centre_rejects_what_is_not_a_round_cup():
    with pytest.raises(GeometryError, match="expected one of"):
        cup_centre(np.random.default_rng(0).normal(size=(10, 3)), "median")
    flat = np.stack([np.linspace(0, 0.1, 12), np.zeros(12), np.linspace(0, 0.09, 12)], axis=1)
    with pytest.raises(GeometryError, match="circle"):  # a straight line: no circle through it
        cup_centre(flat, "axis")


def test_normalize_inverts_exactly(rng):
    x = rng.normal(size=(10, 25, 3))
    bounds = NormalizationBounds.fit(x)
    y = normalize(x, bounds)
    assert y.min() >= -1 - 1e-12 and y.max() <= 1 + 1e-12
    np.testing.assert_allclose(y.min(axis=(0, 1)), -1.0)
    np.testing.assert_allclose(y.max(axis=(0, 1)), 1.0)
    np.testing.assert_allclose(denormalize(y, bounds), x, atol=1e-14)


def test_bounds_reject_empty_interval():
    with pytest.raises(GeometryError, match="low < high"):
        NormalizationBounds(low=np.zeros(3), high=np.array([1.0, 0.0, 1.0]))


def test_clean_far_outliers_do_not_condemn_the_cloud(pour):
    track, _ = pour
    track = track.copy()
    track[:, :8] += np.array([2.0, 0.0, 0.0])  # 10 % of the particles two metres away
    out = clean_tracks(track)
    assert set(range(8)) <= set(out.dropped["median_outlier"].tolist()) | set(out.dropped["far_from_mean"].tolist())
    assert out.tracks.shape[1] >= track.shape[1] - 10
