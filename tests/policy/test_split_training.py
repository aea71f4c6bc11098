"""The split on disk changes nothing numerically: ``lerobot-train`` on a prepared root, with no
``--dataset.episodes``, trains exactly as before on a format-1 dataset (every sample at the
root) with ``--dataset.episodes=<splits.train>``; ``validate`` finds the same validation samples."""

import json
import subprocess

import numpy as np
import pytest
import torch
from policy_helpers import REPO, cli_env, lerobot_train_exe
from safetensors.torch import load_file

from lerobot_particle import geometry as g
from lerobot_particle.data import ParticleMeta, particle_key, prepared_features, write_prepared_dataset
from lerobot_particle.data.synthetic_dataset import make_synthetic_samples

TINY_FLAGS = ["--policy.unet1d_down_dims=[16,32,64]", "--policy.num_inference_steps=3", "--policy.condition_dim=32",
              "--policy.unet1d_step_embed_dim=32"]


def _write_format1(samples, root, repo_id, stats, splits):
    """The layout ``prepare`` wrote before the split moved to disk: every sample at the root."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset.create(repo_id, fps=10, features=prepared_features(25, 100, format_version=2), root=root,
                               use_videos=False)  # format 1 stored each track as (T, N, 3)
    for s in samples:
        track = s.track.astype(np.float32)
        ds.add_frame({particle_key("bottle"): track[0], particle_key("cup"): s.target.astype(np.float32),
                      "action": track, "task": s.action})
        ds.save_episode()
    ds.finalize()
    meta = ParticleMeta(N=25, T=100, feature_stats=stats, splits=splits, format_version=1).to_json()
    (root / "meta" / "particle.json").write_text(json.dumps(meta))


def _train(root, out, extra=()):
    cmd = [lerobot_train_exe(), "--policy.type=particle", "--dataset.repo_id=local/split", f"--dataset.root={root}",
           "--policy.device=cpu", "--num_workers=0", "--policy.push_to_hub=false", "--steps=3", "--batch_size=4",
           f"--output_dir={out}", "--dataset.video_backend=pyav", "--save_freq=3", "--seed=5", *TINY_FLAGS, *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=cli_env(), cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out / "checkpoints" / "000003" / "pretrained_model"


@pytest.mark.slow
def test_split_on_disk_trains_identically_and_validates_the_same_samples(tmp_path):
    from lerobot_particle.cli import main

    samples = make_synthetic_samples(4, seed=2)  # 12 samples, demo by demo
    val = [3, 4, 5]  # the second demonstration: validation indices interleaved with training ones
    splits = {"train": [i for i in range(12) if i not in val], "validation": val}
    stats = g.fit_feature_stats({a: np.stack([g.trajectory_features(samples[i].track, samples[i].target)
                                              for i in splits["train"] if samples[i].action == a])
                                 for a in ("pick", "pour", "place")})
    _write_format1(samples, tmp_path / "old", "local/split", stats, splits)
    write_prepared_dataset(samples, tmp_path / "new", "local/split", feature_stats=stats, splits=splits)

    old = _train(tmp_path / "old", tmp_path / "run_old", [f"--dataset.episodes={json.dumps(splits['train'])}"])
    new = _train(tmp_path / "new", tmp_path / "run_new")
    w_old, w_new = load_file(str(old / "model.safetensors")), load_file(str(new / "model.safetensors"))
    assert set(w_old) == set(w_new)
    for key in w_old:
        assert torch.equal(w_old[key], w_new[key]), f"{key} differs: the split layout changed the training numerics"

    reports = {}
    for name, root in (("old", tmp_path / "old"), ("new", tmp_path / "new")):
        assert main(["validate", f"--policy.path={new}", f"--dataset.root={root}", "--candidates", "3", "--plots", "0",
                     "--output", str(tmp_path / f"val_{name}")]) == 0
        reports[name] = json.loads((tmp_path / f"val_{name}" / "validation.json").read_text())
    assert reports["old"]["count"] == reports["new"]["count"] == 3
    assert [r["index"] for r in reports["new"]["per_sample"]] == [9, 10, 11]  # training samples come first
    assert [r["action"] for r in reports["old"]["per_sample"]] == [r["action"] for r in reports["new"]["per_sample"]]
    assert reports["old"]["mean"] == reports["new"]["mean"]
