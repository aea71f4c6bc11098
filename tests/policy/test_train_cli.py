"""The real ``lerobot-train`` CLI on a tiny prepared dataset, then the checkpoint in use:
loading with its processors, planning, ``lerobot-particle validate`` and a hub push."""

import json
import subprocess

import numpy as np
import pytest
import torch
from policy_helpers import REPO, cli_env, lerobot_train_exe, tiny_train_command

from lerobot_particle.policy import ParticleDiffusionPolicy


def test_lerobot_train_writes_a_loadable_checkpoint(trained_checkpoint):
    from lerobot.policies.factory import make_pre_post_processors

    cfg = json.loads((trained_checkpoint / "config.json").read_text())
    assert cfg["type"] == "particle" and cfg["drop_n_last_frames"] == 0
    assert (trained_checkpoint / "policy_preprocessor.json").is_file()
    policy = ParticleDiffusionPolicy.from_pretrained(trained_checkpoint)
    assert int(policy.statistics.feature_count.sum()) > 0, "feature statistics were not saved with the checkpoint"
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(trained_checkpoint))
    rng = np.random.default_rng(0)
    obs = {"observation.particles.bottle": torch.as_tensor(rng.normal(0.3, 0.03, (2, 60, 3)), dtype=torch.float32),
           "observation.particles.cup": torch.as_tensor(rng.normal(0.0, 0.03, (2, 40, 3)), dtype=torch.float32),
           "task": ["pour", "pick"]}
    batch = pre(obs)
    action = post(policy.select_action(batch))
    assert action.shape == (2, 7) and action.dtype == torch.float32
    np.testing.assert_allclose(action[:, 3:].norm(dim=1).numpy(), 1.0, atol=1e-5)  # unit quaternion


def test_validate_command_writes_tables_and_plots(trained_checkpoint, tiny_dataset, tmp_path, capsys):
    from lerobot_particle.cli import main

    rc = main(["validate", f"--policy.path={trained_checkpoint}", f"--dataset.root={tiny_dataset}", "--candidates", "3",
               "--output", str(tmp_path / "val"), "--plots", "1"])
    assert rc == 0
    report = json.loads((tmp_path / "val" / "validation.json").read_text())
    # the policy's three variants, and the reference: the nearest training demonstration of each sample's action
    assert report["variants"] == ["single", "selected", "selected_corrected", "nearest_demonstration"]
    assert report["count"] == 3  # the validation split of the tiny dataset: one demo x 3 phases
    from lerobot_particle.policy.validation import load_prepared_episodes

    episodes = load_prepared_episodes(tiny_dataset)
    for r in report["per_sample"]:
        j = r["nearest_demonstration_index"]
        assert j in episodes.split("train") and episodes.tasks[j] == r["action"]
        assert r["metrics"]["nearest_demonstration"]["endpoint_error_m"] >= 0
    assert set(report["mean"]["selected"]) >= {"endpoint_error_m", "chamfer_distance_m", "mahalanobis_sq"}
    # Selection picks the smallest D_M^2 among the candidates, so on average it is no worse than one sample.
    assert report["mean"]["selected"]["mahalanobis_sq"] <= report["mean"]["single"]["mahalanobis_sq"] + 1e-9
    # the floor: the held-out demonstrations' own D² against the training statistics
    per_sample = [r["demonstration_mahalanobis_sq"] for r in report["per_sample"]]
    assert len(per_sample) == 3 and report["demonstration_mahalanobis_sq"] == pytest.approx(np.mean(per_sample))
    # and the results page sets the validation table beside the thesis' Tables 5.1 / 5.2
    from lerobot_particle.evaluation.results_page import _validation_section

    section = _validation_section(tmp_path / "val" / "validation.json")
    assert "| mahalanobis_sq |" in section and "5.2226 | 1.8902 |" in section and "the floor" in section
    assert "nearest_demonstration is not the policy's" in section and "Per action, endpoint_error_m" in section
    # how the unsmoothed poses turn per step, beside the demonstrations' own peak
    assert "| peak_step_rotation_deg (unsmoothed poses) |" in section
    peaks = [r["demonstration_peak_step_rotation_deg"] for r in report["per_sample"]]
    assert report["demonstration_peak_step_rotation_deg"] == pytest.approx(np.mean(peaks)) and min(peaks) > 0
    for variant in report["variants"]:
        m = report["mean"][variant]
        assert 0 <= m["median_step_rotation_deg"] <= m["peak_step_rotation_deg"] <= 180
    assert (tmp_path / "val" / "validation.md").is_file()
    pngs = list((tmp_path / "val").glob("*.png"))
    assert len(pngs) == 1 and pngs[0].read_bytes()[:4] == b"\x89PNG"
    assert "endpoint_error_m" in capsys.readouterr().out


def test_validate_rejects_another_policy_type(tmp_path, tiny_dataset, capsys):
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig

    from lerobot_particle.cli import main

    ACTConfig(device="cpu", input_features={"observation.state": PolicyFeature(FeatureType.STATE, (2,))},
              output_features={"action": PolicyFeature(FeatureType.ACTION, (2,))}).save_pretrained(tmp_path)
    assert main(["validate", f"--policy.path={tmp_path}", f"--dataset.root={tiny_dataset}"]) == 2
    assert "'act'" in capsys.readouterr().err


