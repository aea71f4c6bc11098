"""The model conditioned on the request (fill level, share asked; beyond the thesis, its 6.3): trained
through the real ``lerobot-train`` on a tiny prepared dataset that carries ``observation.pour_request``,
then asked for amounts; a checkpoint written before the request existed still loads."""

import json
import subprocess

import numpy as np
import pytest
import torch
from policy_helpers import REPO, cli_env, tiny_train_command

from lerobot_particle.policy import ParticleDiffusionPolicy
from lerobot_particle.policy.errors import ParticlePolicyError

ASKED = [(0.25, 0.5, 47.0), (0.5, 0.25, 94.0), (1.0, 1.0, 189.0), (0.75, 0.75, 142.0), (0.5, 1.0, 94.0), (1.0, 0.5, 189.0)]


@pytest.fixture(scope="module")
def conditioned_data(tmp_path_factory):
    from lerobot_particle.data.synthetic_dataset import make_synthetic_prepared_dataset

    root = tmp_path_factory.mktemp("conditioned") / "data"
    make_synthetic_prepared_dataset(root, n_demos=6, seed=0, repo_id="local/tiny", requests=ASKED)
    return root


@pytest.fixture(scope="module")
def conditioned_checkpoint(conditioned_data):
    out = conditioned_data.parent / "train"
    proc = subprocess.run(tiny_train_command(conditioned_data, out, 2), capture_output=True, text=True, env=cli_env(),
                          cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return out / "checkpoints" / "000002" / "pretrained_model"


def _scene(request=None, batch=1):
    rng = np.random.default_rng(0)
    obs = {"observation.particles.bottle": torch.as_tensor(rng.normal([0.3, 0.0, 0.1], 0.02, (batch, 60, 3)), dtype=torch.float32),
           "observation.particles.cup": torch.as_tensor(rng.normal(0.0, 0.03, (batch, 40, 3)), dtype=torch.float32),
           "task": ["pour"] * batch}
    if request is not None:
        obs["observation.pour_request"] = torch.tensor([request] * batch, dtype=torch.float32)
    return obs


def test_the_checkpoint_is_conditioned_on_the_request_it_was_trained_on(conditioned_checkpoint):
    cfg = json.loads((conditioned_checkpoint / "config.json").read_text())
    assert cfg["input_features"]["observation.pour_request"]["shape"] == [3]
    policy = ParticleDiffusionPolicy.from_pretrained(conditioned_checkpoint)
    N, L = policy.config.n_particles, len(policy.config.action_labels)
    assert policy.model.condition_projection.in_features == 2 * 3 * N + L + 2 + int(policy.config.condition_on_timestep)
    assert policy.feature_stats("pour").request_conditioned  # the selection's μ, Σ on the request survive the checkpoint
    m, t, _ = policy.prepare_observation(_scene()["observation.particles.bottle"], _scene()["observation.particles.cup"])

    def tracks(request):
        return policy.generate_tracks(torch.as_tensor(m), torch.as_tensor(t), ["pour"], 2, torch.Generator().manual_seed(0),
                                      torch.tensor([request], dtype=torch.float32))
    # the same noise, asked differently: other motions; asked the same: the same ones
    assert not torch.allclose(tracks((0.25, 0.25)), tracks((1.0, 1.0)))
    torch.testing.assert_close(tracks((0.5, 0.5)), tracks((0.5, 0.5)))
    with pytest.raises(ParticlePolicyError, match="conditioned on the request"):
        policy.generate_tracks(torch.as_tensor(m), torch.as_tensor(t), ["pour"], 2)


def test_the_conditioned_policy_plans_as_asked_and_refuses_what_it_was_not_made_for(conditioned_checkpoint):
    policy = ParticleDiffusionPolicy.from_pretrained(conditioned_checkpoint)
    for request in ((0.5, 0.25, 94.0), None):  # without a request: all of a full bottle
        policy.reset()
        action = policy.select_action(_scene(request))
        assert action.shape == (1, 7) and torch.isfinite(action).all()
    policy.reset()
    with pytest.raises(ParticlePolicyError, match="fill level 0.05 is outside 0.2..1") as err:
        policy.select_action(_scene((0.05, 0.5, 9.0)))
    assert "\n" not in str(err.value)
    policy.reset()
    with pytest.raises(ParticlePolicyError, match="share to pour 1.5"):
        policy.select_action(_scene((0.5, 1.5, 94.0)))


def test_validate_asks_each_held_out_demonstration_what_it_was_asked(conditioned_checkpoint, conditioned_data, tmp_path):
    from lerobot_particle.cli import main

    rc = main(["validate", f"--policy.path={conditioned_checkpoint}", f"--dataset.root={conditioned_data}", "--candidates", "3",
               "--output", str(tmp_path / "val"), "--plots", "0"])
    assert rc == 0
    report = json.loads((tmp_path / "val" / "validation.json").read_text())
    assert report["count"] == 3 and np.isfinite(report["mean"]["selected"]["endpoint_error_m"])


def test_a_checkpoint_from_before_the_request_loads_unconditioned(trained_checkpoint, tmp_path):
    """The statistics' request buffers are new: a checkpoint without them loads with none, and plans as before."""
    import shutil

    from safetensors.torch import load_file, save_file

    old = tmp_path / "old"
    shutil.copytree(trained_checkpoint, old)
    weights = load_file(old / "model.safetensors")
    dropped = [k for k in weights if "feature_request" in k]
    assert dropped, "the statistics have request buffers"
    save_file({k: v for k, v in weights.items() if k not in dropped}, old / "model.safetensors")
    before = ParticleDiffusionPolicy.from_pretrained(trained_checkpoint)
    policy = ParticleDiffusionPolicy.from_pretrained(old)
    assert not policy.feature_stats("pour").request_conditioned
    for p in (before, policy):
        p.reset()
        torch.manual_seed(0)
    scene = _scene((0.5, 0.25, 94.0))  # an unconditioned policy ignores the request
    torch.manual_seed(0)
    a = before.select_action(scene)
    torch.manual_seed(0)
    torch.testing.assert_close(policy.select_action(scene), a)
