"""``lerobot-eval --env.type=pour`` runs the particle policy through the real CLI (real MuJoCo)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from policy_helpers import REPO, cli_env


def test_lerobot_eval_runs_the_particle_policy_on_the_pour_env(trained_checkpoint, tmp_path):
    exe = str(Path(sys.executable).with_name("lerobot-eval"))
    out = tmp_path / "eval"
    cmd = [exe, f"--policy.path={trained_checkpoint}", "--env.type=pour", "--env.task=PourFranka-v0",
           "--env.configuration=A2->C2", "--env.n_grains=8", "--env.episode_length=8", "--eval.n_episodes=1",
           "--eval.batch_size=1", "--policy.device=cpu", f"--output_dir={out}"]
    env = {**cli_env(), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    videos = list((out / "videos").rglob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000  # LeRobot's own episode video


@pytest.mark.slow
def test_lerobot_eval_runs_the_full_task_by_default(trained_checkpoint, tmp_path):
    """``--env.type=pour`` with no task is the full task: the policy reads the env's (8,) action and
    grasps the bottle (TCP pose + gripper actions) through the real CLI."""
    exe = str(Path(sys.executable).with_name("lerobot-eval"))
    out = tmp_path / "eval"
    cmd = [exe, f"--policy.path={trained_checkpoint}", "--policy.feasibility_arm=franka", "--env.type=pour",
           "--env.configuration=A1->C1", "--env.n_grains=8", "--env.episode_length=40", "--eval.n_episodes=1",
           "--eval.batch_size=1", "--policy.device=cpu", f"--output_dir={out}"]
    env = {**cli_env(), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert json.loads((out / "eval_info.json").read_text())["overall"]["n_episodes"] == 1


@pytest.mark.slow
def test_lerobot_eval_runs_the_closed_loop_on_a_perturbed_env(trained_checkpoint, tmp_path):
    """The closed-loop policy (``--policy.replan_hz``) and a perturbation of every episode
    (``--env.cup_shift``, JSON) go through the real CLI unchanged."""
    exe = str(Path(sys.executable).with_name("lerobot-eval"))
    out = tmp_path / "eval"
    cmd = [exe, f"--policy.path={trained_checkpoint}", "--policy.replan_hz=5", "--env.type=pour",
           "--env.task=PourFranka-v0", "--env.configuration=A2->C2", "--env.n_grains=8", "--env.episode_length=8",
           '--env.cup_shift={"offset_m": [0.05, 0.0], "at": 2}', "--env.first_frame_noise=5", "--eval.n_episodes=1",
           "--eval.batch_size=1", "--policy.device=cpu", f"--output_dir={out}"]
    env = {**cli_env(), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert json.loads((out / "eval_info.json").read_text())["overall"]["n_episodes"] == 1


@pytest.mark.slow
def test_lerobot_eval_plans_with_a_urdf_given_by_path(trained_checkpoint, tmp_path):
    """``--policy.feasibility_arm=<path to a URDF>``: the planner's feasibility search runs on
    the arm read from that file (here a URDF of the Panda) through the real CLI; a path that
    is not there is refused with the reason."""
    from arm_urdf import mjcf_to_urdf

    from lerobot_particle.planning import description_path

    urdf = mjcf_to_urdf(description_path("franka"), tmp_path / "my_panda.urdf")
    exe = str(Path(sys.executable).with_name("lerobot-eval"))
    env = {**cli_env(), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}

    def run(arm, out):
        cmd = [exe, f"--policy.path={trained_checkpoint}", f"--policy.feasibility_arm={arm}", "--env.type=pour",
               "--env.task=PourFranka-v0", "--env.configuration=A2->C2", "--env.n_grains=8", "--env.episode_length=8",
               "--eval.n_episodes=1", "--eval.batch_size=1", "--policy.device=cpu", f"--output_dir={out}"]
        return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO, timeout=600)

    proc = run(urdf, tmp_path / "eval")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]["n_episodes"] == 1
    proc = run(tmp_path / "no_such_arm.urdf", tmp_path / "eval_missing")
    assert proc.returncode != 0 and "no such robot description" in proc.stdout + proc.stderr
