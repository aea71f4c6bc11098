"""Planning inside the policy: M candidates → Mahalanobis selection → correction → poses → actions."""

import numpy as np
import pytest
import torch
from policy_helpers import make_tiny_policy

from lerobot_particle import geometry as g
from lerobot_particle.geometry import FeatureStats
from lerobot_particle.policy.validation import load_prepared_episodes


@pytest.fixture(scope="module")
def policy(tiny_meta):
    return make_tiny_policy(tiny_meta).eval()


@pytest.fixture(scope="module")
def scene(tiny_dataset):
    """A pour of the tiny dataset moved into a world frame with the cup at (0.5, -0.1, 0.8)."""
    eps = load_prepared_episodes(tiny_dataset)
    i = eps.tasks.index("pour")
    centre = np.array([0.5, -0.1, 0.8])
    return {"bottle": torch.as_tensor(eps.tracks[i, 0] + centre, dtype=torch.float32)[None],
            "cup": torch.as_tensor(eps.targets[i] + centre, dtype=torch.float32)[None], "centre": centre}


def _plan(policy, scene, seed=3, M=8):
    return policy.plan(scene["bottle"], scene["cup"], ["pour"], num_candidates=M,
                       generator=torch.Generator().manual_seed(seed))[0]


def test_selected_candidate_is_the_one_matching_the_statistics(policy, scene):
    first = _plan(policy, scene)
    feats = first.plan.features
    assert first.candidates.shape == (8, 100, 25, 3)
    saved = policy.feature_stats("pour")
    try:
        for j in (2, 5):
            # Statistics centred on candidate j's features: eq. 4.10 must pick j.
            policy.statistics.set_feature_stats({"pour": FeatureStats(mean=feats[j], cov=np.diag([1e-4, 1e-3, 1e-3]), count=10,
                                                                      pour_point_mean=saved.pour_point_mean,
                                                                      pour_point_cov=saved.pour_point_cov)})
            p = _plan(policy, scene)
            assert p.plan.index == j
            np.testing.assert_allclose(p.candidates, first.candidates)  # same seed, same candidates
            assert p.plan.scores[j] == pytest.approx(0.0, abs=1e-9)
            # Rotation correction sets the final relative angle to μ's θ_rel.
            assert g.relative_angle(p.plan.track, p.target_cup) == pytest.approx(feats[j][2], abs=1e-6)
    finally:
        policy.statistics.set_feature_stats({"pour": saved})


def test_poses_and_actions_are_consistent_in_the_world_frame(policy, scene):
    p = _plan(policy, scene)
    poses, actions = p.poses_world, p.actions
    K = len(actions)  # >= T: retimed so that no control step turns or moves too far
    assert K >= 100 and poses.shape == (K, 4, 4) and actions.shape == (K, 7)
    np.testing.assert_allclose(p.cup_centre, scene["cup"][0].numpy().mean(axis=0), atol=1e-6)
    # anchored (start_anchor_fraction > 0): the plan starts on the observed cloud's centroid
    np.testing.assert_allclose(poses[0, :3, 3], scene["bottle"][0].numpy().mean(axis=0), atol=1e-6)
    for t in (1, K // 2, K - 1):
        x, y, z, w, qx, qy, qz = actions[t].astype(np.float64)
        R = np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * w), 2 * (qx * qz + qy * w)],
                      [2 * (qx * qy + qz * w), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * w)],
                      [2 * (qx * qz - qy * w), 2 * (qy * qz + qx * w), 1 - 2 * (qx * qx + qy * qy)]])
        D = np.eye(4)
        D[:3, :3], D[:3, 3] = R, [x, y, z]
        np.testing.assert_allclose(D @ poses[0], poses[t], atol=1e-4)  # T_world_obj(t) = D_t · T_world_obj(0)


def test_select_action_plans_once_and_holds_the_final_pose(policy, scene):
    obs = {"observation.particles.bottle": scene["bottle"], "observation.particles.cup": scene["cup"], "task": ["pour"]}
    policy.reset()
    torch.manual_seed(0)
    first = policy.select_action(dict(obs))
    plan = policy.last_plans
    chunk = policy._execution.actions
    torch.testing.assert_close(first, chunk[:, 1])
    K = chunk.shape[1]
    for t in range(2, K + 5):
        a = policy.select_action(dict(obs))
        torch.testing.assert_close(a, chunk[:, min(t, K - 1)])
    assert policy.last_plans is plan  # no re-planning while the plan runs
    policy.reset()
    policy.select_action(dict(obs))
    assert policy.last_plans is not plan


def test_env_clouds_of_any_size_are_resampled(policy, scene):
    rng = np.random.default_rng(1)
    bottle = scene["bottle"][0].numpy()
    dense = np.concatenate([bottle, bottle + rng.normal(0, 1e-3, bottle.shape)])[None]  # 50 points
    few = bottle[None, :4]  # 4 points: synthetic points fill up to N
    for cloud in (dense, few):
        p = policy.plan(torch.as_tensor(cloud), scene["cup"], ["pour"], num_candidates=2,
                        generator=torch.Generator().manual_seed(0))[0]
        assert p.candidates.shape == (2, 100, 25, 3) and np.isfinite(p.actions).all()


def test_plan_chain_executes_pick_then_pour(tiny_meta):
    import numpy as np

    from lerobot_particle.geometry import synthetic_pour

    policy = make_tiny_policy(tiny_meta, plan_chains={"pour": ["pick", "pour"]}, num_candidates=3)
    single = make_tiny_policy(tiny_meta, num_candidates=3)
    track, cup = synthetic_pour(np.random.default_rng(0), T=10, n_bottle=40)
    bottle = torch.as_tensor(track[0][None] + [0.4, 0.0, 0.0], dtype=torch.float32)
    cup_t = torch.as_tensor(cup[None] + [0.4, 0.0, 0.0], dtype=torch.float32)
    chained = policy.plan(bottle, cup_t, "pour")[0]
    alone = single.plan(bottle, cup_t, "pour")[0]
    assert [s.label for s in chained.stages] == ["pick", "pour"]
    assert len(chained.actions) > len(alone.actions)
    np.testing.assert_allclose(chained.actions[0], [0, 0, 0, 1, 0, 0, 0], atol=1e-6)  # starts where it is
