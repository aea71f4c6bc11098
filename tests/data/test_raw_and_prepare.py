import json
import math
from pathlib import Path

import numpy as np
import pytest
from demo_factory import synthetic_demo

from lerobot_particle import geometry as g
from lerobot_particle.data import ParticleDataError, load_particle_meta, particle_key, track_from_action
from lerobot_particle.data.phases import load_phase_file, phases_from_boundaries, segment_phases
from lerobot_particle.data.prepare import phase_ranges, prepare_dataset, prepare_episode
from lerobot_particle.data.raw import load_raw_episodes, load_raw_meta, write_raw_dataset
from lerobot_particle.geometry import order_cloud

OBJECTS = {"bottle": 60, "cup": 40}


def write_demos(root, camera, n, seed=0):
    rng = np.random.default_rng(seed)
    eps = [synthetic_demo(rng)[0] for _ in range(n)]
    write_raw_dataset(eps, root, "local/raw", objects=OBJECTS, camera=camera, source={"kind": "synthetic"}, fps=20)
    return eps


def test_raw_dataset_round_trips(tmp_path, camera):
    eps = write_demos(tmp_path / "raw", camera, 2)
    meta, back = load_raw_episodes(tmp_path / "raw")
    assert meta.objects == ["bottle", "cup"] and meta.fps == 20 and meta.camera is not None
    np.testing.assert_array_equal(meta.camera.K, camera.K)
    assert len(back) == 2
    for a, b in zip(eps, back):
        assert a.phases == b.phases
        np.testing.assert_array_equal(a.valid["bottle"], b.valid["bottle"])
        v = a.valid["bottle"]
        np.testing.assert_allclose(b.tracks["bottle"][v], a.tracks["bottle"][v], atol=1e-6)
        assert np.isnan(b.tracks["bottle"][~v]).all()


def test_failed_collection_leaves_no_dataset(tmp_path, camera):
    rng = np.random.default_rng(0)

    def episodes():
        yield synthetic_demo(rng)[0]
        raise RuntimeError("simulator crashed")

    with pytest.raises(RuntimeError, match="crashed"):
        write_raw_dataset(episodes(), tmp_path / "raw", "local/raw", objects=OBJECTS, camera=camera, source={}, fps=20)
    assert not (tmp_path / "raw").exists() and not (tmp_path / "raw.partial").exists()
    with pytest.raises(ParticleDataError, match="not a raw particle-track dataset"):
        load_raw_meta(tmp_path / "raw")


def test_bad_episode_is_rejected_before_writing(tmp_path, camera):
    ep, _ = synthetic_demo(np.random.default_rng(0))
    ep.phases[3] = "stir"
    with pytest.raises(ParticleDataError, match="unknown phase"):
        write_raw_dataset([ep], tmp_path / "raw", "local/raw", objects=OBJECTS, camera=camera, source={}, fps=20)
    assert not (tmp_path / "raw").exists()


def test_segment_phases_finds_the_true_boundaries(rng):
    for _ in range(5):
        ep, (pour_start, place_start) = synthetic_demo(rng)
        seg = segment_phases(ep.tracks["bottle"], ep.valid["bottle"])
        assert abs(seg.pour_start - pour_start) <= 12, (seg, pour_start)
        assert abs(seg.place_start - place_start) <= 8, (seg, place_start)  # the turn-back is flat
        assert seg.lift_off is not None and seg.lift_off < seg.pour_start
        assert math.degrees(seg.max_tilt_rad) == pytest.approx(130, abs=6)


def test_segment_phases_rejects_a_demo_without_pour(rng):
    ep, _ = synthetic_demo(rng)
    with pytest.raises(ParticleDataError, match="no pour"):
        segment_phases(ep.tracks["bottle"][:30], ep.valid["bottle"][:30])


def test_phase_file_json_and_csv(tmp_path):
    (tmp_path / "p.json").write_text(json.dumps({"pick": [0, 10], "pour": [10, 25], "place": [25, 40]}))
    assert load_phase_file(tmp_path / "p.json", 40) == phases_from_boundaries(40, 10, 25)
    (tmp_path / "p.csv").write_text("pick,0,10\npour,10,25\nplace,25,40\n")
    assert load_phase_file(tmp_path / "p.csv", 40) == phases_from_boundaries(40, 10, 25)
    (tmp_path / "gap.json").write_text(json.dumps({"pick": [0, 10], "pour": [11, 25], "place": [25, 40]}))
    with pytest.raises(ParticleDataError, match="tile"):
        load_phase_file(tmp_path / "gap.json", 40)


def test_phase_ranges_must_be_contiguous():
    with pytest.raises(ParticleDataError, match="twice"):
        phase_ranges(["pick", "pour", "pick", "place"])


def test_prepare_episode_gives_three_ordered_cup_frame_samples(rng):
    ep, _ = synthetic_demo(rng)
    samples = prepare_episode(ep, rng, episode_index=0)
    assert [s.action for s in samples] == ["pick", "pour", "place"]
    for s in samples:
        assert s.track.shape == (100, 25, 3) and s.target.shape == (25, 3)
        np.testing.assert_allclose(s.target.mean(axis=0), 0.0, atol=1e-12)  # cup frame
        np.testing.assert_array_equal(order_cloud(s.track[0]), np.arange(25))  # already grid-ordered
        np.testing.assert_array_equal(order_cloud(s.target), np.arange(25))
    f = g.trajectory_features(samples[1].track, samples[1].target)
    assert math.degrees(f[1]) == pytest.approx(130, abs=8)


def test_prepare_episode_with_a_vanishing_object(rng):
    ep, _ = synthetic_demo(rng)
    ep.valid["cup"][:, :] = False
    ep.valid["cup"][:, :2] = True
    with pytest.raises(ParticleDataError, match="cup|phase"):
        prepare_episode(ep, rng, episode_index=7)


