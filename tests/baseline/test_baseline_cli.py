"""The visual baseline end to end through the real CLIs: record-robot-demos -> lerobot-train
--policy.type=diffusion (configs/diffusion_baseline.json, the CPU setting) -> grid-eval, closed loop on images."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_particle.evaluation.trial import env_kwargs_for_policy

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "policy"))
from policy_helpers import cli_env, lerobot_train_exe  # noqa: E402

PARTICLE = str(Path(sys.executable).with_name("lerobot-particle"))


def _shipped(name: str) -> dict:
    return json.loads((REPO / "configs" / f"{name}.json").read_text())


@pytest.fixture(scope="module")
def diffusion_checkpoint(tmp_path_factory):
    """The shipped CPU baseline config, trained 2 steps on one 32 px demonstration (its image
    feature's shape and resize set to 32 px, the UNet narrowed; everything else as shipped)."""
    tmp = tmp_path_factory.mktemp("visual")
    env = dict(cli_env(), MUJOCO_GL="egl")
    demos = tmp / "demos"
    subprocess.run([PARTICLE, "record-robot-demos", "--output", str(demos), "--demos", "1", "--seed", "3",
                    "--image-size", "32", "--grains", "20"], check=True, env=env, capture_output=True, text=True)
    config = _shipped("diffusion_baseline")
    config["policy"]["input_features"]["observation.images.front"]["shape"] = [3, 32, 32]
    config["policy"].update(resize_shape=[32, 32], down_dims=[16, 32, 64])
    config_file = tmp / "diffusion_baseline_32px.json"
    config_file.write_text(json.dumps(config))
    out = tmp / "train"
    res = subprocess.run([
        lerobot_train_exe(), f"--config_path={config_file}",
        "--dataset.repo_id=local/pour_franka_visual", f"--dataset.root={demos}", "--dataset.video_backend=pyav",
        "--policy.device=cpu", "--num_workers=0", "--policy.push_to_hub=false", "--steps=2", "--batch_size=2",
        "--save_freq=2", "--log_freq=1", f"--output_dir={out}", "--job_name=visual_test",
    ], env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return out / "checkpoints" / "last" / "pretrained_model"


def test_the_thesis_config_is_the_thesis_setting():
    """5.4: two cameras (every image feature of the dataset) + the end-effector state, the last 8
    observations, the next 16 poses; nothing downloaded."""
    cfg = _shipped("diffusion_baseline_thesis")["policy"]
    assert cfg["type"] == "diffusion" and cfg["n_obs_steps"] == 8 and cfg["horizon"] == 16
    assert "input_features" not in cfg and cfg["pretrained_backbone_weights"] is None


def test_the_cpu_config_sees_one_camera_and_two_observations():
    import draccus
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    raw = _shipped("diffusion_baseline")["policy"]
    cfg = draccus.decode(DiffusionConfig, {k: v for k, v in raw.items() if k != "type"})
    assert raw["type"] == "diffusion" and cfg.pretrained_backbone_weights is None and cfg.use_group_norm
    assert set(cfg.input_features) == {"observation.images.front", "observation.state"}
    assert cfg.n_obs_steps == 2 and cfg.horizon == 16 and cfg.n_action_steps == 8
    # LeRobot's rule for the frames a sample may start at (horizon - n_action_steps - n_obs_steps + 1)
    assert cfg.drop_n_last_frames == cfg.horizon - cfg.n_action_steps - cfg.n_obs_steps + 1
    assert cfg.resize_shape == (64, 64) and cfg.crop_shape == (57, 57)  # crop_ratio 0.9: a random crop
    # the sampler measured on the subset (docs/experiments.md): DDPM-100 15/18 valid trials, DDIM-10 4/14
    assert cfg.noise_scheduler_type == "DDPM" and cfg.num_inference_steps == cfg.num_train_timesteps == 100


@pytest.mark.slow
def test_grid_eval_runs_the_trained_diffusion_policy_closed_loop(diffusion_checkpoint, tmp_path):
    from lerobot_particle.evaluation.trial import read_policy_config

    config = read_policy_config(diffusion_checkpoint)
    kwargs = env_kwargs_for_policy(config)
    assert kwargs["pixels_cameras"] == ("front",) and kwargs["image_size"] == (32, 32)
    assert kwargs["action_frame"] == "world" and kwargs["obs_every"] == 1
    out = tmp_path / "eval"
    res = subprocess.run([PARTICLE, "grid-eval", f"--policy.path={diffusion_checkpoint}", "--protocol", "lifted",
                          "--configurations", "A1->C1",
                          "--trials", "1", "--grains", "20", "--episode-length", "12", "--appearance", "background",
                          "--output", str(out)], env=dict(cli_env(), MUJOCO_GL="egl"), capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    assert report["meta"]["policy_type"] == "diffusion" and report["meta"]["appearance"] == "background"
    (trial,) = report["trials"]
    assert trial["configuration"] == "A1->C1" and trial["steps"] >= 1
    assert trial["outcome"] in ("perfect", "near", "fail", "none", "infeasible", "sim_fault")


def test_baseline_eval_needs_both_checkpoints(tmp_path):
    res = subprocess.run([PARTICLE, "baseline-eval", "--runs", str(tmp_path), "--baseline", str(tmp_path / "nope")],
                         env=cli_env(), capture_output=True, text=True)
    assert res.returncode != 0 and "no checkpoint" in (res.stdout + res.stderr)


@pytest.mark.slow
def test_lerobot_eval_runs_the_diffusion_policy_on_the_pour_env(diffusion_checkpoint, tmp_path):
    exe = str(Path(sys.executable).with_name("lerobot-eval"))
    res = subprocess.run([exe, f"--policy.path={diffusion_checkpoint}", "--env.type=pour", "--env.task=PourFranka-v0",
                          "--env.cameras=[front]", "--env.observation_height=32", "--env.observation_width=32",
                          "--env.action_frame=world", "--env.episode_length=10", "--env.n_grains=20",
                          "--eval.n_episodes=1", "--eval.batch_size=1", "--policy.device=cpu",
                          f"--output_dir={tmp_path / 'eval'}"], env=dict(cli_env(), MUJOCO_GL="egl"),
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    assert list((tmp_path / "eval" / "videos").rglob("*.mp4"))  # LeRobot's own episode videos
