"""The lerobot-train presets ship in the package: by name from any directory, from a built
wheel installed outside the checkout, and through the real ``lerobot-train --config_path``."""

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from policy_helpers import REPO, cli_env, lerobot_train_exe

from lerobot_particle.configs import ConfigNotFoundError, available, config_path

PRESETS = {"particle_cpu", "particle_thesis", "diffusion_baseline", "diffusion_baseline_thesis",
           "diffusion_privileged"}


def _configs(cwd, *args, env=None):
    return subprocess.run([sys.executable, "-m", "lerobot_particle.configs", *args], capture_output=True, text=True,
                          cwd=cwd, env=env or cli_env(), timeout=60)


def test_presets_by_name(tmp_path):
    assert set(available()) == PRESETS
    for name in PRESETS:
        proc = _configs(tmp_path, name)
        assert proc.returncode == 0, proc.stderr
        path = Path(proc.stdout.strip())
        assert path.is_absolute() and path.is_file() and path == config_path(name) == config_path(f"{name}.json")
        assert "policy" in json.loads(path.read_text())
    listing = _configs(tmp_path)
    assert listing.returncode == 0 and all(name in listing.stdout for name in PRESETS)
    # the checkout's configs/ (README commands) is the same folder
    assert (REPO / "configs" / "particle_cpu.json").resolve() == config_path("particle_cpu").resolve()


def test_unknown_preset_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigNotFoundError, match="particle_gpu.*shipped presets are"):
        config_path("particle_gpu")
    proc = _configs(tmp_path, "particle_gpu")
    assert proc.returncode == 2 and "particle_cpu" in proc.stderr and not proc.stdout


def _build_wheel(tmp_path) -> Path:
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "lerobot_policy_particle.py"):
        shutil.copy(REPO / name, src / name)
    for name in ("lerobot_particle", "envs"):
        shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "wheel"
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out),
                           str(src)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return next(out.glob("*.whl"))


def test_wheel_ships_presets_and_project_urls(tmp_path):
    wheel = _build_wheel(tmp_path)
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        metadata = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    assert {f"lerobot_particle/configs/{p}.json" for p in PRESETS} <= names
    assert "lerobot_particle/policy/model_card_template.md" in names  # the hub card's template
    urls = [line for line in metadata.splitlines() if line.startswith("Project-URL:")]
    assert any("Repository" in u for u in urls) and any("Issues" in u for u in urls), urls


@pytest.mark.slow
def test_lerobot_train_with_a_preset_from_the_installed_wheel(tmp_path, tiny_dataset):
    """The wheel installed into a folder of its own, used from a directory outside the checkout."""
    wheel = _build_wheel(tmp_path)
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = dict(cli_env(), PYTHONPATH=str(site))
    proc = _configs(work, "particle_cpu", env=env)
    assert proc.returncode == 0, proc.stderr
    preset = Path(proc.stdout.strip())
    assert preset.is_relative_to(site) and preset.is_file()
    cmd = [lerobot_train_exe(), f"--config_path={preset}", "--dataset.repo_id=local/tiny", f"--dataset.root={tiny_dataset}",
           "--policy.device=cpu", "--num_workers=0", "--policy.push_to_hub=false", "--steps=1", "--batch_size=2",
           "--output_dir=run", "--dataset.video_backend=pyav", "--save_freq=1", "--policy.unet1d_down_dims=[16,32,64]"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=work, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    cfg = json.loads((work / "run" / "checkpoints" / "000001" / "pretrained_model" / "config.json").read_text())
    # the preset's fields (2 trailing DDIM steps, X_0 prediction), the command line's override
    assert cfg["num_inference_steps"] == 2 and cfg["prediction_type"] == "sample" and cfg["timestep_spacing"] == "trailing"
    assert cfg["unet1d_down_dims"] == [16, 32, 64]
    train_cfg = json.loads((work / "run" / "checkpoints" / "000001" / "pretrained_model" / "train_config.json").read_text())
    assert train_cfg["batch_size"] == 2