def test_push_to_hub_writes_a_model_card(trained_checkpoint, monkeypatch):
    """``push_model_to_hub`` of the checkpoint against the local hub stub (offline)."""
    from hub_stub import HubStub, patched_endpoint
    from huggingface_hub import RepoCard
    from lerobot.configs.train import TrainPipelineConfig

    policy = ParticleDiffusionPolicy.from_pretrained(trained_checkpoint)
    train_cfg = TrainPipelineConfig.from_pretrained(trained_checkpoint)
    policy.config.repo_id = "user/particle-test"
    monkeypatch.setattr(RepoCard, "validate", lambda self, repo_type=None: None)  # posts to huggingface.co
    with HubStub() as hub, patched_endpoint(monkeypatch, hub.endpoint):
        policy.push_model_to_hub(train_cfg)
        files = hub.files["user/particle-test"]
    assert {"model.safetensors", "config.json", "train_config.json", "README.md"} <= set(files)
    card = files["README.md"].decode()
    assert "particle" in card and "lerobot" in card and "local/tiny" in card
    assert ("commit", "user/particle-test") in hub.requests


@pytest.mark.slow
def test_lerobot_train_with_the_shipped_cpu_config(tiny_dataset, tmp_path):
    """``--config_path=configs/particle_cpu.json`` (the default model) trains through the CLI."""
    cmd = [lerobot_train_exe(), f"--config_path={REPO / 'configs' / 'particle_cpu.json'}", "--dataset.repo_id=local/tiny",
           f"--dataset.root={tiny_dataset}", "--policy.device=cpu", "--num_workers=0", "--policy.push_to_hub=false",
           "--steps=2", "--batch_size=4", f"--output_dir={tmp_path / 'run'}", "--dataset.video_backend=pyav", "--save_freq=2"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=cli_env(), cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    cfg = json.loads((tmp_path / "run" / "checkpoints" / "000002" / "pretrained_model" / "config.json").read_text())
    assert cfg["backbone"] == "unet1d" and cfg["num_inference_steps"] == 2


def test_validate_takes_policy_overrides_and_refuses_unknown_ones(trained_checkpoint, tiny_dataset, tmp_path, capsys):
    from lerobot_particle.cli import main

    rc = main(["validate", f"--policy.path={trained_checkpoint}", f"--dataset.root={tiny_dataset}", "--candidates", "3",
               "--output", str(tmp_path / "val"), "--plots", "0", "--policy-override", "selection_distance_conditioned=true"])
    assert rc == 0
    report = json.loads((tmp_path / "val" / "validation.json").read_text())
    assert report["policy_overrides"] == {"selection_distance_conditioned": True}
    capsys.readouterr()
    assert main(["validate", f"--policy.path={trained_checkpoint}", f"--dataset.root={tiny_dataset}",
                 "--output", str(tmp_path / "val2"), "--policy-override", "selection_distance_conditiond=true"]) == 2
    assert "did you mean selection_distance_conditioned" in capsys.readouterr().err


def test_refresh_stats_gives_an_old_checkpoint_the_pour_point(trained_checkpoint, tiny_dataset, tmp_path, capsys):
    """A checkpoint saved before the pour point was kept (its buffers removed here) gains it from
    its prepared dataset with the same weights; a bad output path is refused before anything is written."""
    import shutil

    from safetensors.torch import load_file, save_file

    from lerobot_particle.cli import main
    from lerobot_particle.data import load_particle_meta

    old = tmp_path / "old"
    shutil.copytree(trained_checkpoint, old)
    state = load_file(old / "model.safetensors")
    kept = {k: v for k, v in state.items() if "pour_point" not in k}
    assert len(kept) == len(state) - 3
    save_file(kept, old / "model.safetensors", metadata={"format": "pt"})
    assert int(ParticleDiffusionPolicy.from_pretrained(old).statistics.pour_point_count.sum()) == 0

    assert main(["refresh-stats", f"--policy.path={old}", f"--dataset.root={tiny_dataset}",
                 "--output", str(old / "inside")]) == 2  # would write into the checkpoint it reads
    assert not (old / "inside").exists()
    assert main(["refresh-stats", f"--policy.path={old}", f"--dataset.root={tiny_dataset}",
                 "--output", str(tmp_path / "new")]) == 0
    assert "pour: features unchanged; pour point" in capsys.readouterr().out
    new = ParticleDiffusionPolicy.from_pretrained(tmp_path / "new")
    prepared = load_particle_meta(tiny_dataset).feature_stats["pour"]
    np.testing.assert_allclose(new.feature_stats("pour").pour_point_mean, prepared.pour_point_mean)
    after = load_file(tmp_path / "new" / "model.safetensors")
    for k, v in kept.items():
        assert torch.equal(after[k], v), k
    assert (tmp_path / "new" / "policy_preprocessor.json").is_file()


@pytest.mark.slow
def test_a_dataset_of_another_size_trains_a_policy_of_that_size_which_plans(tmp_path):
    """``prepare --points 10``: lerobot-train reads N and T from the dataset, and the checkpoint plans with 10 points."""
    import json

    from lerobot_particle.data.synthetic_dataset import make_synthetic_prepared_dataset
    from lerobot_particle.policy.checkpoint import load_particle_policy

    root = tmp_path / "p10"
    make_synthetic_prepared_dataset(root, n_demos=4, seed=0, repo_id="local/p10", N=10, T=40)
    out = tmp_path / "run"
    proc = subprocess.run(tiny_train_command(root, out, 2), capture_output=True, text=True, env=cli_env(), cwd=REPO,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = out / "checkpoints" / "000002" / "pretrained_model"
    config = json.loads((ckpt / "config.json").read_text())
    assert (config["n_particles"], config["horizon"]) == (10, 40)
    policy = load_particle_policy(ckpt)
    rng = np.random.default_rng(0)
    bottle = rng.normal([0.0, -0.2, 0.1], 0.02, (60, 3))
    cup = rng.normal([0.0, 0.1, 0.05], 0.03, (80, 3))
    plan = policy.plan(bottle[None], cup[None], "pour")[0]
    assert plan.candidates.shape[-2:] == (10, 3) and len(plan.poses_world) > 0
