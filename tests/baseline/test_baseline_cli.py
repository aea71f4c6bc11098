"""The visual baseline end to end through the real CLIs: record-robot-demos -> lerobot-train
--policy.type=diffusion (configs/diffusion_baseline.json) -> grid-eval, closed loop on images."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_particle.evaluation.grid import env_kwargs_for_policy

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "policy"))
from policy_helpers import cli_env, lerobot_train_exe  # noqa: E402

PARTICLE = str(Path(sys.executable).with_name("lerobot-particle"))


@pytest.fixture(scope="module")
def diffusion_checkpoint(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("visual")
    env = dict(cli_env(), MUJOCO_GL="egl")
    demos = tmp / "demos"
    subprocess.run([PARTICLE, "record-robot-demos", "--output", str(demos), "--demos", "1", "--seed", "3",
                    "--image-size", "32", "--grains", "20"], check=True, env=env, capture_output=True, text=True)
    out = tmp / "train"
    res = subprocess.run([
        lerobot_train_exe(), f"--config_path={REPO / 'configs' / 'diffusion_baseline.json'}",
        "--dataset.repo_id=local/pour_franka_visual", f"--dataset.root={demos}", "--dataset.video_backend=pyav",
        "--policy.device=cpu", "--num_workers=0", "--policy.push_to_hub=false", "--steps=2", "--batch_size=2",
        "--save_freq=2", "--log_freq=1", f"--output_dir={out}", "--job_name=visual_test",
        # tiny: the shipped config's 64 px resize / 56 px crop would not fit 32 px images
        "--policy.resize_shape=[32,32]", "--policy.crop_shape=[28,28]", "--policy.down_dims=[16,32,64]",
    ], env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return out / "checkpoints" / "last" / "pretrained_model"


def test_the_shipped_config_is_the_thesis_setting():
    cfg = json.loads((REPO / "configs" / "diffusion_baseline.json").read_text())["policy"]
    assert cfg["type"] == "diffusion" and cfg["n_obs_steps"] == 8 and cfg["horizon"] == 16
    assert cfg["pretrained_backbone_weights"] is None  # nothing is downloaded


def test_grid_eval_runs_the_trained_diffusion_policy_closed_loop(diffusion_checkpoint, tmp_path):
    from lerobot_particle.evaluation.grid import read_policy_config

    config = read_policy_config(diffusion_checkpoint)
    kwargs = env_kwargs_for_policy(config)
    assert kwargs["pixels_cameras"] == ("front", "side") and kwargs["image_size"] == (32, 32)
    assert kwargs["action_frame"] == "world" and kwargs["obs_every"] == 1
    out = tmp_path / "eval"
    res = subprocess.run([PARTICLE, "grid-eval", f"--policy.path={diffusion_checkpoint}", "--configurations", "A1->C1",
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


def test_lerobot_eval_runs_the_diffusion_policy_on_the_pour_env(diffusion_checkpoint, tmp_path):
    exe = str(Path(sys.executable).with_name("lerobot-eval"))
    res = subprocess.run([exe, f"--policy.path={diffusion_checkpoint}", "--env.type=pour", "--env.task=PourFranka-v0",
                          "--env.cameras=[front,side]", "--env.observation_height=32", "--env.observation_width=32",
                          "--env.action_frame=world", "--env.episode_length=10", "--env.n_grains=20",
                          "--eval.n_episodes=1", "--eval.batch_size=1", "--policy.device=cpu",
                          f"--output_dir={tmp_path / 'eval'}"], env=dict(cli_env(), MUJOCO_GL="egl"),
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    assert list((tmp_path / "eval" / "videos").rglob("*.mp4"))  # LeRobot's own episode videos
