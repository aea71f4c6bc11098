"""LeRobot's multi-process path: ``accelerate launch`` with 2 CPU processes."""

import json
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from policy_helpers import REPO, cli_env, lerobot_train_exe


@pytest.mark.slow
def test_two_process_cpu_training_under_accelerate(tiny_dataset, tmp_path):
    accelerate = Path(sys.executable).with_name("accelerate")
    accelerate = str(accelerate) if accelerate.exists() else shutil.which("accelerate")
    out = tmp_path / "run"
    with socket.socket() as sock:  # a free port for the gloo rendezvous (29500 may be taken)
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    # accelerate launches several CPU processes through its torchrun path (--multi_gpu); with no
    # GPU the Accelerator falls back to MULTI_CPU with the gloo backend. "--cpu" alone runs one.
    cmd = [accelerate, "launch", "--multi_gpu", "--num_processes=2", "--num_machines=1", f"--main_process_port={port}",
           "--mixed_precision=no", "--dynamo_backend=no", lerobot_train_exe(), "--policy.type=particle", "--dataset.repo_id=local/tiny",
           f"--dataset.root={tiny_dataset}", "--policy.device=cpu", "--num_workers=0", "--policy.push_to_hub=false",
           "--steps=2", "--batch_size=2", f"--output_dir={out}", "--dataset.video_backend=pyav", "--save_freq=2",
           "--policy.unet1d_down_dims=[16,32,64]", "--policy.condition_dim=32", "--policy.unet1d_step_embed_dim=32"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=cli_env(), cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (tmp_path / "log.txt").write_text(proc.stdout + proc.stderr)
    log = proc.stdout + proc.stderr
    assert "Effective batch size: 2 x 2 = 4" in log, [ln for ln in log.splitlines() if "atch size" in ln]
    ckpt = out / "checkpoints" / "000002" / "pretrained_model"
    assert json.loads((ckpt / "config.json").read_text())["type"] == "particle"

    from lerobot_particle.policy import ParticleDiffusionPolicy

    policy = ParticleDiffusionPolicy.from_pretrained(ckpt)
    assert int(policy.statistics.feature_count.sum()) > 0
