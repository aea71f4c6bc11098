"""Prepared format 3: each track stored flat (T·N·3 values), shaped back by ``track_from_action``
and by the policy's forward; format 2 ((T, N, 3)) still reads and trains."""

import json
import subprocess

import numpy as np
import pytest
import torch
from policy_helpers import REPO, cli_env, tiny_train_command

from lerobot_particle.data import ParticleDataError, load_particle_meta, track_from_action, write_prepared_dataset
from lerobot_particle.data.prepared import FORMAT_VERSION
from lerobot_particle.data.synthetic_dataset import make_synthetic_samples
from lerobot_particle.policy.validation import load_prepared_episodes


@pytest.fixture(scope="module")
def both_formats(tmp_path_factory):
    samples = make_synthetic_samples(3, seed=0)
    splits = {"train": list(range(6)), "validation": [6, 7, 8]}
    roots = {}
    for version in (2, 3):
        roots[version] = tmp_path_factory.mktemp(f"format{version}") / "p"
        write_prepared_dataset(samples, roots[version], f"local/f{version}", feature_stats={}, splits=splits,
                               format_version=version)
    return samples, roots


def test_format_3_stores_each_track_flat_and_both_formats_read_the_same(both_formats):
    samples, roots = both_formats
    info = json.loads((roots[3] / "meta" / "info.json").read_text())
    assert info["features"]["action"]["shape"] == [100 * 25 * 3]
    assert json.loads((roots[2] / "meta" / "info.json").read_text())["features"]["action"]["shape"] == [100, 25, 3]
    assert load_particle_meta(roots[3]).format_version == FORMAT_VERSION == 3
    assert load_particle_meta(roots[2]).format_version == 2
    flat, nested = load_prepared_episodes(roots[3]), load_prepared_episodes(roots[2])
    np.testing.assert_array_equal(flat.tracks, nested.tracks)
    np.testing.assert_array_equal(flat.tracks[0], samples[0].track.astype(np.float32))
    assert flat.tasks == nested.tasks
    # the statistics the policy's bounds come from hold the same numbers, flat or not
    stats = {v: json.loads((roots[v] / "meta" / "stats.json").read_text())["action"] for v in (2, 3)}
    for key in ("min", "max", "mean", "std"):
        np.testing.assert_array_equal(np.ravel(stats[3][key]), np.ravel(stats[2][key]))


def test_track_from_action_round_trips_and_refuses_another_size():
    track = np.arange(2 * 4 * 5 * 3, dtype=np.float32).reshape(2, 4, 5, 3)
    np.testing.assert_array_equal(track_from_action(track.reshape(2, -1), 4, 5), track)
    assert track_from_action(track, 4, 5) is track  # already (T, N, 3)
    t = torch.as_tensor(track.reshape(2, -1))
    assert tuple(track_from_action(t, 4, 5).shape) == (2, 4, 5, 3)
    with pytest.raises(ParticleDataError, match="T=4 x N=6 x 3"):
        track_from_action(track.reshape(2, -1), 4, 6)
    with pytest.raises(ParticleDataError, match="flat"):
        write_prepared_dataset([], "/nonexistent", "local/x", feature_stats={}, format_version=4)


def test_the_policy_trains_on_a_flat_track_and_refuses_one_of_another_size(tiny_meta):
    from policy_helpers import make_tiny_policy

    from lerobot_particle.policy.errors import ParticlePolicyError

    samples = make_synthetic_samples(1, seed=0)
    tracks = torch.as_tensor(np.stack([s.track for s in samples]), dtype=torch.float32)
    batch = {"observation.particles.bottle": tracks[:, 0], "observation.particles.cup": tracks[:, 0], "task": ["pick"] * 3}
    policy = make_tiny_policy(tiny_meta)
    torch.manual_seed(0)
    flat_loss, _ = policy.forward({**batch, "action": tracks.reshape(3, -1)})
    torch.manual_seed(0)
    shaped_loss, _ = policy.forward({**batch, "action": tracks})
    assert torch.isfinite(flat_loss) and flat_loss.item() == shaped_loss.item()
    with pytest.raises(ParticlePolicyError, match=r"expected \(B, T=100, N=25, 3\) or \(B, 7500\)"):
        policy.forward({**batch, "action": tracks.reshape(3, -1)[:, :-3]})


@pytest.mark.parametrize("version", [2, 3])
def test_lerobot_train_trains_on_either_format(both_formats, version, tmp_path):
    _, roots = both_formats
    proc = subprocess.run(tiny_train_command(roots[version], tmp_path / "run", 2), capture_output=True, text=True,
                          env=cli_env(), cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = tmp_path / "run" / "checkpoints" / "000002" / "pretrained_model"
    cfg = json.loads((ckpt / "config.json").read_text())
    assert (cfg["horizon"], cfg["n_particles"]) == (100, 25)
    assert cfg["output_features"]["action"]["shape"] == ([7500] if version == 3 else [100, 25, 3])
    train_cfg = json.loads((ckpt / "train_config.json").read_text())
    assert train_cfg["optimizer"]["type"] == "adam_fused" and train_cfg["optimizer"]["fused"] is True
