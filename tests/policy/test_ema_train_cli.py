"""The weight average through the real ``lerobot-train``: LeRobot calls ``update()`` after each step."""

import subprocess

from policy_helpers import REPO, cli_env, lerobot_train_exe


def test_lerobot_train_updates_the_weight_average(tiny_dataset, tmp_path):
    from safetensors.torch import load_file

    out = tmp_path / "run"
    cmd = [lerobot_train_exe(), "--policy.type=particle", "--dataset.repo_id=local/tiny", f"--dataset.root={tiny_dataset}",
           "--policy.device=cpu", "--num_workers=0", "--policy.push_to_hub=false", "--steps=3", "--batch_size=4",
           f"--output_dir={out}", "--dataset.video_backend=pyav", "--save_freq=3", "--policy.ema_decay=0.99",
           "--policy.unet1d_down_dims=[16,32,64]", "--policy.num_inference_steps=3", "--policy.condition_dim=32",
           "--policy.unet1d_step_embed_dim=32"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=cli_env(), cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    weights = load_file(out / "checkpoints" / "000003" / "pretrained_model" / "model.safetensors")
    assert int(weights["ema_updates"]) == 3
    trained = {k[len("model."):]: v for k, v in weights.items() if k.startswith("model.")}
    averaged = {k[len("ema_model."):]: v for k, v in weights.items() if k.startswith("ema_model.")}
    assert trained.keys() == averaged.keys()
    assert any(not (trained[k] == averaged[k]).all() for k in trained)  # the average lags the trained weights
