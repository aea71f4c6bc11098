"""A tiny particle checkpoint, trained by the real ``lerobot-train`` on a synthetic prepared dataset."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

REPO = Path(__file__).resolve().parents[2]


def cli_env() -> dict:
    env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", TOKENIZERS_PARALLELISM="false",
               MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    env.pop("HF_ENDPOINT", None)
    return env


@pytest.fixture(scope="session")
def eval_checkpoint(tmp_path_factory) -> Path:
    """A 2-step ``lerobot-train --policy.type=particle`` checkpoint of a narrow model (3 DDIM steps),
    built once per test run."""
    from shared_fixture import build_once

    from lerobot_particle.data.synthetic_dataset import make_synthetic_prepared_dataset

    def train(base: Path) -> None:
        root = base / "data" / "tiny"
        make_synthetic_prepared_dataset(root, n_demos=4, seed=0, repo_id="local/tiny")
        exe = Path(sys.executable).with_name("lerobot-train")
        cmd = [str(exe) if exe.exists() else shutil.which("lerobot-train"), "--policy.type=particle",
               "--dataset.repo_id=local/tiny", f"--dataset.root={root}", "--policy.device=cpu", "--num_workers=0",
               "--policy.push_to_hub=false", "--steps=2", "--batch_size=4", f"--output_dir={base / 'run'}",
               "--dataset.video_backend=pyav", "--save_freq=2", "--log_freq=1", "--policy.unet1d_down_dims=[16,32,64]",
               "--policy.num_inference_steps=3", "--policy.condition_dim=32", "--policy.unet1d_step_embed_dim=32",
               "--policy.num_candidates=4"]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=cli_env(), cwd=REPO, timeout=300)
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]

    ckpt = build_once(tmp_path_factory, "eval_checkpoint", train) / "run" / "checkpoints" / "000002" / "pretrained_model"
    assert (ckpt / "model.safetensors").is_file()
    return ckpt
