"""fill_rigid_gaps: a rigid object's lost readings completed from its measured motion."""

import numpy as np
import pytest

from lerobot_particle.geometry import GeometryError, clean_tracks, fill_rigid_gaps
from lerobot_particle.geometry.rigid import axis_angle_matrix


def _rigid_track(T=30, N=40, seed=0):
    rng = np.random.default_rng(seed)
    body = rng.normal(size=(N, 3)) * np.array([0.03, 0.03, 0.08])
    frames = []
    for t in range(T):
        R = axis_angle_matrix([1.0, 0.3, 0.0], 2.0 * t / T)  # up to ~115 degrees: a pour
        frames.append(body @ R.T + np.array([0.4 + 0.01 * t, 0.0, 0.1 + 0.005 * t]))
    return np.stack(frames)


def test_missing_readings_come_back_where_the_object_carried_them():
    truth = _rigid_track()
    rng = np.random.default_rng(1)
    valid = rng.random(truth.shape[:2]) > 0.4  # 40 % of the readings lost
    valid[:, :3] = False  # three particles never measured
    seen = np.where(valid[..., None], truth, np.nan)
    filled, filled_valid = fill_rigid_gaps(seen, valid)
    assert np.array_equal(filled[valid], truth[valid])  # measured readings untouched
    newly = filled_valid & ~valid
    assert newly.sum() > 0.3 * valid.size
    assert np.abs(filled[newly] - truth[newly]).max() < 1e-9
    assert not filled_valid[:, :3].any() and np.isnan(filled[:, :3]).all()
    # clean_tracks now keeps every completed particle, where it kept almost none before
    assert len(clean_tracks(filled, filled_valid).kept) == 37
    with pytest.raises(GeometryError):
        clean_tracks(seen, valid)


def test_frames_without_enough_shared_particles_and_rarely_seen_particles_stay_invalid():
    truth = _rigid_track(T=20, N=12)
    valid = np.ones(truth.shape[:2], bool)
    valid[5, :8] = False  # frame 5: only 4 particles measured
    valid[:, 11] = False
    valid[2, 11] = True  # particle 11 seen once in 20 frames (< 25 %)
    filled, filled_valid = fill_rigid_gaps(np.where(valid[..., None], truth, np.nan), valid)
    assert not filled_valid[5, :8].any()
    assert filled_valid[:, 11].sum() == 1


def test_bad_shapes_are_refused():
    with pytest.raises(GeometryError, match="valid"):
        fill_rigid_gaps(np.zeros((4, 5, 3)), np.ones((4, 6), bool))
