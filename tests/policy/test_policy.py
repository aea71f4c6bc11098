"""ParticleDiffusionPolicy: training step, save/load round trip, actions, bad input."""

import numpy as np
import pytest
import torch
from policy_helpers import make_tiny_policy

from lerobot_particle import geometry as g
from lerobot_particle.data import load_particle_meta
from lerobot_particle.geometry.transforms import matrix_to_quaternion_wxyz
from lerobot_particle.planning import relative_pose_actions
from lerobot_particle.policy import ParticleDiffusionPolicy, ParticlePolicyError


@pytest.fixture(scope="module")
def policy(tiny_meta):
    return make_tiny_policy(tiny_meta)


def _batch(meta, indices=(0, 1, 2)):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_particle.data import track_from_action

    ds = LeRobotDataset("local/tiny", root=meta.root)  # each sample's action is its whole track, stored flat
    items = [ds[ds.meta.episodes["dataset_from_index"][i]] for i in indices]
    batch = {k: torch.stack([it[k] for it in items]) for k in ("action", "observation.particles.bottle", "observation.particles.cup")}
    batch["action"] = track_from_action(batch["action"], 100, 25)  # (B, T, N, 3), as the tests read it
    batch["task"] = [it["task"] for it in items]
    return batch


def test_stats_and_bounds_come_from_the_dataset(policy, tiny_meta):
    meta = load_particle_meta(tiny_meta.root)
    for i, label in enumerate(policy.config.action_labels):
        np.testing.assert_allclose(policy.statistics.feature_mean[i].numpy(), meta.feature_stats[label].mean)
        np.testing.assert_allclose(policy.statistics.feature_cov[i].numpy(), meta.feature_stats[label].cov)
    for label in policy.config.action_labels:  # the initial-distance fit of thesis 5.6 travels with them
        kept, prepared = policy.feature_stats(label), meta.feature_stats[label]
        assert kept.distance_conditioned == prepared.distance_conditioned
        if kept.distance_conditioned:
            np.testing.assert_allclose(kept.distance_slope, prepared.distance_slope)
            np.testing.assert_allclose(kept.residual_cov, prepared.residual_cov)
            assert kept.distance_mean_m == pytest.approx(prepared.distance_mean_m)
    assert any(policy.feature_stats(a).distance_conditioned for a in policy.config.action_labels)
    lo, hi = policy.statistics.bounds.low, policy.statistics.bounds.high
    amin = np.asarray(tiny_meta.stats["action"]["min"]).reshape(-1, 3).min(axis=0)
    amax = np.asarray(tiny_meta.stats["action"]["max"]).reshape(-1, 3).max(axis=0)
    assert np.all(lo < amin) and np.all(hi > amax)
    assert lo[0] == pytest.approx(-hi[0]) and lo[1] == pytest.approx(-hi[1])  # rotation about the cup stays inside


def test_training_step_has_finite_loss_and_gradients(policy, tiny_meta):
    batch = _batch(tiny_meta)
    assert batch["action"].shape == (3, 100, 25, 3)
    policy.train()
    loss, info = policy.forward(batch)
    loss.backward()
    assert torch.isfinite(loss) and info["loss"] > 0
    grads = [p.grad for p in policy.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(gr).all() for gr in grads)
    policy.zero_grad()


def test_save_load_round_trip_gives_identical_plans(policy, tiny_meta, tmp_path):
    policy.save_pretrained(tmp_path / "ckpt")
    assert (tmp_path / "ckpt" / "model.safetensors").is_file()
    loaded = ParticleDiffusionPolicy.from_pretrained(tmp_path / "ckpt")
    for name in ("bounds_low", "bounds_high", "feature_mean", "feature_cov", "feature_count"):
        torch.testing.assert_close(getattr(loaded.statistics, name), getattr(policy.statistics, name))
    batch = _batch(tiny_meta, (3,))
    obs = {"observation.particles.bottle": batch["observation.particles.bottle"] + 0.4,
           "observation.particles.cup": batch["observation.particles.cup"] + 0.4, "task": batch["task"]}
    policy.eval()
    outs = []
    for p in (policy, loaded):
        p.reset()
        torch.manual_seed(7)
        outs.append(p.predict_action_chunk(dict(obs)))
    torch.testing.assert_close(outs[0], outs[1], rtol=0, atol=0)


