"""Fuzzing of shapes and values: bad input raises GeometryError naming the problem, never a
silent wrong answer or a foreign exception."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import array_shapes, arrays

import lerobot_particle.geometry as g

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False, width=64)
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)

CLOUD_FUNCS = {
    "pca_pose": g.pca_pose,
    "grid_order": g.grid_order,
    "augment_observation": lambda p: g.augment_observation(p, 0),
    "kabsch_umeyama": lambda p: g.kabsch_umeyama(p, p),
}
TRACK_FUNCS = {
    "clean_tracks": g.clean_tracks,
    "savgol_smooth": g.savgol_smooth,
    "resample_time": lambda t: g.resample_time(t, 10),
    "resample_points": lambda t: g.resample_points(t, 25, 0),
    "poses_from_track": g.poses_from_track,
    "trajectory_features": lambda t: g.trajectory_features(t, np.eye(3) + 0.1),
}


@pytest.mark.parametrize("name", list(CLOUD_FUNCS) + list(TRACK_FUNCS))
@settings(max_examples=40, deadline=None)
@given(data=arrays(np.float64, array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=6), elements=any_float))
def test_any_array_either_works_or_raises_geometry_error(name, data):
    func = {**CLOUD_FUNCS, **TRACK_FUNCS}[name]
    try:
        out = func(data)
    except g.GeometryError as exc:
        assert str(exc)  # a message that says what was wrong
        return
    # if it worked, the input was valid and the answer is finite
    leaves = out if isinstance(out, tuple) else (getattr(out, "tracks", out),)
    for leaf in leaves:
        assert np.all(np.isfinite(np.asarray(leaf, dtype=float)))


@pytest.mark.parametrize("name", list(CLOUD_FUNCS))
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_clouds_are_named(name, bad):
    pts = np.random.default_rng(0).normal(size=(10, 3))
    pts[4, 1] = bad
    with pytest.raises(g.GeometryError, match="non-finite"):
        CLOUD_FUNCS[name](pts)


@pytest.mark.parametrize("name", ["pca_pose", "kabsch_umeyama"])
@pytest.mark.parametrize(
    "pts, what",
    [(np.zeros((0, 3)), "empty"), (np.ones((2, 3)), "at least 3"), (np.ones((6, 3)), "coincident"),
     (np.outer(np.arange(6.0), [0.3, -1, 2]), "collinear"), (np.ones((6, 2)), "last axis")],
)
def test_degenerate_clouds_are_named(name, pts, what):
    with pytest.raises(g.GeometryError, match=what):
        CLOUD_FUNCS[name](pts)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 60), seed=st.integers(0, 2**32 - 1), scale=st.floats(1e-4, 1e3))
def test_grid_order_is_always_a_permutation(n, seed, scale):
    pts = np.random.default_rng(seed).normal(size=(n, 3)) * scale
    assert sorted(g.grid_order(pts).tolist()) == list(range(n))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 40))
def test_kabsch_round_trip_fuzz(seed, n):
    rng = np.random.default_rng(seed)
    src = rng.normal(size=(n, 3))
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    R_est, t_est = g.kabsch_umeyama(src, src @ R.T + 1.0)
    np.testing.assert_allclose(R_est, R, atol=1e-8)
    np.testing.assert_allclose(t_est, 1.0, atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), T=st.integers(1, 300), target=st.integers(2, 150))
def test_resample_time_fuzz_keeps_endpoints(seed, T, target):
    track = np.random.default_rng(seed).normal(size=(T, 4, 3))
    out = g.resample_time(track, target)
    assert out.shape == (target, 4, 3)
    np.testing.assert_allclose(out[0], track[0])
    np.testing.assert_allclose(out[-1], track[-1])


def test_clean_tracks_never_stalls_on_huge_coordinates():
    # found by the fuzz test above: distances that overflow once looped forever in the far-from-mean filter
    tracks = np.zeros((3, 4, 3))
    tracks[:, 0] = 1e300
    with pytest.raises(g.GeometryError, match="too large"):
        g.clean_tracks(tracks, min_points=1)
