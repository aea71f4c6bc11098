"""Shared fixtures: a tiny prepared dataset from synthetic pours and a policy on it."""

import os
import subprocess
from pathlib import Path

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import torch

# One thread: on a small shared CPU, torch's default of one thread per core stalls badly
# whenever another process holds a core.
torch.set_num_threads(1)

from policy_helpers import REPO, TINY, cli_env, lerobot_train_exe, make_tiny_policy, tiny_train_command  # noqa: E402,F401


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> Path:
    from shared_fixture import build_once

    from lerobot_particle.data.synthetic_dataset import make_synthetic_prepared_dataset

    return build_once(tmp_path_factory, "tiny_dataset",
                      lambda root: make_synthetic_prepared_dataset(root, n_demos=4, seed=0, repo_id="local/tiny"))


@pytest.fixture(scope="session")
def tiny_meta(tiny_dataset):
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    return LeRobotDatasetMetadata("local/tiny", root=tiny_dataset)


@pytest.fixture(scope="session")
def trained_checkpoint(tiny_dataset, tmp_path_factory) -> Path:
    """A 2-step ``lerobot-train --policy.type=particle`` run through the real CLI (built once per test run)."""
    from shared_fixture import build_once

    def train(out: Path) -> None:
        cmd = tiny_train_command(tiny_dataset, out, 2, "--log_freq=1")
        proc = subprocess.run(cmd, capture_output=True, text=True, env=cli_env(), cwd=REPO, timeout=300)
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]

    ckpt = build_once(tmp_path_factory, "trained_checkpoint", train) / "checkpoints" / "000002" / "pretrained_model"
    assert (ckpt / "model.safetensors").is_file()
    return ckpt
