"""Resume and fine-tuning through LeRobot's own flags, with the real ``lerobot-train`` CLI:
train with checkpoints, ``--config_path=<ckpt>/train_config.json --resume=true``, then
``--policy.path=<ckpt>`` on another prepared dataset; the checkpoints' processors load and a
saved and reloaded policy plans exactly as before."""

import json
import re
import subprocess

import numpy as np
import pytest
import torch
from policy_helpers import REPO, cli_env, lerobot_train_exe
from safetensors.torch import load_file

from lerobot_particle.policy import ParticleDiffusionPolicy

TINY_FLAGS = ["--policy.unet1d_down_dims=[16,32,64]", "--policy.num_inference_steps=3", "--policy.condition_dim=32",
              "--policy.unet1d_step_embed_dim=32"]
COMMON = ["--num_workers=0", "--policy.push_to_hub=false", "--dataset.video_backend=pyav", "--log_freq=1"]
LOG = re.compile(r"step:(\d+) .*?loss:([0-9.]+) .*?lr:([0-9.e+-]+)")

# two lerobot-train runs and a fine-tune (about 30 s): the slow tier
pytestmark = pytest.mark.slow


def _train(args: list[str]) -> list[tuple[int, float, float]]:
    """Run lerobot-train; returns the logged (step, loss, lr) rows."""
    proc = subprocess.run([lerobot_train_exe(), *args], capture_output=True, text=True, env=cli_env(), cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return [(int(s), float(loss), float(lr)) for s, loss, lr in LOG.findall(proc.stdout + proc.stderr)]


def _adam_steps(checkpoint_dir) -> set[float]:
    state = load_file(str(checkpoint_dir / "training_state" / "optimizer_state.safetensors"))
    return {float(v) for k, v in state.items() if k.endswith("/step")}


def _weights(pretrained) -> dict[str, torch.Tensor]:
    return load_file(str(pretrained / "model.safetensors"))


@pytest.fixture(scope="module")
def runs(tiny_dataset, tmp_path_factory):
    from lerobot_particle.data.synthetic_dataset import make_synthetic_prepared_dataset

    tmp = tmp_path_factory.mktemp("resume")
    out = tmp / "run"
    first = _train(["--policy.type=particle", "--dataset.repo_id=local/tiny", f"--dataset.root={tiny_dataset}",
                    "--policy.device=cpu", "--steps=2", "--batch_size=4", "--save_freq=2", "--seed=3",
                    f"--output_dir={out}", *COMMON, *TINY_FLAGS])
    ckpt2 = out / "checkpoints" / "000002"
    resumed = _train([f"--config_path={ckpt2 / 'pretrained_model' / 'train_config.json'}", "--resume=true", "--steps=4"])
    other = tmp / "other"
    make_synthetic_prepared_dataset(other, n_demos=3, seed=1, repo_id="local/other")
    ckpt4 = out / "checkpoints" / "000004"
    tuned = _train([f"--policy.path={ckpt4 / 'pretrained_model'}", "--dataset.repo_id=local/other",
                    f"--dataset.root={other}", "--steps=2", "--batch_size=4", "--save_freq=2",
                    f"--output_dir={tmp / 'finetune'}", *COMMON])
    return {"first": first, "resumed": resumed, "tuned": tuned, "ckpt2": ckpt2, "ckpt4": ckpt4,
            "ft": tmp / "finetune" / "checkpoints" / "000002"}


def test_resume_continues_steps_schedule_and_optimizer(runs):
    assert [r[0] for r in runs["first"]] == [1, 2]
    assert [r[0] for r in runs["resumed"]] == [3, 4], "resume must continue the step counter, not restart it"
    # the warm-up schedule continues: lr = 1e-3 * step / 500
    np.testing.assert_allclose([r[2] for r in runs["resumed"]], [6e-6, 8e-6], rtol=1e-6)
    assert all(np.isfinite(r[1]) and 0 < r[1] < 10 for r in runs["first"] + runs["resumed"])
    assert json.loads((runs["ckpt4"] / "training_state" / "training_step.json").read_text())["step"] == 4
    # Adam's state was loaded from the step-2 checkpoint: a fresh optimiser would count 2 steps here
    assert _adam_steps(runs["ckpt2"]) == {2.0} and _adam_steps(runs["ckpt4"]) == {4.0}
    before, after = _weights(runs["ckpt2"] / "pretrained_model"), _weights(runs["ckpt4"] / "pretrained_model")
    assert torch.equal(before["statistics.bounds_low"], after["statistics.bounds_low"])
    assert any(not torch.equal(before[k], after[k]) for k in before if k.startswith("model."))


def test_finetune_starts_from_the_checkpoint_weights(runs):
    assert [r[0] for r in runs["tuned"]] == [1, 2]  # a new run: its own step counter and optimiser
    assert _adam_steps(runs["ft"]) == {2.0}
    base, tuned = _weights(runs["ckpt4"] / "pretrained_model"), _weights(runs["ft"] / "pretrained_model")
    assert set(base) == set(tuned)
    model_keys = [k for k in base if k.startswith("model.") and base[k].is_floating_point()]
    # two Adam steps at warm-up lr (2e-6, 4e-6) move each weight by ~1e-5; a fresh initialisation by ~0.1
    assert max(float((tuned[k] - base[k]).abs().max()) for k in model_keys) < 1e-4
    assert any(not torch.equal(tuned[k], base[k]) for k in model_keys)
    # the bounds and feature statistics travel with the weights
    for k in ("statistics.bounds_low", "statistics.bounds_high", "statistics.feature_mean"):
        assert torch.equal(base[k], tuned[k]), k
    cfg = json.loads((runs["ft"] / "pretrained_model" / "train_config.json").read_text())
    assert cfg["dataset"]["repo_id"] == "local/other" and cfg["policy"]["pretrained_path"]


@pytest.mark.parametrize("which", ["ckpt4", "ft"])
def test_checkpoint_processors_load_and_plans_survive_save_and_reload(runs, which, tmp_path):
    from lerobot.policies.factory import make_pre_post_processors

    path = runs[which] / "pretrained_model"
    steps = [s["registry_name"] for s in json.loads((path / "policy_preprocessor.json").read_text())["steps"]]
    assert "normalizer_processor" in steps
    policy = ParticleDiffusionPolicy.from_pretrained(path)
    policy.eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(path),
                                         preprocessor_overrides={"device_processor": {"device": "cpu"}})
    rng = np.random.default_rng(0)
    obs = {"observation.particles.bottle": torch.as_tensor(rng.normal(0.3, 0.03, (2, 60, 3)), dtype=torch.float32),
           "observation.particles.cup": torch.as_tensor(rng.normal(0.0, 0.03, (2, 40, 3)), dtype=torch.float32),
           "task": ["pour", "pick"]}
    batch = pre(dict(obs))
    for key in ("observation.particles.bottle", "observation.particles.cup"):
        assert torch.equal(batch[key], obs[key]), "the IDENTITY normaliser must leave the clouds untouched"
    torch.manual_seed(0)
    action = post(policy.select_action(batch))
    assert action.shape == (2, 7) and torch.isfinite(action).all()

    def plan(p):
        return p.plan(obs["observation.particles.bottle"], obs["observation.particles.cup"], obs["task"],
                      num_candidates=4, generator=torch.Generator().manual_seed(7))

    plans = plan(policy)
    policy.save_pretrained(tmp_path / "saved")
    reloaded = ParticleDiffusionPolicy.from_pretrained(tmp_path / "saved")
    reloaded.eval()
    for a, b in zip(plans, plan(reloaded)):
        np.testing.assert_array_equal(a.candidates, b.candidates)
        np.testing.assert_array_equal(a.actions, b.actions)
        assert a.plan.index == b.plan.index
