"""generator="nearest_demonstration": the training demonstrations replayed through the policy's planner."""

import dataclasses
import json

import numpy as np
import pytest
import torch
from policy_helpers import make_tiny_policy

from lerobot_particle import geometry as g
from lerobot_particle.policy import ParticleDiffusionConfig, ParticlePolicyError
from lerobot_particle.policy.reference import DemonstrationBank, demonstration_bank
from lerobot_particle.policy.validation import load_prepared_episodes


@pytest.fixture(scope="module")
def episodes(tiny_dataset):
    return load_prepared_episodes(tiny_dataset)


@pytest.fixture(scope="module")
def reference_policy(tiny_meta, tiny_dataset):
    policy = make_tiny_policy(tiny_meta).eval()
    policy.config.generator, policy.config.reference_dataset = "nearest_demonstration", str(tiny_dataset)
    return policy


def test_the_bank_holds_the_training_split_and_replays_a_sample_onto_its_own_start(tiny_dataset, episodes):
    bank = DemonstrationBank.from_prepared(tiny_dataset, 25, 100, "mean")
    train = episodes.split("train")
    assert len(bank.tracks) == len(train) and bank.labels == [episodes.tasks[i] for i in train]
    i = next(j for j in train if episodes.tasks[j] == "pour")
    moving, target = torch.as_tensor(episodes.tracks[i, 0]), torch.as_tensor(episodes.targets[i])
    cands = bank.candidates(moving[None], target[None], ["pour"], 50)
    n_pour = bank.labels.count("pour")
    assert cands.shape == (1, n_pour, 100, 25, 3)  # M capped at the label's demonstrations
    # distance 0: the sample itself comes first, replayed as its rigid fit (its centroid's path exactly;
    # its points within the few millimetres by which the synthetic track is not rigid)
    assert bank.nearest(episodes.tracks[i, 0], episodes.targets[i], "pour", 1)[0] == train.index(i)
    np.testing.assert_allclose(cands[0, 0].numpy().mean(axis=1), episodes.tracks[i].mean(axis=1), atol=1e-9)
    assert np.abs(cands[0, 0].numpy() - episodes.tracks[i]).max() < 0.01
    # every candidate starts exactly on the observation, and is a demonstration of the label moved rigidly
    np.testing.assert_allclose(cands[0, :, 0].numpy(), np.broadcast_to(episodes.tracks[i, 0], (n_pour, 25, 3)), atol=1e-9)
    order = bank.nearest(episodes.tracks[i, 0], episodes.targets[i], "pour", n_pour)
    assert all(bank.labels[k] == "pour" for k in order)
    dist = [np.linalg.norm(bank.tracks[k, 0] - episodes.tracks[i, 0], axis=-1).mean()
            + np.linalg.norm(bank.targets[k] - episodes.targets[i], axis=-1).mean() for k in order]
    assert dist == sorted(dist)
    for m, k in enumerate(order):
        np.testing.assert_allclose(g.step_rotations_deg(cands[0, m].numpy()), g.step_rotations_deg(bank.tracks[k]),
                                   atol=1e-6)


def test_the_policy_plans_from_the_demonstrations_with_its_own_planner(reference_policy, episodes):
    i = episodes.tasks.index("pour")
    centre = np.array([0.5, -0.1, 0.8])
    bottle = torch.as_tensor(episodes.tracks[i, 0] + centre, dtype=torch.float32)[None]
    cup = torch.as_tensor(episodes.targets[i] + centre, dtype=torch.float32)[None]
    plan = reference_policy.plan(bottle, cup, ["pour the grains into the cup"], num_candidates=3)[0]
    bank = demonstration_bank(reference_policy.config)
    assert plan.candidates.shape == (min(3, bank.labels.count("pour")), 100, 25, 3)
    np.testing.assert_allclose(plan.poses_world[0, :3, 3], bottle[0].numpy().mean(axis=0), atol=1e-5)
    # no randomness: the same scene plans the same twice
    again = reference_policy.plan(bottle, cup, ["pour"], num_candidates=3)[0]
    np.testing.assert_allclose(again.candidates, plan.candidates)
    assert again.plan.index == plan.plan.index


def test_bad_reference_settings_are_typed_errors(tiny_dataset, tmp_path):
    with pytest.raises(ParticlePolicyError, match="generator='copy'"):
        ParticleDiffusionConfig(device="cpu", generator="copy")
    with pytest.raises(ParticlePolicyError, match="pass reference_dataset=PATH"):
        ParticleDiffusionConfig(device="cpu", generator="nearest_demonstration")
    with pytest.raises(ParticlePolicyError, match="no meta/particle.json"):
        DemonstrationBank.from_prepared(tmp_path, 25, 100, "mean")
    with pytest.raises(ParticlePolicyError, match="N=25, T=100.*the policy reads N=16"):
        DemonstrationBank.from_prepared(tiny_dataset, 16, 100, "mean")
    with pytest.raises(ParticlePolicyError, match="cup_centre='mean'.*cup_centre='axis'"):
        DemonstrationBank.from_prepared(tiny_dataset, 25, 100, "axis")
    bank = DemonstrationBank.from_prepared(tiny_dataset, 25, 100, None)
    bank = dataclasses.replace(bank, labels=["pick"] * len(bank.labels))
    with pytest.raises(ParticlePolicyError, match="no training demonstration of 'pour'"):
        bank.nearest(bank.tracks[0, 0], bank.targets[0], "pour", 3)


def test_the_generator_survives_a_saved_config(tmp_path, tiny_dataset):
    config = ParticleDiffusionConfig(device="cpu", generator="nearest_demonstration", reference_dataset=str(tiny_dataset))
    config._save_pretrained(tmp_path)
    saved = json.loads((tmp_path / "config.json").read_text())
    assert saved["generator"] == "nearest_demonstration" and saved["reference_dataset"] == str(tiny_dataset)
