"""The planner's shared scene: synthetic candidates in the cup frame."""

import numpy as np
import pytest

from lerobot_particle import geometry as g


@pytest.fixture(scope="module")
def scene():
    """M = 6 candidates: one demonstration-like pour and five rotated about the cup, cup frame."""
    rng = np.random.default_rng(0)
    track, cup = g.synthetic_pour(rng, T=100, n_bottle=25, n_cup=25)
    centre = cup.mean(axis=0)
    track, cup = track - centre, cup - centre
    cands = [track] + [g.apply_similarity(track, g.similarity_about(np.zeros(3), a, 1.0)) for a in (0.6, 1.2, -0.6, -1.2, 2.5)]
    feats = np.stack([g.trajectory_features(c, cup) for c in cands])
    # where the demonstration-like candidate pours, as prepare keeps it for the pour-point correction
    stats = g.FeatureStats(mean=feats[0], cov=np.diag([1e-4, 1e-2, 1e-2]), count=10,
                           pour_point_mean=g.pour_point_offset(track, cup)[0], pour_point_cov=np.eye(3) * 1e-4)
    return {"candidates": np.stack(cands), "cup": cup, "moving": track[0], "stats": stats,
            "centre": np.array([0.5, 0.0, 0.1])}
