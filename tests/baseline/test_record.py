"""Robot demonstrations for the visual baseline: real MuJoCo pours -> LeRobotDataset on disk."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_particle.baseline.record import (
    BASELINE_CONFIGURATIONS,
    META_FILE,
    RecordConfig,
    RobotDemoError,
    make_env,
    record_robot_demos,
)

REPO = "local/test_robot_demos"
S = 24  # tiny images keep the test fast


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec") / "demos"
    cfg = RecordConfig(num_demos=2, seed=7, image_size=S, n_grains=20)
    ds, stats = record_robot_demos(root, cfg, repo_id=REPO)
    return root, ds, stats


def test_baseline_configurations_are_moves_toward_c():
    assert len(BASELINE_CONFIGURATIONS) == 12
    assert {"A1->B1", "A2->C1", "B1->C2", "B2->C2"} <= set(BASELINE_CONFIGURATIONS)
    assert all((b[0], c[0]) in {("A", "B"), ("A", "C"), ("B", "C")}
               for b, c in (n.split("->") for n in BASELINE_CONFIGURATIONS))


def test_recorded_dataset_loads_back(recorded):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, _, stats = recorded
    assert stats["kept"] == 2 and stats["attempts"] >= 2
    assert not root.with_name(root.name + ".partial").exists()
    ds = LeRobotDataset(REPO, root=root)
    assert ds.meta.total_episodes == 2 and ds.fps == 10 and ds.meta.robot_type == "franka"
    feats = ds.features
    for cam in ("front", "side"):
        assert feats[f"observation.images.{cam}"]["dtype"] == "image"
        assert tuple(feats[f"observation.images.{cam}"]["shape"]) == (S, S, 3)
    assert tuple(feats["observation.state"]["shape"]) == (14,) and tuple(feats["action"]["shape"]) == (7,)
    meta = json.loads((root / META_FILE).read_text())
    eps = meta["episodes"]
    assert [e["configuration"] for e in eps] == list(BASELINE_CONFIGURATIONS[:2])
    assert all(e["outcome"] in ("perfect", "near") for e in eps)
    assert len(ds) == sum(e["frames"] for e in eps) > 150  # ~9 s pours at 10 Hz
    f = ds[0]
    assert f["observation.images.front"].shape == (3, S, S) and f["observation.images.side"].shape == (3, S, S)
    assert float(f["observation.images.front"].std()) > 0.02
    assert f["task"] == "Pour the grains from the bottle into the cup."
    state, act = f["observation.state"].numpy(), f["action"].numpy()
    assert state.shape == (14,)
    np.testing.assert_allclose(np.linalg.norm(state[3:7]), 1.0, atol=1e-4)  # TCP quaternion, then 7 joints
    np.testing.assert_allclose(np.linalg.norm(act[3:]), 1.0, atol=1e-4)
    assert 0.08 < act[2] < 0.12  # the bottle starts grasped ~9 cm above the table
    # the two demonstrations differ (variation + configuration) and the bottle is tilted mid-pour
    a0 = np.stack([ds[i]["action"].numpy() for i in range(eps[0]["frames"])])
    tilt = np.degrees(2 * np.arccos(np.clip(np.abs(a0[:, 3]), 0, 1)))
    assert tilt.max() > 100
    assert eps[0]["variation"] != eps[1]["variation"]


def test_plain_variation_is_the_plain_oracle():
    from gym_pour.oracle import OracleVariation, plan_oracle

    env = make_env(RecordConfig(image_size=16, n_grains=5))
    env.reset(seed=0, options={"configuration": "A1->C1"})
    plain = plan_oracle(env)
    np.testing.assert_array_equal(plan_oracle(env, variation=OracleVariation()), plain)
    v1, v2 = (OracleVariation.sample(np.random.default_rng(1)) for _ in range(2))
    assert v1 == v2  # seeded
    varied = plan_oracle(env, variation=v1)
    assert varied.shape != plain.shape or np.abs(varied - plain).max() > 1e-3
    env.close()


def test_gives_up_and_leaves_nothing(tmp_path):
    root = tmp_path / "demos"
    with pytest.raises(RobotDemoError, match="only 1 of 2 demonstrations succeeded in 1 attempts"):
        record_robot_demos(root, RecordConfig(num_demos=2, image_size=16, n_grains=10, max_attempts=1), repo_id=REPO)
    assert not root.exists() and not root.with_name("demos.partial").exists()


@pytest.mark.slow
def test_cli_rejects_bad_options(tmp_path):
    cli = [str(Path(sys.executable).with_name("lerobot-particle")), "record-robot-demos", "--output",
           str(tmp_path / "x"), "--demos", "1"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    out = subprocess.run(cli + ["--appearance", "neon"], capture_output=True, text=True, env=env, timeout=120, check=False)
    assert out.returncode == 2 and "unknown appearance 'neon'" in out.stderr
    out = subprocess.run(cli + ["--configurations", "A1->A2"], capture_output=True, text=True, env=env, timeout=120, check=False)
    assert out.returncode == 2 and "unknown configuration" in out.stderr
    assert not (tmp_path / "x").exists()


def test_an_unknown_observation_names_the_valid_ones(tmp_path):
    with pytest.raises(RobotDemoError, match=r"unknown observation 'depth'; valid: images, state"):
        record_robot_demos(tmp_path / "demos", RecordConfig(num_demos=1, observation="depth"), repo_id=REPO)
    assert not (tmp_path / "demos").exists()
    cli = [str(Path(sys.executable).with_name("lerobot-particle")), "record-robot-demos", "--output",
           str(tmp_path / "x"), "--demos", "1", "--observation", "depth"]
    out = subprocess.run(cli, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}, timeout=120,
                         check=False)
    assert out.returncode == 2 and "--observation: invalid choice: 'depth'" in out.stderr and "'state'" in out.stderr
    assert not (tmp_path / "x").exists()


def test_state_features_have_the_poses_and_no_images():
    from gym_pour.spaces import ENVIRONMENT_STATE_NAMES
    from lerobot_particle.baseline.record import robot_demo_features

    feats = robot_demo_features(S, "state")
    assert set(feats) == {"observation.environment_state", "observation.state", "action"}
    assert feats["observation.environment_state"]["shape"] == (14,)
    assert feats["observation.environment_state"]["names"] == ENVIRONMENT_STATE_NAMES
    assert robot_demo_features(S) == robot_demo_features(S, "images")  # the visual baseline's, unchanged
    assert {k for k in robot_demo_features(S) if k.startswith("observation.images.")} == {
        "observation.images.front", "observation.images.side"}


@pytest.mark.slow
def test_state_demos_are_the_same_pours_as_the_image_demos(recorded, tmp_path):
    """Same seed and sizes: the same kept pours, frame for frame, with poses instead of images."""
    from gym_pour.transforms import T_to_pose

    root, images, _ = recorded
    state, _ = record_robot_demos(tmp_path / "state", RecordConfig(num_demos=2, seed=7, image_size=S, n_grains=20,
                                                                   observation="state"), repo_id=REPO)
    assert not [k for k in state.features if k.startswith("observation.images.")]
    a, b = images.hf_dataset.with_format("numpy"), state.hf_dataset.with_format("numpy")
    assert len(a) == len(b)
    for key in ("action", "observation.state", "episode_index"):
        np.testing.assert_array_equal(a[key], b[key])
    meta_i, meta_s = (json.loads((r / META_FILE).read_text()) for r in (root, tmp_path / "state"))
    assert [e["seed"] for e in meta_i["episodes"]] == [e["seed"] for e in meta_s["episodes"]]
    assert meta_s["observation"] == "state" and "observation" not in meta_i
    # frame 0's environment_state is the true pose the env started the first pour from
    env = make_env(RecordConfig(image_size=S, n_grains=20, observation="state"))
    _, info = env.reset(seed=meta_s["episodes"][0]["seed"], options={"configuration": meta_s["episodes"][0]["configuration"]})
    env.close()
    np.testing.assert_allclose(b["observation.environment_state"][0][:7], T_to_pose(info["T_world_bottle"]), atol=1e-6)
    np.testing.assert_allclose(b["observation.environment_state"][0][7:], T_to_pose(info["T_world_cup"]), atol=1e-6)


def test_full_task_demos_record_tcp_and_gripper_actions(tmp_path):
    """The full task: the oracle grasps the bottle from the table; the actions are (8,) TCP pose + gripper."""
    from lerobot_particle.baseline.record import FULL_ACTION_NAMES, FULL_STATE_NAMES, robot_demo_features

    feats = robot_demo_features(S, "state", "full")
    assert feats["action"]["shape"] == (8,) and feats["action"]["names"] == FULL_ACTION_NAMES
    assert feats["observation.state"]["shape"] == (len(FULL_STATE_NAMES),) == (15,)
    ds, stats = record_robot_demos(tmp_path / "full", RecordConfig(num_demos=1, seed=7, image_size=S, n_grains=20,
                                                                   observation="state", protocol="full",
                                                                   configurations=["A1->C1"]), repo_id=REPO)
    frames = ds.hf_dataset.with_format("numpy")
    grip = np.stack(frames["action"])[:, 7]
    assert grip[0] == 0.0 and grip.max() == 1.0 and grip[-1] == 0.0  # open, closed on the bottle, released
    meta = json.loads((tmp_path / "full" / META_FILE).read_text())
    assert meta["env"] == "gym_pour/PourFrankaFull-v0" and meta["protocol"] == "full"
    with pytest.raises(RobotDemoError, match="unknown protocol"):
        RecordConfig(protocol="welded").check()
