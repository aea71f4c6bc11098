"""Helpers shared by the policy tests (a module of its own: two folders' conftest.py
files cannot both be imported as ``conftest``)."""

import os
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
#: A small, fast policy: the default code path with a narrow 1D UNet and 3 DDIM steps.
TINY = {"unet1d_down_dims": (16, 32, 64), "num_inference_steps": 3, "condition_dim": 32, "unet1d_step_embed_dim": 32}


def lerobot_train_exe() -> str:
    exe = Path(sys.executable).with_name("lerobot-train")
    return str(exe) if exe.exists() else shutil.which("lerobot-train")


def cli_env() -> dict:
    env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", TOKENIZERS_PARALLELISM="false")
    env.pop("HF_ENDPOINT", None)
    return env


def tiny_train_command(dataset_root, output_dir, steps: int, *extra: str) -> list[str]:
    """``lerobot-train`` of the tiny policy (the TINY sizes) on a local dataset, saving at the last step."""
    return [lerobot_train_exe(), "--policy.type=particle", "--dataset.repo_id=local/tiny", f"--dataset.root={dataset_root}",
            "--policy.device=cpu", "--num_workers=0", "--policy.push_to_hub=false", f"--steps={steps}", "--batch_size=4",
            f"--output_dir={output_dir}", "--dataset.video_backend=pyav", f"--save_freq={steps}",
            "--policy.unet1d_down_dims=[16,32,64]", "--policy.num_inference_steps=3", "--policy.condition_dim=32",
            "--policy.unet1d_step_embed_dim=32", *extra]


def make_tiny_policy(meta, **overrides):
    import torch
    from lerobot.policies.factory import make_policy

    import lerobot_policy_particle  # noqa: F401
    from lerobot_particle.policy import ParticleDiffusionConfig

    torch.manual_seed(0)
    cfg = ParticleDiffusionConfig(device="cpu", push_to_hub=False, **{**TINY, **overrides})
    return make_policy(cfg, ds_meta=meta)
