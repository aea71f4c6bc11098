"""The nearest-demonstration reference of `lerobot-particle validate`: the right neighbour, moved rigidly."""

import numpy as np
import pytest

from lerobot_particle import geometry as g
from lerobot_particle.policy import ParticlePolicyError
from lerobot_particle.policy.validation import PreparedEpisodes, nearest_demonstration


def _episodes():
    rng = np.random.default_rng(0)
    cloud = rng.normal(scale=0.03, size=(25, 3))
    tracks, targets = [], []
    for k, start in enumerate(([0.30, 0.0, 0.05], [0.10, 0.2, 0.05], [0.12, 0.21, 0.05], [0.11, 0.2, 0.05])):
        R = np.stack([g.axis_angle_matrix([0, 1.0, 0], a) for a in np.linspace(0, 0.5 + 0.2 * k, 50)])
        d = np.linspace(0, 1, 50)[:, None] * [-0.1 * (k + 1), 0.0, 0.08]
        tracks.append(np.einsum("tij,nj->tni", R, cloud) + np.asarray(start) + d[:, None])
        targets.append(rng.normal(scale=0.02, size=(25, 3)))
    targets[3] = targets[2] + 0.001  # the held-out sample's cup is like sample 2's
    return PreparedEpisodes(np.stack(tracks), np.stack(targets), ["pour", "pour", "pour", "pour"], meta=None)


def test_the_nearest_training_demonstration_is_chosen_and_moved_to_the_held_out_start():
    ep = _episodes()
    j, track = nearest_demonstration(ep, 3, reference_indices=[0, 1, 2])
    assert j == 2  # sample 1 starts as near, but its cup is not
    np.testing.assert_allclose(track[0], ep.tracks[3, 0], atol=1e-12)  # starts exactly on the held-out cloud
    # and moves as sample 2 moved: the same displacement and rotation, frame by frame
    np.testing.assert_allclose(track.mean(axis=1) - track[0].mean(axis=0),
                               ep.tracks[2].mean(axis=1) - ep.tracks[2, 0].mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(g.step_rotations_deg(track), g.step_rotations_deg(ep.tracks[2]), atol=1e-6)
    # a sample is never its own reference; no demonstration of the action is a clear error
    assert nearest_demonstration(ep, 2, reference_indices=[2, 1])[0] == 1
    ep.tasks[0:3] = ["pick"] * 3
    with pytest.raises(ParticlePolicyError, match="no reference demonstration of 'pour'"):
        nearest_demonstration(ep, 3, reference_indices=[0, 1, 2])