def test_quaternion_matches_rotation(rng):
    for _ in range(20):
        axis, angle = rng.normal(size=3), rng.uniform(-np.pi, np.pi)
        R = g.axis_angle_matrix(axis, angle)
        w, x, y, z = matrix_to_quaternion_wxyz(R)
        assert w >= 0
        Rq = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                       [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                       [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(Rq, R, atol=1e-9)


def _pose_matrix(a):
    x, y, z, w, qx, qy, qz = a
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * w), 2 * (qx * qz + qy * w)],
                 [2 * (qx * qy + qz * w), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * w)],
                 [2 * (qx * qz - qy * w), 2 * (qy * qz + qx * w), 1 - 2 * (qx * qx + qy * qy)]]
    T[:3, 3] = [x, y, z]
    return T


def test_relative_pose_actions_move_the_object_along_the_plan(rng):
    """T_world_obj(t) = D_t · T_world_obj(0) reproduces the track in the world frame."""
    track, cup = g.synthetic_pour(rng, T=30, n_bottle=25, n_cup=25)
    centre = np.array([0.4, -0.2, 0.75])
    cup_frame = track - cup.mean(axis=0)
    poses = g.poses_from_track(cup_frame)
    actions = relative_pose_actions(poses, centre)
    assert actions.shape == (30, 7) and actions.dtype == np.float32
    np.testing.assert_allclose(actions[0], [0, 0, 0, 1, 0, 0, 0], atol=1e-6)
    world0 = cup_frame[0] + centre
    for t in (10, 29):
        D = _pose_matrix(actions[t].astype(np.float64))
        moved = world0 @ D[:3, :3].T + D[:3, 3]
        np.testing.assert_allclose(moved, cup_frame[t] + centre, atol=2e-5)


# --- bad input ------------------------------------------------------------------------


def test_unknown_task_label(policy, tiny_meta):
    batch = _batch(tiny_meta, (0,))
    batch["task"] = ["juggle"]
    with pytest.raises(ParticlePolicyError, match="juggle"):
        policy.forward(batch)


def test_task_sentence_with_one_label_is_accepted(policy):
    assert policy.config.label_index("Pour the grains into the cup.") == 1
    with pytest.raises(ParticlePolicyError):
        policy.config.label_index("pick and place")


@pytest.mark.parametrize("shape,match", [((1, 2, 3), "at least 3"), ((1, 30, 2), "expected"), ((30,), "expected")])
def test_bad_observation_shapes(policy, shape, match):
    obs = {"observation.particles.bottle": torch.zeros(shape), "observation.particles.cup": torch.rand(1, 30, 3),
           "task": ["pour"]}
    policy.reset()
    with pytest.raises(ParticlePolicyError, match=match):
        policy.select_action(obs)


def test_dataset_without_particle_features(tmp_path):
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_particle.policy import ParticleDiffusionConfig

    cfg = ParticleDiffusionConfig(device="cpu", input_features={"observation.state": PolicyFeature(FeatureType.STATE, (6,))},
                                  output_features={"action": PolicyFeature(FeatureType.ACTION, (6,))})
    with pytest.raises(ParticlePolicyError, match="observation.particles"):
        ParticleDiffusionPolicy(cfg)


def test_dataset_without_particle_meta(tiny_meta, tmp_path):
    from lerobot_particle.policy import ParticleDiffusionConfig

    cfg = ParticleDiffusionConfig(device="cpu")
    cfg.input_features = {k: v for k, v in make_tiny_policy(tiny_meta).config.input_features.items()}

    class Meta:
        root = tmp_path

    with pytest.raises(ParticlePolicyError, match="particle.json"):
        ParticleDiffusionPolicy(cfg, dataset_meta=Meta())


def test_checkpoint_of_another_policy_type(tmp_path):
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    from lerobot_particle.policy.checkpoint import load_particle_policy

    cfg = DiffusionConfig(device="cpu", input_features={"observation.state": PolicyFeature(FeatureType.STATE, (2,))},
                          output_features={"action": PolicyFeature(FeatureType.ACTION, (2,))})
    cfg.save_pretrained(tmp_path)
    with pytest.raises(ParticlePolicyError, match="diffusion"):
        load_particle_policy(tmp_path)
    with pytest.raises(ParticlePolicyError, match="ParticleDiffusionConfig"):
        ParticleDiffusionPolicy.from_pretrained(tmp_path)