@pytest.mark.slow
def test_prepare_dataset_end_to_end(tmp_path, camera):
    write_demos(tmp_path / "raw", camera, 6)
    ds, report = prepare_dataset(tmp_path / "raw", tmp_path / "prepared", "local/prepared", val_demos=2, seed=1)
    assert report.samples == 18 and len(report.val_demos) == 2
    assert ds.meta.total_episodes == 12 and len(ds) == 12  # one frame per sample; the root holds the training split
    meta = load_particle_meta(tmp_path / "prepared")
    assert sorted(meta.splits["train"] + meta.splits["validation"]) == list(range(18))
    assert len(meta.splits["validation"]) == 6
    assert set(meta.feature_stats) == {"pick", "pour", "place"}
    pour = meta.feature_stats["pour"]
    assert pour.count == 4 and 110 < math.degrees(pour.mean[1]) < 150
    item = ds[0]
    assert item[particle_key("bottle")].shape == (25, 3) and item["task"] == "pick"
    assert item["action"].shape == (100 * 25 * 3,)  # format 3: stored flat
    track = track_from_action(item["action"], 100, 25)
    np.testing.assert_allclose(track[0].numpy(), item[particle_key("bottle")].numpy())
    assert "pour" in report.table and "±" in report.table


def test_a_failed_overwrite_keeps_the_old_dataset(tmp_path, camera):
    write_demos(tmp_path / "raw", camera, 1)
    rng = np.random.default_rng(3)

    def episodes():
        yield synthetic_demo(rng)[0]
        raise RuntimeError("simulator crashed")

    with pytest.raises(RuntimeError, match="crashed"):
        write_raw_dataset(episodes(), tmp_path / "raw", "local/raw", objects=OBJECTS, camera=camera, source={},
                          fps=20, overwrite=True)
    meta, eps = load_raw_episodes(tmp_path / "raw")  # the first dataset is intact
    assert len(eps) == 1 and meta.source == {"kind": "synthetic"}


@pytest.mark.slow
def test_raw_task_indices_do_not_depend_on_the_process(tmp_path, camera):
    """LeRobot orders an episode's new tasks through a set; the phase labels are registered first."""
    import subprocess
    import sys

    code = ("import sys; sys.path.insert(0, {tests!r}); from test_raw_and_prepare import write_demos; "
            "from lerobot_particle.data.camera import CameraModel; import json; "
            "write_demos(sys.argv[1], CameraModel.from_dict(json.loads(sys.argv[2])), 1)")
    tables = []
    for k, hash_seed in enumerate(("1", "2", "3")):
        root = tmp_path / f"raw{k}"
        env = {**__import__("os").environ, "PYTHONHASHSEED": hash_seed}
        proc = subprocess.run([sys.executable, "-c", code.format(tests=str(Path(__file__).parent)), str(root),
                               json.dumps(camera.to_dict())], env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        tables.append([(root / f).read_bytes() for f in ("meta/tasks.parquet", "data/chunk-000/file-000.parquet")])
    assert tables[0] == tables[1] == tables[2]


def test_the_request_travels_from_the_raw_dataset_into_the_prepared_one(tmp_path, camera):
    """What each demonstration was asked (fill level, share, grains) is a raw feature, each sample's
    prepared feature, and the plane the selection statistics are fitted on (beyond the thesis, its 6.3)."""
    from lerobot_particle.data.prepared import REQUEST_KEY

    rng = np.random.default_rng(0)
    asked = [(0.25, 0.5, 47.0), (0.5, 0.25, 94.0), (1.0, 1.0, 189.0), (0.75, 0.75, 142.0), (0.5, 1.0, 94.0), (1.0, 0.5, 189.0)]
    eps = []
    for request in asked:
        ep = synthetic_demo(rng)[0]
        ep.request = np.array(request)
        eps.append(ep)
    write_raw_dataset(eps, tmp_path / "raw", "local/raw", objects=OBJECTS, camera=camera, source={}, fps=20, with_request=True)
    _, back = load_raw_episodes(tmp_path / "raw")
    np.testing.assert_allclose([b.request for b in back], asked, rtol=1e-6)
    ds, _ = prepare_dataset(tmp_path / "raw", tmp_path / "prepared", "local/prepared", val_demos=1, seed=1)
    meta = load_particle_meta(tmp_path / "prepared")
    item = ds[0]
    assert item[REQUEST_KEY].shape == (3,) and ds.meta.features[REQUEST_KEY]["names"] == ["fill", "share", "grains"]
    source = json.loads((tmp_path / "prepared" / "meta" / "particle.json").read_text())["source_episodes"][0]
    np.testing.assert_allclose(item[REQUEST_KEY].numpy(), asked[source], rtol=1e-6)  # the first sample's demonstration's
    pour = meta.feature_stats["pour"]
    assert pour.request_conditioned and pour.request_slope.shape == (3, 2)
    # a demonstration without its request in a dataset of requests is refused before anything is written
    eps[1].request = None
    with pytest.raises(ParticleDataError, match="episode 1: no request"):
        write_raw_dataset(eps, tmp_path / "raw2", "local/raw", objects=OBJECTS, camera=camera, source={}, fps=20,
                          with_request=True)
    assert not (tmp_path / "raw2").exists()
    eps[1].request = np.array([1.5, 0.5, 10.0])
    with pytest.raises(ParticleDataError, match=r"request \[1.5, 0.5, 10.0\]: expected \(fill level in \(0, 1\]"):
        write_raw_dataset(eps, tmp_path / "raw3", "local/raw", objects=OBJECTS, camera=camera, source={}, fps=20,
                          with_request=True)
