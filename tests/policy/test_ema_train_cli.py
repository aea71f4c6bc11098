"""The weight average through the real ``lerobot-train``: LeRobot calls ``update()`` after each step."""

import subprocess

import pytest
from policy_helpers import REPO, cli_env, tiny_train_command


@pytest.mark.slow
def test_lerobot_train_updates_the_weight_average(tiny_dataset, tmp_path):
    from safetensors.torch import load_file

    out = tmp_path / "run"
    cmd = tiny_train_command(tiny_dataset, out, 3, "--policy.ema_decay=0.99")
    proc = subprocess.run(cmd, capture_output=True, text=True, env=cli_env(), cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    weights = load_file(out / "checkpoints" / "000003" / "pretrained_model" / "model.safetensors")
    assert int(weights["ema_updates"]) == 3
    trained = {k[len("model."):]: v for k, v in weights.items() if k.startswith("model.")}
    averaged = {k[len("ema_model."):]: v for k, v in weights.items() if k.startswith("ema_model.")}
    assert trained.keys() == averaged.keys()
    assert any(not (trained[k] == averaged[k]).all() for k in trained)  # the average lags the trained weights