def test_weight_average_follows_the_optimiser_and_samples(tiny_meta, tmp_path):
    policy = make_tiny_policy(tiny_meta, ema_decay=0.5)
    assert policy.ema_model is not None and not any(p.requires_grad for p in policy.ema_model.parameters())
    assert all(id(p) not in {id(q) for q in policy.ema_model.parameters()} for p in policy.get_optim_params())
    opt = torch.optim.Adam(policy.get_optim_params(), lr=1e-2)
    policy.train()
    for _ in range(3):
        before = [p.detach().clone() for p in policy.ema_model.parameters()]
        loss, _ = policy.forward(_batch(tiny_meta, (0, 1)))
        loss.backward()
        opt.step()
        opt.zero_grad()
        n = int(policy.ema_updates)
        decay = min(0.5, (1 + n) / (10 + n))
        policy.update()
        for avg, old, p in zip(policy.ema_model.parameters(), before, policy.model.parameters()):
            torch.testing.assert_close(avg, decay * old + (1 - decay) * p.detach())
    assert int(policy.ema_updates) == 3
    # sampling reads the averaged weights: perturbing the trained ones changes nothing
    policy.eval()
    batch = _batch(tiny_meta, (2,))
    args = (batch["observation.particles.bottle"], batch["observation.particles.cup"], batch["task"], 2)
    a = policy.generate_tracks(*args, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        for p in policy.model.parameters():
            p.add_(1.0)
    b = policy.generate_tracks(*args, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    policy.save_pretrained(tmp_path / "ema")
    loaded = ParticleDiffusionPolicy.from_pretrained(tmp_path / "ema").eval()
    c = loaded.generate_tracks(*args, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(a, c, rtol=0, atol=0)


def test_the_cup_frame_of_the_policy_must_be_its_datasets(tiny_meta):
    """A policy that would read its observations in another cup frame than its training data's
    is refused at construction, with the flag that fixes it."""
    with pytest.raises(ParticlePolicyError, match=r"cup_centre='mean'.*--policy.cup_centre=mean"):
        make_tiny_policy(tiny_meta, cup_centre="axis")
    with pytest.raises(ParticlePolicyError, match="cup_centre: expected one of"):
        make_tiny_policy(tiny_meta, cup_centre="median")
    # unset: the dataset's frame, kept in the config the checkpoint saves (this dataset predates the
    # option, so it is the thesis' mean)
    policy = make_tiny_policy(tiny_meta)
    assert policy.config.cup_centre == "mean" and policy.config.cup_frame_origin == "mean"


def test_prepare_observation_in_the_cup_axis_frame(tiny_meta):
    import dataclasses

    from lerobot_particle.geometry import cup_centre, cylinder_surface_points

    policy = make_tiny_policy(tiny_meta)
    rng = np.random.default_rng(0)
    cup = cylinder_surface_points(60, rng, radius_m=0.05, height_m=0.09, base=(0.4, -0.1, 0.0), front_only=True)
    bottle = cylinder_surface_points(60, rng, radius_m=0.035, height_m=0.2, base=(0.2, 0.1, 0.0), front_only=True)
    m_mean, t_mean, c_mean = policy.prepare_observation(bottle[None], cup[None])
    policy.config = dataclasses.replace(policy.config, cup_centre="axis")
    m_axis, t_axis, c_axis = policy.prepare_observation(bottle[None], cup[None])
    np.testing.assert_allclose(c_axis[0], cup_centre(t_mean[0] + c_mean[0], "axis"), atol=1e-12)
    np.testing.assert_allclose(c_axis[0][:2], [0.4, -0.1], atol=5e-3)  # the 25 resampled points still circle the axis
    np.testing.assert_allclose(m_axis + c_axis[:, None], m_mean + c_mean[:, None], atol=1e-12)
    np.testing.assert_allclose(t_axis + c_axis[:, None], t_mean + c_mean[:, None], atol=1e-12)


def test_the_pour_point_travels_from_the_dataset_into_the_policy(policy, tiny_meta):
    meta = load_particle_meta(tiny_meta.root)
    assert meta.feature_stats["pour"].pour_point_mean is not None
    assert meta.feature_stats["place"].pour_point_mean is None  # place starts tilted: no opening to read
    np.testing.assert_allclose(policy.feature_stats("pour").pour_point_mean, meta.feature_stats["pour"].pour_point_mean)
    np.testing.assert_allclose(policy.feature_stats("pour").pour_point_cov, meta.feature_stats["pour"].pour_point_cov)
    assert policy.feature_stats("place").pour_point_mean is None
