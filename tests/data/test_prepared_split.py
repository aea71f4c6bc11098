"""The validation split on disk: ``prepare`` writes the training samples as the LeRobotDataset
at the root (what ``lerobot-train --dataset.root`` loads) and the validation samples as
``<root>/validation``; the particle loaders see both, in split order."""

import json

import numpy as np
import pytest
from demo_factory import synthetic_demo
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_particle.data import ParticleDataError, load_particle_meta, particle_key, write_prepared_dataset
from lerobot_particle.data.prepare import prepare_dataset
from lerobot_particle.data.prepared import FORMAT_VERSION, VALIDATION_DIR, split_roots
from lerobot_particle.data.raw import write_raw_dataset
from lerobot_particle.data.synthetic_dataset import make_synthetic_samples
from lerobot_particle.policy.validation import load_prepared_episodes


@pytest.fixture(scope="module")
def prepared(tmp_path_factory, camera):
    """One prepared dataset the read-only tests share."""
    tmp_path = tmp_path_factory.mktemp("split")
    rng = np.random.default_rng(0)
    eps = [synthetic_demo(rng)[0] for _ in range(6)]
    write_raw_dataset(eps, tmp_path / "raw", "user/raw", objects={"bottle": 60, "cup": 40}, camera=camera,
                      source={"kind": "synthetic"}, fps=20)
    _, report = prepare_dataset(tmp_path / "raw", tmp_path / "prepared", "local/prepared", val_demos=2, seed=1)
    return tmp_path / "prepared", report


def test_lerobot_sees_only_the_training_samples(prepared):
    root, report = prepared
    meta = load_particle_meta(root)
    assert meta.format_version == FORMAT_VERSION == 3
    assert meta.splits == {"train": list(range(12)), "validation": list(range(12, 18))}
    train, val = LeRobotDataset("local/prepared", root=root), LeRobotDataset("x", root=root / VALIDATION_DIR)
    assert train.meta.total_episodes == len(train) == 12 and val.meta.total_episodes == len(val) == 6
    assert split_roots(root) == [root, root / VALIDATION_DIR]
    # each split holds whole demonstrations, as prepare's demo split says
    source = json.loads((root / "meta" / "particle.json").read_text())["source_episodes"]
    assert sorted(set(source[:12])) == report.train_demos and sorted(set(source[12:])) == report.val_demos
    assert [train[i]["task"] for i in range(3)] == ["pick", "pour", "place"]


def test_particle_loader_reads_both_splits_in_order(prepared):
    root, _ = prepared
    episodes = load_prepared_episodes(root)
    assert episodes.tracks.shape == (18, 100, 25, 3) and len(episodes.tasks) == 18
    val = LeRobotDataset("x", root=root / VALIDATION_DIR)
    for j, i in enumerate(episodes.split("validation")):
        np.testing.assert_array_equal(episodes.tracks[i].ravel(), val[j]["action"].numpy().astype(np.float64))  # stored flat
        assert episodes.tasks[i] == val[j]["task"]


def test_root_statistics_span_all_samples(prepared):
    """The bounds the policy fits to (min / max of action and clouds) still cover every sample."""
    root, _ = prepared
    episodes = load_prepared_episodes(root)
    stats = LeRobotDataset("local/prepared", root=root).meta.stats
    tracks, cups = episodes.tracks.astype(np.float32), episodes.targets.astype(np.float32)  # float32 on disk
    for stat, reduce in (("min", np.min), ("max", np.max)):
        np.testing.assert_array_equal(np.asarray(stats["action"][stat]).reshape(tracks.shape[1:]), reduce(tracks, axis=0))
        np.testing.assert_array_equal(np.asarray(stats[particle_key("cup")][stat]).reshape(cups.shape[1:]), reduce(cups, axis=0))
    assert int(np.asarray(stats["action"]["count"]).ravel()[0]) == 18


def test_no_validation_split_writes_no_validation_dataset(tmp_path):
    samples = make_synthetic_samples(2, seed=0)
    write_prepared_dataset(samples, tmp_path / "p", "local/p", feature_stats={})
    assert not (tmp_path / "p" / VALIDATION_DIR).exists()
    assert load_particle_meta(tmp_path / "p").splits == {"train": list(range(6)), "validation": []}
    assert load_prepared_episodes(tmp_path / "p").tracks.shape[0] == 6


def test_bad_splits_and_a_missing_validation_dataset_are_clear_errors(tmp_path):
    samples = make_synthetic_samples(2, seed=0)
    with pytest.raises(ParticleDataError, match="each of the 6 sample indices once"):
        write_prepared_dataset(samples, tmp_path / "a", "local/a", feature_stats={}, splits={"train": [0, 1], "validation": [1]})
    assert not (tmp_path / "a").exists() and not (tmp_path / "a.partial").exists()
    write_prepared_dataset(samples, tmp_path / "b", "local/b", feature_stats={},
                           splits={"train": [0, 1, 2], "validation": [3, 4, 5]})
    import shutil

    shutil.rmtree(tmp_path / "b" / VALIDATION_DIR)
    with pytest.raises(ParticleDataError, match="re-run `lerobot-particle prepare`"):
        split_roots(tmp_path / "b")


def test_prepare_in_the_cup_axis_frame_records_it_and_moves_only_the_origin(prepared, tmp_path):
    from lerobot_particle.geometry import cup_centre

    root_mean, _ = prepared
    raw = root_mean.parent / "raw"  # the fixture's raw dataset, prepared again in the axis frame
    prepare_dataset(raw, tmp_path / "axis", "local/axis", val_demos=2, seed=1, cup_centre="axis")
    assert load_particle_meta(tmp_path / "axis").source["cup_centre"] == "axis"
    assert load_particle_meta(root_mean).source["cup_centre"] == "mean"
    a, m = load_prepared_episodes(tmp_path / "axis"), load_prepared_episodes(root_mean)
    for i in range(len(a.tracks)):
        np.testing.assert_allclose(cup_centre(a.targets[i], "axis"), 0.0, atol=1e-6)  # the origin is the cup's axis
        offset = m.targets[i] - a.targets[i]  # one translation per sample, the same for the cup and the track
        np.testing.assert_allclose(offset, offset[:1].repeat(len(offset), 0), atol=1e-6)
        np.testing.assert_allclose(m.tracks[i] - a.tracks[i], np.broadcast_to(offset[0], a.tracks[i].shape), atol=1e-6)


def test_prepare_rejects_an_unknown_cup_centre(tmp_path):
    from lerobot_particle.errors import ParticleUsageError

    with pytest.raises(ParticleUsageError, match="--cup-centre"):
        prepare_dataset(tmp_path / "raw", tmp_path / "p", "local/p", cup_centre="median")
