"""The privileged baseline end to end through the real CLIs: record-robot-demos --observation state
(the objects' true poses, no images) -> lerobot-train --policy.type=diffusion
(configs/diffusion_privileged.json) -> grid-eval and lerobot-eval, closed loop on the poses."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_particle.evaluation.errors import EvaluationError
from lerobot_particle.evaluation.trial import env_kwargs_for_policy, read_policy_config

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "policy"))
from policy_helpers import cli_env, lerobot_train_exe  # noqa: E402

PARTICLE = str(Path(sys.executable).with_name("lerobot-particle"))
PRESET = REPO / "configs" / "diffusion_privileged.json"


def _env() -> dict:
    return dict(cli_env(), MUJOCO_GL="egl")


@pytest.fixture(scope="module")
def state_demos(tmp_path_factory):
    demos = tmp_path_factory.mktemp("privileged") / "demos"
    res = subprocess.run([PARTICLE, "record-robot-demos", "--observation", "state", "--output", str(demos), "--demos", "2",
                          "--seed", "3", "--grains", "20"], env=_env(), capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return demos


@pytest.fixture(scope="module")
def privileged_checkpoint(state_demos, tmp_path_factory):
    out = tmp_path_factory.mktemp("privileged_train") / "train"
    res = subprocess.run([
        lerobot_train_exe(), f"--config_path={PRESET}", "--dataset.repo_id=local/pour_franka_state",
        f"--dataset.root={state_demos}", "--policy.device=cpu", "--num_workers=0", "--policy.push_to_hub=false",
        "--steps=3", "--batch_size=4", "--save_freq=3", "--log_freq=1", f"--output_dir={out}", "--job_name=privileged_test",
        "--policy.down_dims=[16,32,64]",  # tiny; the preset's own sizes are checked below
    ], env=_env(), capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return out / "checkpoints" / "last" / "pretrained_model"


def test_the_shipped_preset_is_push_t_sized_and_normalises_the_poses():
    cfg = json.loads(PRESET.read_text())["policy"]
    assert cfg["type"] == "diffusion"
    assert (cfg["n_obs_steps"], cfg["horizon"], cfg["n_action_steps"]) == (2, 16, 8)
    assert cfg["drop_n_last_frames"] == cfg["horizon"] - cfg["n_action_steps"] - cfg["n_obs_steps"] + 1
    assert cfg["normalization_mapping"]["ENV"] == "MIN_MAX"  # else observation.environment_state is not normalised
    assert cfg["pretrained_backbone_weights"] is None  # nothing is downloaded


def test_make_baseline_privileged_evaluates_the_baseline_subset_with_the_subset_split_seeds():
    import re

    from gym_pour import get_configuration
    from lerobot_particle.baseline.record import BASELINE_CONFIGURATIONS
    from lerobot_particle.evaluation.registry import VISUAL

    makefile = (REPO / "Makefile").read_text()
    subset = re.search(r"^PRIVILEGED_SUBSET := (.+)$", makefile, re.M).group(1).split()
    assert [get_configuration(c).name for c in subset] == list(BASELINE_CONFIGURATIONS)
    recipe = makefile[makefile.index("\nbaseline-privileged:"):].split("\n\n")[0]
    assert "--observation state" in recipe and "configs/diffusion_privileged.json" in recipe
    trials = VISUAL["subset"].trials  # baseline-eval --seed 0: the same trials as the other two policies
    assert f"--trials {trials} --seed 0" in recipe and "$(RUNS)/visual_subset/privileged" in recipe


@pytest.mark.slow
def test_state_demos_are_a_lerobot_dataset_of_poses_without_images(state_demos):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_particle.baseline.record import META_FILE

    ds = LeRobotDataset("local/pour_franka_state", root=state_demos)
    assert ds.meta.total_episodes == 2 and ds.fps == 10 and ds.meta.robot_type == "franka"
    assert not [k for k in ds.features if "image" in k]
    assert tuple(ds.features["observation.environment_state"]["shape"]) == (14,)
    assert tuple(ds.features["observation.state"]["shape"]) == (14,) and tuple(ds.features["action"]["shape"]) == (7,)
    meta = json.loads((state_demos / META_FILE).read_text())
    assert meta["observation"] == "state" and meta["cameras"] == []
    f = ds[0]
    assert set(f) >= {"observation.environment_state", "observation.state", "action", "task"}
    bottle, cup = f["observation.environment_state"].numpy()[:7], f["observation.environment_state"].numpy()[7:]
    np.testing.assert_allclose(np.linalg.norm(bottle[3:]), 1.0, atol=1e-5)
    np.testing.assert_allclose(cup[2:], [0, 1, 0, 0, 0], atol=1e-6)  # the cup stands upright on the table
    # frame 0 holds the bottle where the first action (the oracle's first target) starts it from
    np.testing.assert_allclose(bottle[:3], f["action"].numpy()[:3], atol=0.02)
    assert 0.08 < bottle[2] < 0.11  # grasped 9 cm above the table


@pytest.mark.slow
def test_grid_eval_runs_the_privileged_policy_closed_loop(privileged_checkpoint, tmp_path):
    config = read_policy_config(privileged_checkpoint)
    assert set(config.input_features) == {"observation.environment_state", "observation.state"}
    assert env_kwargs_for_policy(config) == {"action_frame": "world", "obs_every": 1, "privileged_state": True}
    out = tmp_path / "eval"
    res = subprocess.run([PARTICLE, "grid-eval", f"--policy.path={privileged_checkpoint}", "--protocol", "lifted",
                          "--configurations", "A1->C1",
                          "--trials", "1", "--grains", "20", "--episode-length", "12", "--output", str(out)],
                         env=_env(), capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    assert report["meta"]["policy_type"] == "diffusion" and report["meta"]["env_kwargs"]["privileged_state"] is True
    (trial,) = report["trials"]
    assert trial["configuration"] == "A1->C1" and trial["steps"] >= 1
    assert trial["outcome"] in ("perfect", "near", "fail", "none", "infeasible", "sim_fault")


@pytest.mark.slow
def test_lerobot_eval_runs_the_privileged_policy_on_the_pour_env(privileged_checkpoint, tmp_path):
    exe = str(Path(sys.executable).with_name("lerobot-eval"))
    res = subprocess.run([exe, f"--policy.path={privileged_checkpoint}", "--env.type=pour", "--env.task=PourFranka-v0",
                          "--env.privileged_state=true", "--env.action_frame=world", "--env.episode_length=10",
                          "--env.n_grains=20", "--eval.n_episodes=1", "--eval.batch_size=1", "--policy.device=cpu",
                          f"--output_dir={tmp_path / 'eval'}"], env=_env(), capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1


@pytest.mark.slow
def test_a_policy_with_neither_images_nor_the_poses_is_still_refused(privileged_checkpoint):
    config = read_policy_config(privileged_checkpoint)
    del config.input_features["observation.environment_state"]
    with pytest.raises(EvaluationError, match=r"neither observation.images.\* nor observation.environment_state"):
        env_kwargs_for_policy(config)
