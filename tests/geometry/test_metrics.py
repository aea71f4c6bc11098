import numpy as np
import pytest

from lerobot_particle.geometry import (
    METRIC_NAMES,
    GeometryError,
    chamfer_distance,
    fit_feature_stats,
    hausdorff_distance,
    synthetic_pour,
    trajectory_features,
    trajectory_metrics,
)


@pytest.fixture
def pour_and_stats():
    rng = np.random.default_rng(0)
    samples = [synthetic_pour(rng, T=40, n_bottle=25) for _ in range(6)]
    feats = np.stack([trajectory_features(t, c) for t, c in samples])
    return samples[0], fit_feature_stats({"pour": feats})["pour"]


def test_metrics_of_a_perfect_prediction_are_zero(pour_and_stats):
    (track, cup), stats = pour_and_stats
    m = trajectory_metrics(track, track, cup, stats)
    assert tuple(m) == METRIC_NAMES
    for key in METRIC_NAMES[:6]:
        assert m[key] == pytest.approx(0.0, abs=1e-12), key
    assert 100 < m["mean_rotation_deg"] < 160


def test_metrics_of_a_shifted_prediction(pour_and_stats):
    (track, cup), stats = pour_and_stats
    shift = np.array([0.03, 0.0, 0.04])  # 5 cm
    m = trajectory_metrics(track + shift, track, cup, stats)
    assert m["endpoint_error_m"] == pytest.approx(0.05)
    assert m["mean_per_timestep_error_m"] == pytest.approx(0.05)
    assert m["centroid_trajectory_error_m"] == pytest.approx(0.05)
    assert m["trajectory_length_error_m"] == pytest.approx(0.0, abs=1e-12)
    assert 0 < m["chamfer_distance_m"] <= 0.05 + 1e-12
    assert m["chamfer_distance_m"] <= m["hausdorff_distance_m"] <= 0.05 + 1e-12


def test_chamfer_and_hausdorff_known_values():
    a = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    b = np.array([[0.0, 0, 0], [1.0, 0, 0], [3.0, 0, 0]])
    assert chamfer_distance(a, b) == pytest.approx(0.5 * (0.0 + 2.0 / 3.0))
    assert hausdorff_distance(a, b) == pytest.approx(2.0)


def test_metrics_reject_mismatched_shapes(pour_and_stats):
    (track, cup), stats = pour_and_stats
    with pytest.raises(GeometryError, match="same shape"):
        trajectory_metrics(track[:-1], track, cup, stats)


def test_step_rotations_of_a_steady_turn_and_of_a_jittering_cloud():
    from lerobot_particle.geometry import axis_angle_matrix, step_rotations_deg

    rng = np.random.default_rng(3)
    cloud = rng.normal(scale=0.05, size=(25, 3)) * [1.0, 1.0, 3.0]
    turn = np.stack([cloud @ axis_angle_matrix([1.0, 0.2, 0.0], np.radians(2.0 * t)).T + [0.01 * t, 0, 0] for t in range(30)])
    steps = step_rotations_deg(turn)
    assert steps.shape == (29,)
    np.testing.assert_allclose(steps, 2.0, atol=1e-9)  # 2 degrees per step, translation does not count
    m = trajectory_metrics(turn, turn, cloud, fit_feature_stats({"a": np.random.default_rng(0).normal(size=(5, 3))})["a"])
    assert m["median_step_rotation_deg"] == pytest.approx(2.0) and m["peak_step_rotation_deg"] == pytest.approx(2.0)
    # a cloud that deforms from frame to frame reads as rotation the object never made
    jitter = turn + rng.normal(scale=0.01, size=turn.shape)
    assert step_rotations_deg(jitter).max() > 4.0
